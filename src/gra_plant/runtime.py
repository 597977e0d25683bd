"""The plant's per-step behaviour, shared by the plant node and the monolithic loop.

One object owns the discretised aircraft, the gust source and the sensor noise, and speaks in
rows of the signal contract (``[k, t, fields...]``), so the ROS node and the in-process loop run
literally the same arithmetic and agree to the last bit.
"""

from __future__ import annotations

import numpy as np

from gra_contract.lockstep import check_step
from gra_contract.scenario import Scenario, ScenarioError
from gra_contract.topics import (
    DEFLECTION,
    GUST,
    LOAD_FIELDS,
    LOADS,
    SENSOR_FIELDS,
    SENSORS,
    STATE,
    Topic,
)
from gra_design.statespace import StateSpaceModel


def plant_models(scenario: Scenario) -> tuple[StateSpaceModel, StateSpaceModel]:
    """The nominal (design) model and the simulated plant of a scenario.

    The plant differs from the nominal model only when the scenario perturbs parameters (the
    paper's E·d uncertainty): observers and controllers are always designed on the nominal one.

    Raises
    ------
    ScenarioError
        If perturbations are asked for on user-supplied matrices (they have no parameters).
    """
    if scenario.plant_matrices:
        if scenario.perturb:
            raise ScenarioError(
                "plant.perturb: cannot perturb a model loaded from matrices "
                f"({scenario.plant_matrices}); perturbations need the built-in builder"
            )
        model = StateSpaceModel.load(scenario.plant_matrices)
        return model, model
    from gra_plant.builder import build_model
    from gra_plant.config import load_aircraft_config

    config = load_aircraft_config(scenario.plant_config)
    nominal = build_model(config)
    if not scenario.perturb:
        return nominal, nominal
    return nominal, build_model(config, perturb=dict(scenario.perturb))


class PlantRuntime:
    """Discretised aircraft with gust and noise, stepped by deflection rows.

    Parameters
    ----------
    scenario : Scenario
        Rate, gust, noise and seed.
    model : StateSpaceModel, optional
        The simulated plant; default from :func:`plant_models`.
    """

    def __init__(self, scenario: Scenario, model: StateSpaceModel | None = None) -> None:
        from gra_plant.gust import make_gust
        from gra_plant.noise import SensorNoise

        self.scenario = scenario
        self.model = model if model is not None else plant_models(scenario)[1]
        self.disc = self.model.discretise(scenario.dt)
        self.gust = make_gust(scenario.gust, V=self.model.airspeed, dt=scenario.dt)
        self.noise = SensorNoise(np.asarray(scenario.noise_std), seed=scenario.seed)
        self._sensor_rows = self.model.output_rows(SENSOR_FIELDS)
        self._load_rows = self.model.output_rows(LOAD_FIELDS)
        self.x = np.zeros(self.model.n_states)
        self.k = 0
        self._wg = 0.0

    def time(self, k: int) -> float:
        """Simulated time of step ``k``; one formula everywhere so all processes agree."""
        return k * self.scenario.dt

    def outputs(self) -> dict[Topic, np.ndarray]:
        """Rows published at the current step: sensors (with noise), loads, true state, gust."""
        k, t = self.k, self.time(self.k)
        wg, wg_dot = self.gust.at(k, t)
        self._wg = float(wg)
        y = self.disc.output(self.x, self._wg)
        head = np.array([k, t], dtype=float)
        sensors = y[self._sensor_rows] + self.noise.sample(k)
        return {
            SENSORS: np.concatenate([head, sensors]),
            LOADS: np.concatenate([head, y[self._load_rows]]),
            STATE: np.concatenate([head, self.x]),
            GUST: np.concatenate([head, [self._wg, float(wg_dot)]]),
        }

    def advance(self, deflection_row: np.ndarray) -> None:
        """Hold the applied deflections over [t_k, t_k + dt] and step to k + 1 (Eq. 1, ZOH)."""
        check_step(DEFLECTION, deflection_row, self.k)
        self.advance_held(np.asarray(deflection_row[2:5], dtype=float))

    def advance_held(self, u: np.ndarray) -> None:
        """Step to k + 1 with deflections ``u`` (realtime mode holds the last ones when late)."""
        self.x = self.disc.step(self.x, u, self._wg)
        self.k += 1
