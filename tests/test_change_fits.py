"""The change-time fits of the diagnosis bank (``gra_observer.change_fits``) against the
explicit least squares over the samples from each change time on, the healthy model before."""

import math

import numpy as np
import pytest

from gra_observer.change_fits import ChangeFits, change_times
from gra_observer.tone_search import _lstsq

W, NU, DT = 120, 3, 0.005


@pytest.fixture
def window():
    rng = np.random.default_rng(11)
    t = 1.0 + DT * np.arange(W)
    ys = rng.standard_normal((W, NU))
    ps = rng.standard_normal((W, NU, NU))
    ys[:, 1] += 3.0 * np.cos(2 * math.pi * 6.1 * t)
    sigma = np.array([0.5, 1.0, 2.0])
    return ChangeFits(W, change_times(W, 20, 30), sigma, 1.7), t, ys, ps, ys[:, :, None] + ps


def test_change_times_every_step_with_the_minimum_span_after_the_last():
    assert change_times(300, 20, 60).tolist() == list(range(0, 241, 20))
    assert change_times(10, 20, 60).tolist() == [0]
    with pytest.raises(ValueError, match=r"every \(0\)"):
        change_times(300, 0, 60)
    with pytest.raises(ValueError, match="must start at 0"):
        ChangeFits(10, np.array([2, 4]), np.ones(3), 1.0)


def test_tone_fits_equal_the_explicit_regressor_least_squares(window):
    fits, t, ys, ps, zs = window
    rng = np.random.default_rng(3)
    tones = [(f, rng.standard_normal((NU, NU)) + 1j * rng.standard_normal((NU, NU)))
             for f in (2.4, 6.1)]
    alphas, rss = fits.tones(t, ys, zs, fits.energies(ys, zs), tones)
    ks = fits.ks
    assert ks[0] == 0 and ks.size == 5
    for m, (f, T) in enumerate(tones):
        for k in range(ks.size):
            k0 = ks[k]
            for i in range(NU):
                R = fits.regressors(t[k0:], T[:, i], f)
                for v, target in enumerate((ys, zs[:, :, i])):
                    coef, want = _lstsq(R, target[k0:].ravel())
                    want += np.sum(ys[:k0] ** 2)  # the healthy model's residual before it
                    assert alphas[m, k, i, v] == pytest.approx(complex(coef[0], coef[1]),
                                                               rel=1e-9)
                    assert rss[m, k, i, v] == pytest.approx(want, rel=1e-9)


def test_loe_and_lock_fits_equal_the_explicit_least_squares_at_their_best_change_time(window):
    fits, t, ys, ps, zs = window
    energy = fits.energies(ys, zs)
    late = np.zeros((fits.ks.size, NU))
    late[1:] = 0.5
    a, raa, rss, best = fits.loe(ys, ps, float(np.sum(ys * ys)), late)
    lock, lip_rss, lock_best = fits.lock(zs, energy, late)
    for i in range(NU):
        scores, locks = [], []
        for k, k0 in enumerate(fits.ks):
            x, y = ps[k0:, :, i].ravel(), ys[k0:].ravel()
            a_k = min(max(float(x @ y) / float(x @ x), -1.0), 0.0)
            r = float(np.sum(ys[:k0] ** 2) + np.sum((y - a_k * x) ** 2))
            scores.append((r / (2 * 1.7) + late[k, i], a_k, float(x @ x), r))
            own = zs[k0:, i, i]
            p = float(np.mean(own))
            r_lock = float(np.sum(ys[:k0] ** 2) + np.sum(zs[k0:, :, i] ** 2)
                           - own.size * p * p)
            locks.append((r_lock / (2 * 1.7) + late[k, i], p, r_lock))
        assert lock_best[i] == int(np.argmin([s[0] for s in locks]))
        for k in range(fits.ks.size):  # each change time, the only one allowed
            only = np.full_like(late, np.inf)
            only[k] = 0.0
            p_k, rss_k, best_k = fits.lock(zs, energy, only)
            assert best_k[i] == k
            assert p_k[i] == pytest.approx(locks[k][1], rel=1e-9)
            assert rss_k[i] == pytest.approx(locks[k][2], rel=1e-9)
        k_best = int(np.argmin([s[0] for s in scores]))
        assert best[i] == k_best
        _, a_k, xx, r = scores[k_best]
        assert a[i] == pytest.approx(a_k, abs=1e-12)
        assert raa[i] == pytest.approx(xx, rel=1e-12) and rss[i] == pytest.approx(r, rel=1e-9)
