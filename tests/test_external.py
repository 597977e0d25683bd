"""Nodes a run waits for instead of starting them, on real graphs.

``gra-sil run --external NAMES`` with ``gra-sil node NAME`` (issue 12, item 8), the bench with
no inject service (``--no-inject-service``) and the lockstep stall watchdog: a message lost
while every node stays alive.  Every graph test takes the ``domain`` fixture: its own leased
ROS domain, localhost discovery.  The refusals of bad arguments start no ROS process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from gra_bag import END_RECORD, read_bag
from gra_contract.scenario import load_scenario
from gra_contract.topics import INJECT_SERVICE, STATUS_SERVICE, TOPICS
from gra_ros.client import ros_client
from gra_sil.endings import HANG_S
from graphrun import GRA_SIL, child_env, run_graph, run_info
from test_graph import assert_clean_lockstep

#: The scenario of these runs: LIP on roa, 2 s (400 steps).
LIP = ("lip", "--duration", "2")


def assert_same_rows(bag: Path, reference: Path) -> None:
    """Every data topic of ``bag`` has the rows of ``reference``, bit for bit."""
    got, want = read_bag(bag), read_bag(reference)
    for topic in TOPICS:
        a, b = got.arrays[topic.name], want.arrays[topic.name]
        assert a.fields == b.fields, topic.name
        assert np.array_equal(a.data, b.data, equal_nan=True), f"{topic.name} differs"


class Procs:
    """``gra-sil`` processes of one test, each in its own session as from a terminal, output
    to files; whatever still runs at the end is killed (by pid)."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.started: list[subprocess.Popen] = []

    def start(self, name: str, *args: str, env: dict[str, str] | None = None,
              prefix: tuple[str, ...] = ()) -> subprocess.Popen:
        """``prefix gra-sil args`` (``prefix``: e.g. ``ip netns exec NS``)."""
        with (self.tmp_path / f"{name}.out").open("w") as out, \
                (self.tmp_path / f"{name}.err").open("w") as err:
            proc = subprocess.Popen([*prefix, *GRA_SIL, *args],
                                    env={**child_env(), **(env or {})}, stdout=out, stderr=err,
                                    start_new_session=True)
        proc.name = name
        self.started.append(proc)
        return proc

    def wait(self, proc: subprocess.Popen, timeout: float = 120.0) -> tuple[int, str]:
        """Its exit status and what it wrote to stderr."""
        code = proc.wait(timeout=timeout)
        return code, (self.tmp_path / f"{proc.name}.err").read_text()

    def close(self) -> None:
        for proc in self.started:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)


@pytest.fixture
def procs(tmp_path):
    p = Procs(tmp_path)
    yield p
    p.close()


@pytest.fixture(scope="module")
def lip_bag(tmp_path_factory):
    """The LIP run with every node started by the bringup, the reference."""
    bag = tmp_path_factory.mktemp("reference") / "lip.mcap"
    code, _out, err = run_graph(LIP[0], "ftc", bag, *LIP[1:])
    assert code == 0, err[-3000:]
    return bag


def _node_args(name: str, domain: int, *extra: str) -> tuple[str, ...]:
    return ("node", name, "--scenario", LIP[0], *LIP[1:], "--domain", str(domain), *extra)


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_external_observer_and_controller_give_the_bag_of_a_bringup_run(
        domain, tmp_path, procs, lip_bag):
    bag = tmp_path / "external.mcap"
    run = procs.start("run", "run", *LIP, "--external", "observer,controller", "--domain",
                      str(domain), "--bag", str(bag), "--quiet")
    nodes = [procs.start(n, *_node_args(n, domain)) for n in ("observer", "controller")]
    code, err = procs.wait(run)
    assert code == 0, err[-3000:]
    for node in nodes:  # each ends by itself after its last step
        node_code, node_err = procs.wait(node, timeout=30)
        assert node_code == 0, node_err[-3000:]
        assert "Traceback" not in node_err
    info = run_info(bag)
    assert set(info["pids"]) == {"recorder", "faults", "plant"}
    assert info["external"] == ["observer", "controller"]
    assert_clean_lockstep(read_bag(bag), load_scenario(LIP[0]).with_overrides(
        duration=2.0).n_steps)
    assert_same_rows(bag, lip_bag)


def test_a_missing_external_node_times_out_at_the_start_naming_it(domain, tmp_path, procs):
    bag = tmp_path / "missing.mcap"
    run = procs.start("run", "run", *LIP, "--external", "controller", "--timeout", "6",
                      "--domain", str(domain), "--bag", str(bag), "--quiet")
    code, err = procs.wait(run)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err[-3000:]
    for words in ("timed out after 6 s during start-up", "waited for the external nodes "
                  "controller", "never announced ready: controller (not on the graph"):
        assert words in lines[0], lines[0]
    assert read_bag(bag).metadata[END_RECORD]["reason"] == "error"


def test_no_inject_service_offers_none_and_records_the_same_lip_run(domain, tmp_path, procs,
                                                                    lip_bag):
    bag = tmp_path / "no-inject.mcap"
    # Paced at half real time: the graph is up for 4 s, long enough to look at its services.
    run = procs.start("run", "run", *LIP, "--no-inject-service", "--speed", "0.5", "--domain",
                      str(domain), "--bag", str(bag), "--quiet")
    with ros_client(domain, "test_service_probe") as ros:
        def count(service: str) -> int:
            return ros.node.count_services(service)

        # The status service of the same node is seen, so the inject service would be too.
        assert ros.spin_until(lambda: count(STATUS_SERVICE) > 0, 60.0), "no fault node"
        ros.spin_until(lambda: count(INJECT_SERVICE) > 0, 1.0)
        offered = count(INJECT_SERVICE)
        from gra_interfaces.srv import InjectFault

        client = ros.node.create_client(InjectFault, INJECT_SERVICE)
        ros.spin_until(client.service_is_ready, 1.0)
        ready = client.service_is_ready()
        alive = count(STATUS_SERVICE) > 0  # still there: the absence was not its exit
    code, err = procs.wait(run)
    assert code == 0, err[-3000:]
    assert offered == 0 and not ready and alive
    assert_same_rows(bag, lip_bag)
    events = read_bag(bag).raw["/gra/faults/events"].decode()
    assert [(e.surface, e.kind, e.success) for e in events] == [("roa", "lip", True)]


# In the one process named by GRA_TEST_NODE: from step GRA_TEST_STEP on, the controller's
# commands are not sent (a lost message), while it goes on stepping and reporting.
_DROP = '''
import os, sys, time
if os.environ.get("GRA_TEST_NODE") in sys.orig_argv:
    import gra_ros.node as _node
    from gra_contract.topics import COMMAND

    _publish = _node.GraNode.publish

    def publish(self, topic, row, fields):
        if topic == COMMAND and row[0] >= int(os.environ["GRA_TEST_STEP"]):
            mark = os.environ["GRA_TEST_MARK"]
            if not os.path.exists(mark):
                with open(mark, "w") as fh:
                    fh.write(repr(time.time()))
            return None
        return _publish(self, topic, row, fields)

    _node.GraNode.publish = publish
'''


def test_a_lost_message_stalls_lockstep_and_the_run_ends_naming_where(domain, tmp_path,
                                                                      procs):
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(textwrap.dedent(_DROP))
    mark = tmp_path / "dropped-at"
    env = {"PYTHONPATH": os.pathsep.join([str(site), *sys.path]), "GRA_TEST_STEP": "300",
           "GRA_TEST_NODE": "gra_controller.node", "GRA_TEST_MARK": str(mark)}
    bag = tmp_path / "stall.mcap"
    run = procs.start("run", "run", "normal", "--duration", "10", "--external", "controller",
                      "--domain", str(domain), "--bag", str(bag), "--quiet")
    # The controller on its own, as a second machine would run it; it stays alive and
    # reporting after it stopped feeding the chain.
    controller = procs.start("controller", "node", "controller", "--scenario", "normal",
                             "--duration", "10", "--domain", str(domain), env=env)
    code, err = procs.wait(run)
    ended = time.time()
    assert controller.poll() is None, "the external controller ended: not a stall"
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err[-3000:]
    # The fault node waits for the command of step 300, which never comes.
    for words in ("node 'faults'", "lockstep stalled", "step 300", "/gra/controller/command",
                  "controller 301", "is complete"):
        assert words in lines[0], (words, lines[0])
    stopped_s = ended - float(mark.read_text())
    assert stopped_s < HANG_S + 2.0, f"stopped {stopped_s:.2f} s after the lost message"
    end = read_bag(bag).metadata[END_RECORD]
    assert (end["reason"], end["node"]) == ("node-hung", "faults"), end
    pids = run_info(bag)["pids"]
    assert "controller" not in pids
    deadline = time.monotonic() + 5.0
    while any(Path(f"/proc/{p}").exists() for p in pids.values()):
        assert time.monotonic() < deadline, "processes of the run still running"
        time.sleep(0.05)


def test_gra_sil_node_stops_on_ctrl_c_without_a_traceback(domain, tmp_path, procs):
    node = procs.start("observer", *_node_args("observer", domain))
    with ros_client(domain, "test_node_probe") as ros:
        assert ros.spin_until(lambda: "gra_observer" in ros.node.get_node_names(), 60.0), \
            (tmp_path / "observer.err").read_text()[-3000:]
    children = _children(node.pid)
    assert len(children) == 1, children
    os.killpg(node.pid, signal.SIGINT)  # what a terminal's Ctrl-C does to its foreground job
    code, err = procs.wait(node, timeout=30)
    assert code == 130, err[-3000:]
    assert "Traceback" not in err and "observer: stopped by Ctrl-C (SIGINT)" in err, err[-3000:]
    assert not Path(f"/proc/{children[0]}").exists(), "the node outlived gra-sil node"


@pytest.mark.parametrize(("args", "words"), [
    (("node", "observer", "--scenario", "lip"), "no domain: pass --domain N"),
    (("node", "observer", "--scenario", "lip", "--domain", "0"), "--domain: ROS domain id 0"),
    (("node", "observer", "--scenario", "nosuch", "--domain", "120"), "no scenario file"),
    (("node", "observer", "--scenario", "lip", "--domain", "120", "--models", "/no/m.npz"),
     "--models: no file '/no/m.npz'"),
    (("node", "plant", "--scenario", "lip", "--domain", "120"),
     "the plant cannot run on its own: it is the time master"),
    (("node", "observer", "--scenario", "lip", "--domain", "120", "--no-inject-service"),
     "only the faults node offers the inject service"),
    (("run", "lip", "--external", "plant"), "the plant cannot be external: it is the time "
                                            "master"),
    (("run", "lip", "--external", "recorder"), "the recorder cannot be external: it writes "
                                               "the bag"),
    (("run", "lip", "--external", "observer,observer"), "'observer' is named twice"),
    (("run", "lip", "--external", "observer,obs"), "unknown node 'obs'"),
])
def test_bad_arguments_are_refused_in_one_line(args, words):
    env = child_env()
    done = subprocess.run([*GRA_SIL, *args], env=env, capture_output=True, text=True,
                          timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith(f"gra-sil {args[0]}: error: ") and words in lines[0], lines[0]
