"""Shared measurements for the Section 5 acceptance checks (monolithic loop and graph alike).

Peaks are increments from the 1-g trim, which is what the plant's outputs already are.  Flight
variables are judged on the true (noise-free) outputs ``C x``, not the noisy sensors: the claims
are about the aircraft, not about the sensor noise floor.
"""

from __future__ import annotations

import numpy as np

from gra_plant.model import StateSpaceModel

GUST_END = 3.0  # s: the Table 2 gust starting at 1 s has passed and the loads have rung down


def true_output(run, model: StateSpaceModel, name: str) -> np.ndarray:
    """Noise-free output ``name`` from the recorded true state (``C x``; no gust Dg term)."""
    x = run.arrays["plant/state"][:, 2:]
    return x @ model.C[model.output_index(name)]


def column(run, key: str, name: str) -> np.ndarray:
    fields = run.fields[key]
    return run.arrays[key][:, fields.index(name)]


def peak(values: np.ndarray) -> float:
    return float(np.max(np.abs(values)))


def oscillation_amplitude(t: np.ndarray, values: np.ndarray, after: float = GUST_END) -> float:
    """Half the peak-to-peak excursion after ``after`` s."""
    sel = values[t >= after]
    return float(sel.max() - sel.min()) / 2.0
