"""The monolithic in-process closed loop: plant, actuators/faults, observer and controller.

It runs the same per-node runtimes as the ROS graph, in the order of one lockstep step
(DESIGN.md §4): plant outputs for k -> observer -> controller -> actuators/faults -> plant advance.
Its output is one array per topic, the rows the graph publishes, so a recorded bag can be checked
against it value for value.  It is also the speed limit the graph is measured against.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gra_contract.scenario import CONTROLLERS, Scenario, ScenarioError
from gra_contract.topics import (
    COMMAND,
    DEFLECTION,
    FAULT_TRUTH,
    GUST,
    LOADS,
    OBSERVER_FAULTS,
    OBSERVER_STATE,
    REFERENCE,
    SENSORS,
    STATE,
    TOPICS,
    Topic,
)
from gra_design.statespace import StateSpaceModel


@dataclass
class RunResult:
    """Every signal of a run: ``arrays[key]`` is (n_steps, columns), ``fields[key]`` its names."""

    scenario: Scenario
    controller: str
    arrays: dict[str, np.ndarray]
    fields: dict[str, tuple[str, ...]]
    wall_time: float = 0.0
    info: dict[str, object] = field(default_factory=dict)

    def column(self, key: str, name: str) -> np.ndarray:
        """One named column of one topic, e.g. ``column('plant/loads', 'rbm')``."""
        try:
            j = self.fields[key].index(name)
        except (KeyError, ValueError):
            raise KeyError(f"no column {name!r} in {key!r}") from None
        return self.arrays[key][:, j]

    def save(self, path: str | Path) -> Path:
        """Write the ``.npz``: one array per topic key plus ``<key>:fields`` column names."""
        data: dict[str, np.ndarray] = {}
        for key, arr in self.arrays.items():
            data[key] = arr
            data[f"{key}:fields"] = np.array(self.fields[key])
        data["scenario_json"] = np.array(json.dumps(self.scenario.to_dict()))
        data["controller"] = np.array(self.controller)
        path = Path(path)
        np.savez(path, **data)
        return path


def build_runtimes(scenario: Scenario, controller: str, models=None):
    """The four per-node runtimes of a run, designed on the nominal model.

    Returns (plant, faults, observer, controller) runtimes.
    """
    from gra_controller.runtime import ControllerRuntime
    from gra_faults.runtime import FaultRuntime
    from gra_observer.runtime import ObserverRuntime
    from gra_plant.runtime import PlantRuntime, plant_models

    if controller not in CONTROLLERS:
        raise ScenarioError(f"controller: must be one of {list(CONTROLLERS)}, got {controller!r}")
    nominal, plant_model = models if models is not None else plant_models(scenario)
    return (
        PlantRuntime(scenario, plant_model),
        FaultRuntime(scenario),
        ObserverRuntime(scenario, nominal),
        ControllerRuntime(scenario, nominal, controller),
    )


def run(
    scenario: Scenario,
    controller: str = "ftc",
    models: tuple[StateSpaceModel, StateSpaceModel] | None = None,
) -> RunResult:
    """Run ``scenario`` with ``controller`` ('ftc', 'sof' or 'ol') in-process.

    The scenario's faults are scheduled before step 0 with their start times, which is what
    the graph's fault service does when a request arrives before the start time.
    """
    plant, faults, observer, ctrl = build_runtimes(scenario, controller, models)
    for event in scenario.faults:
        faults.inject(event)
    n = scenario.n_steps
    state_names = plant.model.state_names
    rows: dict[Topic, list[np.ndarray]] = {t: [] for t in TOPICS}
    command_prev: np.ndarray | None = None
    reference_prev: np.ndarray | None = None
    start = time.perf_counter()
    for _ in range(n):
        out = plant.outputs()
        obs_state, obs_faults = observer.on_inputs(out[SENSORS], command_prev, reference_prev)
        command, reference = ctrl.on_estimates(out[SENSORS], obs_state, obs_faults)
        deflection, truth = faults.on_command(command)
        plant.advance(deflection)
        command_prev, reference_prev = command, reference
        for topic, row in (
            (SENSORS, out[SENSORS]), (LOADS, out[LOADS]), (STATE, out[STATE]),
            (GUST, out[GUST]), (OBSERVER_STATE, obs_state), (OBSERVER_FAULTS, obs_faults),
            (COMMAND, command), (REFERENCE, reference), (DEFLECTION, deflection),
            (FAULT_TRUTH, truth),
        ):
            rows[topic].append(row)
    wall = time.perf_counter() - start
    arrays = {t.key: np.vstack(r) for t, r in rows.items()}
    fields = {
        t.key: t.columns(observer.state_names if t is OBSERVER_STATE else state_names)
        for t in TOPICS
    }
    return RunResult(scenario, controller, arrays, fields, wall_time=wall)
