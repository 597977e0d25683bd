"""Flat cost: the lockstep graph's speed and memory do not depend on how long it runs.

Runs LIP/FTC through the graph for each duration (default 10, 100 and 1,000 simulated s) and
measures, per run:

* steps/s over the stepping phase (the bringup's own clock from step 0 to the last final
  report, so start-up does not favour the long runs);
* the peak resident memory (``VmHWM``) of every process, sampled every 0.2 s from ``/proc``
  while the run lasts (the peak only grows, so the last sample before exit is the peak up to
  0.2 s before the end);
* the bag's size per simulated second.

Each figure of the longer runs is printed against the shortest run's (the baseline): a ratio
near 1 means flat.  Usage: ``python benchmarks/bench_flat.py [--durations 10,100,1000]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

from table import emit

PROCESSES = ("plant", "faults", "observer", "controller", "recorder")


class PeakMemory(threading.Thread):
    """Samples ``VmHWM`` of the run's processes (from its ``run.json``) until stopped."""

    def __init__(self, log_dir: Path) -> None:
        super().__init__(daemon=True)
        self.log_dir = log_dir
        self.peak_kib: dict[str, int] = {}
        self._done = threading.Event()

    def run(self) -> None:
        pids: dict[str, int] = {}
        while not self._done.wait(0.2):
            if not pids:
                try:
                    pids = json.loads((self.log_dir / "run.json").read_text())["pids"]
                except (OSError, ValueError, KeyError):
                    continue
            for name, pid in pids.items():
                try:
                    status = Path(f"/proc/{pid}/status").read_text()
                except OSError:
                    continue
                for line in status.splitlines():
                    if line.startswith("VmHWM:"):
                        self.peak_kib[name] = max(self.peak_kib.get(name, 0),
                                                  int(line.split()[1]))

    def stop(self) -> dict[str, int]:
        self._done.set()
        self.join()
        return self.peak_kib


def one_run(duration: float) -> dict[str, float]:
    from gra_sil.bringup import RunOptions, run_graph

    bag = Path(f"/tmp/gra-sil-bench-flat-{duration:g}.mcap")
    log_dir = bag.with_suffix(".logs")
    (log_dir / "run.json").unlink(missing_ok=True)
    sampler = PeakMemory(log_dir)
    sampler.start()
    report = run_graph(RunOptions(scenario="lip", controller="ftc", progress=False,
                                  duration=duration, bag=bag, timeout=3600.0))
    peaks = sampler.stop()
    out = {"steps_per_s": report.scenario.n_steps / report.wall_time,
           "bag_kib_per_s": bag.stat().st_size / 1024 / duration}
    out.update({f"rss_{name}": peaks.get(name, float("nan")) / 1024 for name in PROCESSES})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", default="10,100,1000", help="simulated s, comma-separated")
    args = ap.parse_args()
    durations = sorted(float(d) for d in args.durations.split(","))
    results = {}
    for d in durations:
        start = time.perf_counter()
        results[d] = one_run(d)
        print(f"{d:6g} s run: {results[d]['steps_per_s']:6.0f} steps/s, bag "
              f"{results[d]['bag_kib_per_s']:.1f} KiB per simulated s, peak RSS "
              + ", ".join(f"{n} {results[d][f'rss_{n}']:.0f}" for n in PROCESSES)
              + f" MiB (wall {time.perf_counter() - start:.0f} s)", flush=True)
    base = durations[0]
    for d in durations[1:]:
        emit("flat cost", f"steps/s, {d:g} s run", results[d]["steps_per_s"], "steps/s",
             f"{base:g} s run", results[base]["steps_per_s"])
        emit("flat cost", f"bag per simulated s, {d:g} s run", results[d]["bag_kib_per_s"],
             "KiB/s", f"{base:g} s run", results[base]["bag_kib_per_s"],
             higher_is_better=False)
        for name in PROCESSES:
            emit("flat cost", f"peak RSS {name}, {d:g} s run", results[d][f"rss_{name}"],
                 "MiB", f"{base:g} s run", results[base][f"rss_{name}"],
                 higher_is_better=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
