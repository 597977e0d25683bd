"""Reading a Nastran model: fixed-format bulk data and the HDF5 matrix output.

Only what the finite-element/DLM builder needs is read: GRID, CORD2R, RBE2, SET1, MONPNT1,
AECOMP, CAERO1, AESURF, AELIST and DMI cards (small-field fixed format, 8-character fields,
``include`` statements resolved relative to the including file), and the sparse matrices of
an MSC Nastran ``.mtx.h5`` file (``/NASTRAN/RESULT/MATRIX/GENERAL``: IDENTITY, COLUMN and
DATA tables, column-compressed).  The reader keeps to the cards' documented field positions
(MSC Nastran Quick Reference Guide); other cards are skipped, so a CONM2 with a stray field
does not stop it.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

__all__ = ["NastranError", "BulkData", "expand_ids", "read_dmi", "read_bulk",
           "read_h5_matrices", "nastran_float", "coord_frame"]

#: Cards this reader collects; everything else is skipped.
KNOWN_CARDS = ("GRID", "CORD2R", "RBE2", "SET1", "MONPNT1", "AECOMP", "CAERO1", "AESURF",
               "AELIST", "DMI")
_INCLUDE = re.compile(r"^\s*include\s+'([^']+)'", re.IGNORECASE)
_EXP = re.compile(r"(?<=[0-9.])([+-])(?=\d+$)")


class NastranError(ValueError):
    """A Nastran file that cannot be read; the message names the file, card and field."""


def nastran_float(text: str, where: str = "") -> float:
    """A Nastran real field: ``1.5``, ``.15``, ``1.11-15`` (= 1.11e-15), ``0.000+0``, ``2.E3``."""
    s = text.strip()
    if not s:
        return 0.0
    try:
        return float(s)
    except ValueError:
        pass
    try:
        return float(_EXP.sub(r"e\1", s.upper().replace("D", "E")))
    except ValueError:
        raise NastranError(f"{where}: not a number: {text!r}") from None


def _int(text: str, where: str, default: int | None = None) -> int:
    s = text.strip()
    if not s and default is not None:
        return default
    try:
        return int(s)
    except ValueError:
        raise NastranError(f"{where}: not an integer: {text!r}") from None


@dataclass
class BulkData:
    """The collected cards: one list of field lists (card name dropped) per card name."""

    cards: dict[str, list[tuple[list[str], str]]] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)

    def of(self, name: str) -> list[tuple[list[str], str]]:
        """``(fields, where)`` of every card ``name`` in file order."""
        return self.cards.get(name, [])

    def grids(self) -> dict[int, np.ndarray]:
        """GRID id -> position (basic system; CP must be 0 or blank)."""
        out: dict[int, np.ndarray] = {}
        for f, where in self.of("GRID"):
            gid = _int(f[0], f"{where}: GRID ID")
            if _int(f[1], f"{where}: GRID {gid} CP", 0) != 0 or _int(
                    f[5], f"{where}: GRID {gid} CD", 0) != 0:
                raise NastranError(f"{where}: GRID {gid}: only CP = CD = 0 (basic) is "
                                   "supported")
            out[gid] = np.array([nastran_float(v, f"{where}: GRID {gid}") for v in f[2:5]])
        return out

    def coords(self) -> dict[int, np.ndarray]:
        """CORD2R id -> 4x3 array ``[origin; e_x; e_y; e_z]`` in the basic system."""
        out: dict[int, np.ndarray] = {0: np.vstack([np.zeros(3), np.eye(3)])}
        for f, where in self.of("CORD2R"):
            cid = _int(f[0], f"{where}: CORD2R CID")
            if _int(f[1], f"{where}: CORD2R {cid} RID", 0) != 0:
                raise NastranError(f"{where}: CORD2R {cid}: only RID = 0 is supported")
            v = [nastran_float(x, f"{where}: CORD2R {cid}") for x in f[2:11]]
            out[cid] = coord_frame(np.array(v[0:3]), np.array(v[3:6]), np.array(v[6:9]))
        return out

    def rbe2_dependent(self) -> dict[int, str]:
        """RBE2 dependent grid id -> its dependent components (``'123456'``)."""
        out: dict[int, str] = {}
        for f, where in self.of("RBE2"):
            comps = f[2].strip()
            for g in f[3:]:
                if g.strip():
                    out[_int(g, f"{where}: RBE2 {f[0].strip()} GMi")] = comps
        return out

    def sets(self, existing: Iterable[int]) -> dict[int, list[int]]:
        """SET1 id -> member ids (``THRU`` ranges keep only the ``existing`` ids)."""
        ids = np.array(sorted(existing))
        out: dict[int, list[int]] = {}
        for f, where in self.of("SET1"):
            sid = _int(f[0], f"{where}: SET1 SID")
            out[sid] = expand_ids(f[1:], ids, f"{where}: SET1 {sid}")
        return out


def expand_ids(fields: list[str], ids: np.ndarray, where: str) -> list[int]:
    """A list with ``A THRU B`` ranges expanded to the ids in ``ids`` between A and B."""
    vals = [v.strip() for v in fields if v.strip()]
    out: list[int] = []
    i = 0
    while i < len(vals):
        if i + 2 < len(vals) and vals[i + 1].upper() == "THRU":
            a, b = _int(vals[i], where), _int(vals[i + 2], where)
            out += [int(x) for x in ids[(ids >= a) & (ids <= b)]] if ids.size else \
                list(range(a, b + 1))
            i += 3
        else:
            out.append(_int(vals[i], where))
            i += 1
    return out


def coord_frame(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Rectangular frame of a CORD2R: origin A, z along B - A, x-z plane through C."""
    ez = b - a
    if np.linalg.norm(ez) == 0:
        raise NastranError("CORD2R: points A and B coincide")
    ez = ez / np.linalg.norm(ez)
    ey = np.cross(ez, c - a)
    if np.linalg.norm(ey) == 0:
        raise NastranError("CORD2R: point C lies on the z axis")
    ey = ey / np.linalg.norm(ey)
    return np.vstack([a, np.cross(ey, ez), ey, ez])


def _line_fields(line: str) -> list[str]:
    padded = line.rstrip("\n").ljust(80)
    return [padded[i:i + 8] for i in range(0, 80, 8)]


def read_bulk(paths: Iterable[str | Path]) -> BulkData:
    """Read fixed-format bulk data files (and their includes) into :class:`BulkData`.

    Raises
    ------
    NastranError
        A missing file (naming the including file), free-field or large-field cards.
    """
    bulk = BulkData()
    for p in paths:
        _read_file(Path(p), bulk, None)
    return bulk


def _read_file(path: Path, bulk: BulkData, parent: str | None) -> None:
    if not path.is_file():
        src = f" (included from {parent})" if parent else ""
        raise NastranError(f"{path}: no such bulk data file{src}")
    bulk.files.append(path)
    current: list[str] | None = None
    for n, raw in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = raw.split("$", 1)[0]
        m = _INCLUDE.match(line)
        if m:
            current = None
            _read_file((path.parent / m.group(1)).resolve(), bulk, f"{path}:{n}")
            continue
        if not line.strip():
            continue
        if "," in line or "\t" in line:
            raise NastranError(f"{path}:{n}: free-field bulk data is not supported; write the "
                               "cards in 8-character fixed format")
        f = _line_fields(line)
        head = f[0].strip().upper()
        if head and not head.startswith("+") and not head.startswith("*"):
            if head.endswith("*"):
                raise NastranError(f"{path}:{n}: large-field card {head!r} is not supported")
            if head in KNOWN_CARDS:
                current = f[1:9]
                bulk.cards.setdefault(head, []).append((current, f"{path}:{n}"))
            else:
                current = None
        elif current is not None:
            current.extend(f[1:9])


def read_dmi(bulk: BulkData, name: str) -> np.ndarray:
    """A real DMI matrix ``name`` (dense, float) from its header and column cards."""
    shape = None
    cols: dict[int, list[str]] = {}
    for f, where in bulk.of("DMI"):
        if f[0].strip() != name:
            continue
        j = _int(f[1], f"{where}: DMI {name} J")
        if j == 0:
            shape = (_int(f[6], f"{where}: DMI {name} M"), _int(f[7], f"{where}: DMI {name} N"))
        else:
            cols.setdefault(j, []).extend(f[2:])
    if shape is None:
        raise NastranError(f"DMI {name}: no header card (J = 0) found")
    out = np.zeros(shape)
    for j, vals in cols.items():
        row = None
        for v in vals:
            s = v.strip()
            if not s:
                continue
            if re.fullmatch(r"\d+", s):
                row = int(s)
                continue
            if row is None:
                raise NastranError(f"DMI {name} column {j}: a value before its row index")
            out[row - 1, j - 1] = nastran_float(s, f"DMI {name}")
            row += 1
    return out


def read_h5_matrices(path: str | Path) -> dict[str, sp.csc_matrix]:
    """The matrices of an MSC Nastran HDF5 matrix file, by name (sparse, column-compressed).

    Raises
    ------
    NastranError
        If the file is not HDF5 or lacks the ``/NASTRAN/RESULT/MATRIX/GENERAL`` tables.
    """
    import h5py

    p = Path(path)
    if not p.is_file():
        raise NastranError(f"{p}: no such HDF5 matrix file")
    try:
        with h5py.File(p, "r") as f:
            base = f["NASTRAN/RESULT/MATRIX/GENERAL"]
            ident = base["IDENTITY"][:]
            colpos = base["COLUMN"]["POSITION"][:]
            rows = base["DATA"]["ROW"][:]
            vals = base["DATA"]["VALUE"][:]
    except OSError as exc:
        raise NastranError(f"{p}: not a readable HDF5 file ({exc})") from None
    except KeyError as exc:
        raise NastranError(f"{p}: no Nastran matrix tables ({exc})") from None
    out: dict[str, sp.csc_matrix] = {}
    for rec in ident:
        name = rec["NAME"].decode().strip()
        nr, nc, nz = int(rec["ROW"]), int(rec["COLUMN"]), int(rec["NON_ZERO"])
        c0, d0 = int(rec["COLUMN_POS"]), int(rec["DATA_POS"])
        indptr = np.append(colpos[c0:c0 + nc] - d0, nz).astype(np.int64)
        m = sp.csc_matrix((vals[d0:d0 + nz], rows[d0:d0 + nz], indptr), shape=(nr, nc))
        if int(rec["FORM"]) == 6 and (sp.triu(m, 1).nnz == 0) != (sp.tril(m, -1).nnz == 0):
            # a symmetric matrix (form 6) written as one triangle only
            m = (m + m.T - sp.diags(m.diagonal())).tocsc()
        out[name] = m
    return out
