"""The machine's own timer floor: how late a bare SCHED_FIFO loop wakes, with no graph running.

This is what ``cyclictest`` (rt-tests) measures, in the same process model as our nodes: one
Python process per CPU, pinned to it, at the realtime runs' SCHED_FIFO priority with locked
memory and the collector off, sleeps to absolute deadlines on ``CLOCK_MONOTONIC``
(``clock_nanosleep`` with ``TIMER_ABSTIME``, through ctypes) at the given rate and records how
late each wake-up is.  A wake-up later than one period means that nothing on that CPU could have
met that deadline, whatever the graph does: the floor that the graph's overruns are to be read
against.  The loop does no work between wake-ups, so its lateness is the kernel's and the
hypervisor's (a virtual machine's vCPU can be descheduled by its host; the kernel counts that as
steal time, reported beside the figures).

Usage: ``python benchmarks/platform_timer.py [--seconds 60] [--rates 200,1000]``.  Nothing is
asserted; ``bench_realtime.py`` runs it before the graph at each rate.
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import json
import multiprocessing as mp
import os
import sys
import time

import numpy as np

CLOCK_MONOTONIC, TIMER_ABSTIME = 1, 1


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _steal_ticks() -> list[int]:
    """Steal time per CPU (clock ticks) from ``/proc/stat``."""
    out = []
    with open("/proc/stat") as f:
        for line in f:
            name, *vals = line.split()
            if name.startswith("cpu") and name != "cpu":
                out.append(int(vals[7]))
    return out


def wake_lateness(cpu: int, rate: float, seconds: float, priority: int,
                  queue: mp.Queue) -> None:
    """Sleep to ``rate`` Hz absolute deadlines on ``cpu`` for ``seconds``, set up as a node is
    (:func:`gra_ros.realtime.apply_realtime`, :func:`~gra_ros.realtime.quiet_gc`); put the
    lateness of every wake-up (s) and what the OS refused on ``queue``."""
    from gra_ros.realtime import RealtimeSettings, apply_realtime, quiet_gc

    refused = apply_realtime(RealtimeSettings(priority=priority, cpus=(cpu,),
                                              lock_memory=True))
    quiet_gc()
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    n = int(round(rate * seconds))
    late = np.empty(n)
    period_ns = int(round(1e9 / rate))
    sleep, now = libc.clock_nanosleep, time.clock_gettime_ns
    ts = _Timespec()
    ref = ctypes.byref(ts)
    deadline = now(time.CLOCK_MONOTONIC) + period_ns
    for k in range(n):
        ts.tv_sec, ts.tv_nsec = divmod(deadline, 1_000_000_000)
        sleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ref, None)
        late[k] = (now(time.CLOCK_MONOTONIC) - deadline) * 1e-9
        deadline += period_ns
    queue.put((cpu, late.tolist(), refused))


def measure(rate: float, seconds: float, priority: int | None = None) -> dict:
    """Run :func:`wake_lateness` on every CPU of this process at once; the figures (ms).

    ``priority``: SCHED_FIFO priority, by default the one ``gra-sil run --clock realtime``
    gives its nodes."""
    if priority is None:
        from gra_sil.bringup import DEFAULT_PRIORITY

        priority = DEFAULT_PRIORITY["realtime"]
    cpus = sorted(os.sched_getaffinity(0))
    queue: mp.Queue = mp.Queue()
    steal0 = _steal_ticks()
    procs = [mp.Process(target=wake_lateness, args=(c, rate, seconds, priority, queue))
             for c in cpus]
    for p in procs:
        p.start()
    got = [queue.get() for _ in procs]
    for p in procs:
        p.join()
    steal = [b - a for a, b in zip(steal0, _steal_ticks(), strict=True)]
    late = np.concatenate([np.asarray(g[1]) for g in got])
    period = 1.0 / rate
    return {
        "rate": rate, "wakeups": int(late.size), "p50_ms": 1e3 * float(np.median(late)),
        "p99_ms": 1e3 * float(np.percentile(late, 99)), "max_ms": 1e3 * float(late.max()),
        "over_half_period": int(np.sum(late > 0.5 * period)),
        "over_period": int(np.sum(late > period)),
        "steal_ms": 1e3 * sum(steal) / os.sysconf("SC_CLK_TCK"),
        "refused": sorted({r for g in got for r in g[2]}),
    }


def refused_note(got: dict) -> str:
    """`` (refused: ...)`` when the OS refused part of the set-up, else empty: without FIFO
    priority or pinning the floor is not the realtime runs' floor."""
    return f" (refused: {'; '.join(got['refused'])})" if got["refused"] else ""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rates", default="200,1000", help="wake-up rates in Hz, comma-separated")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON only")
    args = ap.parse_args()
    for rate in (float(r) for r in args.rates.split(",")):
        got = measure(rate, args.seconds)
        if args.json:
            print(json.dumps(got))
            continue
        print(f"bare SCHED_FIFO timer, {rate:g} Hz, every CPU, {args.seconds:g} s: "
              f"{got['wakeups']} wake-ups, late p50 {got['p50_ms']:.3f} ms, p99 "
              f"{got['p99_ms']:.3f} ms, max {got['max_ms']:.2f} ms; later than half a "
              f"period {got['over_half_period']}, than a period {got['over_period']}; "
              f"steal {got['steal_ms']:.0f} ms{refused_note(got)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
