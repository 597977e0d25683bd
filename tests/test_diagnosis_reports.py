"""What the diagnosis reports over a whole run: a size that holds when the excitation fades,
and no wrong kind shown while a fault's kind is being resolved (issue 13's follow-up).

The loop cases are the paper's Section 5 LOE case and study cases (``gra_sil.identify``,
seed 1) in which the diagnosis used to show a wrong kind for a while; the unit tests pin the
rules that prevent it (``gra_observer.diagnosis``).
"""

import math

import numpy as np
import pytest

from gra_contract.scenario import load_scenario
from gra_contract.topics import DIAGNOSIS_PER_SURFACE, SURFACES
from gra_observer import diagnosis as dg
from gra_observer.diagnosis import LIP, LOE, OFC_LIQUID, OFC_SOLID, DiagnosisParams, _Fit
from gra_observer.runtime import ObserverRuntime
from gra_plant.runtime import plant_models
from gra_sil.identify import case_scenario, draw_cases
from gra_sil.loop import run

DEG = math.pi / 180.0
_PER = len(DIAGNOSIS_PER_SURFACE)


@pytest.fixture(scope="module")
def base():
    sc = load_scenario("normal")
    return sc, plant_models(sc)


@pytest.fixture
def diagnoser(base):
    sc, (nominal, _) = base
    return ObserverRuntime(sc, nominal).diagnoser


def _surface_columns(result, surface):
    d = result.arrays["observer/diagnosis"]
    j = SURFACES.index(surface)
    return d[:, 1], d[:, 2 + _PER * j : 2 + _PER * (j + 1)]


def test_section5_loe_size_holds_to_the_end_of_the_run():
    # roa LOE l = 0.5 from t = 0, Table 2 gust at 1 s: after the gust the surfaces hardly
    # move, and a window-by-window l_hat drifted to 0.555 by 10 s
    r = run(load_scenario("loe"), "ftc")
    t, roa = _surface_columns(r, "roa")
    ident = np.flatnonzero(roa[:, 0] == LOE)
    assert ident.size and t[ident[0]] <= 2.5
    after = roa[ident[0] :]
    assert np.all(after[:, 0] == LOE)  # never another kind, nor undetermined again
    assert np.max(np.abs(after[:, 2] - 0.5)) <= 0.05
    assert abs(after[-1, 2] - 0.5) <= 0.05 and t[-1] >= 9.99


@pytest.mark.parametrize(("seed", "probe_deg", "index"), [
    (1, 1.0, 45),  # roa solid OFC 0.89 deg at 9.8 Hz: was shown as an LOE for 0.7 s
    (1, 1.0, 143),  # re solid OFC 2.9 deg at 2.5 Hz: was shown liquid at 6.9 s
    (1, 1.0, 64),  # ria lock at 3.4 deg: was shown as a liquid OFC at 0.90 Hz
    (1, 0.0, 10),  # ria solid OFC 0.67 deg at 8.9 Hz: was shown as a lock near 0
    (1, 0.0, 103),  # ria liquid OFC 1.7 deg at 2.2 Hz: was shown solid at 7.8 s
    (5000, 0.0, 85),  # ria LOE l = 0.23, still surface: was shown as a lock at -0.4 deg
])
def test_no_wrong_kind_is_ever_shown(base, seed, probe_deg, index):
    sc, models = base
    case = next(c for c in draw_cases(index + 1, 0, seed) if c.index == index)
    r = run(case_scenario(sc, case, probe_deg * DEG), "ftc", models=models)
    t, rows = _surface_columns(r, case.surface)
    truth = {"lip": LIP, "loe": LOE, "ofc_liquid": OFC_LIQUID, "ofc_solid": OFC_SOLID}
    shown = set(rows[t >= case.onset, 0].astype(int).tolist())
    assert shown <= {0, dg.UNDETERMINED, truth[case.kind]}
    assert rows[-1, 0] == truth[case.kind]  # and the right one is reached


# -- the rules, one at a time ------------------------------------------------------------------

def _loe_fit(a, info):
    return _Fit(LOE, 0, 0.0, a=a, info=info)


def test_a_poorly_excited_window_does_not_move_the_loe_size(diagnoser):
    d = diagnoser
    l_rich = d._loe_l(_loe_fit(-0.5, 10000.0))
    assert l_rich == pytest.approx(0.5)
    # excitation fades: a window with a fifth of the information says l = 0.6; ignored
    assert d._loe_l(_loe_fit(-0.4, 2000.0)) == pytest.approx(0.5)
    # an equally informative window is averaged in, weighted by its information
    assert d._loe_l(_loe_fit(-0.45, 10000.0)) == pytest.approx(0.525)


def test_loe_size_keeps_a_bounded_history(diagnoser):
    d = diagnoser
    for k in range(3 * dg._LOE_KEEP):
        d._loe_l(_loe_fit(-0.5 + 1e-4 * k, 1000.0))
    assert len(d._loe) == dg._LOE_KEEP


def test_a_lock_near_neutral_must_fit_down_to_the_noise(diagnoser):
    d = diagnoser
    lim = d.params.misfit_max
    near = _Fit(LIP, 0, 0.0, p=0.2 * DEG, misfit=lim * 1.1)
    assert not d._adequate(near)  # an oscillation left in the residual: not a lock
    assert d._adequate(_Fit(LIP, 0, 0.0, p=0.2 * DEG, misfit=lim * 0.9))
    # a large lock is told by its step; its straddling residual is not held against it
    assert d._adequate(_Fit(LIP, 0, 0.0, p=10 * DEG, misfit=50.0))
    assert not d._adequate(_Fit(LOE, 0, 0.0, a=-0.6, misfit=lim * 1.1))
    assert d._adequate(_Fit(OFC_SOLID, 0, 0.0, misfit=lim * 3))  # clipped waves: unchecked


def test_a_still_surface_where_an_loe_would_hold_it_is_not_called_locked(diagnoser):
    d = diagnoser
    # a lock fit without excitation inside [0, u_h] (flagged in _fits): as much an LOE
    assert not d._adequate(_Fit(LIP, 1, 0.0, p=-0.4 * DEG, misfit=1.0, excited=False))
    assert d._adequate(_Fit(LIP, 1, 0.0, p=-0.4 * DEG, misfit=1.0, excited=True))


def test_liquid_and_solid_are_not_swapped_without_excitation(diagnoser):
    d = diagnoser
    d.identified = _Fit(OFC_LIQUID, 1, 0.0, alpha=0.01 + 0j, f=2.0)
    assert d._sister(_Fit(OFC_SOLID, 1, 0.0, f=2.0, excited=False))
    assert not d._sister(_Fit(OFC_SOLID, 0, 0.0, f=2.0))  # another surface
    assert not d._sister(_Fit(LOE, 1, 0.0))


def test_a_size_sliding_with_the_window_is_not_steady(diagnoser):
    d = diagnoser
    k = d.params.kind_confirm
    # an LOE whose l slides by 0.04 a window (the window straddling the onset)
    assert not any(d._steady(_Fit(LOE, 0, 0.0, a=-0.2 - 0.04 * q)) for q in range(2 * k))
    d._run_prev, d._run = None, 0
    assert [d._steady(_Fit(LOE, 0, 0.0, a=-0.5 + 0.005 * q)) for q in range(k)][-1]
    d._run_prev, d._run = None, 0
    # a small lock sliding by 0.3 deg a window, then still
    assert not any(d._steady(_Fit(LIP, 0, 0.0, p=(0.3 * q) * DEG)) for q in range(2 * k))
    d._run_prev, d._run = None, 0
    # beyond _LOCK_CLEAR the kind alone counts: steady after kind_confirm windows
    big = [d._steady(_Fit(LIP, 0, 0.0, p=(12.0 + 0.3 * q) * DEG)) for q in range(k)]
    assert big == [False] * (k - 1) + [True]


def test_a_trend_at_the_bottom_of_the_band_is_not_an_oscillation(diagnoser):
    d = diagnoser
    t = 3.0 + d.dt * np.arange(d.W)
    ys = np.zeros((d.W, d.nu))
    ys[d.W // 2 :, 0] = 40.0  # a step in the window (noise units)
    ys += 0.2 * np.random.default_rng(3).standard_normal(ys.shape)
    ps = np.zeros((d.W, d.nu, d.nu))
    found = d._frequencies(t, ys, ps)
    assert all(f >= (1.0 + dg._EDGE) * d.params.f_min for f in found)
    # while a true 1.1 Hz tone is kept
    ys2 = 20.0 * np.sin(2 * math.pi * 1.1 * t)[:, None] * np.array([1.0, 0.0, 0.0])
    assert any(abs(f - 1.1) < 0.05 for f in d._frequencies(t, ys2, ps))


def test_bad_new_parameters_are_refused_by_name():
    with pytest.raises(dg.DiagnosisError, match="pe_relative"):
        DiagnosisParams.from_mapping({"pe_relative": 1.5})
    with pytest.raises(dg.DiagnosisError, match="misfit_max"):
        DiagnosisParams.from_mapping({"misfit_max": 0.0})
