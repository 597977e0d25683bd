"""Least-squares fits of the fault hypotheses on a window, each from a change time on.

A hypothesis of :mod:`gra_observer.diagnosis` holds from a change time inside the window on,
and the window before it follows the healthy model (``d = 0``): the generalised likelihood
ratio with the change time as one more unknown, maximised over it (Willsky and Jones, *IEEE
TAC* 21(1), 1976; Basseville and Nikiforov, *Detection of Abrupt Changes*, 1993, Sec. 2.2).
The change times searched are every evaluation step of the window with at least a minimum
span after it.  Every sum a fit needs is a sum from a change time to the window's end, so
that the fits at all change times come from one reversed cumulative sum per quantity.

The signals are in noise units (``d_hat / sigma``): ``ys`` the window's ``d_hat`` (W,
channel), ``ps[:, :, i]`` surface ``i``'s filtered healthy deflection ``u_h`` (W, channel,
surface), ``zs = ys + ps`` the window with each surface's ``u_h`` added back (the target of
the lock and of the solid OFC, whose ``d`` holds ``-u_h``).
"""

from __future__ import annotations

import math

import numpy as np


def tail(x: np.ndarray, ks: np.ndarray) -> np.ndarray:
    """Sums of ``x`` along its first axis from each index in ``ks`` to the end."""
    return np.cumsum(x[::-1], axis=0)[::-1][ks]


def change_times(window: int, every: int, min_span: int) -> np.ndarray:
    """Indices of the change times searched in a window of ``window`` samples: every
    ``every`` samples from its start, with at least ``min_span`` samples after the last.

    Raises
    ------
    ValueError
        If ``window`` or ``every`` is not positive, or ``min_span`` is negative.
    """
    if window < 1 or every < 1 or min_span < 0:
        raise ValueError(f"window ({window}) and every ({every}) must be positive and "
                         f"min_span ({min_span}) not negative")
    return np.arange(0, max(window - min_span, 0) + 1, every)


class ChangeFits:
    """The fits of one window shape: ``W`` samples, change times ``ks``
    (:func:`change_times`), ``nu`` surfaces, noise deviations ``sigma`` of ``d_hat``
    (rad), and ``noise_dof`` correlated samples counting as one (the likelihood's
    divisor)."""

    def __init__(self, W: int, ks: np.ndarray, sigma: np.ndarray, noise_dof: float) -> None:
        self.W, self.ks = int(W), np.asarray(ks, dtype=int)
        self.sigma = np.asarray(sigma, dtype=float)
        self.nu = self.sigma.size
        self.noise_dof = float(noise_dof)
        if self.ks.size == 0 or self.ks[0] != 0 or self.ks[-1] >= self.W:
            raise ValueError(f"change times {self.ks.tolist()} must start at 0 and lie "
                             f"inside a window of {self.W} samples")

    def energies(self, ys: np.ndarray, zs: np.ndarray) -> np.ndarray:
        """Sum of squares of each kind's target with its change time at ``ks[k]``, surface
        ``i``, (K, nu, 2): ``d_hat`` (0: the liquid OFC's and the LOE's), and (1: the solid
        OFC's and the lock's) ``d_hat`` before the change time, ``zs[:, :, i]`` after it."""
        y2 = np.sum(ys * ys, axis=1)
        out = np.empty((self.ks.size, self.nu, 2))
        out[:, :, 0] = np.sum(y2)
        out[:, :, 1] = (np.cumsum(y2) - y2)[self.ks, None] + tail(
            np.einsum("tji,tji->ti", zs, zs), self.ks)
        return out

    def loe(self, ys: np.ndarray, ps: np.ndarray, energy: float, late: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each surface's LOE, ``d = a u_h`` from a change time on (Table 1 with ``a = l -
        1``), at its best change time: ``a`` (clipped to [-1, 0]), the regressor's energy
        over the fitted span, the residual sum of squares, and the change time's index in
        ``ks``.  ``energy`` is ``d_hat``'s sum of squares, ``late`` (K, nu) the score added
        for each change time (its parameter's penalty).  The filtered regressor after the
        change time is the one since the window's start (the ``d -> d_hat`` map's short
        transient at the change is left in the residual)."""
        ks = self.ks
        s_yp = tail(np.einsum("tj,tji->ti", ys, ps), ks)  # (change time, surface)
        s_pp = tail(np.einsum("tji,tji->ti", ps, ps), ks)
        a = np.clip(s_yp / np.where(s_pp > 0.0, s_pp, 1.0), -1.0, 0.0)
        rss = energy - 2.0 * a * s_yp + a * a * s_pp
        best, cols = self._best(rss, late), np.arange(self.nu)
        return a[best, cols], s_pp[best, cols], rss[best, cols], best

    def lock(self, zs: np.ndarray, energy: np.ndarray, late: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each surface's lock, ``d = p - u_h`` from a change time on (Table 1), at its best
        change time: the mean of the surface's own channel of ``zs`` over the span (noise
        units), the residual sum of squares, and the change time's index in ``ks``;
        ``energy`` from :meth:`energies`, ``late`` as for :meth:`loe`."""
        n = (self.W - self.ks)[:, None]
        p = tail(np.diagonal(zs, axis1=1, axis2=2), self.ks) / n
        rss = energy[:, :, 1] - n * p * p
        best, cols = self._best(rss, late), np.arange(self.nu)
        return p[best, cols], rss[best, cols], best

    def _best(self, rss: np.ndarray, late: np.ndarray) -> np.ndarray:
        """Each surface's change time (index in ``ks``) of least score, residual over twice
        ``noise_dof`` plus ``late`` (K, nu)."""
        return np.argmin(rss / (2.0 * self.noise_dof) + late, axis=0)

    def tones(self, t: np.ndarray, ys: np.ndarray, zs: np.ndarray, energy: np.ndarray,
              tones: list[tuple[float, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """Least-squares ``alpha`` and residual sum of squares of ``d_i = Re(alpha exp(j w
        t))`` from change time ``ks[k]`` on for each tone ``m`` (its frequency and the ``d
        -> d_hat`` response ``T`` there, channel x surface), change time ``k``, surface ``i``
        and kind ``v`` (0: liquid, target ``ys``; 1: solid, target ``zs[:, :, i]`` after the
        change time and ``ys`` before it; ``energy`` from :meth:`energies`), shapes (tones,
        K, nu, 2).

        The regressors of :meth:`regressors` are ``x = exp(j w t) c_j`` with ``c = T[:, i] /
        sigma``; since ``|exp(j w t)| = 1`` their normal equations need only the projections
        on ``exp(j w t)`` over the ``n`` samples from the change time on: ``Re x . Re x = (n
        |c|^2 + Re(S c.c)) / 2``, ``Im x . Im x = (n |c|^2 - Re(S c.c)) / 2``, ``Re x . Im x
        = Im(S c.c) / 2`` with ``S = sum exp(2 j w t)``, and ``y . x = c . (y projected)``:
        the same least squares without forming the (W nu) x 2 regressor matrix."""
        nu, ks = self.nu, self.ks
        K = ks.size
        alphas = np.zeros((len(tones), K, nu, 2), dtype=complex)
        rss = np.zeros((len(tones), K, nu, 2))
        if not tones:
            return alphas, rss
        n = (self.W - ks).astype(float)[:, None]
        ys, zs = ys.astype(complex), zs.astype(complex)  # once, not at every product below
        for m, (f, T) in enumerate(tones):
            e = np.exp(1j * 2.0 * math.pi * f * t)
            c = T / self.sigma[:, None]  # [channel, surface]
            proj = np.stack([tail(e[:, None] * ys, ks) @ c, np.einsum(
                "kji,ji->ki", tail(e[:, None, None] * zs, ks), c)], axis=2)  # (K, surf, kind)
            q = tail(e * e, ks)[:, None] * np.sum(c * c, axis=0)  # (K, surface)
            cc = n * np.sum(np.abs(c) ** 2, axis=0)
            G = np.empty((K, nu, 2, 2))
            G[..., 0, 0], G[..., 1, 1] = 0.5 * (cc + q.real), 0.5 * (cc - q.real)
            G[..., 0, 1] = G[..., 1, 0] = -0.5 * q.imag
            b = np.stack([proj.real, -proj.imag], axis=2)  # (K, surface, 2 coefs, kind)
            try:
                coef = np.linalg.solve(G, b)
            except np.linalg.LinAlgError:  # a column of T vanishing: least norm
                coef = np.linalg.pinv(G) @ b
            alphas[m] = coef[:, :, 0] + 1j * coef[:, :, 1]
            rss[m] = energy - np.sum(b * coef, axis=2)
        return alphas, rss

    def regressors(self, t: np.ndarray, Ti: np.ndarray, f: float) -> np.ndarray:
        """Columns of ``d_hat / sigma`` (flattened, channel fastest) for ``d_i = Re(alpha
        exp(j w t))``, ``Ti`` the response of surface ``i`` at ``f``: the real and imaginary
        parts of ``alpha``."""
        e = np.exp(1j * 2.0 * math.pi * f * t)[:, None] * (Ti / self.sigma)[None, :]
        return np.column_stack([e.real.ravel(), -e.imag.ravel()])
