"""Aircraft configuration: loading and validation of the aeroelastic builder's YAML file.

The file (default: the packaged ``data/regional_jet.yaml``) holds every number of the model.
Validation is strict: an unknown key, a missing key, a wrong type or an out-of-range value
raises :class:`ConfigError` whose message starts with the dotted key path, e.g.
``wing.span: must be > 0, got -3``.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml


class _Loader(yaml.SafeLoader):
    """Safe loader that also reads ``4.0e9`` (no exponent sign) as a float, as YAML 1.2 does."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:\d[\d_]*)?(?:\.\d*)?[eE][-+]?\d+$|^[-+]?\d[\d_]*\.\d*$|"""
               r"""^[-+]?\.\d+$|^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$"""),
    list("-+0123456789."),
)


class ConfigError(ValueError):
    """An aircraft configuration is malformed; the message names the key path."""


@dataclass(frozen=True)
class _Num:
    """A real (or integer) leaf with optional bounds; ``lo_open`` means strictly greater."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    integer: bool = False

    def check(self, path: str, value: Any) -> float | int:
        if isinstance(value, bool) or not isinstance(value, int | float):
            kind = "an integer" if self.integer else "a number"
            raise ConfigError(f"{path}: must be {kind}, got {type(value).__name__} {value!r}")
        if self.integer and not float(value).is_integer():
            raise ConfigError(f"{path}: must be an integer, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{path}: must be finite, got {value!r}")
        if self.lo is not None:
            if self.lo_open and not value > self.lo:
                raise ConfigError(f"{path}: must be > {self.lo:g}, got {value!r}")
            if not self.lo_open and not value >= self.lo:
                raise ConfigError(f"{path}: must be >= {self.lo:g}, got {value!r}")
        if self.hi is not None and not value <= self.hi:
            raise ConfigError(f"{path}: must be <= {self.hi:g}, got {value!r}")
        return int(value) if self.integer else float(value)


@dataclass(frozen=True)
class _Choice:
    options: tuple[str, ...]

    def check(self, path: str, value: Any) -> str:
        if value not in self.options:
            raise ConfigError(f"{path}: must be one of {list(self.options)}, got {value!r}")
        return str(value)


@dataclass(frozen=True)
class _Items:
    """A mapping of user-named items, each following ``schema``."""

    schema: dict[str, Any]


_POS = _Num(0.0, lo_open=True)
_NONNEG = _Num(0.0)
_FRAC = _Num(0.0, 1.0)
_ANY = _Num()
_ANGLE = _Num(-20.0, 20.0)

_SURFACE = {"eta_start": _FRAC, "eta_end": _FRAC, "chord_ratio": _Num(0.0, 0.6, lo_open=True)}
_LIFTING = {
    "span": _POS, "area": _POS, "taper": _Num(0.0, 1.0, lo_open=True),
    "sweep_quarter_chord_deg": _Num(-10.0, 45.0), "x_apex": _NONNEG,
    "elastic_axis": _FRAC, "mass_axis": _FRAC, "gyration_radius": _POS,
    "ei_root": _POS, "gj_root": _POS, "stiffness_exponent": _Num(0.0, 6.0),
    "structure_mass": _POS, "mass_exponent": _Num(0.0, 4.0),
    "n_elements": _Num(2, 200, integer=True), "n_strips": _Num(2, 400, integer=True),
}

SCHEMA: dict[str, Any] = {
    "flight": {
        "speed": _POS, "dynamic_pressure": _POS, "altitude": _Num(-500.0, 20000.0),
        "mach": _Num(0.0, 0.95), "gravity": _POS,
    },
    "fuselage": {
        "length": _POS, "diameter": _POS, "ei": _POS, "structure_mass": _POS,
        "payload_mass": _NONNEG, "cabin_start": _NONNEG, "cabin_end": _POS,
        "n_elements": _Num(4, 200, integer=True), "munk_factor": _FRAC, "volume": _NONNEG,
        "lumped": _Items({"mass": _NONNEG, "x": _NONNEG, "pitch_inertia": _NONNEG}),
    },
    "wing": {
        **_LIFTING,
        "root_station": _POS, "front_spar": _FRAC,
        "engine": {"mass": _NONNEG, "y": _POS, "x_offset": _ANY, "pitch_inertia": _NONNEG},
        "airfoil": {"kappa": _Num(0.5, 1.2), "alpha_zero_lift_deg": _ANGLE, "cm0": _ANY},
        "incidence_deg": _ANGLE, "twist_tip_deg": _ANGLE,
    },
    "horizontal_tail": {
        **{k: v for k, v in _LIFTING.items()},
        "efficiency": _Num(0.0, 1.2, lo_open=True), "downwash_gradient": _Num(0.0, 0.9),
        "incidence_deg": _ANGLE, "kappa": _Num(0.5, 1.2),
    },
    "controls": {
        "roa": _SURFACE, "ria": _SURFACE, "re": _SURFACE, "flap_efficiency": _Num(0, 1.0),
    },
    "aero": {
        "lift_to_drag": _POS, "rfa_lag": _POS,
        "rfa_lag_kind": _Choice(("dimensional", "reduced")),
        "gust_lag_reduced": _Num(1e-3, 10.0),
        "k_max": _Num(0.1, 10.0), "n_k": _Num(6, 200, integer=True),
        "gust_wing_groups": _Num(1, 50, integer=True), "pade_max_delay": _Num(1e-4, 1.0),
    },
    "sensors": {"imu_x": _NONNEG, "filter_bandwidth_hz": _POS},
    "structure": {"n_modes": _Num(0, 500, integer=True), "damping_ratio": _Num(0.0, 1.0)},
}


def _validate(schema: Any, value: Any, path: str) -> Any:
    if isinstance(schema, dict | _Items):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path or '<root>'}: must be a mapping, got {type(value).__name__}")
        if isinstance(schema, _Items):
            return {str(k): _validate(schema.schema, v, f"{path}.{k}") for k, v in value.items()}
        unknown = sorted(set(value) - set(schema), key=str)
        if unknown:
            raise ConfigError(f"{path + '.' if path else ''}{unknown[0]}: unknown key")
        missing = [k for k in schema if k not in value]
        if missing:
            raise ConfigError(f"{path + '.' if path else ''}{missing[0]}: required key missing")
        return {k: _validate(s, value[k], f"{path}.{k}" if path else k) for k, s in schema.items()}
    return schema.check(path, value)


def _cross_checks(cfg: dict[str, Any]) -> None:
    """Relations between keys that a per-leaf range cannot express."""
    f, w, h = cfg["fuselage"], cfg["wing"], cfg["horizontal_tail"]
    if f["cabin_end"] <= f["cabin_start"] or f["cabin_end"] > f["length"]:
        raise ConfigError(
            f"fuselage.cabin_end: must lie in (cabin_start, length] = ({f['cabin_start']}, "
            f"{f['length']}], got {f['cabin_end']}"
        )
    for name, item in f["lumped"].items():
        if item["x"] > f["length"]:
            raise ConfigError(f"fuselage.lumped.{name}.x: must be <= fuselage.length, got "
                              f"{item['x']}")
    if not w["root_station"] < 0.5 * w["span"]:
        raise ConfigError(f"wing.root_station: must be < span/2 = {0.5 * w['span']}, got "
                          f"{w['root_station']}")
    if not w["root_station"] < w["engine"]["y"] < 0.5 * w["span"]:
        raise ConfigError(f"wing.engine.y: must lie between root_station and span/2, got "
                          f"{w['engine']['y']}")
    for key, surf in (("wing", w), ("horizontal_tail", h)):
        if surf["x_apex"] >= f["length"]:
            raise ConfigError(f"{key}.x_apex: must be < fuselage.length, got {surf['x_apex']}")
    for name in ("roa", "ria", "re"):
        s = cfg["controls"][name]
        if not s["eta_start"] < s["eta_end"]:
            raise ConfigError(f"controls.{name}.eta_end: must be > eta_start "
                              f"({s['eta_start']}), got {s['eta_end']}")
    if not 0.0 < cfg["sensors"]["imu_x"] <= f["length"]:
        raise ConfigError(f"sensors.imu_x: must lie on the fuselage (0, {f['length']}], got "
                          f"{cfg['sensors']['imu_x']}")
    from gra_plant.structure import available_elastic_modes

    n_avail = available_elastic_modes(cfg)
    if cfg["structure"]["n_modes"] > n_avail:
        raise ConfigError(
            f"structure.n_modes: must be <= {n_avail} (elastic modes of this mesh), got "
            f"{cfg['structure']['n_modes']}"
        )


def validate_aircraft_config(raw: Any) -> dict[str, Any]:
    """Validate a configuration mapping and return a normalised deep copy.

    Raises
    ------
    ConfigError
        Naming the key path of the first problem found.
    """
    cfg = _validate(SCHEMA, copy.deepcopy(raw), "")
    _cross_checks(cfg)
    return cfg


def default_config_path() -> Path:
    """Path of the packaged default configuration (an E190/E195-class regional jet)."""
    return Path(str(resources.files("gra_plant") / "data" / "regional_jet.yaml"))


def load_aircraft_config(path: str | Path | None = None) -> dict[str, Any]:
    """Load and validate an aircraft configuration file.

    Parameters
    ----------
    path : str or Path or None
        YAML file; ``None`` loads the packaged default.

    Raises
    ------
    ConfigError
        If the file is missing, not YAML, or fails validation (message names the key path).
    """
    p = default_config_path() if path is None else Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read aircraft configuration ({exc})") from None
    try:
        raw = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({exc})") from None
    return validate_aircraft_config(raw)
