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

from gra_contract.config import setting, validate
from gra_controller.base import checked_vector
from gra_design.cache import cached_design
from gra_design.design_model import DesignModel, checked_design_args
from gra_design.linear import (
    DesignError,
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

    Each field's rule is in its :func:`~gra_contract.config.setting`, checked on construction
    (scales also take unit strings, ``'1deg'``, ``'5kN*m'``).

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

    w_theta: float = setting(1.0, ge=0.0)
    w_alpha: float = setting(1.0, ge=0.0)
    w_q: float = setting(0.1, ge=0.0)
    w_rbm: float = setting(16.0, ge=0.0)
    w_rtm: float = setting(2.0, ge=0.0)
    w_xc: float = setting(0.3, ge=0.0)
    w_u: float = setting(0.5, ge=0.0)
    w_rate: float = setting(0.5, ge=0.0)
    s_theta: float = setting(math.radians(1.0), dim="angle", gt=0.0)
    s_alpha: float = setting(math.radians(1.0), dim="angle", gt=0.0)
    s_q: float = setting(math.radians(2.0), dim="angular_rate", gt=0.0)
    s_xc: float = setting(math.radians(0.5), gt=0.0)
    s_u: float = setting(math.radians(5.0), dim="angle", gt=0.0)
    s_rate: float = setting(math.radians(40.0), dim="angular_rate", gt=0.0)
    s_rbm: float | None = setting(None, dim="moment", gt=0.0)
    s_rtm: float | None = setting(None, dim="moment", gt=0.0)
    gust_w0: float = setting(12.845, dim="speed", gt=0.0)
    gust_length: float = setting(47.9, dim="length", gt=0.0)

    def __post_init__(self) -> None:
        validate(self, error=ReferenceError)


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
    V = dm.source.airspeed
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


@dataclass(frozen=True, eq=False)
class ReferenceDesign:
    """The reference LQR (Eq. 4) and the closed loop "M" (Eq. 5), fixed for a run.

    Built by :func:`design_reference`; :class:`ReferenceModel` steps it.

    Attributes
    ----------
    dm : DesignModel
    dt : float
    params : ReferenceParams
    G : ndarray, shape (3, n_p)
        LQR gain ``u = G x_p`` (the paper's ``[G_x, G_c]``).
    P : ndarray
        Riccati solution (the LQR cost-to-go).
    Q_d, R_d, N_d : ndarray
        The sampled LQR weights (stage cost times ``dt``).
    A_m : ndarray
        Discrete closed loop ``Phi + Gam_u G`` (Eq. 5).
    A_m_continuous : ndarray
        ``A_p + B_p G`` of Eq. 5 in continuous time, for reference.
    Gw, Gr : ndarray
        Gust and command inputs of M.
    outputs : dict
        Output rows ``(c, d)`` of ``theta``, ``q``, ``alpha`` over ``x_p`` (``y = c x + d w``).
    load_scales, open_loop_peaks : dict
        The load scales used (N m) and the open-loop peaks under the design gust.
    report : dict
        Spectral radius, decay margin, eigenvalues, load scales, gain norm.
    """

    dm: DesignModel
    dt: float
    params: ReferenceParams
    G: np.ndarray
    P: np.ndarray
    Q_d: np.ndarray
    R_d: np.ndarray
    N_d: np.ndarray
    A_m: np.ndarray
    A_m_continuous: np.ndarray
    Gw: np.ndarray
    Gr: np.ndarray
    outputs: dict[str, tuple[np.ndarray, float]]
    load_scales: dict[str, float]
    open_loop_peaks: dict[str, float]
    report: dict[str, Any]


def design_reference(design_model: DesignModel, dt: float,
                     params: ReferenceParams | None = None) -> ReferenceDesign:
    """Solve the LQR of Eq. 4 on the sampled loop and build M (Eq. 5).

    Computed once per design model, parameters and ``dt``, then read from the disk cache
    (:mod:`gra_design.cache`).

    Raises
    ------
    ReferenceError
        On bad arguments, or if the Riccati equation has no stabilising solution.
    """
    dm, dt, p = checked_design_args(design_model, dt, params, ReferenceParams, ReferenceError)
    designed, _, _ = cached_design("reference", ReferenceDesign, dm, dt, p,
                                   lambda: _design_reference(dm, dt, p), modules=(__name__,))
    return designed


def _design_reference(dm: DesignModel, dt: float, p: ReferenceParams) -> ReferenceDesign:
    """:func:`design_reference` on checked arguments, without the cache."""
    sd = dm.sampled(dt)
    peaks = open_loop_peaks(dm, dt, ("rbm", "rtm"), p.gust_w0, p.gust_length)
    s_rbm = p.s_rbm if p.s_rbm is not None else max(peaks["rbm"], 1e-9)
    s_rtm = p.s_rtm if p.s_rtm is not None else max(peaks["rtm"], 1e-9)
    Q, R, N = _lqr_weights(dm, p, s_rbm, s_rtm)
    try:
        G, P = dlqr(sd.Phi, sd.Gam_u, Q * dt, R * dt, N * dt)
    except DesignError as exc:
        raise ReferenceError(f"reference LQR: {exc}") from None
    A_m = sd.Phi + sd.Gam_u @ G
    eig = np.linalg.eigvals(A_m)
    load_scales = {"rbm": s_rbm, "rtm": s_rtm}
    report = {
        "spectral_radius": spectral_radius(A_m),
        "decay_margin_rad_s": decay_margin(eig, dt),
        "eig_continuous_equivalent": continuous_equivalent(eig, dt),
        "load_scales": dict(load_scales),
        "open_loop_peaks": peaks,
        "gain_norm": float(np.linalg.norm(G)),
    }
    return ReferenceDesign(
        dm=dm, dt=dt, params=p, G=G, P=P, Q_d=Q * dt, R_d=R * dt, N_d=N * dt, A_m=A_m,
        A_m_continuous=dm.A_p + dm.B_p @ G, Gw=sd.Gam_w, Gr=sd.Gam_r,
        outputs={nm: dm.output_map(nm) for nm in ("theta", "q", "alpha")},
        load_scales=load_scales, open_loop_peaks=peaks, report=report)


def _lqr_weights(dm: DesignModel, p: ReferenceParams, s_rbm: float,
                 s_rtm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stage-cost weights ``(Q, R, N)`` of Eq. 4 over ``(x_p, u)`` (module docstring): output
    weighting, integral states, deflections and, with a servo, the deflection rate."""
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
    return Q, R, N


class ReferenceModel:
    """The reference model "M" (Eq. 5) stepped over a fixed :class:`ReferenceDesign`.

    Build it with :meth:`design` (or from a :class:`ReferenceDesign`).

    Parameters
    ----------
    designed : ReferenceDesign
        The LQR and closed loop (:func:`design_reference`).

    Attributes
    ----------
    x_m : ndarray
        Current state of M.
    """

    def __init__(self, designed: ReferenceDesign) -> None:
        if not isinstance(designed, ReferenceDesign):
            raise ReferenceError(f"designed must be a ReferenceDesign, got "
                                 f"{type(designed).__name__}")
        self.designed = designed
        self.reset()

    @classmethod
    def design(cls, design_model: DesignModel, dt: float,
               params: ReferenceParams | None = None) -> ReferenceModel:
        """Design (:func:`design_reference`) and build M at the trim."""
        return cls(design_reference(design_model, dt, params))

    @property
    def report(self) -> dict[str, Any]:
        """Design diagnostics (a shallow copy)."""
        return dict(self.designed.report)

    def reset(self) -> None:
        """M back to trim, command ``r = 0`` (:meth:`set_command`)."""
        d = self.designed
        n = d.dm.n_p
        rows = [d.outputs[nm] for nm in ("theta", "q", "alpha")]
        # Eq. 5 and its outputs in one product over [x_m; w_hat; 1]:
        #   [x_m(k+1); y_m(k)] = [[A_m, B_w, B_r r], [C_m, D_g, 0]] [x_m(k); w_hat; 1]
        self._M = np.zeros((n + len(rows), n + 2))
        self._M[:n, :n] = d.A_m
        self._M[:n, n] = d.Gw[:, 0]
        for i, (c, dw) in enumerate(rows):
            self._M[n + i, :n] = c
            self._M[n + i, n] = dw
        self._z = [np.zeros(n + 2), np.zeros(n + 2)]  # [x_m; w_hat; 1], this step and next
        for z in self._z:
            z[-1] = 1.0
        self.x_m = self._z[0][:n]
        self._out = np.empty(n + len(rows))

    def set_command(self, r: np.ndarray) -> None:
        """Hold the command ``r`` (rad, checked by the caller) for the coming :meth:`advance`
        calls: ``B_r r`` of Eq. 5 computed once per command, not per step."""
        self._M[: self.x_m.size, -1] = self.designed.Gr @ np.asarray(r, dtype=float)

    def outputs(self, w_hat: float) -> tuple[float, float, float]:
        """``(theta_m, q_m, alpha_m)`` of the current state (Eq. 5, ``y_m = C_m x_m + D_g w``)."""
        n = self.x_m.size
        theta, q, alpha = (self._M[n:, : n + 1] @ np.append(self.x_m, w_hat)).tolist()
        return theta, q, alpha

    def step(self, w_hat: float, r: np.ndarray) -> np.ndarray:
        """Advance M one step with gust estimate ``w_hat`` (m/s) and command ``r`` (rad).

        Returns the new state.

        Raises
        ------
        ReferenceError
            If ``w_hat`` or ``r`` is not finite or ``r`` has the wrong size.
        """
        if not math.isfinite(w_hat):
            raise ReferenceError(f"w_hat must be finite, got {w_hat:g}")
        self.set_command(checked_vector("r", r, self.designed.dm.n_c, ReferenceError))
        self.advance(w_hat)
        return self.x_m.copy()

    def advance(self, w_hat: float) -> tuple[float, float, float]:
        """:meth:`step` for a finite ``w_hat`` and the command of :meth:`set_command`; returns
        :meth:`outputs` of the state it leaves (the same product gives both).

        :attr:`x_m` alternates between two buffers, so an ``x_m`` kept from before the last
        call is overwritten by the next one (read it, or copy it).
        """
        n = self.x_m.size
        z, z_next = self._z
        z[n] = w_hat
        out = self._out
        np.dot(self._M, z, out=out)
        z_next[:n] = out[:n]
        self._z = [z_next, z]
        self.x_m = z_next[:n]
        theta, q, alpha = out[n:].tolist()
        return theta, q, alpha
