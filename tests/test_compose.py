"""``gra-sil run --compose``: the four nodes in one process, the same run as four processes.

The container (:mod:`gra_container.node`) holds the plant, fault, observer and controller
nodes, each still its own rclpy node on DDS; the recorder stays a process of its own.  What
must hold: the bag is the one the default layout records, to the bit; every node reports and
finishes as before; and a container killed or a Ctrl-C mid-run still leaves a complete bag
that says why the run ended.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest

from gra_bag import read_bag
from gra_contract.scenario import load_scenario
from gra_contract.topics import NODES, TOPICS
from gra_sil.bringup import RunOptions, check_options, node_command
from graphrun import run_graph
from test_endings import LONG_RUN, Run, check_ending
from test_graph import assert_clean_lockstep, final_diagnostics

SHORT = ("--duration", "3")


def test_container_command_addresses_each_nodes_own_parameters():
    sc = load_scenario("lip")
    opts = RunOptions(scenario="lip", controller="sof", inject_service=False, compose=True)
    cmd = node_command("container", Path("lip.yaml"), opts, sc, None, Path("m.npz"), 0)
    assert cmd[1:3] == ["-m", "gra_container.node"]
    params = [cmd[i + 1] for i, arg in enumerate(cmd) if arg == "-p"]
    assert "gra_controller:mode:=sof" in params
    assert "gra_faults:inject_service:=false" in params
    assert "gra_plant:wait_for_bringup:=true" in params
    assert not any(p.startswith(("mode:=", "bag:=")) for p in params), params


def test_compose_with_external_nodes_is_refused():
    with pytest.raises(ValueError, match="--compose.*--external observer"):
        check_options(RunOptions(scenario="lip", compose=True, external=("observer",)))


@pytest.mark.graph
@pytest.mark.timeout(300)
def test_composed_run_records_the_same_bag_as_four_processes(tmp_path):
    bags = {how: tmp_path / f"lip-{how}.mcap" for how in ("apart", "composed")}
    code, _out, err = run_graph("lip", "ftc", bags["apart"], *SHORT)
    assert code == 0, err[-3000:]
    code, out, err = run_graph("lip", "ftc", bags["composed"], *SHORT, "--compose")
    assert code == 0, err[-3000:]
    logs = bags["composed"].with_suffix(".logs")
    assert (logs / "container.log").exists() and not (logs / "plant.log").exists()
    apart, composed = read_bag(bags["apart"]), read_bag(bags["composed"])
    n = load_scenario("lip").with_overrides(duration=3.0).n_steps
    assert_clean_lockstep(composed, n)
    for topic in TOPICS:
        assert np.array_equal(apart.arrays[topic.name].data, composed.arrays[topic.name].data,
                              equal_nan=True), f"{topic.name} differs between the layouts"
    assert set(final_diagnostics(composed)) == set(NODES)
    for node in NODES:  # the summary the user reads names every node as before
        assert f"{node:<10} steps" in out, out


@pytest.mark.graph
@pytest.mark.timeout(300)
def test_composed_realtime_run_completes(tmp_path):
    bag = tmp_path / "rt.mcap"
    code, _out, err = run_graph("normal", "ftc", bag, "--clock", "realtime", "--duration", "2",
                                "--compose")
    assert code == 0, err[-3000:]
    plant = final_diagnostics(read_bag(bag))["plant"]
    assert int(plant["step"]) == load_scenario("normal").with_overrides(duration=2.0).n_steps
    assert float(plant["latency_p50_ms"]) > 0


@pytest.mark.graph
@pytest.mark.timeout(180)
def test_killed_container_ends_the_run_naming_it_and_keeps_the_bag(tmp_path):
    run = Run(tmp_path, *LONG_RUN, "--compose")
    run.under_way()
    pids = run.pids()
    assert len({pids[n] for n in (*NODES, "container")}) == 1, pids
    run.cause(lambda: os.kill(pids["container"], signal.SIGKILL))
    check_ending(run, run.finish(), reason="node-killed", node="container",
                 words=("'container'", "SIGKILL", "is complete"))


@pytest.mark.graph
@pytest.mark.timeout(180)
def test_ctrl_c_to_a_composed_run_leaves_a_complete_bag(tmp_path):
    run = Run(tmp_path, *LONG_RUN, "--compose")
    run.under_way()
    run.cause(lambda: os.killpg(run.proc.pid, signal.SIGINT))
    check_ending(run, run.finish(), reason="interrupted", node="bringup",
                 words=("bringup", "Ctrl-C (SIGINT)", "is complete"))
