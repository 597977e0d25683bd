"""Campaign specs: a base scenario, its axes, the controllers, what to keep and the limits.

A spec is a YAML file (``bringup/campaigns/*.yaml``)::

    name: smoke
    base: normal                 # a bundled scenario or a scenario file (relative to the spec)
    duration: 10 s               # optional overrides of the base scenario
    controllers: [ftc, sof]      # every case is flown by each (paired comparisons)
    through: loop                # loop (monolithic, bit-identical to the graph) | graph
    keep: none                   # none | bags (the .npz of loop runs, the MCAP of graph runs)
    sampling: grid               # grid: every combination; random: `samples` draws
    seed: 1                      # with the case index, seeds every random draw of a case
    gust: {kind: cs25, altitude: 8000 m, t_start: 1 s, F_g: 0.93}   # replaces the base's
    axes:
      gust.H: {start: 9 m, stop: 107 m, step: 10 m}
      fault: [none, {kind: lip, surface: roa, value: [2deg, 5deg]}]
      fault.onset: [2 s, 4 s]
      perturb.stiffness: [-0.05, 0.05]
      noise.seed: per_case
    limits: {rbm: 900 kN*m, rtm: 90 kN*m, nz: 1.0}

A *case* is one combination of axis values; a *run* is a case flown by one controller, run
index ``case * len(controllers) + controller``.  Random cases draw their values from
``numpy.random.default_rng([seed, case])``, so a case is the same whichever worker runs it and
whether or not the others ran.  The file is read by :func:`gra_contract.config.load`; every
case's scenario goes through the scenario loader's checks (timing, fault times), its gust and
faults through the plant's and fault service's own checks, before anything starts.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from gra_contract.config import ConfigError, load, load_yaml, setting
from gra_contract.scenario import (
    CONTROLLERS,
    SCENARIO_DIR,
    FaultEvent,
    Scenario,
    load_scenario,
)
from gra_sil.campaign.axes import (
    AXES,
    FAULT_AXIS,
    PER_CASE,
    FaultCase,
    SpecError,
    ValueSet,
    check_known,
    fault_cases,
    fault_label,
    value_set,
)

__all__ = ["Campaign", "RunSpec", "SpecError", "load_spec", "parse_spec"]

THROUGH = ("loop", "graph")
KEEP = ("none", "bags")
SAMPLING = ("grid", "random")
#: Most runs a campaign may have.
MAX_RUNS = 1_000_000
CAMPAIGN_DIR = SCENARIO_DIR.parent / "campaigns"


@dataclass(frozen=True)
class _Limits:
    """Limit loads for the exceedance probabilities (SI: N·m; n_z in g)."""

    rbm: float | None = setting(None, dim="moment", gt=0.0)
    rtm: float | None = setting(None, dim="moment", gt=0.0)
    nz: float | None = setting(None, gt=0.0)


@dataclass(frozen=True)
class _File:
    """The keys of a campaign spec."""

    name: str = setting()
    base: str = setting()
    description: str | None = None
    duration: float | None = setting(None, dim="time", gt=0.0)
    rate: float | None = setting(None, dim="frequency", gt=0.0)
    controllers: tuple[str, ...] = setting(CONTROLLERS, choices=CONTROLLERS)
    through: str = setting("loop", choices=THROUGH)
    keep: str = setting("none", choices=KEEP)
    sampling: str = setting("grid", choices=SAMPLING)
    samples: int | None = setting(None, ge=1, le=MAX_RUNS)
    seed: int = setting(1, ge=0, le=2**32 - 1)
    gust: dict[str, Any] | None = None
    axes: dict[str, Any] | None = None
    limits: _Limits | None = None
    worst: int = setting(10, ge=1, le=1000)
    timeout: float = setting(600.0, dim="time", gt=0.0)


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: what a worker needs, and the values its row records."""

    index: int
    case: int
    controller: str
    scenario: Scenario
    values: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Campaign:
    """A validated campaign spec (:func:`load_spec`)."""

    name: str
    source: str
    base: Scenario
    controllers: tuple[str, ...]
    through: str
    keep: str
    sampling: str
    samples: int | None
    seed: int
    axes: tuple[tuple[str, ValueSet | tuple[FaultCase, ...]], ...]
    limits: dict[str, float]
    worst: int
    timeout: float
    description: str = ""
    raw: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def n_cases(self) -> int:
        if self.sampling == "random":
            return int(self.samples or 0)
        n = 1
        for _, values in self.axes:
            n *= len(values) if isinstance(values, tuple) else len(values.items)
        return n

    @property
    def n_runs(self) -> int:
        return self.n_cases * len(self.controllers)

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.axes)

    def digest(self) -> str:
        """Hash of what the runs depend on: the spec's contents and the base scenario's."""
        blob = json.dumps({"spec": self.raw, "base": self.base.digest()}, sort_keys=True,
                          default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def where(self, message: str) -> str:
        return f"{self.source}: {message}" if self.source != "<memory>" else message

    # -- expansion -------------------------------------------------------------------------
    def case_values(self, case: int) -> dict[str, Any]:
        """The axis values of case ``case`` (SI; the fault as a :class:`FaultEvent` or None)."""
        rng = np.random.default_rng([self.seed, case])
        if self.sampling == "grid":
            picks = _grid_pick(self.axes, case)
        else:
            picks = [v.draw(rng) if isinstance(v, ValueSet) else v[int(rng.integers(len(v)))]
                     for _, v in self.axes]
        out: dict[str, Any] = {}
        for (name, _), pick in zip(self.axes, picks, strict=True):
            if isinstance(pick, FaultCase):
                out[name] = pick.event(rng)
            elif pick == PER_CASE:
                out[name] = int(rng.integers(2**31))
            else:
                out[name] = pick
        return out

    def case_scenario(self, case: int, values: Mapping[str, Any]) -> Scenario:
        """The base scenario with the case's values applied (re-validated)."""
        return apply_values(self.base, values, f"{self.base.name}-{self.name}-c{case:05d}")

    def run(self, index: int) -> RunSpec:
        """Run ``index`` (case ``index // len(controllers)``)."""
        if not 0 <= index < self.n_runs:
            raise IndexError(f"run {index}: the campaign has runs 0 .. {self.n_runs - 1}")
        case, j = divmod(index, len(self.controllers))
        return list(self.runs(range(case, case + 1)))[j]

    def runs(self, cases: range | None = None) -> Iterator[RunSpec]:
        """Every run, in index order (or those of ``cases``)."""
        for case in cases if cases is not None else range(self.n_cases):
            values = self.case_values(case)
            scenario = self.case_scenario(case, values)
            row = row_values(values)
            for j, controller in enumerate(self.controllers):
                yield RunSpec(case * len(self.controllers) + j, case, controller, scenario, row)


def _grid_pick(axes: tuple[tuple[str, Any], ...], case: int) -> list[Any]:
    """The values of grid case ``case``: the product of the axes, the last varying fastest."""
    sizes = [len(v) if isinstance(v, tuple) else len(v.items) for _, v in axes]
    picks: list[Any] = []
    rest = case
    for (_, values), size in zip(reversed(axes), reversed(sizes), strict=True):
        rest, i = divmod(rest, size)
        picks.append(values[i] if isinstance(values, tuple) else values.items[i])
    return picks[::-1]


def apply_values(base: Scenario, values: Mapping[str, Any], name: str) -> Scenario:
    """``base`` with axis values (SI) applied: gust fields, the fault (replacing the base's
    faults) and its onset, plant perturbations, the noise seed and scale."""
    gust = dict(base.gust)
    perturb = dict(base.perturb)
    faults = base.faults
    seed, noise_std = base.seed, base.noise_std
    if FAULT_AXIS in values:
        event = values[FAULT_AXIS]
        faults = () if event is None else (event,)
    for key, value in values.items():
        group, _, leaf = key.partition(".")
        if group == "gust":
            gust[leaf] = value
        elif group == "perturb":
            perturb[leaf] = value
        elif key == "noise.seed":
            seed = int(value)
        elif key == "noise.scale":
            noise_std = tuple(s * value for s in base.noise_std)
    if "fault.onset" in values:
        faults = tuple(replace(f, start_time=values["fault.onset"]) for f in faults)
    # The case's scenario is the spec's, not the base file's: its messages name no file.
    return base.with_overrides(name=name, gust=gust, perturb=perturb, faults=faults, seed=seed,
                               noise_std=noise_std, source="<memory>")


def row_values(values: Mapping[str, Any]) -> dict[str, Any]:
    """The columns a case's values give its rows: one per axis, the fault split in fields."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        if key != FAULT_AXIS:
            out[key] = value
            continue
        event: FaultEvent | None = value
        out["fault"] = fault_label(event)
        out["fault.kind"] = "none" if event is None else event.kind
        out["fault.surface"] = "" if event is None else event.surface
        for name in ("value", "amplitude", "frequency", "start_time"):
            out[f"fault.{name}"] = float("nan") if event is None else float(getattr(event, name))
    return out


# -- reading --------------------------------------------------------------------------------------
def load_spec(path: str | Path) -> Campaign:
    """Read and validate a campaign spec (a file, or a name in ``bringup/campaigns``).

    Raises
    ------
    SpecError
        One line naming the file and the dotted field, before anything starts.
    """
    p = Path(path)
    if not p.is_file() and (CAMPAIGN_DIR / f"{path}.yaml").is_file():
        p = CAMPAIGN_DIR / f"{path}.yaml"
    elif not p.exists():
        known = ", ".join(sorted(q.stem for q in CAMPAIGN_DIR.glob("*.yaml")))
        raise SpecError(f"{path}: no such campaign spec (bundled: {known})")
    data = load_yaml(p, what="campaign spec", error=SpecError)
    return parse_spec(data, source=str(p))


def parse_spec(data: Any, source: str = "<memory>") -> Campaign:
    """Validate a spec mapping; see the module docstring.

    Raises
    ------
    SpecError
        Naming the file (``source``) and the dotted field.
    """
    try:
        campaign = _parse(data, source)
        check_cases(campaign)
    except ConfigError as exc:
        text = str(exc)
        if source != "<memory>" and not text.startswith(source):
            text = f"{source}: {text}"
        raise SpecError(text) from None
    return campaign


def _parse(data: Any, source: str) -> Campaign:
    if not isinstance(data, Mapping):
        raise SpecError(f"a campaign spec must be a YAML mapping, got {type(data).__name__}")
    f = load(_File, data, error=SpecError)
    if not f.name.strip():
        raise SpecError("name: a non-empty string is required")
    if not f.controllers:
        raise SpecError("controllers: empty list: give at least one of "
                        f"{list(CONTROLLERS)}")
    if len(set(f.controllers)) != len(f.controllers):
        raise SpecError(f"controllers: each at most once, got {list(f.controllers)}")
    random = f.sampling == "random"
    if random and f.samples is None:
        raise SpecError("samples: required with 'sampling: random' (how many cases to draw)")
    if not random and f.samples is not None:
        raise SpecError("samples: only with 'sampling: random' (a grid runs every combination)")
    base = _base_scenario(f, source)
    axes = _axes(f.axes or {}, random, base)
    campaign = Campaign(
        name=f.name.strip(), source=source, base=base, controllers=tuple(f.controllers),
        through=f.through, keep=f.keep, sampling=f.sampling, samples=f.samples, seed=f.seed,
        axes=axes, limits={k: v for k, v in vars(f.limits or _Limits()).items()
                           if v is not None},
        worst=f.worst, timeout=f.timeout, description=f.description or "", raw=dict(data))
    if campaign.n_runs > MAX_RUNS:
        raise SpecError(f"axes: {campaign.n_runs:,} runs; at most {MAX_RUNS:,}")
    return campaign


def _base_scenario(f: _File, source: str) -> Scenario:
    folder = Path(source).parent if source != "<memory>" else Path.cwd()
    candidate = folder / f.base
    try:
        base = load_scenario(candidate if candidate.is_file() else f.base)
    except ConfigError as exc:
        raise SpecError(f"base: {exc}") from None
    try:
        base = base.with_overrides(duration=f.duration, rate=f.rate)
        if f.gust is not None:
            if "kind" not in f.gust:
                raise SpecError(f"gust: expected a mapping with a 'kind', got {f.gust!r}")
            base = base.with_overrides(gust=dict(f.gust))
    except ConfigError as exc:
        text = str(exc).removeprefix(f"{base.source}: ")
        raise SpecError(f"{text} (base scenario {base.source})") from None
    return base


def _axes(raw: Mapping[str, Any], random: bool, base: Scenario
          ) -> tuple[tuple[str, ValueSet | tuple[FaultCase, ...]], ...]:
    check_known(list(raw))
    kind = str(base.gust.get("kind"))
    out: list[tuple[str, Any]] = []
    for name, values in raw.items():
        if name == FAULT_AXIS:
            out.append((name, fault_cases(values, random)))
            continue
        axis = AXES[name]
        if axis.gust_kinds is not None and kind not in axis.gust_kinds:
            raise SpecError(f"axes.{name}: applies to a {' or '.join(axis.gust_kinds)} gust; "
                            f"the campaign's gust is {kind!r} (set gust: {{kind: ...}})")
        vs = value_set(axis, values)
        if vs.uniform is not None and not random:
            raise SpecError(f"axes.{name}: uniform draws need 'sampling: random'")
        out.append((name, vs))
    if "fault.onset" in raw and FAULT_AXIS not in raw and not base.faults:
        raise SpecError("axes.fault.onset: there is no fault to move (no fault axis, and the "
                        f"base scenario {base.name!r} has none)")
    return tuple(out)


def check_cases(campaign: Campaign) -> None:
    """Build every case's scenario and check its gust and faults as a run would, so that a
    spec that cannot run is refused before the first run starts.

    Raises
    ------
    SpecError
        Naming the case, its axis values and the field.
    """
    from gra_faults.runtime import FaultRuntime
    from gra_plant.gust import GustError, make_gust
    from gra_plant.runtime import plant_models
    from gra_sil.loop import schedule_faults

    airspeed = plant_models(replace(campaign.base, perturb={}))[0].airspeed
    seen: set[str] = set()
    for case in range(campaign.n_cases):
        values = campaign.case_values(case)
        try:
            sc = campaign.case_scenario(case, values)
            key = json.dumps([sc.gust, [vars(f) for f in sc.faults], sc.duration],
                             sort_keys=True, default=str)
            if key in seen:
                continue
            seen.add(key)
            make_gust(sc.gust, V=airspeed, dt=sc.dt)
            schedule_faults(FaultRuntime(sc), sc)
        except (ConfigError, GustError) as exc:
            described = ", ".join(f"{k}={_show(v)}" for k, v in row_values(values).items()
                                  if not k.startswith("fault."))
            # The case's values come from the spec, not from the base scenario's file.
            text = str(exc).removeprefix(f"{campaign.base.source}: ")
            raise SpecError(f"case {case} ({described}): {text}") from None


def _show(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)
