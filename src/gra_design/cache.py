"""One on-disk cache for every design: observer, reference model, FTC, SOF.

A design is a pure function of its inputs, so it is computed once and stored under a key
hashed from their *content*:

* the design model (the aircraft matrices and names it was derived from, the measured set, the
  servo: :func:`model_fingerprint`);
* the design parameters (every field of the parameter dataclass) and the step ``dt``;
* :data:`FORMAT_VERSION`, the numpy and scipy versions, the machine type, the BLAS's thread
  settings and CPU model (:func:`blas_setting`), and the source text of the modules that
  compute the design (:func:`code_fingerprint`): editing the design code invalidates its
  entries instead of silently serving stale numbers.

A cached design is bit-identical to a fresh one: arrays are stored as their float64 bytes,
every other number through ``repr`` (which round-trips exactly).  Arrays loaded from the cache
are read-only.

Where: ``$GRA_SIL_CACHE`` if set (``off``, ``none`` or ``0`` switch the cache off), else
``$XDG_CACHE_HOME/gra-sil``, else ``~/.cache/gra-sil``.  One ``<kind>-<key>.npz`` file per
design.  Writes go to a temporary file in the same directory and are renamed into place, so two
runs at once never read half a file; an unreadable, truncated or foreign entry is ignored and
rewritten; a read-only cache directory only costs the design time.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import importlib.metadata
import json
import os
import platform
import sys
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

#: Bump when the file layout below changes.
FORMAT_VERSION = "gra-design-cache-1"
#: Values of ``$GRA_SIL_CACHE`` that switch the cache off.
OFF = ("off", "none", "0", "false", "no")

_T = TypeVar("_T")
#: Modules every design depends on (the design model, the numerics, this file, the contract's
#: sensor order and default noise levels, the parameter loader).
_BASE_MODULES = ("gra_design.design_model", "gra_design.linear", "gra_design.statespace",
                 "gra_design.actuator", "gra_design.cache", "gra_contract.scenario",
                 "gra_contract.topics", "gra_contract.config", "gra_contract.units")


def cache_root(override: str | os.PathLike[str] | None = None) -> Path | None:
    """The cache directory (module docstring), or ``None`` when the cache is off."""
    if override:
        return Path(override)
    env = os.environ.get("GRA_SIL_CACHE")
    if env is not None and env.strip().lower() in OFF:
        return None
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gra-sil"


# -- keys ---------------------------------------------------------------------------------------
def _feed(h: Any, value: Any) -> None:
    """Hash ``value`` by content, with its type and structure (no two layouts collide)."""
    if isinstance(value, np.ndarray) or isinstance(value, np.generic):
        arr = np.ascontiguousarray(value)
        h.update(f"a{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        h.update(f"d{type(value).__qualname__}".encode())
        for f in dataclasses.fields(value):
            _feed(h, f.name)
            _feed(h, getattr(value, f.name))
    elif isinstance(value, Mapping):
        h.update(f"m{len(value)}".encode())
        for key in sorted(value, key=str):
            _feed(h, str(key))
            _feed(h, value[key])
    elif isinstance(value, list | tuple):
        h.update(f"l{len(value)}".encode())
        for item in value:
            _feed(h, item)
    elif value is None or isinstance(value, bool | int | float | str):
        h.update(f"{type(value).__name__}:{value!r};".encode())
    else:
        raise TypeError(f"cannot key a design on a {type(value).__name__}: {value!r}")


def content_key(*parts: Any) -> str:
    """The hex digest of ``parts`` (arrays, dataclasses, mappings, sequences, scalars)."""
    h = hashlib.sha256()
    for part in parts:
        _feed(h, part)
    return h.hexdigest()


@functools.lru_cache(maxsize=64)
def code_fingerprint(modules: tuple[str, ...]) -> str:
    """Digest of the source text of ``modules`` plus :data:`_BASE_MODULES`, the format version,
    numpy, scipy and the machine: what a design's numbers depend on besides its inputs."""
    h = hashlib.sha256()
    for name in sorted(set(modules) | set(_BASE_MODULES)):
        # The callers name their own (already imported) modules; only the base modules of
        # this layer and the contract's may need importing here.
        module = sys.modules.get(name) or importlib.import_module(name)
        path = getattr(module, "__file__", None)
        h.update(name.encode())
        if path:
            h.update(Path(path).read_bytes())
    # The installed version, without importing scipy (0.1 s a process that may not need it).
    h.update(f"{FORMAT_VERSION}|{np.__version__}|{importlib.metadata.version('scipy')}|"
             f"{platform.machine()}|{blas_setting()}".encode())
    return h.hexdigest()


def blas_setting() -> str:
    """What the BLAS's rounding depends on besides the code: its thread counts (every
    ``*_NUM_THREADS`` variable the environment sets: OpenBLAS, OpenMP, MKL; OpenBLAS takes
    one per CPU when unset), the counts the loaded OpenBLAS libraries really run with
    (:func:`openblas_threads`), and the CPU model (its kernels).  A design computed with two
    BLAS threads differs from the one-thread design in the last bits, and the adaptive law
    carries that into the loads: the LIP case's FTC peak RBM came out 583.35 kN*m against
    583.29 (measured), so the cache must not serve one as the other."""
    threads = "|".join(f"{name}={value}" for name, value in sorted(os.environ.items())
                       if name.endswith("_NUM_THREADS"))
    return f"{threads}|{openblas_threads()}|cpus={os.cpu_count()}|{_cpu_model()}"


#: Thread-count getters of the OpenBLAS builds in numpy's and scipy's wheels, and of a plain one.
_GET_THREADS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
                "openblas_get_num_threads64_", "openblas_get_num_threads")


def openblas_threads() -> str:
    """The thread count of each OpenBLAS library that numpy's and scipy's wheels bundle, as
    this process runs it: ``name=count``, comma-separated (empty with another BLAS).

    An OpenBLAS reads ``OPENBLAS_NUM_THREADS`` once, when it is loaded: a process that sets
    the variable after importing numpy still runs numpy's with one thread per CPU, and its
    designs differ from a one-thread process's although the variables say the same (the
    ``gra-sil`` command did so until its entry point set them first, and filled the cache
    with such designs under the one-thread key).  scipy's library is loaded here if scipy
    has not loaded it yet (about 3 ms; scipy then uses the same one), so that the key does
    not depend on whether scipy was imported before the lookup.
    """
    import ctypes

    site = Path(np.__file__).resolve().parent.parent
    found = []
    for lib in sorted([*site.glob("numpy.libs/*openblas*.so*"),
                       *site.glob("scipy.libs/*openblas*.so*")]):
        try:
            handle = ctypes.CDLL(str(lib))
        except OSError:
            continue
        for name in _GET_THREADS:
            getter = getattr(handle, name, None)
            if getter is not None:
                found.append(f"{lib.name}={int(getter())}")
                break
    return ",".join(found)


@functools.lru_cache(maxsize=1)
def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def model_fingerprint(design_model: Any) -> str:
    """Digest of a :class:`~gra_design.design_model.DesignModel`'s content: the matrices and
    names of the model it was derived from, the airspeed, the measured set and the servo
    (which determine everything else in it).  Computed once per design model object."""
    memo = design_model.memo
    if "fingerprint" not in memo:
        src = design_model.source
        memo["fingerprint"] = content_key(
            "design-model", src.A, src.B, src.Bg, src.C, src.Dg, src.state_names,
            src.input_names, src.output_names, src.airspeed, design_model.measured,
            design_model.servo)
    return memo["fingerprint"]


# -- entries ------------------------------------------------------------------------------------
def _pack(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    """``value`` as JSON data, its arrays moved to ``arrays`` (referenced by name)."""
    if isinstance(value, np.ndarray):
        name = f"a{len(arrays)}"
        arrays[name] = value
        return {"__array__": name}
    if isinstance(value, np.generic):
        return _pack(value.item(), arrays)
    if isinstance(value, complex):
        return {"__complex__": [value.real, value.imag]}
    if isinstance(value, tuple):
        return {"__tuple__": [_pack(v, arrays) for v in value]}
    if isinstance(value, list):
        return [_pack(v, arrays) for v in value]
    if isinstance(value, Mapping):
        if not all(isinstance(k, str) for k in value):
            raise TypeError(f"cannot cache a mapping with non-string keys: {list(value)!r}")
        return {"__dict__": {k: _pack(v, arrays) for k, v in value.items()}}
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"cannot cache a {type(value).__name__}: {value!r}")


def _unpack(data: Any, arrays: Mapping[str, np.ndarray]) -> Any:
    if isinstance(data, list):
        return [_unpack(v, arrays) for v in data]
    if isinstance(data, dict):
        if "__array__" in data:
            return arrays[data["__array__"]]
        if "__complex__" in data:
            return complex(*data["__complex__"])
        if "__tuple__" in data:
            return tuple(_unpack(v, arrays) for v in data["__tuple__"])
        return {k: _unpack(v, arrays) for k, v in data["__dict__"].items()}
    return data


def entry_path(root: Path, kind: str, key: str) -> Path:
    """The file of one entry."""
    return root / f"{kind}-{key[:32]}.npz"


def load(root: Path | None, kind: str, key: str) -> Any | None:
    """The value stored under ``key``, its arrays read-only; ``None`` if absent, unreadable,
    truncated or written for another key."""
    if root is None:
        return None
    try:
        with np.load(entry_path(root, kind, key), allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
        meta = json.loads(str(arrays.pop("__meta__")))
        if meta.get("key") != key or meta.get("format") != FORMAT_VERSION:
            return None
        for arr in arrays.values():
            arr.setflags(write=False)
        return _unpack(meta["value"], arrays)
    except Exception:  # noqa: BLE001 - any unreadable entry is a miss, rebuilt and rewritten
        return None


def store(root: Path | None, kind: str, key: str, value: Any) -> Path | None:
    """Write ``value`` under ``key`` atomically; the path, or ``None`` if the cache is off or
    its directory not writable (a miss next time, nothing worse)."""
    if root is None:
        return None
    arrays: dict[str, np.ndarray] = {}
    meta = {"key": key, "format": FORMAT_VERSION, "kind": kind,
            "value": _pack(value, arrays)}
    path = entry_path(root, kind, key)
    tmp = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=root, prefix=f".{path.stem}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, __meta__=np.array(json.dumps(meta)), **arrays)
        os.replace(tmp, path)
        return path
    except OSError:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        return None


def cached(kind: str, key_parts: Iterable[Any], compute: Callable[[], _T],
           pack: Callable[[_T], Any], unpack: Callable[[Any], _T], *,
           modules: tuple[str, ...] = (), root: Path | None | str = "default",
           ) -> tuple[_T, bool, Path | None]:
    """``compute()``, or its cached value: ``(value, hit, path)``.

    Parameters
    ----------
    kind : str
        Names the entry (file prefix).
    key_parts : iterable
        The inputs the value depends on (hashed by :func:`content_key`).
    compute : callable
        Makes the value on a miss.
    pack, unpack : callable
        Value to storable data (arrays, mappings, sequences, scalars) and back.
    modules : tuple of str
        Modules whose source the value depends on (:func:`code_fingerprint`).
    root : Path, None or "default"
        Cache directory; ``None`` = no cache; ``"default"`` = :func:`cache_root`.
    """
    where = cache_root() if root == "default" else (None if root is None else Path(root))
    key = content_key(kind, code_fingerprint(tuple(modules)), *key_parts)
    stored = load(where, kind, key)
    if stored is not None:
        return unpack(stored), True, entry_path(where, kind, key)
    value = compute()
    path = store(where, kind, key, pack(value))
    return value, False, path


def cached_design(kind: str, design_type: type[_T], design_model: Any, dt: float, params: Any,
                  compute: Callable[[], _T], *, modules: tuple[str, ...] = (),
                  rebuild: Mapping[str, Callable[[], Any]] | None = None,
                  convert: Mapping[str, Callable[[Any], Any]] | None = None,
                  key_params: Any = None, root: Path | None | str = "default",
                  ) -> tuple[_T, bool, Path | None]:
    """:func:`cached` for a frozen design dataclass with fields ``dm, dt, params, ...``.

    Every other field is stored, except those in ``rebuild`` (name -> callable), which are
    made again on a hit -- a nested design that has its own entry.  ``convert`` (name ->
    callable) restores a stored field's type (a named tuple comes back as a tuple).
    ``key_params`` replaces ``params`` in the key (to leave out fields that do not change the
    design).
    """
    rebuild = dict(rebuild or {})
    skip = {"dm", "dt", "params", *rebuild}
    names = [f.name for f in dataclasses.fields(design_type) if f.name not in skip]

    def pack(design: Any) -> dict[str, Any]:
        return {name: getattr(design, name) for name in names}

    def unpack(stored: dict[str, Any]) -> Any:
        fields = {name: stored[name] for name in names}
        fields.update({name: to(fields[name]) for name, to in (convert or {}).items()})
        fields.update({name: make() for name, make in rebuild.items()})
        return design_type(dm=design_model, dt=dt, params=params, **fields)

    parts = (model_fingerprint(design_model), float(dt),
             params if key_params is None else key_params)
    return cached(kind, parts, compute, pack, unpack, modules=modules, root=root)
