"""Campaign specs, one run's task, the results file and the report's statistics (no cluster)."""

import copy
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import yaml

from gra_analysis.metrics import run_metrics
from gra_analysis.runs import load_run
from gra_contract.scenario import parse_scenario
from gra_sil.campaign.engine import CampaignError, run_campaign
from gra_sil.campaign.report import envelopes, wilson, win_loss
from gra_sil.campaign.results import ResultsError, ResultStore, read_results
from gra_sil.campaign.spec import CAMPAIGN_DIR, SpecError, load_spec, parse_spec
from gra_sil.campaign.task import TaskOptions, execute, in_memory_run, scenario_file
from gra_sil.loop import run as loop_run
from graphrun import child_env

SMOKE = yaml.safe_load((CAMPAIGN_DIR / "smoke.yaml").read_text())
RANDOM = {
    "name": "mc", "base": "normal", "duration": 2.0, "controllers": ["ftc", "sof"],
    "sampling": "random", "samples": 6, "seed": 5,
    "gust": {"kind": "cs25", "altitude": 8000.0, "t_start": 0.5, "F_g": 0.9},
    "axes": {"gust.H": {"uniform": [9, 107]}, "noise.seed": "per_case",
             "fault": ["none", {"kind": "lip", "surface": ["roa", "ria"],
                                "value": {"uniform": ["-5deg", "5deg"]}}],
             "fault.onset": {"uniform": [0.2, 1.5]}},
}


def _with(base, path, value):
    spec = copy.deepcopy(base)
    node = spec
    keys = path.split("/")
    for key in keys[:-1]:
        node = node[key]
    if value is None:
        node.pop(keys[-1])
    else:
        node[keys[-1]] = value
    return spec


def test_the_shipped_specs_expand_as_their_comments_say():
    smoke = load_spec("smoke")
    assert (smoke.n_cases, smoke.n_runs, smoke.controllers) == (10, 20, ("ftc", "sof"))
    runs = list(smoke.runs())
    assert [r.index for r in runs] == list(range(20))
    assert {r.values["fault.kind"] for r in runs} == {"none", "loe", "lip", "ofc_solid"}
    assert {r.values["gust.H"] for r in runs} == {29.0, 89.0}
    # Paired runs: the two controllers of a case fly the same scenario.
    assert runs[6].scenario == runs[7].scenario and runs[6].controller != runs[7].controller
    assert smoke.run(17) == runs[17]
    env = load_spec("cs25-envelope")
    assert env.n_runs == 33 and env.case_values(10) == {"gust.H": 107.0}
    assert load_spec("monte-carlo").n_runs == 1000


@pytest.mark.parametrize("path, value, message", [
    ("axes/gust.Hx", [9], "axes.gust.Hx: unknown axis"),
    ("axes/gust.H", {"start": 50, "stop": 20, "step": 10}, "axes.gust.H: empty range"),
    ("axes/gust.H", [], "axes.gust.H: empty list"),
    ("axes/gust.H", ["50deg"], "axes.gust.H[0]: '50deg' is an angle; expected a length"),
    ("axes/gust.H", [29, 120], "axes.gust.H[1]: must be in [9, 107] m, got 120"),
    ("axes/gust.H", {"start": 9, "stop": 50, "step": "-1 m"}, "axes.gust.H.step: must be > 0"),
    ("axes/gust.H", {"uniform": [9, 50]}, "axes.gust.H: uniform draws need 'sampling: random'"),
    ("axes/gust.sigma", [1.0], "axes.gust.sigma: applies to a von_karman gust"),
    ("axes/fault", [{"kind": "jam", "surface": "roa"}], "axes.fault[0].kind: must be one of"),
    ("axes/fault", [{"kind": "lip", "surface": "roa", "value": "5 m"}],
     "axes.fault[0].value: '5 m' is a length; expected an angle"),
    ("duration", "10 deg", "duration: '10 deg' is an angle; expected a time"),
    ("controllers", ["ftc", "pid"], "controllers[1]: must be one of"),
    ("through", "rocket", "through: must be one of ['loop', 'graph']"),
    ("limits", {"rbm": "800 deg"}, "limits.rbm: '800 deg' is an angle; expected a moment"),
    ("sampling", "random", "samples: required with 'sampling: random'"),
    ("colour", "red", "colour: unknown key"),
    ("base", "no-such-scenario", "base: no scenario file 'no-such-scenario'"),
])
def test_a_bad_spec_is_refused_naming_the_field(path, value, message):
    with pytest.raises(SpecError) as err:
        parse_spec(_with(SMOKE, path, value))
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_a_case_that_cannot_run_is_refused_before_anything_starts():
    spec = _with(SMOKE, "axes/fault", [{"kind": "lip", "surface": "roa", "value": "60deg"}])
    with pytest.raises(SpecError, match=r"case 0 \(.*gust.H=29.*faults\[0\].*lip on roa"):
        parse_spec(spec)
    late = _with(SMOKE, "axes/fault", [{"kind": "loe", "surface": "roa", "value": 0.5,
                                        "start_time": 30.0}])
    with pytest.raises(SpecError, match=r"faults\[0\].start_time: 30 s .* never act"):
        parse_spec(late)


def test_the_cli_refuses_a_bad_spec_in_one_line_before_starting(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(_with(SMOKE, "axes/gust.H", {"start": 50, "stop": 20,
                                                                "step": 1})))
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "gra_sil.cli", "campaign", str(bad), "--out",
                           str(out)], env=child_env(), capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert f"{bad}: axes.gust.H: empty range" in done.stderr
    assert not out.exists()


def test_random_cases_depend_only_on_the_seed_and_the_case_index():
    a, b = parse_spec(RANDOM), parse_spec(RANDOM)
    assert a.n_runs == 12
    values = [a.case_values(i) for i in range(6)]
    assert [b.case_values(i) for i in reversed(range(6))] == values[::-1]
    assert len({v["gust.H"] for v in values}) == 6 and all(9 <= v["gust.H"] <= 107
                                                           for v in values)
    assert len({v["noise.seed"] for v in values}) == 6
    lips = [v["fault"] for v in values if v["fault"] is not None]
    assert lips and all(abs(f.value) <= math.radians(5) and f.kind == "lip" for f in lips)
    for i, v in enumerate(values):
        faults = a.run(2 * i).scenario.faults
        moved = () if v["fault"] is None else (replace(v["fault"], start_time=v["fault.onset"]),)
        assert faults == moved
    other = parse_spec({**RANDOM, "seed": 6})
    assert other.case_values(0)["gust.H"] != values[0]["gust.H"]
    run = a.run(3)
    assert run.scenario.seed == values[1]["noise.seed"] and run.scenario.gust["H"] == \
        values[1]["gust.H"]


def test_a_case_scenario_written_as_a_file_reads_back_the_same():
    campaign = parse_spec(RANDOM)
    for index in (0, 5, 11):
        sc = campaign.run(index).scenario
        assert parse_scenario(yaml.safe_load(yaml.safe_dump(scenario_file(sc)))) == sc


def test_a_run_gives_the_metrics_of_its_loop_run_and_a_failing_run_its_error(tmp_path):
    campaign = parse_spec(_with(SMOKE, "duration", 4.0))
    run = campaign.run(5)
    row = execute(run, TaskOptions(keep_dir=str(tmp_path)))
    assert row["status"] == "ok" and row["run"] == 5 and row["controller"] == "sof"
    saved = load_run(tmp_path / f"{run.scenario.file_stem}-sof.npz")
    expected = {k: v for k, v in run_metrics(saved).items() if not k.startswith("obs_rms_")}
    assert {k: row[k] for k in expected} == pytest.approx(expected, nan_ok=True, rel=0, abs=0)
    result = loop_run(run.scenario, "sof")
    assert run_metrics(in_memory_run(result))["rbm_peak"] == row["rbm_peak"]
    stiff = parse_spec(_with(SMOKE, "axes/perturb.stiffness", [3.0]))
    bad = execute(stiff.run(0), TaskOptions())
    assert bad["status"] == "failed" and "rbm_peak" not in bad
    assert bad["error"].startswith("ScenarioError: rate: 200 Hz is too low")


def test_the_results_file_is_rewritten_whole_and_resumes_only_its_own_campaign(tmp_path):
    store = ResultStore(tmp_path, {"name": "a", "digest": "d1"}, ["gust.H"], flush_every_s=1e9)
    store.add({"run": 1, "case": 0, "controller": "sof", "gust.H": 9.0, "status": "ok",
               "rbm_peak": 2.0})
    store.add({"run": 0, "case": 0, "controller": "ftc", "gust.H": 9.0, "status": "failed",
               "error": "ScenarioError: x"})
    store.add({"run": 1, "case": 0, "controller": "sof", "gust.H": 9.0, "status": "ok",
               "rbm_peak": 3.0})
    assert not store.path.exists()  # nothing until a flush
    store.flush()
    meta, rows = read_results(store.path)
    assert meta["digest"] == "d1" and [r["run"] for r in rows] == [0, 1]
    assert rows[1]["rbm_peak"] == 3.0 and "rbm_peak" not in rows[0]
    again = ResultStore(tmp_path, {"name": "a", "digest": "d1"}, [])
    assert again.load_existing() == 2 and again.complete() == {0, 1}
    with pytest.raises(ResultsError, match="--resume: .* written by campaign 'a'"):
        ResultStore(tmp_path, {"name": "b", "digest": "d2"}, []).load_existing()
    assert [p.name for p in tmp_path.iterdir()] == ["results.parquet"]  # no temporary left


def test_an_output_folder_with_results_is_refused_without_resume(tmp_path):
    campaign = parse_spec(SMOKE)
    ResultStore(tmp_path, {"name": "smoke", "digest": campaign.digest()}, []).flush()
    with pytest.raises(CampaignError, match="results.parquet exists; add --resume"):
        run_campaign(campaign, tmp_path, progress=False)
    other = ResultStore(tmp_path, {"name": "other", "digest": "0"}, [])
    other.flush()
    with pytest.raises(CampaignError, match="--resume: .* written by campaign 'other'"):
        run_campaign(campaign, tmp_path, resume=True, progress=False)


def test_envelopes_take_the_worst_per_level_and_bin_a_continuous_axis():
    rows = [{"case": i, "controller": "ftc", "status": "ok", "gust.H": h, "rbm_peak": float(i),
             "rtm_peak": -float(i)} for i, h in enumerate([9.0, 9.0, 50.0])]
    env = envelopes(rows, "gust.H", ["ftc"])["ftc"]
    assert list(env["rbm_peak"][0]) == [9.0, 50.0] and list(env["rbm_peak"][1]) == [1.0, 2.0]
    many = [{"case": i, "controller": "ftc", "status": "ok", "gust.H": 9.0 + i,
             "rbm_peak": float(i), "rtm_peak": 0.0} for i in range(99)]
    xs, worst = envelopes(many, "gust.H", ["ftc"])["ftc"]["rbm_peak"]
    assert len(xs) == 10 and worst[-1] == 98.0 and np.all(np.diff(worst) > 0)


def test_win_loss_and_the_wilson_interval():
    rows = [{"case": c, "controller": ctl, "status": "ok", "rbm_peak": v}
            for c, (f, s) in enumerate([(1.0, 2.0), (3.0, 2.0), (1.0, 1.0), (1.0, 4.0)])
            for ctl, v in (("ftc", f), ("sof", s))]
    w = win_loss(rows, "rbm_peak")
    assert (w["cases"], w["ftc"], w["sof"], w["ties"]) == (4, 2, 1, 1)
    assert w["worst"] == (-50.0, 1) and w["best"] == (75.0, 3)
    assert w["median"] == pytest.approx(np.median([50.0, -50.0, 0.0, 75.0]))
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson(5, 10)
    assert lo < 0.5 < hi and lo == pytest.approx(1 - hi)
