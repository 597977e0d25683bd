"""The relay for ``foxglove.websocket.v1``-only viewers (``python -m gra_foxglove.legacy``).

A foxglove-sdk server (the live view's :class:`~gra_foxglove.server.ViewerServer`) refuses
such a client; through the relay the protocol's own client library with its default
subprotocol (``@foxglove/ws-protocol`` 0.8.0 under node) connects and gets the data, and a
``foxglove.sdk.v1`` client passes through unchanged.
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gra_contract.cdr import RowCodec
from gra_contract.topics import LOADS
from gra_foxglove.legacy import CURRENT, LEGACY, rewrite_request, rewrite_response
from gra_foxglove.server import ViewerServer, run_channels

CLIENT = Path(__file__).parent / "foxglove_client" / "client.mjs"


def _request(*protocol_lines: str) -> bytes:
    lines = ["GET / HTTP/1.1", "Host: x", "Upgrade: websocket", "Connection: Upgrade",
             *protocol_lines, "Sec-WebSocket-Version: 13"]
    return ("\r\n".join(lines) + "\r\n\r\n").encode()


def test_only_an_old_only_offer_is_renamed_and_the_head_stays_well_formed():
    head, renamed = rewrite_request(_request(f"sec-websocket-protocol: {LEGACY}"))
    assert renamed and head == _request(f"Sec-WebSocket-Protocol: {CURRENT}")
    both = _request(f"Sec-WebSocket-Protocol: {LEGACY}, {CURRENT}")
    assert rewrite_request(both) == (both, False)
    other = _request("Sec-WebSocket-Protocol: chat")
    assert rewrite_request(other) == (other, False)
    split = _request(f"Sec-WebSocket-Protocol: {LEGACY}", "Sec-WebSocket-Protocol: x")
    assert rewrite_request(split) == (_request(f"Sec-WebSocket-Protocol: {CURRENT}"), True)
    answer = f"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: {CURRENT}\r\n\r\n"
    assert rewrite_response(answer.encode()) == (
        f"HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: {LEGACY}\r\n\r\n").encode()


def test_bad_arguments_are_one_line_and_status_2():
    for args in ([], ["8766"], ["x", "127.0.0.1:8765"], ["8766", "host:port"]):
        done = subprocess.run([sys.executable, "-m", "gra_foxglove.legacy", *args],
                              capture_output=True, text=True, timeout=30)
        assert done.returncode == 2, args
        assert len(done.stderr.strip().splitlines()) == 1
        assert done.stderr.startswith("gra_foxglove.legacy: error: ")


@pytest.mark.parametrize("subprotocol", ["default", CURRENT])
def test_the_protocol_library_connects_through_the_relay(subprotocol):
    node = shutil.which("node")
    if node is None or not (CLIENT.parent / "node_modules" / "@foxglove").is_dir():
        pytest.fail("node and tests/foxglove_client/node_modules are needed: run `make setup`")
    server = ViewerServer(run_channels(), "127.0.0.1", 0)
    relay = subprocess.Popen([sys.executable, "-m", "gra_foxglove.legacy", "127.0.0.1:0",
                              f"127.0.0.1:{server.port}"], stdout=subprocess.PIPE, text=True)
    try:
        url = relay.stdout.readline().split()[1]
        client = subprocess.Popen([node, str(CLIENT), url, LOADS.name, "100", subprotocol,
                                   "20"], stdout=subprocess.PIPE, text=True)
        codec = RowCodec(LOADS.columns())
        rows = [codec.encode([k, k * 0.005, 1e5 * k, -k]) for k in range(400)]
        stop = threading.Event()

        def feed() -> None:  # until the client has subscribed and taken its 100
            while not stop.is_set():
                for k, row in enumerate(rows):
                    server.log(LOADS.name, row, k * 5_000_000)
                    time.sleep(0.001)

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        events = [json.loads(line) for line in client.communicate(timeout=60)[0].splitlines()]
        stop.set()
        feeder.join(timeout=10)
    finally:
        relay.terminate()
        relay.wait(timeout=10)
        server.stop()
    done = events[-1]
    assert done["event"] == "done" and done["why"] == "count", events[-3:]
    assert done["protocol"] == (LEGACY if subprotocol == "default" else CURRENT)
    assert any(e["event"] == "serverInfo" for e in events)
    advertised = {c["topic"] for e in events if e["event"] == "advertise" for c in e["channels"]}
    assert LOADS.name in advertised
    got = [base64.b64decode(e["data"]) for e in events if e["event"] == "message"]
    assert len(got) == 100 and all(payload in rows for payload in got)
