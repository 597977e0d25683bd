"""Campaign throughput on Dask: 1 against 2 workers, and the per-task overhead.

What is measured (the ``smoke`` campaign by default: 20 runs of 10 s through the monolithic
loop, FTC and SOF, mixed faults and gust lengths; ``--spec`` another):

* **one process** (the baseline): the same runs, one after the other, in this process, each
  through the same function a worker calls (:func:`gra_sil.campaign.task.execute`: the loop, the
  metrics of ``gra_analysis``, the row).  That is what a user writes without Dask: a for loop.
* **1 worker** and **2 workers**: :func:`gra_sil.campaign.engine.run_campaign` on a LocalCluster
  of that many worker processes (:func:`~gra_sil.campaign.engine.local_cluster`, as
  ``gra-sil campaign`` starts it), timed from the first submission to the last row written to
  ``results.parquet`` (the cluster's start is reported apart).  Each process (this one and
  every worker) first builds the models and loads the designs once, untimed, as a campaign's
  first run on a worker does.

Figures: the speed-up of 2 workers over 1 (goal >= 1.7 on a 2-core machine), the overhead of
a campaign on 1 worker against the same runs in one process (goal <= 10 %), and the wall time
of starting the cluster.  ``--thousand`` instead runs the 1,000-run ``monte-carlo`` campaign
as ``gra-sil campaign`` does (LocalCluster of ``--workers``, cluster start included) and
prints its time and where its report is.  Nothing is asserted.

Usage: ``python benchmarks/bench_campaign.py [--spec smoke] [--thousand --workers 2]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from table import emit  # noqa: E402

NAME = "campaign"


def warm(spec_path: str) -> None:
    """Build the models and load every design of the campaign once (what a worker's first run
    pays) so that the timings compare steady states."""
    from gra_sil.campaign.spec import load_spec
    from gra_sil.campaign.task import models_for
    from gra_sil.loop import build_runtimes

    campaign = load_spec(spec_path)
    run = campaign.run(0)
    models = models_for(run.scenario)
    for controller in campaign.controllers:
        build_runtimes(run.scenario, controller, models)


def one_process(campaign) -> tuple[float, float]:
    """(wall time, summed task time) of every run done here, one after the other."""
    from gra_sil.campaign.task import TaskOptions, execute

    start = time.perf_counter()
    rows = [execute(run, TaskOptions()) for run in campaign.runs()]
    wall = time.perf_counter() - start
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        raise SystemExit(f"bench_campaign: run {bad[0]['run']} failed: {bad[0]['error']}")
    return wall, sum(r["wall_time"] for r in rows)


def on_cluster(campaign, spec_path: str, workers: int) -> tuple[float, float, float]:
    """(campaign wall time, summed task time, cluster start) on a LocalCluster."""
    from distributed import Client

    from gra_sil.campaign.engine import local_cluster, run_campaign
    from gra_sil.campaign.results import read_results

    start = time.perf_counter()
    with local_cluster(workers) as cluster, Client(cluster) as client:
        client.run(warm, spec_path)
        started = time.perf_counter() - start
        with tempfile.TemporaryDirectory() as out:
            summary = run_campaign(campaign, out, scheduler=cluster.scheduler_address,
                                   progress=False, report=False)
            rows = read_results(Path(out) / "results.parquet")[1]
    if summary.ok != campaign.n_runs:
        raise SystemExit(f"bench_campaign: {summary.ok} of {campaign.n_runs} runs ok")
    return summary.wall_s, sum(r["wall_time"] for r in rows), started


def speed(spec_path: str, repeat: int) -> None:
    """Best of ``repeat`` rounds, each round one process, 1 worker and 2 workers in turn (so a
    change of the machine's load hits all three alike)."""
    from gra_sil.campaign.spec import load_spec

    campaign = load_spec(spec_path)
    warm(spec_path)
    rounds = [(one_process(campaign), on_cluster(campaign, spec_path, 1),
               on_cluster(campaign, spec_path, 2)) for _ in range(repeat)]
    base = min(r[0][0] for r in rounds)
    one = min((r[1] for r in rounds), key=lambda x: x[0])
    two = min((r[2] for r in rounds), key=lambda x: x[0])
    n = campaign.n_runs
    dispatch = one[0] / one[1] - 1.0  # the campaign's wall beyond its tasks' own time
    print(f"{campaign.name}: {n} runs; one process {base:.2f} s, 1 worker {one[0]:.2f} s "
          f"(its tasks {one[1]:.2f} s), 2 workers {two[0]:.2f} s; cluster start "
          f"{one[2]:.2f} / {two[2]:.2f} s; load average {os.getloadavg()[0]:.1f}")
    emit(NAME, f"{n} runs ({campaign.name}), 2 workers", n / two[0], "runs/s",
         "1 worker", n / one[0], note="goal >= 1.7")
    emit(NAME, f"{n} runs ({campaign.name}), 1 worker: per-task overhead "
               f"{100 * (one[0] / base - 1):+.1f} %", n / one[0], "runs/s",
         "the same runs in one process", n / base, note="goal: ratio >= 0.91 (<= 10 %)")
    emit(NAME, f"1 worker: Dask's own share, wall beyond the tasks' time {100 * dispatch:+.1f} %",
         one[0], "s", "the tasks' summed time", one[1], higher_is_better=False)
    emit(NAME, "LocalCluster start, 2 workers (models and designs loaded)", two[2], "s",
         "one run in one process", base / n, higher_is_better=False)


def thousand(workers: int) -> None:
    from gra_sil.campaign.engine import run_campaign
    from gra_sil.campaign.spec import load_spec

    campaign = load_spec("monte-carlo")
    out = Path(tempfile.mkdtemp(prefix="gra-campaign-1000-"))
    start = time.perf_counter()
    summary = run_campaign(campaign, out, workers=workers, progress=True)
    wall = time.perf_counter() - start
    print(f"{campaign.name}: {summary.ok} ok, {summary.failed} failed, {summary.lost} lost of "
          f"{campaign.n_runs} in {wall:.1f} s with the cluster start "
          f"({summary.wall_s:.1f} s of runs); report {summary.report}")
    emit(NAME, f"{campaign.n_runs} runs (monte-carlo), {workers} workers, all in", wall, "s",
         "", float("nan"), higher_is_better=False,
         note=f"{summary.ok} ok; {campaign.n_runs / wall:.2f} runs/s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spec", default="smoke", help="campaign spec for the speed figures")
    p.add_argument("--repeat", type=int, default=2, help="best of this many rounds")
    p.add_argument("--thousand", action="store_true", help="the 1,000-run campaign instead")
    p.add_argument("--workers", type=int, default=2, help="workers of the 1,000-run campaign")
    args = p.parse_args(argv)
    if args.thousand:
        thousand(args.workers)
    else:
        speed(args.spec, args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
