"""Continuous-time linear aeroelastic model and its exact discretisation.

The model is Eq. (1) of the paper::

    x' = A x + B u + Bg w_g
    y  = C x + Dg w_g

with named, unit-carrying states, inputs and outputs.  ``u`` holds the applied surface
deflections (roa, ria, re) in radians and ``w_g`` the vertical gust velocity in m/s at the
gust reference point (the nose).  Everything is SI.

This module imports numpy and scipy only, so it can be used without ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gra_contract.topics import LOAD_FIELDS, SENSOR_FIELDS, SURFACES
from gra_design.linear import zoh

#: The first outputs, in this order: Table 3's ten sensors, then the wing-root loads.  The
#: inputs are the contract's surfaces, in its order.
REQUIRED_OUTPUTS: tuple[str, ...] = SENSOR_FIELDS + LOAD_FIELDS
#: The paper's airspeed (Table 2, m/s).
TABLE2_AIRSPEED = 241.4


class ModelError(ValueError):
    """A model file or matrix set is malformed; the message names the problem."""


def _as_matrix(name: str, value: Any) -> np.ndarray:
    if np.iscomplexobj(value):
        raise ModelError(f"matrix {name!r} is complex; a real state-space model is required")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"matrix {name!r} is not numeric: {exc}") from None
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise ModelError(f"matrix {name!r} must be 2-D, got {arr.ndim}-D with shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ModelError(
            f"matrix {name!r} has {int(bad.sum())} non-finite entries (first at [{i}, {j}] = "
            f"{arr[i, j]})"
        )
    return arr


def _as_names(kind: str, value: Any, count: int) -> tuple[str, ...]:
    names = tuple(str(v).strip() for v in np.asarray(value).ravel())
    if len(names) != count:
        raise ModelError(f"{kind} has {len(names)} entries but the matrices need {count}")
    if any(not n for n in names):
        raise ModelError(f"{kind} has an empty name at position {names.index('')}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ModelError(f"{kind} has duplicate names: {', '.join(dup)}")
    return names


@dataclass(frozen=True)
class DiscreteModel:
    """Zero-order-hold discretisation of a :class:`StateSpaceModel` at step ``dt``.

    ``x[k+1] = Ad x[k] + Bd u[k] + Bgd w_g[k]`` and ``y[k] = C x[k] + Dg w_g[k]``: inputs are
    held constant over each step, which is exact for a sampled-data loop whose actuator
    deflection and gust are sampled at the step start.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Bgd: np.ndarray
    C: np.ndarray
    Dg: np.ndarray
    dt: float

    def step(self, x: np.ndarray, u: np.ndarray, wg: float) -> np.ndarray:
        """Advance the state one step with held inputs (the discrete form of Eq. 1)."""
        return self.Ad @ x + self.Bd @ u + self.Bgd[:, 0] * wg

    def output(self, x: np.ndarray, wg: float) -> np.ndarray:
        """Outputs ``y = C x + Dg w_g`` (Eq. 1)."""
        return self.C @ x + self.Dg[:, 0] * wg


@dataclass(frozen=True)
class StateSpaceModel:
    """Named continuous-time model of Eq. (1).

    Parameters
    ----------
    A, B, Bg, C, Dg : array_like
        System matrices, shapes (n, n), (n, m), (n, 1), (p, n), (p, 1).
    state_names, input_names, output_names : sequence of str
        Unique names.  ``input_names`` must be ``('roa', 'ria', 're')`` and the outputs must
        start with :data:`REQUIRED_OUTPUTS` (Table 3 sensors, then ``rbm``, ``rtm``).
    state_units, input_units, output_units : sequence of str, optional
        SI unit strings; defaults are empty strings.
    meta : dict, optional
        Free-form provenance (builder, config digest, flight condition ...).

    Raises
    ------
    ModelError
        On wrong shapes, non-finite entries, missing or duplicate names.
    """

    A: np.ndarray
    B: np.ndarray
    Bg: np.ndarray
    C: np.ndarray
    Dg: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...] = SURFACES
    output_names: tuple[str, ...] = REQUIRED_OUTPUTS
    state_units: tuple[str, ...] = ()
    input_units: tuple[str, ...] = ()
    output_units: tuple[str, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        A = _as_matrix("A", self.A)
        n = A.shape[0]
        if A.shape != (n, n):
            raise ModelError(f"matrix 'A' must be square, got shape {A.shape}")
        B = _as_matrix("B", self.B)
        Bg = _as_matrix("Bg", self.Bg)
        C = _as_matrix("C", self.C)
        Dg = _as_matrix("Dg", self.Dg)
        if B.shape[0] != n:
            raise ModelError(f"matrix 'B' has {B.shape[0]} rows but 'A' has {n} states")
        if Bg.shape != (n, 1):
            raise ModelError(
                f"matrix 'Bg' must have shape ({n}, 1) (one gust input), got {Bg.shape}"
            )
        if C.shape[1] != n:
            raise ModelError(f"matrix 'C' has {C.shape[1]} columns but 'A' has {n} states")
        p = C.shape[0]
        if Dg.shape != (p, 1):
            raise ModelError(f"matrix 'Dg' must have shape ({p}, 1), got {Dg.shape}")
        states = _as_names("state_names", self.state_names, n)
        inputs = _as_names("input_names", self.input_names, B.shape[1])
        outputs = _as_names("output_names", self.output_names, p)
        if inputs != SURFACES:
            raise ModelError(f"input_names must be {list(SURFACES)}, got {list(inputs)}")
        if outputs[: len(REQUIRED_OUTPUTS)] != REQUIRED_OUTPUTS:
            missing = [o for o in REQUIRED_OUTPUTS if o not in outputs]
            detail = f"missing {missing}" if missing else f"got {list(outputs[:12])}"
            raise ModelError(
                f"output_names must start with {list(REQUIRED_OUTPUTS)} in that order: {detail}"
            )
        set_ = object.__setattr__
        for key, val in (("A", A), ("B", B), ("Bg", Bg), ("C", C), ("Dg", Dg)):
            val.setflags(write=False)
            set_(self, key, val)
        set_(self, "state_names", states)
        set_(self, "input_names", inputs)
        set_(self, "output_names", outputs)
        for kind, names in (("state", states), ("input", inputs), ("output", outputs)):
            units = tuple(str(u) for u in getattr(self, f"{kind}_units")) or ("",) * len(names)
            if len(units) != len(names):
                raise ModelError(f"{kind}_units has {len(units)} entries, expected {len(names)}")
            set_(self, f"{kind}_units", units)

    # -- sizes and lookups ------------------------------------------------------------------
    @property
    def airspeed(self) -> float:
        """True airspeed (m/s) of the model's flight condition: the gust's convection speed.

        Table 2's 241.4 m/s when the model's metadata has no flight condition (users' matrices).
        """
        return float(self.meta.get("flight_condition", {}).get("V", TABLE2_AIRSPEED))

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    def state_index(self, name: str) -> int:
        """Index of a state by name; raises ``KeyError`` naming the unknown state."""
        try:
            return self.state_names.index(name)
        except ValueError:
            raise KeyError(f"unknown state {name!r}") from None

    def output_index(self, name: str) -> int:
        """Index of an output by name; raises ``KeyError`` naming the unknown output."""
        try:
            return self.output_names.index(name)
        except ValueError:
            raise KeyError(f"unknown output {name!r}") from None

    def output_rows(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        """Indices of several outputs, in the order given."""
        return np.array([self.output_index(n) for n in names], dtype=int)

    # -- discretisation -----------------------------------------------------------------------
    def discretise(self, dt: float) -> DiscreteModel:
        """Exact zero-order-hold discretisation at step ``dt`` (s) via one matrix exponential.

        Raises
        ------
        ValueError
            If ``dt`` is not a positive finite number.
        """
        dt = float(dt)
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"dt must be a positive finite time step in seconds, got {dt:g}")
        m = self.n_inputs
        # The gust is one more held input of the same exponential, so u and w_g share it.
        Ad, inputs = zoh(self.A, np.hstack([self.B, self.Bg]), dt)
        # Contiguous copies: a product with a strided block of the exponential costs a copy
        # of the block at every call (same numbers, five times the time).
        return DiscreteModel(
            Ad=np.ascontiguousarray(Ad), Bd=np.ascontiguousarray(inputs[:, :m]),
            Bgd=np.ascontiguousarray(inputs[:, m:]), C=self.C.copy(), Dg=self.Dg.copy(), dt=dt,
        )

    # -- persistence ------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """The model as plain arrays, the layout of ``gra-sil model --export``."""
        out = {
            "A": self.A, "B": self.B, "Bg": self.Bg, "C": self.C, "Dg": self.Dg,
            "state_names": np.array(self.state_names), "input_names": np.array(self.input_names),
            "output_names": np.array(self.output_names),
            "state_units": np.array(self.state_units), "input_units": np.array(self.input_units),
            "output_units": np.array(self.output_units),
        }
        if self.meta:
            import json

            out["meta_json"] = np.array(json.dumps(self.meta, default=str, sort_keys=True))
        return out

    def save(self, path: str | Path) -> Path:
        """Write the model to a ``.npz`` file (no pickles) and return its path."""
        path = Path(path)
        np.savez(path, **self.to_arrays())
        return path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")

    @classmethod
    def from_arrays(cls, arrays: dict[str, Any], source: str = "arrays") -> StateSpaceModel:
        """Build a model from a mapping of arrays, as read from ``.npz`` or ``.mat``.

        Raises
        ------
        ModelError
            Naming the missing key, bad shape, non-finite entry or bad name list; the message
            starts with ``source``.
        """
        required = ("A", "B", "Bg", "C", "Dg", "state_names", "input_names", "output_names")
        missing = [k for k in required if k not in arrays]
        if missing:
            raise ModelError(f"{source}: missing required entries {missing}")
        kwargs: dict[str, Any] = {k: arrays[k] for k in required}
        for k in ("state_units", "input_units", "output_units"):
            if k in arrays:
                kwargs[k] = tuple(str(v).strip() for v in np.asarray(arrays[k]).ravel())
        meta: dict[str, Any] = {"source": source}
        if "meta_json" in arrays:
            import json

            try:
                extra = json.loads(str(np.asarray(arrays["meta_json"]).item()))
            except (ValueError, TypeError) as exc:
                raise ModelError(f"{source}: entry 'meta_json' is not valid JSON ({exc})") from None
            if not isinstance(extra, dict):
                raise ModelError(f"{source}: entry 'meta_json' must hold a JSON object")
            meta.update(extra)
        try:
            return cls(**kwargs, meta=meta)
        except ModelError as exc:
            raise ModelError(f"{source}: {exc}") from None

    @classmethod
    def load(cls, path: str | Path) -> StateSpaceModel:
        """Load a model from ``.npz`` or MATLAB ``.mat`` (v5/v7; v7.3/HDF5 is not supported).

        Raises
        ------
        ModelError
            Naming the file and what is wrong with it: missing, a folder, empty, of another
            format (with its first bytes), damaged, or with invalid contents.
        """
        path = Path(path)
        if path.is_dir():
            raise ModelError(f"{path}: is a folder, not a model file (.npz or .mat)")
        if not path.is_file():
            raise ModelError(f"{path}: no such model file")
        suffix = path.suffix.lower()
        if suffix == ".npz":
            arrays = _read_npz(path)
        elif suffix == ".mat":
            arrays = _read_mat(path)
        else:
            raise ModelError(f"{path}: unsupported model file type {suffix!r} (use .npz or .mat)")
        return cls.from_arrays(arrays, source=str(path))


#: How a ``.npz`` file (a zip archive) and a single ``.npy`` array begin.
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_NPY_MAGIC = b"\x93NUMPY"


def _head(path: Path, size: int = 16) -> bytes:
    with path.open("rb") as fh:
        return fh.read(size)


def _read_npz(path: Path) -> dict[str, Any]:
    """The arrays of a ``.npz`` model file, or a :class:`ModelError` saying what it is instead.

    ``numpy.load`` takes any file that is not a zip archive for a pickle, and so calls a text
    file "pickled data"; the file's first bytes say what it really is.
    """
    head = _head(path)
    what = f"{path}: not a readable .npz model file"
    if not head:
        raise ModelError(f"{what}: the file is empty (0 bytes)")
    if head.startswith(_NPY_MAGIC):
        raise ModelError(f"{what}: it holds a single .npy array, not the named matrices of a "
                         ".npz archive (write it with numpy.savez or gra-sil model --export)")
    if not head.startswith(_ZIP_MAGIC):
        raise ModelError(f"{what}: it is not a zip archive, as .npz files are (it starts with "
                         f"{head!r})")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except Exception as exc:  # noqa: BLE001 - any decoder failure means a bad file
        raise ModelError(f"{what}: the zip archive is damaged or cut short ({exc})") from None


def _read_mat(path: Path) -> dict[str, Any]:
    """The variables of a MATLAB ``.mat`` model file, or a :class:`ModelError` saying why not."""
    from scipy.io import loadmat

    head = _head(path)
    what = f"{path}: not a readable MATLAB .mat file"
    if not head:
        raise ModelError(f"{what}: the file is empty (0 bytes)")
    try:
        raw = loadmat(path, squeeze_me=False, chars_as_strings=True)
    except NotImplementedError:
        raise ModelError(
            f"{path}: MATLAB v7.3 (HDF5) files are not supported; save with save(..., '-v7')"
        ) from None
    except Exception as exc:  # noqa: BLE001 - any decoder failure means a bad file
        raise ModelError(f"{what}: {exc} (it starts with {head!r})") from None
    return {k: _mat_value(v) for k, v in raw.items() if not k.startswith("__")}


def _mat_value(value: Any) -> Any:
    """Turn MATLAB cell arrays of strings into plain lists; leave numbers as arrays."""
    arr = np.asarray(value)
    if arr.dtype == object:
        return [str(np.asarray(v).ravel()[0]) if np.asarray(v).size else "" for v in arr.ravel()]
    if arr.dtype.kind in "US":
        return [s.strip() for s in arr.ravel()] if arr.ndim <= 1 else [
            "".join(row).strip() for row in arr
        ]
    return arr
