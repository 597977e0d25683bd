"""The per-step arithmetic of the FTC law: the adaptive gains of Eqs. 22-25 and the allocation.

The four gains act on four regressors, and Eqs. 22-25 all have the form
``G <- G(0) + keep (G - G(0)) + rho (a r)'`` with the same ``rho`` and ``keep = 1 - dt sigma``.
:class:`AdaptiveGains` therefore keeps them side by side in one matrix over one stacked
regressor::

    W = [G_e | G_m | G_f - G_f(0) | G_d]      z = [e; x_m; f_m; 1]
    u_nom = W z                                                     (Eq. 17)
    D = W - W(0)  <-  keep D + rho (a * [P e; P x_m; f_m; 1])'       (Eqs. 22-25)

with ``a`` per block ``dt gamma / normalisation`` (``dt gamma_d`` for ``G_d``): one matrix-vector
product for the law and one rank-one update for all four gains, instead of some thirty small
numpy calls.  ``P e`` and ``P x_m`` come from one product of
``[e, x_m]`` with the symmetric ``P``.  Everything goes into preallocated buffers.

It also watches the laws: an update whose norm is not finite (a NaN or an inf anywhere in it,
e.g. from a huge regressor) is the one way a gain can leave its projection set -- the
projection maps every finite update into its ball -- and :meth:`AdaptiveGains.adapt` then
reports it instead of applying it, so the controller can fall back to the initial gains of
Theorem 2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gra_design.scalar import solve_spd3

#: The four gains, in their order in ``W``.
GAINS: tuple[str, ...] = ("G_e", "G_m", "G_f", "G_d")


class AdaptiveGains:
    """``G_e, G_m, G_f, G_d`` of Eqs. 22-25 over a fixed FTC design, updated in place.

    Parameters
    ----------
    designed : gra_controller.adaptive.FTCDesign
        The design: initial gains, ``P_mp``, ``rho_map``, the allocation metric, the rates.

    Attributes
    ----------
    z : ndarray
        The stacked regressor ``[e; x_m; f_m; 1]``: the controller writes ``e``, ``x_m`` and
        ``f_m`` into :attr:`e`, :attr:`x_m`, :attr:`f_m` (views of it) before each step.
    """

    def __init__(self, designed: Any) -> None:
        d = designed
        p = d.params
        n_u, n_p = d.G_e0.shape
        self._d = d
        self.n_p = n_p
        width = 2 * n_p + n_u + 1
        # Column blocks of W: G_e, G_m, G_f - G_f(0), G_d.
        self._blocks = (slice(0, n_p), slice(n_p, 2 * n_p), slice(2 * n_p, 2 * n_p + n_u),
                        slice(width - 1, width))
        self._starts = np.array([b.start for b in self._blocks])
        # Column-major, so each column block is one contiguous run of memory: its Frobenius
        # norm is one reduction over a slice of the flat array.
        self._W0 = np.zeros((n_u, width), order="F")
        self._W0[:, self._blocks[0]] = d.G_e0
        self._W0[:, self._blocks[1]] = d.G_m0
        self.W = self._W0.copy(order="F")
        self._D = np.zeros((n_u, width), order="F")
        self._D_next = np.empty((n_u, width), order="F")
        self._outer = np.empty((n_u, width), order="F")
        self._outer_T = self._outer.T  # C-ordered
        self._scale = np.empty((2, 1))
        self._sq = np.empty(n_u * width)
        self._flat_starts = n_u * self._starts
        self._flat_blocks = [slice(n_u * b.start, n_u * b.stop) for b in self._blocks]
        self.z = np.zeros(width)
        self.z[-1] = 1.0
        self.e, self.x_m, self.f_m = (self.z[self._blocks[i]] for i in range(3))
        self._ex = self.z[: 2 * n_p].reshape(2, n_p)  # [e; x_m] as rows
        self._reg = np.empty(width)  # a * [P e; P x_m; f_m; 1]
        self._P_ex = self._reg[: 2 * n_p].reshape(2, n_p)
        # Views made once: a view costs about as much as the small product it feeds.
        self._Pe, self._Px = self._P_ex
        self._reg_f, self._reg_col = self._reg[self._blocks[2]], self._reg[:, None]
        self.rho = np.zeros(n_u)
        self._rho = np.empty(n_u)
        self._rho_row = self._rho[None, :]
        self._u_nom = np.empty(n_u)
        # The two buffers of D, each with its flat (column-major) view for the block norms.
        self._flats = {id(D): D.ravel(order="F") for D in (self._D, self._D_next)}
        if n_u != 3:
            raise ValueError(f"the FTC law is written for the contract's three surfaces, got "
                             f"{n_u} inputs")
        N = d.N_alloc.tolist()  # symmetric: its upper triangle
        self._N6 = (N[0][0], N[0][1], N[0][2], N[1][1], N[1][2], N[2][2])
        dt = d.dt
        self._keep = 1.0 - dt * p.sigma
        self._rates = (dt * p.gamma_e, dt * p.gamma_m, dt * p.gamma_f, dt * p.gamma_d)
        self._reg[-1] = self._rates[3]  # the constant regressor of G_d, never overwritten
        self._ridge = (p.alloc_eps, p.trust_gain, p.trust_f0, p.trust_f1)
        self._radius = (p.radius * float(np.linalg.norm(d.G_e0)),
                        p.radius * float(np.linalg.norm(d.G_m0)), 1.0, p.u_max)

    # -- the gains ------------------------------------------------------------------------------
    @property
    def G_e(self) -> np.ndarray:
        return self.W[:, self._blocks[0]]

    @property
    def G_m(self) -> np.ndarray:
        return self.W[:, self._blocks[1]]

    @property
    def G_f(self) -> np.ndarray:
        return self._d.G_f0 + self.W[:, self._blocks[2]]

    @property
    def G_d(self) -> np.ndarray:
        return self.W[:, -1]

    def norms(self) -> dict[str, float]:
        """Frobenius norms of the gains and of their departures from the initial values."""
        d = self._d
        G_e, G_m, G_f, G_d = self.G_e, self.G_m, self.G_f, self.G_d
        return {
            "G_e": float(np.linalg.norm(G_e)), "G_m": float(np.linalg.norm(G_m)),
            "G_f": float(np.linalg.norm(G_f)), "G_d": float(np.linalg.norm(G_d)),
            "dG_e": float(np.linalg.norm(G_e - d.G_e0)),
            "dG_m": float(np.linalg.norm(G_m - d.G_m0)),
            "dG_f": float(np.linalg.norm(G_f - d.G_f0)),
        }

    def reset(self) -> None:
        """Back to the initial gains of Theorem 2 (``G_d = 0``)."""
        self.W[:] = self._W0
        self._D[:] = 0.0
        self.rho[:] = 0.0

    # -- per step -------------------------------------------------------------------------------
    def command(self) -> np.ndarray:
        """``u_nom = G_e e + G_m x_m + (G_f - G_f(0)) f_m + G_d`` (Eq. 17) from :attr:`z`, into a
        buffer that the next call overwrites."""
        np.dot(self.W, self.z, out=self._u_nom)
        return self._u_nom

    def allocate(self, l_hat: list[float], v: list[float],
                 fa_hat: list[float]) -> tuple[float, float, float]:
        """``solve(L N L + diag(ridge), L N v)`` with ``L = diag(l_hat)`` (the module docstring
        of :mod:`gra_controller.adaptive`).

        Three unknowns, so written out on floats: the matrix is symmetric positive definite
        (``N`` is, and the ridge keeps a dead surface's row), solved by Cholesky.  The ridge
        ``lambda_i = N_ii (eps (1 - l_i)^2 + g_t ((|f_i| - f_0)_+ / f_1)^2)`` is unrolled per
        surface (no generator, no calls: a few hundred ns).
        """
        n00, n01, n02, n11, n12, n22 = self._N6
        eps, gain, f0, f1 = self._ridge
        l0, l1, l2 = l_hat
        v0, v1, v2 = v
        a0, a1, a2 = (abs(fa_hat[0]) - f0, abs(fa_hat[1]) - f0, abs(fa_hat[2]) - f0)
        # (x)_+ as numpy's maximum(x, 0): NaN kept, -0.0 made 0.0 (gra_design.scalar)
        x0 = (a0 if (a0 > 0.0 or a0 != a0) else 0.0) / f1
        x1 = (a1 if (a1 > 0.0 or a1 != a1) else 0.0) / f1
        x2 = (a2 if (a2 > 0.0 or a2 != a2) else 0.0) / f1
        return solve_spd3(
            l0 * n00 * l0 + n00 * (eps * (1.0 - l0) * (1.0 - l0) + gain * x0 * x0),
            l0 * n01 * l1, l0 * n02 * l2,
            l1 * n11 * l1 + n11 * (eps * (1.0 - l1) * (1.0 - l1) + gain * x1 * x1),
            l1 * n12 * l2,
            l2 * n22 * l2 + n22 * (eps * (1.0 - l2) * (1.0 - l2) + gain * x2 * x2),
            l0 * (n00 * v0 + n01 * v1 + n02 * v2), l1 * (n01 * v0 + n11 * v1 + n12 * v2),
            l2 * (n02 * v0 + n12 * v1 + n22 * v2))

    def adapt(self) -> str | None:
        """One step of Eqs. 22-25 (forward Euler, dead zone, leakage, projection) on :attr:`z`.

        Returns ``None``, or -- leaving the gains as they were -- the reason the update was
        refused: the gain whose update is not finite.
        """
        d = self._d
        rho = self.rho
        np.dot(d.rho_map, self.e, out=rho)
        mag = math.sqrt(rho.dot(rho))
        dz = d.params.deadzone
        # [P e; P x_m] in one product (P is symmetric), then the normalisations of Eqs. 22-23.
        np.dot(self._ex, d.P_mp, out=self._P_ex)
        c_e, c_m, c_f, _ = self._rates
        f_m, P_ex, scale = self.f_m, self._P_ex, self._scale
        scale[0, 0] = c_e / (d.phi_ref2 + self.e.dot(self._Pe))
        scale[1, 0] = c_m / (d.phi_ref2 + self.x_m.dot(self._Px))
        np.multiply(P_ex, scale, out=P_ex)  # both rows, each by its own factor
        np.multiply(f_m, c_f / (d.f_ref2 + f_m.dot(f_m)), out=self._reg_f)
        np.multiply(rho, 0.0 if mag <= dz else 1.0 - dz / mag, out=self._rho)
        D_new = self._D_next
        # rho (a r)' as a product of inner dimension 1 into the transposed (C-ordered) view:
        # each entry is the one rounded product, as numpy's broadcast multiply gives, at a third
        # of its cost on this column-major layout (a zero may come out with the other sign,
        # which leaves D + outer unchanged: D never holds -0.0).
        np.dot(self._reg_col, self._rho_row, out=self._outer_T)
        np.multiply(self._D, self._keep, out=D_new)
        D_new += self._outer
        flat = self._flats[id(D_new)]
        np.multiply(flat, flat, out=self._sq)
        sums = np.add.reduceat(self._sq, self._flat_starts).tolist()
        for b, (name, radius) in enumerate(zip(GAINS, self._radius, strict=True)):
            norm = math.sqrt(sums[b])  # correctly rounded, as numpy's
            if not norm <= radius:
                if not math.isfinite(norm):
                    return f"adaptive gain {name} diverged (its update is not finite)"
                # projection onto the ball around G(0): the block is a run of the flat view
                flat[self._flat_blocks[b]] *= radius / norm
        self._D, self._D_next = D_new, self._D
        np.add(self._W0, D_new, out=self.W)
        return None
