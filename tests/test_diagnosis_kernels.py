"""The fault diagnosis's fast numerical kernels against the plain forms they replace.

``_golden_ahead`` must take the same steps as ``_golden`` (so the same result, float for
float); the factorised ``_ToneEnergy`` must match the direct window sums to rounding; the
filter step, the window and the median must be bit-identical to the numpy expressions they
stand for.
"""

import math

import numpy as np
import pytest

from gra_observer.tone_search import _block, _golden, _golden_ahead, _median_rows, _ToneEnergy


def _direct_energy(t, sig, f):
    """Minus the energy of ``sig`` (channels, W) explained by de-meaned cos, sin at ``f``."""
    x = sig - sig.mean(axis=1, keepdims=True)
    w = 2 * math.pi * f * (t - t[0])
    R = np.column_stack([np.cos(w) - np.cos(w).mean(), np.sin(w) - np.sin(w).mean()])
    G = R.T @ R
    return -sum(float(r @ np.linalg.solve(G, r)) for r in (x @ R))


@pytest.mark.parametrize("kind", ["quadratic", "multimodal", "ties"])
def test_golden_ahead_takes_the_steps_of_golden(kind):
    rng = np.random.default_rng(11)
    for _ in range(200):
        K = int(rng.integers(1, 5))
        lo = rng.uniform(0.0, 10.0, K)
        hi = lo + rng.uniform(0.01, 1.0, K)
        centres = rng.uniform(lo - 0.2, hi + 0.2)

        def value(k, x, centres=centres):
            if kind == "quadratic":
                return (x - centres[k]) ** 2
            if kind == "multimodal":
                return math.sin(7.0 * x + k)
            return float(round(3.0 * x))  # plateaus: equal values at both points

        def one(xs):
            return [value(k, x) for k, x in enumerate(xs)]

        def many(pts):
            return [[value(k, x) for x in p] for k, p in enumerate(pts)]

        for iters in (0, 1, 2, 5, 9):
            for depth in (1, 2, 3, 4):
                assert _golden_ahead(many, lo, hi, iters, depth) == _golden(one, lo, hi, iters)


@pytest.mark.parametrize("n", [300, 301, 16, 97])
def test_tone_energy_matches_the_direct_sums(n):
    rng = np.random.default_rng(n)
    t = 3.0 + 0.005 * np.arange(n)
    sigs = rng.standard_normal((3, 3, n)) + 0.3
    sigs[0] += 2.0 * np.sin(2 * math.pi * 6.1 * t + 0.4)
    f = [6.1, 2.3, 10.9]
    energy = _ToneEnergy(t, sigs)
    got = energy(f)
    many = energy.many([[x, x + 0.01] for x in f])
    for k in range(3):
        want = _direct_energy(t, sigs[k], f[k])
        assert got[k] == pytest.approx(want, rel=1e-11)
        assert many[k][0] == got[k]
        assert many[k][1] == pytest.approx(_direct_energy(t, sigs[k], f[k] + 0.01), rel=1e-11)


def test_block_divides_the_window_or_says_direct():
    assert _block(300) == 20  # 15 x 20
    assert _block(16) == 4
    assert _block(301) == 302  # 7 x 43: no divisor from 17 to 34, the direct sums
    assert _block(97) == 98  # a prime: the direct sums


def test_median_rows_is_numpys_median():
    rng = np.random.default_rng(5)
    for n in (1, 2, 53, 54):
        a = rng.standard_normal((4, n)) ** 2
        assert np.array_equal(_median_rows(a), np.median(a, axis=1))
    a[2, 0] = np.nan
    assert np.array_equal(_median_rows(a), np.median(a, axis=1), equal_nan=True)


def test_filter_step_and_window_are_the_plain_expressions(observer_design):
    from gra_observer.diagnosis import Diagnoser

    d = Diagnoser(observer_design)
    M, N = d.response.M, d.response.N
    rng = np.random.default_rng(2)
    state = np.zeros_like(d._state)
    for k in range(d.W + 37):
        u_h = rng.standard_normal(3).tolist()
        known = None if k % 3 else rng.standard_normal(3).tolist()
        inputs = np.zeros((3, 4))
        inputs[[0, 1, 2], [0, 1, 2]] = u_h
        inputs[:, 3] = 0.0 if known is None else known
        state = M @ state + N @ inputs
        d_hat = rng.standard_normal(3).tolist()
        d.step(0.005 * k, d_hat, u_h, known)
        assert np.array_equal(d._state, state)
        row = d._buf[k % d.W]
        assert np.array_equal(row[1:4], np.asarray(d_hat) + state[-3:, 3])
        assert np.array_equal(row[4:], state[-3:, :3].ravel())
    buf = np.roll(d._buf, -(d._count % d.W), axis=0)
    t, ys, ps = d._window()
    assert np.array_equal(t, buf[:, 0])
    assert np.array_equal(ys, buf[:, 1:4] / d.sigma)
    assert np.array_equal(ps, buf[:, 4:].reshape(-1, 3, 3) / d.sigma[None, :, None])


@pytest.fixture(scope="module")
def observer_design():
    from gra_contract.scenario import load_scenario
    from gra_observer.runtime import ObserverRuntime
    from gra_plant.runtime import plant_models

    sc = load_scenario("lip")
    return ObserverRuntime(sc, plant_models(sc)[0]).core.designed
