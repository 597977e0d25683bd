"""Section 5 claims of the paper, reproduced on our model with the monolithic loop.

Each test states one claim of the control issue's acceptance list; they run the real plant,
actuators, faults, observer and controllers in-process (the graph tests check the graph against
the same loop).
"""

import math

import numpy as np
import pytest

from acceptance import GUST_END, column, oscillation_amplitude, peak, true_output
from gra_common.scenario import load_scenario
from gra_plant.runtime import plant_models
from gra_sil.loop import run

DEG = math.pi / 180.0
CASES = ("normal", "loe", "lip", "ofc")


@pytest.fixture(scope="module")
def runs():
    out, models = {}, {}
    for case in CASES:
        sc = load_scenario(case)
        models[case] = plant_models(sc)
        for ctrl in ("ol", "sof", "ftc"):
            out[case, ctrl] = run(sc, ctrl, models=models[case])
    return out, models


def rbm(r):
    return column(r, "plant/loads", "rbm")


def rtm(r):
    return column(r, "plant/loads", "rtm")


def test_normal_both_controllers_cut_peak_rbm_without_raising_rtm(runs):
    out, _ = runs
    ol = out["normal", "ol"]
    for ctrl in ("ftc", "sof"):
        r = out["normal", ctrl]
        cut = 1.0 - peak(rbm(r)) / peak(rbm(ol))
        assert cut >= 0.10, f"{ctrl}: peak RBM cut {cut:.1%} < 10 %"
        assert peak(rtm(r)) <= peak(rtm(ol)), f"{ctrl}: peak RTM raised"


def test_normal_ftc_surfaces_inside_saturation_and_rate_limits(runs):
    out, _ = runs
    d = out["normal", "ftc"].arrays["actuators/deflection"]
    assert np.abs(d[:, 2:5]).max() < 30.0 * DEG
    assert np.abs(d[:, 5:8]).max() < 80.0 * DEG


@pytest.mark.parametrize("ctrl", ["ftc", "sof"])
def test_normal_flight_variables_back_to_trim_by_8s(runs, ctrl):
    out, models = runs
    r = out["normal", ctrl]
    model = models["normal"][1]
    t = column(r, "plant/loads", "t")
    late = t >= 8.0
    for name, band in (("theta", 0.1 * DEG), ("q", 0.1 * DEG), ("alpha", 0.1 * DEG)):
        worst = peak(true_output(r, model, name)[late])
        assert worst < band, f"{ctrl}: |{name}| {math.degrees(worst):.3f} deg after 8 s"


def test_loe_ftc_peak_rbm_no_higher_than_sof(runs):
    out, _ = runs
    ftc, sof = peak(rbm(out["loe", "ftc"])), peak(rbm(out["loe", "sof"]))
    assert ftc <= sof, f"LOE: FTC {ftc / 1e3:.1f} kN*m > SOF {sof / 1e3:.1f} kN*m"


def _lip_claims(r_ftc, r_sof, model):
    t = column(r_ftc, "plant/loads", "t")
    last = t >= t[-1] - 2.0 + 1e-9
    th_ftc = peak(true_output(r_ftc, model, "theta")[last])
    th_sof = np.abs(np.mean(true_output(r_sof, model, "theta")[last]))
    assert th_ftc < 0.1 * DEG, f"FTC |theta| {math.degrees(th_ftc):.3f} deg over the last 2 s"
    assert th_sof >= 3.0 * th_ftc, (
        f"SOF pitch offset {math.degrees(th_sof):.3f} deg < 3 x FTC's {math.degrees(th_ftc):.3f}"
    )
    d = r_ftc.arrays["actuators/deflection"]
    roa, ria = d[last, 2], d[last, 3]
    assert np.mean(roa) > 0 > np.mean(ria), "FTC's ria does not oppose the locked roa"
    fa_hat = column(r_ftc, "observer/faults", "fa_hat_roa")[last]
    locked = r_ftc.scenario.faults[0].value
    assert abs(np.mean(fa_hat) - locked) <= 0.10 * locked, (
        f"fa_hat_roa {math.degrees(np.mean(fa_hat)):.2f} deg vs locked {math.degrees(locked):.2f}"
    )


def test_lip_ftc_recovers_pitch_and_reallocates_to_ria(runs):
    out, models = runs
    _lip_claims(out["lip", "ftc"], out["lip", "sof"], models["lip"][1])


def test_ofc_ftc_lower_peak_rbm_than_sof(runs):
    out, _ = runs
    ftc, sof = out["ofc", "ftc"], out["ofc", "sof"]
    assert peak(rbm(ftc)) < peak(rbm(sof)), (
        f"OFC: FTC peak RBM {peak(rbm(ftc)) / 1e3:.1f} >= SOF {peak(rbm(sof)) / 1e3:.1f} kN*m"
    )


@pytest.mark.xfail(
    strict=True,
    reason="does not hold on our model (measured: FTC 61.7 vs SOF 33.8 kN*m half peak-to-peak "
    "after 3 s): the fault estimator's random-walk model cannot track a 7 Hz solid OFC, and "
    "cancelling it with ria would need ~4 deg at 7 Hz, beyond the 80 deg/s rate limit",
)
def test_ofc_ftc_rbm_oscillation_after_the_gust_no_larger_than_sof(runs):
    out, _ = runs
    ftc, sof = out["ofc", "ftc"], out["ofc", "sof"]
    t = column(ftc, "plant/loads", "t")
    a_ftc = oscillation_amplitude(t, rbm(ftc))
    a_sof = oscillation_amplitude(t, rbm(sof))
    assert a_ftc <= a_sof, (
        f"OFC after {GUST_END:g} s: FTC RBM amplitude {a_ftc / 1e3:.1f} > SOF {a_sof / 1e3:.1f}"
    )


def test_lip_claims_hold_with_stiffness_5_percent_off_design():
    sc = load_scenario("lip")
    sc = sc.with_overrides(perturb={"stiffness": 0.05})
    nominal, plant = plant_models(sc)
    assert not np.allclose(nominal.A, plant.A)
    r_ftc = run(sc, "ftc", models=(nominal, plant))
    r_sof = run(sc, "sof", models=(nominal, plant))
    _lip_claims(r_ftc, r_sof, plant)
