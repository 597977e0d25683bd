"""How a run of the graph ends: the reasons, the signals to the bringup, the hang watchdog.

A run ends in one of the ways of :data:`gra_ros.node.END_REASONS`; :class:`RunEnd` holds the
reason, the process it is due to and one line of detail.  The bag records it (the recorder
writes the ``gra_sil.end`` record from the bringup's end notice), and for every ending but a
normal one the bringup raises :class:`GraphError` with that line and the state of the bag
(:func:`bag_state`).

SIGINT (Ctrl-C) and SIGTERM to the bringup end a run in order rather than with a traceback
(:class:`StopSignals`); :class:`HangWatchdog` finds a node that stopped reporting,
:class:`StallWatchdog` a lockstep chain that stands still while every node reports, and
:class:`ExitWatchdog` a node that does not exit after its final report.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from gra_bag import MCAP_MAGIC, is_mcap
from gra_contract.topics import NODES, consumed_by
from gra_ros.node import EXIT_DISK_FULL, EXIT_FAILED, EXIT_SETUP

#: A node that has sent its final report (its data are acknowledged by then) and is still
#: running this many seconds later is stopped, and the run says so (see :class:`ExitWatchdog`).
EXIT_GRACE_S = 10.0
#: A node silent this long once the run is under way is hung (nodes report at least every
#: :data:`gra_ros.node.HEARTBEAT_S`, stepping or waiting; see :class:`HangWatchdog`).
HANG_S = 2.0
#: The one process that ends only when told to, after the nodes: it closes the bag.
RECORDER = "recorder"
#: After SIGKILL, how long to wait for the process to be gone.
KILL_WAIT_S = 2.0
#: The nodes in the order one lockstep step passes through them (DESIGN.md §4): the plant's
#: sensors of step k go to the observer, then the controller, then the fault node, whose
#: deflection completes the plant's step k.  A node's ``step`` report counts the steps it did.
CHAIN: tuple[str, ...] = ("observer", "controller", "faults", "plant")


@dataclass(frozen=True)
class RunEnd:
    """Why a run ended: the bag's ``gra_sil.end`` record, and the user's one line.

    Attributes
    ----------
    reason : str
        One of :data:`gra_ros.node.END_REASONS`.
    node : str
        The process the end is due to: a node, ``recorder``, ``bringup`` (a signal to it, a
        timeout) or ``graph`` (every node finished).
    detail : str
        One line.
    """

    reason: str
    node: str
    detail: str

    @property
    def failed(self) -> bool:
        return self.reason != "finished"

    def line(self) -> str:
        """``node 'observer': was killed by SIGKILL at t = 3.1 s ...`` (one line)."""
        who = self.node if self.node in ("bringup", "graph") else f"node '{self.node}'"
        return f"{who}: {self.detail}"


class GraphError(RuntimeError):
    """The run failed; the message is one line naming the node and the cause.

    ``end`` is why the run ended, as the bag records it (``None`` for errors before it began).
    """

    def __init__(self, message: str, end: RunEnd | None = None) -> None:
        super().__init__(message)
        self.end = end


def describe_exit(code: int | None) -> str:
    """An exit status in words: ``finished``, ``killed by SIGKILL``, ``still running``..."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return {0: "finished", EXIT_FAILED: "failed", EXIT_SETUP: "setup error",
            EXIT_DISK_FULL: "disk full"}.get(code, "error")


class ExitWatchdog:
    """Stops nodes that sent their final report but did not exit within ``grace_s``.

    Seen once (one run of a ``reproduce``; 50 further 10 s runs did not repeat it): every node
    had finished and the bag was complete, yet a process never exited and the run hit its
    timeout.  A final report comes only after the node's data are acknowledged by every
    subscriber, so nothing is lost by stopping it.  Each such stop adds a line to
    :attr:`warnings` naming the node and its log, where its threads' tracebacks are.
    """

    def __init__(self, procs: Mapping[str, Any], workers: Iterable[str],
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


class HangWatchdog:
    """Finds a node that stopped reporting while the run is under way: it is hung.

    Once the run is under way every node reports on ``/diagnostics`` at least every
    :data:`gra_ros.node.HEARTBEAT_S` from its main loop, whether a step came or not
    (:meth:`gra_ros.node.GraNode.keep_alive`); so a node silent for ``hang_s`` is stuck inside
    a step (or stopped), not waiting for one.  In lockstep the whole graph then stands still:
    no step for ``hang_s``.  Armed when the plant first reports.
    """

    def __init__(self, hang_s: float = HANG_S) -> None:
        self.hang_s = hang_s
        self.armed_at: float | None = None
        #: When each node's latest report came (``time.monotonic``).
        self.last_report: dict[str, float] = {}

    def arm(self, now: float) -> None:
        if self.armed_at is None:
            self.armed_at = now

    def report(self, name: str, now: float) -> None:
        self.last_report[name] = now

    def silent(self, watched: Iterable[str], now: float) -> tuple[str, float] | None:
        """The first of ``watched`` silent for more than ``hang_s``, and for how long."""
        if self.armed_at is None:
            return None
        for name in watched:
            quiet = now - max(self.last_report.get(name, self.armed_at), self.armed_at)
            if quiet > self.hang_s:
                return name, quiet
        return None


def find_hang(hang: HangWatchdog, stall: StallWatchdog, watched: Sequence[str], now: float,
              steps: Mapping[str, str], logs: Mapping[str, Path]) -> RunEnd | None:
    """The end of a run in which a node of ``watched`` (running, not finishing) is hung
    (:class:`HangWatchdog`) or, in lockstep, the chain stalled at it (:class:`StallWatchdog`);
    ``None`` while neither.  ``steps`` holds each node's last reported step, ``logs`` the log
    of every node the bringup started (an external node has none: it cannot be stopped here).
    """
    found = hang.silent(watched, now)
    if found is None:
        stalled = stall.stalled(watched, now)
        return None if stalled is None else stall.end(*stalled)
    name, quiet = found
    detail = (f"no report for {quiet:.1f} s (limit {hang.hang_s:g} s), the last at its step "
              f"{steps.get(name, '0')}; ")
    if name not in logs:
        return RunEnd("node-hung", name, "hung or gone: " + detail + "it is an external node: "
                                         "look where it runs (`kill -USR1 <pid>` there writes "
                                         "its threads' tracebacks)")
    return RunEnd("node-hung", name, "hung: " + detail + "stopped with SIGKILL, its threads' "
                                     f"tracebacks are in {logs[name]}")


def exit_end(name: str, code: int | None, proc: Any, where: str) -> RunEnd:
    """The end of a run whose process ``name`` (a :class:`~gra_sil.processes.NodeProcess`)
    exited with ``code``; ``where`` says when (``after t = 1 s (step 200 of 2000)``)."""
    if name == RECORDER and code == EXIT_DISK_FULL:
        cause = proc.error_line().removeprefix("error: ") or "its file system is full"
        return RunEnd("disk-full", name, f"stopped the run: {cause}")
    if code is not None and code < 0:
        return RunEnd("node-killed", name, f"was {describe_exit(code)} {where}; "
                                           f"log: {proc.log_path}")
    if code == 0:
        return RunEnd("node-failed", name, f"exited before the end of the run {where}; "
                                           f"log: {proc.log_path}")
    cause = proc.error_line() or "no error line in its log"
    return RunEnd("node-failed", name, f"{describe_exit(code)} (exit status {code}) {where}: "
                                       f"{cause}; log: {proc.log_path}")


def stop_processes(procs: Iterable[Any], wait: float) -> None:
    """SIGTERM every process still running at once; SIGKILL those left after ``wait`` s."""
    procs = list(procs)
    for proc in procs:
        proc.send(signal.SIGTERM)
    reap(procs, wait)


def reap(procs: Iterable[Any], wait: float) -> None:
    """Wait up to ``wait`` s in all for the processes to exit; SIGKILL those still there.

    No second SIGTERM: a node whose shutdown has begun may have given up its handler by then,
    and would die on the spot instead of removing its shared-memory files.
    """
    deadline = time.monotonic() + wait
    for proc in procs:
        try:
            proc.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.popen.kill()
        proc.stop(wait=KILL_WAIT_S)


class StallWatchdog:
    """Finds a lockstep chain that stands still while every node is alive.

    :class:`HangWatchdog` finds a node that went silent; here every node still reports (its
    heartbeat, every :data:`gra_ros.node.HEARTBEAT_S`), yet no node's step count has changed
    for ``stall_s``: a message of the chain was lost or never sent, and every node waits for
    its inputs for ever.  Where the chain stopped is the first node, in :data:`CHAIN` order,
    with the lowest step count: it is waiting for an input of that step.  Armed when the plant
    first reports; only lockstep runs are watched (in realtime the plant's timer steps on).

    Parameters
    ----------
    stall_s : float
        Seconds without a step anywhere that make a stall (``math.inf``: never).
    n_steps : int
        Steps of the run; a node that has done them all is at the end, not stalled.
    """

    def __init__(self, stall_s: float, n_steps: int) -> None:
        self.stall_s = stall_s
        self.n_steps = n_steps
        #: Each node's latest reported step count.
        self.steps: dict[str, int] = {}
        self.progress_at: float | None = None

    def arm(self, now: float) -> None:
        if self.progress_at is None:
            self.progress_at = now

    def report(self, name: str, step: int, now: float) -> None:
        """Note ``name``'s step count; a change is progress (once armed)."""
        if self.steps.get(name) != step:
            self.steps[name] = step
            if self.progress_at is not None:
                self.progress_at = now

    def stalled(self, watched: Iterable[str], now: float) -> tuple[str, float] | None:
        """The node the chain stopped at and how long it has stood still, when that node is
        one of ``watched`` (running, not finishing) and nothing moved for ``stall_s``."""
        if self.progress_at is None or now - self.progress_at <= self.stall_s:
            return None
        known = [n for n in CHAIN if n in self.steps]
        if len(known) < len(CHAIN):
            return None
        low = min(self.steps[n] for n in known)
        name = next(n for n in known if self.steps[n] == low)
        if low >= self.n_steps or name not in set(watched):
            return None
        return name, now - self.progress_at

    def end(self, name: str, quiet: float) -> RunEnd:
        """The run's end for a stall at ``name`` (see :meth:`stalled`)."""
        step = self.steps[name]
        inputs = ", ".join(t.name for t in consumed_by(name))
        counts = ", ".join(f"{n} {self.steps[n]}" for n in NODES)
        return RunEnd("node-hung", name, (
            f"lockstep stalled: no step for {quiet:.1f} s (limit {self.stall_s:g} s) while every "
            f"node reports; the chain stopped here: it waits for its inputs of step {step} "
            f"({inputs}), so a message was lost or never sent (steps done: {counts})"))


class Interrupted(BaseException):
    """SIGINT or SIGTERM to the bringup, raised where the main thread was (see
    :class:`StopSignals`); a ``BaseException`` so that no ``except Exception`` swallows it."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class StopSignals:
    """SIGINT and SIGTERM to the bringup as an orderly end of the run, never a traceback.

    While :attr:`armed`, the first signal raises :class:`Interrupted` wherever the main thread
    is (in the phases up to :meth:`Supervisor.monitor`: nothing is lost by leaving them
    anywhere; inside rclpy's C++ code it may come out as another error, which the caller then
    takes for the signal); once disarmed (the stop sequence, which must not be cut short)
    signals are only noted in :attr:`received`.  The previous handlers come back on exit; an
    enclosing ``StopSignals`` is disarmed then, as the run it guards is over.  Outside the main
    thread (where Python delivers no signals) it does nothing.
    """

    _active: ClassVar[StopSignals | None] = None

    def __init__(self) -> None:
        self.armed = True
        self.received: list[int] = []
        self._saved: dict[int, Any] | None = None
        self._outer: StopSignals | None = None

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            self._outer, StopSignals._active = StopSignals._active, self
            self._saved = {sig: signal.signal(sig, self._handle)
                           for sig in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._saved is None:
            return
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)
        StopSignals._active = self._outer
        if self._outer is not None:
            self._outer.armed = False

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A block no signal may cut short (starting a process: a child between ``fork`` and
        ``exec`` runs this handler too): a signal in it is raised at its end."""
        armed, self.armed = self.armed, False
        try:
            yield
        finally:
            self.armed = armed
        if armed and self.received:
            self.armed = False
            raise Interrupted(self.received[0])

    def _handle(self, signum: int, _frame: object) -> None:
        self.received.append(signum)
        if self.armed:
            self.armed = False
            raise Interrupted(signum)

    @staticmethod
    def guard(func: Callable[..., Any]) -> Callable[..., Any]:
        """Decorator of the bringup's entry point: a signal before the supervisor takes over
        (building the models, say) ends it with a one-line :class:`GraphError` too."""
        def stopped(signum: int) -> GraphError:
            end = signal_end(signum, "during start-up, before any node was started")
            return GraphError(f"{end.line()}; nothing was recorded", end)

        @functools.wraps(func)
        def guarded(*args: Any, **kwargs: Any) -> Any:
            with StopSignals() as signals:
                try:
                    return func(*args, **kwargs)
                except Interrupted as exc:
                    raise stopped(exc.signum) from None
                except GraphError:
                    raise
                except Exception:
                    # Raised inside a C extension (rclpy, an import), the Interrupted comes out
                    # as that extension's error: after a signal, the signal is the news.
                    if not signals.received:
                        raise
                    raise stopped(signals.received[0]) from None

        return guarded


def signal_end(signum: int, when: str) -> RunEnd:
    """The end of a run stopped by ``signum`` to the bringup ``when`` (``at t = 3 s``...)."""
    words = "Ctrl-C (SIGINT)" if signum == signal.SIGINT else signal.Signals(signum).name
    reason = "interrupted" if signum == signal.SIGINT else "terminated"
    return RunEnd(reason, "bringup", f"stopped by {words} {when}")


def bag_state(bag: Path) -> str:
    """Whether ``bag`` is there and ends with its footer, in words for the user's line."""
    try:
        with bag.open("rb") as fh:
            fh.seek(-len(MCAP_MAGIC), os.SEEK_END)
            tail = fh.read()
    except FileNotFoundError:
        return "no bag was written"
    except OSError:
        tail = b""
    if is_mcap(tail):
        return f"bag {bag} is complete"
    return f"bag {bag} has no footer: `gra-sil bag repair {bag}` rewrites it"
