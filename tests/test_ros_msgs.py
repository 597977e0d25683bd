"""Tests of Float64MultiArray packing and the QoS profiles of the topic contract."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from gra_contract.topics import FAULT_EVENTS_TOPIC, HEADER, LOADS, READY_TOPIC, SENSORS, TOPICS
from gra_ros.env import pick_domain_id
from gra_ros.messages import (
    DATA_QOS,
    DIAGNOSTICS_QOS,
    EVENTS_QOS,
    FAST_NODE_KWARGS,
    LATCHED_QOS,
    Packer,
    PackError,
    pack,
    qos_for_topic,
    unpack,
)


@pytest.fixture
def rng():
    return np.random.default_rng(20240601)


def test_pack_carries_field_names_size_and_stride(rng):
    fields = SENSORS.columns()
    values = rng.normal(size=len(fields))
    msg = pack(fields, values)
    assert len(msg.layout.dim) == 1
    dim = msg.layout.dim[0]
    assert dim.label == ",".join(fields)
    assert dim.label.startswith("k,t,")
    assert dim.size == dim.stride == len(fields)
    assert msg.layout.data_offset == 0
    np.testing.assert_array_equal(np.asarray(msg.data), values)


def test_unpack_inverts_pack_through_cdr(rng):
    fields = LOADS.columns()
    values = np.concatenate([[7.0, 0.035], rng.normal(scale=1e5, size=len(fields) - 2)])
    wire = serialize_message(pack(fields, values))
    names, out = unpack(deserialize_message(wire, Float64MultiArray))
    assert names == fields
    np.testing.assert_array_equal(out, values)
    assert out.dtype == np.float64


def test_packer_messages_are_independent(rng):
    packer = Packer(HEADER + ("a", "b"))
    first, second = rng.normal(size=4), rng.normal(size=4)
    m1 = packer.pack(first)
    m2 = packer.pack(second)
    np.testing.assert_array_equal(unpack(m1)[1], first)
    np.testing.assert_array_equal(unpack(m2)[1], second)


def test_pack_accepts_integer_sequences():
    _, out = unpack(pack(HEADER + ("x",), [3, 1, 2]))
    np.testing.assert_array_equal(out, [3.0, 1.0, 2.0])


@pytest.mark.parametrize(
    "fields, pattern",
    [
        (("t", "k", "x"), "must start with"),
        (("k", "t", "a,b"), "a,b"),
        (("k", "t", ""), "non-empty"),
        (("k", "t", "x", "x"), "duplicate"),
    ],
)
def test_pack_refuses_malformed_field_names(fields, pattern):
    with pytest.raises(PackError, match=pattern):
        pack(fields, np.zeros(len(fields)))


def test_pack_refuses_a_length_mismatch():
    with pytest.raises(PackError, match=r"shape \(4,\)"):
        pack(HEADER + ("a",), np.zeros(4))
    with pytest.raises(PackError, match=r"shape \(1, 3\)"):
        pack(HEADER + ("a",), np.zeros((1, 3)))


def test_unpack_refuses_inconsistent_layouts():
    msg = Float64MultiArray()
    msg.data = [1.0, 2.0, 3.0]
    with pytest.raises(PackError, match="no layout dimension"):
        unpack(msg)
    msg.layout.dim = [MultiArrayDimension(label="k,t", size=2, stride=2)]
    with pytest.raises(PackError, match="2 fields"):
        unpack(msg)
    msg.layout.dim = [MultiArrayDimension(label="k,t,x", size=3, stride=3)]
    msg.layout.data_offset = 1
    with pytest.raises(PackError, match="data_offset"):
        unpack(msg)


def test_lockstep_topics_never_drop_samples():
    assert DATA_QOS.history == HistoryPolicy.KEEP_ALL
    assert DATA_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert DATA_QOS.durability == DurabilityPolicy.VOLATILE
    for topic in TOPICS:
        assert qos_for_topic(topic.name) is DATA_QOS


def test_auxiliary_profiles():
    assert qos_for_topic("/clock") is DATA_QOS  # every tick recorded, like a data row
    assert qos_for_topic("/diagnostics") is DIAGNOSTICS_QOS
    assert DIAGNOSTICS_QOS.history == HistoryPolicy.KEEP_LAST
    assert qos_for_topic(FAULT_EVENTS_TOPIC) is EVENTS_QOS
    assert EVENTS_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert LATCHED_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert LATCHED_QOS.depth == 1
    assert qos_for_topic(READY_TOPIC) is LATCHED_QOS
    with pytest.raises(PackError, match="/gra/unknown"):
        qos_for_topic("/gra/unknown")


def test_fast_node_options_disable_parameter_services_and_rosout():
    """A node made with the options really has no parameter services and no /rosout writer."""
    lease = pick_domain_id()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(lease))
    try:
        fast = rclpy.create_node("fast_probe", context=context, **FAST_NODE_KWARGS)
        plain = rclpy.create_node("plain_probe", context=context)
        fast_services = {s.srv_name for s in fast.services}
        assert not any("parameter" in name for name in fast_services), fast_services
        assert any("parameter" in s.srv_name for s in plain.services)  # the default has them
        assert fast.count_publishers("/rosout") == 1  # the plain node's writer, not fast's
    finally:
        rclpy.try_shutdown(context=context)
        lease.release()
