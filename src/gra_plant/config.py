"""Aircraft configuration: loading and validation of the aeroelastic builder's YAML file.

The file (default: the packaged ``data/regional_jet.yaml``) holds every number of the model.
Validation is strict: an unknown key, a missing key, a wrong type or an out-of-range value
raises :class:`ConfigError` (that of :mod:`gra_contract.config`, whose loader reads the
:class:`AircraftConfig` dataclasses below) whose message starts with the dotted key path, e.g.
``wing.span: must be > 0, got -3``; duplicate keys in the file are refused too.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from gra_contract.config import ConfigError, load, load_yaml, setting

__all__ = [
    "AircraftConfig", "ConfigError", "default_config_path", "load_aircraft_config",
    "validate_aircraft_config",
]


_FRAC = {"ge": 0.0, "le": 1.0}
_ANGLE_DEG = {"ge": -20.0, "le": 20.0}


@dataclass(frozen=True)
class Flight:
    """Flight condition (Table 2): m/s, Pa, m, -, m/s^2."""

    speed: float = setting(gt=0)
    dynamic_pressure: float = setting(gt=0)
    altitude: float = setting(ge=-500.0, le=20000.0)
    mach: float = setting(ge=0.0, le=0.95)
    gravity: float = setting(gt=0)


@dataclass(frozen=True)
class LumpedMass:
    """A point mass on the fuselage axis: kg, m, kg m^2."""

    mass: float = setting(ge=0)
    x: float = setting(ge=0)
    pitch_inertia: float = setting(ge=0)


@dataclass(frozen=True)
class Fuselage:
    """Fuselage beam, masses and slender-body aero (m, N m^2, kg, m^3)."""

    length: float = setting(gt=0)
    diameter: float = setting(gt=0)
    ei: float = setting(gt=0)
    structure_mass: float = setting(gt=0)
    payload_mass: float = setting(ge=0)
    cabin_start: float = setting(ge=0)
    cabin_end: float = setting(gt=0)
    n_elements: int = setting(ge=4, le=200)
    munk_factor: float = setting(**_FRAC)
    volume: float = setting(ge=0)
    lumped: dict[str, LumpedMass]


@dataclass(frozen=True)
class Lifting:
    """Keys shared by the wing and the horizontal tail."""

    span: float = setting(gt=0)
    area: float = setting(gt=0)
    taper: float = setting(gt=0.0, le=1.0)
    sweep_quarter_chord_deg: float = setting(ge=-10.0, le=45.0)
    x_apex: float = setting(ge=0)
    elastic_axis: float = setting(**_FRAC)
    mass_axis: float = setting(**_FRAC)
    gyration_radius: float = setting(gt=0)
    ei_root: float = setting(gt=0)
    gj_root: float = setting(gt=0)
    stiffness_exponent: float = setting(ge=0.0, le=6.0)
    structure_mass: float = setting(gt=0)
    mass_exponent: float = setting(ge=0.0, le=4.0)
    n_elements: int = setting(ge=2, le=200)
    n_strips: int = setting(ge=2, le=400)


@dataclass(frozen=True)
class Engine:
    """One under-wing engine: kg, m, kg m^2."""

    mass: float = setting(ge=0)
    y: float = setting(gt=0)
    x_offset: float
    pitch_inertia: float = setting(ge=0)


@dataclass(frozen=True)
class Airfoil:
    """Wing section aerodynamics."""

    kappa: float = setting(ge=0.5, le=1.2)
    alpha_zero_lift_deg: float = setting(**_ANGLE_DEG)
    cm0: float


@dataclass(frozen=True, kw_only=True)
class Wing(Lifting):
    """The wing: the lifting-surface keys plus root, spar, engine, aerofoil and twist."""

    root_station: float = setting(gt=0)
    front_spar: float = setting(**_FRAC)
    engine: Engine
    airfoil: Airfoil
    incidence_deg: float = setting(**_ANGLE_DEG)
    twist_tip_deg: float = setting(**_ANGLE_DEG)


@dataclass(frozen=True, kw_only=True)
class HorizontalTail(Lifting):
    """The horizontal tail: the lifting-surface keys plus tail efficiency, downwash."""

    efficiency: float = setting(gt=0.0, le=1.2)
    downwash_gradient: float = setting(ge=0.0, le=0.9)
    incidence_deg: float = setting(**_ANGLE_DEG)
    kappa: float = setting(ge=0.5, le=1.2)


@dataclass(frozen=True)
class Surface:
    """A control surface: spanwise extent (semi-span fractions) and chord ratio."""

    eta_start: float = setting(**_FRAC)
    eta_end: float = setting(**_FRAC)
    chord_ratio: float = setting(gt=0.0, le=0.6)


@dataclass(frozen=True)
class Controls:
    """The three symmetric control surfaces of the paper (roa, ria, re)."""

    roa: Surface
    ria: Surface
    re: Surface
    flap_efficiency: float = setting(ge=0.0, le=1.0)


@dataclass(frozen=True)
class Aero:
    """Rational-function aerodynamics and gust-delay settings."""

    lift_to_drag: float = setting(gt=0)
    rfa_lag: float = setting(gt=0)
    rfa_lag_kind: str = setting(choices=("dimensional", "reduced"))
    gust_lag_reduced: float = setting(ge=1e-3, le=10.0)
    k_max: float = setting(ge=0.1, le=10.0)
    n_k: int = setting(ge=6, le=200)
    gust_wing_groups: int = setting(ge=1, le=50)
    pade_max_delay: float = setting(ge=1e-4, le=1.0)


@dataclass(frozen=True)
class Sensors:
    """Sensor placement and filter."""

    imu_x: float = setting(ge=0)
    filter_bandwidth_hz: float = setting(gt=0)


@dataclass(frozen=True)
class Structure:
    """Modal truncation and structural damping."""

    n_modes: int = setting(ge=0, le=500)
    damping_ratio: float = setting(ge=0.0, le=1.0)


@dataclass(frozen=True)
class AircraftConfig:
    """The schema of the aircraft file: every key is required, numbers are plain SI (or the
    unit in the key's name, e.g. ``_deg``, ``_hz``); ranges are per key, see the classes."""

    flight: Flight
    fuselage: Fuselage
    wing: Wing
    horizontal_tail: HorizontalTail
    controls: Controls
    aero: Aero
    sensors: Sensors
    structure: Structure


def _cross_checks(cfg: dict[str, Any]) -> None:
    """Relations between keys that a per-leaf range cannot express."""
    f, w, h = cfg["fuselage"], cfg["wing"], cfg["horizontal_tail"]
    if f["cabin_end"] <= f["cabin_start"] or f["cabin_end"] > f["length"]:
        raise ConfigError(
            f"fuselage.cabin_end: must lie in (cabin_start, length] = ({f['cabin_start']:g}, "
            f"{f['length']:g}], got {f['cabin_end']:g}"
        )
    for name, item in f["lumped"].items():
        if item["x"] > f["length"]:
            raise ConfigError(f"fuselage.lumped.{name}.x: must be <= fuselage.length, got "
                              f"{item['x']:g}")
    if not w["root_station"] < 0.5 * w["span"]:
        raise ConfigError(f"wing.root_station: must be < span/2 = {0.5 * w['span']:g}, got "
                          f"{w['root_station']:g}")
    if not w["root_station"] < w["engine"]["y"] < 0.5 * w["span"]:
        raise ConfigError(f"wing.engine.y: must lie between root_station and span/2, got "
                          f"{w['engine']['y']:g}")
    for key, surf in (("wing", w), ("horizontal_tail", h)):
        if surf["x_apex"] >= f["length"]:
            raise ConfigError(f"{key}.x_apex: must be < fuselage.length, got {surf['x_apex']:g}")
    for name in ("roa", "ria", "re"):
        s = cfg["controls"][name]
        if not s["eta_start"] < s["eta_end"]:
            raise ConfigError(f"controls.{name}.eta_end: must be > eta_start "
                              f"({s['eta_start']:g}), got {s['eta_end']:g}")
    if not 0.0 < cfg["sensors"]["imu_x"] <= f["length"]:
        raise ConfigError(f"sensors.imu_x: must lie on the fuselage (0, {f['length']:g}], got "
                          f"{cfg['sensors']['imu_x']:g}")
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
    cfg = asdict(load(AircraftConfig, raw))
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
    raw = load_yaml(p, what="aircraft configuration")
    try:
        return validate_aircraft_config(raw)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
