"""Lockstep graph speed against a bare four-process rclpy ring, measured in the same run.

Baseline: four processes forwarding one Float64MultiArray of 120 doubles around a ring (the
smallest graph with the same hop count as one lockstep step: plant -> observer -> controller ->
faults -> plant), with the nodes' executor, QoS and raw-bytes form: the best a user could get
from rclpy for this exchange.  Then the gra-sil lockstep graph (five processes plus the
recorder, every topic recorded) on the LIP case with FTC.

Second baseline, the transport's share: the same ring carrying the graph's message pattern,
each node publishing as many messages per cycle as its graph node does per step (12 in all:
the plant's five with ``/clock``, the observer's three, the controller's and the faults' two)
and a fifth process taking every one, as the recorder does.  It does no computation, so the
graph's ratio to it is what the nodes' own work costs; its ratio to the bare ring is what
recording every topic over DDS costs.

Figures:
* steady-state steps/s: the steps of a long run minus a short run, over the difference of their
  stepping times, against the ring's cycles/s;
* ``gra-sil run`` of the short run as a user starts it: the time from the command to step 0 plus
  from the last step to the command's exit (from the plant's log stamps), against the ring's
  own start and stop (its wall time minus its cycles at its rate); the wall time in all noted;
* two long runs started together (as ``make run`` does): each one's steps/s against one alone;
* the same steady state and ``gra-sil run`` timeline with ``--compose`` (the four nodes in one
  process), against the ring and against the default layout measured in the same run.

Usage: ``python benchmarks/bench_graph.py [--short 10] [--long 40] [--cycles 20000]``
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path

from gra_ros.env import isolated_env, pick_domain_id
from table import emit

HERE = Path(__file__).resolve().parent


#: The lockstep chain, in the order a step passes through it.
CHAIN: tuple[str, ...] = ("plant", "observer", "controller", "faults")
#: A ring that has not gone round ``--cycles`` times by then is stuck (s).
RING_TIMEOUT_S = 600.0


def graph_pattern() -> list[int]:
    """Per ring node (in :data:`CHAIN` order), how many messages the graph node publishes per
    step besides the one the next node waits for: its other data topics, and the plant's
    ``/clock``."""
    from gra_contract.topics import published_by

    return [len(published_by(name)) - 1 + (name == "plant") for name in CHAIN]


def ring(cycles: int, priority: int, extras: list[int] | None = None) -> tuple[float, float]:
    """The ring's cycles/s and its whole wall time (spawn to exit), its nodes scheduled as the
    graph's (SCHED_FIFO ``priority``, 0: normal).  With ``extras``, each node also publishes
    that many more messages per cycle and a fifth process takes every message (the graph's
    message pattern, the recorder's part included)."""
    count = len(CHAIN)
    with pick_domain_id() as lease:
        env = isolated_env(int(lease))
        env["OPENBLAS_NUM_THREADS"] = "1"
        start = time.perf_counter()
        node = [sys.executable, str(HERE / "ring_node.py")]
        procs = []
        if extras:
            procs.append(subprocess.Popen([*node, "tap", str(count),
                                           ",".join(map(str, extras)), "120", str(priority)],
                                          env=env, stdout=subprocess.DEVNULL))
        procs += [
            subprocess.Popen([*node, str(i), str(count), str(cycles), "120", str(priority),
                              str(extras[i] if extras else 0), str(int(bool(extras)))],
                             env=env, stdout=subprocess.PIPE, text=True)
            for i in reversed(range(count))
        ]
        head = procs[-1]
        try:
            out, _ = head.communicate(timeout=RING_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            out = None
        wall = time.perf_counter() - start
        for p in procs:
            p.terminate()
            p.wait(timeout=10)
    if not out or head.returncode != 0:
        what = "with the graph's messages " if extras else ""
        raise SystemExit(f"bench_graph: the ring {what}did not complete {cycles} cycles "
                         + (f"within {RING_TIMEOUT_S:g} s" if out is None
                            else f"(exit status {head.returncode})"))
    return float(out.strip().splitlines()[-1]), wall


def graph_run(duration: float, controller: str, compose: bool = False) -> tuple[int, float]:
    """Steps and wall time of one lockstep run of the LIP case."""
    from gra_sil.bringup import RunOptions, run_graph

    report = run_graph(RunOptions(scenario="lip", controller=controller, progress=False,
                                  duration=duration, compose=compose,
                                  bag=Path(f"/tmp/gra-sil-bench-graph-{duration:g}.mcap")))
    return report.scenario.n_steps, report.wall_time


_ONE_RUN = """
import json, sys
from pathlib import Path
from gra_sil.bringup import RunOptions, run_graph
r = run_graph(RunOptions(scenario="lip", progress=False, duration=float(sys.argv[1]),
                         bag=Path(sys.argv[2])))
print(json.dumps([r.scenario.n_steps, r.wall_time]))
"""


def two_at_once(duration: float) -> list[float]:
    """Steps/s of each of two lockstep runs started together (as ``make run`` does)."""
    procs = [subprocess.Popen([sys.executable, "-c", _ONE_RUN, str(duration),
                               f"/tmp/gra-sil-bench-pair-{i}.mcap"],
                              stdout=subprocess.PIPE, text=True) for i in range(2)]
    rates = []
    for p in procs:
        out, _ = p.communicate(timeout=600)
        n, wall = json.loads(out.strip().splitlines()[-1])
        rates.append(n / wall)
    return rates


def cli_timeline(duration: float, compose: bool = False) -> tuple[float, float, float]:
    """``gra-sil run`` as a user starts it: (wall time in all, seconds from the command to
    step 0, seconds from the last step to the command's exit), from the plant's log stamps."""
    bag = Path(f"/tmp/gra-sil-bench-cli-{duration:g}.mcap")
    start = time.time()
    subprocess.run([str(Path(sys.executable).with_name("gra-sil")), "run", "lip", "--duration",
                    str(duration), "--bag", str(bag), "--quiet", *(["--compose"] * compose)],
                   check=True, stdout=subprocess.DEVNULL)
    end = time.time()
    log = (bag.with_suffix(".logs") / ("container.log" if compose else "plant.log")).read_text()
    stamps = {what: float(m.group(1)) for what, pattern in
              (("first", r"\[(\d+\.\d+)\] \[gra_plant\]: all nodes ready"),
               ("last", r"\[(\d+\.\d+)\] \[gra_plant\]: last step done"))
              if (m := re.search(pattern, log))}
    return end - start, stamps["first"] - start, end - stamps["last"]


def steady_state(args: argparse.Namespace, compose: bool = False) -> tuple[float, float]:
    """Steady-state steps/s (the long run minus the short run) and the long run's own rate."""
    n_s, w_s = graph_run(args.short, args.controller, compose=compose)
    n_l, w_l = graph_run(args.long, args.controller, compose=compose)
    return (n_l - n_s) / (w_l - w_s), n_l / w_l


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=20000)
    ap.add_argument("--short", type=float, default=10.0, help="short run, simulated s")
    ap.add_argument("--long", type=float, default=40.0, help="long run, simulated s")
    ap.add_argument("--controller", default="ftc", choices=("ftc", "sof", "ol"))
    args = ap.parse_args()
    if not 0 < args.short < args.long:
        ap.error("need 0 < --short < --long")
    from gra_sil.bringup import choose_priority

    priority = choose_priority(None, "lockstep")
    ring_rate, ring_wall = ring(args.cycles, priority)
    pattern = graph_pattern()
    pattern_rate, _ = ring(args.cycles, priority, pattern)
    steady, solo = steady_state(args)
    ring_overhead = ring_wall - args.cycles / ring_rate
    print(f"bare 4-process rclpy ring : {ring_rate:8.0f} cycles/s, start+stop "
          f"{ring_overhead:.2f} s")
    print(f"lockstep graph, steady    : {steady:8.0f} steps/s ({args.long:g} s run minus "
          f"{args.short:g} s run, LIP/{args.controller})")
    print(f"ring, graph's messages    : {pattern_rate:8.0f} cycles/s ({sum(pattern) + 4} "
          f"messages per cycle, {pattern} extra per node, all taken by a fifth process)")
    emit("lockstep graph", f"steady state, LIP/{args.controller}", steady, "steps/s",
         "bare 4-process ring", ring_rate)
    emit("lockstep graph", f"steady state, LIP/{args.controller}", steady, "steps/s",
         "ring with the graph's messages and a recorder's subscriptions", pattern_rate,
         note="the same transport work per step, no computation")
    wall, to_step0, to_exit = cli_timeline(args.short)
    print(f"gra-sil run, {args.short:g} s     : wall {wall:.2f} s in all, step 0 after "
          f"{to_step0:.2f} s, exit {to_exit:.2f} s after the last step")
    emit("lockstep graph", f"gra-sil run {args.short:g} s: command to step 0 + last step to exit",
         to_step0 + to_exit, "s", "bare ring's own start + stop", ring_overhead,
         higher_is_better=False,
         note=f"step 0 after {to_step0:.2f} s, exit {to_exit:.2f} s after; {wall:.2f} s in all")
    steady_c, _ = steady_state(args, compose=True)
    wall_c, to_step0_c, to_exit_c = cli_timeline(args.short, compose=True)
    print(f"--compose, steady         : {steady_c:8.0f} steps/s; gra-sil run {args.short:g} s: "
          f"wall {wall_c:.2f} s, step 0 after {to_step0_c:.2f} s, exit {to_exit_c:.2f} s after")
    for name, value in (("bare 4-process ring", ring_rate), ("the default layout", steady)):
        emit("lockstep graph", f"--compose: steady state, LIP/{args.controller}", steady_c,
             "steps/s", name, value)
    emit("lockstep graph", f"--compose: gra-sil run {args.short:g} s in all", wall_c, "s",
         "the default layout", wall, higher_is_better=False,
         note=f"step 0 after {to_step0_c:.2f} s, exit {to_exit_c:.2f} s after the last step")
    pair = two_at_once(args.long)
    print(f"two runs at once          : {pair[0]:8.0f} and {pair[1]:8.0f} steps/s, alone "
          f"{solo:.0f}")
    for i, rate in enumerate(pair):
        emit("lockstep graph", f"two at once, run {i + 1} ({args.long:g} s)", rate, "steps/s",
             "one alone", solo)
    return 0


if __name__ == "__main__":
    sys.exit(main())
