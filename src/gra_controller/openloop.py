"""Open-loop baseline (OL): the surfaces stay at trim (zero deflection increments)."""

from __future__ import annotations

import numpy as np

from gra_contract.topics import SURFACES
from gra_controller.base import StaticLaw, reference_row_without_model


class OpenLoopController(StaticLaw):
    """Zero commands; same ``step`` signature as the other controllers (it ignores inputs)."""

    name = "ol"

    def __init__(self, theta_r: float = 0.0, alpha_r: float = 0.0) -> None:
        self._row = reference_row_without_model(theta_r, alpha_r)

    def step(
        self,
        k: int,
        y_meas: np.ndarray,
        x_hat: np.ndarray | None = None,
        l_hat: np.ndarray | None = None,
        fa_hat: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return zero commands and the reference row (NaN model outputs, r)."""
        return np.zeros(len(SURFACES)), self._row.copy()
