"""Step timing statistics for ``/diagnostics``: compute time, step-start jitter, latency.

A node records one duration per step for the whole run, which may be a thousand simulated
seconds at a kilohertz.  Keeping every sample would make the memory and the cost of a report
grow with the run; a histogram with logarithmic bins, as HdrHistogram and the real-time test
tools (``cyclictest``) keep, costs the same at every step and for every run length, and gives
each percentile to within the bin width (:data:`REL_RESOLUTION`) of the exact order statistic.
Durations at or below :data:`LOW_S` fall in the first bin and above :data:`HIGH_S` in the
last; the maximum is kept exactly.

No ROS here: the nodes, the monolithic loop and the tests use these alike.
"""

from __future__ import annotations

import math

import numpy as np

#: Smallest duration resolved (s): shorter ones are counted in the first bin.
LOW_S = 1e-7
#: Largest duration resolved (s): longer ones are counted in the last bin.
HIGH_S = 100.0
#: Relative width of a bin: a percentile is reported within this fraction of the exact one.
REL_RESOLUTION = 0.01


class TimeHistogram:
    """Durations (s) in logarithmic bins, with exact count, maximum and mean.

    Examples
    --------
    >>> h = TimeHistogram()
    >>> for ms in range(1, 101):
    ...     h.add(ms * 1e-3)
    >>> round(h.percentile(50) * 1e3)
    50
    """

    __slots__ = ("_counts", "_scale", "count", "max", "_sum")

    def __init__(self) -> None:
        self._scale = 1.0 / math.log1p(REL_RESOLUTION)
        n_bins = int(math.ceil(math.log(HIGH_S / LOW_S) * self._scale)) + 1
        self._counts = [0] * n_bins
        self.count = 0
        self.max = 0.0
        self._sum = 0.0

    def add(self, seconds: float) -> None:
        """Count one duration; a negative one counts as zero (a clock read out of order)."""
        if seconds > LOW_S:
            i = min(int(math.log(seconds / LOW_S) * self._scale) + 1, len(self._counts) - 1)
        else:
            i, seconds = 0, max(seconds, 0.0)
        self._counts[i] += 1
        self.count += 1
        self._sum += seconds
        if seconds > self.max:
            self.max = seconds

    @property
    def mean(self) -> float:
        """Mean duration (s); 0.0 before the first."""
        return self._sum / self.count if self.count else 0.0

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (s): the upper edge of the bin holding that rank, at most the
        maximum seen; 0.0 before the first duration.

        Raises
        ------
        ValueError
            If ``q`` is not within [0, 100].
        """
        if not 0.0 <= q <= 100.0:
            raise ValueError(f"percentile q must be within [0, 100], got {q:g}")
        if not self.count:
            return 0.0
        rank = max(1, math.ceil(q / 100.0 * self.count))
        i = int(np.searchsorted(np.cumsum(self._counts), rank))
        upper = LOW_S * math.exp(i / self._scale) if i else LOW_S
        return min(upper, self.max)

    def summary_ms(self, prefix: str) -> dict[str, str]:
        """``{prefix}_p50_ms``, ``_p99_ms`` and ``_max_ms`` as ``/diagnostics`` strings."""
        return {
            f"{prefix}_p50_ms": f"{self.percentile(50) * 1e3:.4f}",
            f"{prefix}_p99_ms": f"{self.percentile(99) * 1e3:.4f}",
            f"{prefix}_max_ms": f"{self.max * 1e3:.4f}",
        }


class ComputeStats(TimeHistogram):
    """Per-step compute times (s) and the steps that took longer than their budget."""

    __slots__ = ("overruns",)

    def __init__(self) -> None:
        super().__init__()
        self.overruns = 0

    def add(self, seconds: float, budget: float | None = None) -> None:  # type: ignore[override]
        """Record one step's compute time; count an overrun when it exceeds ``budget``."""
        super().add(seconds)
        if budget is not None and seconds > budget:
            self.overruns += 1
