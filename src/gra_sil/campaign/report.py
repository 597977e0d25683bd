"""``report.md`` and its figures, from ``results.parquet`` alone.

* **Envelopes**: the worst peak incremental RBM and RTM over the runs at each value of the
  gust gradient H (or, without an H axis, of the first numeric axis), per controller.
* **Exceedance**: per controller, the fraction of runs whose peak exceeds each limit load of
  the spec, ``k / n``, with the 95 % Wilson score interval; and the empirical exceedance curve
  ``P(peak > x)`` over the campaign's cases.  These are probabilities over the cases the spec
  samples, not per flight hour.
* **FTC against SOF**: per case flown by both, FTC *wins* a metric when its value is lower;
  the margin is ``100 (SOF - FTC) / SOF`` per cent.
* **Worst runs**: the largest peak RBM and RTM, each with a scenario file written to
  ``rerun/`` and the ``gra-sil run`` (graph) and ``gra-sil simulate`` (loop) command that flies it
  again.

Loads are shown in kN·m and angles in degrees, as the headings say; the file holds SI.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gra_sil.campaign.results import read_results
from gra_sil.campaign.spec import Campaign
from gra_sil.campaign.task import write_scenario

#: Peak metrics compared and their display (scale from SI, unit).
PEAKS: dict[str, tuple[str, float, str]] = {
    "rbm_peak": ("peak RBM", 1e-3, "kN·m"), "rtm_peak": ("peak RTM", 1e-3, "kN·m"),
    "nz_peak": ("peak n_z", 1.0, "g"), "theta_peak": ("peak θ", math.degrees(1.0), "°"),
}
LIMIT_METRIC = {"rbm": "rbm_peak", "rtm": "rtm_peak", "nz": "nz_peak"}


def _ok(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in rows if r.get("status") == "ok"]


def _fmt(value: float, scale: float = 1.0, digits: int = 1) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value * scale:,.{digits}f}"


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion ``k / n``."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def envelope_axis(campaign: Campaign, rows: Sequence[Mapping[str, Any]]) -> str | None:
    """The axis the envelope is drawn against: ``gust.H`` if varied, else the first numeric."""
    names = [n for n in campaign.axis_names if n != "fault"]
    if "gust.H" in names:
        return "gust.H"
    for name in names:
        if rows and all(isinstance(r.get(name), int | float) for r in rows):
            return name
    return None


#: More distinct axis values than this (random campaigns) are grouped in :data:`BINS` bins.
MAX_LEVELS = 20
BINS = 10


def _levels(values: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(level of each value, the levels): the values themselves, or the centres of
    :data:`BINS` equal bins when there are more than :data:`MAX_LEVELS` of them."""
    v = np.asarray(values, dtype=float)
    distinct = np.unique(v)
    if distinct.size <= MAX_LEVELS:
        return v, distinct
    edges = np.linspace(distinct[0], distinct[-1], BINS + 1)
    index = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, BINS - 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    return centres[index], centres


def envelopes(rows: Sequence[Mapping[str, Any]], axis: str, controllers: Sequence[str]
              ) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Per controller and load, (axis levels, worst peak at each) over the ok runs (levels:
    :func:`_levels` of the axis values of all ok runs)."""
    ok = _ok(rows)
    level, levels = _levels([float(r[axis]) for r in ok]) if ok else (np.array([]),
                                                                       np.array([]))
    out: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for c in controllers:
        out[c] = {}
        for load in ("rbm_peak", "rtm_peak"):
            xs, worst = [], []
            for x in levels:
                vals = [float(r.get(load, math.nan)) for r, lv in zip(ok, level, strict=True)
                        if r["controller"] == c and lv == x]
                if vals:
                    xs.append(x)
                    worst.append(max(vals))
            out[c][load] = (np.array(xs), np.array(worst))
    return out


def win_loss(rows: Sequence[Mapping[str, Any]], metric: str) -> dict[str, Any]:
    """FTC against SOF on ``metric`` over the cases both flew (see the module docstring)."""
    by_case: dict[int, dict[str, float]] = {}
    for r in _ok(rows):
        if metric in r:
            by_case.setdefault(int(r["case"]), {})[r["controller"]] = float(r[metric])
    pairs = [(case, v["ftc"], v["sof"]) for case, v in sorted(by_case.items())
             if "ftc" in v and "sof" in v]
    margins = [(100.0 * (s - f) / s if s else math.nan, case) for case, f, s in pairs]
    tie = [abs(f - s) <= 1e-12 * max(abs(f), abs(s), 1e-300) for _, f, s in pairs]
    wins = sum(1 for (_, f, s), t in zip(pairs, tie, strict=True) if f < s and not t)
    finite = [m for m in margins if math.isfinite(m[0])]
    return {
        "cases": len(pairs), "ftc": wins, "ties": sum(tie), "sof": len(pairs) - wins - sum(tie),
        "median": float(np.median([m for m, _ in finite])) if finite else math.nan,
        "worst": min(finite) if finite else (math.nan, -1),
        "best": max(finite) if finite else (math.nan, -1),
    }


def write_report(campaign: Campaign, out: Path, results: Path, summary: Any = None) -> Path:
    """Write ``out/report.md`` with its figures and ``rerun/`` files; returns its path."""
    _, rows = read_results(results)
    lines = _head(campaign, rows, summary)
    axis = envelope_axis(campaign, _ok(rows))
    lines += _envelope_section(campaign, rows, axis, out)
    lines += _exceedance_section(campaign, rows, out)
    lines += _winloss_section(campaign, rows, out)
    lines += _worst_section(campaign, rows, out)
    lines += _failures_section(rows)
    if summary is not None and summary.done:
        rate = summary.done / summary.wall_s if summary.wall_s > 0 else math.nan
        lines += ["", f"This invocation ran {summary.done:,} runs in {summary.wall_s:,.1f} s "
                      f"({rate:,.2f} runs/s) on {summary.cluster}"
                      + (f"; {summary.skipped:,} were already complete." if summary.skipped
                         else ".")]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _head(campaign: Campaign, rows: Sequence[Mapping[str, Any]], summary: Any) -> list[str]:
    counts: dict[str, int] = {}
    for r in rows:
        counts[str(r.get("status"))] = counts.get(str(r.get("status")), 0) + 1
    status = ", ".join(f"{v:,} {k}" for k, v in sorted(counts.items()))
    missing = campaign.n_runs - len(rows)
    seed = f", seed {campaign.seed}" if campaign.sampling == "random" else ""
    lines = [f"# Campaign {campaign.name}", ""]
    if campaign.description:
        lines += [campaign.description, ""]
    lines += [
        f"- spec: `{campaign.source}` (digest {campaign.digest()}); base scenario "
        f"`{campaign.base.name}`, {campaign.base.duration:g} s at {campaign.base.rate:g} Hz, "
        f"through the {campaign.through}",
        f"- {campaign.n_runs:,} runs: {campaign.n_cases:,} cases ({campaign.sampling}"
        f"{seed}) x "
        f"{', '.join(c.upper() for c in campaign.controllers)}; axes: "
        f"{', '.join(campaign.axis_names) or 'none'}",
        f"- rows: {status or 'none'}" + (f"; {missing:,} not run yet" if missing else ""),
        "- results: `results.parquet` (one row per run, SI units)",
    ]
    return lines


def _envelope_section(campaign: Campaign, rows: Sequence[Mapping[str, Any]], axis: str | None,
                      out: Path) -> list[str]:
    lines = ["", "## Envelopes", ""]
    if axis is None:
        return lines + ["No numeric axis to draw an envelope against."]
    env = envelopes(rows, axis, campaign.controllers)
    xs = sorted({float(x) for c in env for x in env[c]["rbm_peak"][0]})
    head = " | ".join(f"{c.upper()} RBM | {c.upper()} RTM" for c in campaign.controllers)
    binned = len(xs) == BINS and len({float(r[axis]) for r in _ok(rows)}) > MAX_LEVELS
    what = f"in each of {BINS} equal bins of {axis} (bin centres)" if binned else \
        f"at each {axis}"
    lines += [f"Worst peak incremental loads over the runs {what} (kN·m):", "",
              f"| {axis} | {head} |", "|---|" + "---|---|" * len(campaign.controllers)]
    for x in xs:
        cells = []
        for c in campaign.controllers:
            for load in ("rbm_peak", "rtm_peak"):
                gx, gy = env[c][load]
                hit = np.flatnonzero(gx == x)
                cells.append(_fmt(float(gy[hit[0]]) if hit.size else math.nan, 1e-3))
        lines.append(f"| {x:.4g} | " + " | ".join(cells) + " |")
    from gra_sil.campaign.figures import plot_envelopes

    lines += ["", f"![Envelopes]({plot_envelopes(env, axis, out / 'envelopes.png').name})"]
    return lines


def _exceedance_section(campaign: Campaign, rows: Sequence[Mapping[str, Any]], out: Path
                        ) -> list[str]:
    from gra_sil.campaign.figures import plot_exceedance

    lines = ["", "## Exceedance of the limit loads", ""]
    ok = _ok(rows)
    if not campaign.limits:
        lines += ["The spec gives no `limits`; the curves below have no limit line.", ""]
    else:
        lines += ["Fraction of runs whose peak exceeds the limit, with its 95 % Wilson "
                  "interval (over the campaign's cases, not per flight hour):", "",
                  "| limit | controller | runs | exceed | P | 95 % interval |",
                  "|---|---|---|---|---|---|"]
        for key, limit in campaign.limits.items():
            metric = LIMIT_METRIC[key]
            label, scale, unit = PEAKS[metric]
            for c in campaign.controllers:
                vals = [float(r[metric]) for r in ok if r["controller"] == c and metric in r]
                k = sum(v > limit for v in vals)
                lo, hi = wilson(k, len(vals))
                p = k / len(vals) if vals else math.nan
                lines.append(f"| {label} > {limit * scale:g} {unit} | {c.upper()} | {len(vals)} "
                             f"| {k} | {_fmt(p, 1, 3)} | [{_fmt(lo, 1, 3)}, {_fmt(hi, 1, 3)}] |")
        lines.append("")
    path = plot_exceedance(ok, campaign.controllers, campaign.limits, out / "exceedance.png")
    return lines + [f"![Exceedance]({path.name})"]


def _winloss_section(campaign: Campaign, rows: Sequence[Mapping[str, Any]], out: Path
                     ) -> list[str]:
    if not {"ftc", "sof"} <= set(campaign.controllers):
        return []
    from gra_sil.campaign.figures import plot_winloss

    lines = ["", "## FTC against SOF", "",
             "Per case flown by both; FTC wins a metric when its value is lower; margin "
             "= 100 (SOF − FTC) / SOF.", "",
             "| metric | cases | FTC wins | SOF wins | ties | median margin | worst margin "
             "(case) | best margin (case) |", "|---|---|---|---|---|---|---|---|"]
    for metric, (label, _, _) in PEAKS.items():
        w = win_loss(rows, metric)
        if not w["cases"]:
            continue
        (worst, wc), (best, bc) = w["worst"], w["best"]
        lines.append(f"| {label} | {w['cases']} | {w['ftc']} | {w['sof']} | {w['ties']} | "
                     f"{_fmt(w['median'])} % | {_fmt(worst)} % ({wc}) | {_fmt(best)} % ({bc}) |")
    path = plot_winloss(_ok(rows), out / "ftc_vs_sof.png")
    return lines + ["", f"![FTC against SOF]({path.name})"]


def _worst_section(campaign: Campaign, rows: Sequence[Mapping[str, Any]], out: Path
                   ) -> list[str]:
    ok = _ok(rows)
    chosen: dict[int, Mapping[str, Any]] = {}
    for metric in ("rbm_peak", "rtm_peak"):
        ranked = sorted((r for r in ok if metric in r), key=lambda r: -float(r[metric]))
        for r in ranked[:campaign.worst]:
            chosen.setdefault(int(r["run"]), r)
    if not chosen:
        return []
    axes = [a for a in campaign.axis_names if a != "fault.onset"]
    lines = ["", "## Worst runs", "",
             f"The {campaign.worst} largest peak RBM and RTM; each scenario file in `rerun/` "
             "flies the run again (`gra-sil run FILE --controller C` through the graph, "
             "`gra-sil simulate FILE --controller C` through the loop).", "",
             "| run | controller | " + " | ".join(axes) + " | peak RBM (kN·m) | peak RTM (kN·m) "
             "| peak n_z (g) | re-run |", "|---|---|" + "---|" * len(axes) + "---|---|---|---|"]
    for index in sorted(chosen, key=lambda i: -float(chosen[i]["rbm_peak"])):
        r = chosen[index]
        run = campaign.run(index)
        path = write_scenario(run.scenario, out / "rerun" / f"{run.scenario.file_stem}.yaml")
        cells = [_cell(r.get(a)) for a in axes]
        lines.append(f"| {index} | {run.controller.upper()} | " + " | ".join(cells)
                     + f" | {_fmt(r['rbm_peak'], 1e-3)} | {_fmt(r['rtm_peak'], 1e-3)} | "
                     f"{_fmt(r['nz_peak'], 1, 3)} | `gra-sil run {path} --controller "
                     f"{run.controller}` |")
    return lines


def _cell(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _failures_section(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    bad = [r for r in rows if r.get("status") != "ok"]
    if not bad:
        return []
    lines = ["", "## Runs that did not complete", "",
             f"{len(bad)} run(s); the first {min(len(bad), 10)}:", ""]
    for r in bad[:10]:
        lines.append(f"- run {r['run']} ({r['controller'].upper()}, {r.get('status')}): "
                     f"{r.get('error', '')}")
    return lines
