"""The wire format of contract vectors: ``std_msgs/msg/Float64MultiArray`` in CDR.

ROS 2 with Fast DDS serialises messages as classic OMG CDR (XCDR1): a 4-byte encapsulation
header (``00 01 00 00`` for little-endian), then the fields in order, each primitive of size
``s`` starting at a multiple of ``s`` counted from the first byte after that header. A contract
vector is therefore::

    encapsulation | u32 ndim=1 | u32 len, label bytes, NUL | pad to 4 | u32 size | u32 stride |
    u32 data_offset=0 | u32 n | pad to 8 | n x float64

The nodes publish and take these bytes directly (``publish(bytes)`` and ``raw=True``
subscriptions): for one 120-value row that costs about 0.5 µs to encode and 1.3 µs to decode,
against about 9 µs and 17 µs through rclpy's message objects (``benchmarks/bench_codec.py``),
and the bytes are what rclpy would send (up to the padding, which rclpy leaves uninitialised).
:func:`parse_header` reads any Float64MultiArray header (either byte order, any padding
contents); the bag reader uses it too.

No rclpy here: the format is plain bytes.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

_CDR_LE = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")


class CdrError(ValueError):
    """A payload is not a well-formed Float64MultiArray, or not of the expected layout."""


def align(pos: int, size: int) -> int:
    """Next CDR-aligned offset: multiples of ``size`` from the end of the 4-byte header."""
    return 4 + -(-(pos - 4) // size) * size


@dataclass
class Layout:
    """One parsed Float64MultiArray header.

    ``mask`` marks (0xFF bytes) the header bytes that carry information, leaving out alignment
    padding (rclpy leaves it uninitialised), and ``ref`` holds their values; both as uint32
    words, so many payloads can be compared with one header at once.
    """

    fields: tuple[str, ...]
    dtype: str
    data_pos: int  # byte offset of data[0] from the start of the payload
    n: int
    mask: np.ndarray
    ref: np.ndarray


def parse_header(payload: memoryview | bytes) -> Layout:
    """Scalar parse of the header of one Float64MultiArray payload.

    Field names come from the first dimension's comma-separated label; when they do not name
    every value exactly once, the values are called ``v0, v1, ...``.

    Raises
    ------
    CdrError
        If the payload ends inside its header or declares more values than it holds.
    """
    if len(payload) < 8:
        raise CdrError("Float64MultiArray payload shorter than its headers")
    order = "<" if payload[1] & 1 else ">"
    pos = 4
    meaningful = bytearray(len(payload))
    meaningful[0:4] = b"\xff" * 4

    def take_u32() -> int:
        nonlocal pos
        pos = align(pos, 4)
        if pos + 4 > len(payload):
            raise CdrError("Float64MultiArray payload ends inside its header")
        meaningful[pos : pos + 4] = b"\xff" * 4
        (value,) = struct.unpack_from(order + "I", payload, pos)
        pos += 4
        return value

    labels: list[str] = []
    for _ in range(take_u32()):
        length = take_u32()
        if pos + length > len(payload):
            raise CdrError("Float64MultiArray label runs past the payload")
        labels.append(bytes(payload[pos : pos + max(length - 1, 0)]).decode("utf-8", "replace"))
        meaningful[pos : pos + length] = b"\xff" * length
        pos += length
        take_u32()  # size
        take_u32()  # stride
    take_u32()  # data_offset
    n = take_u32()
    pos = align(pos, 8)
    if pos + 8 * n > len(payload):
        raise CdrError(f"Float64MultiArray declares {n} values but its payload is shorter")
    names = tuple(labels[0].split(",")) if labels and labels[0] else ()
    if len(names) != n or len(set(names)) != n:
        names = tuple(f"v{i}" for i in range(n))
    # Compared as uint32 words: every header field starts on a 4-byte boundary.
    mask = np.frombuffer(bytes(meaningful[:pos]), dtype="<u4")
    ref = np.frombuffer(bytes(payload[:pos]), dtype="<u4") & mask
    return Layout(names, order + "f8", pos, n, mask, ref)


def row_time(payload: bytes | memoryview) -> float:
    """Simulated time ``t`` (the second value) of one contract vector, without a full parse.

    Raises
    ------
    CdrError
        If the payload is malformed or holds fewer than two values.
    """
    try:
        order = "<" if payload[1] & 1 else ">"
        u32 = struct.Struct(order + "I").unpack_from
        (ndim,) = u32(payload, 4)
        pos = 8
        for _ in range(ndim):
            (length,) = u32(payload, pos)
            pos = align(pos + 4 + length, 4) + 8  # label, then size and stride
        (n,) = u32(payload, pos + 4)  # after data_offset
        if n < 2:
            raise CdrError(f"Float64MultiArray with {n} values has no time column")
        (t,) = struct.unpack_from(order + "d", payload, align(pos + 8, 8) + 8)
    except (struct.error, IndexError):
        raise CdrError("malformed Float64MultiArray CDR payload") from None
    return t


def split_time(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a ``builtin_interfaces/Time`` for simulated time ``t >= 0`` s."""
    sec = int(t)
    return sec, min(999_999_999, int(round((t - sec) * 1e9)))


_CLOCK = struct.Struct("<4siI")


def encode_clock(t: float) -> bytes:
    """The CDR payload of one ``rosgraph_msgs/msg/Clock`` at simulated time ``t`` s (the
    plant sends it every step: bytes, like the rows, rather than a message object)."""
    return _CLOCK.pack(_CDR_LE, *split_time(t))


class RowTimer:
    """:func:`row_time` for a stream of payloads that mostly share one header (one topic's).

    The first payload's header bytes are kept; a later payload that starts with the same bytes
    has its time read at the same offset, without walking the labels again (the recorder reads
    the time of every row it writes).  Any other payload is parsed in full, and its header kept.
    """

    def __init__(self) -> None:
        self._prefix = b"\xff"  # no CDR payload starts so (byte 0 is 0): the first call parses
        self._at = 0
        self._unpack = struct.Struct("<d").unpack_from

    def __call__(self, payload: bytes) -> float:
        """The simulated time ``t`` of ``payload``.

        Raises
        ------
        CdrError
            As :func:`row_time`.
        """
        if payload.startswith(self._prefix) and len(payload) >= self._at + 8:
            return self._unpack(payload, self._at)[0]
        t = row_time(payload)
        layout = parse_header(payload)
        self._prefix = bytes(payload[: layout.data_pos])
        self._at = layout.data_pos + 8
        self._unpack = struct.Struct(layout.dtype[0] + "d").unpack_from
        return t


class RowCodec:
    """Encode and decode contract vectors of one column layout as CDR bytes.

    Parameters
    ----------
    fields : sequence of str
        Every column name (``k, t, ...``); they become the layout label.
    """

    def __init__(self, fields: Sequence[str]) -> None:
        self.fields = tuple(fields)
        n = len(self.fields)
        label = ",".join(self.fields).encode() + b"\x00"
        head = bytearray(_CDR_LE)
        head += _U32.pack(1) + _U32.pack(len(label)) + label
        head += b"\x00" * (align(len(head), 4) - len(head))
        head += _U32.pack(n) + _U32.pack(n) + _U32.pack(0) + _U32.pack(n)
        head += b"\x00" * (align(len(head), 8) - len(head))
        self.prefix = bytes(head)
        self.size = len(self.prefix) + 8 * n

    def encode(self, values: np.ndarray | Sequence[float]) -> bytes:
        """The CDR payload of one vector (``len(fields)`` values, cast to float64).

        Raises
        ------
        CdrError
            If the number of values differs from the number of fields.
        """
        vec = np.asarray(values, dtype="<f8")
        if vec.shape != (len(self.fields),):
            raise CdrError(f"values of shape {vec.shape} do not match {len(self.fields)} fields "
                           f"({','.join(self.fields[:4])},...)")
        return self.prefix + vec.tobytes()

    def decode(self, payload: bytes) -> np.ndarray:
        """The values of one payload of this layout (a new float64 array).

        Payloads written by :meth:`encode` are recognised by their header bytes alone; any
        other (big-endian, non-zero padding) is parsed and its field names compared.

        Raises
        ------
        CdrError
            If the payload is malformed or carries other fields than this codec's.
        """
        if len(payload) == self.size and payload.startswith(self.prefix):
            return np.frombuffer(payload, dtype="<f8", offset=len(self.prefix)).copy()
        layout = parse_header(payload)
        if layout.fields != self.fields:
            raise CdrError(f"layout has fields {_short(layout.fields)}, expected "
                           f"{_short(self.fields)}")
        return np.frombuffer(payload, dtype=layout.dtype, count=layout.n,
                             offset=layout.data_pos).astype(np.float64)


def _short(fields: tuple[str, ...]) -> str:
    return ",".join(fields[:4]) + (",..." if len(fields) > 4 else "")
