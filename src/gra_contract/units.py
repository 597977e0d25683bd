"""Quantities with units in configs and on the command line, checked by dimension.

Topics and cores are SI.  People write angles in degrees, so configs and the CLI accept a number
(taken as SI of the quantity asked for) or a string with a unit, e.g. ``"5deg"``, ``"80 deg/s"``,
``"7Hz"``.  Units are case-sensitive (``kN`` is a kilonewton, ``kn`` a knot; ``nm`` is not a
newton-metre) and every unit has a dimension: a string whose unit is of another dimension than
the one the field expects is refused (a start time of ``"5deg"`` is an error, not 0.087 s).

=============== ===================== ===================================================
dimension       SI unit               accepted units (factor to SI)
=============== ===================== ===================================================
angle           rad                   rad, deg (pi/180)
angular_rate    rad/s                 rad/s, deg/s (pi/180)
length          m                     m, ft (0.3048), km (1000)
speed           m/s                   m/s, kn (1852/3600), km/h (1/3.6)
time            s                     s, ms (0.001)
frequency       Hz                    Hz
fraction        (none)                %, (0.01); a plain number is a fraction
moment          N*m                   N*m, N·m, Nm, kN*m, kN·m, kNm (1000)
force           N                     N, kN (1000)
acceleration    m/s^2                 m/s^2, g (9.80665, standard gravity)
=============== ===================== ===================================================

``dim=None`` asks for a dimensionless number: only plain numbers (or numeric strings) pass.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Dimension:
    """A physical dimension: how messages name it, its SI unit and its accepted units."""

    phrase: str
    si: str
    units: dict[str, float]


#: The unit table (see the module docstring).  Keys are the ``dim`` names callers pass.
DIMENSIONS: dict[str, Dimension] = {
    "angle": Dimension("an angle", "rad", {"rad": 1.0, "deg": _DEG}),
    "angular_rate": Dimension("an angular rate", "rad/s", {"rad/s": 1.0, "deg/s": _DEG}),
    "length": Dimension("a length", "m", {"m": 1.0, "ft": 0.3048, "km": 1e3}),
    "speed": Dimension("a speed", "m/s", {"m/s": 1.0, "kn": 1852.0 / 3600.0,
                                          "km/h": 1.0 / 3.6}),
    "time": Dimension("a time", "s", {"s": 1.0, "ms": 1e-3}),
    "frequency": Dimension("a frequency", "Hz", {"Hz": 1.0}),
    "fraction": Dimension("a fraction", "", {"%": 0.01}),
    "moment": Dimension("a moment", "N*m", {
        "N*m": 1.0, "N·m": 1.0, "Nm": 1.0, "kN*m": 1e3, "kN·m": 1e3, "kNm": 1e3,
    }),
    "force": Dimension("a force", "N", {"N": 1.0, "kN": 1e3}),
    "acceleration": Dimension("an acceleration", "m/s^2", {"m/s^2": 1.0, "g": 9.80665}),
}
#: Unit -> its dimension name, over the whole table (no unit belongs to two dimensions).
_UNIT_DIM: dict[str, str] = {u: name for name, d in DIMENSIONS.items() for u in d.units}
_PATTERN = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


class UnitError(ValueError):
    """A quantity could not be parsed or has the wrong dimension; the message quotes it."""


def check_dimension(dim: str | None) -> None:
    """Refuse a ``dim`` that is not a key of :data:`DIMENSIONS` (nor ``None``).

    Raises
    ------
    ValueError
        Naming the bad dimension and the known ones (a programming error, not a user's).
    """
    if dim is not None and dim not in DIMENSIONS:
        raise ValueError(f"unknown dimension {dim!r} (known: {', '.join(DIMENSIONS)})")


def expected(dim: str | None) -> str:
    """How messages name what ``dim`` wants, e.g. ``'a time (s, ms)'``."""
    if dim is None:
        return "a plain number"
    d = DIMENSIONS[dim]
    return f"{d.phrase} ({', '.join(d.units)})"


def si_unit(dim: str | None) -> str:
    """The SI unit of ``dim`` with a leading space (``' s'``), or ``''`` for none."""
    unit = DIMENSIONS[dim].si if dim is not None else ""
    return f" {unit}" if unit else ""


def parse_quantity(value: float | int | str, what: str, dim: str | None) -> float:
    """Convert ``value`` to SI, checking that it is of dimension ``dim``.

    Parameters
    ----------
    value : float, int or str
        A number (taken as SI of ``dim``) or a string such as ``"5deg"`` or ``"80 deg/s"``.
    what : str
        The field's name, at the start of any error message.
    dim : str or None
        A key of :data:`DIMENSIONS` (``"angle"``, ``"time"`` ...), or ``None`` for a plain
        dimensionless number.

    Raises
    ------
    UnitError
        If the string is not a number with a known unit, the unit is of another dimension
        (``faults[0].start_time: '5deg' is an angle; expected a time (s, ms)``), or the number
        is not finite.
    """
    check_dimension(dim)
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise UnitError(f"{what}: expected {expected(dim)}, got {value!r}")
    if isinstance(value, str):
        number = _parse_text(value, what, dim)
    else:
        number = float(value)
    if not math.isfinite(number):
        raise UnitError(f"{what}: must be finite, got "
                        f"{format(value, 'g') if isinstance(value, float) else repr(value)}")
    return number


def _parse_text(text: str, what: str, dim: str | None) -> float:
    m = _PATTERN.match(text)
    if not m:
        raise UnitError(f"{what}: cannot read {text!r} as a number with a unit; expected "
                        f"{expected(dim)}")
    unit = m.group(2)
    if not unit:
        return float(m.group(1))
    if unit not in _UNIT_DIM:
        near = [u for u in _UNIT_DIM if u.lower() == unit.lower()]
        hint = f" (units are case-sensitive: did you mean {near[0]!r}?)" if near else ""
        raise UnitError(f"{what}: unknown unit {unit!r} in {text!r}{hint}; expected "
                        f"{expected(dim)}")
    if _UNIT_DIM[unit] != dim:
        phrase = DIMENSIONS[_UNIT_DIM[unit]].phrase
        raise UnitError(f"{what}: {text!r} is {phrase}; expected {expected(dim)}")
    return float(m.group(1)) * DIMENSIONS[dim].units[unit]
