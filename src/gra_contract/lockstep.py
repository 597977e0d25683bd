"""Lockstep bookkeeping shared by every node, free of ROS so it can be tested alone.

A node's step k needs one row from each of its inputs, each at a known offset from k (the
observer needs sensors_k and command_{k-1}).  :class:`StepSync` buffers rows by step index,
releases complete steps strictly in order, and counts what the lockstep contract forbids:
repeated steps and gaps (the step timing statistics are in :mod:`gra_contract.timing`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gra_contract.topics import Topic

#: How a run advances: ``lockstep`` (each step waits for every node, lossless) or ``realtime``
#: (the plant steps on the wall clock and holds the last deflection when one is late).
CLOCK_MODES: tuple[str, ...] = ("lockstep", "realtime")


@dataclass
class StepSync:
    """Collect input rows by step and hand out complete steps in order.

    Parameters
    ----------
    offsets : mapping of str to int
        For each input, the offset of its row index from the step it serves: ``0`` for
        "row k serves step k", ``-1`` for "row k-1 serves step k" (inputs with a negative offset
        are not needed for the first steps, where they would come from before step 0).
    first_step : int
        The first step to release.
    """

    offsets: Mapping[str, int]
    first_step: int = 0
    next_step: int = field(init=False)
    repeated: int = field(default=0, init=False)
    lost: int = field(default=0, init=False)
    skipped: int = field(default=0, init=False)
    _last: dict[str, int] = field(default_factory=dict, init=False)
    _rows: dict[str, dict[int, np.ndarray]] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        if not self.offsets:
            raise ValueError("StepSync needs at least one input")
        for name, off in self.offsets.items():
            if off > 0:
                raise ValueError(f"input {name!r}: offset must be <= 0, got {off}")
        self.next_step = self.first_step
        self._rows = {name: {} for name in self.offsets}
        # Rows from before the first step are never needed, so none is expected either.
        self._last = {name: self.first_step - 1 for name in self.offsets}

    def offer(self, name: str, row: np.ndarray) -> list[tuple[int, dict[str, np.ndarray]]]:
        """Add a row (its element 0 is the step index) and return every step now complete.

        Raises
        ------
        KeyError
            If ``name`` is not an input of this node.
        """
        if name not in self._rows:
            raise KeyError(f"unknown input {name!r} (inputs: {sorted(self._rows)})")
        k = int(row[0])
        last = self._last[name]
        if k <= last:
            self.repeated += 1
            return []
        if k > last + 1:
            self.lost += k - last - 1
        self._last[name] = k
        self._rows[name][k] = row
        return self._drain()

    def _drain(self) -> list[tuple[int, dict[str, np.ndarray]]]:
        ready = []
        while True:
            step = self.next_step
            needed = {
                name: step + off for name, off in self.offsets.items()
                if step + off >= self.first_step
            }
            missing = [n for n, k in needed.items() if k not in self._rows[n]]
            if not missing:
                ready.append((step, {n: self._rows[n].pop(k) for n, k in needed.items()}))
                self.next_step += 1
                continue
            if any(needed[n] <= self._last[n] for n in missing):
                # An input has moved past this step without it: the row will never come.
                # Drop the step (already counted in ``lost``) instead of stalling forever.
                for n, k in needed.items():
                    self._rows[n].pop(k, None)
                self.skipped += 1
                self.next_step += 1
                continue
            return ready

    @property
    def pending(self) -> int:
        """Rows buffered but not yet released."""
        return sum(len(r) for r in self._rows.values())


class StepError(RuntimeError):
    """A row arrived for the wrong step: in lockstep a gap or repeat is an error, never silent."""


def check_step(topic: Topic, row: np.ndarray, expected_k: int) -> None:
    """Raise :class:`StepError` unless ``row`` is for step ``expected_k``.

    One comparison of the float with the int (it is exact: a step is far below 2^53), so a
    NaN step is refused like any other wrong one.  Per-step code may make the same comparison
    itself on several rows and call this only to raise.
    """
    if row[0] != expected_k:
        raise StepError(f"{topic.name}: expected step {expected_k}, got {row[0]:g}")
