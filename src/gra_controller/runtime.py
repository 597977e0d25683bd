"""The controller node's per-step behaviour, shared by the node and the monolithic loop.

One runtime per run wraps the selected controller core (FTC, SOF or OL), designed on the
nominal model, and speaks in contract rows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gra_contract.lockstep import check_step
from gra_contract.scenario import CONTROLLERS, Scenario, ScenarioError
from gra_contract.topics import (
    OBSERVER_DIAGNOSIS,
    OBSERVER_FAULTS,
    OBSERVER_STATE,
    SENSORS,
    SURFACES,
)
from gra_design.design_model import DesignModel, design_model_for, sensor_std
from gra_design.statespace import StateSpaceModel

_N = len(SURFACES)


def make_controller(scenario: Scenario, dm: DesignModel, mode: str):
    """Design the controller core named ``mode`` from the scenario's ``controller.<mode>``."""
    if mode not in CONTROLLERS:
        raise ScenarioError(f"controller: must be one of {list(CONTROLLERS)}, got {mode!r}")
    section: dict[str, Any] = dict(scenario.controller.get(mode) or {})
    unknown = set(scenario.controller) - set(CONTROLLERS)
    if unknown:
        raise ScenarioError(f"controller: unknown section(s) {sorted(unknown)}; "
                            f"expected {list(CONTROLLERS)}")
    ref = {"theta_r": scenario.theta_r, "alpha_r": scenario.alpha_r}
    # Each core imported only when it is the one asked for (the SOF's optimiser is slow to
    # import, and a run with a cached design needs none of it).
    if mode == "ftc":
        from gra_controller.adaptive import FTCController, FTCParams

        params = FTCParams.from_mapping({**section, **ref, "sensor_std": sensor_std(scenario)})
        return FTCController.design(dm, scenario.dt, params)
    if mode == "sof":
        from gra_controller.sof import SOFController, SOFParams

        return SOFController.design(dm, scenario.dt, SOFParams.from_mapping(section))
    from gra_controller.openloop import OpenLoopController

    return OpenLoopController(**ref)


class ControllerRuntime:
    """Selected controller core, stepped by (sensors, observer state, observer faults) rows."""

    def __init__(self, scenario: Scenario, nominal: StateSpaceModel, mode: str,
                 design_model: DesignModel | None = None) -> None:
        self.scenario = scenario
        self.mode = mode
        self.dm = design_model if design_model is not None else design_model_for(
            scenario, nominal)
        self.core = make_controller(scenario, self.dm, mode)
        self.k = 0

    def on_estimates(self, sensors_row: np.ndarray, state_row: np.ndarray,
                     faults_row: np.ndarray, diagnosis_row: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Command and reference rows for the current step k; the FTC also takes the observer's
        diagnosis row of step k - 1 (``None`` at step 0): an identified OFC is countered from
        the next control update on (:class:`gra_observer.runtime.ObserverRuntime`)."""
        k = self.k
        if sensors_row[0] != k or state_row[0] != k or faults_row[0] != k:
            for topic, row in ((SENSORS, sensors_row), (OBSERVER_STATE, state_row),
                               (OBSERVER_FAULTS, faults_row)):
                check_step(topic, row, k)
        t = float(sensors_row[1])
        if self.mode == "ftc":
            if diagnosis_row is not None and diagnosis_row[0] != k - 1:
                check_step(OBSERVER_DIAGNOSIS, diagnosis_row, k - 1)
            # Rows in, rows out: the FTC checks and slices them itself (FTCController.step_rows).
            command, reference = self.core.step_rows(k, t, sensors_row, state_row, faults_row,
                                                     diagnosis_row)
        else:
            u, ref = self.core.step(k, sensors_row[2:], state_row[2:], faults_row[2 : 2 + _N],
                                    faults_row[2 + _N :])
            command, reference = _row(k, t, u), _row(k, t, ref)
        # The reference row carries x_c for the next step: the core has already advanced it.
        self.k += 1
        return command, reference

    def status(self) -> dict[str, str]:
        """Controller health for /diagnostics: the mode, the gain norms of an adaptive core and
        whether it fell back to its reference-model gains (``fallback``, ``fallback_reason``,
        ``fallback_step``; always ``fallback: false`` for the static laws)."""
        out = {"mode": self.mode}
        norms = getattr(self.core, "gain_norms", None)
        if callable(norms):
            out.update({f"gain_{k}": f"{v:.6g}" for k, v in norms().items()})
        health = getattr(self.core, "health", None)
        out.update(health() if callable(health) else {"fallback": "false"})
        return out


def _row(k: int, t: float, values: np.ndarray) -> np.ndarray:
    """A contract row ``[k, t, values...]``."""
    row = np.empty(2 + values.size)
    row[0], row[1] = k, t
    row[2:] = values
    return row
