"""Splining aero boxes to the structure and the generalised aerodynamic forces of the DLM.

Nearest-neighbour spline: each box is carried rigidly by the structural GRID nearest its
force point ``k``.  With ``d`` the offset of a box point from its grid, a grid motion
(translation ``u``, rotation ``th``) moves the box by ``u + th x d`` and turns its normal ``N``
to ``N + th x N``.  Relative to the box the air flows at ``V e_x - u'``, so the normalised
downwash (positive where the flow meets the box from below its normal, which ``panelaero``
turns into a force along ``+N``) is, to first order::

    w_j = e_x . (th x N) - N . u_j' / V        ->   w = (D1 + i k (2 / c_ref) D2) u_g

in the frequency domain (``k`` the Nastran reduced frequency).  A box force ``q A N Delta c_p``
at its k point goes back to its grid as a force and the moment about the grid
(``G``, the transpose of the rigid transfer).  The generalised forces per dynamic pressure at
each ``k`` are then ``Q(ik) = R Q_jj(k) W(ik)`` with rows ``R = [Phi' G; S G]`` (modal forces,
then station loads by summation ``S``) and columns ``W``: the mode shapes' downwash, the
control surfaces' (a unit rotation about the AESURF hinge axis) and the gust taps' (a unit
vertical gust ``w_g / V`` seen with the normal's vertical component).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gra_plant.dlm import Panels
from gra_plant.nastran import BulkData, NastranError, expand_ids

__all__ = ["Spline", "nearest_spline", "control_downwash", "gust_taps", "generalised_forces"]

_EX = np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True)
class Spline:
    """Box-to-grid transfer: ``D1``, ``D2`` (n_box x n_g) and ``G`` (n_g x n_box)."""

    grid_of_box: np.ndarray
    D1: np.ndarray
    D2: np.ndarray
    G: np.ndarray


def nearest_spline(panels: Panels, grid_xyz: np.ndarray) -> Spline:
    """The rigid nearest-neighbour spline of the boxes onto the g-set (module docstring)."""
    _, near = cKDTree(grid_xyz).query(panels.k)
    n_box, n_g = panels.n, 6 * grid_xyz.shape[0]
    D1, D2 = np.zeros((n_box, n_g)), np.zeros((n_box, n_g))
    G = np.zeros((n_g, n_box))
    for b in range(n_box):
        g = 6 * int(near[b])
        N = panels.N[b]
        dj = panels.j[b] - grid_xyz[near[b]]
        dk = panels.k[b] - grid_xyz[near[b]]
        D1[b, g + 3:g + 6] = np.cross(N, _EX)          # e_x . (th x N) = th . (N x e_x)
        D2[b, g:g + 3] = -N
        D2[b, g + 3:g + 6] = -np.cross(dj, N)          # -N . (th x d) = -th . (d x N)
        G[g:g + 3, b] = panels.A[b] * N
        G[g + 3:g + 6, b] = panels.A[b] * np.cross(dk, N)
    return Spline(near, D1, D2, G)


def control_downwash(bulk: BulkData, panels: Panels, coords: dict[int, np.ndarray],
                     labels: list[str], span_fraction: list[float], where: str) -> np.ndarray:
    """Downwash (n_box,) of a unit rotation of the AESURFs ``labels`` (trailing edge down).

    Each AESURF turns its AELIST boxes about the y axis of its CID1 system (the hinge line);
    the sign is chosen per surface so that positive is trailing edge down (more lift along
    the boxes' normals).  ``span_fraction`` keeps the boxes whose centre lies in that part of
    the surface's extent along the hinge line.
    """
    surfaces = {f[1].strip(): (int(f[2]), int(f[3]), w) for f, w in bulk.of("AESURF")}
    lists = {int(f[0]): f[1:] for f, _ in bulk.of("AELIST")}
    w = np.zeros(panels.n)
    for label in labels:
        if label not in surfaces:
            raise NastranError(f"{where}: no AESURF labelled {label!r} (found: "
                               f"{', '.join(sorted(surfaces))})")
        cid, alid, card = surfaces[label]
        if cid not in coords or alid not in lists:
            raise NastranError(f"{card}: AESURF {label}: CID1 {cid} or AELIST {alid} missing")
        boxes = panels.index(expand_ids(lists[alid], panels.ids, card), card)
        hinge = coords[cid][2]
        s = (panels.k[boxes] - coords[cid][0]) @ hinge
        frac = (s - s.min()) / max(s.max() - s.min(), 1e-12)
        keep = boxes[(frac >= span_fraction[0]) & (frac <= span_fraction[1])]
        wb = np.cross(hinge, panels.N[keep]) @ _EX
        if wb.sum() < 0:
            wb = -wb
        w[keep] += wb
    return w


def gust_taps(panels: Panels, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Tap positions ``x_t`` (m) and the box weights (n_box, n_tap) of a unit gust angle.

    A box at ``x_j`` between taps ``x_a <= x_j < x_b`` sees ``(1 - f) g_a + f g_b`` with
    ``f = (x_j - x_a) / (x_b - x_a)``: its delay ``x_j / V`` is interpolated linearly.  The
    weight also carries the normal's vertical component (a fin box sees no vertical gust).

    Raises
    ------
    NastranError
        If a box lies ahead of the gust reference x = 0.
    """
    xj = panels.j[:, 0]
    if xj.min() < 0:
        raise NastranError(f"aero box {int(panels.ids[np.argmin(xj)])} lies ahead of x = 0, "
                           "where the gust front starts; move the model's origin forward")
    x0 = np.floor(xj.min() / spacing) * spacing
    n_tap = int(np.ceil((xj.max() - x0) / spacing)) + 1
    taps = x0 + spacing * np.arange(n_tap + 1)
    f = (xj - x0) / spacing
    ia = np.minimum(np.floor(f).astype(int), n_tap - 1)
    fr = f - ia
    W = np.zeros((panels.n, taps.size))
    rows = np.arange(panels.n)
    W[rows, ia] = (1.0 - fr) * panels.N[:, 2]
    W[rows, ia + 1] += fr * panels.N[:, 2]
    used = np.any(W != 0, axis=0)
    return taps[used], W[:, used]


def generalised_forces(qjj: np.ndarray, k_red: np.ndarray, c_ref: float, spline: Spline,
                       phi: np.ndarray, rows: np.ndarray, w_inputs: np.ndarray,
                       angle_column: int | None = None, w_angle: np.ndarray | None = None
                       ) -> np.ndarray:
    """``Q(ik)`` (n_k, n_rows, n_modes + n_inputs) per unit dynamic pressure.

    Parameters
    ----------
    qjj : (n_k, n_box, n_box) AIC matrices at ``k_red``.
    phi : (n_g, n_modes) mode shapes; ``rows`` (n_rows, n_g) the force rows ``[Phi'; S]``.
    w_inputs : (n_box, n_inputs) downwash of the inputs (controls, gust taps), k-independent.
    angle_column, w_angle : optional
        A translation mode (heave) whose downwash is velocity only, ``-(N . e) z' / V``: its
        column is returned per unit *angle* ``-z'/V`` (the downwash ``w_angle``, ``N . e``),
        so that it can be fitted down to k = 0 and a steady climb at zero angle of attack
        gives exactly no force.
    """
    rg = rows @ spline.G
    d1, d2 = spline.D1 @ phi, spline.D2 @ phi
    out = np.zeros((len(k_red), rows.shape[0], phi.shape[1] + w_inputs.shape[1]), complex)
    for i, k in enumerate(k_red):
        W = np.hstack([d1 + 1j * k * (2.0 / c_ref) * d2, w_inputs])
        if angle_column is not None:
            W[:, angle_column] = w_angle
        out[i] = rg @ (qjj[i] @ W)
    return out
