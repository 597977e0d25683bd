"""Fault identification per surface: kind, size, confidence and time of detection.

The observer (Eqs. 7-13, 21) estimates the deflection error ``d = v - u_h`` (applied minus
healthy deflection) of each surface as ``d_hat``; what a fault does to ``d`` is Table 1's
expression rewritten with Eq. 3:

=========== ========================= ====================
kind        d_i                        parameters
=========== ========================= ====================
healthy     0
LOE         (l - 1) u_h,i              l
LIP         p - u_h,i                  lock position p
OFC liquid  A sin(2 pi f t + phi)      A, f, phi
OFC solid   A sin(2 pi f t + phi) - u_h,i  A, f, phi
=========== ========================= ====================

``d_hat`` is not ``d`` but ``d`` through the estimator's own dynamics
(:mod:`gra_observer.fault_response`): at 7 Hz an oscillation on roa shows more on ria's
``d_hat`` than on its own.  Each hypothesis therefore predicts ``d_hat`` through that map --
the ``u_h`` terms by filtering ``u_h`` through it step by step, the oscillation through its
frequency response ``T(f)`` -- and the hypotheses are compared on the same window.

Method: a bank of fault-hypothesis models, one per (surface, kind), each fitted by least
squares over a sliding window and compared by their generalised likelihood ratio against the
healthy model (multiple-model / GLR detection and isolation: Willsky and Jones, *IEEE TAC*
21(1), 1976; Basseville and Nikiforov, *Detection of Abrupt Changes*, 1993, Ch. 7), with a
penalty per fitted parameter (Schwarz's criterion) so that a richer model wins only when the
data ask for it.  Each hypothesis holds from a change time inside the window on, healthy
before it: the GLR's maximum-likelihood change time (Willsky and Jones 1976), searched at
each evaluation step with ``_MIN_SPAN`` of window after it, and counted as one more parameter
when it is past the window's start; once a fault is detected, no later than its detection.
Without it, while the window straddles the onset every hypothesis fits the healthy part
badly, and the one that wins is the one that fits that part least badly (an LOE's first
windows looked like a solid OFC at a frequency of ``u_h``).
The OFC frequency is the single-tone maximum-likelihood estimate (the periodogram peak
refined by a golden-section search of the least-squares fit, Rife and Boorstyn, *IEEE Trans.
Inf. Theory* 20(5), 1974).  The ``l`` of an LOE is trusted only
under persistent excitation: the filtered regressor must carry enough energy (in noise units)
that the estimate's standard deviation is below ``pe_std``; else the LOE and LIP hypotheses
are withheld and the surface is reported "fault of undetermined kind" (a probing command,
``controller.ftc.probe``, supplies the excitation).

What is reported is held to stricter rules than what wins a window, so that a kind, once
shown, is the right one (``Diagnoser._evaluate``): a kind is shown once it has won several
windows in a row with a steady size (an oscillation's frequency, an LOE's ``l``, a small
lock's position: while the window straddles the onset they slide); an LOE or a lock near
neutral must fit the window down to the noise (a residual check: a solid OFC not yet
resolved looks like either, with its oscillation left over); an oscillation at the very
bottom of the band is a trend; liquid and solid are not swapped while the surface is too
still to tell them apart.  A dead surface is one hypothesis, the lock: an LOE of ``l = 0``
and a lock at neutral give the same deflection (Table 1), so an LOE fit with ``l_hat`` at
or below ``_DEAD_L`` is left out of the bank rather than splitting the posterior with the
lock window after window.  An identified fault's size is estimated over its whole record
since its onset, the kind held fixed (:mod:`gra_observer.fault_size`).

Sensor noise reaches ``d_hat`` coloured (the estimator low-passes it); the likelihoods are
computed as if it were white with the design's standard deviation ``d_std`` and divided by
``noise_dof``, the number of correlated samples that count as one (measured, README).

Single-fault assumption: one surface at a time is diagnosed; the others are reported healthy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gra_contract.config import load, setting, validate
from gra_contract.topics import DIAGNOSIS_PER_SURFACE, FAULT_KINDS, KIND_UNDETERMINED
from gra_design.linear import DesignError
from gra_observer import tone_search
from gra_observer.change_fits import ChangeFits, change_times
from gra_observer.fault_response import FaultResponse
from gra_observer.fault_size import FaultSizer
from gra_observer.tone_search import ToneCandidates, _lstsq

#: Kind codes as in ``gra_contract.topics.FAULT_KINDS``, plus ``KIND_UNDETERMINED`` (-1): a
#: fault is detected but its kind is not (yet) identified.
UNDETERMINED = KIND_UNDETERMINED
HEALTHY, LIP, LOE, OFC_LIQUID, OFC_SOLID = (
    FAULT_KINDS[k] for k in ("none", "lip", "loe", "ofc_liquid", "ofc_solid"))
#: Fields of each surface in the diagnosis row.
PER_SURFACE = DIAGNOSIS_PER_SURFACE
_KINDS = (LOE, LIP, OFC_LIQUID, OFC_SOLID)
_NPAR = {LOE: 1, LIP: 1, OFC_LIQUID: 3, OFC_SOLID: 3}  # frequency counts as a parameter

#: Periodogram peak over the band's median below which no oscillation is looked for.
_PEAK_RATIO = 8.0
#: Windows of an identified LOE kept for its l_hat (Diagnoser._loe_l): 5 s at 0.1 s.
_LOE_KEEP = 50
#: Largest change of an LOE's l_hat, and of a lock's position (rad), between two evaluations
#: for the kind to count as steady (Diagnoser._steady).
_STEADY_L = 0.02
_STEADY_LOCK = math.radians(0.1)
#: A lock farther than this from neutral (rad) is told from a dead surface (an LOE near
#: l = 0, a solid OFC not yet resolved) by its step alone: its position is not required to
#: be steady, nor its residual small (Diagnoser._steady, Diagnoser._adequate).
_LOCK_CLEAR = math.radians(2.0)
#: Margin (rad) around [0, u_h], where an LOE holds a surface (Diagnoser._adequate).
_LOE_RANGE_MARGIN = math.radians(0.25)
#: Shortest part of the window after a hypothesis's change time (s) (change_fits).
_MIN_SPAN = 0.3
#: An LOE fit with l_hat at or below this is a dead surface, which the lock hypothesis
#: already holds (Diagnoser._fits): an LOE of l = 0 and a lock at neutral are one fault.
_DEAD_L = 0.05
#: An oscillation whose refined frequency lies within this fraction of f_min above it is
#: a trend (a step in the window), not an oscillation (Diagnoser._frequencies).
_EDGE = 0.05
#: Refined candidate frequencies closer than this fraction are one (Diagnoser._frequencies):
#: a quarter of the 2 % that a kind's frequency may move between two windows (_steady).
_MERGE = 0.005


class DiagnosisError(DesignError):
    """A diagnosis parameter is invalid; the message names it."""


@dataclass(frozen=True)
class DiagnosisParams:
    """Parameters of :class:`Diagnoser` (SI units; angles also as ``'0.2deg'``).

    Parameters
    ----------
    enabled : bool
        ``False`` skips the diagnosis (the row then says healthy, confidence 0).
    window : float
        Length of the sliding window (s).
    every : float
        Time between two evaluations of the hypothesis bank (s).
    f_min, f_max : float
        Band searched for an oscillation (Hz).
    detect : float
        Threshold of the penalised log-likelihood ratio against the healthy model.
    confirm : int
        Consecutive evaluations over ``detect`` before a fault is declared.
    kind_confirm : int
        Consecutive evaluations a kind must win on the declared surface (an oscillation at a
        steady frequency) before it is reported (and an OFC countered).
    noise_dof : float
        Correlated ``d_hat`` samples that count as one independent one.
    penalty : float
        Penalty per fitted parameter, in log-likelihood units.
    confidence : float
        Posterior probability a kind needs to be reported (else ``UNDETERMINED``).
    min_amplitude : float
        Smallest OFC amplitude reported as an oscillation (rad).
    pe_std : float
        Largest standard deviation of ``l_hat`` for which an LOE decision is made.
    misfit_max : float
        Largest residual variance per sample, in noise units, of an LOE or lock fit for it
        to be reported (:meth:`Diagnoser._adequate`).
    pe_relative : float
        Once an LOE is identified, a later window's ``l_hat`` counts only if its information
        is at least this fraction of the best window's so far (:meth:`Diagnoser._loe_l`).
    feed_observer : bool
        Give an identified oscillation to the observer as a known input
        (:meth:`Diagnoser.predicted`), so that its state estimate follows it.
    record : float
        Record (s) of an identified LOE's or oscillation's size (:mod:`.fault_size`).
    """

    enabled: bool = True
    window: float = setting(1.5, dim="time", gt=0.0)
    every: float = setting(0.1, dim="time", gt=0.0)
    f_min: float = setting(0.9, dim="frequency", gt=0.0)
    f_max: float = setting(11.5, dim="frequency", gt=0.0)
    detect: float = setting(60.0, gt=0.0)
    confirm: int = setting(3, ge=1, integer=True)
    kind_confirm: int = setting(4, ge=1, integer=True)
    noise_dof: float = setting(6.0, gt=0.0)
    penalty: float = setting(8.0, ge=0.0)
    confidence: float = setting(0.9, gt=0.0, lt=1.0)
    min_amplitude: float = setting(math.radians(0.2), dim="angle", gt=0.0)
    pe_std: float = setting(0.02, gt=0.0)
    pe_relative: float = setting(0.5, gt=0.0, le=1.0)
    misfit_max: float = setting(2.2, gt=0.0)
    feed_observer: bool = True
    record: float = setting(4.0, dim="time", ge=0.0)

    def __post_init__(self) -> None:
        validate(self, error=DiagnosisError)
        if not self.f_min < self.f_max:
            raise DiagnosisError(f"f_min ({self.f_min:g} Hz) must be below f_max "
                                 f"({self.f_max:g} Hz)")

    @classmethod
    def from_mapping(cls, values: Any) -> DiagnosisParams:
        """Build from a scenario's ``observer.diagnosis`` mapping (unknown keys refused)."""
        return load(cls, values or {}, "observer.diagnosis", error=DiagnosisError)


@dataclass
class _Fit:
    """One fitted hypothesis on one surface."""

    kind: int
    surface: int
    score: float  # penalised -log-likelihood (smaller is better)
    a: float = 0.0  # l - 1 (LOE)
    p: float = 0.0  # lock (LIP)
    alpha: complex = 0j  # oscillation d = Re(alpha exp(j w t))
    f: float = 0.0
    excited: bool = True  # u_h excited enough to trust an LOE's l (lock: to tell it from one)
    info: float = 0.0  # LOE: information on a, 1 / var(a), discounted by the misfit
    misfit: float = 0.0  # LOE, LIP: residual variance per sample, noise units
    rival: float = math.inf  # LOE: the score of the lock on its surface
    late: bool = False  # fitted from a change time after the window's start
    demand: float = -1.0  # OFC: the fault's own amplitude behind alpha, -1 if not known


class Diagnoser:
    """Sliding-window bank of fault hypotheses over ``d_hat`` (module docstring).

    Parameters
    ----------
    designed : gra_observer.uio.ObserverDesign
        The observer whose ``d_hat`` is diagnosed.
    params : DiagnosisParams, optional
    """

    def __init__(self, designed, params: DiagnosisParams | None = None) -> None:
        self.params = p = params if params is not None else DiagnosisParams()
        if not isinstance(p, DiagnosisParams):
            raise DiagnosisError(f"params must be DiagnosisParams, got {type(p).__name__}")
        dt = float(designed.dt)
        if p.f_max >= 0.5 / dt:
            raise DiagnosisError(f"f_max ({p.f_max:g} Hz) must be below the Nyquist "
                                 f"frequency {0.5 / dt:g} Hz")
        self.dt = dt
        self.response = FaultResponse(designed)
        self.sigma = np.maximum(np.asarray(designed.d_std, dtype=float), 1e-9)
        self.nu = nu = self.response.nu
        self.W = max(int(round(p.window / dt)), 16)
        self.every = max(int(round(p.every / dt)), 1)
        # change times searched in a window: every evaluation's step, _MIN_SPAN before its end
        self._change = ChangeFits(self.W, change_times(self.W, self.every, int(round(
            _MIN_SPAN / dt))), self.sigma, p.noise_dof)
        try:
            self._candidates = ToneCandidates(self.W, dt, p.f_min, p.f_max, _PEAK_RATIO, _EDGE,
                                              _MERGE)
        except ValueError as e:
            raise DiagnosisError(str(e)) from None
        # columns: u_h of each surface on that surface, and the known (predicted) deflection
        self._state = self.response.new_filter(nu + 1)
        self._scratch = np.empty_like(self._state)
        self._inputs = np.zeros((nu, nu + 1))
        # views: inputs [i, i] and [:, nu], the filtered u_h responses [j, i] and the known's
        self._diag, self._known = self._inputs.reshape(-1)[:: nu + 2], self._inputs[:, nu]
        self._out_u, self._out_known = self._state[-nu:, :nu], self._state[-nu:, nu]
        # ring buffer rows: [t of d, d_hat (nu), filtered u_h responses (nu x nu, [j, i])]
        self._buf = np.zeros((self.W, 1 + nu + nu * nu))
        self._buf_ps = self._buf[:, 1 + nu :].reshape(self.W, nu, nu)  # a view
        servo = designed.dm.servo
        self._sizer = FaultSizer(self.response, designed.d_cov, dt, p,
                                 self._candidates.resolution, None if servo is None else
                                 (servo.max_rate * dt, servo.max_deflection), _PEAK_RATIO)
        self.reset()

    def reset(self) -> None:
        """Back to "healthy, nothing seen"."""
        self._state[:] = 0.0
        self._buf[:] = 0.0
        self._count = 0
        self._streak = 0
        self._streak_surface = -1
        self.ratio = 0.0
        self._run_prev: _Fit | None = None
        self._run = 0
        self.surface: int | None = None
        self.t_detect = -1.0
        self.kind = HEALTHY
        self.confidence = 0.0
        self.best: _Fit | None = None
        self.identified: _Fit | None = None
        self.l_general = 1.0
        self._loe: list[tuple[float, float]] = []  # (a, information) of the LOE's windows
        self.sized: _Fit | None = None  # the identified fit, sized over its record
        self._sizer.reset()
        self._row = self._healthy_row()

    def step(self, t_prev: float, d_hat: list[float], u_h: list[float],
             known: list[float] | None = None) -> None:
        """Take one observer step: ``d_hat[k]`` and ``u_h[k]``, the replica of the healthy
        deflection of step ``k - 1`` (time ``t_prev``), and the known deflection error the
        observer was given for that step (:meth:`predicted`); evaluate the bank when due.

        With a known input the observer's ``d_hat`` estimates only the rest, so the window
        holds ``d_hat`` plus the known input's filtered response: what ``d_hat`` would have
        been without it (the map is linear).
        """
        if not self.params.enabled:
            return
        self._diag[:] = u_h
        self._known[:] = 0.0 if known is None else known
        self.response.filter_step(self._state, self._inputs, self._scratch)
        row = self._buf[slot := self._count % self.W]
        row[0] = t_prev
        np.add(d_hat, self._out_known, out=row[1 : 1 + self.nu])  # views: no reshape a step
        self._buf_ps[slot] = self._out_u
        self._sizer.push(row, self._diag)
        self._count += 1
        if self._count >= self.W and self._count % self.every == 0:
            self._evaluate(t_prev)

    def predicted(self, t: float) -> list[float] | None:
        """The identified oscillation's deflection error at time ``t`` (rad, per surface), or
        ``None`` when no oscillation is identified (or ``feed_observer`` is off)."""
        fit = self.sized
        if (not self.params.feed_observer or fit is None or self.kind not in
                (OFC_LIQUID, OFC_SOLID) or fit.surface != self.surface):
            return None
        out = [0.0] * self.nu
        w = 2.0 * math.pi * fit.f * t
        out[fit.surface] = fit.alpha.real * math.cos(w) - fit.alpha.imag * math.sin(w)
        return out

    def row(self) -> list[float]:
        """The diagnosis fields (``PER_SURFACE`` per surface, surfaces in order)."""
        return self._row

    def _window(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``t`` (W), ``d_hat / sigma`` (W, nu) and the filtered ``u_h`` responses over sigma
        (W, nu, nu) of the window, oldest first."""
        return tone_search._ring_window(self._buf, self._buf_ps, self._count % self.W,
                                        self.sigma)

    def _evaluate(self, t_now: float) -> None:
        p = self.params
        t, ys, ps = self._window()
        kappa = p.noise_dof
        s0 = float(np.sum(ys * ys)) / (2.0 * kappa)
        if s0 - p.penalty <= p.detect:
            # no hypothesis can beat the healthy one by ``detect``: every score is at least
            # one parameter's penalty, so the bank need not be fitted (most healthy windows)
            self.ratio, self._streak = 0.0, 0
            return
        fits = self._fits(t, ys, ps, kappa)
        if not fits:  # no hypothesis fits with enough excitation or amplitude
            self.ratio, self._streak = 0.0, 0
            return
        best = min(fits, key=lambda f: f.score)
        scores = np.array([s0] + [f.score for f in fits])
        post = np.exp(-(scores - scores.min()))
        post /= post.sum()
        self.best = best
        self.ratio = ratio = s0 - best.score
        # the windows over the threshold in a row, with the same best surface: the surface
        # declared is the one they agree on
        same = self._streak > 0 and best.surface == self._streak_surface
        self._streak = (self._streak + 1 if same else 1) if ratio > p.detect else 0
        self._streak_surface = best.surface
        if self.surface is None and self._streak >= p.confirm:
            self.surface, self.t_detect = best.surface, float(t_now)
        if self.surface is None:
            self.confidence = float(post[0])
            return
        mine = [q for q, f in enumerate(fits) if f.surface == self.surface]
        if not mine:  # the declared surface has no admissible hypothesis in this window
            self.confidence = 0.0
            self._row = self._make_row()
            return
        k_best = min(mine, key=lambda q: fits[q].score)
        if self._sister(fits[k_best]) and not fits[k_best].excited:
            return  # liquid or solid cannot be told apart here: the window says nothing new
        if self._held(fits, mine, fits[k_best]):
            return  # the identified kind explains the window about as well
        # probability of the kind among this surface's hypotheses and healthy (0 when all of
        # them underflow, another surface's hypothesis being far better: no NaN on the topic):
        # the kind's fits at every candidate frequency together, and an identified
        # oscillation's two kinds together while the surface is too still to tell them apart
        kinds, held = {fits[k_best].kind}, self.identified
        if (not fits[k_best].excited and held is not None and held.surface == self.surface
                and {held.kind, fits[k_best].kind} <= {OFC_LIQUID, OFC_SOLID}):
            kinds = {OFC_LIQUID, OFC_SOLID}
        mass = float(post[0] + sum(post[1 + q] for q in mine))
        conf = (float(sum(post[1 + q] for q in mine if fits[q].kind in kinds)) / mass
                if mass > 0.0 else 0.0)
        self.confidence = conf
        steady = self._steady(fits[k_best])
        if (conf >= p.confidence and ratio > p.detect and steady and self._adequate(
                fits[k_best]) and (fits[k_best].excited or fits[k_best].kind != LOE)):
            # an LOE seen without excitation, or a kind not yet steady, keeps the earlier
            # identification (or none)
            self.identified = fit = fits[k_best]
            if fit.kind == LOE:
                self.l_general = self._loe_l(fit)
            else:
                self._loe.clear()
                self.l_general = self._l_general(t, ys, ps, fit)
        self._row = self._make_row()

    def _loe_l(self, fit: _Fit) -> float:
        """The window LOE's ``l_hat`` (reported until its record is long enough, or with
        ``record`` 0): the mean of its windows' weighted by their information (``fit.info``),
        over those with at least ``pe_relative`` of the best one's, so that poorly excited
        windows do not move it (persistent-excitation gating: Astrom and Wittenmark,
        *Adaptive Control*, 2nd ed., 1995, Sec. 2.4).  The latest ``_LOE_KEEP`` are kept."""
        h = self._loe
        h.append((fit.a, fit.info))
        floor = self.params.pe_relative * max(info for _, info in h)
        h[:] = [e for e in h if e[1] >= floor][-_LOE_KEEP:]
        total = sum(info for _, info in h)
        return 1.0 + sum(a * info for a, info in h) / total

    def _sister(self, fit: _Fit) -> bool:
        """Whether ``fit`` is the other OFC kind (liquid for solid, or the reverse) of the
        identified oscillation's surface.  The two differ by the surface's own ``-u_h``
        term only, so that with the surface barely moving (``fit.excited`` false: the
        excitation check of the LOE) the window cannot choose between them; the earlier
        choice, made when it could, is kept."""
        held = self.identified
        return (held is not None and held.surface == fit.surface
                and {held.kind, fit.kind} == {OFC_LIQUID, OFC_SOLID})

    def _held(self, fits: list[_Fit], mine: list[int], best: _Fit) -> bool:
        """Whether the identified kind's own fit in this window is within one parameter's
        ``penalty`` of ``best``, another kind on the same surface: the identification is
        then kept (hysteresis between look-alikes).  Late in a run the surfaces move little;
        when ``u_h`` is nearly one tone, an LOE's ``(l - 1) u_h`` and a solid OFC at that
        tone predict nearly the same ``d_hat``, and a swap on a few log-likelihood units
        would be the model's errors deciding."""
        held = self.identified
        if held is None or held.surface != best.surface or held.kind == best.kind:
            return False
        own = [fits[q].score for q in mine if fits[q].kind == held.kind]
        return bool(own) and min(own) - best.score < self.params.penalty

    def _adequate(self, fit: _Fit) -> bool:
        """Whether an LOE or lock fit explains the window down to the noise: residual
        variance per sample (noise units, about 1 if right) at most ``misfit_max`` (a
        chi-square check of the residual: Ljung 1999, Sec. 16.6).  A solid OFC not yet in
        the bank fits as a lock near 0 (or an LOE near ``l = 0``), an OFC at the bottom of
        the band as an LOE; the oscillation left in their residual shows them wrong.  Not
        checked: an oscillation (a rate-limited one's residual holds the clipped wave's
        harmonics), a lock beyond ``_LOCK_CLEAR`` (its step tells it from a dead surface;
        its residual holds the step's healthy part while the window straddles the onset).

        A lock between 0 and the healthy deflection's extremes over the window (to
        ``_LOE_RANGE_MARGIN``), where an LOE would hold the surface, needs the surface to
        move enough to tell the two (``fit.excited`` of a lock, :meth:`_fits`).  An LOE
        must beat the lock on its surface (which can hold the surface where the LOE does) by
        one parameter's ``penalty``: on a surface that barely moves, the two differ by a few
        log-likelihood units, within what the model's own errors make.  A lock within
        ``_LOCK_CLEAR`` of neutral is shown only from a window past its change time: a solid
        OFC whose oscillation is small at ``d_hat`` fits as such a lock from its onset on,
        and the window's healthy part, where the lock's step would be, tells them apart."""
        if fit.kind == LIP and not fit.excited:
            return False  # as much an LOE as a lock: _fits
        if fit.kind == LOE and fit.rival - fit.score < self.params.penalty:
            return False  # as much a lock as an LOE
        if fit.kind not in (LOE, LIP) or (fit.kind == LIP and abs(fit.p) > _LOCK_CLEAR):
            return True
        if fit.kind == LIP and fit.late:
            return False  # the healthy part of the window is where a solid OFC shows
        return fit.misfit <= self.params.misfit_max

    def _steady(self, fit: _Fit) -> bool:
        """Whether ``fit``'s kind has been the best hypothesis on its surface for
        ``kind_confirm`` evaluations in a row (an oscillation also at the same frequency, to
        2 %), an LOE at the same ``l`` (to ``_STEADY_L``), a lock at the same position (to
        ``_STEADY_LOCK``).  While the window still straddles the onset, the fault looks like
        something else for a moment: a lock's step like a slow oscillation, a solid OFC's
        first cycles like a loss of effectiveness or a lock; such a fit's size slides as
        the window does (the share of the window after the onset grows), so those passing
        winners are not reported."""
        prev = self._run_prev
        same = prev is not None and prev.kind == fit.kind and prev.surface == fit.surface
        if same and fit.kind in (OFC_LIQUID, OFC_SOLID):
            same = abs(fit.f - prev.f) <= 0.02 * prev.f
        elif same and fit.kind == LOE:
            same = abs(fit.a - prev.a) <= _STEADY_L
        elif same and abs(fit.p) <= _LOCK_CLEAR:
            same = abs(fit.p - prev.p) <= _STEADY_LOCK
        self._run = self._run + 1 if same else 1
        self._run_prev = fit
        return self._run >= self.params.kind_confirm

    def _fits(self, t: np.ndarray, ys: np.ndarray, ps: np.ndarray,
              kappa: float) -> list[_Fit]:
        """Every (surface, kind) hypothesis fitted on the window (module docstring); the
        oscillations at each candidate frequency.  The three surfaces are fitted together:
        ``ps[:, :, i]`` is surface ``i``'s filtered ``u_h``, ``zs[:, :, i] = ys + ps[:, :,
        i]`` the window with it added back (the target of the lock and of the solid OFC,
        whose ``d`` holds ``-u_h``)."""
        p = self.params
        pen = p.penalty
        tones = [(f, self.response.at(f)) for f in self._frequencies(t, ys, ps)]
        zs = ys[:, :, None] + ps  # (W, channel, surface)
        change = self._change
        ks = change.ks
        energy = change.energies(ys, zs)
        late = pen * (ks > 0)[:, None]  # a change time counts as one more parameter
        if self.surface is not None:  # a detected fault began before its detection
            late[(t[ks] > self.t_detect) & (ks > 0)] = math.inf
        alphas, tone_rss = change.tones(t, ys, zs, energy, tones)
        tone_score = tone_rss / (2 * kappa) + late[None, :, :, None]
        k_tone = np.argmin(tone_score, axis=1)[:, None]
        alphas = np.take_along_axis(alphas, k_tone, axis=1)[:, 0]
        tone_score = np.take_along_axis(tone_score, k_tone, axis=1)[:, 0]
        a, raa, loe_rss, k_loe = change.loe(ys, ps, energy[0, 0, 0], late)
        n_all = self.W * self.nu
        # information on a: 1 / var(a), discounted by the residual variance per sample (noise
        # units, about 1 when the model fits)
        info = raa / (kappa * np.maximum(loe_rss / n_all, 1.0))
        # A lock needs no excitation: with u_h still, an LOE gives d ~ 0, a lock d = p
        lock, lip_rss, k_lip = change.lock(zs, energy, late)
        # where an LOE would hold the surface in this window: between 0 and u_h (sigma units)
        u_own = np.diagonal(ps, axis1=1, axis2=2)
        margin = _LOE_RANGE_MARGIN / self.sigma
        like_loe = ((lock >= np.minimum(np.min(u_own, axis=0), 0.0) - margin)
                    & (lock <= np.maximum(np.max(u_own, axis=0), 0.0) + margin))
        out: list[_Fit] = []
        for i in range(self.nu):
            excited = bool(raa[i] > 0.0 and math.sqrt(kappa / raa[i]) <= p.pe_std)
            lip = _Fit(LIP, i, float(lip_rss[i]) / (2 * kappa) + late[k_lip[i], 0]
                       + pen * _NPAR[LIP], p=float(lock[i] * self.sigma[i]),
                       misfit=float(lip_rss[i]) / n_all, excited=excited or not bool(like_loe[i]),
                       late=bool(k_lip[i] > 0))
            if raa[i] > 0.0 and a[i] > _DEAD_L - 1.0:
                out.append(_Fit(LOE, i, float(loe_rss[i]) / (2 * kappa) + late[k_loe[i], 0]
                                + pen * _NPAR[LOE],
                                a=float(a[i]), excited=excited, info=float(info[i]),
                                misfit=float(loe_rss[i]) / n_all, rival=lip.score))
            out.append(lip)
            for m, (f_hat, _) in enumerate(tones):
                for v, kind in enumerate((OFC_LIQUID, OFC_SOLID)):
                    alpha = complex(alphas[m, i, v])
                    if abs(alpha) >= p.min_amplitude:
                        out.append(_Fit(kind, i, float(tone_score[m, i, v])
                                        + pen * _NPAR[kind], alpha=alpha, f=f_hat,
                                        excited=excited))
        return out

    def _frequencies(self, t: np.ndarray, ys: np.ndarray, ps: np.ndarray) -> list[float]:
        """Candidate oscillation frequencies (:class:`tone_search.ToneCandidates`) of
        ``d_hat`` and of ``d_hat`` with each surface's ``-u_h`` response removed (the solid
        OFC's target).  Every signal with a peak is refined, even one whose peak shares a
        bin with an earlier signal's: ``d_hat`` of a solid OFC holds the surface's own
        ``-u_h`` as well as the tone, so that with only a cycle or two in the window its
        refined frequency can sit several per cent from the tone's, which the target with
        ``-u_h`` removed gives (its own hypothesis's fit).  Refined frequencies within
        ``_MERGE`` of an earlier one are duplicates."""
        nu = self.nu
        sigs = np.empty((1 + nu, nu, self.W))  # (signal, channel, time): FFT on rows
        sigs[:] = ys.T
        sigs[1:] += ps.transpose(2, 1, 0)
        return self._candidates(t, sigs)

    def _l_general(self, t: np.ndarray, ys: np.ndarray, ps: np.ndarray, fit: _Fit) -> float:
        """``l_hat`` from the fit with both ``a`` and the kind's other terms free: LOE's own
        estimate, or for a lock and a solid OFC the ``a`` that the data give (expected 0)."""
        if fit.kind == LOE:
            return 1.0 + fit.a
        if fit.kind == OFC_LIQUID:
            return 1.0
        i = fit.surface
        raa = float(np.sum(ps[:, :, i] ** 2))
        if raa <= 0.0 or math.sqrt(self.params.noise_dof / raa) > self.params.pe_std:
            return 0.0  # not excited: the kind's own value (Table 1)
        cols = [ps[:, :, i].ravel()]
        if fit.kind == LIP:
            const = np.zeros_like(ys)
            const[:, i] = 1.0
            cols.append(const.ravel())
        else:
            T = self.response.at(fit.f)
            R = self._change.regressors(t, T[:, i], fit.f)
            cols += [R[:, 0], R[:, 1]]
        coef, _ = _lstsq(np.column_stack(cols), ys.ravel())
        return float(min(max(1.0 + coef[0], 0.0), 1.0))

    def _healthy_row(self) -> list[float]:
        return [float(HEALTHY), 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0] * self.nu

    def _make_row(self) -> list[float]:
        row = self._healthy_row()
        if self.surface is None:
            return row
        fit = self.identified
        kind = UNDETERMINED if fit is None or fit.surface != self.surface else fit.kind
        vals = [float(kind), self.confidence, 1.0, 0.0, 0.0, 0.0, 0.0, self.t_detect, 0.0]
        if kind != UNDETERMINED:
            self.sized = fit = self._sizer.size(fit, self.l_general)  # LOE: l = 1 + a
            vals[2] = float(min(max(1.0 + fit.a if kind == LOE else self.l_general, 0.0), 1.))
            if kind == LIP:
                vals[3] = fit.p
            if kind in (OFC_LIQUID, OFC_SOLID):
                # Re(alpha e^{jwt}) = |alpha| sin(wt + arg(alpha) + pi/2)
                vals[4], vals[5] = abs(fit.alpha), fit.f
                vals[6] = math.remainder(math.atan2(fit.alpha.imag, fit.alpha.real)
                                         + 0.5 * math.pi, 2.0 * math.pi)
                vals[8] = fit.demand
        self.kind = kind
        n = len(PER_SURFACE)
        row[n * self.surface : n * (self.surface + 1)] = vals
        return row
