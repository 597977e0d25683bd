"""The figures of a campaign report (matplotlib, Agg): envelopes, exceedance, FTC vs SOF.

Loads are drawn in kN·m and n_z in g, as the axes say.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def plot_envelopes(env: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]], axis: str,
                   path: Path) -> Path:
    """Worst peak RBM and RTM against ``axis`` per controller (see :func:`report.envelopes`)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, load, title in ((axes[0], "rbm_peak", "wing-root bending moment"),
                            (axes[1], "rtm_peak", "wing-root torsion moment")):
        for c, loads in env.items():
            xs, ys = loads[load]
            ax.plot(xs, ys / 1e3, marker="o", ms=3, label=c.upper())
        ax.set_xlabel(f"{axis}" + (" (m)" if axis == "gust.H" else ""))
        ax.set_ylabel(f"worst peak |Δ{load[:3].upper()}| (kN·m)")
        ax.set_title(f"envelope: {title}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path)


def plot_exceedance(rows: Sequence[Mapping[str, Any]], controllers: Sequence[str],
                    limits: Mapping[str, float], path: Path) -> Path:
    """Empirical ``P(peak > x)`` per controller for RBM, RTM and n_z, limits marked."""
    plt = _plt()
    panels = (("rbm_peak", "rbm", 1e-3, "peak |ΔRBM| (kN·m)"),
              ("rtm_peak", "rtm", 1e-3, "peak |ΔRTM| (kN·m)"),
              ("nz_peak", "nz", 1.0, "peak |n_z| (g)"))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    for ax, (metric, key, scale, label) in zip(axes, panels, strict=True):
        for c in controllers:
            vals = np.sort([float(r[metric]) for r in rows
                            if r["controller"] == c and metric in r])
            if not vals.size:
                continue
            p = 1.0 - np.arange(vals.size) / vals.size
            ax.step(vals * scale, p, where="post", label=c.upper())
        if key in limits:
            ax.axvline(limits[key] * scale, color="k", ls="--", lw=1, label="limit")
        ax.set_xlabel(label)
        ax.set_ylabel("P(peak > x) over the runs")
        ax.set_ylim(0, 1.05)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path)


def plot_winloss(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """FTC against SOF per case: peak RBM and RTM, the diagonal marking a tie."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), constrained_layout=True)
    for ax, metric, label in ((axes[0], "rbm_peak", "RBM"), (axes[1], "rtm_peak", "RTM")):
        by_case: dict[int, dict[str, float]] = {}
        for r in rows:
            if metric in r:
                by_case.setdefault(int(r["case"]), {})[r["controller"]] = float(r[metric]) / 1e3
        pairs = np.array([(v["sof"], v["ftc"]) for v in by_case.values()
                          if "ftc" in v and "sof" in v]).reshape(-1, 2)
        ax.scatter(pairs[:, 0], pairs[:, 1], s=12)
        top = float(pairs.max()) * 1.05 if pairs.size else 1.0
        ax.plot([0, top], [0, top], "k--", lw=1, label="tie")
        ax.set_xlabel(f"SOF peak |Δ{label}| (kN·m)")
        ax.set_ylabel(f"FTC peak |Δ{label}| (kN·m)  (below the line: FTC wins)")
        ax.set_title(f"FTC against SOF, per case: {label}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_xlim(0, top if math.isfinite(top) else 1.0)
        ax.set_ylim(0, top if math.isfinite(top) else 1.0)
    return _save(fig, path)
