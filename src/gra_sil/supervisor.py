"""Run the node processes of one graph and watch over them until the bag is closed.

:func:`gra_sil.bringup.run_graph` decides what to run (a :class:`GraphPlan`) and hands it to a
:class:`Supervisor`, which goes through its phases in order:

1. :meth:`~Supervisor.start`: spawn the recorder and the four nodes, write ``run.json``; the plant
   waits at its start barrier;
2. :meth:`~Supervisor.inject`: when the fault service is up, send the scenario's faults through
   it (the same service a person would use), so the bag records them as events;
3. :meth:`~Supervisor.await_start`: announce ``bringup`` on the ready topic until the plant
   reports; it starts step 0 once every node and the recorder have matched all their topics;
4. :meth:`~Supervisor.monitor`: show progress from ``/diagnostics`` until every node has
   finished; a node that dies fails the run naming it, one that does not exit after its final
   report is stopped (:class:`ExitWatchdog`);
5. :meth:`~Supervisor.stop`: stop the recorder, which drains and closes the MCAP file;
6. :meth:`~Supervisor.collect`: the :class:`RunReport`, with a warning for every node whose
   last samples were not acknowledged.

Whatever happens, every process is stopped when :meth:`~Supervisor.run` returns or raises.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gra_contract.diagnostics import diagnostic_values
from gra_contract.scenario import FaultEvent, Scenario
from gra_contract.topics import DIAGNOSTICS_TOPIC, INJECT_SERVICE, NODES
from gra_ros.client import RosClient
from gra_ros.messages import DIAGNOSTICS_QOS
from gra_ros.node import ReadyAnnouncer
from gra_sil.progress import ProgressLine

#: A node that has sent its final report (its data are acknowledged by then) and is still
#: running this many seconds later is stopped, and the run says so (see :class:`ExitWatchdog`).
EXIT_GRACE_S = 10.0
#: The one process that ends only when told to, after the nodes: it closes the bag.
RECORDER = "recorder"


class GraphError(RuntimeError):
    """The run failed; the message names the node and quotes its last log lines."""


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

    @property
    def steps_per_second(self) -> float:
        return self.scenario.n_steps / self.wall_time if self.wall_time > 0 else math.nan


@dataclass(frozen=True)
class GraphPlan:
    """What one run starts, decided before anything is started.

    ``commands`` maps every process (the recorder and each of the contract's ``NODES``) to
    its command line, in start order; ``faults`` are injected before step 0.
    """

    scenario: Scenario
    commands: Mapping[str, list[str]]
    env: Mapping[str, str]
    bag: Path
    log_dir: Path
    faults: tuple[FaultEvent, ...] = ()
    timeout: float = 600.0

    def __post_init__(self) -> None:
        missing = [n for n in (RECORDER, *NODES) if n not in self.commands]
        if missing:
            raise ValueError(f"commands: no command line for {missing}")
        if not self.timeout > 0:
            raise ValueError(f"timeout: must be > 0 s, got {self.timeout!r}")


class NodeProcess:
    """One node's process, its output going to ``log_path``; it dies with the bringup."""

    def __init__(self, name: str, cmd: list[str], env: Mapping[str, str],
                 log_path: Path) -> None:
        self.name = name
        self.log_path = log_path
        self._log = log_path.open("wb")
        self.popen = subprocess.Popen(
            cmd, env=dict(env), stdout=self._log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=_die_with_parent,
        )

    def poll(self) -> int | None:
        return self.popen.poll()

    def tail(self, lines: int = 15) -> str:
        """The last ``lines`` lines of the log."""
        self._log.flush()
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(deque(text, maxlen=lines))

    def stop(self, sig: int = signal.SIGINT, wait: float = 5.0) -> int | None:
        """Send ``sig`` unless it has exited, SIGKILL it after ``wait`` s; its exit status."""
        if self.popen.poll() is None:
            try:
                self.popen.send_signal(sig)
                self.popen.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=5.0)
        self._log.close()
        return self.popen.returncode


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the bringup dies, so no node outlives its run (Linux)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def describe_exit(code: int | None) -> str:
    """An exit status in words: ``finished``, ``killed by SIGKILL``, ``still running``..."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return {0: "finished", 1: "failed", 2: "setup error"}.get(code, "error")


class ExitWatchdog:
    """Stops nodes that sent their final report but did not exit within ``grace_s``.

    Seen once (one run of a ``reproduce``; 50 further 10 s runs did not repeat it): every node
    had finished and the bag was complete, yet a process never exited and the run hit its
    timeout.  A final report comes only after the node's data are acknowledged by every
    subscriber, so nothing is lost by stopping it.  Each such stop adds a line to
    :attr:`warnings` naming the node and its log, where its threads' tracebacks are.
    """

    def __init__(self, procs: Mapping[str, NodeProcess], workers: Iterable[str],
                 grace_s: float = EXIT_GRACE_S) -> None:
        self.procs = procs
        self.workers = tuple(workers)
        self.grace_s = grace_s
        #: When each node's final report was first seen (``time.monotonic``).
        self.final_at: dict[str, float] = {}
        #: The nodes stopped so far; their exit status is not a failure of the run.
        self.stopped: set[str] = set()
        self.warnings: list[str] = []

    def check(self, diagnostics: Mapping[str, Mapping[str, str]], now: float) -> None:
        """Note new final reports and stop every node still running ``grace_s`` after its own."""
        for name in self.workers:
            if diagnostics.get(name, {}).get("final") == "true":
                self.final_at.setdefault(name, now)
        for name, since in self.final_at.items():
            proc = self.procs[name]
            if name in self.stopped or proc.poll() is not None or now - since < self.grace_s:
                continue
            self.stopped.add(name)
            # Every node dumps its threads' Python tracebacks to its log on SIGUSR1 (run_node).
            try:
                os.kill(proc.popen.pid, signal.SIGUSR1)
                time.sleep(0.5)
            except OSError:  # it exited meanwhile
                pass
            code = proc.stop(signal.SIGTERM, wait=3.0)
            self.warnings.append(
                f"node '{name}' sent its final report but had not exited {self.grace_s:g} s "
                f"later; stopped it ({describe_exit(code)}); where it was stuck is at the end "
                f"of {proc.log_path}")


class Supervisor:
    """One run of a :class:`GraphPlan` on the participant ``ros``; see the module docstring.

    Parameters
    ----------
    plan : GraphPlan
    ros : RosClient
        The bringup's own participant, on the run's domain.
    progress : ProgressLine, optional
        Where progress goes; default none.
    """

    def __init__(self, plan: GraphPlan, ros: RosClient,
                 progress: ProgressLine | None = None) -> None:
        self.plan = plan
        self.ros = ros
        self.progress = progress if progress is not None else ProgressLine(False)
        self.procs: dict[str, NodeProcess] = {}
        #: The latest ``/diagnostics`` values of each node (``gra/`` prefix removed).
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.fault_responses: list[tuple[str, bool, str]] = []
        self.watchdog = ExitWatchdog(self.procs, NODES)
        self.deadline = math.inf
        self.started_at = math.nan
        self.wall_time = math.nan
        #: Every node has finished (or been stopped by the watchdog).
        self.finished = False
        self._announcer: ReadyAnnouncer | None = None

    def run(self) -> RunReport:
        """All phases in order; every process is stopped on the way out.

        Raises
        ------
        GraphError
            If a node dies or reports a failure, a scenario fault is refused, or the run times
            out.
        """
        try:
            self.start()
            self.inject()
            self.await_start()
            self.monitor()
            self.stop()
            return self.collect()
        finally:
            self.close()

    def start(self) -> None:
        """Spawn the processes, write ``run.json``, subscribe to ``/diagnostics``."""
        from diagnostic_msgs.msg import DiagnosticArray

        plan = self.plan
        for name, cmd in plan.commands.items():
            self.procs[name] = NodeProcess(name, cmd, plan.env, plan.log_dir / f"{name}.log")
        # Where to find this run's processes (e.g. to inject faults or stop one by hand).
        (plan.log_dir / "run.json").write_text(json.dumps({
            "domain_id": self.ros.domain_id, "bag": str(plan.bag),
            "pids": {n: p.popen.pid for n, p in self.procs.items()},
        }, indent=2))
        self.ros.node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                          self._on_diagnostics, DIAGNOSTICS_QOS)
        self._announcer = ReadyAnnouncer(self.ros.node, "bringup")
        self.deadline = time.monotonic() + plan.timeout

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            self.diagnostics[status.name.removeprefix("gra/")] = diagnostic_values(status)

    def inject(self) -> None:
        """Once the fault node offers its service, send it the plan's faults.

        Raises
        ------
        GraphError
            If a fault is refused or not answered.
        """
        from gra_interfaces.srv import InjectFault

        # Seen on the graph first, while watching the processes; the call then waits until
        # this client has matched the server, and lets the server's side match too.
        self._spin_until(lambda: self.ros.node.count_services(INJECT_SERVICE) > 0,
                         "the fault service")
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
                raise GraphError(f"scenario fault {label}: {exc}") from None
            self.fault_responses.append((label, resp.success, resp.message))
            if not resp.success:
                raise GraphError(f"scenario fault {label} refused: {resp.message}")

    def await_start(self) -> None:
        """Announce ``bringup`` on the ready topic until the plant reports: step 0 is near."""
        self.started_at = time.monotonic()
        while "plant" not in self.diagnostics and not self.finished:
            self._announcer.tick(False, [])
            self._watch()

    def monitor(self) -> None:
        """Watch processes, diagnostics and progress until every node has finished."""
        while not self.finished:
            self._watch()
        self.wall_time = time.monotonic() - self.started_at

    def stop(self) -> None:
        """Collect the final reports still in flight, then stop the recorder (closes the bag).

        Raises
        ------
        GraphError
            If the recorder does not exit cleanly.
        """
        self.ros.spin_until(lambda: all(self.diagnostics.get(n, {}).get("final") == "true"
                                        for n in NODES), 1.0)
        code = self.procs[RECORDER].stop(signal.SIGINT, wait=30.0)
        if code != 0:
            raise self._exit_error(RECORDER, code)

    def collect(self) -> RunReport:
        """The report, after the closing progress line and any warnings (on stderr)."""
        sc, wall = self.plan.scenario, self.wall_time
        if self.progress.enabled:
            self.progress.line(f"  done: {sc.n_steps} steps in {wall:.2f} s "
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
                         self.fault_responses, self.plan.log_dir, warnings)

    def close(self) -> None:
        """Stop every process still running (idempotent)."""
        for proc in self.procs.values():
            proc.stop(signal.SIGINT)

    def _watch(self) -> None:
        """One round of :meth:`monitor`: spin, check the processes, the watchdog, the time."""
        self.ros.executor.spin_once(timeout_sec=0.05)
        self._check_procs()
        now = time.monotonic()
        self.watchdog.check(self.diagnostics, now)
        if all(self.procs[n].poll() == 0 or n in self.watchdog.stopped for n in NODES):
            self.finished = True
            return
        if now > self.deadline:
            raise GraphError(f"timed out after {self.plan.timeout:g} s (steps so far: "
                             f"{self.diagnostics.get('plant', {}).get('step', '0')})")
        if self.progress.due():
            sc = self.plan.scenario
            step = int(self.diagnostics.get("plant", {}).get("step", "0"))
            sim_t = step * sc.dt
            rtf = sim_t / (now - self.started_at) if now > self.started_at else 0.0
            self.progress.status(f"  t = {sim_t:6.2f} / {sc.duration:g} s   real-time factor "
                                 f"{rtf:5.2f}   step {step}/{sc.n_steps}")

    def _spin_until(self, done: Callable[[], bool], what: str) -> None:
        """Spin until ``done()``, failing if a node dies or the run's time is up."""
        def checked() -> bool:
            self._check_procs()
            return done()

        if not self.ros.spin_until(checked, self.deadline - time.monotonic()):
            raise GraphError(f"timed out after {self.plan.timeout:g} s waiting for {what}")

    def _check_procs(self) -> None:
        """Fail if a node ended other than by finishing (the recorder ends only when told)."""
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is None or (code == 0 and name != RECORDER) or name in self.watchdog.stopped:
                continue
            raise self._exit_error(name, code)

    def _exit_error(self, name: str, code: int | None) -> GraphError:
        proc = self.procs[name]
        return GraphError(f"node '{name}' exited with status {code} ({describe_exit(code)}); "
                          f"last log lines of {proc.log_path}:\n{proc.tail()}")
