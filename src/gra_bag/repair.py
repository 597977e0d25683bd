"""Rewrite a bag whose writer died into a complete one: what ``ros2 bag reindex`` does for MCAP.

A recorder killed with ``kill -9`` (or a machine that lost power) leaves an MCAP file without
its summary and footer: the header, the run's metadata records and attachments, and every chunk
finished before the end, then the start of the chunk in progress.  Tools that need the footer
refuse it ("File end magic is invalid").  :func:`repair_bag` reads it with the crash-tolerant
scanner (:mod:`gra_bag.scanner`: every complete chunk, nothing after the first damaged one) and
writes a new file with :class:`~gra_bag.writer.BagWriter`: the same schemas, channels (their
metadata verbatim: the QoS offered, the type hash), metadata records, attachments and messages
in file order, then a fresh ``rosbag2`` record, the summary and the footer, plus a
:data:`REPAIR_RECORD` saying what was done.  The source file is left as it was.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

from gra_bag.errors import BagError
from gra_bag.mcap_format import MESSAGE_ENCODING, OP_CHANNEL, PROFILE
from gra_bag.reader import index_bag
from gra_bag.scanner import McapScanner
from gra_bag.writer import BagWriter

#: The metadata record a repaired bag gets: where it came from and what was kept.
REPAIR_RECORD = "gra_sil.repair"
#: The ``rosbag2`` record of the source (if any) is not copied: the writer writes a new one.
_REWRITTEN_RECORDS = frozenset(("rosbag2",))


@dataclass(frozen=True)
class RepairResult:
    """What :func:`repair_bag` did.

    ``out`` is ``None`` when the source was complete already (nothing written).
    """

    source: Path
    out: Path | None
    messages: int
    topics: int
    first_ns: int | None
    last_ns: int | None

    def summary(self) -> str:
        """One line for the user."""
        if self.out is None:
            return (f"{self.source} is complete (summary and footer present, "
                    f"{self.messages:,} messages); nothing to repair")
        span = ("" if self.first_ns is None else
                f", t = {self.first_ns / 1e9:g} to {self.last_ns / 1e9:g} s")
        topics = f"{self.topics} topic" + ("" if self.topics == 1 else "s")
        return (f"repaired {self.source} -> {self.out}: kept {self.messages:,} messages on "
                f"{topics}{span} (every complete chunk; the chunk being written "
                f"when the recorder stopped is lost)")


class _Scanner(McapScanner):
    """The bag scanner, keeping each channel's metadata as well (the repair copies it)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        super().__init__(path)
        self.channel_metadata: dict[int, dict[str, str]] = {}

    def _record(self, op: int, body: bytes | memoryview) -> None:
        super()._record(op, body)
        if op == OP_CHANNEL:
            from mcap import records as rec
            from mcap.data_stream import ReadDataStream

            channel = rec.Channel.read(ReadDataStream(io.BytesIO(body)))
            self.channel_metadata[channel.id] = dict(channel.metadata)


def default_repair_path(bag: str | os.PathLike[str]) -> Path:
    """``run.mcap`` -> ``run.repaired.mcap``, beside the source."""
    path = Path(bag)
    return path.with_name(f"{path.stem}.repaired.mcap")


def repair_bag(bag: str | os.PathLike[str],
               out: str | os.PathLike[str] | None = None) -> RepairResult:
    """Rewrite ``bag`` from its complete chunks into ``out``, a complete MCAP file.

    Parameters
    ----------
    bag : path
        The damaged bag (an MCAP file in the rosbag2 layout, as the recorder writes).
    out : path, optional
        The file to write (default :func:`default_repair_path`); it must not exist.

    Returns
    -------
    RepairResult
        With ``out=None`` when ``bag`` had its summary and footer already.

    Raises
    ------
    BagError
        If ``bag`` is missing, empty, not MCAP or not a ROS 2 bag (profile ``ros2``, CDR
        messages), holds no complete message, or ``out`` exists or is ``bag`` itself.
    """
    source = Path(bag)
    target = default_repair_path(source) if out is None else Path(out)
    index = index_bag(source)
    if not index.truncated:
        return RepairResult(source, None, sum(index.counts.values()), len(index.counts),
                            None, None)
    if target.resolve() == source.resolve():
        raise BagError(f"--out {target} is the damaged bag itself; name another file")
    if target.exists():
        raise BagError(f"--out {target} already exists; remove it or name another file")
    scanner = _Scanner(source)
    batches = scanner.batches()
    first = next(batches, None)  # the header, at the start of the file, is read by now
    if scanner.profile != PROFILE:
        raise BagError(f"{source}: MCAP profile {scanner.profile!r}, not {PROFILE!r}: "
                       f"`gra-sil bag repair` rewrites ROS 2 bags only")
    writer = BagWriter(target)
    try:
        for name, data in scanner.metadata.items():
            if name not in _REWRITTEN_RECORDS:
                writer.add_metadata(name, data)
        for att in scanner.attachments.values():
            writer.add_attachment(att.name, att.data, att.media_type,
                                  log_time_ns=att.log_time_ns, create_time_ns=att.create_time_ns)
        registered: set[int] = set()
        for batch in () if first is None else (first, *batches):
            _copy_batch(scanner, batch, writer, registered)
        kept = writer.message_count
        if kept == 0:
            raise BagError(f"{source}: no complete message to keep (the recorder stopped "
                           f"before its first chunk was written)")
        first_ns, last_ns = writer.time_span
        writer.add_metadata(REPAIR_RECORD, {
            "source": str(source), "messages_kept": str(kept),
            "source_bytes": str(source.stat().st_size),
        })
    except BaseException:
        writer.close()
        target.unlink(missing_ok=True)
        raise
    writer.close()
    return RepairResult(source, target, kept, len(writer.counts), first_ns, last_ns)


def _copy_batch(scanner: _Scanner, batch, writer: BagWriter, registered: set[int]) -> None:
    """Write one scanner batch's messages in file order, registering channels on first use."""
    buf = batch.buf
    for i, cid in enumerate(batch.channel.tolist()):
        info = scanner.channels.get(cid)
        if info is None:  # its channel record was lost: the message cannot be decoded
            continue
        topic, msgtype = info[0], scanner.msgtype(cid)
        if cid not in registered:
            if info[1] != MESSAGE_ENCODING:
                raise BagError(f"{scanner.path}: {topic} holds {info[1]!r} messages, not "
                               f"{MESSAGE_ENCODING!r}: `gra-sil bag repair` rewrites ROS 2 "
                               f"bags only")
            schema = scanner.schemas.get(info[2])
            writer.register(topic, msgtype, definition=schema[2] if schema else None,
                            channel_metadata=scanner.channel_metadata.get(cid))
            registered.add(cid)
        start = int(batch.start[i])
        writer.write(topic, msgtype, bytes(buf[start:start + int(batch.length[i])]),
                     int(batch.log_time[i]), int(batch.publish_time[i]))
