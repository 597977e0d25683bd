"""Steady 1-g level flight of the half-aircraft: body angle, elevator and static deflection.

The steady (``k = 0``) strip loads of the prepared aerodynamics give ``Kbar xi = q (Q_steady xi
+ Q_delta delta_e + F_rigging) + G`` with ``G = [-W/2, 0, 0 ...]`` (gravity is orthogonal to
the elastic modes in mean axes); the wing-root loads of the trim follow by force summation.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gra_plant import aero
from gra_plant.plant_data import PlantData


def steady_strip_loads(data: PlantData, xi: np.ndarray, delta: np.ndarray,
                       offsets: bool) -> tuple[np.ndarray, np.ndarray]:
    """Steady strip lift and moment per q (k = 0) for coordinates xi and deflections delta."""
    ops = data.ops
    s = ops.strips
    alpha = ops.Phi_a @ xi
    area = s.width * s.chord * s.slope
    lift = area * alpha
    ctrl = np.zeros(s.y.size)
    for c in range(3):
        ctrl += np.where(s.control == c, delta[c], 0.0)
    lift_c = area * s.tau * ctrl
    eps = -ops.downwash_gradient * float(data.aw_pos @ xi) * (s.surface == 1)
    lift_dw = area * eps
    mom = (lift + lift_c + lift_dw) * s.b * (s.a + 0.5) + s.width * s.chord**2 * s.cm_flap \
        * s.slope / (2 * np.pi) * ctrl
    lift = lift + lift_c + lift_dw
    if offsets:
        l0, m0, _ = aero.steady_offsets(ops)
        lift, mom = lift + l0, mom + m0
    return lift, mom


def _steady_rows(data: PlantData, xi: np.ndarray, delta: np.ndarray, offsets: bool
                 ) -> np.ndarray:
    """Steady generalised forces and root loads per q (with the Munk couple)."""
    ops = data.ops
    lift, mom = steady_strip_loads(data, xi, delta, offsets)
    rows = ops.proj_lift @ lift + ops.proj_moment @ mom
    n = xi.size
    rows[:n] += ops.munk_rows_a * ops.munk_gain * float(ops.munk_rows_a @ xi)
    return rows


def _trim_unknowns(data: PlantData) -> np.ndarray:
    """Solve the trim equations for ``[theta, delta_e, eta_1..n]`` (``z_a`` is free)."""
    fl = data.cfg["flight"]
    q, g = fl["dynamic_pressure"], fl["gravity"]
    modes = data.modes
    n = modes.phi.shape[1]
    Kbar = modes.generalised_stiffness
    cols = []
    for j in range(1, n):                 # theta and the elastic coordinates
        e = np.zeros(n)
        e[j] = 1.0
        cols.append(Kbar[:, j] - q * _steady_rows(data, e, np.zeros(3), False)[:n])
    cols.insert(1, -q * _steady_rows(data, np.zeros(n), np.array([0.0, 0.0, 1.0]), False)[:n])
    Amat = np.column_stack(cols)          # unknowns: theta, delta_e, eta
    rhs = q * _steady_rows(data, np.zeros(n), np.zeros(3), True)[:n]
    rhs[0] -= modes.mass * g
    return np.linalg.solve(Amat, rhs)


def solve_trim(data: PlantData, out_m: np.ndarray, bend_arm: np.ndarray,
               torsion_arm: np.ndarray) -> dict[str, Any]:
    """Steady level 1-g flight (see the module docstring) and its distributions.

    ``out_m`` marks the wing mass points outboard of the root, ``bend_arm`` and
    ``torsion_arm`` are their arms of :func:`gra_plant.structure.root_arms`.  The keys are
    those documented in :func:`gra_plant.builder.trim_1g`.
    """
    fl = data.cfg["flight"]
    q, g = fl["dynamic_pressure"], fl["gravity"]
    modes, beam = data.modes, data.beam
    n = modes.phi.shape[1]
    ne = n - 2
    sol = _trim_unknowns(data)
    xi = np.concatenate([[0.0, sol[0]], sol[2:2 + ne]])
    delta = np.array([0.0, 0.0, sol[1]])
    lift, mom = steady_strip_loads(data, xi, delta, True)
    lift, mom = q * lift, q * mom
    rows = q * _steady_rows(data, xi, delta, True)
    weight = beam.mass_m * g
    s = data.ops.strips
    info = beam.info
    return {
        "alpha": float(sol[0]), "theta": float(sol[0]), "elevator": float(sol[1]),
        "eta": sol[2:].tolist(), "xi": xi, "delta": delta,
        "rbm": float(rows[n] - float((out_m * weight) @ bend_arm)),
        "rtm": float(rows[n + 1] - float((out_m * weight) @ torsion_arm)),
        "strip_lift": lift, "strip_moment": mom, "strip_y": s.y.copy(),
        "strip_x": s.x_beam.copy(), "strip_surface": s.surface.copy(),
        "strip_width": s.width.copy(),
        "mass": beam.mass_m.copy(), "mass_x": beam.mass_xy[:, 0].copy(),
        "mass_y": beam.mass_xy[:, 1].copy(),
        "mass_on_wing": np.array([gname.startswith("wing") for gname in beam.mass_group]),
        "root": {"x": info["x_ea_root"], "y": info["y_root"],
                 "sweep": math.atan(info["tan_sweep_ea"])},
        "aero_rows": rows,
        "total_lift": float(lift.sum()), "half_weight": float(modes.mass * g),
    }
