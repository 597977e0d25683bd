"""The axes a campaign may vary, and the value sets they take.

An axis is a dotted name (``gust.H``, ``perturb.stiffness``, ``noise.seed`` ...) with a
dimension and bounds; its values in a spec are one value, a list, an inclusive range
``{start, stop, step}`` or, for random sampling only, ``{uniform: [low, high]}``.  Every value
is read by :func:`gra_contract.config.load` with the axis's rule, so a bad unit or an
out-of-range number is refused with the dotted path of the field (``axes.gust.H[2]: must be in
[9, 107] m, got 120``).  The fault axis is different: its values are fault cases, see
:func:`fault_cases`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, make_dataclass
from typing import Any

import numpy as np

from gra_contract.config import load, setting
from gra_contract.scenario import FaultEvent, ScenarioError
from gra_plant.gust import H_MAX, H_MIN

#: ``noise.seed: per_case`` / ``gust.seed: per_case``: a seed drawn from the campaign seed and
#: the case index (so each case has its own noise or turbulence, the same on every worker).
PER_CASE = "per_case"
#: No axis may have more values than this (a typo such as ``step: 1e-9`` must not fill RAM).
MAX_VALUES = 100_000


class SpecError(ScenarioError):
    """A campaign spec is refused; the message names the file and the dotted field."""


@dataclass(frozen=True)
class Axis:
    """What one axis accepts.

    ``gust_kinds``: the base gust kinds the axis applies to (``None``: any, or not a gust
    axis).  ``per_case``: whether :data:`PER_CASE` is accepted (seeds).
    """

    name: str
    dim: str | None
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    integer: bool = False
    gust_kinds: tuple[str, ...] | None = None
    per_case: bool = False
    unit: str = ""

    @property
    def leaf(self) -> str:
        return self.name.rsplit(".", 1)[-1]

    @property
    def parent(self) -> str:
        return "axes." + self.name.rsplit(".", 1)[0] if "." in self.name else "axes"


_PERTURB = dict(dim="fraction", gt=-0.9, le=10.0)
#: Every axis but ``fault`` (the gradient within CS-25.341(a)'s range).
AXES: dict[str, Axis] = {a.name: a for a in (
    Axis("gust.H", "length", ge=H_MIN, le=H_MAX, gust_kinds=("cs25",), unit="m"),
    Axis("gust.F_g", "fraction", gt=0.0, le=1.0, gust_kinds=("cs25",)),
    Axis("gust.altitude", "length", ge=0.0, le=20000.0, gust_kinds=("cs25",), unit="m"),
    Axis("gust.t_start", "time", ge=0.0,
         gust_kinds=("cs25", "one_minus_cosine"), unit="s"),
    Axis("gust.w0", "speed", gt=0.0, gust_kinds=("one_minus_cosine",), unit="m/s"),
    Axis("gust.L", "length", gt=0.0, gust_kinds=("one_minus_cosine", "von_karman"), unit="m"),
    Axis("gust.sigma", "speed", gt=0.0, gust_kinds=("von_karman",), unit="m/s"),
    Axis("gust.seed", None, ge=0, le=2**32 - 1, integer=True, gust_kinds=("von_karman",),
         per_case=True),
    Axis("fault.onset", "time", ge=0.0, unit="s"),
    Axis("perturb.stiffness", **_PERTURB),
    Axis("perturb.mass", **_PERTURB),
    Axis("perturb.aero", **_PERTURB),
    Axis("noise.seed", None, ge=0, le=2**32 - 1, integer=True, per_case=True),
    Axis("noise.scale", "fraction", ge=0.0, le=100.0),
)}
FAULT_AXIS = "fault"
KNOWN_AXES: tuple[str, ...] = (FAULT_AXIS, *AXES)


@dataclass(frozen=True)
class ValueSet:
    """The values of one axis: discrete ``items`` (grid or random choice), or ``uniform``
    bounds (random draws only)."""

    items: tuple[Any, ...] = ()
    uniform: tuple[float, float] | None = None
    integer: bool = False

    def draw(self, rng: np.random.Generator) -> Any:
        """One value for a random case (uniform draw, or a uniform choice among the items)."""
        if self.uniform is not None:
            lo, hi = self.uniform
            if self.integer:
                return int(rng.integers(int(lo), int(hi) + 1))
            return float(lo + (hi - lo) * rng.random())
        return self.items[int(rng.integers(len(self.items)))]


def inclusive_range(start: float, stop: float, step: float) -> list[float]:
    """``start, start + step, ...`` up to ``stop``, which is always included (9:107:10 gives
    9, 19, ..., 99, 107), the arithmetic of ``gra-sil sweep --H``."""
    values = [float(v) for v in np.arange(start, stop + 1e-9, step)]
    if values[-1] < stop - 1e-9:
        values.append(float(stop))
    return values


def _rule_class(axis: Axis) -> tuple[type, type, type]:
    """Dataclasses that read a list, a range and a uniform interval of ``axis`` by its rule."""
    number = int if axis.integer else float
    bounds = dict(dim=axis.dim, gt=axis.gt, ge=axis.ge, le=axis.le)
    listed = make_dataclass("_List", [(axis.leaf, list[number], setting(**bounds))],
                            frozen=True)
    ranged = make_dataclass("_Range", [
        ("start", number, setting(**bounds)), ("stop", number, setting(**bounds)),
        ("step", number, setting(**({"default": 1} if axis.integer else {}), dim=axis.dim,
                                 gt=0))],
        frozen=True)
    uniform = make_dataclass("_Uniform", [("uniform", tuple[number, number],
                                           setting(**bounds))], frozen=True)
    return listed, ranged, uniform


def value_set(axis: Axis, raw: Any) -> ValueSet:
    """Read the values of ``axis`` as written in the spec (see the module docstring).

    Raises
    ------
    SpecError
        Naming ``axes.<axis>`` (and the item or key) for a bad unit, a value out of the
        axis's bounds, an empty list or range, or too many values.
    """
    where = f"axes.{axis.name}"
    listed, ranged, uniform = _rule_class(axis)
    if isinstance(raw, Mapping):
        if "uniform" in raw:
            lo, hi = load(uniform, raw, where, error=SpecError).uniform
            if not hi > lo:
                raise SpecError(f"{where}.uniform: empty interval [{lo:g}, {hi:g}]: the "
                                f"high end must be above the low end")
            return ValueSet(uniform=(lo, hi), integer=axis.integer)
        r = load(ranged, raw, where, error=SpecError)
        if r.stop < r.start:
            raise SpecError(f"{where}: empty range: stop {r.stop:g} is below start {r.start:g}")
        if (r.stop - r.start) / r.step > MAX_VALUES:
            raise SpecError(f"{where}: the range has more than {MAX_VALUES:,} values "
                            f"(step {r.step:g})")
        items = inclusive_range(r.start, r.stop, r.step)
        return ValueSet(tuple(int(round(v)) for v in items) if axis.integer else tuple(items))
    values = list(raw) if isinstance(raw, list | tuple) else [raw]
    if not values:
        raise SpecError(f"{where}: empty list: give at least one value")
    if len(values) > MAX_VALUES:
        raise SpecError(f"{where}: {len(values):,} values; at most {MAX_VALUES:,}")
    if axis.per_case and PER_CASE in values:
        if len(values) > 1:
            raise SpecError(f"{where}: {PER_CASE!r} stands alone, not in a list of seeds")
        return ValueSet((PER_CASE,))
    items = getattr(load(listed, {axis.leaf: values}, axis.parent, error=SpecError), axis.leaf)
    return ValueSet(tuple(items), integer=axis.integer)


# -- fault cases ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class FaultCase:
    """One entry of the fault axis: a fault with each field one value or a uniform interval
    (SI), or no fault (``fields`` empty)."""

    fields: tuple[tuple[str, Any], ...] = ()
    uniform: tuple[tuple[str, tuple[float, float]], ...] = ()

    @property
    def is_none(self) -> bool:
        return not self.fields

    def event(self, rng: np.random.Generator | None = None) -> FaultEvent | None:
        """The fault of a case (uniform fields drawn from ``rng``), or ``None``."""
        if self.is_none:
            return None
        values = dict(self.fields)
        for name, (lo, hi) in self.uniform:
            if rng is None:
                raise ValueError(f"fault field {name!r} is drawn: a random case needs an rng")
            values[name] = float(lo + (hi - lo) * rng.random())
        return FaultEvent(**values)


def fault_cases(raw: Any, random: bool) -> tuple[FaultCase, ...]:
    """The fault axis: a list of ``none`` and fault mappings.

    Each mapping has the fields of a scenario fault (``surface``, ``kind``, ``value``,
    ``amplitude``, ``frequency``, ``start_time``; units allowed); a field given as a list
    expands the entry into one case per value (several lists: their product), and in random
    campaigns a field may be ``{uniform: [low, high]}``.  Each expanded case is read by the
    scenario loader's own fault rules, so errors read ``axes.fault[2].value: ...``.

    Raises
    ------
    SpecError
        Naming ``axes.fault`` or ``axes.fault[i]`` and the field.
    """
    entries = list(raw) if isinstance(raw, list | tuple) else [raw]
    if not entries:
        raise SpecError("axes.fault: empty list: give at least one case (or 'none')")
    cases: list[FaultCase] = []
    for i, entry in enumerate(entries):
        where = f"axes.fault[{i}]"
        if entry in ("none", None):
            cases.append(FaultCase())
            continue
        if not isinstance(entry, Mapping):
            raise SpecError(f"{where}: must be 'none' or a mapping with surface and kind, "
                            f"got {entry!r}")
        cases.extend(_expand_fault(entry, where, random))
    return tuple(cases)


def _expand_fault(entry: Mapping[str, Any], where: str, random: bool) -> list[FaultCase]:
    lists = {k: v for k, v in entry.items() if isinstance(v, list | tuple)}
    drawn = {k: v for k, v in entry.items() if isinstance(v, Mapping)}
    for key, value in drawn.items():
        if set(value) != {"uniform"} or not isinstance(value["uniform"], list | tuple) \
                or len(value["uniform"]) != 2:
            raise SpecError(f"{where}.{key}: a fault field is one value, a list, or "
                            f"{{uniform: [low, high]}}; got {value!r}")
        if not random:
            raise SpecError(f"{where}.{key}: uniform draws need 'sampling: random'")
    for key, value in lists.items():
        if not value:
            raise SpecError(f"{where}.{key}: empty list")
    out = []
    for combo in itertools.product(*lists.values()):
        fixed = {**entry, **dict(zip(lists, combo, strict=True))}
        lows = {**fixed, **{k: v["uniform"][0] for k, v in drawn.items()}}
        highs = {**fixed, **{k: v["uniform"][1] for k, v in drawn.items()}}
        lo = load(FaultEvent, lows, where, error=SpecError)
        hi = load(FaultEvent, highs, where, error=SpecError)
        for key in drawn:
            if not getattr(hi, key) > getattr(lo, key):
                raise SpecError(f"{where}.{key}.uniform: empty interval: the high end must be "
                                f"above the low end")
        names = [k for k in FaultEvent.__dataclass_fields__ if k not in drawn]
        out.append(FaultCase(
            fields=tuple((k, getattr(lo, k)) for k in names),
            uniform=tuple((k, (getattr(lo, k), getattr(hi, k))) for k in drawn)))
    return out


def fault_label(event: FaultEvent | None) -> str:
    """A short name of a fault for tables: ``lip roa 5°``, ``loe ria 50 %``, ``none``."""
    if event is None:
        return "none"
    if event.kind == "loe":
        size = f"{100 * event.value:.3g} %"
    elif event.kind.startswith("ofc"):
        size = f"{math.degrees(event.amplitude):.3g}° {event.frequency:.3g} Hz"
    elif event.kind == "lip":
        size = f"{math.degrees(event.value):.3g}°"
    else:
        size = ""
    return " ".join(p for p in (event.kind, event.surface, size) if p)


def check_known(names: Sequence[str]) -> None:
    """Refuse an axis name that is not one of :data:`KNOWN_AXES`, naming it."""
    for name in names:
        if name not in KNOWN_AXES:
            raise SpecError(f"axes.{name}: unknown axis (known: {', '.join(KNOWN_AXES)})")
