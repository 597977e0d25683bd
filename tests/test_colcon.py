"""ROS habits: every package has a format-3 manifest; a colcon workspace builds and runs them.

In an ordinary ROS 2 Jazzy workspace ``colcon build`` builds the packages under ``src/`` and
``ros2 run gra_observer observer_node --ros-args -p ...`` starts a node.  ``ros2`` itself
(ros2cli) has no PyPI wheel, so the test resolves the executable the way ``ros2 run`` does:
the package's prefix from the ament index on ``AMENT_PREFIX_PATH``, then
``<prefix>/lib/<package>/<executable>``.
"""

from __future__ import annotations

import ast
import configparser
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

from gra_ros.client import ros_client
from gra_ros.env import pick_domain_id

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / "__init__.py").is_file())
NODES = {"gra_plant": "plant_node", "gra_faults": "faults_node", "gra_observer": "observer_node",
         "gra_controller": "controller_node", "gra_recorder": "recorder_node",
         "gra_foxglove": "foxglove_bridge", "gra_container": "container_node"}
VENV = Path(sys.executable).parent.parent


def _project_imports(package: str) -> set[str]:
    """The other project packages that any module of ``package`` imports, at any depth."""
    names: set[str] = set()
    for path in (SRC / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
    return {n for n in names if n.startswith("gra_") and n != package}


@pytest.mark.parametrize("package", [*PACKAGES, "gra_interfaces"])
def test_every_package_has_a_valid_format_3_manifest(package):
    manifest = parse_package(SRC / package / "package.xml")
    manifest.validate()  # raises InvalidPackage naming what is wrong
    assert manifest.package_format == 3
    assert manifest.name == package
    expected = "ament_cmake" if package == "gra_interfaces" else "ament_python"
    assert manifest.get_build_type() == expected


@pytest.mark.parametrize("package", PACKAGES)
def test_a_manifest_declares_every_project_package_its_code_imports(package):
    manifest = parse_package(SRC / package / "package.xml")
    declared = {d.name for d in manifest.exec_depends}
    missing = _project_imports(package) - declared
    assert not missing, f"{package}/package.xml lacks <exec_depend> on {sorted(missing)}"


@pytest.mark.parametrize("package", PACKAGES)
def test_setup_cfg_installs_the_package_and_its_node_where_ros2_run_looks(package):
    cfg = configparser.ConfigParser()
    cfg.read(SRC / package / "setup.cfg")
    assert cfg["metadata"]["name"] == package
    assert cfg["options"]["package_dir"].split() == [package, "=", "."]
    assert cfg["install"]["install_scripts"] == f"$base/lib/{package}"
    assert (SRC / package / "resource" / package).is_file()
    scripts = cfg["options.entry_points"]["console_scripts"] if package in NODES else ""
    if package in NODES:
        assert scripts.split() == [NODES[package], "=", f"{package}.node:main"]
        tree = ast.parse((SRC / package / "node.py").read_text())
        assert any(isinstance(n, ast.FunctionDef) and n.name == "main" for n in tree.body)


def _ros2_run_path(env: dict[str, str], package: str, executable: str) -> Path:
    """Where ``ros2 run PACKAGE EXECUTABLE`` finds the executable (ament index lookup)."""
    for prefix in env["AMENT_PREFIX_PATH"].split(os.pathsep):
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.is_file():
            return Path(prefix) / "lib" / package / executable
    raise AssertionError(f"package {package!r} is not in the ament index")


def _sourced_env(install: Path) -> dict[str, str]:
    """The environment after ``source install/setup.bash``."""
    out = subprocess.run(["bash", "-c", f"source {shlex.quote(str(install / 'setup.bash'))} "
                                        "&& env -0"], capture_output=True, check=True)
    pairs = (item.split(b"=", 1) for item in out.stdout.split(b"\0") if b"=" in item)
    return {k.decode(): v.decode() for k, v in pairs}


@pytest.mark.graph
@pytest.mark.timeout(600)
def test_colcon_builds_every_package_and_a_node_starts_from_the_workspace(tmp_path):
    colcon = VENV / "bin" / "colcon"
    if not colcon.is_file():
        pytest.fail(f"colcon is not installed in {VENV} (it is a dev dependency)")
    env = {**os.environ, "AMENT_PREFIX_PATH": str(VENV), "CMAKE_PREFIX_PATH": str(VENV),
           "PATH": f"{VENV / 'bin'}{os.pathsep}{os.environ['PATH']}"}
    build = subprocess.run(
        [str(colcon), "build", "--base-paths", str(SRC), "--build-base", str(tmp_path / "build"),
         "--install-base", str(tmp_path / "install"), "--event-handlers", "console_direct-",
         "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=540)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert f"{len(PACKAGES) + 1} packages finished" in build.stdout, build.stdout[-2000:]

    ws = _sourced_env(tmp_path / "install")
    for package, executable in NODES.items():
        assert _ros2_run_path(ws, package, executable).is_file()
    probe = "import gra_observer; print(gra_observer.__file__)"
    where = subprocess.run([sys.executable, "-c", probe], env=ws, capture_output=True,
                           text=True, cwd="/", check=True)
    assert where.stdout.startswith(str(tmp_path / "install")), where.stdout

    lease = pick_domain_id()
    try:
        models = tmp_path / "lip-models.npz"
        lease_env = {**ws, "ROS_DOMAIN_ID": str(int(lease)),
                     "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        printed = subprocess.run(
            # By path: installed packages have no checkout around them to find bundled names in.
            [sys.executable, "-m", "gra_sil.cli", "node", "observer", "--scenario",
             str(ROOT / "bringup" / "scenarios" / "lip.yaml"), "--write-models", str(models)],
            env=lease_env, capture_output=True, text=True, timeout=120, check=True)
        cmd = shlex.split(printed.stdout.strip())
        assert cmd[:4] == ["ros2", "run", "gra_observer", "observer_node"], cmd
        assert f"models:={models}" in cmd and models.is_file()
        node = subprocess.Popen([str(_ros2_run_path(ws, "gra_observer", "observer_node")),
                                 *cmd[4:]], env=lease_env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            with ros_client(int(lease), "colcon_probe") as ros:
                deadline = time.monotonic() + 60
                while "gra_observer" not in ros.node.get_node_names():
                    assert node.poll() is None, node.communicate()[1][-2000:]
                    assert time.monotonic() < deadline, "the observer node never appeared"
                    ros.executor.spin_once(timeout_sec=0.2)
        finally:
            node.send_signal(signal.SIGINT)
            _, err = node.communicate(timeout=30)
        assert "Traceback" not in err, err[-2000:]
    finally:
        lease.release()
        shutil.rmtree(tmp_path / "build", ignore_errors=True)
