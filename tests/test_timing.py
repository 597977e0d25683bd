"""Step timing statistics: percentiles within the bin resolution, flat memory, overruns."""

import math

import numpy as np
import pytest

from gra_contract.timing import HIGH_S, LOW_S, REL_RESOLUTION, ComputeStats, TimeHistogram


def test_percentiles_within_resolution_of_exact_order_statistics():
    x = np.random.default_rng(3).lognormal(mean=-8.0, sigma=1.0, size=20_000)
    h = TimeHistogram()
    for v in x:
        h.add(float(v))
    for q in (1, 50, 90, 99, 99.9):
        exact = float(np.percentile(x, q, method="inverted_cdf"))
        assert h.percentile(q) == pytest.approx(exact, rel=1.01 * REL_RESOLUTION)
        assert h.percentile(q) >= exact  # the bin's upper edge: never optimistic
    assert h.percentile(100) == h.max == pytest.approx(float(x.max()))
    assert h.count == x.size
    assert h.mean == pytest.approx(float(x.mean()))


def test_memory_does_not_grow_with_the_run():
    h = TimeHistogram()
    bins = len(h._counts)
    for i in range(50_000):
        h.add(1e-4 * (1 + i % 7))
    assert len(h._counts) == bins


def test_out_of_range_durations_are_clamped_not_lost():
    h = TimeHistogram()
    for v in (-1e-3, 0.0, LOW_S / 10, HIGH_S * 10):
        h.add(v)
    assert h.count == 4
    assert h.percentile(50) == LOW_S
    assert h.max == HIGH_S * 10
    assert h.percentile(100) <= h.max


def test_empty_and_bad_q():
    h = TimeHistogram()
    assert h.percentile(99) == 0.0 and h.mean == 0.0
    with pytest.raises(ValueError, match="within \\[0, 100\\], got 101"):
        h.percentile(101)


def test_summary_strings_in_ms():
    h = TimeHistogram()
    h.add(2e-3)
    s = h.summary_ms("latency")
    assert set(s) == {"latency_p50_ms", "latency_p99_ms", "latency_max_ms"}
    assert math.isclose(float(s["latency_max_ms"]), 2.0)


def test_compute_stats_counts_overruns_against_the_budget():
    st = ComputeStats()
    for i in range(20):
        st.add(i * 1e-3, budget=0.0155)
    assert st.count == 20
    assert st.overruns == 4
    assert st.percentile(50) == pytest.approx(9e-3, rel=REL_RESOLUTION)
