"""Lockstep speed with a live Foxglove viewer connected against the same run without a server.

Baseline: ``gra-sil run lip`` in lockstep, no ``--foxglove`` (what a user runs when nobody
watches).  Figure: the same run with ``--foxglove 127.0.0.1:0`` and a viewer (the protocol's
own client library, ``@foxglove/ws-protocol`` under node: ``tests/foxglove_client``) that
subscribes to every channel as soon as the bridge listens and reads everything it is sent: the
most a viewer can ask of the bridge.  The viewer is an ordinary process at normal priority and
only counts what it gets (a real viewer's drawing would be its own cost).  The runs
alternate (without, with, without, with, ...) so that load drifting on the machine hits both
alike; each side's figure is its median steps/s (steps over the stepping time, step 0 to the
last step).  The note says how many of the run's ``/gra/plant/loads`` rows reached the viewer:
the bridge drops for a viewer rather than slow the run, so fewer than all is allowed.

Then one run paced to real time (``--speed 1``, as a person watching runs it): the share of
its loads rows that reach the same viewer.

Usage: ``python benchmarks/bench_foxglove.py [--duration 20] [--pairs 2]``
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from table import emit

CLIENT = Path(__file__).resolve().parents[1] / "tests" / "foxglove_client" / "client.mjs"


def start_viewer(info: Path) -> subprocess.Popen:
    """The protocol's own client library under node, on every channel, counting only; it
    connects once the bridge has written where it listens."""
    return subprocess.Popen(["node", str(CLIENT), f"@{info}", "*", "0", "foxglove.sdk.v1", "600"],
                            stdout=subprocess.PIPE, text=True, start_new_session=True)


def one_run(duration: float, folder: Path, watched: bool, speed: float = 0.0
            ) -> tuple[float, dict]:
    """Steps/s of one lockstep LIP/FTC run, and what its viewer received (if watched)."""
    from gra_sil.bringup import RunOptions, run_graph

    bag = folder / f"lip-{'watched' if watched else 'alone'}.mcap"
    info = bag.with_suffix(".logs") / "foxglove.json"
    info.unlink(missing_ok=True)
    proc = start_viewer(info) if watched else None
    try:
        report = run_graph(RunOptions(scenario="lip", progress=False, duration=duration,
                                      bag=bag, foxglove="127.0.0.1:0" if watched else None,
                                      speed=speed))
    finally:
        seen = {}
        if proc is not None:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            lines = proc.communicate(timeout=30)[0].splitlines()
            seen = json.loads(lines[-1]).get("counts", {}) if lines else {}
    return report.scenario.n_steps / report.wall_time, seen


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated s per run")
    ap.add_argument("--pairs", type=int, default=2, help="runs without and with, alternating")
    args, _ = ap.parse_known_args()
    alone, watched, got = [], [], []
    n_steps = int(round(args.duration * 200))
    with tempfile.TemporaryDirectory(prefix="gra-sil-bench-foxglove-") as tmp:
        for _ in range(args.pairs):
            alone.append(one_run(args.duration, Path(tmp), False)[0])
            rate, seen = one_run(args.duration, Path(tmp), True)
            watched.append(rate)
            got.append(seen.get("/gra/plant/loads", 0))
            print(f"  alone {alone[-1]:6.0f} steps/s   watched {rate:6.0f} steps/s   viewer "
                  f"got {got[-1]} of {n_steps} loads rows, {sum(seen.values())} messages",
                  flush=True)
    a, w = statistics.median(alone), statistics.median(watched)
    print(f"lockstep LIP/FTC {args.duration:g} s: alone {a:.0f} steps/s, with a viewer on every "
          f"channel {w:.0f} steps/s: {w / a:.2f}x")
    emit("foxglove live view", f"lockstep LIP/FTC {args.duration:g} s, viewer on every channel",
         w, "steps/s", "same run, no --foxglove", a,
         note=f"viewer got {min(got)}-{max(got)} of {n_steps} loads rows; median of "
              f"{args.pairs} alternating pairs")
    # Paced to real time, as a person watching runs it: how much of the run the viewer gets.
    paced = 5.0
    with tempfile.TemporaryDirectory(prefix="gra-sil-bench-foxglove-") as tmp:
        _, seen = one_run(paced, Path(tmp), True, speed=1.0)
    rows = seen.get("/gra/plant/loads", 0) / (paced * 200)
    print(f"--speed 1, {paced:g} s: the viewer got {rows:.1%} of the loads rows, "
          f"{sum(seen.values())} messages")
    emit("foxglove live view", f"--speed 1, {paced:g} s: loads rows reaching a viewer of every "
         "channel", rows, "of the run's rows", "every row", 1.0,
         note=f"{sum(seen.values())} messages in all")
    goal = "meets" if w / a >= 0.9 else "is below"
    print(f"the watched run {goal} the goal of 0.9x of the run without a server")
    return 0


if __name__ == "__main__":
    sys.exit(main())
