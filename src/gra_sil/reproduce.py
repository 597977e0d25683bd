"""``gra-sil reproduce``: the paper's Section 5 through the node graph, then the comparison.

Every (case, controller) pair is one lockstep graph run (``gra-sil run``) recorded to
``bags/<case>-<controller>.mcap``; ``jobs`` runs go at once, each on its own leased ROS domain
so they never see each other.  As soon as every run of a case is recorded, its figures are
drawn in a background process at low priority, so the slowest part of the analysis overlaps
the remaining runs; then the replay analysis writes the metric tables and the reports.
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

from gra_analysis.progress import Progress
from gra_contract.scenario import CONTROLLERS, ScenarioError, resolve_scenario_path
from gra_ros.env import pick_domain_id
from gra_ros.realtime import rejoin_graph_when, yield_to_graph

CASES: tuple[str, ...] = ("normal", "loe", "lip", "ofc", "midflight")


class ReproduceError(RuntimeError):
    """A run failed; the message carries its last error lines."""


def check_request(cases: tuple[str, ...], controllers: tuple[str, ...], jobs: int) -> None:
    """Refuse unknown cases or controllers and a job count below 1, before anything starts.

    Raises
    ------
    ScenarioError
        Naming the flag and the bad value.
    """
    for case in cases:
        resolve_scenario_path(case)
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad:
        raise ScenarioError(f"--controllers: unknown {bad} (known: {list(CONTROLLERS)})")
    if jobs < 1:
        raise ScenarioError(f"--jobs: must be >= 1, got {jobs}")


def run_all(cases: tuple[str, ...] = CASES, controllers: tuple[str, ...] = CONTROLLERS,
            jobs: int = 2, bag_dir: Path = Path("bags"), progress: bool = True,
            timeout: float = 900.0,
            case_done: Callable[[str, list[Path]], None] | None = None) -> list[Path]:
    """Run every pair through the graph; returns the bag paths in (case, controller) order.

    ``case_done(case, bags)`` is called as soon as every controller's run of a case is done.
    """
    check_request(cases, controllers, jobs)
    bag_dir.mkdir(parents=True, exist_ok=True)
    bag_of = {(case, ctrl): bag_dir / f"{case}-{ctrl}.mcap"
              for case in cases for ctrl in controllers}
    pending = list(bag_of)
    running: list[tuple[str, str, subprocess.Popen, object, float]] = []
    waiting = {case: set(controllers) for case in cases}
    start = time.monotonic()
    status = Progress(len(bag_of), "  reproduce", unit="runs", enabled=progress)
    try:
        while pending or running:
            while pending and len(running) < jobs:
                case, ctrl = pending.pop(0)
                lease = pick_domain_id()
                cmd = [sys.executable, "-m", "gra_sil", "run", case, "--controller", ctrl,
                       "--bag", str(bag_of[case, ctrl]), "--domain", str(int(lease)), "--quiet"]
                proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                        text=True)
                running.append((case, ctrl, proc, lease, time.monotonic()))
            time.sleep(0.2)
            for item in list(running):
                case, ctrl, proc, lease, t0 = item
                name = f"{case}/{ctrl}"
                if proc.poll() is None:
                    if time.monotonic() - t0 > timeout:
                        proc.kill()
                    continue
                running.remove(item)
                lease.release()
                err = proc.stderr.read() if proc.stderr else ""
                if proc.returncode != 0:
                    raise ReproduceError(f"{name} failed (status {proc.returncode}):\n"
                                         f"{err[-3000:]}")
                waiting[case].discard(ctrl)
                if case_done is not None and not waiting[case]:
                    case_done(case, [bag_of[case, c] for c in controllers])
                status.print(f"  [{status.completed + 1:2d}/{len(bag_of)}] {name:16s} done   "
                             f"elapsed {time.monotonic() - start:6.1f} s")
                status.advance()
            names = ", ".join(f"{case}/{ctrl}" for case, ctrl, *_ in running)
            status.update(status=f"running: {names}" if names else "")
    finally:
        for _case, _ctrl, proc, lease, _t0 in running:
            proc.kill()
            lease.release()
    status.close()
    return list(bag_of.values())


def _lower_priority(runs_over) -> None:
    """Make the drawing worker yield to the graph runs: a session of its own, at nice 19,
    back to normal once ``runs_over`` is set (what is left to draw is then all that is left
    to do)."""
    os.setsid()
    yield_to_graph(19)
    rejoin_graph_when(runs_over)


def reproduce(cases: tuple[str, ...] = CASES, controllers: tuple[str, ...] = CONTROLLERS,
              jobs: int = 2, bag_dir: Path = Path("bags"), out_dir: Path = Path("reports"),
              echo: Callable[[str], None] = print):
    """All graph runs, figures drawn per case while later runs go on, then the reports.

    Returns the :class:`~gra_analysis.replay.ReplaySummary`.

    Raises
    ------
    ReproduceError
        If a graph run fails or a case's figures cannot be drawn.
    """
    from gra_analysis.replay import draw_figures, replay

    start = time.monotonic()
    pending: list[Future] = []
    # One low-priority worker: the graph runs keep the cores, drawing takes what they leave.
    runs_over = multiprocessing.Event()
    with ProcessPoolExecutor(max_workers=1, initializer=_lower_priority,
                             initargs=(runs_over,)) as pool:
        bags = run_all(cases, controllers, jobs=jobs, bag_dir=bag_dir,
                       case_done=lambda _case, paths: pending.append(
                           pool.submit(draw_figures, paths, out_dir)))
        runs_done = time.monotonic()
        runs_over.set()
        drawn: dict = {}
        for fut in pending:
            try:
                drawn.update(fut.result())
            except Exception as exc:  # noqa: BLE001 - named in the error, nothing is hidden
                raise ReproduceError(f"drawing figures failed: {type(exc).__name__}: {exc}"
                                     ) from exc
    figures_done = time.monotonic()
    summary = replay(bags, out_dir, drawn=drawn, echo=echo)
    echo(f"graph runs {runs_done - start:.0f} s, figures finished {figures_done - runs_done:.0f}"
         f" s later, reports {time.monotonic() - figures_done:.0f} s, total "
         f"{time.monotonic() - start:.0f} s")
    return summary
