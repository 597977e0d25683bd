"""How the observer's deflection-error estimate ``d_hat`` answers a true deflection error ``d``.

With the design plant as the truth (no noise, no gust), the error ``eps = x_p - x_hat`` of
Eq. 7 and the estimate of Eq. 21 obey, per step (derived from Eqs. 8-10: ``J_o A_o - K_o C_o
= F_o J_o``, and ``eps`` vanishes on the measured blocks ``u_h``, ``x_c``)::

    eps[k]   = F eps[k-1] + J_o B_f (d[k-1] - d_hat[k-1])        (Eq. 13, sampled)
    d_hat[k] = d_hat[k-1] + Gamma_d T C_s eps[k]                 (Eq. 21 form)

a linear, Schur-stable map from ``d`` to ``d_hat`` (its eigenvalues are the coupled state /
fault error modes of the design report).  :class:`FaultResponse` holds it and

* filters a regressor through it (:meth:`FaultResponse.filter_step`): the ``d_hat`` that a
  deflection error equal to the regressor would give, which is what a fault hypothesis
  ``d_i = a u_i`` predicts for ``d_hat`` (the filtered-regressor form of output-error
  identification, Ljung, *System Identification*, 2nd ed., 1999, Sec. 7.3);
* gives its frequency response ``T(f)`` (3 x 3, complex) on a grid (:meth:`FaultResponse.at`),
  with which an oscillation seen in ``d_hat`` is mapped back to the surface and the size that
  caused it.

The grid is tabulated once, at set-up, from a triangular form of ``M``: ``M`` is balanced by a
diagonal power-of-two similarity ``D`` (exact in floating point; ``M``'s entries span some
seven decades), then reduced to complex Schur form ``D^-1 M D = Q U Q^H`` (Golub and Van Loan,
*Matrix Computations*, 4th ed., 2013, Ch. 7), so that ``T(z) = C D Q (z I - U)^-1 Q^H D^-1 N``
needs only a triangular solve, done for all grid points in one back substitution.  Unlike an
eigenvector basis (whose condition number is about 1e11 here) the Schur basis is unitary, so
the table matches the dense solve of :meth:`FaultResponse.exact` to rounding (about 1e-14); a
set-up check against it falls back to dense solves if it ever did not.

Index convention: ``d[k-1]`` is the deflection error of step ``k-1`` (the fault node's truth
row ``k - 1``), ``u_h[k]`` the observer's replica of the healthy deflection of that same step.
"""

from __future__ import annotations

import math

import numpy as np

from gra_design.linear import DesignError

#: Frequency grid of the tabulated response (Hz): fine enough to interpolate linearly between
#: the lightly damped elastic modes that pass 12 Hz.
GRID_STEP_HZ = 0.05
GRID_MAX_HZ = 14.0
#: Largest difference (absolute; ``T`` is of order 1) allowed between the Schur-form table and
#: the dense solve at the set-up check before the table is refused.
TABLE_TOLERANCE = 1e-9


class FaultResponseError(DesignError):
    """The response cannot be built from this design; the message says why."""


class FaultResponse:
    """The map ``d -> d_hat`` of the module docstring, from an observer design.

    Parameters
    ----------
    designed : gra_observer.uio.ObserverDesign
        The observer (its ``matrices``, ``Gamma_d``, ``T`` and design model are read).
    """

    def __init__(self, designed) -> None:
        dm, m = designed.dm, designed.matrices
        n, nu = dm.n_x, dm.n_u
        F = m.F[:n, :n]
        JB = m.JB[:n]
        G = designed.Gamma_d @ designed.T @ dm.C_s  # nu x n
        if not (np.all(np.isfinite(F)) and np.all(np.isfinite(G))):
            raise FaultResponseError("the observer matrices are not finite")
        self.dt = float(designed.dt)
        # state s = [eps; d_hat], input d: s[k] = M s[k-1] + N d[k-1], d_hat = s[n:]
        self.M = np.block([[F, -JB], [G @ F, np.eye(nu) - G @ JB]])
        self.N = np.vstack([JB, G @ JB])
        self.n = n + nu
        self.nu = nu
        self._tmp: dict[int, np.ndarray] = {}  # filter_step's N @ inputs, per column count
        self._n_grid = int(round(GRID_MAX_HZ / GRID_STEP_HZ)) + 1
        rho, self._grid = self._cached_table()
        if not rho < 1.0:
            raise FaultResponseError(f"the d -> d_hat map is not Schur (spectral radius "
                                     f"{rho:.6f}): the estimator of Eq. 21 would diverge")
        #: Whether the grid came from the Schur form (else: dense solves, see _table).
        self.tabulated = self._grid is not None
        if self._grid is None:
            self._grid = np.stack([self.exact(q * GRID_STEP_HZ) for q in range(self._n_grid)])

    def _cached_table(self) -> tuple[float, np.ndarray | None]:
        """The map's spectral radius and :meth:`_table` (``None`` when the map is not Schur),
        from the design cache: both depend only on ``M``, ``N``, the step and the grid, and
        computing them imports scipy, 0.3-0.4 s of every observer's start."""
        from gra_design.cache import cached

        def compute() -> dict[str, object]:
            rho = float(np.max(np.abs(np.linalg.eigvals(self.M))))
            return {"rho": rho, "grid": self._table() if rho < 1.0 else None}

        value, _hit, _path = cached(
            "faultresponse", (self.M, self.N, self.dt, GRID_STEP_HZ, GRID_MAX_HZ,
                               TABLE_TOLERANCE), compute, dict, dict,
            modules=("gra_observer.fault_response",))
        return float(value["rho"]), value["grid"]

    def _table(self) -> np.ndarray | None:
        """``T`` on the whole grid from the balanced complex Schur form (module docstring),
        shape (n_grid, nu, nu); ``None`` if it differs from the dense solve by more than
        ``TABLE_TOLERANCE`` at the check points (DC and the grid's largest response)."""
        import scipy.linalg as sla  # imported here: see gra_design.linear

        n, nu = self.n, self.nu
        B, D = sla.matrix_balance(self.M)  # B = D^-1 M D, D a scaled permutation
        U, Q = sla.schur(B, output="complex")
        left = (D @ Q)[n - nu :]
        right = Q.conj().T @ np.linalg.solve(D, self.N)
        w = 2.0 * math.pi * GRID_STEP_HZ * self.dt
        z = np.array([complex(math.cos(w * q), math.sin(w * q)) for q in range(self._n_grid)])
        # (z I - U) X = right by back substitution, every grid point at once (a row a step)
        X = np.zeros((z.size, n, nu), dtype=complex)
        for r in range(n - 1, -1, -1):
            X[:, r, :] = (right[r] + U[r, r + 1 :] @ X[:, r + 1 :, :]) / (z - U[r, r])[:, None]
        out = left @ X
        if not np.all(np.isfinite(out)):
            return None
        peak = int(np.argmax(np.max(np.abs(out), axis=(1, 2))))
        for q in {0, peak}:
            if np.max(np.abs(out[q] - self.exact(q * GRID_STEP_HZ))) > TABLE_TOLERANCE:
                return None
        return out

    def exact(self, f: float) -> np.ndarray:
        """``T(f)``: shape (nu, nu), ``[j, i]`` is the complex response of ``d_hat_j`` to a
        unit sinusoid on surface ``i``."""
        z = complex(math.cos(2 * math.pi * f * self.dt), math.sin(2 * math.pi * f * self.dt))
        # s[k] = M s[k-1] + N d[k-1]  ->  (z I - M) S = N D
        S = np.linalg.solve(z * np.eye(self.n) - self.M, self.N)
        return S[self.n - self.nu :]

    def at(self, f: float) -> np.ndarray:
        """``T(f)`` (3 x 3 complex), interpolated linearly between the points of the
        ``GRID_STEP_HZ`` grid tabulated at set-up.

        Raises
        ------
        FaultResponseError
            If ``f`` is outside ``[0, GRID_MAX_HZ]``.
        """
        if not 0.0 <= f <= GRID_MAX_HZ:
            raise FaultResponseError(f"frequency {f!r} Hz outside [0, {GRID_MAX_HZ:g}] Hz")
        x = f / GRID_STEP_HZ
        q = min(int(x), self._n_grid - 2)
        w = x - q
        return (1.0 - w) * self._grid[q] + w * self._grid[q + 1]

    def kernel(self, surface: int, length: int) -> np.ndarray:
        """The first ``length`` samples of the impulse response of ``d_hat`` (all channels)
        to a deflection error on ``surface``, shape (length, nu): ``h[0]`` is the response
        in the step of the input, as :meth:`filter_step` gives it, so that ``d_hat[k] =
        sum_j h[j] d[k - j]`` (the map is Schur, the response decays: the spectral radius
        is checked at set-up).

        Raises
        ------
        ValueError
            If ``surface`` or ``length`` is out of range.
        """
        if not 0 <= surface < self.nu or length < 1:
            raise ValueError(f"kernel: need 0 <= surface < {self.nu} and length >= 1, got "
                             f"{surface} and {length}")
        s = self.N[:, surface].copy()
        out = np.empty((length, self.nu))
        for j in range(length):
            out[j] = s[self.n - self.nu :]
            s = self.M @ s
        return out

    def new_filter(self, columns: int) -> np.ndarray:
        """A zero filter state for ``columns`` regressors (:meth:`filter_step`)."""
        return np.zeros((self.n, columns))

    def filter_step(self, state: np.ndarray, inputs: np.ndarray, out: np.ndarray) -> None:
        """One step of the filter for several regressors at once, in place.

        Parameters
        ----------
        state : ndarray, shape (n, c)
            Filter states (:meth:`new_filter`); column ``c`` is driven by ``inputs[:, c]``.
        inputs : ndarray, shape (nu, c)
            The deflection-error sequences (rad) of the step before.
        out : ndarray, shape (n, c)
            Scratch buffer of the same shape (the product is formed there).

        The same two products and sum as ``state = M @ state + N @ inputs`` (the same BLAS
        calls, so the same rounding), without temporaries: about 30 % of the step's cost was
        the allocation of ``N @ inputs``, the in-place add and the copy back.
        """
        tmp = self._tmp.get(inputs.shape[1])
        if tmp is None:
            tmp = self._tmp[inputs.shape[1]] = np.empty((self.n, inputs.shape[1]))
        np.dot(self.M, state, out=out)
        np.dot(self.N, inputs, out=tmp)
        np.add(out, tmp, out=state)
