"""Flat cost: the lockstep graph's speed and memory do not depend on how long it runs.

Runs LIP/FTC through the graph for each duration (default 10, 100 and 1,000 simulated s) and
measures, per run:

* steps/s while stepping: from the plant's first report (a few steps in) to its last one
  before the final report, with the plant's own step count and clock (``step``, ``wall_s``
  of its ``/diagnostics``, read back from the bag), so neither start-up nor the end counts;
* steps/s over the first 10 simulated s and over the rest (the same reports), to tell a
  warm-up from a steady difference;
* steps/s end to end as ``gra-sil run`` prints it (``RunReport.wall_time``: from the bringup's
  ready announcement, before the nodes' handshake, to the last node's exit), which carries a
  fixed ~0.5 s of start and stop and so favours long runs; for reference only;
* the peak resident memory (``VmHWM``) of every node, sampled every 0.2 s from ``/proc``
  while the run lasts; for the recorder also its own ``VmHWM`` once its bag is closed (from
  its log), since it builds the bag's summary in its last moments, between two samples;
* the bag's size per simulated second.

Each figure of the longer runs is printed against the shortest run's (the baseline): a ratio
near 1 means flat.  Usage: ``python benchmarks/bench_flat.py [--durations 10,100,1000]``.
"""

from __future__ import annotations

import argparse
import json
import re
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


def plant_reports(bag: Path) -> list[tuple[int, float, bool]]:
    """The plant's ``(step, wall_s, final)`` reports, in order, from the bag's diagnostics."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = []
    with bag.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=["/diagnostics"]):
            for status in msg.status:
                if status.name == "gra/plant":
                    values = {kv.key: kv.value for kv in status.values}
                    out.append((int(values["step"]), float(values["wall_s"]),
                                values["final"] == "true"))
    return out


def stepping_rates(reports: list[tuple[int, float, bool]], split_step: int) -> dict[str, float]:
    """Steps/s between the plant's first and last running reports, and before / after the
    report nearest ``split_step``."""
    running = [(s, w) for s, w, final in reports if not final]
    if len(running) < 3:
        raise RuntimeError(f"only {len(running)} running plant reports in the bag")
    (s0, w0), (s1, w1) = running[0], running[-1]
    sm, wm = min(running[1:-1], key=lambda r: abs(r[0] - split_step))

    def rate(a: int, wa: float, b: int, wb: float) -> float:
        return (b - a) / (wb - wa) if wb > wa and b > a else float("nan")

    return {"steps_per_s": rate(s0, w0, s1, w1), "steps_per_s_first": rate(s0, w0, sm, wm),
            "steps_per_s_rest": rate(sm, wm, s1, w1)}


def recorder_peak_mib(log: Path) -> float:
    """The recorder's peak RSS as it printed it on exit (after closing the bag)."""
    found = re.findall(r"peak RSS ([0-9.]+) MiB", log.read_text(errors="replace"))
    return float(found[-1]) if found else float("nan")


def one_run(duration: float, folder: Path) -> dict[str, float]:
    from gra_sil.bringup import RunOptions, run_graph

    bag = folder / f"gra-sil-bench-flat-{duration:g}.mcap"
    log_dir = bag.with_suffix(".logs")
    (log_dir / "run.json").unlink(missing_ok=True)
    sampler = PeakMemory(log_dir)
    sampler.start()
    report = run_graph(RunOptions(scenario="lip", controller="ftc", progress=False,
                                  duration=duration, bag=bag, timeout=7200.0))
    peaks = sampler.stop()
    n_steps = report.scenario.n_steps
    out = stepping_rates(plant_reports(bag), round(10.0 / report.scenario.dt))
    out.update({"steps_per_s_end_to_end": n_steps / report.wall_time,
                "bag_kib_per_s": bag.stat().st_size / 1024 / duration})
    out.update({f"rss_{name}": peaks.get(name, float("nan")) / 1024 for name in PROCESSES})
    out["rss_recorder_sampled"] = out["rss_recorder"]
    # Its teardown after the print may still raise the peak a little: the larger of the two.
    printed = recorder_peak_mib(log_dir / "recorder.log")
    out["rss_recorder"] = max((p for p in (printed, out["rss_recorder_sampled"]) if p == p),
                              default=float("nan"))
    return out


def _load() -> str:
    """The 1-minute load average (the machine is shared: say how busy it was)."""
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except OSError:
        return "?"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", default="10,100,1000", help="simulated s, comma-separated")
    ap.add_argument("--dir", type=Path, default=Path("/tmp"),
                    help="folder of the bags and logs (default /tmp)")
    args = ap.parse_args()
    durations = sorted(float(d) for d in args.durations.split(","))
    results = {}
    for d in durations:
        start = time.perf_counter()
        r = results[d] = one_run(d, args.dir)
        print(f"{d:6g} s run: {r['steps_per_s']:6.0f} steps/s while stepping (first 10 s "
              f"{r['steps_per_s_first']:.0f}, the rest {r['steps_per_s_rest']:.0f}; end to end "
              f"{r['steps_per_s_end_to_end']:.0f}), bag {r['bag_kib_per_s']:.1f} KiB per "
              "simulated s, peak RSS " + ", ".join(f"{n} {r[f'rss_{n}']:.1f}" for n in PROCESSES)
              + f" MiB (recorder sampled {r['rss_recorder_sampled']:.1f}; wall "
              f"{time.perf_counter() - start:.0f} s, load {_load()})", flush=True)
    base = durations[0]
    for d in durations[1:]:
        for key, what in (("steps_per_s", "while stepping"),
                          ("steps_per_s_end_to_end", "end to end (start and stop included)")):
            emit("flat cost", f"steps/s {what}, {d:g} s run", results[d][key], "steps/s",
                 f"{base:g} s run", results[base][key])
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
