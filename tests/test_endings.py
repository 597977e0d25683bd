"""Every way a graph run ends leaves a complete bag, says why, and leaves nothing behind.

Each test starts ``gra-sil run`` as a terminal would (its own process group, on a leased
domain), brings about one ending and then checks what the user gets: the time from the cause
to the end, the exit status and the one-line message naming the node and the cause, a bag that
``rosbags`` opens without repair, the ``gra_sil.end`` record saying why the run ended, no
process of the run left, and no Fast DDS file of the run left in ``/dev/shm``.

A node is made to raise or hang inside a step by a ``sitecustomize`` module put on its
``PYTHONPATH`` (no hook in the nodes' code): it wraps ``StepSync.offer``, and the wrapper acts
in the one node named (the fork server, which runs it too, passes it on to every node).
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from gra_bag import END_RECORD
from gra_contract.scenario import load_scenario
from gra_ros.env import pick_domain_id
from gra_sil.endings import HANG_S
from graphrun import GRA_SIL, child_env

SHM = Path("/dev/shm")
#: How long a run may take to stop after the cause (the issue's limit).
STOP_S = 2.0
#: A run long enough never to end by itself while a test is busy with it.
LONG_RUN = ("normal", "--duration", "20", "--speed", "1")

_INJECT = '''
import os, sys, time
if os.environ.get("GRA_TEST_NODE"):
    import gra_contract.lockstep as _lockstep

    _mode, _step = os.environ["GRA_TEST_FAULT"].split(":")
    _offer = _lockstep.StepSync.offer

    def _named():  # python -m <node>, or a node forked from the bringup's fork server
        return os.environ["GRA_TEST_NODE"] in (*sys.orig_argv, sys.argv[0])

    def offer(self, name, row):
        if row[0] >= int(_step) and _named():
            with open(os.environ["GRA_TEST_MARK"], "w") as fh:
                fh.write(repr(time.time()))
            if _mode == "raise":
                raise RuntimeError(f"injected by the test at step {int(row[0])}")
            time.sleep(600)  # a step that never ends
        return _offer(self, name, row)

    _lockstep.StepSync.offer = offer
'''


@dataclass
class Outcome:
    code: int
    err: str
    #: When the bringup had exited (Unix time).
    ended_at: float
    #: Seconds from the cause to the bringup's exit.
    stop_s: float

    def since(self, cause_at: float) -> Outcome:
        """The same outcome, timed from ``cause_at`` (Unix time)."""
        return Outcome(self.code, self.err, self.ended_at, self.ended_at - cause_at)


class Run:
    """One ``gra-sil run`` in its own session, as started from a terminal."""

    def __init__(self, tmp_path: Path, *args: str, bag: Path | None = None,
                 env: dict[str, str] | None = None) -> None:
        self.bag = bag or tmp_path / "run.mcap"
        self.logs = self.bag.with_suffix(".logs")
        self.shm_before = set(os.listdir(SHM))
        self.lease = pick_domain_id()
        self.domain = int(self.lease)
        cmd = [*GRA_SIL, "run", *args, "--bag", str(self.bag), "--domain", str(self.domain),
               "--quiet"]
        self.proc = subprocess.Popen(cmd, env={**child_env(), **(env or {})},
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
        self.cause_at = time.time()

    def pids(self, timeout: float = 60.0) -> dict[str, int]:
        """The processes of the run, from ``run.json`` (waits for it)."""
        path = self.logs / "run.json"
        end = time.monotonic() + timeout
        while not path.exists():
            assert self.proc.poll() is None, self.proc.communicate()[1][-2000:]
            assert time.monotonic() < end, f"no {path}"
            time.sleep(0.02)
        return json.loads(path.read_text())["pids"]

    def under_way(self, timeout: float = 60.0) -> None:
        """Wait until the plant has started stepping, and a little more."""
        self.pids(timeout)
        # The plant's log: its own, or the container's with --compose.
        logs = (self.logs / "plant.log", self.logs / "container.log")
        end = time.monotonic() + timeout
        while not any("all nodes ready" in (log.read_text() if log.exists() else "")
                      for log in logs):
            assert self.proc.poll() is None, self.proc.communicate()[1][-2000:]
            assert time.monotonic() < end, "the run did not start"
            time.sleep(0.05)
        time.sleep(0.5)

    def cause(self, action) -> None:
        self.cause_at = time.time()
        action()

    def finish(self, timeout: float = 60.0) -> Outcome:
        try:
            _, err = self.proc.communicate(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
            self.lease.release()
        now = time.time()
        return Outcome(self.proc.returncode, err, now, now - self.cause_at)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def _lock_free(name: str) -> bool:
    try:
        fd = os.open(SHM / name, os.O_RDONLY)
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def stale_shm(before: set[str], domain: int) -> list[str]:
    """Files new in ``/dev/shm`` that no live process holds and that this run can have made.

    Other runs (other domains, other tests) may be live meanwhile: a port of another domain,
    or a segment or pool port whose lock someone holds, is not this run's leftover.
    """
    low = 7400 + 250 * domain
    left = []
    for name in sorted(set(os.listdir(SHM)) - before):
        m = re.match(r"^(?:sem\.)?fastrtps_(port)?(\w+?)(_el|_sl|_mutex)?$", name)
        if not m:
            continue
        is_port, ident = m.group(1) is not None, m.group(2)
        if is_port and int(ident) >= 7400:
            if low <= int(ident) < low + 250:
                left.append(name)
            continue
        base = f"fastrtps_port{ident}" if is_port else f"fastrtps_{ident}"
        locks = [lock for lock in (base + "_el", base + "_sl") if (SHM / lock).exists()]
        if all(_lock_free(lock) for lock in locks):
            left.append(name)
    return left


def _metadata(bag: Path) -> dict[str, dict[str, str]]:
    """The bag's metadata records, read through its summary by the ``mcap`` library."""
    from mcap.reader import make_reader

    with bag.open("rb") as fh:
        return {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}


def check_ending(run: Run, out: Outcome, *, reason: str, node: str, words: tuple[str, ...],
                 status: int | None = 1, stop_s: float = STOP_S, messages: bool = True) -> dict:
    """The checks every ending shares; returns the bag's end record.

    ``status`` is the bringup's exit status (``None``: not checked, it was killed).
    """
    assert "Traceback" not in out.err, out.err[-3000:]
    if status == 0:
        assert out.code == 0, out.err[-3000:]
    elif status is not None:
        assert out.code == status, (out.code, out.err[-3000:])
        lines = out.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("gra-sil run: error: "), out.err[-3000:]
        for word in words:
            assert word in lines[0], (word, lines[0])
    assert out.stop_s < stop_s, f"stopped {out.stop_s:.2f} s after the cause"
    from rosbags.highlevel import AnyReader

    with AnyReader([run.bag]) as reader:  # no repair: the summary and footer are there
        assert not messages or reader.message_count > 0
    end = _metadata(run.bag)[END_RECORD]
    assert (end["reason"], end["node"]) == (reason, node), end
    pids = run.pids()
    deadline = time.monotonic() + STOP_S
    while any(_alive(p) for p in pids.values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [n for n, p in pids.items() if _alive(p)], "processes of the run still running"
    assert stale_shm(run.shm_before, run.domain) == []
    return end


def test_normal_end(tmp_path):
    run = Run(tmp_path, "normal", "--duration", "2")
    out = run.finish()
    end = check_ending(run, out, reason="finished", node="graph", words=(), status=0,
                       stop_s=120.0)
    assert end["sim_time_s"] == "1.995"


def test_ctrl_c_mid_run(tmp_path):
    run = Run(tmp_path, *LONG_RUN)
    run.under_way()
    run.cause(lambda: os.killpg(run.proc.pid, signal.SIGINT))
    check_ending(run, run.finish(), reason="interrupted", node="bringup",
                 words=("bringup", "Ctrl-C (SIGINT)", "is complete"))


@pytest.mark.parametrize("after_s", [0.0, 0.3], ids=["at-spawn", "nodes-starting"])
def test_ctrl_c_at_start_up(tmp_path, after_s):
    run = Run(tmp_path, *LONG_RUN)
    run.pids()  # the processes have just been started
    time.sleep(after_s)
    run.cause(lambda: os.killpg(run.proc.pid, signal.SIGINT))
    out = run.finish()
    assert "Traceback" not in out.err and out.code == 1, out.err[-3000:]
    assert out.stop_s < STOP_S
    line = out.err.strip()
    assert "\n" not in line and "Ctrl-C (SIGINT)" in line and "start-up" in line, line
    if run.bag.exists():  # the recorder had opened it: it closed it
        check_ending(run, out, reason="interrupted", node="bringup", words=(),
                     messages=False)
    else:
        assert "no bag was written" in line, line


def test_ctrl_c_in_the_final_drain(tmp_path):
    run = Run(tmp_path, "normal", "--duration", "2")
    pids = run.pids()
    nodes = [pid for name, pid in pids.items() if name != "recorder"]
    while any(_alive(p) for p in nodes):  # every node has finished; the recorder drains
        assert run.proc.poll() is None, run.proc.communicate()[1][-2000:]
        time.sleep(0.005)
    caught = _alive(pids["recorder"])
    run.cause(lambda: os.killpg(run.proc.pid, signal.SIGINT))
    out = run.finish()
    if not caught:
        pytest.skip("the recorder had closed the bag before the signal could be sent")
    check_ending(run, out, reason="interrupted", node="bringup",
                 words=("Ctrl-C (SIGINT)", "is complete"))
    # The bringup polls its children, so a signal right after the last node exits can come
    # before it has seen them all finish: then the line names the last step instead.
    steps = load_scenario("normal").with_overrides(duration=2.0).n_steps
    assert "final drain" in out.err or f"step {steps} of {steps}" in out.err, out.err


def test_sigterm_to_the_bringup(tmp_path):
    run = Run(tmp_path, *LONG_RUN)
    run.under_way()
    run.cause(lambda: run.proc.send_signal(signal.SIGTERM))
    check_ending(run, run.finish(), reason="terminated", node="bringup",
                 words=("bringup", "SIGTERM", "is complete"))


def test_node_killed(tmp_path):
    run = Run(tmp_path, *LONG_RUN)
    run.under_way()
    run.cause(lambda: os.kill(run.pids()["observer"], signal.SIGKILL))
    out = run.finish()
    check_ending(run, out, reason="node-killed", node="observer",
                 words=("'observer'", "SIGKILL", "is complete"))
    assert "Traceback" not in (run.logs / "plant.log").read_text()


def _injected(tmp_path: Path, node: str, fault: str) -> dict[str, str]:
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(textwrap.dedent(_INJECT))
    return {"PYTHONPATH": os.pathsep.join([str(site), *sys.path]),
            "GRA_TEST_NODE": f"gra_{node}.node", "GRA_TEST_FAULT": fault,
            "GRA_TEST_MARK": str(tmp_path / "fault-at")}


def _fault_time(tmp_path: Path) -> float:
    return float((tmp_path / "fault-at").read_text())


def test_node_raising_in_a_callback(tmp_path):
    run = Run(tmp_path, *LONG_RUN, env=_injected(tmp_path, "controller", "raise:300"))
    out = run.finish().since(_fault_time(tmp_path))
    check_ending(run, out, reason="node-failed", node="controller",
                 words=("'controller'", "exit status 1", "RuntimeError: injected by the test",
                        "is complete"))
    assert "injected by the test at step 300" in (run.logs / "controller.log").read_text()


def test_node_hung(tmp_path):
    run = Run(tmp_path, *LONG_RUN, env=_injected(tmp_path, "controller", "hang:300"))
    out = run.finish().since(_fault_time(tmp_path))
    # The watchdog needs HANG_S of silence to call it a hang.
    check_ending(run, out, reason="node-hung", node="controller",
                 words=("'controller'", "hung", "is complete"), stop_s=HANG_S + STOP_S)
    # Where it hung: the tracebacks the bringup had it dump before stopping it.
    assert "in offer" in (run.logs / "controller.log").read_text()


def test_bringup_killed(tmp_path):
    run = Run(tmp_path, *LONG_RUN)
    run.under_way()
    pids = run.pids()
    run.cause(lambda: os.kill(run.proc.pid, signal.SIGKILL))
    out = run.finish()
    assert out.code == -signal.SIGKILL
    deadline = time.monotonic() + STOP_S
    while any(_alive(p) for p in pids.values()):
        assert time.monotonic() < deadline, "processes outlived their bringup"
        time.sleep(0.02)
    check_ending(run, out, reason="bringup-died", node="bringup", words=(), status=None)


@pytest.fixture
def small_disk(mount_tmpfs):
    """A file system of its own, too small for a 20 s run's bag."""
    # The logs folder beside the bag holds the models file (about 350 kB); the bag starts with
    # the same models attached and keeps a reserve: about 300 kB are left for messages.
    return mount_tmpfs("1200k")


def test_disk_full(tmp_path, small_disk):
    run = Run(tmp_path, *LONG_RUN, bag=small_disk / "full.mcap")
    out = run.finish()
    out = out.since(run.bag.stat().st_mtime)  # the recorder closes the bag at the cause
    end = check_ending(run, out, reason="disk-full", node="recorder",
                       words=("'recorder'", "no space left", "is complete"))
    assert float(end["sim_time_s"]) > 0.1 and "recording stopped" in end["detail"]


def test_stale_shm_files_of_dead_participants_only_are_removed(tmp_path):
    from gra_ros.shm import SHM_CREATION_GRACE_S, clean_stale_shm

    domain, low = 5, 7400 + 250 * 5
    names = {
        # the run's domain: a dead listener's port, and a port left without locks (a killed
        # peer held a reference to it), and a live one
        "dead_port": [f"fastrtps_port{low + 11}", f"fastrtps_port{low + 11}_el",
                      f"sem.fastrtps_port{low + 11}_mutex"],
        "lockless": [f"fastrtps_port{low + 13}", f"sem.fastrtps_port{low + 13}_mutex"],
        "live_port": [f"fastrtps_port{low + 15}", f"fastrtps_port{low + 15}_el"],
        # another domain's lockless port: its own run's business
        "other_domain": [f"fastrtps_port{low + 261}", f"sem.fastrtps_port{low + 261}_mutex"],
        # segments: a dead one, a live one, one just being created (lock not taken yet)
        "dead_segment": ["fastrtps_0123456789abcdef", "fastrtps_0123456789abcdef_el"],
        "live_segment": ["fastrtps_fedcba9876543210", "fastrtps_fedcba9876543210_el"],
        "new_segment": ["fastrtps_00000000000000aa", "fastrtps_00000000000000aa_el"],
        "not_fast_dds": ["lttng-ust-wait-6"],
    }
    for files in names.values():
        for name in files:
            (tmp_path / name).write_bytes(b"")
    held = [os.open(tmp_path / names[g][1], os.O_RDONLY) for g in ("live_port", "live_segment")]
    try:
        for fd in held:
            fcntl.flock(fd, fcntl.LOCK_EX)
        time.sleep(SHM_CREATION_GRACE_S + 0.1)
        os.utime(tmp_path / names["new_segment"][1])  # its lock made just now: in the grace
        removed = clean_stale_shm(domain, since=time.time() - 60, shm_dir=tmp_path)
    finally:
        for fd in held:
            os.close(fd)
    expected = set(names["dead_port"] + names["lockless"] + names["dead_segment"])
    assert set(removed) == expected, sorted(removed)
    assert all(not (tmp_path / n).exists() for n in expected)
    for group in ("live_port", "live_segment", "new_segment", "other_domain", "not_fast_dds"):
        assert all((tmp_path / n).exists() for n in names[group]), group


def test_settled_clean_waits_out_a_young_group_and_spares_one_whose_lock_is_taken(tmp_path):
    # Once the run's processes are gone (the bringup's close), a group with free but young
    # locks is a participant killed while being created (Ctrl-C at start-up): waited for and
    # removed.  One of another run being created takes its lock meanwhile, and stays.
    import threading

    from gra_ros.shm import SHM_CREATION_GRACE_S, clean_stale_shm

    orphan = ["fastrtps_port7003", "fastrtps_port7003_el", "sem.fastrtps_port7003_mutex"]
    other = ["fastrtps_00000000000000bb", "fastrtps_00000000000000bb_el"]
    for name in orphan + other:
        (tmp_path / name).write_bytes(b"")
    fd = os.open(tmp_path / other[1], os.O_RDONLY)
    taker = threading.Timer(0.1, fcntl.flock, (fd, fcntl.LOCK_EX))
    t0 = time.monotonic()
    try:
        taker.start()
        assert clean_stale_shm(5, since=time.time() - 60, shm_dir=tmp_path) == []  # too young
        removed = clean_stale_shm(5, since=time.time() - 60, shm_dir=tmp_path, settle=True)
    finally:
        taker.join()
        os.close(fd)
    assert sorted(removed) == sorted(orphan)
    assert all((tmp_path / n).exists() for n in other)
    assert time.monotonic() - t0 < SHM_CREATION_GRACE_S + 0.3
