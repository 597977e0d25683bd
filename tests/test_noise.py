"""Sensor noise: a pure function of (seed, k), right statistics, bad parameters refused."""

import math

import numpy as np
import pytest

from gra_plant.noise import NoiseError, SensorNoise

STD = np.array([0.01, 0.2, 0.0, 3.0, 1e-4])


def test_same_seed_and_step_give_the_same_sample_whatever_the_order():
    a = SensorNoise(STD, seed=5)
    forward = [a.sample(k) for k in range(40)]
    b = SensorNoise(list(STD), seed=5)
    # Disturb every other random source in between: the sample may not depend on them.
    np.random.default_rng(9).standard_normal(1000)
    SensorNoise(STD, seed=6).sample(3)
    order = np.random.default_rng(0).permutation(40)
    for k in order:
        np.testing.assert_array_equal(b.sample(int(k)), forward[k])
        np.testing.assert_array_equal(a.sample(int(k)), forward[k])  # repeatable, no state


def test_different_seeds_and_steps_differ():
    a, b = SensorNoise(STD, seed=1), SensorNoise(STD, seed=2)
    assert not np.array_equal(a.sample(0), b.sample(0))
    assert not np.array_equal(a.sample(0), a.sample(1))
    # Seeding by (seed, k) must not alias (1, 2) with (2, 1) or the like.
    assert not np.array_equal(a.sample(2), b.sample(1))


def test_zero_std_gives_exact_positive_zeros():
    s = SensorNoise(STD, seed=3)
    for k in range(50):
        v = s.sample(k)
        assert v[2] == 0.0 and not np.signbit(v[2])
    assert not np.any(SensorNoise(np.zeros(4), seed=1).sample(7))


def test_sample_statistics_match_std():
    s = SensorNoise(STD, seed=11)
    draws = np.array([s.sample(k) for k in range(3000)])
    assert draws.shape == (3000, STD.size)
    on = STD > 0
    np.testing.assert_allclose(draws[:, on].std(axis=0), STD[on], rtol=0.06)
    z_means = draws[:, on].mean(axis=0) / STD[on]
    assert np.all(np.abs(z_means) < 4 / math.sqrt(3000))
    corr = np.corrcoef(draws[:, on].T)
    assert np.abs(corr - np.eye(on.sum())).max() < 0.08
    lag = np.corrcoef(draws[:-1, 0], draws[1:, 0])[0, 1]
    assert abs(lag) < 0.08  # white in time


@pytest.mark.parametrize(
    ("std", "needle"),
    [
        ([0.1, -0.2, 0.3], "std[1]"),
        ([0.1, 0.2, math.nan], "std[2]"),
        ([math.inf], "std[0]"),
        ([[0.1, 0.2]], "1-D"),
        (["a", 0.2], "std"),
    ],
)
def test_bad_std_refused_naming_the_index(std, needle):
    with pytest.raises(NoiseError) as err:
        SensorNoise(std, seed=1)
    assert needle in str(err.value)


@pytest.mark.parametrize("seed", [-1, 1.5, None, True])
def test_bad_seed_refused(seed):
    with pytest.raises(NoiseError, match="seed"):
        SensorNoise(STD, seed=seed)


@pytest.mark.parametrize("k", [-1, 2.0, "3"])
def test_bad_step_refused(k):
    with pytest.raises(NoiseError, match="k must"):
        SensorNoise(STD, seed=1).sample(k)


def test_std_is_read_only_copy():
    std = np.array([0.1, 0.2])
    s = SensorNoise(std, seed=1)
    std[0] = 100.0
    assert s.std[0] == 0.1
    with pytest.raises(ValueError):
        s.std[1] = 1.0
