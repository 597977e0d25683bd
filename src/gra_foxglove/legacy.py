"""A relay for viewers that offer only ``foxglove.websocket.v1`` (Lichtblick up to 1.21,
Foxglove Studio 1.x, ``@foxglove/ws-protocol``'s default) in front of a foxglove-sdk server,
which accepts only ``foxglove.sdk.v1`` (and ``.v1.1``).

``foxglove.sdk.v1`` is ``foxglove.websocket.v1`` under a new name: the same JSON and binary
messages (Foxglove's own statement, quoted in Lichtblick's pull request #819).  The relay
therefore changes nothing but the name: in a client's opening handshake it replaces the
offered subprotocols by ``foxglove.sdk.v1`` when they include the old name, and in the server's
answer it puts the old name back; after the handshake it copies the bytes both ways as they
come, not looking into the WebSocket frames.  A client that offers ``foxglove.sdk.v1`` itself
passes through unchanged.  It is no WebSocket server of its own: the SDK still answers every
message.

Flow control: each direction writes what it read before it reads more (``drain``), so a slow
viewer stops the relay reading from the server, whose per-client queue then drops the oldest
data messages; nothing queues here without bound.

Usage: ``python -m gra_foxglove.legacy [HOST:]PORT [HOST:]PORT`` (listen, then the server),
e.g. ``python -m gra_foxglove.legacy 8766 127.0.0.1:8765``; Ctrl-C stops it.
"""

from __future__ import annotations

import asyncio
import re
import sys
from collections.abc import Sequence

from gra_foxglove.server import ViewerError, parse_address

LEGACY = "foxglove.websocket.v1"
CURRENT = "foxglove.sdk.v1"
#: The largest HTTP head accepted (a browser's is well under 8 KiB).
MAX_HEAD = 64 * 1024
_CHUNK = 256 * 1024
_PROTOCOL = re.compile(rb"^sec-websocket-protocol:[ \t]*([^\r\n]*)", re.IGNORECASE | re.M)


def rewrite_request(head: bytes) -> tuple[bytes, bool]:
    """The client's handshake with ``foxglove.sdk.v1`` offered instead of the old name, and
    whether it offered only the old one (the answer must then be renamed back)."""
    offered = [p.strip() for m in _PROTOCOL.finditer(head)
               for p in m.group(1).decode("latin-1").split(",")]
    if CURRENT in offered or LEGACY not in offered:
        return head, False
    head = _PROTOCOL.sub(b"Sec-WebSocket-Protocol: " + CURRENT.encode(), head, count=1)
    return _drop_repeats(head), True


def _drop_repeats(head: bytes) -> bytes:
    """Keep only the first ``Sec-WebSocket-Protocol`` line (a client may send several)."""
    lines, seen = [], False
    for line in head.split(b"\r\n"):
        if _PROTOCOL.match(line):
            if seen:
                continue
            seen = True
        lines.append(line)
    return b"\r\n".join(lines)


def rewrite_response(head: bytes) -> bytes:
    """The server's answer with the chosen subprotocol renamed to the old one."""
    return _PROTOCOL.sub(b"Sec-WebSocket-Protocol: " + LEGACY.encode(), head, count=1)


async def _copy(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    try:
        while chunk := await reader.read(_CHUNK):
            writer.write(chunk)
            await writer.drain()
    except (ConnectionError, asyncio.IncompleteReadError):
        pass
    finally:
        writer.close()


async def _head(reader: asyncio.StreamReader) -> bytes:
    try:
        return await reader.readuntil(b"\r\n\r\n")
    except asyncio.LimitOverrunError:
        raise ConnectionError("HTTP head too long") from None


class Relay:
    """Listen on ``listen`` and relay every connection to the server at ``upstream``."""

    def __init__(self, listen: tuple[str, int], upstream: tuple[str, int]) -> None:
        self.listen = listen
        self.upstream = upstream
        self.server: asyncio.base_events.Server | None = None
        #: Connections relayed, and of them the ones renamed from the old subprotocol.
        self.connections = 0
        self.renamed = 0

    async def start(self) -> int:
        """Start listening; the port (the one the system chose, for port 0)."""
        try:
            self.server = await asyncio.start_server(self._serve, *self.listen, limit=MAX_HEAD)
        except OSError as exc:
            raise ViewerError(f"{self.listen[0]}:{self.listen[1]}: cannot listen there: "
                              f"{exc.strerror or exc}") from None
        return self.server.sockets[0].getsockname()[1]

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        up_writer = None
        try:
            head, renamed = rewrite_request(await _head(reader))
            up_reader, up_writer = await asyncio.open_connection(*self.upstream, limit=MAX_HEAD)
            up_writer.write(head)
            await up_writer.drain()
            answer = await _head(up_reader)
            writer.write(rewrite_response(answer) if renamed else answer)
            await writer.drain()
            self.connections += 1
            self.renamed += renamed
            await asyncio.gather(_copy(reader, up_writer), _copy(up_reader, writer))
        except (ConnectionError, OSError, asyncio.IncompleteReadError):
            writer.close()
            if up_writer is not None:
                up_writer.close()


async def _main(listen: tuple[str, int], upstream: tuple[str, int]) -> None:
    relay = Relay(listen, upstream)
    port = await relay.start()
    print(f"gra_foxglove.legacy: ws://{listen[0]}:{port} -> ws://{upstream[0]}:{upstream[1]} "
          f"({LEGACY} clients renamed to {CURRENT})", flush=True)
    async with relay.server:
        await relay.server.serve_forever()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gra_foxglove.legacy LISTEN UPSTREAM``; exit status 2 on a bad argument."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        if len(args) != 2:
            raise ViewerError("usage: python -m gra_foxglove.legacy [HOST:]PORT [HOST:]PORT "
                              "(where to listen, then the foxglove-sdk server)")
        listen = parse_address(args[0], "listen address")
        upstream = parse_address(args[1], "server address")
        asyncio.run(_main(listen, upstream))
    except ViewerError as exc:
        print(f"gra_foxglove.legacy: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
