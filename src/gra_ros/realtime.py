"""What a real-time bench does to its processes: FIFO priority, CPU affinity, locked memory,
and the garbage collector off the hot path.

A node applies :class:`RealtimeSettings` once it is built, before its first step:

* **SCHED_FIFO** at :attr:`~RealtimeSettings.priority` for every thread of the process (the
  DDS transport's receive threads and the executor's as well as Python's): a node woken by its
  input runs at once instead of waiting for its turn behind the other processes of the run and
  the rest of the machine, and it is not preempted until it blocks again.  Linux applies a
  policy to one thread, so each of ``/proc/self/task`` is set; threads created later inherit it.
  The kernel's real-time throttling (``sched_rt_runtime_us``, 95 % by default) still leaves the
  rest of the machine its share should a node ever spin.
* **CPU affinity** to :attr:`~RealtimeSettings.cpus`, for benches that reserve cores
  (``isolcpus``); by default a node may run on any CPU.
* **Locked memory** (``mlockall`` with ``MCL_ONFAULT``): the pages a node touches stay in RAM,
  so a step never waits for a page to come back; pages it never touches are not made resident.
* **The collector frozen and off** (:func:`quiet_gc`): a step allocates only arrays and
  numbers, freed by reference counting, so the cyclic collector has nothing to find and would
  only add pauses (the test suite checks that the step loop leaves no cycles behind).

Each of these can be refused by the OS (no ``CAP_SYS_NICE``, ``RLIMIT_MEMLOCK``): the refusal
is returned as one line for the node's log, and the node carries on without it.

No rclpy here: plain ``os`` and ``ctypes``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import gc
import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

#: Highest SCHED_FIFO priority accepted.  The kernel allows 99; the top ones are left to the
#: kernel's own threads (watchdog, migration), as real-time guides advise.
MAX_PRIORITY = 90

_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4


class RealtimeError(ValueError):
    """A real-time setting is out of range (the message names it)."""


@dataclass(frozen=True)
class RealtimeSettings:
    """How a process is scheduled.

    Attributes
    ----------
    priority : int
        SCHED_FIFO priority of every thread, 1 to :data:`MAX_PRIORITY`; 0 leaves the
        scheduling policy alone.
    cpus : tuple of int
        CPUs the process may run on; empty for any.
    lock_memory : bool
        Lock the pages the process touches in RAM.
    """

    priority: int = 0
    cpus: tuple[int, ...] = ()
    lock_memory: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.priority, int) or not 0 <= self.priority <= MAX_PRIORITY:
            raise RealtimeError(
                f"real-time priority: must be an integer from 0 (off) to {MAX_PRIORITY}, got "
                f"{self.priority!r}")
        available = sorted(os.sched_getaffinity(0))
        bad = [c for c in self.cpus if c not in available]
        if bad:
            raise RealtimeError(f"cpus: {bad} not available to this process (it may use "
                                f"{format_cpus(available)})")

    @property
    def active(self) -> bool:
        """Whether any setting departs from the default scheduling."""
        return bool(self.priority or self.cpus or self.lock_memory)


def parse_cpus(text: str) -> tuple[int, ...]:
    """CPUs from a list such as ``"0,2-3"`` (the ``taskset -c`` form); ``""`` for any.

    Raises
    ------
    RealtimeError
        If an entry is not a number or a range ``a-b`` with ``a <= b``.
    """
    cpus: list[int] = []
    for part in (p.strip() for p in text.split(",") if p.strip()):
        lo, sep, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise RealtimeError(f"cpus: {part!r} is not a CPU number or range such as 2-3") \
                from None
        if a < 0 or b < a:
            raise RealtimeError(f"cpus: {part!r} is not a range a-b with 0 <= a <= b")
        cpus.extend(range(a, b + 1))
    return tuple(sorted(set(cpus)))


def format_cpus(cpus: tuple[int, ...] | list[int]) -> str:
    """``"0,1"`` for (0, 1): the form :func:`parse_cpus` reads."""
    return ",".join(str(c) for c in cpus)


def fifo_permitted(priority: int) -> str | None:
    """``None`` if this process may run threads at SCHED_FIFO ``priority``, else why not.

    Tried on the calling thread and undone at once, which is the only test the kernel offers
    (capabilities, ``RLIMIT_RTPRIO`` and container policies all take part).
    """
    try:
        before, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        os.sched_setscheduler(0, before, param)
    except OSError as exc:
        return f"SCHED_FIFO priority {priority} refused by the OS ({exc.strerror})"
    return None


@contextmanager
def fifo_thread(priority: int) -> Iterator[None]:
    """Run the calling thread, and the threads it starts, at SCHED_FIFO ``priority`` inside the
    block; the former policy comes back after it.

    For the bringup: above its nodes, its watchdog, its DDS threads and its end notice are
    never starved by a busy graph.  A process spawned meanwhile inherits the policy too: reset
    it in the child (:func:`normal_scheduling`, before ``exec``) so it starts like any other and
    takes its own settings once built.  A refusal leaves the thread as it was (``priority`` 0
    does nothing).
    """
    before, param = os.sched_getscheduler(0), os.sched_getparam(0)
    changed = False
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            changed = True
        except OSError:
            pass
    try:
        yield
    finally:
        if changed:
            os.sched_setscheduler(0, before, param)


def normal_scheduling() -> None:
    """Put the calling thread back to the default policy (``SCHED_OTHER``); for a child
    process about to run ``exec``, whatever its parent runs at."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:  # lowering the policy is always allowed; nothing else to do
        pass


def yield_to_graph(nice: int) -> None:
    """Make the calling process a background one, at ``nice`` (0-19), for the process and its
    session's scheduling group.

    Linux schedules by session ("autogroup") before it looks at nice values, and every node of
    a run has a session of its own, so nice alone would leave a helper process (a figure
    worker, a viewer bridge) an equal share against each node; the group's own nice level is
    what makes it yield.  Call it in a process that leads its own session.

    Raises
    ------
    ValueError
        If ``nice`` is outside 0-19.
    """
    if not 0 <= nice <= 19:
        raise ValueError(f"nice: must be 0-19, got {nice}")
    os.nice(max(0, nice - os.nice(0)))
    _set_group_nice(nice)


def _set_group_nice(nice: int) -> None:
    # The kernel refuses a group's change within 0.1 s of the previous one (EAGAIN) unless
    # privileged; lowering a group's nice to 0 or more needs no privilege.
    for _ in range(20):
        try:
            with open("/proc/self/autogroup", "w") as fh:
                fh.write(str(nice))
            return
        except OSError as exc:  # no autogroup scheduling here (or not Linux): nice counts
            if exc.errno != errno.EAGAIN:
                return
            time.sleep(0.1)


def rejoin_graph_when(event, nice: int = 0) -> threading.Thread:
    """Undo :func:`yield_to_graph` once ``event`` is set (a ``threading`` or
    ``multiprocessing`` event), from a daemon thread of the calling process: its session's
    group back to ``nice``, and the calling thread too where the OS permits (lowering a
    thread's nice needs privilege; the group's does not, and with autogroup scheduling the
    group is what counts against other sessions).

    For a helper that must yield while a graph runs and not after: a figure worker at nice 19
    behind any other load of a shared machine drew one case's figures in 68 s.
    """
    tid = threading.get_native_id()

    def wait() -> None:
        event.wait()
        _set_group_nice(nice)
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError:  # not privileged: the group's level is what was restored
            pass

    thread = threading.Thread(target=wait, name="rejoin-graph", daemon=True)
    thread.start()
    return thread


def apply_realtime(settings: RealtimeSettings) -> list[str]:
    """Apply ``settings`` to every thread of this process; one line per refusal.

    Returns
    -------
    list of str
        What the OS refused (empty when everything was applied).
    """
    notes: list[str] = []
    tids = [int(t) for t in os.listdir("/proc/self/task")]
    if settings.priority:
        notes += _for_threads(tids, "SCHED_FIFO priority " + str(settings.priority),
                              lambda tid: os.sched_setscheduler(
                                  tid, os.SCHED_FIFO, os.sched_param(settings.priority)))
    if settings.cpus:
        notes += _for_threads(tids, f"CPU affinity {format_cpus(settings.cpus)}",
                              lambda tid: os.sched_setaffinity(tid, settings.cpus))
    if settings.lock_memory:
        note = _lock_memory()
        if note:
            notes.append(note)
    return notes


def quiet_gc() -> None:
    """Collect once, freeze what survives (the set-up's objects are never scanned again), and
    turn the automatic collector off."""
    gc.collect()
    gc.freeze()
    gc.disable()


def _for_threads(tids: list[int], what: str, apply) -> list[str]:
    for tid in tids:
        try:
            apply(tid)
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except OSError as exc:
            return [f"{what} refused by the OS ({exc.strerror}); running without it"]
    return []


def _lock_memory() -> str | None:
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) != 0:
        err = ctypes.get_errno()
        return f"locking memory refused by the OS ({os.strerror(err)}); running without it"
    return None
