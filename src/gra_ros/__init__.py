"""The ROS layer: the node base, QoS profiles, message packing, service calls, and the
environment that isolates each run on its own DDS domain.

The only layer that imports rclpy.  Node modules (``gra_*/node.py``) and applications import
it; the cores never do.
"""
