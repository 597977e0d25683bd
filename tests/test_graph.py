"""The real node graph (separate processes, real DDS, MCAP recording) against the monolithic loop.

These tests start ``gra-sil run`` as a user would, each on its own leased ROS domain with
localhost discovery, and judge the run by its bag alone.
"""

from __future__ import annotations

import io
import math
import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import acceptance as acc
from gra_bag import read_bag
from gra_contract.scenario import load_scenario
from gra_contract.topics import DEFLECTION, FAULT_TRUTH, GUST, NODES, STATE, TOPICS
from gra_design.statespace import StateSpaceModel
from gra_sil.loop import run as run_loop
from graphrun import (
    FaultClient,
    assert_rows_equal,
    fault_cli,
    finish,
    run_graph,
    run_info,
    start_run,
)

CASES = ("normal", "loe", "lip", "ofc", "midflight")
CONTROLLERS = ("ftc", "sof", "ol")


def final_diagnostics(bag) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    for msg in bag.raw["/diagnostics"].decode():
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if values.get("final") == "true":
                out[st.name.removeprefix("gra/")] = values
    return out


def _by_step(array) -> np.ndarray:
    """A topic's fields (without ``k, t``), one row per step in step order."""
    return array.data[np.argsort(array.column("k"), kind="stable"), 2:]


def held_steps(bag, dt: float) -> list[int]:
    """Steps after which the recorded state is not what the recorded deflection gives (Eq. 1)."""
    arrays = dict(np.load(io.BytesIO(bag.attachments["plant_model.npz"].data)))
    disc = StateSpaceModel.from_arrays(arrays).discretise(dt)
    x, u, gust = (_by_step(bag.arrays[t.name]) for t in (STATE, DEFLECTION, GUST))
    return [k for k in range(len(x) - 1)
            if not np.array_equal(disc.step(x[k], u[k, :3], gust[k, 0]), x[k + 1])]


def assert_clean_lockstep(bag, n_steps: int) -> None:
    diag = final_diagnostics(bag)
    assert set(diag) == set(NODES), f"final health reports from {sorted(diag)}"
    for node, values in diag.items():
        assert values["lost_steps"] == "0" and values["repeated_steps"] == "0", (node, values)
        assert int(values["step"]) == n_steps, (node, values["step"])
        # Every subscriber, the recorder included, acknowledged the node's data before it ended.
        assert values["data_acked"] == "true", (node, values)
    for topic in TOPICS:
        assert bag.counts[topic.name] == n_steps, topic.name
        k = bag.arrays[topic.name].column("k")
        assert np.array_equal(k, np.arange(n_steps)), f"{topic.name}: steps not 0..{n_steps - 1}"


@pytest.fixture(scope="module")
def section5_bags(tmp_path_factory):
    """The Section 5 cases and the mid-flight case through the graph, two at a time on
    separate domains (what ``gra-sil reproduce`` runs)."""
    root = tmp_path_factory.mktemp("graph")
    jobs = [(case, ctrl, root / f"{case}-{ctrl}.mcap") for case in CASES for ctrl in CONTROLLERS]
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda j: run_graph(*j), jobs))
    for (case, ctrl, _), (code, _out, err) in zip(jobs, results, strict=True):
        assert code == 0, f"{case}/{ctrl} failed:\n{err[-3000:]}"
    return {(case, ctrl): bag for case, ctrl, bag in jobs}


@pytest.mark.parametrize("case", CASES)
def test_graph_equals_monolithic_loop(section5_bags, case):
    sc = load_scenario(case)
    for ctrl in CONTROLLERS:
        bag = read_bag(section5_bags[case, ctrl])
        assert_clean_lockstep(bag, sc.n_steps)
        loop = run_loop(sc, ctrl)
        for topic in TOPICS:
            recorded = bag.arrays[topic.name]
            assert tuple(recorded.fields) == loop.fields[topic.key], topic.name
            assert_rows_equal(recorded.data, loop.arrays[topic.key], f"{case}/{ctrl} {topic.key}")


def test_rate_500_runs_end_to_end_equal_to_the_loop_at_that_rate(tmp_path):
    """``--rate 500``: every design made on the discrete model at 2 ms, the graph equal to the
    monolithic loop at the same rate."""
    sc = load_scenario("lip").with_overrides(rate=500.0, duration=1.0)
    bag_path = tmp_path / "lip-500.mcap"
    code, _out, err = run_graph("lip", "ftc", bag_path, "--rate", "500", "--duration", "1")
    assert code == 0, err[-3000:]
    bag = read_bag(bag_path)
    assert_clean_lockstep(bag, sc.n_steps)
    loop = run_loop(sc, "ftc")
    for topic in TOPICS:
        assert_rows_equal(bag.arrays[topic.name].data, loop.arrays[topic.key],
                          f"500 Hz {topic.key}")
    t = bag.arrays[STATE.name].column("t")
    assert np.allclose(np.diff(t), 1 / 500.0)


def test_same_seed_gives_identical_bags_and_parallel_runs_stay_apart(section5_bags, tmp_path):
    # Rerun two of the Section 5 cases concurrently: each on its own domain, each identical to
    # its first run, so neither saw the other's messages.
    jobs = [("lip", "ftc", tmp_path / "again-lip.mcap"),
            ("ofc", "sof", tmp_path / "again-ofc.mcap")]
    starts = [start_run(*j) for j in jobs]
    assert starts[0][1] != starts[1][1], "parallel runs got the same domain"
    results = [finish(p, lease) for p, _, lease in starts]
    for (case, ctrl, bag_path), (code, _out, err) in zip(jobs, results, strict=True):
        assert code == 0, err[-3000:]
        first, again = read_bag(section5_bags[case, ctrl]), read_bag(bag_path)
        for topic in TOPICS:
            assert np.array_equal(first.arrays[topic.name].data, again.arrays[topic.name].data,
                                  equal_nan=True), f"{case}/{ctrl} {topic.name} differs"


def test_bag_opens_in_rosbags_with_every_topic_and_field_names(section5_bags):
    from rosbags.highlevel import AnyReader

    path = section5_bags["lip", "ftc"]
    n = load_scenario("lip").n_steps
    with AnyReader([path]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for topic in TOPICS:
            assert counts[topic.name] == n, topic.name
        for name in ("/clock", "/diagnostics", "/gra/faults/events"):
            assert counts.get(name, 0) > 0, name
        conn = next(c for c in reader.connections if c.topic == "/gra/plant/loads")
        _, _, raw = next(reader.messages(connections=[conn]))
        msg = reader.deserialize(raw, conn.msgtype)
        assert msg.layout.dim[0].label == "k,t,rbm,rtm"


def test_fault_injected_through_the_service_and_bad_requests_refused(tmp_path):
    bag_path = tmp_path / "inject.mcap"
    # Paced at half real time, so the requests below surely come before t = 3 s.
    proc, domain, lease = start_run("normal", "ftc", bag_path, "--duration", "5", "--speed",
                                    "0.5")
    client = FaultClient(domain)
    try:
        run_info(bag_path)
        # One request through the command-line tool, as a person would send it.
        ok = fault_cli(domain, "inject", "--surface", "roa", "--kind", "lip", "--value", "5deg",
                       "--at", "3.0")
        bad = [
            dict(surface="roa", kind="loe", value=1.5),                       # l outside [0, 1]
            dict(surface="roa", kind="lip", value=math.radians(45)),          # beyond the stops
            dict(surface="roa", kind="lip", value=math.nan),                  # not a number
            dict(surface="re", kind="ofc_solid", amplitude=0.02, frequency=-3.0),  # negative f
            dict(surface="flap", kind="lip"),                                 # unknown surface
            dict(surface="ria", kind="jammed"),                               # unknown kind
        ]
        refusals = [client.inject(**req) for req in bad]
        while client.status().sim_time <= 0.5:
            assert proc.poll() is None, "run ended early"
        past = client.inject(surface="ria", kind="lip", value=0.01, start_time=0.1)
        code, _out, err = finish(proc, lease, timeout=120)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
    assert code == 0, err[-3000:]
    assert ok.returncode == 0 and "accepted" in ok.stdout, ok.stdout + ok.stderr
    for req, resp in zip([*bad, {"start_time": 0.1}], [*refusals, past], strict=True):
        assert not resp.success and resp.message, (req, resp.message)
        assert math.isnan(resp.effective_time)
    assert "before the current time" in past.message
    bag = read_bag(bag_path)
    sc = load_scenario("normal").with_overrides(duration=5.0)
    assert_clean_lockstep(bag, sc.n_steps)
    truth = bag.arrays[FAULT_TRUTH.name]
    t, kind = truth.column("t"), truth.column("roa_kind")
    first = int(np.argmax(kind == 1))
    assert kind[first] == 1 and t[first] >= 3.0 - 1e-12 and t[first - 1] < 3.0
    assert np.all(kind[:first] == 0) and np.all(kind[first:] == 1)
    assert np.all(truth.column("ria_kind") == 0), "a refused request changed a surface"
    events = bag.raw["/gra/faults/events"].decode()
    assert [e.success for e in events].count(True) == 1
    assert [e.success for e in events].count(False) == len(bad) + 1
    assert all(e.message for e in events)


def test_killed_node_ends_the_run_naming_it_and_keeps_the_bag(tmp_path):
    bag_path = tmp_path / "kill.mcap"
    proc, domain, lease = start_run("normal", "ol", bag_path, "--speed", "1")
    client = FaultClient(domain)
    try:
        info = run_info(bag_path)
        while client.status().sim_time < 1.0:  # let the run get going
            assert proc.poll() is None, "run ended early"
        client.close()
        os.kill(info["pids"]["observer"], signal.SIGKILL)
        killed_at = time.monotonic()
        code, _out, err = finish(proc, lease, timeout=30)
        elapsed = time.monotonic() - killed_at
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
    assert code != 0
    assert elapsed < 5.0, f"bringup took {elapsed:.1f} s to notice"
    assert "observer" in err and "SIGKILL" in err, err[-2000:]
    bag = read_bag(bag_path)
    assert bag.counts["/gra/plant/sensors"] > 0


def test_realtime_mode_at_200hz_completes_and_reports_overruns(tmp_path):
    bag_path = tmp_path / "rt.mcap"
    start = time.monotonic()
    code, out, err = run_graph("normal", "ftc", bag_path, "--clock", "realtime")
    wall = time.monotonic() - start
    assert code == 0, err[-3000:]
    bag = read_bag(bag_path)
    n = load_scenario("normal").n_steps
    assert bag.counts["/gra/plant/sensors"] == n
    diag = final_diagnostics(bag)
    # The plant steps on its clock: every step is counted, held or not (the last deflection may
    # come after the last step on a loaded machine).
    assert int(diag["plant"]["step"]) == n, diag["plant"]
    # The count the plant reports is the number of steps it really held: replaying each recorded
    # step with the recorded deflection gives the recorded next state exactly, except there.
    # The last step's hold cannot be seen: the bag has no state after it.
    held = held_steps(bag, load_scenario("normal").dt)
    overruns = int(diag["plant"]["overruns"])
    assert len(held) <= overruns <= len(held) + 1, (overruns, held)
    assert len(held) < n, "every step held: the chain never delivered a deflection in time"
    assert "overruns" in out
    assert wall >= 10.0 * 0.95, f"a 10 s realtime run took only {wall:.1f} s"
    assert math.isfinite(float(diag["plant"]["compute_p99_ms"]))
    # The loop as the bench sees it: sensor-to-deflection latency, step-start jitter.
    plant = diag["plant"]
    for key in ("latency_p50_ms", "latency_p99_ms", "latency_max_ms", "jitter_p50_ms",
                "jitter_p99_ms", "jitter_max_ms"):
        assert 0 < float(plant[key]) < 1000.0, (key, plant[key])
    assert float(plant["latency_p50_ms"]) <= float(plant["latency_p99_ms"]) \
        <= float(plant["latency_max_ms"])
    assert int(plant["periods_skipped"]) >= 0


@pytest.fixture(scope="module")
def bag_runs(section5_bags):
    return {key: acc.bag_run(path) for key, path in section5_bags.items()}


def test_section5_claims_hold_in_the_recorded_bags(section5_bags, bag_runs):
    """The control issue's claims, judged from the graph's bags alone."""
    # The plant matrices travel in the bag: judge with those, not with today's code.
    blob = read_bag(section5_bags["normal", "ftc"]).attachments["plant_model.npz"].data
    with np.load(io.BytesIO(blob)) as data:
        model = StateSpaceModel.from_arrays({k: data[k] for k in data.files}, "bag attachment")
    r = bag_runs
    acc.check_normal_load_cut(r["normal", "ftc"], r["normal", "sof"], r["normal", "ol"])
    acc.check_within_limits(r["normal", "ftc"])
    for ctrl in ("ftc", "sof"):
        acc.check_back_to_trim(r["normal", ctrl], model)
    acc.check_not_higher(r["loe", "ftc"], r["loe", "sof"], "LOE")
    acc.check_lip(r["lip", "ftc"], r["lip", "sof"], model, load_scenario("lip").faults[0].value)
    acc.check_ofc_peak(r["ofc", "ftc"], r["ofc", "sof"])
    fault = load_scenario("midflight").faults[0]
    acc.check_midflight_estimate(r["midflight", "ftc"], fault.value, fault.start_time)
    acc.check_not_higher(r["midflight", "ftc"], r["midflight", "sof"], "mid-flight")


def test_ofc_oscillation_claim_from_the_bags(bag_runs):
    acc.check_ofc_oscillation(bag_runs["ofc", "ftc"], bag_runs["ofc", "sof"])



def test_diagnosis_recorded_with_its_labels_and_identifies_the_ofc(section5_bags):
    """``/gra/observer/diagnosis`` is in the bag with self-describing labels, and in the
    Section 5.4 run it names roa's solid OFC with its amplitude and frequency."""
    from gra_contract.topics import OBSERVER_DIAGNOSIS

    diag = read_bag(section5_bags["ofc", "ftc"]).arrays[OBSERVER_DIAGNOSIS.name]
    assert tuple(diag.fields) == OBSERVER_DIAGNOSIS.columns()
    fault = load_scenario("ofc").faults[0]
    assert diag.column("roa_kind")[-1] == 4
    assert abs(diag.column("roa_amplitude")[-1] - fault.amplitude) <= 0.1 * fault.amplitude
    assert abs(diag.column("roa_frequency")[-1] - fault.frequency) <= 0.05 * fault.frequency
    assert np.all(diag.column("ria_kind") == 0) and np.all(diag.column("re_kind") == 0)
