"""Section 5 claims of the paper, reproduced on our model with the monolithic loop.

Each test states one claim of the control issue's acceptance list (checks in ``acceptance.py``,
shared with the graph tests); they run the real plant, actuators, faults, observer and
controllers in-process.
"""

import numpy as np
import pytest

import acceptance as acc
from gra_contract.scenario import load_scenario
from gra_plant.runtime import plant_models
from gra_sil.loop import run

CASES = ("normal", "loe", "lip", "ofc", "midflight")


@pytest.fixture(scope="module")
def runs():
    out, models = {}, {}
    for case in CASES:
        sc = load_scenario(case)
        models[case] = plant_models(sc)
        for ctrl in ("ol", "sof", "ftc"):
            out[case, ctrl] = run(sc, ctrl, models=models[case])
    return out, models


def test_normal_both_controllers_cut_peak_rbm_without_raising_rtm(runs):
    out, _ = runs
    acc.check_normal_load_cut(out["normal", "ftc"], out["normal", "sof"], out["normal", "ol"])


def test_normal_ftc_surfaces_inside_saturation_and_rate_limits(runs):
    acc.check_within_limits(runs[0]["normal", "ftc"])


@pytest.mark.parametrize("ctrl", ["ftc", "sof"])
def test_normal_flight_variables_back_to_trim_by_8s(runs, ctrl):
    out, models = runs
    acc.check_back_to_trim(out["normal", ctrl], models["normal"][1])


def test_loe_ftc_peak_rbm_no_higher_than_sof(runs):
    out, _ = runs
    acc.check_not_higher(out["loe", "ftc"], out["loe", "sof"], "LOE")


def test_lip_ftc_recovers_pitch_and_reallocates_to_ria(runs):
    out, models = runs
    locked = load_scenario("lip").faults[0].value
    acc.check_lip(out["lip", "ftc"], out["lip", "sof"], models["lip"][1], locked)


def test_ofc_ftc_lower_peak_rbm_than_sof(runs):
    out, _ = runs
    acc.check_ofc_peak(out["ofc", "ftc"], out["ofc", "sof"])


def test_ofc_ftc_rbm_oscillation_after_the_gust_no_larger_than_sof(runs):
    # Holds since the diagnosis identifies the oscillation and the FTC counters it with the
    # elevator (gra_controller.ofc_counter); before, FTC 61.7 vs SOF 33.8 kN*m.
    out, _ = runs
    acc.check_ofc_oscillation(out["ofc", "ftc"], out["ofc", "sof"])


def test_midflight_lock_estimated_within_1s_and_ftc_no_higher_rbm_than_sof(runs):
    out, _ = runs
    fault = load_scenario("midflight").faults[0]
    acc.check_midflight_estimate(out["midflight", "ftc"], fault.value, fault.start_time)
    acc.check_not_higher(out["midflight", "ftc"], out["midflight", "sof"], "mid-flight")


def test_lip_claims_hold_with_stiffness_5_percent_off_design():
    sc = load_scenario("lip").with_overrides(perturb={"stiffness": 0.05})
    nominal, plant = plant_models(sc)
    assert not np.allclose(nominal.A, plant.A)
    r_ftc = run(sc, "ftc", models=(nominal, plant))
    r_sof = run(sc, "sof", models=(nominal, plant))
    acc.check_lip(r_ftc, r_sof, plant, sc.faults[0].value)
