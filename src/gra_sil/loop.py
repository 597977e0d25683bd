"""The monolithic in-process closed loop: plant, actuators/faults, observer and controller.

It runs the same per-node runtimes as the ROS graph, in the order of one lockstep step
(DESIGN.md §4): plant outputs for k -> observer -> controller -> actuators/faults -> plant advance.
Its output is one array per topic, the rows the graph publishes, so a recorded bag can be checked
against it value for value.  It is also the speed limit the graph is measured against.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gra_contract.scenario import CONTROLLERS, FaultEvent, Scenario, ScenarioError
from gra_contract.topics import (
    COMMAND,
    DEFLECTION,
    FAULT_TRUTH,
    GUST,
    LOADS,
    OBSERVER_DIAGNOSIS,
    OBSERVER_FAULTS,
    OBSERVER_STATE,
    REFERENCE,
    SENSORS,
    STATE,
    TOPICS,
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
        """Write the ``.npz``: one array per topic key plus ``<key>:fields`` column names.

        Returns the path written, :func:`npz_path` of ``path``.
        """
        data: dict[str, np.ndarray] = {}
        for key, arr in self.arrays.items():
            data[key] = arr
            data[f"{key}:fields"] = np.array(self.fields[key])
        data["scenario_json"] = np.array(json.dumps(self.scenario.to_dict()))
        data["controller"] = np.array(self.controller)
        path = npz_path(path)
        np.savez(path, **data)
        return path


def npz_path(path: str | Path) -> Path:
    """The file :func:`numpy.savez` writes for ``path``: ``.npz`` appended unless it ends so."""
    path = Path(path)
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


#: Lightly damped poles (damping ratio below this) are the model's vibration modes; the
#: heavily damped complex pairs of a model are lags such as Padé delays (gust penetration).
_MODE_DAMPING_MAX = 0.5


def check_rate(model: StateSpaceModel, rate: float, source: str = "the model") -> None:
    """Refuse a step rate too low for the lightly damped modes of ``model``.

    The plant is discretised exactly (zero-order hold), so any rate simulates it correctly at
    the samples; what a low rate spoils is what the sensors, observer and controllers see.  A
    mode of frequency ``f`` above the Nyquist frequency ``rate / 2`` is seen at its image
    ``|f - n rate|`` (nearest ``n``).  The rule: every image stays in the upper half of the
    sampled band, at or above ``rate / 4``, away from the slow modes the controllers act on.
    (The strict Nyquist rule would refuse the paper's own set-up: at 200 Hz the default model's
    three highest elastic modes, 101, 106 and 115 Hz, lie above Nyquist; their images are
    85-99 Hz, above the 60 Hz sensor filters.)

    Raises
    ------
    ScenarioError
        Naming the rate, the mode, its image and a rate that would do.
    """
    poles = np.linalg.eigvals(np.asarray(model.A, dtype=float))
    osc = poles[poles.imag > 0]
    freqs = np.abs(osc[-osc.real < _MODE_DAMPING_MAX * np.abs(osc)]) / (2.0 * math.pi)
    above = freqs[freqs > rate / 2]
    if not above.size:
        return
    images = np.abs(above - rate * np.round(above / rate))
    worst = int(np.argmin(images))
    if images[worst] >= rate / 4:
        return
    raise ScenarioError(
        f"rate: {rate:g} Hz is too low for {source}: its mode at {above[worst]:.4g} Hz, above "
        f"the Nyquist frequency {rate / 2:g} Hz, is seen at {images[worst]:.3g} Hz, in the "
        f"lower half of the sampled band; use at least {4 * freqs.max() / 3:.4g} Hz or "
        f"retain fewer modes"
    )


def model_source(scenario: Scenario) -> str:
    """How messages name the scenario's aircraft model."""
    if scenario.plant_matrices:
        return f"the model {scenario.plant_matrices}"
    if scenario.plant_config:
        return f"the aircraft of {scenario.plant_config}"
    return "the built-in aircraft model"


def _in_file(scenario: Scenario, message: str) -> str:
    return f"{scenario.source}: {message}" if scenario.source != "<memory>" else message


def checked_models(
    scenario: Scenario, models: tuple[StateSpaceModel, StateSpaceModel] | None = None,
) -> tuple[StateSpaceModel, StateSpaceModel]:
    """The (nominal, plant) models of a run, built unless given, with :func:`check_rate`.

    Raises
    ------
    ScenarioError
        If the step rate is too low for a model, naming the scenario file.
    ModelError, ValueError
        If the models cannot be built or loaded (the message names the file).
    """
    from gra_plant.runtime import plant_models

    nominal, plant_model = models if models is not None else plant_models(scenario)
    for model in {id(nominal): nominal, id(plant_model): plant_model}.values():
        try:
            check_rate(model, scenario.rate, model_source(scenario))
        except ScenarioError as exc:
            raise ScenarioError(_in_file(scenario, str(exc))) from None
    return nominal, plant_model


def _designed(scenario: Scenario, what: str, make: Callable[[], Any]) -> Any:
    """``make()``; a design that fails (numerics or parameters) says which one and on what:
    ``what`` is the start of that message (``"the observer (Eqs. 7-13) cannot be designed"``).

    The numerical warnings of a failing design (NaN casts in a Riccati solver ...) would only
    bury that one line, so they are dropped; a design that succeeds shows its warnings.
    """
    failure: ValueError | None = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = make()
        except ValueError as exc:  # DesignError, LinAlgError, ConfigError ...
            failure = exc
    if failure is not None:
        raise ScenarioError(_in_file(
            scenario, f"{what} for {model_source(scenario)} at {scenario.rate:g} Hz: "
                      f"{failure}")) from None
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return result


def build_runtimes(scenario: Scenario, controller: str,
                   models: tuple[StateSpaceModel, StateSpaceModel] | None = None) -> tuple:
    """The four per-node runtimes of a run, designed on the nominal model.

    Returns (plant, faults, observer, controller) runtimes.

    Raises
    ------
    ScenarioError
        On an unknown controller, a rate too low for the model (:func:`checked_models`) or a
        design that fails, naming the design (plant, observer, controller), the model and why.
    """
    from gra_controller.runtime import ControllerRuntime
    from gra_faults.runtime import FaultRuntime
    from gra_observer.runtime import ObserverRuntime
    from gra_plant.runtime import PlantRuntime

    if controller not in CONTROLLERS:
        raise ScenarioError(f"controller: must be one of {list(CONTROLLERS)}, got {controller!r}")
    nominal, plant_model = checked_models(scenario, models)
    return (
        _designed(scenario, "the plant cannot be set up",
                  lambda: PlantRuntime(scenario, plant_model)),
        _designed(scenario, "the actuators cannot be set up", lambda: FaultRuntime(scenario)),
        _designed(scenario, "the observer (Eqs. 7-13) cannot be designed",
                  lambda: ObserverRuntime(scenario, nominal)),
        _designed(scenario, f"the {controller.upper()} controller cannot be designed",
                  lambda: ControllerRuntime(scenario, nominal, controller)),
    )


def schedule_faults(faults: Any, scenario: Scenario,
                    events: Sequence[FaultEvent] | None = None) -> None:
    """Schedule fault requests (default: the scenario's) as the fault service does.

    Parameters
    ----------
    faults : gra_faults.runtime.FaultRuntime
    scenario : Scenario
    events : sequence of FaultEvent, optional
        Default ``scenario.faults``; the error names them ``faults[i]``.

    Raises
    ------
    ScenarioError
        Naming ``faults[i]``, the fault, the scenario file and why it was refused (e.g. a lock
        beyond the stops, an OFC frequency at or above Nyquist).
    """
    from gra_faults.faults import FaultError, resolve_request

    for i, event in enumerate(scenario.faults if events is None else events):
        try:
            faults.inject(resolve_request(event, faults.now, scenario.rate, scenario.n_steps))
        except FaultError as exc:
            raise ScenarioError(_in_file(
                scenario, f"faults[{i}] ({event.kind} on {event.surface}): {exc}")) from None


def run(
    scenario: Scenario,
    controller: str = "ftc",
    models: tuple[StateSpaceModel, StateSpaceModel] | None = None,
    requests: Mapping[int, Sequence[FaultEvent]] | None = None,
) -> RunResult:
    """Run ``scenario`` with ``controller`` ('ftc', 'sof' or 'ol') in-process.

    The scenario's faults are scheduled before step 0 with their start times, which is what
    the graph's fault service does when a request arrives before the start time.

    Parameters
    ----------
    requests : mapping, optional
        ``requests[k]``: fault requests that reach the fault service after step ``k - 1`` and
        before step ``k`` (the ``step + 1`` of their ``/gra/faults/events`` record), in order;
        each is resolved and scheduled as the fault node does, so a graph run's accepted
        requests replayed here give its trajectory.

    Raises
    ------
    ScenarioError
        As :func:`build_runtimes`, or a scenario fault is refused (:func:`schedule_faults`).
    gra_faults.faults.FaultError
        If a request is refused.
    """
    from gra_faults.faults import resolve_request

    plant, faults, observer, ctrl = build_runtimes(scenario, controller, models)
    schedule_faults(faults, scenario)
    pending = dict(requests or {})
    n = scenario.n_steps
    fields = {
        t.key: t.columns(observer.state_names if t is OBSERVER_STATE else plant.model.state_names)
        for t in TOPICS
    }
    arrays = {key: np.empty((n, len(cols))) for key, cols in fields.items()}
    # One row per topic per step, written straight into the run's arrays.
    sensors_a, loads_a, state_a, gust_a, obs_state_a, obs_faults_a, command_a, reference_a, \
        deflection_a, truth_a = (arrays[t.key] for t in (
            SENSORS, LOADS, STATE, GUST, OBSERVER_STATE, OBSERVER_FAULTS, COMMAND, REFERENCE,
            DEFLECTION, FAULT_TRUTH))
    diagnosis_a = arrays[OBSERVER_DIAGNOSIS.key]
    output_rows, on_inputs, diagnose = plant.output_rows, observer.on_inputs, observer.diagnose
    on_estimates, on_command, advance = ctrl.on_estimates, faults.on_command, plant.advance
    command_prev: np.ndarray | None = None
    reference_prev: np.ndarray | None = None
    diagnosis: np.ndarray | None = None  # the controller takes step k - 1's, as the node does
    start = time.perf_counter()
    for k in range(n):
        if k in pending:
            for event in pending[k]:
                faults.inject(resolve_request(event, faults.now, scenario.rate, n))
        sensors, loads, state, gust = output_rows()
        obs_state, obs_faults = on_inputs(sensors, command_prev, reference_prev)
        command, reference = on_estimates(sensors, obs_state, obs_faults, diagnosis)
        # diagnose's row is the observer's buffer, unchanged until the next step's diagnose
        diagnosis = diagnose()
        deflection, truth = on_command(command)
        advance(deflection)
        command_prev, reference_prev = command, reference
        sensors_a[k], loads_a[k], state_a[k], gust_a[k] = sensors, loads, state, gust
        obs_state_a[k], obs_faults_a[k], command_a[k] = obs_state, obs_faults, command
        reference_a[k], deflection_a[k], truth_a[k] = reference, deflection, truth
        diagnosis_a[k] = diagnosis
    wall = time.perf_counter() - start
    return RunResult(scenario, controller, arrays, fields, wall_time=wall)
