"""The CS-25 tuned-gust sweep and ``gra-sil reproduce`` (graph runs, then the replay)."""

import subprocess
import sys

import numpy as np
import pytest

from gra_contract.scenario import ScenarioError, load_scenario
from gra_plant.gust import cs25_design_gust_velocity, cs25_flight_profile_alleviation
from gra_sil.loop import run as loop_run
from gra_sil.sweep import CLASS_MASSES, format_table, gust_scenario, parse_range, sweep
from graphrun import child_env


def test_parse_range_includes_the_end_and_refuses_nonsense():
    assert list(parse_range("9:107:10")) == [9, 19, 29, 39, 49, 59, 69, 79, 89, 99, 107]
    assert list(parse_range("50")) == [50]
    for bad in ("9:107", "a:b:c", "9:107:-1", "50:9:10", "5:50:5", "120"):
        with pytest.raises(ScenarioError, match="--H"):
            parse_range(bad)


def test_sweep_peaks_follow_the_gust_and_name_the_worst_case():
    result = sweep(np.array([19.0, 49.0]), controllers=("ol",), duration=4.0, workers=1)
    rbm = result.peaks["ol"]["rbm"]
    assert rbm[1] > rbm[0] > 0, "a longer, stronger CS-25 gust must load the open loop more"
    assert result.worst("rbm") == ("ol", 49.0, rbm[1])
    assert "worst RBM" in format_table(result)


def test_the_sweep_is_a_campaign_with_the_numbers_of_the_loop(tmp_path):
    """The preset runs on Dask; its peaks are those of the loop run directly, to the bit."""
    result = sweep(np.array([29.0]), controllers=("ftc", "sof"), duration=3.0, out=tmp_path,
                   workers=1)
    base = load_scenario("normal").with_overrides(duration=3.0)
    for c in ("ftc", "sof"):
        r = loop_run(gust_scenario(base, 29.0), c)
        assert result.peaks[c]["rbm"][0] == np.abs(r.column("plant/loads", "rbm")).max()
        assert result.peaks[c]["rtm"][0] == np.abs(r.column("plant/loads", "rtm")).max()
    assert (tmp_path / "results.parquet").is_file() and (tmp_path / "report.md").is_file()


def test_gust_scenario_uses_the_cs25_design_velocity():
    sc = gust_scenario(load_scenario("normal"), 30.0)
    assert sc.gust["kind"] == "cs25" and sc.gust["H"] == 30.0
    fg = cs25_flight_profile_alleviation(
        CLASS_MASSES["mlw"], CLASS_MASSES["mtow"], CLASS_MASSES["mzfw"], CLASS_MASSES["zmo"],
        altitude_m=8000.0,
    )
    assert 0.8 < fg < 1.0
    assert cs25_design_gust_velocity(30.0, 8000.0, fg) > 0


@pytest.mark.graph
def test_reproduce_runs_the_graph_and_writes_the_report(tmp_path):
    cmd = [sys.executable, "-m", "gra_sil.cli", "reproduce", "--cases", "normal",
           "--controllers", "ol", "--jobs", "1", "--bags", str(tmp_path / "bags"),
           "--out", str(tmp_path / "reports")]
    done = subprocess.run(cmd, env=child_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "bags" / "normal-ol.mcap").stat().st_size > 0
    report = (tmp_path / "reports" / "normal" / "report.md").read_text()
    assert "OL" in report and "kN" in report
    # The figures were drawn in the background while the run went on, and the report has them.
    pngs = sorted((tmp_path / "reports" / "normal").glob("normal_*.png"))
    assert {p.stem.removeprefix("normal_") for p in pngs} >= {"wing_loads", "surfaces"}
    assert all(p.name in report for p in pngs)
    assert "report:" in done.stdout
