"""A Foxglove WebSocket client for the tests, on the ``websockets`` library.

It speaks the protocol as a viewer does (the spec of ``foxglove/ws-protocol``, subprotocol
``foxglove.sdk.v1``): it reads the server info and the channel advertisements, subscribes by
channel id, and takes the binary message-data frames (opcode 1: subscription id u32, log time
u64, payload), all little-endian.  It can also send anything at all, for the malformed-input
tests.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time
from dataclasses import dataclass, field

from websockets.asyncio.client import ClientConnection, connect

SUBPROTOCOL = "foxglove.sdk.v1"
_FRAME = struct.Struct("<BIQ")  # opcode, subscription id, log time (ns)


@dataclass
class Received:
    """What a client saw: the server info, the advertised channels, the data and statuses."""

    server_info: dict = field(default_factory=dict)
    channels: dict[str, dict] = field(default_factory=dict)
    #: subscription id -> [(log_ns, payload), ...]
    messages: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)
    statuses: list[dict] = field(default_factory=list)


async def open_client(url: str, subprotocol: str = SUBPROTOCOL) -> tuple[ClientConnection,
                                                                        Received]:
    """Connect and read until every channel of the first advertisement is known."""
    ws = await connect(url, subprotocols=[subprotocol], open_timeout=10, max_size=None)
    got = Received()
    while not got.channels:
        handle_text(got, await asyncio.wait_for(ws.recv(), 10))
    return ws, got


def handle_text(got: Received, frame: str | bytes) -> None:
    """Record one frame: a JSON message by its ``op``, a binary message-data frame by its
    subscription."""
    if isinstance(frame, bytes):
        op, sub, log_ns = _FRAME.unpack_from(frame)
        if op == 1:
            got.messages.setdefault(sub, []).append((log_ns, frame[_FRAME.size:]))
        return
    msg = json.loads(frame)
    if msg.get("op") == "serverInfo":
        got.server_info = msg
    elif msg.get("op") == "advertise":
        got.channels.update({c["topic"]: c for c in msg["channels"]})
    elif msg.get("op") == "status":
        got.statuses.append(msg)


async def subscribe(ws: ClientConnection, pairs: list[tuple[int, int]]) -> None:
    """``subscribe`` (subscription id, channel id) pairs."""
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": sub, "channelId": cid} for sub, cid in pairs]}))


async def collect(ws: ClientConnection, got: Received, until, timeout: float) -> None:
    """Take frames until ``until(got)`` or ``timeout`` s, or the server closes."""
    deadline = time.monotonic() + timeout
    while not until(got) and (left := deadline - time.monotonic()) > 0:
        try:
            handle_text(got, await asyncio.wait_for(ws.recv(), left))
        except TimeoutError:
            return
        except Exception:  # noqa: BLE001 - the server went away: what came is what counts
            return
