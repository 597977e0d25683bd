"""Reproducible white Gaussian sensor noise, one sample vector per step.

The paper adds sensor noise to the measured outputs of Eq. (1) (Section 5); here
``y_meas[k] = y[k] + v[k]`` with ``v[k] ~ N(0, diag(std^2))`` independent across steps and sensors.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


class NoiseError(ValueError):
    """A noise parameter is invalid; the message names it."""


class SensorNoise:
    """White Gaussian noise whose sample for step k depends only on ``(seed, k)``.

    Each sample is drawn from ``numpy.random.default_rng([seed, k])``, so a run is reproducible
    whichever process draws it, in whatever order, and whatever was drawn before: the plant
    node and the in-process loop add bit-identical noise.

    Parameters
    ----------
    std : sequence of float or ndarray
        Standard deviation of each sensor (SI units of that sensor), >= 0.  The default
        per-sensor values are set by the scenario config
        (``gra_contract.scenario.DEFAULT_NOISE_STD``), not here.  A zero gives exact zeros.
    seed : int
        Non-negative seed.

    Raises
    ------
    NoiseError
        If ``std`` is not a 1-D list of finite non-negative numbers (the message gives the
        index of the first bad entry) or the seed is not a non-negative integer.
    """

    def __init__(self, std: Sequence[float] | np.ndarray, seed: int) -> None:
        try:
            arr = np.array(std, dtype=float)
        except (TypeError, ValueError) as exc:
            raise NoiseError(f"std must be a sequence of numbers: {exc}") from None
        if arr.ndim != 1:
            raise NoiseError(f"std must be 1-D (one value per sensor), got shape {arr.shape}")
        bad = np.flatnonzero(~np.isfinite(arr) | (arr < 0.0))
        if bad.size:
            i = int(bad[0])
            raise NoiseError(f"std[{i}] must be a finite value >= 0, got {arr[i]!r}")
        self.seed = _index("seed", seed)
        arr.setflags(write=False)
        self.std = arr

    @property
    def size(self) -> int:
        """Number of sensors."""
        return self.std.size

    def sample(self, k: int) -> np.ndarray:
        """Noise vector for step k, shape ``(size,)``.

        Raises
        ------
        NoiseError
            If k is not a non-negative integer.
        """
        z = np.random.default_rng([self.seed, _index("k", k)]).standard_normal(self.size)
        # Multiplying a zero std by a negative draw would give -0.0; keep off sensors at +0.0.
        return np.where(self.std > 0.0, self.std * z, 0.0)


def _index(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise NoiseError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)
