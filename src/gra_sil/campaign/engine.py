"""Run a campaign on Dask: a ``LocalCluster`` by default, or an existing scheduler.

The driver (this module, in the ``gra-sil campaign`` process) expands the spec into runs,
submits them to the cluster a window at a time (so neither the scheduler nor the driver holds
a million tasks), gathers each row as it completes, and writes ``results.parquet``
(:class:`gra_sil.campaign.results.ResultStore`).  Dask does the scheduling: a worker that dies has
its tasks run elsewhere (``distributed.scheduler.allowed-failures`` times, then the run is
recorded as ``lost``); each run's task key is fixed by the campaign digest and the run index,
and rows are stored by run index, so no run is lost or written twice.

Ctrl-C stops submitting, cancels what is queued, writes the rows received so far and closes
the cluster; ``--resume`` then runs only the runs without a complete row.  The embedded
cluster's workers are started with SIGINT ignored, so a terminal's Ctrl-C (sent to the whole
process group) reaches the driver only, which shuts them down in order.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gra_analysis.progress import Progress
from gra_ros.env import default_blas_threads
from gra_sil.campaign.results import ResultsError, ResultStore
from gra_sil.campaign.spec import Campaign
from gra_sil.campaign.task import TaskOptions, execute

__all__ = ["CampaignError", "CampaignInterrupted", "CampaignSummary", "run_campaign"]

#: Tasks in flight per worker: enough to keep every worker busy between two gathers.
WINDOW_PER_WORKER = 4
#: How long ``--workers N`` with ``--scheduler`` waits for N workers to join.
WAIT_FOR_WORKERS_S = 120.0


class CampaignError(ValueError):
    """The campaign cannot start (a scheduler unreachable, an output folder in use)."""


@dataclass
class CampaignSummary:
    """What a campaign did (this invocation) and where its files are."""

    name: str
    out: Path
    total: int
    skipped: int = 0
    ok: int = 0
    failed: int = 0
    lost: int = 0
    wall_s: float = 0.0
    workers: int = 0
    cluster: str = ""
    report: Path | None = None
    interrupted: bool = False
    statuses: dict[str, int] = field(default_factory=dict)

    @property
    def done(self) -> int:
        return self.ok + self.failed + self.lost

    @property
    def results(self) -> Path:
        return self.out / "results.parquet"


class CampaignInterrupted(KeyboardInterrupt):
    """Ctrl-C during a campaign: the rows so far are written; carries the summary."""

    def __init__(self, summary: CampaignSummary) -> None:
        super().__init__("campaign interrupted")
        self.summary = summary


def task_options(campaign: Campaign, out: Path) -> TaskOptions:
    keep = out / ("bags" if campaign.through == "graph" else "runs")
    return TaskOptions(through=campaign.through,
                       keep_dir=str(keep) if campaign.keep == "bags" else None,
                       work_dir=str(out / "work"), timeout=campaign.timeout)


def run_campaign(campaign: Campaign, out: str | Path, *, scheduler: str | None = None,
                 workers: int | None = None, resume: bool = False, progress: bool = True,
                 on_row: Callable[[Mapping[str, Any]], None] | None = None,
                 flush_every_s: float = 5.0, report: bool = True) -> CampaignSummary:
    """Run every run of ``campaign`` not yet complete in ``out``; see the module docstring.

    Parameters
    ----------
    campaign : Campaign
        From :func:`gra_sil.campaign.spec.load_spec` or :func:`~gra_sil.campaign.spec.parse_spec`.
    out : path
        Folder of ``results.parquet``, ``report.md`` and the figures.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); default: a LocalCluster.
    workers : int, optional
        Worker processes of the LocalCluster (default: the usable CPUs); with ``scheduler``,
        wait until that many workers have joined.
    resume : bool
        Continue the campaign of an existing ``results.parquet`` (same spec only).
    on_row : callable, optional
        Called with each row as it arrives (embedding: live plots, custom stop rules).

    Raises
    ------
    CampaignError
        Before any run: results exist and ``resume`` is off, another spec wrote them, or the
        scheduler cannot be reached.
    CampaignInterrupted
        On Ctrl-C, after the rows so far are written.
    """
    out = Path(out)
    if workers is not None and workers < 1:
        raise CampaignError(f"--workers: must be at least 1, got {workers}")
    store = _store(campaign, out, resume, flush_every_s)
    done = store.complete()
    todo = [r.index for r in campaign.runs() if r.index not in done]
    summary = CampaignSummary(campaign.name, out, campaign.n_runs, skipped=len(done))
    started = time.perf_counter()
    with _client(scheduler, workers) as (client, where), \
            Progress(len(todo), f"campaign {campaign.name}", unit="runs", enabled=progress,
                     plain_every_s=10.0) as prog:
        summary.workers = len(client.scheduler_info().get("workers", {}))
        summary.cluster = where
        prog.print(_header(campaign, summary, len(todo), out))
        prog.print(_dashboard(client))
        try:
            _gather(client, campaign, todo, task_options(campaign, out), store, summary, prog,
                    on_row)
        except KeyboardInterrupt:
            summary.interrupted = True
            raise CampaignInterrupted(summary) from None
        finally:
            summary.wall_s = time.perf_counter() - started
            store.flush()
    if report:
        from gra_sil.campaign.report import write_report

        summary.report = write_report(campaign, out, store.path, summary)
    return summary


def _store(campaign: Campaign, out: Path, resume: bool, flush_every_s: float) -> ResultStore:
    meta = {"name": campaign.name, "digest": campaign.digest(), "runs": campaign.n_runs,
            "spec": campaign.source, "axes": list(campaign.axis_names),
            "controllers": list(campaign.controllers)}
    axis_columns = list(dict.fromkeys(c for run in campaign.runs(range(min(1, campaign.n_cases)))
                                      for c in run.values))
    store = ResultStore(out, meta, axis_columns, flush_every_s)
    if store.path.exists() and not resume:
        raise CampaignError(f"--out: {store.path} exists; add --resume to continue that "
                            f"campaign, or choose another --out")
    if out.exists() and not out.is_dir():
        raise CampaignError(f"--out: {out} exists and is not a folder")
    try:
        store.load_existing()
    except ResultsError as exc:
        raise CampaignError(str(exc)) from None
    return store  # the folder is made by the first write, once the cluster is up


def _header(campaign: Campaign, summary: CampaignSummary, todo: int, out: Path) -> str:
    resumed = f", {summary.skipped} already complete" if summary.skipped else ""
    cases = f"{campaign.n_cases} case{'s' if campaign.n_cases != 1 else ''}"
    return (f"gra-sil campaign: {campaign.name}, {campaign.n_runs} runs ({cases} "
            f"x {', '.join(campaign.controllers)}) through the {campaign.through}"
            f"{resumed}; {todo} to run on {summary.cluster}; results {out / 'results.parquet'}")


def _dashboard(client: Any) -> str:
    services = client.scheduler_info().get("services", {})
    if "dashboard" not in services:
        return "  Dask dashboard: none (the scheduler serves no dashboard)"
    plots = "" if _has_bokeh() else " (its plots need the bokeh package, not installed here)"
    return f"  Dask dashboard: {client.dashboard_link}{plots}"


@contextlib.contextmanager
def _client(scheduler: str | None, workers: int | None) -> Iterator[tuple[Any, str]]:
    """A Dask client on ``scheduler``, or on a LocalCluster started (and closed) here."""
    from distributed import Client

    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise CampaignError(f"--scheduler: cannot connect to {scheduler!r} "
                                f"({type(exc).__name__}: {exc})") from None
        try:
            if workers:
                try:
                    client.wait_for_workers(workers, timeout=WAIT_FOR_WORKERS_S)
                except TimeoutError:
                    raise CampaignError(
                        f"--workers: {workers} workers did not join {scheduler} within "
                        f"{WAIT_FOR_WORKERS_S:g} s") from None
            yield client, f"the scheduler {scheduler}"
        finally:
            client.close()
        return
    n = workers or len(os.sched_getaffinity(0))
    cluster = local_cluster(n)
    try:
        with Client(cluster) as client:
            yield client, f"a LocalCluster of {n} worker{'s' if n > 1 else ''}"
    finally:
        with _quiet():
            cluster.close()


#: Dask settings of the embedded cluster's workers.  A worker's own threads wake up often to
#: take the GIL from the run's thread: the statistical profiler samples every thread's stack
#: every 10 ms (for the dashboard's profile page), the event loop checks its health every
#: 20 ms, the memory monitor looks every 100 ms and the system monitor every 500 ms.  Measured
#: here (``benchmarks/bench_campaign.py``) the profiler cost 5-10 % of a campaign's wall time
#: and the three others together another 5-10 %; none is needed for runs of seconds, so the
#: profiler is off and the others look every 1-5 s.
WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "2s",
    "distributed.admin.system-monitor.interval": "5s",
}


def local_cluster(n: int) -> Any:
    """A LocalCluster of ``n`` single-threaded worker processes, as ``gra-sil campaign``
    starts it: one BLAS thread each (the numbers do not depend on threads), the profiler off
    (:data:`WORKER_CONFIG`), and SIGINT ignored (inherited by the workers; see the module
    docstring)."""
    import dask
    from distributed import LocalCluster

    default_blas_threads(os.environ)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with dask.config.set(WORKER_CONFIG):
            return LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                dashboard_address=":0", silence_logs=logging.ERROR)
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Closing a cluster whose workers were busy logs cancelled tasks: not news after Ctrl-C."""
    logger = logging.getLogger("distributed")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def _has_bokeh() -> bool:
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


def _gather(client: Any, campaign: Campaign, todo: list[int], options: TaskOptions,
            store: ResultStore, summary: CampaignSummary, prog: Progress,
            on_row: Callable[[Mapping[str, Any]], None] | None) -> None:
    """Submit ``todo`` a window at a time and record every row as it comes."""
    from distributed import as_completed

    digest = campaign.digest()
    window = max(8, WINDOW_PER_WORKER * max(summary.workers, 1))
    pending = iter(todo)

    def submit(index: int) -> Any:
        return client.submit(execute, campaign.run(index), options,
                             key=f"gra-run-{digest}-{index:07d}", retries=0)

    queue = as_completed([submit(i) for i in _take(pending, window)])
    try:
        for future in queue:
            row = _row(future, campaign)
            future.release()
            store.add(row)
            status = str(row.get("status"))
            summary.statuses[status] = summary.statuses.get(status, 0) + 1
            summary.ok += status == "ok"
            summary.failed += status == "failed"
            summary.lost += status == "lost"
            prog.advance(1, failed=int(status != "ok"))
            if on_row is not None:
                on_row(row)
            for index in _take(pending, 1):
                queue.add(submit(index))
    except BaseException:
        with _quiet():
            client.cancel(list(queue.futures))
        raise


def _take(it: Iterator[int], n: int) -> list[int]:
    out = []
    for _ in range(n):
        try:
            out.append(next(it))
        except StopIteration:
            break
    return out


def _row(future: Any, campaign: Campaign) -> dict[str, Any]:
    """The future's row; a run whose task could not complete (its workers kept dying, it
    could not be sent) gets a row that says so, with status ``lost``."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - KilledWorker, CancelledError, comms: all 'lost'
        run = campaign.run(int(str(future.key).rsplit("-", 1)[-1]))
        text = " ".join(str(exc).split()) or type(exc).__name__
        return {"run": run.index, "case": run.case, "controller": run.controller,
                **run.values, "status": "lost", "error": f"{type(exc).__name__}: {text}",
                "wall_time": float("nan"), "worker": ""}
