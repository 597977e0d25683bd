"""One forward pass over the records of an MCAP file, chunk contents included.

The scan needs no summary section (hence truncated files work: every complete chunk is
recovered) and yields the file's messages in file order, in batches of about
:data:`BATCH_BYTES`: per batch, numpy arrays of the channel, log time, publish time and payload
position of every message, all pointing into one buffer.  Readers (:mod:`gra_bag.reader`) turn
batches into arrays or raw payloads without a Python-level step per message.

Chunk contents are copied into the batch buffer as *segments*.  Message offsets come from the
Message Index records that follow each chunk where present; only the stretches of a segment
that no index covers (schema and channel records, or a whole chunk whose indexes were cut off)
are walked record by record.  A segment whose indexes disagree with its contents is walked in
full, so the indexes speed things up but are never trusted blindly.
"""

from __future__ import annotations

import io
import mmap
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gra_bag.errors import BagError
from gra_bag.mcap_format import (
    CHUNK_HEAD,
    LIBRARY_PARSED,
    MCAP_MAGIC,
    MESSAGE_HEAD,
    MESSAGE_INDEX_HEAD,
    OP_ATTACHMENT,
    OP_CHANNEL,
    OP_CHUNK,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_SCHEMA,
    OP_STATISTICS,
    RECORD,
    is_mcap,
)

#: Records are decoded in batches of about this many bytes, bounding the index arrays' memory.
BATCH_BYTES = 16 * 2**20


@dataclass
class Attachment:
    """An attachment record (e.g. the plant matrices as ``.npz`` bytes)."""

    name: str
    media_type: str
    data: bytes
    log_time_ns: int
    create_time_ns: int


@dataclass
class MessageBatch:
    """Messages of one batch, in file order: payload ``i`` is ``buf[start[i]:][:length[i]]``.

    ``buf`` is only valid until the scan goes on: copy out of it what you keep.
    """

    buf: np.ndarray
    channel: np.ndarray
    log_time: np.ndarray
    publish_time: np.ndarray
    start: np.ndarray
    length: np.ndarray


def rows(buf: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """Copy ``buf[s : s + width]`` for every ``s`` in ``starts`` into an (n, width) array.

    Indexing the first axis of a sliding-window view copies each row as one block, which is
    far cheaper than gathering every byte with its own index.
    """
    return np.lib.stride_tricks.sliding_window_view(buf, width)[starts]


def column(block: np.ndarray, start: int, dtype: str) -> np.ndarray:
    """Little-endian field of ``dtype`` at byte ``start`` of every row of ``block``."""
    size = np.dtype(dtype).itemsize
    return np.ascontiguousarray(block[:, start : start + size]).view(dtype).ravel()


def check_bag_file(path: str | os.PathLike[str], what: str = "bag file") -> Path:
    """``path`` if it names a file, else one line saying what it is.

    A rosbag2 folder (``metadata.yaml`` and the ``.mcap`` beside it) gets the path of the file
    inside, which is what the readers take.

    Raises
    ------
    BagError
        If the path does not exist, or is a folder (a rosbag2 one or not) or another non-file.
    """
    p = Path(path)
    if p.is_dir():
        inside = sorted(p.glob("*.mcap"))
        if inside:
            more = f" (and {len(inside) - 1} more)" if len(inside) > 1 else ""
            raise BagError(f"{p} is a rosbag2 folder, not a {what}: pass the bag inside it, "
                           f"{inside[0]}{more}")
        if (p / "metadata.yaml").is_file():
            raise BagError(f"{p} is a rosbag2 folder without an .mcap file (another storage "
                           f"format, e.g. sqlite3?); gra-sil reads MCAP bags")
        raise BagError(f"{p} is a folder, not a {what}")
    if not p.exists():
        raise BagError(f"{p} does not exist (no such file)")
    if not p.is_file():
        raise BagError(f"{p} is not a regular file (a {what} is)")
    return p


class McapScanner:
    """Scan one MCAP file: :meth:`batches` yields its messages, the attributes the rest.

    Attributes
    ----------
    profile, library : str
        From the header record.
    schemas : dict
        Schema id -> ``(name, encoding, definition text)``.
    channels : dict
        Channel id -> ``(topic, message encoding, schema id)``.
    metadata : dict
        Metadata record name -> its string map.
    attachments : dict
        Attachment name -> :class:`Attachment`.
    truncated : bool
        No footer (followed by the magic) was reached: the file was cut short.
    expected_count : int or None
        Message count of the statistics record, when the summary was read.

    Raises
    ------
    BagError
        If the path is no file (here, :func:`check_bag_file`), is empty or is not MCAP (when
        the scan starts).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = check_bag_file(path)
        self.profile = ""
        self.library = ""
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.channels: dict[int, tuple[str, str, int]] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, Attachment] = {}
        self.truncated = True
        self.expected_count: int | None = None
        self._reset_batch()

    def msgtype(self, channel_id: int) -> str:
        """The schema (message type) name of a channel, ``''`` when unknown."""
        info = self.channels.get(channel_id)
        return "" if info is None else self.schemas.get(info[2], ("",))[0]

    def by_channel(self, batch: MessageBatch) -> Iterator[tuple[str, str, str, np.ndarray]]:
        """``(topic, msgtype, encoding, indices)`` of the batch's messages, per known channel.

        A message whose channel record was not seen before it cannot be read and is left out.
        """
        for cid in np.unique(batch.channel).tolist():
            info = self.channels.get(cid)
            if info is not None:
                topic, encoding, _ = info
                yield topic, self.msgtype(cid), encoding, np.flatnonzero(batch.channel == cid)

    def batches(self) -> Iterator[MessageBatch]:
        """The file's messages in file order, one :class:`MessageBatch` at a time."""
        with open(self.path, "rb") as fh:
            if os.fstat(fh.fileno()).st_size == 0:
                raise BagError(f"{self.path} is empty (0 bytes): not an MCAP file")
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mapped:
                view = memoryview(mapped)
                try:
                    yield from self._scan(view)
                finally:
                    self._reset_batch()  # drop every slice of the map before it closes
                    view.release()

    # -- batch buffer ------------------------------------------------------------------------

    def _reset_batch(self, capacity: int = 0) -> None:
        # Preallocated, reused and filled by slice assignment: growing a bytearray chunk by
        # chunk costs more in reallocations than the copies themselves. Reuse is safe because
        # the readers copy everything they keep out of the batch.
        if capacity == 0 or len(getattr(self, "_batch", b"")) < capacity:
            self._batch = bytearray(capacity)
        self._fill = 0
        self._seg_start: list[int] = []
        self._seg_end: list[int] = []
        self._idx_blobs: list[bytes | memoryview] = []
        self._idx_seg: list[int] = []
        self._index_target: int | None = None  # segment the next Message Index records belong to

    def _make_room(self, size: int) -> Iterator[MessageBatch]:
        """Yield the batch so far if ``size`` more bytes do not fit in it."""
        if self._fill + size > len(self._batch):
            yield from self._flush()
            self._reset_batch(max(BATCH_BYTES, size))

    def _add_segment(self, records: bytes | memoryview) -> int:
        size = len(records)
        base = self._fill
        self._batch[base : base + size] = records
        self._fill = base + size
        self._seg_start.append(base)
        self._seg_end.append(self._fill)
        return len(self._seg_start) - 1

    # -- record level ------------------------------------------------------------------------

    def _scan(self, data: memoryview) -> Iterator[MessageBatch]:
        size = len(data)
        if size < len(MCAP_MAGIC) or not is_mcap(data[: len(MCAP_MAGIC)]):
            raise BagError(f"{self.path} is not an MCAP file (it does not start with MCAP magic)")
        pos = len(MCAP_MAGIC)
        while pos + 9 <= size:
            op, length = RECORD.unpack_from(data, pos)
            end = pos + 9 + length
            if end > size:
                break
            if op == OP_MESSAGE_INDEX:
                if self._index_target is not None and length > MESSAGE_INDEX_HEAD:
                    self._idx_blobs.append(data[pos + 9 + MESSAGE_INDEX_HEAD : end])
                    self._idx_seg.append(self._index_target)
            elif op == OP_CHUNK:
                self._index_target = None
                records = self._chunk_records(data[pos + 9 : end])
                if records is None:  # a damaged chunk: the end of usable data
                    break
                yield from self._make_room(len(records))
                self._index_target = self._add_segment(records)
            elif op == OP_FOOTER:
                self.truncated = not is_mcap(data[end : end + len(MCAP_MAGIC)])
                break
            else:
                self._index_target = None
                if op == OP_MESSAGE:
                    yield from self._make_room(end - pos)
                    self._add_segment(data[pos:end])
                elif op in LIBRARY_PARSED:
                    self._record(op, data[pos + 9 : end])
            pos = end
        yield from self._flush()

    def _record(self, op: int, body: bytes | memoryview) -> None:
        from mcap import records as rec
        from mcap.data_stream import ReadDataStream

        stream = ReadDataStream(io.BytesIO(body))
        if op == OP_SCHEMA:
            s = rec.Schema.read(stream)
            self.schemas[s.id] = (s.name, s.encoding, bytes(s.data).decode("utf-8", "replace"))
        elif op == OP_CHANNEL:
            c = rec.Channel.read(stream)
            self.channels[c.id] = (c.topic, c.message_encoding, c.schema_id)
        elif op == OP_HEADER:
            h = rec.Header.read(stream)
            self.profile, self.library = h.profile, h.library
        elif op == OP_METADATA:
            m = rec.Metadata.read(stream)
            self.metadata[m.name] = dict(m.metadata)
        elif op == OP_ATTACHMENT:
            a = rec.Attachment.read(stream)
            self.attachments[a.name] = Attachment(
                a.name, a.media_type, bytes(a.data), a.log_time, a.create_time
            )
        elif op == OP_STATISTICS:
            self.expected_count = rec.Statistics.read(stream).message_count

    def _chunk_records(self, body: memoryview) -> bytes | memoryview | None:
        """The records of one chunk, decompressed; None when it is damaged."""
        if len(body) < CHUNK_HEAD.size:
            return None
        _, _, usize, _, clen = CHUNK_HEAD.unpack_from(body, 0)
        p = CHUNK_HEAD.size
        compression = bytes(body[p : p + clen]).decode("ascii", "replace")
        p += clen
        if p + 8 > len(body):
            return None
        (rlen,) = struct.unpack_from("<Q", body, p)
        p += 8
        if p + rlen > len(body):
            return None
        records: bytes | memoryview = body[p : p + rlen]
        if compression not in ("", "zstd", "lz4"):
            raise BagError(f"{self.path}: unsupported chunk compression {compression!r}")
        try:
            if compression == "zstd":
                import zstandard

                records = zstandard.ZstdDecompressor().decompress(records, max_output_size=usize)
            elif compression == "lz4":
                import lz4.frame

                records = lz4.frame.decompress(records)
        except Exception:  # a damaged compressed chunk: keep what came before it
            return None
        return records if len(records) == usize else None

    def _walk(self, buf: bytearray, pos: int, end: int, found: list[int]) -> None:
        """Sequentially walk records in ``[pos, end)``, noting messages, parsing the rest."""
        unpack = RECORD.unpack_from
        append = found.append
        while pos + 9 <= end:
            op, length = unpack(buf, pos)
            nxt = pos + 9 + length
            if nxt > end:
                return
            if op == OP_MESSAGE:
                append(pos)
            elif op in LIBRARY_PARSED:
                self._record(op, bytes(buf[pos + 9 : nxt]))
            pos = nxt

    # -- message offsets ---------------------------------------------------------------------

    def _indexed_offsets(self, buf: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offsets, segments and ends of the indexed messages that agree with the contents.

        A segment with any index entry that does not point at a message record lying wholly
        inside it, or with overlapping messages, loses all its entries (it is walked instead).
        """
        seg_start = np.asarray(self._seg_start, dtype=np.int64)
        seg_end = np.asarray(self._seg_end, dtype=np.int64)
        if self._idx_blobs:
            counts = [len(b) // 16 for b in self._idx_blobs]
            joined = b"".join(b[: 16 * c] for b, c in zip(self._idx_blobs, counts, strict=True))
            pairs = np.frombuffer(joined, dtype="<u8").reshape(-1, 2)
            seg = np.repeat(np.asarray(self._idx_seg, dtype=np.int64), counts)
            offs = pairs[:, 1].astype(np.int64) + seg_start[seg]
            order = np.argsort(offs, kind="stable")
            offs, seg = offs[order], seg[order]
        else:
            offs = seg = np.empty(0, dtype=np.int64)
        bad = np.zeros(seg_start.size, dtype=bool)
        inside = (offs >= seg_start[seg]) & (offs + 9 <= seg_end[seg])
        bad[seg[~inside]] = True
        offs, seg = offs[inside], seg[inside]
        ends = offs + 9
        if offs.size:
            bad[seg[buf[offs] != OP_MESSAGE]] = True
            ends = offs + 9 + column(rows(buf, offs + 1, 8), 0, "<u8").astype(np.int64)
            same = seg[1:] == seg[:-1]
            bad[seg[:-1][same & (ends[:-1] > offs[1:])]] = True
            bad[seg[ends > seg_end[seg]]] = True
        good = ~bad[seg]
        return offs[good], seg[good], ends[good]

    def _message_offsets(self, buf: np.ndarray) -> np.ndarray:
        """Offsets of all message records of the batch, in file order."""
        seg_start = np.asarray(self._seg_start, dtype=np.int64)
        seg_end = np.asarray(self._seg_end, dtype=np.int64)
        offs, seg, ends = self._indexed_offsets(buf)
        # Stretches no index covers: before a segment's first indexed message, between
        # messages, after the last one, and whole segments without (valid) indexes.
        gaps: list[tuple[int, int]] = []
        if offs.size:
            first = np.r_[True, seg[1:] != seg[:-1]]
            last = np.r_[seg[1:] != seg[:-1], True]
            head = first & (offs > seg_start[seg])
            gaps += zip(seg_start[seg[head]].tolist(), offs[head].tolist(), strict=True)
            mid = ~last[:-1] & (ends[:-1] < offs[1:])
            gaps += zip(ends[:-1][mid].tolist(), offs[1:][mid].tolist(), strict=True)
            tail = last & (ends < seg_end[seg])
            gaps += zip(ends[tail].tolist(), seg_end[seg[tail]].tolist(), strict=True)
        covered = np.zeros(seg_start.size, dtype=bool)
        covered[seg] = True
        gaps += zip(seg_start[~covered].tolist(), seg_end[~covered].tolist(), strict=True)
        found: list[int] = []
        for start, stop in sorted(gaps):
            self._walk(self._batch, start, stop, found)
        if not found:
            return offs
        return np.sort(np.concatenate([offs, np.asarray(found, dtype=np.int64)]))

    def _flush(self) -> Iterator[MessageBatch]:
        """Yield the messages of the batch so far (if any) and empty the batch."""
        if not self._seg_start:
            return
        buf = np.frombuffer(self._batch, dtype=np.uint8, count=self._fill)
        offs = self._message_offsets(buf)
        self._reset_batch(len(self._batch))
        if not offs.size:
            return
        heads = rows(buf, offs, 9 + MESSAGE_HEAD)
        yield MessageBatch(
            buf=buf,
            channel=column(heads, 9, "<u2"),
            log_time=column(heads, 15, "<u8").astype(np.int64),
            publish_time=column(heads, 23, "<u8").astype(np.int64),
            start=offs + 9 + MESSAGE_HEAD,
            length=column(heads, 1, "<u8").astype(np.int64) - MESSAGE_HEAD,
        )
