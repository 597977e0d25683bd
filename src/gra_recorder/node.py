"""Recorder node: subscribes to every topic of the run and writes them to one MCAP bag.

Messages are taken serialised (``raw=True``) and written as they arrived, so recording costs no
decode and no re-encode.  Log time is the simulated time: the ``t`` of each data row, the
``/clock`` value for the clock, the latest simulated time for the rest.  Reliable keep-all QoS
and the publishers' wait-for-acknowledgement at the end mean no message is lost in lockstep; on
SIGINT the node drains what is queued before closing the file.  The bag also carries the
scenario, the run's options, seeds, software version and the plant matrices, so an analysis
needs the bag alone.
"""

from __future__ import annotations

import io
import signal
import struct
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from gra_interfaces.msg import FaultEvent
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from gra_bag import FLOAT64_MULTIARRAY, RUN_RECORD, SCENARIO_RECORD, BagWriter, scenario_metadata
from gra_contract.cdr import row_time
from gra_contract.scenario import load_scenario
from gra_contract.topics import (
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    FAULT_EVENTS_TOPIC,
    PUBLISHER,
)
from gra_contract.version import software_version
from gra_design.bundle import load_models
from gra_ros.messages import DATA_QOS, DIAGNOSTICS_QOS, EVENTS_QOS
from gra_ros.node import ReadyAnnouncer


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("gra_recorder", start_parameter_services=False, enable_rosout=False)
        for name, default in (("bag", ""), ("scenario", "normal"), ("clock", "lockstep"),
                              ("mode", "ftc"), ("models", "")):
            self.declare_parameter(name, default)
        for name in ("rate", "duration", "speed"):
            self.declare_parameter(name, 0.0)
        path = self.get_parameter("bag").value
        if not path:
            raise ValueError("parameter bag: a file path is required")
        scenario = load_scenario(self.get_parameter("scenario").value).with_overrides(
            rate=self.get_parameter("rate").value or None,
            duration=self.get_parameter("duration").value or None,
        )
        self.writer = BagWriter(path)
        self._write_run_info(scenario)
        self.count = 0
        self.rows = 0
        self.sim_ns = 0
        self._last_msg = time.monotonic()
        self.announcer = ReadyAnnouncer(self, "recorder")
        self.data_subs = {
            topic.name: self._subscribe(Float64MultiArray, FLOAT64_MULTIARRAY, topic.name,
                                        DATA_QOS, True)
            for topic in PUBLISHER
        }
        self._subscribe(Clock, "rosgraph_msgs/msg/Clock", CLOCK_TOPIC, DATA_QOS, False)
        self._subscribe(DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray",
                        DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS, False)
        self._subscribe(FaultEvent, "gra_interfaces/msg/FaultEvent", FAULT_EVENTS_TOPIC,
                        EVENTS_QOS, False)

    def _write_run_info(self, scenario) -> None:
        models_file = self.get_parameter("models").value
        if not models_file:
            raise ValueError("parameter models: empty; the recorder attaches the run's models "
                             "file, which `gra-sil run` writes")
        nominal, plant = load_models(models_file, scenario)
        self.writer.add_metadata(SCENARIO_RECORD, scenario_metadata(scenario.to_dict()))
        self.writer.add_metadata(RUN_RECORD, {
            "controller": self.get_parameter("mode").value,
            "clock": self.get_parameter("clock").value,
            "speed": str(self.get_parameter("speed").value),
            "seed": str(scenario.seed), "rate_hz": str(scenario.rate),
            "duration_s": str(scenario.duration), "n_steps": str(scenario.n_steps),
            "scenario_digest": scenario.digest(), "software_version": software_version(),
            "units": "SI (rad, rad/s, m, m/s, m/s^2, N*m; n_z in g)",
        })
        for name, model in (("plant_model.npz", plant), ("design_model.npz", nominal)):
            buf = io.BytesIO()
            np.savez(buf, **model.to_arrays())
            self.writer.add_attachment(name, buf.getvalue(), "application/x-npz")

    def _subscribe(self, msg_type, type_name: str, topic: str, qos, is_row: bool):
        def callback(raw: bytes) -> None:
            if is_row:
                self.sim_ns = int(round(row_time(raw) * 1e9))
                self.rows += 1
            elif topic == CLOCK_TOPIC:
                sec, nsec = struct.unpack_from("<iI", raw, 4)
                self.sim_ns = sec * 1_000_000_000 + nsec
            self.writer.write(topic, type_name, raw, self.sim_ns)
            self.count += 1
            self._last_msg = time.monotonic()

        return self.create_subscription(msg_type, topic, callback, qos, raw=True)

    def tick(self) -> None:
        # Only data rows mean the run has started: fault events arrive before step 0.
        if self.rows > 0:
            return
        # DDS matching, not the ROS graph cache (which can miss entries under load).
        waiting = [f"{t} (no publisher)" for t, sub in self.data_subs.items()
                   if sub.get_publisher_count() < 1]
        self.announcer.tick(False, waiting)

    def close(self) -> None:
        self.writer.close()


def main(argv: list[str] | None = None) -> int:
    # rclpy's own SIGINT handler would shut the context down before the queue is drained, so
    # the recorder handles SIGINT/SIGTERM itself: stop taking new work, drain, close the file.
    rclpy.init(args=argv if argv is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    node: RecorderNode | None = None
    executor = EventsExecutor()
    try:
        node = RecorderNode()
        executor.add_node(node)
        while rclpy.ok() and not stop:
            executor.spin_once(timeout_sec=0.05)
            node.tick()
    except ExternalShutdownException:
        pass
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 2
    finally:
        if node is not None:
            _drain(node, executor)
            node.close()
            print(f"recorder: wrote {node.count} messages", file=sys.stderr, flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


#: The drain ends after this long without a message.  In lockstep every node has had all its
#: samples acknowledged by the recorder's readers before it exits, so what is left is already in
#: this process; the pause only has to outlast the executor's hand-over.
DRAIN_QUIET_S = 0.1


def _drain(node: RecorderNode, executor: EventsExecutor) -> None:
    """Take what is still queued after the stop signal (the context may be shut down already)."""
    if not node.context.ok():
        return
    quiet_since = time.monotonic()
    while time.monotonic() - quiet_since < DRAIN_QUIET_S:
        before = node.count
        executor.spin_once(timeout_sec=0.02)
        if node.count != before:
            quiet_since = time.monotonic()


if __name__ == "__main__":
    raise SystemExit(main())
