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
  because the linear error model behind both is then wrong;
* **fallback on divergence**: a non-finite fault estimate or gain update switches the law to
  the reference-model gains for the rest of the run, in the same step, and says so on
  ``/diagnostics`` (:class:`FTCController`).

The per-step arithmetic of the laws lives in :mod:`gra_controller.adaptive_laws`, the four gains
side by side in one matrix (one product for Eq. 17, one rank-one update for Eqs. 22-25).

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
from gra_controller.adaptive_laws import AdaptiveGains
from gra_controller.base import (
    checked_vector,
    command_limit,
    model_row,
    non_finite_entry,
    sensor_index,
)
from gra_controller.ofc_counter import OscillationCounter
from gra_controller.reference import (
    ReferenceDesign,
    ReferenceModel,
    ReferenceParams,
    design_gust,
    design_reference,
)
from gra_design.cache import cached_design
from gra_design.design_model import TRACKED, DesignModel, SampledDesign, checked_design_args
from gra_design.linear import DesignError, all_finite, dlyap
from gra_design.scalar import clip

_F64 = np.dtype(np.float64)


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
    probe_amplitude : float
        Amplitude (rad) of a probing sine added to every command, >= 0; 0 (default) is off.
        It gives the fault diagnosis (:mod:`gra_observer.diagnosis`) the persistent
        excitation an LOE needs on a surface the law barely moves.
    probe_frequencies : 3 floats
        Frequencies (Hz) of the probing sines, one per surface (distinct, so that the
        surfaces' responses can be told apart).
    counter_ofc : bool
        Counter an oscillation the diagnosis has identified (:mod:`gra_controller.ofc_counter`).
    counter_confidence : float
        Diagnosis confidence from which an identified OFC is countered, in (0, 1).
    counter_rate_share : float
        Share of the rate limit the counter-command may take, in (0, 1].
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
    probe_amplitude: float = setting(0.0, dim="angle", ge=0.0)
    probe_frequencies: tuple[float, float, float] = setting(
        (1.3, 1.9, 2.6), dim="frequency", gt=0.0, broadcast=True)
    counter_ofc: bool = True
    counter_confidence: float = setting(0.9, gt=0.0, lt=1.0)
    counter_rate_share: float = setting(0.6, gt=0.0, le=1.0)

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

    Computed once per design model, parameters and ``dt``, then read from the disk cache
    (:mod:`gra_design.cache`); the reference design inside has its own entry.

    Raises
    ------
    ControllerError
        On bad arguments or a failed reference design.
    """
    dm, dt, p = checked_design_args(design_model, dt, params, FTCParams, ControllerError)
    designed, _, _ = cached_design(
        "ftc", FTCDesign, dm, dt, p, lambda: _design_ftc(dm, dt, p),
        modules=(__name__, "gra_controller.reference", "gra_controller.base"),
        rebuild={"reference": lambda: design_reference(dm, dt, p.reference)})
    return designed


def _design_ftc(dm: DesignModel, dt: float, p: FTCParams) -> FTCDesign:
    """:func:`design_ftc` on checked arguments, without the cache."""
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

    **Fallback.**  When an adaptive law diverges -- a fault estimate (Eqs. 20-21) arrives NaN
    or inf, or a gain update (Eqs. 22-25) is not finite, which is the only way a gain can leave
    its projection set -- the controller sees it in the same step and falls back for the rest
    of the run to the reference-model gains (Theorem 2's initial gains, no more adaptation);
    a non-finite fault estimate is replaced by the healthy one (``l = 1``, ``f = 0``), so the
    command is then the reference-model law ``G_e(0) e + G_m(0) x_m = G x_hat``.
    :attr:`fallback`, :attr:`fallback_reason` and :attr:`fallback_step` say what happened.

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
        self.gains = AdaptiveGains(designed)
        self._r = np.array([designed.params.theta_r, designed.params.alpha_r])
        self._r_list = self._r.tolist()
        dm = designed.dm
        self._Dp_S = (designed.Dp @ dm.S_meas)[0]
        self._Dp_C = (designed.Dp @ dm.C_s)[0]
        self._yr = designed.yr_index.tolist()
        # (sensors, x_hat, surfaces): properties of dm, read once.
        self._sizes = (len(SENSOR_FIELDS), dm.n_p, dm.n_u)
        self._n_x = dm.n_x
        self._counter = (OscillationCounter.for_ftc(designed)
                         if designed.params.counter_ofc and dm.servo is not None else None)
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
        """Initial gains, M at trim, integral states zero, no fallback."""
        n_u, n_c = self.designed.dm.n_u, self.designed.dm.n_c
        self.gains.reset()
        self._x_c = [0.0] * n_c
        self._u_prev = [0.0] * n_u
        self.ref.reset()
        self.ref.set_command(self._r)
        self.saturated = False
        self.w_hat = 0.0
        self.fallback, self.fallback_reason = False, ""
        self.fallback_step: int | None = None
        if self._counter is not None:
            self._counter.reset()

    G_e = property(lambda self: self.gains.G_e, doc="Current ``G_e`` (Eq. 22).")
    G_m = property(lambda self: self.gains.G_m, doc="Current ``G_m`` (Eq. 23).")
    G_f = property(lambda self: self.gains.G_f, doc="Current ``G_f`` (Eq. 24).")
    G_d = property(lambda self: self.gains.G_d, doc="Current ``G_d`` (Eq. 25).")
    rho = property(lambda self: self.gains.rho.copy(),
                   doc="``rho`` of the last adaptation, before the dead zone.")

    @property
    def x_c(self) -> np.ndarray:
        """Integral states for the *next* step (what the observer needs)."""
        return np.array(self._x_c)

    @property
    def u_prev(self) -> np.ndarray:
        """The command of the last step."""
        return np.array(self._u_prev)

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
        self._r_list = self._r.tolist()
        self.ref.set_command(self._r)

    def gain_norms(self) -> dict[str, float]:
        """Frobenius norms of the gains and of their departures from the initial values."""
        return self.gains.norms()

    def health(self) -> dict[str, str]:
        """The fallback state for ``/diagnostics``: ``fallback`` (``true``/``false``) and, once
        it happened, ``fallback_reason`` and ``fallback_step``."""
        if not self.fallback:
            return {"fallback": "false"}
        return {"fallback": "true", "fallback_reason": self.fallback_reason,
                "fallback_step": str(self.fallback_step)}

    def _fall_back(self, k: int, reason: str) -> None:
        """Switch to the reference-model gains for good (class docstring)."""
        if not self.fallback:
            self.fallback, self.fallback_reason, self.fallback_step = True, reason, int(k)
        self.gains.reset()

    # -- law ------------------------------------------------------------------------------------
    def allocate(self, l_hat: np.ndarray, v: np.ndarray, fa_hat: np.ndarray) -> np.ndarray:
        """Commands that best give the deflections ``v`` with effectiveness ``l_hat``.

        The ridge on each command grows with ``(1 - l_hat)^2`` (parks a dead surface) and with
        the part of ``|fa_hat|`` beyond ``trust_f0`` (a surface that does not go where it is
        told is not trusted to cancel its own offset: the others do it).
        """
        return np.array(self.gains.allocate(*(np.asarray(a, dtype=float).tolist()
                                              for a in (l_hat, v, fa_hat))))

    def _checked(self, y_meas: Any, x_hat: Any) -> tuple[np.ndarray, np.ndarray]:
        """``y_meas`` (10) and ``x_hat`` (n_p) as float arrays; a size test and one sum each,
        the detailed check (which names the bad entry) only when those fail."""
        n_y, n_p = self._sizes[0], self._sizes[1]
        if not (isinstance(y_meas, np.ndarray) and y_meas.shape == (n_y,)
                and y_meas.dtype == np.float64 and all_finite(y_meas)):
            y_meas = checked_vector("y_meas", y_meas, n_y, ControllerError)
        if not (isinstance(x_hat, np.ndarray) and x_hat.shape == (n_p,)
                and x_hat.dtype == np.float64 and all_finite(x_hat)):
            x_hat = checked_vector("x_hat", x_hat, n_p, ControllerError)
        return y_meas, x_hat

    def _estimates(self, k: int, l_hat: Any,
                   fa_hat: Any) -> tuple[list[float], list[float], bool]:
        """``(l_hat clipped to [0, 1], fa_hat, usable)``; a non-finite estimate is replaced by
        the healthy one and triggers the fallback (class docstring).

        Raises
        ------
        ControllerError
            If an estimate does not have three entries or is not numeric.
        """
        n_u = self._sizes[2]
        lists = []
        for name, value in (("l_hat", l_hat), ("fa_hat", fa_hat)):
            if not (isinstance(value, np.ndarray) and value.shape == (n_u,)):
                value = checked_vector(name, value, n_u, ControllerError, finite=False)
            lists.append(value.tolist())
        l_list, f_list = lists
        bad = non_finite_entry(l_hat=l_list, fa_hat=f_list)
        if bad is not None:
            self._fall_back(k, f"non-finite fault estimate {bad}")
            return [1.0] * n_u, [0.0] * n_u, False
        return [clip(v, 0.0, 1.0) for v in l_list], f_list, True

    def step(
        self,
        k: int,
        y_meas: np.ndarray,
        x_hat: np.ndarray | None = None,
        l_hat: np.ndarray | None = None,
        fa_hat: np.ndarray | None = None,
        diagnosis: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One control step (module docstring); returns ``(u_cmd, reference_row)``.

        ``diagnosis`` (the fields of ``/gra/observer/diagnosis``), when it names an identified
        OFC, adds its counter-command (:meth:`.OscillationCounter.respond`).

        The row follows ``REFERENCE_FIELDS``; its ``x_c`` entries are the integral states for
        the next step (after this step's integration), as :attr:`x_c` then returns.

        Raises
        ------
        ControllerError
            On missing observer inputs, wrong shapes, or non-finite sensors or state estimate
            (non-finite fault estimates make it fall back instead: class docstring).
        """
        if x_hat is None or l_hat is None or fa_hat is None:
            raise ControllerError("the FTC controller needs x_hat, l_hat and fa_hat from the "
                                  "observer")
        y_all, x_hat = self._checked(y_meas, x_hat)
        l_list, f_list, usable = self._estimates(k, l_hat, fa_hat)
        u, theta_m, q_m, alpha_m = self._law(k, y_all, x_hat, l_list, f_list, usable, diagnosis)
        return np.array(u), model_row(theta_m, q_m, alpha_m, self._r_list, self._x_c)

    def step_rows(self, k: int, t: float, sensors: np.ndarray, state: np.ndarray,
                  faults: np.ndarray, diagnosis: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` on contract rows ``[k, t, fields...]`` of the sensors, the observer's
        state and fault estimates (and diagnosis); returns the command and reference rows.

        The checks of :meth:`step` cost more than the law, so rows of the contract's sizes are
        checked by one sum (any NaN or inf makes it non-finite); anything else goes through
        the checks of :meth:`step`, with their messages.
        """
        n_y, n_p, n_u = self._sizes
        if (sensors.shape == (2 + n_y,) and state.shape == (2 + n_p,)
                and faults.shape == (2 + 2 * n_u,) and sensors.dtype is _F64
                and state.dtype is _F64
                and math.isfinite(sensors.dot(sensors) + state.dot(state))):
            y_all, x_hat = sensors[2:], state[2:]
            est = faults.tolist()
            l_list, f_list = est[2 : 2 + n_u], est[2 + n_u :]
            if math.isfinite(sum(est)):  # clip(v, 0, 1) written out (finite values)
                l_list, usable = [0.0 if v < 0.0 else (1.0 if v > 1.0 else v) for v in l_list], True
            else:
                l_list, f_list, usable = self._estimates(k, l_list, f_list)
        else:
            y_all, x_hat = self._checked(sensors[2:], state[2:])
            l_list, f_list, usable = self._estimates(k, faults[2 : 2 + n_u], faults[2 + n_u :])
        u, theta_m, q_m, alpha_m = self._law(k, y_all, x_hat, l_list, f_list, usable,
                                             None if diagnosis is None else diagnosis[2:])
        return (np.array([k, t, *u]),
                model_row(theta_m, q_m, alpha_m, self._r_list, self._x_c, head=(k, t)))

    def _law(self, k: int, y_all: np.ndarray, x_hat: np.ndarray, l_list: list[float],
             f_list: list[float], usable: bool, diagnosis: np.ndarray | None
             ) -> tuple[list[float], float, float, float]:
        """The law of the module docstring on checked inputs (Eqs. 15-17, the allocation,
        Eqs. 22-25, M of Eq. 5): the commands and M's outputs ``theta_m, q_m, alpha_m``;
        ``x_c`` and the last command advanced.  Every product goes into a preallocated
        buffer, in the order of the module docstring's formulas."""
        d = self.designed
        p = d.params
        # An identified OFC: its counter-command (l_list, f_list changed in place).
        u_ff = (None if diagnosis is None or self._counter is None or not usable else
                self._counter.respond(diagnosis, p.counter_confidence, l_list, f_list, k * d.dt))
        # w_hat = D_p (y_s - C_s x_hat) with D_p folded into both products (two dots).
        self.w_hat = w_hat = float(self._Dp_S.dot(y_all) - self._Dp_C.dot(x_hat[: self._n_x]))
        if not math.isfinite(w_hat):
            raise ControllerError(f"gust estimate w_hat is not finite ({w_hat}): the state "
                                  "estimate is beyond the float range")
        gains = self.gains
        x_m = self.ref.x_m
        np.subtract(x_m, x_hat, out=gains.e)
        gains.x_m[:] = x_m
        gains.f_m[:] = [(li - 1.0) * up for li, up in zip(l_list, self._u_prev, strict=True)]
        u_nom = gains.command().tolist()
        if usable:
            v = [a - b for a, b in zip(u_nom, f_list, strict=True)]
            u_free = list(gains.allocate(l_list, v, f_list))
        else:  # healthy estimates: the allocation is the identity
            u_free = u_nom
        u_max = p.u_max
        if u_ff is not None:
            u_free = [a + b for a, b in zip(u_free, u_ff, strict=True)]
        if p.probe_amplitude > 0.0:
            u_free = [v + p.probe_amplitude * math.sin(2.0 * math.pi * f * k * d.dt)
                      for v, f in zip(u_free, p.probe_frequencies, strict=True)]
        # clip(v, -u_max, u_max) of gra_design.scalar, written out (no calls; NaN kept)
        u = [-u_max if v < -u_max else (u_max if v > u_max else v) for v in u_free]
        self.saturated = u[0] != u_free[0] or u[1] != u_free[1] or u[2] != u_free[2]
        if not (p.antiwindup and self.saturated):
            if not self.fallback:
                reason = gains.adapt()
                if reason is not None:
                    self._fall_back(k, reason)
            self._x_c = [xc + d.dt * (ri - y_all[j])
                         for xc, ri, j in zip(self._x_c, self._r_list, self._yr, strict=True)]
        theta_m, q_m, alpha_m = self.ref.advance(w_hat)
        self._u_prev = u
        return u, theta_m, q_m, alpha_m
