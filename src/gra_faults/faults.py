"""Actuator faults of the paper's Table 1 and their equivalent (l_i, f_ai) of Eq. (3).

A fault maps the healthy servo output delta_h of a surface to the position the surface is
driven to (its *target*); the surface then follows the target within the rate limit and the
stops (:func:`gra_design.actuator.follow_target`):

========== ================================= ================ ============
kind       target                            l_i (Eq. 3)      Table 1
========== ================================= ================ ============
none       delta_h                           1                healthy
lip        value (the locked deflection)     0                u_i = const
loe        value * delta_h                   value            u = L u_c
ofc_liquid delta_h + A sin(2 pi f (t - t0))  1                u = u_c + f_l
ofc_solid  A sin(2 pi f (t - t0))            0                u = f_s
========== ================================= ================ ============

The additive part of Eq. (3) is whatever the surface actually does beyond ``l_i delta_h``:
``f_ai = delta - l_i delta_h``, which includes the rate-limited travel to a lock value or the
rate clipping of an OFC.  (A 2 deg, 7 Hz solid OFC needs 2 pi 7 2 = 88 deg/s, so under the
80 deg/s limit it is slightly clipped near its zero crossings.)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from gra_contract.config import load
from gra_contract.scenario import FaultEvent, acts_before_end
from gra_contract.topics import FAULT_KINDS

_OFC = ("ofc_liquid", "ofc_solid")
#: ``start_time`` of a request that means "the next step", whenever it arrives: 0 s, the
#: field's default (an unset ``start_time``), which at the start of a run is the next step
#: anyway.  Any other start time more than one step in the past is refused.
NEXT_STEP = 0.0


class FaultError(ValueError):
    """A fault request or actuator command is refused; the message names the field and value."""


@dataclass(frozen=True)
class FaultSpec:
    """One fault on one surface (the fields of ``gra_interfaces/srv/InjectFault``), SI units.

    Parameters
    ----------
    surface : str
        One of ``SURFACES`` ('roa', 'ria', 're').
    kind : str
        One of ``FAULT_KINDS``: 'none' (clears the surface), 'lip', 'loe', 'ofc_liquid',
        'ofc_solid'.
    value : float or str
        lip: the locked deflection (rad, or e.g. ``"5deg"``); loe: the effectiveness l_i in
        [0, 1] (or e.g. ``"50%"``).
    amplitude : float or str
        OFC amplitude A (rad), >= 0.
    frequency : float or str
        OFC frequency f (Hz), >= 0 (and > 0 for an OFC).
    start_time : float or str
        Simulated time (s) from which the fault applies, >= 0.

    Unit strings must be of the field's dimension (:mod:`gra_contract.units`).

    Raises
    ------
    FaultError
        On an unknown surface or kind, a non-finite number or a unit of the wrong dimension,
        an LOE value outside [0, 1], a negative amplitude, frequency or start time.  The
        limits that depend on the actuator (lock value and OFC amplitude within the stops) are
        checked by :meth:`check_limits`.
    """

    surface: str
    kind: str
    value: float = 0.0
    amplitude: float = 0.0
    frequency: float = 0.0
    start_time: float = 0.0

    def __post_init__(self) -> None:
        # The rules (surface, kind, dimensions, >= 0) are a scenario fault entry's.
        checked = load(FaultEvent, {f.name: getattr(self, f.name) for f in fields(self)},
                       error=FaultError)
        for f in fields(self):
            object.__setattr__(self, f.name, getattr(checked, f.name))
        if self.kind == "loe" and not 0.0 <= self.value <= 1.0:
            raise FaultError(f"value (LOE effectiveness l_i) must be within [0, 1], got "
                             f"{self.value:g}")
        if self.kind in _OFC and self.frequency == 0.0:
            raise FaultError(f"frequency of an {self.kind} fault must be > 0 Hz, got 0.0")

    def check_limits(self, max_deflection: float) -> None:
        """Refuse a lock value or OFC amplitude beyond the surface stops.

        Raises
        ------
        FaultError
            Naming ``value`` or ``amplitude`` and the limit (printed also in degrees).
        """
        lim = float(max_deflection)
        if self.kind == "lip" and abs(self.value) > lim:
            raise FaultError(
                f"value (LIP lock deflection) {self.value:g} rad "
                f"({math.degrees(self.value):.2f} deg) is beyond max_deflection {lim:g} rad "
                f"({math.degrees(lim):.2f} deg)"
            )
        if self.kind in _OFC and self.amplitude > lim:
            raise FaultError(
                f"amplitude (OFC) {self.amplitude:g} rad ({math.degrees(self.amplitude):.2f} "
                f"deg) is beyond max_deflection {lim:g} rad ({math.degrees(lim):.2f} deg)"
            )

    @property
    def code(self) -> int:
        """The kind code carried in ``/gra/faults/truth`` (``FAULT_KINDS``)."""
        return FAULT_KINDS[self.kind]

    @property
    def effectiveness(self) -> float:
        """The l_i of Eq. (3) equivalent to this fault (table in the module docstring)."""
        if self.kind in ("lip", "ofc_solid"):
            return 0.0
        return self.value if self.kind == "loe" else 1.0

    def target(self, delta_h: float, t: float, t0: float) -> float:
        """Position the faulty surface is driven to, given the healthy servo output.

        Parameters
        ----------
        delta_h : float
            Healthy servo output (rad) at time t.
        t : float
            Time (s) the target is for.
        t0 : float
            Time (s) the fault became active: the OFC phase origin.
        """
        if self.kind == "none":
            return delta_h
        if self.kind == "lip":
            return self.value
        if self.kind == "loe":
            return self.value * delta_h
        osc = self.amplitude * math.sin(2.0 * math.pi * self.frequency * (t - t0))
        return delta_h + osc if self.kind == "ofc_liquid" else osc

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form for status messages and bags."""
        return asdict(self)

    def describe(self) -> str:
        """Short human summary, angles in degrees."""
        if self.kind == "none":
            return "healthy"
        if self.kind == "lip":
            return f"lip at {math.degrees(self.value):.2f} deg"
        if self.kind == "loe":
            return f"loe l={self.value:.3g}"
        return f"{self.kind} {math.degrees(self.amplitude):.2f} deg at {self.frequency:.3g} Hz"


def resolve_request(event: FaultEvent, now: float, rate: float, n_steps: int) -> FaultEvent:
    """A fault request as it is to be scheduled: checked, in SI, its start time resolved.

    Parameters
    ----------
    event : FaultEvent
        The request as received (fields of ``gra_interfaces/srv/InjectFault``).
    now : float
        Time (s) of the next step to be taken.
    rate : float
        Step rate (Hz) of the run.
    n_steps : int
        Steps of the run (``0 .. n_steps - 1``).

    Returns
    -------
    FaultEvent
        With SI numbers, and ``start_time = now`` for :data:`NEXT_STEP`.

    Raises
    ------
    FaultError
        If :class:`FaultSpec` refuses the fields, or the start time is after the run's last
        step (the fault would never act).  The limits of the actuators and the start times in
        the past are checked when it is scheduled (:meth:`gra_faults.bank.ActuatorBank.schedule`).
    """
    spec = FaultSpec(surface=event.surface, kind=event.kind, value=event.value,
                     amplitude=event.amplitude, frequency=event.frequency,
                     start_time=event.start_time)
    start = spec.start_time
    if start == NEXT_STEP:
        start = float(now)
    elif not acts_before_end(start, rate, n_steps):
        raise FaultError(f"start_time {start:g} s is after the last step of the run "
                         f"(t = {(n_steps - 1) / rate:g} s): the fault would never act")
    return replace(event, **{**spec.to_dict(), "start_time": start})
