"""Adaptive unknown-input observer of Eqs. 7-13 with the fault estimation of Eqs. 20-21.

Structure (Eq. 7), in the exact discrete-time form of the loop at step ``dt``::

    x_o[k+1] = F_o x_o[k] + J_o B_f (u_h[k] + d_hat[k]) + K_o y_o[k]
    x_hat[k] = x_o[k] + H_o y_o[k]

``u_h + d_hat`` is the observer's estimate of the applied deflection, the paper's
``L_hat u_p + f_hat`` (``u_h`` the healthy servo output replicated from the commands, ``d_hat``
the deflection error of :mod:`gra_observer.estimation`).  ``J_o = I - H_o C_o`` (Eq. 10),
``F_o = J_o A_o - K_o1 C_o`` is Schur -- the discrete counterpart of Hurwitz -- (Eq. 8), and
``K_o = K_o1 + K_o2`` with ``K_o2 = F_o H_o`` (Eq. 9); all three are checked at design.
``y_o = [y_s; u_h; x_c]`` is the measurement: sensors plus the two blocks the loop computes
itself (see :mod:`gra_design.design_model` for why they are measured).

Gust decoupling.  Deriving Eq. 11 in full, ``K_o y_p`` also carries the gust through the
output feedthrough, so the error equation has ``(J_o B_w - K_o D_g) w_g - H_o D_g w_g'``
(the printed Eq. 11 omits the ``K_o D_g`` term).  Both terms vanish exactly when

* ``K_o1 = J_o B_w D_g^+`` -- the gust is reconstructed from the sensors that see it directly,
  the nose vane: ``w_hat = D_g^+ (y_s - C_s x_hat)`` -- and
* ``H_o = M T`` with ``T D_g = 0`` -- the correction uses gust-free output combinations only,

the design used here (``gust_decoupling='output'``, default): the state and fault errors are
then independent of ``w_g`` *and* of its derivative.  The paper's route,
``(I - H_o C_p) B_w = 0``, needs ``rank(C_p B_w) = rank(B_w)`` and leaves ``H_o D_g w_g'``; its
residuals are reported for comparison only.  The price of the exact route is that the gust
channel's zero dynamics become observer modes (on the real model one is unstable, +0.7 rad/s:
the Pade delays make the channel non-minimum-phase); the Kalman design below stabilises them.

``M`` and the fault gain come from one current-estimator Kalman design of the gust-free pair
augmented with ``d`` (a random walk per surface), with a prescribed decay margin (every
eigenvalue inside ``exp(-margin dt)``), so the coupled state/fault error is Schur with margin
by construction.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from gra_contract.config import load, setting, validate
from gra_contract.topics import SENSOR_FIELDS
from gra_design.actuator import servo_stepper
from gra_design.cache import cached_design
from gra_design.design_model import DesignModel, SampledDesign, checked_design_args
from gra_design.linear import (
    DesignError,
    continuous_equivalent,
    decay_margin,
    dlyap,
    spectral_radius,
)
from gra_observer.estimation import FaultEstimatorParams, FaultSplitter

#: Relative tolerance of the matching-condition checks (Eqs. 8-10).
MATCH_TOL = 1e-9
_MODES = ("output", "none")


class ObserverError(DesignError):
    """The observer cannot be designed or stepped with these inputs; the message says why."""


@dataclass(frozen=True)
class ObserverParams:
    """Design parameters of :class:`AdaptiveUIO` (SI units).

    Each field's rule is in its :func:`~gra_contract.config.setting`, checked on construction
    (angles and speeds also take unit strings, ``'0.05deg'``).

    Parameters
    ----------
    sensor_std : mapping of str to float, optional
        Sensor noise standard deviations weighting the measurements (default: the scenario
        defaults ``gra_contract.scenario.DEFAULT_NOISE_STD``).
    decay_margin : float
        Minimum decay rate (rad/s) of every observer error mode (state and fault), > 0.
    input_std : float
        Process-noise standard deviation on the deflection directions (rad).
    fault_rate : float
        Random-walk intensity of the deflection error ``d`` (rad/sqrt(s)): larger tracks faults
        faster and is noisier.
    gust_std : float
        Process noise (m/s) along the gust direction: the reconstruction error with
        ``'output'``, the whole gust with ``'none'``.
    state_floor : float
        Relative diagonal floor of the process noise, > 0 (keeps the Riccati well posed).
    gust_decoupling : str
        ``'output'`` (exact, default) or ``'none'`` (gust as process noise).
    estimation : FaultEstimatorParams
        Rates and safeguards of the Eq. 20 split.
    adapt : bool
        ``False`` freezes the fault estimates at healthy (plain UIO).
    """

    sensor_std: Mapping[str, float] | None = setting(None, ge=0.0, keys=SENSOR_FIELDS)
    decay_margin: float = setting(2.0, gt=0.0)
    input_std: float = setting(math.radians(0.05), dim="angle", gt=0.0)
    fault_rate: float = setting(math.radians(2.0), gt=0.0)
    gust_std: float = setting(0.1, dim="speed", gt=0.0)
    state_floor: float = setting(1e-12, gt=0.0)
    gust_decoupling: str = setting("output", choices=_MODES)
    estimation: FaultEstimatorParams = field(default_factory=FaultEstimatorParams)
    adapt: bool = True

    def __post_init__(self) -> None:
        validate(self, error=ObserverError)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ObserverParams:
        """Build from a plain mapping (a scenario's ``observer`` section, ``estimation`` nested).

        Raises
        ------
        ObserverError
            On an unknown key (the message lists the known ones) or a bad value.
        """
        return load(cls, values, "observer", error=ObserverError)


@dataclass(frozen=True, eq=False)
class ObserverDesign:
    """The designed observer of Eqs. 7-10 and the fault gain of Eq. 21, fixed for a run.

    Built by :func:`design_observer`; :class:`AdaptiveUIO` steps it.

    Attributes
    ----------
    dm : DesignModel
        The design plant (Eq. 6).
    dt : float
        Step (s).
    params : ObserverParams
        What it was designed with.
    matrices : ObserverMatrices
        ``F_o, H_o, J_o, K_o`` of Eqs. 7-10 and the sampled augmented plant they act on.
    T, Dp : ndarray
        Gust-free output combinations and the gust reconstruction ``D_g^+``.
    Gamma_d : ndarray
        Gain of the Eq. 21 form ``d_hat[k] = d_hat[k-1] + Gamma_d e_y[k]``.
    d_cov : ndarray, shape (3, 3)
        Covariance of ``d_hat`` due to sensor noise alone (rad^2; ``d_std``: its deviations).
    report : dict
        Eigenvalues, margins, matching and decoupling residuals, rank checks, condition
        numbers, noise levels of the fault estimates.
    """

    dm: DesignModel
    dt: float
    params: ObserverParams
    matrices: ObserverMatrices
    T: np.ndarray
    Dp: np.ndarray
    Gamma_d: np.ndarray
    d_cov: np.ndarray
    report: dict[str, Any]

    @property
    def d_std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.d_cov), 0.0, None))


class _GustSplit(NamedTuple):
    """How the gust is kept out of the error (module docstring, Eq. 11)."""

    use_output: bool
    R: np.ndarray  # sensor noise covariance
    Dp: np.ndarray  # w_hat = Dp (y_s - C_s x_hat)
    T: np.ndarray  # gust-free output combinations, T D_g = 0
    A_t: np.ndarray  # plant with the reconstructed gust fed back


class ObserverMatrices(NamedTuple):
    """The observer matrices of Eqs. 7-10 on the sampled augmented plant.

    ``F, H, J, K = K1 + K2`` are ``F_o, H_o, J_o, K_o``; ``A_o, B_o, C_o, D_o, Bw_o`` the sampled
    augmented plant (``B_o`` the fault direction, ``Bw_o`` the gust's); ``JB = J_o B_f`` the
    fault input of Eq. 7.
    """

    F: np.ndarray
    H: np.ndarray
    J: np.ndarray
    K: np.ndarray
    K1: np.ndarray
    K2: np.ndarray
    A_o: np.ndarray
    B_o: np.ndarray
    C_o: np.ndarray
    D_o: np.ndarray
    Bw_o: np.ndarray
    JB: np.ndarray


def design_observer(design_model: DesignModel, dt: float,
                    params: ObserverParams | None = None) -> ObserverDesign:
    """Design the observer matrices (Eqs. 7-10) and the fault gain (Eqs. 20-21).

    Each design is computed once per design model, parameters and ``dt`` and then read from
    the disk cache (:mod:`gra_design.cache`), bit for bit the same.

    Raises
    ------
    ObserverError
        If the gust-free pair is not detectable with the requested margin, the matching
        conditions (Eqs. 8-10) fail beyond ``MATCH_TOL`` (relative), the exact decoupling
        fails, or the faults are invisible (``J_o B_f`` rank deficient).
    """
    dm, dt, prm = checked_design_args(design_model, dt, params, ObserverParams, ObserverError)
    designed, _, _ = cached_design(
        "observer", ObserverDesign, dm, dt, prm, lambda: _design_observer(dm, dt, prm),
        modules=(__name__, "gra_observer.estimation"),
        convert={"matrices": lambda m: ObserverMatrices(*m)})
    return designed


def _design_observer(dm: DesignModel, dt: float, prm: ObserverParams) -> ObserverDesign:
    """:func:`design_observer` on checked arguments, without the cache."""
    sd = dm.sampled(dt)
    split = _gust_split(dm, sd, prm)
    C_t = split.T @ dm.C_s
    M_x, M_d, innov_cond = _kalman(split.A_t, C_t, sd.Bd, sd.Bgd, prm, dt)
    eq7 = _eq7(dm, sd, split, M_x)
    match = _matching(eq7)
    coupling = _gust_coupling(eq7, split.use_output)
    sv = _fault_visibility(eq7.JB[: dm.n_x])
    # d_hat from the a-posteriori error: nu = (I - C_t M_x)^-1 e_y (a-priori innovation).
    Gamma_d = M_d @ np.linalg.inv(np.eye(C_t.shape[0]) - C_t @ M_x)
    eig_E, d_cov = _fault_error(dm, sd, split, eq7, M_x, M_d, C_t)
    report = {
        "dt": dt, "gust_decoupling": "output" if split.use_output else "none",
        "measured": list(dm.measured),
        **_spectra(eq7.F[: dm.n_x, : dm.n_x], eq7.F, eig_E, split, prm, dt),
        "matching": match,
        "gust_coupling_rel": coupling,
        "paper_route": _paper_route(dm, eq7.C_o, eq7.D_o),
        "JoBf_singular_values": sv,
        "JoBf_condition": float(sv.max() / sv.min()),
        "kalman_innovation_condition": innov_cond,
        "d_hat_noise_std_rad": np.sqrt(np.clip(np.diag(d_cov), 0.0, None)),
    }
    return ObserverDesign(dm=dm, dt=dt, params=prm, matrices=eq7, T=split.T, Dp=split.Dp,
                          Gamma_d=Gamma_d, d_cov=d_cov, report=report)


def _gust_split(dm: DesignModel, sd: SampledDesign, prm: ObserverParams) -> _GustSplit:
    """Gust decoupling (Eq. 11 in full): reconstruct the gust from the nose vane and keep only
    gust-free output combinations, or (``'none'``) treat the gust as process noise."""
    try:
        R = dm.noise_cov(prm.sensor_std)
        Dp, T = dm.gust_reconstruction(prm.sensor_std)
    except DesignError as exc:
        raise ObserverError(str(exc)) from None
    use_output = prm.gust_decoupling == "output" and np.any(dm.Dg_s != 0.0)
    if use_output:
        A_t = sd.Ad - sd.Bgd @ Dp @ dm.C_s
    else:
        Dp = np.zeros((1, dm.n_y))
        T = np.linalg.cholesky(np.linalg.inv(R)).T
        A_t = sd.Ad
    return _GustSplit(bool(use_output), R, Dp, T, A_t)


def _kalman(A_t: np.ndarray, C_t: np.ndarray, Bd: np.ndarray, Bgd: np.ndarray,
            prm: ObserverParams, dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Current-estimator gains ``(M_x, M_d)`` of the gust-free pair augmented with ``d`` (a
    random walk per surface), every mode inside ``exp(-margin dt)``; and the condition number
    of the innovation covariance."""
    gust_var = prm.gust_std**2
    n, nu = Bd.shape
    Az = np.block([[A_t, Bd], [np.zeros((nu, n)), np.eye(nu)]])
    Cz = np.hstack([C_t, np.zeros((C_t.shape[0], nu))])
    Bz = np.vstack([Bd, np.zeros((nu, nu))])
    Qx = prm.input_std**2 * Bd @ Bd.T + gust_var * Bgd @ Bgd.T
    Q = prm.input_std**2 * Bz @ Bz.T
    Q[:n, :n] += gust_var * Bgd @ Bgd.T + prm.state_floor * np.diag(np.diag(Qx) + 1e-300)
    Q[n:, n:] += prm.fault_rate**2 * dt * np.eye(nu)
    rho = math.exp(-prm.decay_margin * dt)
    R = np.eye(C_t.shape[0])
    from scipy.linalg import solve_discrete_are  # imported here: see gra_design.linear

    try:
        P = solve_discrete_are(Az.T / rho, Cz.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ObserverError(f"observer Riccati equation failed (gust-free pair not "
                            f"detectable with margin {prm.decay_margin:g} rad/s?): "
                            f"{exc}") from None
    Mz = P @ Cz.T @ np.linalg.inv(Cz @ P @ Cz.T + R)
    return Mz[:n], Mz[n:], float(np.linalg.cond(Cz @ P @ Cz.T + R))


def _eq7(dm: DesignModel, sd: SampledDesign, split: _GustSplit,
         M_x: np.ndarray) -> ObserverMatrices:
    """``H_o``, ``J_o`` (Eq. 10), ``K_o1``, ``F_o`` (Eq. 8), ``K_o2`` (Eq. 9) over
    ``x_p = [x; u_h; x_c]`` and ``y_o = [y_s; u_h; x_c]``."""
    n, ny, nk, npp = dm.n_x, dm.n_y, dm.n_a + dm.n_c, dm.n_p
    C_o, D_o = dm.C_o, dm.D_o
    A_o = sd.Phi.copy()
    A_o[:n, n : n + dm.n_a] = 0.0  # the servo output is the observer's input, not a state
    B_o, Bw_o = sd.Gam_f, sd.Gam_w
    Dp_o = np.hstack([split.Dp, np.zeros((1, nk))])
    H = np.zeros((npp, ny + nk))
    H[:n, :ny] = M_x @ split.T
    H[n:, ny:] = np.eye(nk)
    J = np.eye(npp) - H @ C_o  # Eq. 10
    K1 = J @ Bw_o @ Dp_o
    F = J @ A_o - K1 @ C_o  # Eq. 8
    K2 = F @ H  # Eq. 9
    return ObserverMatrices(F, H, J, K1 + K2, K1, K2, A_o, B_o, C_o, D_o, Bw_o, J @ B_o)


def _matching(m: ObserverMatrices) -> dict[str, float]:
    """Relative residuals of the matching conditions Eqs. 8-10, each checked."""
    eye = np.eye(m.F.shape[0])
    match = {
        "eq8": _rel(m.A_o - m.H @ m.C_o @ m.A_o - m.K1 @ m.C_o - m.F, m.A_o),
        "eq9": _rel(m.F @ m.H - m.K2, m.F @ m.H),
        "eq10": _rel(eye - m.H @ m.C_o - m.J, eye),
    }
    for key, val in match.items():
        if not val <= MATCH_TOL:
            raise ObserverError(f"matching condition {key} violated: relative residual "
                                f"{val:.3e} > {MATCH_TOL:g}")
    return match


def _gust_coupling(m: ObserverMatrices, use_output: bool) -> dict[str, float]:
    """The gust terms of Eq. 11, ``J_o B_w - K_o D_g`` and ``H_o D_g``, relative to ``B_w``;
    with the exact decoupling both must vanish."""
    bw_norm = np.linalg.norm(m.Bw_o)
    coupling = {
        "JBw_minus_KoDg": float(np.linalg.norm(m.J @ m.Bw_o - m.K @ m.D_o) / bw_norm),
        "HoDg": float(np.linalg.norm(m.H @ m.D_o) / bw_norm),
    }
    if use_output and max(coupling.values()) > 1e-8:
        raise ObserverError(f"exact gust decoupling failed: residuals {coupling}")
    return coupling


def _fault_visibility(JBx: np.ndarray) -> np.ndarray:
    """Singular values of ``J_o B_f`` (physical rows): Eq. 13 sees a fault only through them."""
    sv = np.linalg.svd(JBx, compute_uv=False)
    if sv.min() <= 1e-9 * sv.max():
        raise ObserverError(f"J_o B_f loses rank (singular values {sv.tolist()}): the "
                            "faults would be invisible to the estimator")
    return sv


def _fault_error(dm: DesignModel, sd: SampledDesign, split: _GustSplit, m: ObserverMatrices,
                 M_x: np.ndarray, M_d: np.ndarray,
                 C_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of the coupled state / deflection-error dynamics (posterior form, Eqs. 13
    and 21) with ``e = [x - x_hat; d - d_hat]``, and the covariance they give ``d_hat``."""
    n, nu = dm.n_x, dm.n_u
    Fx, JBx = m.F[:n, :n], m.JB[:n]
    E = np.block([[Fx, JBx], [-M_d @ C_t @ split.A_t, np.eye(nu) - M_d @ C_t @ sd.Bd]])
    Bv = -np.vstack([M_x, M_d]) @ split.T
    Sig = dlyap(E.T, Bv @ split.R @ Bv.T)  # covariance: E Sig E' + Bv R Bv'
    return np.linalg.eigvals(E), Sig[n:, n:]


def _spectra(Fx: np.ndarray, F: np.ndarray, eig_E: np.ndarray, split: _GustSplit,
             prm: ObserverParams, dt: float) -> dict[str, Any]:
    """Eigenvalues and decay margins of the report: ``F_o`` is Schur (Eq. 8, Theorem 1)."""
    eig_phys = np.linalg.eigvals(Fx)
    return {
        "eig_F": np.linalg.eigvals(F),
        "eig_F_physical_continuous": continuous_equivalent(eig_phys, dt),
        "spectral_radius_F": spectral_radius(F),
        "decay_margin_F_rad_s": decay_margin(eig_phys, dt),
        "decay_margin_state_fault_rad_s": decay_margin(eig_E, dt),
        "requested_margin_rad_s": prm.decay_margin,
        "unstable_gust_zero_dynamics_rad_s": sorted(
            float(v) for v in continuous_equivalent(np.linalg.eigvals(split.A_t), dt).real
            if v > 1e-9) if split.use_output else [],
    }


def _paper_route(dm: DesignModel, C_o: np.ndarray, D_o: np.ndarray) -> dict[str, Any]:
    """The paper's decoupling ``(I - H_o C_p) B_w = 0`` with ``H_o = B_w (C_p B_w)^+``, for
    comparison only (module docstring)."""
    CB = C_o @ dm.B_w
    Hs = dm.B_w @ np.linalg.pinv(CB)
    return {
        "rank_CpBw": int(np.linalg.matrix_rank(CB)),
        "rank_Bw": int(np.linalg.matrix_rank(dm.B_w)),
        "rank_condition_holds": bool(
            np.linalg.matrix_rank(CB) == np.linalg.matrix_rank(dm.B_w)),
        "JBw_rel": _rel((np.eye(dm.n_p) - Hs @ C_o) @ dm.B_w, dm.B_w),
        "HoDg_rel": _rel(Hs @ D_o, dm.B_w),
    }


class AdaptiveUIO:
    """The adaptive UIO: the state of Eq. 7 and of the fault estimators over a fixed design.

    Build it with :meth:`design` (or from an :class:`ObserverDesign`), then call :meth:`step`
    once per step.

    Parameters
    ----------
    designed : ObserverDesign
        The matrices and gains (:func:`design_observer`).
    """

    def __init__(self, designed: ObserverDesign) -> None:
        if not isinstance(designed, ObserverDesign):
            raise ObserverError(f"designed must be an ObserverDesign, got "
                                f"{type(designed).__name__}")
        self.designed = designed
        self.splitter = FaultSplitter(designed.params.estimation, designed.d_std, designed.dt)
        self._stack()
        self.reset()

    @classmethod
    def design(cls, design_model: DesignModel, dt: float,
               params: ObserverParams | None = None) -> AdaptiveUIO:
        """Design (:func:`design_observer`) and build the observer at the trim."""
        return cls(design_observer(design_model, dt, params))

    # -- run ------------------------------------------------------------------------------------
    def _stack(self) -> None:
        """The per-step matrices, stacked so that each step is a few products (Eq. 7 as
        ``x_o[k+1] = [F_o | J_o B_f | K_o] [x_o; u_h + d_hat; y_o[k]]``; the gust estimate,
        the output error ``e_y`` and the Eq. 21 increment ``Gamma_d e_y`` as one product with
        the residual), and the sizes the step reads."""
        d = self.designed
        dm, m = d.dm, d.matrices
        self._servo = None if dm.servo is None else servo_stepper(dm.servo, d.dt)
        self._FJK = np.hstack([m.F, m.JB, m.K])
        self._Q = np.vstack([d.Dp, d.T, d.Gamma_d @ d.T])
        n_e = d.T.shape[0]
        #: (n_p, n_y, n_a, n_u, n_x, n_c, n_e): properties of the design model, read once.
        self._sizes = (dm.n_p, dm.n_y, dm.n_a, dm.n_u, dm.n_x, dm.n_c, n_e)

    def reset(self) -> None:
        """Back to the trim: zero state estimate, healthy fault estimates, servo at rest."""
        d = self.designed
        n_p, n_y, n_a, n_u, _, n_c, n_e = self._sizes
        # [x_o; u_h + d_hat; y_o] of the last step (Eq. 7 multiplies it) and of this one (it
        # gets x_o and y_o): no copies.  Each as (whole, x_o, u_h + d_hat, y_o, y_s).
        self._bufs = [(v, v[:n_p], v[n_p : n_p + n_u], v[n_p + n_u :],
                       v[n_p + n_u : n_p + n_u + n_y])
                      for v in (np.zeros(n_p + n_u + n_y + n_a + n_c) for _ in range(2))]
        self.x_hat = np.zeros(n_p)
        self._tmp_p = np.empty(n_p)
        self._have_prev = False
        self._u_h = [0.0] * n_u
        self._d_hat = [0.0] * n_u
        #: A deflection error known from outside (an identified oscillation, rad), added to
        #: the input of Eq. 7 for the step being taken; ``d_hat`` then estimates the rest.
        self.known_d: list[float] | None = None
        self._resid = np.empty(n_y)
        self._q = np.zeros(1 + n_e + n_u)  # [w_hat; e_y; Gamma_d e_y]
        self.e_y = self._q[1 : 1 + n_e]
        self.w_hat = 0.0
        self._lim = 2.0 * d.params.estimation.f_max  # applied minus healthy spans two stops
        self.splitter.reset()
        self.k = 0

    @property
    def report(self) -> dict[str, Any]:
        """Design diagnostics (a shallow copy)."""
        return dict(self.designed.report)

    x_o = property(lambda self: self._bufs[0][1].copy(), doc="``x_o`` of Eq. 7 (a copy).")
    u_h = property(lambda self: np.array(self._u_h), doc="The replicated healthy servo output.")
    d_hat = property(lambda self: np.array(self._d_hat), doc="``d_hat`` of Eq. 21 (rad).")
    l_hat = property(lambda self: self.splitter.l_hat, doc="Effectiveness estimates (Eq. 20).")
    fa_hat = property(lambda self: self.splitter.f_hat, doc="Additive fault estimates (rad).")

    def estimates(self) -> tuple[list[float], list[float]]:
        """``(l_hat, fa_hat)`` of the last step as plain floats (read, do not modify)."""
        return self.splitter.estimates()

    def _checked_inputs(self, y_meas: np.ndarray, x_c: np.ndarray, u_prev: np.ndarray | None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The measurement ``y_s``, ``x_c`` and ``u[k-1]`` as float vectors, or an error."""
        dm = self.designed.dm
        try:
            y = dm.measured_from_sensors(y_meas)
        except DesignError as exc:
            raise ObserverError(f"y_meas: {exc}") from None
        x_c = np.asarray(x_c, dtype=float).reshape(-1)
        if x_c.size != dm.n_c or not np.all(np.isfinite(x_c)):
            raise ObserverError(f"x_c must be {dm.n_c} finite values, got {x_c.tolist()}")
        if u_prev is None:
            if self.k != 0:
                raise ObserverError(f"u_prev is None at step {self.k}: only step 0 may omit it")
            return y, x_c, None
        u = np.asarray(u_prev, dtype=float).reshape(-1)
        if u.size != dm.n_u or not np.all(np.isfinite(u)):
            raise ObserverError(f"u_prev must be {dm.n_u} finite values, got {u.tolist()}")
        return y, x_c, u

    def step(
        self, y_meas: np.ndarray, x_c: np.ndarray, u_prev: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Process step k: sensors of step k, the integral states x_c[k], the command u[k-1].

        Parameters
        ----------
        y_meas : ndarray, shape (10,)
            Table 3 sensors in contract order (the design model picks its measurements).
        x_c : ndarray, shape (2,)
            The controller's integral states at step k.
        u_prev : ndarray, shape (3,) or None
            Command of step k-1 (``None`` only at step 0: the surfaces are at rest).

        Returns
        -------
        x_hat : ndarray, shape (n_p,)
            Estimate of ``x_p = [x; u_h; x_c]`` at step k.
        l_hat, fa_hat : ndarray, shape (3,)
            Fault estimates (effectiveness, additive deflection in rad).

        Raises
        ------
        ObserverError
            On wrong shapes or non-finite inputs.
        """
        y, x_c, u = self._checked_inputs(y_meas, x_c, u_prev)
        self._bufs[1][4][:] = y
        self._update(x_c.tolist(), None if u is None else u.tolist(), np.empty(self._sizes[0]))
        return self.x_hat.copy(), self.l_hat, self.fa_hat

    def advance(self, y_meas: np.ndarray, x_c: np.ndarray, u_prev: np.ndarray | None,
                out: np.ndarray | None = None) -> None:
        """:meth:`step` for float vectors of the right sizes (the runtime's rows), the results
        left in :attr:`x_hat` (``out`` when given: a view of a row, no copy) and :meth:`estimates`.

        The checks are reduced to size tests and one sum over the three vectors (a NaN or inf
        makes it non-finite); inputs that fail go through :meth:`step`, which names the bad one.

        Raises
        ------
        ObserverError
            As :meth:`step`.
        """
        _, _, _, n_u, _, n_c, _ = self._sizes
        if (y_meas.shape != (len(SENSOR_FIELDS),) or x_c.shape != (n_c,)
                or (u_prev is None) != (self.k == 0)
                or (u_prev is not None and u_prev.shape != (n_u,))
                or not math.isfinite(y_meas.dot(y_meas) + x_c.dot(x_c)
                                     + (0.0 if u_prev is None else u_prev.dot(u_prev)))):
            self.step(y_meas, x_c, u_prev)
            if out is not None:
                out[:] = self.x_hat
            return
        np.dot(self.designed.dm.S_meas, y_meas, out=self._bufs[1][4])
        self._update(x_c.tolist(), None if u_prev is None else u_prev.tolist(),
                     np.empty(self._sizes[0]) if out is None else out)

    def _update(self, x_c: list[float], u: list[float] | None, x_hat: np.ndarray) -> None:
        """Eq. 7 and the estimators of one step into ``x_hat``; ``y_s`` is already in this
        step's vector (``_bufs[1]``).  Each product goes into a preallocated buffer (the
        stacked matrices of :meth:`_stack`), so the numbers do not depend on the entry point.
        """
        d = self.designed
        n_p, n_y, n_a, _, n_x, _, n_e = self._sizes
        last, this = self._bufs
        if self._have_prev:
            servo = self._servo
            self._u_h = u_h = list(u) if servo is None else servo(self._u_h, u)
            known = self.known_d
            if known is None:
                last[2][:] = [a + b for a, b in zip(u_h, self._d_hat, strict=True)]
            else:
                last[2][:] = [a + b + c for a, b, c in zip(u_h, self._d_hat, known, strict=True)]
            np.dot(self._FJK, last[0], out=this[1])
        y_o = this[3]
        if n_a:
            y_o[n_y : n_y + n_a] = self._u_h
        y_o[n_y + n_a :] = x_c
        np.dot(d.matrices.H, y_o, out=self._tmp_p)
        np.add(this[1], self._tmp_p, out=x_hat)
        self.x_hat = x_hat
        resid = self._resid
        np.dot(d.dm.C_s, x_hat[:n_x], out=resid)
        np.subtract(this[4], resid, out=resid)
        q = self._q
        np.dot(self._Q, resid, out=q)
        self.w_hat = float(q[0])
        if d.params.adapt and self.k > 0:
            lim = self._lim  # clip(a + b, -lim, lim) of gra_design.scalar, written out
            self._d_hat = [-lim if v < -lim else (lim if v > lim else v) for v in
                           map(float.__add__, self._d_hat, q[1 + n_e :].tolist())]
            self.splitter.update_floats(self._d_hat, self._u_h)
        self._have_prev = True
        self._bufs = [this, last]
        self.k += 1


def _rel(res: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(res) / max(float(np.linalg.norm(ref)), 1e-300))
