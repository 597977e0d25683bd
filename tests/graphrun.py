"""Helpers for tests that start the real node graph (separate processes, real DDS)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from gra_contract.topics import INJECT_SERVICE, STATUS_SERVICE
from gra_ros.client import ros_client
from gra_ros.env import pick_domain_id

#: The command as a user runs it (gra_sil.console: the early fork server of `run`).
GRA_SIL = [sys.executable, "-m", "gra_sil"]


def child_env() -> dict[str, str]:
    """The test's environment without any inherited ROS domain (each run gets its own)."""
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    env["OPENBLAS_NUM_THREADS"] = "1"
    return env


def start_run(scenario: str, controller: str, bag: Path, *extra: str) -> tuple[subprocess.Popen,
                                                                                int, object]:
    """Start ``gra-sil run`` on a freshly leased domain; returns (process, domain, lease)."""
    lease = pick_domain_id()
    cmd = [*GRA_SIL, "run", scenario, "--controller", controller, "--bag", str(bag),
           "--domain", str(int(lease)), "--quiet", *extra]
    proc = subprocess.Popen(cmd, env=child_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return proc, int(lease), lease


def finish(proc: subprocess.Popen, lease, timeout: float = 300.0) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        lease.release()
    return proc.returncode, out, err


def run_graph(scenario: str, controller: str, bag: Path, *extra: str,
              timeout: float = 300.0) -> tuple[int, str, str]:
    proc, _, lease = start_run(scenario, controller, bag, *extra)
    return finish(proc, lease, timeout)


def run_info(bag: Path, timeout: float = 60.0) -> dict:
    """The bringup's ``run.json`` (domain and node pids), once it exists."""
    path = bag.with_suffix(".logs") / "run.json"
    deadline = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {path}")
        time.sleep(0.1)
    return json.loads(path.read_text())


def fault_cli(domain: int, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([*GRA_SIL, "fault", *args, "--domain", str(domain)], env=child_env(),
                          capture_output=True, text=True, timeout=timeout)


def assert_rows_equal(graph: np.ndarray, loop: np.ndarray, what: str, rel: float = 1e-12) -> None:
    """Equal to ``rel`` relative to each column's scale (NaN where both are NaN)."""
    assert graph.shape == loop.shape, f"{what}: shape {graph.shape} != {loop.shape}"
    scale = np.nanmax(np.abs(loop), axis=0, initial=0.0)
    scale = np.where(scale > 0, scale, 1.0)
    both_nan = np.isnan(graph) & np.isnan(loop)
    err = np.where(both_nan, 0.0, np.abs(graph - loop)) / scale
    worst = float(np.nanmax(err)) if err.size else 0.0
    assert not np.isnan(err).any() and worst <= rel, f"{what}: max relative difference {worst:.3g}"


class FaultClient:
    """An in-process rclpy client of a running graph's fault services (real DDS, one context)."""

    def __init__(self, domain: int) -> None:
        from gra_interfaces.srv import FaultStatus, InjectFault

        self.InjectFault, self.FaultStatus = InjectFault, FaultStatus
        self._stack = ExitStack()
        self.ros = self._stack.enter_context(ros_client(domain, "test_fault_client"))

    def inject(self, surface: str, kind: str, value: float = 0.0, amplitude: float = 0.0,
               frequency: float = 0.0, start_time: float = 0.0):
        req = self.InjectFault.Request(surface=surface, kind=kind, value=value,
                                       amplitude=amplitude, frequency=frequency,
                                       start_time=start_time)
        return self.ros.call(self.InjectFault, INJECT_SERVICE, req, 30.0)

    def status(self):
        return self.ros.call(self.FaultStatus, STATUS_SERVICE, self.FaultStatus.Request(), 30.0)

    def close(self) -> None:
        """Idempotent."""
        self._stack.close()
