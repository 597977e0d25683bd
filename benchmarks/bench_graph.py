"""Lockstep graph speed against a bare four-process rclpy ring, measured in the same run.

Baseline: four processes forwarding one Float64MultiArray of 60 doubles around a ring (the
smallest graph with the same hop count as one lockstep step: plant -> observer -> controller ->
faults -> plant), with the nodes' executor and QoS.  Then the gra-sil lockstep graph on the
normal scenario with FTC (five processes plus the recorder).  Prints both rates and the ratio.

Usage: ``python benchmarks/bench_graph.py [--cycles N] [--controller ftc]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from gra_ros.env import isolated_env, pick_domain_id

HERE = Path(__file__).resolve().parent


def ring_rate(cycles: int, count: int = 4) -> float:
    with pick_domain_id() as lease:
        env = isolated_env(int(lease))
        env["OPENBLAS_NUM_THREADS"] = "1"
        procs = [
            subprocess.Popen([sys.executable, str(HERE / "ring_node.py"), str(i), str(count),
                              str(cycles)], env=env, stdout=subprocess.PIPE, text=True)
            for i in reversed(range(count))
        ]
        head = procs[-1]
        out, _ = head.communicate(timeout=600)
        for p in procs[:-1]:
            p.terminate()
            p.wait(timeout=10)
    return float(out.strip().splitlines()[-1])


def graph_rate(controller: str) -> tuple[float, float]:
    from gra_sil.bringup import RunOptions, run_graph

    report = run_graph(RunOptions(scenario="normal", controller=controller, progress=False,
                                  bag=Path("/tmp/gra-sil-bench-graph.mcap")))
    return report.steps_per_second, report.scenario.duration / report.wall_time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=4000)
    ap.add_argument("--controller", default="ftc", choices=("ftc", "sof", "ol"))
    args = ap.parse_args()
    ring = ring_rate(args.cycles)
    steps, rtf = graph_rate(args.controller)
    print(f"bare 4-process rclpy ring : {ring:8.0f} cycles/s")
    print(f"gra-sil lockstep graph    : {steps:8.0f} steps/s  (200 Hz: real-time factor {rtf:.2f},"
          f" controller {args.controller})")
    print(f"ratio graph / ring        : {steps / ring:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
