"""Integrated adaptive reconfigurable control: Eqs. 15-17 with the adaptive gains of Eqs. 22-25.

Per step, with the observer's ``x_hat`` (augmented state), ``l_hat`` and ``f_hat`` in the loop::

    e      = x_m - x_hat                                   (tracking error, Eq. 16)
    u_nom  = G_e e + G_m x_m + (G_f - G_f(0)) f_m_hat + G_d (Eq. 17 with G_y = G_e + G_m)
    v      = u_nom - f_hat                                 (deflection the surfaces must give)
    u      = argmin_u |Gam_f (L_hat u - v)|_P^2 + sum_i lambda_i N_ii u_i^2         (allocation)
    lambda_i = eps (1 - l_i)^2 + g_t ((|f_i| - f_0)_+ / f_1)^2

``f_m_hat = (L_hat - I) u[k-1]`` is the fictitious multiplicative fault of Eq. 14.  The
allocation realises the paper's ``G_f(0) f_m = -B_p^+ B_p (L - I) u`` term exactly for a healthy
or partly effective surface (it solves ``L_hat u = v``) and stays defined for a dead one: the
paper is silent on re-allocation, and ``L_hat^-1`` blows up at ``l_i -> 0``.  The metric is the
LQR cost-to-go ``P`` of the deflection error injected through ``Gam_f`` -- it weights pitch,
angle of attack, the integral states and the wing-root loads as the reference LQR does -- so a
locked outboard aileron is compensated mostly by the inboard aileron (same wing loads, opposite
sign) with the elevator trimming the pitch remainder (the Fig. 10 behaviour).  The ridge
``lambda_i`` (``N = Gam_f' P Gam_f``) has two parts: ``(1 - l)^2`` vanishes for a healthy
surface and parks a dead one at zero; the *distrust* part grows with the estimated additive
fault beyond ``f_0`` (1 deg).  It is needed because a lock looks, until the command has moved
enough to identify ``l``, like an offset on a working surface, and cancelling that offset with
the surface itself drives its command to the stop (measured on the real model: roa at -30 deg,
no excitation left, ``l_hat`` stuck near 0.2); with the ridge the other surfaces cancel the
offset, and a surface that is in fact working only loses authority while its offset is large.

Initial gains (Theorem 2): ``A_pH = A_m`` (the reference closed loop, Hurwitz/Schur by the LQR),
so ``G_e(0) = Gam_u^+ (Phi - A_pH) = -G``, ``G_m(0) = Gam_u^+ (A_m - Phi) = G``,
``G_f(0) = -Gam_u^+ Gam_u = -I`` and ``G_d(0) = 0``: at the initial gains the law is the LQR on
the estimate, ``u = G x_hat``.  ``P_mp`` is the solution of the discrete Lyapunov equation of
``A_pH`` with the closed-loop stage cost ``Q + G'RG + NG + G'N'``, i.e. the LQR cost-to-go
``P`` (checked at design).

Adaptive laws (Eqs. 22-25, forward Euler, ``B_p -> Gam_u / dt``), with the common direction
``rho = R_d^-1 Gam_u' P e`` (``Phi_i^-1 = gamma_i R^-1``; ``rho ~ -G e``, the LQR-weighted
tracking error in radians)::

    G_e += dt gamma_e rho (P e)'   / (phi^2 + |e|_P^2)    - dt sigma (G_e - G_e(0))
    G_m += dt gamma_m rho (P x_m)' / (phi^2 + |x_m|_P^2)  - dt sigma (G_m - G_m(0))
    G_f += dt gamma_f rho f_m'     / (phi_f^2 + |f_m|^2)  - dt sigma (G_f - G_f(0))
    G_d += dt gamma_d rho                                 - dt sigma G_d

The state regressors are taken in the metric of ``P`` (``rho e' P`` instead of ``rho e'``: the
gradient of the same Lyapunov function with ``tr(Gamma P^-1 Gamma' Phi)`` in place of
``tr(Gamma' Phi Gamma)``), because the Euclidean norm of a state mixing radians, modal
coordinates and newton-metres is dominated by the load-filter states and left the paper's
``G_e``, ``G_m`` laws inert.

Safeguards (deviations from the paper, for the README):

* **dead zone** on ``|rho|`` (``deadzone`` rad): the gust-estimate and noise floor of the
  tracking error does not drive the gains;
* **normalisation** of the regressors (``phi``: 10 % of the RMS ``|x_m|_P`` of M under the
  design gust; 1 deg for ``f_m``): the control change per step is bounded by
  ``gamma dt |rho|`` whatever the regressor size (the paper's laws are quadratic in the state);
* **sigma-modification** toward the initial gains: bounded gains without persistent
  excitation, and a return to the designed law when the fault clears;
* **projection** onto balls around the initial gains (``radius`` times their norm; ``G_f`` by
  1, ``G_d`` by the surface stop);
* **distrust ridge** in the allocation (above): no self-compensation of a large offset;
* **anti-windup / adaptation freeze under saturation**: when a command hits the stops the
  integral states are not integrated (conditional integration) and the gains are not adapted,
  because the linear error model behind both is then wrong.

The integral states ``x_c`` (``x_c[k+1] = x_c[k] + dt (r - y_r[k])`` on the *measured* theta and
alpha, forward Euler) are computed here and exposed for the observer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gra_contract.config import load, setting, validate
from gra_contract.topics import SENSOR_FIELDS
from gra_controller.base import (
    checked_vector,
    command_limit,
    reference_row,
    sensor_index,
)
from gra_controller.reference import (
    ReferenceDesign,
    ReferenceModel,
    ReferenceParams,
    design_gust,
    design_reference,
)
from gra_design.design_model import TRACKED, DesignModel, SampledDesign, checked_design_args
from gra_design.linear import DesignError, dlyap


class ControllerError(DesignError):
    """A controller parameter or input is invalid; the message names it."""


@dataclass(frozen=True)
class FTCParams:
    """Parameters of :class:`FTCController` (SI units).

    Each field's rule is in its :func:`~gra_contract.config.setting`, checked on construction
    (angles also take unit strings, ``'1deg'``).

    Parameters
    ----------
    reference : ReferenceParams
        Weights of the reference LQR (Eq. 4).
    gamma_e, gamma_m, gamma_f, gamma_d : float
        Adaptation rates (1/s), >= 0 (0 freezes that gain at its initial value).
    sigma : float
        Leakage rate toward the initial gains (1/s), >= 0.
    deadzone : float
        Dead zone on ``|rho|`` (rad), >= 0.
    radius : float
        Projection radius of ``G_e``, ``G_m`` relative to their initial norm, > 0.
    u_max : float
        Command limit (rad), > 0: the surface stops.
    alloc_eps : float
        Ridge of the allocation for ineffective surfaces, > 0.
    trust_f0, trust_f1, trust_gain : float
        Distrust ridge ``trust_gain ((|f_hat| - trust_f0)_+ / trust_f1)^2`` (rad, rad, -).
    antiwindup : bool
        Conditional integration of ``x_c`` and adaptation freeze under saturation.
    theta_r, alpha_r : float
        Reference command ``r`` (rad).
    sensor_std : mapping, optional
        Noise weights of the gust reconstruction (as the observer's).
    """

    reference: ReferenceParams = field(default_factory=ReferenceParams)
    gamma_e: float = setting(0.2, ge=0.0)
    gamma_m: float = setting(0.2, ge=0.0)
    gamma_f: float = setting(0.5, ge=0.0)
    gamma_d: float = setting(1.0, ge=0.0)
    sigma: float = setting(0.05, ge=0.0)
    deadzone: float = setting(math.radians(0.05), dim="angle", ge=0.0)
    radius: float = setting(0.5, gt=0.0)
    u_max: float = command_limit()
    alloc_eps: float = setting(0.1, gt=0.0)
    trust_f0: float = setting(math.radians(1.0), dim="angle", ge=0.0)
    trust_f1: float = setting(math.radians(1.0), dim="angle", gt=0.0)
    trust_gain: float = setting(100.0, ge=0.0)
    antiwindup: bool = True
    theta_r: float = setting(0.0, dim="angle")
    alpha_r: float = setting(0.0, dim="angle")
    sensor_std: Mapping[str, float] | None = setting(None, ge=0.0, keys=SENSOR_FIELDS)

    def __post_init__(self) -> None:
        validate(self, error=ControllerError)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> FTCParams:
        """Build from a plain mapping (a scenario's ``controller.ftc`` section); ``reference``
        may be a nested mapping.

        Raises
        ------
        ControllerError
            On an unknown key or a bad value.
        """
        return load(cls, values, "controller.ftc", error=ControllerError)


def _project(delta: np.ndarray, radius: float) -> np.ndarray:
    norm = float(np.linalg.norm(delta))
    return delta if norm <= radius else delta * (radius / norm)


@dataclass(frozen=True, eq=False)
class FTCDesign:
    """The designed FTC law, fixed for a run: M, the initial gains of Theorem 2, ``P_mp`` and
    the allocation metric.

    Built by :func:`design_ftc`; :class:`FTCController` steps it.

    Attributes
    ----------
    dm : DesignModel
    dt : float
    params : FTCParams
    reference : ReferenceDesign
        The reference LQR and M (Eqs. 4-5).
    Dp : ndarray
        Gust reconstruction ``w_hat = Dp (y_s - C_s x_hat)`` (drives M).
    G_e0, G_m0, G_f0 : ndarray
        Initial gains of Theorem 2 (``-G``, ``G``, ``-I``).
    P_mp : ndarray
        Lyapunov solution of ``A_pH`` with the closed-loop stage cost (Eqs. 22-25).
    rho_map : ndarray
        ``R_d^-1 Gam_u' P_mp``: the common direction ``rho`` of the laws is ``rho_map e``.
    N_alloc : ndarray
        Allocation metric ``Gam_f' P_mp Gam_f`` (symmetrised).
    yr_index : ndarray of int
        Positions of the tracked outputs (theta, alpha) in the sensor vector.
    phi_ref2, f_ref2 : float
        Squared normalisations of the state and fault regressors.
    report : dict
        Checks of the initial gains and of ``P_mp``, the reference's report, the metric.
    """

    dm: DesignModel
    dt: float
    params: FTCParams
    reference: ReferenceDesign
    Dp: np.ndarray
    G_e0: np.ndarray
    G_m0: np.ndarray
    G_f0: np.ndarray
    P_mp: np.ndarray
    rho_map: np.ndarray
    N_alloc: np.ndarray
    yr_index: np.ndarray
    phi_ref2: float
    f_ref2: float
    report: dict[str, Any]


def design_ftc(design_model: DesignModel, dt: float,
               params: FTCParams | None = None) -> FTCDesign:
    """Design M, the initial gains of Theorem 2, ``P_mp`` and the allocation metric.

    Raises
    ------
    ControllerError
        On bad arguments or a failed reference design.
    """
    dm, dt, p = checked_design_args(design_model, dt, params, FTCParams, ControllerError)
    try:
        ref = design_reference(dm, dt, p.reference)
        Dp, _ = dm.gust_reconstruction(p.sensor_std)
    except DesignError as exc:
        raise ControllerError(str(exc)) from None
    sd = dm.sampled(dt)
    G = ref.G
    G_e0, G_m0, G_f0 = _initial_gains(sd, ref)
    P_mp = _lyapunov_metric(ref)
    Nm = sd.Gam_f.T @ P_mp @ sd.Gam_f
    N_alloc = 0.5 * (Nm + Nm.T)
    report = {
        "reference": dict(ref.report),
        "G_e0_equals_minus_G": float(np.linalg.norm(G_e0 + G) / np.linalg.norm(G)),
        "G_m0_equals_G": float(np.linalg.norm(G_m0 - G) / np.linalg.norm(G)),
        "G_f0_plus_I": float(np.linalg.norm(G_f0 + np.eye(dm.n_u))),
        "P_mp_vs_riccati": float(np.linalg.norm(P_mp - ref.P) / np.linalg.norm(ref.P)),
        "allocation_metric": N_alloc,
    }
    return FTCDesign(
        dm=dm, dt=dt, params=p, reference=ref, Dp=Dp, G_e0=G_e0, G_m0=G_m0, G_f0=G_f0,
        P_mp=P_mp, rho_map=np.linalg.solve(ref.R_d, sd.Gam_u.T @ P_mp), N_alloc=N_alloc,
        yr_index=sensor_index(TRACKED), phi_ref2=_regressor_scale(dm, dt, p, ref, P_mp),
        f_ref2=math.radians(1.0) ** 2, report=report)


def _initial_gains(sd: SampledDesign,
                   ref: ReferenceDesign) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``G_e(0)``, ``G_m(0)``, ``G_f(0)`` of Theorem 2 with ``A_pH = A_m`` (module docstring)."""
    A_pH = ref.A_m
    gpinv = np.linalg.pinv(sd.Gam_u)
    return gpinv @ (sd.Phi - A_pH), gpinv @ (A_pH - sd.Phi), -gpinv @ sd.Gam_u


def _lyapunov_metric(ref: ReferenceDesign) -> np.ndarray:
    """``P_mp`` of the adaptive laws (Eqs. 22-25): the discrete Lyapunov solution of ``A_pH``
    with the closed-loop stage cost ``Q + G'RG + NG + G'N'`` -- the LQR cost-to-go."""
    G = ref.G
    Q_cl = ref.Q_d + G.T @ ref.R_d @ G + ref.N_d @ G + G.T @ ref.N_d.T
    return dlyap(ref.A_m, Q_cl)


def _regressor_scale(dm: DesignModel, dt: float, p: FTCParams, ref: ReferenceDesign,
                     P_mp: np.ndarray) -> float:
    """``phi^2``: 10 % of the mean ``|x_m|_P^2`` of M under one second of the design gust."""
    w = design_gust(dt, int(round(1.0 / dt)), dm.source.airspeed, p.reference.gust_w0,
                    p.reference.gust_length)
    xm = np.zeros(dm.n_p)
    acc = 0.0
    for wk in w:
        xm = ref.A_m @ xm + ref.Gw[:, 0] * wk
        acc += float(xm @ P_mp @ xm)
    return max(0.01 * acc / w.size, 1e-30)


class FTCController:
    """The integrated adaptive reconfigurable controller: M, the adaptive gains and the
    integral states over a fixed :class:`FTCDesign`.

    Build it with :meth:`design` (or from an :class:`FTCDesign`).

    Parameters
    ----------
    designed : FTCDesign
        The design (:func:`design_ftc`).
    """

    name = "ftc"
    uses_observer = True

    def __init__(self, designed: FTCDesign) -> None:
        if not isinstance(designed, FTCDesign):
            raise ControllerError(f"designed must be an FTCDesign, got "
                                  f"{type(designed).__name__}")
        self.designed = designed
        self.ref = ReferenceModel(designed.reference)
        self._r = np.array([designed.params.theta_r, designed.params.alpha_r])
        self.reset()

    @classmethod
    def design(cls, design_model: DesignModel, dt: float,
               params: FTCParams | None = None) -> FTCController:
        """Design (:func:`design_ftc`) and build the controller at its initial gains."""
        return cls(design_ftc(design_model, dt, params))

    @property
    def report(self) -> dict[str, Any]:
        """Design diagnostics (a shallow copy)."""
        return dict(self.designed.report)

    # -- state ----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Initial gains, M at trim, integral states zero."""
        d = self.designed
        self.G_e = d.G_e0.copy()
        self.G_m = d.G_m0.copy()
        self.G_f = d.G_f0.copy()
        self.G_d = np.zeros(d.dm.n_u)
        self._x_c = np.zeros(d.dm.n_c)
        self.u_prev = np.zeros(d.dm.n_u)
        self.ref.reset()
        self.saturated = False
        self.w_hat = 0.0
        self.rho = np.zeros(d.dm.n_u)

    @property
    def x_c(self) -> np.ndarray:
        """Integral states for the *next* step (what the observer needs)."""
        return self._x_c.copy()

    @property
    def reference_command(self) -> np.ndarray:
        return self._r.copy()

    def set_reference(self, theta_r: float, alpha_r: float) -> None:
        """Change ``r`` (rad).

        Raises
        ------
        ControllerError
            If either value is not finite.
        """
        self._r = checked_vector("r", [theta_r, alpha_r], 2, ControllerError)

    def gain_norms(self) -> dict[str, float]:
        """Frobenius norms of the gains and of their departures from the initial values."""
        d = self.designed
        return {
            "G_e": float(np.linalg.norm(self.G_e)), "G_m": float(np.linalg.norm(self.G_m)),
            "G_f": float(np.linalg.norm(self.G_f)), "G_d": float(np.linalg.norm(self.G_d)),
            "dG_e": float(np.linalg.norm(self.G_e - d.G_e0)),
            "dG_m": float(np.linalg.norm(self.G_m - d.G_m0)),
            "dG_f": float(np.linalg.norm(self.G_f - d.G_f0)),
        }

    # -- law ------------------------------------------------------------------------------------
    def allocate(self, l_hat: np.ndarray, v: np.ndarray, fa_hat: np.ndarray) -> np.ndarray:
        """Commands that best give the deflections ``v`` with effectiveness ``l_hat``.

        The ridge on each command grows with ``(1 - l_hat)^2`` (parks a dead surface) and with
        the part of ``|fa_hat|`` beyond ``trust_f0`` (a surface that does not go where it is
        told is not trusted to cancel its own offset: the others do it).
        """
        p = self.designed.params
        L = np.diag(l_hat)
        N = self.designed.N_alloc
        excess = np.maximum(np.abs(fa_hat) - p.trust_f0, 0.0) / p.trust_f1
        ridge = np.diag(N) * (p.alloc_eps * (1.0 - l_hat) ** 2 + p.trust_gain * excess**2)
        return np.linalg.solve(L @ N @ L + np.diag(ridge), L @ N @ v)

    def step(
        self,
        k: int,
        y_meas: np.ndarray,
        x_hat: np.ndarray | None = None,
        l_hat: np.ndarray | None = None,
        fa_hat: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One control step (module docstring); returns ``(u_cmd, reference_row)``.

        The row follows ``REFERENCE_FIELDS``; its ``x_c`` entries are the integral states for
        the next step (after this step's integration), as :attr:`x_c` then returns.

        Raises
        ------
        ControllerError
            On missing observer inputs, wrong shapes or non-finite values.
        """
        d = self.designed
        dm, p, dt = d.dm, d.params, d.dt
        if x_hat is None or l_hat is None or fa_hat is None:
            raise ControllerError("the FTC controller needs x_hat, l_hat and fa_hat from the "
                                  "observer")
        y_all = checked_vector("y_meas", y_meas, len(SENSOR_FIELDS), ControllerError)
        x_hat = checked_vector("x_hat", x_hat, dm.n_p, ControllerError)
        l_hat = np.clip(checked_vector("l_hat", l_hat, dm.n_u, ControllerError), 0.0, 1.0)
        fa_hat = checked_vector("fa_hat", fa_hat, dm.n_u, ControllerError)
        y_s = dm.S_meas @ y_all
        self.w_hat = w_hat = float((d.Dp @ (y_s - dm.C_s @ x_hat[dm.sx]))[0])
        x_m = self.ref.x_m
        e = x_m - x_hat
        f_m = (l_hat - 1.0) * self.u_prev
        u_nom = (self.G_e @ e + self.G_m @ x_m + (self.G_f - d.G_f0) @ f_m + self.G_d)
        u_free = self.allocate(l_hat, u_nom - fa_hat, fa_hat)
        u = np.clip(u_free, -p.u_max, p.u_max)
        self.saturated = bool(np.any(u != u_free))
        frozen = p.antiwindup and self.saturated
        if not frozen:
            self._adapt(e, x_m, f_m)
            self._x_c = self._x_c + dt * (self._r - y_all[d.yr_index])
        theta_m, q_m, alpha_m = self.ref.outputs(w_hat)
        row = reference_row({"theta_m": theta_m, "q_m": q_m, "alpha_m": alpha_m,
                             "theta_r": self._r[0], "alpha_r": self._r[1],
                             "x_c_theta": self._x_c[0], "x_c_alpha": self._x_c[1]})
        self.ref.step(w_hat, self._r)
        self.u_prev = u.copy()
        return u, row

    def _adapt(self, e: np.ndarray, x_m: np.ndarray, f_m: np.ndarray) -> None:
        d = self.designed
        p, dt = d.params, d.dt
        rho = d.rho_map @ e
        self.rho = rho
        mag = float(np.linalg.norm(rho))
        if mag <= p.deadzone:
            rho = np.zeros_like(rho)
        else:
            rho = rho * (1.0 - p.deadzone / mag)
        leak = dt * p.sigma
        dG_e = (self.G_e - d.G_e0) * (1.0 - leak)
        Pe, Px = d.P_mp @ e, d.P_mp @ x_m
        dG_e += dt * p.gamma_e * np.outer(rho, Pe) / (d.phi_ref2 + float(e @ Pe))
        dG_m = (self.G_m - d.G_m0) * (1.0 - leak)
        dG_m += dt * p.gamma_m * np.outer(rho, Px) / (d.phi_ref2 + float(x_m @ Px))
        dG_f = (self.G_f - d.G_f0) * (1.0 - leak)
        dG_f += dt * p.gamma_f * np.outer(rho, f_m) / (d.f_ref2 + float(f_m @ f_m))
        G_d = self.G_d * (1.0 - leak) + dt * p.gamma_d * rho
        self.G_e = d.G_e0 + _project(dG_e, p.radius * float(np.linalg.norm(d.G_e0)))
        self.G_m = d.G_m0 + _project(dG_m, p.radius * float(np.linalg.norm(d.G_m0)))
        self.G_f = d.G_f0 + _project(dG_f, 1.0)
        self.G_d = _project(G_d, p.u_max)
