"""The three surface actuators with scheduled faults, stepped once per lockstep step.

Per step k (time t, command u_c held over [t, t + dt]) and per surface:

1. the healthy servo advances exactly over the step (:func:`gra_design.actuator.servo_step`),
   giving delta_h at t + dt;
2. the active fault maps delta_h to a target (:meth:`gra_faults.faults.FaultSpec.target`,
   evaluated at t + dt);
3. the physical surface moves toward the target within the rate limit and the stops
   (:func:`gra_design.actuator.follow_target`).

Timing: :meth:`ActuatorBank.step` returns the surface position at the *end* of the step, and the
plant holds it over [t, t + dt].  The command computed from the sensors of step k thus acts on
the plant within the same step, through the servo lag only: the bank adds no sample delay.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gra_contract.topics import SURFACES
from gra_design.actuator import ActuatorError, ActuatorParams, follow_stepper, servo_stepper
from gra_faults.faults import FaultError, FaultSpec

_N = len(SURFACES)


class ActuatorBank:
    """Servos of roa, ria, re plus a per-surface fault schedule.

    Parameters
    ----------
    params : ActuatorParams
        Servo limits and bandwidth, shared by the three surfaces.
    dt : float
        Fixed step (s).
    t0 : float
        Time (s) of the first step; the surfaces start at rest at zero deflection.

    Raises
    ------
    ActuatorError
        On a bad ``params`` type, ``dt`` or ``t0``.
    """

    def __init__(self, params: ActuatorParams, dt: float, t0: float = 0.0) -> None:
        if not isinstance(params, ActuatorParams):
            raise ActuatorError(f"params must be an ActuatorParams, got {type(params).__name__}")
        dt = float(dt)
        if not math.isfinite(dt) or dt <= 0.0:
            raise ActuatorError(f"dt must be a positive finite step in seconds, got {dt:g}")
        self.params = params
        self.dt = dt
        self._servo = servo_stepper(params, dt)
        self._follow = follow_stepper(params, dt)
        self.reset(t0)

    def reset(self, t0: float = 0.0) -> None:
        """Back to rest at time ``t0``: surfaces at zero, no faults, nothing scheduled."""
        t0 = float(t0)
        if not math.isfinite(t0):
            raise ActuatorError(f"t0 must be finite, got {t0:g}")
        self._t0 = t0
        self._t_next = t0
        self._k_last: int | None = None
        # Plain floats: the step works on three values (gra_design.scalar).
        self._healthy = [0.0] * _N
        self._delta = [0.0] * _N
        self._rate = [0.0] * _N
        self._faults = [FaultSpec(s, "none") for s in SURFACES]
        # Per surface, the active fault's truth code and l_i (Eq. 3), read every step.
        self._codes = [(float(f.code), f.effectiveness) for f in self._faults]
        # (surface, spec) of the surfaces with a fault: the others' target is delta_h itself.
        self._faulty: list[tuple[int, FaultSpec]] = []
        self._since: list[float | None] = [None] * _N
        self._pending: list[tuple[float, int, FaultSpec]] = []
        self._serial = 0
        self._truth = [0.0, 1.0, 0.0] * _N

    @property
    def _tol(self) -> float:
        # Step times are sums of float dt's; 1e-9 dt separates "same step" from "next step".
        return 1e-9 * self.dt

    # -- fault schedule ---------------------------------------------------------------------
    def schedule(self, spec: FaultSpec, now: float | None = None) -> float:
        """Validate a fault (or a clear, ``kind='none'``) and schedule it.

        The fault takes effect at the first step whose time is at or after
        ``spec.start_time``; a start time up to one step in the past means the next step.
        Faults on one surface replace each other in order of effective time (on a tie, the
        later request wins).

        Parameters
        ----------
        spec : FaultSpec
        now : float, optional
            Time (s) of the next step to be taken, as the caller sees it; default the bank's
            own clock (``t0`` or the end time of the last step).  The start time is checked
            against it; the effective time is never before the bank's clock (a fault cannot
            act in the past).

        Returns
        -------
        float
            The effective time (s).

        Raises
        ------
        FaultError
            If the spec is invalid for these actuators (lock or amplitude beyond the stops, OFC
            frequency at or above the Nyquist frequency 1 / (2 dt)) or its start time is more
            than one step in the past.  Nothing is changed then.
        """
        if not isinstance(spec, FaultSpec):
            raise FaultError(f"expected a FaultSpec, got {type(spec).__name__}")
        spec.check_limits(self.params.max_deflection)
        nyquist = 0.5 / self.dt
        if spec.kind in ("ofc_liquid", "ofc_solid") and spec.frequency >= nyquist:
            raise FaultError(
                f"frequency {spec.frequency:g} Hz is at or above the Nyquist frequency "
                f"{nyquist:g} Hz of the {self.dt:g} s step"
            )
        if now is None:
            now = self._t_next
        now = float(now)
        if not math.isfinite(now):
            raise FaultError(f"now must be finite, got {now:g}")
        if spec.start_time < now - self.dt - self._tol:
            raise FaultError(
                f"start_time {spec.start_time:g} s is more than one step ({self.dt:g} s) before "
                f"the current time {now:g} s"
            )
        steps = max(0, math.ceil((spec.start_time - now) / self.dt - 1e-9))
        effective = max(now + steps * self.dt, self._t_next)
        self._pending.append((effective, self._serial, spec))
        self._serial += 1
        self._pending.sort(key=lambda item: (item[0], item[1]))
        return effective

    def pending(self) -> list[dict[str, Any]]:
        """Scheduled but not yet active requests, in the order they will take effect."""
        return [{**spec.to_dict(), "effective_time": eff} for eff, _, spec in self._pending]

    def _activate(self, t: float) -> None:
        while self._pending and self._pending[0][0] <= t + self._tol:
            effective, _, spec = self._pending.pop(0)
            i = SURFACES.index(spec.surface)
            self._faults[i] = spec
            self._since[i] = effective
            self._codes[i] = (float(spec.code), spec.effectiveness)
            self._faulty = [(j, f) for j, f in enumerate(self._faults) if f.kind != "none"]

    # -- stepping ---------------------------------------------------------------------------
    def step(self, k: int, t: float, u_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance the three actuators over [t, t + dt] under the held command ``u_cmd``.

        Parameters
        ----------
        k : int
            Step index; must be the previous one plus one.
        t : float
            Step start time (s); must equal ``t0`` for the first step, then the previous plus
            dt (to 1e-6 dt).
        u_cmd : ndarray, shape (3,)
            Commanded deflections of roa, ria, re (rad), finite.

        Returns
        -------
        deflection : ndarray, shape (3,)
            Surface positions at t + dt (rad), to be held by the plant over [t, t + dt].
        rate : ndarray, shape (3,)
            ``(delta_k - delta_{k-1}) / dt`` (rad/s).

        Raises
        ------
        FaultError
            On a malformed or non-finite command, a skipped or repeated step, or a time off the
            step grid.  The bank is unchanged then.
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 0:
            raise FaultError(f"k must be a non-negative integer, got {k!r}")
        u = np.asarray(u_cmd, dtype=float)
        if u.shape != (_N,):
            raise FaultError(f"u_cmd must have shape ({_N},) for {list(SURFACES)}, got {u.shape}")
        self.advance(int(k), float(t), u.tolist())
        return np.array(self._delta), np.array(self._rate)

    def advance(self, k: int, t: float, u: list[float]) -> None:
        """:meth:`step` on plain values: ``k`` an int, ``t`` a float, ``u`` three floats (what
        the fault runtime has at hand).  Results in :attr:`deflection`, :attr:`rate` and
        :meth:`truth`.

        Raises
        ------
        FaultError
            As :meth:`step`, for a skipped or repeated step, a time off the grid or a
            non-finite command; the bank is unchanged then.
        """
        if self._k_last is not None and k != self._k_last + 1:
            raise FaultError(f"step k={k} does not follow the last step k={self._k_last}")
        if not math.isfinite(t) or abs(t - self._t_next) > 1e-6 * self.dt:
            raise FaultError(f"step time t={t:g} s is off the step grid: expected {self._t_next:g}")
        if not math.isfinite(sum(u)):  # one sum; the loop only to name the bad one
            for i, v in enumerate(u):
                if not math.isfinite(v):
                    raise FaultError(f"u_cmd[{i}] ({SURFACES[i]}) is not finite: {v:g}")
        if self._pending:
            self._activate(t)
        dt = self.dt
        healthy = self._servo(self._healthy, u)
        t_end = t + dt
        target = healthy
        if self._faulty:
            target = list(healthy)
            for i, spec in self._faulty:
                since = self._since[i]
                target[i] = spec.target(healthy[i], t_end, t if since is None else since)
        prev = self._delta
        delta = self._follow(prev, target)
        self._rate = [(d - p) / dt for d, p in zip(delta, prev, strict=True)]
        truth = []
        for (code, l_eq), d, h in zip(self._codes, delta, healthy, strict=True):
            truth += (code, l_eq, d - l_eq * h)
        self._truth = truth
        self._healthy, self._delta = healthy, delta
        self._t_next, self._k_last = t_end, k

    # -- read-outs --------------------------------------------------------------------------
    @property
    def deflection(self) -> np.ndarray:
        """Surface positions after the last step (rad)."""
        return np.array(self._delta)

    @property
    def rate(self) -> np.ndarray:
        """``(delta_k - delta_{k-1}) / dt`` of the last step (rad/s)."""
        return np.array(self._rate)

    def last_step(self) -> tuple[list[float], list[float], list[float]]:
        """Deflections, rates and truth of the last step as plain floats (no copies: read,
        do not modify)."""
        return self._delta, self._rate, self._truth

    @property
    def healthy_deflection(self) -> np.ndarray:
        """Healthy servo outputs delta_h after the last step (rad)."""
        return np.array(self._healthy)

    @property
    def time(self) -> float:
        """Time (s) of the next step to be taken."""
        return self._t_next

    def truth(self) -> np.ndarray:
        """Fault truth of the step just taken, shape (9,).

        Per surface, in the order of ``FAULT_TRUTH_FIELDS``: kind code, equivalent
        effectiveness l_i and additive fault ``f_ai = delta - l_i delta_h`` (Eq. 3).
        Before the first step: healthy (0, 1, 0).
        """
        return np.array(self._truth)

    def active(self) -> dict[str, dict[str, Any]]:
        """Current fault of every surface: the FaultSpec fields plus ``since`` (effective time,
        ``None`` if the surface has never been changed) and the kind ``code``."""
        return {
            s: {**spec.to_dict(), "code": spec.code, "since": self._since[i]}
            for i, (s, spec) in enumerate(zip(SURFACES, self._faults, strict=True))
        }

    def describe(self) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """``(active, pending)`` for a status service: one dict per surface (in ``SURFACES``
        order), then one per scheduled request.

        Every dict has the FaultSpec fields and ``effective_time`` (for a surface never changed,
        the start time ``t0``: healthy since then); active ones also carry ``code``.
        """
        active = [
            {**spec.to_dict(), "code": spec.code,
             "effective_time": self._t0 if since is None else since}
            for spec, since in zip(self._faults, self._since, strict=True)
        ]
        return active, self.pending()

    def status(self) -> str:
        """One-line human summary (angles in degrees) of active and pending faults."""
        parts = [f"t={self._t_next:.3f} s"]
        for i, (s, spec) in enumerate(zip(SURFACES, self._faults, strict=True)):
            since = "" if spec.kind == "none" else f" since {self._since[i]:.3f} s"
            parts.append(f"{s}: {spec.describe()}{since}")
        if self._pending:
            queued = ", ".join(
                f"{spec.surface} {spec.describe()} at {eff:.3f} s" for eff, _, spec in self._pending
            )
            parts.append(f"pending: {queued}")
        return " | ".join(parts)
