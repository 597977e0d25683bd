"""The size of an identified fault from its whole record (:mod:`gra_observer.diagnosis`).

The hypothesis bank decides the kind on a sliding window; once a kind is identified on a
surface, its size is better estimated with that hypothesis held fixed over *all* the data
since the fault began (a growing window: recursive least squares with the model structure
fixed, Ljung, *System Identification*, 2nd ed., 1999, Sec. 11.2): the noise of ``d_hat`` is
averaged over more samples, and the window's samples from before the onset, which follow
the healthy model, are left out.

The onset is the maximum-likelihood change time of the identified hypothesis against the
healthy one (Basseville and Nikiforov, *Detection of Abrupt Changes*, 1993, Sec. 2.2): with
``g_k`` the log-likelihood gain of sample ``k`` (the fault model's prediction ``m_k`` of the
whitened ``d_hat`` ``y_k``: ``g_k = |y_k|^2 - |y_k - m_k|^2``), the change time maximises
``sum_{k' >= k} g_k'``.  The ``d -> d_hat`` map's transient (time constants below 0.25 s,
:mod:`gra_observer.fault_response`) is skipped after it (``settle``).

On the record from there, with ``y`` the whitened ``d_hat`` and ``p_i`` surface ``i``'s
filtered ``u_h`` (the regressors of :class:`gra_observer.diagnosis.Diagnoser`), whitened alike:

* LOE: ``a = (y . p_i) / (p_i . p_i)`` (``l = 1 + a``, clipped to [0, 1]);
* OFC: the frequency maximising the energy explained by ``Re(alpha exp(j w t)) T(f)[:, i]``
  (the single-tone maximum-likelihood estimate, Rife and Boorstyn, *IEEE Trans. Inf.
  Theory* 20(5), 1974, with the channels weighted by the known response), refined by golden
  section around the window's estimate, and ``alpha`` by least squares at it (target ``y``
  for a liquid OFC, ``y + p_i`` for a solid one, whose ``d`` holds ``-u_h``).

The whitening is by the full covariance ``Sigma_d`` of ``d_hat``'s noise (the observer
design's): ``W = L^-1`` with ``L L' = Sigma_d``, generalised least squares (Aitken, *Proc.
R. Soc. Edinburgh* 55, 1935), not by each channel's deviation as the window's bank does.  The
sensor noise reaches roa's and ria's ``d_hat`` with a correlation of about -0.9, so that a
combination of the two is far less noisy than either.  On noise-only ``d_hat`` of healthy
runs (1.85 s records, 1-10 Hz) the error of a fitted ria amplitude fell from 0.040-0.044 deg
(median over 76 records) to 0.018-0.020 deg.

An oscillation's fitted ``alpha`` is the fundamental of the surface's motion; when the rate
limit clips that motion, the fault's own oscillation is fitted on the whole simulated waveform
through the record's healthy deflections (:meth:`FaultRecord.waveform`,
:mod:`gra_observer.rate_limit`).  The clipped motion of a liquid OFC also lacks part of the
surface's healthy motion, which can show in ``d_hat`` more than the oscillation itself: the
strongest tone left in the record's residual is tried as the oscillation's frequency, and kept
when its waveform explains the record better (:meth:`FaultSizer._rival`).

A lock's position is the window's (a mean; its error is far within the target).  Plain
numpy; the record is a ring buffer of the diagnosis's own rows and of ``u_h``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from gra_contract.topics import FAULT_KINDS
from gra_observer.rate_limit import (
    AMPLIFICATION_MAX,
    SLOPE_MIN,
    WaveFit,
    clipped,
    fault_amplitude,
    follow,
    slope,
    waveform_fit,
)
from gra_observer.tone_search import _golden

__all__ = ["FaultRecord", "FaultSizer", "Wave", "change_index", "whitening"]

_LOE, _OFC_LIQUID, _OFC_SOLID = (FAULT_KINDS[k] for k in ("loe", "ofc_liquid", "ofc_solid"))
#: Time skipped after an identified fault's estimated onset before its record counts (s):
#: the d -> d_hat map's transient (its time constants are below 0.25 s; the step response
#: is within 3 % after 0.15 s).
SETTLE = 0.15
#: Shortest record after the onset's transient (s) whose estimate replaces the window's.
RECORD_MIN = 0.5
#: Levenberg-Marquardt steps of a clipped oscillation's waveform fit started from the
#: previous evaluation's estimate (0.1 s earlier, close): each evaluation refines it further.
WARM_STEPS = 1


def whitening(noise: np.ndarray) -> np.ndarray:
    """``W`` with ``W Sigma W' = I`` for the noise covariance ``Sigma`` (lower triangular, the
    inverse Cholesky factor; module docstring).

    Parameters
    ----------
    noise : ndarray, shape (nu,) or (nu, nu)
        The channels' standard deviations (uncorrelated noise) or their covariance.  A
        channel without noise is given a floor of 1e-9 (the diagnosis's own).

    Raises
    ------
    ValueError
        If ``noise`` is not finite, of another shape, or not a covariance.
    """
    noise = np.asarray(noise, dtype=float)
    cov = np.diag(noise**2) if noise.ndim == 1 else noise
    if cov.ndim != 2 or cov.shape[0] != cov.shape[1] or not np.all(np.isfinite(cov)):
        raise ValueError(f"noise: need finite standard deviations (nu,) or a covariance "
                         f"(nu, nu), got shape {noise.shape}")
    try:
        lower = np.linalg.cholesky(0.5 * (cov + cov.T) + 1e-18 * np.eye(cov.shape[0]))
    except np.linalg.LinAlgError:
        raise ValueError(f"noise: not a covariance (not positive semi-definite): "
                         f"{cov.tolist()}") from None
    return np.linalg.solve(lower, np.eye(cov.shape[0]))


def change_index(gain: np.ndarray) -> int:
    """Index ``k`` maximising ``sum(gain[k:])``: the maximum-likelihood change time of a
    model whose per-sample log-likelihood gain over the old one is ``gain`` (module
    docstring)."""
    tail = np.cumsum(gain[::-1])[::-1]
    return int(np.argmax(tail))


class Wave(NamedTuple):
    """An oscillation's own size from its record (:meth:`FaultRecord.waveform`)."""

    fit: WaveFit  # its oscillation, frequency, residual and deviations (std 0: unclipped)
    clipped: bool  # whether the rate limit or the stops clip it
    slope: float = 1.0  # d log|fundamental| / d log A at beta (a solid OFC's; else 1)

    def tells_amplitude(self, misfit_max: float) -> bool:
        """Whether the fault's own amplitude is known from it: unclipped, or the clipping
        makes it at most ``AMPLIFICATION_MAX`` times less certain, the waveform fits the
        record down to ``misfit_max`` and (a solid OFC) the fundamental's slope is at least
        ``SLOPE_MIN``."""
        fit = self.fit
        return not self.clipped or (fit.std <= AMPLIFICATION_MAX * fit.std_free
                                    and fit.misfit <= misfit_max and self.slope >= SLOPE_MIN)


class FaultRecord:
    """Ring buffer of the last ``rows`` diagnosis rows, and the fixed-hypothesis estimates
    over it (module docstring).

    Parameters
    ----------
    response : gra_observer.fault_response.FaultResponse
        The ``d -> d_hat`` map (its frequency response ``T(f)``).
    noise : ndarray, shape (nu,) or (nu, nu)
        The noise of ``d_hat`` (:func:`whitening`): each channel's deviation (rad) or the
        covariance (rad^2).
    rows : int
        Length of the record (steps).
    settle : int
        Steps skipped after the estimated onset (the map's transient).
    """

    def __init__(self, response, noise: np.ndarray, rows: int, settle: int) -> None:
        if rows < 2 or settle < 0:
            raise ValueError(f"record: need rows >= 2 and settle >= 0, got {rows} and "
                             f"{settle}")
        self.response = response
        self.whiten = whitening(noise)
        self.nu = nu = self.whiten.shape[0]
        self.rows = rows
        self.settle = settle
        self._buf = np.zeros((rows, 1 + nu + nu * nu))
        self._u_h = np.zeros((rows, nu))
        self._count = 0
        self._kernels: dict[int, tuple[int, np.ndarray]] = {}  # _respond's, per surface
        self._ready: tuple[int, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    def reset(self) -> None:
        """Empty the record."""
        self._buf[:] = 0.0
        self._u_h[:] = 0.0
        self._count = 0
        self._ready = None

    def push(self, row: np.ndarray, u_h: Any) -> None:
        """Append one diagnosis row (``t``, ``d_hat`` (nu), filtered ``u_h`` (nu x nu)) and the
        healthy deflections ``u_h`` (nu) of the same step."""
        slot = self._count % self.rows
        self._buf[slot] = row
        self._u_h[slot] = u_h
        self._count += 1

    def _ordered(self, buf: np.ndarray) -> np.ndarray:
        n = min(self._count, self.rows)
        return np.roll(buf, -(self._count % self.rows), axis=0)[self.rows - n :]

    def _data(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``t``, the whitened ``d_hat`` and filtered ``u_h`` of the record, oldest first (as
        ``Diagnoser._window``, whose whitening is by each channel's deviation).  Formed once
        per pushed row, however many fits of an evaluation read it (they only read it)."""
        if self._ready is not None and self._ready[0] == self._count:
            return self._ready[1]
        nu = self.nu
        buf = self._ordered(self._buf)
        ys = buf[:, 1 : 1 + nu] @ self.whiten.T
        ps = np.matmul(self.whiten, buf[:, 1 + nu :].reshape(-1, nu, nu))
        self._ready = (self._count, (buf[:, 0], ys, ps))
        return buf[:, 0], ys, ps

    def _tone(self, t: np.ndarray, target: np.ndarray, i: int,
              f: float) -> tuple[complex, float]:
        """Least-squares ``alpha`` of ``target ~ Re(alpha exp(j w t)) c`` with ``c = W T(f)[:,
        i]``, and the energy it explains.  The regressors ``Re x``, ``-Im x`` of ``x
        = exp(j w t) c`` enter only through the record's projections on ``exp(j w t)``, as
        in ``Diagnoser._tone_fits``: ``Re x . Re x = (n |c|^2 + Re(S c.c)) / 2``, ``Im x .
        Im x = (n |c|^2 - Re(S c.c)) / 2``, ``Re x . Im x = Im(S c.c) / 2`` with ``S = sum
        exp(2 j w t)``."""
        c = self.whiten @ self.response.at(f)[:, i]
        e = np.exp(2j * math.pi * f * t)
        proj = complex(c @ (e @ target))
        q = complex(e @ e) * complex(c @ c)
        cc = t.size * float(np.sum(np.abs(c) ** 2))
        G = 0.5 * np.array([[cc + q.real, -q.imag], [-q.imag, cc - q.real]])
        b = np.array([proj.real, -proj.imag])
        try:
            coef = np.linalg.solve(G, b)
        except np.linalg.LinAlgError:  # c vanishing: no fit
            return 0j, 0.0
        return complex(coef[0], coef[1]), float(b @ coef)

    def loe(self, surface: int, a: float, min_rows: int) -> float | None:
        """``a = l - 1`` of an LOE on ``surface`` over the record since its onset, or
        ``None`` when fewer than ``min_rows`` samples follow the onset's transient.

        Parameters
        ----------
        surface : int
        a : float
            The window's estimate, the hypothesis whose change time is sought.
        min_rows : int
        """
        t, ys, ps = self._data()
        p = ps[:, :, surface]
        m = a * p
        start = change_index(np.sum(m * (2.0 * ys - m), axis=1)) + self.settle
        if t.size - start < min_rows:
            return None
        raa = float(np.sum(p[start:] ** 2))
        if raa <= 0.0:
            return None
        return min(max(float(np.sum(ys[start:] * p[start:])) / raa, -1.0), 0.0)

    def oscillation(self, surface: int, solid: bool, alpha: complex, f: float,
                    half_width: float, f_band: tuple[float, float], min_rows: int,
                    f_centre: float | None = None) -> tuple[complex, float, int] | None:
        """``(alpha, f, onset)`` of an oscillation on ``surface`` (``d = Re(alpha exp(j 2 pi f
        t))``, minus ``u_h`` if ``solid``) over the record since its onset (``onset``: its
        index in the record, oldest first), or ``None`` when fewer than ``min_rows`` samples
        follow the onset's transient.

        Parameters
        ----------
        surface : int
        solid : bool
        alpha, f : complex, float
            The hypothesis whose change time is sought (the window's estimate, or better the
            previous estimate over the record: a frequency off by ``df`` turns the
            prediction's phase by ``2 pi df`` a second, and the samples far from the window
            stop counting for it).
        half_width : float
            Half-width of the frequency search (Hz; the window's uncertainty), clipped to
            ``f_band``.
        f_band : (float, float)
        min_rows : int
        f_centre : float, optional
            Centre of the frequency search (the window's estimate); default ``f``.
        """
        t, ys, ps = self._data()
        i = surface
        target = ys + ps[:, :, i] if solid else ys
        c = self.whiten @ self.response.at(f)[:, i]
        tone = (alpha * np.exp(2j * math.pi * f * t))[:, None] * c[None, :]
        m = tone.real
        # gain against healthy (y ~ 0): the solid model predicts y = tone - p_i
        pred = m - ps[:, :, i] if solid else m
        start = change_index(np.sum(pred * (2.0 * ys - pred), axis=1)) + self.settle
        if t.size - start < min_rows:
            return None
        t, target = t[start:], target[start:]
        f = f if f_centre is None else f_centre
        # the record's main lobe is 1 / T wide: scan the window's uncertainty at a quarter
        # of that, then refine the best point by golden section (unimodal there)
        step = min(0.25 / max(t[-1] - t[0], 1e-9), half_width)
        grid = np.arange(max(f - half_width, f_band[0]), min(f + half_width, f_band[1])
                         + 0.5 * step, step)
        best = float(grid[int(np.argmax([self._tone(t, target, i, fk)[1] for fk in grid]))])
        alpha_hat, f_hat = self._refine(t, target, i, max(best - step, f_band[0]),
                                        min(best + step, f_band[1]))
        return alpha_hat, f_hat, start - self.settle

    def _refine(self, t: np.ndarray, target: np.ndarray, surface: int, lo: float,
                hi: float) -> tuple[complex, float]:
        """``(alpha, f)``: the single tone of ``target`` whose frequency in ``[lo, hi]``
        explains most of it (golden section; unimodal there), and its least squares."""
        f_hat = _golden(lambda fs: [-self._tone(t, target, surface, fk)[1] for fk in fs],
                        np.array([lo]), np.array([hi]))[0]
        return self._tone(t, target, surface, f_hat)[0], f_hat

    def _respond(self, surface: int):
        """``d -> `` the whitened ``d_hat`` that a deflection error ``d`` on ``surface``
        gives (zero before its first sample; :meth:`FaultResponse.kernel`), by FFT
        convolution with the kernel, transformed once per surface."""
        got = self._kernels.get(surface)
        if got is None:
            h = self.response.kernel(surface, self.rows) @ self.whiten.T
            nfft = 1 << int(math.ceil(math.log2(2 * self.rows)))
            got = self._kernels[surface] = (nfft, np.fft.rfft(h, n=nfft, axis=0))
        nfft, H = got

        def respond(d: np.ndarray) -> np.ndarray:
            return np.fft.irfft(np.fft.rfft(d, n=nfft)[:, None] * H, n=nfft, axis=0)[: d.size]

        return respond

    def waveform(self, surface: int, solid: bool, alpha: complex, f: float, onset: int,
                 limits: tuple[float, float], noise_dof: float,
                 guess: tuple[complex, float] | None = None) -> Wave | None:
        """The fault's own oscillation behind the realised ``alpha`` at ``f`` on ``surface``
        from the record's ``onset`` on (:class:`Wave`); ``None`` when the record is too short
        or the fit fails.

        An oscillation the surface follows unclipped is its own (``beta = alpha``, deviation
        0).  A clipped one is fitted on its whole waveform (:func:`gra_observer.rate_limit.
        waveform_fit`), started from the amplitude whose fundamental is ``alpha``
        (:func:`gra_observer.rate_limit.fault_amplitude`) or from ``guess``, its frequency
        fitted too (the tone's, ``f``, can sit a per cent off).  The follower is
        simulated from one sample before the onset, where the surface is at its healthy
        deflection.

        Parameters
        ----------
        limits : (float, float)
            The rate limit times the step, and the stops (rad).
        noise_dof : float
            Correlated samples of ``d_hat`` that count as one.
        guess : (complex, float), optional
            The previous estimate of ``beta`` and ``f``.
        """
        t, ys, _ = self._data()
        first = max(onset - 1, 0)
        fit_from = onset - first + self.settle
        if t.size - first < 3 or fit_from >= t.size - first - 1:
            return None
        t, u_h = t[first:], self._ordered(self._u_h)[first:, surface]
        respond = self._respond(surface)
        observed = ys[first + fit_from :]
        if not clipped(t, u_h, solid, alpha, f, *limits):
            d = follow(t, u_h, solid, alpha, f, *limits) - u_h
            r = observed - respond(d)[fit_from:]
            rss = float(np.sum(r * r))
            return Wave(WaveFit(alpha, f, rss, rss / r.size, 0.0, 0.0), False)
        warm = guess is not None and abs(guess[0]) > 0.0
        if warm:
            start, f = guess
        else:
            found = fault_amplitude(t, u_h, fit_from, solid, alpha, f, *limits)
            if found is None:
                return None
            start = found[1]
        got = waveform_fit(t, u_h, fit_from, solid, start, f, *limits, observed, respond,
                           noise_dof, WARM_STEPS if warm else None)
        if got is None:
            return None
        return Wave(got, True, slope(t, u_h, fit_from, True, got.beta, got.f, *limits)
                    if solid else 1.0)

    def residual_peak(self, surface: int, solid: bool, alpha: complex, f: float, onset: int,
                      f_band: tuple[float, float], peak_ratio: float) -> float | None:
        """The frequency of the strongest tone left in the record from ``onset`` on once the
        oscillation ``alpha`` at ``f`` is removed (the periodogram of the whitened residual,
        channels summed, Hann window), more than three record bins from ``f`` and standing
        ``peak_ratio`` above the band's median; ``None`` if there is none."""
        t, target = self._target(surface, solid, onset)
        if t.size < 16:
            return None
        c = self.whiten @ self.response.at(f)[:, surface]
        res = target - ((alpha * np.exp(2j * math.pi * f * t))[:, None] * c[None, :]).real
        nfft = 1 << int(math.ceil(math.log2(2 * t.size)))
        F = np.fft.rfft((res - res.mean(axis=0)) * np.hanning(t.size)[:, None], n=nfft, axis=0)
        spec = np.sum(F.real * F.real + F.imag * F.imag, axis=1)
        freqs = np.fft.rfftfreq(nfft, float(t[1] - t[0]))
        band = (freqs >= f_band[0]) & (freqs <= f_band[1])
        if np.count_nonzero(band) < 3:
            return None
        med = float(np.median(spec[band]))
        spec = np.where(band & (np.abs(freqs - f) > 3.0 / (t[-1] - t[0])), spec, 0.0)
        q = int(np.argmax(spec))
        return float(freqs[q]) if spec[q] > peak_ratio * med else None

    def tone_at(self, surface: int, solid: bool, f: float, onset: int) -> complex:
        """The single-tone least-squares ``alpha`` at ``f`` of the record from ``onset`` on."""
        t, target = self._target(surface, solid, onset)
        return self._tone(t, target, surface, f)[0]

    def tone_near(self, surface: int, solid: bool, f: float, half_width: float, onset: int,
                  f_band: tuple[float, float]) -> tuple[complex, float]:
        """``(alpha, f)``: the single-tone least squares of the record from ``onset`` on, its
        frequency refined by golden section within ``half_width`` of ``f``."""
        t, target = self._target(surface, solid, onset)
        return self._refine(t, target, surface, max(f - half_width, f_band[0]),
                            min(f + half_width, f_band[1]))

    def _target(self, surface: int, solid: bool, onset: int) -> tuple[np.ndarray, np.ndarray]:
        """``t`` and the whitened target of an oscillation's fit (``d_hat``, plus the
        surface's filtered ``u_h`` for a solid one) from ``onset`` on, the transient skipped."""
        t, ys, ps = self._data()
        start = onset + self.settle
        return t[start:], (ys + ps[:, :, surface] if solid else ys)[start:]


class FaultSizer:
    """The identified fault's size over its record (module docstring), for
    :class:`gra_observer.diagnosis.Diagnoser`; does nothing when ``params.record`` is 0.

    Parameters
    ----------
    response : gra_observer.fault_response.FaultResponse
    noise : ndarray, shape (nu,) or (nu, nu)
        The noise of ``d_hat`` (:class:`FaultRecord`).
    dt : float
        Step (s).
    params : gra_observer.diagnosis.DiagnosisParams
        ``record`` (s), ``f_min``, ``f_max``, ``noise_dof``, ``penalty``, ``misfit_max``.
    f_bin : float
        The window periodogram's bin (Hz): the half-width of the frequency search around
        the window's estimate.
    limits : (float, float), optional
        The actuator's rate limit times ``dt`` and its stops (rad), through which an
        oscillation's own amplitude is recovered; ``None`` (no servo model: the command is
        the deflection) takes the realised amplitude for it.
    """

    def __init__(self, response, noise: np.ndarray, dt: float, params: Any,
                 f_bin: float, limits: tuple[float, float] | None = None,
                 peak_ratio: float = 8.0) -> None:
        self._last: Any = None  # the previous sized fit: the onset's hypothesis
        self._guess: tuple[complex, float] | None = None  # its fault's own beta and f
        self._moved = False  # its frequency was taken from the record's residual
        self.limits = limits
        rows = int(round(params.record / dt))
        self.record = (FaultRecord(response, noise, rows, int(round(SETTLE / dt)))
                       if rows >= 2 else None)
        self.min_rows = max(int(round(RECORD_MIN / dt)), 1)
        self.band = (float(params.f_min), float(params.f_max))
        self.f_bin = float(f_bin)
        self.noise_dof, self.penalty = float(params.noise_dof), float(params.penalty)
        self.misfit_max = float(params.misfit_max)
        self.peak_ratio = float(peak_ratio)

    def reset(self) -> None:
        self._last = None
        self._guess = None
        self._moved = False
        if self.record is not None:
            self.record.reset()

    def push(self, row: np.ndarray, u_h: Any) -> None:
        if self.record is not None:
            self.record.push(row, u_h)

    def size(self, fit: Any, l_window: float) -> Any:
        """``fit`` (a ``Diagnoser`` fit) with its size re-estimated over the record: an
        LOE's ``a``, an oscillation's ``alpha`` and ``f``.  Without a record, or with too
        short a one after the onset, the window's: ``f`` unchanged, an LOE's ``a =
        l_window - 1`` (the diagnosis's weighted mean of its windows).  An oscillation's
        onset is sought with the previous estimate over the record when there is one of
        the same kind and surface (:meth:`FaultRecord.oscillation`).  An oscillation sized
        over the record also gets its own amplitude, ``demand`` (:meth:`FaultRecord.
        waveform`; -1 when the clipping makes it more than ``AMPLIFICATION_MAX`` times less
        certain than the motion, when the waveform does not fit the record down to
        ``misfit_max``, or, for a solid OFC, when its fundamental's slope is below
        ``SLOPE_MIN``), and may move to a clipped oscillation that explains the record better
        (:meth:`_rival`); the window's keeps ``demand`` -1."""
        rec = self.record
        if fit.kind == _LOE:
            a = None if rec is None else rec.loe(fit.surface, fit.a, self.min_rows)
            return replace(fit, a=l_window - 1.0 if a is None else a)
        if rec is None or fit.kind not in (_OFC_LIQUID, _OFC_SOLID):
            return fit
        last = self._last
        same = last is not None and (last.kind, last.surface) == (fit.kind, fit.surface)
        hyp = last if same else fit
        solid = fit.kind == _OFC_SOLID
        moved = same and self._moved  # then searched around its own frequency, not the window's
        out = rec.oscillation(fit.surface, solid, hyp.alpha, hyp.f, self.f_bin, self.band,
                              self.min_rows, f_centre=hyp.f if moved else fit.f)
        if out is None:
            self._last = self._guess = None
            self._moved = False
            return fit
        alpha, f, onset = out
        if self.limits is None:
            self._last = replace(fit, alpha=alpha, f=f, demand=abs(alpha))
            return self._last
        wave = rec.waveform(fit.surface, solid, alpha, f, onset, self.limits, self.noise_dof,
                            guess=self._guess if same else None)
        # another oscillation can hide only behind one whose waveform does not fit the record
        rival = (None if wave is not None and wave.fit.misfit <= self.misfit_max
                 else self._rival(fit.surface, solid, alpha, f, onset, wave))
        if rival is not None:
            (alpha, f, wave), moved = rival, True
        if wave is not None and wave.clipped and self.band[0] <= wave.fit.f <= self.band[1]:
            # the waveform's frequency, and the motion's fundamental at it
            f = wave.fit.f
            alpha = rec.tone_at(fit.surface, solid, f, onset)
        self._moved = moved
        self._guess = None if wave is None else (wave.fit.beta, wave.fit.f)
        known = wave is not None and wave.tells_amplitude(self.misfit_max)
        demand = abs(wave.fit.beta) if known else -1.0
        self._last = replace(fit, alpha=alpha, f=f, demand=demand)
        return self._last

    def _rival(self, surface: int, solid: bool, alpha: complex, f: float, onset: int,
               wave: Wave | None) -> tuple[complex, float, Wave] | None:
        """An oscillation at another frequency, clipped by the rate limit, that explains the
        record better than the one at ``f`` by one parameter's penalty: ``(alpha, f, wave)``,
        or ``None``.

        A liquid OFC far past the rate limit also takes most of the healthy motion from its
        surface, and that loss (of a probing signal's sines, say) can outweigh, in ``d_hat``,
        the oscillation's own fundamental, which the estimator passes weakly at 8-10 Hz: the
        window's single-tone fits then take the loss's frequency for the oscillation's.  The
        oscillation itself is then the strongest tone left in the record's residual, and the
        follower simulated at its frequency predicts the loss as well
        (:meth:`FaultRecord.waveform`)."""
        rec = self.record
        f2 = rec.residual_peak(surface, solid, alpha, f, onset, self.band, self.peak_ratio)
        if f2 is None:
            return None
        alpha2, f2 = rec.tone_near(surface, solid, f2, self.f_bin, onset, self.band)
        wave2 = rec.waveform(surface, solid, alpha2, f2, onset, self.limits, self.noise_dof)
        if wave2 is None or not wave2.clipped:
            return None
        here = math.inf if wave is None else wave.fit.rss
        if not wave2.fit.rss < here - 2.0 * self.noise_dof * self.penalty:
            return None
        return alpha2, f2, wave2
