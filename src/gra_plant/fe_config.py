"""The model description file of the Nastran/DLM builder (``models/dc3.yaml`` is an example).

One YAML file names everything :mod:`gra_plant.fe_builder` needs: the FE matrices and their DOF
table, the bulk data, the modes kept and their damping, the flight condition and reference
values, the aero panels, reduced frequencies, Mach and lags, the monitoring stations, the
sensors (grid, component, kind) and the control surfaces (AESURF labels).  It is read by the
project's one loader (:func:`gra_contract.config.load`), so an unknown key, a wrong type or an
out-of-range value is refused in one line naming the dotted key; paths are resolved against
the file's folder and must exist.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from gra_contract.config import ConfigError, load, load_yaml, setting
from gra_contract.topics import SENSOR_FIELDS, SURFACES

__all__ = ["ModelDescription", "is_model_description", "load_model_description",
           "SENSOR_KINDS"]

#: What a sensor measures at its grid component (``alpha``: rotation minus heave rate / V;
#: ``alpha_vane``: the same plus the gust angle ``w_g / V`` at the gust reference x = 0).
SENSOR_KINDS = ("displacement", "velocity", "acceleration", "load_factor", "alpha",
                "alpha_vane")

#: Rigid-body modes the builder can keep.  Surge and sway are left out: surge has no DLM force
#: and sway, like heave, would need its velocity-only (angle) treatment, done for heave alone.
RIGID_BODY_CHOICES = ("heave", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class Structure:
    """FE matrices, DOF table, bulk data, modes and damping."""

    matrices: str
    bulk: list[str]
    elastic_modes: list[int] = setting(integer=True, ge=1)
    mass_case: str = ""
    dof_table: str = setting("rbe2", choices=("rbe2",))
    damping: float = setting(0.02, ge=0.0, lt=1.0)
    rigid_body: list[str] = setting(default_factory=lambda: ["heave", "pitch"],
                                    choices=RIGID_BODY_CHOICES)


@dataclass(frozen=True)
class Flight:
    """Flight condition: TAS (m/s), altitude (m, ISA), Mach of the aero, gravity, load factor."""

    speed: float = setting(gt=0, dim="speed")
    altitude: float = setting(ge=0.0, le=20000.0, dim="length")
    mach: float = setting(ge=0.0, lt=0.95)
    gravity: float = setting(9.80665, gt=0)
    load_factor: float = setting(1.0, gt=0)


@dataclass(frozen=True)
class Reference:
    """Reference chord (reduced frequency), span, area and moment point."""

    c_ref: float = setting(gt=0, dim="length")
    b_ref: float = setting(gt=0, dim="length")
    S_ref: float = setting(gt=0)
    x_ref: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Aero:
    """Panels, control surfaces, reduced frequencies, lags, gust discretisation."""

    caero: list[str]
    aesurf: list[str]
    aelist: list[str]
    reduced_frequencies: list[float] = setting(gt=0.0, le=10.0)
    n_lags: int = setting(4, integer=True, ge=1, le=8)
    lag_roots: list[float] | None = setting(None, gt=0.0)
    camber_twist: str | None = None
    spline: str = setting("nearest_neighbour", choices=("nearest_neighbour",))
    gust_tap_spacing: float = setting(0.5, gt=0.0, le=5.0, dim="length")
    pade_max_delay: float = setting(0.01, gt=0.0, le=0.1, dim="time")
    input_filter_hz: float = setting(100.0, gt=1.0, le=10000.0)


@dataclass(frozen=True)
class Monitoring:
    """MONPNT1 file and the root station whose Mx, My are the graph's RBM and RTM."""

    stations: str
    root: str


@dataclass(frozen=True)
class Control:
    """AESURF labels moved together and the spanwise fraction of their boxes."""

    aesurf: list[str]
    span_fraction: list[float] = setting(default_factory=lambda: [0.0, 1.0], ge=0.0, le=1.0)


@dataclass(frozen=True)
class Sensor:
    """One sensor of Table 3: grid id, component 1..6 (basic axes) and kind."""

    grid: int = setting(integer=True, ge=1)
    component: int = setting(integer=True, ge=1, le=6)
    kind: str = setting(choices=SENSOR_KINDS)


@dataclass(frozen=True)
class GustParameters:
    """CS-25.341(a) parameters: Z_mo (m), MLW, MTOW, MZFW (kg), dive Mach."""

    zmo: float = setting(gt=0, dim="length")
    mlw: float = setting(gt=0)
    mtow: float = setting(gt=0)
    mzfw: float = setting(gt=0)
    dive_mach: float = setting(gt=0, lt=1.0)


@dataclass(frozen=True)
class ModelDescription:
    """The whole file."""

    name: str
    builder: str = setting(choices=("nastran_dlm",))
    structure: Structure
    flight: Flight
    reference: Reference
    aero: Aero
    monitoring: Monitoring
    controls: dict[str, Control] = setting(keys=SURFACES)
    sensors: dict[str, Sensor] = setting(keys=SENSOR_FIELDS)
    gust: GustParameters
    trim_surface: str = setting("re", choices=SURFACES)


def is_model_description(path: str | Path) -> bool:
    """Whether a YAML file is a model description (its top level says ``builder: nastran_dlm``)."""
    p = Path(path)
    if p.suffix.lower() not in (".yaml", ".yml") or not p.is_file():
        return False
    try:
        raw = load_yaml(p, what="model description")
    except ConfigError:
        return False
    return isinstance(raw, dict) and raw.get("builder") == "nastran_dlm"


def load_model_description(path: str | Path) -> dict[str, Any]:
    """Load, validate and resolve a model description file.

    Returns a plain dict (as :func:`dataclasses.asdict`) with every path made absolute and
    ``source`` set to the file.

    Raises
    ------
    ConfigError
        ``FILE: dotted.key: problem``: unknown or missing keys, bad values, missing files,
        missing controls or sensors, a lag-root list of the wrong length.
    """
    p = Path(path)
    raw = load_yaml(p, what="model description")
    try:
        cfg = _validate(raw, p.parent)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    cfg["source"] = str(p.resolve())
    return cfg


def _validate(raw: Any, base: Path) -> dict[str, Any]:
    cfg = asdict(load(ModelDescription, raw))
    for name in SURFACES:
        if name not in cfg["controls"]:
            raise ConfigError(f"controls.{name}: required key missing (the graph's surfaces "
                              f"are {', '.join(SURFACES)})")
        frac = cfg["controls"][name]["span_fraction"]
        if len(frac) != 2 or not frac[0] < frac[1]:
            raise ConfigError(f"controls.{name}.span_fraction: must be [start, end] with "
                              f"start < end, got {cfg['controls'][name]['span_fraction']}")
    missing = [s for s in SENSOR_FIELDS if s not in cfg["sensors"]]
    if missing:
        raise ConfigError(f"sensors: missing {', '.join(missing)} (Table 3 needs all of "
                          f"{', '.join(SENSOR_FIELDS)})")
    modes = cfg["structure"]["elastic_modes"]
    if len(modes) != 2 or not modes[0] <= modes[1]:
        raise ConfigError(f"structure.elastic_modes: must be [first, last] (1-based), got {modes}")
    a = cfg["aero"]
    if a["lag_roots"] is not None and len(a["lag_roots"]) != a["n_lags"]:
        raise ConfigError(f"aero.lag_roots: must have aero.n_lags = {a['n_lags']} entries, got "
                          f"{len(a['lag_roots'])}")
    if sorted(a["reduced_frequencies"]) != a["reduced_frequencies"] or len(
            set(a["reduced_frequencies"])) < 3:
        raise ConfigError("aero.reduced_frequencies: must be increasing, at least 3 values")
    if len(cfg["reference"]["x_ref"]) != 3:
        raise ConfigError("reference.x_ref: must be [x, y, z]")
    _resolve(cfg, base)
    return cfg


def _resolve(cfg: dict[str, Any], base: Path) -> None:
    """Make the file paths absolute; refuse missing files naming the key."""
    def one(key: str, value: str) -> str:
        p = (base / value).resolve()
        if not p.is_file():
            raise ConfigError(f"{key}: no such file {value!r} (looked for {p})")
        return str(p)

    s, a = cfg["structure"], cfg["aero"]
    s["matrices"] = one("structure.matrices", s["matrices"])
    s["bulk"] = [one(f"structure.bulk[{i}]", v) for i, v in enumerate(s["bulk"])]
    for key in ("caero", "aesurf", "aelist"):
        a[key] = [one(f"aero.{key}[{i}]", v) for i, v in enumerate(a[key])]
    if a["camber_twist"] is not None:
        a["camber_twist"] = one("aero.camber_twist", a["camber_twist"])
    cfg["monitoring"]["stations"] = one("monitoring.stations", cfg["monitoring"]["stations"])
