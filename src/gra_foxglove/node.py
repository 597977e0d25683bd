"""The Foxglove bridge: a thin rclpy process between a running graph and its viewers.

It serves every topic the recorder records (:func:`gra_foxglove.server.run_channels`) and
subscribes on DDS only to those a viewer has subscribed to (none while no viewer is), raw
(``raw=True``: the CDR bytes, no decode), handing each payload unchanged to
:class:`~gra_foxglove.server.ViewerServer` with the log time the recorder gives it (a row's
``t``, ``/clock``'s value, else the latest simulated time), so the live channels are the
bag's.

Why it cannot slow or block the graph:

* its own process (a viewer's socket, the SDK's queues and this Python loop share nothing with
  a node), in a session of its own (:mod:`gra_sil.viewer`), which lowers its priority to
  :data:`NICE` once it listens (:func:`gra_ros.realtime.yield_to_graph`);
* best-effort subscriptions (:data:`VIEWER_QOS`): a reliable writer never waits for a
  best-effort reader's acknowledgement, neither during the run nor in a node's final
  wait for its data to be acknowledged; when this process falls behind, DDS overwrites the
  oldest samples in its reader's queue;
* not part of the start barrier: no node counts it among the subscribers it waits for;
* the SDK drops the oldest message of a viewer whose queue is full.

The fault events are low-rate and transient-local (a viewer that subscribes late still sees the
earlier requests), so they keep the contract's QoS.

Parameters: ``host``, ``port`` (0: a free port), ``info`` (a JSON file written once the
server listens: its ``url`` and ``port``), ``reference`` (a bag whose loads are served beside
the run's, :class:`~gra_foxglove.server.ReferenceLoads`; empty: none).  Stops on
SIGINT/SIGTERM, or when the bringup dies.
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from gra_interfaces.msg import FaultEvent
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from gra_contract.cdr import CdrError, RowTimer
from gra_contract.qos import EVENTS, QosSpec
from gra_contract.topics import CLOCK_TOPIC, DIAGNOSTICS_TOPIC, FAULT_EVENTS_TOPIC, PUBLISHER
from gra_foxglove.server import (
    DEFAULT_HOST,
    RUN_TYPES,
    ReferenceLoads,
    ViewerError,
    ViewerServer,
    run_channels,
)
from gra_ros.client import release
from gra_ros.messages import qos_profile
from gra_ros.node import EXIT_SETUP, Housekeeping, exit_now
from gra_ros.realtime import yield_to_graph
from gra_ros.shm import OrphanCleanup

#: What the bridge's readers ask for: best effort, so no writer ever waits for them; a short
#: queue, so a bridge that falls behind serves recent samples rather than old ones.
VIEWER_QOS = QosSpec(history="keep_last", depth=50, reliability="best_effort")
#: Niceness of the bridge (and of its session's scheduling group) while it forwards: under
#: load the viewer loses samples rather than the graph time.  Measured (README): at 0 a viewer
#: of every channel slowed unpaced lockstep to 0.75x on this machine; at 19 the bridge was
#: starved by other work on the machine, even of its start-up.
NICE = 10
_DATA_TOPICS = frozenset(t.name for t in PUBLISHER)
_STAMP = struct.Struct("<iI")
#: The rclpy class of each served topic (the types of :data:`RUN_TYPES`).
_CLASSES = {**{topic: Float64MultiArray for topic in _DATA_TOPICS}, CLOCK_TOPIC: Clock,
            DIAGNOSTICS_TOPIC: DiagnosticArray, FAULT_EVENTS_TOPIC: FaultEvent}


class BridgeNode(Node):
    """Subscribes to what the viewers want and logs it to the server unchanged."""

    def __init__(self) -> None:
        super().__init__("gra_foxglove", start_parameter_services=False, enable_rosout=False)
        host = self.declare_parameter("host", DEFAULT_HOST).value
        port = int(self.declare_parameter("port", 8765).value)
        info = self.declare_parameter("info", "").value
        reference = self.declare_parameter("reference", "").value
        self.server = ViewerServer(run_channels(), host, port,
                                   reference=ReferenceLoads(reference) if reference else None)
        self.sim_ns = 0
        self.forwarded = 0
        self.subs: dict[str, object] = {}
        self._qos = {topic: qos_profile(EVENTS if topic == FAULT_EVENTS_TOPIC else VIEWER_QOS)
                     for topic in RUN_TYPES}
        if info:  # whole or not at all: the bringup polls for it
            tmp = Path(f"{info}.tmp")
            tmp.write_text(json.dumps({"url": self.server.url, "port": self.server.port}))
            tmp.replace(info)
        print(f"foxglove bridge: serving {len(self.server.channels)} channels on "
              f"{self.server.url}",
              file=sys.stderr, flush=True)

    def _subscribe(self, topic: str) -> None:
        log = self.server.log
        timer = RowTimer()
        is_row, is_clock = topic in _DATA_TOPICS, topic == CLOCK_TOPIC

        def callback(raw: bytes) -> None:
            if is_row:
                try:
                    self.sim_ns = int(round(timer(raw) * 1e9))
                except CdrError:
                    return  # not a contract row: nothing a viewer could plot either
            elif is_clock:
                sec, nsec = _STAMP.unpack_from(raw, 4)
                self.sim_ns = sec * 1_000_000_000 + nsec
            log(topic, raw, self.sim_ns)
            self.forwarded += 1

        self.subs[topic] = self.create_subscription(
            _CLASSES[topic], topic, callback, self._qos[topic], raw=True)

    def tick(self) -> None:
        """Follow the viewers: subscribe to what they subscribe to, drop what nobody wants.

        With any viewer, ``/clock`` too: it gives the other topics their log time, as in the
        recorder.  Without one, the bridge takes nothing from the graph.
        """
        wanted = self.server.wanted()
        if wanted:
            wanted.add(CLOCK_TOPIC)
        for topic in wanted - set(self.subs):
            self._subscribe(topic)
        for topic in set(self.subs) - wanted:
            self.destroy_subscription(self.subs.pop(topic))


def main(argv: list[str] | None = None) -> int:
    """Serve until SIGINT/SIGTERM (rclpy's own handlers end the context; the parent-death
    signal is a SIGTERM); exit status 2 if the server cannot listen."""
    orphan = OrphanCleanup()
    rclpy.init(args=argv if argv is not None else sys.argv)
    node: BridgeNode | None = None
    executor = EventsExecutor()
    try:
        node = BridgeNode()
        yield_to_graph(NICE)
        executor.add_node(node)
        housekeeping = Housekeeping()
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            if housekeeping.due():
                node.tick()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ViewerError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return EXIT_SETUP
    finally:
        if node is not None:
            node.server.stop()
            print(f"foxglove bridge: forwarded {node.forwarded} messages", file=sys.stderr,
                  flush=True)
        release(node, executor)
        orphan.clean()
    return 0


if __name__ == "__main__":
    exit_now(main())
