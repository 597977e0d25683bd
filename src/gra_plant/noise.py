"""Reproducible white Gaussian sensor noise, one sample vector per step.

The paper adds sensor noise to the measured outputs of Eq. (1) (Section 5); here
``y_meas[k] = y[k] + v[k]`` with ``v[k] ~ N(0, diag(std^2))`` independent across steps and sensors.

Step k's sample is ``numpy.random.default_rng([seed, k]).standard_normal(size)`` times ``std``.
Building that generator costs about 13 us, most of it in the ``SeedSequence`` hash, which is a
fixed integer recipe (NEP 19 keeps it stable); :class:`_SeededStates` evaluates the recipe for
a block of steps at once with numpy's uint32 arithmetic, and one reused ``PCG64`` is set to each
step's state.  The numbers are those of ``default_rng([seed, k])`` bit for bit: a self-check at
construction compares the two, and falls back to ``default_rng`` if they ever differ.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


class NoiseError(ValueError):
    """A noise parameter is invalid; the message names it."""


# SeedSequence's hash constants (numpy/random/bit_generator.pyx) and PCG64's multiplier.
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_POOL = 4
_M32 = 0xFFFFFFFF
_M128 = (1 << 128) - 1
_PCG_MULT = (2549297995355413924 << 64) + 4865540595714422341
_U16 = np.uint32(16)


class _SeededStates:
    """PCG64 states of ``PCG64(SeedSequence([seed, k]))`` for a block of steps k.

    Valid for ``seed`` and ``k`` below 2^32 (each is then one entropy word); the caller checks.
    """

    def __init__(self, seed: int) -> None:
        self.seed = seed

    def block(self, k0: int, count: int) -> list[tuple[int, int]]:
        """``(state, inc)`` for steps ``k0 .. k0 + count - 1``."""
        ks = np.arange(k0, k0 + count, dtype=np.uint64).astype(np.uint32)
        entropy = [np.full(count, self.seed, dtype=np.uint32), ks]
        hash_const = _INIT_A

        def hashmix(value: np.ndarray) -> np.ndarray:
            nonlocal hash_const
            value = value ^ np.uint32(hash_const)
            hash_const = (hash_const * _MULT_A) & _M32
            value = value * np.uint32(hash_const)
            return value ^ (value >> _U16)

        def mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            r = np.uint32(_MIX_L) * x - np.uint32(_MIX_R) * y
            return r ^ (r >> _U16)

        with np.errstate(over="ignore"):  # uint32 arithmetic wraps, as in C
            zero = np.zeros(count, dtype=np.uint32)
            pool = [hashmix(entropy[i] if i < len(entropy) else zero) for i in range(_POOL)]
            for src in range(_POOL):
                for dst in range(_POOL):
                    if src != dst:
                        pool[dst] = mix(pool[dst], hashmix(pool[src]))
            words = []
            hash_const = _INIT_B
            for i in range(8):  # generate_state(4, uint64): 8 words, cycling the pool
                value = pool[i % _POOL] ^ np.uint32(hash_const)
                hash_const = (hash_const * _MULT_B) & _M32
                value = value * np.uint32(hash_const)
                words.append((value ^ (value >> _U16)).astype(np.uint64))
        w = [(words[2 * i] | (words[2 * i + 1] << np.uint64(32))).tolist() for i in range(4)]
        out = []
        for s_hi, s_lo, i_hi, i_lo in zip(*w, strict=True):
            # pcg64_set_seed: state 0, step, add the seed, step.
            inc = ((((i_hi << 64) | i_lo) << 1) | 1) & _M128
            state = ((inc + ((s_hi << 64) | s_lo)) * _PCG_MULT + inc) & _M128
            out.append((state, inc))
        return out


class SensorNoise:
    """White Gaussian noise whose sample for step k depends only on ``(seed, k)``.

    Each sample is drawn from ``numpy.random.default_rng([seed, k])``, so a run is reproducible
    whichever process draws it, in whatever order, and whatever was drawn before: the plant
    node and the in-process loop add bit-identical noise (module docstring for how it is made
    fast).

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

    _BLOCK = 256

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
        self._off = np.flatnonzero(arr == 0.0)
        self._bitgen = np.random.PCG64(0)
        self._gen = np.random.Generator(self._bitgen)
        self._states = _SeededStates(self.seed) if self.seed <= _M32 else None
        self._k0 = 0
        self._block: list[tuple[int, int]] = []
        if self._states is not None and not self._fast_path_agrees():
            self._states = None

    @property
    def size(self) -> int:
        """Number of sensors."""
        return self.std.size

    def _fast_path_agrees(self) -> bool:
        for k in (0, 1, 2 * self._BLOCK + 3):
            z = np.empty(self.size)
            self._draw(k, z)
            if not np.array_equal(z, np.random.default_rng([self.seed, k]).standard_normal(
                    self.size)):
                return False
        return True

    def _draw(self, k: int, out: np.ndarray) -> None:
        """Standard normal draws of step k into ``out``."""
        if self._states is None or k > _M32:
            out[:] = np.random.default_rng([self.seed, k]).standard_normal(self.size)
            return
        j = k - self._k0
        if not 0 <= j < len(self._block):
            self._k0, j = k, 0
            self._block = self._states.block(k, self._BLOCK)
        state, inc = self._block[j]
        self._bitgen.state = {"bit_generator": "PCG64", "state": {"state": state, "inc": inc},
                              "has_uint32": 0, "uinteger": 0}
        self._gen.standard_normal(out=out)

    def sample(self, k: int, out: np.ndarray | None = None) -> np.ndarray:
        """Noise vector for step k, shape ``(size,)`` (written into ``out`` when given).

        Raises
        ------
        NoiseError
            If k is not a non-negative integer.
        """
        if type(k) is not int or k < 0:
            k = _index("k", k)
        z = np.empty(self.size) if out is None else out
        self._draw(k, z)
        np.multiply(self.std, z, out=z)
        if self._off.size:
            # A zero std times a negative draw would give -0.0; keep off sensors at +0.0.
            z[self._off] = 0.0
        return z


def _index(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise NoiseError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)
