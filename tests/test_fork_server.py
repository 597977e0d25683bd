"""The bringup forks its nodes from a fork server (``gra_sil.processes.fork_server``).

What a user and their tools see must not change: each node is its own process, in a session
of its own, showing its ``python -m <module>`` command in ``ps``, with the run's environment in
``/proc/<pid>/environ``; it is not a child of the bringup but of the run's fork server, which
ends with the run.  Where a node cannot be forked (a command of another interpreter, a server
started with another environment), the command is started as it is.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gra_sil import early, processes
from graphrun import finish, run_info, start_run


def _stat(pid: int) -> list[str]:
    """``/proc/<pid>/stat`` from the state on (the fields after the command name)."""
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def _alive(pid: int) -> bool:
    try:
        return _stat(pid)[0] not in ("Z", "X")
    except OSError:
        return False


def _title_once_set(pid: int, prefix: bytes, timeout: float = 30.0) -> bytes:
    """The command line of ``pid`` once it starts with ``prefix``: a forked node shows the fork
    server's until its first lines have run (after ``run.json`` is written)."""
    deadline = time.monotonic() + timeout
    while True:
        title = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").strip()
        if title.startswith(prefix) or time.monotonic() > deadline:
            return title
        time.sleep(0.01)


@pytest.mark.graph
def test_forked_nodes_look_like_started_ones_and_the_server_ends_with_the_run(tmp_path):
    bag = tmp_path / "forked.mcap"
    proc, domain, lease = start_run("normal", "ftc", bag, "--duration", "3", "--speed", "1")
    try:
        pids = run_info(bag)["pids"]
        seen = {}
        for name, pid in pids.items():
            module = "gra_recorder.node" if name == "recorder" else f"gra_{name}.node"
            title = _title_once_set(pid, f"{sys.executable} -m {module} --ros-args".encode())
            environ = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
            stat = _stat(pid)
            seen[name] = (int(stat[1]), int(stat[3]))  # parent, session
            assert title.startswith(f"{sys.executable} -m {module} --ros-args".encode()), title
            assert f"ROS_DOMAIN_ID={domain}".encode() in environ, name
            assert b"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in environ, name
            assert Path(f"/proc/{pid}/comm").read_text().strip() == module[:15]
        servers = {parent for parent, _ in seen.values()}
        assert len(servers) == 1 and proc.pid not in servers, seen
        server = servers.pop()
        assert int(_stat(server)[1]) == proc.pid, "the fork server is the bringup's child"
        assert b"multiprocessing.forkserver" in Path(f"/proc/{server}/cmdline").read_bytes()
        sessions = [session for _, session in seen.values()]
        assert len(set(sessions)) == len(sessions) and pids["plant"] in sessions, seen
    finally:
        code, _, err = finish(proc, lease)
    assert code == 0, err[-3000:]
    deadline = time.monotonic() + 5
    while _alive(server) or any(_alive(p) for p in pids.values()):
        assert time.monotonic() < deadline, "the fork server or a node outlived the run"
        time.sleep(0.05)


def test_only_this_interpreters_modules_in_the_servers_environment_are_forked(monkeypatch):
    env = {"ROS_DOMAIN_ID": "150"}
    cmd = [sys.executable, "-m", "gra_plant.node", "--ros-args"]
    assert processes._forkable_module(cmd, env) is None  # no server running
    monkeypatch.setattr(processes, "_server_env", dict(env))
    assert processes._forkable_module(cmd, env) == "gra_plant.node"
    assert processes._forkable_module(cmd, {"ROS_DOMAIN_ID": "151"}) is None
    assert processes._forkable_module(["/usr/bin/python3", *cmd[1:]], env) is None
    assert processes._forkable_module([sys.executable, "script.py"], env) is None


def test_set_environ_touches_only_what_differs(monkeypatch):
    monkeypatch.setenv("GRA_TEST_KEEP", "same")
    monkeypatch.setenv("GRA_TEST_DROP", "x")
    monkeypatch.delenv("GRA_TEST_NEW", raising=False)
    wanted = {k: v for k, v in os.environ.items() if k != "GRA_TEST_DROP"}
    wanted["GRA_TEST_NEW"] = "1"
    early.set_environ(wanted)
    assert dict(os.environ) == wanted
    early.set_environ({**wanted, "GRA_TEST_NEW": None})
    assert "GRA_TEST_NEW" not in os.environ and os.environ["GRA_TEST_KEEP"] == "same"


# -- the early fork server of `gra-sil run` (gra_sil.early) ---------------------------------
def _server_pid() -> int | None:
    import multiprocessing.forkserver as forkserver

    return forkserver._forkserver._forkserver_pid


def _environ(pid: int) -> list[bytes]:
    return Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")


def _server_environ(pid: int, timeout: float = 30.0) -> list[bytes]:
    """The fork server's environment once it runs its own interpreter: between its fork and
    its exec, ``/proc/<pid>/environ`` reads empty."""
    deadline = time.monotonic() + timeout
    while b"multiprocessing.forkserver" not in Path(f"/proc/{pid}/cmdline").read_bytes():
        assert time.monotonic() < deadline, "the fork server never started its interpreter"
        time.sleep(0.01)
    return _environ(pid)


def test_early_server_has_the_runs_environment_and_is_stopped_when_no_run_takes_it(monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    early.prestart(["run", "lip", "--quiet"])
    try:
        lease, pid = early._early.lease, _server_pid()
        assert lease is not None and lease.held and pid is not None
        environ = _server_environ(pid)
        assert f"ROS_DOMAIN_ID={int(lease)}".encode() in environ
        assert b"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in environ
        assert "ROS_DOMAIN_ID" not in os.environ  # the server's environment only
    finally:
        early.discard()
    assert not lease.held, "the lease of a run that never started is given back"
    assert _server_pid() is None and not Path(f"/proc/{pid}").exists()


def test_early_server_is_taken_only_by_a_run_with_its_environment_and_modules():
    from gra_ros.env import pick_domain_id

    with pick_domain_id() as lease:
        d = int(lease)
        early.prestart(["run", "--domain", str(d), "lip"])
        assert early.take_lease() is None  # an explicit id: the bringup claims it itself
        modules = tuple(early.NODE_MODULES.values())
        try:
            assert early.adopt(early.child_env(d), modules)
            assert early._early is None  # taken: from here on it is the bringup's to stop
        finally:
            early.stop_server()
        early.prestart(["run", f"--domain={d}", "lip"])
        pid = _server_pid()
        assert not early.adopt(early.child_env(d % 232 + 1), modules)  # another domain
        assert _server_pid() is None and not Path(f"/proc/{pid}").exists()


@pytest.mark.parametrize("argv", [["replay", "bags"], ["run", "--help"], ["run", "-h", "lip"],
                                  ["run", "lip", "--domain", "0"], ["run", "lip", "--domain"],
                                  ["run", "lip", "--domain", "x"], []])
def test_prestart_leaves_other_commands_help_and_bad_domains_to_the_cli(argv, capsys):
    early.prestart(argv)
    assert early._early is None and _server_pid() is None
    assert capsys.readouterr() == ("", "")  # the CLI's own parser says what is wrong


def test_a_server_that_cannot_start_early_is_left_to_the_bringup(monkeypatch):
    leases = []
    pick = early.pick_domain_id

    def picked(**kwargs):
        leases.append(pick(**kwargs))
        return leases[-1]

    def refuse(env, modules):
        raise OSError(24, "Too many open files")

    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    monkeypatch.setattr(early, "pick_domain_id", picked)
    monkeypatch.setattr(early, "start_server", refuse)
    early.prestart(["run", "lip"])  # no traceback: the bringup starts its own, or says why
    assert early._early is None and _server_pid() is None
    assert len(leases) == 1 and not leases[0].held


def test_a_run_refused_for_bad_input_leaves_no_fork_server(tmp_path):
    from gra_ros.env import pick_domain_id

    with pick_domain_id() as lease:
        done = subprocess.run([sys.executable, "-m", "gra_sil", "run", "no-such-scenario",
                               "--domain", str(int(lease)), "--bag", str(tmp_path / "r.mcap")],
                              capture_output=True, text=True, timeout=60)
        mine = f"ROS_DOMAIN_ID={int(lease)}".encode()
        servers = []
        for entry in Path("/proc").iterdir():
            try:
                if (b"multiprocessing.forkserver" in (entry / "cmdline").read_bytes()
                        and mine in _environ(int(entry.name))):
                    servers.append(entry.name)
            except (OSError, ValueError):
                continue
    assert done.returncode == 2 and "no scenario file 'no-such-scenario'" in done.stderr
    assert "Traceback" not in done.stderr
    assert not servers, f"fork server(s) {servers} outlived the refused run"
    assert not (tmp_path / "r.mcap").exists()


_BUILD_AFTER_FORKHOST = """
import sys
import gra_sil.forkhost  # what the fork server imports first
import rclpy
from gra_controller.node import ControllerNode
from gra_faults.node import FaultNode
from gra_observer.node import ObserverNode
from gra_plant.node import PlantNode
from gra_recorder.node import RecorderNode
rclpy.init(args=["x", "--ros-args", "-p", "scenario:=lip", "-p", "duration:=1.0",
                 "-p", f"models:={sys.argv[1]}", "-p", f"bag:={sys.argv[2]}"])
before = set(sys.modules)
nodes = [cls() for cls in (PlantNode, FaultNode, ObserverNode, ControllerNode, RecorderNode)]
print(" ".join(sorted(set(sys.modules) - before)))
for node in nodes:
    node.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.graph
def test_a_node_built_in_the_fork_server_imports_nothing_of_its_own(tmp_path, domain):
    """What a node imports while it is built runs in each of five processes at once; the fork
    server imports it once instead (``gra_sil.forkhost.BUILT_WITH``).  A new lazy import of
    gra-sil's own code, of a ROS message package or of the bag's writer shows up here."""
    from gra_contract.scenario import load_scenario
    from gra_design.bundle import write_models
    from gra_sil.loop import checked_models

    scenario = load_scenario("lip")
    models = tmp_path / "models.npz"
    write_models(models, scenario, *checked_models(scenario))
    done = subprocess.run([sys.executable, "-c", _BUILD_AFTER_FORKHOST, str(models),
                           str(tmp_path / "r.mcap")], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    late = [m for m in done.stdout.split() if m.startswith((
        "gra_", "rosidl", "lark", "mcap", "lz4", "zstandard", "scipy", "importlib.metadata"))
        or "_s__rosidl_typesupport" in m or ".msg." in m or ".srv." in m]
    assert not late, f"imported while the nodes were built: {late}"


_UNGUARDED_SCRIPT = """
import sys
from gra_sil.bringup import RunOptions, run_graph
from gra_bag.reader import read_bag

report = run_graph(RunOptions(scenario="lip", duration=0.5, bag=sys.argv[1], progress=False))
print("steps", read_bag(sys.argv[1]).counts["/gra/plant/loads"])
"""


@pytest.mark.graph
def test_a_script_without_a_main_guard_can_run_the_graph(tmp_path, domain):
    """multiprocessing runs the caller's main script again in every child it starts from the
    fork server; a script calling the bringup at its top level then started a run inside each
    node, and every node failed at start-up with nothing in its log."""
    script = tmp_path / "unguarded.py"
    script.write_text(_UNGUARDED_SCRIPT)
    bag = tmp_path / "run.mcap"
    done = subprocess.run([sys.executable, str(script), str(bag)], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["steps", "100"], done.stdout
