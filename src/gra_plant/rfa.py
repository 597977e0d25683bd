"""Roger rational-function approximation of tabulated generalised aerodynamic forces.

The tabulated ``Q(ik)`` (per dynamic pressure) is fitted, column by column, by Roger's form
with one aerodynamic lag (the paper, Section 2.1: "only one lag term")::

    Q(ik) ~ A0 + A1 (ik) + A2 (ik)^2 + A3 ik / (ik + b)

by linear least squares on real and imaginary parts, with ``A0 = Q(0)`` imposed so that the
steady (trim, static-aeroelastic) forces are exact.  Each reduced frequency is weighted by the
inverse magnitude of the column there (uniform *relative* accuracy): unweighted, the large
high-k apparent-mass terms dominate and the low-k (flight-dynamics) behaviour of the lag would
differ from column to column.  The reported error is the weighted relative RMS error
``sqrt(mean_k |Q_fit - Q|^2 / |Q|^2)`` (norms over the rows of a column).  Per column one may
drop ``A1`` and ``A2``: the builder does so for the control-surface and gust columns (their
apparent-mass terms would need input derivatives) and drops ``A2`` on the plunge-rate column.

:func:`fit_roger_lags` is the same fit with several lag roots
(``... + sum_l E_l ik / (ik + b_l)``, the Nastran/DLM builder's four); :func:`fit_roger` is its
one-lag case, with the same arithmetic.

In the time domain the lag term is ``A3 (xi - lambda)`` with
``lambda' = (b V / b_ref)(xi - lambda)`` driven by the coordinate itself, never by its
derivative.

Interpretation of the paper's lag "value 8" (``lag_reduced``): read as a dimensional root of
8 rad/s it is ``b = 8 b_ref / V = 0.059`` at the design point (``b_ref = MAC / 2``), close to the
slow root 0.0455 of R.T. Jones' approximation of C(k); read as a reduced root ``b = 8`` it lies
far above the fitted range of k and leaves the lag almost unused.  :func:`compare_lags` measures
both (see the builder's ``meta['rfa']``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class RfaError(ValueError):
    """Invalid RFA data or arguments; the message names the problem."""


@dataclass(frozen=True)
class RogerFit:
    """Fitted Roger coefficients (real, shape (n_rows, n_cols) each) and fit errors."""

    A0: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    A3: np.ndarray
    lag: float                   # reduced lag root b
    column_error: np.ndarray     # weighted relative RMS error per column
    error: float                 # RMS over the columns of column_error

    def evaluate(self, k: np.ndarray) -> np.ndarray:
        """The fitted ``Q(ik)`` at reduced frequencies ``k`` (n_k, n_rows, n_cols)."""
        p = 1j * np.asarray(k, dtype=float)[:, None, None]
        return self.A0 + self.A1 * p + self.A2 * p**2 + self.A3 * p / (p + self.lag)


def reduced_lag(value: float, kind: str, V: float, b_ref: float) -> float:
    """Reduced lag root from the config: ``dimensional`` (rad/s) or ``reduced``."""
    if not (np.isfinite(value) and value > 0):
        raise RfaError(f"lag must be a positive finite number, got {value!r}")
    if kind == "dimensional":
        return float(value) * b_ref / V
    if kind == "reduced":
        return float(value)
    raise RfaError(f"lag kind must be 'dimensional' or 'reduced', got {kind!r}")


def fit_roger(k: np.ndarray, Q: np.ndarray, lag: float, use_a1: np.ndarray,
              use_a2: np.ndarray) -> RogerFit:
    """Least-squares Roger fit with ``A0 = Q(0)`` and one lag.

    Parameters
    ----------
    k : ndarray (n_k,)
        Reduced frequencies, strictly increasing, ``k[0] == 0``.
    Q : ndarray (n_k, n_rows, n_cols), complex
        Tabulated forces.
    lag : float
        Reduced lag root ``b > 0``.
    use_a1, use_a2 : ndarray of bool (n_cols,)
        Which columns keep the ``(ik)`` and ``(ik)^2`` terms.
    """
    fit = fit_roger_lags(k, Q, (lag,), use_a1, use_a2)
    return RogerFit(fit.A0, fit.A1, fit.A2, fit.lag_terms[0], float(lag), fit.column_error,
                    fit.error)


@dataclass(frozen=True)
class RogerFitLags:
    """Roger coefficients with several lags: ``A0 + A1 p + A2 p^2 + sum_l E_l p/(p + b_l)``."""

    A0: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    lag_terms: np.ndarray        # (n_lags, n_rows, n_cols)
    lags: tuple[float, ...]      # reduced lag roots b_l
    column_error: np.ndarray
    error: float

    def evaluate(self, k: np.ndarray) -> np.ndarray:
        """The fitted ``Q(ik)`` at reduced frequencies ``k`` (n_k, n_rows, n_cols)."""
        p = 1j * np.asarray(k, dtype=float)[:, None, None]
        out = self.A0 + self.A1 * p + self.A2 * p**2
        for b, E in zip(self.lags, self.lag_terms, strict=True):
            out = out + E * p / (p + b)
        return out


def fit_roger_lags(k: np.ndarray, Q: np.ndarray, lags: tuple[float, ...],
                   use_a1: np.ndarray, use_a2: np.ndarray) -> RogerFitLags:
    """Least-squares Roger fit with ``A0 = Q(0)`` and the lag roots ``lags`` (module docstring).

    Raises
    ------
    RfaError
        Naming the bad ``k``, ``Q`` shape or lag root.
    """
    k = np.asarray(k, dtype=float)
    Q = np.asarray(Q)
    if k.ndim != 1 or k.size < 3 or k[0] != 0.0 or np.any(np.diff(k) <= 0):
        raise RfaError(f"k must be increasing, start at 0 and have >= 3 values, got {k}")
    if Q.ndim != 3 or Q.shape[0] != k.size:
        raise RfaError(f"Q must have shape (n_k={k.size}, rows, cols), got {Q.shape}")
    if not lags:
        raise RfaError("need at least one lag root")
    for lag in lags:
        if not (np.isfinite(lag) and lag > 0):
            raise RfaError(f"lag must be positive, got {lag!r}")
    n_rows, n_cols = Q.shape[1:]
    use_a1 = np.broadcast_to(np.asarray(use_a1, dtype=bool), (n_cols,))
    use_a2 = np.broadcast_to(np.asarray(use_a2, dtype=bool), (n_cols,))
    n_terms = 3 + len(lags)
    A = [np.zeros((n_rows, n_cols)) for _ in range(n_terms)]
    A[0] = Q[0].real.copy()
    p = 1j * k
    basis_all = [p, p**2] + [p / (p + lag) for lag in lags]
    col_err = np.zeros(n_cols)
    for j in range(n_cols):
        flags = (use_a1[j], use_a2[j]) + (True,) * len(lags)
        terms = [t for t, on in zip(range(1, n_terms), flags, strict=True) if on]
        Phi = np.column_stack([basis_all[t - 1] for t in terms])
        rhs = Q[:, :, j] - A[0][:, j][None, :]
        mag = np.linalg.norm(Q[:, :, j], axis=1)
        if not np.any(mag > 0):
            continue
        wk = 1.0 / np.maximum(mag, 1e-12 * mag.max())
        X, *_ = np.linalg.lstsq(np.vstack([Phi.real * wk[:, None], Phi.imag * wk[:, None]]),
                                np.vstack([rhs.real * wk[:, None], rhs.imag * wk[:, None]]),
                                rcond=None)
        for row, t in zip(X, terms, strict=True):
            A[t][:, j] = row
        fit = Phi @ X + A[0][:, j][None, :]
        col_err[j] = float(np.sqrt(np.mean((np.linalg.norm(fit - Q[:, :, j], axis=1) * wk)
                                           ** 2)))
    err = float(np.sqrt(np.mean(col_err**2)))
    return RogerFitLags(A[0], A[1], A[2], np.array(A[3:]), tuple(float(b) for b in lags),
                        col_err, err)


def reduced_frequencies(k_max: float, n_k: int) -> np.ndarray:
    """``k = 0`` plus ``n_k - 1`` log-spaced values from ``k_max / 300`` to ``k_max``."""
    if not (k_max > 0 and n_k >= 3):
        raise RfaError(f"need k_max > 0 and n_k >= 3, got {k_max}, {n_k}")
    return np.concatenate([[0.0], np.geomspace(k_max / 300.0, k_max, n_k - 1)])


def compare_lags(k: np.ndarray, Q: np.ndarray, lags: dict[str, float], use_a1: np.ndarray,
                 use_a2: np.ndarray) -> dict[str, float]:
    """Overall relative fit error for several candidate lag roots (label -> error)."""
    return {name: fit_roger(k, Q, b, use_a1, use_a2).error for name, b in lags.items()}
