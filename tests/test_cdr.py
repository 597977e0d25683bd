"""The contract vectors' wire format: our CDR bytes against rclpy's own serialisation."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from gra_contract.cdr import CdrError, RowCodec, RowTimer, encode_clock, parse_header, row_time
from gra_contract.topics import HEADER
from gra_ros.messages import Packer, unpack

# Label lengths that exercise every padding case before the sizes and before the doubles.
WIDTHS = [(), ("a",), ("ab",), ("ab", "c"), ("abc", "d"), tuple(f"x{i}" for i in range(25))]


@pytest.fixture
def rng():
    return np.random.default_rng(7)


@pytest.mark.parametrize("extra", WIDTHS)
def test_encoded_bytes_equal_rclpy_serialisation_and_decode_back(extra, rng):
    fields = HEADER + extra
    row = rng.normal(size=len(fields))
    codec = RowCodec(fields)
    raw = codec.encode(row)
    theirs = serialize_message(Packer(fields).pack(row))
    # Equal except in alignment padding, which rclpy leaves uninitialised.
    layout = parse_header(theirs)
    keep = np.frombuffer(layout.mask.tobytes(), np.uint8).astype(bool)
    ours_b, theirs_b = np.frombuffer(raw, np.uint8), np.frombuffer(theirs, np.uint8)
    assert len(raw) == len(theirs) and layout.data_pos == len(codec.prefix)
    assert np.array_equal(ours_b[: layout.data_pos][keep], theirs_b[: layout.data_pos][keep])
    assert raw[layout.data_pos :] == theirs[layout.data_pos :]
    assert np.array_equal(codec.decode(theirs), row)
    got_fields, got = unpack(deserialize_message(raw, Float64MultiArray))
    assert got_fields == fields and np.array_equal(got, row)
    assert np.array_equal(codec.decode(raw), row)
    assert row_time(raw) == row[1]


@pytest.mark.parametrize("extra", WIDTHS)
def test_decode_accepts_other_padding_and_byte_order(extra, rng):
    fields = HEADER + extra
    row = rng.normal(size=len(fields))
    codec = RowCodec(fields)
    layout = parse_header(codec.encode(row))
    # Garbage in every padding byte (rclpy leaves padding uninitialised).
    raw = bytearray(codec.encode(row))
    pad = np.flatnonzero(np.frombuffer(layout.mask.tobytes(), np.uint8)[: layout.data_pos] == 0)
    for i in pad.tolist():
        raw[i] = 0xAB
    assert pad.size > 0
    assert np.array_equal(codec.decode(bytes(raw)), row)
    # The same message in big-endian CDR.
    big = bytearray(b"\x00\x00\x00\x00")
    label = ",".join(fields).encode() + b"\x00"
    big += (1).to_bytes(4, "big") + len(label).to_bytes(4, "big") + label
    big += b"\x00" * (-(len(big) - 4) % 4)
    for v in (len(fields), len(fields), 0, len(fields)):
        big += v.to_bytes(4, "big")
    big += b"\x00" * (-(len(big) - 4) % 8)
    big += row.astype(">f8").tobytes()
    assert np.array_equal(codec.decode(bytes(big)), row)


def test_decode_refuses_another_layout_and_encode_a_wrong_length(rng):
    codec = RowCodec(HEADER + ("roa", "ria", "re"))
    other = RowCodec(HEADER + ("roa", "ria", "el")).encode(rng.normal(size=5))
    with pytest.raises(CdrError, match="expected k,t,roa,ria"):
        codec.decode(other)
    with pytest.raises(CdrError, match="do not match 5 fields"):
        codec.encode(np.zeros(4))
    with pytest.raises(CdrError, match="shorter"):
        codec.decode(b"\x00\x01\x00\x00")


def test_row_time_refuses_short_or_malformed_payloads():
    with pytest.raises(CdrError, match="1 values"):
        row_time(serialize_message(Float64MultiArray(data=[1.0])))
    with pytest.raises(CdrError, match="malformed"):
        row_time(b"\x00\x01\x00\x00\x05")


@pytest.mark.parametrize("t", [0.0, 1.005, 12.345678901, 3599.999999999])
def test_clock_bytes_equal_rclpy_serialisation(t):
    from rosgraph_msgs.msg import Clock

    from gra_ros.node import sim_stamp

    assert encode_clock(t) == serialize_message(Clock(clock=sim_stamp(t)))
    assert deserialize_message(encode_clock(t), Clock).clock == sim_stamp(t)


def test_row_timer_reads_each_layout_and_follows_a_change():
    a = RowCodec([f"f{i}" for i in range(20)]).encode(np.arange(20.0) + 0.5)
    b = RowCodec(["k", "t", "x"]).encode([3.0, 2.25, 1.0])
    timer = RowTimer()
    assert [timer(a), timer(a), timer(b), timer(a)] == [1.5, 1.5, 2.25, 1.5]
    assert timer(b) == row_time(b)
