"""ROS plumbing shared by the graph's nodes: parameters, start barrier, lockstep input, health.

A gra-sil node is a thin class over its package's runtime (the same object the monolithic loop
uses).  This base gives it what every node needs and nothing more:

* declared, validated parameters (scenario file, rate, duration, clock mode, pacing);
* publishers and subscriptions of the data topics it owns, from the contract's wiring table;
* a :class:`~gra_contract.lockstep.StepSync` that hands complete steps to ``on_step``;
* the start barrier: a node announces itself on ``/gra/ready`` once every topic it publishes
  has all its subscribers matched, and the plant starts step 0 only when everyone has;
* ``/diagnostics`` with compute-time percentiles, overruns, lost and repeated steps, sent at
  least every :data:`HEARTBEAT_S` once the run is under way, so that the bringup tells a hung
  node (silent) from one waiting for its inputs;
* a fast ``spin_once`` main loop (DESIGN.md appendix: the events executor busy-loops, the
  multi-threaded executor is slow) with clean shutdown on SIGINT/SIGTERM: an exception raised
  because the shutdown began (a publish after it) is part of stopping, not a failure.

It also holds what the bringup, the nodes and the recorder share about how a run ends:

* the end notice on :data:`END_TOPIC` (latched): the bringup says why the run ended, the
  recorder writes it into the bag and closes it (:func:`end_notice`, :func:`read_end_notice`);
* the exit statuses of the processes (:data:`EXIT_FAILED`, :data:`EXIT_SETUP`,
  :data:`EXIT_DISK_FULL`);
* a node whose bringup died removes the run's stale shared-memory files on its way out
  (:class:`gra_ros.shm.OrphanCleanup`).
"""

from __future__ import annotations

import faulthandler
import json
import math
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import NoReturn

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, String

from gra_contract.cdr import CdrError, RowCodec, parse_header, split_time
from gra_contract.lockstep import CLOCK_MODES, StepSync
from gra_contract.scenario import Scenario, load_scenario
from gra_contract.timing import ComputeStats
from gra_contract.topics import (
    CONSUMERS,
    DIAGNOSTICS_TOPIC,
    END_REASONS,
    READY_TOPIC,
    Topic,
    consumed_by,
    published_by,
)
from gra_design.bundle import load_models
from gra_design.statespace import StateSpaceModel
from gra_ros.client import release
from gra_ros.messages import DATA_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, check_fields
from gra_ros.realtime import RealtimeSettings, apply_realtime, parse_cpus, quiet_gc
from gra_ros.shm import OrphanCleanup

#: Seconds between repeated ready announcements while a node waits for the run to start.
ANNOUNCE_PERIOD = 0.25
#: Once the run is under way a node reports on ``/diagnostics`` at least this often (wall
#: seconds), whether or not a step came: a node silent for much longer is stuck.
HEARTBEAT_S = 0.5

#: Wall seconds between a node's housekeeping checks (context alive, ready announcements, the
#: heartbeat) in its spin loop.  Not after every callback: in lockstep a node wakes several times
#: per step, and ``rclpy.ok()`` with the checks cost more than some of the steps' mathematics.
HOUSEKEEPING_S = 0.02

#: How long a node at its last step waits for its data to be acknowledged (s).
FINISH_WAIT_S = 5.0

#: Exit status of a process that failed during the run (its traceback is in its log).
EXIT_FAILED = 1
#: Exit status of a process that could not start (bad parameter, scenario or file).
EXIT_SETUP = 2
#: Exit status of the recorder when the bag's file system is full (the bag is closed).
EXIT_DISK_FULL = 3


class Housekeeping:
    """Says when a spin loop's housekeeping is due: at most every :data:`HOUSEKEEPING_S`."""

    def __init__(self) -> None:
        self._last = -math.inf

    def due(self) -> bool:
        """True, and the clock restarted, once :data:`HOUSEKEEPING_S` has passed."""
        now = time.monotonic()
        if now - self._last < HOUSEKEEPING_S:
            return False
        self._last = now
        return True


class NodeSetupError(Exception):
    """A node cannot start (bad parameter, bad scenario); printed as one line, exit status 2."""


def param_descriptor(
    text: str, lo: float | None = None, hi: float | None = None
) -> ParameterDescriptor:
    """A read-only parameter descriptor, with a floating-point range when bounds are given."""
    desc = ParameterDescriptor(description=text, read_only=True)
    if lo is not None and hi is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return desc


def declare_realtime(node: Node) -> RealtimeSettings:
    """Declare and read the scheduling parameters every gra-sil process takes.

    ``rt_priority`` (SCHED_FIFO priority, 0: leave the scheduler alone), ``cpus`` (affinity,
    ``taskset -c`` form, empty: any) and ``lock_memory``; see :mod:`gra_ros.realtime`.

    Raises
    ------
    gra_ros.realtime.RealtimeError
        If a value is out of range (a ``ValueError``: the node exits with a setup error).
    """
    node.declare_parameter("rt_priority", 0, ParameterDescriptor(
        description="SCHED_FIFO priority of every thread (0: normal scheduling)", read_only=True))
    node.declare_parameter("cpus", "", param_descriptor("CPU affinity, e.g. 0,2-3 (empty: any)"))
    node.declare_parameter("lock_memory", False, param_descriptor("mlockall the touched pages"))
    return RealtimeSettings(
        priority=int(node.get_parameter("rt_priority").value),
        cpus=parse_cpus(node.get_parameter("cpus").value),
        lock_memory=bool(node.get_parameter("lock_memory").value),
    )


def go_realtime(node: Node, settings: RealtimeSettings) -> None:
    """Once the process is built: apply ``settings`` to all its threads (each refusal logged
    once) and keep the garbage collector off the hot path (:func:`gra_ros.realtime.quiet_gc`)."""
    for note in apply_realtime(settings):
        node.get_logger().warning(note)
    quiet_gc()


class ReadyAnnouncer:
    """One participant's part in the start barrier: announce itself on ``/gra/ready``.

    The announcement is repeated every :data:`ANNOUNCE_PERIOD` s until the run is under way: a
    single transient-local sample, delivered when a late reader matches, was sometimes never
    handed to the callback by the event-driven executor, while a live sample is.  While the
    participant's own endpoints are not matched yet, it says what it waits for every 5 s, so a
    stuck start explains itself in the log.
    """

    def __init__(self, node: Node, name: str) -> None:
        self.name = name
        self._pub = node.create_publisher(String, READY_TOPIC, LATCHED_QOS)
        self._logger = node.get_logger()
        self._last_announce = -math.inf
        self._last_wait_log = time.monotonic()

    def tick(self, started: bool, waiting: list[str]) -> None:
        """Announce (at most every period) unless ``started``; ``waiting`` blocks it."""
        now = time.monotonic()
        if started or now - self._last_announce < ANNOUNCE_PERIOD:
            return
        if waiting:
            self.log_waiting(waiting)
            return
        self._last_announce = now
        self._pub.publish(String(data=self.name))

    def log_waiting(self, what: list[str]) -> None:
        """Log what the barrier still waits for, at most every 5 s."""
        now = time.monotonic()
        if what and now - self._last_wait_log > 5.0:
            self._last_wait_log = now
            self._logger.warning("waiting for: " + "; ".join(what))


class GraNode(Node):
    """Base class of the plant, faults, observer and controller nodes.

    Parameters
    ----------
    role : str
        One of the contract's ``NODES``; selects the topics from the wiring table.
    offsets : mapping of str to int
        For each consumed topic key, the offset of the row it contributes to a step (see
        :class:`~gra_contract.lockstep.StepSync`).
    """

    def __init__(self, role: str, offsets: Mapping[str, int]) -> None:
        # No use_sim_time: its /clock subscription would wake every node once more per step
        # for nothing; a node knows the simulated time of the step it is computing.
        super().__init__(f"gra_{role}", start_parameter_services=False, enable_rosout=False)
        self.role = role
        self.scenario = self._read_parameters()
        self.stats = ComputeStats()
        self.sync = StepSync(dict(offsets))
        self.finished = False
        #: The last step is done and :meth:`finish` has begun (``finished`` once it is over).
        self.finishing = False
        #: Whether :meth:`finish` leaves its waits to a container (:func:`run_nodes`).
        self.defer_finish = False
        self.steps_done = 0
        #: Simulated time of the latest step computed (stamps diagnostics and events).
        self.sim_time = 0.0
        self.extra_status: dict[str, str] = {}
        #: Whether ``on_step`` is the step, timed and counted here.  The plant's realtime steps
        #: run on its timer instead, which times and counts them itself: a deflection that comes
        #: after its deadline is not a step (the plant held the previous one), and the last one
        #: may come after the last step.
        self.steps_on_input = True
        self._wall_start = time.perf_counter()
        self._last_report = -math.inf
        self.pubs: dict[Topic, rclpy.publisher.Publisher] = {
            topic: self.create_publisher(Float64MultiArray, topic.name, DATA_QOS)
            for topic in published_by(role)
        }
        # Rows travel as CDR bytes (gra_contract.cdr): no rclpy message objects on the hot path.
        self._codecs: dict[tuple[str, ...], RowCodec] = {}
        self._in_codecs: dict[Topic, RowCodec] = {}
        self.subs = {
            topic: self.create_subscription(
                Float64MultiArray, topic.name, self._make_callback(topic), DATA_QOS, raw=True
            )
            for topic in consumed_by(role)
        }
        self.announcer = ReadyAnnouncer(self, role)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)

    def lock_parameters(self) -> None:
        """Refuse every later parameter change (called once the node is fully constructed, since
        the callback also sees declarations)."""
        self.add_on_set_parameters_callback(self._refuse_changes)

    # -- parameters ---------------------------------------------------------------------------
    def _read_parameters(self) -> Scenario:
        self.declare_parameter("scenario", "normal", param_descriptor("scenario YAML path or name"))
        self.declare_parameter(
            "rate", 0.0, param_descriptor("step rate Hz (0: scenario's)", 0.0, 5000.0)
        )
        self.declare_parameter(
            "duration", 0.0, param_descriptor("simulated seconds (0: scenario's)", 0.0, 36000.0)
        )
        self.declare_parameter("clock", "lockstep", param_descriptor("lockstep | realtime"))
        self.declare_parameter(
            "speed", 0.0, param_descriptor("lockstep pacing, x real time (0: unpaced)", 0.0, 1000.0)
        )
        self.declare_parameter("record", True, param_descriptor("a recorder takes part in the run"))
        self.declare_parameter(
            "models", "", param_descriptor("the run's models .npz, written by the bringup")
        )
        self.models_file: str = self.get_parameter("models").value
        self.realtime = declare_realtime(self)
        clock = self.get_parameter("clock").value
        if clock not in CLOCK_MODES:
            raise NodeSetupError(
                f"parameter clock: must be one of {list(CLOCK_MODES)}, got {clock!r}"
            )
        self.clock_mode: str = clock
        self.speed: float = float(self.get_parameter("speed").value)
        self.record: bool = bool(self.get_parameter("record").value)
        rate = float(self.get_parameter("rate").value) or None
        duration = float(self.get_parameter("duration").value) or None
        return load_scenario(self.get_parameter("scenario").value).with_overrides(
            rate=rate, duration=duration
        )

    def run_models(self) -> tuple[StateSpaceModel, StateSpaceModel]:
        """The run's nominal and plant models from the ``models`` file.

        Raises
        ------
        NodeSetupError
            If the parameter is empty: only the bringup (``gra-sil run`` or ``gra-sil node``)
            builds the aircraft, so every node designs on the very same matrices.
        """
        if not self.models_file:
            raise NodeSetupError(
                "parameter models: empty; start the node through `gra-sil run` or `gra-sil node`, "
                "which build the run's models file, or write one with `gra-sil node "
                f"{self.role} --scenario S --write-models FILE` and pass -p models:=FILE")
        return load_models(self.models_file, self.scenario)

    def _refuse_changes(self, params: list[Parameter]) -> SetParametersResult:
        names = ", ".join(p.name for p in params)
        return SetParametersResult(
            successful=False, reason=f"parameters are fixed for the run ({names}); restart the node"
        )

    # -- data ---------------------------------------------------------------------------------
    def _make_callback(self, topic: Topic) -> Callable[[bytes], None]:
        def callback(raw: bytes) -> None:
            codec = self._in_codecs.get(topic)
            if codec is None:
                # The first row fixes the layout (the state topics' come from the model).
                codec = self._in_codecs[topic] = RowCodec(parse_header(raw).fields)
            try:
                row = codec.decode(raw)
            except CdrError as exc:
                raise RuntimeError(f"{topic.name}: {exc} (the layout changed mid-run)") from None
            for step, rows in self.sync.offer(topic.key, row):
                self.sim_time = step * self.scenario.dt
                start = time.perf_counter()
                try:
                    self.on_step(step, rows)
                except Exception:
                    if not self.context.ok():  # a signal stopped the run mid-step
                        return
                    raise
                if self.steps_on_input:
                    self.stats.add(time.perf_counter() - start, budget=self.scenario.dt)
                    self.step_done(step)

        return callback

    def step_done(self, step: int) -> None:
        """Count step ``step`` as done: a report every simulated second, and the finish after
        the last step."""
        self.steps_done += 1
        if self.steps_done % max(1, int(round(self.scenario.rate))) == 0:
            self.publish_diagnostics()
        if step + 1 >= self.scenario.n_steps:
            self.finish()

    def on_step(self, step: int, rows: dict[str, np.ndarray]) -> None:
        """Compute and publish step ``step`` from its complete inputs (override)."""
        raise NotImplementedError

    def publish(self, topic: Topic, row: np.ndarray, fields: tuple[str, ...]) -> None:
        """Publish one contract row with its self-describing field labels."""
        codec = self._codecs.get(fields)
        if codec is None:
            codec = self._codecs[fields] = RowCodec(check_fields(fields))
        self.pubs[topic].publish(codec.encode(row))

    # -- start barrier ------------------------------------------------------------------------
    def expected_subscribers(self, topic: Topic) -> int:
        return len(CONSUMERS.get(topic, ())) + (1 if self.record else 0)

    def unmatched(self) -> list[str]:
        """Endpoints still waiting for their peers, by DDS matching (not the ROS graph cache,
        which can lag or miss entries under load)."""
        waiting = [
            f"{topic.name} ({pub.get_subscription_count()}/{self.expected_subscribers(topic)} "
            "subscribers)"
            for topic, pub in self.pubs.items()
            if pub.get_subscription_count() < self.expected_subscribers(topic)
        ]
        waiting += [f"{t.name} (no publisher)" for t, sub in self.subs.items()
                    if sub.get_publisher_count() < 1]
        return waiting

    def matched(self) -> bool:
        """True once every publisher has all its subscribers and every input a publisher."""
        return not self.unmatched()

    def log_waiting(self, what: list[str]) -> None:
        """Say what the start barrier still waits for (at most every 5 s)."""
        self.announcer.log_waiting(what)

    @property
    def under_way(self) -> bool:
        """Whether the first input row has come (the run has started for this node)."""
        return self.sync.next_step > 0 or self.sync.pending > 0

    def tick(self) -> None:
        """Called between spins: announce readiness once matched, until the first input
        arrives (see :class:`ReadyAnnouncer`); nodes may extend."""
        started = self.under_way
        self.announcer.tick(started, [] if started else self.unmatched())

    def keep_alive(self) -> None:
        """Called between spins: report at least every :data:`HEARTBEAT_S` once the first input
        has come, so the bringup's watchdog sees this node alive while it waits for a step.

        Not before: the bringup takes the plant's first report as the sign that the run began.
        """
        if self.finished or not self.under_way:
            return
        if time.monotonic() - self._last_report >= HEARTBEAT_S:
            self.publish_diagnostics()

    # -- health -------------------------------------------------------------------------------
    def status(self) -> dict[str, str]:
        """Node-specific health values for ``/diagnostics`` (override; asked only when a report
        is due, not at every step)."""
        return {}

    def publish_diagnostics(self, final: bool = False) -> None:
        """Publish this node's health: compute time p50/p99, overruns, lost/repeated steps."""
        lost, repeated = self.sync.lost, self.sync.repeated
        level = DiagnosticStatus.ERROR if (lost or repeated) else DiagnosticStatus.OK
        values = {
            "step": str(self.steps_done), "final": str(final).lower(),
            **self.stats.summary_ms("compute"),
            "overruns": str(self.stats.overruns), "lost_steps": str(lost),
            "repeated_steps": str(repeated), "skipped_steps": str(self.sync.skipped),
            "wall_s": f"{time.perf_counter() - self._wall_start:.3f}",
            **self.extra_status,
            **self.status(),
        }
        status = DiagnosticStatus(
            level=level, name=f"gra/{self.role}", hardware_id="gra-sil",
            message="finished" if final else "running",
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = sim_stamp(self.sim_time)
        self.diag_pub.publish(msg)
        self._last_report = time.monotonic()

    def finish(self) -> None:
        """Last step done: wait until every subscriber has all the data, then send the final
        health report (saying whether they did), and wait until it is delivered too.

        A final report therefore means this node's data are with the recorder: the bringup relies
        on that when a node is slow to exit after it.  Before the wait, a report saying
        ``finishing``: the bringup's hang watchdog leaves the node alone while it waits (it
        reports nothing then, and the waits have their own limits).  In a container
        (:attr:`defer_finish`, :func:`run_nodes`) the waits are left to the container, which
        waits for all its nodes at once: one node waiting here would stop the others' steps.
        """
        if self.finishing:
            return
        self.finishing = True
        self.get_logger().info(f"last step done ({self.steps_done} steps): finishing")
        self.extra_status["finishing"] = "true"
        self.publish_diagnostics()
        if not self.defer_finish:
            finish_together([self])


def finish_together(nodes: Sequence[GraNode]) -> None:
    """The waits of :meth:`GraNode.finish` for ``nodes`` together: their data acknowledged by
    every subscriber, their final reports sent and acknowledged; each node ``finished``."""
    acked = wait_all_acked([pub for node in nodes for pub in node.pubs.values()], FINISH_WAIT_S)
    for node in nodes:
        node.extra_status["data_acked"] = str(acked).lower()
        node.publish_diagnostics(final=True)
    wait_all_acked([node.diag_pub for node in nodes], FINISH_WAIT_S)
    for node in nodes:
        node.finished = True


def wait_all_acked(pubs: Iterable[rclpy.publisher.Publisher], timeout_s: float) -> bool:
    """Wait until every publisher's samples are acknowledged by all its readers; False after
    ``timeout_s``.

    The publishers are polled together: each writer's readers acknowledge on that writer's own
    heartbeat, so waiting on them one after the other (``wait_for_all_acked`` in turn) adds up
    their periods, 0.3-0.4 s at the end of every run for the plant's five writers.
    """
    deadline = time.monotonic() + timeout_s
    no_wait = rclpy.duration.Duration(seconds=0)
    pending = list(pubs)
    while True:
        pending = [pub for pub in pending if not pub.wait_for_all_acked(no_wait)]
        if not pending:
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)


def sim_stamp(t: float) -> Time:
    """A ``builtin_interfaces/Time`` for simulated time ``t`` s (t >= 0)."""
    sec, nanosec = split_time(t)
    return Time(sec=sec, nanosec=nanosec)


def run_node(factory: Callable[[], GraNode], argv: list[str] | None = None) -> int:
    """The ``main()`` of every node: :func:`run_nodes` with one node."""
    return run_nodes([factory], argv)


def run_nodes(factories: Sequence[Callable[[], GraNode]], argv: list[str] | None = None) -> int:
    """Init, build the nodes, spin them in one executor until all finished or signalled, shut
    down.

    With several factories the process is a container: the nodes are still separate rclpy nodes
    exchanging their topics over DDS (Fast DDS delivers between participants of one process
    without a transport), on one events executor.  Their last waits are taken together
    (:func:`finish_together`).

    Returns the process exit status: 0 when finished or stopped by SIGINT/SIGTERM,
    :data:`EXIT_SETUP` for a setup error (bad parameter or scenario, printed as one line),
    :data:`EXIT_FAILED` for a failure during the run (its traceback goes to the log).  An
    exception raised once a signal has begun the shutdown (a callback publishing on the dead
    context) belongs to the stop and is not reported.
    """
    # `kill -USR1 <pid>` writes every thread's Python traceback to the node's log: the bringup
    # does it before stopping a node that does not exit after its final report, or hangs.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    orphan = OrphanCleanup()
    rclpy.init(args=argv if argv is not None else sys.argv)
    nodes: list[GraNode] = []
    executor: EventsExecutor | None = None
    try:
        try:
            for factory in factories:
                nodes.append(factory())
        except (NodeSetupError, ValueError, rclpy.exceptions.ParameterException) as exc:
            print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
            return EXIT_SETUP
        executor = EventsExecutor()
        for node in nodes:
            # rclpy finds each log call's caller with inspect, which on a process's first call
            # indexes every loaded module's file: 17-40 ms, measured; paid here and not at a
            # step (the finish's log stalled the realtime chain's last periods).
            node.get_logger().info("built: waiting at the start barrier")
            node.lock_parameters()
            node.defer_finish = len(nodes) > 1
            executor.add_node(node)
        go_realtime(nodes[0], nodes[0].realtime)  # after the executor: its threads are set too
        _spin(nodes, executor)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except Exception:  # noqa: BLE001 - report any failure with its traceback, then exit 1
        if not rclpy.ok():
            return 0
        traceback.print_exc()
        return EXIT_FAILED
    finally:
        release(nodes, executor)
        orphan.clean()


def _spin(nodes: Sequence[GraNode], executor: EventsExecutor) -> None:
    """Spin until every node has finished, with the housekeeping between spins."""
    housekeeping = Housekeeping()
    while not all(node.finished for node in nodes):
        executor.spin_once(timeout_sec=0.05)
        if len(nodes) > 1 and all(node.finishing for node in nodes):
            finish_together(nodes)
        if housekeeping.due():
            if not rclpy.ok():
                return
            for node in nodes:
                node.tick()
                node.keep_alive()


def exit_now(status: int) -> NoReturn:
    """End the process with ``status`` once its node is released (:func:`run_node` returned):
    flush the log, then skip the interpreter's teardown.

    Everything that matters is done by then (the DDS participant is gone, the bag closed); what
    is left is unloading modules and the middleware's static objects, which took 0.3 s of every
    node's exit, and the bringup waits for the nodes before it closes the bag.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


# -- how a run ends ---------------------------------------------------------------------------
def end_notice(reason: str, node: str, detail: str) -> String:
    """The :data:`END_TOPIC` message saying why the run ended.

    Parameters
    ----------
    reason : str
        One of :data:`END_REASONS`.
    node : str
        The process the end is due to (``bringup`` for a signal to the bringup).
    detail : str
        One line for the user.

    Raises
    ------
    ValueError
        If ``reason`` is not one of :data:`END_REASONS`.
    """
    if reason not in END_REASONS:
        raise ValueError(f"end reason {reason!r} is not one of {list(END_REASONS)}")
    return String(data=json.dumps({"reason": reason, "node": node, "detail": detail}))


def read_end_notice(text: str) -> dict[str, str] | None:
    """The ``reason``/``node``/``detail`` map of an :data:`END_TOPIC` message; ``None`` when
    the text is not such a notice (a stray publisher)."""
    try:
        data = json.loads(text)
    except ValueError:
        return None
    if not isinstance(data, dict) or data.get("reason") not in END_REASONS:
        return None
    return {key: str(data.get(key, "")) for key in ("reason", "node", "detail")}
