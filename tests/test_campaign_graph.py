"""``through: graph``: each run of a campaign is a whole node graph on its own leased domain."""

import json

import pytest

from gra_analysis.metrics import run_metrics
from gra_analysis.runs import load_run
from gra_sil.campaign.engine import run_campaign
from gra_sil.campaign.results import read_results
from gra_sil.campaign.spec import parse_spec

SPEC = {"name": "graph-pair", "base": "lip", "duration": 1.5, "controllers": ["ftc", "sof"],
        "through": "graph", "keep": "bags", "axes": {"fault.onset": [0.5]}}


@pytest.mark.graph
@pytest.mark.timeout(300)
def test_graph_runs_record_their_bags_on_their_own_domains(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "0")  # the runs must not take the user's domain
    campaign = parse_spec(SPEC)
    summary = run_campaign(campaign, tmp_path, workers=2, progress=False, report=False)
    assert summary.ok == 2
    _, rows = read_results(tmp_path / "results.parquet")
    domains = set()
    for row in rows:
        run = campaign.run(row["run"])
        bag = tmp_path / "bags" / f"{run.scenario.file_stem}-{run.controller}.mcap"
        recorded = load_run(bag)
        assert recorded.scenario["faults"][0]["start_time"] == 0.5
        assert row["rbm_peak"] == run_metrics(recorded)["rbm_peak"]
        assert row["diag_lost_steps"] == 0 and row["diag_repeated_steps"] == 0
        domains.add(json.loads((bag.with_suffix(".logs") / "run.json").read_text())["domain_id"])
    assert domains and all(100 <= d <= 232 for d in domains)
