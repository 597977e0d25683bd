"""Recorder node: subscribes to every topic of the run and writes them to one MCAP bag.

Messages are taken serialised (``raw=True``) and written as they arrived, so recording costs no
decode and no re-encode.  Log time is the simulated time: the ``t`` of each data row, the
``/clock`` value for the clock, the latest simulated time for the rest.  Reliable keep-all QoS
and the publishers' wait-for-acknowledgement at the end mean no message is lost in lockstep.
The bag also carries the scenario, the run's options, seeds, software version and the plant
matrices, so an analysis needs the bag alone.

Every ending closes the file with its summary and footer, and records why the run ended in
the :data:`END_RECORD` metadata record (``reason``, ``node``, ``detail``, the simulated time
reached and the message count):

* the bringup's end notice on :data:`~gra_ros.node.END_TOPIC` (its reason is recorded);
* SIGINT or SIGTERM without a notice (``terminated``/``interrupted``), or the bringup's death,
  which sends SIGTERM through the parent-death signal (``bringup-died``);
* a full file system: the writer keeps space in reserve, so the bag is closed with everything
  received so far (``disk-full``, exit status :data:`~gra_ros.node.EXIT_DISK_FULL`).

In each case the node first drains what is queued, for at most :data:`DRAIN_MAX_S`; after a
finished run, until every step's row of every data topic is in (:func:`drain_over`).
"""

from __future__ import annotations

import io
import resource
import signal
import struct
import sys
import time
from collections.abc import Mapping

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from gra_interfaces.msg import FaultEvent
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String

from gra_bag import (
    END_RECORD,
    FLOAT64_MULTIARRAY,
    RUN_RECORD,
    SCENARIO_RECORD,
    BagWriter,
    scenario_metadata,
)
from gra_bag.writer import BagFullError
from gra_contract.cdr import RowTimer
from gra_contract.scenario import load_scenario
from gra_contract.topics import (
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    END_TOPIC,
    FAULT_EVENTS_TOPIC,
    PUBLISHER,
)
from gra_contract.version import software_version
from gra_design.bundle import load_models
from gra_ros.client import release
from gra_ros.messages import DATA_QOS, DIAGNOSTICS_QOS, EVENTS_QOS, LATCHED_QOS
from gra_ros.node import (
    EXIT_DISK_FULL,
    EXIT_SETUP,
    Housekeeping,
    ReadyAnnouncer,
    declare_realtime,
    exit_now,
    go_realtime,
    read_end_notice,
)
from gra_ros.shm import OrphanCleanup

#: The drain after a stop ends after this long without a message.  In lockstep every node has
#: had all its samples acknowledged by the recorder's readers before it exits, so what is left
#: is already in this process; the pause only has to outlast the executor's hand-over.
DRAIN_QUIET_S = 0.1
#: Stopped by a signal alone, the recorder waits this long for the bringup's end notice
#: (latched: it arrives as soon as the subscription matches), to record the real reason.
NOTICE_WAIT_S = 0.3
#: The quiet that ends the drain after a finished run: every node's final report said its data
#: were acknowledged by this recorder's readers before the end notice was sent, so all that is
#: left is the executor's queue, which one spin empties.
FINISHED_QUIET_S = 0.02
#: The drain never takes longer than this, even while messages keep coming ...
DRAIN_MAX_S = 0.5
#: ... unless the run finished and rows are still missing: then it takes what comes for up to
#: this long, ending after :data:`LATE_QUIET_S` without a message (a recorder far behind gets
#: the rest of its queue, and its writers' resends while they last; the bringup waits 10 s,
#: gra_sil.supervisor.RECORDER_CLOSE_S).
LATE_MAX_S = 8.0
LATE_QUIET_S = 1.0


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("gra_recorder", start_parameter_services=False, enable_rosout=False)
        for name, default in (("bag", ""), ("scenario", "normal"), ("clock", "lockstep"),
                              ("mode", "ftc"), ("models", "")):
            self.declare_parameter(name, default)
        for name in ("rate", "duration", "speed"):
            self.declare_parameter(name, 0.0)
        self.realtime = declare_realtime(self)
        path = self.get_parameter("bag").value
        if not path:
            raise ValueError("parameter bag: a file path is required")
        scenario = load_scenario(self.get_parameter("scenario").value).with_overrides(
            rate=self.get_parameter("rate").value or None,
            duration=self.get_parameter("duration").value or None,
        )
        self.count = 0
        self.rows = 0
        #: A finished run's rows: one per step on every data topic.
        self.expected_rows = scenario.n_steps * len(PUBLISHER)
        self.sim_ns = 0
        #: The bringup's end notice, once it came.
        self.end: dict[str, str] | None = None
        #: Set when the file system filled up: nothing more is written.
        self.full: BagFullError | None = None
        models = self._run_models(scenario)  # checked before the file exists
        self.writer = BagWriter(path)
        try:
            self._write_run_info(scenario, models)
        except BagFullError as exc:
            self.full = exc
        except BaseException:
            self.writer.close()
            raise
        self._last_msg = time.monotonic()
        self.announcer = ReadyAnnouncer(self, "recorder")
        self.create_subscription(String, END_TOPIC, self._on_end, LATCHED_QOS)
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

    def _run_models(self, scenario):
        models_file = self.get_parameter("models").value
        if not models_file:
            raise ValueError("parameter models: empty; the recorder attaches the run's models "
                             "file, which `gra-sil run` writes")
        return load_models(models_file, scenario)

    def _write_run_info(self, scenario, models) -> None:
        nominal, plant = models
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
        row_time = RowTimer()

        def callback(raw: bytes) -> None:
            if is_row:
                self.sim_ns = int(round(row_time(raw) * 1e9))
                self.rows += 1
            elif topic == CLOCK_TOPIC:
                sec, nsec = struct.unpack_from("<iI", raw, 4)
                self.sim_ns = sec * 1_000_000_000 + nsec
            if self.full is not None:
                return
            try:
                self.writer.write(topic, type_name, raw, self.sim_ns)
            except BagFullError as exc:  # the message is in; the file takes no more
                self.full = exc
            self.count += 1
            self._last_msg = time.monotonic()

        return self.create_subscription(msg_type, topic, callback, qos, raw=True)

    def _on_end(self, msg: String) -> None:
        notice = read_end_notice(msg.data)
        if notice is not None:
            self.end = notice

    def tick(self) -> None:
        # Only data rows mean the run has started: fault events arrive before step 0.
        if self.rows > 0:
            return
        # DDS matching, not the ROS graph cache (which can miss entries under load).
        waiting = [f"{t} (no publisher)" for t, sub in self.data_subs.items()
                   if sub.get_publisher_count() < 1]
        self.announcer.tick(False, waiting)

    def close(self, end: Mapping[str, str]) -> None:
        """Record why the run ended (:data:`END_RECORD`), then close the bag."""
        self.writer.add_metadata(END_RECORD, {
            **end, "sim_time_s": f"{self.sim_ns / 1e9:g}", "messages": str(self.count)})
        self.writer.close()


def main(argv: list[str] | None = None) -> int:
    """Record until the end notice, a stop signal or a full disk; the exit status says which.

    rclpy's own SIGINT handler would shut the context down before the queue is drained, so the
    recorder handles SIGINT/SIGTERM itself: stop taking new work, drain, close the file.
    """
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    orphan = OrphanCleanup()
    rclpy.init(args=argv if argv is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    node: RecorderNode | None = None
    executor = EventsExecutor()
    try:
        node = RecorderNode()
        executor.add_node(node)
        go_realtime(node, node.realtime)
        housekeeping = Housekeeping()  # not per message: 11 of them come per step
        while not stop and node.end is None and node.full is None:
            executor.spin_once(timeout_sec=0.05)
            if housekeeping.due():
                if not rclpy.ok():
                    break
                node.tick()
    except ExternalShutdownException:
        pass
    except BagFullError as exc:  # before the file could even be opened with its reserve
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return EXIT_DISK_FULL
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return EXIT_SETUP
    finally:
        if node is not None:
            _drain(node, executor, expect_notice=not orphan.orphaned())
            node.close(_end_record(node, stop, orphan))
            # The peak after the close, which builds the summary (benchmarks/bench_flat.py).
            print(f"recorder: wrote {node.count} messages, peak RSS {_peak_rss_mib():.1f} MiB",
                  file=sys.stderr, flush=True)
        release(node, executor)
        orphan.clean()
    if node is not None and node.full is not None:
        print(f"error: {node.full}", file=sys.stderr, flush=True)
        return EXIT_DISK_FULL
    return 0


def _peak_rss_mib() -> float:
    """This process's peak resident memory (``VmHWM``, as ``/proc`` samplers see it)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


def _end_record(node: RecorderNode, stop: list[int], orphan: OrphanCleanup) -> dict[str, str]:
    """Why the run ended, as far as the recorder knows."""
    if node.full is not None:
        return {"reason": "disk-full", "node": "recorder", "detail": str(node.full)}
    if node.end is not None:
        return node.end
    how = signal.Signals(stop[0]).name if stop else "the ROS context's shutdown"
    if orphan.orphaned():
        return {"reason": "bringup-died", "node": "bringup",
                "detail": f"the bringup ended without an end notice; the recorder stopped on "
                          f"{how} (its parent-death signal)"}
    reason = "interrupted" if stop and stop[0] == signal.SIGINT else "terminated"
    return {"reason": reason, "node": "recorder",
            "detail": f"stopped by {how} without an end notice from the bringup"}


def _drain(node: RecorderNode, executor: EventsExecutor, expect_notice: bool = True) -> None:
    """Take what is still queued after the stop (the context may be shut down already), until
    :func:`drain_over`; on a full disk there is nothing to drain to.  A finished run's bag that
    still lacks rows then is said so on stderr."""
    if not node.context.ok() or node.full is not None:
        return
    start = quiet_since = time.monotonic()
    while not drain_over((now := time.monotonic()) - start, now - quiet_since, node.end,
                         node.expected_rows - node.rows, expect_notice):
        before = node.count
        executor.spin_once(timeout_sec=0.02)
        if node.count != before:
            quiet_since = time.monotonic()
    missing = node.expected_rows - node.rows
    if _finished(node.end) and missing > 0:
        print(f"recorder: warning: the run finished but {missing} of its {node.expected_rows} "
              f"data rows never came (drained for {time.monotonic() - start:.1f} s)",
              file=sys.stderr, flush=True)


def _finished(end: Mapping[str, str] | None) -> bool:
    return end is not None and end.get("reason") == "finished"


def drain_over(elapsed_s: float, quiet_s: float, end: Mapping[str, str] | None,
               missing_rows: int, expect_notice: bool = True) -> bool:
    """Whether the drain after a stop is over.

    Parameters
    ----------
    elapsed_s, quiet_s : float
        Time since the drain began, and since the last message came (s).
    end : mapping or None
        The bringup's end notice, ``None`` until it came.
    missing_rows : int
        Data rows a finished run has yet to deliver (one per step and data topic).
    expect_notice : bool
        Whether a notice may still come (else the bringup is gone); it is awaited for
        :data:`NOTICE_WAIT_S`.

    Returns
    -------
    bool
        After a finished run with every row in: :data:`FINISHED_QUIET_S` of quiet (the final
        reports, already acknowledged, are in the executor's queue).  With rows missing: up to
        :data:`LATE_MAX_S`, ending after :data:`LATE_QUIET_S` of quiet.  Otherwise
        :data:`DRAIN_QUIET_S` of quiet, and :data:`DRAIN_MAX_S` at the latest.
    """
    finished = _finished(end)
    if finished and missing_rows > 0:
        return elapsed_s >= LATE_MAX_S or quiet_s >= LATE_QUIET_S
    if elapsed_s >= DRAIN_MAX_S:
        return True
    noticed = end is not None or not expect_notice or elapsed_s >= NOTICE_WAIT_S
    return noticed and quiet_s >= (FINISHED_QUIET_S if finished else DRAIN_QUIET_S)


if __name__ == "__main__":
    exit_now(main())
