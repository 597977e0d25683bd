"""MCAP bags of gra-sil runs: a rosbag2-compatible writer and a fast, crash-tolerant reader.

Writing (:class:`BagWriter`) goes through ``mcap.writer.Writer`` directly so the file carries
what rosbag2's MCAP storage plugin writes and ``mcap_ros2`` leaves out: profile ``ros2``,
``ros2msg`` schemas with the full, dependency-expanded message definition, ``cdr`` message
encoding, per-channel ``offered_qos_profiles`` (rosbag2 YAML, metadata version 9) and
``topic_type_hash`` (RIHS01, read from the installed ``<share>/<pkg>/msg/<Type>.json``), and a
closing ``rosbag2`` metadata record with ``serialized_metadata``. Log and publish times are the
simulated time in nanoseconds. Chunks are small (64 KiB) and every finished chunk goes straight
to the operating system, so a process killed with ``kill -9`` loses at most the chunk in
progress.

Reading (:func:`read_bag`) needs neither rclpy nor the writing code. It parses MCAP records
itself in one forward pass (no summary section needed, hence truncated files work), takes the
message offsets of each chunk from the Message Index records that follow it when they are there
(walking record by record only what no index covers), and decodes
``std_msgs/msg/Float64MultiArray`` payloads in bulk. For every distinct header shape the CDR
header (layout labels, sizes, sequence lengths) is parsed once with a scalar parser; all
messages of the same length are then copied as rows of one array, their headers compared with
the parsed one as masked uint32 words (alignment padding is masked out, since rclpy leaves it
uninitialised), and the float64 columns viewed in place. Alignment rule used (classic OMG CDR,
which ROS 2's Fast CDR writes as XCDR1): a primitive of size ``s`` starts at a multiple of ``s``
counted from the first byte after the 4-byte encapsulation header. Other message types are kept
as raw CDR payloads, decodable on demand.
"""

from __future__ import annotations

import io
import mmap
import os
import re
import struct
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gra_contract.cdr import CdrError, parse_header

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
FLOAT64_MULTIARRAY = "std_msgs/msg/Float64MultiArray"
#: rosbag2 metadata version written (Jazzy).
ROSBAG2_METADATA_VERSION = 9
DEFAULT_CHUNK_SIZE = 64 * 1024
GRA_PREFIX = "/gra/"

_MAGIC = b"\x89MCAP0\r\n"
_SEPARATOR = "=" * 80
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 "
    "string wstring".split()
)
# rmw's "infinite" duration as rosbag2 records it ({sec: 9223372036, nsec: 854775807}).
_INFINITE_NS = 9223372036854775807

# MCAP opcodes (MCAP specification, "Records").
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_ATTACHMENT, _OP_STATISTICS, _OP_METADATA = 7, 9, 11, 12
_TOP_LEVEL_PARSED = frozenset(
    (_OP_HEADER, _OP_SCHEMA, _OP_CHANNEL, _OP_ATTACHMENT, _OP_STATISTICS, _OP_METADATA)
)
_REC = struct.Struct("<BQ")
# Message record body: channel_id u16, sequence u32, log_time u64, publish_time u64, data.
_MSG_HEAD = 2 + 4 + 8 + 8
_CHUNK_HEAD = struct.Struct("<QQQIL")
# Records are decoded in batches of about this many bytes, bounding the index arrays' memory.
_BATCH_BYTES = 16 * 2**20


class BagError(ValueError):
    """A bag cannot be written or read as asked (bad file, missing topics, bad arguments)."""


# ---------------------------------------------------------------------------------------------
# Message definitions and type hashes from the installed interface packages
# ---------------------------------------------------------------------------------------------


def _normalise_type(msgtype: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, Type)``."""
    parts = msgtype.strip("/").split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagError(f"message type {msgtype!r} is not of the form 'pkg/msg/Type'")


def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return [Path(p) / "share" for p in dict.fromkeys(prefixes)]


def _interface_file(pkg: str, name: str, suffix: str) -> Path | None:
    for share in _share_dirs():
        candidate = share / pkg / "msg" / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def _msg_dependencies(text: str, pkg: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text as ``pkg/Type``, in order of appearance.

    Constants can only have primitive types, so the first token of each line decides.
    """
    deps: list[str] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or line.startswith("---"):
            continue
        base = re.split(r"[\[<\s]", line, maxsplit=1)[0]
        if base in _PRIMITIVES:
            continue
        dep = "/".join(_normalise_type(base if "/" in base else f"{pkg}/{base}"))
        if dep not in deps:
            deps.append(dep)
    return deps


def message_definition(msgtype: str) -> str:
    """Full ``ros2msg`` definition text of ``msgtype`` as rosbag2 stores it in MCAP schemas.

    The type's own ``.msg`` text comes first; every message type it uses, directly or not,
    follows once, depth first, each introduced by a line of 80 ``=`` and ``MSG: pkg/Type``.

    Raises
    ------
    BagError
        If a ``.msg`` file is not found under ``$AMENT_PREFIX_PATH`` or ``sys.prefix``.
    """
    seen: set[str] = set()

    def expand(pkg: str, name: str) -> str:
        path = _interface_file(pkg, name, ".msg")
        if path is None:
            raise BagError(f"no .msg definition installed for {pkg}/msg/{name}")
        text = path.read_text()
        out = text
        for dep in _msg_dependencies(text, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            dpkg, dname = _normalise_type(dep)
            out += f"\n{_SEPARATOR}\nMSG: {dep}\n" + expand(dpkg, dname)
        return out

    pkg, name = _normalise_type(msgtype)
    seen.add(f"{pkg}/{name}")
    return expand(pkg, name)


def type_hash(msgtype: str) -> str:
    """The RIHS01 type hash of ``msgtype`` from its installed type description, or ``''``."""
    pkg, name = _normalise_type(msgtype)
    path = _interface_file(pkg, name, ".json")
    if path is None:
        return ""
    try:
        hashes = yaml.safe_load(path.read_text()).get("type_hashes", [])
    except (OSError, yaml.YAMLError, AttributeError):
        return ""
    wanted = f"{pkg}/msg/{name}"
    return next((h["hash_string"] for h in hashes if h.get("type_name") == wanted), "")


# ---------------------------------------------------------------------------------------------
# QoS profiles as rosbag2 records them
# ---------------------------------------------------------------------------------------------


def _policy_name(value: Any) -> str:
    return str(getattr(value, "name", value)).lower()


def _duration(value: Any) -> dict[str, int]:
    ns = getattr(value, "nanoseconds", value)
    ns = _INFINITE_NS if ns is None else int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_profile_dict(qos: Any) -> dict[str, Any]:
    """One offered QoS profile in rosbag2's YAML form (metadata version 9).

    Accepts an ``rclpy.qos.QoSProfile`` (read by attribute, so rclpy is not imported here) or
    a mapping with the same keys, whose policies may be names such as ``'keep_all'``.
    """
    get = qos.get if isinstance(qos, Mapping) else lambda key, default=None: getattr(
        qos, key, default
    )
    return {
        "history": _policy_name(get("history", "keep_last")),
        "depth": int(get("depth", 0) or 0),
        "reliability": _policy_name(get("reliability", "reliable")),
        "durability": _policy_name(get("durability", "volatile")),
        "deadline": _duration(get("deadline", 0)),
        "lifespan": _duration(get("lifespan", 0)),
        "liveliness": _policy_name(get("liveliness", "automatic")),
        "liveliness_lease_duration": _duration(get("liveliness_lease_duration", 0)),
        "avoid_ros_namespace_conventions": bool(get("avoid_ros_namespace_conventions", False)),
    }


def _default_qos(topic: str) -> Any:
    try:
        from gra_ros.messages import qos_for_topic

        return qos_for_topic(topic)
    except (ImportError, ValueError):
        # rosbag2's own default offer: reliable, keep-last 10, volatile.
        return {"history": "keep_last", "depth": 10}


# ---------------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------------


class _DirectSink:
    """Unbuffered file sink: the mcap writer hands over whole records, which go to the kernel
    at once, so nothing finished is left in a user-space buffer when the process dies."""

    def __init__(self, path: Path, overwrite: bool) -> None:
        flags = os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC | (os.O_TRUNC if overwrite else os.O_EXCL)
        try:
            self._fd = os.open(path, flags, 0o644)
        except FileExistsError:
            raise BagError(f"bag {path} already exists (pass overwrite=True)") from None
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        return None

    def close(self, fsync: bool = True) -> None:
        if self._fd >= 0:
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
        self._sink = _DirectSink(self.path, overwrite)
        self._writer = Writer(self._sink, chunk_size=chunk_size, compression=kinds[compression])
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
        qos: Any = None,
        definition: str | None = None,
    ) -> int:
        """Create the channel of ``(topic, msgtype)`` if needed and return its id.

        ``qos`` is one profile or a sequence of them (QoSProfile or mapping, see
        :func:`qos_profile_dict`); by default the contract's profile for the topic.
        ``definition`` overrides the definition text looked up with :func:`message_definition`.
        """
        self._check_open()
        if not topic.startswith("/"):
            raise BagError(f"topic {topic!r} must be an absolute name starting with '/'")
        pkg, name = _normalise_type(msgtype)
        full_type = f"{pkg}/msg/{name}"
        key = (topic, full_type)
        info = self._channels.get(key)
        if info is not None:
            return info.channel_id
        schema_id = self._schemas.get(full_type)
        if schema_id is None:
            text = definition if definition is not None else message_definition(full_type)
            schema_id = self._writer.register_schema(
                name=full_type, encoding=SCHEMA_ENCODING, data=text.encode()
            )
            self._schemas[full_type] = schema_id
        profiles = _default_qos(topic) if qos is None else qos
        if isinstance(profiles, Mapping) or not isinstance(profiles, Sequence):
            profiles = [profiles]
        qos_yaml = yaml.safe_dump([qos_profile_dict(p) for p in profiles], sort_keys=False)
        digest = type_hash(full_type)
        metadata = {"offered_qos_profiles": qos_yaml}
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
        """
        self._check_open()
        key = (topic, msgtype)
        info = self._channels.get(key)
        if info is None:
            pkg, name = _normalise_type(msgtype)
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

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (e.g. ``'gra_sil/scenario'``); values must be strings.

        Serialise structured values yourself (``yaml.safe_dump``) so readers get them verbatim.
        """
        self._check_open()
        if not name:
            raise BagError("metadata record name must not be empty")
        bad = {k: type(v).__name__ for k, v in data.items() if not isinstance(v, str)}
        if bad or not all(isinstance(k, str) for k in data):
            raise BagError(f"metadata {name!r} needs str keys and values; non-str: {bad}")
        self._writer.add_metadata(name, dict(data))

    def add_attachment(
        self, name: str, data: bytes, media_type: str = "application/octet-stream"
    ) -> None:
        """Attach a file (e.g. the plant matrices as ``.npz`` bytes) at the latest log time."""
        self._check_open()
        if not name:
            raise BagError("attachment name must not be empty")
        self._writer.add_attachment(
            create_time=time.time_ns(),
            log_time=self._last_ns,
            name=name,
            media_type=media_type,
            data=bytes(data),
        )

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
    def message_count(self) -> int:
        return sum(self.counts.values())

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

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------
# Reader
# ---------------------------------------------------------------------------------------------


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

    def decode(self, index: int | None = None, *, backend: str = "mcap_ros2") -> Any:
        """Decode message ``index`` (all messages when ``None``).

        ``backend='mcap_ros2'`` decodes from the definition stored in the bag (no ROS needed);
        ``'rclpy'`` deserialises into the installed message class.
        """
        if backend == "rclpy":
            import importlib

            from rclpy.serialization import deserialize_message

            pkg, name = _normalise_type(self.msgtype)
            cls = getattr(importlib.import_module(f"{pkg}.msg"), name)

            def fn(b: bytes) -> Any:
                return deserialize_message(b, cls)

        elif backend == "mcap_ros2":
            if self._decoder is None:
                from mcap_ros2._dynamic import generate_dynamic

                self._decoder = generate_dynamic(self.msgtype, self.definition)[self.msgtype]
            fn = self._decoder
        else:
            raise BagError(f"unknown decode backend {backend!r}")
        if index is None:
            return [fn(p) for p in self.payloads]
        return fn(self.payloads[index])


@dataclass
class Attachment:
    name: str
    media_type: str
    data: bytes
    log_time_ns: int
    create_time_ns: int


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


def _rows(buf: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """Copy ``buf[s : s + width]`` for every ``s`` in ``starts`` into an (n, width) array.

    Indexing the first axis of a sliding-window view copies each row as one block, which is
    far cheaper than gathering every byte with its own index.
    """
    return np.lib.stride_tricks.sliding_window_view(buf, width)[starts]


def _column(rows: np.ndarray, start: int, dtype: str) -> np.ndarray:
    """Little-endian field of ``dtype`` at byte ``start`` of every row."""
    size = np.dtype(dtype).itemsize
    return np.ascontiguousarray(rows[:, start : start + size]).view(dtype).ravel()


@dataclass
class _TopicParts:
    msgtype: str
    layout_fields: tuple[str, ...] | None = None
    rows: list[np.ndarray] = field(default_factory=list)
    log: list[np.ndarray] = field(default_factory=list)
    pub: list[np.ndarray] = field(default_factory=list)
    payloads: list[bytes] = field(default_factory=list)
    count: int = 0


class _BagScanner:
    """One forward pass over the records of an MCAP file, chunk contents included.

    Chunk contents are copied into a batch buffer as *segments*. Message offsets come from the
    Message Index records that follow each chunk where present; only the stretches of a segment
    that no index covers (schema and channel records, or a whole chunk whose indexes were cut
    off) are walked record by record. A segment whose indexes disagree with its contents is
    walked in full, so the indexes speed things up but are never trusted blindly.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.profile = ""
        self.library = ""
        self.schemas: dict[int, tuple[str, str, str]] = {}  # id -> (name, encoding, text)
        self.channels: dict[int, tuple[str, str, int]] = {}  # id -> (topic, encoding, schema)
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, Attachment] = {}
        self.parts: dict[str, _TopicParts] = {}
        self.truncated = True
        self.expected_count: int | None = None
        self.orphans = 0
        self._reset_batch()

    def _reset_batch(self, capacity: int = 0) -> None:
        # Preallocated, reused and filled by slice assignment: growing a bytearray chunk by
        # chunk costs more in reallocations than the copies themselves. Reuse is safe because
        # decoding copies everything it keeps out of the batch.
        if capacity == 0 or len(getattr(self, "_batch", b"")) < capacity:
            self._batch = bytearray(capacity)
        self._fill = 0
        self._seg_start: list[int] = []
        self._seg_end: list[int] = []
        self._idx_blobs: list[bytes | memoryview] = []
        self._idx_seg: list[int] = []
        self._index_target: int | None = None  # segment the next Message Index records belong to

    def release(self) -> None:
        """Forget batch state, including slices into the caller's buffer."""
        self._reset_batch()

    # -- record level ------------------------------------------------------------------------

    def scan(self, data: memoryview) -> None:
        size = len(data)
        if size < len(_MAGIC) or bytes(data[: len(_MAGIC)]) != _MAGIC:
            raise BagError(f"{self.path} is not an MCAP file (it does not start with MCAP magic)")
        pos = len(_MAGIC)
        while pos + 9 <= size:
            op, length = _REC.unpack_from(data, pos)
            end = pos + 9 + length
            if end > size:
                break
            if op == _OP_MESSAGE_INDEX:
                # channel_id u16 and a u32 byte count precede the (log_time, offset) u64 pairs
                if self._index_target is not None and length > 6:
                    self._idx_blobs.append(data[pos + 15 : end])
                    self._idx_seg.append(self._index_target)
            elif op == _OP_CHUNK:
                if not self._chunk(data[pos + 9 : end]):
                    break
            elif op == _OP_FOOTER:
                self.truncated = bytes(data[end : end + len(_MAGIC)]) != _MAGIC
                break
            else:
                self._index_target = None
                if op == _OP_MESSAGE:
                    self._add_segment(data[pos:end])
                elif op in _TOP_LEVEL_PARSED:
                    self._record(op, data[pos + 9 : end])
            pos = end
        self._flush_batch()

    def _record(self, op: int, body: bytes | memoryview) -> None:
        from mcap import records as rec
        from mcap.data_stream import ReadDataStream

        stream = ReadDataStream(io.BytesIO(body))
        if op == _OP_SCHEMA:
            s = rec.Schema.read(stream)
            self.schemas[s.id] = (s.name, s.encoding, bytes(s.data).decode("utf-8", "replace"))
        elif op == _OP_CHANNEL:
            c = rec.Channel.read(stream)
            self.channels[c.id] = (c.topic, c.message_encoding, c.schema_id)
        elif op == _OP_HEADER:
            h = rec.Header.read(stream)
            self.profile, self.library = h.profile, h.library
        elif op == _OP_METADATA:
            m = rec.Metadata.read(stream)
            self.metadata[m.name] = dict(m.metadata)
        elif op == _OP_ATTACHMENT:
            a = rec.Attachment.read(stream)
            self.attachments[a.name] = Attachment(
                a.name, a.media_type, bytes(a.data), a.log_time, a.create_time
            )
        elif op == _OP_STATISTICS:
            self.expected_count = rec.Statistics.read(stream).message_count

    def _chunk(self, body: memoryview) -> bool:
        """Queue one chunk's records; False when it is damaged (the end of usable data)."""
        self._index_target = None
        if len(body) < _CHUNK_HEAD.size:
            return False
        _, _, usize, _, clen = _CHUNK_HEAD.unpack_from(body, 0)
        p = _CHUNK_HEAD.size
        compression = bytes(body[p : p + clen]).decode("ascii", "replace")
        p += clen
        if p + 8 > len(body):
            return False
        (rlen,) = struct.unpack_from("<Q", body, p)
        p += 8
        if p + rlen > len(body):
            return False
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
            return False
        if len(records) != usize:
            return False
        self._index_target = self._add_segment(records)
        return True

    def _add_segment(self, records: bytes | memoryview) -> int:
        size = len(records)
        if self._fill + size > len(self._batch):
            self._flush_batch()
            self._reset_batch(max(_BATCH_BYTES, size))
        base = self._fill
        self._batch[base : base + size] = records
        self._fill = base + size
        self._seg_start.append(base)
        self._seg_end.append(self._fill)
        return len(self._seg_start) - 1

    def _walk(self, buf: bytearray, pos: int, end: int, found: list[int]) -> None:
        """Sequentially walk records in ``[pos, end)``, noting messages, parsing the rest."""
        unpack = _REC.unpack_from
        append = found.append
        while pos + 9 <= end:
            op, length = unpack(buf, pos)
            nxt = pos + 9 + length
            if nxt > end:
                return
            if op == _OP_MESSAGE:
                append(pos)
            elif op in _TOP_LEVEL_PARSED:
                self._record(op, bytes(buf[pos + 9 : nxt]))
            pos = nxt

    def _message_offsets(self, buf: np.ndarray) -> np.ndarray:
        """Offsets of all message records of the batch, in file order."""
        seg_start = np.asarray(self._seg_start, dtype=np.int64)
        seg_end = np.asarray(self._seg_end, dtype=np.int64)
        nseg = seg_start.size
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
        bad = np.zeros(nseg, dtype=bool)
        inside = (offs >= seg_start[seg]) & (offs + 9 <= seg_end[seg])
        bad[seg[~inside]] = True
        offs, seg = offs[inside], seg[inside]
        ends = offs + 9
        if offs.size:
            bad[seg[buf[offs] != _OP_MESSAGE]] = True
            ends = offs + 9 + _column(_rows(buf, offs + 1, 8), 0, "<u8").astype(np.int64)
            same = seg[1:] == seg[:-1]
            bad[seg[:-1][same & (ends[:-1] > offs[1:])]] = True
            bad[seg[ends > seg_end[seg]]] = True
        good = ~bad[seg]
        offs, seg, ends = offs[good], seg[good], ends[good]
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
        covered = np.zeros(nseg, dtype=bool)
        covered[seg] = True
        gaps += zip(seg_start[~covered].tolist(), seg_end[~covered].tolist(), strict=True)
        found: list[int] = []
        for start, stop in sorted(gaps):
            self._walk(self._batch, start, stop, found)
        if not found:
            return offs
        return np.sort(np.concatenate([offs, np.asarray(found, dtype=np.int64)]))

    # -- bulk decoding -----------------------------------------------------------------------

    def _flush_batch(self) -> None:
        if not self._seg_start:
            return
        buf = np.frombuffer(self._batch, dtype=np.uint8, count=self._fill)
        offs = self._message_offsets(buf)
        self._reset_batch(len(self._batch))
        if not offs.size:
            return
        heads = _rows(buf, offs, 9 + _MSG_HEAD)
        length = _column(heads, 1, "<u8").astype(np.int64)
        chan = _column(heads, 9, "<u2")
        log = _column(heads, 15, "<u8").astype(np.int64)
        pub = _column(heads, 23, "<u8").astype(np.int64)
        start = offs + 9 + _MSG_HEAD
        dlen = length - _MSG_HEAD
        for cid in np.unique(chan):
            sel = np.flatnonzero(chan == cid)
            info = self.channels.get(int(cid))
            if info is None:
                self.orphans += sel.size
                continue
            topic, encoding, schema_id = info
            name = self.schemas.get(schema_id, ("",))[0]
            parts = self.parts.setdefault(topic, _TopicParts(name))
            parts.count += sel.size
            if name == FLOAT64_MULTIARRAY and encoding == MESSAGE_ENCODING:
                self._decode_arrays(topic, parts, buf, start[sel], dlen[sel])
            else:
                parts.payloads.extend(
                    buf[s : s + n].tobytes()
                    for s, n in zip(start[sel].tolist(), dlen[sel].tolist(), strict=True)
                )
            parts.log.append(log[sel])
            parts.pub.append(pub[sel])

    def _decode_arrays(
        self, topic: str, parts: _TopicParts, buf: np.ndarray, start: np.ndarray, dlen: np.ndarray
    ) -> None:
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
            rows = _rows(buf, start[cand], layout.data_pos + 8 * layout.n)
            head = rows.view("<u4")[:, : layout.data_pos // 4]
            same_mask = ((head & layout.mask) == layout.ref).all(axis=1)
            values = rows[:, layout.data_pos :].view(layout.dtype)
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

    # -- result ------------------------------------------------------------------------------

    def result(self) -> BagData:
        topics = {info[0] for info in self.channels.values()}
        if not any(t.startswith(GRA_PREFIX) or t == GRA_PREFIX.rstrip("/") for t in topics):
            state = "truncated " if self.truncated else ""
            found = ", ".join(sorted(topics)) or "none"
            raise BagError(f"{state}bag {self.path} has no /gra topics (topics found: {found})")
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
                text = next((s[2] for s in self.schemas.values() if s[0] == parts.msgtype), "")
                raw[topic] = RawTopic(topic, parts.msgtype, text, parts.payloads, log)
        for topic, _, schema_id in self.channels.values():
            if topic not in counts:
                counts[topic] = 0
                name = self.schemas.get(schema_id, ("",))[0]
                if name == FLOAT64_MULTIARRAY:
                    arrays[topic] = TopicArray(
                        topic, (), np.empty((0, 0)), np.empty(0, np.int64), np.empty(0, np.int64)
                    )
        return BagData(
            path=self.path,
            profile=self.profile,
            library=self.library,
            arrays=arrays,
            raw=raw,
            metadata=self.metadata,
            attachments=self.attachments,
            counts=counts,
            truncated=self.truncated,
            expected_count=None if self.truncated else self.expected_count,
        )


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
    p = Path(path)
    if not p.is_file():
        raise BagError(f"bag {p} does not exist or is not a file")
    scanner = _BagScanner(p)
    with open(p, "rb") as fh:
        if os.fstat(fh.fileno()).st_size == 0:
            raise BagError(f"{p} is not an MCAP file (it is empty)")
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mapped:
            view = memoryview(mapped)
            try:
                scanner.scan(view)
            finally:
                scanner.release()  # drop every slice of the map before it closes
                view.release()
    return scanner.result()
