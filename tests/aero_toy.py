"""A small but representative flexible-aircraft model for fast unit tests (not a test file).

Longitudinal rigid body (surge, heave, pitch) plus three elastic modes (1st wing bending, wing
torsion, 2nd wing bending), one Roger lag state on the motion and one on the aileron input,
first-order Pade delays of the gust at the wing and the tail, and 60 Hz first-order filters on
the accelerometers and the load outputs (so no ``D u`` term is needed).  Axes: z up, theta
nose-up, deflections trailing-edge down; ``w_g`` positive up.  ``x_a`` and ``z_a`` are pure
kinematic integrators (zero columns of A), ``alpha_nose`` reads the gust directly (``Dg``).

The numbers are plausible for a regional jet at the paper's flight point (V = 241.4 m/s) but are
invented: the toy is for testing the cores, not for results.
"""

from __future__ import annotations

import numpy as np

from gra_contract.topics import SURFACES
from gra_design.statespace import REQUIRED_OUTPUTS, StateSpaceModel

V = 241.4
G0 = 9.80665
STATES = (
    "x_a", "z_a", "theta", "eta1", "eta2", "eta3", "x_a_dot", "z_a_dot", "q", "eta1_dot",
    "eta2_dot", "eta3_dot", "lag_motion", "lag_aileron", "pade_wing", "pade_tail", "filt_a_z",
    "filt_a_z_wing", "filt_rbm", "filt_rtm",
)


def build_toy(*, flexible_scale: float = 1.0) -> StateSpaceModel:
    """Return the toy :class:`StateSpaceModel` (20 states, 3 inputs, 12 outputs).

    Parameters
    ----------
    flexible_scale : float
        Multiplies the aerodynamic forcing of the elastic modes (1 = nominal), to make an
        off-design plant for robustness tests.
    """
    n, m = len(STATES), len(SURFACES)
    idx = {s: i for i, s in enumerate(STATES)}

    def st(name: str) -> np.ndarray:
        v = np.zeros(n + m + 1)
        v[idx[name]] = 1.0
        return v

    def inp(j: int) -> np.ndarray:
        v = np.zeros(n + m + 1)
        v[n + j] = 1.0
        return v

    gust = np.zeros(n + m + 1)
    gust[-1] = 1.0
    roa, ria, re = (inp(j) for j in range(m))

    tau_w, tau_t = 14.0 / V, 30.0 / V
    w_wing = -gust + st("pade_wing")  # first-order Pade of the nose-to-wing delay
    w_tail = -gust + st("pade_tail")
    alpha_in = st("theta") - st("z_a_dot") / V
    alpha_w = (alpha_in + w_wing / V + 0.5 * st("eta2") - 0.5 * st("eta1_dot") / V
               - 0.2 * st("eta3_dot") / V)
    alpha_t = alpha_in + w_tail / V + 15.0 * st("q") / V
    lam = 8.0  # the paper's single lag root (rad/s)
    flap_lag = roa + ria - st("lag_aileron")  # Roger form s/(s+lam) on the aileron lift

    z_dd = (190.0 * alpha_w + 25.0 * alpha_t + 22.0 * roa + 28.0 * ria + 15.0 * re
            - 4.0 * st("lag_motion") + 3.0 * flap_lag)
    q_d = (1.5 * alpha_w - 9.0 * alpha_t - 1.0 * st("q") - 2.5 * roa - 1.2 * ria - 22.0 * re
           - 1.0 * st("lag_motion") - 0.4 * flap_lag)
    fs = flexible_scale
    w1, w2, w3, zeta = 2 * np.pi * 3.0, 2 * np.pi * 9.0, 2 * np.pi * 14.0, 0.02
    e1_dd = (-w1**2 * st("eta1") - 2 * zeta * w1 * st("eta1_dot")
             + fs * (4000.0 * alpha_w + 1500.0 * roa + 1200.0 * ria - 200.0 * st("lag_motion")
                     + 150.0 * flap_lag))
    e2_dd = (-w2**2 * st("eta2") - 2 * zeta * w2 * st("eta2_dot")
             + fs * (150.0 * alpha_w - 120.0 * roa - 60.0 * ria - 5.0 * st("lag_motion")))
    e3_dd = (-w3**2 * st("eta3") - 2 * zeta * w3 * st("eta3_dot")
             + fs * (-800.0 * alpha_w - 600.0 * roa + 300.0 * ria))
    a_z_raw = z_dd - 1.0 * q_d
    a_zw_raw = z_dd + e1_dd - 2.0 * q_d
    k_b, k_t = 1.4e6, 2.0e7
    rbm_raw = k_b * (st("eta1") + 0.15 * st("eta3"))
    rtm_raw = k_t * st("eta2")
    wf = 2 * np.pi * 60.0

    deriv = {
        "x_a": st("x_a_dot"), "z_a": st("z_a_dot"), "theta": st("q"),
        "eta1": st("eta1_dot"), "eta2": st("eta2_dot"), "eta3": st("eta3_dot"),
        "x_a_dot": -0.05 * st("x_a_dot") - G0 * st("theta"),
        "z_a_dot": z_dd, "q": q_d, "eta1_dot": e1_dd, "eta2_dot": e2_dd, "eta3_dot": e3_dd,
        "lag_motion": -lam * st("lag_motion") + st("q") + 0.5 * st("eta2_dot"),
        "lag_aileron": lam * (roa + ria - st("lag_aileron")),
        "pade_wing": (-2.0 * st("pade_wing") + 4.0 * gust) / tau_w,
        "pade_tail": (-2.0 * st("pade_tail") + 4.0 * gust) / tau_t,
        "filt_a_z": wf * (a_z_raw - st("filt_a_z")),
        "filt_a_z_wing": wf * (a_zw_raw - st("filt_a_z_wing")),
        "filt_rbm": wf * (rbm_raw - st("filt_rbm")),
        "filt_rtm": wf * (rtm_raw - st("filt_rtm")),
    }
    M = np.vstack([deriv[s] for s in STATES])
    outputs = {
        "z": st("z_a"), "theta": st("theta"), "q": st("q"), "alpha": alpha_in,
        "a_z": st("filt_a_z"), "n_z": st("filt_a_z") / G0, "z_wing": st("z_a") + st("eta1"),
        "theta_wing": st("theta") + st("eta2"), "a_z_wing": st("filt_a_z_wing"),
        "alpha_nose": alpha_in - 16.0 * st("q") / V + gust / V,
        "rbm": st("filt_rbm"), "rtm": st("filt_rtm"),
    }
    Y = np.vstack([outputs[o] for o in REQUIRED_OUTPUTS])
    return StateSpaceModel(
        A=M[:, :n], B=M[:, n : n + m], Bg=M[:, n + m :], C=Y[:, :n], Dg=Y[:, n + m :],
        state_names=STATES, meta={"builder": "tests/aero_toy.py", "flight_condition": {"V": V}},
    )


def one_minus_cosine(t: np.ndarray, t0: float = 0.5, w0: float = 12.845, length: float = 47.9,
                     speed: float = V) -> np.ndarray:
    """The paper's design gust (Eq. 2, Table 2), one wavelength starting at ``t0``."""
    tt = np.asarray(t, dtype=float) - t0
    w = 0.5 * w0 * (1.0 - np.cos(2.0 * np.pi * speed * tt / length))
    return np.where((tt >= 0.0) & (tt <= length / speed), w, 0.0)


def closed_loop(model, observer, controller, *, steps: int, dt: float = 0.005, gust=None,
                noise_std=None, seed: int = 0, actuator=None, fault=None) -> dict:
    """Minimal local loop: plant (ZOH) -> observer -> controller -> actuator -> plant.

    ``actuator`` is an object with ``step(k, t, u) -> (deflection, rate)`` (e.g. the bench's
    ``gra_faults.bank.ActuatorBank``); without it the command is the deflection, plus the
    constant additive ``fault`` (rad, 3 values) if given.  Returns the recorded signals.
    """
    disc = model.discretise(dt)
    rng = np.random.default_rng(seed)
    x = np.zeros(model.n_states)
    u_prev = None
    names = ("y", "u", "delta", "x", "x_hat", "l_hat", "fa_hat", "ref", "x_c")
    rec: dict[str, list] = {k: [] for k in names}
    for k in range(steps):
        t = k * dt
        w = 0.0 if gust is None else float(gust(t))
        y = disc.output(x, w)
        sensors = y[:10].copy()
        if noise_std is not None:
            sensors += noise_std * rng.standard_normal(10)
        if observer is not None:
            x_hat, l_hat, fa_hat = observer.step(sensors, controller.x_c, u_prev)
        else:
            x_hat = l_hat = fa_hat = None
        x_c = controller.x_c
        u, ref = controller.step(k, sensors, x_hat, l_hat, fa_hat)
        if actuator is not None:
            delta, _ = actuator.step(k, t, u)
        else:
            delta = u + (0.0 if fault is None else np.asarray(fault))
        for key, val in zip(names, (y, u, delta, x, x_hat, l_hat, fa_hat, ref, x_c), strict=True):
            rec[key].append(None if val is None else np.array(val, dtype=float))
        x = disc.step(x, delta, w)
        u_prev = u
    return {k: (np.array(v) if v[0] is not None else None) for k, v in rec.items()}
