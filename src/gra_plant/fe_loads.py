"""Monitoring stations and the 1-g trim of the Nastran/DLM model, by force summation.

A station (MONPNT1 + AECOMP + SET1) sums the loads on its grid set and moves them rigidly to
its point, in its output axes (CD, a CORD2R; 0 = basic)::

    F_s = R' sum_g f_g,    M_s = R' sum_g (m_g + (r_g - r_s) x f_g)

where ``f_g, m_g`` are the grid's aerodynamic minus inertial forces (``S`` below, 6 rows per
station: Fx, Fy, Fz, Mx, My, Mz).  The trim of level flight at load factor ``n`` solves the
steady equations of the free aircraft in its modal coordinates: the heave row (lift = n W),
the pitch row (no moment about the CG; the weight acts there) and the elastic rows
(``w_e^2 eta = q Q0_e (...)``: uniform gravity does no work on mass-orthogonal elastic modes)
for the pitch angle (= angle of attack), the trim surface and the elastic deflections.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gra_plant.nastran import BulkData, NastranError, read_bulk

__all__ = ["Station", "read_stations", "station_matrix", "LOAD_COMPONENTS", "solve_trim"]

LOAD_COMPONENTS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


@dataclass(frozen=True)
class Station:
    """A monitoring station: name, point, axes (rows e_x, e_y, e_z in basic) and grid set."""

    name: str
    point: np.ndarray
    axes: np.ndarray
    grids: tuple[int, ...]


def read_stations(path: str, grid_ids: np.ndarray) -> list[Station]:
    """The MONPNT1 stations of a bulk data file, in file order.

    Raises
    ------
    NastranError
        A station whose AECOMP, SET1 or CD system is missing, or whose grids are not in the
        model.
    """
    bulk: BulkData = read_bulk([path])
    coords = bulk.coords()
    comps = {f[0].strip(): (f[1].strip(), f[2:], w) for f, w in bulk.of("AECOMP")}
    sets = bulk.sets(grid_ids)
    known = set(int(g) for g in grid_ids)
    out = []
    for f, where in bulk.of("MONPNT1"):
        name, comp = f[0].strip(), f[9].strip()
        if comp not in comps:
            raise NastranError(f"{where}: MONPNT1 {name}: no AECOMP {comp!r}")
        kind, ids, cw = comps[comp]
        if kind != "SET1":
            raise NastranError(f"{cw}: AECOMP {comp}: only SET1 lists are supported")
        grids: list[int] = []
        for sid in (int(v) for v in ids if v.strip()):
            if sid not in sets:
                raise NastranError(f"{cw}: AECOMP {comp}: no SET1 {sid}")
            grids += sets[sid]
        missing = sorted(set(grids) - known)
        if missing:
            raise NastranError(f"{where}: MONPNT1 {name}: grids {missing[:5]} are not in the "
                               "structural model")
        cd = int(f[14]) if f[14].strip() else 0
        if cd not in coords:
            raise NastranError(f"{where}: MONPNT1 {name}: no CORD2R {cd}")
        point = np.array([float(v) for v in f[11:14]])
        out.append(Station(name, point, coords[cd][1:4], tuple(sorted(set(grids)))))
    if not out:
        raise NastranError(f"{path}: no MONPNT1 stations")
    return out


def station_matrix(stations: list[Station], grid_ids: np.ndarray, xyz: np.ndarray
                   ) -> np.ndarray:
    """``S`` (6 n_station, n_g): g-set loads to station loads (module docstring)."""
    S = np.zeros((6 * len(stations), 6 * grid_ids.size))
    pos = {int(g): i for i, g in enumerate(grid_ids)}
    for s, st in enumerate(stations):
        R = st.axes
        for g in st.grids:
            i = pos[g]
            d = xyz[i] - st.point
            # M += d x f: the skew matrix of d
            skew = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
            S[6 * s:6 * s + 3, 6 * i:6 * i + 3] = R
            S[6 * s + 3:6 * s + 6, 6 * i:6 * i + 3] = R @ skew
            S[6 * s + 3:6 * s + 6, 6 * i + 3:6 * i + 6] = R
    return S


def solve_trim(q_dyn: float, Q0: np.ndarray, c_trim: np.ndarray, f_camber: np.ndarray,
               omega2: np.ndarray, i_heave: int, i_pitch: int, weight_force: float
               ) -> tuple[np.ndarray, float]:
    """Steady level flight: modal deflections ``q_h`` (pitch = angle of attack) and surface.

    Solves ``q (Q0 q_h + c_trim d + f_camber) + F_w = K_hh q_h`` on the heave, pitch and
    elastic rows for the pitch angle, ``d`` and the elastic coordinates (the heave coordinate
    itself is 0: a displacement without rotation changes no force).  ``F_w`` is the weight's
    generalised force, ``weight_force`` (= -n m g) on the heave row and nothing elsewhere.

    Raises
    ------
    NastranError
        If the trim equations are singular (no pitch or surface authority).
    """
    n = Q0.shape[0]
    elastic = [i for i in range(n) if omega2[i] > 0]
    unknown = [i_pitch] + elastic
    rows = [i_heave, i_pitch] + elastic
    Kq = np.diag(omega2)
    A = np.zeros((len(rows), len(unknown) + 1))
    A[:, :-1] = q_dyn * Q0[np.ix_(rows, unknown)] - Kq[np.ix_(rows, unknown)]
    A[:, -1] = q_dyn * c_trim[rows]
    rhs = -q_dyn * f_camber[rows]
    rhs[0] -= weight_force
    try:
        sol = np.linalg.solve(A, rhs)
    except np.linalg.LinAlgError:
        raise NastranError("trim: singular equations (no pitch or trim-surface authority)"
                           ) from None
    qh = np.zeros(n)
    qh[unknown] = sol[:-1]
    return qh, float(sol[-1])
