"""Bring up the node graph for one scenario, run it, record it, shut it down.

Every node is its own process on one ``ROS_DOMAIN_ID`` (the user's if set, otherwise a leased
free one) with discovery limited to localhost.  This module decides what runs: it checks the
options, builds the scenario's models once into ``<bag>.logs/models.npz`` (every node that needs
them loads that file) and writes the command line of the recorder and the four nodes.  A
:class:`~gra_sil.supervisor.Supervisor` then runs them: it starts the processes, injects the
scenario's faults through the fault service (the same service a person would use, so the bag
records them as events), opens the start barrier, shows progress from ``/diagnostics``, fails
naming a node that dies (keeping the bag), and stops the recorder when every node has finished
(it drains and closes the MCAP file).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from gra_contract.lockstep import CLOCK_MODES
from gra_contract.scenario import (
    CONTROLLERS,
    FaultEvent,
    Scenario,
    load_scenario,
    resolve_scenario_path,
)
from gra_design.bundle import write_models
from gra_plant.runtime import plant_models
from gra_ros.client import ros_client
from gra_ros.env import DomainLease, isolated_env, pick_domain_id, validate_domain_id
from gra_sil.progress import ProgressLine
from gra_sil.supervisor import EXIT_GRACE_S, GraphError, GraphPlan, RunReport, Supervisor

__all__ = [
    "BAG_DIR", "EXIT_GRACE_S", "MODULES", "START_ORDER", "GraphError", "RunOptions", "RunReport",
    "default_bag_path", "run_graph",
]

#: Process start order: consumers first, the time master last.
START_ORDER: tuple[str, ...] = ("recorder", "faults", "observer", "controller", "plant")
MODULES: dict[str, str] = {
    "recorder": "gra_recorder.node", "faults": "gra_faults.node",
    "observer": "gra_observer.node", "controller": "gra_controller.node",
    "plant": "gra_plant.node",
}
BAG_DIR = Path(__file__).resolve().parents[2] / "bags"


@dataclass
class RunOptions:
    """What ``gra-sil run`` was asked to do."""

    scenario: str
    controller: str = "ftc"
    clock: str = "lockstep"
    rate: float | None = None
    duration: float | None = None
    speed: float = 0.0
    bag: Path | None = None
    domain_id: int | None = None
    progress: bool = True
    timeout: float = 600.0
    extra_faults: list[FaultEvent] = field(default_factory=list)


def default_bag_path(scenario: Scenario, controller: str) -> Path:
    """``bags/<scenario>-<controller>.mcap``."""
    return BAG_DIR / f"{scenario.name}-{controller}.mcap"


def run_graph(opts: RunOptions) -> RunReport:
    """Run one scenario through the node graph; see the module docstring.

    Raises
    ------
    GraphError
        If a node dies or reports a failure, a scenario fault is refused, or the run times out.
    ScenarioError, DomainError, ValueError
        For bad input, before anything is started.
    """
    _check_options(opts)
    scenario_path = resolve_scenario_path(opts.scenario).resolve()
    scenario = load_scenario(scenario_path).with_overrides(rate=opts.rate, duration=opts.duration)
    bag = Path(opts.bag) if opts.bag else default_bag_path(scenario, opts.controller)
    log_dir = bag.with_suffix(".logs")
    models = log_dir / "models.npz"
    commands = {name: _node_command(name, scenario_path, opts, scenario, bag, models)
                for name in START_ORDER}
    domain, lease = _choose_domain(opts.domain_id)
    try:
        plan = GraphPlan(scenario, commands, _child_env(domain), bag, log_dir,
                         faults=(*scenario.faults, *opts.extra_faults), timeout=opts.timeout)
        bag.parent.mkdir(parents=True, exist_ok=True)
        if bag.exists():
            bag.unlink()
        log_dir.mkdir(parents=True, exist_ok=True)
        # Built once here rather than in each of the four processes that need them.
        write_models(models, scenario, *plant_models(scenario))
        progress = ProgressLine(opts.progress)
        progress.line(f"gra-sil run: {scenario.name} / {opts.controller}, ROS_DOMAIN_ID={domain}, "
                      f"bag {bag}")
        with ros_client(domain, "gra_bringup") as ros:
            return Supervisor(plan, ros, progress).run()
    finally:
        if lease is not None:
            lease.release()


def _check_options(opts: RunOptions) -> None:
    if opts.controller not in CONTROLLERS:
        raise ValueError(f"controller: must be one of {list(CONTROLLERS)}, got {opts.controller!r}")
    if opts.clock not in CLOCK_MODES:
        raise ValueError(f"clock: must be one of {list(CLOCK_MODES)}, got {opts.clock!r}")
    if opts.speed < 0 or not math.isfinite(opts.speed):
        raise ValueError(f"speed: must be >= 0 (0 = as fast as possible), got {opts.speed!r}")


def _choose_domain(domain_id: int | None) -> tuple[int, DomainLease | None]:
    """The run's domain: the option, else the user's ``ROS_DOMAIN_ID``, else a leased free one.

    The lease (``None`` unless one was taken) must be released when the run is over.
    """
    if domain_id is not None:
        return validate_domain_id(domain_id), None
    if os.environ.get("ROS_DOMAIN_ID", "").strip().lstrip("0"):
        return validate_domain_id(os.environ["ROS_DOMAIN_ID"]), None
    lease = pick_domain_id()
    return int(lease), lease


def _child_env(domain: int) -> dict[str, str]:
    """The environment of every process of the run."""
    env = isolated_env(domain)
    # Small dense solves: BLAS threads only contend on a few cores, and one thread keeps every
    # process's floating-point results identical to the monolithic loop's.
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def _node_command(name: str, scenario_path: Path, opts: RunOptions, scenario: Scenario,
                  bag: Path, models: Path) -> list[str]:
    """The command line of process ``name``, its parameters given as ``--ros-args -p``."""
    params = {
        "scenario": str(scenario_path), "rate": float(scenario.rate),
        "duration": float(scenario.duration), "clock": opts.clock, "speed": float(opts.speed),
        "models": str(models),
    }
    if name == "controller":
        params["mode"] = opts.controller
    if name == "plant":
        params["wait_for_bringup"] = True
    if name == "recorder":
        params["bag"] = str(bag)
        params["mode"] = opts.controller
    args = [sys.executable, "-m", MODULES[name], "--ros-args"]
    for key, val in params.items():
        text = ("true" if val else "false") if isinstance(val, bool) else str(val)
        args += ["-p", f"{key}:={text}"]
    return args
