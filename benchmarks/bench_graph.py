"""Lockstep graph speed against a bare four-process rclpy ring, measured in the same run.

Baseline: four processes forwarding one Float64MultiArray of 120 doubles around a ring (the
smallest graph with the same hop count as one lockstep step: plant -> observer -> controller ->
faults -> plant), with the nodes' executor, QoS and raw-bytes form: the best a user could get
from rclpy for this exchange.  Then the gra-sil lockstep graph (five processes plus the
recorder, every topic recorded) on the LIP case with FTC.

Figures:
* steady-state steps/s: the steps of a long run minus a short run, over the difference of their
  wall times, so start-up and shut-down cancel;
* whole-run steps/s of the short run (start and stop included);
* start + stop overhead: the short run's wall time minus its steps at the steady rate, against
  the ring's own (its wall time minus its cycles at its rate).

Usage: ``python benchmarks/bench_graph.py [--short 10] [--long 40] [--cycles 20000]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from gra_ros.env import isolated_env, pick_domain_id
from table import emit

HERE = Path(__file__).resolve().parent


def ring(cycles: int, count: int = 4) -> tuple[float, float]:
    """The bare ring's cycles/s and its whole wall time (spawn to exit)."""
    with pick_domain_id() as lease:
        env = isolated_env(int(lease))
        env["OPENBLAS_NUM_THREADS"] = "1"
        start = time.perf_counter()
        procs = [
            subprocess.Popen([sys.executable, str(HERE / "ring_node.py"), str(i), str(count),
                              str(cycles)], env=env, stdout=subprocess.PIPE, text=True)
            for i in reversed(range(count))
        ]
        head = procs[-1]
        out, _ = head.communicate(timeout=600)
        wall = time.perf_counter() - start
        for p in procs[:-1]:
            p.terminate()
            p.wait(timeout=10)
    return float(out.strip().splitlines()[-1]), wall


def graph_run(duration: float, controller: str) -> tuple[int, float]:
    """Steps and wall time of one lockstep run of the LIP case."""
    from gra_sil.bringup import RunOptions, run_graph

    report = run_graph(RunOptions(scenario="lip", controller=controller, progress=False,
                                  duration=duration,
                                  bag=Path(f"/tmp/gra-sil-bench-graph-{duration:g}.mcap")))
    return report.scenario.n_steps, report.wall_time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=20000)
    ap.add_argument("--short", type=float, default=10.0, help="short run, simulated s")
    ap.add_argument("--long", type=float, default=40.0, help="long run, simulated s")
    ap.add_argument("--controller", default="ftc", choices=("ftc", "sof", "ol"))
    args = ap.parse_args()
    if not 0 < args.short < args.long:
        ap.error("need 0 < --short < --long")
    ring_rate, ring_wall = ring(args.cycles)
    n_s, w_s = graph_run(args.short, args.controller)
    n_l, w_l = graph_run(args.long, args.controller)
    steady = (n_l - n_s) / (w_l - w_s)
    overhead = w_s - n_s / steady
    ring_overhead = ring_wall - args.cycles / ring_rate
    print(f"bare 4-process rclpy ring : {ring_rate:8.0f} cycles/s, start+stop "
          f"{ring_overhead:.2f} s")
    print(f"lockstep graph, steady    : {steady:8.0f} steps/s ({args.long:g} s run minus "
          f"{args.short:g} s run, LIP/{args.controller})")
    print(f"lockstep graph, {args.short:g} s run  : {n_s / w_s:8.0f} steps/s, wall {w_s:.2f} s, "
          f"start+stop {overhead:.2f} s")
    emit("lockstep graph", f"steady state, LIP/{args.controller}", steady, "steps/s",
         "bare 4-process ring", ring_rate)
    emit("lockstep graph", f"whole {args.short:g} s run", n_s / w_s, "steps/s",
         "bare 4-process ring", ring_rate)
    emit("lockstep graph", "start + stop overhead", overhead, "s", "bare ring's own",
         ring_overhead, higher_is_better=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
