"""Numerical helpers of the fault diagnosis (:mod:`gra_observer.diagnosis`): small least
squares, the single-tone energy of a window as a function of frequency, and a batched
golden-section search of it, and the candidate frequencies of a window (the periodogram peak
refined by that search: the single-tone maximum-likelihood frequency estimate, Rife and
Boorstyn, *IEEE Trans. Inf. Theory* 20(5), 1974).  Plain numpy; no state but the candidate
search's periodogram set-up."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ToneCandidates", "_ToneEnergy", "_golden", "_golden_ahead", "_lstsq", "_median_rows",
           "_ring_window"]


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


def _ring_window(buf: np.ndarray, buf_ps: np.ndarray, start: int,
                 sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The window of the diagnosis's ring buffer (``Diagnoser._window``), oldest row
    ``start`` first: ``t``, ``d_hat / sigma`` and the filtered responses over ``sigma``
    (``buf_ps``, the buffer's view as (W, nu, nu)).  The quotients are those of
    ``np.roll(buf, -start, axis=0)`` then divide, formed straight into place (no rolled
    copy of the buffer)."""
    W, nu = buf_ps.shape[:2]
    c, rest = start, W - start
    t = np.concatenate((buf[c:, 0], buf[:c, 0]))
    ys, ps = np.empty((W, nu)), np.empty((W, nu, nu))
    np.divide(buf[c:, 1 : 1 + nu], sigma, out=ys[:rest])
    np.divide(buf[:c, 1 : 1 + nu], sigma, out=ys[rest:])
    np.divide(buf_ps[c:], sigma[:, None], out=ps[:rest])
    np.divide(buf_ps[:c], sigma[:, None], out=ps[rest:])
    return t, ys, ps


def _median_rows(a: np.ndarray) -> np.ndarray:
    """``np.median(a, axis=1)`` of a 2-d array, by one sort: the same middle values and the
    same mean of the two (``(a + b) / 2``), without ``np.median``'s wrapper (about a tenth of
    an evaluation's cost).  A row holding NaN gives NaN, as there (a NaN sorts last)."""
    s = np.sort(a, axis=1)
    h = a.shape[1] // 2
    med = s[:, h] if a.shape[1] % 2 else (s[:, h - 1] + s[:, h]) / 2.0
    return np.where(np.isnan(s[:, -1]), np.nan, med)


class _ToneEnergy:
    """Minus the energy of signals ``sigs[k]`` (channels, W) explained by ``[1, cos, sin]`` at
    ``f[k]`` (summed over the channels), for the golden-section search.

    The constant's share, ``(sum x)^2 / W``, does not depend on ``f`` and is left out; what
    remains is the de-meaned signal's projection ``P = x . exp(j w t)`` on the de-meaned
    ``cos`` and ``sin``.  With ``S1``, ``S2`` the window sums of ``exp(j w t)`` and
    ``exp(2 j w t)``, their 2 x 2 Gram matrix is ``a I + [[Re b, Im b], [Im b, -Re b]]`` with
    ``a = (W - |S1|^2 / W) / 2`` and ``b = (S2 - S1^2 / W) / 2``, whose inverse gives the
    energy ``(a |P|^2 - Re(conj(b) P^2)) / (a^2 - |b|^2)`` per channel.

    When ``W = m b`` (:func:`_block`; 300 = 15 x 20 by default) the window is an ``m x b``
    grid, ``tau_{bi+r} ~ tau_{bi} + tau_r``, and ``exp(j w tau)`` factors into a coarse row
    ``A_i = exp(j w tau_{bi})`` and a fine one ``B_r = exp(j w tau_r)``: ``P = A . (X B)``
    with ``X`` the signal as ``m x b``, ``S1 = sum A sum B``, ``S2 = sum A^2 sum B^2``.  That
    takes ``2 (m + b)`` complex exponentials a call instead of ``2 W``, and products instead
    of the window-long ones (the exponentials and the sums were most of the search's cost).
    It differs from the direct sums by rounding (``tau_{bi} + tau_r`` against
    ``tau_{bi+r}``, and the order of the sums), about 1e-14 of the energy; the search uses the
    values only to compare two of them, so its result is the same unless two differ by less
    than that.  Other ``W`` take the direct sums."""

    def __init__(self, t: np.ndarray, sigs: np.ndarray) -> None:
        jtau = 2j * math.pi * (t - t[0])
        self.n = n = t.size
        b = _block(n)
        self._direct = n % b != 0
        x = sigs - sigs.mean(axis=2, keepdims=True)
        if self._direct:
            self.jtau = jtau
            # the de-meaned signals and a row of ones, whose projection is S1; complex once
            # here, which the product with exp(j w t) would otherwise do every call
            self.x = np.concatenate([x, np.ones((sigs.shape[0], 1, n))], axis=1).astype(complex)
            return
        m = n // b
        self._m, self._b = m, b
        coarse, fine = jtau[::b], jtau[:b]
        self._grid = np.concatenate([coarse, fine, 2.0 * coarse, 2.0 * fine])
        self._cuts = np.array([0, m, m + b, 2 * m + b])  # A, B, A^2, B^2
        self.x = x.reshape(sigs.shape[0], sigs.shape[1], m, b).astype(complex)

    def __call__(self, f: list[float]) -> list[float]:
        """The energies at ``f[k]`` for signal ``k``."""
        return [v for (v,) in self.many([[x] for x in f])]

    def many(self, f: list[list[float]]) -> list[list[float]]:
        """The energies at each of ``f[k]`` (the same number for every ``k``) for signal
        ``k``, in one batch (:func:`_golden_ahead`)."""
        # numpy for the window sums, plain complex arithmetic for the few per-signal terms
        K, P = len(f), len(f[0])
        if self._direct:
            e = np.exp(np.multiply.outer(f, self.jtau))  # (K, P, W)
            s2s = np.sum(e * e, axis=2).ravel().tolist()
            proj = (self.x[:, None] @ e[..., None]).reshape(K * P, -1).tolist()
            return self._energies([p[-1] for p in proj], s2s, [p[:-1] for p in proj], P)
        m, b = self._m, self._b
        ex = np.exp(np.multiply.outer(f, self._grid))  # (K, P, 2 (m + b)): A, B, A^2, B^2
        xb = self.x[:, None] @ ex[:, :, None, m : m + b, None]  # (K, P, channel, m, 1): X B
        proj = (xb[..., 0] @ ex[:, :, :m, None]).reshape(K * P, -1).tolist()  # A . (X B)
        sums = np.add.reduceat(ex.reshape(K * P, -1), self._cuts, axis=1).tolist()
        s1s = [sa * sb for sa, sb, _, _ in sums]
        s2s = [sa2 * sb2 for _, _, sa2, sb2 in sums]
        return self._energies(s1s, s2s, proj, P)

    def _energies(self, s1s: list, s2s: list, projs: list, per: int) -> list[list[float]]:
        n = float(self.n)
        out = []
        for s1, s2, proj in zip(s1s, s2s, projs, strict=True):
            a = 0.5 * (n - (s1.real * s1.real + s1.imag * s1.imag) / n)
            b = 0.5 * (s2 - s1 * s1 / n)
            bc = b.conjugate()
            quad = 0.0
            for p in proj:
                quad += a * (p.real * p.real + p.imag * p.imag) - (bc * p * p).real
            out.append(-quad / (a * a - (b.real * b.real + b.imag * b.imag)))
        return [out[k : k + per] for k in range(0, len(out), per)]


def _block(size: int) -> int:
    """The fine block of :class:`_ToneEnergy`: the smallest divisor of ``size`` from its
    square root to twice that, or ``size + 1`` (no such divisor: the direct sums)."""
    root = math.isqrt(size)
    for b in range(max(root, 2), 2 * root + 1):
        if size % b == 0:
            return b
    return size + 1


def _golden(fun, lo: np.ndarray, hi: np.ndarray, iters: int = 9) -> list[float]:
    """Minimisers of unimodal functions on ``[lo, hi]`` by golden-section search, several
    problems at once: ``fun`` maps a list of abscissae (one per problem) to the list of
    their values, so that each step costs one batched evaluation."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    states = [(ak, bk, bk - g * (bk - ak), ak + g * (bk - ak))
              for ak, bk in zip((float(x) for x in lo), (float(x) for x in hi), strict=True)]
    fc, fd = fun([s[2] for s in states]), fun([s[3] for s in states])
    for _ in range(iters):
        left = [x < y for x, y in zip(fc, fd, strict=True)]
        steps = [_after(s, lk) for s, lk in zip(states, left, strict=True)]
        states = [state for state, _ in steps]
        new = fun([point for _, point in steps])
        for k, (lk, v) in enumerate(zip(left, new, strict=True)):
            # the minimum in [a, d]: the old c is the new d; else the old d is the new c
            fc[k], fd[k] = (v, fc[k]) if lk else (fd[k], v)
    return [0.5 * (s[0] + s[1]) for s in states]


def _golden_ahead(fun, lo: np.ndarray, hi: np.ndarray, iters: int = 9,
                  depth: int = 3) -> list[float]:
    """:func:`_golden`, with the next ``depth`` steps' abscissae evaluated in one batch.

    Where a step puts its new point depends only on the bracket and on which of the two
    inner points was lower, so that the points of the next ``depth`` steps are known up to
    ``2^depth - 1`` alternatives before any of them is evaluated.  ``fun`` maps a list, per
    problem, of abscissae (the same number for each) to the list of their values; each
    batch evaluates all the alternatives, then the steps are taken as :func:`_golden` takes
    them, with the same arithmetic on the bracket, so that the result is the same whenever
    ``fun`` gives the same values (calls, not points, were the cost: a few small arrays
    each).  The first batch holds the two starting points and the first step's two
    alternatives."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    K = len(lo)
    a, b = [float(x) for x in lo], [float(x) for x in hi]
    c = [bk - g * (bk - ak) for ak, bk in zip(a, b, strict=True)]
    d = [ak + g * (bk - ak) for ak, bk in zip(a, b, strict=True)]
    states = [(a[k], b[k], c[k], d[k]) for k in range(K)]
    # first batch: c, d, and the first step's point after either outcome
    first = [_after(s, True) for s in states], [_after(s, False) for s in states]
    vals = fun([[s[2], s[3], first[0][k][1], first[1][k][1]] for k, s in enumerate(states)])
    fcd = []
    for k in range(K):
        fc, fd, v_left, v_right = vals[k]
        if iters == 0:
            fcd.append((fc, fd))
            continue
        left = fc < fd
        states[k] = (first[0] if left else first[1])[k][0]
        fcd.append((v_left, fc) if left else (fd, v_right))  # (f(c), f(d)) of the new bracket
    done = min(iters, 1)
    while done < iters:
        n = min(depth, iters - done)
        trees = [_tree(states[k], fcd[k], n) for k in range(K)]
        vals = fun([pts for pts, _ in trees])
        for k, (_, walk) in enumerate(trees):
            states[k], fcd[k] = walk(vals[k])
        done += n
    return [0.5 * (s[0] + s[1]) for s in states]


def _after(state: tuple[float, float, float, float], left: bool):
    """One step of :func:`_golden` on the bracket ``(a, b, c, d)``: the new bracket and its
    new point (the same operations, so the same floats)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b, c, d = state
    if left:  # the minimum is in [a, d]
        b, d = d, c
        c = b - g * (b - a)
        return (a, b, c, d), c
    a, c = c, d
    d = a + g * (b - a)
    return (a, b, c, d), d


def _tree(state, fcd: tuple[float, float], n: int):
    """The abscissae of the next ``n`` steps from ``state`` (whose ``f(c), f(d)`` are
    ``fcd``: the first step's outcome is known), every alternative, in heap order; and the
    function that, given their values, takes the steps."""
    nodes = [_after(state, fcd[0] < fcd[1])]  # node j's children: 2j + 1 (left), 2j + 2
    for j in range(2 ** (n - 1) - 1):
        nodes += [_after(nodes[j][0], True), _after(nodes[j][0], False)]

    def walk(vals: list[float]):
        fc, fd = fcd
        left = fc < fd
        j = 0
        while True:
            fc, fd = (vals[j], fc) if left else (fd, vals[j])
            left = fc < fd
            if 2 * j + 1 >= len(nodes):
                return nodes[j][0], (fc, fd)
            j = 2 * j + 1 if left else 2 * j + 2

    return [pt for _, pt in nodes], walk


class ToneCandidates:
    """Candidate oscillation frequencies of windows of ``W`` samples at ``dt`` in the band
    ``[f_min, f_max]`` (Hz).

    A signal's candidate is its periodogram peak in the band (Hann window, zero-padded to at
    least twice ``W``), kept when it stands ``peak_ratio`` above the band's median, refined by
    golden section on the single-tone least-squares fit within one bin of it; all signals at
    once, one batched fit per golden-section step.  A refined frequency within ``edge`` (a
    fraction of ``f_min``) above ``f_min`` is a trend, a step in the window, not an
    oscillation; one within ``merge`` (a fraction) of an earlier candidate is a duplicate.

    Raises
    ------
    ValueError
        If the band holds fewer than three periodogram bins.
    """

    def __init__(self, W: int, dt: float, f_min: float, f_max: float, peak_ratio: float,
                 edge: float, merge: float) -> None:
        self.W, self.f_min, self.f_max = int(W), float(f_min), float(f_max)
        self.peak_ratio, self.edge, self.merge = float(peak_ratio), float(edge), float(merge)
        self._nfft = 1 << int(math.ceil(math.log2(2 * self.W)))
        self.freqs = np.fft.rfftfreq(self._nfft, dt)
        band = np.flatnonzero((self.freqs >= f_min) & (self.freqs <= f_max))
        if band.size < 3:
            raise ValueError(f"f_min ({f_min:g} Hz) to f_max ({f_max:g} Hz) holds "
                             f"{band.size} periodogram bin(s) of {self.freqs[1]:.3g} Hz; "
                             f"widen the band (or the window)")
        self._band = slice(int(band[0]), int(band[-1]) + 1)  # contiguous
        self._hann = np.hanning(self.W)

    @property
    def resolution(self) -> float:
        """The periodogram's bin width (Hz)."""
        return float(self.freqs[1])

    def __call__(self, t: np.ndarray, sigs: np.ndarray) -> list[float]:
        """The candidates of ``sigs`` (signal, channel, time), sampled at ``t``, in signal
        order."""
        x = (sigs - sigs.mean(axis=2, keepdims=True)) * self._hann
        F = np.fft.rfft(x, n=self._nfft, axis=2)[:, :, self._band]
        spec = np.sum(F.real * F.real + F.imag * F.imag, axis=1)  # (signal, band bin)
        med = _median_rows(spec)
        q = np.argmax(spec, axis=1)  # band bin of each signal's peak
        # A tone of the sizes that matter stands tens of times above the median of the band;
        # coloured noise alone rarely reaches peak_ratio.  No candidate, no cost (most
        # healthy windows stop here).
        tuned = np.flatnonzero(spec[np.arange(sigs.shape[0]), q] > self.peak_ratio * med)
        if tuned.size == 0:
            return []
        half = self.resolution
        f0 = self.freqs[q[tuned] + self._band.start]
        lo, hi = np.maximum(f0 - half, self.f_min), np.minimum(f0 + half, self.f_max)
        refined = _golden_ahead(_ToneEnergy(t, sigs[tuned]).many, lo, hi)
        out: list[float] = []
        edge = (1.0 + self.edge) * self.f_min
        for f_fit in refined:
            if f_fit >= edge and not any(abs(f_fit - f) <= self.merge * f for f in out):
                out.append(float(f_fit))
        return out
