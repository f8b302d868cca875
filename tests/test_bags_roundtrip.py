"""BagWriter → BagReader, rosbags (independent) and mcap's own validating reader must agree."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")
pytest.importorskip("mcap")

from mcap.reader import make_reader  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402

from tire_start_ros.bags import BagReader, BagWriter, sample_time_ns  # noqa: E402
from tire_start_ros.bags.qos import FIELDS, qos_profiles_yaml  # noqa: E402
from tire_start_ros.bags.schemas import SEPARATOR, schema_text, type_hash  # noqa: E402
from tire_start_ros.bags.topics import (  # noqa: E402
    DIAGNOSTICS,
    TOPIC_TYPES,
    VALUE_TOPICS,
    message_value,
    stamp_ns,
)
from tire_start_ros.node.messages import make_message, message_cdr  # noqa: E402
from tire_start_ros.runtime.outputs import joint_state_cdr  # noqa: E402

T0 = 1_700_000_000_123_456_789
N = 50


def _diag(i: int):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(T0 + i * 1_000_000, 1_000_000_000)
    arr.status = [DiagnosticStatus(level=b"\x01", name="suspension_node", message=f"ok {i}",
                                   values=[KeyValue(key="rate", value=str(1000 + i))])]
    return arr


def write_all(path: Path, compression: str) -> dict[str, list[tuple[int, float]]]:
    """N messages on every contract topic, stamps offset from log times by 7 µs."""
    expected: dict[str, list[tuple[int, float]]] = {}
    with BagWriter(path, compression=compression) as w:
        for t, ty in TOPIC_TYPES.items():
            w.add_topic(t, ty)
        for i in range(N):
            log = T0 + i * 1_000_000
            for t in VALUE_TOPICS:
                v = 0.001 * i - 3.5 + len(t)
                w.write(t, message_cdr(make_message(t, v, log - 7000)), log)
                expected.setdefault(t, []).append((log, v))
            w.write(DIAGNOSTICS and "diagnostics", message_cdr(_diag(i)), log)
            state = joint_state_cdr(log - 7000, "", (i, -i), (0.5, 0.25), (1.0, 2.0))
            w.write("suspension/state", state, log)
    return expected


@pytest.fixture(params=["zstd", "none"])
def bag(tmp_path, request):
    path = tmp_path / "rt"
    return path, write_all(path, request.param), request.param


def test_layout_and_metadata(bag):
    path, expected, _ = bag
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "rt_0.mcap"]
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["rt_0.mcap"]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    total = N * len(TOPIC_TYPES)
    assert info["message_count"] == total and info["files"][0]["message_count"] == total
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0
    assert info["duration"]["nanoseconds"] == (N - 1) * 1_000_000
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == {"/" + t for t in TOPIC_TYPES}
    for name, t in topics.items():
        md = t["topic_metadata"]
        assert md["type"] == TOPIC_TYPES[name[1:]]
        assert md["serialization_format"] == "cdr"
        assert list(md["offered_qos_profiles"][0]) == list(FIELDS)
        assert md["type_description_hash"].startswith("RIHS01_")
        assert t["message_count"] == N


def test_our_reader(bag):
    path, expected, _ = bag
    r = BagReader(path)
    assert r.warnings == []
    assert r.topics() == {"/" + t: (ty, N) for t, ty in TOPIC_TYPES.items()}
    got: dict[str, list[tuple[int, float]]] = {}
    last = 0
    for topic, ty, log, msg in r.messages():
        assert log >= last
        last = log
        if ty == "diagnostic_msgs/msg/DiagnosticArray":
            assert msg.status[0].message.startswith("ok ")
            continue
        if ty == "sensor_msgs/msg/JointState":
            assert list(msg.name) == ["wheel", "body"] and list(msg.velocity) == [0.5, 0.25]
            assert sample_time_ns(msg, log) == log - 7000
            continue
        got.setdefault(topic[1:], []).append((log, message_value(topic, msg)))
        if stamp_ns(msg) is not None:
            assert sample_time_ns(msg, log) == log - 7000
        else:
            assert sample_time_ns(msg, log) == log
    assert got == expected
    # names with or without the slash, and under a namespace
    assert r.resolve("wheel/force") == r.resolve("/wheel/force") == "/wheel/force"
    assert r.resolve("wheel/force", namespace="/car1") == "/wheel/force"
    assert sum(1 for _ in r.raw_messages(["wheel/force", "/vehicle/speed"])) == 2 * N
    assert list(r.messages(["no/such/topic"])) == []


def test_rosbags_reads_it(bag):
    rosbags = pytest.importorskip("rosbags")  # noqa: F841
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    path, expected, _ = bag
    ts = get_typestore(Stores.ROS2_JAZZY)
    got: dict[str, list[tuple[int, float]]] = {}
    with Reader(path) as r:
        conns = {c.topic: c for c in r.connections}
        assert {t: c.msgtype for t, c in conns.items()} == {"/" + t: ty for t, ty in TOPIC_TYPES.items()}
        assert all(c.msgcount == N for c in conns.values())
        assert r.message_count == N * len(TOPIC_TYPES)
        for conn, log, raw in r.messages():
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            if conn.msgtype == "diagnostic_msgs/msg/DiagnosticArray":
                assert msg.status[0].values[0].key == "rate"
                continue
            if hasattr(msg, "header"):
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == log - 7000
            if conn.msgtype == "sensor_msgs/msg/JointState":
                assert list(msg.name) == ["wheel", "body"] and list(msg.effort) == [1.0, 2.0]
                continue
            got.setdefault(conn.topic[1:], []).append((log, message_value(conn.topic, msg)))
        assert conns["/wheel/force"].ext.offered_qos_profiles[0].depth == 10
    assert {k: sorted(v) for k, v in got.items()} == expected


def test_mcap_reader_validates(bag):
    path, expected, compression = bag
    mcap_file = path / "rt_0.mcap"
    with open(mcap_file, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == N * len(TOPIC_TYPES)
        assert summary.chunk_indexes and all(
            c.compression == ("zstd" if compression == "zstd" else "") for c in summary.chunk_indexes)
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]["reliability"] == "reliable"
            assert ch.metadata["topic_type_hash"] == type_hash(summary.schemas[ch.schema_id].name)
            schema = summary.schemas[ch.schema_id]
            assert schema.encoding == "ros2msg" and schema.name == TOPIC_TYPES[ch.topic[1:]]
            assert schema.data.decode() == schema_text(schema.name)
        n = sum(1 for _ in reader.iter_messages())
        assert n == N * len(TOPIC_TYPES)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["rosbag2"]["ros_distro"] == "jazzy"
        assert "serialized_metadata" in meta["rosbag2"]
    with open(mcap_file, "rb") as fh:  # data-section CRC and message indexes, sequentially
        recs = list(StreamReader(fh, validate_crcs=True).records)
    assert sum(type(r).__name__ == "MessageIndex" for r in recs) >= len(TOPIC_TYPES)
    # decoding through mcap_ros2 from the schema in the file
    from mcap_ros2.decoder import DecoderFactory

    with open(mcap_file, "rb") as fh:
        r = make_reader(fh, decoder_factories=[DecoderFactory()])
        vals = [m.wrench.force.z for _, _, _, m in r.iter_decoded_messages(topics=["/wheel/force"])]
    assert vals == pytest.approx([v for _, v in expected["wheel/force"]])


def test_schema_text_format():
    text = schema_text("geometry_msgs/msg/WrenchStamped")
    assert text.startswith("# A wrench")
    deps = ("std_msgs/Header", "geometry_msgs/Wrench", "builtin_interfaces/Time", "geometry_msgs/Vector3")
    for dep in deps:
        assert f"\n{SEPARATOR}\nMSG: {dep}\n" in text
        assert text.count(f"MSG: {dep}\n") == 1
    assert len(SEPARATOR) == 80


def test_qos_yaml_fields():
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    doc = yaml.safe_load(qos_profiles_yaml(QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)))
    assert list(doc[0]) == list(FIELDS)
    assert doc[0]["depth"] == 5 and doc[0]["reliability"] == "best_effort"
    assert doc[0]["deadline"] == {"sec": 0, "nsec": 0}


def test_messages_decode_from_the_bag_schema_without_ros_classes(tmp_path):
    """The bag layer decodes through the stored schema (mcap_ros2), not rclpy's installed class."""
    path = tmp_path / "fb"
    write_all(path, "zstd")
    msgs = list(BagReader(path).messages(["wheel/force"]))
    assert len(msgs) == N
    assert type(msgs[0].message).__module__ != "geometry_msgs.msg._wrench_stamped"
    assert message_value("wheel/force", msgs[3].message) == pytest.approx(0.003 - 3.5 + len("wheel/force"))
    assert sample_time_ns(msgs[3].message, msgs[3].log_time_ns) == msgs[3].log_time_ns - 7000


def test_a_channel_without_schema_decodes_with_the_installed_definition(tmp_path):
    """A bare MCAP whose channel has no schema (schema id 0): the type's .msg text is used."""
    from mcap.writer import Writer

    from tire_start_ros.bags.cdr import wrench_stamped

    path = tmp_path / "noschema.mcap"
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        ch = w.register_channel("/wheel/force", "cdr", schema_id=0)
        w.add_message(ch, T0, wrench_stamped(T0 - 5, 42.5, "w"), T0)
        w.finish()
    r = BagReader(path)
    assert r.topics() == {"/wheel/force": ("", 1)}
    (raw,) = [m[3] for m in r.raw_messages()]
    msg = r.decode("/wheel/force", "geometry_msgs/msg/WrenchStamped", raw)
    assert message_value("wheel/force", msg) == 42.5
    assert msg.header.frame_id == "w" and sample_time_ns(msg, T0) == T0 - 5


def test_threads_and_chunk_interval(tmp_path):
    """Concurrent writers lose nothing; a chunk closes per second of log time and of wall time."""
    path = tmp_path / "th"
    w = BagWriter(path, chunk_interval_s=0.5)
    for k in range(4):
        w.add_topic(f"t{k}", "std_msgs/msg/Float64")
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    raw = serialize_message(Float64(data=2.5))

    def work(k: int) -> None:
        for i in range(5000):
            w.write(f"/t{k}", raw, T0 + i * 1_000_000)  # 5 s of log time

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert w.counts == {f"/t{k}": 5000 for k in range(4)}
    # wall-time rule: one more message, then wait; the chunk must reach the file while still open
    w.write("/t0", raw, T0 + 6_000_000_000)
    time.sleep(1.0)
    r = BagReader(path / "th_0.mcap")  # no summary yet: recovered read of the open file
    assert r.recovered and r.message_count == 20001
    w.close()
    w.close()  # idempotent
    with open(path / "th_0.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary.statistics.chunk_count >= 10  # >= 5 s of log time / 0.5 s
    for c in summary.chunk_indexes:
        assert c.message_end_time - c.message_start_time < 500_000_000


@pytest.mark.parametrize("type_name", ["geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/Temperature",
                                       "sensor_msgs/msg/FluidPressure", "diagnostic_msgs/msg/DiagnosticArray",
                                       "std_msgs/msg/Float64"])
@pytest.mark.parametrize("frame", ["", "w", "wheel", "abc", "frame_id_x"])
def test_canonical_cdr_matches_an_independent_encoder(type_name, frame):
    """Our padding-zeroed rclpy bytes equal mcap_ros2's pure-Python encoder (zero padding)."""
    from mcap_ros2._dynamic import serialize_dynamic
    from rclpy.serialization import serialize_message

    from tire_start_ros.bags.cdr import canonical_cdr

    if type_name.startswith("diagnostic"):
        msg = _diag(3)
        msg.header.frame_id = frame
        msg.status.append(type(msg.status[0])(level=b"\x02", name=frame, message="x" * len(frame), values=[]))
    elif type_name == "std_msgs/msg/Float64":
        msg = make_message("vehicle/speed", 2.5, 0)
    else:
        topic = {"geometry_msgs/msg/WrenchStamped": "wheel/force",
                 "sensor_msgs/msg/Temperature": "tire/temperature",
                 "sensor_msgs/msg/FluidPressure": "tire/pressure"}[type_name]
        msg = make_message(topic, -12.25, T0, frame_id=frame)
    ours = canonical_cdr(type_name, serialize_message(msg))
    encode = serialize_dynamic(type_name, schema_text(type_name))[type_name]

    def as_dict(m):
        if hasattr(m, "get_fields_and_field_types"):
            return {k: as_dict(getattr(m, k)) for k in m.get_fields_and_field_types()}
        if isinstance(m, list):
            return [as_dict(x) for x in m]
        if isinstance(m, bytes):
            return m[0]
        return m

    assert ours == encode(as_dict(msg))


@pytest.mark.parametrize("topic", ["vehicle/speed", "wheel/force", "tire/temperature", "tire/pressure"])
@pytest.mark.parametrize("frame", ["", "ab", "wheel", "a_longer_frame"])
def test_fast_cdr_equals_rclpy(topic, frame):
    from rclpy.serialization import deserialize_message, serialize_message

    from tire_start_ros.bags.cdr import canonical_cdr, decode_value, encode_value
    from tire_start_ros.bags.topics import topic_type
    from tire_start_ros.node.messages import message_class

    ty = topic_type(topic)
    for value, stamp in ((-12.25, T0), (1e-300, 0), (3.0e5, T0 + 999_999_999)):
        msg = make_message(topic, value, stamp, frame_id=frame)
        ours = encode_value(ty, value, stamp, frame)
        assert ours == canonical_cdr(ty, serialize_message(msg))
        back = deserialize_message(ours, message_class(ty))
        assert message_value(topic, back) == value
        assert decode_value(ty, serialize_message(msg)) == (value, stamp_ns(msg))
