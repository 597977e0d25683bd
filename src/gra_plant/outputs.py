"""The outputs of the Eq. (1) model: Table 3's sensors and the wing-root loads.

Accelerations and loads carry direct feedthrough from ``delta`` and ``w_g``; Eq. (1) has no
``D u`` term, so they are measured through first-order filters (the ``filt_*`` states, with
``sensors.filter_bandwidth_hz``).  The loads are recovered by force summation: the
aerodynamic force rows of the root RBM and RTM plus the inertial loads outboard of the root.
Then ``y = C x + Dg w_g`` holds exactly with ``Dg`` non-zero only for ``alpha_nose``.
"""

from __future__ import annotations

import math

import numpy as np

from gra_design.statespace import REQUIRED_OUTPUTS
from gra_plant.forces import Accelerations, Forces
from gra_plant.layout import StateLayout
from gra_plant.plant_data import PlantData

#: Units of :data:`gra_design.statespace.REQUIRED_OUTPUTS`, in that order.
OUTPUT_UNITS = ("m", "rad", "rad/s", "rad", "m/s^2", "g", "m", "rad", "m/s^2", "rad", "N m",
                "N m")

Row = tuple[np.ndarray, np.ndarray, np.ndarray]


def _raw_signals(data: PlantData, lay: StateLayout, forces: Forces, acc: Accelerations
                 ) -> list[Row]:
    """``(x, delta, w_g)`` rows of the signals behind the filters (in ``FILTERED`` order).

    The accelerations at the IMU and the wing tip, then the root RBM and RTM: aerodynamic
    force rows plus the inertial loads of the accelerations outboard of the root.
    """
    n = lay.n
    raw = [(row @ acc.x, row @ acc.u, row @ acc.g)
           for row in (data.rows_imu[0], data.rows_tip[0])]
    load_acc = forces.a[n:] + data.load_inertia
    for r in range(2):
        raw.append((forces.x[n + r] + load_acc[r] @ acc.x,
                    forces.u[n + r] + load_acc[r] @ acc.u,
                    forces.g[n + r] + load_acc[r] @ acc.g))
    return raw


def add_measurement_filters(A: np.ndarray, B: np.ndarray, Bg: np.ndarray, data: PlantData,
                            lay: StateLayout, forces: Forces, acc: Accelerations) -> None:
    """Fill the rows of the first-order filters ``f' = wf (raw - f)`` in ``A, B, Bg``."""
    wf = 2 * math.pi * data.cfg["sensors"]["filter_bandwidth_hz"]
    for j, (rx, ru, rg) in enumerate(_raw_signals(data, lay, forces, acc)):
        A[lay.f + j] = wf * rx
        A[lay.f + j, lay.f + j] -= wf
        B[lay.f + j] = wf * ru
        Bg[lay.f + j] = wf * rg


def output_matrices(data: PlantData, V: float, lay: StateLayout
                    ) -> tuple[list[str], list[str], np.ndarray, np.ndarray]:
    """Names, units, ``C`` and ``Dg`` of the outputs :data:`REQUIRED_OUTPUTS`.

    Angles of attack are ``theta - z_a_dot / V`` at the IMU and (plus ``w_g / V``) at the
    nose; the accelerations and loads read their filters.
    """
    g = data.cfg["flight"]["gravity"]
    out_names = list(REQUIRED_OUTPUTS)
    C = np.zeros((len(out_names), lay.size))
    Dg = np.zeros((len(out_names), 1))
    hi, ai = data.rows_imu
    hn, an = data.rows_nose
    C[0, lay.xi] = hi
    C[1, lay.xi] = ai
    C[2, lay.xd] = ai
    C[3, lay.xi] = ai
    C[3, lay.xd] = -hi / V
    C[4, lay.f] = 1.0
    C[5, lay.f] = 1.0 / g
    C[6, lay.xi] = data.rows_tip[0]
    C[7, lay.xi] = data.rows_tip[1]
    C[8, lay.f + 1] = 1.0
    C[9, lay.xi] = an
    C[9, lay.xd] = -hn / V
    Dg[9, 0] = 1.0 / V
    C[10, lay.f + 2] = 1.0
    C[11, lay.f + 3] = 1.0
    return out_names, list(OUTPUT_UNITS), C, Dg
