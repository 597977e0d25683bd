"""Test-wide settings.

Single-threaded BLAS: the designs solve many small dense problems, for which OpenBLAS threads
only contend on this 2-core machine (measured ~20x slower under load), and results stay
bit-identical across processes.
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).parent))

import pytest  # noqa: E402

#: Modules whose every test runs the real node graph.
GRAPH_MODULES = {"test_graph", "test_bringup", "test_endings"}
#: Fixtures that hand a test its own ROS domain: a test that takes one talks over DDS.
ROS_FIXTURES = {"domain", "ros_env"}
#: A graph test's own limit: start-up, a 10 s run and its drain, on a loaded 2-core machine.
GRAPH_TIMEOUT_S = 600


def pytest_collection_modifyitems(config, items):
    """Put every test that starts ROS processes into the ``graph`` tier, with a longer limit."""
    for item in items:
        module = item.module.__name__.rpartition(".")[2]
        uses_ros = ROS_FIXTURES & set(getattr(item, "fixturenames", ()))
        if module in GRAPH_MODULES or uses_ros:
            item.add_marker(pytest.mark.graph)
        if item.get_closest_marker("graph") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(GRAPH_TIMEOUT_S))


@pytest.fixture
def domain(monkeypatch):
    """A leased ROS domain of the test's own, set in the environment (localhost discovery)."""
    from gra_ros.env import isolated_env, pick_domain_id

    lease = pick_domain_id()
    for key, value in isolated_env(lease).items():
        if key.startswith(("ROS_", "RMW_")):
            monkeypatch.setenv(key, value)
    yield lease
    lease.release()


@pytest.fixture
def mount_tmpfs(tmp_path):
    """Mount small tmpfs file systems of the test's own (``mount_tmpfs("400k")`` gives the
    folder); all are unmounted afterwards.  Skips, saying why, where mounting is refused."""
    import subprocess

    mounted = []

    def mount(size: str):
        mnt = tmp_path / f"tmpfs-{len(mounted)}"
        mnt.mkdir()
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip() or done.returncode})")
        mounted.append(mnt)
        return mnt

    yield mount
    for mnt in mounted:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)
