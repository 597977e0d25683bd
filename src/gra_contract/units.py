"""Quantities with units in configs and on the command line.

Topics and cores are SI.  People write angles in degrees, so configs and the CLI accept a number
(taken as SI) or a string with a unit, e.g. ``"5deg"``, ``"80 deg/s"``, ``"2deg"``, ``"7Hz"``.
"""

from __future__ import annotations

import math
import re

_FACTORS: dict[str, float] = {
    "": 1.0, "rad": 1.0, "deg": math.pi / 180.0, "rad/s": 1.0, "deg/s": math.pi / 180.0,
    "m": 1.0, "ft": 0.3048, "m/s": 1.0, "kn": 0.514444, "s": 1.0, "ms": 1e-3, "hz": 1.0,
    "%": 0.01, "n*m": 1.0, "nm": 1.0, "kn*m": 1e3, "g": 1.0,
}
_PATTERN = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-z%/*]*)\s*$")


class UnitError(ValueError):
    """A quantity could not be parsed; the message quotes it."""


def parse_quantity(value: float | int | str, what: str = "value") -> float:
    """Convert ``value`` to SI.

    Parameters
    ----------
    value : float, int or str
        A number (already SI) or a string such as ``"5deg"`` or ``"80 deg/s"``.
    what : str
        Name used in the error message.

    Raises
    ------
    UnitError
        If the string is not a number with a known unit, or the number is not finite.
    """
    if isinstance(value, bool):
        raise UnitError(f"{what}: expected a number, got {value!r}")
    if isinstance(value, int | float):
        number = float(value)
    elif isinstance(value, str):
        m = _PATTERN.match(value)
        if not m:
            raise UnitError(f"{what}: cannot read {value!r} as a number with a unit (e.g. '5deg')")
        unit = m.group(2).lower()
        if unit not in _FACTORS:
            known = ", ".join(sorted(u for u in _FACTORS if u))
            raise UnitError(f"{what}: unknown unit {m.group(2)!r} in {value!r} (known: {known})")
        number = float(m.group(1)) * _FACTORS[unit]
    else:
        raise UnitError(f"{what}: expected a number or a string with a unit, got {value!r}")
    if not math.isfinite(number):
        raise UnitError(f"{what}: must be finite, got {value!r}")
    return number
