"""Tests of the MCAP bag writer and reader, including third-party readers and crash recovery."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

from gra_bag import (
    FLOAT64_MULTIARRAY,
    MCAP_MAGIC,
    SCENARIO_RECORD,
    BagError,
    BagWriter,
    index_bag,
    iter_messages,
    message_definition,
    offered_qos_yaml,
    read_bag,
    scenario_from_metadata,
    scenario_metadata,
    type_hash,
)
from gra_contract import qos as contract_qos
from gra_contract.qos import QosError, QosSpec
from gra_contract.topics import CLOCK_TOPIC, HEADER, READY_TOPIC, TOPICS
from gra_ros.messages import Packer

CLOCK = "rosgraph_msgs/msg/Clock"
DT_NS = 5_000_000  # 200 Hz

# (topic, extra fields, messages): several widths and counts, one topic with a single message.
LAYOUT = [
    ("/gra/plant/sensors", tuple(f"s{i}" for i in range(10)), 1500),
    ("/gra/plant/loads", ("rbm", "rtm"), 700),
    ("/gra/controller/command", ("roa", "ria", "re"), 1),
]


@pytest.fixture
def rng():
    return np.random.default_rng(314159)


@pytest.fixture
def recorded(tmp_path, rng):
    """A bag with three array topics, /clock, metadata and an attachment, and its truth."""
    path = tmp_path / "run.mcap"
    truth = {}
    for topic, extra, n in LAYOUT:
        values = rng.normal(size=(n, 2 + len(extra)))
        values[:, 0] = np.arange(n)
        values[:, 1] = np.arange(n) * DT_NS * 1e-9
        truth[topic] = (HEADER + extra, values)
    matrices = io.BytesIO()
    np.savez(matrices, A=rng.normal(size=(4, 4)), B=rng.normal(size=(4, 3)))
    with BagWriter(path) as bag:
        bag.add_metadata("gra_sil/run", {"scenario": "lip_roa", "seed": "7"})
        for k in range(max(n for _, _, n in LAYOUT)):
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(k * DT_NS, 1_000_000_000)
            bag.write("/clock", CLOCK, serialize_message(clock), k * DT_NS)
            for topic, (fields, values) in truth.items():
                if k < len(values):
                    packer = Packer(fields)
                    bag.write(
                        topic, FLOAT64_MULTIARRAY, serialize_message(packer.pack(values[k])),
                        k * DT_NS,
                    )
        bag.add_attachment("plant.npz", matrices.getvalue(), "application/x-npz")
    return path, truth, matrices.getvalue()


def test_round_trip_gives_exact_values_fields_and_counts(recorded):
    path, truth, _ = recorded
    bag = read_bag(path)
    assert not bag.truncated
    assert bag.profile == "ros2"
    for topic, (fields, values) in truth.items():
        arr = bag[topic]
        assert arr.fields == fields
        assert arr.count == len(values) == bag.counts[topic]
        np.testing.assert_array_equal(arr.data, values)
        np.testing.assert_array_equal(arr.log_time_ns, np.arange(len(values)) * DT_NS)
        np.testing.assert_array_equal(arr.column("t"), values[:, 1])
    n_clock = max(n for _, _, n in LAYOUT)
    assert bag.counts["/clock"] == n_clock
    assert bag.message_count == n_clock + sum(n for _, _, n in LAYOUT)
    assert bag.expected_count == bag.message_count


def test_metadata_attachments_and_raw_topics(recorded):
    path, _, matrices = recorded
    bag = read_bag(path)
    assert bag.metadata["gra_sil/run"] == {"scenario": "lip_roa", "seed": "7"}
    att = bag.attachments["plant.npz"]
    assert att.media_type == "application/x-npz"
    assert att.data == matrices
    with np.load(io.BytesIO(att.data)) as npz:
        assert npz["B"].shape == (4, 3)
    clock = bag.raw["/clock"]
    assert clock.count == max(n for _, _, n in LAYOUT)
    dynamic = clock.decode(401)
    native = clock.decode(401, deserialize=lambda b: deserialize_message(b, Clock))
    assert dynamic.clock.sec * 10**9 + dynamic.clock.nanosec == 401 * DT_NS
    assert (native.clock.sec, native.clock.nanosec) == (dynamic.clock.sec, dynamic.clock.nanosec)
    with pytest.raises(BagError, match="'nope' is not a function"):
        clock.decode(0, deserialize="nope")
    with pytest.raises(BagError, match="no field 'zz'"):
        bag["/gra/plant/loads"].column("zz")
    with pytest.raises(BagError, match="/gra/missing"):
        bag["/gra/missing"]


def test_rosbag2_metadata_record(recorded):
    path, truth, _ = recorded
    meta = read_bag(path).rosbag2_metadata()
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == [path.name]
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["topics_with_message_count"]}
    assert counts["/gra/plant/loads"] == len(truth["/gra/plant/loads"][1])
    sensors = next(t["topic_metadata"] for t in meta["topics_with_message_count"]
                   if t["topic_metadata"]["name"] == "/gra/plant/sensors")
    assert sensors["type"] == FLOAT64_MULTIARRAY
    assert sensors["type_description_hash"].startswith("RIHS01_")
    qos = yaml.safe_load(sensors["offered_qos_profiles"])
    assert qos[0]["history"] == "keep_all"
    assert qos[0]["reliability"] == "reliable"
    assert meta["duration"]["nanoseconds"] == (max(n for _, _, n in LAYOUT) - 1) * DT_NS


def test_rosbags_reads_the_bare_mcap_file(recorded):
    from rosbags.interfaces import QosHistory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    path, truth, _ = recorded
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(path) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == set(truth) | {"/clock"}
        for topic, (_, values) in truth.items():
            assert topics[topic].msgcount == len(values)
            assert topics[topic].msgtype == FLOAT64_MULTIARRAY
        qos = topics["/gra/plant/sensors"].ext.offered_qos_profiles[0]
        assert qos.history == QosHistory.KEEP_ALL
        conn = topics["/gra/plant/sensors"]
        rows = [
            store.deserialize_cdr(raw, conn.msgtype)
            for _, _, raw in reader.messages(connections=[conn])
        ]
    fields, values = truth["/gra/plant/sensors"]
    assert rows[0].layout.dim[0].label == ",".join(fields)
    np.testing.assert_array_equal(np.stack([r.data for r in rows]), values)


def test_mcap_ros2_decodes_the_same_values(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, truth, _ = recorded
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        msgs = [m for _, ch, _, m in reader.iter_decoded_messages(topics=["/gra/plant/loads"])]
    np.testing.assert_array_equal(np.array([m.data for m in msgs]), truth["/gra/plant/loads"][1])


def _write_with_mcap_library(path, rng, **writer_kwargs):
    """A bag from the plain mcap writer (not ours): other chunking and indexing choices."""
    from mcap.writer import Writer

    fields = HEADER + ("a", "b", "c")
    values = rng.normal(size=(300, len(fields)))
    packer = Packer(fields)
    with open(path, "wb") as fh:
        writer = Writer(fh, **writer_kwargs)
        writer.start(profile="ros2")
        sid = writer.register_schema(
            FLOAT64_MULTIARRAY, "ros2msg", message_definition(FLOAT64_MULTIARRAY).encode()
        )
        cid = writer.register_channel("/gra/x", "cdr", sid)
        for i, row in enumerate(values):
            writer.add_message(cid, i, serialize_message(packer.pack(row)), i)
        writer.finish()
    return values


@pytest.mark.parametrize(
    "kwargs",
    [
        {"use_chunking": False},
        {"chunk_size": 2048, "index_types": 0},
        {"chunk_size": 4096, "compression": "zstd"},
    ],
    ids=["unchunked", "no-indexes", "zstd"],
)
def test_reader_does_not_depend_on_our_writer(tmp_path, rng, kwargs):
    from mcap.writer import CompressionType, IndexType

    if "index_types" in kwargs:
        kwargs["index_types"] = IndexType.NONE
    if kwargs.get("compression") == "zstd":
        kwargs["compression"] = CompressionType.ZSTD
    path = tmp_path / "other.mcap"
    values = _write_with_mcap_library(path, rng, **kwargs)
    np.testing.assert_array_equal(read_bag(path)["/gra/x"].data, values)


def test_uninitialised_padding_does_not_split_a_topic(tmp_path, rng):
    # serialize_message leaves alignment padding undefined; scribble on it to prove the reader
    # ignores it. The label "k,t,ab,c" is 9 bytes with its NUL, so 3 padding bytes follow it;
    # the data-length field then ends 4 bytes short of an 8-byte boundary, so 4 more padding
    # bytes precede the float64 data. (Offsets below count the 4-byte encapsulation header.)
    fields = HEADER + ("ab", "c")
    values = rng.normal(size=(50, 4))
    label_end = 12 + len(",".join(fields)) + 1
    path = tmp_path / "pad.mcap"
    with BagWriter(path) as bag:
        for i, row in enumerate(values):
            wire = bytearray(serialize_message(Packer(fields).pack(row)))
            data_pos = len(wire) - 8 * len(fields)
            assert (label_end, data_pos) == (21, 44)
            wire[label_end:24] = bytes([i % 251, 255 - i % 200, 7])
            wire[data_pos - 4 : data_pos] = bytes([i, i + 1, i + 2, i + 3])
            bag.write("/gra/x", FLOAT64_MULTIARRAY, bytes(wire), i)
    arr = read_bag(path)["/gra/x"]
    assert arr.fields == fields
    np.testing.assert_array_equal(arr.data, values)


def test_a_topic_changing_layout_is_an_error(tmp_path):
    path = tmp_path / "change.mcap"
    with BagWriter(path) as bag:
        bag.write("/gra/x", FLOAT64_MULTIARRAY, serialize_message(Packer(HEADER).pack([0, 0])), 0)
        wider = Packer(HEADER + ("y",)).pack([1, 1, 1])
        bag.write("/gra/x", FLOAT64_MULTIARRAY, serialize_message(wider), 1)
    with pytest.raises(BagError, match="/gra/x changes its layout"):
        read_bag(path)
    # Same payload length, different label: caught by the header comparison.
    same_size = tmp_path / "relabel.mcap"
    with BagWriter(same_size) as bag:
        for i, name in enumerate(("a", "a", "b")):
            msg = Packer(HEADER + (name,)).pack([i, i, i])
            bag.write("/gra/x", FLOAT64_MULTIARRAY, serialize_message(msg), i)
    with pytest.raises(BagError, match=r"from \('k', 't', 'a'\) to \('k', 't', 'b'\)"):
        read_bag(same_size)


def test_prefixes_of_a_bag_recover_every_complete_chunk(recorded, tmp_path):
    path, truth, _ = recorded
    blob = path.read_bytes()
    sensors = truth["/gra/plant/sensors"][1]
    previous = -1
    for fraction in (0.2, 0.45, 0.7, 0.95):
        cut = tmp_path / f"cut{fraction}.mcap"
        cut.write_bytes(blob[: int(len(blob) * fraction)])
        bag = read_bag(cut)
        assert bag.truncated
        got = bag["/gra/plant/sensors"]
        assert got.count >= previous
        np.testing.assert_array_equal(got.data, sensors[: got.count])
        previous = got.count
    assert 0 < previous < len(sensors)


_WRITER_SCRIPT = """
import sys
from rclpy.serialization import serialize_message
from gra_bag import BagWriter
from gra_ros.messages import Packer
packer = Packer(("k", "t", "x", "y"))
bag = BagWriter(sys.argv[1])
bag.add_metadata("gra_sil/run", {"seed": "11"})
k = 0
while True:
    row = [k, k * 0.005, 2.0 * k, -3.0 * k]
    bag.write("/gra/plant/loads", "std_msgs/msg/Float64MultiArray",
              serialize_message(packer.pack(row)), k * 5_000_000)
    if k == 5000:
        print("ready", flush=True)
    k += 1
"""


def test_bag_of_a_killed_writer_is_recovered(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER_SCRIPT, str(path)], stdout=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 60
        line = proc.stdout.readline()
        assert line.strip() == "ready" and time.monotonic() < deadline
        time.sleep(0.2)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stdout.close()
    bag = read_bag(path)
    assert bag.truncated
    loads = bag["/gra/plant/loads"]
    assert loads.count > 5000
    assert bag.metadata["gra_sil/run"] == {"seed": "11"}
    k = np.arange(loads.count)
    np.testing.assert_array_equal(loads.data[:, 0], k)
    np.testing.assert_array_equal(loads.data[:, 3], -3.0 * k)


def test_non_mcap_files_are_refused(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("certainly not a bag\n" * 10)
    with pytest.raises(BagError, match="is not an MCAP file"):
        read_bag(text)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(BagError, match="empty"):
        read_bag(empty)
    with pytest.raises(BagError, match="does not exist"):
        read_bag(tmp_path / "absent.mcap")


def test_bags_without_gra_topics_are_refused(tmp_path):
    path = tmp_path / "clock_only.mcap"
    with BagWriter(path) as bag:
        bag.write("/clock", CLOCK, serialize_message(Clock()), 0)
    with pytest.raises(BagError, match=r"no /gra topics \(topics found: /clock\)"):
        read_bag(path)


def test_writer_validates_its_arguments(tmp_path):
    path = tmp_path / "w.mcap"
    bag = BagWriter(path, compression="none")
    with pytest.raises(BagError, match="already exists"):
        BagWriter(path)
    with pytest.raises(BagError, match="seed"):
        bag.add_metadata("run", {"seed": 3})
    with pytest.raises(BagError, match="negative"):
        bag.write("/gra/x", FLOAT64_MULTIARRAY, serialize_message(Packer(HEADER).pack([0, 0])), -1)
    with pytest.raises(BagError, match="'gra'"):
        bag.write("gra", FLOAT64_MULTIARRAY, b"\x00\x01\x00\x00", 0)
    with pytest.raises(BagError, match="pkg/msg/Type"):
        bag.write("/gra/x", "Float64MultiArray", b"\x00\x01\x00\x00", 0)
    bag.close()
    bag.close()
    with pytest.raises(BagError, match="closed"):
        bag.write("/gra/x", FLOAT64_MULTIARRAY, b"\x00\x01\x00\x00", 0)
    with pytest.raises(BagError, match="brotli"):
        BagWriter(tmp_path / "c.mcap", compression="brotli")
    BagWriter(path, overwrite=True).close()


def test_explicit_qos_and_counts(tmp_path):
    path = tmp_path / "q.mcap"
    with BagWriter(path) as bag:
        bag.register("/gra/custom", FLOAT64_MULTIARRAY,
                     qos=[contract_qos.DATA, QosSpec(history="keep_last", depth=3)])
        for i in range(4):
            bag.write("/gra/custom", "std_msgs/Float64MultiArray",
                      serialize_message(Packer(HEADER).pack([i, i])), i)
        assert bag.counts == {"/gra/custom": 4}
    meta = read_bag(path).rosbag2_metadata()
    qos = yaml.safe_load(meta["topics_with_message_count"][0]["topic_metadata"]
                         ["offered_qos_profiles"])
    assert [q["history"] for q in qos] == ["keep_all", "keep_last"]
    assert qos[1]["depth"] == 3


def test_message_definitions_are_expanded_like_rosbag2():
    text = message_definition(FLOAT64_MULTIARRAY)
    sep = "=" * 80
    assert text.count(f"{sep}\nMSG: std_msgs/MultiArrayLayout\n") == 1
    assert text.count(f"{sep}\nMSG: std_msgs/MultiArrayDimension\n") == 1
    assert text.index("MultiArrayLayout\n") < text.index("MSG: std_msgs/MultiArrayDimension")
    assert "float64[]" in text.split(sep)[0]
    assert message_definition("std_msgs/Float64MultiArray") == text
    assert type_hash(FLOAT64_MULTIARRAY).startswith("RIHS01_")
    with pytest.raises(BagError, match="no_such_pkg"):
        message_definition("no_such_pkg/msg/Thing")


# The offered_qos_profiles text recorded for every data topic and /clock (rosbag2, version 9).
DATA_QOS_YAML = (
    "- history: keep_all\n  depth: 1000\n  reliability: reliable\n  durability: volatile\n"
    "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
    "  liveliness: system_default\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
    "  avoid_ros_namespace_conventions: false\n"
)


def test_recorded_qos_is_the_contracts(tmp_path):
    path = tmp_path / "qos.mcap"
    topics = [t.name for t in TOPICS] + [CLOCK_TOPIC, READY_TOPIC, "/elsewhere"]
    with BagWriter(path) as bag:
        for i, topic in enumerate(topics):
            bag.write(topic, FLOAT64_MULTIARRAY, serialize_message(Packer(HEADER).pack([i, i])), i)
    meta = read_bag(path).rosbag2_metadata()
    recorded = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
                for t in meta["topics_with_message_count"]}
    assert recorded == {t: offered_qos_yaml(t) for t in topics}
    assert recorded[CLOCK_TOPIC] == recorded[TOPICS[0].name] == DATA_QOS_YAML
    latched = yaml.safe_load(recorded[READY_TOPIC])[0]
    assert (latched["depth"], latched["durability"]) == (1, "transient_local")
    other = yaml.safe_load(recorded["/elsewhere"])[0]  # rosbag2's own default offer
    assert (other["history"], other["depth"], other["liveliness"]) == ("keep_last", 10,
                                                                        "automatic")


def test_qos_specs_and_arguments_are_checked(tmp_path):
    with pytest.raises(QosError, match="history 'keep_some'"):
        QosSpec(history="keep_some", depth=1)
    with pytest.raises(QosError, match="depth 0 must be >= 1 under keep_last"):
        QosSpec(history="keep_last", depth=0)
    with BagWriter(tmp_path / "q.mcap") as bag:
        with pytest.raises(BagError, match="QosSpec profiles .* got dict"):
            bag.register("/gra/x", FLOAT64_MULTIARRAY, qos={"depth": 3})
        assert bag.counts == {}


_NO_ROS_SCRIPT = """
import sys
from gra_bag import BagWriter, read_bag, index_bag
row = bytes.fromhex(sys.argv[2])
with BagWriter(sys.argv[1]) as bag:
    bag.write("/gra/plant/loads", "std_msgs/msg/Float64MultiArray", row, 0)
assert read_bag(sys.argv[1])["/gra/plant/loads"].fields == ("k", "t")
assert index_bag(sys.argv[1]).counts == {"/gra/plant/loads": 1}
assert not any(m.split(".")[0] == "rclpy" for m in sys.modules), "rclpy was imported"
"""


def test_the_bag_layer_needs_no_rclpy(tmp_path):
    row = serialize_message(Packer(HEADER).pack([0.0, 0.0]))
    proc = subprocess.run([sys.executable, "-c", _NO_ROS_SCRIPT, str(tmp_path / "n.mcap"),
                           row.hex()], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_index_and_raw_messages_in_file_order(recorded, tmp_path):
    path, truth, _ = recorded
    index = index_bag(path)
    assert not index.truncated and index.first_ns == 0
    assert index.types["/clock"] == CLOCK
    assert index.counts == {"/clock": 1500, **{t: len(v) for t, (_, v) in truth.items()}}
    wanted = ("/gra/plant/loads", "/gra/controller/command")
    got = list(iter_messages(path, wanted))
    # Written step by step: command's single message comes right after the first loads row.
    assert [t for t, _, _ in got[:3]] == ["/gra/plant/loads", "/gra/controller/command",
                                          "/gra/plant/loads"]
    loads = [(ns, data) for t, ns, data in got if t == "/gra/plant/loads"]
    fields, values = truth["/gra/plant/loads"]
    assert [ns for ns, _ in loads] == [k * DT_NS for k in range(len(values))]
    # The payload as written (its alignment padding is left uninitialised by rclpy: skip it).
    assert np.frombuffer(loads[7][1][-8 * len(fields):], dtype="<f8").tolist() == \
        values[7].tolist()
    # A cut file: the raw messages are exactly what the bulk reader recovers.
    blob = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(blob[: len(blob) // 2])
    cut_index = index_bag(cut)
    assert cut_index.truncated
    sensors = read_bag(cut)["/gra/plant/sensors"]
    raw = [data for _, _, data in iter_messages(cut, ["/gra/plant/sensors"])]
    assert len(raw) == sensors.count == cut_index.counts["/gra/plant/sensors"] > 0
    last = np.frombuffer(raw[-1][-8 * sensors.data.shape[1]:], dtype="<f8")
    np.testing.assert_array_equal(last, sensors.data[-1])
    assert MCAP_MAGIC == blob[:8] == blob[-8:]


def test_scenario_metadata_comes_back_exactly(tmp_path):
    scenario = {"name": "lip", "seed": 1, "description": "1", "perturb": {}, "rate": 200.0,
                "faults": [{"surface": "roa", "kind": "lip", "value": 0.0872}],
                "plant_config": None, "noise_std": {"z": 0.01}}
    path = tmp_path / "s.mcap"
    with BagWriter(path) as bag:
        bag.add_metadata(SCENARIO_RECORD, scenario_metadata(scenario))
        bag.write("/gra/x", FLOAT64_MULTIARRAY, serialize_message(Packer(HEADER).pack([0, 0])), 0)
    back = scenario_from_metadata(read_bag(path).metadata[SCENARIO_RECORD])
    assert back == scenario and isinstance(back["description"], str)
    # Bags written before the JSON form: a flattened map of str() values.
    legacy = {"name": "lip", "gust.w0": "12.845", "faults": "[{'surface': 'roa'}]"}
    assert scenario_from_metadata(legacy) == {"name": "lip", "gust": {"w0": 12.845},
                                              "faults": [{"surface": "roa"}]}
    with pytest.raises(BagError, match="not valid JSON"):
        scenario_from_metadata({"json": "{nope"})
    with pytest.raises(BagError, match="holds a list"):
        scenario_from_metadata({"json": "[1]"})


def _killed_writer_bag(path) -> None:
    """A bag whose writer was killed with SIGKILL mid-run (no summary, no footer)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER_SCRIPT, str(path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.2)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stdout.close()


def test_repair_rewrites_a_killed_writers_bag_from_its_complete_chunks(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader

    from gra_bag.repair import REPAIR_RECORD, repair_bag

    path = tmp_path / "killed.mcap"
    _killed_writer_bag(path)
    with pytest.raises(Exception, match="magic"), AnyReader([path]):
        pass  # what the user met before: rosbags refuses the file
    recovered = read_bag(path)["/gra/plant/loads"]
    result = repair_bag(path)
    assert result.out == tmp_path / "killed.repaired.mcap"
    assert result.messages == recovered.count > 5000 and result.topics == 1
    assert "kept" in result.summary() and f"{result.messages:,}" in result.summary()
    with AnyReader([result.out]) as reader:
        assert reader.message_count == result.messages
    with Reader(result.out) as reader:  # rosbag2's own reader: QoS and type kept
        (conn,) = reader.connections
        assert conn.ext.offered_qos_profiles[0].history.name == "KEEP_ALL"
    fixed = read_bag(result.out)
    assert not fixed.truncated
    np.testing.assert_array_equal(fixed["/gra/plant/loads"].data, recovered.data)
    assert fixed.metadata["gra_sil/run"] == {"seed": "11"}
    assert fixed.metadata[REPAIR_RECORD]["messages_kept"] == str(result.messages)
    # A complete bag is left alone; an existing output is never overwritten.
    again = repair_bag(result.out)
    assert again.out is None and "nothing to repair" in again.summary()
    with pytest.raises(BagError, match="already exists"):
        repair_bag(path)
    with pytest.raises(BagError, match="is the damaged bag itself"):
        repair_bag(path, out=path)


def test_bag_repair_command_line(tmp_path):
    path = tmp_path / "killed.mcap"
    _killed_writer_bag(path)
    fixed = tmp_path / "fixed.mcap"
    cmd = [sys.executable, "-m", "gra_sil.cli", "bag", "repair", str(path), "--out", str(fixed)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"repaired {path} -> {fixed}: kept ") and fixed.is_file()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and again.stderr.count("\n") == 1, again.stderr
    assert "already exists" in again.stderr and "Traceback" not in again.stderr


@pytest.fixture
def tiny_disk(mount_tmpfs):
    """A 400 kB file system of the test's own."""
    return mount_tmpfs("400k")


def test_a_full_disk_stops_the_writer_and_leaves_a_complete_bag(tiny_disk, rng):
    from rosbags.highlevel import AnyReader

    from gra_bag.writer import BagFullError

    path = tiny_disk / "full.mcap"
    packer = Packer(HEADER + tuple(f"x{i}" for i in range(20)))
    bag = BagWriter(path)
    written = 0
    with pytest.raises(BagFullError, match="no space left on the file system") as full:
        for k in range(10**6):
            row = rng.normal(size=22)
            row[:2] = k, k * DT_NS * 1e-9
            bag.write("/gra/plant/loads", FLOAT64_MULTIARRAY, serialize_message(packer.pack(row)),
                      k * DT_NS)
            written += 1
    written += 1  # the message that filled it is in the bag
    assert f"after {written} messages" in str(full.value) and bag.full
    with pytest.raises(BagFullError):  # and nothing more goes in
        bag.write("/gra/plant/loads", FLOAT64_MULTIARRAY, serialize_message(packer.pack(row)), 0)
    bag.add_metadata("gra_sil.end", {"reason": "disk-full"})  # the reserve has room for it
    bag.close()
    with AnyReader([path]) as reader:
        assert reader.message_count == written
    back = read_bag(path)
    assert not back.truncated and back.counts["/gra/plant/loads"] == written
    assert back.metadata["gra_sil.end"] == {"reason": "disk-full"}
    # The reserve beyond the end is given back when the bag is closed.
    assert os.stat(path).st_blocks * 512 < os.stat(path).st_size + 64 * 1024
    with pytest.raises(BagFullError, match="no space on its file system for even an empty bag"):
        BagWriter(tiny_disk / "another.mcap")
    assert not (tiny_disk / "another.mcap").exists()
