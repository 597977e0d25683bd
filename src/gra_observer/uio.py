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
from typing import Any

import numpy as np
from scipy.linalg import solve_discrete_are

from gra_design.actuator import servo_step
from gra_design.design_model import DesignModel
from gra_design.linear import (
    DesignError,
    check_dt,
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

    sensor_std: Mapping[str, float] | None = None
    decay_margin: float = 2.0
    input_std: float = math.radians(0.05)
    fault_rate: float = math.radians(2.0)
    gust_std: float = 0.1
    state_floor: float = 1e-12
    gust_decoupling: str = "output"
    estimation: FaultEstimatorParams = field(default_factory=FaultEstimatorParams)
    adapt: bool = True

    def __post_init__(self) -> None:
        for name in ("decay_margin", "input_std", "fault_rate", "gust_std", "state_floor"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                    and v > 0.0):
                raise ObserverError(f"{name} must be a positive finite number, got {v!r}")
        if self.gust_decoupling not in _MODES:
            raise ObserverError(f"gust_decoupling must be one of {list(_MODES)}, got "
                                f"{self.gust_decoupling!r}")
        if not isinstance(self.estimation, FaultEstimatorParams):
            raise ObserverError(f"estimation must be FaultEstimatorParams, got "
                                f"{type(self.estimation).__name__}")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ObserverParams:
        """Build from a plain mapping (e.g. a scenario's ``observer`` section).

        Raises
        ------
        ObserverError
            On an unknown key (the message lists the known ones) or a bad value.
        """
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - known)
        if unknown:
            raise ObserverError(f"observer: unknown key(s) {unknown} (known: {sorted(known)})")
        kw = dict(values)
        est = kw.get("estimation")
        if isinstance(est, Mapping):
            try:
                kw["estimation"] = FaultEstimatorParams(**est)
            except TypeError as exc:
                raise ObserverError(f"observer.estimation: {exc}") from None
        return cls(**kw)


class AdaptiveUIO:
    """The adaptive UIO; build it with :meth:`design`, then call :meth:`step` once per step.

    Attributes
    ----------
    report : dict
        Read-only design diagnostics (eigenvalues, margins, matching and decoupling residuals,
        rank checks, condition numbers, noise levels of the fault estimates).
    """

    def __init__(self) -> None:  # pragma: no cover - use AdaptiveUIO.design
        raise TypeError("use AdaptiveUIO.design(design_model, dt, params)")

    # -- design -------------------------------------------------------------------------------
    @classmethod
    def design(
        cls, design_model: DesignModel, dt: float, params: ObserverParams | None = None
    ) -> AdaptiveUIO:
        """Design the observer matrices and the fault estimator.

        Raises
        ------
        ObserverError
            If the gust-free pair is not detectable with the requested margin, the matching
            conditions (Eqs. 8-10) fail beyond ``MATCH_TOL`` (relative), the exact decoupling
            fails, or the faults are invisible (``J_o B_f`` rank deficient).
        """
        if not isinstance(design_model, DesignModel):
            raise ObserverError(f"design_model must be a DesignModel, got "
                                f"{type(design_model).__name__}")
        params = ObserverParams() if params is None else params
        if not isinstance(params, ObserverParams):
            raise ObserverError(f"params must be ObserverParams, got {type(params).__name__}")
        self = object.__new__(cls)
        self.dm, self.dt, self.params = design_model, check_dt(dt), params
        self._design()
        self.reset()
        return self

    def _kalman(self, A_t: np.ndarray, C_t: np.ndarray, Bd: np.ndarray, Bgd: np.ndarray,
                gust_var: float) -> tuple[np.ndarray, np.ndarray]:
        """Current-estimator gains ``(M_x, M_d)`` of the pair augmented with ``d``."""
        prm, dt = self.params, self.dt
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
        try:
            P = solve_discrete_are(Az.T / rho, Cz.T, Q, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ObserverError(f"observer Riccati equation failed (gust-free pair not "
                                f"detectable with margin {prm.decay_margin} rad/s?): "
                                f"{exc}") from None
        Mz = P @ Cz.T @ np.linalg.inv(Cz @ P @ Cz.T + R)
        self._innov_cond = float(np.linalg.cond(Cz @ P @ Cz.T + R))
        return Mz[:n], Mz[n:]

    def _design(self) -> None:
        dm, dt, prm = self.dm, self.dt, self.params
        sd = dm.sampled(dt)
        n, ny, nu, nk = dm.n_x, dm.n_y, dm.n_u, dm.n_a + dm.n_c
        try:
            R = dm.noise_cov(prm.sensor_std)
            Dp, T = dm.gust_reconstruction(prm.sensor_std)
        except DesignError as exc:
            raise ObserverError(str(exc)) from None
        use_output = prm.gust_decoupling == "output" and np.any(dm.Dg_s != 0.0)
        if use_output:
            A_t = sd.Ad - sd.Bgd @ Dp @ dm.C_s
        else:
            Dp = np.zeros((1, ny))
            T = np.linalg.cholesky(np.linalg.inv(R)).T
            A_t = sd.Ad
        C_t = T @ dm.C_s
        M_x, M_d = self._kalman(A_t, C_t, sd.Bd, sd.Bgd, prm.gust_std**2)

        # Augmented matrices over x_p = [x; u_h; x_c] and y_o = [y_s; u_h; x_c].
        npp = dm.n_p
        C_o, D_o = dm.C_o, dm.D_o
        A_o = sd.Phi.copy()
        A_o[:n, n : n + dm.n_a] = 0.0  # the servo output is the observer's input, not a state
        B_o, Bw_o = sd.Gam_f, sd.Gam_w
        Dp_o = np.hstack([Dp, np.zeros((1, nk))])
        H = np.zeros((npp, ny + nk))
        H[:n, :ny] = M_x @ T
        H[n:, ny:] = np.eye(nk)
        J = np.eye(npp) - H @ C_o  # Eq. 10
        K1 = J @ Bw_o @ Dp_o
        F = J @ A_o - K1 @ C_o  # Eq. 8
        K2 = F @ H  # Eq. 9
        K = K1 + K2
        self.F, self.H, self.J, self.K, self.K1, self.K2 = F, H, J, K, K1, K2
        self.A_o, self.B_o, self.C_o, self.D_o, self.Bw_o = A_o, B_o, C_o, D_o, Bw_o
        self.T, self.Dp = T, Dp
        self._JB = J @ B_o
        # d_hat from the a-posteriori error: nu = (I - C_t M_x)^-1 e_y (a-priori innovation).
        self.Gamma_d = M_d @ np.linalg.inv(np.eye(C_t.shape[0]) - C_t @ M_x)
        self._C_t = C_t

        match = {
            "eq8": _rel(A_o - H @ C_o @ A_o - K1 @ C_o - F, A_o),
            "eq9": _rel(F @ H - K2, F @ H),
            "eq10": _rel(np.eye(npp) - H @ C_o - J, np.eye(npp)),
        }
        for key, val in match.items():
            if not val <= MATCH_TOL:
                raise ObserverError(f"matching condition {key} violated: relative residual "
                                    f"{val:.3e} > {MATCH_TOL}")
        bw_norm = np.linalg.norm(Bw_o)
        coupling = {
            "JBw_minus_KoDg": float(np.linalg.norm(J @ Bw_o - K @ D_o) / bw_norm),
            "HoDg": float(np.linalg.norm(H @ D_o) / bw_norm),
        }
        if use_output and max(coupling.values()) > 1e-8:
            raise ObserverError(f"exact gust decoupling failed: residuals {coupling}")
        sv = np.linalg.svd(self._JB[:n], compute_uv=False)
        if sv.min() <= 1e-9 * sv.max():
            raise ObserverError(f"J_o B_f loses rank (singular values {sv.tolist()}): the "
                                "faults would be invisible to the estimator")

        # Coupled error dynamics of state and deflection error (posterior form) and the noise
        # they pass to d_hat: e = [x - x_hat; d - d_hat].
        Fx, JBx = F[:n, :n], self._JB[:n]
        E = np.block([[Fx, JBx], [-M_d @ C_t @ A_t, np.eye(nu) - M_d @ C_t @ sd.Bd]])
        Bv = -np.vstack([M_x, M_d]) @ T
        Sig = dlyap(E.T, Bv @ R @ Bv.T)  # covariance: E Sig E' + Bv R Bv'
        d_std = np.sqrt(np.clip(np.diag(Sig)[n:], 0.0, None))
        self.splitter = FaultSplitter(prm.estimation, d_std, dt)
        eig_E = np.linalg.eigvals(E)

        CB = C_o @ dm.B_w
        Hs = dm.B_w @ np.linalg.pinv(CB)
        eig_phys = np.linalg.eigvals(Fx)
        self._report = {
            "dt": dt,
            "gust_decoupling": "output" if use_output else "none",
            "measured": list(dm.measured),
            "eig_F": np.linalg.eigvals(F),
            "eig_F_physical_continuous": continuous_equivalent(eig_phys, dt),
            "spectral_radius_F": spectral_radius(F),
            "decay_margin_F_rad_s": decay_margin(eig_phys, dt),
            "decay_margin_state_fault_rad_s": decay_margin(eig_E, dt),
            "requested_margin_rad_s": prm.decay_margin,
            "unstable_gust_zero_dynamics_rad_s": sorted(
                float(v) for v in continuous_equivalent(np.linalg.eigvals(A_t), dt).real
                if v > 1e-9) if use_output else [],
            "matching": match,
            "gust_coupling_rel": coupling,
            "paper_route": {
                "rank_CpBw": int(np.linalg.matrix_rank(CB)),
                "rank_Bw": int(np.linalg.matrix_rank(dm.B_w)),
                "rank_condition_holds": bool(
                    np.linalg.matrix_rank(CB) == np.linalg.matrix_rank(dm.B_w)),
                "JBw_rel": _rel((np.eye(npp) - Hs @ C_o) @ dm.B_w, dm.B_w),
                "HoDg_rel": _rel(Hs @ D_o, dm.B_w),
            },
            "JoBf_singular_values": sv,
            "JoBf_condition": float(sv.max() / sv.min()),
            "kalman_innovation_condition": self._innov_cond,
            "d_hat_noise_std_rad": d_std,
        }

    # -- run ------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the trim: zero state estimate, healthy fault estimates, servo at rest."""
        nu = self.dm.n_u
        self.x_o = np.zeros(self.dm.n_p)
        self.x_hat = np.zeros(self.dm.n_p)
        self.u_h = np.zeros(nu)
        self.d_hat = np.zeros(nu)
        self.w_hat = 0.0
        self.e_y = np.zeros(self._C_t.shape[0])
        self._y_o_prev: np.ndarray | None = None
        self.splitter.reset()
        self.k = 0

    @property
    def report(self) -> dict[str, Any]:
        """Design diagnostics (a shallow copy)."""
        return dict(self._report)

    @property
    def l_hat(self) -> np.ndarray:
        return self.splitter.l_hat.copy()

    @property
    def fa_hat(self) -> np.ndarray:
        return self.splitter.f_hat.copy()

    def _servo(self, u: np.ndarray) -> np.ndarray:
        servo = self.dm.servo
        if servo is None:
            return u.copy()
        return servo_step(self.u_h, u, servo, self.dt)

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
        dm = self.dm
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
        else:
            u = np.asarray(u_prev, dtype=float).reshape(-1)
            if u.size != dm.n_u or not np.all(np.isfinite(u)):
                raise ObserverError(f"u_prev must be {dm.n_u} finite values, got {u.tolist()}")
        n = dm.n_x
        if self._y_o_prev is not None:
            self.u_h = self._servo(u)
            self.x_o = (self.F @ self.x_o + self._JB @ (self.u_h + self.d_hat)
                        + self.K @ self._y_o_prev)
        parts = [y, self.u_h, x_c] if dm.n_a else [y, x_c]
        y_o = np.concatenate(parts)
        self.x_hat = self.x_o + self.H @ y_o
        self._y_o_prev = y_o
        resid = y - dm.C_s @ self.x_hat[:n]
        self.w_hat = float((self.Dp @ resid)[0])
        self.e_y = self.T @ resid
        if self.params.adapt and self.k > 0:
            lim = 2.0 * self.params.estimation.f_max  # applied minus healthy spans two stops
            self.d_hat = np.clip(self.d_hat + self.Gamma_d @ self.e_y, -lim, lim)
            self.splitter.update(self.d_hat, self.u_h)
        self.k += 1
        return self.x_hat.copy(), self.l_hat, self.fa_hat


def _rel(res: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(res) / max(float(np.linalg.norm(ref)), 1e-300))
