"""``gra-sil play``: recorded messages reach live subscribers unchanged, in order, on time.

1. A synthetic bag is played to a listener in this process: every row arrives, in recorded
   order, bit-equal; ``--rate`` paces the recorded time; ``--start`` skips the beginning.
2. A bag recorded by the real node graph is played to a fresh observer node (only the
   observer's inputs of the contract, and /clock): it computes the same estimates as recorded.

Each test runs on its own leased ROS domain with localhost discovery.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import ExitStack

import numpy as np
import pytest

from gra_analysis.play import Pacer, PlayError, PlayOptions, scan_bag, select_topics
from gra_analysis.runs import load_run
from gra_contract.scenario import load_scenario
from gra_contract.topics import consumed_by, published_by
from gra_design.bundle import write_models
from gra_plant.runtime import plant_models
from gra_ros.env import isolated_env
from test_analysis_metrics import write_bag

PLAYED = ("/gra/plant/sensors", "/gra/plant/loads")
STEPS = 200  # 1 s at 200 Hz


class Listener:
    """Subscribers in this process: a participant of the shared client kind on one domain."""

    def __init__(self, domain: int, topics, *, dummy_publishers=(), ready: bool = False):
        from std_msgs.msg import Float64MultiArray, String

        from gra_ros.client import ros_client
        from gra_ros.messages import DATA_QOS, LATCHED_QOS

        self._stack = ExitStack()
        self.client = self._stack.enter_context(ros_client(domain, "test_listener"))
        self.node = self.client.node
        self.rows: dict[str, list[tuple[float, np.ndarray]]] = {t: [] for t in topics}
        self.ready: list[str] = []
        self.subs = [
            self.node.create_subscription(Float64MultiArray, t, self._store(t), DATA_QOS)
            for t in topics
        ]
        self.pubs = [self.node.create_publisher(Float64MultiArray, t, DATA_QOS)
                     for t in dummy_publishers]
        if ready:
            self.node.create_subscription(String, "/gra/ready",
                                          lambda m: self.ready.append(m.data), LATCHED_QOS)

    def _store(self, topic):
        def cb(msg):
            self.rows[topic].append((time.monotonic(), np.array(msg.data, dtype=np.float64)))
        return cb

    def spin_until(self, done, timeout: float) -> bool:
        return self.client.spin_until(done, timeout)

    def close(self):
        self._stack.close()



@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path, arrays = write_bag(tmp_path_factory.mktemp("play") / "normal-ftc.mcap", "ftc",
                             scenario="normal", n=STEPS, diagnostics=False)
    return path, arrays


def _play(bag_path, domain, *args, timeout=120):
    return subprocess.Popen(
        [sys.executable, "-m", "gra_analysis.cli", "play", str(bag_path), "--domain", str(domain),
         "--quiet", *map(str, args)],
        env=isolated_env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _recorded(arrays, topic):
    return arrays[topic.removeprefix("/gra/")][1]


@pytest.mark.parametrize("rate", [0.0, 1.0])
def test_rows_arrive_complete_in_order_and_paced(bag, domain, rate):
    path, arrays = bag
    listener = Listener(domain, PLAYED)
    try:
        proc = _play(path, domain, "--rate", rate, "--topics", *PLAYED)
        ok = listener.spin_until(lambda: all(len(r) >= STEPS for r in listener.rows.values()),
                                 60.0)
        out, err = proc.communicate(timeout=60)
    finally:
        listener.close()
    assert proc.returncode == 0, err
    assert ok, {t: len(r) for t, r in listener.rows.items()}
    for topic in PLAYED:
        got = np.vstack([row for _, row in listener.rows[topic]])
        np.testing.assert_array_equal(got, _recorded(arrays, topic))  # same values, same order
    stamps = [t for t, _ in listener.rows[PLAYED[0]]]
    span = stamps[-1] - stamps[0]
    recorded_span = (STEPS - 1) / 200.0
    if rate == 0:
        assert span < recorded_span  # as fast as possible: well under the recorded 0.995 s
    else:
        assert abs(span - recorded_span) < 0.25 * recorded_span


def test_start_offset_skips_the_beginning(bag, domain):
    path, arrays = bag
    listener = Listener(domain, PLAYED[:1])
    try:
        proc = _play(path, domain, "--rate", 0, "--topics", "gra/plant/sensors", "--start", 0.5)
        listener.spin_until(lambda: len(listener.rows[PLAYED[0]]) >= STEPS // 2, 60.0)
        _, err = proc.communicate(timeout=60)
        listener.spin_until(lambda: False, 0.3)  # nothing more may come
    finally:
        listener.close()
    assert proc.returncode == 0, err
    k = [int(row[0]) for _, row in listener.rows[PLAYED[0]]]
    assert k == list(range(STEPS // 2, STEPS))


def test_truncated_bag_plays_what_was_recovered(bag, domain, tmp_path):
    path, _ = bag
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(0.5 * len(data))])
    recovered = load_run(cut, require=()).topic("plant/sensors").data
    assert 0 < len(recovered) < STEPS
    listener = Listener(domain, PLAYED[:1])
    try:
        proc = _play(cut, domain, "--rate", 0, "--topics", PLAYED[0])
        listener.spin_until(lambda: len(listener.rows[PLAYED[0]]) >= len(recovered), 60.0)
        _, err = proc.communicate(timeout=60)
    finally:
        listener.close()
    assert proc.returncode == 0, err
    got = np.vstack([row for _, row in listener.rows[PLAYED[0]]])
    np.testing.assert_array_equal(got, recovered)


def test_no_listener_fails_clearly_and_bad_arguments_are_refused(bag, domain):
    path, _ = bag
    proc = _play(path, domain, "--topics", "/clock", "--wait-timeout", 1.0)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "Traceback" not in err
    assert "no 1 subscriber(s) after 1 s on: /clock (0)" in err
    with pytest.raises(PlayError, match="not in the bag"):
        select_topics(scan_bag(path), ["/gra/nope"])
    with pytest.raises(PlayError, match="rate"):
        PlayOptions(bag=path, rate=-1.0)
    index = scan_bag(path)
    assert not index.truncated and index.counts["/gra/plant/sensors"] == STEPS
    pacer = Pacer(2.0)
    offsets = [pacer.offset(ns) for ns in (1_000_000_000, 1_500_000_000, 1_200_000_000,
                                            2_000_000_000)]
    assert offsets == [0.0, 0.25, 0.25, 0.5]  # running maximum: never back in time


def test_observer_rerun_on_a_recorded_bag_reproduces_its_estimates(tmp_path, domain):
    """Record a short graph run, play its sensors and commands to a fresh observer node."""
    bag_path = tmp_path / "normal-ftc.mcap"
    # Recorded on a domain of its own (the bringup leases one), not the one played on; the
    # bringup's own timeout stops its nodes if the graph does not start.
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    rec = subprocess.run(
        [sys.executable, "-m", "gra_sil", "run", "normal", "--controller", "ftc",
         "--duration", "0.5", "--bag", str(bag_path), "--quiet", "--timeout", "150"],
        capture_output=True, text=True, timeout=200, env=env,
    )
    assert rec.returncode == 0, rec.stderr[-2000:]
    recorded = load_run(bag_path)
    steps = len(recorded.topic("observer/faults"))
    assert steps == 100
    outputs = tuple(t.name for t in published_by("observer"))
    inputs = tuple(t.name for t in consumed_by("observer"))  # sensors, command, reference ...
    # Dummy (silent) publishers of the observer's inputs let it announce readiness as soon as
    # its outputs are matched to this listener, before anything is played.
    listener = Listener(domain, outputs, ready=True, dummy_publishers=inputs)
    # A node started by hand loads the run's models from a file, as the bringup writes it.
    scenario = load_scenario(recorded.scenario["source"])
    models = write_models(tmp_path / "models.npz", scenario, *plant_models(scenario))
    observer = None
    try:
        observer = subprocess.Popen(
            [sys.executable, "-m", "gra_observer.node", "--ros-args",
             "-p", f"scenario:={recorded.scenario['source']}", "-p", "rate:=200.0",
             "-p", "duration:=0.5", "-p", "record:=false", "-p", f"models:={models}"],
            env=isolated_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True,
        )
        assert listener.spin_until(lambda: "observer" in listener.ready, 120.0), "not ready"
        # No /clock: the nodes take the simulated time from the rows, not from use_sim_time.
        player = _play(bag_path, domain, "--rate", 0, "--topics", *inputs)
        done = listener.spin_until(
            lambda: all(len(listener.rows[t]) >= steps for t in outputs), 120.0)
        _, err = player.communicate(timeout=60)
        assert player.returncode == 0, err
        assert done, {t: len(r) for t, r in listener.rows.items()}
        assert observer.wait(timeout=60) == 0, observer.stdout.read()[-2000:]
    finally:
        listener.close()
        if observer is not None and observer.poll() is None:
            observer.kill()
    for topic in outputs:
        got = np.vstack([row for _, row in listener.rows[topic]])
        want = recorded.topic(topic.removeprefix("/gra/")).data
        assert got.shape == want.shape
        np.testing.assert_array_equal(got, want)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
