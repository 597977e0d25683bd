"""The bag layer: MCAP files in the rosbag2 layout, written by the recorder and read by replay
and play through one reader.
"""
