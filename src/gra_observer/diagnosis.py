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
data ask for it.  The OFC frequency is the single-tone maximum-likelihood estimate (the
periodogram peak refined by a golden-section search of the least-squares fit, Rife and
Boorstyn, *IEEE Trans. Inf. Theory* 20(5), 1974).  The ``l`` of an LOE is trusted only
under persistent excitation: the filtered regressor must carry enough energy (in noise units)
that the estimate's standard deviation is below ``pe_std``; else the LOE and LIP hypotheses
are withheld and the surface is reported "fault of undetermined kind" (a probing command,
``controller.ftc.probe``, supplies the excitation).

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
from gra_observer.fault_response import FaultResponse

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
    feed_observer : bool
        Give an identified oscillation to the observer as a known input
        (:meth:`Diagnoser.predicted`), so that its state estimate follows it.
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
    feed_observer: bool = True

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
    excited: bool = True  # LOE: enough excitation for l to be trusted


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
        self._nfft = 1 << int(math.ceil(math.log2(2 * self.W)))
        self._freqs = np.fft.rfftfreq(self._nfft, dt)
        band = np.flatnonzero((self._freqs >= p.f_min) & (self._freqs <= p.f_max))
        if band.size < 3:
            raise DiagnosisError(f"f_min ({p.f_min:g} Hz) to f_max ({p.f_max:g} Hz) holds "
                                 f"{band.size} periodogram bin(s) of {self._freqs[1]:.3g} Hz; "
                                 f"widen the band (or the window)")
        self._band = slice(int(band[0]), int(band[-1]) + 1)  # contiguous
        self._hann = np.hanning(self.W)[:, None]
        # columns: u_h of each surface on that surface, and the known (predicted) deflection
        self._state = self.response.new_filter(nu + 1)
        self._scratch = np.empty_like(self._state)
        self._inputs = np.zeros((nu, nu + 1))
        # ring buffer rows: [t of d, d_hat (nu), filtered u_h responses (nu x nu, [j, i])]
        self._buf = np.zeros((self.W, 1 + nu + nu * nu))
        self.reset()

    def reset(self) -> None:
        """Back to "healthy, nothing seen"."""
        self._state[:] = 0.0
        self._buf[:] = 0.0
        self._count = 0
        self._streak = 0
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
        self._row = self._healthy_row()

    # -- per step ------------------------------------------------------------------------------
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
        nu = self.nu
        inp = self._inputs
        for i in range(nu):
            inp[i, i] = u_h[i]
        inp[:, nu] = 0.0 if known is None else known
        self.response.filter_step(self._state, inp, self._scratch)
        row = self._buf[self._count % self.W]
        row[0] = t_prev
        out = self._state[-nu:]
        row[1 : 1 + nu] = d_hat
        row[1 : 1 + nu] += out[:, nu]
        row[1 + nu :] = out[:, :nu].ravel()
        self._count += 1
        if self._count >= self.W and self._count % self.every == 0:
            self._evaluate(t_prev)

    def predicted(self, t: float) -> list[float] | None:
        """The identified oscillation's deflection error at time ``t`` (rad, per surface), or
        ``None`` when no oscillation is identified (or ``feed_observer`` is off)."""
        fit = self.identified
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

    # -- evaluation ----------------------------------------------------------------------------
    def _window(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``t`` (W), ``d_hat / sigma`` (W, nu) and the filtered ``u_h`` responses over sigma
        (W, nu, nu) of the window, oldest first."""
        nu = self.nu
        buf = np.roll(self._buf, -(self._count % self.W), axis=0)
        t = buf[:, 0]
        ys = buf[:, 1 : 1 + nu] / self.sigma
        ps = buf[:, 1 + nu :].reshape(-1, nu, nu) / self.sigma[None, :, None]
        return t, ys, ps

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
        self._streak = self._streak + 1 if ratio > p.detect else 0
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
        # probability of the kind among this surface's hypotheses and healthy
        conf = float(post[1 + k_best] / (post[0] + sum(post[1 + q] for q in mine)))
        self.confidence = conf
        steady = self._steady(fits[k_best])
        if conf >= p.confidence and ratio > p.detect and fits[k_best].excited and steady:
            # an LOE seen without excitation, or a kind not yet steady, keeps the earlier
            # identification (or none)
            self.identified = fits[k_best]
            self.l_general = self._l_general(t, ys, ps, fits[k_best])
        self._row = self._make_row()

    def _steady(self, fit: _Fit) -> bool:
        """Whether ``fit``'s kind has been the best hypothesis on its surface for
        ``kind_confirm`` evaluations in a row (an oscillation also at the same frequency, to
        2 %).  While the window still straddles the onset, the fault looks like something
        else for a moment: a lock's step like a slow oscillation, a solid OFC's first cycles
        like a loss of effectiveness; those passing winners are not reported."""
        prev = self._run_prev
        same = (prev is not None and prev.kind == fit.kind and prev.surface == fit.surface
                and (fit.kind not in (OFC_LIQUID, OFC_SOLID)
                     or abs(fit.f - prev.f) <= 0.02 * prev.f))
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
        energy = np.stack([np.full(self.nu, float(np.sum(ys * ys))),
                           np.einsum("tji,tji->i", zs, zs)], axis=1)  # (surface, liquid/solid)
        alphas, tone_rss = self._tone_fits(t, ys, zs, energy, tones)
        raa = np.einsum("tji,tji->i", ps, ps)
        a = np.clip(np.einsum("tj,tji->i", ys, ps) / np.where(raa > 0.0, raa, 1.0), -1.0, 0.0)
        res = ys[:, :, None] - a * ps
        loe_rss = np.einsum("tji,tji->i", res, res)
        # A lock needs no excitation: with u_h still, an LOE gives d ~ 0, a lock d = p.
        lock = np.mean(np.diagonal(zs, axis1=1, axis2=2), axis=0)  # d = p - u_h
        lip_rss = energy[:, 1] - self.W * lock * lock
        out: list[_Fit] = []
        for i in range(self.nu):
            if raa[i] > 0.0:
                out.append(_Fit(LOE, i, float(loe_rss[i]) / (2 * kappa) + pen * _NPAR[LOE],
                                a=float(a[i]), excited=math.sqrt(kappa / raa[i]) <= p.pe_std))
            out.append(_Fit(LIP, i, float(lip_rss[i]) / (2 * kappa) + pen * _NPAR[LIP],
                            p=float(lock[i] * self.sigma[i])))
            for m, (f_hat, _) in enumerate(tones):
                for v, kind in enumerate((OFC_LIQUID, OFC_SOLID)):
                    alpha = complex(alphas[m, i, v])
                    if abs(alpha) >= p.min_amplitude:
                        out.append(_Fit(kind, i, float(tone_rss[m, i, v]) / (2 * kappa)
                                        + pen * _NPAR[kind], alpha=alpha, f=f_hat))
        return out

    def _tone_fits(self, t: np.ndarray, ys: np.ndarray, zs: np.ndarray, energy: np.ndarray,
                   tones: list[tuple[float, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """Least-squares ``alpha`` and residual sum of squares of ``d_i = Re(alpha exp(j w
        t))`` for each tone ``m``, surface ``i`` and kind ``v`` (0: liquid, target ``ys``;
        1: solid, target ``zs[:, :, i]``; ``energy[i, v]`` the target's sum of squares),
        shapes (tones, nu, 2).

        The regressors of :meth:`_tone_regressors` are ``x = exp(j w t) c_j`` with ``c =
        T[:, i] / sigma``; since ``|exp(j w t)| = 1`` their normal equations need only the
        window's projections on ``exp(j w t)``: ``Re x . Re x = (W |c|^2 + Re(S c.c)) / 2``,
        ``Im x . Im x = (W |c|^2 - Re(S c.c)) / 2``, ``Re x . Im x = Im(S c.c) / 2`` with
        ``S = sum exp(2 j w t)``, and ``y . x = c . (y projected)``; the same least squares
        without forming the (W nu) x 2 regressor matrix."""
        nu, W = self.nu, self.W
        alphas = np.zeros((len(tones), nu, 2), dtype=complex)
        rss = np.zeros((len(tones), nu, 2))
        for m, (f, T) in enumerate(tones):
            e = np.exp(1j * 2.0 * math.pi * f * t)
            c = T / self.sigma[:, None]  # [channel, surface]
            proj_y = e @ ys  # (channel,)
            proj = np.stack([c.T @ proj_y, np.einsum("ji,ji->i", c, np.tensordot(
                e, zs, axes=(0, 0)))], axis=1)  # c . projected target, (surface, kind)
            q = complex(np.sum(e * e)) * np.sum(c * c, axis=0)
            cc = W * np.sum(np.abs(c) ** 2, axis=0)
            G = np.empty((nu, 2, 2))
            G[:, 0, 0], G[:, 1, 1] = 0.5 * (cc + q.real), 0.5 * (cc - q.real)
            G[:, 0, 1] = G[:, 1, 0] = -0.5 * q.imag
            b = np.stack([proj.real, -proj.imag], axis=1)  # (surface, 2 coefs, kind)
            try:
                coef = np.linalg.solve(G, b)
            except np.linalg.LinAlgError:  # a column of T vanishing: least norm
                coef = np.stack([np.linalg.lstsq(G[i], b[i], rcond=None)[0]
                                 for i in range(nu)])
            alphas[m] = coef[:, 0] + 1j * coef[:, 1]
            rss[m] = energy - np.sum(b * coef, axis=1)
        return alphas, rss

    def _tone_regressors(self, t: np.ndarray, Ti: np.ndarray, f: float) -> np.ndarray:
        """Columns of ``d_hat / sigma`` (flattened, channel fastest) for ``d_i = Re(alpha
        exp(j w t))``: the real and imaginary parts of ``alpha``."""
        e = np.exp(1j * 2.0 * math.pi * f * t)[:, None] * (Ti / self.sigma)[None, :]
        return np.column_stack([e.real.ravel(), -e.imag.ravel()])

    def _frequencies(self, t: np.ndarray, ys: np.ndarray, ps: np.ndarray) -> list[float]:
        """Candidate oscillation frequencies: the periodogram peak of ``d_hat``, and of
        ``d_hat`` with each surface's ``-u_h`` response removed (the solid OFC), each refined
        by golden section on the single-tone least-squares fit; duplicates merged.

        A peak is a duplicate when an earlier signal's refined frequency lies within one bin
        of it.  A refined frequency is strictly within one bin of its own peak, so a peak in
        the same bin as an earlier one is always a duplicate: only the first signal of each
        bin is refined, all of them at once (one batched fit per golden-section step)."""
        nu = self.nu
        sigs = np.empty((1 + nu, nu, self.W))  # (signal, channel, time): FFT on rows
        sigs[:] = ys.T
        sigs[1:] += ps.transpose(2, 1, 0)
        x = (sigs - sigs.mean(axis=2, keepdims=True)) * self._hann[:, 0]
        F = np.fft.rfft(x, n=self._nfft, axis=2)[:, :, self._band]
        spec = np.sum(F.real * F.real + F.imag * F.imag, axis=1)  # (signal, band bin)
        med = np.median(spec, axis=1)
        q = np.argmax(spec, axis=1)  # band bin of each signal's peak
        # A tone of the sizes that matter stands tens of times above the median of the band;
        # coloured noise alone rarely reaches _PEAK_RATIO.  No candidate, no oscillation
        # hypothesis (and no cost: most healthy windows stop here).
        over = (spec[np.arange(1 + nu), q] > _PEAK_RATIO * med).tolist()
        first: list[int] = []  # the first signal of each peak bin, in signal order
        for s, b in enumerate(q.tolist()):
            if over[s] and all(b != q[r] for r in first):
                first.append(s)
        if not first:
            return []
        half = self._freqs[1] - self._freqs[0]
        f0 = self._freqs[q[first] + self._band.start]
        lo = np.maximum(f0 - half, self.params.f_min)
        hi = np.minimum(f0 + half, self.params.f_max)
        refined = _golden(_ToneEnergy(t, sigs[first]), lo, hi)
        out: list[float] = []
        for f_peak, f_fit in zip(f0, refined, strict=True):
            if not any(abs(f_peak - f) < half for f in out):
                out.append(float(f_fit))
        return out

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
            R = self._tone_regressors(t, T[:, i], fit.f)
            cols += [R[:, 0], R[:, 1]]
        coef, _ = _lstsq(np.column_stack(cols), ys.ravel())
        return float(min(max(1.0 + coef[0], 0.0), 1.0))

    # -- output --------------------------------------------------------------------------------
    def _healthy_row(self) -> list[float]:
        return [float(HEALTHY), 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0] * self.nu

    def _make_row(self) -> list[float]:
        row = self._healthy_row()
        if self.surface is None:
            return row
        fit = self.identified
        kind = UNDETERMINED if fit is None or fit.surface != self.surface else fit.kind
        vals = [float(kind), self.confidence, 1.0, 0.0, 0.0, 0.0, 0.0, self.t_detect]
        if kind != UNDETERMINED:
            vals[2] = float(min(max(self.l_general, 0.0), 1.0))
            if kind == LIP:
                vals[3] = fit.p
            if kind in (OFC_LIQUID, OFC_SOLID):
                # Re(alpha e^{jwt}) = |alpha| sin(wt + arg(alpha) + pi/2)
                vals[4], vals[5] = abs(fit.alpha), fit.f
                vals[6] = math.remainder(math.atan2(fit.alpha.imag, fit.alpha.real)
                                         + 0.5 * math.pi, 2.0 * math.pi)
        self.kind = kind
        n = len(PER_SURFACE)
        row[n * self.surface : n * (self.surface + 1)] = vals
        return row


def _lstsq(R: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """Least squares through the normal equations (two or four columns): coefficients and the
    residual sum of squares."""
    G = R.T @ R
    b = R.T @ y
    try:
        c = np.linalg.solve(G, b)
    except np.linalg.LinAlgError:
        c = np.linalg.lstsq(R, y, rcond=None)[0]
    return c, float(y @ y - b @ c)


class _ToneEnergy:
    """Minus the energy of signals ``sigs[k]`` (channels, W) explained by ``[1, cos, sin]`` at
    ``f[k]`` (summed over the channels), for the golden-section search.

    The constant's share, ``(sum x)^2 / W``, does not depend on ``f`` and is left out; what
    remains is the de-meaned signal's projection ``P = x . exp(j w t)`` on the de-meaned
    ``cos`` and ``sin``.  With ``S1``, ``S2`` the window sums of ``exp(j w t)`` and
    ``exp(2 j w t)``, their 2 x 2 Gram matrix is ``a I + [[Re b, Im b], [Im b, -Re b]]`` with
    ``a = (W - |S1|^2 / W) / 2`` and ``b = (S2 - S1^2 / W) / 2``, whose inverse gives the
    energy ``(a |P|^2 - Re(conj(b) P^2)) / (a^2 - |b|^2)`` per channel."""

    def __init__(self, t: np.ndarray, sigs: np.ndarray) -> None:
        self.jtau = 2j * math.pi * (t - t[0])
        self.n = float(t.size)
        # (K, channel + 1, W): the de-meaned signals and a row of ones, whose projection is S1
        self.x = np.concatenate([sigs - sigs.mean(axis=2, keepdims=True),
                                 np.ones((sigs.shape[0], 1, t.size))], axis=1)

    def __call__(self, f: list[float]) -> list[float]:
        # numpy for the window sums, plain complex arithmetic for the few per-signal terms
        n = self.n
        e = np.exp(np.multiply.outer(f, self.jtau))  # (K, W)
        s2s = np.einsum("kw,kw->k", e, e).tolist()
        out = []
        for s2, proj in zip(s2s, (self.x @ e[:, :, None]).tolist(), strict=True):
            s1 = proj[-1][0]
            a = 0.5 * (n - (s1.real * s1.real + s1.imag * s1.imag) / n)
            b = 0.5 * (s2 - s1 * s1 / n)
            quad = 0.0
            for (p,) in proj[:-1]:
                quad += a * (p.real * p.real + p.imag * p.imag) - (b.conjugate() * p * p).real
            out.append(-quad / (a * a - (b.real * b.real + b.imag * b.imag)))
        return out


def _golden(fun, lo: np.ndarray, hi: np.ndarray, iters: int = 9) -> list[float]:
    """Minimisers of unimodal functions on ``[lo, hi]`` by golden-section search, several
    problems at once: ``fun`` maps a list of abscissae (one per problem) to the list of
    their values, so that each step costs one batched evaluation."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = [float(x) for x in lo], [float(x) for x in hi]
    c = [bk - g * (bk - ak) for ak, bk in zip(a, b, strict=True)]
    d = [ak + g * (bk - ak) for ak, bk in zip(a, b, strict=True)]
    fc, fd = fun(c), fun(d)
    for _ in range(iters):
        left = [x < y for x, y in zip(fc, fd, strict=True)]
        for k, lk in enumerate(left):
            if lk:  # the minimum is in [a, d]
                b[k], d[k], fd[k] = d[k], c[k], fc[k]
                c[k] = b[k] - g * (b[k] - a[k])
            else:
                a[k], c[k], fc[k] = c[k], d[k], fd[k]
                d[k] = a[k] + g * (b[k] - a[k])
        new = fun([ck if lk else dk for ck, dk, lk in zip(c, d, left, strict=True)])
        for k, (lk, v) in enumerate(zip(left, new, strict=True)):
            if lk:
                fc[k] = v
            else:
                fd[k] = v
    return [0.5 * (ak + bk) for ak, bk in zip(a, b, strict=True)]
