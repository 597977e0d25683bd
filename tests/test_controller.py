"""Design model (Eq. 6), reference model (Eqs. 4-5), FTC (Eqs. 15-25), SOF and OL cores."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aero_toy import build_toy, closed_loop, one_minus_cosine
from gra_contract.scenario import DEFAULT_NOISE_STD
from gra_contract.topics import DIAGNOSIS_PER_SURFACE, FAULT_KINDS, REFERENCE_FIELDS, SENSOR_FIELDS
from gra_controller.adaptive import ControllerError, FTCController, FTCParams
from gra_controller.base import Controller
from gra_controller.ofc_counter import OscillationCounter
from gra_controller.openloop import OpenLoopController
from gra_controller.reference import ReferenceModel
from gra_controller.sof import SOFController, SOFError, SOFParams
from gra_design.actuator import ActuatorParams, servo_step
from gra_design.design_model import DesignModel, DesignModelError, Servo
from gra_faults.bank import ActuatorBank
from gra_faults.faults import FaultSpec
from gra_observer.uio import AdaptiveUIO

DT = 0.005
STD = np.array([DEFAULT_NOISE_STD[s] for s in SENSOR_FIELDS])
SERVO = Servo.from_params(ActuatorParams())


@pytest.fixture(scope="module")
def toy():
    return build_toy()


@pytest.fixture(scope="module")
def dm_id(toy):
    """Command = deflection (identity actuator)."""
    return DesignModel.from_model(toy)


@pytest.fixture(scope="module")
def dm_servo(toy):
    return DesignModel.from_model(toy, servo=SERVO)


@pytest.fixture(scope="module")
def ftc_id(dm_id):
    return FTCController.design(dm_id, DT), AdaptiveUIO.design(dm_id, DT)


@pytest.fixture(scope="module")
def ftc_servo(dm_servo):
    return FTCController.design(dm_servo, DT), AdaptiveUIO.design(dm_servo, DT)


def _fresh(pair):
    ctrl, obs = pair
    ctrl.reset()
    obs.reset()
    return obs, ctrl


# -- design model ---------------------------------------------------------------------------
def test_design_model_drops_kinematics_and_builds_eq6(toy, dm_servo):
    dm = dm_servo
    assert {"x_a", "z_a"} <= set(dm.dropped)
    assert "z" not in dm.measured and "z_wing" not in dm.measured
    assert "z_wing-z" in dm.measured  # z_a cancels in the difference
    assert "rbm" not in dm.measured and "rtm" not in dm.measured
    n, na = dm.n_x, dm.n_a
    assert dm.n_p == n + 3 + 2 and dm.A_p.shape == (dm.n_p, dm.n_p)
    assert np.array_equal(dm.A_p[:n, :n], dm.A)
    assert np.array_equal(dm.A_p[n + na :, :n], -dm.C_r)
    assert np.all(dm.A_p[:, n + na :] == 0.0)  # x_c feeds nothing back ...
    assert np.all(dm.C_p[:, n + na :] == 0.0)  # ... and C_p = [C, 0] does not see it
    assert np.array_equal(dm.C_o[-2:, -2:], np.eye(2))  # hence measured (documented deviation)
    assert np.array_equal(dm.B_w[n + na :], -dm.Dg_r)
    assert np.array_equal(dm.B_r[n + na :], np.eye(2))
    # Every kept state is reachable from the full model's numbering, and no dropped state
    # is read by what is measured.
    full = toy.output_rows(SENSOR_FIELDS)
    drop = [toy.state_index(s) for s in dm.dropped]
    assert np.all(dm.S_meas @ toy.C[full][:, drop] == 0.0)


def test_design_model_validation(toy):
    with pytest.raises(DesignModelError, match="reads a dropped state"):
        DesignModel.from_model(toy, measured=("z", "theta"))
    with pytest.raises(DesignModelError, match="not a Table 3"):
        DesignModel.from_model(toy, measured=("rbm",))
    with pytest.raises(DesignModelError, match="StateSpaceModel"):
        DesignModel.from_model("model")
    with pytest.raises(DesignModelError, match="omega"):
        Servo(omega=-1.0)
    dm = DesignModel.from_model(toy)
    base = dm.noise_cov()
    assert np.array_equal(dm.noise_cov({"theta": 0.0}), base)  # noise off keeps design weights
    assert not np.array_equal(dm.noise_cov({"theta": 1e-3}), base)
    with pytest.raises(DesignModelError, match="theta"):
        dm.noise_cov({"theta": -1.0})
    with pytest.raises(DesignModelError, match="unknown sensor"):
        dm.noise_cov({"pitot": 1.0})


def test_sampled_model_is_the_loop(toy, dm_servo):
    """The discrete design model reproduces plant ZOH + servo (linear range) + Euler x_c."""
    sd = dm_servo.sampled(DT)
    disc = toy.discretise(DT)
    rng = np.random.default_rng(2)
    x, delta, xc = np.zeros(toy.n_states), np.zeros(3), np.zeros(2)
    xi = np.zeros(dm_servo.n_p)
    for k in range(200):
        u = math.radians(0.2) * rng.standard_normal(3)  # small: the rate limit stays inactive
        w = 2.0 * math.sin(0.05 * k)
        y = disc.output(x, w)
        delta = servo_step(delta, u, SERVO, DT)
        xi = sd.Phi @ xi + sd.Gam_u @ u + sd.Gam_w[:, 0] * w
        xc = xc - DT * y[[1, 3]] - 0.0
        x = disc.step(x, delta, w)
        assert np.allclose(xi[dm_servo.sx], dm_servo.reduce_state(x), rtol=1e-6, atol=1e-10)
        assert np.allclose(xi[dm_servo.sa], delta, atol=1e-14)
        assert np.allclose(xi[dm_servo.sc], xc, atol=1e-12)


# -- reference model and initial gains ------------------------------------------------------
def test_reference_lqr_stabilises_and_initial_gains(dm_servo, ftc_servo):
    ctrl, _ = ftc_servo
    ref = ctrl.ref
    assert isinstance(ref, ReferenceModel)
    assert ref.report["spectral_radius"] < 1.0
    assert np.all(ref.report["eig_continuous_equivalent"].real < 0.0)
    rep = ctrl.report
    assert rep["G_e0_equals_minus_G"] < 1e-9
    assert rep["G_m0_equals_G"] < 1e-9
    assert rep["G_f0_plus_I"] < 1e-9
    assert rep["P_mp_vs_riccati"] < 1e-3  # P_mp (Lyapunov of A_pH) is the LQR cost-to-go
    # At the initial gains the law is the LQR on the estimate: u = G x_hat.
    ctrl.reset()
    x_hat = np.random.default_rng(0).standard_normal(dm_servo.n_p) * 1e-3
    u, _ = ctrl.step(0, np.zeros(10), x_hat, np.ones(3), np.zeros(3))
    u_max = ctrl.designed.params.u_max
    assert np.allclose(u, np.clip(ref.designed.G @ x_hat, -u_max, u_max),
                       rtol=1e-9, atol=1e-12)


# -- closed loops ---------------------------------------------------------------------------
def test_ftc_tracks_reference_and_cuts_loads(toy, dm_id, ftc_id):
    obs, ctrl = _fresh(ftc_id)
    gust = lambda t: one_minus_cosine(t, t0=0.2)  # noqa: E731
    out = closed_loop(toy, obs, ctrl, steps=600, gust=gust)
    ol = closed_loop(toy, None, OpenLoopController(), steps=600, gust=gust)
    fields = list(REFERENCE_FIELDS)
    assert out["ref"].shape[1] == len(fields)
    theta, theta_m = out["y"][:, 1], out["ref"][:, fields.index("theta_m")]
    # The row carries the integral states of the next step, which the observer then gets.
    xc_cols = [fields.index("x_c_theta"), fields.index("x_c_alpha")]
    assert np.allclose(out["ref"][:-1, xc_cols], out["x_c"][1:], atol=0.0)
    assert np.max(np.abs(theta - theta_m)) < 0.2 * np.max(np.abs(ol["y"][:, 1]))
    rbm = np.max(np.abs(out["y"][:, 10]))
    assert rbm < 0.9 * np.max(np.abs(ol["y"][:, 10]))
    assert np.max(np.abs(out["u"])) < ctrl.designed.params.u_max
    assert abs(theta[-1]) < math.radians(0.05)
    # The observer tracked the true state in the loop (same model, no noise).
    err = out["x_hat"][:, dm_id.sx] - np.array([dm_id.reduce_state(x) for x in out["x"]])
    assert np.max(np.abs(err[-50:])) < 1e-6 * np.max(np.abs(out["x"]))


def test_gains_and_estimates_bounded_long_run(toy, dm_servo, ftc_servo):
    obs, ctrl = _fresh(ftc_servo)
    rng = np.random.default_rng(5)
    # Turbulence: first-order Dryden-like filtered white noise, 1.5 m/s RMS.
    a = math.exp(-DT * 241.4 / 300.0)
    w = np.zeros(4000)
    for k in range(1, w.size):
        w[k] = a * w[k - 1] + 1.5 * math.sqrt(1 - a * a) * rng.standard_normal()
    bank = ActuatorBank(ActuatorParams(), DT)
    out = closed_loop(toy, obs, ctrl, steps=w.size, gust=lambda t: w[int(round(t / DT))],
                      noise_std=STD, actuator=bank, seed=9)
    assert np.all(np.isfinite(out["u"]))
    norms = ctrl.gain_norms()
    d = ctrl.designed
    assert 0.0 < norms["dG_e"] <= d.params.radius * np.linalg.norm(d.G_e0) + 1e-12
    assert norms["dG_m"] <= d.params.radius * np.linalg.norm(d.G_m0) + 1e-12
    assert norms["G_d"] < math.radians(2.0)
    assert np.all((out["l_hat"] >= 0.0) & (out["l_hat"] <= 1.0))
    assert np.min(out["l_hat"][-1]) > 0.8  # healthy stays healthy
    assert np.max(np.abs(out["fa_hat"])) < math.radians(1.0)
    assert np.std(out["y"][1000:, 1]) < math.radians(0.2)
    assert np.max(np.abs(out["x_c"])) < 1.0


def test_lock_in_place_reallocates_to_inboard_aileron(toy, ftc_servo):
    obs, ctrl = _fresh(ftc_servo)
    bank = ActuatorBank(ActuatorParams(), DT)
    lock = math.radians(5.0)
    bank.schedule(FaultSpec("roa", "lip", value=lock, start_time=0.0))
    out = closed_loop(toy, obs, ctrl, steps=2000, noise_std=STD, actuator=bank,
                      gust=lambda t: one_minus_cosine(t, t0=1.0))
    last = slice(-400, None)
    assert np.max(np.abs(out["y"][last, 1])) < math.radians(0.1)
    assert np.mean(out["delta"][last, 1]) < -math.radians(0.5)  # ria opposes roa
    assert abs(np.mean(out["fa_hat"][last, 0]) - lock) < 0.1 * lock
    assert np.mean(out["l_hat"][last, 0]) < 0.5


def test_ftc_validation(dm_id, ftc_id):
    ctrl, _ = ftc_id
    with pytest.raises(ControllerError, match="needs x_hat"):
        ctrl.step(0, np.zeros(10))
    with pytest.raises(ControllerError, match="x_hat"):
        ctrl.step(0, np.zeros(10), np.zeros(3), np.ones(3), np.zeros(3))
    with pytest.raises(ControllerError, match="gamma_d"):
        FTCParams(gamma_d=-1.0)
    with pytest.raises(ControllerError, match="unknown key"):
        FTCParams.from_mapping({"gamma": 1.0})
    assert FTCParams.from_mapping({"reference": {"w_rbm": 2.0}}).reference.w_rbm == 2.0
    with pytest.raises(ControllerError, match=r"controller\.ftc\.reference\.s_rbm: .*moment"):
        FTCParams.from_mapping({"reference": {"s_rbm": "3deg"}})
    assert FTCParams.from_mapping({"u_max": "20deg"}).u_max == pytest.approx(math.radians(20.0))
    with pytest.raises(ControllerError, match="FTCDesign"):
        FTCController(ctrl.report)


# -- SOF and OL -----------------------------------------------------------------------------
def test_sof_stable_better_than_zero_and_cached(dm_servo, tmp_path):
    params = SOFParams(cache_dir=str(tmp_path), max_iter=60)
    sof = SOFController.design(dm_servo, DT, params)
    rep = sof.report
    assert not rep["cache_hit"]
    assert rep["closed_loop_decay_rad_s"] > 0.0 and rep["sampled_spectral_radius"] < 1.0
    assert sof.cost(sof.K) < sof.cost(np.zeros_like(sof.K))
    again = SOFController.design(dm_servo, DT, params)
    assert again.report["cache_hit"]
    assert np.array_equal(again.K, sof.K)
    other = SOFController.design(dm_servo, DT, SOFParams(cache_dir=str(tmp_path), max_iter=60,
                                                          w_rbm=2.0))
    assert not other.report["cache_hit"] and len(list(tmp_path.glob("sof-*.npz"))) == 2
    # A corrupt cache file is ignored (re-optimised, same deterministic result).
    path = tmp_path / rep["cache_file"].split("/")[-1]
    path.write_bytes(b"not an npz")
    redo = SOFController.design(dm_servo, DT, params)
    assert not redo.report["cache_hit"] and np.array_equal(redo.K, sof.K)
    u, row = sof.step(0, np.ones(10) * 0.01)
    assert u.shape == (3,) and np.all(np.abs(u) <= params.u_max)
    assert row.shape == (len(REFERENCE_FIELDS),)
    assert np.all(np.isnan(row[:3])) and np.array_equal(row[3:], np.zeros(len(row) - 3))
    with pytest.raises(SOFError, match="alpha_nose"):
        SOFParams(sensors=("q", "n_z"))
    with pytest.raises(SOFError, match="repeats"):
        SOFParams(sensors=("alpha_nose", "q", "q"))
    with pytest.raises(SOFError, match=r"controller\.sof\.max_iter: must be >= 1"):
        SOFParams.from_mapping({"max_iter": 0})
    assert SOFController(sof.designed).K is sof.K  # the design is shared, not copied
    with pytest.raises(SOFError, match="y_meas"):
        sof.step(0, np.zeros(4))


def test_openloop_and_common_interface(dm_servo, ftc_servo, tmp_path):
    ol = OpenLoopController()
    u, row = ol.step(3, np.ones(10))
    assert np.array_equal(u, np.zeros(3)) and np.all(np.isnan(row[:3]))
    sof = SOFController.design(dm_servo, DT, SOFParams(cache_dir=str(tmp_path), max_iter=20))
    for c in (ol, sof, ftc_servo[0]):
        assert isinstance(c, Controller)
        assert c.x_c.shape == (2,)
    assert ftc_servo[0].uses_observer and not sof.uses_observer and not ol.uses_observer


# -- the fused laws and the fallback (issues 11 and 12) ----------------------------------------
def test_stacked_gain_update_and_allocation_are_the_papers_laws(ftc_servo):
    """One rank-one update of ``W = [G_e | G_m | G_f - G_f(0) | G_d]`` is Eqs. 22-25 (within
    rounding), and the 3x3 allocation solve is ``np.linalg.solve`` of the written formula."""
    ctrl, _ = ftc_servo
    ctrl.reset()
    d, g = ctrl.designed, ctrl.gains
    p, dt = d.params, d.dt
    rng = np.random.default_rng(21)
    for _ in range(40):
        e, x_m = 1e-3 * rng.standard_normal(d.dm.n_p), 1e-3 * rng.standard_normal(d.dm.n_p)
        f_m = 1e-3 * rng.standard_normal(3)
        g.e[:], g.x_m[:], g.f_m[:] = e, x_m, f_m
        G_e, G_m, G_f, G_d = (np.array(a) for a in (g.G_e, g.G_m, g.G_f, g.G_d))
        u = G_e @ e + G_m @ x_m + (G_f - d.G_f0) @ f_m + G_d
        np.testing.assert_allclose(g.command(), u, rtol=1e-11, atol=1e-15)
        assert g.adapt() is None
        rho = d.rho_map @ e
        mag = np.linalg.norm(rho)
        rho = np.zeros(3) if mag <= p.deadzone else rho * (1.0 - p.deadzone / mag)
        keep, Pe, Px = 1.0 - dt * p.sigma, d.P_mp @ e, d.P_mp @ x_m
        laws = (
            (G_e, d.G_e0, dt * p.gamma_e * np.outer(rho, Pe) / (d.phi_ref2 + e @ Pe),
             p.radius * np.linalg.norm(d.G_e0), g.G_e),
            (G_m, d.G_m0, dt * p.gamma_m * np.outer(rho, Px) / (d.phi_ref2 + x_m @ Px),
             p.radius * np.linalg.norm(d.G_m0), g.G_m),
            (G_f, d.G_f0, dt * p.gamma_f * np.outer(rho, f_m) / (d.f_ref2 + f_m @ f_m), 1.0,
             g.G_f),
            (G_d, np.zeros(3), dt * p.gamma_d * rho, p.u_max, g.G_d),
        )
        for G, G0, step, radius, got in laws:
            delta = (G - G0) * keep + step
            norm = np.linalg.norm(delta)
            want = G0 + (delta if norm <= radius else delta * (radius / norm))
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-14)
    l_hat, v, fa = [0.3, 1.0, 0.8], [0.01, -0.02, 0.03], [math.radians(3.0), 0.0, -0.001]
    L, N = np.diag(l_hat), d.N_alloc
    excess = np.maximum(np.abs(fa) - p.trust_f0, 0.0) / p.trust_f1
    ridge = np.diag(N) * (p.alloc_eps * (1.0 - np.array(l_hat)) ** 2 + p.trust_gain * excess**2)
    want = np.linalg.solve(L @ N @ L + np.diag(ridge), L @ N @ np.array(v))
    np.testing.assert_allclose(g.allocate(l_hat, v, fa), want, rtol=1e-12, atol=1e-16)
    ctrl.reset()


def _warm_up(ctrl, obs, toy, steps=300):
    """Run the loop long enough for the gains to leave their initial values."""
    out = closed_loop(toy, obs, ctrl, steps=steps, gust=lambda t: one_minus_cosine(t, t0=0.1))
    assert ctrl.gain_norms()["dG_e"] > 0.0 and not ctrl.fallback
    return out


def _reference_law(ctrl, x_hat):
    """The command of the reference-model gains (Theorem 2), the controller's state as is."""
    d = ctrl.designed
    e = ctrl.ref.x_m - x_hat
    u = d.G_e0 @ e + d.G_m0 @ ctrl.ref.x_m
    return np.clip(u, -d.params.u_max, d.params.u_max)


def test_nan_fault_estimate_falls_back_in_the_same_step(toy, ftc_servo):
    obs, ctrl = _fresh(ftc_servo)
    out = _warm_up(ctrl, obs, toy)
    k = len(out["u"])
    x_hat, y = out["x_hat"][-1], out["y"][-1][:10]
    want = _reference_law(ctrl, x_hat)
    u, row = ctrl.step(k, y, x_hat, np.array([1.0, np.nan, 1.0]), np.zeros(3))
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(row))
    np.testing.assert_allclose(u, want, rtol=1e-12, atol=1e-15)
    health = ctrl.health()
    assert health["fallback"] == "true" and health["fallback_step"] == str(k)
    assert "l_hat[ria]" in health["fallback_reason"] and "nan" in health["fallback_reason"]
    # From then on: the reference-model gains, not adapted any more, whatever comes in.
    for j in range(k + 1, k + 20):
        ctrl.step(j, y, x_hat, np.array([0.5, 1.0, 1.0]), np.array([0.01, 0.0, 0.0]))
    norms = ctrl.gain_norms()
    assert norms["dG_e"] == norms["dG_m"] == norms["dG_f"] == norms["G_d"] == 0.0
    assert ctrl.health()["fallback_step"] == str(k)  # the first cause is kept
    ctrl.reset()
    assert ctrl.health() == {"fallback": "false"}


def test_huge_regressor_falls_back_and_the_next_command_is_the_reference_law(toy, dm_servo):
    """A regressor so large that the gain update's norm overflows: the update is refused in the
    step it is computed, and the next command is the reference-model law's, finite.

    The huge values sit in the integral-state estimates, which drive the tracking error (the
    regressor of Eq. 22) but not the gust estimate that drives M, so M stays sound."""
    ctrl = FTCController.design(dm_servo, DT, FTCParams(antiwindup=False))
    obs = AdaptiveUIO.design(dm_servo, DT)
    out = _warm_up(ctrl, obs, toy)
    k = len(out["u"])
    y, x_hat = out["y"][-1][:10], out["x_hat"][-1]
    huge = x_hat.copy()
    huge[dm_servo.sc] = 1e160
    with np.errstate(over="ignore", invalid="ignore"):
        u, _ = ctrl.step(k, y, huge, np.ones(3), np.zeros(3))
    assert np.all(np.isfinite(u)) and ctrl.fallback and ctrl.fallback_step == k
    assert "diverged" in ctrl.fallback_reason
    want = _reference_law(ctrl, x_hat)
    u, _ = ctrl.step(k + 1, y, x_hat, np.ones(3), np.zeros(3))
    assert np.all(np.isfinite(u))
    np.testing.assert_allclose(u, want, rtol=1e-9, atol=1e-12)  # allocation with L = I


def test_runtime_reports_the_fallback_for_diagnostics(toy):
    from gra_contract.scenario import load_scenario
    from gra_controller.runtime import ControllerRuntime

    sc = load_scenario("normal")
    rt = ControllerRuntime(sc, toy, "ftc")
    assert rt.status()["fallback"] == "false"
    n_p = rt.dm.n_p
    sensors = np.concatenate([[0, 0.0], np.zeros(10)])
    state = np.concatenate([[0, 0.0], np.zeros(n_p)])
    faults = np.concatenate([[0, 0.0], [1.0, 1.0, 1.0], [np.inf, 0.0, 0.0]])
    command, reference = rt.on_estimates(sensors, state, faults)
    assert np.all(np.isfinite(command)) and np.all(np.isfinite(reference))
    status = rt.status()
    assert status["fallback"] == "true" and status["fallback_step"] == "0"
    assert "fa_hat[roa] = inf" in status["fallback_reason"]
    assert ControllerRuntime(sc, toy, "ol").status()["fallback"] == "false"


def test_ofc_counter_holds_through_a_confidence_dip_and_lets_go_with_the_kind(dm_servo):
    # Engaged at the confidence threshold, the counter stays on while the diagnosis still names
    # the oscillation (a window's dip would switch it off and on within 0.1 s); it lets go
    # when the diagnosis names something else, and a reset forgets it.
    n = len(DIAGNOSIS_PER_SURFACE)
    nu = dm_servo.n_u
    counter = OscillationCounter(dm_servo, DT, SERVO.max_rate)

    def row(conf, kind="ofc_solid"):
        d = np.zeros(n * nu)
        d[0:n] = [FAULT_KINDS[kind], conf, 0.0, 0.0, math.radians(1.0), 7.0, 0.3, 1.0,
                  math.radians(1.0)]
        return d

    def respond(d):
        return counter.respond(d, 0.9, [1.0] * nu, [0.0] * nu, 2.0)

    assert respond(row(0.5)) is None  # not yet confident: not engaged
    assert respond(row(0.95)) is not None and counter.engaged == (0, FAULT_KINDS["ofc_solid"])
    assert respond(row(0.5)) is not None  # the dip: held
    assert respond(row(0.5, "ofc_liquid")) is None and counter.engaged is None  # another kind
    respond(row(0.95))
    counter.reset()
    assert counter.engaged is None and respond(row(0.5)) is None
