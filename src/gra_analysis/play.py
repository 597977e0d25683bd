"""``gra-sil play``: republish a recorded bag onto a live ROS 2 graph, like ``ros2 bag play``.

The messages go out as recorded: raw CDR payloads (no decode, no re-encode) through rclpy
publishers of the recorded types, in the recorded (file) order, on the recorded topics
(``/clock`` included), with the contract's QoS for each topic (reliable keep-all for the
``/gra`` data topics and ``/clock``, :func:`gra_ros.messages.qos_for_topic`).

Timing: message ``i`` leaves at ``t_wall_0 + (τ_i - τ_0) / rate`` where ``τ`` is the recorded
log time (simulated time) made non-decreasing in file order; ``rate = 0`` sends as fast as
possible, still in order.  Before the first message every publisher must be matched by
``wait_for`` subscribers (discovery is asynchronous: without this the first messages of a
volatile topic go nowhere).  After the last one the player waits until every reliable
subscriber has acknowledged everything.

The player joins an isolated domain through :func:`gra_ros.client.ros_client`: the given id,
else ``$ROS_DOMAIN_ID``, else a free leased one, which it prints so other processes can join.

With ``foxglove`` (``--foxglove [HOST:]PORT``) there is no DDS at all: the same messages, at
the same timing, go from the file to a Foxglove WebSocket server
(:class:`gra_foxglove.server.ViewerServer`, the one a live run's bridge uses), on the bag's
own channels and schemas; playback starts once a viewer has subscribed (``wait_for``).

Only :func:`play` imports rclpy.  The bag is read by the bag layer's one reader
(:func:`gra_bag.index_bag` for :func:`scan_bag`, :func:`gra_bag.iter_messages` for the payloads,
every complete chunk of a truncated file included); the timing (:class:`Pacer`) is plain Python.
"""

from __future__ import annotations

import importlib
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gra_analysis.progress import Progress
from gra_bag import BagError, BagIndex, index_bag, iter_messages, normalise_type
from gra_bag.mcap_format import MESSAGE_ENCODING
from gra_contract.qos import QosSpec
from gra_contract.topics import NAMESPACE

__all__ = ["BagIndex", "Pacer", "PlayError", "PlayOptions", "PlayResult", "iter_messages",
           "play", "scan_bag", "select_topics"]

_PUBLISH_RETRY_S = 30.0  # give up on a publisher that stays blocked this long
#: Topics outside the contract and outside ``/gra``: a plain reliable queue.
_OTHER_QOS = QosSpec(history="keep_last", depth=100)


class PlayError(ValueError):
    """The bag cannot be played as asked (unreadable, unknown topics or types, no listener)."""


@dataclass(frozen=True)
class PlayOptions:
    """What ``gra-sil play`` was asked to do (see the module docstring)."""

    bag: str | Path
    rate: float = 1.0
    topics: tuple[str, ...] = ()
    start: float = 0.0
    domain_id: int | None = None
    wait_for: int = 1
    wait_timeout: float = 30.0
    ack_timeout: float = 30.0
    progress: bool = False
    #: ``[HOST:]PORT``: serve to Foxglove viewers instead of publishing on DDS.
    foxglove: str | None = None
    #: With ``foxglove``: a bag whose loads are served beside the played ones, step for step.
    foxglove_reference: str | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.rate, int | float) and math.isfinite(self.rate) and self.rate >= 0):
            raise PlayError(f"--rate must be a finite number >= 0 (0: as fast as possible), "
                            f"got {_num(self.rate)}")
        if not (math.isfinite(self.start) and self.start >= 0):
            raise PlayError(f"--start must be a time >= 0 in seconds, got {_num(self.start)}")
        if isinstance(self.wait_for, bool) or not isinstance(self.wait_for, int) \
                or self.wait_for < 0:
            raise PlayError(f"--wait-for must be an integer >= 0, got {_num(self.wait_for)}")
        for name in ("wait_timeout", "ack_timeout"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise PlayError(f"--{name.replace('_', '-')} must be > 0 s, got {_num(value)}")
        if self.foxglove is None and self.foxglove_reference is not None:
            raise PlayError("--foxglove-reference: only with --foxglove [HOST:]PORT")
        if self.foxglove is not None and self.domain_id is not None:
            raise PlayError("--domain: play --foxglove serves the bag without DDS, on no ROS "
                            "domain; leave out --domain")


def _num(value: object) -> str:
    """A value for a message: a float with ``:g``, anything else as written."""
    return f"{value:g}" if isinstance(value, float) else repr(value)


@dataclass
class PlayResult:
    """What was published."""

    bag: Path
    domain_id: int
    published: dict[str, int] = field(default_factory=dict)
    wall_time: float = 0.0
    sim_span: float = 0.0
    truncated: bool = False
    #: Topics left out because they are not CDR-encoded (topic -> its encoding).
    skipped: dict[str, str] = field(default_factory=dict)
    #: Where the bag was served to Foxglove viewers (empty: on DDS).
    url: str = ""

    @property
    def total(self) -> int:
        return sum(self.published.values())

    def describe(self) -> str:
        speed = f", {self.sim_span / self.wall_time:.2f}x real time" if self.wall_time > 0 else ""
        head = (f"played {self.total:,} messages of {len(self.published)} topics from "
                f"{self.bag.name} on {self.url or f'ROS_DOMAIN_ID={self.domain_id}'}: "
                f"{self.sim_span:.3f} s of "
                f"recorded time in {self.wall_time:.3f} s{speed}")
        note = " (bag truncated: played what was recovered)" if self.truncated else ""
        if self.skipped:
            note += f" ({len(self.skipped)} non-CDR topic(s) skipped)"
        return head + note


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------


def scan_bag(path: str | Path) -> BagIndex:
    """One pass over the bag: channel types, per-topic counts, first log time, truncation.

    Raises
    ------
    PlayError
        If the file is missing or not MCAP.
    """
    try:
        return index_bag(path)
    except BagError as exc:
        raise PlayError(str(exc)) from None


class Pacer:
    """Send offsets of recorded messages: ``(τ_i - τ_0) / rate`` seconds after the first.

    ``τ`` is the running maximum of the log times in file order, so a message logged earlier
    than one before it goes out at once and the recorded order is kept; ``rate = 0`` gives 0
    for every message (as fast as possible).
    """

    def __init__(self, rate: float) -> None:
        if not (math.isfinite(rate) and rate >= 0):
            raise PlayError(f"rate must be a finite number >= 0, got {_num(rate)}")
        self.rate = float(rate)
        self.first_ns: int | None = None
        self.last_ns = 0

    def offset(self, log_ns: int) -> float:
        """Offset (s) after the first message at which this one is due."""
        if self.first_ns is None:
            self.first_ns = self.last_ns = int(log_ns)
        self.last_ns = max(self.last_ns, int(log_ns))
        if self.rate == 0:
            return 0.0
        return (self.last_ns - self.first_ns) * 1e-9 / self.rate

    @property
    def span(self) -> float:
        """Recorded time (s) covered so far."""
        return 0.0 if self.first_ns is None else (self.last_ns - self.first_ns) * 1e-9


def select_topics(index: BagIndex, topics: Sequence[str]) -> list[str]:
    """The recorded topics to play: all, or the requested ones (``gra/...`` or ``/gra/...``).

    Raises
    ------
    PlayError
        If a requested topic is not in the bag.
    """
    if not topics:
        return [t for t in index.types if index.counts.get(t, 0) > 0]
    chosen = []
    for raw in topics:
        name = raw if raw.startswith("/") else f"/{raw}"
        if name not in index.types and f"{NAMESPACE}{name}" in index.types:
            name = f"{NAMESPACE}{name}"
        if name not in index.types:
            raise PlayError(f"topic {raw!r} is not in the bag (it has "
                            f"{', '.join(sorted(index.types))})")
        chosen.append(name)
    return list(dict.fromkeys(chosen))


def _cdr_only(index: BagIndex, topics: list[str], chosen: bool
              ) -> tuple[list[str], dict[str, str]]:
    """The CDR-encoded ones of ``topics`` and the others with their encoding.

    Payloads go out as recorded, so a JSON (or other) channel cannot be published as a ROS
    message: a topic asked for by name is refused, one of all topics skipped with a warning.

    Raises
    ------
    PlayError
        If a chosen topic is not CDR-encoded.
    """
    other = {t: index.encodings.get(t, MESSAGE_ENCODING) for t in topics}
    other = {t: enc for t, enc in other.items() if enc != MESSAGE_ENCODING}
    detail = ", ".join(f"{t} ({enc or 'no encoding'})" for t, enc in other.items())
    if other and chosen:
        raise PlayError(f"cannot play {detail}: play republishes CDR payloads only")
    if other:
        print(f"gra-sil play: warning: skipping topic(s) not encoded as CDR: {detail}",
              file=sys.stderr)
    return [t for t in topics if t not in other], other


def _message_class(msgtype: str) -> Any:
    try:
        pkg, name = normalise_type(msgtype)
    except BagError:
        raise PlayError(f"recorded type {msgtype!r} is not of the form pkg/msg/Type") from None
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise PlayError(f"message type {msgtype} is not installed here") from None


def _qos(topic: str) -> Any:
    from gra_ros.messages import DATA_QOS, PackError, qos_for_topic, qos_profile

    try:
        return qos_for_topic(topic)
    except PackError:
        # A /gra topic the contract does not know (another version's) is still a data stream.
        return DATA_QOS if topic.startswith(NAMESPACE + "/") else qos_profile(_OTHER_QOS)


# ---------------------------------------------------------------------------------------------
# Publishing
# ---------------------------------------------------------------------------------------------


def _publish(pub: Any, data: bytes, topic: str) -> None:
    """Publish raw CDR, retrying while a keep-all writer's history is full (back-pressure)."""
    from rclpy.impl.implementation_singleton import rclpy_implementation

    errors = (rclpy_implementation.RCLError, rclpy_implementation.RMWError)
    deadline = None
    while True:
        try:
            pub.publish(data)
            return
        except errors as exc:
            now = time.monotonic()
            deadline = deadline or now + _PUBLISH_RETRY_S
            if now > deadline:
                raise PlayError(f"publishing on {topic} kept failing: {exc}") from None
            time.sleep(0.005)


def play(opts: PlayOptions) -> PlayResult:
    """Play a bag onto the graph of one ROS domain (see the module docstring).

    Raises
    ------
    PlayError
        On an unreadable bag, an unknown topic or type, an invalid domain id, subscribers that
        do not appear within ``wait_timeout`` or acknowledgements that do not arrive within
        ``ack_timeout``.
    """
    if opts.foxglove is not None:
        return _serve(opts)
    from gra_ros.client import ros_client
    from gra_ros.env import DomainError

    path, index, topics, skipped = _chosen(opts)
    classes = {t: _message_class(index.types[t]) for t in topics}
    try:
        with ros_client(opts.domain_id, "gra_player") as ros:
            result = PlayResult(bag=path, domain_id=ros.domain_id, truncated=index.truncated,
                                skipped=skipped)
            pubs = {t: ros.node.create_publisher(classes[t], t, _qos(t)) for t in topics}
            if opts.progress:
                print(f"gra-sil play: {path.name} on ROS_DOMAIN_ID={ros.domain_id}: waiting for "
                      f"{opts.wait_for} subscriber(s) on each of {len(pubs)} topics", flush=True)
            _wait_for_subscribers(pubs, opts.wait_for, opts.wait_timeout)
            _send(opts, index, pubs,
                  lambda topic, data, _log_ns: _publish(pubs[topic], data, topic), result)
            _wait_for_acks(pubs, opts.ack_timeout)
    except DomainError as exc:
        raise PlayError(str(exc)) from None
    return result


def _chosen(opts: PlayOptions) -> tuple[Path, BagIndex, list[str], dict[str, str]]:
    """The bag, its index, the CDR topics to play and the skipped ones.

    Raises
    ------
    PlayError
        If the bag cannot be read, a topic is unknown or not CDR, or nothing is left to play.
    """
    path = Path(opts.bag)
    index = scan_bag(path)
    topics, skipped = _cdr_only(index, select_topics(index, opts.topics), bool(opts.topics))
    if not topics:
        raise PlayError(f"{path.name}: no messages to play")
    return path, index, topics, skipped


def _serve(opts: PlayOptions) -> PlayResult:
    """Serve the bag to Foxglove viewers on ``opts.foxglove``, paced as on DDS; no DDS.

    Playback starts once ``opts.wait_for`` viewers have subscribed to a channel (then a
    moment more, for the rest of their subscriptions); after the last message the server
    stays up :data:`FOXGLOVE_LINGER_S`, so the viewers' queues drain before it closes.

    Raises
    ------
    PlayError
        As :func:`play`, and for a bad address or one the server cannot listen on.
    """
    from gra_foxglove.server import (
        ReferenceLoads,
        ViewerError,
        ViewerServer,
        bag_channels,
        parse_address,
    )

    path, index, topics, skipped = _chosen(opts)
    try:
        host, port = parse_address(opts.foxglove)
        specs = [s for s in bag_channels(path)[0] if s.topic in topics]
        reference = (ReferenceLoads(opts.foxglove_reference)
                     if opts.foxglove_reference is not None else None)
        server = ViewerServer(specs, host, port, name=f"gra-sil play {path.name}",
                              reference=reference)
    except ViewerError as exc:
        raise PlayError(str(exc)) from None
    try:
        result = PlayResult(bag=path, domain_id=-1, truncated=index.truncated, skipped=skipped,
                            url=server.url)
        if opts.progress:
            print(f"gra-sil play: serving {path.name} on {server.url} (Foxglove or Lichtblick: "
                  f"open a Foxglove WebSocket connection); waiting for {opts.wait_for} "
                  f"viewer(s) to subscribe", flush=True)
        _wait_for_viewers(server, opts.wait_for, opts.wait_timeout)
        _send(opts, index, {t: None for t in topics if t in server.channels}, server.log,
              result)
        time.sleep(FOXGLOVE_LINGER_S)
    finally:
        server.stop()
    return result


#: Seconds ``play --foxglove`` keeps serving after the last message.
FOXGLOVE_LINGER_S = 1.0


def _wait_for_viewers(server: Any, wanted: int, timeout: float) -> None:
    """Until ``wanted`` subscriptions are in (0: at once), and 0.5 s more for the rest."""
    if wanted == 0:
        return
    deadline = time.monotonic() + timeout
    while server.subscribes < wanted:
        if time.monotonic() > deadline:
            raise PlayError(f"no viewer subscribed to {server.url} within {timeout:g} s; open "
                            "a Foxglove WebSocket connection to it, raise --wait-timeout, or "
                            "pass --wait-for 0")
        time.sleep(0.02)
    time.sleep(0.5)


def _send(opts: PlayOptions, index: BagIndex, pubs: dict[str, Any],
          emit: Callable[[str, bytes, int], None], result: PlayResult) -> None:
    """Send the chosen topics' messages (``emit(topic, payload, log_ns)``) from
    ``opts.start`` on, paced, counting them."""
    result.published = dict.fromkeys(pubs, 0)
    first_ns = index.first_ns or 0
    start_ns = first_ns + int(round(opts.start * 1e9))
    pacer = Pacer(opts.rate)
    wall0 = None
    total = sum(index.counts.get(t, 0) for t in pubs) if opts.start <= 0 else None
    bar = Progress(total, "  play", unit="messages", enabled=opts.progress, plain_every_s=5.0)
    try:
        for topic, log_ns, data in iter_messages(opts.bag, tuple(pubs)):
            if log_ns < start_ns:
                continue
            offset = pacer.offset(log_ns)
            if wall0 is None:
                wall0 = time.monotonic()
            delay = wall0 + offset - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            emit(topic, data, log_ns)
            result.published[topic] += 1
            if bar.due():
                bar.update(result.total, status=f"t = {(pacer.last_ns - first_ns) * 1e-9:.2f} s")
    except BagError as exc:
        raise PlayError(str(exc)) from None
    finally:
        bar.update(result.total)
        bar.close()
    result.wall_time = time.monotonic() - wall0 if wall0 is not None else 0.0
    result.sim_span = pacer.span


def _wait_for_acks(pubs: dict[str, Any], timeout: float) -> None:
    from rclpy.duration import Duration

    unacked = [t for t, p in pubs.items() if not p.wait_for_all_acked(Duration(seconds=timeout))]
    if unacked:
        raise PlayError(f"subscribers did not acknowledge everything within "
                        f"{timeout:g} s on {', '.join(unacked)}")


def _wait_for_subscribers(pubs: dict[str, Any], wanted: int, timeout: float) -> None:
    if wanted == 0:
        return
    deadline = time.monotonic() + timeout
    while True:
        short = {t: p.get_subscription_count() for t, p in pubs.items()}
        short = {t: n for t, n in short.items() if n < wanted}
        if not short:
            return
        if time.monotonic() > deadline:
            detail = ", ".join(f"{t} ({n})" for t, n in sorted(short.items()))
            raise PlayError(
                f"no {wanted} subscriber(s) after {timeout:g} s on: {detail}; start the "
                "listeners on the same ROS_DOMAIN_ID, choose --topics, or pass --wait-for 0"
            )
        time.sleep(0.01)
