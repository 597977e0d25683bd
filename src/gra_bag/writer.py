"""Writing a run to an MCAP file in the layout rosbag2's MCAP storage plugin writes.

:class:`BagWriter` goes through ``mcap.writer.Writer`` directly so the file carries what
rosbag2 writes and ``mcap_ros2`` leaves out: profile ``ros2``, ``ros2msg`` schemas with the
full, dependency-expanded message definition (:mod:`gra_bag.msgdefs`), ``cdr`` message
encoding, per-channel ``offered_qos_profiles`` (rosbag2 YAML, metadata version 9, from
:mod:`gra_bag.qos`) and ``topic_type_hash`` (RIHS01), and a closing ``rosbag2`` metadata record
with ``serialized_metadata``.  Log and publish times are the simulated time in nanoseconds.
Chunks are small (64 KiB) and every finished chunk goes straight to the operating system, so a
process killed with ``kill -9`` loses at most the chunk in progress.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from gra_bag.errors import BagError
from gra_bag.mcap_format import MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING
from gra_bag.msgdefs import message_definition, normalise_type, type_hash
from gra_bag.qos import offered_qos_yaml
from gra_contract.qos import QosSpec

#: rosbag2 metadata version written (Jazzy).
ROSBAG2_METADATA_VERSION = 9
DEFAULT_CHUNK_SIZE = 64 * 1024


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
        qos: QosSpec | Sequence[QosSpec] | None = None,
        definition: str | None = None,
    ) -> int:
        """Create the channel of ``(topic, msgtype)`` if needed and return its id.

        ``qos`` is the profile offered, or several (:class:`gra_contract.qos.QosSpec`); by
        default the contract's profile of the topic (:func:`gra_bag.qos.offered_qos_yaml`).
        ``definition`` overrides the definition text looked up with
        :func:`gra_bag.msgdefs.message_definition`.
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
        qos_yaml = offered_qos_yaml(topic, qos)  # checked before anything is written
        schema_id = self._schemas.get(full_type)
        if schema_id is None:
            text = definition if definition is not None else message_definition(full_type)
            schema_id = self._writer.register_schema(
                name=full_type, encoding=SCHEMA_ENCODING, data=text.encode()
            )
            self._schemas[full_type] = schema_id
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

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (e.g. ``'gra_sil.run'``); values must be strings.

        Serialise structured values yourself so readers get them verbatim, as
        :func:`gra_bag.runinfo.scenario_metadata` stores the scenario as one JSON text.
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
