"""Scenario files: what one run of the bench does.

A scenario is a YAML file (see ``bringup/scenarios/``) giving the duration and step rate, the seed,
the reference command r = [theta_r, alpha_r] (Section 5), the gust, sensor noise, the actuator
faults to inject (with their simulated start times) and optional off-design plant perturbations
(the paper's E·d model uncertainty).  Numbers are SI; strings with units (``"5deg"``) are accepted
wherever an angle or rate is expected.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from gra_contract.topics import FAULT_KINDS, SENSOR_FIELDS, SURFACES
from gra_contract.units import UnitError, parse_quantity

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
_TOP_KEYS = {
    "name", "description", "duration", "rate", "seed", "reference", "gust", "noise", "faults",
    "plant", "actuator", "observer", "controller",
}
_FAULT_KEYS = {"surface", "kind", "value", "amplitude", "frequency", "start_time"}


class ScenarioError(ValueError):
    """A scenario file or override is invalid; the message names the key."""


@dataclass(frozen=True)
class FaultEvent:
    """One fault to inject: the fields of ``gra_interfaces/srv/InjectFault`` (SI units)."""

    surface: str
    kind: str
    value: float = 0.0
    amplitude: float = 0.0
    frequency: float = 0.0
    start_time: float = 0.0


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
        return new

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


def _number(value: Any, where: str, *, minimum: float | None = None) -> float:
    try:
        x = parse_quantity(value, where)
    except UnitError as exc:
        raise ScenarioError(str(exc)) from None
    if minimum is not None and x < minimum:
        raise ScenarioError(f"{where}: must be >= {minimum}, got {value!r}")
    return x


def _check_timing(duration: float, rate: float) -> None:
    if not (math.isfinite(rate) and rate > 0):
        raise ScenarioError(f"rate: must be a positive step rate in Hz, got {rate!r}")
    if not (math.isfinite(duration) and duration > 0):
        raise ScenarioError(f"duration: must be a positive time in s, got {duration!r}")
    steps = duration * rate
    if abs(steps - round(steps)) > 1e-6:
        raise ScenarioError(
            f"duration: {duration} s is not a whole number of steps at {rate} Hz"
        )


def _parse_fault(item: Any, where: str) -> FaultEvent:
    if not isinstance(item, dict):
        raise ScenarioError(f"{where}: expected a mapping with surface, kind, ..., got {item!r}")
    unknown = set(item) - _FAULT_KEYS
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {sorted(unknown)}")
    surface = item.get("surface")
    if surface not in SURFACES:
        raise ScenarioError(f"{where}.surface: must be one of {list(SURFACES)}, got {surface!r}")
    kind = item.get("kind")
    if kind not in FAULT_KINDS:
        raise ScenarioError(f"{where}.kind: must be one of {list(FAULT_KINDS)}, got {kind!r}")
    nums = {
        k: _number(item.get(k, 0.0), f"{where}.{k}")
        for k in ("value", "amplitude", "frequency", "start_time")
    }
    if nums["start_time"] < 0:
        raise ScenarioError(f"{where}.start_time: must be >= 0, got {item.get('start_time')!r}")
    return FaultEvent(surface=surface, kind=kind, **nums)


def parse_scenario(data: Any, source: str = "<memory>") -> Scenario:
    """Validate a scenario mapping (as loaded from YAML) and return a :class:`Scenario`.

    Raises
    ------
    ScenarioError
        Naming the offending key, e.g. ``faults[0].kind: must be one of [...]``.
    """
    if not isinstance(data, dict):
        kind = type(data).__name__
        raise ScenarioError(f"{source}: a scenario must be a YAML mapping, got {kind}")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ScenarioError(f"{source}: unknown key(s) {sorted(unknown)}")
    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(f"{source}: name: a non-empty string is required")
    duration = _number(data.get("duration", 10.0), "duration")
    rate = _number(data.get("rate", 200.0), "rate")
    _check_timing(duration, rate)
    seed = data.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"seed: must be a non-negative integer, got {seed!r}")
    ref = data.get("reference") or {}
    if not isinstance(ref, dict) or set(ref) - {"theta_r", "alpha_r"}:
        raise ScenarioError(f"reference: expected {{theta_r, alpha_r}}, got {ref!r}")
    gust = data.get("gust") or {"kind": "none"}
    if not isinstance(gust, dict) or "kind" not in gust:
        raise ScenarioError(f"gust: expected a mapping with a 'kind', got {gust!r}")
    noise = data.get("noise", {})
    std = dict(DEFAULT_NOISE_STD)
    if noise in (False, "off", None):
        std = dict.fromkeys(SENSOR_FIELDS, 0.0)
    elif isinstance(noise, dict):
        if set(noise) - {"std", "scale"}:
            raise ScenarioError(f"noise: unknown key(s) {sorted(set(noise) - {'std', 'scale'})}")
        scale = _number(noise.get("scale", 1.0), "noise.scale", minimum=0.0)
        for key, val in (noise.get("std") or {}).items():
            if key not in std:
                known = list(SENSOR_FIELDS)
                raise ScenarioError(f"noise.std.{key}: unknown sensor (known: {known})")
            std[key] = _number(val, f"noise.std.{key}", minimum=0.0)
        std = {k: v * scale for k, v in std.items()}
    else:
        raise ScenarioError(f"noise: expected a mapping, false or 'off', got {noise!r}")
    faults_raw = data.get("faults") or []
    if not isinstance(faults_raw, list):
        raise ScenarioError(f"faults: expected a list, got {faults_raw!r}")
    faults = tuple(_parse_fault(f, f"faults[{i}]") for i, f in enumerate(faults_raw))
    plant = data.get("plant") or {}
    if not isinstance(plant, dict) or set(plant) - {"config", "matrices", "perturb"}:
        raise ScenarioError(f"plant: expected keys config, matrices, perturb; got {plant!r}")
    perturb_raw = plant.get("perturb") or {}
    if not isinstance(perturb_raw, dict):
        raise ScenarioError(f"plant.perturb: expected a mapping, got {perturb_raw!r}")
    perturb = {k: _number(v, f"plant.perturb.{k}") for k, v in perturb_raw.items()}
    sections: dict[str, dict[str, Any]] = {}
    for key in ("actuator", "observer", "controller"):
        val = data.get(key) or {}
        if not isinstance(val, dict):
            raise ScenarioError(f"{key}: expected a mapping, got {val!r}")
        sections[key] = dict(val)
    base = Path(source).parent if source != "<memory>" else Path.cwd()

    def _path(p: Any, key: str) -> str | None:
        if p is None:
            return None
        if not isinstance(p, str):
            raise ScenarioError(f"plant.{key}: expected a file path, got {p!r}")
        return str((base / p).resolve())

    return Scenario(
        name=name.strip(), duration=duration, rate=rate, seed=seed,
        description=str(data.get("description", "")),
        theta_r=_number(ref.get("theta_r", 0.0), "reference.theta_r"),
        alpha_r=_number(ref.get("alpha_r", 0.0), "reference.alpha_r"),
        gust=dict(gust), noise_std=tuple(std[s] for s in SENSOR_FIELDS), faults=faults,
        plant_config=_path(plant.get("config"), "config"),
        plant_matrices=_path(plant.get("matrices"), "matrices"), perturb=perturb,
        actuator=sections["actuator"], observer=sections["observer"],
        controller=sections["controller"], source=source,
    )


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A path as given, or a bare name (``lip``) looked up in ``bringup/scenarios``."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    known = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
    raise ScenarioError(f"no scenario file {str(name_or_path)!r} (bundled scenarios: {known})")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file (or a bundled scenario by name)."""
    path = resolve_scenario_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML: {exc}") from None
    return parse_scenario(data, source=str(path))
