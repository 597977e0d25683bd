"""The live view: a Foxglove WebSocket server for a running graph and for a recorded bag.

Modules, one idea each:

* :mod:`gra_foxglove.server`: the ``[HOST:]PORT`` option, the channels of a run (the bag's:
  ``cdr`` payloads, ``ros2msg`` schemas) and of a bag file, and :class:`ViewerServer`, the
  foxglove-sdk server they are logged to; no rclpy;
* :mod:`gra_foxglove.node`: the bridge, a thin rclpy process that takes the topics a viewer
  subscribed to (best effort, serialised) and hands the CDR bytes to the server unchanged.

The bridge is its own process, so a slow or misbehaving viewer can never block a node of the
graph; ``gra-sil play --foxglove`` serves a bag's messages through the same server module,
straight from the file, without DDS.
"""
