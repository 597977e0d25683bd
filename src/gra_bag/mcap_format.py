"""The parts of the MCAP format and of rosbag2's ``ros2`` profile that the bag layer uses.

Record layout, from the MCAP specification ("Records"): every record is an opcode (u8) and a
body length (u64), then the body; the file starts and ends with :data:`MCAP_MAGIC`.  The bag
layer parses the records it needs speed for itself (messages, chunks, message indexes) and
leaves the others to the ``mcap`` library's record classes.
"""

from __future__ import annotations

import struct

#: The 8 bytes every MCAP file starts and ends with.
MCAP_MAGIC = b"\x89MCAP0\r\n"

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
FLOAT64_MULTIARRAY = "std_msgs/msg/Float64MultiArray"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_ATTACHMENT, OP_STATISTICS, OP_METADATA = 7, 9, 11, 12
#: Top-level records parsed with the ``mcap`` library's record classes.
LIBRARY_PARSED = frozenset(
    (OP_HEADER, OP_SCHEMA, OP_CHANNEL, OP_ATTACHMENT, OP_STATISTICS, OP_METADATA)
)

#: Record prefix: opcode u8, body length u64.
RECORD = struct.Struct("<BQ")
#: Message record body before the payload: channel_id u16, sequence u32, log_time u64,
#: publish_time u64.
MESSAGE_HEAD = 2 + 4 + 8 + 8
#: Chunk record body before the compression name: message_start_time u64, message_end_time u64,
#: uncompressed_size u64, uncompressed_crc u32, compression name length u32.
CHUNK_HEAD = struct.Struct("<QQQIL")
#: Message Index record body before its (log_time, offset) u64 pairs: channel_id u16 and the
#: pairs' byte count u32.
MESSAGE_INDEX_HEAD = 2 + 4


def is_mcap(head: bytes) -> bool:
    """Whether the first bytes of a file (at least 8) are the MCAP magic."""
    return bytes(head[: len(MCAP_MAGIC)]) == MCAP_MAGIC
