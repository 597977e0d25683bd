"""The supervisor without ROS: a node that finished but does not exit, diagnostics."""

from __future__ import annotations

import os
import sys
import time

import pytest

from gra_sil.supervisor import EXIT_GRACE_S, ExitWatchdog, NodeProcess

# Stands in for a node stuck on its way out: it dumps tracebacks on SIGUSR1 as run_node
# arranges, and ignores SIGTERM.
_STUCK = """
import faulthandler, signal, time
faulthandler.register(signal.SIGUSR1, all_threads=True)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("up", flush=True)
def stuck_in_shutdown():
    time.sleep(120)
stuck_in_shutdown()
"""


def _wait_for(path, text, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and text in path.read_text():
            return True
        time.sleep(0.05)
    return False


def test_a_node_still_running_after_its_final_report_is_stopped_and_named(tmp_path):
    procs = {
        "plant": NodeProcess("plant", [sys.executable, "-c", "pass"], os.environ,
                             tmp_path / "plant.log"),
        "faults": NodeProcess("faults", [sys.executable, "-c", _STUCK], os.environ,
                              tmp_path / "faults.log"),
        "observer": NodeProcess("observer", [sys.executable, "-c", "import time; time.sleep(120)"],
                                os.environ, tmp_path / "observer.log"),
    }
    try:
        assert _wait_for(tmp_path / "faults.log", "up")
        procs["plant"].popen.wait(timeout=20)
        watchdog = ExitWatchdog(procs, list(procs))
        diagnostics = {"plant": {"final": "true"}, "faults": {"final": "true"},
                       "observer": {"final": "false"}}
        watchdog.check(diagnostics, now=100.0)
        assert watchdog.final_at == {"plant": 100.0, "faults": 100.0}
        assert not watchdog.stopped and not watchdog.warnings
        # Within the grace period nothing happens; after it only the finished, running node
        # stops, and the tracebacks of where it was stuck are in its log.
        watchdog.check(diagnostics, now=100.0 + EXIT_GRACE_S - 0.1)
        assert not watchdog.stopped
        watchdog.check(diagnostics, now=100.0 + EXIT_GRACE_S + 0.1)
        assert watchdog.stopped == {"faults"}
        warnings = watchdog.warnings
        assert procs["faults"].poll() is not None and procs["observer"].poll() is None
        assert len(warnings) == 1, warnings
        assert "'faults'" in warnings[0] and "SIGKILL" in warnings[0]  # SIGTERM was ignored
        assert str(tmp_path / "faults.log") in warnings[0]
        assert "stuck_in_shutdown" in (tmp_path / "faults.log").read_text()
        # Asked again, nothing more happens.
        watchdog.check(diagnostics, now=300.0)
        assert len(warnings) == 1
    finally:
        for proc in procs.values():
            proc.popen.kill()
            proc.stop()


def test_diagnostic_values_decode_the_level_of_either_message_form():
    from types import SimpleNamespace as Ns

    from gra_contract.diagnostics import diagnostic_values

    kv = [Ns(key="step", value="12"), Ns(key="final", value="true")]
    assert diagnostic_values(Ns(values=kv, level=b"\x02")) == {
        "step": "12", "final": "true", "level": "2"}
    assert diagnostic_values(Ns(values=[], level=1)) == {"level": "1"}


# -- the lockstep stall watchdog, fed diagnostics by hand -------------------------------------
def _fed(steps: dict[str, int], at: float, watchdog=None):
    from gra_sil.endings import StallWatchdog

    watchdog = watchdog or StallWatchdog(stall_s=2.0, n_steps=400)
    for name, step in steps.items():
        watchdog.report(name, step, at)
    return watchdog


def test_the_stall_watchdog_names_the_first_node_of_the_chain_left_behind():
    from gra_contract.topics import NODES
    from gra_sil.endings import CHAIN

    assert sorted(CHAIN) == sorted(NODES)
    watched = list(NODES)
    # A command lost after the controller's step 300: observer and controller did 301 steps,
    # the fault node and the plant 300; every node keeps reporting these counts.
    stuck = {"plant": 300, "faults": 300, "observer": 301, "controller": 301}
    wd = _fed({n: 0 for n in NODES}, at=0.0)
    assert wd.stalled(watched, now=100.0) is None, "not armed yet: before the plant's start"
    wd.arm(10.0)
    _fed(stuck, at=11.0, watchdog=wd)
    _fed(stuck, at=12.5, watchdog=wd)  # heartbeats with the same counts are no progress
    assert wd.stalled(watched, now=12.9) is None
    assert wd.stalled(watched, now=13.1) == ("faults", pytest.approx(2.1))
    end = wd.end("faults", 2.1)
    assert (end.reason, end.node) == ("node-hung", "faults")
    for words in ("lockstep stalled", "no step for 2.1 s (limit 2 s)", "step 300",
                  "/gra/controller/command", "plant 300, faults 300, observer 301, "
                  "controller 301"):
        assert words in end.detail, (words, end.detail)
    # The node it stopped at is finishing or gone: that is the end of the run, not a stall.
    assert wd.stalled([n for n in watched if n != "faults"], now=20.0) is None
    # Any step anywhere is progress.
    _fed({"observer": 302}, at=20.0, watchdog=wd)
    assert wd.stalled(watched, now=21.0) is None


def test_the_stall_watchdog_leaves_a_finished_chain_and_a_chain_start_alone():
    from gra_contract.topics import NODES

    done = _fed(dict.fromkeys(NODES, 400), at=0.0)
    done.arm(0.0)
    assert done.stalled(list(NODES), now=50.0) is None, "every step done: the end"
    # A lost plant output: every count equal, the observer waits for the sensors.
    lost = _fed(dict.fromkeys(NODES, 57), at=0.0)
    lost.arm(0.0)
    assert lost.stalled(list(NODES), now=3.0)[0] == "observer"
    assert "/gra/plant/sensors" in lost.end("observer", 3.0).detail
    # A node that has not reported yet: the hang watchdog's case, not this one.
    partial = _fed({"plant": 5, "faults": 5}, at=0.0)
    partial.arm(0.0)
    assert partial.stalled(list(NODES), now=10.0) is None


def test_a_hung_external_node_is_named_but_not_stopped(tmp_path):
    from gra_sil.endings import HangWatchdog, StallWatchdog, find_hang

    hang = HangWatchdog(hang_s=2.0)
    hang.arm(0.0)
    for name in ("plant", "controller"):
        hang.report(name, 1.0)
    stall = StallWatchdog(stall_s=2.0, n_steps=400)
    steps = {"plant": "12", "controller": "12"}
    assert find_hang(hang, stall, ["plant", "controller"], 2.5, steps, {}) is None
    local = find_hang(hang, stall, ["plant", "controller"], 3.5, steps,
                      {"plant": tmp_path / "plant.log", "controller": tmp_path / "c.log"})
    assert (local.reason, local.node) == ("node-hung", "plant")
    assert "SIGKILL" in local.detail and str(tmp_path / "plant.log") in local.detail
    external = find_hang(hang, stall, ["controller"], 3.5, steps, {})
    assert external.node == "controller" and "external node" in external.detail
    assert "SIGKILL" not in external.detail and "its step 12" in external.detail


# -- external nodes and the inject service: what is refused before anything starts ------------
@pytest.mark.parametrize(("names", "words"), [
    (("plant",), "the plant cannot be external: it is the time master"),
    (("recorder",), "the recorder cannot be external: it writes the bag"),
    (("observer", "observer"), "'observer' is named twice"),
    (("observer", "plnt"), "unknown node 'plnt'"),
    (("",), "an empty name"),
])
def test_external_lists_are_checked(names, words):
    from gra_sil.external import check_external

    with pytest.raises(ValueError, match="^--external: ") as info:
        check_external(names)
    assert words in str(info.value)
    assert check_external(("controller", "faults")) == ("controller", "faults")
    assert check_external(()) == ()


def test_what_the_bringup_says_of_external_nodes():
    from gra_sil.external import ExternalNodes

    ext = ExternalNodes(("observer", "controller"))
    ext.ready.update({"bringup", "observer"})
    note = ext.note(["gra_bringup", "gra_observer"])
    assert "never announced ready: controller (not on the graph" in note
    assert "observer" not in note.split("never announced")[1]
    assert "(on the graph, its topics not all matched)" in ext.note(["gra_controller"])
    assert ExternalNodes(()).note([]) == ""
    # An external fault node offering the service to a run without one would apply no fault.
    faults = ExternalNodes(("faults",))
    offers = {"faults": {"inject_service": "true"}}
    end = faults.check_mode(offers, inject_service=False)
    assert end.node == "faults" and "--no-inject-service" in end.detail
    assert faults.check_mode(offers, inject_service=True) is None
    assert faults.check_mode({"faults": {"inject_service": "false"}}, False) is None
    assert ext.check_mode(offers, inject_service=False) is None  # a local fault node


def test_the_plan_starts_every_node_but_the_external_ones(tmp_path):
    from gra_contract.scenario import FaultEvent, Scenario
    from gra_sil.supervisor import GraphPlan

    sc = Scenario(name="t")
    local = {n: ["true"] for n in ("recorder", "plant", "faults")}
    GraphPlan(sc, local, {}, tmp_path / "b.mcap", tmp_path, external=("observer", "controller"))
    with pytest.raises(ValueError, match=r"no command line for \['observer'\]"):
        GraphPlan(sc, local, {}, tmp_path / "b.mcap", tmp_path, external=("controller",))
    every = {**local, "observer": ["true"], "controller": ["true"]}
    with pytest.raises(ValueError, match="the run has none"):
        GraphPlan(sc, every, {}, tmp_path / "b.mcap", tmp_path, inject_service=False,
                  faults=(FaultEvent(surface="roa", kind="lip"),))


def test_no_inject_service_refuses_faults_beyond_the_scenario_before_anything_starts(tmp_path):
    from gra_contract.scenario import FaultEvent
    from gra_sil.bringup import RunOptions, run_graph

    opts = RunOptions(scenario="lip", bag=tmp_path / "x.mcap", inject_service=False,
                      extra_faults=[FaultEvent(surface="re", kind="loe", value=0.5)])
    with pytest.raises(ValueError, match="put the 1 extra fault"):
        run_graph(opts)
    assert not (tmp_path / "x.logs").exists()


def test_the_bringup_prints_the_command_of_each_external_node(tmp_path):
    import shlex

    from gra_sil.bringup import RunOptions, join_command
    from gra_sil.cli import build_parser

    opts = RunOptions(scenario="lip", controller="sof", duration=2.0, inject_service=False,
                      clock="realtime")
    text = join_command("faults", tmp_path / "lip.yaml", opts, 123)
    args = shlex.split(text)
    assert args[:3] == ["gra-sil", "node", "faults"]
    parsed = build_parser().parse_args(args[1:])  # what `gra-sil node` will be given
    assert (parsed.scenario, parsed.controller, parsed.domain, parsed.duration, parsed.clock,
            parsed.no_inject_service) == (str(tmp_path / "lip.yaml"), "sof", 123, 2.0,
                                          "realtime", True)
    assert "--no-inject-service" not in join_command("observer", tmp_path, opts, 1)


def test_a_failed_runs_nodes_are_given_their_stop_time_from_the_sigterm(tmp_path):
    """A node that ignores SIGTERM is killed NODE_STOP_S after the signal, while the recorder
    closes the bag, not NODE_STOP_S after the recorder is done: a killed peer can hold up both
    (each send to its shared-memory port waits on the lock it died with)."""
    from types import SimpleNamespace

    from gra_sil.supervisor import NODE_STOP_S, RunEnd, Supervisor

    stuck = NodeProcess("faults", [sys.executable, "-c", _STUCK], os.environ,
                        tmp_path / "faults.log")
    try:
        assert _wait_for(tmp_path / "faults.log", "up")
        closing = 0.8 * NODE_STOP_S

        def slow_recorder(end):
            time.sleep(closing)
            return end

        sup = SimpleNamespace(procs={"faults": stuck}, _stop_recorder=slow_recorder)
        sup._signal_nodes = lambda end: Supervisor._signal_nodes(sup, end)
        end = RunEnd("node-killed", "observer", "killed by SIGKILL")
        start = time.monotonic()
        assert Supervisor.stop(sup, end) is end
        took = time.monotonic() - start
    finally:
        stuck.popen.kill()
        stuck.stop()
    assert stuck.popen.returncode == -9  # SIGTERM ignored: killed
    assert NODE_STOP_S - 0.05 <= took < NODE_STOP_S + 0.5 * closing, took
