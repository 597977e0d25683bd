"""Fault identification (``gra_observer.diagnosis``) on the monolithic loop, a few cases.

The >= 200-case study is ``gra-sil identify`` (README, fault diagnosis); these are a handful of
representative cases with sensor noise and the Table 2 gust, each asserting the issue's
accuracy targets two seconds after the onset.
"""

import math

import numpy as np
import pytest

from gra_contract.scenario import FaultEvent, load_scenario
from gra_contract.topics import (
    DIAGNOSIS_FIELDS,
    DIAGNOSIS_PER_SURFACE,
    OBSERVER_DIAGNOSIS,
    PUBLISHER,
    SURFACES,
    TOPICS,
)
from gra_observer import fault_response
from gra_observer.diagnosis import Diagnoser, DiagnosisError, DiagnosisParams
from gra_observer.fault_response import GRID_STEP_HZ, FaultResponse
from gra_observer.runtime import ObserverRuntime
from gra_observer.tone_search import _golden, _ToneEnergy
from gra_plant.runtime import plant_models
from gra_sil.identify import Case, evaluate_case
from gra_sil.loop import run

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def base():
    sc = load_scenario("normal")
    return sc, plant_models(sc)


def _run(base, event, seed=1, duration=None, ftc=None):
    sc, models = base
    dur = duration if duration is not None else event.start_time + 2.05
    ctrl = {"ftc": ftc} if ftc else {}
    s = sc.with_overrides(duration=dur, seed=seed, faults=(event,), controller=ctrl)
    return run(s, "ftc", models=models)


def _diag_at(result, t_query, surface):
    d = result.arrays["observer/diagnosis"]
    q = int(np.searchsorted(d[:, 1], t_query - 1e-9))
    q = min(q, d.shape[0] - 1)
    i = SURFACES.index(surface)
    n = len(DIAGNOSIS_PER_SURFACE)
    return dict(zip(DIAGNOSIS_PER_SURFACE, d[q, 2 + n * i : 2 + n * (i + 1)], strict=True)), d[q]


def test_topic_in_the_contract_with_self_describing_labels():
    assert OBSERVER_DIAGNOSIS in TOPICS and PUBLISHER[OBSERVER_DIAGNOSIS] == "observer"
    assert OBSERVER_DIAGNOSIS.name == "/gra/observer/diagnosis"
    assert "roa_kind" in DIAGNOSIS_FIELDS and "re_t_detect" in DIAGNOSIS_FIELDS
    assert len(DIAGNOSIS_FIELDS) == len(DIAGNOSIS_PER_SURFACE) * len(SURFACES)
    assert DIAGNOSIS_PER_SURFACE[:8] == ("kind", "confidence", "l", "lock", "amplitude",
                                         "frequency", "phase", "t_detect")
    assert "re_amplitude_fault" in DIAGNOSIS_FIELDS


def test_bad_parameter_is_refused_by_name():
    with pytest.raises(DiagnosisError, match="window"):
        DiagnosisParams.from_mapping({"window": -1.0})
    with pytest.raises(DiagnosisError, match="f_min"):
        DiagnosisParams(f_min=5.0, f_max=2.0)
    with pytest.raises(DiagnosisError, match="bogus"):
        DiagnosisParams.from_mapping({"bogus": 1})


def test_response_is_identity_at_dc_and_couples_the_ailerons_at_7hz(base):
    sc, (nominal, _) = base
    fr = FaultResponse(ObserverRuntime(sc, nominal).core.designed)
    assert np.allclose(fr.at(0.0), np.eye(3), atol=1e-9)
    T7 = fr.at(7.0)
    assert abs(T7[1, 0]) > abs(T7[0, 0])  # roa's 7 Hz shows more on ria's d_hat than its own


def test_solid_ofc_identified_kind_surface_amplitude_frequency(base):
    ev = FaultEvent(surface="roa", kind="ofc_solid", amplitude=2 * DEG, frequency=7.0,
                    start_time=2.0)
    r = _run(base, ev)
    d, row = _diag_at(r, 4.0, "roa")
    assert d["kind"] == 4
    assert abs(d["amplitude"] - 2 * DEG) <= 0.10 * 2 * DEG
    # 2 deg at 7 Hz asks 88 deg/s of an 80 deg/s surface: the fault's own amplitude, recovered
    # through the rate limit, is closer to the truth than the motion's fundamental
    assert abs(d["amplitude_fault"] - 2 * DEG) <= 0.02 * 2 * DEG
    assert d["amplitude_fault"] > d["amplitude"]
    assert abs(d["frequency"] - 7.0) <= 0.05 * 7.0
    assert 2.0 < d["t_detect"] <= 4.0
    assert d["l"] <= 0.05
    others = row[2:].reshape(3, len(DIAGNOSIS_PER_SURFACE))[1:]
    assert np.all(others[:, 0] == 0) and np.all(others[:, 7] == -1)


def test_liquid_ofc_on_ria(base):
    ev = FaultEvent(surface="ria", kind="ofc_liquid", amplitude=1 * DEG, frequency=3.0,
                    start_time=2.0)
    d, _ = _diag_at(_run(base, ev), 4.0, "ria")
    assert d["kind"] == 3
    assert abs(d["amplitude"] - DEG) <= 0.10 * DEG and abs(d["frequency"] - 3.0) <= 0.15


def test_liquid_ofc_far_past_the_rate_limit_is_not_taken_for_the_probe(base):
    # 1.95 deg at 9.7 Hz asks 1.5 times roa's rate limit: slewing, roa also drops most of its
    # probing sines, and that loss shows more in d_hat than the oscillation (the estimator
    # passes 9.7 Hz weakly); the window fits take 1.3 Hz, the record's residual and the
    # follower simulated at 9.7 Hz put it right, and its waveform tells the amplitude
    ev = FaultEvent(surface="roa", kind="ofc_liquid", amplitude=1.95 * DEG, frequency=9.72,
                    start_time=1.2)
    r = _run(base, ev, seed=5042, ftc={"probe_amplitude": "1deg"})
    d, _ = _diag_at(r, 3.2, "roa")
    assert d["kind"] == 3
    assert abs(d["frequency"] - 9.72) <= 0.05 * 9.72
    assert abs(d["amplitude_fault"] - 1.95 * DEG) <= 0.10 * 1.95 * DEG
    assert d["amplitude"] < 0.9 * d["amplitude_fault"]  # the motion's fundamental is clipped


def test_lock_identified_with_position(base):
    ev = FaultEvent(surface="roa", kind="lip", value=5 * DEG, start_time=2.0)
    d, _ = _diag_at(_run(base, ev), 4.0, "roa")
    assert d["kind"] == 1
    assert abs(d["lock"] - 5 * DEG) <= 0.25 * DEG and d["l"] <= 0.05


def test_loe_during_the_gust_identified(base):
    ev = FaultEvent(surface="ria", kind="loe", value=0.3, start_time=1.0)
    d, _ = _diag_at(_run(base, ev, duration=4.0), 3.9, "ria")
    assert d["kind"] == 2 and abs(d["l"] - 0.3) <= 0.10


@pytest.mark.parametrize("surface", SURFACES)
def test_lock_at_neutral_is_a_lock_not_undetermined(base, surface):
    # A lock at neutral and an LOE of l = 0 give the same deflection: the bank holds them as
    # one hypothesis (the lock), so that the two do not split the posterior between them
    # window after window and leave the kind undetermined.  The probe moves the commands
    # (without it a still surface cannot tell a lock near neutral from an LOE at all).
    ev = FaultEvent(surface=surface, kind="lip", value=0.0, start_time=2.0)
    d, _ = _diag_at(_run(base, ev, seed=2, ftc={"probe_amplitude": "1deg"}), 4.0, surface)
    assert d["kind"] == 1
    assert abs(d["lock"]) <= 0.25 * DEG and d["l"] <= 0.05


@pytest.mark.parametrize("seed", [3, 4])
def test_healthy_runs_declare_nothing(base, seed):
    sc, models = base
    r = run(sc.with_overrides(duration=6.0, seed=seed), "ftc", models=models)
    case = Case(0, seed, "", "none")
    out = evaluate_case(case, r)
    assert out["ever_declared"] == [] and out["declared_kind"] == "none"


def test_probe_is_off_by_default_and_moves_the_commands_when_on(base):
    sc, models = base
    s = sc.with_overrides(duration=1.0)
    off = run(s, "ftc", models=models).arrays["controller/command"]
    on = run(s.with_overrides(controller={"ftc": {"probe_amplitude": "0.5deg"}}), "ftc",
             models=models).arrays["controller/command"]
    assert not np.array_equal(off, on)
    assert np.max(np.abs(on[:, 2:] - off[:, 2:])) < 3 * DEG


# -- the fast paths give what the plain computations give ------------------------------------

@pytest.fixture(scope="module")
def diagnoser(base):
    sc, (nominal, _) = base
    return ObserverRuntime(sc, nominal).diagnoser


def test_response_table_from_schur_form_equals_the_dense_solve(diagnoser):
    fr = diagnoser.response
    assert fr.tabulated
    grid = np.arange(fr._n_grid) * GRID_STEP_HZ
    err = max(float(np.max(np.abs(fr.at(f) - fr.exact(f)))) for f in grid)
    assert err < 1e-9


def test_response_kernel_is_the_filters_impulse_response(diagnoser):
    fr = diagnoser.response
    h = fr.kernel(1, 50)
    state, scratch = fr.new_filter(1), np.empty((fr.n, 1))
    for j in range(50):
        fr.filter_step(state, np.array([[0.0], [1.0 if j == 0 else 0.0], [0.0]]), scratch)
        assert np.allclose(state[-fr.nu :, 0], h[j], rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="surface"):
        fr.kernel(3, 5)


def test_response_table_falls_back_to_dense_solves_when_its_check_fails(base, monkeypatch):
    sc, (nominal, _) = base
    monkeypatch.setattr(fault_response, "TABLE_TOLERANCE", -1.0)  # no table passes
    fr = FaultResponse(ObserverRuntime(sc, nominal).core.designed)
    assert not fr.tabulated
    assert np.array_equal(fr._grid[3], fr.exact(3 * GRID_STEP_HZ))  # the dense solve's


def _direct_tone_energy(t, sig, f):
    """Energy of sig (W, channels) explained by [1, cos, sin] at f, by explicit regressors."""
    w = 2.0 * math.pi * f * (t - t[0])
    R = np.column_stack([np.ones_like(w), np.cos(w), np.sin(w)])
    coef = np.linalg.lstsq(R, sig, rcond=None)[0]
    return float(np.sum((R @ coef) ** 2))


def test_tone_energy_equals_explicit_least_squares():
    rng = np.random.default_rng(7)
    t = 2.0 + 0.005 * np.arange(300)
    sigs = rng.standard_normal((3, 3, 300)) + 0.5  # (K, channel, W), with a mean
    sigs[1] += 2.0 * np.sin(2 * math.pi * 4.2 * t)
    f = [1.3, 4.2, 9.7]
    got = _ToneEnergy(t, sigs)(f)
    for k in range(3):
        const = float(np.sum(sigs[k].sum(axis=1) ** 2)) / t.size  # left out: f-independent
        want = _direct_tone_energy(t, sigs[k].T, f[k])
        assert -got[k] + const == pytest.approx(want, rel=1e-9)


def test_golden_batched_equals_one_problem_at_a_time():
    centres = [0.3, 1.7, 2.05]
    def fun(xs):
        return [(x - c) ** 2 for x, c in zip(xs, centres, strict=True)]
    lo, hi = np.array([0.0, 1.5, 2.0]), np.array([1.0, 2.5, 2.1])
    batched = _golden(fun, lo, hi)
    for k, c in enumerate(centres):
        alone = _golden(lambda xs, c=c: [(xs[0] - c) ** 2], lo[k : k + 1], hi[k : k + 1])
        assert batched[k] == alone[0]
        assert abs(batched[k] - c) < 0.01 * (hi[k] - lo[k])


def test_frequencies_finds_each_tone_once(diagnoser):
    d = diagnoser
    rng = np.random.default_rng(5)
    t = 1.0 + d.dt * np.arange(d.W)
    ys = 0.3 * rng.standard_normal((d.W, d.nu))
    ys[:, 0] += 4.0 * np.sin(2 * math.pi * 3.13 * t)  # every signal sees it: one candidate
    ps = 0.01 * rng.standard_normal((d.W, d.nu, d.nu))
    ps[:, 2, 1] += 6.0 * np.sin(2 * math.pi * 7.61 * t)  # only surface 1's solid signal
    found = sorted(d._frequencies(t, ys, ps))
    assert len(found) == 2
    assert abs(found[0] - 3.13) < 0.02 and abs(found[1] - 7.61) < 0.02


def test_frequencies_refines_the_solid_target_apart_from_d_hat(diagnoser):
    # A solid OFC's d_hat holds the tone and the surface's own -u_h.  With two cycles in the
    # window both peak in one periodogram bin, and d_hat's refined frequency is several per
    # cent off; the target with -u_h added back (the solid hypothesis's own) gives the tone's.
    d = diagnoser
    rng = np.random.default_rng(5)
    t = 1.0 + d.dt * np.arange(d.W)
    u = np.sin(2 * math.pi * 1.45 * t + 0.4)
    ys = 0.05 * rng.standard_normal((d.W, d.nu))
    ys[:, 1] += 2.5 * np.sin(2 * math.pi * 1.24 * t) - u
    ps = np.zeros((d.W, d.nu, d.nu))
    ps[:, 1, 1] = u
    found = d._frequencies(t, ys, ps)
    assert any(abs(f - 1.24) < 0.005 for f in found), found


def test_band_without_enough_periodogram_bins_is_refused(base):
    sc, (nominal, _) = base
    designed = ObserverRuntime(sc, nominal).core.designed
    with pytest.raises(DiagnosisError, match="f_min"):
        Diagnoser(designed, DiagnosisParams(f_min=5.0, f_max=5.1))
