"""The bag writer's chunk index stays small (goal 6 of issue 11: the recorder's memory bounded).

``mcap.writer.Writer`` keeps one ``ChunkIndex`` object per finished chunk for the summary,
about 1.4 KiB each: 28 MiB in a 1,000 s run.  ``gra_bag.chunk_index`` keeps them as compressed
record bytes instead.  These tests count what the writer retains per chunk (objects, bytes and
traced allocations: deterministic, not timed) and check that the file is still the very file
the plain ``mcap`` writer writes, and that third-party readers find every chunk.
"""

from __future__ import annotations

import filecmp
import gc
import tracemalloc

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import ChunkIndex

import gra_bag.writer as bag_writer
from gra_bag import FLOAT64_MULTIARRAY, BagWriter
from gra_bag.chunk_index import PackedChunkIndexes, pack_chunk_indexes
from gra_contract.topics import PUBLISHER

DT_NS = 5_000_000  # 200 Hz
#: One message per data topic per step, like the recorder's (13 channels: the plain writer's
#: index holds one message index offset per channel and chunk).
TOPICS = [t.name for t in PUBLISHER]
#: What the writer may keep per finished chunk (the plain mcap writer: ~1,400 bytes).
MAX_BYTES_PER_CHUNK = 150


def _write_steps(writer: BagWriter, steps: range, rng: np.random.Generator) -> None:
    for k in steps:
        for topic in TOPICS:
            # A CDR header and a row of doubles (random: compressible as little as real data).
            payload = b"\x00\x01\x00\x00" + rng.normal(size=12).tobytes()
            writer.write(topic, FLOAT64_MULTIARRAY, payload, k * DT_NS)


def _chunk_count(writer: BagWriter) -> int:
    return writer._writer._Writer__statistics.chunk_count


def _live_chunk_index_objects() -> int:
    gc.collect()
    return sum(1 for obj in gc.get_objects() if isinstance(obj, ChunkIndex))


def test_the_writer_keeps_its_chunk_index_packed(tmp_path):
    rng = np.random.default_rng(11)
    with BagWriter(tmp_path / "run.mcap", chunk_size=1024) as writer:
        assert writer.chunk_index_bytes == 0, "this mcap version keeps the index elsewhere"
        _write_steps(writer, range(100), rng)  # warm-up: channels, schemas, first blocks
        before_chunks, before_objects = _chunk_count(writer), _live_chunk_index_objects()
        tracemalloc.start()
        traced_before = tracemalloc.get_traced_memory()[0]
        _write_steps(writer, range(100, 800), rng)
        grown = tracemalloc.get_traced_memory()[0] - traced_before
        tracemalloc.stop()
        chunks = _chunk_count(writer) - before_chunks
        assert chunks > 800
        # No ChunkIndex object outlives its chunk: they are bytes once the chunk is written.
        assert _live_chunk_index_objects() == before_objects
        assert writer.chunk_index_bytes / _chunk_count(writer) < MAX_BYTES_PER_CHUNK
        # Everything the writer keeps, not only the index: the plain writer grows ~1.4 KiB.
        assert grown / chunks < MAX_BYTES_PER_CHUNK, f"{grown / chunks:.0f} bytes per chunk"


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_the_file_is_the_plain_mcap_writers_byte_for_byte(tmp_path, monkeypatch, compression):
    paths = []
    for packed in (True, False):
        if not packed:
            monkeypatch.setattr(bag_writer, "pack_chunk_indexes", lambda writer: None)
        folder = tmp_path / ("packed" if packed else "plain")
        folder.mkdir()
        # Enough chunks for several compressed blocks of index records and an open one.
        with BagWriter(folder / "run.mcap", chunk_size=1024, compression=compression) as w:
            assert (w.chunk_index_bytes is not None) == packed
            w.add_metadata("gra_sil.test", {"k": "v"})
            _write_steps(w, range(800), np.random.default_rng(5))
            w.add_attachment("a.bin", b"xyz", log_time_ns=0, create_time_ns=0)
        paths.append(folder / "run.mcap")
    assert filecmp.cmp(*paths, shallow=False)
    with paths[0].open("rb") as f:
        summary = make_reader(f).get_summary()
    assert len(summary.chunk_indexes) == summary.statistics.chunk_count > 1000
    starts = [c.chunk_start_offset for c in summary.chunk_indexes]
    assert starts == sorted(starts)


def test_rosbags_finds_every_message_through_the_packed_index(tmp_path):
    from rosbags.rosbag2 import Reader

    path = tmp_path / "run.mcap"
    with BagWriter(path, chunk_size=1024) as writer:
        _write_steps(writer, range(500), np.random.default_rng(3))
    with Reader(path) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == dict.fromkeys(TOPICS, 500)
        times = [t for _, t, _ in reader.messages()]
    assert len(times) == 500 * len(TOPICS)
    assert times == sorted(times)


def test_the_stand_in_is_only_installed_on_a_fresh_writer():
    class Fresh:
        _Writer__chunk_indices: list = []

    class Started:
        _Writer__chunk_indices = [object()]

    assert isinstance(pack_chunk_indexes(Fresh()), PackedChunkIndexes)
    assert pack_chunk_indexes(Started()) is None  # indexes already taken: leave them
    assert pack_chunk_indexes(object()) is None  # another mcap version: leave it
