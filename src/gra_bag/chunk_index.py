"""The MCAP writer's chunk index, kept as compressed record bytes instead of Python objects.

``mcap.writer.Writer`` keeps one ``ChunkIndex`` dataclass per finished chunk until
:meth:`~mcap.writer.Writer.finish` writes them into the summary: a dataclass, a dict of message
index offsets (one per channel, 13 in a run) and their ints, about 1.4 KiB per chunk measured
here.  A run writes 20 chunks of 64 KiB per simulated second, so a 1,000 s run kept 28 MiB of
them.  :class:`PackedChunkIndexes` takes the writer's place for that list: each index is
serialised on arrival to the very record bytes the summary will hold (206 bytes with 13
channels), and every 64 KiB of them is zlib-compressed (they are regular: offsets and times
that grow steadily), about 75 bytes per chunk on a LIP run.  ``finish`` iterates the list as
before and gets objects whose ``write`` puts those bytes into the summary unchanged, so the
file is byte-for-byte the one the plain writer writes.  Iterating releases each block once it
is read, so at the close the summary being built does not sit next to a second copy of it.
The summary itself is still built whole in memory by ``finish`` (206 bytes per chunk, about
4 MiB at the close of a 1,000 s run): the part of the peak that still grows with the run.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from typing import Any

from mcap.data_stream import RecordBuilder

#: Serialised index records are compressed in blocks of about this many bytes.
BLOCK_BYTES = 64 * 1024
#: The name-mangled attribute of ``mcap.writer.Writer`` that holds its chunk indexes.
_WRITER_ATTRIBUTE = "_Writer__chunk_indices"


class _RawRecord:
    """One serialised record (opcode, length and body) that writes itself verbatim."""

    __slots__ = ("data",)

    def __init__(self, data: bytes) -> None:
        self.data = data

    def write(self, stream: RecordBuilder) -> None:
        stream.write(self.data)


class PackedChunkIndexes:
    """A stand-in for the writer's ``list`` of ``ChunkIndex``: ``append``, ``len``, ``iter``.

    Notes
    -----
    Iterating consumes the blocks (the writer iterates once, in ``finish``); a second pass
    yields nothing.  :attr:`retained_bytes` is what is held: compressed blocks plus the open
    block's serialised records.
    """

    def __init__(self) -> None:
        self._blocks: list[bytes] = []
        self._open = bytearray()
        self._count = 0

    def append(self, index: Any) -> None:
        """Serialise ``index`` (an ``mcap.records.ChunkIndex``) and keep only its bytes."""
        builder = RecordBuilder()
        index.write(builder)
        self._open += builder.end()
        self._count += 1
        if len(self._open) >= BLOCK_BYTES:
            self._blocks.append(zlib.compress(bytes(self._open), 6))
            self._open = bytearray()

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[_RawRecord]:
        while self._blocks:
            yield from _records(zlib.decompress(self._blocks.pop(0)))
        tail, self._open = bytes(self._open), bytearray()
        yield from _records(tail)

    @property
    def retained_bytes(self) -> int:
        """Bytes held for the indexes so far (compressed blocks and the open block)."""
        return sum(len(b) for b in self._blocks) + len(self._open)


def _records(data: bytes) -> Iterator[_RawRecord]:
    """Split serialised records: one opcode byte, an 8-byte little-endian length, the body."""
    pos = 0
    while pos < len(data):
        end = pos + 9 + int.from_bytes(data[pos + 1:pos + 9], "little")
        yield _RawRecord(data[pos:end])
        pos = end


def pack_chunk_indexes(writer: Any) -> PackedChunkIndexes | None:
    """Have ``writer`` (an ``mcap.writer.Writer`` before its first chunk) keep its chunk
    indexes packed; the stand-in, or ``None`` where this ``mcap`` version keeps them
    elsewhere (the file is then the same, only the memory grows with the run again)."""
    current = getattr(writer, _WRITER_ATTRIBUTE, None)
    if not isinstance(current, list) or current:
        return None
    packed = PackedChunkIndexes()
    setattr(writer, _WRITER_ATTRIBUTE, packed)
    return packed
