"""The structural model of a Nastran aircraft: g-set, free-DOF reduction, rigid and elastic modes.

The g-set is every GRID in ascending id order with its six components (the order of KGG and
MGG).  The DOF table (USET) is taken from the RBE2 cards: the dependent components of their
dependent grids form the m-set, every other g-set DOF the free n-set (a free-free aircraft has
no s-set).  With ``u_m = GM u_n`` the reduction is ``u_g = T u_n``, ``T = [I; GM]`` in g order,
``K_nn = T' K_gg T`` and ``M_nn = T' M_gg T``.

The free-free modes solve ``K_nn v = w^2 M_nn v``.  Beam models leave DOF without mass (a CBAR
node has no rotary inertia), so ``M_nn`` is singular and the problem is solved inverted,
``M_nn v = mu (K_nn + s M_nn) v`` with ``w^2 = 1/mu - s`` (massless DOF give ``mu = 0``), and
``v`` is scaled to unit generalised mass.  The rigid-body modes of the model are not the six
numerical ones but the exact rigid motions about the CG (translations, then rotations about
the basic axes through the CG): they span the same space, and the elastic modes are
mass-orthogonal to it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp

from gra_plant.nastran import BulkData, NastranError

__all__ = ["FeModel", "rigid_modes", "mass_properties", "free_free_modes", "RIGID_DOFS"]

#: Names of the rigid-body modes (translations along, rotations about basic x, y, z at the CG).
RIGID_DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")


@dataclass
class FeModel:
    """Structural matrices on the g-set with their grid table and the n-set reduction."""

    grid_ids: np.ndarray          # (n_grid,) ascending
    xyz: np.ndarray               # (n_grid, 3) basic positions
    K: sp.csc_matrix              # KGG
    M: sp.csc_matrix              # MGG
    T: sp.csc_matrix              # g x n, u_g = T u_n

    @classmethod
    def from_matrices(cls, bulk: BulkData, mats: dict[str, sp.csc_matrix],
                      where: str) -> FeModel:
        """Check the matrices against the grids and RBE2s and build the reduction.

        Raises
        ------
        NastranError
            Missing KGG/MGG/GM, sizes that do not match 6 x the GRIDs or the RBE2 m-set.
        """
        for name in ("KGG", "MGG", "GM"):
            if name not in mats:
                raise NastranError(f"{where}: matrix {name} not found (found: "
                                   f"{', '.join(sorted(mats))})")
        grids = bulk.grids()
        ids = np.array(sorted(grids))
        n_g = 6 * ids.size
        if mats["KGG"].shape != (n_g, n_g) or mats["MGG"].shape != (n_g, n_g):
            raise NastranError(f"{where}: KGG {mats['KGG'].shape} and MGG "
                               f"{mats['MGG'].shape} must be {n_g} x {n_g} (6 x "
                               f"{ids.size} GRIDs)")
        pos = {g: i for i, g in enumerate(ids)}
        dep = np.zeros(n_g, dtype=bool)
        for g, comps in bulk.rbe2_dependent().items():
            if g not in pos:
                raise NastranError(f"RBE2: dependent grid {g} is not a GRID")
            for c in comps:
                dep[6 * pos[g] + int(c) - 1] = True
        gm = mats["GM"]
        if gm.shape != (int(dep.sum()), int((~dep).sum())):
            raise NastranError(f"{where}: GM is {gm.shape[0]} x {gm.shape[1]} but the RBE2 "
                               f"cards give {int(dep.sum())} dependent and "
                               f"{int((~dep).sum())} free DOF")
        m_idx, n_idx = np.flatnonzero(dep), np.flatnonzero(~dep)
        n_n = n_idx.size
        ident = sp.csc_matrix((np.ones(n_n), (n_idx, np.arange(n_n))), shape=(n_g, n_n))
        gm_coo = gm.tocoo()
        dep_part = sp.csc_matrix((gm_coo.data, (m_idx[gm_coo.row], gm_coo.col)),
                                 shape=(n_g, n_n))
        xyz = np.array([grids[g] for g in ids])
        return cls(ids, xyz, mats["KGG"].tocsc(), mats["MGG"].tocsc(),
                   (ident + dep_part).tocsc())

    def index(self, grid: int, component: int) -> int:
        """The g-set index of ``(grid, component 1..6)``."""
        i = np.searchsorted(self.grid_ids, grid)
        if i >= self.grid_ids.size or self.grid_ids[i] != grid:
            raise NastranError(f"grid {grid} is not in the model")
        if component not in range(1, 7):
            raise NastranError(f"component must be 1..6, got {component}")
        return 6 * int(i) + component - 1


def rigid_modes(xyz: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """g-set rigid-body motions (n_g, 6): unit translations, then unit rotations about ``ref``.

    A rotation ``e_j`` moves a grid at ``r`` by ``e_j x (r - ref)`` and turns it by ``e_j``.
    """
    n = xyz.shape[0]
    phi = np.zeros((6 * n, 6))
    d = xyz - ref
    for j in range(3):
        e = np.eye(3)[j]
        phi[np.arange(n) * 6 + j, j] = 1.0
        rot = np.cross(e, d)
        for c in range(3):
            phi[np.arange(n) * 6 + c, 3 + j] = rot[:, c]
        phi[np.arange(n) * 6 + 3 + j, 3 + j] = 1.0
    return phi


def mass_properties(fe: FeModel) -> dict[str, np.ndarray | float]:
    """Mass, CG and the 3x3 inertia about the CG of MGG (rigid-body mass matrix).

    With ``S = (Phi' M Phi)[0:3, 3:6]`` about the origin, ``m d = (S_yz, S_zx, S_xy)``.
    """
    phi0 = rigid_modes(fe.xyz, np.zeros(3))
    m0 = phi0.T @ (fe.M @ phi0)
    mass = float(m0[0, 0])
    s = m0[0:3, 3:6]
    cg = np.array([s[1, 2], s[2, 0], s[0, 1]]) / mass
    phi = rigid_modes(fe.xyz, cg)
    mrb = phi.T @ (fe.M @ phi)
    return {"mass": mass, "cg": cg, "inertia": mrb[3:6, 3:6], "rigid_mass": mrb}


def free_free_modes(fe: FeModel, n_modes: int, shift: float = 40.0
                    ) -> tuple[np.ndarray, np.ndarray, float]:
    """The lowest ``n_modes`` free-free modes on the n-set: ``(omega (rad/s), Phi_g, seconds)``.

    ``Phi_g`` (n_g, n_modes) is ``T v`` with unit generalised mass.  ``shift`` (rad^2/s^2)
    makes ``K + s M`` positive definite (module docstring).
    """
    t0 = time.perf_counter()
    kn = (fe.T.T @ fe.K @ fe.T).toarray()
    mn = (fe.T.T @ fe.M @ fe.T).toarray()
    kn, mn = 0.5 * (kn + kn.T), 0.5 * (mn + mn.T)
    n = kn.shape[0]
    if not 0 < n_modes <= n:
        raise NastranError(f"n_modes must be in 1..{n}, got {n_modes}")
    mu, v = sl.eigh(mn, kn + shift * mn, subset_by_index=(n - n_modes, n - 1))
    mu, v = mu[::-1], v[:, ::-1]
    w2 = 1.0 / mu - shift
    v = v / np.sqrt(mu)
    omega = np.sqrt(np.clip(w2, 0.0, None))
    return omega, fe.T @ v, time.perf_counter() - t0
