"""The observer node's per-step behaviour, shared by the node and the monolithic loop."""

from __future__ import annotations

import math

import numpy as np

from gra_contract.lockstep import check_step
from gra_contract.scenario import Scenario
from gra_contract.topics import COMMAND, REFERENCE, SENSORS, SURFACES
from gra_design.design_model import DesignModel, design_model_for, sensor_std
from gra_design.statespace import StateSpaceModel

_XC = [REFERENCE.columns().index(f) for f in ("x_c_theta", "x_c_alpha")]


class ObserverRuntime:
    """Adaptive UIO (Eqs. 7-13) with fault estimation (Eqs. 20-21), stepped by rows.

    Step k takes sensors_k, and command_{k-1} and reference_{k-1} (for the integral states
    x_c the controller integrates); both are ``None`` at step 0.
    """

    def __init__(self, scenario: Scenario, nominal: StateSpaceModel,
                 design_model: DesignModel | None = None) -> None:
        from gra_observer.uio import AdaptiveUIO, ObserverParams

        self.scenario = scenario
        self.dm = design_model if design_model is not None else design_model_for(
            scenario, nominal)
        params = ObserverParams.from_mapping(
            {**scenario.observer, "sensor_std": sensor_std(scenario)}
        )
        self.core = AdaptiveUIO.design(self.dm, scenario.dt, params)
        self.state_names: tuple[str, ...] = tuple(self.dm.state_names)
        self.k = 0
        self._last_l = np.ones(len(SURFACES))
        self._last_fa = np.zeros(len(SURFACES))

    def on_inputs(self, sensors_row: np.ndarray, command_prev: np.ndarray | None,
                  reference_prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """State-estimate and fault-estimate rows for the current step."""
        check_step(SENSORS, sensors_row, self.k)
        if self.k == 0:
            u_prev, x_c = None, np.zeros(len(_XC))
        else:
            check_step(COMMAND, command_prev, self.k - 1)
            check_step(REFERENCE, reference_prev, self.k - 1)
            u_prev = np.asarray(command_prev[2 : 2 + len(SURFACES)], dtype=float)
            x_c = np.asarray(reference_prev[_XC], dtype=float)
        x_hat, l_hat, fa_hat = self.core.step(sensors_row[2:], x_c, u_prev)
        self._last_l, self._last_fa = l_hat, fa_hat
        head = np.array([self.k, float(sensors_row[1])], dtype=float)
        self.k += 1
        return np.concatenate([head, x_hat]), np.concatenate([head, l_hat, fa_hat])

    def status(self) -> dict[str, str]:
        """Estimator status for /diagnostics: the current fault estimates."""
        out = {f"l_hat_{s}": f"{v:.4f}" for s, v in zip(SURFACES, self._last_l, strict=True)}
        out.update({f"fa_hat_{s}_deg": f"{math.degrees(v):.4f}"
                    for s, v in zip(SURFACES, self._last_fa, strict=True)})
        return out
