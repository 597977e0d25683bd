"""Adaptive unknown-input observer (Eqs. 7-13) and fault estimation (Eqs. 20-21)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aero_toy import build_toy, one_minus_cosine
from gra_contract.scenario import DEFAULT_NOISE_STD
from gra_contract.topics import SENSOR_FIELDS
from gra_design.design_model import DesignModel, Servo
from gra_observer.estimation import EstimationError, FaultEstimatorParams
from gra_observer.uio import MATCH_TOL, AdaptiveUIO, ObserverError, ObserverParams

DT = 0.005
STD = np.array([DEFAULT_NOISE_STD[s] for s in SENSOR_FIELDS])


@pytest.fixture(scope="module")
def toy():
    return build_toy()


@pytest.fixture(scope="module")
def toy_dm(toy):
    return DesignModel.from_model(toy)


@pytest.fixture(scope="module")
def real():
    from gra_plant.builder import build_model

    return build_model()


def _open_loop(model, obs, steps, *, fault=(0.0, 0.0, 0.0), u=None, gust=None, noise=True,
               x0=None, seed=3):
    """Plant driven by ``u + fault`` (command = deflection), observer alongside."""
    disc = model.discretise(DT)
    rng = np.random.default_rng(seed)
    x = np.zeros(model.n_states) if x0 is None else x0.copy()
    errs, fa, lh, xs = [], [], [], []
    dm = obs.designed.dm
    prev = None
    for k in range(steps):
        w = 0.0 if gust is None else float(gust(k * DT))
        y = disc.output(x, w)[:10] + (STD * rng.standard_normal(10) if noise else 0.0)
        cmd = np.zeros(3) if u is None else u(k)
        x_hat, l_hat, f_hat = obs.step(y, np.zeros(2), prev)
        errs.append(dm.reduce_state(x) - x_hat[dm.sx])
        xs.append(dm.reduce_state(x))
        fa.append(f_hat)
        lh.append(l_hat)
        x = disc.step(x, cmd + np.asarray(fault), w)
        prev = cmd
    _open_loop.states = np.array(xs)
    return np.array(errs), np.array(fa), np.array(lh)


@pytest.mark.parametrize("servo", [None, Servo(2 * math.pi * 8.0)])
def test_matching_conditions_schur_and_decoupling(toy, servo):
    dm = DesignModel.from_model(toy, servo=servo)
    obs = AdaptiveUIO.design(dm, DT)
    rep, m = obs.report, obs.designed.matrices
    assert set(rep["matching"]) == {"eq8", "eq9", "eq10"}
    assert max(rep["matching"].values()) <= MATCH_TOL
    # Eqs. 8-10 recomputed here from the exposed matrices, not from the report.
    I = np.eye(dm.n_p)
    assert np.allclose(m.J, I - m.H @ m.C_o, atol=1e-12)
    assert np.allclose(m.F, m.J @ m.A_o - m.K1 @ m.C_o, atol=1e-12)
    assert np.allclose(m.K2, m.F @ m.H, atol=1e-12)
    assert rep["spectral_radius_F"] < 1.0
    assert rep["decay_margin_F_rad_s"] >= 0.99 * ObserverParams().decay_margin
    assert rep["decay_margin_state_fault_rad_s"] >= 0.99 * ObserverParams().decay_margin
    # The gust enters neither through J B_w - K D_g nor through H D_g (exact decoupling).
    bw = np.linalg.norm(m.Bw_o)
    assert np.linalg.norm(m.J @ m.Bw_o - m.K @ m.D_o) / bw < 1e-10
    assert np.linalg.norm(m.H @ m.D_o) / bw < 1e-10
    route = rep["paper_route"]
    assert route["rank_condition_holds"] == (route["rank_CpBw"] == route["rank_Bw"])
    # Faults stay visible.
    assert np.linalg.matrix_rank(m.JB[: dm.n_x]) == 3


def test_plain_uio_error_decays(toy, toy_dm):
    obs = AdaptiveUIO.design(toy_dm, DT, ObserverParams(adapt=False))
    x0 = np.zeros(toy.n_states)
    rng = np.random.default_rng(7)
    for name, scale in (("theta", 0.01), ("z_a_dot", 1.0), ("q", 0.02), ("eta1", 0.05),
                        ("eta2_dot", 0.05), ("pade_wing", 0.3)):
        x0[toy.state_index(name)] = scale * rng.standard_normal()
    err, _, _ = _open_loop(toy, obs, 1800, noise=False, x0=x0)
    e0 = np.linalg.norm(toy_dm.reduce_state(x0))
    assert np.linalg.norm(err[-1]) < 1e-6 * e0
    assert np.linalg.norm(err[100]) > 1e-3 * e0  # it does take time: the test can fail


def test_gust_does_not_enter_the_error(toy, toy_dm):
    obs = AdaptiveUIO.design(toy_dm, DT, ObserverParams(adapt=False))
    x0 = np.zeros(toy.n_states)
    x0[toy.state_index("q")] = 0.01
    calm, _, _ = _open_loop(toy, obs, 400, noise=False, x0=x0)
    x_calm = _open_loop.states
    obs.reset()
    gusty, _, _ = _open_loop(toy, obs, 400, noise=False, x0=x0,
                             gust=lambda t: one_minus_cosine(t, t0=0.2))
    response = np.max(np.abs(_open_loop.states - x_calm), axis=0)  # what the gust did
    leak = np.max(np.abs(gusty - calm), axis=0)
    excited = response > 1e-8  # the aileron lag state is not driven by the gust
    assert excited.sum() >= toy_dm.n_x - 1
    assert np.max(leak[excited] / response[excited]) < 1e-6
    assert np.max(leak[~excited], initial=0.0) < 1e-8


@pytest.mark.parametrize("surface", [0, 2])
def test_constant_additive_fault_toy(toy_dm, toy, surface):
    obs = AdaptiveUIO.design(toy_dm, DT)
    fault = np.zeros(3)
    fault[surface] = math.radians(3.0)
    _, fa, lh = _open_loop(toy, obs, 800, fault=fault)
    est = fa[-100:].mean(axis=0)
    assert abs(est[surface] - fault[surface]) < 0.1 * abs(fault[surface])
    others = [i for i in range(3) if i != surface]
    assert np.all(np.abs(est[others]) < 0.1 * abs(fault[surface]))


def test_constant_additive_fault_real(real):
    dm = DesignModel.from_model(real)
    obs = AdaptiveUIO.design(dm, DT)
    fault = np.array([math.radians(2.0), 0.0, 0.0])
    _, fa, _ = _open_loop(real, obs, 800, fault=fault)
    est = fa[-100:].mean(axis=0)
    assert abs(est[0] - fault[0]) < 0.1 * fault[0]
    assert obs.report["decay_margin_state_fault_rad_s"] >= 0.99 * ObserverParams().decay_margin
    assert "z_wing-z" in dm.measured


def test_lock_in_place_is_split_into_l_and_f(toy_dm, toy):
    """roa locked at 5 deg while it is commanded to move: l_hat -> 0, f_hat -> 5 deg."""
    obs = AdaptiveUIO.design(toy_dm, DT)
    lock = math.radians(5.0)

    def u(k):
        return np.array([math.radians(2.0) * math.sin(2 * math.pi * 0.7 * k * DT), 0.0, 0.0])

    disc = toy.discretise(DT)
    rng = np.random.default_rng(11)
    x = np.zeros(toy.n_states)
    prev = None
    for k in range(1200):
        y = disc.output(x, 0.0)[:10] + STD * rng.standard_normal(10)
        _, l_hat, f_hat = obs.step(y, np.zeros(2), prev)
        cmd = u(k)
        x = disc.step(x, np.array([lock, 0.0, 0.0]), 0.0)
        prev = cmd
    assert l_hat[0] < 0.15
    assert abs(f_hat[0] - lock) < 0.1 * lock
    assert np.all(l_hat[1:] > 0.9)


def test_estimates_bounded_by_projection(toy_dm, toy):
    p = ObserverParams(estimation=FaultEstimatorParams(f_max=math.radians(2.0)))
    obs = AdaptiveUIO.design(toy_dm, DT, p)
    _, fa, lh = _open_loop(toy, obs, 600, fault=np.array([math.radians(8.0), 0.0, 0.0]))
    assert np.max(np.abs(fa)) <= math.radians(2.0) + 1e-12
    assert np.all((lh >= 0.0) & (lh <= 1.0))
    assert np.max(np.abs(fa[:, 0])) == pytest.approx(math.radians(2.0))


def test_step_and_parameter_validation(toy_dm):
    obs = AdaptiveUIO.design(toy_dm, DT)
    with pytest.raises(ObserverError, match="y_meas"):
        obs.step(np.zeros(9), np.zeros(2), None)
    with pytest.raises(ObserverError, match="x_c"):
        obs.step(np.zeros(10), np.zeros(3), None)
    obs.step(np.zeros(10), np.zeros(2), None)
    with pytest.raises(ObserverError, match="u_prev is None"):
        obs.step(np.zeros(10), np.zeros(2), None)
    with pytest.raises(ObserverError, match="u_prev"):
        obs.step(np.zeros(10), np.zeros(2), np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ObserverError, match="decay_margin"):
        ObserverParams(decay_margin=-1.0)
    with pytest.raises(ObserverError, match="gust_decoupling"):
        ObserverParams(gust_decoupling="state")
    with pytest.raises(ObserverError, match="unknown key"):
        ObserverParams.from_mapping({"decay": 1.0})
    with pytest.raises(EstimationError, match="alpha"):
        FaultEstimatorParams(alpha=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError):
        AdaptiveUIO.design("not a model", DT)
    assert ObserverParams.from_mapping({"estimation": {"beta": 2.0}}).estimation.beta == (
        2.0, 2.0, 2.0)
    # The loader names the dotted path and converts unit strings to SI.
    with pytest.raises(ObserverError, match=r"observer\.estimation\.u_ref: must be > 0"):
        ObserverParams.from_mapping({"estimation": {"u_ref": -1.0}})
    est = ObserverParams.from_mapping({"estimation": {"f_max": "20deg"}}).estimation
    assert est.f_max == pytest.approx(math.radians(20.0))


def test_observers_share_one_frozen_design(toy_dm):
    """The design is computed once; each observer built from it has its own state."""
    obs = AdaptiveUIO.design(toy_dm, DT)
    twin = AdaptiveUIO(obs.designed)
    rng = np.random.default_rng(1)
    for k in range(5):
        obs.step(0.01 * rng.standard_normal(10), np.zeros(2), None if k == 0 else np.zeros(3))
    assert np.any(obs.x_hat != 0.0) and np.all(twin.x_hat == 0.0) and twin.k == 0
    with pytest.raises(ObserverError, match="ObserverDesign"):
        AdaptiveUIO(obs.report)


# -- the per-step arithmetic (issue 11) --------------------------------------------------------
def _split_reference(p, threshold, dt, l_hat, f_hat, d_hat, u):
    """The Eq. 20 laws as numpy expressions (module docstring of gra_observer.estimation)."""
    eps = d_hat - ((l_hat - 1.0) * u + f_hat)
    dz = np.sign(eps) * np.maximum(np.abs(eps) - threshold, 0.0)
    f = f_hat + dt * np.asarray(p.beta) * (dz - p.sigma_f * f_hat)
    grad_l = dz * u / (p.u_ref**2 + u**2)
    l_ = l_hat + dt * np.asarray(p.alpha) * (grad_l - p.sigma_l * (l_hat - 1.0))
    return np.clip(l_, 0.0, 1.0), np.clip(f, -p.f_max, p.f_max), eps


def test_fault_split_on_floats_is_the_numpy_laws_bit_for_bit():
    from gra_observer.estimation import FaultSplitter

    p = FaultEstimatorParams(alpha=(2.0, 0.0, 5.0), beta=(6.0, 1.0, 0.0), f_max=math.radians(3))
    d_std = np.array([1e-4, 0.0, 3e-4])
    split = FaultSplitter(p, d_std, DT)
    rng = np.random.default_rng(12)
    l_hat, f_hat = np.ones(3), np.zeros(3)
    for k in range(600):
        d_hat = math.radians(4.0) * rng.standard_normal(3)
        u = math.radians(3.0) * rng.standard_normal(3)
        if k % 50 == 0:  # exact zeros and a residual inside the dead zone
            d_hat[1], u[2] = 0.0, -0.0
        split.update(d_hat, u)
        l_hat, f_hat, eps = _split_reference(p, split.threshold, DT, l_hat, f_hat, d_hat, u)
        np.testing.assert_array_equal(split.l_hat, l_hat)
        np.testing.assert_array_equal(split.f_hat, f_hat)
        np.testing.assert_array_equal(split.residual, eps)


def test_advance_is_step_bit_for_bit_and_the_fused_products_are_eq7(toy, toy_dm):
    """:meth:`advance` (the runtime's entry) and :meth:`step` give the same bits; both are
    Eq. 7 and the Eq. 21 update within rounding of the separate products."""
    obs, twin = AdaptiveUIO.design(toy_dm, DT), AdaptiveUIO.design(toy_dm, DT)
    d = obs.designed
    m, dm = d.matrices, toy_dm
    rng = np.random.default_rng(3)
    x_o, d_hat, y_prev = np.zeros(dm.n_p), np.zeros(3), None
    for k in range(300):
        y = 0.01 * rng.standard_normal(10)
        x_c = 0.001 * rng.standard_normal(2)
        u = None if k == 0 else math.radians(1.0) * rng.standard_normal(3)
        x_hat, l_hat, fa_hat = obs.step(y, x_c, u)
        twin.advance(y, x_c, u)
        np.testing.assert_array_equal(twin.x_hat, x_hat)
        np.testing.assert_array_equal(np.array(twin.estimates()), np.array([l_hat, fa_hat]))
        # The same step with one product per term (toy_dm has no servo: u_h = u).
        y_o = np.concatenate([dm.S_meas @ y, x_c])
        if k > 0:
            x_o = m.F @ x_o + m.JB @ (u + d_hat) + m.K @ y_prev
        ref = x_o + m.H @ y_o
        np.testing.assert_allclose(x_hat, ref, rtol=1e-12, atol=1e-15)
        resid = dm.S_meas @ y - dm.C_s @ x_hat[: dm.n_x]
        assert obs.w_hat == pytest.approx(float((d.Dp @ resid)[0]), rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(obs.e_y, d.T @ resid, rtol=1e-12, atol=1e-15)
        if k > 0:
            lim = 2.0 * d.params.estimation.f_max
            want = np.clip(d_hat + d.Gamma_d @ (d.T @ resid), -lim, lim)
            np.testing.assert_allclose(obs.d_hat, want, rtol=1e-12, atol=1e-15)
        x_o, d_hat, y_prev = obs.x_o, obs.d_hat, y_o  # continue from the observer's own state
