"""The models of one run in one file: the nominal (design) model and the simulated plant.

The bringup builds both once (the plant core's :func:`gra_plant.runtime.plant_models`) and
writes them here, so every node loads the very same matrices instead of building them again.
The file records which scenario entries it was built from, and a node refuses a file written
for another aircraft, matrices file or perturbation.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from gra_contract.scenario import Scenario, ScenarioError
from gra_design.statespace import ModelError, StateSpaceModel

#: Arrays in the ``.npz`` are prefixed with the model's role.
ROLES: tuple[str, str] = ("nominal", "plant")


def models_request(scenario: Scenario) -> dict[str, Any]:
    """The scenario entries the two models depend on, and nothing else."""
    return {"plant_config": scenario.plant_config, "plant_matrices": scenario.plant_matrices,
            "perturb": dict(sorted(scenario.perturb.items()))}


def write_models(path: str | Path, scenario: Scenario, nominal: StateSpaceModel,
                 plant: StateSpaceModel) -> Path:
    """Write a run's two models to one ``.npz`` tagged with :func:`models_request`."""
    arrays: dict[str, np.ndarray] = {"request_json": np.array(
        json.dumps(models_request(scenario), sort_keys=True))}
    for role, model in zip(ROLES, (nominal, plant), strict=True):
        arrays.update({f"{role}.{k}": v for k, v in model.to_arrays().items()})
    path = Path(path)
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
    return path


def load_models(path: str | Path, scenario: Scenario) -> tuple[StateSpaceModel, StateSpaceModel]:
    """The nominal and plant models from a file written by :func:`write_models`.

    Raises
    ------
    ScenarioError
        If the file cannot be read, or was written for a scenario whose model entries (aircraft
        config, matrices, perturbations) differ from this one's.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        written = json.loads(str(arrays.pop("request_json").item()))
    except (OSError, ValueError, KeyError) as exc:
        raise ScenarioError(f"models file {path}: not a gra-sil models file ({exc})") from None
    wanted = json.loads(json.dumps(models_request(scenario), sort_keys=True))
    if written != wanted:
        raise ScenarioError(f"models file {path} was written for {written}, but this scenario "
                            f"asks for {wanted}")
    try:
        nominal, plant = (
            StateSpaceModel.from_arrays(
                {k.removeprefix(f"{role}."): v for k, v in arrays.items()
                 if k.startswith(f"{role}.")}, source=f"{path}:{role}")
            for role in ROLES
        )
    except ModelError as exc:
        raise ScenarioError(str(exc)) from None
    return nominal, plant
