"""The live view: ``gra-sil run --foxglove`` and ``gra-sil play --foxglove`` with real clients.

Two clients speak to the server: the protocol's own client library, ``@foxglove/ws-protocol``
0.8.0 under node (``tests/foxglove_client``, installed by ``make setup``), and a ``websockets``
client (``tests/foxglove_ws.py``) for what that library cannot send: garbage, unknown ids,
floods, and a viewer that never reads.  One graph run serves every graph test here.
"""

from __future__ import annotations

import asyncio
import base64
import json
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed

from foxglove_ws import collect, handle_text, open_client, subscribe
from gra_bag import read_bag
from gra_contract.cdr import RowCodec, parse_header
from gra_contract.topics import LOADS, PUBLISHER
from gra_foxglove.server import (
    REFERENCE_LOADS,
    RUN_TYPES,
    ViewerError,
    bag_channels,
    check_listen,
    parse_address,
)
from graphrun import GRA_SIL, child_env, finish, start_run

CLIENT_DIR = Path(__file__).parent / "foxglove_client"
NODE = shutil.which("node")
DURATION_S = 5.0  # at --speed 1: the clients have the run for 5 s of wall time
WANTED = 150


def _rows(payloads: list[bytes]) -> np.ndarray:
    codec = RowCodec(parse_header(payloads[0]).fields)
    return np.array([codec.decode(p) for p in payloads])


def _npm_client(url: str, topic: str, count: int, subprotocol: str,
                timeout_s: float) -> asyncio.subprocess.Process:
    if NODE is None or not (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.fail("the npm client is not installed: run `make setup` (npm ci in "
                    f"{CLIENT_DIR})")
    return asyncio.create_subprocess_exec(
        NODE, str(CLIENT_DIR / "client.mjs"), url, topic, str(count), subprotocol,
        str(timeout_s), stdout=subprocess.PIPE)


async def _abuse(url: str) -> dict:
    """Malformed and hostile client traffic, with a well-behaved client alongside."""
    ws, got = await open_client(url)
    ids = {topic: c["id"] for topic, c in got.channels.items()}
    await ws.send("{not json")
    await ws.send(b"\x07garbage binary frame")
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1,
                                                                    "channelId": 987654}]}))
    await ws.send(json.dumps({"op": "no-such-op"}))
    await ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [424242]}))
    await collect(ws, got, lambda g: len(g.statuses) >= 3, 5.0)
    answered = list(got.statuses)
    # A flood: thousands of subscribe requests, most repeating ids, without reading the
    # answers: the server may drop this client (its queue is bounded), never the run.
    try:
        for i in range(3000):
            await subscribe(ws, [(100 + i % 50, ids[LOADS.name])])
        await collect(ws, got, lambda g: False, 1.0)
        await ws.close()
    except ConnectionClosed:
        pass
    return {"statuses": answered, "flood_statuses": got.statuses[len(answered):]}


async def _slow_viewer(url: str) -> None:
    """Subscribes to every channel and never reads: the server must drop for it."""
    ws, got = await open_client(url)
    await subscribe(ws, [(i, c["id"]) for i, c in enumerate(got.channels.values())])
    await asyncio.sleep(DURATION_S + 2)
    await ws.close()


async def _clients(url: str) -> dict:
    npm = await _npm_client(url, LOADS.name, WANTED, "foxglove.sdk.v1", 30)
    legacy = await _npm_client(url, LOADS.name, 1, "default", 10)
    ws, got = await open_client(url)
    await subscribe(ws, [(7, got.channels[LOADS.name]["id"]),
                         (8, got.channels[REFERENCE_LOADS]["id"])])
    tasks = [asyncio.create_task(c) for c in (_abuse(url), _slow_viewer(url))]
    await collect(ws, got, lambda g: len(g.messages.get(7, ())) >= WANTED, 30)
    npm_out = (await npm.communicate())[0].decode()
    legacy_out = (await legacy.communicate())[0].decode()
    abuse, _ = await asyncio.gather(*tasks)
    await ws.close()
    return {"python": got, "npm": [json.loads(x) for x in npm_out.splitlines()],
            "legacy": [json.loads(x) for x in legacy_out.splitlines()], **abuse}


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """One paced graph run with ``--foxglove 0``, every client connected while it runs."""
    folder = tmp_path_factory.mktemp("foxglove")
    bag, reference = folder / "normal-ftc.mcap", folder / "reference.mcap"
    _synthetic_bag(reference, steps=int(round(DURATION_S * 200)), scale=-1.0)
    proc, _, lease = start_run("normal", "ftc", bag, "--duration", str(DURATION_S), "--speed",
                               "1", "--foxglove", "127.0.0.1:0", "--foxglove-reference",
                               str(reference))
    info = bag.with_suffix(".logs") / "foxglove.json"
    deadline = time.monotonic() + 60
    while not info.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    if not info.exists():
        code, out, err = finish(proc, lease, timeout=60)
        pytest.fail(f"the bridge never listened (run exit {code}): {err[-2000:]}")
    url = json.loads(info.read_text())["url"]
    seen = asyncio.run(_clients(url))
    code, out, err = finish(proc, lease, timeout=120)
    return {"bag": bag, "reference": reference, "code": code, "err": err, "url": url, **seen}


@pytest.mark.graph
def test_the_run_is_undisturbed_and_its_bag_complete(live):
    assert live["code"] == 0, live["err"][-3000:]
    data = read_bag(live["bag"])
    n_steps = int(round(DURATION_S * 200))
    for topic in PUBLISHER:
        ks = data.arrays[topic.name].column("k")
        assert np.array_equal(ks, np.arange(n_steps)), topic.name
    assert "warning: the Foxglove bridge" not in live["err"]


@pytest.mark.graph
def test_server_info_and_every_recorded_channel_as_in_the_bag(live):
    got = live["python"]
    assert got.server_info["name"] == "gra-sil"
    assert set(got.channels) == set(RUN_TYPES) | {REFERENCE_LOADS}
    recorded = {spec.topic: spec for spec in bag_channels(live["bag"])[0]}
    for topic, channel in got.channels.items():
        assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg")
        if topic in recorded:  # a topic without messages (no fault requests) has no channel
            assert channel["schemaName"] == recorded[topic].schema_name, topic
            assert channel["schema"] == recorded[topic].schema_text, topic
    npm_channels = [c for e in live["npm"] if e["event"] == "advertise" for c in e["channels"]]
    assert {c["topic"] for c in npm_channels} == set(RUN_TYPES) | {REFERENCE_LOADS}
    assert any(e["event"] == "serverInfo" for e in live["npm"])


@pytest.mark.graph
@pytest.mark.parametrize("client", ["npm", "python"])
def test_subscribed_rows_equal_the_bags_rows_for_the_same_steps(live, client):
    if client == "npm":
        events = [e for e in live["npm"] if e["event"] == "message"]
        payloads = [base64.b64decode(e["data"]) for e in events]
        log_ns = [int(e["logTime"]) for e in events]
    else:
        log_ns, payloads = zip(*live["python"].messages[7], strict=True)
    assert len(payloads) >= 100, f"the {client} client got {len(payloads)} loads rows"
    rows = _rows(list(payloads))
    bag = read_bag(live["bag"]).arrays[LOADS.name]
    steps = rows[:, 0].astype(int)
    assert np.array_equal(rows, bag.data[steps])  # bit for bit: the same CDR bytes
    assert np.array_equal(np.asarray(log_ns), bag.log_time_ns[steps])


@pytest.mark.graph
def test_the_reference_rows_come_with_the_runs_rows_of_the_same_step(live):
    run_rows = live["python"].messages[7]
    ref = live["python"].messages[8]
    assert len(ref) >= 100, f"{len(ref)} reference rows ({len(run_rows)} of the run's)"
    ref_rows = _rows([p for _, p in ref])
    expected = read_bag(live["reference"]).arrays[LOADS.name].data
    steps = ref_rows[:, 0].astype(int)
    assert np.array_equal(ref_rows, expected[steps])
    run_time = {int(_rows([p])[0, 0]): ns for ns, p in run_rows}
    assert all(run_time.get(k, ns) == ns for k, (ns, _) in zip(steps, ref, strict=True))


@pytest.mark.graph
def test_malformed_messages_are_answered_and_the_legacy_subprotocol_refused(live):
    messages = " | ".join(s["message"] for s in live["statuses"])
    assert "Invalid message" in messages
    assert "987654" in messages  # the unknown channel id is named
    legacy = live["legacy"][-1]
    assert (legacy["event"], legacy["status"], legacy["subprotocol"]) == (
        "failed", 400, "foxglove.websocket.v1")


def test_address_parsing_and_bad_values():
    assert parse_address("8765") == ("127.0.0.1", 8765)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address("[::1]:0") == ("::1", 0)
    for bad, named in (("x", "'x'"), ("70000", "70000"), ("a b:1", "'a b'"), (":", "':'"),
                       ("1.2.3.4:-1", "-1")):
        with pytest.raises(ViewerError, match="--foxglove") as err:
            parse_address(bad)
        assert named in str(err.value)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        with pytest.raises(ViewerError, match="cannot listen there"):
            check_listen("127.0.0.1", taken.getsockname()[1])


def test_run_refuses_a_bad_address_in_one_line_before_starting(tmp_path):
    bag = tmp_path / "x.mcap"
    done = subprocess.run([*GRA_SIL, "run", "normal", "--bag", str(bag), "--foxglove",
                           "localhost:http"], env=child_env(), capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "gra-sil run: error: --foxglove: the port must be an integer in [0, 65535] "
        "([HOST:]PORT, e.g. 8765 or 0.0.0.0:8765), got 'localhost:http'"]
    assert not bag.exists() and not bag.with_suffix(".logs").exists()


def _synthetic_bag(path: Path, steps: int = 400, scale: float = 1.0) -> np.ndarray:
    """A bag of one contract topic and ``/clock`` (no graph needed), its rows."""
    from gra_bag import FLOAT64_MULTIARRAY, BagWriter

    codec = RowCodec(LOADS.columns())
    rows = np.column_stack([np.arange(steps), np.arange(steps) * 0.005,
                            scale * np.sin(np.arange(steps) / 7.0) * 5e5,
                            np.cos(np.arange(steps))])
    writer = BagWriter(path)
    for row in rows:
        ns = int(round(row[1] * 1e9))
        writer.write(LOADS.name, FLOAT64_MULTIARRAY, codec.encode(row), ns)
        clock = b"\x00\x01\x00\x00" + int(ns // 10**9).to_bytes(4, "little") \
            + int(ns % 10**9).to_bytes(4, "little")
        writer.write("/clock", "rosgraph_msgs/msg/Clock", clock, ns)
    writer.close()
    return rows


async def _watch_play(proc: asyncio.subprocess.Process) -> tuple[str, dict, float]:
    line = (await asyncio.wait_for(proc.stdout.readline(), 30)).decode()
    url = line.split(" on ", 1)[1].split()[0]
    ws, got = await open_client(url)
    await subscribe(ws, [(1, got.channels[LOADS.name]["id"]), (2, got.channels["/clock"]["id"]),
                         (3, got.channels[REFERENCE_LOADS]["id"])])
    start = time.monotonic()
    while min(len(got.messages.get(i, ())) for i in (1, 2, 3)) < 400:
        handle_text(got, await asyncio.wait_for(ws.recv(), 10))
    span = time.monotonic() - start
    await ws.close()
    return line, got, span


def test_play_serves_the_bag_from_the_file_at_the_rate(tmp_path):
    bag, reference = tmp_path / "synthetic.mcap", tmp_path / "reference.mcap"
    rows = _synthetic_bag(bag)
    ref_rows = _synthetic_bag(reference, scale=2.0)

    async def main():
        proc = await asyncio.create_subprocess_exec(
            *GRA_SIL, "play", str(bag), "--foxglove", "127.0.0.1:0", "--rate", "2",
            "--foxglove-reference", str(reference),
            env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        seen = await _watch_play(proc)
        out, err = await proc.communicate()
        return (*seen, proc.returncode, out.decode(), err.decode())

    line, got, span, code, out, err = asyncio.run(main())
    assert code == 0, err
    assert "waiting for 1 viewer(s)" in line
    assert set(got.channels) == {LOADS.name, "/clock", REFERENCE_LOADS}
    assert np.array_equal(_rows([p for _, p in got.messages[1]]), rows)
    assert np.array_equal(_rows([p for _, p in got.messages[3]]), ref_rows)
    assert [ns for ns, _ in got.messages[3]] == [ns for ns, _ in got.messages[1]]
    assert [ns for ns, _ in got.messages[1]] == [int(round(t * 1e9)) for t in rows[:, 1]]
    assert len(got.messages.get(2, ())) == 400
    recorded = rows[-1, 1] - rows[0, 1]  # 1.995 s of recorded time at --rate 2: about 1 s
    assert recorded / 2 * 0.8 < span < recorded / 2 * 3, span
    assert "played 800 messages of 2 topics" in out and "ws://127.0.0.1:" in out


def test_play_foxglove_refuses_a_domain_and_a_taken_port(tmp_path):
    bag = tmp_path / "synthetic.mcap"
    _synthetic_bag(bag, steps=10)
    done = subprocess.run([*GRA_SIL, "play", str(bag), "--foxglove", "0", "--domain", "150"],
                          env=child_env(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--domain: play --foxglove serves the bag without DDS" \
        in done.stderr
    done = subprocess.run([*GRA_SIL, "play", str(bag), "--foxglove", "0",
                           "--foxglove-reference", str(tmp_path / "missing.mcap")],
                          env=child_env(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stderr.startswith(
        "gra-sil play: error: --foxglove-reference: ") and "missing.mcap" in done.stderr
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = subprocess.run([*GRA_SIL, "play", str(bag), "--foxglove", str(port)],
                              env=child_env(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith(
        f"gra-sil play: error: --foxglove 127.0.0.1:{port}: cannot listen there")


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
