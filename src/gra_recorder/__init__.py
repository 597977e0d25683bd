"""Recorder node: every gra-sil topic into one rosbag2-compatible MCAP file per run."""
