"""The bringup forks its nodes from a fork server (``gra_sil.processes.fork_server``).

What a user and their tools see must not change: each node is its own process, in a session
of its own, showing its ``python -m <module>`` command in ``ps``, with the run's environment in
``/proc/<pid>/environ``; it is not a child of the bringup but of the run's fork server, which
ends with the run.  Where a node cannot be forked (a command of another interpreter, a server
started with another environment), the command is started as it is.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

from gra_sil import processes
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
    processes._set_environ(wanted)
    assert dict(os.environ) == wanted
    processes._set_environ({**wanted, "GRA_TEST_NEW": None})
    assert "GRA_TEST_NEW" not in os.environ and os.environ["GRA_TEST_KEEP"] == "same"
