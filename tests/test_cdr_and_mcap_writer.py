"""Our CDR encoders and MCAP writer against independent readers (rclpy, mcap with CRCs)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message, serialize_message

from tire_start_ros.bags import cdr
from tire_start_ros.bags.mcap_writer import FastMcapWriter
from tire_start_ros.bags.schemas import schema_text
from tire_start_ros.node.messages import message_class

finite = st.floats(allow_nan=False, allow_infinity=False)
stamps = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)
# frame ids are C strings of valid UTF-8: no NUL, no lone surrogates
frames = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12)


@settings(max_examples=200, deadline=None)
@given(stamps, finite, frames)
def test_encoders_decode_with_rclpy(stamp, value, frame):
    sec, nanosec = divmod(stamp, 10**9)
    def decode(data, type_name):
        return deserialize_message(data, message_class(type_name))

    w = decode(cdr.wrench_stamped(stamp, value, frame), "geometry_msgs/msg/WrenchStamped")
    assert (w.header.stamp.sec, w.header.stamp.nanosec, w.header.frame_id) == (sec, nanosec, frame)
    assert w.wrench.force.z == value and w.wrench.force.x == 0.0 and w.wrench.torque.z == 0.0
    t = decode(cdr.temperature(stamp, value, frame), "sensor_msgs/msg/Temperature")
    assert (t.temperature, t.header.stamp.nanosec, t.header.frame_id) == (value, nanosec, frame)
    p = decode(cdr.fluid_pressure(stamp, value, frame), "sensor_msgs/msg/FluidPressure")
    assert p.fluid_pressure == value
    f = decode(cdr.float64(value), "std_msgs/msg/Float64")
    assert f.data == value


@settings(max_examples=100, deadline=None)
@given(stamps, finite, frames)
def test_fast_decoder_reads_what_rclpy_writes(stamp, value, frame):
    from tire_start_ros.node.messages import make_message

    for topic, type_name in (("wheel/force", "geometry_msgs/msg/WrenchStamped"),
                             ("ambient/temperature", "sensor_msgs/msg/Temperature"),
                             ("measured/tire_pressure", "sensor_msgs/msg/FluidPressure"),
                             ("vehicle/speed", "std_msgs/msg/Float64")):
        data = serialize_message(make_message(topic, value, stamp, frame))
        got_value, got_stamp = cdr.decode_value(type_name, data)
        assert got_value == value
        assert got_stamp == (None if type_name.startswith("std_msgs") else stamp)


def test_encoding_is_deterministic():
    assert cdr.wrench_stamped(123, 4.5, "x") == cdr.wrench_stamped(123, 4.5, "x")
    assert cdr.decode_value("std_msgs/msg/String", cdr.float64(1.0)) is None
    assert cdr.decode_value("std_msgs/msg/Float64", b"\x00\x00\x00\x00" + bytes(8)) is None  # big endian


@pytest.mark.parametrize("compression", ["zstd", ""])
def test_fast_writer_files_validate_with_the_mcap_reader(tmp_path, compression):
    path = tmp_path / "x.mcap"
    with path.open("wb") as fh:
        w = FastMcapWriter(fh, chunk_size=4096, compression=compression)
        w.start("ros2", "test")
        float64 = "std_msgs/msg/Float64"
        sid = w.register_schema(float64, "ros2msg", schema_text(float64).encode())
        a = w.register_channel("/a", "cdr", sid, {"offered_qos_profiles": "- history: keep_last"})
        b = w.register_channel("/b", "cdr", sid)
        for k in range(5000):
            w.add_message(a, 10 + k, cdr.float64(k), 10 + k, k)
            if k % 7 == 0:
                w.add_message(b, 10 + k, cdr.float64(-k), 11 + k, k)
            if k == 2500:
                w.flush()
        w.finish()
    with path.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 5000 + 715
        assert summary.statistics.channel_message_counts == {a: 5000, b: 715}
        assert summary.statistics.message_start_time == 10
        assert summary.statistics.message_end_time == 5009
        assert len(summary.chunk_indexes) == summary.statistics.chunk_count > 2
        assert summary.channels[a].metadata == {"offered_qos_profiles": "- history: keep_last"}
        got = [(ch.topic, m.log_time, m.sequence, deserialize_message(m.data, message_class(s.name)).data)
               for s, ch, m in reader.iter_messages(log_time_order=True)]
    assert [g for g in got if g[0] == "/a"] == [("/a", 10 + k, k, float(k)) for k in range(5000)]
    assert all(math.isfinite(g[3]) for g in got)
    # the message indexes point at the right records (the indexed read path)
    with path.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        some = list(reader.iter_messages(topics=["/b"], starting_at=1000, ending_before=2000))
    assert [m.log_time for _, _, m in some] == [10 + k for k in range(0, 5000, 7) if 1000 <= 10 + k < 2000]
