"""Fault estimation laws of Eqs. 20-21 from the measurable output error.

Eqs. 20-21 integrate ``e_po' P_po J_o b_pi`` (times ``u_pi`` for ``l_i``), but the state error
``e_po`` is not measurable.  They are realised in two stages, both driven only by the
gust-free output error ``e_y = T (y_s - C_s x_hat)`` of the observer (:mod:`gra_observer.uio`):

1. **Eq. 21 form** -- the total deflection error of each surface, ``d_i = v_i - u_i`` (applied
   minus healthy deflection), is integrated from the output error::

       d_hat[k] = d_hat[k-1] + Gamma_d e_y[k]

   The gain rows ``Gamma_d`` (the measurable counterpart of ``P_po J_o b_pi``) come from the
   Riccati design of the observer augmented with ``d`` as a random walk, so the coupled
   observer/estimator error dynamics are Schur stable with the observer's margin and
   noise-optimal.  (A first version used the DC sensitivity ``-C_p F_o^-1 J_o b_pi`` as the
   regressor: on the real model, whose two ailerons have nearly collinear rigid-body effects,
   its left inverse had a condition number near 1e4, the transient response of the regressor
   to a step fault was about 1000 times its DC value, and the estimation loop was unstable.)

2. **Eq. 20 form** -- ``d_hat`` is split into the effectiveness and the additive fault of the
   regression ``d_i = (l_i - 1) u_i + f_ai`` (``u_i`` the healthy servo output) by a gradient
   law on the residual ``eps_i = d_hat_i - ((l_hat_i - 1) u_i + f_hat_i)``::

       f_hat_i <- f_hat_i + dt beta_i  (dz(eps_i) - sigma_f f_hat_i)
       l_hat_i <- l_hat_i + dt alpha_i (dz(eps_i) u_i / (u_ref^2 + u_i^2) - sigma_l (l_hat_i - 1))

   forward-Euler discretisation of the integrals of Eqs. 20-21.

Safeguards (each a deviation from the paper):

* **dead zone** ``dz``: soft threshold at ``deadzone`` times the standard deviation sensor noise
  alone gives ``d_hat`` (from the design); with noise present it creates no equilibrium bias
  (the soft threshold of a symmetric noise is odd in the residual), without noise the bias is
  at most the threshold;
* **sigma-modification (leakage)** toward the healthy values (``l = 1``, ``f = 0``): bounded
  estimates without persistent excitation, and the ``(l - 1) u + f`` ambiguity resolved toward
  "healthy" when ``u`` carries no information;
* **normalised gradient** for ``l``: divided by ``u_ref^2 + u_i^2``, so its speed does not grow
  with the command amplitude;
* **projection**: ``l_hat`` clipped to ``[0, 1]`` (Table 1), ``f_hat`` and ``d_hat`` to the
  surface stops.

The paper's initial values are ``l_hat(0) = 0`` and ``f_hat(0) = 0``; read with Eq. 14
(``L_bar = L - I``) the first is the fictitious-fault estimate, i.e. ``l_hat(0) = 1`` (healthy),
which is what is used here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gra_contract.config import setting, validate
from gra_design.linear import DesignError


class EstimationError(DesignError):
    """A fault-estimation parameter or input is invalid; the message names it."""


@dataclass(frozen=True)
class FaultEstimatorParams:
    """Rates and safeguards of the fault estimation laws (SI units).

    Each field's rule is in its :func:`~gra_contract.config.setting`, checked on construction
    (angles also take unit strings, ``'0.5deg'``).

    Parameters
    ----------
    alpha : float or 3 floats
        Adaptation rates of ``l_hat`` (1/s), >= 0 (0 freezes ``l_hat`` at 1).
    beta : float or 3 floats
        Adaptation rates of ``f_hat`` (1/s), >= 0.
    sigma_l, sigma_f : float
        Leakage coefficients (dimensionless), >= 0.
    deadzone : float
        Dead-zone width in noise standard deviations of ``d_hat``, >= 0.
    u_ref : float
        Normalising deflection of the ``l`` law (rad), > 0.
    f_max : float
        Bound of ``|f_hat|`` and ``|d_hat|`` (rad), > 0: the surface stops.
    """

    alpha: tuple[float, float, float] = setting((2.0, 2.0, 2.0), ge=0.0, broadcast=True)
    beta: tuple[float, float, float] = setting((6.0, 6.0, 6.0), ge=0.0, broadcast=True)
    sigma_l: float = setting(0.003, ge=0.0)
    sigma_f: float = setting(0.01, ge=0.0)
    deadzone: float = setting(1.0, ge=0.0)
    u_ref: float = setting(math.radians(0.5), dim="angle", gt=0.0)
    f_max: float = setting(math.radians(30.0), dim="angle", gt=0.0)

    def __post_init__(self) -> None:
        validate(self, error=EstimationError)


class FaultSplitter:
    """The Eq. 20 stage: ``(l_hat, f_hat)`` from ``d_hat`` (module docstring).

    Parameters
    ----------
    params : FaultEstimatorParams
    d_noise_std : ndarray, shape (3,)
        Standard deviation of ``d_hat`` due to sensor noise (rad); sets the dead zone.
    dt : float
        Step (s).
    """

    def __init__(self, params: FaultEstimatorParams, d_noise_std: np.ndarray, dt: float) -> None:
        self.params = params
        self.dt = float(dt)
        self.threshold = params.deadzone * np.asarray(d_noise_std, dtype=float)
        self._alpha = np.asarray(params.alpha)
        self._beta = np.asarray(params.beta)
        # Per surface, the constants of the laws as plain floats (the step works on three
        # values; gra_design.scalar keeps numpy's rounding and signed zeros).
        self._consts = list(zip(self.threshold.tolist(), (self.dt * self._alpha).tolist(),
                                (self.dt * self._beta).tolist(), strict=True))
        self._law = (params.u_ref**2, params.sigma_f, params.sigma_l, params.f_max)
        self.reset()

    def reset(self) -> None:
        """Back to healthy: ``l_hat = 1``, ``f_hat = 0``."""
        self._l = [1.0] * 3
        self._f = [0.0] * 3
        self._eps = [0.0] * 3

    @property
    def l_hat(self) -> np.ndarray:
        return np.array(self._l)

    @property
    def f_hat(self) -> np.ndarray:
        return np.array(self._f)

    @property
    def residual(self) -> np.ndarray:
        """The regression residual ``eps`` of the last update."""
        return np.array(self._eps)

    def estimates(self) -> tuple[list[float], list[float]]:
        """``(l_hat, f_hat)`` as plain floats (read, do not modify)."""
        return self._l, self._f

    def update(self, d_hat: np.ndarray, u_healthy: np.ndarray) -> None:
        """One step of the split laws with the current ``d_hat`` and healthy deflections."""
        self.update_floats(np.asarray(d_hat, dtype=float).tolist(),
                           np.asarray(u_healthy, dtype=float).tolist())

    def update_floats(self, d_hat: list[float], u_healthy: list[float]) -> None:
        """:meth:`update` on plain floats, three per argument (module docstring's laws)."""
        u_ref2, s_f, s_l, f_max = self._law
        eps_all, f_all, l_all = [], [], []
        for d, u, f, l_, (thr, dt_alpha, dt_beta) in zip(d_hat, u_healthy, self._f, self._l,
                                                        self._consts, strict=True):
            eps = d - ((l_ - 1.0) * u + f)
            # sign(eps) * positive_part(|eps| - thr) and the clips of gra_design.scalar,
            # written out (no calls): the same floats, signed zeros and NaN included.
            a = abs(eps) - thr
            a = a if (a > 0.0 or a != a) else 0.0
            dz = a if eps > 0.0 else (-a if eps < 0.0 else (0.0 * a if eps == 0.0 else eps))
            f_new = f + dt_beta * (dz - s_f * f)
            grad_l = dz * u / (u_ref2 + u * u)
            l_new = l_ + dt_alpha * (grad_l - s_l * (l_ - 1.0))
            eps_all.append(eps)
            f_all.append(-f_max if f_new < -f_max else (f_max if f_new > f_max else f_new))
            l_all.append(0.0 if l_new < 0.0 else (1.0 if l_new > 1.0 else l_new))
        self._eps, self._f, self._l = eps_all, f_all, l_all
