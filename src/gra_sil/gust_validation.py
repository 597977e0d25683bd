"""The DC-3 discrete-gust case of the Loads Kernel tutorial (jcl_dc3_gust_H23.py) on our builder.

``python -m gra_sil.gust_validation [--out docs/figures] [--variants]`` computes WR01's Fz, Mx
and My for H = 23 m (CS-25, 70 m/s at sea level, M3, modes 7-26, 2 % damping, DLM at Mach
0.27, 4 lags), draws them (``dc3_wr01_gust_h23.png``) and prints the table of 1-g level,
peak, minimum and their times.  ``--variants`` rebuilds the model with one modelling choice
changed at a time and prints how much each moves the peaks (the Mach variant computes new
DLM matrices, about 1-2 min here; the others reuse the cached ones).
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path
from typing import Any

import numpy as np

from gra_plant.fe_builder import build_fe_model
from gra_plant.fe_config import load_model_description
from gra_sil.gustcli import gust_response

__all__ = ["wr01_case", "table", "plot", "VARIANTS"]

DC3 = Path(__file__).resolve().parents[2] / "models" / "dc3.yaml"
COLUMNS = ("WR01.Fz", "WR01.Mx", "WR01.My")


def wr01_case(cfg: dict[str, Any], H: float = 23.0) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``t`` and WR01's Fz, Mx, My (total, N and N m) in the CS-25 gust of gradient H."""
    model = build_fe_model(cfg)
    t, names, loads, _ = gust_response(model, H)
    return t, {c: loads[:, names.index(c)] for c in COLUMNS}


def table(t: np.ndarray, series: dict[str, np.ndarray]) -> list[dict[str, float]]:
    """Per column: 1-g level, peak and its time, minimum and its time."""
    return [{"column": c, "level_1g": float(y[0]), "peak": float(y.max()),
             "t_peak": float(t[y.argmax()]), "min": float(y.min()),
             "t_min": float(t[y.argmin()])} for c, y in series.items()]


def plot(t: np.ndarray, series: dict[str, np.ndarray], path: Path) -> Path:
    """Three stacked time histories (kN, kN m) with the 1-g level dashed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 7.0), constrained_layout=True)
    FigureCanvasAgg(fig)
    units = {"WR01.Fz": "kN", "WR01.Mx": "kN m", "WR01.My": "kN m"}
    for i, (c, y) in enumerate(series.items()):
        ax = fig.add_subplot(3, 1, i + 1)
        ax.plot(t, y / 1e3, lw=1.5)
        ax.axhline(y[0] / 1e3, ls="--", lw=0.8, color="grey", label="1 g")
        ax.set_ylabel(f"{c} ({units[c]})")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.set_title("DC-3, CS-25 gust H = 23 m, 70 m/s, sea level, M3 (WR01, basic axes)")
            ax.legend(loc="upper right")
    ax.set_xlabel("t (s), gust front at x = 0 at t = 0")
    fig.savefig(path, dpi=110)
    return path


def _set(cfg: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(cfg)
    node = out
    keys = dotted.split(".")
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return out


#: One modelling choice changed at a time: label -> (dotted key, value).
VARIANTS: dict[str, tuple[str, Any]] = {
    "lag roots 0.05, 0.2, 0.6, 1.5": ("aero.lag_roots", [0.05, 0.2, 0.6, 1.5]),
    "2 lags (0.1, 0.6)": ("aero.lag_roots", [0.1, 0.6]),
    "10 elastic modes (7-16)": ("structure.elastic_modes", [7, 16]),
    "0.5 % modal damping": ("structure.damping", 0.005),
    "gust taps 0.25 m, Pade 5 ms": ("aero.gust_tap_spacing", 0.25),
    "input filter 400 Hz": ("aero.input_filter_hz", 400.0),
    "DLM at the flight Mach 0.206": ("flight.mach", 0.206),
}


def _change(row: dict[str, float], base: dict[str, float], key: str) -> str:
    """Change of the increment from 1 g to ``key`` (peak or min), % and the time shift."""
    inc, inc0 = row[key] - row["level_1g"], base[key] - base["level_1g"]
    return f"{100 * (inc / inc0 - 1):+.1f} % ({row['t_' + key] - base['t_' + key]:+.2f} s)"


def variants(cfg: dict[str, Any], base: list[dict[str, float]]) -> list[str]:
    """Lines: per variant the change of each column's up and down increments from 1 g (peak
    and minimum minus the 1-g level) against ``base``, in % and seconds."""
    lines = []
    for label, (key, value) in VARIANTS.items():
        c2 = _set(cfg, key, value)
        if key == "aero.lag_roots":
            c2 = _set(c2, "aero.n_lags", len(value))
        if key == "aero.gust_tap_spacing":
            c2 = _set(c2, "aero.pade_max_delay", 0.005)
        t0 = time.perf_counter()
        rows = table(*wr01_case(c2))
        parts = [f"{r['column'][5:]} up {_change(r, b, 'peak')}, down {_change(r, b, 'min')}"
                 for r, b in zip(rows, base, strict=True)]
        lines.append(f"{label}: " + "; ".join(parts) + f"  [{time.perf_counter() - t0:.0f} s]")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gra_sil.gust_validation")
    ap.add_argument("--out", default="docs/figures", help="folder of the figure")
    ap.add_argument("--variants", action="store_true", help="also the modelling-choice study")
    args = ap.parse_args(argv)
    cfg = load_model_description(DC3)
    t, series = wr01_case(cfg)
    rows = table(t, series)
    print("| WR01 | 1 g | peak | at t (s) | minimum | at t (s) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        s = 1e3
        print(f"| {r['column'][5:]} (k{'N' if r['column'].endswith('Fz') else 'N m'}) | "
              f"{r['level_1g'] / s:.2f} | {r['peak'] / s:.2f} | {r['t_peak']:.2f} | "
              f"{r['min'] / s:.2f} | {r['t_min']:.2f} |")
    print(f"figure: {plot(t, series, Path(args.out) / 'dc3_wr01_gust_h23.png')}")
    if args.variants:
        for line in variants(cfg, rows):
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
