"""Numerical helpers of the fault diagnosis (:mod:`gra_observer.diagnosis`): small least
squares, the single-tone energy of a window as a function of frequency, and a batched
golden-section search of it (the refinement of the periodogram peak in the single-tone
maximum-likelihood frequency estimate, Rife and Boorstyn, *IEEE Trans. Inf. Theory* 20(5),
1974).  Plain numpy; no state."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["_ToneEnergy", "_golden", "_lstsq"]


def _lstsq(R: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """Least squares through the normal equations (two or four columns): coefficients and the
    residual sum of squares."""
    G = R.T @ R
    b = R.T @ y
    try:
        c = np.linalg.solve(G, b)
    except np.linalg.LinAlgError:
        c = np.linalg.lstsq(R, y, rcond=None)[0]
    return c, float(y @ y - b @ c)


class _ToneEnergy:
    """Minus the energy of signals ``sigs[k]`` (channels, W) explained by ``[1, cos, sin]`` at
    ``f[k]`` (summed over the channels), for the golden-section search.

    The constant's share, ``(sum x)^2 / W``, does not depend on ``f`` and is left out; what
    remains is the de-meaned signal's projection ``P = x . exp(j w t)`` on the de-meaned
    ``cos`` and ``sin``.  With ``S1``, ``S2`` the window sums of ``exp(j w t)`` and
    ``exp(2 j w t)``, their 2 x 2 Gram matrix is ``a I + [[Re b, Im b], [Im b, -Re b]]`` with
    ``a = (W - |S1|^2 / W) / 2`` and ``b = (S2 - S1^2 / W) / 2``, whose inverse gives the
    energy ``(a |P|^2 - Re(conj(b) P^2)) / (a^2 - |b|^2)`` per channel."""

    def __init__(self, t: np.ndarray, sigs: np.ndarray) -> None:
        self.jtau = 2j * math.pi * (t - t[0])
        self.n = float(t.size)
        # (K, channel + 1, W): the de-meaned signals and a row of ones, whose projection is S1
        self.x = np.concatenate([sigs - sigs.mean(axis=2, keepdims=True),
                                 np.ones((sigs.shape[0], 1, t.size))], axis=1)

    def __call__(self, f: list[float]) -> list[float]:
        # numpy for the window sums, plain complex arithmetic for the few per-signal terms
        n = self.n
        e = np.exp(np.multiply.outer(f, self.jtau))  # (K, W)
        s2s = np.einsum("kw,kw->k", e, e).tolist()
        out = []
        for s2, proj in zip(s2s, (self.x @ e[:, :, None]).tolist(), strict=True):
            s1 = proj[-1][0]
            a = 0.5 * (n - (s1.real * s1.real + s1.imag * s1.imag) / n)
            b = 0.5 * (s2 - s1 * s1 / n)
            quad = 0.0
            for (p,) in proj[:-1]:
                quad += a * (p.real * p.real + p.imag * p.imag) - (b.conjugate() * p * p).real
            out.append(-quad / (a * a - (b.real * b.real + b.imag * b.imag)))
        return out


def _golden(fun, lo: np.ndarray, hi: np.ndarray, iters: int = 9) -> list[float]:
    """Minimisers of unimodal functions on ``[lo, hi]`` by golden-section search, several
    problems at once: ``fun`` maps a list of abscissae (one per problem) to the list of
    their values, so that each step costs one batched evaluation."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = [float(x) for x in lo], [float(x) for x in hi]
    c = [bk - g * (bk - ak) for ak, bk in zip(a, b, strict=True)]
    d = [ak + g * (bk - ak) for ak, bk in zip(a, b, strict=True)]
    fc, fd = fun(c), fun(d)
    for _ in range(iters):
        left = [x < y for x, y in zip(fc, fd, strict=True)]
        for k, lk in enumerate(left):
            if lk:  # the minimum is in [a, d]
                b[k], d[k], fd[k] = d[k], c[k], fc[k]
                c[k] = b[k] - g * (b[k] - a[k])
            else:
                a[k], c[k], fc[k] = c[k], d[k], fd[k]
                d[k] = a[k] + g * (b[k] - a[k])
        new = fun([ck if lk else dk for ck, dk, lk in zip(c, d, left, strict=True)])
        for k, (lk, v) in enumerate(zip(left, new, strict=True)):
            if lk:
                fc[k] = v
            else:
                fd[k] = v
    return [0.5 * (ak + bk) for ak, bk in zip(a, b, strict=True)]
