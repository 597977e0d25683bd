"""Reference model "M" of Eqs. 4-5: the LQR-closed normal aircraft with integral action.

The gains ``[G_x, G_c]`` (one matrix ``G`` over ``x_p = [x; u_h; x_c]``) minimise

    J = sum_k dt ( sum_i w_i (z_i / s_i)^2 + w_c |x_c / s_c|^2 + w_u |delta / s_u|^2
                   + w_u |u / s_u|^2 + w_rate |delta' / s_rate|^2 )

with ``z = (theta, alpha, q, rbm, rtm)`` read through the model's output rows (output
weighting), on the exact discrete-time loop model (:meth:`DesignModel.sampled`): the sampled
form of the paper's Riccati design, ``G -> -R^-1 B_a' P`` as ``dt -> 0``.  ``delta'`` is the
servo rate ``w_a (u - delta)``, so rates are penalised whenever the servo is modelled.  The
load scales default to the open-loop peaks under the design gust of Table 2 (1-cosine,
``w_g0 = 12.845 m/s``, ``L_g = 47.9 m``), so a weight of 1 means "one open-loop peak costs as
much as one degree of pitch error".

``M`` (Eq. 5) is then ``x_m[k+1] = A_m x_m[k] + B_w w_g[k] + B_r r[k]`` with
``A_m = Phi + Gam_u G``.  The controller cannot measure ``w_g``; it drives ``M`` with the
gust reconstructed from the nose vane (``w_hat = D_g^+ (y_s - C_s x_hat)``, see
:meth:`DesignModel.gust_reconstruction`), so ``M`` shows the ideal gust response and the
tracking error ``x_m - x_hat`` reflects faults rather than the gust itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gra_design.design_model import DesignModel
from gra_design.linear import (
    DesignError,
    as_vector,
    check_dt,
    continuous_equivalent,
    decay_margin,
    dlqr,
    spectral_radius,
)


class ReferenceError(DesignError):
    """A reference-model parameter or input is invalid; the message names it."""


@dataclass(frozen=True)
class ReferenceParams:
    """Weights (dimensionless) and scales (SI) of the reference LQR.

    Parameters
    ----------
    w_theta, w_alpha, w_q, w_rbm, w_rtm, w_xc, w_u, w_rate : float
        Weights, >= 0.
    s_theta, s_alpha, s_q, s_xc, s_u, s_rate : float
        Scales (rad, rad, rad/s, rad s, rad, rad/s), > 0.
    s_rbm, s_rtm : float or None
        Load scales (N m); ``None`` = open-loop peak under the design gust.
    gust_w0, gust_length : float
        Design gust amplitude (m/s) and wavelength (m) for the automatic load scales.
    """

    w_theta: float = 1.0
    w_alpha: float = 1.0
    w_q: float = 0.1
    w_rbm: float = 16.0
    w_rtm: float = 2.0
    w_xc: float = 0.3
    w_u: float = 0.5
    w_rate: float = 0.5
    s_theta: float = math.radians(1.0)
    s_alpha: float = math.radians(1.0)
    s_q: float = math.radians(2.0)
    s_xc: float = math.radians(0.5)
    s_u: float = math.radians(5.0)
    s_rate: float = math.radians(40.0)
    s_rbm: float | None = None
    s_rtm: float | None = None
    gust_w0: float = 12.845
    gust_length: float = 47.9

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if v is None and name in ("s_rbm", "s_rtm"):
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ReferenceError(f"{name} must be a finite number, got {v!r}")
            if name.startswith("w_") and v < 0.0:
                raise ReferenceError(f"{name} must be >= 0, got {v!r}")
            if not name.startswith("w_") and v <= 0.0:
                raise ReferenceError(f"{name} must be > 0, got {v!r}")


def design_gust(dt: float, n: int, V: float, w0: float, length: float) -> np.ndarray:
    """Samples of the 1-cosine gust of Eq. 2 (one wavelength, then calm) at step ``dt``."""
    t = np.arange(n) * dt
    w = 0.5 * w0 * (1.0 - np.cos(2.0 * math.pi * V * t / length))
    w[t > length / V] = 0.0
    return w


def open_loop_peaks(dm: DesignModel, dt: float, names: tuple[str, ...], w0: float,
                    length: float, duration: float = 2.0) -> dict[str, float]:
    """Peak ``|output|`` of the open-loop aircraft (surfaces at trim) under the design gust."""
    sd = dm.sampled(dt)
    V = float(dm.source.meta.get("flight_condition", {}).get("V", 241.4))
    n_steps = int(round(duration / dt))
    w = design_gust(dt, n_steps, V, w0, length)
    rows = [dm.output_map(nm) for nm in names]
    C = np.vstack([c[dm.sx] for c, _ in rows])
    D = np.array([d for _, d in rows])
    x = np.zeros(dm.n_x)
    peak = np.zeros(len(names))
    for k in range(n_steps):
        peak = np.maximum(peak, np.abs(C @ x + D * w[k]))
        x = sd.Ad @ x + sd.Bgd[:, 0] * w[k]
    return {nm: float(p) for nm, p in zip(names, peak, strict=True)}


class ReferenceModel:
    """The reference model "M"; build it with :meth:`design`.

    Attributes
    ----------
    G : ndarray, shape (3, n_p)
        LQR gain ``u = G x_p`` (the paper's ``[G_x, G_c]``).
    P : ndarray
        Riccati solution (the LQR cost-to-go).
    A_m : ndarray
        Discrete closed loop ``Phi + Gam_u G`` (Eq. 5).
    A_m_continuous : ndarray
        ``A_p + B_p G`` of Eq. 5 in continuous time, for reference.
    x_m : ndarray
        Current state of M.
    """

    def __init__(self) -> None:  # pragma: no cover - use ReferenceModel.design
        raise TypeError("use ReferenceModel.design(design_model, dt, params)")

    @classmethod
    def design(cls, design_model: DesignModel, dt: float,
               params: ReferenceParams | None = None) -> ReferenceModel:
        """Solve the LQR of Eq. 4 and build M (Eq. 5).

        Raises
        ------
        ReferenceError
            On bad arguments, or if the Riccati equation has no stabilising solution.
        """
        if not isinstance(design_model, DesignModel):
            raise ReferenceError(f"design_model must be a DesignModel, got "
                                 f"{type(design_model).__name__}")
        params = ReferenceParams() if params is None else params
        if not isinstance(params, ReferenceParams):
            raise ReferenceError(f"params must be ReferenceParams, got {type(params).__name__}")
        self = object.__new__(cls)
        dm = self.dm = design_model
        self.dt = dt = check_dt(dt)
        self.params = p = params
        sd = self.sampled = dm.sampled(dt)
        peaks = open_loop_peaks(dm, dt, ("rbm", "rtm"), p.gust_w0, p.gust_length)
        s_rbm = p.s_rbm if p.s_rbm is not None else max(peaks["rbm"], 1e-9)
        s_rtm = p.s_rtm if p.s_rtm is not None else max(peaks["rtm"], 1e-9)
        self.load_scales = {"rbm": s_rbm, "rtm": s_rtm}
        self.open_loop_peaks = peaks
        npp, nu = dm.n_p, dm.n_u
        Q = np.zeros((npp, npp))
        for name, w, s in (("theta", p.w_theta, p.s_theta), ("alpha", p.w_alpha, p.s_alpha),
                           ("q", p.w_q, p.s_q), ("rbm", p.w_rbm, s_rbm),
                           ("rtm", p.w_rtm, s_rtm)):
            c, _ = dm.output_map(name)
            Q += w * np.outer(c, c) / s**2
        Q[dm.sc, dm.sc] += p.w_xc / p.s_xc**2 * np.eye(dm.n_c)
        R = p.w_u / p.s_u**2 * np.eye(nu)
        N = np.zeros((npp, nu))
        if dm.servo is not None:
            wa2 = dm.servo.omega**2 * p.w_rate / p.s_rate**2
            Q[dm.sa, dm.sa] += (p.w_u / p.s_u**2 + wa2) * np.eye(dm.n_a)
            R += wa2 * np.eye(nu)
            N[dm.sa] = -wa2 * np.eye(nu)
        try:
            G, P = dlqr(sd.Phi, sd.Gam_u, Q * dt, R * dt, N * dt)
        except DesignError as exc:
            raise ReferenceError(f"reference LQR: {exc}") from None
        self.Q_d, self.R_d, self.N_d = Q * dt, R * dt, N * dt
        self.G, self.P = G, P
        self.A_m = sd.Phi + sd.Gam_u @ G
        self.A_m_continuous = dm.A_p + dm.B_p @ G
        self.Gw, self.Gr = sd.Gam_w, sd.Gam_r
        self._out = {nm: dm.output_map(nm) for nm in ("theta", "q", "alpha")}
        eig = np.linalg.eigvals(self.A_m)
        self.report = {
            "spectral_radius": spectral_radius(self.A_m),
            "decay_margin_rad_s": decay_margin(eig, dt),
            "eig_continuous_equivalent": continuous_equivalent(eig, dt),
            "load_scales": dict(self.load_scales),
            "open_loop_peaks": peaks,
            "gain_norm": float(np.linalg.norm(G)),
        }
        self.reset()
        return self

    def reset(self) -> None:
        """M back to trim."""
        self.x_m = np.zeros(self.dm.n_p)

    def outputs(self, w_hat: float) -> tuple[float, float, float]:
        """``(theta_m, q_m, alpha_m)`` of the current state (Eq. 5, ``y_m = C_m x_m + D_g w``)."""
        vals = []
        for nm in ("theta", "q", "alpha"):
            c, d = self._out[nm]
            vals.append(float(c @ self.x_m + d * w_hat))
        return vals[0], vals[1], vals[2]

    def step(self, w_hat: float, r: np.ndarray) -> np.ndarray:
        """Advance M one step with gust estimate ``w_hat`` (m/s) and command ``r`` (rad).

        Returns the new state.

        Raises
        ------
        ReferenceError
            If ``w_hat`` or ``r`` is not finite or ``r`` has the wrong size.
        """
        if not math.isfinite(w_hat):
            raise ReferenceError(f"w_hat must be finite, got {w_hat!r}")
        try:
            r = as_vector("r", r, self.dm.n_c)
        except DesignError as exc:
            raise ReferenceError(str(exc)) from None
        self.x_m = self.A_m @ self.x_m + self.Gw[:, 0] * w_hat + self.Gr @ r
        return self.x_m.copy()

    def summary(self) -> dict[str, Any]:
        """Plain-data report."""
        return dict(self.report)
