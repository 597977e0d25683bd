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

_F64 = np.dtype(np.float64)

#: The plant's output topics, in the order of :meth:`PlantRuntime.output_rows`.
OUTPUT_TOPICS: tuple[Topic, ...] = (SENSORS, LOADS, STATE, GUST)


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
    from gra_plant.config import load_aircraft_config
    from gra_plant.fe_config import is_model_description
    from gra_plant.model_cache import cached_build

    if scenario.plant_config and is_model_description(scenario.plant_config):
        # a Nastran/DLM model description (models/dc3.yaml): its own builder, no perturbations
        if scenario.perturb:
            raise ScenarioError("plant.perturb: the Nastran/DLM builder has no parameters to "
                                f"perturb ({scenario.plant_config})")
        from gra_plant.fe_builder import build_fe_model

        model = build_fe_model(scenario.plant_config)
        return model, model
    config = load_aircraft_config(scenario.plant_config)
    nominal = cached_build(config)
    if not scenario.perturb:
        return nominal, nominal
    return nominal, cached_build(config, perturb=dict(scenario.perturb))


class PlantRuntime:
    """Discretised aircraft with gust and noise, stepped by deflection rows.

    The step does no allocation beyond the rows it hands out: the products of Eq. 1 go into
    preallocated buffers, in the order of :meth:`DiscreteModel.step` and
    :meth:`DiscreteModel.output`, so the numbers are theirs to the last bit.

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
        self._sensor_rows = _as_slice(self.model.output_rows(SENSOR_FIELDS))
        self._load_rows = _as_slice(self.model.output_rows(LOAD_FIELDS))
        n = self.model.n_states
        self.x = np.zeros(n)
        self.k = 0
        self._wg = 0.0
        self._dt = scenario.dt
        self._Ad, self._Bd, self._C = self.disc.Ad, self.disc.Bd, self.disc.C
        self._bgd = self.disc.Bgd[:, 0]
        self._dg = self.disc.Dg[:, 0]
        self._x_next = np.empty(n)
        self._tmp_x = np.empty(n)
        self._y = np.empty(self.model.n_outputs)
        self._tmp_y = np.empty(self.model.n_outputs)
        self._u = np.empty(self.model.n_inputs)

    def time(self, k: int) -> float:
        """Simulated time of step ``k``; one formula everywhere so all processes agree."""
        return k * self.scenario.dt

    def outputs(self) -> dict[Topic, np.ndarray]:
        """Rows published at the current step: sensors (with noise), loads, true state, gust."""
        return dict(zip(OUTPUT_TOPICS, self.output_rows(), strict=True))

    def output_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`outputs` as a tuple in :data:`OUTPUT_TOPICS` order (no dictionary to hash)."""
        k = self.k
        t = k * self._dt
        wg, wg_dot = self.gust.at(k, t)
        self._wg = wg = float(wg)
        y = self._y
        np.dot(self._C, self.x, out=y)
        np.multiply(self._dg, wg, out=self._tmp_y)
        y += self._tmp_y
        sens_rows = y[self._sensor_rows]
        sensors = np.empty(2 + sens_rows.size)
        sensors[0], sensors[1] = k, t
        noise = self.noise.sample(k, out=sensors[2:])
        np.add(sens_rows, noise, out=noise)
        loads = np.empty(2 + len(LOAD_FIELDS))
        loads[0], loads[1] = k, t
        loads[2:] = y[self._load_rows]
        state = np.empty(2 + self.x.size)
        state[0], state[1] = k, t
        state[2:] = self.x
        return sensors, loads, state, np.array([k, t, wg, float(wg_dot)])

    def advance(self, deflection_row: np.ndarray) -> None:
        """Hold the applied deflections over [t_k, t_k + dt] and step to k + 1 (Eq. 1, ZOH)."""
        if deflection_row[0] != self.k:
            check_step(DEFLECTION, deflection_row, self.k)
        u = deflection_row[2 : 2 + self._u.size]
        if u.dtype is not _F64 or u.shape != self._u.shape or u.strides != self._u.strides:
            self._u[:] = u  # converted (or refused) by the copy: the product sees the same
            u = self._u
        self._step(u)

    def advance_held(self, u: np.ndarray) -> None:
        """Step to k + 1 with deflections ``u`` (realtime mode holds the last ones when late)."""
        self._step(np.asarray(u, dtype=float))

    def _step(self, u: np.ndarray) -> None:
        """``x[k+1] = Ad x + Bd u + Bgd w_g`` summed in that order (:meth:`DiscreteModel.step`),
        ``u`` a float vector."""
        x_new, tmp = self._x_next, self._tmp_x
        np.dot(self._Ad, self.x, out=x_new)
        np.dot(self._Bd, u, out=tmp)
        x_new += tmp
        np.multiply(self._bgd, self._wg, out=tmp)
        x_new += tmp
        self._x_next, self.x = self.x, x_new
        self.k += 1


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """A run of consecutive indices as a slice (a view, no gather), else the index array."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index
