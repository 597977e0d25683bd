"""Writing a run to an MCAP file in the layout rosbag2's MCAP storage plugin writes.

:class:`BagWriter` goes through ``mcap.writer.Writer`` directly so the file carries what
rosbag2 writes and ``mcap_ros2`` leaves out: profile ``ros2``, ``ros2msg`` schemas with the
full, dependency-expanded message definition (:mod:`gra_bag.msgdefs`), ``cdr`` message
encoding, per-channel ``offered_qos_profiles`` (rosbag2 YAML, metadata version 9, from
:mod:`gra_bag.qos`) and ``topic_type_hash`` (RIHS01), and a closing ``rosbag2`` metadata record
with ``serialized_metadata``.  Log and publish times are the simulated time in nanoseconds.
Chunks are small (64 KiB) and every finished chunk goes straight to the operating system, so a
process killed with ``kill -9`` loses at most the chunk in progress (and
:func:`gra_bag.repair.repair_bag` rewrites such a file into a complete one).  The index of the
finished chunks, which the summary needs at the close, is kept as compressed record bytes
(:mod:`gra_bag.chunk_index`), about 75 bytes per chunk, so the writer's memory hardly grows
with the run.

A full file system does not cost the bag its summary: the writer keeps disk space allocated
beyond what it has written (``fallocate`` with ``FALLOC_FL_KEEP_SIZE``, so the file's size is
unchanged), enough for the chunk in progress, the summary, the footer and the closing metadata.
When that space can no longer be extended, :meth:`BagWriter.write` raises
:class:`BagFullError` after taking the message; :meth:`BagWriter.close` then completes the file
in the reserve.
"""

from __future__ import annotations

import ctypes
import errno
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from gra_bag.chunk_index import pack_chunk_indexes
from gra_bag.errors import BagError
from gra_bag.mcap_format import MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING
from gra_bag.msgdefs import message_definition, normalise_type, type_hash
from gra_bag.qos import offered_qos_yaml
from gra_contract.qos import QosSpec

#: rosbag2 metadata version written (Jazzy).
ROSBAG2_METADATA_VERSION = 9
DEFAULT_CHUNK_SIZE = 64 * 1024


#: Reservations grow by this much beyond what is needed, to save system calls.
RESERVE_STEP = 1024 * 1024
_FALLOC_FL_KEEP_SIZE, _FALLOC_FL_PUNCH_HOLE = 1, 2


class BagFullError(BagError):
    """The bag's file system is full: the writer takes no more messages; :meth:`BagWriter.close`
    still completes the file in the space kept in reserve."""


def reserve_bytes(chunk_size: int, written: int) -> int:
    """Space kept allocated past byte ``written``: what closing the bag may still write.

    Up to two chunks (one in progress may pass the chunk size by a message), 64 KiB for the
    closing metadata records and the summary's fixed part, and 1/64 of the file for its chunk
    indexes (about 150 bytes per 64 KiB chunk).
    """
    return 2 * chunk_size + 64 * 1024 + written // 64


def _load_fallocate() -> Callable[[int, int, int, int], int] | None:
    """``fallocate(2)`` returning 0 or the errno; ``None`` where libc has none (not Linux)."""
    try:
        func = ctypes.CDLL(None, use_errno=True).fallocate
    except (OSError, AttributeError):
        return None
    func.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int64, ctypes.c_int64]
    func.restype = ctypes.c_int

    def call(fd: int, mode: int, offset: int, length: int) -> int:
        return 0 if func(fd, mode, offset, length) == 0 else ctypes.get_errno()

    return call


_FALLOCATE = _load_fallocate()


class _DirectSink:
    """Unbuffered file sink: the mcap writer hands over whole records, which go to the kernel
    at once, so nothing finished is left in a user-space buffer when the process dies.

    It keeps ``reserve(position)`` bytes allocated beyond the write position (where the file
    system supports ``fallocate``); when the reservation cannot grow, :attr:`full` is set and
    the writes go on into the reserve.
    """

    def __init__(self, path: Path, overwrite: bool, reserve: Callable[[int], int]) -> None:
        flags = os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC | (os.O_TRUNC if overwrite else os.O_EXCL)
        try:
            self._fd = os.open(path, flags, 0o644)
        except FileExistsError:
            raise BagError(f"bag {path} already exists (pass overwrite=True)") from None
        self.path = path
        self._pos = 0
        self._reserve = reserve
        self._allocated = 0
        self._reserving = _FALLOCATE is not None
        #: The file system refused more space: only the reserve is left.
        self.full = False
        try:
            self._ensure(0)
            if self.full:
                raise BagFullError(f"bag {path}: no space on its file system for even an empty "
                                   f"bag ({reserve(0) // 1024} KiB)")
        except BaseException:
            self.close(fsync=False)
            path.unlink(missing_ok=True)
            raise

    def _ensure(self, end: int) -> None:
        """Have the file's blocks allocated to ``end`` plus the reserve, or set :attr:`full`."""
        need = end + self._reserve(end)
        if not self._reserving or self.full or need <= self._allocated:
            return
        for target in (need + RESERVE_STEP, need):
            err = _FALLOCATE(self._fd, _FALLOC_FL_KEEP_SIZE, self._allocated,
                             target - self._allocated)
            if err == 0:
                self._allocated = target
                return
            if err != errno.ENOSPC:  # not supported here: write without a reserve
                self._reserving = err not in (errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL)
                if self._reserving:
                    raise OSError(err, f"fallocate: {os.strerror(err)}", str(self.path))
                return
        self.full = True

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        self._ensure(self._pos + len(view))
        try:
            while view:
                written = os.write(self._fd, view)
                view = view[written:]
        except OSError as exc:
            if exc.errno != errno.ENOSPC:
                raise
            self.full = True  # without a reserve (or past it): this file is cut short
            raise BagFullError(f"bag {self.path}: no space left on its file system") from None
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        return None

    def close(self, fsync: bool = True) -> None:
        """Give back the reserve beyond the end, sync, close; idempotent."""
        if self._fd < 0:
            return
        if self._allocated > self._pos:
            punched = _FALLOCATE(self._fd, _FALLOC_FL_KEEP_SIZE | _FALLOC_FL_PUNCH_HOLE,
                                 self._pos, self._allocated - self._pos) == 0
            if not punched:
                os.ftruncate(self._fd, self._pos)  # frees the blocks past the size as well
        if fsync:
            os.fsync(self._fd)
        os.close(self._fd)
        self._fd = -1


@dataclass
class _ChannelInfo:
    channel_id: int
    topic: str
    msgtype: str
    qos_yaml: str
    type_hash: str
    count: int = 0
    sequence: int = 0


class BagWriter:
    """Write one run to an MCAP file that rosbag2, ``rosbags`` and the MCAP tools can open.

    Parameters
    ----------
    path : path
        The ``.mcap`` file to create.
    chunk_size : int
        Chunk size in bytes (default 64 KiB): the most a crash can lose.
    compression : {'lz4', 'zstd', 'none'}
        Chunk compression. lz4 (default) cuts a bag of 20-double vectors by about a third and
        decompresses several times faster than zstd, which saves ~10 % more space.
    overwrite : bool
        Replace an existing file instead of refusing.
    ros_distro : str
        Recorded in the ``rosbag2`` metadata record.

    Notes
    -----
    Channels are registered lazily, one per ``(topic, msgtype)``, on the first :meth:`write`
    (or explicitly with :meth:`register`, to give a QoS profile or a definition text).
    Not thread-safe: use one writer from one thread.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "lz4",
        overwrite: bool = False,
        ros_distro: str = "jazzy",
    ) -> None:
        from mcap.writer import CompressionType, Writer

        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                 "none": CompressionType.NONE}
        if compression not in kinds:
            raise BagError(f"compression {compression!r} is not one of {sorted(kinds)}")
        if not isinstance(chunk_size, int) or chunk_size < 1024:
            raise BagError(f"chunk_size {chunk_size!r} must be an int of at least 1024 bytes")
        self.path = Path(path)
        self.compression = compression
        self._ros_distro = ros_distro
        self._sink = _DirectSink(self.path, overwrite,
                                 lambda written: reserve_bytes(chunk_size, written))
        self._writer = Writer(self._sink, chunk_size=chunk_size, compression=kinds[compression])
        # The chunk index as compressed bytes, not 1.4 KiB of objects per chunk: the memory
        # would otherwise grow by 28 MiB in a 1,000 s run (gra_bag.chunk_index).
        self._chunk_indexes = pack_chunk_indexes(self._writer)
        self._writer.start(profile=PROFILE, library="gra-sil bag writer (mcap python)")
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], _ChannelInfo] = {}
        self._first_ns: int | None = None
        self._last_ns = 0
        self._closed = False

    # -- registration ------------------------------------------------------------------------

    def register(
        self,
        topic: str,
        msgtype: str,
        *,
        qos: QosSpec | Sequence[QosSpec] | None = None,
        definition: str | None = None,
        channel_metadata: Mapping[str, str] | None = None,
    ) -> int:
        """Create the channel of ``(topic, msgtype)`` if needed and return its id.

        ``qos`` is the profile offered, or several (:class:`gra_contract.qos.QosSpec`); by
        default the contract's profile of the topic (:func:`gra_bag.qos.offered_qos_yaml`).
        ``definition`` overrides the definition text looked up with
        :func:`gra_bag.msgdefs.message_definition`.  ``channel_metadata`` is a channel's
        metadata to keep as it is (a copy of another bag's); its ``offered_qos_profiles`` and
        ``topic_type_hash``, where present, replace those of ``qos`` and the installed type.
        """
        self._check_open()
        if not topic.startswith("/"):
            raise BagError(f"topic {topic!r} must be an absolute name starting with '/'")
        pkg, name = normalise_type(msgtype)
        full_type = f"{pkg}/msg/{name}"
        key = (topic, full_type)
        info = self._channels.get(key)
        if info is not None:
            return info.channel_id
        given = dict(channel_metadata or {})
        qos_yaml = given.get("offered_qos_profiles") or offered_qos_yaml(topic, qos)
        schema_id = self._schemas.get(full_type)
        if schema_id is None:
            text = definition if definition is not None else message_definition(full_type)
            schema_id = self._writer.register_schema(
                name=full_type, encoding=SCHEMA_ENCODING, data=text.encode()
            )
            self._schemas[full_type] = schema_id
        digest = given.get("topic_type_hash", type_hash(full_type))
        metadata = {**given, "offered_qos_profiles": qos_yaml}
        if digest:
            metadata["topic_type_hash"] = digest
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id, metadata=metadata
        )
        self._channels[key] = _ChannelInfo(channel_id, topic, full_type, qos_yaml, digest)
        return channel_id

    # -- data --------------------------------------------------------------------------------

    def write(
        self,
        topic: str,
        msgtype: str,
        data_cdr: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one CDR-serialised message (e.g. ``rclpy.serialization.serialize_message``).

        ``log_time_ns`` is the simulated time in ns; ``publish_time_ns`` defaults to it.

        Raises
        ------
        BagFullError
            When the file system is full: raised after the message that filled it (which is
            in the bag) and then for every further one (which is not).
        """
        self._check_open()
        self._check_space()
        key = (topic, msgtype)
        info = self._channels.get(key)
        if info is None:
            pkg, name = normalise_type(msgtype)
            info = self._channels.get((topic, f"{pkg}/msg/{name}"))
            if info is None:
                self.register(topic, msgtype)
                info = self._channels[(topic, f"{pkg}/msg/{name}")]
            self._channels[key] = info
        if len(data_cdr) < 4:
            raise BagError(f"CDR payload of {len(data_cdr)} bytes on {topic} lacks its header")
        log_time = int(log_time_ns)
        if log_time < 0:
            raise BagError(f"log time {log_time_ns} ns on {topic} is negative")
        publish = log_time if publish_time_ns is None else int(publish_time_ns)
        self._writer.add_message(
            channel_id=info.channel_id,
            log_time=log_time,
            data=data_cdr,
            publish_time=publish,
            sequence=info.sequence & 0xFFFFFFFF,
        )
        info.sequence += 1
        info.count += 1
        if self._first_ns is None or log_time < self._first_ns:
            self._first_ns = log_time
        self._last_ns = max(self._last_ns, log_time)
        self._check_space()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (e.g. ``'gra_sil.run'``); values must be strings.

        Serialise structured values yourself so readers get them verbatim, as
        :func:`gra_bag.runinfo.scenario_metadata` stores the scenario as one JSON text.
        Allowed on a full file system too: the reserve has room for a few small records (why
        the run ended, say).
        """
        self._check_open()
        if not name:
            raise BagError("metadata record name must not be empty")
        bad = {k: type(v).__name__ for k, v in data.items() if not isinstance(v, str)}
        if bad or not all(isinstance(k, str) for k in data):
            raise BagError(f"metadata {name!r} needs str keys and values; non-str: {bad}")
        self._writer.add_metadata(name, dict(data))

    def add_attachment(
        self, name: str, data: bytes, media_type: str = "application/octet-stream", *,
        log_time_ns: int | None = None, create_time_ns: int | None = None,
    ) -> None:
        """Attach a file (e.g. the plant matrices as ``.npz`` bytes).

        Its log time is the latest message's unless ``log_time_ns`` is given, its creation
        time now unless ``create_time_ns`` is.

        Raises
        ------
        BagFullError
            As :meth:`write` does.
        """
        self._check_open()
        self._check_space()
        if not name:
            raise BagError("attachment name must not be empty")
        self._writer.add_attachment(
            create_time=time.time_ns() if create_time_ns is None else int(create_time_ns),
            log_time=self._last_ns if log_time_ns is None else int(log_time_ns),
            name=name,
            media_type=media_type,
            data=bytes(data),
        )
        self._check_space()

    def flush(self) -> None:
        """Close the chunk in progress and hand it to the operating system."""
        self._check_open()
        self._writer.flush()

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        out: dict[str, int] = {}
        for info in {id(i): i for i in self._channels.values()}.values():
            out[info.topic] = out.get(info.topic, 0) + info.count
        return out

    @property
    def chunk_index_bytes(self) -> int | None:
        """Bytes held for the finished chunks' index (``None``: kept by ``mcap`` itself)."""
        return None if self._chunk_indexes is None else self._chunk_indexes.retained_bytes

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    @property
    def time_span(self) -> tuple[int | None, int | None]:
        """The first and last log time written (ns); ``(None, None)`` before any message."""
        return (None, None) if self._first_ns is None else (self._first_ns, self._last_ns)

    def _rosbag2_metadata(self) -> str:
        start = self._first_ns or 0
        duration = self._last_ns - start if self._first_ns is not None else 0
        total = self.message_count
        topics = [
            {
                "topic_metadata": {
                    "name": info.topic,
                    "type": info.msgtype,
                    "serialization_format": MESSAGE_ENCODING,
                    "offered_qos_profiles": info.qos_yaml,
                    "type_description_hash": info.type_hash,
                },
                "message_count": info.count,
            }
            for info in {id(i): i for i in self._channels.values()}.values()
        ]
        doc = {
            "version": ROSBAG2_METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [
                {
                    "path": self.path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": total,
                }
            ],
            "custom_data": {},
            "ros_distro": self._ros_distro,
        }
        return yaml.safe_dump(doc, sort_keys=False)

    def close(self) -> None:
        """Write the ``rosbag2`` record, the summary and the footer; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.add_metadata("rosbag2", {"serialized_metadata": self._rosbag2_metadata()})
            self._writer.finish()
        finally:
            self._sink.close()

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.path} is already closed")

    @property
    def full(self) -> bool:
        """The file system is full: the bag takes no more messages (it can still be closed)."""
        return self._sink.full

    def _check_space(self) -> None:
        if self._sink.full:
            raise BagFullError(
                f"no space left on the file system of {self.path}: recording stopped at "
                f"t = {self._last_ns / 1e9:g} s after {self.message_count} messages; the bag "
                f"is closed in the space kept for it")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
