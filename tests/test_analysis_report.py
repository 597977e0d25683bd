"""Figures and reports of gra_analysis: files written, readable, and holding the right numbers."""

from __future__ import annotations

import csv
import json
import math
import struct

import numpy as np
import pytest

from gra_analysis.claims import CLAIMS, CROSS_CLAIMS, cross_case_claims, evaluate_claims
from gra_analysis.figures import FIGURE_TYPES, FigureError, scenario_figures
from gra_analysis.replay import replay
from gra_analysis.report import SECTIONS, ReportError, case_of, compare, write_report
from gra_analysis.runs import load_run
from gra_contract.topics import LOADS
from test_analysis_metrics import write_npz

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    width, height = struct.unpack(">II", data[16:24])  # IHDR follows the signature
    return width, height


@pytest.fixture(scope="module")
def lip_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("lip")
    runs, arrays = [], {}
    for c in ("ftc", "sof", "ol"):
        path, arr = write_npz(d / f"lip-{c}.npz", c)
        runs.append(load_run(path))
        arrays[c.upper()] = arr
    return runs, arrays


def test_figures_are_written_for_every_type(lip_runs, tmp_path):
    runs, _ = lip_runs
    paths = scenario_figures(runs, tmp_path)
    assert set(paths) == set(FIGURE_TYPES)
    for kind, path in paths.items():
        assert path.name == f"lip_{kind}.png"
        assert path.stat().st_size > 20_000  # a real drawing, not an empty canvas
        width, height = _png_size(path)
        assert width >= 700 and height >= 500  # readable at README size


def test_figures_refuse_mixed_scenarios_and_unknown_types(lip_runs, tmp_path):
    runs, _ = lip_runs
    other, _ = write_npz(tmp_path / "normal-ftc.npz", "ftc", scenario="normal")
    with pytest.raises(FigureError, match="one scenario"):
        scenario_figures([*runs, load_run(other)], tmp_path)
    with pytest.raises(FigureError, match="unknown figure type"):
        scenario_figures(runs, tmp_path, types=("bode",))


def test_report_holds_the_metric_table_reductions_claims_and_figures(lip_runs, tmp_path):
    runs, arrays = lip_runs
    comp = compare(runs)
    comp.figures = scenario_figures(runs, tmp_path)
    report = write_report(comp, tmp_path)
    text = report.read_text()
    assert "| metric | unit | FTC | SOF | OL |" in text
    # The peak-RBM row, against the raw arrays (increment from the first sample, in kN·m).
    cells = []
    for label in ("FTC", "SOF", "OL"):
        fields, values = arrays[label][LOADS.key]
        rbm = values[:, fields.index("rbm")]
        cells.append(f"{np.max(np.abs(rbm - rbm[0])) / 1e3:.4g}")
    assert f"| peak \\|ΔRBM\\| | kN·m | {' | '.join(cells)} |" in text
    # Reductions vs OL: FTC 45 %, SOF 30 % by construction of the synthetic loads.
    assert "| peak \\|ΔRBM\\| | 45.0 | 30.0 |" in text
    for kind in FIGURE_TYPES:
        assert f"](lip_{kind}.png)" in text
    claims = [line for line in text.splitlines() if line.startswith("- lip:")]
    assert len(claims) == len(comp.claims) == 4
    assert all(line.endswith(("**holds**", "**does not hold**")) for line in claims)
    assert "lip: FTC cuts peak RBM by 45.0 % and peak RTM by 45.0 % vs OL" in text


def test_json_and_csv_hold_every_metric_in_si(lip_runs, tmp_path):
    runs, _ = lip_runs
    comp = compare(runs)
    write_report(comp, tmp_path)
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert len(doc) == 1 and doc[0]["scenario"] == "lip" and doc[0]["case"] == "lip"
    by_label = {r["label"]: r for r in doc[0]["runs"]}
    assert set(by_label) == {"FTC", "SOF", "OL"}
    for label, run in by_label.items():
        for key, value in comp.metrics[label].items():
            stored = run["metrics"][key]
            assert (stored is None and not math.isfinite(value)) or stored == pytest.approx(value)
    assert doc[0]["units"]["rbm_peak"] == "N*m" and doc[0]["units"]["theta_peak"] == "rad"
    with open(tmp_path / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == sum(len(m) for m in comp.metrics.values())
    row = next(r for r in rows if r["label"] == "FTC" and r["metric"] == "rbm_peak")
    assert float(row["value_si"]) == pytest.approx(comp.metrics["FTC"]["rbm_peak"])
    assert row["unit"] == "N*m"


def test_claims_need_their_runs_and_cases_follow_the_faults(tmp_path):
    path, _ = write_npz(tmp_path / "normal-ftc.npz", "ftc", scenario="normal")
    run = load_run(path)
    assert case_of([run]) == "normal"
    comp = compare([run])
    assert comp.case == "normal" and not comp.reductions
    assert comp.claims and all(c.holds is None for c in comp.claims if "SOF" in c.measured)
    assert any(c.holds is not None for c in comp.claims)  # FTC-only saturation claim
    with pytest.raises(ReportError, match="at least one run"):
        compare([])


def test_replay_writes_index_and_per_scenario_reports(tmp_path):
    files = [write_npz(tmp_path / f"{s}-{c}.npz", c, scenario=s)[0]
             for s in ("lip", "normal") for c in ("ftc", "ol")]
    lines: list[str] = []
    summary = replay(files, tmp_path / "out", figures=False, echo=lines.append)
    assert summary.exit_code == 0 and set(summary.comparisons) == {"lip", "normal"}
    index = (tmp_path / "out" / "index.md").read_text()
    assert "[lip](lip/report.md)" in index and "[normal](normal/report.md)" in index
    for s in ("lip", "normal"):
        assert (tmp_path / "out" / s / "report.md").stat().st_size > 1000
        assert (tmp_path / "out" / s / "metrics.csv").stat().st_size > 1000
    printed = "\n".join(lines)
    assert "scenario lip" in printed and "pk RBM" in printed


def test_every_claim_cites_its_section_and_names_the_runs_it_needs():
    for spec in CLAIMS:
        assert spec.source.startswith(f"Section {SECTIONS[spec.case]}, Fig"), spec
        assert spec.needs and set(spec.needs) <= {"FTC", "SOF", "OL"}
    assert {spec.case for spec in CLAIMS} == set(SECTIONS)
    # Without runs every claim of a case is listed, none judged.
    claims = evaluate_claims("lip", {}, {})
    assert [c.statement for c in claims] == [s.statement for s in CLAIMS if s.case == "lip"]
    assert all(c.holds is None and c.measured.startswith("needs runs ") for c in claims)


def test_cross_case_claims_compare_only_the_controllers_run_in_both_cases():
    assert all(spec.source.startswith("Section 5.2") for spec in CROSS_CLAIMS)
    by_case = {"normal": {"FTC": {"rbm_peak": 4.0e5}, "SOF": {"rbm_peak": 5.0e5}},
               "loe": {"FTC": {"rbm_peak": 4.5e5}}}
    (claim,) = cross_case_claims(by_case)
    assert claim.holds is True
    assert claim.measured == "FTC peak RBM 450.0 kN·m (LOE) vs 400.0 kN·m (normal)"
    assert cross_case_claims({"normal": by_case["normal"]}) == []
