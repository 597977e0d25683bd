"""Reading gra-sil bags: bulk decoding to numpy, an index, and raw messages for play.

Nothing here needs rclpy or the writing code; the records come from one forward pass of
:class:`gra_bag.scanner.McapScanner`, so a truncated file gives every complete chunk.

:func:`read_bag` decodes ``std_msgs/msg/Float64MultiArray`` payloads in bulk.  For every
distinct header shape the CDR header (layout labels, sizes, sequence lengths) is parsed once with
a scalar parser; all messages of the same length are then copied as rows of one array, their
headers compared with the parsed one as masked uint32 words (alignment padding is masked out,
since rclpy leaves it uninitialised), and the float64 columns viewed in place.  Alignment rule
used (classic OMG CDR, which ROS 2's Fast CDR writes as XCDR1): a primitive of size ``s`` starts
at a multiple of ``s`` counted from the first byte after the 4-byte encapsulation header.  Other
message types are kept as raw CDR payloads, decodable on demand.

:func:`index_bag` (topics, types, counts, first log time) and :func:`iter_messages` (raw
payloads of chosen topics in file order) serve ``gra-sil play``, which republishes payloads
as recorded.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gra_bag.errors import BagError
from gra_bag.mcap_format import FLOAT64_MULTIARRAY, MESSAGE_ENCODING
from gra_bag.scanner import Attachment, McapScanner, MessageBatch, rows
from gra_contract.cdr import CdrError, parse_header

GRA_PREFIX = "/gra/"


@dataclass
class TopicArray:
    """All ``Float64MultiArray`` messages of one topic: one row per message, in file order."""

    topic: str
    fields: tuple[str, ...]
    data: np.ndarray
    log_time_ns: np.ndarray
    publish_time_ns: np.ndarray

    @property
    def count(self) -> int:
        return int(self.data.shape[0])

    def column(self, name: str) -> np.ndarray:
        """One column by field name (e.g. ``'t'`` or ``'theta'``)."""
        try:
            return self.data[:, self.fields.index(name)]
        except ValueError:
            raise BagError(f"topic {self.topic} has no field {name!r}; has {self.fields}") from None



@dataclass
class RawTopic:
    """Messages of a non-array type, kept as CDR payloads (with their encapsulation header)."""

    topic: str
    msgtype: str
    definition: str
    payloads: list[bytes]
    log_time_ns: np.ndarray
    _decoder: Callable[[bytes], Any] | None = field(default=None, repr=False)

    @property
    def count(self) -> int:
        return len(self.payloads)

    def decode(
        self, index: int | None = None, *, deserialize: Callable[[bytes], Any] | None = None
    ) -> Any:
        """Decode message ``index`` (all messages when ``None``).

        By default with ``mcap_ros2`` from the definition stored in the bag (no ROS needed).
        ``deserialize`` replaces that decoder, e.g.
        ``lambda b: rclpy.serialization.deserialize_message(b, Clock)`` for the installed
        message class.

        Raises
        ------
        BagError
            If ``deserialize`` is not callable.
        """
        if deserialize is None:
            if self._decoder is None:
                from mcap_ros2._dynamic import generate_dynamic

                self._decoder = generate_dynamic(self.msgtype, self.definition)[self.msgtype]
            deserialize = self._decoder
        elif not callable(deserialize):
            raise BagError(f"deserialize {deserialize!r} is not a function of the CDR bytes")
        if index is None:
            return [deserialize(p) for p in self.payloads]
        return deserialize(self.payloads[index])


@dataclass
class BagData:
    """Everything recovered from one bag."""

    path: Path
    profile: str
    library: str
    arrays: dict[str, TopicArray]
    raw: dict[str, RawTopic]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, Attachment]
    counts: dict[str, int]
    truncated: bool
    #: Message count from the file's statistics record (``None`` when the summary is missing).
    expected_count: int | None

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    @property
    def topics(self) -> tuple[str, ...]:
        return tuple(self.counts)

    def __getitem__(self, topic: str) -> TopicArray:
        try:
            return self.arrays[topic]
        except KeyError:
            raise BagError(
                f"bag {self.path.name} has no Float64MultiArray topic {topic!r}; "
                f"has {sorted(self.arrays)}"
            ) from None

    def rosbag2_metadata(self) -> dict[str, Any] | None:
        """The parsed ``rosbag2`` record, if the file was closed properly."""
        text = self.metadata.get("rosbag2", {}).get("serialized_metadata")
        return yaml.safe_load(text) if text else None



@dataclass
class _TopicParts:
    msgtype: str
    layout_fields: tuple[str, ...] | None = None
    rows: list[np.ndarray] = field(default_factory=list)
    log: list[np.ndarray] = field(default_factory=list)
    pub: list[np.ndarray] = field(default_factory=list)
    payloads: list[bytes] = field(default_factory=list)
    count: int = 0



class _Decoder:
    """Collects a scan's batches per topic: float64 rows of array topics, payloads of others."""

    def __init__(self, scanner: McapScanner) -> None:
        self.scanner = scanner
        self.parts: dict[str, _TopicParts] = {}

    def add(self, batch: MessageBatch) -> None:
        for topic, msgtype, encoding, sel in self.scanner.by_channel(batch):
            parts = self.parts.setdefault(topic, _TopicParts(msgtype))
            parts.count += sel.size
            start, dlen = batch.start[sel], batch.length[sel]
            if msgtype == FLOAT64_MULTIARRAY and encoding == MESSAGE_ENCODING:
                _decode_arrays(topic, parts, batch.buf, start, dlen)
            else:
                parts.payloads.extend(
                    batch.buf[s : s + n].tobytes()
                    for s, n in zip(start.tolist(), dlen.tolist(), strict=True)
                )
            parts.log.append(batch.log_time[sel])
            parts.pub.append(batch.publish_time[sel])

    def result(self) -> BagData:
        scan = self.scanner
        topics = {info[0] for info in scan.channels.values()}
        if not any(t.startswith(GRA_PREFIX) or t == GRA_PREFIX.rstrip("/") for t in topics):
            state = "truncated " if scan.truncated else ""
            found = ", ".join(sorted(topics)) or "none"
            raise BagError(f"{state}bag {scan.path} has no /gra topics (topics found: {found})")
        arrays: dict[str, TopicArray] = {}
        raw: dict[str, RawTopic] = {}
        counts: dict[str, int] = {}
        for topic, parts in self.parts.items():
            counts[topic] = parts.count
            log = np.concatenate(parts.log) if parts.log else np.empty(0, np.int64)
            pub = np.concatenate(parts.pub) if parts.pub else np.empty(0, np.int64)
            if parts.msgtype == FLOAT64_MULTIARRAY:
                fields = parts.layout_fields or ()
                data = (
                    np.concatenate(parts.rows).astype(np.float64, copy=False)
                    if parts.rows
                    else np.empty((0, len(fields)))
                )
                arrays[topic] = TopicArray(topic, fields, data, log, pub)
            else:
                text = next((s[2] for s in scan.schemas.values() if s[0] == parts.msgtype), "")
                raw[topic] = RawTopic(topic, parts.msgtype, text, parts.payloads, log)
        for topic, _, schema_id in scan.channels.values():
            if topic not in counts:
                counts[topic] = 0
                name = scan.schemas.get(schema_id, ("",))[0]
                if name == FLOAT64_MULTIARRAY:
                    arrays[topic] = TopicArray(
                        topic, (), np.empty((0, 0)), np.empty(0, np.int64), np.empty(0, np.int64)
                    )
        return BagData(
            path=scan.path,
            profile=scan.profile,
            library=scan.library,
            arrays=arrays,
            raw=raw,
            metadata=scan.metadata,
            attachments=scan.attachments,
            counts=counts,
            truncated=scan.truncated,
            expected_count=None if scan.truncated else scan.expected_count,
        )


def _decode_arrays(
    topic: str, parts: _TopicParts, buf: np.ndarray, start: np.ndarray, dlen: np.ndarray
) -> None:
    """Append the float64 rows of one channel's messages of a batch to ``parts.rows``.

    Messages are grouped by payload length; each group is checked against the header parsed
    from its first message and the rows that match are taken at once (see the module docstring).
    """
    out: np.ndarray | None = None
    pending = np.arange(start.size)
    while pending.size:
        first = int(pending[0])
        s0 = int(start[first])
        try:
            layout = parse_header(memoryview(buf[s0 : s0 + int(dlen[first])]))
        except CdrError as exc:
            raise BagError(f"topic {topic}: {exc}") from None
        if parts.layout_fields is None:
            parts.layout_fields = layout.fields
        elif parts.layout_fields != layout.fields:
            raise BagError(
                f"topic {topic} changes its layout from {parts.layout_fields} "
                f"to {layout.fields}"
            )
        cand = pending[dlen[pending] == dlen[first]]
        block = rows(buf, start[cand], layout.data_pos + 8 * layout.n)
        head = block.view("<u4")[:, : layout.data_pos // 4]
        same_mask = ((head & layout.mask) == layout.ref).all(axis=1)
        values = block[:, layout.data_pos :].view(layout.dtype)
        if out is None and cand.size == start.size and same_mask.all():
            # The usual case, one header shape per topic: keep the strided view, the final
            # concatenation makes it contiguous.
            parts.rows.append(values)
            return
        if out is None:
            out = np.empty((start.size, layout.n))
        elif out.shape[1] != layout.n:
            raise BagError(f"topic {topic} changes its column count to {layout.n}")
        same = cand[same_mask]
        out[same] = values[same_mask]
        pending = np.setdiff1d(pending, same, assume_unique=True)
    if out is not None:
        parts.rows.append(out)


def read_bag(path: str | os.PathLike[str]) -> BagData:
    """Read a gra-sil MCAP bag, recovering every complete chunk of a truncated one.

    Returns
    -------
    BagData
        Per ``Float64MultiArray`` topic a :class:`TopicArray` (``data`` of shape
        ``(messages, columns)`` with column names from ``layout.dim[0].label``), other topics as
        :class:`RawTopic`, metadata records, attachments, per-topic counts and whether the file
        was cut short (``truncated``).

    Raises
    ------
    BagError
        If the file does not exist or is not MCAP, or holds no topic under ``/gra``.
    """
    scanner = McapScanner(path)
    decoder = _Decoder(scanner)
    for batch in scanner.batches():
        decoder.add(batch)
    return decoder.result()


@dataclass
class BagIndex:
    """Channels of a bag (topic -> message type), message counts and the first log time."""

    types: dict[str, str]
    counts: dict[str, int]
    first_ns: int | None
    truncated: bool
    #: Topic -> message encoding of its channel (``cdr`` for ROS 2 bags).
    encodings: dict[str, str] = field(default_factory=dict)


def index_bag(path: str | os.PathLike[str]) -> BagIndex:
    """Every channel's topic and type, per-topic message counts and the first log time.

    Payloads are not decoded; any MCAP file will do, ``/gra`` topics or not.

    Raises
    ------
    BagError
        If the file does not exist or is not MCAP.
    """
    scanner = McapScanner(path)
    counts: dict[str, int] = {}
    first: int | None = None
    for batch in scanner.batches():
        for topic, _, _, sel in scanner.by_channel(batch):
            counts[topic] = counts.get(topic, 0) + int(sel.size)
            low = int(batch.log_time[sel].min())
            first = low if first is None else min(first, low)
    types = {topic: scanner.msgtype(cid) for cid, (topic, _, _) in scanner.channels.items()}
    encodings = {topic: enc for topic, enc, _ in scanner.channels.values()}
    return BagIndex(types, {t: counts.get(t, 0) for t in types}, first, scanner.truncated,
                    encodings)


def iter_messages(
    path: str | os.PathLike[str], topics: Collection[str]
) -> Iterator[tuple[str, int, bytes]]:
    """``(topic, log_time_ns, cdr_payload)`` of the messages on ``topics``, in file order.

    Raises
    ------
    BagError
        If the file does not exist or is not MCAP (on the first ``next``).
    """
    wanted = set(topics)
    scanner = McapScanner(path)
    for batch in scanner.batches():
        names = {cid: info[0] for cid, info in scanner.channels.items() if info[0] in wanted}
        sel = np.flatnonzero(np.isin(batch.channel, list(names)))
        buf = batch.buf
        for cid, log_ns, s, n in zip(batch.channel[sel].tolist(), batch.log_time[sel].tolist(),
                                     batch.start[sel].tolist(), batch.length[sel].tolist(),
                                     strict=True):
            yield names[cid], log_ns, buf[s : s + n].tobytes()
