"""Float arithmetic with numpy's exact semantics, for the three-surface parts of a step.

On three values a numpy call costs about 1 us, Python float arithmetic a few tens of ns; the
per-step code (servo replicas, fault estimators, the surface actuators) therefore works on
plain floats.  Where they replace numpy expressions elementwise the results stay those of
numpy to the last bit, signed zeros and NaN included, so the comparisons below reproduce numpy's
own rules (``np.clip``, ``np.maximum(x, 0.0)``, ``np.sign``) rather than Python's ``min`` and
``max``, which break ties between ``-0.0`` and ``0.0`` the other way.  :func:`solve_spd3` is a
3x3 solve of its own (Cholesky, as accurate as LAPACK's, not bit for bit the same).
"""

from __future__ import annotations

import math


def clip(x: float, lo: float, hi: float) -> float:
    """``float(np.clip(x, lo, hi))``: NaN propagates, ties keep ``x``."""
    if x != x:
        return x
    if lo != lo:
        return lo
    if hi != hi:
        return hi
    x = x if x >= lo else lo
    return x if x <= hi else hi


def positive_part(x: float) -> float:
    """``float(np.maximum(x, 0.0))``: NaN propagates, ``-0.0`` gives ``0.0``."""
    return x if (x > 0.0 or x != x) else 0.0


def sign(x: float) -> float:
    """``float(np.sign(x))``: 1, -1, ``0.0`` for either zero, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0 if x == 0.0 else x



def solve_spd3(a00: float, a01: float, a02: float, a11: float, a12: float, a22: float,
               b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """``x`` with ``A x = b`` for a symmetric positive definite 3x3 ``A`` (its upper triangle
    given), by Cholesky factorisation and two substitutions.

    Raises
    ------
    ValueError
        If ``A`` is not positive definite (``math.sqrt`` of a non-positive pivot) -- a NaN
        entry gives NaN instead.
    """
    c00 = math.sqrt(a00)
    c10, c20 = a01 / c00, a02 / c00
    c11 = math.sqrt(a11 - c10 * c10)
    c21 = (a12 - c20 * c10) / c11
    c22 = math.sqrt(a22 - c20 * c20 - c21 * c21)
    y0 = b0 / c00
    y1 = (b1 - c10 * y0) / c11
    y2 = (b2 - c20 * y0 - c21 * y1) / c22
    x2 = y2 / c22
    x1 = (y1 - c21 * x2) / c11
    return (y0 - c10 * x1 - c20 * x2) / c00, x1, x2
