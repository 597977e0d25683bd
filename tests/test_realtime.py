"""Real-time process settings: parsing, validation, applying them to every thread, and the
step loop leaving nothing for the garbage collector (so it may stay off)."""

import gc
import json
import os
import subprocess
import sys

import pytest

from gra_contract.scenario import load_scenario
from gra_ros.realtime import (
    MAX_PRIORITY,
    RealtimeError,
    RealtimeSettings,
    fifo_permitted,
    format_cpus,
    parse_cpus,
)
from gra_sil import loop


def test_parse_cpus_reads_the_taskset_form():
    assert parse_cpus("") == ()
    assert parse_cpus("0") == (0,)
    assert parse_cpus("3, 0-1,1") == (0, 1, 3)
    assert format_cpus(parse_cpus("0-2")) == "0,1,2"
    for bad, why in (("a", "'a' is not a CPU number"), ("3-1", "'3-1' is not a range"),
                     ("-2", "is not a CPU number")):
        with pytest.raises(RealtimeError, match=why):
            parse_cpus(bad)


def test_settings_refuse_out_of_range_values_naming_them():
    with pytest.raises(RealtimeError, match=f"from 0 \\(off\\) to {MAX_PRIORITY}, got 95"):
        RealtimeSettings(priority=95)
    with pytest.raises(RealtimeError, match="got -1"):
        RealtimeSettings(priority=-1)
    missing = max(os.sched_getaffinity(0)) + 1
    with pytest.raises(RealtimeError, match=f"cpus: \\[{missing}\\] not available"):
        RealtimeSettings(cpus=(missing,))
    assert not RealtimeSettings().active
    assert RealtimeSettings(lock_memory=True).active


_CHILD = """
import json, os, threading, time
from gra_ros.realtime import RealtimeSettings, apply_realtime
stop = threading.Event()
worker = threading.Thread(target=stop.wait)  # a thread that exists before the settings
worker.start()
notes = apply_realtime(RealtimeSettings(priority=7, cpus=(0,), lock_memory=True))
late = threading.Thread(target=stop.wait)  # and one created after: it inherits them
late.start()
tids = [int(t) for t in os.listdir("/proc/self/task")]
out = {"notes": notes, "threads": [
    [os.sched_getscheduler(t), os.sched_getparam(t).sched_priority, sorted(os.sched_getaffinity(t))]
    for t in tids]}
locked = [l for l in open("/proc/self/status") if l.startswith("VmLck")]
out["locked_kb"] = int(locked[0].split()[1])
stop.set()
print(json.dumps(out))
"""


def _child_json(code: str) -> dict:
    """Run ``code`` in a fresh interpreter (scheduling changes stay out of the test process)
    and return the JSON it prints."""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True)
    return json.loads(res.stdout)


@pytest.mark.skipif(fifo_permitted(7) is not None, reason="the OS refuses SCHED_FIFO here")
def test_apply_sets_every_thread_old_and_new_and_locks_memory():
    out = _child_json(_CHILD)
    assert out["notes"] == []
    assert len(out["threads"]) == 3
    for policy, prio, cpus in out["threads"]:
        assert (policy, prio, cpus) == (os.SCHED_FIFO, 7, [0])
    assert out["locked_kb"] > 0


def test_a_refusal_is_a_note_not_a_failure(monkeypatch):
    """Where the OS refuses (no CAP_SYS_NICE, RLIMIT_MEMLOCK), each setting says so once."""
    from gra_ros import realtime

    def refuse(*_args):
        raise PermissionError(1, "Operation not permitted")

    class Libc:
        def mlockall(self, _flags):
            return -1

    monkeypatch.setattr(realtime.os, "sched_setscheduler", refuse)
    monkeypatch.setattr(realtime.os, "sched_setaffinity", refuse)
    monkeypatch.setattr(realtime.ctypes, "CDLL", lambda *_a, **_k: Libc())
    monkeypatch.setattr(realtime.ctypes, "get_errno", lambda: 12)
    assert fifo_permitted(5) == "SCHED_FIFO priority 5 refused by the OS (Operation not permitted)"
    notes = realtime.apply_realtime(RealtimeSettings(priority=5, cpus=(0,), lock_memory=True))
    assert notes == [
        "SCHED_FIFO priority 5 refused by the OS (Operation not permitted); running without it",
        "CPU affinity 0 refused by the OS (Operation not permitted); running without it",
        "locking memory refused by the OS (Cannot allocate memory); running without it",
    ]


def _cycles_after(seconds: float, controller: str) -> int:
    scenario = load_scenario("lip").with_overrides(duration=seconds)
    gc.collect()
    gc.disable()
    try:
        loop.run(scenario, controller)
        return gc.collect()
    finally:
        gc.enable()


@pytest.mark.parametrize("controller", ["ftc", "sof"])
def test_the_step_loop_leaves_no_reference_cycles(controller):
    """The nodes run with the cyclic collector off: a step must leave nothing only it frees.
    Set-up makes a few cyclic objects; 800 steps must add none to what 100 steps leave."""
    _cycles_after(0.5, controller)  # designs cached, first-use objects made
    assert _cycles_after(4.0, controller) <= _cycles_after(0.5, controller)


_SUPERVISOR = """
import json, os, subprocess, sys, threading
from gra_ros.realtime import fifo_thread, normal_scheduling
seen = {}
with fifo_thread(9):
    seen["inside"] = [os.sched_getscheduler(0), os.sched_getparam(0).sched_priority]
    t = threading.Thread(target=lambda: seen.setdefault("thread", os.sched_getscheduler(0)))
    t.start(); t.join()
    seen["child"] = int(subprocess.run(
        [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
        capture_output=True, text=True, preexec_fn=normal_scheduling).stdout)
seen["after"] = os.sched_getscheduler(0)
print(json.dumps(seen))
"""


@pytest.mark.skipif(fifo_permitted(9) is not None, reason="the OS refuses SCHED_FIFO here")
def test_fifo_thread_covers_new_threads_is_undone_and_children_can_reset():
    seen = _child_json(_SUPERVISOR)
    assert seen["inside"] == [os.SCHED_FIFO, 9]
    assert seen["thread"] == os.SCHED_FIFO
    assert seen["child"] == os.SCHED_OTHER
    assert seen["after"] == os.SCHED_OTHER


_BACKGROUND = """
import json, os
from gra_ros.realtime import yield_to_graph
os.setsid()
yield_to_graph(12)
group = open("/proc/self/autogroup").read() if os.path.exists("/proc/self/autogroup") else ""
print(json.dumps([os.nice(0), group]))
"""


def test_yield_to_graph_sets_the_process_and_its_session_group_nice():
    out = subprocess.run([sys.executable, "-c", _BACKGROUND], capture_output=True, text=True,
                         check=True, timeout=60)
    nice, group = json.loads(out.stdout)
    assert nice == 12
    if group:  # autogroup scheduling: the session's group yields too
        assert group.split()[-1] == "12", group


_REJOIN = """
import json, os, threading
from gra_ros.realtime import rejoin_graph_when, yield_to_graph
os.setsid()
yield_to_graph(15)
over = threading.Event()
thread = rejoin_graph_when(over)
before = os.nice(0)
over.set()
thread.join(10)
group = open("/proc/self/autogroup").read() if os.path.exists("/proc/self/autogroup") else ""
print(json.dumps([before, os.nice(0), group, os.geteuid()]))
"""


def test_rejoin_graph_when_restores_the_group_and_where_permitted_the_thread():
    out = subprocess.run([sys.executable, "-c", _REJOIN], capture_output=True, text=True,
                         check=True, timeout=60)
    before, after, group, euid = json.loads(out.stdout)
    assert before == 15
    if group:
        assert group.split()[-1] == "0", group
    if euid == 0:  # lowering a thread's nice needs privilege
        assert after == 0


@pytest.mark.parametrize("nice", [-1, 20])
def test_yield_to_graph_refuses_a_level_outside_0_to_19(nice):
    from gra_ros.realtime import yield_to_graph

    with pytest.raises(ValueError, match="nice: must be 0-19"):
        yield_to_graph(nice)
