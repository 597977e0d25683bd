"""The state-space matrices of Eq. (1) at a speed and dynamic pressure, from prepared data.

The equations of motion (:mod:`gra_plant.forces`) give the rows of the coordinate rates; the
Roger lag states, the Pade delay states (:mod:`gra_plant.penetration`) and the measurement
filters (:mod:`gra_plant.outputs`) are appended (see :mod:`gra_plant.builder` for the model).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gra_plant.forces import Accelerations, accelerations, force_rows, rate_projections
from gra_plant.layout import StateLayout
from gra_plant.outputs import add_measurement_filters, output_matrices
from gra_plant.penetration import DelayChains, delay_chains
from gra_plant.plant_data import PlantData


def assemble(data: PlantData, V: float, q: float) -> dict[str, Any]:
    """State-space matrices of Eq. (1) at speed ``V`` and dynamic pressure ``q``.

    The reduced-frequency RFA and all geometry are those of ``data``; only the speed-dependent
    scalings change, so flutter sweeps reuse this.
    """
    chains = delay_chains(data, V)
    lay = StateLayout(n=data.modes.phi.shape[1], ng=data.gust_x.size,
                      n_gd=chains.A_gust.shape[0], n_dw=chains.A_downwash.shape[0])
    P0, P1 = rate_projections(data, V)
    forces = force_rows(data, V, q, lay, chains, P0, P1)
    acc = accelerations(data, lay, forces)
    A = np.zeros((lay.size, lay.size))
    B = np.zeros((lay.size, 3))
    Bg = np.zeros((lay.size, 1))
    _rigid_body_rows(A, B, Bg, data, V, lay, acc)
    _lag_rows(A, B, Bg, data, V, lay, chains, P0, P1)
    _delay_rows(A, Bg, data, V, lay, chains)
    add_measurement_filters(A, B, Bg, data, lay, forces, acc)
    out_names, out_units, C, Dg = output_matrices(data, V, lay)
    return {"A": A, "B": B, "Bg": Bg, "C": C, "Dg": Dg, "state_names": lay.names(),
            "state_units": lay.units(), "output_names": out_names, "output_units": out_units,
            "force": tuple(forces), "acc": tuple(acc)}


def _rigid_body_rows(A: np.ndarray, B: np.ndarray, Bg: np.ndarray, data: PlantData, V: float,
                     lay: StateLayout, acc: Accelerations) -> None:
    """Kinematics, surge and the accelerations of ``xi``.

    Surge at constant thrust: ``u' = -2 D0 / (m V) u - g z_a' / V`` (the lift vector tilts
    with the flight path).
    """
    modes = data.modes
    g = data.cfg["flight"]["gravity"]
    A[lay.xa, lay.u] = 1.0
    A[lay.xi, lay.xd] = np.eye(lay.n)
    D0 = modes.mass * g / data.cfg["aero"]["lift_to_drag"]
    A[lay.u, lay.u] = -2.0 * D0 / (modes.mass * V)
    A[lay.u, lay.xd.start] = -g / V            # column of z_a_dot: flight-path tilt of lift
    A[lay.xd] = acc.x
    B[lay.xd] = acc.u
    Bg[lay.xd] = acc.g


def _lag_rows(A: np.ndarray, B: np.ndarray, Bg: np.ndarray, data: PlantData, V: float,
              lay: StateLayout, chains: DelayChains, P0: np.ndarray, P1: np.ndarray) -> None:
    """Roger lag states ``lam' = beta (zeta - lam)`` of the structure, controls and gusts."""
    beta = data.fit_s.lag * V / data.b_ref
    beta_g = data.fit_g.lag * V / data.b_ref
    A[lay.ls, lay.xi] = beta * P0
    A[lay.ls, lay.xd] = beta * P1
    A[lay.ls, lay.ls] = -beta * np.eye(lay.n)
    B[lay.lc] = beta * np.eye(3)
    A[lay.lc, lay.lc] = -beta * np.eye(3)
    A[lay.lg, lay.gd] = beta_g * chains.C_gust
    Bg[lay.lg, 0] = beta_g
    A[lay.lg, lay.lg] = -beta_g * np.eye(lay.ng)


def _delay_rows(A: np.ndarray, Bg: np.ndarray, data: PlantData, V: float, lay: StateLayout,
                chains: DelayChains) -> None:
    """The gust-penetration chain (input ``w_g``) and the downwash chain (the wing angle)."""
    aw_rate = data.aw_rate_v / V
    A[lay.gd, lay.gd] = chains.A_gust
    Bg[lay.gd, 0] = chains.B_gust
    A[lay.dw, lay.dw] = chains.A_downwash
    A[lay.dw, lay.xi] += np.outer(chains.B_downwash, data.aw_pos)
    A[lay.dw, lay.xd] += np.outer(chains.B_downwash, aw_rate)
