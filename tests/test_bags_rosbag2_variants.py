"""Bags in the other layouts rosbag2 allows, written by rosbags (a writer this project did not write).

One short record is written plain and then as per-message zstd (``compression_mode: message``),
file zstd (``compression_mode: file``, ``*.mcap.zstd``), MCAP chunk zstd (rosbags' ``storage``
mode), metadata version 8 and sqlite3 storage. The MCAP ones must read back to the plain bag's
bytes, messages and arrays, through :class:`BagReader` and :func:`load_bag`; sqlite3 and the
compression formats that cannot be read must give one clear line (CLI exit 2), never a traceback.
"""

from __future__ import annotations

import gc
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml

rosbag2 = pytest.importorskip("rosbags.rosbag2")
typesys = pytest.importorskip("rosbags.typesys")

from tire_start_ros.analysis.dataset import Dataset  # noqa: E402
from tire_start_ros.analysis.load import LoadError, load_bag  # noqa: E402
from tire_start_ros.bags import arrays as bag_arrays  # noqa: E402
from tire_start_ros.bags.reader import BagError, BagReader  # noqa: E402
from tire_start_ros.bags.schemas import schema_text  # noqa: E402
from tire_start_ros.cli.main import main as cli_main  # noqa: E402

TS = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
RATE = 100.0  # Hz: 2.5 s is 250 samples a topic, above the loader's minimum of 200 samples and 2 s
N = 250
T0_NS = 1_700_000_000_123_000_000
ONE_FLOAT_TOPICS = ["/wheel/force", "/road/height", "/measured/x1", "/measured/x2", "/vehicle/speed",
                    "/ambient/temperature"]
LOADED = ("x1", "x2", "force", "road_height", "speed", "ambient_c")


def _enum(cls_name: str, member: str):
    cls = getattr(rosbag2, cls_name, None)
    value = getattr(cls, member, None) if cls is not None else None
    if value is None:
        pytest.skip(f"this rosbags has no {cls_name}.{member}")
    return value


def _events() -> list[tuple[str, int, object]]:
    """(topic, log ns, message) in log-time order: the contract's one-float topics plus an Imu (a
    type the bulk path does not decode), with wheel/force and ambient/temperature stamped."""
    types = TS.types
    header, stamp_t = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    float64, vector3 = types["std_msgs/msg/Float64"], types["geometry_msgs/msg/Vector3"]
    wrench, wrench_stamped = types["geometry_msgs/msg/Wrench"], types["geometry_msgs/msg/WrenchStamped"]
    temperature, imu = types["sensor_msgs/msg/Temperature"], types["sensor_msgs/msg/Imu"]
    quaternion = types["geometry_msgs/msg/Quaternion"]
    rng = np.random.default_rng(3)
    dt_ns = int(1e9 / RATE)
    events = []
    for k in range(N):
        t = T0_NS + k * dt_ns
        stamp = stamp_t(t // 10**9, t % 10**9)
        fz = float(3000.0 + 200.0 * rng.standard_normal())  # N
        force = wrench(vector3(0.0, 0.0, fz), vector3(0.0, 0.0, 0.0))
        events += [
            ("/road/height", t, float64(float(0.01 * np.sin(k / 7.0)))),
            ("/wheel/force", t, wrench_stamped(header(stamp, "wheel"), force)),
            ("/measured/x1", t + 1000, float64(float(0.001 * rng.standard_normal()))),
            ("/measured/x2", t + 1000, float64(float(0.002 * rng.standard_normal()))),
            ("/imu/data", t + 2000, imu(header(stamp, "imu"), quaternion(0.0, 0.0, 0.0, 1.0), np.zeros(9),
                                          vector3(0.0, 0.0, 0.0), np.zeros(9), vector3(0.0, 0.0, 9.81),
                                          np.zeros(9))),
        ]
        if k % 10 == 0:
            events.append(("/vehicle/speed", t, float64(10.0 + k / 100.0)))
        if k % 100 == 0:
            events.append(("/ambient/temperature", t, temperature(header(stamp, ""), 12.5 + k / 1000.0, 0.0)))
    events.sort(key=lambda e: e[1])
    return events


def write_rosbags_bag(path: Path, *, storage: str = "mcap", mode: str = "none", version: int = 9) -> Path:
    """The record through ``rosbags.rosbag2.Writer``: ``storage`` mcap/sqlite3, ``mode`` none,
    message, file or storage (zstd), ``version`` of metadata.yaml."""
    plugin = _enum("StoragePlugin", storage.upper())
    writer = rosbag2.Writer(path, version=version, storage_plugin=plugin)
    if mode != "none":
        writer.set_compression(_enum("CompressionMode", mode.upper()), _enum("CompressionFormat", "ZSTD"))
    with writer as w:
        conns = {}
        for topic, log, msg in _events():
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
            w.write(conns[topic], log, TS.serialize_cdr(msg, msg.__msgtype__))
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("variants")
    return {"plain": write_rosbags_bag(root / "plain")}


def _variant(bags: dict[str, Path], name: str) -> Path:
    """Written on first use, so a variant rosbags cannot write skips only its own tests."""
    if name not in bags:
        kw = {"message": dict(mode="message"), "file": dict(mode="file"), "storage": dict(mode="storage"),
              "v8": dict(version=8), "sqlite3": dict(storage="sqlite3")}[name]
        bags[name] = write_rosbags_bag(bags["plain"].parent / name, **kw)
    return bags[name]


def _same_arrays(got: dict, want: dict) -> None:
    assert sorted(got) == sorted(want)
    for topic in want:
        for field in ("stamps_ns", "log_ns", "values"):
            np.testing.assert_array_equal(getattr(got[topic], field), getattr(want[topic], field),
                                          err_msg=f"{topic} {field}")
        assert got[topic].type_name == want[topic].type_name


def _same_dataset(got: Dataset, want: Dataset, got_name: str, want_name: str) -> None:
    assert got.n == want.n and got.dt == want.dt
    np.testing.assert_array_equal(got.t, want.t)
    for key in LOADED:
        np.testing.assert_array_equal(getattr(got, key), getattr(want, key), err_msg=key)
    assert [n.replace(got_name, want_name) for n in got.notes] == want.notes


def test_the_plain_bag_is_what_was_written(bags) -> None:
    r = BagReader(bags["plain"])
    assert r.warnings == []
    counts = {t: n for t, (_, n) in r.topics().items()}
    assert counts["/measured/x1"] == N and counts["/vehicle/speed"] == N // 10
    assert r.message_count == len(_events())
    arrays = r.read_arrays(ONE_FLOAT_TOPICS)
    assert sorted(arrays) == sorted(ONE_FLOAT_TOPICS)
    assert arrays["/vehicle/speed"].values[-1] == pytest.approx(10.0 + 240 / 100.0)
    assert float(np.std(arrays["/wheel/force"].values)) > 100.0  # real values, not zeros


@pytest.mark.parametrize("name", ["message", "file", "storage", "v8"])
def test_variant_reads_back_identical(bags, name, monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where a file-compressed bag is unpacked
    plain, path = BagReader(bags["plain"]), BagReader(_variant(bags, name))
    assert path.warnings == []
    assert path.topics() == plain.topics() and path.time_range_ns() == plain.time_range_ns()
    want_raw = list(plain.raw_messages())
    assert list(path.raw_messages()) == want_raw  # the same CDR bytes, in the same order
    stored = [m.message for m in path.raw_messages()]
    assert all(d[:2] == b"\x00\x01" for d in stored)  # decompressed: CDR little-endian headers
    for got, want in zip(path.messages(["/wheel/force", "/imu/data"]),
                         plain.messages(["/wheel/force", "/imu/data"]), strict=True):
        assert repr(got.message) == repr(want.message)  # decoded objects have no ==; float repr is exact
    _same_arrays(path.read_arrays(ONE_FLOAT_TOPICS), plain.read_arrays(ONE_FLOAT_TOPICS))
    monkeypatch.setattr(bag_arrays, "walk_chunks", lambda files, topics: None)  # the general path
    _same_arrays(path.read_arrays(ONE_FLOAT_TOPICS), plain.read_arrays(ONE_FLOAT_TOPICS))
    assert path.warnings == []


@pytest.mark.parametrize("compression", ["lz4", "zstd", "none"])
def test_chunks_written_by_the_mcap_library_read_back_identical(bags, compression, tmp_path) -> None:
    """The plain bag's messages rewritten by ``mcap``'s own Writer in small chunks, lz4 among them
    (our chunk walk reads zstd and none, lz4 goes through mcap's records): the same messages in the
    same order, and the same arrays."""
    from mcap.writer import CompressionType, Writer

    plain = BagReader(bags["plain"])
    path = tmp_path / f"{compression}.mcap"
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=4096, compression=CompressionType[compression.upper()])
        w.start("ros2", "mcap")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, (type_name, _) in plain.topics().items():
            if type_name not in schemas:
                schemas[type_name] = w.register_schema(type_name, "ros2msg", schema_text(type_name).encode())
            channels[topic] = w.register_channel(topic, "cdr", schemas[type_name])
        for k, m in enumerate(plain.raw_messages()):
            w.add_message(channels[m.topic], m.log_time_ns, m.message, m.log_time_ns, k)
        w.finish()
    got = BagReader(path)
    assert got._files[0].sequential_chunks is not None  # noqa: SLF001 - the chunk-by-chunk path is taken
    assert list(got.raw_messages()) == list(plain.raw_messages())
    _same_arrays(got.read_arrays(ONE_FLOAT_TOPICS), plain.read_arrays(ONE_FLOAT_TOPICS))
    assert got.warnings == []


@pytest.mark.parametrize("name", ["message", "file"])
def test_load_bag_gives_the_same_data(bags, name) -> None:
    path = _variant(bags, name)
    _same_dataset(load_bag(path), load_bag(bags["plain"]), path.name, "plain")


def test_the_compressions_are_what_rosbag2_writes(bags) -> None:
    """Guards the tests above: the variants really are compressed as metadata.yaml says."""
    for name, mode, suffix in (("message", "message", ".mcap"), ("file", "file", ".mcap.zstd")):
        path = _variant(bags, name)
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert (info["compression_mode"], info["compression_format"]) == (mode, "zstd")
        assert all(p.endswith(suffix) for p in info["relative_file_paths"])
    r = BagReader(_variant(bags, "message"))
    ch, _, data = next(r._files[0].iter_raw(None))  # noqa: SLF001 - the data as stored
    assert data[:4] == b"\x28\xb5\x2f\xfd"


def test_file_compression_leaves_no_temporary_file(bags, monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    path = _variant(bags, "file")
    before = sorted(p.name for p in path.iterdir())
    r = BagReader(path)
    assert len(list(tmp_path.glob("*.mcap"))) == 1  # one decompressed copy while the reader lives
    assert r.message_count == len(_events())
    del r
    gc.collect()
    assert list(tmp_path.iterdir()) == []
    assert sorted(p.name for p in path.iterdir()) == before  # nothing written into the bag


def test_compressed_files_without_metadata(bags, tmp_path) -> None:
    """A bare .mcap.zstd, a bare per-message-compressed .mcap and a directory without metadata.yaml:
    the zstd frames are recognised by their magic."""
    want = list(BagReader(bags["plain"]).raw_messages())
    zfile = next(_variant(bags, "file").glob("*.mcap.zstd"))
    zmsg = next(_variant(bags, "message").glob("*.mcap"))
    assert list(BagReader(zfile).raw_messages()) == want
    assert list(BagReader(zmsg).raw_messages()) == want
    bare = tmp_path / "nometa"
    bare.mkdir()
    shutil.copy(zfile, bare / zfile.name)
    r = BagReader(bare)
    assert list(r.raw_messages()) == want
    _same_arrays(r.read_arrays(ONE_FLOAT_TOPICS), BagReader(bags["plain"]).read_arrays(ONE_FLOAT_TOPICS))


def test_a_cut_compressed_file_is_recovered(bags, tmp_path) -> None:
    src = _variant(bags, "file")
    cut = tmp_path / "cut"
    shutil.copytree(src, cut)
    f = next(cut.glob("*.mcap.zstd"))
    data = f.read_bytes()
    f.write_bytes(data[: len(data) * 2 // 3])
    r = BagReader(cut)
    assert r.recovered and any("no valid summary" in w and f.name in w for w in r.warnings), r.warnings
    got = list(r.raw_messages())
    assert 0 < len(got) < r.message_count + 1
    assert got == list(BagReader(bags["plain"]).raw_messages())[: len(got)]


def _one_line_error(capsys, argv: list[str], *needles: str) -> str:
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


def test_sqlite3_storage_is_refused_in_one_line(bags, capsys) -> None:
    path = _variant(bags, "sqlite3")
    db3 = next(path.glob("*.db3"))
    for target in (path, db3):
        with pytest.raises(BagError, match=r"sqlite3 storage \(\.db3\) is not supported, only MCAP; convert"):
            BagReader(target)
        _one_line_error(capsys, ["info", str(target)], "sqlite3 storage", "rosbags-convert", str(path))
    with pytest.raises(LoadError, match="sqlite3 storage"):
        load_bag(path)
    renamed = path.parent / "sqlite_named_mcap"
    renamed.mkdir()
    shutil.copy(db3, renamed / "bag.mcap")  # a .db3 under another name: found by its header
    with pytest.raises(BagError, match="sqlite3 storage"):
        BagReader(renamed / "bag.mcap")


def _edited_copy(src: Path, dst: Path, **fields: str) -> Path:
    shutil.copytree(src, dst)
    meta = dst / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    doc["rosbag2_bagfile_information"].update(fields)
    meta.write_text(yaml.safe_dump(doc))
    return dst


@pytest.mark.parametrize("mode", ["message", "file"])
def test_another_compression_format_is_named(bags, mode, tmp_path, capsys) -> None:
    path = _edited_copy(_variant(bags, mode), tmp_path / "lz4", compression_format="lz4")
    with pytest.raises(BagError, match=f"{mode} compression with 'lz4' is not supported, only zstd"):
        BagReader(path)
    _one_line_error(capsys, ["info", str(path)], "lz4")


def test_data_that_is_not_compressed_as_declared(bags, tmp_path, capsys) -> None:
    """metadata.yaml claims per-message zstd over plain CDR: one line naming the file, every path."""
    path = _edited_copy(bags["plain"], tmp_path / "claims", compression_mode="message",
                        compression_format="zstd")
    r = BagReader(path)
    with pytest.raises(BagError, match="does not decompress"):
        r.read_arrays(ONE_FLOAT_TOPICS)
    with pytest.raises(BagError, match="does not decompress"):
        next(r.messages())
    with pytest.raises(LoadError, match="does not decompress"):
        load_bag(path)
    _one_line_error(capsys, ["diagnose", "--params", "normal", str(path)], "does not decompress")


def test_cli_info_on_the_variants(bags, capsys) -> None:
    assert cli_main(["info", "--json", str(bags["plain"])]) == 0
    want = json.loads(capsys.readouterr().out)
    for name in ("message", "file"):
        assert cli_main(["info", "--json", str(_variant(bags, name))]) == 0
        got = json.loads(capsys.readouterr().out)
        assert got["topics"] == want["topics"] and got["warnings"] == []
        assert (got["start_ns"], got["end_ns"]) == (want["start_ns"], want["end_ns"])
