"""Healthy control-surface servo: first-order lag with rate limit and position saturation.

Each of the three symmetric surfaces (roa, ria, re) is driven by a servo modelled as

.. math::

    \\dot\\delta_h = \\mathrm{clip}\\big(\\omega_a (u_c - \\delta_h), \\pm \\dot\\delta_{max}\\big),
    \\qquad |\\delta_h| \\le \\delta_{max}

with the command u_c held over each step (zero-order hold).  The paper gives the limits
(Section 5: +-30 deg and +-80 deg/s); the lag is this project's choice (see
:class:`ActuatorParams`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gra_contract.config import load, setting, validate


class ActuatorError(ValueError):
    """An actuator parameter or servo argument is invalid; the message names it."""


@dataclass(frozen=True)
class ActuatorParams:
    """Servo parameters shared by the three surfaces (SI; unit strings such as "80deg/s" ok).

    Parameters
    ----------
    bandwidth_hz : float
        Servo bandwidth f_a (Hz); the lag is ``omega_a = 2 pi f_a``.  The default 8 Hz
        (time constant 20 ms) is typical of the electro-hydraulic surface actuators used for
        gust-load alleviation: fast enough for the short-period and first wing-bending modes,
        slow next to the 200 Hz step rate.
    max_deflection : float
        Position saturation (rad), default 30 deg (paper, Section 5).
    max_rate : float
        Rate limit (rad/s), default 80 deg/s (paper, Section 5).

    Raises
    ------
    ActuatorError
        If a value is not a positive finite number of its dimension (the message names the
        field).
    """

    bandwidth_hz: float = setting(8.0, dim="frequency", gt=0.0)
    max_deflection: float = setting(math.radians(30.0), dim="angle", gt=0.0)
    max_rate: float = setting(math.radians(80.0), dim="angular_rate", gt=0.0)

    def __post_init__(self) -> None:
        validate(self, error=ActuatorError)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ActuatorParams:
        """Build from a scenario's ``actuator`` section; unknown keys raise ActuatorError."""
        return load(cls, values, "actuator", error=ActuatorError)

    @property
    def omega(self) -> float:
        """Servo lag omega_a = 2 pi bandwidth_hz (rad/s)."""
        return 2.0 * math.pi * self.bandwidth_hz


def servo_step(
    delta: np.ndarray, command: np.ndarray, params: ActuatorParams, dt: float
) -> np.ndarray:
    """Exact response of the rate-limited, saturated lag over one step of held command.

    With error ``e = u_c - delta`` and ``e* = max_rate / omega`` (the error below which the
    lag is slower than the rate limit), the motion over ``dt`` is:

    * ``|e| <= e*``: linear lag, ``delta <- u_c + (delta - u_c) exp(-omega dt)``;
    * otherwise the surface moves at the rate limit for ``t1 = (|e| - e*) / max_rate``; if
      ``t1 >= dt`` the step change is ``max_rate dt`` (the step change is thus never above
      the rate limit), else the remaining ``dt - t1`` follows the lag from error ``e*``.

    This is the exact piecewise solution, so the rate limit holds in discrete time without a
    separate clip, and a step that leaves the rate limit mid-way is not over- or under-shot.
    The motion is monotone toward ``u_c``, so clipping the end point to ``+-max_deflection``
    is the exact saturated response (a command beyond the stop parks the surface on it).

    Parameters
    ----------
    delta, command : ndarray
        Current servo positions and held commands (rad), same shape.
    params : ActuatorParams
    dt : float
        Step (s), > 0.

    Returns
    -------
    ndarray
        Positions at the end of the step (rad).
    """
    delta = np.asarray(delta, dtype=float)
    command = np.asarray(command, dtype=float)
    if delta.shape != command.shape:
        raise ActuatorError(f"delta shape {delta.shape} differs from command {command.shape}")
    out = servo_floats(delta.ravel().tolist(), command.ravel().tolist(), params, _step(dt))
    return np.array(out).reshape(delta.shape)


def servo_floats(delta: list[float], command: list[float], params: Any,
                 dt: float) -> list[float]:
    """:func:`servo_step` on plain floats, unchecked (:func:`servo_stepper` for a loop)."""
    return servo_stepper(params, dt)(delta, command)


def servo_stepper(params: Any, dt: float) -> Callable[[list[float], list[float]], list[float]]:
    """:func:`servo_step` as a per-step function of plain floats, its constants computed once:
    ``advance(delta, command) -> new delta`` (three surfaces: scalar arithmetic is several
    times faster than numpy on 3-vectors).  ``params`` is an :class:`ActuatorParams` or
    anything with ``omega``, ``max_rate`` and ``max_deflection``."""
    w, rate, stop = float(params.omega), float(params.max_rate), float(params.max_deflection)
    e_star, lag, full = rate / w, math.expm1(-w * dt), rate * dt
    expm1, copysign = math.expm1, math.copysign

    def advance(delta: list[float], command: list[float]) -> list[float]:
        # Comparisons written out (no abs, min, max calls): the same floats, NaN included.
        out = []
        for d, u in zip(delta, command, strict=True):
            err = u - d
            if -e_star <= err <= e_star:  # linear lag
                x = d - err * lag
            else:  # at the rate limit for t1, then (if t1 < dt) the lag from e*
                mag = abs(err)
                t1 = (mag - e_star) / rate
                travel = full if t1 >= dt else (mag - e_star) - e_star * expm1(-w * (dt - t1))
                x = d + copysign(travel, err)
            out.append(stop if x > stop else (-stop if x < -stop else x))
        return out

    return advance


def follow_target(
    previous: np.ndarray, target: np.ndarray, params: ActuatorParams, dt: float
) -> np.ndarray:
    """Physical surface position after a step toward ``target``, within the hard limits.

    ``delta_k = clip(delta_{k-1} + clip(target - delta_{k-1}, +-max_rate dt), +-max_deflection)``:
    whatever a fault asks for (a lock value, an oscillation), the surface can move no faster
    than the rate limit and no further than the stops.
    """
    previous = np.asarray(previous, dtype=float)
    target = np.broadcast_to(np.asarray(target, dtype=float), previous.shape)
    out = follow_floats(previous.ravel().tolist(), target.ravel().tolist(), params, _step(dt))
    return np.array(out).reshape(previous.shape)


def follow_floats(previous: list[float], target: list[float], params: ActuatorParams,
                  dt: float) -> list[float]:
    """:func:`follow_target` on plain floats, unchecked (:func:`follow_stepper` for a loop)."""
    return follow_stepper(params, dt)(previous, target)


def follow_stepper(params: ActuatorParams,
                   dt: float) -> Callable[[list[float], list[float]], list[float]]:
    """:func:`follow_target` as a per-step function of plain floats, its limits computed
    once: ``move(previous, target) -> new positions``."""
    step = params.max_rate * dt
    stop = params.max_deflection

    def move(previous: list[float], target: list[float]) -> list[float]:
        out = []
        for p, t in zip(previous, target, strict=True):
            # clip(x, lo, hi) of gra_design.scalar written out (bounds are numbers, lo < hi)
            c = t - p
            x = p + (-step if c < -step else (step if c > step else c))
            out.append(-stop if x < -stop else (stop if x > stop else x))
        return out

    return move


def _step(dt: float) -> float:
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise ActuatorError(f"dt must be a positive number of seconds, got {dt!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise ActuatorError(f"dt must be a positive finite step in seconds, got {value:g}")
    return value
