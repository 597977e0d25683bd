"""What a worker does with one run: fly it, measure it, return one row.

A run goes through the monolithic loop (:func:`gra_sil.loop.run`, bit-identical to the graph)
or, with ``through: graph``, through a whole node graph: ``gra-sil run`` in a child process,
which leases its own ``ROS_DOMAIN_ID`` (so runs on one host never share a domain) and records a
bag.  Either way the row holds the run's axis values, the metrics of
:func:`gra_analysis.metrics.run_metrics` (less the per-state observer errors: the relative
observer error stays), the status and error, the wall time and the worker.  Time histories are
dropped once measured unless the campaign keeps them (``keep: bags``), so a worker's memory
does not grow with the campaign.

The aircraft models are built once per worker process and reused (:func:`models_for`); the
designs come from the on-disk design cache (:mod:`gra_design.cache`).
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gra_contract.scenario import Scenario
from gra_contract.topics import SENSOR_FIELDS
from gra_design.statespace import StateSpaceModel

__all__ = ["TaskOptions", "execute", "models_for", "scenario_file"]

#: Distinct plants a worker keeps (one per perturbation); more are rebuilt when needed.
MODEL_SLOTS = 16
_MODELS: OrderedDict[str, tuple[StateSpaceModel, StateSpaceModel]] = OrderedDict()


@dataclass(frozen=True)
class TaskOptions:
    """How the runs of a campaign are done (the same for every run)."""

    through: str = "loop"
    keep_dir: str | None = None   # where kept time histories go (keep: bags)
    work_dir: str | None = None   # scenario files and bags of graph runs
    timeout: float = 600.0


def models_for(scenario: Scenario) -> tuple[StateSpaceModel, StateSpaceModel]:
    """The (nominal, plant) models of a scenario, built once per worker and process.

    The nominal model depends only on the aircraft; a perturbed plant is built from the
    same configuration with the scenario's perturbations (as
    :func:`gra_plant.runtime.plant_models` does), and the last :data:`MODEL_SLOTS` are kept.
    """
    from gra_plant.runtime import plant_models

    nominal_key = repr((scenario.plant_config, scenario.plant_matrices))
    key = repr((nominal_key, sorted(scenario.perturb.items())))
    if key in _MODELS:
        _MODELS.move_to_end(key)
        return _MODELS[key]
    if nominal_key not in _MODELS:
        _MODELS[nominal_key] = plant_models(replace(scenario, perturb={}))
    nominal = _MODELS[nominal_key][0]
    models = (nominal, plant_models(scenario)[1]) if scenario.perturb else _MODELS[nominal_key]
    _MODELS[key] = models
    while len(_MODELS) > MODEL_SLOTS:
        _MODELS.popitem(last=False)
    return models


def execute(run: Any, options: TaskOptions) -> dict[str, Any]:
    """Fly one :class:`gra_sil.campaign.spec.RunSpec`; its row (never raises for a failing run).

    A run that raises is recorded with status ``failed`` and its error (type and message on
    one line); the campaign goes on.
    """
    start, cpu = time.perf_counter(), time.thread_time()
    row: dict[str, Any] = {"run": run.index, "case": run.case, "controller": run.controller,
                           **run.values}
    try:
        if options.through == "graph":
            metrics = _graph_metrics(run, options)
        else:
            metrics = _loop_metrics(run, options)
        row.update(status="ok", error="")
        row.update(metrics)
    except Exception as exc:  # noqa: BLE001 - the run's failure is its row, not the campaign's
        text = " ".join(str(exc).split()) or type(exc).__name__
        row.update(status="failed", error=f"{type(exc).__name__}: {text}"[:2000])
    row["wall_time"] = time.perf_counter() - start
    row["cpu_time"] = time.thread_time() - cpu
    row["worker"] = worker_name()
    return row


def worker_name() -> str:
    """The Dask worker's address, or ``host:pid`` outside a worker."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def _keep(metrics: dict[str, float]) -> dict[str, float]:
    # Per-state observer errors are ~130 columns a campaign row does not need.
    return {k: float(v) for k, v in metrics.items() if not k.startswith("obs_rms_")}


def _loop_metrics(run: Any, options: TaskOptions) -> dict[str, float]:
    from gra_analysis.metrics import run_metrics
    from gra_sil.loop import run as loop_run

    result = loop_run(run.scenario, run.controller, models=models_for(run.scenario))
    if options.keep_dir:
        result.save(Path(options.keep_dir) / f"{run.scenario.file_stem}-{run.controller}.npz")
    return _keep(run_metrics(in_memory_run(result)))


def in_memory_run(result: Any) -> Any:
    """A :class:`gra_analysis.runs.Run` of a loop result, as its ``.npz`` would load."""
    from gra_analysis.runs import run_from_arrays

    arrays = {key: (result.fields[key], arr) for key, arr in result.arrays.items()}
    return run_from_arrays(Path(f"{result.scenario.file_stem}-{result.controller}.npz"),
                           arrays, result.scenario.to_dict(), result.controller)


def scenario_file(scenario: Scenario) -> dict[str, Any]:
    """The scenario as a scenario file's mapping (what ``gra-sil run FILE`` reads back to the
    same scenario: every value SI, the noise as per-sensor standard deviations)."""
    plant: dict[str, Any] = {}
    if scenario.plant_config:
        plant["config"] = scenario.plant_config
    if scenario.plant_matrices:
        plant["matrices"] = scenario.plant_matrices
    if scenario.perturb:
        plant["perturb"] = {k: float(v) for k, v in scenario.perturb.items()}
    data: dict[str, Any] = {
        "name": scenario.name, "description": scenario.description,
        "duration": float(scenario.duration), "rate": float(scenario.rate),
        "seed": int(scenario.seed),
        "reference": {"theta_r": float(scenario.theta_r), "alpha_r": float(scenario.alpha_r)},
        "gust": _plain(scenario.gust),
        "noise": {"std": {k: float(v) for k, v in zip(SENSOR_FIELDS, scenario.noise_std,
                                                       strict=True)}},
        "faults": [_plain(vars(f)) for f in scenario.faults],
    }
    if plant:
        data["plant"] = plant
    for key in ("actuator", "observer", "controller"):
        if getattr(scenario, key):
            data[key] = _plain(getattr(scenario, key))
    return data


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_scenario(scenario: Scenario, path: Path) -> Path:
    """Write :func:`scenario_file` of ``scenario`` as YAML (floats round-trip exactly)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(scenario_file(scenario), sort_keys=False))
    return path


def _graph_metrics(run: Any, options: TaskOptions) -> dict[str, float]:
    from gra_analysis.metrics import run_metrics
    from gra_analysis.runs import load_run

    work = Path(options.work_dir or ".")
    name = f"{run.scenario.file_stem}-{run.controller}"
    scenario_path = write_scenario(run.scenario, work / "scenarios" / f"{name}.yaml")
    bag = Path(options.keep_dir or work / "bags") / f"{name}.mcap"
    # No ROS_DOMAIN_ID: the run leases a free domain of its own (never the user's, never 0).
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    cmd = [sys.executable, "-m", "gra_sil", "run", str(scenario_path), "--controller",
           run.controller, "--bag", str(bag), "--quiet", "--timeout", f"{options.timeout:g}"]
    try:
        done = subprocess.run(cmd, env=env, capture_output=True, text=True,
                              timeout=options.timeout + 60.0, check=False)
        if done.returncode != 0:
            lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
            raise RuntimeError(f"gra-sil run exited {done.returncode}: "
                               f"{lines[-1] if lines else '(no message)'}")
        return _keep(run_metrics(load_run(bag)))
    finally:
        if not options.keep_dir:
            _remove_run_files(bag)


def _remove_run_files(bag: Path) -> None:
    import shutil

    bag.unlink(missing_ok=True)
    shutil.rmtree(bag.with_suffix(".logs"), ignore_errors=True)
