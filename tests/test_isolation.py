"""Eight graph runs at once, each on a ROS domain of its own, stay apart.

Eight ``gra-sil run`` processes are started together (four scenarios, FTC and SOF: all the
processes of eight graphs, the nodes at SCHED_FIFO, on a 2-core machine), each on a domain
leased for it as :func:`graphrun.start_run` does (never 0, localhost discovery).  Then:

* every run exits 0, and every process of a run was on that run's domain with
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (read from ``/proc/<pid>/environ`` while it ran);
* no cross-talk: each bag records its own scenario and controller, its own fault requests, one
  row per step on every data topic and no step twice (another graph's messages on the domain
  would repeat steps, as the README's "repeated steps" row describes);
* each bag's decoded data rows equal, bit for bit, those of the same run done solo.

The solo reference is the graph itself, run alone, one run after the other, after the eight:
``tests/test_graph.py`` proves the graph equal to the monolithic loop only to 1e-12 relative
(:func:`graphrun.assert_rows_equal`), not bit for bit, so the loop cannot stand in for a solo
graph run in a bit-for-bit comparison.  Measured here (load average 1-4 from other work): the
eight parallel runs 16-23 s, the eight solo runs 19-23 s, the module 35-47 s.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from gra_bag import END_RECORD, RUN_RECORD, SCENARIO_RECORD, read_bag
from gra_bag.runinfo import scenario_from_metadata
from gra_contract.scenario import load_scenario
from gra_contract.topics import TOPICS
from graphrun import finish, run_graph, start_run
from test_graph import assert_clean_lockstep

pytestmark = pytest.mark.graph

RUNS = tuple((case, ctrl) for case in ("normal", "lip", "loe", "ofc") for ctrl in ("ftc", "sof"))
DURATION = 2.0
#: Generous: eight graphs on two cores, and the other runs' start-up in the way.
TIMEOUT_S = 300.0
#: The variables that keep a run's DDS traffic to itself.
ISOLATION_VARS = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")


@dataclass
class Outcome:
    """One run of the eight: what it was, where, and how it ended."""

    case: str
    ctrl: str
    bag: Path
    domain: int
    code: int | None = None
    err: str = ""
    #: The domain the bringup wrote into ``run.json``.
    run_json_domain: int | None = None
    #: Per process of the run: its :data:`ISOLATION_VARS` as it ran.
    envs: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.case}/{self.ctrl} (domain {self.domain})"

    def last_error(self) -> str:
        lines = self.err.strip().splitlines()
        return lines[-1] if lines else f"exit status {self.code}, nothing on stderr"


def _process_env(pid: int) -> dict[str, str] | None:
    """The isolation variables of a live process, ``None`` once it is gone (or a zombie not yet
    reaped by its bringup, whose environment reads empty)."""
    try:
        raw = Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:
        return None
    if not raw:
        return None
    pairs = (item.split(b"=", 1) for item in raw.split(b"\0") if b"=" in item)
    env = {k.decode(): v.decode(errors="replace") for k, v in pairs}
    return {key: env.get(key, "") for key in ISOLATION_VARS}


def _note_environments(run: Outcome, proc) -> bool:
    """Once the run's ``run.json`` exists, read its processes' environments; whether this run
    is done with (noted, or its bringup already gone: the exit status tells why)."""
    path = run.bag.with_suffix(".logs") / "run.json"
    if not path.exists():
        return proc.poll() is not None
    try:
        info = json.loads(path.read_text())
    except ValueError:  # being written
        return False
    run.run_json_domain = info["domain_id"]
    for name, pid in info["pids"].items():
        env = _process_env(pid)
        if env is not None:
            run.envs[name] = env
    return True


@pytest.fixture(scope="module")
def parallel(tmp_path_factory) -> list[Outcome]:
    """The eight runs, started together; each has exited (or been killed) on return."""
    root = tmp_path_factory.mktemp("isolation")
    runs, started = [], []
    t0 = time.monotonic()
    try:
        for case, ctrl in RUNS:
            bag = root / f"{case}-{ctrl}.mcap"
            proc, domain, lease = start_run(case, ctrl, bag, "--duration", f"{DURATION:g}",
                                            "--timeout", f"{TIMEOUT_S:g}")
            started.append((proc, lease))
            runs.append(Outcome(case, ctrl, bag, domain))
        # All at once: a run whose run.json came early may be over before a later one's.
        pending = [(run, proc) for run, (proc, _) in zip(runs, started, strict=True)]
        deadline = time.monotonic() + TIMEOUT_S
        while pending and time.monotonic() < deadline:
            pending = [(run, proc) for run, proc in pending if not _note_environments(run, proc)]
            time.sleep(0.02)
        for run, (proc, lease) in zip(runs, started, strict=True):
            run.code, _out, run.err = finish(proc, lease, timeout=TIMEOUT_S + 60)
    finally:
        for proc, lease in started:
            if proc.poll() is None:
                proc.kill()
            lease.release()
    print(f"8 parallel graph runs of {DURATION:g} s: {time.monotonic() - t0:.1f} s")
    return runs


def test_every_run_exits_0_on_a_domain_of_its_own(parallel):
    failed = [f"{r.name}: exit {r.code}: {r.last_error()}" for r in parallel if r.code != 0]
    assert not failed, "\n".join(failed)
    domains = [r.domain for r in parallel]
    assert len(set(domains)) == len(domains) and 0 not in domains, domains
    for run in parallel:
        assert run.run_json_domain == run.domain, (run.name, run.run_json_domain)
        # At least the processes still starting when they were looked at; under this load
        # that is all of them.
        assert run.envs, f"{run.name}: no process of the run was seen running"
        want = {"ROS_DOMAIN_ID": str(run.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        wrong = {name: env for name, env in run.envs.items() if env != want}
        assert not wrong, f"{run.name}: {wrong}"


def test_no_cross_talk_every_bag_holds_its_own_run_only(parallel):
    done = [r for r in parallel if r.code == 0]  # the failed ones fail the test above
    assert done, "no parallel run succeeded"
    for run in done:
        bag = read_bag(run.bag)
        sc = load_scenario(run.case).with_overrides(duration=DURATION)
        assert not bag.truncated, run.name
        recorded = scenario_from_metadata(bag.metadata[SCENARIO_RECORD])
        assert (recorded["name"], recorded["duration"]) == (run.case, DURATION), run.name
        options = bag.metadata[RUN_RECORD]
        assert (options["controller"], options["n_steps"]) == (run.ctrl, str(sc.n_steps))
        assert bag.metadata[END_RECORD]["reason"] == "finished", bag.metadata[END_RECORD]
        # One row per step on every data topic, steps 0..n-1 once each, every node's final
        # report with no lost or repeated step: no other graph's message came in.
        assert_clean_lockstep(bag, sc.n_steps)
        # The scenario's own fault requests, and no other run's.
        assert bag.counts.get("/gra/faults/events", 0) == len(sc.faults), run.name


def test_each_run_equals_the_same_run_done_solo(parallel, tmp_path):
    done = [r for r in parallel if r.code == 0]  # the failed ones fail the first test
    assert done, "no parallel run succeeded"
    t0 = time.monotonic()
    for run in done:
        solo_bag = tmp_path / run.bag.name
        code, _out, err = run_graph(run.case, run.ctrl, solo_bag, "--duration", f"{DURATION:g}")
        assert code == 0, f"solo {run.name}: {err[-3000:]}"
        together, alone = read_bag(run.bag), read_bag(solo_bag)
        for topic in TOPICS:
            a, b = together.arrays[topic.name], alone.arrays[topic.name]
            assert tuple(a.fields) == tuple(b.fields), (run.name, topic.name)
            assert np.array_equal(a.data, b.data, equal_nan=True), (
                f"{run.name} {topic.name}: differs from the solo run")
    print(f"{len(done)} solo graph runs of {DURATION:g} s: {time.monotonic() - t0:.1f} s")
