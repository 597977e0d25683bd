"""Run the node processes of one graph and watch over them until the bag is closed.

:func:`gra_sil.bringup.run_graph` decides what to run (a :class:`GraphPlan`) and hands it to a
:class:`Supervisor`, which goes through its phases in order:

1. :meth:`~Supervisor.start`: spawn the recorder and the nodes (not the external ones, which run
   elsewhere: :mod:`gra_sil.external`), write ``run.json``; the plant waits at its start barrier;
2. :meth:`~Supervisor.inject`: when the fault service is up, send the scenario's faults through
   it (the same service a person would use), so the bag records them as events;
3. :meth:`~Supervisor.await_start`: announce ``bringup`` on the ready topic until the plant
   reports; it starts step 0 once every node and the recorder have matched all their topics;
4. :meth:`~Supervisor.monitor`: show progress from ``/diagnostics`` until every node has
   finished; a node that dies, fails or hangs (silent for :data:`HANG_S`,
   :class:`HangWatchdog`), or a lockstep chain that stalls while every node reports
   (:class:`~gra_sil.endings.StallWatchdog`), ends the run naming the node; one that does not
   exit after its final report is stopped (:class:`ExitWatchdog`);
5. :meth:`~Supervisor.stop`: stop what still runs, the nodes before the recorder (so nothing is
   in flight when the bag closes), tell the recorder why the run ended (the end notice on
   :data:`~gra_ros.node.END_TOPIC`, which it records as ``gra_sil.end``) and wait until it has
   closed the file;
6. :meth:`~Supervisor.collect`: the :class:`RunReport`, with a warning for every node whose
   last samples were not acknowledged.

How a run ends (:class:`RunEnd`): every node finished (the only ending that returns); SIGINT
(Ctrl-C) or SIGTERM to the bringup at any moment of the phases (:class:`StopSignals`; during the
stop itself a signal is noted, and the stop goes on); a node killed, failing (exit status not
0) or hung; the disk full (the recorder closes the bag in its reserve and exits with
:data:`~gra_ros.node.EXIT_DISK_FULL`).  Each stops the run within about a second of the cause
(a hang: :data:`HANG_S` after the node's last report) and raises :class:`GraphError` with one
line naming the node, the cause and the state of the bag.  If the bringup itself is killed,
the parent-death signal stops every process: the nodes exit, the recorder closes the bag
(``bringup-died``).  Whatever happens, every process is stopped when :meth:`~Supervisor.run`
returns or raises, and the Fast DDS shared-memory files the run's dead participants left are
removed (:func:`gra_ros.shm.clean_stale_shm`): once the processes are gone, and again once the
bringup's own participant is (its context's shutdown).
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gra_analysis.progress import Progress
from gra_contract.diagnostics import diagnostic_values
from gra_contract.scenario import FaultEvent, Scenario
from gra_contract.topics import DIAGNOSTICS_TOPIC, END_TOPIC, INJECT_SERVICE, NODES
from gra_ros.client import RosClient
from gra_ros.messages import DIAGNOSTICS_QOS, LATCHED_QOS
from gra_ros.node import EXIT_DISK_FULL, ReadyAnnouncer, end_notice
from gra_ros.shm import clean_stale_shm, process_start_time
from gra_sil.early import CONTAINER
from gra_sil.endings import (
    EXIT_GRACE_S,
    HANG_S,
    KILL_WAIT_S,
    RECORDER,
    ExitWatchdog,
    GraphError,
    HangWatchdog,
    Interrupted,
    RunEnd,
    StallWatchdog,
    StopSignals,
    bag_state,
    describe_exit,
    exit_end,
    find_hang,
    reap,
    signal_end,
    stop_processes,
)
from gra_sil.external import ExternalNodes
from gra_sil.processes import NodeProcess

__all__ = [
    "CONTAINER", "EXIT_GRACE_S", "HANG_S", "RECORDER", "ExitWatchdog", "GraphError", "GraphPlan",
    "HangWatchdog", "NodeProcess", "RunEnd", "RunReport", "StopSignals", "Supervisor",
    "describe_exit", "stop_processes",
]

#: Nodes still running this long after SIGTERM get SIGKILL.
NODE_STOP_S = 1.0
#: The recorder has this long to drain and close the bag after the end notice (it takes a
#: fraction of a second; a large bag's ``fsync`` may take longer) before it is signalled.
RECORDER_CLOSE_S = 10.0
#: How long a recorder still starting has to match the end notice before it gets SIGTERM.
NOTICE_MATCH_S = 0.5
#: When a signal came after every node had finished.
_DRAIN = "during the final drain, after every node had finished"


@dataclass
class RunReport:
    """What happened: where the bag is, how fast it went, what each node reported."""

    bag: Path
    domain_id: int
    scenario: Scenario
    wall_time: float
    diagnostics: dict[str, dict[str, str]]
    fault_responses: list[tuple[str, bool, str]]
    log_dir: Path
    warnings: list[str] = field(default_factory=list)
    end: RunEnd | None = None

    @property
    def steps_per_second(self) -> float:
        return self.scenario.n_steps / self.wall_time if self.wall_time > 0 else math.nan


@dataclass(frozen=True)
class GraphPlan:
    """What one run starts, decided before anything is started.

    ``commands`` maps every process to start (the recorder and each of the contract's
    ``NODES`` but the ``external`` ones, which run elsewhere) to its command line, in start
    order; ``faults`` are injected before step 0 through the inject service, unless the run
    has none (``inject_service`` false: the fault node applies the scenario's faults itself).
    A lockstep run in which no step comes for ``stall_s`` while every node reports has stalled
    (``math.inf``: not watched, as in realtime).
    """

    scenario: Scenario
    commands: Mapping[str, list[str]]
    env: Mapping[str, str]
    bag: Path
    log_dir: Path
    faults: tuple[FaultEvent, ...] = ()
    timeout: float = 600.0
    external: tuple[str, ...] = ()
    inject_service: bool = True
    stall_s: float = math.inf
    #: The nodes that the :data:`CONTAINER` process holds (``--compose``); none by default.
    composed: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        missing = [n for n in (RECORDER, *NODES) if n not in self.commands
                   and n not in self.external and n not in self.composed]
        if missing:
            raise ValueError(f"commands: no command line for {missing}")
        if self.faults and not self.inject_service:
            raise ValueError("faults: injected through the service, but the run has none")
        if not self.timeout > 0:
            raise ValueError(f"timeout: must be > 0 s, got {self.timeout!r}")


class Supervisor:
    """One run of a :class:`GraphPlan` on the participant ``ros``; see the module docstring.

    Parameters
    ----------
    plan : GraphPlan
    ros : RosClient
        The bringup's own participant, on the run's domain.
    progress : Progress, optional
        Where progress goes; default none.
    """

    #: Decorator for the bringup's entry point (:meth:`StopSignals.guard`).
    guard = staticmethod(StopSignals.guard)

    def __init__(self, plan: GraphPlan, ros: RosClient,
                 progress: Progress | None = None) -> None:
        self.plan = plan
        self.ros = ros
        self.progress = progress if progress is not None else Progress(None, "", enabled=False)
        self.procs: dict[str, NodeProcess] = {}
        #: The latest ``/diagnostics`` values of each node (``gra/`` prefix removed).
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.fault_responses: list[tuple[str, bool, str]] = []
        #: The nodes started here; the external ones have no process in :attr:`procs`.
        self.local = tuple(n for n in NODES if n not in plan.external)
        self.external = ExternalNodes(plan.external)
        self.watchdog = ExitWatchdog(self.procs, self.local)
        self.hang = HangWatchdog()
        self.stall = StallWatchdog(plan.stall_s, plan.scenario.n_steps)
        self.deadline = math.inf
        self.started_at = math.nan
        self.wall_time = math.nan
        #: Every node has finished (or been stopped by the watchdog).
        self.finished = False
        self.signals = StopSignals()
        self._announcer: ReadyAnnouncer | None = None
        self._end_pub: Any = None
        # Files older than the bringup cannot be the run's.
        self._since = process_start_time(os.getpid()) or time.time()

    def run(self) -> RunReport:
        """All phases in order; every process is stopped on the way out.

        Raises
        ------
        GraphError
            For every ending but the normal one: a node died, failed or hung, the disk is full,
            SIGINT/SIGTERM came, a scenario fault was refused, the run timed out.  One line
            naming the node and the cause; its ``end`` is what the bag records.
        """
        with self.signals:
            try:
                end = self.stop(self._phases())
            finally:
                self.signals.armed = False
                self.close()
                self.progress.close()
        if end.failed:
            raise GraphError(f"{end.line()}; {bag_state(self.plan.bag)}", end)
        return self.collect(end)

    def _phases(self) -> RunEnd:
        """:meth:`start` to :meth:`monitor`, and how they ended."""
        try:
            try:
                self.start()
                self.inject()
                self.await_start()
                self.monitor()
            finally:
                self.signals.armed = False  # from here on a signal must not cut the stop short
        except GraphError as exc:
            if not self.signals.received:
                return exc.end or RunEnd("error", "bringup", str(exc))
            return self._signal_end()
        except Exception:
            if not self.signals.received:
                raise
            return self._signal_end()  # rclpy turned the Interrupted into its own error
        except Interrupted:
            return self._signal_end()
        return RunEnd("finished", "graph", f"all {self.plan.scenario.n_steps} steps done")

    def _signal_end(self) -> RunEnd:
        done = self.procs and all(self._done(n) for n in NODES)
        return signal_end(self.signals.received[0], _DRAIN if done else self._where())

    def start(self) -> None:
        """Spawn the processes, write ``run.json``, subscribe to ``/diagnostics``."""
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String

        plan = self.plan
        # First, so the recorder matches it while it starts: the end notice may come early.
        self._end_pub = self.ros.node.create_publisher(String, END_TOPIC, LATCHED_QOS)
        domain, since = self.ros.domain_id, self._since

        def clean_after_shutdown() -> None:  # None: rclpy calls a plain callback's result too
            clean_stale_shm(domain, since)

        # The bringup's own participant leaves files too when a peer was killed (the peer's
        # reference to its port is never dropped): clean again once it is gone.
        self.ros.context.on_shutdown(clean_after_shutdown)
        with self.signals.deferred():
            for name, cmd in plan.commands.items():
                self.procs[name] = NodeProcess(name, cmd, plan.env,
                                               plan.log_dir / f"{name}.log", fork=True)
            for name in plan.composed:  # watched, signalled and stopped as that one process
                self.procs[name] = self.procs[CONTAINER]
        # Where to find this run's processes (e.g. to inject faults or stop one by hand); by a
        # temporary file and rename, so that a reader never finds it empty or half written.
        run_json = plan.log_dir / "run.json"
        partial = run_json.with_name(".run.json.tmp")
        partial.write_text(json.dumps({
            "domain_id": self.ros.domain_id, "bag": str(plan.bag),
            "pids": {n: p.popen.pid for n, p in self.procs.items()},
            "external": list(plan.external),
        }, indent=2))
        os.replace(partial, run_json)
        self.ros.node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                          self._on_diagnostics, DIAGNOSTICS_QOS)
        self.external.watch(self.ros.node)
        self._announcer = ReadyAnnouncer(self.ros.node, "bringup")
        self.deadline = time.monotonic() + plan.timeout

    def _on_diagnostics(self, msg: Any) -> None:
        now = time.monotonic()
        for status in msg.status:
            name = status.name.removeprefix("gra/")
            values = self.diagnostics[name] = diagnostic_values(status)
            self.hang.report(name, now)
            if values.get("step", "").isdigit():
                self.stall.report(name, int(values["step"]), now)

    def inject(self) -> None:
        """Once the fault node offers its service, send it the plan's faults.

        Raises
        ------
        GraphError
            If a fault is refused or not answered.
        """
        from gra_interfaces.srv import InjectFault

        if not self.plan.inject_service:
            return
        # Seen on the graph first, while watching the processes; the call then waits until
        # this client has matched the server, and lets the server's side match too.
        self._spin_until(lambda: self.ros.node.count_services(INJECT_SERVICE) > 0,
                         "the fault service" + (" (the external faults node must run without "
                         "--no-inject-service)" if "faults" in self.plan.external else ""))
        for event in self.plan.faults:
            label = f"{event.surface}/{event.kind}"
            req = InjectFault.Request(
                surface=event.surface, kind=event.kind, value=float(event.value),
                amplitude=float(event.amplitude), frequency=float(event.frequency),
                start_time=float(event.start_time),
            )
            # Before step 0 a repeated request schedules the same fault again (harmless), so
            # an unanswered one is resent rather than waited on forever.
            try:
                resp = self.ros.call(InjectFault, INJECT_SERVICE, req, 5.0, attempts=3)
            except TimeoutError as exc:
                self._check_procs()  # a node that died meanwhile is the better explanation
                raise self._error("faults", f"scenario fault {label}: {exc}") from None
            self.fault_responses.append((label, resp.success, resp.message))
            if not resp.success:
                raise self._error("faults", f"scenario fault {label} refused: {resp.message}")

    def await_start(self) -> None:
        """Announce ``bringup`` on the ready topic until the plant reports: step 0 is near."""
        self.started_at = time.monotonic()
        while "plant" not in self.diagnostics and not self.finished:
            self._announcer.tick(False, [])
            self._watch()
        self.hang.arm(time.monotonic())
        self.stall.arm(time.monotonic())

    def monitor(self) -> None:
        """Watch processes, diagnostics and progress until every node has finished."""
        while not self.finished:
            self._watch()
        self.wall_time = time.monotonic() - self.started_at

    def stop(self, end: RunEnd) -> RunEnd:
        """Stop what still runs, then have the recorder close the bag; the run's end.

        After a failure the nodes are stopped first (a hung one after its tracebacks are
        dumped), so that nothing is in flight when the recorder drains; after a normal end the
        final reports still in flight are collected.  The recorder then gets the end notice.
        The end returned is ``end``, unless a signal came while the recorder closed a finished
        run, or the recorder itself failed.
        """
        nodes = [self.procs[n] for n in NODES if n in self.procs]
        if end.failed:
            self._signal_nodes(end)
            # NODE_STOP_S from the SIGTERM, while the recorder closes the bag, not after it: a
            # process killed while it held its shared-memory port's lock holds up the sends to
            # that port (a timed lock in Fast DDS's SHM transport, seen with gdb) in the
            # recorder and in a node alike, about 1 s each; one after the other, 2.2 s
            reap_by = time.monotonic() + NODE_STOP_S
        else:
            self.ros.spin_until(lambda: all(self.diagnostics.get(n, {}).get("final") == "true"
                                            for n in NODES), 1.0)
            reap_by = math.inf  # finished: each node exits once its data are acknowledged
        end = self._stop_recorder(end)
        reap(nodes, min(NODE_STOP_S, max(0.0, reap_by - time.monotonic())))
        return end

    def _signal_nodes(self, end: RunEnd) -> None:
        """SIGTERM to every node still running (a hung one SIGKILL, after SIGUSR1 had it dump
        its tracebacks); a node stops publishing at the signal, so the recorder can drain
        while they exit."""
        if end.reason == "node-hung" and end.node in self.procs:
            hung = self.procs[end.node]
            hung.send(signal.SIGUSR1)  # its threads' tracebacks to its log (run_node)
            time.sleep(0.2)
            # Stuck in a callback it would not see SIGTERM; still reporting (a stall), it waits.
            if self.hang.silent([end.node], time.monotonic()) is not None:
                hung.send(signal.SIGKILL)
        for name in NODES:
            if name in self.procs:
                self.procs[name].send(signal.SIGTERM)

    def _stop_recorder(self, end: RunEnd) -> RunEnd:
        """Send the end notice (SIGTERM to a recorder that has not matched it yet), wait for
        the bag to be closed; the end, updated by a late signal or a recorder failure."""
        recorder = self.procs.get(RECORDER)
        if recorder is None or recorder.poll() is not None:
            return self._recorder_end(end, None if recorder is None else recorder.poll())
        self._notify(recorder, end)
        deadline = time.monotonic() + RECORDER_CLOSE_S
        while recorder.poll() is None and time.monotonic() < deadline:
            self.ros.executor.spin_once(timeout_sec=0.05)
            if not end.failed and self.signals.received:
                end = signal_end(self.signals.received[0], _DRAIN)
                self._notify(recorder, end)
        return self._recorder_end(end, recorder.stop(signal.SIGTERM, wait=KILL_WAIT_S))

    def _notify(self, recorder: NodeProcess, end: RunEnd) -> None:
        """The end notice (latched); a recorder still starting gets it once it matches, or
        SIGTERM after :data:`NOTICE_MATCH_S` (it may still get the notice while it drains)."""
        if self._end_pub is None:
            recorder.send(signal.SIGTERM)
            return
        pub = self._end_pub
        pub.publish(end_notice(end.reason, end.node, end.detail))
        if not self.ros.spin_until(lambda: pub.get_subscription_count() > 0
                                   or recorder.poll() is not None, NOTICE_MATCH_S):
            recorder.send(signal.SIGTERM)

    def _recorder_end(self, end: RunEnd, code: int | None) -> RunEnd:
        """``end``, or the recorder's own failure when it is the worse news."""
        if code in (None, 0) or (end.failed and code != EXIT_DISK_FULL):
            return end
        if end.reason == "disk-full":
            return end
        return self._exit_end(RECORDER, code)

    def collect(self, end: RunEnd | None = None) -> RunReport:
        """The report, after the closing progress line and any warnings (on stderr)."""
        sc, wall = self.plan.scenario, self.wall_time
        if self.progress.enabled:
            self.progress.print(f"  done: {sc.n_steps} steps in {wall:.2f} s "
                               f"({sc.n_steps / wall:,.0f} steps/s, real-time factor "
                               f"{sc.duration / wall:.2f})")
        warnings = list(self.watchdog.warnings)
        not_acked = [n for n in NODES if self.diagnostics.get(n, {}).get("data_acked") == "false"]
        if not_acked:
            warnings.append(f"{', '.join(not_acked)}: not every subscriber acknowledged the "
                            "last samples within 5 s; the bag may lack the final steps")
        for text in warnings:
            print(f"warning: {text}", file=sys.stderr, flush=True)
        return RunReport(self.plan.bag, self.ros.domain_id, sc, wall, self.diagnostics,
                         self.fault_responses, self.plan.log_dir, warnings, end)

    def close(self) -> None:
        """Stop every process still running, nodes then recorder (idempotent), and remove the
        shared-memory files the run's dead participants left."""
        stop_processes([p for n, p in self.procs.items() if n != RECORDER], NODE_STOP_S)
        if RECORDER in self.procs:
            stop_processes([self.procs[RECORDER]], RECORDER_CLOSE_S)
        if self.procs:
            # All of them gone.  Ended in start-up, a participant may have died while it was
            # being created: a young group with free locks is then theirs (waited for);
            # once the plant reports, every participant of the run was made long before.
            clean_stale_shm(self.ros.domain_id, self._since,
                            settle="plant" not in self.diagnostics)

    def _watch(self) -> None:
        """One round of :meth:`monitor`: spin, check the processes, the watchdogs, the time."""
        self.ros.executor.spin_once(timeout_sec=0.05)
        self._check_procs()
        now = time.monotonic()
        self.watchdog.check(self.diagnostics, now)
        if all(self._done(n) for n in NODES):
            self.finished = True
            return
        self._check_hang(now)
        mismatch = self.external.check_mode(self.diagnostics, self.plan.inject_service)
        if mismatch is not None:
            raise GraphError(mismatch.line(), mismatch)
        if now > self.deadline:
            raise self._error("bringup", f"timed out after {self.plan.timeout:g} s "
                                         f"{self._where()}{self._external_note()}")
        if self.progress.due():
            sc = self.plan.scenario
            step = int(self.diagnostics.get("plant", {}).get("step", "0"))
            sim_t = step * sc.dt
            rtf = sim_t / (now - self.started_at) if now > self.started_at else 0.0
            self.progress.update(step, status=f"t = {sim_t:.2f} s, real-time factor {rtf:.2f}")

    def _done(self, name: str) -> bool:
        """Whether node ``name`` has finished: its process exited with 0 (or was stopped by
        the exit watchdog after its final report); an external node, its final report came."""
        if name in self.plan.external:
            return self.diagnostics.get(name, {}).get("final") == "true"
        proc = self.procs.get(name)
        return proc is not None and (proc.poll() == 0 or name in self.watchdog.stopped)

    def _check_hang(self, now: float) -> None:
        """Fail naming a running node that has not reported for :data:`HANG_S` (one that is
        waiting for its last data to be acknowledged, or has finished, is not watched), or, in
        lockstep, the node where the chain stopped when no step came for ``plan.stall_s``
        while every node reports (:func:`~gra_sil.endings.find_hang`)."""
        watched = [n for n in NODES if (n not in self.procs or self.procs[n].poll() is None)
                   and "true" not in (self.diagnostics.get(n, {}).get(k) for k in
                                      ("final", "finishing"))]
        logs = {n: p.log_path for n, p in self.procs.items()}

        def found(at: float) -> RunEnd | None:
            steps = {n: d.get("step", "0") for n, d in self.diagnostics.items()}
            return find_hang(self.hang, self.stall, watched, at, steps, logs)

        if found(now) is None:
            return
        # Reports may be waiting in this process (it was slow itself): take them first.
        self.ros.spin_until(lambda: found(time.monotonic()) is None, 0.1)
        end = found(time.monotonic())
        if end is not None:
            raise GraphError(f"node '{end.node}' hung", end)

    def _spin_until(self, done: Callable[[], bool], what: str) -> None:
        """Spin until ``done()``, failing if a node dies or the run's time is up."""
        def checked() -> bool:
            self._check_procs()
            return done()

        if not self.ros.spin_until(checked, self.deadline - time.monotonic()):
            raise self._error("bringup", f"timed out after {self.plan.timeout:g} s waiting "
                                         f"for {what}{self._external_note()}")

    def _external_note(self) -> str:
        """Which external nodes never announced ready (empty when none is external)."""
        if "plant" in self.diagnostics:
            return ""
        return self.external.note(self.ros.node.get_node_names())

    def _check_procs(self) -> None:
        """Fail if a node ended other than by finishing (the recorder ends only when told)."""
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is None or (code == 0 and name != RECORDER) or name in self.watchdog.stopped:
                continue
            end = self._exit_end(name, code)
            raise GraphError(end.line(), end)

    def _exit_end(self, name: str, code: int | None) -> RunEnd:
        """The end of a run whose process ``name`` exited with ``code``."""
        return exit_end(name, code, self.procs[name], self._where())

    def _error(self, node: str, detail: str) -> GraphError:
        end = RunEnd("error", node, detail)
        return GraphError(end.line(), end)

    def _where(self) -> str:
        """``after t = 1.25 s (step 250 of 6000)`` (the plant's latest report), or ``during
        start-up, before step 0``."""
        if "plant" not in self.diagnostics:
            return "during start-up, before step 0"
        sc = self.plan.scenario
        step = int(self.diagnostics["plant"].get("step", "0"))
        return f"after t = {step * sc.dt:g} s (step {step} of {sc.n_steps})"
