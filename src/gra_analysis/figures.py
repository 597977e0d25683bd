"""The figure types of the paper's Section 5, one PNG each, overlaying a scenario's controllers.

* wing loads (Figs. 2, 5, 8, 11-12): incremental RBM and RTM (kN·m) against time;
* flight manoeuvre (Figs. 3, 6, 9, 13): θ (°), q (°/s), α (°);
* surface amplitude and rate (Figs. 4, 7, 10, 14): deflection (°) and rate (°/s) of roa, ria,
  re with the actuator limits (±30°, ±80°/s unless the scenario says otherwise);
* fault estimates (this project's addition): l̂ against l and f̂_a against f_a (°) of the
  faulted surfaces (all three when none is faulted: the estimates should then stay healthy),
  and, from ``/gra/observer/diagnosis``, the identified kind against the true one and the
  identified size (l, lock position, ± OFC amplitude) over the estimates, with the detection
  time marked.

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, never
through ``pyplot``, so nothing needs a display and no global state is touched.  Fault onsets are
vertical red dashed lines and the gust start a grey dotted one; the time axis starts slightly
before the first sample so that a line at t = 0 stays visible.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from gra_analysis.metrics import actuator_limits, join_steps
from gra_analysis.runs import Run, unique_labels
from gra_contract.topics import (
    DEFLECTION,
    FAULT_KINDS,
    FAULT_TRUTH,
    LOADS,
    OBSERVER_DIAGNOSIS,
    OBSERVER_FAULTS,
    SENSORS,
    SURFACES,
)

FIGURE_TYPES: tuple[str, ...] = ("wing_loads", "manoeuvre", "surfaces", "fault_estimates")
#: Fixed colours so a controller looks the same in every figure.
COLOURS: dict[str, str] = {"FTC": "tab:blue", "SOF": "tab:orange", "OL": "0.35"}
_EXTRA_COLOURS = ("tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
_STYLES: dict[str, str] = {"OL": "--"}
_ORDER = ("OL", "SOF", "FTC")  # drawn last = on top
_DPI = 110
_LIMIT_VIEW_FACTOR = 2.5  # draw a limit line inside the axes when it is within this x the data


class FigureError(ValueError):
    """Figures were asked for with no runs, runs of several scenarios or a bad figure type."""


def _deg(x: np.ndarray) -> np.ndarray:
    return np.degrees(x)


def _sorted(runs: Sequence[Run]) -> list[tuple[str, Run]]:
    rank = {name: i for i, name in enumerate(_ORDER)}
    pairs = zip(unique_labels(runs), runs, strict=True)
    return sorted(pairs, key=lambda lr: (rank.get(lr[0], -1), lr[0]))


def _colour(label: str, i: int) -> str:
    return COLOURS.get(label, _EXTRA_COLOURS[i % len(_EXTRA_COLOURS)])


def _style(label: str) -> str:
    return _STYLES.get(label.split(" ", 1)[0], "-")


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _events(runs: Sequence[Run]) -> tuple[dict[float, list[str]], float | None]:
    """Fault onsets (time -> descriptions) over all runs, and the gust start time."""
    onsets: dict[float, list[str]] = {}
    for run in runs:
        for surface, t in run.fault_onsets.items():
            text = f"{surface} {run.fault_kinds.get(surface, '')}".strip()
            key = round(t, 9)
            if text not in onsets.setdefault(key, []):
                onsets[key].append(text)
    gust = None
    for run in runs:
        start = run.scenario_value("gust.t_start")
        kind = run.scenario_value("gust.kind", "none")
        if start is not None and kind not in (None, "none"):
            try:
                gust = float(start)
            except (TypeError, ValueError):
                gust = None
            break
    return onsets, gust


def _decorate(axes: Sequence, runs: Sequence[Run]) -> list[tuple[Line2D, str]]:
    """Time limits, grid, fault-onset and gust lines on every axes; legend proxies back."""
    t0 = min(float(r.topic(LOADS.key).t[0]) for r in runs)
    t1 = max(float(r.topic(LOADS.key).t[-1]) for r in runs)
    pad = 0.015 * max(t1 - t0, 1e-9)
    onsets, gust = _events(runs)
    for ax in axes:
        ax.set_xlim(t0 - pad, t1 + pad)
        ax.grid(True, alpha=0.3)
        for t in onsets:
            ax.axvline(t, color="tab:red", ls="--", lw=1.0, alpha=0.8, zorder=0.5)
        if gust is not None:
            ax.axvline(gust, color="0.5", ls=":", lw=1.2, zorder=0.5)
    proxies: list[tuple[Line2D, str]] = []
    for t, what in sorted(onsets.items()):
        proxies.append((Line2D([], [], color="tab:red", ls="--", lw=1.0),
                        f"fault onset t = {t:g} s ({', '.join(what)})"))
    if gust is not None:
        proxies.append((Line2D([], [], color="0.5", ls=":", lw=1.2), f"gust start t = {gust:g} s"))
    return proxies


def _legend(fig: Figure, handles: list, labels: list[str]) -> None:
    # Below the axes: above them it would collide with the title under constrained layout.
    ncol = min(len(labels), 3)
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=9, frameon=False)


def _scenario(runs: Sequence[Run]) -> str:
    if not runs:
        raise FigureError("figures need at least one run")
    names = sorted({r.scenario_name for r in runs})
    if len(names) > 1:
        raise FigureError(f"figures overlay runs of one scenario, got {names}")
    return names[0]


def _plot_runs(axes_series: Sequence[tuple], runs: Sequence[Run]) -> list[tuple[Line2D, str]]:
    """Draw ``(ax, key, column, scale)`` series for every run; legend entries back."""
    entries: list[tuple[Line2D, str]] = []
    for i, (label, run) in enumerate(_sorted(runs)):
        colour, style = _colour(label, i), _style(label)
        line = None
        for ax, key, column, transform in axes_series:
            sig = run.topic(key)
            (line,) = ax.plot(sig.t, transform(sig.column(column)), color=colour, ls=style,
                              lw=1.2, label=label)
        if line is not None:
            entries.append((line, label))
    return entries


def wing_loads_figure(runs: Sequence[Run], path: str | Path) -> Path:
    """Incremental RBM and RTM (kN·m) against time, one line per controller."""
    scenario = _scenario(runs)
    fig = _new_figure(8.0, 5.6)
    axes = fig.subplots(2, 1, sharex=True)
    # Each run's increment from its own first sample, as in the load metrics.
    entries = _plot_runs(
        [(ax, LOADS.key, name, lambda m: (m - m[0]) / 1e3)
         for ax, name in zip(axes, ("rbm", "rtm"), strict=True)], runs,
    )
    axes[0].set_ylabel("ΔRBM (kN·m)")
    axes[1].set_ylabel("ΔRTM (kN·m)")
    axes[1].set_xlabel("time t (s)")
    axes[0].set_title("wing-root bending moment (increment from trim)", fontsize=10)
    axes[1].set_title("wing-root torsional moment (increment from trim)", fontsize=10)
    proxies = _decorate(axes, runs)
    _finish(fig, entries + proxies, f"{scenario}: wing loads")
    return _save(fig, path)


def manoeuvre_figure(runs: Sequence[Run], path: str | Path) -> Path:
    """Sensed pitch angle (°), pitch rate (°/s) and angle of attack (°) against time."""
    scenario = _scenario(runs)
    fig = _new_figure(8.0, 7.0)
    axes = fig.subplots(3, 1, sharex=True)
    entries = _plot_runs(
        [(axes[0], SENSORS.key, "theta", _deg), (axes[1], SENSORS.key, "q", _deg),
         (axes[2], SENSORS.key, "alpha", _deg)], runs,
    )
    for ax, text in zip(axes, ("pitch angle θ (°)", "pitch rate q (°/s)",
                               "angle of attack α (°)"), strict=True):
        ax.set_ylabel(text)
    axes[2].set_xlabel("time t (s)")
    proxies = _decorate(axes, runs)
    _finish(fig, entries + proxies, f"{scenario}: flight manoeuvre (IMU sensors)")
    return _save(fig, path)


def _limit_lines(ax, limit: float, data_peak: float) -> bool:
    """Draw ±limit when it is in view, i.e. not far above the data (the legend says so)."""
    if limit <= _LIMIT_VIEW_FACTOR * max(data_peak, 1e-12):
        for sign in (1.0, -1.0):
            ax.axhline(sign * math.degrees(limit), color="tab:red", lw=1.0, ls="-.", alpha=0.9)
        return True
    return False


def surfaces_figure(runs: Sequence[Run], path: str | Path) -> Path:
    """Deflection (°) and rate (°/s) of roa, ria, re with the actuator limits."""
    scenario = _scenario(runs)
    fig = _new_figure(11.0, 8.0)
    axes = fig.subplots(3, 2, sharex=True)
    series = []
    for row, s in enumerate(SURFACES):
        series.append((axes[row, 0], DEFLECTION.key, s, _deg))
        series.append((axes[row, 1], DEFLECTION.key, f"{s}_rate", _deg))
    entries = _plot_runs(series, runs)
    max_defl, max_rate = actuator_limits(runs[0])
    drawn = []
    for row, s in enumerate(SURFACES):
        peak_d = max(float(np.max(np.abs(r.column(DEFLECTION.key, s)))) for r in runs)
        peak_r = max(float(np.max(np.abs(r.column(DEFLECTION.key, f"{s}_rate")))) for r in runs)
        drawn.append(_limit_lines(axes[row, 0], max_defl, peak_d))
        drawn.append(_limit_lines(axes[row, 1], max_rate, peak_r))
        axes[row, 0].set_ylabel(f"δ_{s} (°)")
        axes[row, 1].set_ylabel(f"dδ_{s}/dt (°/s)")
    axes[0, 0].set_title("surface deflection (°)", fontsize=10)
    axes[0, 1].set_title("surface rate (°/s)", fontsize=10)
    for ax in axes[2]:
        ax.set_xlabel("time t (s)")
    proxies = _decorate(axes.ravel(), runs)
    all_drawn = all(drawn)
    share = 100.0 / _LIMIT_VIEW_FACTOR
    proxies.append((Line2D([], [], color="tab:red", lw=1.0, ls="-."),
                    f"actuator limits ±{math.degrees(max_defl):g}°, ±{math.degrees(max_rate):g}°/s"
                    + (" (left out where the data stay below " f"{share:.0f} % of them)"
                       if not all_drawn else "")))
    _finish(fig, entries + proxies, f"{scenario}: surface amplitude and rate")
    return _save(fig, path)


def fault_estimates_figure(runs: Sequence[Run], path: str | Path) -> Path | None:
    """l̂ vs l and f̂_a vs f_a (°) per faulted surface; ``None`` if no run has estimates."""
    scenario = _scenario(runs)
    usable = [r for r in runs if r.has(OBSERVER_FAULTS.key) and r.has(FAULT_TRUTH.key)]
    if not usable:
        return None
    faulted = [s for s in SURFACES if any(s in r.fault_onsets for r in usable)] or list(SURFACES)
    n_rows = 3 if any(r.has(OBSERVER_DIAGNOSIS.key) for r in usable) else 2
    fig = _new_figure(max(4.2 * len(faulted), 6.5), 3.1 * n_rows)
    axes = np.atleast_2d(fig.subplots(n_rows, len(faulted), sharex=True, squeeze=False))
    quantities = (("l_hat", "l", 1.0), ("fa_hat", "fa", math.degrees(1.0)))
    # One black truth line when every run saw the same truth (LOE), else one per run.
    truths = [r.topic(FAULT_TRUTH.key) for r in usable]
    shared = all(
        len(tr) == len(truths[0]) and np.allclose(tr.data, truths[0].data, atol=1e-12)
        for tr in truths
    )
    entries: list[tuple[Line2D, str]] = []
    truth_entries: list[tuple[Line2D, str]] = []
    for i, (label, run) in enumerate(_sorted(usable)):
        colour = _colour(label, i)
        est, truth = run.topic(OBSERVER_FAULTS.key), run.topic(FAULT_TRUTH.key)
        ie, it = join_steps(est, truth)
        line = truth_line = None
        for col, s in enumerate(faulted):
            for row, (hat, true, scale) in enumerate(quantities):
                ax = axes[row, col]
                if not shared or i == 0:
                    # Thin solid: a dotted line turns into noise on an oscillating truth (OFC).
                    (truth_line,) = ax.plot(
                        truth.t[it], truth.column(f"{s}_{true}")[it] * scale,
                        color="black" if shared else colour, ls="-", lw=0.9, alpha=0.65,
                        zorder=1.5,
                    )
                (line,) = ax.plot(est.t[ie], est.column(f"{hat}_{s}")[ie] * scale,
                                  color=colour, ls=_style(label), lw=1.2)
        entries.append((line, f"{label} estimate"))
        if truth_line is not None and (not shared or i == 0):
            truth_entries.append((truth_line, "truth" if shared else f"{label} truth"))
        if n_rows == 3 and run.has(OBSERVER_DIAGNOSIS.key):
            entries += _diagnosis_overlay(axes, faulted, run, colour, label, i == 0)
    entries += truth_entries
    for col, s in enumerate(faulted):
        axes[0, col].set_title(f"surface {s}", fontsize=10)
        axes[0, col].set_ylabel(f"effectiveness l_{s} (-)")
        axes[1, col].set_ylabel(f"additive fault f_a,{s} (°)")
        if n_rows == 3:
            axes[2, col].set_ylabel("kind (0 healthy, 1 LIP, 2 LOE,\n3 OFC liq., 4 OFC sol.)",
                                    fontsize=8)
            axes[2, col].set_ylim(-1.4, 4.4)
        axes[-1, col].set_xlabel("time t (s)")
    proxies = _decorate(axes.ravel(), usable)
    _finish(fig, entries + proxies, f"{scenario}: fault estimates against truth")
    return _save(fig, path)


def _diagnosis_overlay(axes, faulted: Sequence[str], run: Run, colour: str, label: str,
                       with_truth: bool) -> list[tuple[Line2D, str]]:
    """The diagnosis of one run over the fault-estimate axes: the identified l (dashed) on
    row 0, the lock position and the ± OFC amplitude (dash-dot) on row 1, the identified kind
    against the true one on row 2 (-1: detected, kind not yet identified), and a vertical
    dotted line at the detection time."""
    diag = run.topic(OBSERVER_DIAGNOSIS.key)
    truth = run.topic(FAULT_TRUTH.key)
    entries: list[tuple[Line2D, str]] = []
    deg = math.degrees(1.0)
    for col, s in enumerate(faulted):
        t, kind = diag.t, diag.column(f"{s}_kind")
        axes[0, col].plot(t, diag.column(f"{s}_l"), color=colour, ls="--", lw=1.0)
        size = np.where(kind == FAULT_KINDS["lip"], diag.column(f"{s}_lock"), np.nan) * deg
        amp = np.where(kind >= FAULT_KINDS["ofc_liquid"], diag.column(f"{s}_amplitude"),
                       np.nan) * deg
        axes[1, col].plot(t, size, color=colour, ls="-.", lw=1.3)
        for sign in (1.0, -1.0):
            axes[1, col].plot(t, sign * amp, color=colour, ls="-.", lw=1.0)
        (k_line,) = axes[2, col].step(t, kind, where="post", color=colour, lw=1.4)
        if with_truth:
            (true_line,) = axes[2, col].step(truth.t, truth.column(f"{s}_kind"), where="post",
                                             color="black", lw=0.9, alpha=0.65)
            if col == 0:
                entries.append((true_line, "true kind"))
        detected = diag.column(f"{s}_t_detect")
        if np.any(detected >= 0.0):
            t_det = float(detected[detected >= 0.0][0])
            for row in range(axes.shape[0]):
                axes[row, col].axvline(t_det, color=colour, ls=":", lw=1.2)
        if col == 0:
            entries.append((k_line, f"{label} diagnosis (dashed / dash-dot: identified size; "
                                    f"dotted: detection)"))
    return entries


def _finish(fig: Figure, entries: list[tuple[Line2D, str]], title: str) -> None:
    fig.suptitle(title, fontsize=12)
    _legend(fig, [h for h, _ in entries], [lab for _, lab in entries])


def _save(fig: Figure, path: str | Path) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=_DPI)
    return out


_BUILDERS = {
    "wing_loads": wing_loads_figure,
    "manoeuvre": manoeuvre_figure,
    "surfaces": surfaces_figure,
    "fault_estimates": fault_estimates_figure,
}


def scenario_figures(
    runs: Sequence[Run], out_dir: str | Path, types: Sequence[str] = FIGURE_TYPES
) -> dict[str, Path]:
    """Write every figure type for one scenario's runs as ``<out_dir>/<scenario>_<type>.png``.

    Returns
    -------
    dict
        Figure type -> written path (a type with nothing to draw is left out).

    Raises
    ------
    FigureError
        On an unknown figure type, no runs, or runs of several scenarios.
    """
    unknown = [t for t in types if t not in _BUILDERS]
    if unknown:
        raise FigureError(f"unknown figure type(s) {unknown}; known: {list(FIGURE_TYPES)}")
    scenario = _scenario(runs)
    out: dict[str, Path] = {}
    for kind in types:
        path = _BUILDERS[kind](runs, Path(out_dir) / f"{scenario}_{kind}.png")
        if path is not None:
            out[kind] = path
    return out
