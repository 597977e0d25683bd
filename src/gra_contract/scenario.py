"""Scenario files: what one run of the bench does.

A scenario is a YAML file (see ``bringup/scenarios/``) giving the duration and step rate, the seed,
the reference command r = [theta_r, alpha_r] (Section 5), the gust, sensor noise, the actuator
faults to inject (with their simulated start times) and optional off-design plant perturbations
(the paper's E·d model uncertainty).  Numbers are SI; strings with units (``"5deg"``) are accepted
where the key's dimension allows them (:mod:`gra_contract.units`: a ``start_time`` of ``"5deg"``
is refused).  The schema is the dataclasses below, read by :func:`gra_contract.config.load`;
the step grid is bounded: 0 < duration <= 3600 s, 10 Hz <= rate <= 5000 Hz, and every fault
must take effect before the run ends.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, make_dataclass, replace
from pathlib import Path
from typing import Any

from gra_contract.config import ConfigError, load, load_yaml, setting
from gra_contract.topics import FAULT_KINDS, SENSOR_FIELDS, SURFACES

#: Bundled scenarios (the project is installed editable, so the source tree is at hand).
SCENARIO_DIR = Path(__file__).resolve().parents[2] / "bringup" / "scenarios"

#: Default white sensor-noise standard deviations (SI), one per Table 3 sensor.  Chosen as
#: typical of air-data/inertial sensors on a transport aircraft: small next to the gust response
#: but enough to exercise the estimators' robustness.
DEFAULT_NOISE_STD: dict[str, float] = {
    "z": 0.01, "theta": math.radians(0.01), "q": math.radians(0.02), "alpha": math.radians(0.02),
    "a_z": 0.02, "n_z": 0.02 / 9.80665, "z_wing": 0.002, "theta_wing": math.radians(0.01),
    "a_z_wing": 0.05, "alpha_nose": math.radians(0.02),
}
CONTROLLERS: tuple[str, ...] = ("ftc", "sof", "ol")
#: Dimension of each sensor's noise standard deviation (``n_z`` is a load factor, in g).
SENSOR_DIMS: dict[str, str | None] = {
    "z": "length", "theta": "angle", "q": "angular_rate", "alpha": "angle",
    "a_z": "acceleration", "n_z": None, "z_wing": "length", "theta_wing": "angle",
    "a_z_wing": "acceleration", "alpha_nose": "angle",
}


class ScenarioError(ConfigError):
    """A scenario file or override is invalid; the message names the key."""


def fault_value_dim(fields: Mapping[str, Any]) -> str:
    """Dimension of a fault's ``value``: the effectiveness of an LOE, else a lock angle."""
    return "fraction" if fields.get("kind") == "loe" else "angle"


@dataclass(frozen=True)
class FaultEvent:
    """One fault to inject: the fields of ``gra_interfaces/srv/InjectFault`` (SI units).

    A plain record: :func:`gra_contract.config.load` checks a scenario's entries by the field
    rules below (``gra_faults.faults.FaultSpec`` checks a request by the same rules).
    """

    surface: str = setting(choices=SURFACES)
    kind: str = setting(choices=tuple(FAULT_KINDS))
    value: float = setting(0.0, dim=fault_value_dim)
    amplitude: float = setting(0.0, dim="angle", ge=0.0)
    frequency: float = setting(0.0, dim="frequency", ge=0.0)
    start_time: float = setting(0.0, dim="time", ge=0.0)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; build it with :func:`load_scenario`."""

    name: str
    duration: float = 10.0
    rate: float = 200.0
    seed: int = 1
    description: str = ""
    theta_r: float = 0.0
    alpha_r: float = 0.0
    gust: dict[str, Any] = field(default_factory=lambda: {"kind": "none"})
    noise_std: tuple[float, ...] = tuple(DEFAULT_NOISE_STD[s] for s in SENSOR_FIELDS)
    faults: tuple[FaultEvent, ...] = ()
    plant_config: str | None = None
    plant_matrices: str | None = None
    perturb: dict[str, float] = field(default_factory=dict)
    actuator: dict[str, float] = field(default_factory=dict)
    observer: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)
    source: str = "<memory>"

    @property
    def dt(self) -> float:
        return 1.0 / self.rate

    @property
    def n_steps(self) -> int:
        """Steps k = 0 .. n_steps-1 cover [0, duration)."""
        return int(round(self.duration * self.rate))

    def with_overrides(self, **changes: Any) -> Scenario:
        """A copy with some fields replaced (e.g. ``rate``, ``duration``) and re-validated."""
        unknown = set(changes) - set(self.__dataclass_fields__)
        if unknown:
            raise ScenarioError(f"unknown scenario field(s): {sorted(unknown)}")
        new = replace(self, **{k: v for k, v in changes.items() if v is not None})
        _check_timing(new.duration, new.rate)
        try:
            _check_fault_times(new.faults, new.duration, new.rate)
        except ScenarioError as exc:
            # A shorter --duration can leave a fault of the file beyond the end: name the file.
            where = f"{self.source}: " if self.source != "<memory>" else ""
            raise ScenarioError(f"{where}{exc}") from None
        return new

    @property
    def file_stem(self) -> str:
        """The name made safe as a file name (:func:`file_stem`)."""
        return file_stem(self.name)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, written into every bag so a run explains itself."""
        d = asdict(self)
        d["faults"] = [asdict(f) for f in self.faults]
        d["noise_std"] = dict(zip(SENSOR_FIELDS, self.noise_std, strict=True))
        return d

    def digest(self) -> str:
        """Stable hash of the scenario contents (not of its file path)."""
        d = self.to_dict()
        d.pop("source", None)
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class _Timing:
    """The file's step grid; bounds keep a typo (``rate: 2``, ``duration: 36000``) from
    starting a run that is useless or never ends."""

    duration: float = setting(10.0, dim="time", gt=0.0, le=3600.0)
    rate: float = setting(200.0, dim="frequency", ge=10.0, le=5000.0)


def _check_timing(duration: float, rate: float) -> None:
    load(_Timing, {"duration": duration, "rate": rate}, error=ScenarioError)
    steps = duration * rate
    if abs(steps - round(steps)) > 1e-6:
        raise ScenarioError(
            f"duration: {duration:g} s is not a whole number of steps at {rate:g} Hz"
        )


def acts_before_end(start_time: float, rate: float, n_steps: int) -> bool:
    """Whether a fault starting at ``start_time`` (s) acts within steps ``0 .. n_steps - 1``.

    It acts from the first step ``k`` with ``k / rate >= start_time`` (to 1e-9 step, the rule
    of ``gra_faults.bank``); compared without rounding, so a huge or infinite time is simply
    too late.
    """
    return start_time * rate - 1e-9 <= n_steps - 1


def _check_fault_times(faults: tuple[FaultEvent, ...], duration: float, rate: float) -> None:
    """Refuse a fault that would take effect only after the last step (it would never act).

    A fault acts from the first step whose time is at or after its start time (the rule of
    ``gra_faults.bank``), and the steps are ``k / rate`` for ``k < duration * rate``.
    """
    n_steps = int(round(duration * rate))
    for i, f in enumerate(faults):
        if not acts_before_end(f.start_time, rate, n_steps):
            raise ScenarioError(
                f"faults[{i}].start_time: {f.start_time:g} s ({f.kind} on {f.surface}) is not "
                f"before the end of the run (last step at t = {(n_steps - 1) / rate:g} s of "
                f"{duration:g} s): the fault would never act"
            )


#: Longest file stem made from a name (file systems allow 255 bytes; room for suffixes).
_STEM_MAX = 120


def file_stem(name: str) -> str:
    """A scenario name usable as one file or folder name: letters, digits and ``-_.`` kept,
    anything else (``/`` included) replaced by ``_``, so ``../../x`` cannot leave a folder."""
    cleaned = "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("._")
    return cleaned[:_STEM_MAX] or "scenario"


@dataclass(frozen=True)
class _Reference:
    theta_r: float = setting(0.0, dim="angle")
    alpha_r: float = setting(0.0, dim="angle")


#: ``noise.std``: one optional standard deviation (>= 0) per sensor, of the sensor's dimension.
_NoiseStd = make_dataclass("_NoiseStd", [
    (name, float | None, setting(None, dim=SENSOR_DIMS[name], ge=0.0)) for name in SENSOR_FIELDS
], frozen=True)


@dataclass(frozen=True)
class _Noise:
    std: _NoiseStd | None = None  # type: ignore[valid-type]
    scale: float = setting(1.0, dim="fraction", ge=0.0)


@dataclass(frozen=True)
class _Plant:
    config: str | None = None
    matrices: str | None = None
    perturb: dict[str, float] | None = setting(None, dim="fraction")


@dataclass(frozen=True, kw_only=True)
class _File(_Timing):
    """The keys of a scenario file (``None`` where YAML leaves a key empty)."""

    name: str = ""
    description: str | None = None
    seed: int = setting(1, ge=0)
    reference: _Reference | None = None
    gust: dict[str, Any] | None = None
    noise: Any = field(default_factory=dict)
    faults: tuple[FaultEvent, ...] | None = None
    plant: _Plant | None = None
    actuator: dict[str, Any] | None = None
    observer: dict[str, Any] | None = None
    controller: dict[str, Any] | None = None


def _noise_std(noise: Any) -> tuple[float, ...]:
    """Per-sensor noise: the defaults, ``std`` overrides, times ``scale``; none if off."""
    if noise in (False, "off", None):
        return (0.0,) * len(SENSOR_FIELDS)
    if not isinstance(noise, Mapping):
        raise ScenarioError(f"noise: expected a mapping, false or 'off', got {noise!r}")
    spec = load(_Noise, noise, "noise", error=ScenarioError)
    given = {k: getattr(spec.std, k, None) for k in SENSOR_FIELDS}
    std = {k: DEFAULT_NOISE_STD[k] if v is None else v for k, v in given.items()}
    return tuple(std[k] * spec.scale for k in SENSOR_FIELDS)


def parse_scenario(data: Any, source: str = "<memory>") -> Scenario:
    """Validate a scenario mapping (as loaded from YAML) and return a :class:`Scenario`.

    Raises
    ------
    ScenarioError
        Naming the offending key, e.g. ``faults[0].kind: must be one of [...]`` (after the
        file name when ``source`` is one).
    """
    try:
        if not isinstance(data, Mapping):
            raise ScenarioError(f"a scenario must be a YAML mapping, got {type(data).__name__}")
        f = load(_File, data, error=ScenarioError)
        if not f.name.strip():
            raise ScenarioError("name: a non-empty string is required")
        _check_timing(f.duration, f.rate)
        _check_fault_times(f.faults or (), f.duration, f.rate)
        gust = f.gust or {"kind": "none"}
        if "kind" not in gust:
            raise ScenarioError(f"gust: expected a mapping with a 'kind', got {gust!r}")
        noise_std = _noise_std(f.noise)
    except ScenarioError as exc:
        raise (ScenarioError(f"{source}: {exc}") if source != "<memory>" else exc) from None
    ref, plant = f.reference or _Reference(), f.plant or _Plant()
    base = Path(source).parent if source != "<memory>" else Path.cwd()
    return Scenario(
        name=f.name.strip(), duration=f.duration, rate=f.rate, seed=f.seed,
        description=f.description or "", theta_r=ref.theta_r, alpha_r=ref.alpha_r, gust=dict(gust),
        noise_std=noise_std, faults=f.faults or (),
        plant_config=None if plant.config is None else str((base / plant.config).resolve()),
        plant_matrices=None if plant.matrices is None else str((base / plant.matrices).resolve()),
        perturb=plant.perturb or {}, actuator=dict(f.actuator or {}),
        observer=dict(f.observer or {}), controller=dict(f.controller or {}), source=source,
    )


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A path as given, or a bare name (``lip``) looked up in ``bringup/scenarios``.

    A path that exists but is no file (a folder, unless a bundled scenario has its name) is
    returned as given, so that the loader says what it is rather than "no such file".
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    if path.exists():
        return path
    known = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
    raise ScenarioError(f"no scenario file {str(name_or_path)!r} (bundled scenarios: {known})")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file (or a bundled scenario by name)."""
    path = resolve_scenario_path(name_or_path)
    data = load_yaml(path, what="scenario", error=ScenarioError)
    return parse_scenario(data, source=str(path))
