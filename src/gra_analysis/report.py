"""Markdown, JSON and CSV reports of one scenario's runs, and the paper's claims checked on them.

A :class:`Comparison` gathers the runs of one scenario (FTC, SOF, OL, ...), their metrics
(:func:`gra_analysis.metrics.run_metrics`), the reductions against the open loop and the
Section 5 statements of the paper for that case, each evaluated on the data
(:func:`evaluate_claims`).  :func:`write_report` writes ``report.md`` (metric table in display
units, reductions, claims, embedded figures), ``metrics.json`` and ``metrics.csv``;
:func:`write_index` writes one page over several scenarios, with the claims that compare two
scenarios (the LOE case against the normal one).

Which Section 5 case a scenario is comes from the fault kinds the runs actually saw (no fault:
5.1 normal; loe: 5.2; lip: 5.3; ofc_*: 5.4), so renamed scenario files are still checked.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from gra_analysis.claims import Claim, cross_case_claims, evaluate_claims, percent
from gra_analysis.metrics import (
    MetricOptions,
    Metrics,
    metric_units,
    reductions,
    run_metrics,
)
from gra_analysis.runs import Run, unique_labels
from gra_contract.topics import SURFACES

#: Paper section of each case.
SECTIONS: dict[str, str] = {"normal": "5.1", "loe": "5.2", "lip": "5.3", "ofc": "5.4"}


class ReportError(ValueError):
    """A report was asked for with no runs or with runs of several scenarios."""


@dataclass
class Comparison:
    """The runs of one scenario with their metrics, reductions and evaluated claims."""

    scenario: str
    runs: list[Run]
    labels: list[str]
    metrics: dict[str, Metrics]
    units: dict[str, str]
    reductions: dict[str, dict[str, float]]
    case: str | None
    claims: list[Claim]
    options: MetricOptions
    figures: dict[str, Path] = field(default_factory=dict)

    def by_label(self, label: str) -> Metrics | None:
        return self.metrics.get(label)


def case_of(runs: Sequence[Run]) -> str | None:
    """The Section 5 case of a scenario from its faults (``None`` for a mix or other kinds)."""
    kinds = {k for r in runs for k in r.fault_kinds.values()}
    if not kinds:
        return "normal"
    families = {"ofc" if k.startswith("ofc") else k for k in kinds}
    if len(families) == 1 and next(iter(families)) in SECTIONS:
        return next(iter(families))
    return None


def compare(runs: Sequence[Run], options: MetricOptions | None = None) -> Comparison:
    """Metrics, reductions against OL and claims of one scenario's runs.

    Raises
    ------
    ReportError
        If ``runs`` is empty or mixes scenarios.
    """
    if not runs:
        raise ReportError("a comparison needs at least one run")
    names = sorted({r.scenario_name for r in runs})
    if len(names) > 1:
        raise ReportError(f"a comparison covers one scenario, got {names}")
    opts = options or MetricOptions()
    labels = unique_labels(runs)
    metrics = {lab: run_metrics(r, opts) for lab, r in zip(labels, runs, strict=True)}
    keys = sorted({k for m in metrics.values() for k in m})
    state_units: dict[str, str] = {}
    for r in runs:
        state_units.update(r.state_units)
    red = reductions(metrics) if "OL" in metrics else {}
    case = case_of(runs)
    claims = evaluate_claims(case, metrics, red, opts) if case else []
    return Comparison(names[0], list(runs), labels, metrics, metric_units(keys, state_units),
                      red, case, claims, opts)


def cross_claims(comparisons: Mapping[str, Comparison]) -> list[Claim]:
    """Claims between cases: the LOE peak moment exceeds the normal one (Section 5.2)."""
    return cross_case_claims({c.case: c.metrics for c in comparisons.values() if c.case})


# ---------------------------------------------------------------------------------------------
# Tables and files
# ---------------------------------------------------------------------------------------------

_DISPLAY: dict[str, tuple[str, float]] = {
    "N*m": ("kN·m", 1e-3), "rad": ("°", math.degrees(1.0)), "rad/s": ("°/s", math.degrees(1.0)),
    "g": ("g", 1.0), "s": ("s", 1.0), "": ("", 1.0),
}


def display(value: float, unit: str) -> tuple[str, str]:
    """(text, display unit) of an SI value: kN·m, degrees, g, s (ms below 0.1 s)."""
    shown, scale = _DISPLAY.get(unit, (unit, 1.0))
    if value is None or not math.isfinite(value):
        return "—", shown
    if unit == "s" and 0 < abs(value) < 0.1:  # latencies and jitter
        return f"{value * 1e3:.4g}", "ms"
    v = value * scale
    if v != 0 and (abs(v) >= 1e5 or abs(v) < 1e-3):
        return f"{v:.3e}", shown
    return f"{v:.4g}", shown


def _rows(comp: Comparison) -> list[tuple[str, str]]:
    """(metric key, description) of the table rows, in reading order."""
    band_t = math.degrees(comp.options.theta_band)
    band_q = math.degrees(comp.options.q_band)
    band_a = math.degrees(comp.options.alpha_band)
    rows = [
        ("rbm_peak", "peak \\|ΔRBM\\|"), ("rbm_rms", "RMS ΔRBM"),
        ("rtm_peak", "peak \\|ΔRTM\\|"), ("rtm_rms", "RMS ΔRTM"),
        ("nz_peak", "peak \\|n_z\\|"),
        ("theta_peak", "peak \\|θ − θ_r\\|"),
        ("theta_settle", f"θ settled after (band ±{band_t:g}°)"),
        ("theta_final", "final θ (mean of last window)"),
        ("q_peak", "peak \\|q\\|"), ("q_settle", f"q settled after (band ±{band_q:g}°/s)"),
        ("alpha_peak", "peak \\|α − α_r\\|"),
        ("alpha_settle", f"α settled after (band ±{band_a:g}°)"),
    ]
    for s in SURFACES:
        rows += [
            (f"{s}_peak", f"peak \\|δ_{s}\\|"), (f"{s}_rate_peak", f"peak \\|dδ_{s}/dt\\|"),
            (f"{s}_sat_time", f"time at saturation, {s}"),
            (f"{s}_ratelim_time", f"time at rate limit, {s}"), (f"{s}_final", f"final δ_{s}"),
        ]
    present = {k for m in comp.metrics.values() for k in m}
    for s in SURFACES:
        for q, sym in (("l", "l̂"), ("fa", "f̂_a")):
            if f"fe_{q}_final_{s}" in present:
                rows += [(f"fe_{q}_final_{s}", f"{sym} error, final RMS ({s})"),
                         (f"fe_{q}_conv_{s}", f"{sym} converged after onset ({s})")]
    rows += [("obs_err_rel", "observer state error ‖x̂−x‖/‖x‖"),
             ("obs_rms_theta", "observer θ error RMS"), ("obs_rms_q", "observer q error RMS")]
    rows += [(f"diag_{k}", f"{k.replace('_', ' ')} (all nodes)")
             for k in ("lost_steps", "repeated_steps", "skipped_steps", "overruns")]
    rows += [("diag_plant_periods_skipped", "timer periods skipped (plant, realtime)")]
    rows += [(f"diag_plant_{k}_{q}", f"{what} {q}")
             for k, what in (("latency", "sensor-to-deflection latency"),
                             ("jitter", "step-start jitter (realtime)"))
             for q in ("p50", "p99", "max")]
    return [(k, d) for k, d in rows if k in present]


def ordered_labels(comp: Comparison) -> list[str]:
    rank = {"FTC": 0, "SOF": 1, "OL": 2}
    return sorted(comp.labels, key=lambda lab: (rank.get(lab.split(" ", 1)[0], 3), lab))


def metric_table(comp: Comparison) -> str:
    """Markdown table: one row per metric, one column per controller, display units."""
    labels = ordered_labels(comp)
    lines = ["| metric | unit | " + " | ".join(labels) + " |",
             "|---|---|" + "---:|" * len(labels)]
    for key, desc in _rows(comp):
        unit = comp.units.get(key, "")
        cells = []
        shown = _DISPLAY.get(unit, (unit, 1.0))[0]
        for lab in labels:
            value = comp.metrics[lab].get(key)
            if value is None:
                cells.append("")
                continue
            text, shown = display(value, unit)
            if text == "—" and key.endswith("_settle"):
                text = "not settled"
            elif text == "—" and "_conv_" in key:
                text = "not converged"
            cells.append(text)
        lines.append(f"| {desc} | {shown} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reduction_table(comp: Comparison) -> str:
    """Markdown table of the reductions against OL (%)."""
    if not comp.reductions:
        return "_No OL run: reductions against the open loop cannot be computed._"
    labels = [lab for lab in ordered_labels(comp) if lab in comp.reductions]
    names = {"rbm_peak": "peak \\|ΔRBM\\|", "rbm_rms": "RMS ΔRBM", "rtm_peak": "peak \\|ΔRTM\\|",
             "rtm_rms": "RMS ΔRTM", "nz_peak": "peak \\|n_z\\|", "theta_peak": "peak \\|θ\\|",
             "q_peak": "peak \\|q\\|", "alpha_peak": "peak \\|α\\|"}
    lines = ["| reduction vs OL (%) | " + " | ".join(labels) + " |",
             "|---|" + "---:|" * len(labels)]
    for key, name in names.items():
        cells = [percent(comp.reductions[lab].get(key, math.nan)).replace(" %", "")
                 for lab in labels]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _json_value(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def comparison_dict(comp: Comparison) -> dict:
    """Plain-data form of a comparison (NaN as ``null``), as written to ``metrics.json``."""
    return {
        "scenario": comp.scenario,
        "case": comp.case,
        "paper_section": SECTIONS.get(comp.case or ""),
        "units": comp.units,
        "runs": [
            {
                "label": lab, "controller": r.controller, "file": str(r.path),
                "source": r.source, "truncated": r.truncated, "recovery": r.recovery_note,
                "metrics": {k: _json_value(v) for k, v in comp.metrics[lab].items()},
            }
            for lab, r in zip(comp.labels, comp.runs, strict=True)
        ],
        "reductions_vs_ol_pct": {
            lab: {k: _json_value(v) for k, v in red.items()}
            for lab, red in comp.reductions.items()
        },
        "claims": [
            {"case": c.case, "statement": c.statement, "measured": c.measured,
             "holds": c.holds} for c in comp.claims
        ],
    }


def _csv_rows(comp: Comparison) -> list[list[str]]:
    rows = []
    for lab, run in zip(comp.labels, comp.runs, strict=True):
        for key in sorted(comp.metrics[lab]):
            value = comp.metrics[lab][key]
            rows.append([comp.scenario, lab, run.controller, str(run.path), key,
                         repr(float(value)) if math.isfinite(value) else "", comp.units[key]])
    return rows


_CSV_HEADER = ["scenario", "label", "controller", "file", "metric", "value_si", "unit"]


def write_metrics_files(comparisons: Sequence[Comparison], json_path: Path, csv_path: Path
                        ) -> None:
    """``metrics.json`` (list of comparisons) and a long-format ``metrics.csv`` (one row per
    run and metric, SI value and unit)."""
    json_path.write_text(json.dumps([comparison_dict(c) for c in comparisons], indent=2,
                                    ensure_ascii=False) + "\n")
    with csv_path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(_CSV_HEADER)
        for comp in comparisons:
            writer.writerows(_csv_rows(comp))


def _claims_block(claims: Sequence[Claim]) -> str:
    if not claims:
        return "_No Section 5 statement applies to this scenario's faults._"
    return "\n".join(f"- {c.line()}" for c in claims)


def render_report(comp: Comparison, figure_dir: Path | None = None) -> str:
    """The Markdown text of one scenario's report; figures linked relative to ``figure_dir``."""
    section = SECTIONS.get(comp.case or "")
    desc = comp.runs[0].scenario.get("description", "")
    lines = [f"# Scenario `{comp.scenario}`: " + " vs ".join(ordered_labels(comp)), ""]
    if desc:
        lines += [f"{desc}", ""]
    if section:
        lines += [f"Compared with the paper's Section {section} ({comp.case} case).", ""]
    lines += ["## Runs", "", "| label | file | source | steps | dt (s) | completeness |",
              "|---|---|---|---:|---:|---|"]
    runs = dict(zip(comp.labels, comp.runs, strict=True))
    for lab in ordered_labels(comp):
        run = runs[lab]
        steps = len(run.topic("plant/loads"))
        lines.append(f"| {lab} | `{run.path.name}` | {run.source} | {steps} | {run.dt:g} | "
                     f"{run.recovery_note or 'complete'} |")
    onsets = {s: t for r in comp.runs for s, t in r.fault_onsets.items()}
    if onsets:
        kinds = {s: k for r in comp.runs for s, k in r.fault_kinds.items()}
        lines += ["", "Fault onsets: " + ", ".join(
            f"{s} {kinds.get(s, '')} at t = {t:g} s" for s, t in onsets.items()) + "."]
    lines += ["", f"## Paper claims (Section {section or '5'}) evaluated on these runs", "",
              _claims_block(comp.claims), "", "## Metrics", "",
              "Values in display units (kN·m, degrees, g, s); the JSON and CSV files hold SI "
              "values. Loads are increments from the first sample; settling is the time of the "
              "last sample outside the band (— or 'not settled' if outside at the end).", "",
              metric_table(comp), "", "## Reductions against the open loop", "",
              reduction_table(comp), "", "## Figures", ""]
    titles = {"wing_loads": "Wing loads", "manoeuvre": "Flight manoeuvre",
              "surfaces": "Surface amplitude and rate", "fault_estimates": "Fault estimates"}
    for kind, path in comp.figures.items():
        rel = path.relative_to(figure_dir) if figure_dir else path
        title = titles.get(kind, kind)
        lines += [f"### {title}", "", f"![{title}]({rel.as_posix()})", ""]
    if not comp.figures:
        lines += ["_Figures were not drawn._", ""]
    lines += ["Files: [metrics.json](metrics.json), [metrics.csv](metrics.csv).", ""]
    return "\n".join(lines)


def write_report(comp: Comparison, out_dir: str | Path) -> Path:
    """Write ``report.md``, ``metrics.json`` and ``metrics.csv`` of one scenario into
    ``out_dir`` (figures, if any, must already be in ``comp.figures``); returns the report."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_metrics_files([comp], out / "metrics.json", out / "metrics.csv")
    path = out / "report.md"
    path.write_text(render_report(comp, out))
    return path


def write_index(comparisons: Mapping[str, Comparison], reports: Mapping[str, Path],
                out_dir: str | Path, notes: Sequence[str] = ()) -> Path:
    """``index.md`` over all scenarios plus ``metrics.json``/``metrics.csv`` of all runs."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    comps = [comparisons[k] for k in sorted(comparisons)]
    write_metrics_files(comps, out / "metrics.json", out / "metrics.csv")
    lines = ["# Replay report", "", "| scenario | case | runs | peak \\|ΔRBM\\| (kN·m) | "
             "RBM reduction vs OL (%) | claims holding |", "|---|---|---|---|---|---:|"]
    for comp in comps:
        labels = ordered_labels(comp)
        peaks = ", ".join(f"{lab} {comp.metrics[lab]['rbm_peak'] / 1e3:.1f}" for lab in labels)
        reds = ", ".join(f"{lab} {percent(r['rbm_peak'])}" for lab, r in comp.reductions.items())
        held = sum(c.holds is True for c in comp.claims)
        rated = sum(c.holds is not None for c in comp.claims)
        rel = reports[comp.scenario].relative_to(out).as_posix()
        lines.append(f"| [{comp.scenario}]({rel}) | {comp.case or '—'} | {', '.join(labels)} | "
                     f"{peaks} | {reds or '—'} | {held}/{rated} |")
    cross = cross_claims(comparisons)
    if cross:
        lines += ["", "## Claims across scenarios", "", _claims_block(cross)]
    if notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    lines += ["", "All metrics: [metrics.json](metrics.json), [metrics.csv](metrics.csv).", ""]
    path = out / "index.md"
    path.write_text("\n".join(lines))
    return path
