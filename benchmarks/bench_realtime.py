"""Realtime mode: deadlines met at 200 Hz, 500 Hz and 1 kHz, against normal scheduling.

Each run is the ``normal`` case with FTC through the graph in realtime (the plant steps on its
wall-clock timer and holds the last deflection when the chain is late), as ``gra-sil run
--clock realtime`` runs it by default: SCHED_FIFO nodes with locked memory.  The baseline is the
same 200 Hz run at normal scheduling (``--rt-priority 0``), in the same benchmark run.  Each rate
is run twice: the four nodes as separate processes (the default), and in one process
(``--compose``), whose chain crosses no process boundary.

Figures per run, from the plant's final report in the bag:

* overruns: steps whose deflection came too late (held), plus timer periods skipped, as a
  percentage of the steps;
* step-start jitter p99 and max (how late a timer tick ran);
* sensor-to-deflection latency p50, p99 and max (the chain observer -> controller -> faults).

Before the graph at each rate, the machine's own floor (:mod:`platform_timer`): a bare
SCHED_FIFO loop per CPU that only sleeps to the same rate's deadlines, for the same time.  Its
worst wake-up is shown against the period: a wake-up later than a period would be a deadline
that no graph could have met on this machine.

Usage: ``python benchmarks/bench_realtime.py [--seconds 60] [--rates 200,500,1000]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import platform_timer
from table import emit


def realtime_run(rate: float, seconds: float, priority: int | None,
                 compose: bool = False) -> dict[str, float]:
    """The plant's timing figures of one realtime run (ms; overruns in % of the steps)."""
    from gra_analysis.runs import load_run
    from gra_sil.bringup import RunOptions, run_graph

    tag = ("normal-sched" if priority == 0 else "fifo") + ("-composed" if compose else "")
    bag = Path(f"/tmp/gra-sil-bench-rt-{rate:g}-{tag}.mcap")
    run_graph(RunOptions(scenario="normal", controller="ftc", clock="realtime", rate=rate,
                         duration=seconds, bag=bag, progress=False, rt_priority=priority,
                         timeout=seconds + 120.0, compose=compose))
    plant = load_run(bag).diagnostics["gra/plant"]
    steps = float(plant["step"])
    missed = float(plant["overruns_held"]) + float(plant.get("periods_skipped", 0))
    out = {"overruns_pct": 100.0 * missed / steps, "missed": missed, "steps": steps}
    for key in ("jitter_p99", "jitter_max", "latency_p50", "latency_p99", "latency_max"):
        out[key] = float(plant[f"{key}_ms"])
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated = wall s per run")
    ap.add_argument("--rates", default="200,500,1000", help="step rates in Hz, comma-separated")
    args = ap.parse_args()
    base = realtime_run(200.0, args.seconds, priority=0)
    print(f"200 Hz, normal scheduling: {base['missed']:.0f} of {base['steps']:.0f} steps missed "
          f"({base['overruns_pct']:.3f} %), jitter p99 {base['jitter_p99']:.3f} ms, latency "
          f"p99 {base['latency_p99']:.3f} ms", flush=True)
    floors = {}
    for rate, compose in ((float(r), c) for r in args.rates.split(",") for c in (False, True)):
        if rate not in floors:
            floors[rate] = floor = platform_timer.measure(rate, args.seconds)
            print(f"{rate:g} Hz, bare SCHED_FIFO timer on every CPU (no graph): "
                  f"{floor['over_period']} of {floor['wakeups']} wake-ups later than a period, "
                  f"late p99 {floor['p99_ms']:.3f} ms, max {floor['max_ms']:.2f} ms, steal "
                  f"{floor['steal_ms']:.0f} ms{platform_timer.refused_note(floor)}", flush=True)
            emit("realtime", f"{rate:g} Hz, bare timer (no graph): worst wake-up",
                 floor["max_ms"], "ms", "the period", 1e3 / rate, higher_is_better=False,
                 note=f"{floor['over_period']} of {floor['wakeups']} later than a period; "
                      f"p99 {floor['p99_ms']:.3f} ms")
        got = realtime_run(rate, args.seconds, priority=None, compose=compose)
        how = f"{rate:g} Hz{', --compose' if compose else ''}"
        print(f"{how}, SCHED_FIFO: {got['missed']:.0f} of {got['steps']:.0f} steps missed "
              f"({got['overruns_pct']:.3f} %), jitter p99 {got['jitter_p99']:.3f} ms max "
              f"{got['jitter_max']:.3f}, latency p50/p99/max {got['latency_p50']:.3f}/"
              f"{got['latency_p99']:.3f}/{got['latency_max']:.3f} ms", flush=True)
        ref = "200 Hz, normal scheduling"
        emit("realtime", f"{how}, {args.seconds:g} s: deadlines missed", got["overruns_pct"],
             "%", ref, base["overruns_pct"], higher_is_better=False,
             note=f"{got['missed']:.0f} of {got['steps']:.0f} steps")
        emit("realtime", f"{how}: step-start jitter p99", got["jitter_p99"], "ms", ref,
             base["jitter_p99"], higher_is_better=False,
             note=f"max {got['jitter_max']:.2f} ms")
        emit("realtime", f"{how}: sensor-to-deflection latency p99", got["latency_p99"],
             "ms", ref, base["latency_p99"], higher_is_better=False,
             note=f"p50 {got['latency_p50']:.2f}, max {got['latency_max']:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
