"""Rigid-body (short-period) derivatives of the prepared aerodynamics, and the 2-DOF check.

The plunge-rate and pitch columns of the Roger approximation plus the delayed tail downwash
give the complex force transfers of the rigid modes; matched at one complex frequency they
become the classic dimensional derivatives ``Z_alpha, Z_q, M_alpha ...`` of the short-period
approximation, which the model's own short-period eigenvalue is compared with.
"""

from __future__ import annotations

import numpy as np

from gra_plant.plant_data import PlantData


def _rigid_force_transfer(data: PlantData, s: complex, V: float, q: float) -> np.ndarray:
    """Complex (Z, M) forces per unit ``z_a_dot`` and per unit ``theta`` at Laplace ``s``."""
    fs = data.fit_s
    tau = data.b_ref / V
    p = s * tau
    Qp = fs.A0 + fs.A1 * p + fs.A2 * p**2 + fs.A3 * p / (p + fs.lag)
    delay = np.exp(-s * data.wing_tail_distance / V)
    aw_rate = data.aw_rate_v / V
    F = np.zeros((2, 2), dtype=complex)
    F[:, 0] = q * (tau * Qp[:2, 0] + data.f_dw[:2] * aw_rate[0] * delay)
    F[:, 1] = q * (Qp[:2, 1] + data.f_dw[:2] * (data.aw_pos[1] + aw_rate[1] * s) * delay)
    return F


def rigid_derivatives(data: PlantData, s: complex, V: float, q: float) -> dict[str, float]:
    """Dimensional short-period derivatives matched at the complex frequency ``s``.

    Each force transfer ``F(s)`` is replaced by ``D0 + D1 s`` with real ``D0, D1`` equal at
    ``s`` (``s`` real-axis-free: ``Im s > 0``).  Per unit mass / pitch inertia:
    ``Z_w, Z_wdot`` (per z_a_dot, z_a_ddot), ``Z_theta, Z_thetadot``, likewise ``M_*``; and the
    classic alpha-form ``Z_alpha = Z_theta``, ``Z_alpha_dot = -V Z_wdot``,
    ``Z_q = Z_thetadot - Z_alpha_dot`` (same for M), with ``alpha = theta - z_a_dot / V``:
    ``z'' = Z_a alpha + Z_q q + Z_ad alpha'``, ``q' = M_a alpha + M_q q + M_ad alpha'``.

    Raises
    ------
    ValueError
        If ``s`` is (nearly) real.
    """
    F = _rigid_force_transfer(data, s, V, q)
    if abs(s.imag) < 1e-9:
        raise ValueError(f"matching frequency must be complex, got {s}")
    D1 = F.imag / s.imag
    D0 = F.real - D1 * s.real
    m, iy = data.modes.mass, data.modes.pitch_inertia
    d = {"Z_w": D0[0, 0] / m, "Z_wdot": D1[0, 0] / m, "Z_theta": D0[0, 1] / m,
         "Z_thetadot": D1[0, 1] / m, "M_w": D0[1, 0] / iy, "M_wdot": D1[1, 0] / iy,
         "M_theta": D0[1, 1] / iy, "M_thetadot": D1[1, 1] / iy}
    d["Z_alpha"] = d["Z_theta"]
    d["Z_alpha_dot"] = -V * d["Z_wdot"]
    d["Z_q"] = d["Z_thetadot"] - d["Z_alpha_dot"]
    d["M_alpha"] = d["M_theta"]
    d["M_alpha_dot"] = -V * d["M_wdot"]
    d["M_q"] = d["M_thetadot"] - d["M_alpha_dot"]
    return {k: float(v) for k, v in d.items()}


def short_period_2dof(d: dict[str, float], V: float) -> np.ndarray:
    """Eigenvalues of the classic (alpha, q) short-period approximation from ``d``."""
    den = 1.0 + d["Z_alpha_dot"] / V
    a11 = -d["Z_alpha"] / V / den
    a12 = (1.0 - d["Z_q"] / V) / den
    A = np.array([[a11, a12],
                  [d["M_alpha"] + d["M_alpha_dot"] * a11, d["M_q"] + d["M_alpha_dot"] * a12]])
    return np.linalg.eigvals(A)


def pick(eigs: np.ndarray, target: complex) -> complex:
    """The eigenvalue of positive imaginary part nearest ``target``."""
    cand = eigs[eigs.imag > 1e-6]
    return complex(cand[np.argmin(np.abs(cand - target))])


def short_period(data: PlantData, eigs: np.ndarray, V: float, q: float
                 ) -> tuple[complex, dict[str, float], complex]:
    """The model's short-period eigenvalue, the derivatives matched at it and their 2-DOF root.

    Starts from a quasi-steady guess, matches twice at the 2-DOF root, then picks the model's
    eigenvalue nearest it and matches there.
    """
    s_guess = complex(-1.0, 2.5)
    for _ in range(2):
        d = rigid_derivatives(data, s_guess, V, q)
        s_guess = pick(short_period_2dof(d, V), s_guess)
    s_sp = pick(eigs, s_guess)
    d = rigid_derivatives(data, s_sp, V, q)
    return s_sp, d, pick(short_period_2dof(d, V), s_sp)
