"""The Foxglove WebSocket server of a run or a bag, on foxglove-sdk; no rclpy.

What a viewer gets is what the bag holds: one channel per recorded topic, message encoding
``cdr`` with the payload bytes exactly as published (or as recorded), schema encoding
``ros2msg`` with the same full definition text the recorder writes into the bag's schema
records (:func:`gra_bag.message_definition`), and the same log time (simulated time).  A
layout made for the live view therefore also works on the ``.mcap`` file, and back.

Slow viewers: the SDK keeps, per client, a queue of at most ``message_backlog_size`` outgoing
messages and drops the oldest data message when it is full (:data:`BACKLOG`), so nothing here
waits on a viewer and nothing grows without bound.

``--foxglove [HOST:]PORT`` is parsed by :func:`parse_address` (a port alone binds
:data:`DEFAULT_HOST`, the loopback interface: the bench is not served to the network unless a
host is named) and checked by :func:`check_listen` before anything starts.
"""

from __future__ import annotations

import ipaddress
import re
import socket
import threading
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from gra_bag.errors import BagError
from gra_bag.mcap_format import FLOAT64_MULTIARRAY, MESSAGE_ENCODING
from gra_bag.msgdefs import message_definition
from gra_contract.cdr import CdrError, RowCodec, parse_header
from gra_contract.topics import (
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    FAULT_EVENTS_TOPIC,
    LOADS,
    NAMESPACE,
    PUBLISHER,
)

#: The interface a bare ``--foxglove PORT`` binds: this machine only.
DEFAULT_HOST = "127.0.0.1"
#: Outgoing messages the SDK queues per client before it drops the oldest (its default).
BACKLOG = 1024
#: Schema encoding of every channel, as in the bags.
SCHEMA_ENCODING = "ros2msg"
#: The subprotocols foxglove-sdk 0.30 accepts (see the README: which viewers speak which).
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.sdk.v1.1")

#: Message type of every topic a run records (the recorder's subscriptions), so of every
#: channel the live server advertises.
RUN_TYPES: Mapping[str, str] = {
    **{topic.name: FLOAT64_MULTIARRAY for topic in PUBLISHER},
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
    DIAGNOSTICS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
    FAULT_EVENTS_TOPIC: "gra_interfaces/msg/FaultEvent",
}

#: The loads of a reference run (``--foxglove-reference BAG``, typically the open loop),
#: served row for row with the run's own ``/gra/plant/loads``: same step, same log time.
REFERENCE_LOADS = f"{NAMESPACE}/reference/plant/loads"

_HOST_NAME = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,252})$")


class ViewerError(ValueError):
    """A bad ``--foxglove`` value, an address the server cannot listen on, an unusable bag."""


@dataclass(frozen=True)
class ChannelSpec:
    """One channel: topic, message encoding and the schema that describes its payloads."""

    topic: str
    schema_name: str
    schema_text: str
    encoding: str = MESSAGE_ENCODING
    schema_encoding: str = SCHEMA_ENCODING


def parse_address(text: str, flag: str = "--foxglove") -> tuple[str, int]:
    """``[HOST:]PORT`` -> ``(host, port)``; IPv6 hosts in brackets, ``[::1]:8765``.

    A port alone binds :data:`DEFAULT_HOST`; port 0 lets the system choose a free one.

    Raises
    ------
    ViewerError
        Naming ``flag`` and the value, if the port is not an integer in [0, 65535] or the host
        is neither an IP address nor a host name.
    """
    raw = str(text).strip()
    host, sep, port_text = raw.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, raw
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not port_text.isdigit() or int(port_text) > 65535:
        raise ViewerError(f"{flag}: the port must be an integer in [0, 65535] ([HOST:]PORT, e.g. "
                          f"8765 or 0.0.0.0:8765), got {text!r}")
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if not _HOST_NAME.match(host):
            raise ViewerError(f"{flag}: {host!r} of {text!r} is not an IP address or host "
                              "name ([HOST:]PORT)") from None
    return host, int(port_text)


def check_listen(host: str, port: int, flag: str = "--foxglove") -> None:
    """Refuse an address the server could not listen on (port taken, host not local).

    Raises
    ------
    ViewerError
        Naming ``flag``, the address and the system's reason.
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise ViewerError(f"{flag} {host}:{port}: unknown host ({exc.strerror})") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(addr)
        except OSError as exc:
            raise ViewerError(f"{flag} {host}:{port}: cannot listen there: "
                              f"{exc.strerror or exc}") from None


def run_channels() -> tuple[ChannelSpec, ...]:
    """The channels of a live run: every topic the recorder records, with its bag schema."""
    return tuple(ChannelSpec(topic, msgtype, message_definition(msgtype))
                 for topic, msgtype in RUN_TYPES.items())


def bag_channels(path: str | Path) -> tuple[tuple[ChannelSpec, ...], dict[str, str]]:
    """The CDR channels of a bag with its own recorded schemas, and the other topics with
    their encoding (they cannot be served as ROS 2 messages).

    The summary section has every schema and channel; a bag cut short has none, and is then
    read once from the start (schema and channel records come before their messages).

    Raises
    ------
    ViewerError
        If the file is missing or not MCAP.
    """
    try:
        schemas, channels = _summary_records(Path(path))
    except BagError as exc:
        raise ViewerError(str(exc)) from None
    specs, other = [], {}
    for topic, encoding, schema_id in channels:
        name, schema_encoding, text = schemas.get(schema_id, ("", "", ""))
        if encoding != MESSAGE_ENCODING or schema_encoding != SCHEMA_ENCODING:
            other[topic] = encoding or "no encoding"
        elif all(s.topic != topic for s in specs):
            specs.append(ChannelSpec(topic, name, text))
    return tuple(specs), other


def _summary_records(path: Path) -> tuple[dict[int, tuple[str, str, str]],
                                         list[tuple[str, str, int]]]:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    from gra_bag.scanner import McapScanner, check_bag_file

    check_bag_file(path)
    try:
        with path.open("rb") as fh:
            summary = make_reader(fh).get_summary()
    except (McapError, ValueError, OSError, EOFError):
        summary = None
    if summary is not None and summary.channels:
        schemas = {i: (s.name, s.encoding, bytes(s.data).decode("utf-8", "replace"))
                   for i, s in summary.schemas.items()}
        return schemas, [(c.topic, c.message_encoding, c.schema_id)
                         for c in summary.channels.values()]
    scanner = McapScanner(path)
    for _ in scanner.batches():
        pass
    return scanner.schemas, list(scanner.channels.values())


class ReferenceLoads:
    """The ``/gra/plant/loads`` rows of a reference bag, to be served beside a run's.

    Parameters
    ----------
    path : str or Path
        A gra-sil bag (the same scenario's open-loop run, for the paper's "against OL").

    Raises
    ------
    ViewerError
        Naming ``--foxglove-reference`` and the file, if it cannot be read or has no loads.
    """

    def __init__(self, path: str | Path) -> None:
        from gra_bag import iter_messages

        self.path = Path(path)
        self.rows: dict[int, bytes] = {}
        try:
            for _, _, payload in iter_messages(self.path, (LOADS.name,)):
                self.rows[self._step(payload)] = payload
        except (BagError, CdrError) as exc:
            raise ViewerError(f"--foxglove-reference: {exc}") from None
        if not self.rows:
            raise ViewerError(f"--foxglove-reference: {self.path} has no {LOADS.name} rows")
        self._codec: RowCodec | None = None

    @staticmethod
    def _step(payload: bytes) -> int:
        return int(RowCodec(parse_header(payload).fields).decode(payload)[0])

    def spec(self) -> ChannelSpec:
        """Its channel: the loads' schema under :data:`REFERENCE_LOADS`."""
        return ChannelSpec(REFERENCE_LOADS, FLOAT64_MULTIARRAY,
                           message_definition(FLOAT64_MULTIARRAY))

    def companion(self, payload: bytes) -> bytes | None:
        """The reference row of the step of the run's loads row ``payload`` (None: none)."""
        try:
            if self._codec is None:
                self._codec = RowCodec(parse_header(payload).fields)
            step = int(self._codec.decode(payload)[0])
        except CdrError:
            return None
        return self.rows.get(step)


class ViewerServer:
    """A foxglove-sdk WebSocket server with one channel per :class:`ChannelSpec`.

    Parameters
    ----------
    specs : iterable of ChannelSpec
    host, port : str, int
        Where to listen (port 0: a free one, see :attr:`port`).
    name : str
        The server name a viewer shows.
    backlog : int
        Outgoing messages queued per client before the oldest is dropped.
    reference : ReferenceLoads, optional
        Served on :data:`REFERENCE_LOADS`, each row with the run's loads row of its step.

    Raises
    ------
    ViewerError
        If the server cannot listen on ``host:port``.
    """

    def __init__(self, specs: Iterable[ChannelSpec], host: str = DEFAULT_HOST, port: int = 8765,
                 name: str = "gra-sil", backlog: int = BACKLOG,
                 reference: ReferenceLoads | None = None) -> None:
        import foxglove

        self.reference = reference
        if reference is not None:
            specs = (*specs, reference.spec())
        self.context = foxglove.Context()
        self.channels = {
            spec.topic: foxglove.Channel(
                spec.topic, message_encoding=spec.encoding, context=self.context,
                schema=foxglove.Schema(name=spec.schema_name, encoding=spec.schema_encoding,
                                       data=spec.schema_text.encode("utf-8")))
            for spec in specs
        }
        self._lock = threading.Lock()
        self._subscribers: dict[str, int] = {}
        #: Subscribe requests seen since the start (a viewer that came and went counts too).
        self.subscribes = 0
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, context=self.context,
                server_listener=_Listener(self), message_backlog_size=backlog)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error type
            raise ViewerError(f"--foxglove {host}:{port}: cannot listen there: {exc}") from None
        self.host = host
        self.port = self.server.port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def wanted(self) -> set[str]:
        """The topics whose messages a connected viewer wants (the run's loads too when only
        the reference is subscribed to: it is served with them)."""
        with self._lock:
            wanted = {topic for topic, n in self._subscribers.items() if n > 0}
        if REFERENCE_LOADS in wanted:
            wanted = (wanted - {REFERENCE_LOADS}) | {LOADS.name}
        return wanted

    def log(self, topic: str, payload: bytes, log_ns: int) -> None:
        """Send one payload, as it is, to the viewers subscribed to ``topic`` (with the loads,
        the reference row of the same step)."""
        self.channels[topic].log(payload, log_time=log_ns)
        if self.reference is not None and topic == LOADS.name:
            row = self.reference.companion(payload)
            if row is not None:
                self.channels[REFERENCE_LOADS].log(row, log_time=log_ns)

    def stop(self) -> None:
        """Close every connection and stop listening."""
        self.server.stop()

    def _count(self, topic: str, change: int) -> None:
        with self._lock:
            self._subscribers[topic] = max(0, self._subscribers.get(topic, 0) + change)
            if change > 0:
                self.subscribes += 1


class _Listener:
    """Counts subscribers per channel (called on the SDK's threads)."""

    def __init__(self, owner: ViewerServer) -> None:
        self._owner = owner

    def on_subscribe(self, client: object, channel: object) -> None:
        self._owner._count(channel.topic, +1)

    def on_unsubscribe(self, client: object, channel: object) -> None:
        self._owner._count(channel.topic, -1)
