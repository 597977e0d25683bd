"""The fault's own amplitude of an oscillation that the rate limit clips.

An OFC drives the surface toward a target, ``delta_h + A sin(w (t - t0))`` for a liquid one and
``A sin(w (t - t0))`` for a solid one (Table 1), and the surface follows it within its rate limit
and stops (:func:`gra_design.actuator.follow_target`).  When the target moves faster than
``max_rate`` -- the oscillation alone (``2 pi f A > max_rate``), or the oscillation plus the
surface's own healthy motion -- the surface makes a clipped, lagging wave whose fundamental is
smaller than ``A``.  The sensors see only that motion, so the diagnosis's tone fits estimate its
fundamental: the oscillation as the surface *realised* it.

The map from the fault's amplitude to the realised fundamental is known here: the limits are
the actuator's, and the healthy deflection is the observer's replica ``u_h`` of it, recorded
step by step.  Simulating the follower on the record's own samples gives that map exactly,
healthy motion included, where a describing function of the rate limiter (its gain falls and
its lag grows once the limit is reached; Duda, *J. Guid. Control Dyn.* 20(3), 1997) would
assume a pure sine.  It is inverted by a secant search on the logarithm of the amplitude, the
phase corrected by the fundamental's lag at each step.

The further past the limit, the more of each cycle the surface spends slewing at its rate
limit: its fundamental tends to ``4 / pi`` times the amplitude at which the limit is reached,
whatever ``A`` is, and the realised amplitude tells ``A`` less and less.  A pure sine's slope
``d log|F| / d log A`` is about 0.9 at 1.1 times that amplitude, 0.5 at 1.3 and 0.2 at 1.5
(the healthy motion on top of a liquid one changes these); a relative error of the realised
amplitude becomes ``1 / slope`` times larger in ``A``.  Below :data:`SLOPE_MIN` at the
solution the search reports ``None`` (not identifiable) instead of an amplitude that the
noise on the realised one would make arbitrary.

Plain Python and numpy; no rclpy.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

__all__ = ["SLOPE_MIN", "clipped", "fault_amplitude", "realised"]

#: Smallest slope ``d log|realised| / d log A`` at which ``A`` is reported (module docstring):
#: an error of the realised amplitude is then amplified at most four times.  Set on the
#: identification studies (seeds 1 and 5000, with and without the probe): at 0.5, 14-17 of
#: the 102 OFCs of each were withheld, some that the motion alone had put within 10 %; at
#: 0.25, 8-13, and 0-2 of those reported at the right frequency were off by more than 10 %
#: (worst 13 %).
SLOPE_MIN = 0.25
#: Relative tolerance on the realised fundamental, magnitude and phase (rad).
_TOL = 1e-4
_MAX_ITER = 12
#: Relative step of ``A`` over which the slope at the solution is taken.
_PROBE = 0.02


def _target_base(u_h: np.ndarray, solid: bool) -> np.ndarray:
    return np.zeros_like(u_h) if solid else u_h


def clipped(t: np.ndarray, u_h: np.ndarray, solid: bool, beta: complex, f: float,
            max_step: float, stop: float) -> bool:
    """Whether the surface could not follow the target ``base + Re(beta exp(j 2 pi f t))`` of
    the samples ``t``, starting on it: a step asks for more than ``max_step`` (rad, the rate
    limit times the step) or the target goes past the stops."""
    target = _target_base(u_h, solid) + (beta * np.exp(2j * math.pi * f * t)).real
    return bool(np.any(np.abs(np.diff(target)) > max_step)
                or np.any(np.abs(target) > stop))


def realised(t: np.ndarray, u_h: np.ndarray, start: int, solid: bool, beta: complex, f: float,
             max_step: float, stop: float) -> complex:
    """The fundamental ``alpha`` (``Re(alpha exp(j 2 pi f t))``, least squares over the samples
    from ``start`` on) of the surface's motion less ``u_h`` (liquid) or of the motion itself
    (solid), when the surface follows the target ``base + Re(beta exp(j 2 pi f t))`` from the
    first sample on, within ``max_step`` per step and ``+-stop`` (the bank's
    :func:`gra_design.actuator.follow_target`), from rest at ``u_h[0]``.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times (s), one step apart; the first is the fault's onset.
    u_h : ndarray, shape (n,)
        The surface's healthy deflection at those times (rad).
    start : int
        First sample of the fit (the onset's transient skipped), ``0 <= start < n - 1``.
    solid : bool
    beta : complex
        The fault's oscillation, ``A`` = ``|beta|``.
    f : float
        Frequency (Hz).
    max_step, stop : float
        The rate limit times the step, and the stops (rad).

    Returns
    -------
    complex
        ``alpha``; 0 when the fit's samples cannot resolve a tone at ``f``.
    """
    w = 2.0 * math.pi * f
    base = _target_base(u_h, solid)
    target = (base + (beta * np.exp(1j * w * t)).real).tolist()
    pos = float(u_h[0])
    hi, lo = stop, -stop
    path = []
    append = path.append
    for x in target:  # the follower is a recurrence: plain floats, one pass
        e = x - pos
        pos += max_step if e > max_step else (-max_step if e < -max_step else e)
        pos = hi if pos > hi else (lo if pos < lo else pos)
        append(pos)
    q = np.asarray(path[start:]) - base[start:]
    c, s = np.cos(w * t[start:]), np.sin(w * t[start:])
    # q ~ a c - b s with alpha = a + j b
    G = np.array([[c @ c, -(c @ s)], [-(c @ s), s @ s]])
    if not np.linalg.det(G) > 1e-12 * np.trace(G) ** 2:
        return 0j  # samples that cannot resolve the tone (a few, in phase)
    a, b = np.linalg.solve(G, np.array([c @ q, -(s @ q)]))
    return complex(a, b)


def fault_amplitude(t: np.ndarray, u_h: np.ndarray, start: int, solid: bool, alpha: complex,
                    f: float, max_step: float, stop: float,
                    guess: complex | None = None) -> tuple[float, complex] | None:
    """The fault's own amplitude ``A`` whose clipped motion has the fundamental ``alpha`` over
    the record (module docstring), and the ``beta`` found (``|beta| = A``), or ``None`` when
    ``A`` is not identifiable from it.

    Parameters
    ----------
    t, u_h, start, solid, f, max_step, stop
        As for :func:`realised`.
    alpha : complex
        The realised oscillation the fits estimated (``Re(alpha exp(j 2 pi f t))``, rad).
    guess : complex, optional
        Where to start the search (the previous estimate); default ``alpha``.

    Returns
    -------
    (float, complex) or None
        ``(A, beta)``.  ``A = |alpha|`` exactly when the surface follows the unclipped
        target.

    Raises
    ------
    ValueError
        On arrays of different or too short lengths, a bad ``start``, or limits that are not
        positive.
    """
    t, u_h = np.asarray(t, dtype=float), np.asarray(u_h, dtype=float)
    if t.ndim != 1 or t.shape != u_h.shape or t.size < 3:
        raise ValueError(f"t and u_h: need two 1-D arrays of one length >= 3, got shapes "
                         f"{t.shape} and {u_h.shape}")
    if not 0 <= start < t.size - 1:
        raise ValueError(f"start must be in [0, {t.size - 2}], got {start}")
    if not (max_step > 0.0 and stop > 0.0):
        raise ValueError(f"max_step and stop must be positive, got {max_step!r}, {stop!r}")
    size = abs(alpha)
    if size == 0.0 or not math.isfinite(size):
        return None
    if not clipped(t, u_h, solid, alpha, f, max_step, stop):
        return size, alpha  # the surface follows the target: the realised one is the fault's
    beta = alpha if guess is None or not abs(guess) > 0.0 else complex(guess)
    args = (t, u_h, start, solid)
    prev: tuple[float, float] | None = None  # (log A, log-magnitude error) of the last try
    slope = 1.0
    for _ in range(_MAX_ITER):
        got = realised(*args, beta, f, max_step, stop)
        if got == 0j:
            return None
        err = math.log(abs(got) / size)
        turn = cmath.phase(alpha / got)
        if abs(err) < _TOL and abs(turn) < _TOL:
            break
        log_a = math.log(abs(beta))
        if prev is not None and abs(log_a - prev[0]) > 1e-3:
            # the secant, kept within (0, 1]: clipping only ever flattens the map
            slope = min(max((err - prev[1]) / (log_a - prev[0]), 0.05), 1.0)
        prev = (log_a, err)
        # a step at most doubling A, never past the stops
        log_next = min(log_a - err / slope, log_a + math.log(2.0), math.log(stop))
        beta = cmath.rect(math.exp(log_next), cmath.phase(beta) + turn)
    else:
        return None
    # the local slope at the solution decides (the secant's mixes the phase's steps in)
    up = abs(realised(*args, beta * (1.0 + _PROBE), f, max_step, stop))
    if not (up > 0.0 and math.log(up / abs(got)) / math.log1p(_PROBE) >= SLOPE_MIN):
        return None
    return abs(beta), beta
