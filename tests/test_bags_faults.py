"""Damaged bags: killed recorder, truncation, empty, corrupt, missing/disagreeing metadata, full disk."""

from __future__ import annotations

import os
import resource
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")
pytest.importorskip("mcap")

from tire_start_ros.bags import BagError, BagReader, BagWriter  # noqa: E402
from tire_start_ros.node.messages import message_cdr  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
T0 = 1_700_000_000_000_000_000

# Writes 1 kHz on two topics with log time = wall time, printing the count after every flush.
WRITER = r"""
import sys, time
from tire_start_ros.bags import BagWriter
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64
w = BagWriter(sys.argv[1], compression=sys.argv[2], chunk_interval_s=float(sys.argv[3]))
w.add_topic("a", "std_msgs/msg/Float64"); w.add_topic("b", "std_msgs/msg/Float64")
i = 0
t0 = time.monotonic()
while True:
    t = time.time_ns()
    w.write("a", serialize_message(Float64(data=float(i))), t)
    w.write("b", serialize_message(Float64(data=-float(i))), t)
    i += 1
    if i % 1000 == 0:
        print(i, flush=True)
    if len(sys.argv) > 4 and time.monotonic() - t0 > float(sys.argv[4]):
        w.close(); break
    time.sleep(max(0.0, t0 + i * 1e-3 - time.monotonic()))
"""


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tire_start_ros.cli.main", *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=60)


def no_traceback(p: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in p.stderr and "Traceback" not in p.stdout, p.stderr


def small_bag(path: Path, n: int = 3000, compression: str = "zstd") -> Path:
    from std_msgs.msg import Float64

    with BagWriter(path, compression=compression) as w:
        w.add_topic("x", "std_msgs/msg/Float64")
        for i in range(n):
            w.write("x", message_cdr(Float64(data=float(i))), T0 + i * 1_000_000)  # 1 chunk per second
    return path


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_sigkill_leaves_complete_chunks(tmp_path, compression):
    bag = tmp_path / "killed"
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(bag), compression, "1.0"], env=ENV,
                         stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    seen = 0
    while seen < 3000 and time.monotonic() < deadline:  # ~3 s of writing
        seen = int(p.stdout.readline() or 0)
    time.sleep(0.3)
    p.send_signal(signal.SIGKILL)
    p.wait()
    mcap = bag / "killed_0.mcap"
    assert not (bag / "metadata.yaml").exists()
    r = BagReader(bag)
    assert r.recovered
    assert any("no metadata.yaml" in w for w in r.warnings)
    assert any("recovered" in w and "complete chunks" in w for w in r.warnings)
    n = r.topics()["/a"][1]
    # chunks close every second: at most ~1.3 s of messages (1 kHz) may be lost
    assert n >= seen - 1400, (n, seen)
    vals = [m.message.data for m in r.messages(["a"])]
    assert vals == [float(i) for i in range(len(vals))]
    got = [m.message.data for m in r.messages(["/b"])]
    assert got == [-v for v in vals]
    p2 = cli("info", str(bag), "--json")
    no_traceback(p2)
    assert p2.returncode == 0 and "warning" in p2.stderr and "recovered" in p2.stderr
    p3 = cli("info", str(mcap))
    no_traceback(p3)
    assert p3.returncode == 0


def test_truncated_file_recovers(tmp_path):
    bag = small_bag(tmp_path / "b")
    data = (bag / "b_0.mcap").read_bytes()
    for cut in (len(data) - 10, len(data) // 2, 200):
        f = tmp_path / f"cut{cut}.mcap"
        f.write_bytes(data[:cut])
        r = BagReader(f)
        n = r.message_count
        assert r.recovered and r.warnings and "lost" in r.warnings[0] or cut == len(data) - 10
        assert [m.message.data for m in r.messages()] == [float(i) for i in range(n)]
        no_traceback(cli("info", str(f)))
        if cut == len(data) - 10:  # inside the summary: every message read, and said so
            assert n == 3000 and "no message was lost" in r.warnings[0], r.warnings
            said = r.warnings[0]
            assert "bytes were the end of the file" in said and "incomplete chunk" not in said
    # Cut among the message indexes after the first chunk (found from outside: "the end of the file's
    # index and summary records ... no message was lost" while every later chunk was gone).
    records, o = [], 8
    while o + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, o)
        records.append((opcode, o))
        o += 9 + length
    index_at = next(at for (op, at), (nxt, _) in zip(records, records[1:], strict=False)
                    if op == 0x07 and nxt in (0x06, 0x07))
    f = tmp_path / "cut_index.mcap"
    f.write_bytes(data[: index_at + 5])
    r = BagReader(f)
    said = r.warnings[0]
    assert 0 < r.message_count < 3000 and "no message was lost" not in said, said
    assert "message index of a chunk) were lost, and with them any message recorded after it" in said, said
    from tire_start_ros.fleet.jobs import classify

    for cut in (5, 30):  # inside the magic, inside the header record (found from outside: "not an
        f = tmp_path / f"tiny{cut}.mcap"  # MCAP file (error: unpack requires a buffer of 8 bytes)")
        f.write_bytes(data[:cut])
        with pytest.raises(BagError, match=f"a truncated MCAP file: only {cut} bytes") as err:
            BagReader(f)
        assert classify(str(err.value)) == "truncated bag"
        p = cli("info", str(f))
        no_traceback(p)
        assert p.returncode == 2 and "a truncated MCAP file" in p.stderr


def test_empty_missing_and_not_a_bag(tmp_path):
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(BagError, match="empty"):
        BagReader(tmp_path / "empty.mcap")
    with pytest.raises(BagError, match="no such bag"):
        BagReader(tmp_path / "nope")
    (tmp_path / "d").mkdir()
    with pytest.raises(BagError, match="no .mcap"):
        BagReader(tmp_path / "d")
    (tmp_path / "junk.mcap").write_bytes(os.urandom(5000))
    with pytest.raises(BagError, match="not an MCAP"):
        BagReader(tmp_path / "junk.mcap")
    for target in ("empty.mcap", "nope", "d", "junk.mcap"):
        p = cli("info", str(tmp_path / target))
        no_traceback(p)
        assert p.returncode == 2 and p.stderr.count("\n") == 1


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_corrupt_chunk_is_skipped_with_a_warning(tmp_path, compression):
    """20 bytes overwritten inside a chunk of a finalised bag (its summary intact): the chunk fails
    its CRC (or does not decompress); it is skipped with a warning naming it, every other message
    reads back unchanged, and `tire-start info` says so without failing."""
    from mcap.reader import SeekingReader

    bag = small_bag(tmp_path / "c", compression=compression)
    f = bag / "c_0.mcap"
    with open(f, "rb") as fh:
        chunks = sorted(SeekingReader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 3
    middle = chunks[1]  # overwrite 20 bytes inside the second chunk's (compressed) records
    at = middle.chunk_start_offset + middle.chunk_length // 2
    data = bytearray(f.read_bytes())
    data[at:at + 20] = b"\xff" * 20
    f.write_bytes(bytes(data))
    r = BagReader(bag)
    assert r.warnings == []  # the summary is intact: nothing is known yet
    values = [m.message.data for m in r.messages()]
    assert any("corrupt chunk" in w and "skipped" in w and "c_0.mcap" in w for w in r.warnings), r.warnings
    assert 1000 < len(values) < 3000  # one chunk (≈ 1 s of the 3 s) lost, the rest kept
    assert values == sorted(values) and set(values) <= {float(i) for i in range(3000)}
    lost = sorted(set(range(3000)) - {int(v) for v in values})
    assert lost == list(range(lost[0], lost[-1] + 1))  # one contiguous block: exactly that chunk
    assert values[0] == 0.0 or values[-1] == 2999.0
    p = cli("info", str(bag))
    no_traceback(p)
    assert p.returncode == 0 and "corrupt chunk" in p.stderr, p.stderr


def test_missing_and_disagreeing_metadata(tmp_path):
    bag = small_bag(tmp_path / "m")
    meta = bag / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    doc["rosbag2_bagfile_information"]["message_count"] = 7
    doc["rosbag2_bagfile_information"]["topics_with_message_count"][0]["message_count"] = 7
    meta.write_text(yaml.safe_dump(doc))
    r = BagReader(bag)
    assert r.message_count == 3000
    assert any("disagrees" in w for w in r.warnings)
    meta.write_text("{{{ not yaml")
    r = BagReader(bag)
    assert r.message_count == 3000 and any("unreadable" in w for w in r.warnings)
    meta.unlink()
    r = BagReader(bag)
    assert r.message_count == 3000 and any("no metadata.yaml" in w for w in r.warnings)
    p = cli("info", str(bag))
    no_traceback(p)
    assert p.returncode == 0 and "warning" in p.stderr


DISKFULL = r"""
import sys
from tire_start_ros.bags import BagWriter, BagWriteError
from tire_start_ros.node.messages import message_cdr
from std_msgs.msg import Float64
w = BagWriter(sys.argv[1], compression="none")
w.add_topic("x", "std_msgs/msg/Float64")
try:
    for i in range(10**7):
        w.write("x", message_cdr(Float64(data=float(i))), 1_700_000_000_000_000_000 + i * 1_000_000)
    w.close()
except BagWriteError as exc:
    print("ERROR", exc)
    w.close()
"""


def test_disk_full_gives_clear_error(tmp_path):
    limit = 400_000

    def preexec():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    bag = tmp_path / "full"
    p = subprocess.run([sys.executable, "-c", DISKFULL, str(bag)], env=ENV, capture_output=True, text=True,
                       timeout=60, preexec_fn=preexec)
    assert "Traceback" not in p.stderr, p.stderr
    assert p.stdout.startswith("ERROR") and "file size limit" in p.stdout, p.stdout
    r = BagReader(bag)
    assert r.recovered
    n = r.message_count
    assert n > 1000
    assert [m.message.data for m in r.messages()] == [float(i) for i in range(n)]
    no_traceback(cli("info", str(bag)))


def test_writer_refuses_existing_path(tmp_path):
    from tire_start_ros.bags import BagWriteError

    small_bag(tmp_path / "e", n=10)
    with pytest.raises(BagWriteError, match="already exists"):
        BagWriter(tmp_path / "e")
    shutil.rmtree(tmp_path / "e")


@pytest.mark.parametrize("text", ["rosbag2_bagfile_information: 5", "[1, 2]", "rosbag2_bagfile_information:\n"
                                  "  relative_file_paths: [5]\n", "rosbag2_bagfile_information:\n"
                                  "  topics_with_message_count: [1]\n  message_count: x\n", "\xff\xfe"])
def test_malformed_metadata_is_a_warning(tmp_path, text):
    bag = small_bag(tmp_path / "mm", n=10)
    (bag / "metadata.yaml").write_text(text, encoding="latin-1")
    r = BagReader(bag)
    assert r.message_count == 10 and r.warnings
