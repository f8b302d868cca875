"""Contract §6 (issue 11, C12): a plain `pip install` gives the model, the tire, the bags and the
analysis; only the node and the live commands need the `[ros]` extra, and without it they say in
one line what to install.

The wheel is built once from a copy of the source tree and installed with its base dependencies
from the package index into a fresh venv (no system site packages, so a missing dependency shows).
Installing those dependencies (numpy, scipy, matplotlib, numba, ...) costs minutes, so the venv of
the base dependencies alone is made once per distinct set of declared dependencies (the wheel's
Requires-Dist, and the Python) in a cache folder (``TIRE_START_TEST_CACHE``, default
``~/.cache/tire_start_ros/tests``) and each session gets a hard-linked copy of it into which the
wheel is installed without dependencies: the copy holds exactly what pip resolved for the declared
dependencies, so an undeclared import still fails. ``TIRE_START_PLAIN_FRESH=1`` installs everything
from the index into a new venv instead.
That venv is checked to have no rclpy, then runs the offline commands. The bags it writes are
compared record by record with the same bags written here, under ROS (the `[ros,dev]` project
venv), which is the other half of "both installs".
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BAGS = REPO / "bags"
ROS_HINT = "pip install 'tire_start_ros[ros]'"
# What pip prints when it cannot reach the index (as opposed to a dependency that does not exist).
_OFFLINE = re.compile(r"NewConnectionError|Failed to establish a new connection|Temporary failure in name "
                      r"resolution|Name or service not known|Network is unreachable|ConnectTimeout|"
                      r"ReadTimeoutError|ProxyError|SSLError")
# Top-level entries left behind when the checkout is copied to build the wheel (not in it, or large).
_NOT_BUILT = {".git", ".venv", "build", "bags", "docs", "tests", "bench", "demo_out", ".ruff_cache",
              ".pytest_cache", ".hypothesis", "tire_start_ros.egg-info"}


def _not_built(folder: str, names: list[str]) -> set[str]:
    skip = {n for n in names if n == "__pycache__" or n.endswith(".pyc")}
    return skip | (_NOT_BUILT.intersection(names) if Path(folder) == REPO else set())


def _run(cmd: list[str], env: dict[str, str] | None = None, cwd: Path | None = None,
         timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The package's wheel, built without isolation from a copy (no build/ left in the checkout)."""
    src = tmp_path_factory.mktemp("build") / "src"
    shutil.copytree(REPO, src, ignore=_not_built, symlinks=True)
    out = tmp_path_factory.mktemp("wheel")
    r = _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
              "-w", str(out), str(src)], cwd=src)
    assert r.returncode == 0, r.stderr
    (whl,) = out.glob("tire_start_ros-*.whl")
    return whl


def _clean_env(venv: Path) -> dict[str, str]:
    """This environment without anything that would let the plain venv see ROS or the source tree."""
    drop = ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH",
            "CMAKE_PREFIX_PATH", "LD_LIBRARY_PATH", "RMW_IMPLEMENTATION")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    own = str(Path(sys.prefix).resolve())
    path = [p for p in env.get("PATH", "").split(os.pathsep)
            if p and not str(Path(p).resolve()).startswith(own)]
    env["PATH"] = os.pathsep.join([str(venv / "bin"), *path])
    return env


def _declared_dependencies(wheel: Path) -> list[str]:
    """The wheel's Requires-Dist lines without extras (what a plain `pip install` resolves)."""
    import zipfile

    with zipfile.ZipFile(wheel) as z:
        (meta,) = [n for n in z.namelist() if n.endswith(".dist-info/METADATA")]
        lines = z.read(meta).decode().splitlines()
    return sorted(line.split(":", 1)[1].strip() for line in lines
                  if line.startswith("Requires-Dist:") and "extra ==" not in line)


def _install(venv: Path, *args: str) -> None:
    """``pip install ARGS`` into ``venv``; skip when the index cannot be reached."""
    env = _clean_env(venv)
    t0 = time.monotonic()
    r = _run([str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", *args], env=env, timeout=900)
    took = time.monotonic() - t0
    if r.returncode != 0 and _OFFLINE.search(r.stderr):
        pytest.skip(f"the package index cannot be reached ({_OFFLINE.search(r.stderr).group(0)}); "
                    "the plain-install test needs it to install the base dependencies")
    assert r.returncode == 0, f"pip install {' '.join(args)} failed after {took:.0f} s:\n{r.stderr[-3000:]}"
    print(f"plain venv: pip install {' '.join(args)} took {took:.1f} s")


def _new_venv(venv: Path) -> None:
    r = _run([sys.executable, "-m", "venv", str(venv)])
    assert r.returncode == 0, r.stderr


def _cache_root() -> Path:
    root = Path(os.environ.get("TIRE_START_TEST_CACHE", Path.home() / ".cache" / "tire_start_ros" / "tests"))
    root.mkdir(parents=True, exist_ok=True)
    return root


def _base_venv(wheel: Path) -> Path:
    """The cached venv holding the wheel's base dependencies and nothing else (made once per
    dependency set and Python; a file lock keeps concurrent sessions from building it twice)."""
    import fcntl
    import hashlib

    key = hashlib.sha256(json.dumps([sys.version, _declared_dependencies(wheel)]).encode()).hexdigest()[:16]
    root = _cache_root()
    base = root / f"plain-venv-{key}"
    with open(root / f"plain-venv-{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for stale in root.glob("session-*"):  # left by a killed session a day ago or more
            if time.time() - stale.stat().st_mtime > 86400:
                shutil.rmtree(stale, ignore_errors=True)
        if not (base / "complete").is_file():
            shutil.rmtree(base, ignore_errors=True)
            building = root / f"plain-venv-{key}.building"
            shutil.rmtree(building, ignore_errors=True)
            _new_venv(building / "venv")
            _install(building / "venv", str(wheel))  # resolves the declared dependencies
            r = _run([str(building / "venv" / "bin" / "python"), "-m", "pip", "uninstall", "-y", "-q",
                      "tire_start_ros"], env=_clean_env(building / "venv"))
            assert r.returncode == 0, r.stderr
            (building / "complete").write_text(json.dumps(_declared_dependencies(wheel)))
            building.rename(base)
    return base / "venv"


@pytest.fixture(scope="module")
def plain(wheel, tmp_path_factory):
    """A venv with `pip install tire_start_ros` (no extras): (venv, environment for it)."""
    if os.environ.get("TIRE_START_PLAIN_FRESH") == "1":
        venv = tmp_path_factory.mktemp("plain") / "venv"
        _new_venv(venv)
        _install(venv, str(wheel))
        yield venv, _clean_env(venv)
        return
    import tempfile

    base = _base_venv(wheel)
    # A hard-linked copy beside the cache (one file system): pip and Python replace files (new
    # inodes) and never write into one, so the cached venv stays as it was.
    session = Path(tempfile.mkdtemp(prefix="session-", dir=base.parent.parent))
    try:
        venv = session / "venv"
        r = _run(["cp", "-al", str(base), str(venv)])
        assert r.returncode == 0, r.stderr
        _install(venv, "--no-deps", str(wheel))
        yield venv, _clean_env(venv)
    finally:
        shutil.rmtree(session, ignore_errors=True)


def tire_start(plain, *args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    venv, env = plain
    return _run([str(venv / "bin" / "tire-start"), *args], env=env, cwd=venv.parent, timeout=timeout)


def tire_start_ros(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The same command under the `[ros]` install this suite runs in (the source tree's code)."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return _run([sys.executable, "-m", "tire_start_ros.cli.main", *args], env=env, cwd=cwd)


def ok_json(r: subprocess.CompletedProcess[str]) -> dict:
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr, r.stderr
    return json.loads(r.stdout)


# -- the plain install ---------------------------------------------------------------------------
def test_plain_venv_has_no_ros(plain):
    venv, env = plain
    for module in ("rclpy", "std_msgs.msg", "rclpy.serialization"):
        r = _run([str(venv / "bin" / "python"), "-c", f"import {module}"], env=env, cwd=venv.parent)
        assert r.returncode != 0 and "ModuleNotFoundError" in r.stderr, (module, r.stderr)
    # and the package it runs is the wheel's, not this checkout
    r = _run([str(venv / "bin" / "python"), "-c", "import tire_start_ros; print(tire_start_ros.__file__)"],
             env=env, cwd=venv.parent)
    assert r.stdout.startswith(str(venv)), r.stdout


def test_model_and_tire_commands_work_without_ros(plain):
    doc = ok_json(tire_start(plain, "simulate", "--params", "adverse", "--duration", "0.5", "--json"))
    assert doc["samples"] == 501 and doc["x1"]["peak"] > 0
    doc = ok_json(tire_start(plain, "warmup", "--json"))
    assert doc["cold_soak"]["ambient_c"] == -30.0
    assert doc["drive"]["time_to_90_percent_s"]["temperature"] > 0
    doc = ok_json(tire_start(plain, "reproduce", "--json"))
    assert doc  # the seed paper's table


def test_bag_tools_work_without_ros(plain, tmp_path):
    doc = ok_json(tire_start(plain, "info", str(BAGS / "cold_start_drive"), "--json"))
    assert doc["message_count"] == 121320 and not doc["warnings"]
    assert doc["topics"]["/wheel/force"] == {"type": "geometry_msgs/msg/WrenchStamped", "count": 120000}
    doc = ok_json(tire_start(plain, "replay", str(BAGS / "cold_start_drive"), "--params", "normal",
                             "--out", str(tmp_path / "out"), "--json"))
    assert doc["inputs"] == {"wheel/force": 120000, "ambient/temperature": 120, "vehicle/speed": 1200}
    assert doc["output_samples"] == 120000 and doc["rejected"] == {}


def test_diagnose_works_without_ros(plain):
    doc = ok_json(tire_start(plain, "diagnose", str(BAGS / "measured_demo"), "--params", "normal", "--json"))
    assert doc["cause"] == "tire_warmup"  # the effect hidden in the bundled bag (bags/README.md)
    assert doc["extended"]["fit_percent"]["x1"] > doc["baseline"]["fit_percent"]["x1"]


def _records(bag: Path) -> dict:
    """Everything an MCAP bag holds, except the header's library string (names the mcap version)."""
    from mcap.reader import make_reader

    (mcap,) = bag.glob("*.mcap")
    with open(mcap, "rb") as fh:
        reader = make_reader(fh)
        profile = reader.get_header().profile
        summary = reader.get_summary()
        schemas = {s.id: (s.name, s.encoding, s.data) for s in summary.schemas.values()}
        channels = {c.id: (c.topic, c.message_encoding, schemas[c.schema_id], dict(c.metadata))
                    for c in summary.channels.values()}
        messages = [(channels[c.id][0], m.log_time, m.publish_time, m.sequence, m.data)
                    for _, c, m in reader.iter_messages(log_time_order=False)]
    text = (bag / "metadata.yaml").read_text()
    return {"profile": profile, "channels": sorted(channels.values()),
            "messages": messages, "metadata": text}


def test_bags_written_without_ros_equal_those_written_with_ros(plain, tmp_path):
    """synth, replay and import-csv give the same bag from both installs: same ros2msg schemas,
    type hashes, QoS metadata and CDR payloads (the plain one uses the bundled .msg definitions)."""
    pytest.importorskip("rclpy", reason="the comparison needs this suite's [ros] install")
    csv = tmp_path / "log.csv"
    csv.write_text("t,force,temp,speed\n" + "".join(
        f"{i / 100:.2f},{1000 + i},{-30 + i / 10:.1f},{i / 4:.2f}\n" for i in range(300)))
    commands = {
        "synth": ["synth", "--effect", "flat_spot", "--duration", "4", "--tpms", "--out", "{d}/synth"],
        "replay": ["replay", "{d}/synth", "--params", "normal", "--out", "{d}/replay"],
        "import": ["import-csv", str(csv), "--map", "2=wheel/force", "--map", "3=measured/tire_temperature",
                   "--map", "4=vehicle/speed", "--out", "{d}/import"],
    }
    for side in ("plain", "ros"):
        d = tmp_path / side
        d.mkdir()
        for args in commands.values():
            argv = [a.format(d=d) for a in args]
            r = tire_start(plain, *argv) if side == "plain" else tire_start_ros(*argv, cwd=tmp_path)
            assert r.returncode == 0, (side, argv, r.stderr[-3000:])
    for name in commands:
        plain_bag, ros_bag = _records(tmp_path / "plain" / name), _records(tmp_path / "ros" / name)
        assert plain_bag["messages"], name
        assert all(ch[3]["topic_type_hash"].startswith("RIHS01_") for ch in plain_bag["channels"]), name
        assert plain_bag == ros_bag, f"{name}: the bag written without ROS differs from the one with ROS"


_BIG_ENDIAN_BAG = r"""
import json, math, struct, sys
from tire_start_ros.bags.writer import BagWriter
def header(ns):
    sec, nsec = divmod(ns, 10**9)
    head = b"\x00\x00\x00\x00" + struct.pack(">iII", sec, nsec, 6) + b"wheel\x00"
    return head + bytes(-(len(head) - 4) % 8)
for name, big in (("le", False), ("be", True)):
    with BagWriter(sys.argv[1] + "/" + name, wall_clock=False) as w:
        w.add_topic("wheel/force", "geometry_msgs/msg/WrenchStamped")
        w.add_topic("vehicle/speed", "std_msgs/msg/Float64")
        for i in range(2000):
            ns, fz = 10**9 + i * 10**6, 500.0 * math.sin(i / 20)
            if big:
                w.write("wheel/force", header(ns) + struct.pack(">6d", 0, 0, fz, 0, 0, 0), ns)
                w.write("vehicle/speed", b"\x00\x00\x00\x00" + struct.pack(">d", 10.0), ns)
            else:
                from tire_start_ros.bags import cdr
                w.write("wheel/force", cdr.wrench_stamped(ns, fz, "wheel"), ns)
                w.write("vehicle/speed", cdr.float64(10.0), ns)
"""

_READ_X1 = r"""
import json, sys
from tire_start_ros.bags.reader import BagReader
out = {}
for name in ("le", "be"):
    msgs = list(BagReader(sys.argv[1] + "/" + name + "_out").messages(["suspension/x1"]))
    out[name] = [[m.log_time_ns, m.message.data] for m in msgs]
print(json.dumps(out))
"""


def test_a_bag_our_fast_decoder_does_not_know_decodes_from_its_schema_without_ros(plain, tmp_path):
    """Big-endian CDR is not the contract's plain layout: without rclpy, the reader decodes it from
    the schema stored in the bag, and replay gives the same outputs as for the little-endian bag."""
    venv, env = plain
    py = str(venv / "bin" / "python")
    r = _run([py, "-c", _BIG_ENDIAN_BAG, str(tmp_path)], env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("le", "be"):
        ok_json(tire_start(plain, "replay", str(tmp_path / name), "--params", "normal",
                           "--out", str(tmp_path / f"{name}_out"), "--json"))
    r = _run([py, "-c", _READ_X1, str(tmp_path)], env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    x1 = json.loads(r.stdout)
    assert len(x1["be"]) == 2000 and x1["be"] == x1["le"]
    assert max(abs(v) for _, v in x1["be"]) > 1e-6  # the force moved the wheel


def _one_line_ros_hint(r: subprocess.CompletedProcess[str], who: str) -> None:
    assert r.returncode != 0, r.stdout
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"{who}: error: the ROS 2 wheels are not installed"), lines[0]
    assert ROS_HINT in lines[0] and "rclpy" in lines[0]


def test_live_commands_say_in_one_line_what_to_install(plain, tmp_path):
    bag = str(BAGS / "cold_start_drive")
    _one_line_ros_hint(tire_start(plain, "play", bag), "tire-start play")
    _one_line_ros_hint(tire_start(plain, "record", str(tmp_path / "rec"), "wheel/force"), "tire-start record")
    _one_line_ros_hint(tire_start(plain, "monitor", "--duration", "1"), "tire-start monitor")
    assert not (tmp_path / "rec").exists()
    assert tire_start(plain, "play", "--help").returncode == 0  # the parser itself needs no ROS


def test_the_node_says_in_one_line_what_to_install(plain):
    venv, env = plain
    # the console script and the executable `ros2 run tire_start_ros suspension_node` starts
    for exe in (venv / "bin" / "suspension_node", venv / "lib" / "tire_start_ros" / "suspension_node"):
        _one_line_ros_hint(_run([str(exe)], env=env, cwd=venv.parent, timeout=60), "suspension_node")


# -- the [ros] install ---------------------------------------------------------------------------
def test_with_ros_the_live_command_starts(tmp_path):
    """The other half: under the [ros] install (this suite's venv) the same play runs and publishes."""
    pytest.importorskip("rclpy", reason="this suite runs without the [ros] extra")
    from tire_start_ros.node.entry import missing_ros

    assert missing_ros() is None
    csv = tmp_path / "log.csv"
    csv.write_text("t,speed\n0,1\n0.01,2\n0.02,3\n")
    assert tire_start_ros("import-csv", str(csv), "--map", "2=vehicle/speed", "--out", str(tmp_path / "b"),
                          cwd=tmp_path).returncode == 0
    doc = ok_json(tire_start_ros("play", str(tmp_path / "b"), "--quiet", "--json", cwd=tmp_path))
    assert doc["published"] == 3


def test_bundled_message_definitions_match_the_installed_ros_interfaces():
    """The plain install's .msg copies and hashes are ROS 2's own; a new contract type needs them
    (regenerate with `.venv/bin/python scripts/bundle_msg_definitions.py`)."""
    pytest.importorskip("std_msgs.msg", reason="needs the installed ROS 2 interfaces to compare with")
    from tire_start_ros.bags import schemas
    from tire_start_ros.bags.msg_definitions import MSG_TEXTS, TYPE_HASHES
    from tire_start_ros.bags.topics import TOPIC_TYPES

    stale = "out of date: run .venv/bin/python scripts/bundle_msg_definitions.py"
    for key, text in MSG_TEXTS.items():
        pkg, name = key.split("/")
        installed = schemas._interface_file(pkg, name, ".msg")  # noqa: SLF001 - the installed file only
        assert installed is not None and installed.read_text(encoding="utf-8") == text, f"{key}: {stale}"
    for full in set(TOPIC_TYPES.values()):
        assert TYPE_HASHES.get(full) == schemas.type_hash(full), f"{full}: {stale}"
        pkg, name = schemas.split_type(full)
        queue, seen = [f"{pkg}/{name}"], set()
        while queue:  # the type and everything its schema text pulls in
            dep = queue.pop()
            if dep not in seen:
                seen.add(dep)
                assert dep in MSG_TEXTS, f"{dep} (used by {full}): {stale}"
                queue += schemas._dependencies(dep.split("/")[0], MSG_TEXTS[dep])  # noqa: SLF001
