"""The fault's own amplitude of an oscillation that the rate limit clips.

An OFC drives the surface toward a target, ``delta_h + A sin(w (t - t0))`` for a liquid one and
``A sin(w (t - t0))`` for a solid one (Table 1), and the surface follows it within its rate limit
and stops (:func:`gra_design.actuator.follow_target`).  When the target moves faster than
``max_rate`` -- the oscillation alone (``2 pi f A > max_rate``), or the oscillation plus the
surface's own healthy motion -- the surface makes a clipped, lagging wave whose fundamental is
smaller than ``A``.  The sensors see only that motion, so the diagnosis's tone fits estimate its
fundamental: the oscillation as the surface *realised* it.

The map from the fault's oscillation to the motion is known here: the limits are the
actuator's, and the healthy deflection is the observer's replica ``u_h`` of it, recorded step by
step.  Simulating the follower on the record's own samples gives that map exactly, healthy motion
included, where a describing function of the rate limiter (its gain falls and its lag grows once
the limit is reached; Duda, *J. Guid. Control Dyn.* 20(3), 1997) would assume a pure sine.

Two inversions of it:

* :func:`fault_amplitude` matches the fundamental alone: a secant search on the logarithm of
  the amplitude, the phase corrected by the fundamental's lag at each step.  Past the limit the
  fundamental tends to ``4 / pi`` times the amplitude at which the limit is reached, whatever
  ``A`` is (a pure sine's slope ``d log|F| / d log A`` is about 0.9 at 1.1 times that
  amplitude, 0.5 at 1.3 and 0.2 at 1.5), so an error of the realised amplitude grows ``1 /
  slope`` times in ``A``.  It is the start of the second.
* :func:`waveform_fit` fits the whole simulated deflection error, through the estimator, to
  ``d_hat`` (nonlinear output-error least squares, Ljung, *System Identification*, 2nd ed.,
  1999, Sec. 7.3).  Past the limit the waveform still changes with ``A`` where its fundamental
  hardly does: the surface slews for longer each cycle, turns at other instants, and leaves
  more of its healthy motion (a probing signal's, the gust response) undone, which shows in
  ``d_hat`` at those frequencies.  Its Gauss-Newton covariance says how well ``A`` is known:
  when the clipping makes the deviation of ``log A`` more than :data:`AMPLIFICATION_MAX` times
  the one the same oscillation would have unclipped, the diagnosis withholds ``A``.  A solid
  OFC's motion holds no healthy motion to lose; past the limit its waveform adds only the
  instants at which the slewing turns, whose likelihood is not smooth in ``A``, so its ``A``
  is reported only where the fundamental's slope is at least :data:`SLOPE_MIN` too.

Plain Python and numpy; no rclpy.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

__all__ = ["AMPLIFICATION_MAX", "SLOPE_MIN", "WaveFit", "clipped", "fault_amplitude", "follow",
           "realised", "slope", "waveform_fit"]

#: Largest factor by which the clipping may multiply the standard deviation of ``log A``
#: (:func:`waveform_fit`, against the same oscillation unclipped) for the diagnosis to report
#: ``A``: an error of the motion made at most four times larger, the bound that the
#: fundamental's slope ``d log|F| / d log A`` of 0.25 set before the whole waveform was
#: fitted.
AMPLIFICATION_MAX = 4.0
#: Relative tolerance on the realised fundamental, magnitude and phase (rad).
_TOL = 1e-4
_MAX_ITER = 12
#: Smallest slope ``d log|F| / d log A`` of the fundamental at which a *solid* OFC's ``A`` is
#: reported (module docstring): an error of the motion made at most four times larger.  Its
#: motion holds no healthy motion, and what its waveform adds to the fundamental past the
#: limit, the instants at which the slewing turns, gives a likelihood that is not smooth
#: in ``A``: the Gauss-Newton deviation then understates the error (2.6 % against 17.7 %
#: off, a 3 deg solid OFC at 8.2 Hz in the identification study).
SLOPE_MIN = 0.25
#: Relative step of ``A`` over which that slope is taken.
_PROBE = 0.02
#: :func:`waveform_fit`: iterations, the forward-difference step of ``log A`` and the phase,
#: and the relative gain of a step below which it stops (0.01 % of the residual: a few
#: thousandths of a log-likelihood unit), with steps within ten differences.
_LM_ITER = 10
_LM_STEP = 1e-4
_LM_TOL = 1e-4


class WaveFit(NamedTuple):
    """:func:`waveform_fit`'s result."""

    beta: complex  # the fault's oscillation, Re(beta exp(j 2 pi f t)) (rad)
    f: float  # its frequency (Hz)
    rss: float  # residual sum of squares of the observations
    misfit: float  # the same per observation (noise variances: about 1 when it fits)
    std: float  # standard deviation of log A (Gauss-Newton, times noise_dof)
    std_free: float  # the same, were the oscillation not clipped (the tone's least squares)


def _target_base(u_h: np.ndarray, solid: bool) -> np.ndarray:
    return np.zeros_like(u_h) if solid else u_h


def _target(t: np.ndarray, u_h: np.ndarray, solid: bool, beta: complex, f: float) -> np.ndarray:
    """What the OFC asks of the surface at ``t``: ``base + Re(beta exp(j 2 pi f t))``."""
    return _target_base(u_h, solid) + (beta * np.exp(2j * math.pi * f * t)).real


def clipped(t: np.ndarray, u_h: np.ndarray, solid: bool, beta: complex, f: float,
            max_step: float, stop: float) -> bool:
    """Whether the surface could not follow the target ``base + Re(beta exp(j 2 pi f t))`` of
    the samples ``t``, starting on it: a step asks for more than ``max_step`` (rad, the rate
    limit times the step) or the target goes past the stops."""
    target = _target(t, u_h, solid, beta, f)
    return bool(np.any(np.abs(np.diff(target)) > max_step)
                or np.any(np.abs(target) > stop))


def follow(t: np.ndarray, u_h: np.ndarray, solid: bool, beta: complex, f: float,
           max_step: float, stop: float) -> np.ndarray:
    """The surface's positions at ``t`` (rad) when it follows the target ``base + Re(beta
    exp(j 2 pi f t))`` (``base`` = ``u_h`` for a liquid OFC, 0 for a solid one) within
    ``max_step`` per step and ``+-stop``, from rest at ``u_h[0]``: the bank's
    :func:`gra_design.actuator.follow_target`, sample by sample."""
    target = _target(t, u_h, solid, beta, f).tolist()
    pos = float(u_h[0])
    hi, lo = stop, -stop
    path = []
    append = path.append
    for x in target:  # the follower is a recurrence: plain floats, one pass
        e = x - pos
        pos += max_step if e > max_step else (-max_step if e < -max_step else e)
        pos = hi if pos > hi else (lo if pos < lo else pos)
        append(pos)
    return np.asarray(path)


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
    path = follow(t, u_h, solid, beta, f, max_step, stop)
    q = path[start:] - base[start:]
    c, s = np.cos(w * t[start:]), np.sin(w * t[start:])
    # q ~ a c - b s with alpha = a + j b
    G = np.array([[c @ c, -(c @ s)], [-(c @ s), s @ s]])
    if not np.linalg.det(G) > 1e-12 * np.trace(G) ** 2:
        return 0j  # samples that cannot resolve the tone (a few, in phase)
    a, b = np.linalg.solve(G, np.array([c @ q, -(s @ q)]))
    return complex(a, b)


def fault_amplitude(t: np.ndarray, u_h: np.ndarray, start: int, solid: bool, alpha: complex,
                    f: float, max_step: float, stop: float) -> tuple[float, complex] | None:
    """The fault's own amplitude ``A`` whose clipped motion has the fundamental ``alpha`` over
    the record (module docstring), and the ``beta`` found (``|beta| = A``): the search's last
    iterate when it does not converge (the fundamental may be beyond what any ``A`` gives);
    ``None`` when the samples cannot resolve the tone.

    Parameters
    ----------
    t, u_h, start, solid, f, max_step, stop
        As for :func:`realised`.
    alpha : complex
        The realised oscillation the fits estimated (``Re(alpha exp(j 2 pi f t))``, rad); the
        search starts from it.

    Returns
    -------
    (float, complex) or None
        ``(A, beta)``.  ``A = |alpha|`` exactly when the surface follows the unclipped
        target.  How well the fundamental tells ``A`` is not judged here (module docstring).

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
    beta = alpha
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
    return abs(beta), beta


def slope(t: np.ndarray, u_h: np.ndarray, start: int, solid: bool, beta: complex, f: float,
          max_step: float, stop: float) -> float:
    """``d log|F| / d log A`` of the realised fundamental ``F`` at ``beta`` (arguments as for
    :func:`realised`): 1 where the surface follows, toward 0 far past the rate limit."""
    here = abs(realised(t, u_h, start, solid, beta, f, max_step, stop))
    up = abs(realised(t, u_h, start, solid, beta * (1.0 + _PROBE), f, max_step, stop))
    if not (here > 0.0 and up > 0.0):
        return 0.0
    return math.log(up / here) / math.log1p(_PROBE)


def waveform_fit(t: np.ndarray, u_h: np.ndarray, start: int, solid: bool, beta: complex,
                 f: float, max_step: float, stop: float, observed: np.ndarray,
                 respond: Callable[[np.ndarray], np.ndarray], noise_dof: float = 1.0,
                 iterations: int | None = None) -> WaveFit | None:
    """The fault's oscillation (``beta``, ``f``) whose clipped motion best explains what was
    observed, by nonlinear least squares on the whole waveform (module docstring):
    Levenberg-Marquardt (Marquardt, *J. SIAM* 11(2), 1963) on ``log A``, the phase at the
    middle of the fit and ``f``, the Jacobian by forward differences of the simulated
    follower.

    The whole deflection error ``d = motion - u_h`` enters, not only its fundamental.  The
    frequency is fitted too: a tone fitted to the clipped motion can sit a per cent off, and
    over ten or twenty cycles that distorts the waveform enough to bias ``A`` by tens of per
    cent.

    Parameters
    ----------
    t, u_h, solid, max_step, stop
        As for :func:`realised` (``t`` from one sample before the onset).
    start : int
        First sample of ``t`` that ``observed`` holds (the onset's transient skipped).
    beta, f : complex, float
        Where the search starts (:func:`fault_amplitude`).
    observed : ndarray, shape (n - start, m)
        The observations from ``start`` on (``d_hat`` whitened: unit noise variance).
    respond : callable
        ``respond(d)`` (``d`` of shape (n,), zero before ``t[0]``) -> shape (n, m): the
        noise-free observations that ``d`` gives (``d_hat`` through the estimator,
        :meth:`gra_observer.fault_response.FaultResponse.kernel`, whitened alike).
    noise_dof : float
        Correlated samples that count as one (the diagnosis's): the residual's variance is
        that many times a white one's.
    iterations : int, optional
        Most Levenberg-Marquardt steps (default ten; fewer from a start that is already
        close: the previous evaluation's estimate, which the next one refines further).

    Returns
    -------
    WaveFit or None
        ``None`` if the fit is not finite.

    Raises
    ------
    ValueError
        If ``observed`` does not have ``n - start`` rows, or ``beta`` or ``f`` is not
        positive.
    """
    observed = np.asarray(observed, dtype=float)
    if observed.ndim != 2 or observed.shape[0] != t.size - start:
        raise ValueError(f"observed: need shape ({t.size - start}, m), got {observed.shape}")
    if not (abs(beta) > 0.0 and f > 0.0):
        raise ValueError(f"beta and f must be non-zero, got {beta!r} and {f!r}")
    # the phase is taken at the middle of the fit, where it is least tied to f
    t_mid = 0.5 * (float(t[start]) + float(t[-1]))
    unpack = _unpacker(t_mid)
    resid = _residuals(t, u_h, start, solid, max_step, stop, observed, respond, unpack)
    mid = beta * cmath.exp(2j * math.pi * f * t_mid)
    # steps: 1e-4 in log A and phase, and the frequency's that turns the ends' phase as much
    steps = np.array([_LM_STEP, _LM_STEP,
                      _LM_STEP / (2.0 * math.pi * max(float(t[-1]) - t_mid, 1e-9))])
    got = _levenberg_marquardt(resid, np.array([math.log(abs(mid)), cmath.phase(mid), f]),
                               steps, _LM_ITER if iterations is None else iterations)
    if got is None:
        return None
    theta, rss, G = got
    beta, f = unpack(theta)
    try:
        var = float(np.linalg.inv(G)[0, 0]) * noise_dof
        std_free = _unclipped_std(t, start, beta, f, respond, noise_dof)
    except np.linalg.LinAlgError:
        return None
    return WaveFit(beta, f, rss, rss / observed.size,
                   math.sqrt(var) if var >= 0.0 else math.inf, std_free)


def _unpacker(t_mid: float) -> Callable[[np.ndarray], tuple[complex, float]]:
    """``theta = (log A, phase at t_mid, f)`` -> ``(beta, f)``."""

    def unpack(theta: np.ndarray) -> tuple[complex, float]:
        return (cmath.rect(math.exp(theta[0]), theta[1])
                * cmath.exp(-2j * math.pi * theta[2] * t_mid)), float(theta[2])

    return unpack


def _residuals(t: np.ndarray, u_h: np.ndarray, start: int, solid: bool, max_step: float,
               stop: float, observed: np.ndarray, respond: Callable[[np.ndarray], np.ndarray],
               unpack: Callable[[np.ndarray], tuple[complex, float]]):
    """:func:`waveform_fit`'s residuals as a function of ``theta``: observed less the
    response to the simulated deflection error; infinite where a step is refused (past the
    stops ``A`` changes nothing, and ``f`` must stay below the samples' Nyquist frequency)."""
    log_a_max, f_max = math.log(4.0 * stop), 0.5 / max(float(t[1] - t[0]), 1e-12)

    def resid(theta: np.ndarray) -> np.ndarray:
        if not (theta[0] < log_a_max and 0.0 < theta[2] < f_max):
            return np.full(observed.size, math.inf)
        b, fk = unpack(theta)
        d = follow(t, u_h, solid, b, fk, max_step, stop) - u_h
        return (observed - respond(d)[start:]).ravel()

    return resid


def _unclipped_std(t: np.ndarray, start: int, beta: complex, f: float,
                   respond: Callable[[np.ndarray], np.ndarray], noise_dof: float) -> float:
    """The standard deviation of ``log A`` that the oscillation ``beta`` at ``f`` would have
    unclipped: ``d`` is then linear in ``(Re beta, Im beta)``, its regressors the responses
    to ``cos`` and ``-sin``, and the variance of ``log A`` is the one along ``beta``."""
    w = 2.0 * math.pi * f
    X = np.column_stack([respond(np.cos(w * t))[start:].ravel(),
                         respond(-np.sin(w * t))[start:].ravel()])
    u = np.array([beta.real, beta.imag]) / abs(beta)
    var = float(u @ np.linalg.solve(X.T @ X, u)) * noise_dof / abs(beta) ** 2
    return math.sqrt(max(var, 0.0))


def _levenberg_marquardt(resid: Callable[[np.ndarray], np.ndarray], theta: np.ndarray,
                         steps: np.ndarray,
                         iterations: int) -> tuple[np.ndarray, float, np.ndarray] | None:
    """``theta`` minimising ``|resid(theta)|^2`` from the given start in at most
    ``iterations`` steps, the minimum, and the Gauss-Newton information ``J' J``
    (forward-difference Jacobian, ``steps`` per parameter) of the last step; ``None`` when
    it is not finite."""
    r = resid(theta)
    rss = float(r @ r)
    mu, G = 1e-3, None
    for _ in range(max(iterations, 1)):
        J = np.column_stack([(resid(theta + h * e) - r) / h
                             for h, e in zip(steps, np.eye(theta.size), strict=True)])
        G, g = J.T @ J, J.T @ r
        if not (np.all(np.isfinite(G)) and np.all(np.isfinite(g))):
            return None
        step = None
        while mu <= 1e6:  # damped until the step lowers the residual
            try:
                step = -np.linalg.solve(G + mu * np.diag(np.diag(G)), g)
            except np.linalg.LinAlgError:
                step = None
            if step is not None:
                trial = theta + step
                r_new = resid(trial)
                rss_new = float(r_new @ r_new)
                if rss_new < rss:
                    break
                step = None
            mu *= 10.0
        if step is None:  # no step lowers it: a minimum, to the step's precision
            break
        theta, r, gain, rss = trial, r_new, rss - rss_new, rss_new
        mu = max(mu / 10.0, 1e-7)
        if gain <= _LM_TOL * rss and bool(np.all(np.abs(step) <= 10.0 * steps)):
            break
    if G is None or not math.isfinite(rss):
        return None
    return theta, rss, G
