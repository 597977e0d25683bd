"""Linear-system design numerics shared by the observer and the controllers.

Small, well-tested building blocks: exact zero-order-hold discretisation, the discrete LQR
(the sampled form of the Riccati design of Eq. 4), discrete Lyapunov solves, spectral checks
and continuous-equivalent eigenvalues.  Everything is numpy/scipy only.

``scipy.linalg`` is imported where it is used: it takes about 0.2 s to import, which every
node process would pay at start-up, while with the design cache warm (:mod:`gra_design.cache`,
the exponential of :func:`zoh` included) a run never calls it.
"""

from __future__ import annotations

import math

import numpy as np


class DesignError(ValueError):
    """A design step failed or its inputs are unusable; the message names the quantity."""


def as_vector(name: str, value: object, size: int, *, finite: bool = True) -> np.ndarray:
    """Validate a 1-D float vector of length ``size``, finite unless ``finite=False``.

    Raises
    ------
    DesignError
        Naming ``name`` and the bad length or entry.
    """
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise DesignError(f"{name} is not numeric: {exc}") from None
    if arr.size != size:
        raise DesignError(f"{name} must have {size} entries, got {arr.size}")
    if finite and not np.all(np.isfinite(arr)):
        bad = int(np.argmin(np.isfinite(arr)))
        raise DesignError(f"{name} has a non-finite entry at index {bad}: {arr[bad]}")
    return arr


def all_finite(v: np.ndarray) -> bool:
    """False if the 1-D float array ``v`` holds a NaN or an inf -- or an entry beyond 1e154,
    whose square overflows.

    One dot product, the cheapest reduction: the per-step check of a vector, which a detailed
    check such as :func:`as_vector` then explains (or, for such a huge but finite entry,
    passes).
    """
    return math.isfinite(v.dot(v))


def check_dt(dt: object) -> float:
    """Return ``dt`` as a positive finite float or raise :class:`DesignError`."""
    try:
        value = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise DesignError(f"dt must be a positive number of seconds, got {dt!r}") from None
    if not np.isfinite(value) or value <= 0.0:
        raise DesignError(f"dt must be a positive finite step in seconds, got {value:g}")
    return value


def zoh(A: np.ndarray, inputs: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation ``(e^{A dt}, int_0^dt e^{A s} ds B)``.

    Uses the block-matrix exponential of ``[[A, B], [0, 0]] dt`` (Van Loan), computed once per
    content of ``(A, inputs, dt)`` and kept in the design cache (bit-identical when read back).
    """
    from gra_design.cache import cached

    def compute() -> tuple[np.ndarray, np.ndarray]:
        from scipy.linalg import expm

        n, m = A.shape[0], inputs.shape[1]
        M = np.zeros((n + m, n + m))
        M[:n, :n] = A
        M[:n, n:] = inputs
        E = expm(M * dt)
        return E[:n, :n], E[:n, n:]

    value, _, _ = cached("zoh", (np.asarray(A, dtype=float), np.asarray(inputs, dtype=float),
                                 float(dt)), compute, list, tuple)
    return value


def dlqr(
    Phi: np.ndarray, Gam: np.ndarray, Q: np.ndarray, R: np.ndarray,
    N: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR: gain ``G`` of ``u = G x`` minimising ``sum x'Qx + 2x'Nu + u'Ru``; and P.

    ``G = -(R + Gam' P Gam)^-1 (Gam' P Phi + N')``: the sampled-data counterpart of the
    paper's ``[G_x, G_c] = -R^-1 B_a' P`` (Eq. 4), exact for the loop as it runs at a fixed
    step.

    Raises
    ------
    DesignError
        If the Riccati equation has no stabilising solution (the message gives scipy's reason)
        or the closed loop is not Schur stable.
    """
    from scipy.linalg import solve_discrete_are

    N = np.zeros((Phi.shape[0], Gam.shape[1])) if N is None else N
    try:
        P = solve_discrete_are(Phi, Gam, Q, R, s=N)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"discrete Riccati equation failed: {exc}") from None
    P = 0.5 * (P + P.T)
    G = -np.linalg.solve(R + Gam.T @ P @ Gam, Gam.T @ P @ Phi + N.T)
    rho = spectral_radius(Phi + Gam @ G)
    if not rho < 1.0:
        raise DesignError(f"LQR closed loop is not Schur stable (spectral radius {rho:.6f})")
    return G, P


def dlyap(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Solution P of the discrete Lyapunov equation ``A' P A - P + Q = 0`` (symmetrised)."""
    from scipy.linalg import solve_discrete_lyapunov

    P = solve_discrete_lyapunov(A.T, Q)
    return 0.5 * (P + P.T)


def spectral_radius(A: np.ndarray) -> float:
    """Largest eigenvalue modulus of ``A``."""
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def continuous_equivalent(eigs: np.ndarray, dt: float) -> np.ndarray:
    """Continuous-time equivalents ``ln(lambda) / dt`` of discrete eigenvalues.

    A zero eigenvalue (a dead-beat direction) maps to ``-inf``.
    """
    eigs = np.asarray(eigs, dtype=complex)
    out = np.full(eigs.shape, -np.inf + 0j)
    nz = np.abs(eigs) > 0.0
    out[nz] = np.log(eigs[nz]) / dt
    return out


def decay_margin(eigs: np.ndarray, dt: float) -> float:
    """Smallest decay rate ``-max Re(ln(lambda)/dt)`` (rad/s) of discrete eigenvalues."""
    return float(-np.max(continuous_equivalent(eigs, dt).real))


def weighted_pinv(D: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Left inverse ``(D' W D)^-1 D' W`` of a full-column-rank ``D`` in the metric ``W``.

    Raises
    ------
    DesignError
        If ``D' W D`` is singular (``D`` has no full column rank in that metric).
    """
    M = D.T @ W @ D
    if np.linalg.matrix_rank(M) < M.shape[0]:
        raise DesignError(f"D' W D is singular (rank {np.linalg.matrix_rank(M)} < {M.shape[0]})")
    return np.linalg.solve(M, D.T @ W)


def complement_rows(D: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Rows ``T`` with ``T D = 0`` spanning the W-orthogonal complement of ``range(D)``.

    ``T`` has ``p - rank(D)`` rows and is orthonormal in the metric ``W^-1``, so for white
    noise of covariance ``W^-1`` the transformed noise stays white with unit covariance.
    """
    p = D.shape[0]
    L = np.linalg.cholesky(W)  # W = L L'
    Dt = L.T @ D  # whitened direction
    U, s, _ = np.linalg.svd(Dt, full_matrices=True)
    r = int(np.sum(s > 1e-12 * max(1.0, s.max(initial=0.0))))
    return U[:, r:].T @ L.T if r < p else np.zeros((0, p))
