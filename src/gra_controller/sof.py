"""Static output feedback baseline (SOF) in the spirit of the paper's Ref. 2.

``u = K y_sub`` on a sensor subset that includes the nose vane (default ``alpha_nose, q, n_z,
a_z_wing, theta_wing``), with ``K`` (3 x 5) minimising an H2 cost of the closed loop driven by
a Dryden vertical-gust shaping filter::

    J(K) = tr(C_z W_c C_z'),   (A_cl - eps I) W_c + W_c (A_cl - eps I)' + E E' = 0

where the state is ``[x; delta; g]`` (kept airframe states, the servo lag appended so the
surface rate ``w_a (u - delta)`` is an output, the two Dryden states) and ``z`` stacks the
root bending and torsion moments, the pitch angle, the deflections and the deflection rates,
each divided by its scale (the loads by their open-loop RMS).  ``eps`` is a small discount:
the open-loop aircraft has a neutral pitch/flight-path mode, so the undiscounted cost at
``K = 0`` is infinite; with the discount it is finite and the optimiser may start from
``K = 0`` as required.  Closed-loop stability is enforced by a barrier
(an infinite cost outside) on the closed loop itself.  The gradient is analytic,
``dJ/dK = 2 (B_0' L_o + D_zu' C_z) W_c C_0'`` with ``L_o`` the observability Gramian, and
``scipy.optimize.minimize`` (BFGS, bounded iterations) does the search on ``K`` scaled by
the sensors' open-loop RMS.

The design is cached on disk like every design (:mod:`gra_design.cache`: keyed by the model,
the parameters, the step and this module's source), and the tuned ``K`` once more per H2
problem; the optimisation is deterministic, so a cache hit and a fresh run give the same ``K``
(a corrupt or foreign cache file is ignored and rewritten).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gra_contract.config import load, setting, validate
from gra_contract.topics import SENSOR_FIELDS
from gra_controller.base import (
    StaticLaw,
    checked_vector,
    command_limit,
    reference_row_without_model,
    sensor_index,
)
from gra_design.cache import cache_root, cached, cached_design
from gra_design.design_model import DesignModel, checked_design_args
from gra_design.linear import DesignError, all_finite, spectral_radius
from gra_design.scalar import clip

_STABILITY_TOL = 1e-6  # rad/s
_ZETA_MIN = 0.02
DEFAULT_SENSORS: tuple[str, ...] = ("alpha_nose", "q", "n_z", "a_z_wing", "theta_wing")


def _lyapunov(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``X`` with ``A X + X A' = Q``; scipy imported on first use (see gra_design.linear)."""
    from scipy.linalg import solve_continuous_lyapunov

    return solve_continuous_lyapunov(A, Q)



class SOFError(DesignError):
    """An SOF parameter or input is invalid, or the tuning failed; the message says why."""


@dataclass(frozen=True)
class SOFParams:
    """Parameters of the SOF design (SI units).

    Each field's rule is in its :func:`~gra_contract.config.setting`, checked on construction
    (angles, rates and lengths also take unit strings, ``'5deg'``).

    Parameters
    ----------
    sensors : tuple of str
        Sensor subset (Table 3 names); must include ``alpha_nose``.
    w_rbm, w_rtm, w_theta, w_u, w_rate : float
        Weights, >= 0.
    s_theta, s_u, s_rate : float
        Scales of pitch (rad), deflection (rad) and deflection rate (rad/s), > 0.
    gust_length : float
        Dryden scale length (m), > 0.
    discount : float
        Discount / required closed-loop decay rate ``eps`` (rad/s), > 0.
    max_iter : int
        Bound on the optimiser iterations, >= 1.
    u_max : float
        Command limit (rad), > 0.
    cache_dir : str or None
        Cache directory override; ``None`` = environment default (module docstring).
    use_cache : bool
        Read and write the cache.
    """

    sensors: tuple[str, ...] = setting(DEFAULT_SENSORS, choices=SENSOR_FIELDS)
    w_rbm: float = setting(1.0, ge=0.0)
    w_rtm: float = setting(0.3, ge=0.0)
    w_theta: float = setting(1.0, ge=0.0)
    w_u: float = setting(0.05, ge=0.0)
    w_rate: float = setting(0.05, ge=0.0)
    s_theta: float = setting(math.radians(1.0), dim="angle", gt=0.0)
    s_u: float = setting(math.radians(5.0), dim="angle", gt=0.0)
    s_rate: float = setting(math.radians(40.0), dim="angular_rate", gt=0.0)
    gust_length: float = setting(15.0, dim="length", gt=0.0)
    discount: float = setting(0.05, gt=0.0)
    max_iter: int = setting(150, ge=1)
    u_max: float = command_limit()
    cache_dir: str | None = None
    use_cache: bool = True

    def __post_init__(self) -> None:
        validate(self, error=SOFError)
        if "alpha_nose" not in self.sensors:
            raise SOFError(f"sensors: must include the nose vane 'alpha_nose', got "
                           f"{list(self.sensors)}")
        if len(set(self.sensors)) != len(self.sensors):
            raise SOFError(f"sensors: a name repeats: {list(self.sensors)}")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> SOFParams:
        """Build from a plain mapping (a scenario's ``controller.sof`` section).

        Raises
        ------
        SOFError
            On an unknown key or a bad value.
        """
        return load(cls, values, "controller.sof", error=SOFError)


@dataclass
class _Problem:
    """The H2 problem: ``A_cl = A0 + B0 K C0``, ``C_z = Cz0 + Dzu K C0``."""

    A0: np.ndarray
    B0: np.ndarray
    C0: np.ndarray
    E: np.ndarray
    Cz0: np.ndarray
    Dzu: np.ndarray
    eps: float
    shape: tuple[int, int]
    k_scale: np.ndarray | None = None
    evaluations: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    def closed(self, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.A0 + self.B0 @ K @ self.C0, self.Cz0 + self.Dzu @ K @ self.C0

    def cost_grad(self, k_vec: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        K = k_vec.reshape(self.shape)
        A, Cz = self.closed(K)
        # Barrier: the closed loop itself must be stable with margin -- every mode decays at
        # least at min(eps, zeta_min |lambda|) -- since the discount alone lets the optimum
        # drift toward slowly decaying modes.  The open-loop neutral mode (|lambda| ~ 0) keeps
        # K = 0 feasible, within a round-off tolerance.
        lam = np.linalg.eigvals(A)
        need = np.minimum(self.eps, _ZETA_MIN * np.abs(lam))
        if np.max(lam.real + need) >= _STABILITY_TOL:
            return 1e30, np.zeros_like(k_vec)
        As = A - self.eps * np.eye(A.shape[0])
        Wc = _lyapunov(As, -self.E @ self.E.T)
        Lo = _lyapunov(As.T, -Cz.T @ Cz)
        J = float(np.trace(Cz @ Wc @ Cz.T))
        grad = 2.0 * (self.B0.T @ Lo + self.Dzu.T @ Cz) @ Wc @ self.C0.T
        return J, grad.ravel()


@dataclass(frozen=True, eq=False)
class SOFDesign:
    """The tuned SOF gain, fixed for a run; built by :func:`design_sof`.

    Attributes
    ----------
    dm : DesignModel
    dt : float
    params : SOFParams
    K : ndarray, shape (3, len(sensors))
        The gain.
    index : ndarray of int
        Positions of ``params.sensors`` in the sensor vector.
    report : dict
        Costs at ``K = 0`` and at ``K``, iterations, closed-loop decay rates, cache use.
    """

    dm: DesignModel
    dt: float
    params: SOFParams
    K: np.ndarray
    index: np.ndarray
    report: dict[str, Any]


def design_sof(design_model: DesignModel, dt: float,
               params: SOFParams | None = None) -> SOFDesign:
    """Tune ``K`` (or load the design from the cache).

    Two cache entries (:mod:`gra_design.cache`, under ``params.cache_dir`` when given): the
    whole design per design model, parameters and ``dt`` (``sof-*``), and the tuned gain per
    H2 problem (``sofgain-*``), which does not depend on ``dt``, so a new rate only redoes the
    sampled-loop check.  The report's ``cache_hit`` and ``cache_file`` are the design entry's.

    Raises
    ------
    SOFError
        On bad arguments, or if no stabilising gain better than ``K = 0`` was found, or the
        gain does not stabilise the sampled loop.
    """
    dm, dt, p = checked_design_args(design_model, dt, params, SOFParams, SOFError)
    root = cache_root(p.cache_dir) if p.use_cache else None
    designed, hit, path = cached_design(
        "sof", SOFDesign, dm, dt, p, lambda: _design_sof(dm, dt, p, root),
        key_params=_tuning_params(p), root=root, modules=_MODULES)
    report = {**designed.report, "cache_hit": hit, "cache_file": str(path)}
    return dataclasses.replace(designed, report=report)


_MODULES = (__name__, "gra_controller.base")


def _tuning_params(p: SOFParams) -> dict[str, Any]:
    """The parameters the design depends on (not where its cache lives)."""
    return {k: v for k, v in asdict(p).items() if k not in ("cache_dir", "use_cache")}


def _design_sof(dm: DesignModel, dt: float, p: SOFParams, root: Path | None) -> SOFDesign:
    """:func:`design_sof` on checked arguments, the tuned gain from its own cache entry."""
    prob = _problem(dm, p)
    (K, info), gain_hit, _ = cached(
        "sofgain", (prob.A0, prob.B0, prob.C0, prob.E, prob.Cz0, prob.Dzu, _tuning_params(p)),
        lambda: _optimise(prob, p.max_iter),
        pack=lambda gain: {"K": gain[0], "info": gain[1]},
        unpack=lambda stored: (stored["K"], stored["info"]), root=root, modules=_MODULES)
    rho_sampled = _sampled_radius(dm, dt, p.sensors, K)
    A_cl, _ = prob.closed(K)
    report = {
        **info, "gain_cache_hit": gain_hit,
        "closed_loop_decay_rad_s": float(-np.max(np.linalg.eigvals(A_cl).real)),
        "sampled_spectral_radius": rho_sampled, "sensors": list(p.sensors),
    }
    return SOFDesign(dm=dm, dt=dt, params=p, K=K, index=sensor_index(p.sensors),
                     report=report)


# -- the H2 problem -----------------------------------------------------------------------------
def _dryden(tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dryden vertical shaping filter ``(A_g, E_g, c_g)`` of unit sigma and time constant
    ``tau = L / V``: ``H(s) = sqrt(tau/pi) (1 + sqrt(3) tau s) / (tau s + 1)^2``."""
    Ag = np.array([[0.0, 1.0], [-1.0 / tau**2, -2.0 / tau]])
    Eg = np.array([[0.0], [1.0]])
    kg = math.sqrt(tau / math.pi) / tau**2
    cg = kg * np.array([1.0, math.sqrt(3.0) * tau])
    return Ag, Eg, cg


def _problem(dm: DesignModel, p: SOFParams) -> _Problem:
    """The H2 problem over ``[x; delta; g]`` (module docstring)."""
    if dm.servo is None:
        raise SOFError("the SOF design needs the servo in the design model (rates are "
                       "penalised through it); build the DesignModel with servo=")
    n, nu = dm.n_x, dm.n_u
    wa = dm.servo.omega
    Ag, Eg, cg = _dryden(p.gust_length / dm.source.airspeed)
    N = n + nu + 2
    A0 = np.zeros((N, N))
    A0[:n, :n] = dm.A
    A0[:n, n : n + nu] = dm.B
    A0[:n, n + nu :] = dm.Bg @ cg[None, :]
    A0[n : n + nu, n : n + nu] = -wa * np.eye(nu)
    A0[n + nu :, n + nu :] = Ag
    B0 = np.zeros((N, nu))
    B0[n : n + nu] = wa * np.eye(nu)
    E = np.zeros((N, 1))
    E[n + nu :] = Eg

    def out_row(name: str) -> np.ndarray:
        c, d = dm.output_map(name)
        row = np.zeros(N)
        row[:n] = c[dm.sx]
        row[n + nu :] = d * cg
        return row

    C0 = np.vstack([out_row(s) for s in p.sensors])
    loads = np.vstack([out_row("rbm"), out_row("rtm")])
    # Open-loop RMS (discounted, K = 0) of the loads (their cost scales) and of the
    # sensors (the optimiser works on K diag(rms_y) / s_u, entries of order one).
    As0 = A0 - p.discount * np.eye(N)
    W0 = _lyapunov(As0, -E @ E.T)
    rms = np.sqrt(np.maximum(np.diag(loads @ W0 @ loads.T), 1e-300))
    rms_y = np.sqrt(np.maximum(np.diag(C0 @ W0 @ C0.T), 1e-300))
    Cz0, Dzu = _cost_rows(p, loads, rms, out_row("theta"), n, nu, wa)
    prob = _Problem(A0, B0, C0, E, Cz0, Dzu, p.discount, (nu, len(p.sensors)))
    prob.info["load_rms_open_loop"] = rms.tolist()
    prob.k_scale = np.tile(p.s_u / rms_y, (nu, 1))
    return prob


def _cost_rows(p: SOFParams, loads: np.ndarray, rms: np.ndarray, theta_row: np.ndarray,
               n: int, nu: int, wa: float) -> tuple[np.ndarray, np.ndarray]:
    """``(C_z0, D_zu)`` of ``z``: the scaled loads and pitch, then per surface its deflection
    and its rate ``w_a (u - delta)``."""
    N = loads.shape[1]
    rows, drows = [], []
    for row, w, s in ((loads[0], p.w_rbm, rms[0]), (loads[1], p.w_rtm, rms[1]),
                      (theta_row, p.w_theta, p.s_theta)):
        rows.append(math.sqrt(w) / s * row)
        drows.append(np.zeros(nu))
    for i in range(nu):
        r_u = np.zeros(N)
        r_u[n + i] = math.sqrt(p.w_u) / p.s_u
        rows.append(r_u)
        drows.append(np.zeros(nu))
        r_r = np.zeros(N)
        r_r[n + i] = -math.sqrt(p.w_rate) * wa / p.s_rate
        rows.append(r_r)
        d_r = np.zeros(nu)
        d_r[i] = math.sqrt(p.w_rate) * wa / p.s_rate
        drows.append(d_r)
    return np.vstack(rows), np.vstack(drows)


def _optimise(prob: _Problem, max_iter: int) -> tuple[np.ndarray, dict[str, Any]]:
    """BFGS on the scaled gain from ``K = 0``; the gain and the tuning record."""
    ks = prob.k_scale.ravel()
    x0 = np.zeros(ks.size)
    J0, _ = prob.cost_grad(x0)
    if not J0 < 1e30:
        raise SOFError("open loop is not stable with the discount; raise discount")
    scale = 1.0 / J0

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        J, g = prob.cost_grad(z * ks)
        return J * scale, g * ks * scale

    # Imported here: scipy.optimize takes ~0.2 s to import, and a cached design never needs it.
    from scipy.optimize import minimize

    # BFGS rather than L-BFGS-B: the latter's first unit step lands outside the stability
    # region and it then stops at K = 0; BFGS's line search backs off from the barrier.
    res = minimize(fun, x0, jac=True, method="BFGS",
                   options={"maxiter": max_iter, "gtol": 1e-6})
    K = (res.x * ks).reshape(prob.shape)
    J, _ = prob.cost_grad(K.ravel())
    if not J < J0:
        raise SOFError(f"SOF tuning found no gain better than K = 0 (J = {J:.4g}, "
                       f"J0 = {J0:.4g}): {res.message}")
    info = {"cost_K0": J0, "cost": J, "cost_ratio": J / J0, "iterations": int(res.nit),
            "evaluations": prob.evaluations, "optimiser_message": str(res.message),
            **prob.info}
    return K, info


def _sampled_radius(dm: DesignModel, dt: float, sensors: tuple[str, ...],
                    K: np.ndarray) -> float:
    """Spectral radius of the sampled loop (plant ZOH, servo, ``u = K y``), which the gain
    must also stabilise."""
    sd = dm.sampled(dt)
    m = dm.n_x + dm.n_a
    Cy = np.vstack([dm.output_map(s)[0][:m] for s in sensors])
    rho = spectral_radius(sd.Phi[:m, :m] + sd.Gam_u[:m] @ K @ Cy)
    if not rho < 1.0:
        raise SOFError(f"SOF gain does not stabilise the sampled loop at dt={dt:g} "
                       f"(spectral radius {rho:.6f})")
    return rho


class SOFController(StaticLaw):
    """The SOF baseline ``u = clip(K y_sub)`` over a fixed :class:`SOFDesign`.

    Build it with :meth:`design` (or from an :class:`SOFDesign`).

    Parameters
    ----------
    designed : SOFDesign
        The tuned gain (:func:`design_sof`).
    """

    name = "sof"

    def __init__(self, designed: SOFDesign) -> None:
        if not isinstance(designed, SOFDesign):
            raise SOFError(f"designed must be an SOFDesign, got {type(designed).__name__}")
        self.designed = designed
        self._row = reference_row_without_model()

    @classmethod
    def design(cls, design_model: DesignModel, dt: float,
               params: SOFParams | None = None) -> SOFController:
        """Tune (:func:`design_sof`) and build the controller."""
        return cls(design_sof(design_model, dt, params))

    @property
    def K(self) -> np.ndarray:
        """The gain, shape ``(3, len(sensors))``."""
        return self.designed.K

    @property
    def report(self) -> dict[str, Any]:
        """Design diagnostics (a shallow copy)."""
        return dict(self.designed.report)

    def cost(self, K: np.ndarray) -> float:
        """H2 cost ``J(K)`` of this design problem (``inf`` if unstable), for checks."""
        prob = _problem(self.designed.dm, self.designed.params)
        J, _ = prob.cost_grad(np.asarray(K, dtype=float).ravel())
        return math.inf if J >= 1e30 else J

    # -- run --------------------------------------------------------------------------------
    def step(
        self,
        k: int,
        y_meas: np.ndarray,
        x_hat: np.ndarray | None = None,
        l_hat: np.ndarray | None = None,
        fa_hat: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``u = clip(K y_sub)`` from the Table 3 sensors; observer inputs are ignored.

        Raises
        ------
        SOFError
            If ``y_meas`` does not have 10 finite entries.
        """
        d = self.designed
        y = y_meas
        if not (isinstance(y, np.ndarray) and y.shape == (len(SENSOR_FIELDS),)
                and y.dtype == np.float64 and all_finite(y)):
            y = checked_vector("y_meas", y_meas, len(SENSOR_FIELDS), SOFError)
        u_max = d.params.u_max
        # np.clip on three values as floats (gra_design.scalar.clip: numpy's own rule)
        u = [clip(v, -u_max, u_max) for v in np.dot(d.K, y[d.index]).tolist()]
        return np.array(u), self._row.copy()
