"""Stress the end of a run: many short lockstep runs, counting the ones that do not end cleanly.

Issue 12 item 2.  Once in a few hundred runs a node sent its final report and then did not
exit; the bringup now stops such a node 10 s after its report (``ExitWatchdog`` in
``gra_sil.endings``), after SIGUSR1 had it write its threads' tracebacks to its log, and warns
naming it.  This benchmark performs ``--runs`` short runs (``gra-sil run normal --duration 0.5
--quiet``, each on a domain leased for it), ``--jobs`` at a time, and counts:

* runs that exited non-zero;
* hung exits: runs where a node had to be stopped after its final report (the bringup's
  warning on stderr), or whose node logs hold faulthandler tracebacks (a hang the other
  watchdog caught counts here too, and as a failure);
* runs that took longer than ``--limit`` s (spawn to exit);
* leftover processes: a process of the run (``run.json``) still alive once the bringup has
  exited; they are killed so that the next runs are not disturbed;
* leftover ``/dev/shm`` files: ports of the run's domain still there after its bringup exited
  (per run), and, after the last run, segments and pool ports that no live process holds and
  that were not there before.  Both are removed, as the bringup would have.

Every run with something to report has its stderr and the faulthandler excerpts of its node
logs written to ``benchmarks/results/stress-<UTC time>.txt`` (with the counts), and its folder
kept.  The counts are printed as rows of ``make bench``'s table (:mod:`table`); the baseline of
each count is 0.  Nothing is asserted.

Usage: ``python benchmarks/bench_endings.py [--runs 300] [--jobs 2] [--duration 0.5]``
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from gra_ros.env import pick_domain_id
from gra_ros.shm import SHM_DIR, clean_stale_shm
from table import emit

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
#: What the bringup's warning says when it stopped a node after its final report
#: (``gra_sil.endings.ExitWatchdog``).
HUNG_EXIT_TEXT = "sent its final report but had not exited"
#: The first line of each thread's traceback in a faulthandler dump.
TRACEBACK_START = re.compile(r"^(?:Current thread|Thread) 0x[0-9a-f]+ \(most recent call first\)",
                             re.MULTILINE)
#: Longest excerpt kept from one log, in lines.
EXCERPT_LINES = 200
#: How long a run's processes may outlive its bringup before they count as left over.
REAP_GRACE_S = 2.0
_PORT = re.compile(r"^(?:sem\.)?fastrtps_port(\d+)(?:_el|_sl|_mutex)?$")


@dataclass
class Run:
    """One ``gra-sil run`` of the stress, and what was found after it."""

    index: int
    folder: Path
    lease: object
    proc: subprocess.Popen
    started: float = field(default_factory=time.monotonic)
    started_unix: float = field(default_factory=time.time)
    wall: float = 0.0
    hung: list[str] = field(default_factory=list)
    leftover_pids: list[str] = field(default_factory=list)
    leftover_shm: list[str] = field(default_factory=list)
    excerpts: list[str] = field(default_factory=list)

    @property
    def domain(self) -> int:
        return int(self.lease)

    @property
    def bag(self) -> Path:
        return self.folder / "run.mcap"

    @property
    def stderr_path(self) -> Path:
        return self.folder / "stderr.txt"

    def stderr(self) -> str:
        try:
            return self.stderr_path.read_text(errors="replace")
        except OSError:
            return ""

    def problems(self, limit_s: float) -> list[str]:
        out = []
        if self.proc.returncode != 0:
            out.append(f"exit status {self.proc.returncode}")
        if self.hung:
            out.append("hung exit: " + ", ".join(self.hung))
        if self.wall > limit_s:
            out.append(f"took {self.wall:.1f} s (limit {limit_s:g} s)")
        if self.leftover_pids:
            out.append("processes left: " + ", ".join(self.leftover_pids))
        if self.leftover_shm:
            out.append(f"{len(self.leftover_shm)} /dev/shm files of its domain left")
        return out


def start(index: int, work: Path, args: argparse.Namespace) -> Run:
    """Start one run on a freshly leased domain, in a session of its own."""
    lease = pick_domain_id()
    folder = work / f"run-{index:04d}"
    folder.mkdir()
    cmd = [sys.executable, "-m", "gra_sil", "run", args.scenario, "--controller",
           args.controller, "--duration", f"{args.duration:g}", "--quiet",
           "--bag", str(folder / "run.mcap"), "--domain", str(int(lease)),
           "--timeout", f"{args.timeout:g}"]
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env["OPENBLAS_NUM_THREADS"] = "1"
    with (folder / "stderr.txt").open("w") as err:
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=err,
                                start_new_session=True)
    return Run(index, folder, lease, proc)


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False
    # A pid taken over by another program since is not the run's.
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X") and b"gra_" in cmdline


def _leftover_processes(run: Run) -> list[str]:
    """The run's processes still alive ``REAP_GRACE_S`` after its bringup exited (killed)."""
    try:
        pids = json.loads((run.bag.with_suffix(".logs") / "run.json").read_text())["pids"]
    except (OSError, ValueError, KeyError):
        return []
    deadline = time.monotonic() + REAP_GRACE_S
    while any(_alive(p) for p in pids.values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = {name: pid for name, pid in pids.items() if _alive(pid)}
    for pid in left.values():
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:  # it exited meanwhile
            pass
    return [f"{name} (pid {pid})" for name, pid in left.items()]


def _domain_ports(domain: int) -> list[str]:
    """``/dev/shm`` files of the domain's RTPS ports (7400 + 250 d + 0..249)."""
    low = 7400 + 250 * domain
    try:
        names = os.listdir(SHM_DIR)
    except OSError:
        return []
    return sorted(n for n in names if (m := _PORT.match(n)) and low <= int(m.group(1)) < low + 250)


def _log_excerpts(run: Run) -> list[str]:
    """Each node log's faulthandler dump (from its first thread to the end, capped)."""
    out = []
    for log in sorted(run.bag.with_suffix(".logs").glob("*.log")):
        text = log.read_text(errors="replace")
        found = TRACEBACK_START.search(text)
        if found is None:
            continue
        lines = text[found.start():].splitlines()
        cut = f"\n    ... ({len(lines) - EXCERPT_LINES} more lines)" if (
            len(lines) > EXCERPT_LINES) else ""
        out.append(f"--- {log}\n" + "\n".join(lines[:EXCERPT_LINES]) + cut)
    return out


def judge(run: Run) -> None:
    """Everything the stress counts about a run that has exited; its lease is released."""
    run.wall = time.monotonic() - run.started
    try:
        err = run.stderr()
        run.hung = [line.split("'")[1] if line.count("'") >= 2 else line
                    for line in err.splitlines() if HUNG_EXIT_TEXT in line]
        run.excerpts = _log_excerpts(run)
        if run.excerpts and not run.hung:
            run.hung = ["tracebacks in " + ", ".join(
                e.split("\n", 1)[0].rsplit("/", 1)[-1] for e in run.excerpts)]
        run.leftover_pids = _leftover_processes(run)
        run.leftover_shm = _domain_ports(run.domain)
        if run.leftover_shm:
            clean_stale_shm(run.domain, run.started_unix)
    finally:
        run.lease.release()


def run_all(args: argparse.Namespace, work: Path) -> list[Run]:
    """``args.runs`` runs, ``args.jobs`` at a time; each judged as soon as it exits."""
    done: list[Run] = []
    running: list[Run] = []
    next_index = 0
    try:
        while next_index < args.runs or running:
            while next_index < args.runs and len(running) < args.jobs:
                running.append(start(next_index, work, args))
                next_index += 1
            time.sleep(0.05)
            for run in [r for r in running if r.proc.poll() is not None]:
                running.remove(run)
                judge(run)
                done.append(run)
                if not run.problems(args.limit) and not args.keep:
                    shutil.rmtree(run.folder, ignore_errors=True)
                if len(done) % 10 == 0 or run.problems(args.limit):
                    print(f"  {len(done):4d}/{args.runs} runs done"
                          + "".join(f"; run {run.index}: {p}" for p in run.problems(args.limit)),
                          flush=True)
            for run in running:  # far beyond the run's own --timeout: stop it
                if time.monotonic() - run.started > args.timeout + 60:
                    os.killpg(run.proc.pid, signal.SIGKILL)
    finally:
        for run in running:  # interrupted: stop what runs, as Ctrl-C at a terminal would
            os.killpg(run.proc.pid, signal.SIGINT)
        for run in running:
            try:
                run.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(run.proc.pid, signal.SIGKILL)
                run.proc.wait()
            run.lease.release()
    return done


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


def write_report(path: Path, args: argparse.Namespace, runs: list[Run], counts: dict[str, int],
                 shm_end: list[str], kept: Path | None) -> None:
    """The counts, then every run with something to report: stderr and log excerpts."""
    walls = [r.wall for r in runs]
    lines = [f"bench_endings: {len(runs)} runs of gra-sil run {args.scenario} --controller "
             f"{args.controller} --duration {args.duration:g}, {args.jobs} at a time, "
             f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}",
             f"wall time per run: mean {sum(walls) / max(1, len(walls)):.2f} s, p50 "
             f"{_percentile(walls, 0.5):.2f} s, p95 {_percentile(walls, 0.95):.2f} s, max "
             f"{max(walls, default=float('nan')):.2f} s",
             *(f"{name}: {value}" for name, value in counts.items()),
             *([f"run folders kept under {kept}"] if kept else []), ""]
    if shm_end:
        lines += ["/dev/shm files left after the last run (removed):", *shm_end, ""]
    for run in runs:
        problems = run.problems(args.limit)
        if not problems:
            continue
        err = run.stderr().strip().splitlines()
        lines += [f"=== run {run.index} (domain {run.domain}, {run.wall:.1f} s): "
                  + "; ".join(problems), f"folder: {run.folder}", "stderr (last 20 lines):",
                  *err[-20:], *run.excerpts, *(["shm left:", *run.leftover_shm]
                                               if run.leftover_shm else []), ""]
    path.write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=300, help="how many runs (default 300)")
    ap.add_argument("--jobs", type=int, default=2, help="runs at once (default 2)")
    ap.add_argument("--duration", type=float, default=0.5, help="simulated s per run")
    ap.add_argument("--scenario", default="normal")
    ap.add_argument("--controller", default="ftc", choices=("ftc", "sof", "ol"))
    ap.add_argument("--limit", type=float, default=20.0,
                    help="a run longer than this (s, spawn to exit) is counted")
    ap.add_argument("--timeout", type=float, default=120.0, help="each run's --timeout (s)")
    ap.add_argument("--keep", action="store_true", help="keep every run's folder")
    # run_all.py passes the arguments after its "--" to every benchmark it runs.
    args, ignored = ap.parse_known_args(argv)
    if ignored:
        print(f"bench_endings: ignoring {ignored} (arguments of other benchmarks)")
    if args.runs < 1 or args.jobs < 1:
        ap.error("--runs and --jobs must be >= 1")
    shm_before = set(os.listdir(SHM_DIR)) if SHM_DIR.is_dir() else set()
    bench_start = time.time()
    work = Path(tempfile.mkdtemp(prefix="gra-sil-stress-"))
    t0 = time.monotonic()
    runs = run_all(args, work)
    elapsed = time.monotonic() - t0
    # Once no run of ours is left, nobody holds what a run of ours left: any domain id will do
    # for the segments and the port pool, which all domains share.
    shm_end = [n for n in clean_stale_shm(runs[0].domain if runs else 1, bench_start)
               if n not in shm_before]
    counts = {
        "runs that exited non-zero": sum(r.proc.returncode != 0 for r in runs),
        "hung exits (a node stopped after its final report)": sum(bool(r.hung) for r in runs),
        f"runs longer than {args.limit:g} s": sum(r.wall > args.limit for r in runs),
        "leftover processes": sum(len(r.leftover_pids) for r in runs),
        "leftover /dev/shm files": sum(len(r.leftover_shm) for r in runs) + len(shm_end),
    }
    units = ("runs", "runs", "runs", "processes", "files")
    RESULTS.mkdir(exist_ok=True)
    report = RESULTS / f"stress-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}.txt"
    keep = args.keep or any(r.problems(args.limit) for r in runs)
    write_report(report, args, runs, counts, shm_end, work if keep else None)
    if not keep:
        shutil.rmtree(work, ignore_errors=True)
    n = len(runs)
    print(f"{n} runs in {elapsed:.0f} s ({elapsed / max(1, n):.2f} s per run, {args.jobs} at a "
          f"time); report: {report}")
    for (name, value), unit in zip(counts.items(), units, strict=True):
        print(f"  {name}: {value}")
        emit("stress endings", f"{name}, per {n} runs", value, unit, "none expected", 0,
             higher_is_better=False)
    walls = [r.wall for r in runs]
    emit("stress endings", f"wall time of one run, mean (p95 {_percentile(walls, 0.95):.2f} s)",
         sum(walls) / max(1, n), "s", "its simulated time", args.duration,
         higher_is_better=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
