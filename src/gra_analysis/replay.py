"""``gra-sil replay``: from recorded runs to per-scenario reports.

:func:`replay` loads every file (bags and monolithic ``.npz`` runs alike), groups the runs by
scenario name, computes their metrics, prints a short table per scenario and writes, under
``out_dir``::

    index.md, metrics.json, metrics.csv          all scenarios
    <scenario>/report.md, metrics.json, metrics.csv, <scenario>_<figure>.png

A file that cannot be read is reported in one line and left out; a truncated bag is analysed
from what was recovered and flagged, and so is a run whose rows repeat steps (two runs that
shared a ROS domain), whose metrics mix two runs.  :attr:`ReplaySummary.exit_code` tells
scripts which of these happened.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from gra_analysis.figures import FigureError, scenario_figures
from gra_analysis.metrics import MetricError, MetricOptions
from gra_analysis.progress import Progress
from gra_analysis.report import (
    Comparison,
    ReportError,
    compare,
    ordered_labels,
    write_index,
    write_report,
)
from gra_analysis.runs import Run, RunError, load_run
from gra_contract.scenario import file_stem

#: Exit status: everything read completely / some bag was truncated or repeats steps / some
#: file unreadable.
EXIT_OK, EXIT_TRUNCATED, EXIT_UNREADABLE = 0, 1, 2


class ReplayError(ValueError):
    """Nothing could be analysed (no input files, or none readable).

    ``failures`` lists ``(path, reason)`` of every file that could not be read.
    """

    def __init__(self, message: str, failures: Sequence[tuple[Path, str]] = ()) -> None:
        super().__init__(message)
        self.failures = list(failures)


@dataclass
class ReplaySummary:
    """What a replay produced and what went wrong, per file."""

    out_dir: Path
    comparisons: dict[str, Comparison] = field(default_factory=dict)
    reports: dict[str, Path] = field(default_factory=dict)
    index: Path | None = None
    failures: list[tuple[Path, str]] = field(default_factory=list)
    truncated: list[tuple[Path, str]] = field(default_factory=list)
    repeated: list[tuple[Path, str]] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        if self.failures:
            return EXIT_UNREADABLE
        return EXIT_TRUNCATED if self.truncated or self.repeated else EXIT_OK


def group_by_scenario(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """Runs keyed by scenario name, in input order."""
    groups: dict[str, list[Run]] = {}
    for run in runs:
        groups.setdefault(run.scenario_name, []).append(run)
    return groups


def _fmt(value: float, scale: float = 1.0, digits: int = 1) -> str:
    return f"{value * scale:.{digits}f}" if math.isfinite(value) else "-"


def summary_table(comp: Comparison) -> str:
    """Plain-text table of the headline metrics of one scenario (display units)."""
    head = (f"{'run':<10} {'pk RBM':>8} {'red.':>6} {'pk RTM':>8} {'red.':>6} {'pk th':>6} "
            f"{'th set':>7} {'pk nz':>6} {'sat s':>6} {'rlim s':>6}")
    units = (f"{'':<10} {'kN*m':>8} {'%':>6} {'kN*m':>8} {'%':>6} {'deg':>6} {'s':>7} "
             f"{'g':>6} {'':>6} {'':>6}")
    lines = [f"scenario {comp.scenario} ({comp.case or 'no paper case'})", head, units]
    for lab in ordered_labels(comp):
        m = comp.metrics[lab]
        red = comp.reductions.get(lab, {})
        sat = sum(v for k, v in m.items() if k.endswith("_sat_time"))
        rlim = sum(v for k, v in m.items() if k.endswith("_ratelim_time"))
        settle = m["theta_settle"]
        lines.append(
            f"{lab:<10} {_fmt(m['rbm_peak'], 1e-3):>8} {_fmt(red.get('rbm_peak', math.nan)):>6} "
            f"{_fmt(m['rtm_peak'], 1e-3):>8} {_fmt(red.get('rtm_peak', math.nan)):>6} "
            f"{_fmt(m['theta_peak'], math.degrees(1.0), 3):>6} "
            f"{(_fmt(settle, 1.0, 2) if math.isfinite(settle) else 'no'):>7} "
            f"{_fmt(m['nz_peak'], 1.0, 3):>6} {_fmt(sat, 1.0, 2):>6} {_fmt(rlim, 1.0, 2):>6}"
        )
    held = [c for c in comp.claims if c.holds is not None]
    if comp.claims:
        lines.append(f"paper claims holding: {sum(c.holds is True for c in held)} of {len(held)}"
                     f" evaluated ({len(comp.claims)} listed)")
    return "\n".join(lines)


def replay(
    paths: Sequence[str | Path],
    out_dir: str | Path = "reports",
    *,
    options: MetricOptions | None = None,
    figures: bool = True,
    drawn: Mapping[str, Mapping[str, Path]] | None = None,
    echo: Callable[[str], None] = print,
    progress: bool = False,
) -> ReplaySummary:
    """Analyse recorded runs and write the reports (see the module docstring).

    Parameters
    ----------
    paths : sequence of path
        ``.mcap`` bags and/or ``.npz`` monolithic runs, any mix of scenarios and controllers.
    out_dir : path
        Root of the written reports (created).
    options : MetricOptions, optional
        Metric thresholds.
    figures : bool
        Draw the PNG figures (the slowest part).
    drawn : mapping, optional
        Figures already drawn (:func:`draw_figures`), by scenario name; those scenarios'
        figures are not drawn again.
    echo : callable
        Receives each line of progress and the tables (default ``print``).
    progress : bool
        Show a progress bar (on stderr) over the files read and the scenarios reported; the
        lines for ``echo`` then go above it.

    Raises
    ------
    ReplayError
        If ``paths`` is empty or no file could be read (with the per-file reasons).
    """
    if not paths:
        raise ReplayError("no input files given")
    out = Path(out_dir)
    summary = ReplaySummary(out_dir=out)
    with Progress(len(paths), "  replay: reading", unit="files", enabled=progress) as bar:
        runs = _read_runs(paths, summary, _above(bar, echo), bar)
    notes = [f"`{p.name}`: {why}" for p, why in (*summary.truncated, *summary.repeated)]
    notes += [f"`{p.name}` left out: {why}" for p, why in summary.failures]
    groups = group_by_scenario(runs)
    with Progress(len(groups), "  replay: reports", unit="scenarios", enabled=progress) as bar:
        for name, group in groups.items():
            _report(name, group, summary, out, options, figures, drawn, _above(bar, echo))
            bar.advance()
    if summary.comparisons:
        summary.index = write_index(summary.comparisons, summary.reports, out, notes)
        echo(f"wrote {summary.index}")
    return summary


def _above(bar: Progress, echo: Callable[[str], None]) -> Callable[[str], None]:
    """``echo``, or printing above ``bar`` when ``echo`` prints and the bar is shown."""
    return bar.print if bar.enabled and echo is print else echo


def _report(name: str, group: Sequence[Run], summary: ReplaySummary, out: Path,
            options: MetricOptions | None, figures: bool,
            drawn: Mapping[str, Mapping[str, Path]] | None, echo: Callable[[str], None]) -> None:
    """Compare one scenario's runs, draw its figures and write its report into ``summary``."""
    try:
        comp = compare(group, options)
    except (MetricError, RunError, ReportError) as exc:
        for run in group:
            summary.failures.append((run.path, f"scenario {name}: {exc}"))
        return
    scenario_dir = out / _safe(name)
    comp.figures = _figures(name, group, scenario_dir, figures, drawn, echo)
    summary.comparisons[name] = comp
    summary.reports[name] = write_report(comp, scenario_dir)
    echo("")
    echo(summary_table(comp))
    echo(f"wrote {summary.reports[name]}")


def _read_runs(paths: Sequence[str | Path], summary: ReplaySummary,
               echo: Callable[[str], None], bar: Progress) -> list[Run]:
    """Every readable run of ``paths``; unreadable and truncated files go into ``summary``.

    Raises
    ------
    ReplayError
        If no file could be read.
    """
    runs: list[Run] = []
    for raw in paths:
        path = Path(raw)
        try:
            run = load_run(path)
        except RunError as exc:
            # Reported by the caller (on stderr for the CLI), not echoed with the progress.
            summary.failures.append((path, str(exc)))
            bar.advance(failed=1)
            continue
        bar.advance()
        runs.append(run)
        note = f"; {run.recovery_note}" if run.recovery_note else ""
        echo(f"read {path.name}: scenario {run.scenario_name}, {run.label}, "
             f"{len(run.topic('plant/loads'))} rows ({run.source}){note}")
        if run.truncated:
            summary.truncated.append((path, run.recovery_note))
        elif run.repeated_rows:
            summary.repeated.append((path, run.step_note))
    if not runs:
        if len(paths) == 1:
            raise ReplayError(summary.failures[0][1], summary.failures)
        raise ReplayError(f"none of the {len(paths)} files could be read", summary.failures)
    return runs


def _figures(name: str, group: Sequence[Run], scenario_dir: Path, draw: bool,
             drawn: Mapping[str, Mapping[str, Path]] | None, echo: Callable[[str], None]
             ) -> dict[str, Path]:
    """The figures of one scenario: already drawn, drawn now, or none (failure echoed)."""
    if drawn is not None and name in drawn:
        return dict(drawn[name])
    if not draw:
        return {}
    try:
        return scenario_figures(group, scenario_dir)
    except (FigureError, RunError) as exc:
        echo(f"warning: scenario {name}: figures not drawn: {exc}")
        return {}


def draw_figures(paths: Sequence[str | Path], out_dir: str | Path = "reports"
                 ) -> dict[str, dict[str, Path]]:
    """Draw the figures of some runs as :func:`replay` would, without the reports.

    ``gra-sil reproduce`` calls this in a background process as soon as every run of a case is
    recorded, so that drawing overlaps the remaining graph runs; it then passes the result to
    :func:`replay` as ``drawn``.

    Raises
    ------
    RunError, FigureError
        If a file cannot be read or its figures cannot be drawn.
    """
    runs = [load_run(Path(p)) for p in paths]
    return {name: scenario_figures(group, Path(out_dir) / _safe(name))
            for name, group in group_by_scenario(runs).items()}


def _safe(name: str) -> str:
    """A scenario name usable as a directory name."""
    return file_stem(name)
