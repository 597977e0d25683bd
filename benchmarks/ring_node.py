"""One process of the bare rclpy ring used as the graph benchmark's baseline.

``python ring_node.py INDEX COUNT CYCLES [WIDTH [PRIORITY [EXTRA [TAPPED]]]]``: node INDEX
subscribes to ``/ring/i`` and publishes ``/ring/(i+1) mod COUNT``; node 0 injects the first
message, counts CYCLES round trips and prints the rate. With EXTRA > 0 the node also publishes
EXTRA more messages on topics of its own after forwarding (as a gra-sil node publishes its
recorded-only topics after the one the next node waits for). TAPPED = 1: a tap subscribes to
the ring too, and a node is ready only once both the next node and the tap have matched (the
tap alone let node 0 inject the first message before the next node listened: a ring that
never went round). ``python ring_node.py tap COUNT EXTRAS [WIDTH
[PRIORITY]]`` (EXTRAS: one count per ring node, comma separated) subscribes to every topic of
such a ring, as the recorder does, until it is stopped. Same executor (events executor,
spin_once loop), QoS (reliable keep-all), message type (Float64MultiArray of WIDTH doubles,
default 120: the plant state row), form (each message taken and forwarded as serialised bytes,
``raw=True``) and scheduling (SCHED_FIFO PRIORITY with locked memory and the collector off, as
the gra-sil nodes run; default 0: normal scheduling) as the gra-sil nodes.
"""

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, String

from gra_ros.messages import DATA_QOS, LATCHED_QOS
from gra_ros.realtime import RealtimeSettings, apply_realtime, quiet_gc


def _extra_topic(index: int, k: int) -> str:
    return f"/ring/extra_{index}_{k}"


def tap(count: int, extras: list[int], width: int, priority: int) -> int:
    """Take every message of the ring (forwarded and extra), as the recorder would."""
    del width  # the messages are taken as bytes, whatever their size
    rclpy.init()
    node = Node("ring_tap", start_parameter_services=False, enable_rosout=False)
    taken = [0]

    def on_msg(_m: bytes) -> None:
        taken[0] += 1

    topics = [f"/ring/hop_{i}" for i in range(count)]
    topics += [_extra_topic(i, k) for i in range(count) for k in range(extras[i])]
    for topic in topics:
        node.create_subscription(Float64MultiArray, topic, on_msg, DATA_QOS, raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    if priority:
        apply_realtime(RealtimeSettings(priority=priority, lock_memory=True))
    quiet_gc()
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.1)
    return 0


def main() -> int:
    if sys.argv[1] == "tap":
        count, extras = int(sys.argv[2]), [int(e) for e in sys.argv[3].split(",")]
        width = int(sys.argv[4]) if len(sys.argv) > 4 else 120
        return tap(count, extras, width, int(sys.argv[5]) if len(sys.argv) > 5 else 0)
    index, count, cycles = (int(a) for a in sys.argv[1:4])
    width = int(sys.argv[4]) if len(sys.argv) > 4 else 120
    priority = int(sys.argv[5]) if len(sys.argv) > 5 else 0
    extra = int(sys.argv[6]) if len(sys.argv) > 6 else 0
    readers = 1 + (int(sys.argv[7]) if len(sys.argv) > 7 else 0)
    rclpy.init()
    node = Node(f"ring_{index}", start_parameter_services=False, enable_rosout=False)
    pub = node.create_publisher(Float64MultiArray, f"/ring/hop_{(index + 1) % count}", DATA_QOS)
    extras = [node.create_publisher(Float64MultiArray, _extra_topic(index, k), DATA_QOS)
              for k in range(extra)]
    ready = node.create_publisher(String, "/ring/ready", LATCHED_QOS)
    state = {"n": 0, "t0": 0.0, "ready": set()}
    msg = serialize_message(Float64MultiArray(data=[0.0] * width))

    def on_msg(m: bytes) -> None:
        state["got"] = True
        if index == 0:
            state["n"] += 1
            if state["n"] >= cycles:
                return
        pub.publish(m)
        for p in extras:
            p.publish(m)

    node.create_subscription(Float64MultiArray, f"/ring/hop_{index}", on_msg, DATA_QOS, raw=True)
    node.create_subscription(String, "/ring/ready", lambda m: state["ready"].add(m.data),
                             LATCHED_QOS)
    executor = EventsExecutor()
    executor.add_node(node)
    if priority:
        apply_realtime(RealtimeSettings(priority=priority, lock_memory=True))
    quiet_gc()
    announced, started = 0.0, False
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.01)
        # Repeated until started, as the gra-sil nodes do (see gra_ros.node).
        if not started and pub.get_subscription_count() >= readers and (
            time.monotonic() - announced > 0.25
        ):
            ready.publish(String(data=str(index)))
            announced = time.monotonic()
        if index != 0:
            started = state.get("got", False)
        if index == 0:
            if not started and len(state["ready"]) == count:
                started, state["t0"] = True, time.perf_counter()
                pub.publish(msg)
            if state["n"] >= cycles:
                rate = cycles / (time.perf_counter() - state["t0"])
                print(f"{rate:.1f}", flush=True)
                break
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (KeyboardInterrupt, ExternalShutdownException):
        sys.exit(0)  # the benchmark stops the other ring nodes with SIGTERM
