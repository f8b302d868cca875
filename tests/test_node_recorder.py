"""The node's recorder (issue 15, item 2): its backlog is bounded. When the writer cannot keep up,
the newest messages are counted and not recorded; what was queued and written stays in the bag,
read back with rosbags (an independent reader)."""

from __future__ import annotations

import struct
import time

import pytest

from tire_start_ros.node.recorder import Recorder


def _float64(v: float) -> bytes:
    return struct.pack("<4sd", b"\x00\x01\x00\x00", v)


def _read_values(path) -> list[tuple[str, float]]:
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        return [(c.topic, struct.unpack_from("<d", raw, 4)[0]) for c, _, raw in reader.messages()]


def test_a_full_backlog_drops_the_newest_and_keeps_everything_before_it(tmp_path):
    rec = Recorder(str(tmp_path / "bag"), max_backlog=10)
    rec.add_topic("/wheel/force_z", "std_msgs/msg/Float64")
    rec.add_topic("/suspension/x1", "std_msgs/msg/Float64")
    with rec.writer._lock:  # a writer that cannot go on (a stalled disk): the thread waits here
        for k in range(20):
            rec.write("/wheel/force_z", _float64(k), 1_000 + k)
        time.sleep(0.05)  # the thread takes at most one item and blocks on the lock
        for k in range(20, 30):
            rec.write_many([("/suspension/x1", _float64(k)), ("/wheel/force_z", _float64(-k))], 1_000 + k)
        assert rec.backlog == 10
    rec.close()
    values = _read_values(tmp_path / "bag")
    singles = [v for topic, v in values if topic == "/wheel/force_z" and v >= 0]
    assert singles == [float(k) for k in range(len(singles))]  # the oldest, in order, none lost
    assert len(singles) in (10, 11)  # the queue's 10, and one the thread may have taken first
    assert rec.written == len(values) and rec.written + rec.dropped == 20 + 2 * 10
    assert rec.dropped >= 20 - 11 + 2 * 9  # at most one write_many found room, counted per message
    assert rec.error is None


def test_a_backlog_below_one_is_refused(tmp_path):
    with pytest.raises(ValueError, match="max_backlog must be at least 1"):
        Recorder(str(tmp_path / "bag"), max_backlog=0)


def test_messages_at_log_time_zero_are_counted_not_recorded(tmp_path):
    """Sim time before the first /clock reads 0: such messages would make the bag start in 1970."""
    rec = Recorder(str(tmp_path / "bag"))
    rec.add_topic("/diagnostics_like", "std_msgs/msg/Float64")
    rec.write("/diagnostics_like", _float64(1.0), 0)
    rec.write_many([("/diagnostics_like", _float64(2.0))], 0)
    rec.write("/diagnostics_like", _float64(3.0), 1_700_000_000 * 10**9)
    rec.close()
    assert rec.before_clock == 2 and rec.written == 1
    assert _read_values(tmp_path / "bag") == [("/diagnostics_like", 3.0)]
