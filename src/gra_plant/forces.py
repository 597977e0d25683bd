"""Equations of motion of Eq. (1): aerodynamic force rows and the modal accelerations.

The Roger approximation ``Q(p) = A0 + A1 p + A2 p^2 + A3 p / (p + beta)`` of each column group
(``p = s tau``, ``tau = b_ref / V``) becomes force expressions ``F = Fx x + Fu delta + Fg w_g +
Fa xi''`` whose rows are the generalised coordinates, then the root RBM and RTM; the first
rows, with the modal mass, damping and stiffness, are solved for ``xi''``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from gra_plant.layout import StateLayout
from gra_plant.penetration import DelayChains
from gra_plant.plant_data import PlantData


class Forces(NamedTuple):
    """Force rows ``F = x x + u delta + g w_g + a xi''`` (generalised, then RBM and RTM)."""

    x: np.ndarray
    u: np.ndarray
    g: np.ndarray
    a: np.ndarray


class Accelerations(NamedTuple):
    """``xi'' = x x + u delta + g w_g`` from the equations of motion."""

    x: np.ndarray
    u: np.ndarray
    g: np.ndarray


def rate_projections(data: PlantData, V: float) -> tuple[np.ndarray, np.ndarray]:
    """``zeta = P0 xi + P1 xi'``: the aerodynamic coordinates (the plunge by its rate)."""
    tau = data.b_ref / V
    P0 = np.diag((~data.rate_cols).astype(float))
    P1 = np.diag(data.rate_cols.astype(float) * tau)
    return P0, P1


def force_rows(data: PlantData, V: float, q: float, lay: StateLayout, chains: DelayChains,
            P0: np.ndarray, P1: np.ndarray) -> Forces:
    """Aerodynamic force rows of every state, input and ``xi''``."""
    fs, fc, fg = data.fit_s, data.fit_c, data.fit_g
    tau = data.b_ref / V
    Ka = (fs.A0 + fs.A3) @ P0
    Ca = (fs.A0 + fs.A3) @ P1 + tau * fs.A1 @ P0
    Ma = tau * fs.A1 @ P1 + tau**2 * fs.A2 @ P0
    rows = fs.A0.shape[0]                         # n generalised + rbm + rtm
    # trimmed aerodynamic forces change with speed as 2 F0 u / V (F0 incl. the Munk couple)
    f_u = 2.0 / V * data.trim["aero_rows"]
    Fx = np.zeros((rows, lay.size))
    Fu = np.zeros((rows, 3))
    Fg = np.zeros((rows, 1))
    Fx[:, lay.xi] = q * Ka
    Fx[:, lay.xd] = q * Ca
    Fx[:, lay.ls] = -q * fs.A3
    Fu[:] = q * (fc.A0 + fc.A3)
    Fx[:, lay.lc] = -q * fc.A3
    Fx[:, lay.gd] += q * (fg.A0 + fg.A3) @ chains.C_gust
    Fg[:, 0] += q * (fg.A0 + fg.A3).sum(axis=1)
    Fx[:, lay.lg] = -q * fg.A3
    aw_rate = data.aw_rate_v / V
    Fx[:, lay.dw] += q * np.outer(data.f_dw, chains.C_downwash[0])
    Fx[:, lay.xi] += q * np.outer(data.f_dw, data.aw_pos)
    Fx[:, lay.xd] += q * np.outer(data.f_dw, aw_rate)
    Fx[:, lay.u] += f_u
    return Forces(Fx, Fu, Fg, q * Ma)


def accelerations(data: PlantData, lay: StateLayout, forces: Forces) -> Accelerations:
    """Solve ``Mbar xi'' + Cbar xi' + Kbar xi = F`` for ``xi''``."""
    modes = data.modes
    n = lay.n
    Mbar = np.diag(np.concatenate([[modes.mass, modes.pitch_inertia], np.ones(n - 2)]))
    zeta = data.cfg["structure"]["damping_ratio"]
    Cbar = np.diag(np.concatenate([[0.0, 0.0], 2 * zeta * modes.omega]))
    Minv = np.linalg.inv(Mbar - forces.a[:n])
    Gx = forces.x[:n].copy()
    Gx[:, lay.xi] -= modes.generalised_stiffness
    Gx[:, lay.xd] -= Cbar
    return Accelerations(Minv @ Gx, Minv @ forces.u[:n], Minv @ forces.g[:n])
