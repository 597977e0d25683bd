"""Aerodynamic panels from CAERO1 cards and their doublet-lattice AIC matrices (panelaero).

Each CAERO1 (uniform NSPAN x NCHORD division, CP = 0) is cut into boxes numbered from its EID,
chordwise first, as Nastran numbers them.  Per box: the bound-vortex end points on its
quarter-chord line (``P1`` inboard/left, ``P3`` outboard/right), the quarter-chord mid-span
point ``k`` (where its force acts), the three-quarter-chord mid-span point ``j`` (where the
downwash is imposed), the unit normal ``N = (d_13 x d_24) / |.|`` of the box diagonals, the
area and the mid-span chord.  These are the fields of a ``panelaero`` aerogrid.

``panelaero.DLM.calc_Qjjs`` returns ``Q_jj(Ma, k)`` with ``Delta c_p = Q_jj w`` for the
normalised downwash ``w`` at the j points; its ``k`` is ``omega / V`` (1/m), so a Nastran
reduced frequency ``k_red = omega c_ref / (2 V)`` is passed as ``k_red / (c_ref / 2)``.
``Q_jj`` at ``k = 0`` is the vortex-lattice matrix of the same package.  Each ``Q_jj`` is
cached on disk (:mod:`gra_plant.fe_cache`) under the hash of the panels, Mach, k and the
panelaero version: the AIC matrices are the slowest step of the build.
"""

from __future__ import annotations

import importlib.metadata
import time
from dataclasses import dataclass

import numpy as np

from gra_plant.fe_cache import cached_array
from gra_plant.nastran import BulkData, NastranError, nastran_float

__all__ = ["Panels", "panels_from_caero1", "aic_matrices", "vlm_matrix"]


@dataclass(frozen=True)
class Panels:
    """Aerodynamic boxes in Nastran box-id order."""

    ids: np.ndarray       # (n,) box ids
    P1: np.ndarray        # (n, 3)
    P3: np.ndarray
    k: np.ndarray         # force points (quarter chord, mid-span)
    j: np.ndarray         # downwash points (three-quarter chord, mid-span)
    N: np.ndarray         # unit normals
    A: np.ndarray         # areas
    chord: np.ndarray     # mid-span chords
    caero: np.ndarray     # (n,) EID of the CAERO1 each box belongs to

    @property
    def n(self) -> int:
        """Number of boxes."""
        return int(self.ids.size)

    def aerogrid(self) -> dict[str, object]:
        """The ``panelaero`` aerogrid dict (fresh copies: panelaero scales x in place)."""
        return {"offset_j": self.j.copy(), "offset_k": self.k.copy(),
                "offset_l": self.k.copy(), "offset_P1": self.P1.copy(),
                "offset_P3": self.P3.copy(), "N": self.N.copy(), "A": self.A.copy(),
                "l": self.chord.copy(), "n": self.n}

    def index(self, box_ids: list[int], where: str) -> np.ndarray:
        """Positions of ``box_ids`` in this grid."""
        pos = np.searchsorted(self.ids, box_ids)
        bad = [b for b, p in zip(box_ids, pos, strict=True)
               if p >= self.n or self.ids[p] != b]
        if bad:
            raise NastranError(f"{where}: aero boxes {bad[:5]} are not on any CAERO1")
        return pos


def panels_from_caero1(bulk: BulkData) -> Panels:
    """The boxes of every CAERO1 card, sorted by box id.

    Raises
    ------
    NastranError
        A CAERO1 with CP != 0, without NSPAN/NCHORD (LSPAN/LCHORD lists are not supported),
        or with overlapping box ids.
    """
    rows: list[tuple] = []
    for f, where in bulk.of("CAERO1"):
        eid = int(f[0])
        if f[2].strip() not in ("", "0"):
            raise NastranError(f"{where}: CAERO1 {eid}: only CP = 0 is supported")
        try:
            nspan, nchord = int(f[3]), int(f[4])
        except ValueError:
            raise NastranError(f"{where}: CAERO1 {eid}: NSPAN and NCHORD must be given "
                               "(LSPAN/LCHORD lists are not supported)") from None
        v = [nastran_float(x, f"{where}: CAERO1 {eid}") for x in f[8:16]]
        p1, x12, p4, x43 = np.array(v[0:3]), v[3], np.array(v[4:7]), v[7]
        rows += _boxes(eid, p1, x12, p4, x43, nspan, nchord)
    if not rows:
        raise NastranError("no CAERO1 cards found in the aero files")
    rows.sort(key=lambda r: r[0])
    ids = np.array([r[0] for r in rows])
    if np.any(np.diff(ids) == 0):
        raise NastranError("CAERO1 box ids overlap")
    cols = list(zip(*rows, strict=True))
    return Panels(ids, *(np.array(c) for c in cols[1:]))


def _boxes(eid: int, p1: np.ndarray, x12: float, p4: np.ndarray, x43: float, nspan: int,
           nchord: int) -> list[tuple]:
    """Box rows ``(id, P1, P3, k, j, N, A, chord, eid)`` of one CAERO1."""
    ex = np.array([1.0, 0.0, 0.0])
    out = []
    eta = np.linspace(0.0, 1.0, nspan + 1)
    xi = np.linspace(0.0, 1.0, nchord + 1)
    for js in range(nspan):
        le = [p1 + e * (p4 - p1) for e in eta[js:js + 2]]
        ch = [x12 + e * (x43 - x12) for e in eta[js:js + 2]]
        for ic in range(nchord):
            c1, c2 = le[0] + xi[ic] * ch[0] * ex, le[0] + xi[ic + 1] * ch[0] * ex
            c4, c3 = le[1] + xi[ic] * ch[1] * ex, le[1] + xi[ic + 1] * ch[1] * ex
            q1, q3 = c1 + 0.25 * (c2 - c1), c4 + 0.25 * (c3 - c4)
            t1, t3 = c1 + 0.75 * (c2 - c1), c4 + 0.75 * (c3 - c4)
            nrm = np.cross(c3 - c1, c4 - c2)
            area = 0.5 * np.linalg.norm(nrm)
            chord = 0.5 * (np.linalg.norm(c2 - c1) + np.linalg.norm(c3 - c4))
            out.append((eid + js * nchord + ic, q1, q3, 0.5 * (q1 + q3), 0.5 * (t1 + t3),
                        nrm / np.linalg.norm(nrm), area, chord, eid))
    return out


def _panel_key(p: Panels) -> tuple:
    return (p.ids, p.P1, p.P3, p.k, p.j, p.N, p.A, p.chord,
            importlib.metadata.version("panelaero"))


def vlm_matrix(panels: Panels, mach: float) -> np.ndarray:
    """Steady vortex-lattice ``Q_jj`` (panelaero.VLM, cached): ``Delta c_p = Q_jj w``."""
    from panelaero import VLM

    def compute() -> dict[str, np.ndarray]:
        q, _ = VLM.calc_Qjj(panels.aerogrid(), float(mach))
        return {"Q": q}

    value, _ = cached_array("vlm-qjj", __name__, (_panel_key(panels), float(mach)), compute)
    return np.asarray(value["Q"])


def aic_matrices(panels: Panels, mach: float, k_red: np.ndarray, c_ref: float
                 ) -> tuple[np.ndarray, dict[str, float]]:
    """Doublet-lattice ``Q_jj`` (n_k, n, n) at Nastran reduced frequencies ``k_red``.

    Returns the matrices and, per k, the seconds it took (0 when read from the cache).
    """
    from panelaero import DLM

    out = np.zeros((len(k_red), panels.n, panels.n), dtype=complex)
    seconds: dict[str, float] = {}
    for i, kr in enumerate(np.asarray(k_red, dtype=float)):
        def compute(kr: float = kr) -> dict[str, np.ndarray]:
            return {"Q": DLM.calc_Qjjs(panels.aerogrid(), [float(mach)],
                                       [kr / (0.5 * c_ref)])[0, 0]}

        t0 = time.perf_counter()
        value, _ = cached_array("dlm-qjj", __name__, (_panel_key(panels), float(mach),
                                                      float(kr), float(c_ref)), compute)
        seconds[f"{kr:g}"] = time.perf_counter() - t0
        out[i] = value["Q"]
    return out, seconds
