"""``tire-start fleet``: a generated fleet through Dask worker processes into the DuckDB store.

One fleet of 13 bags (9 generated records: several vehicles and namespaces, each effect of
EFFECTS once and two clean; one corrupt, one empty, one without measured topics, one too short),
generated once for the module, short (5 s at 100 Hz, about 3 s of CPU a bag; 8 s cost 4 s: the
optimiser's fixed iterations dominate, and 4 s missed two causes of 16) so the module stays cheap
(issue 15: two records of each effect cost 21 CPU-s more and tested the same fleet code). The fleet is
diagnosed once on a 2-worker local cluster of worker processes, during which one worker is
SIGKILLed while it fits a bag; and one bag of each place and the bad ones once more on 1 worker
through a subprocess of the real entry point, SIGKILLed half-way and then resumed. The two stores
must hold identical rows for those bags. The replay part
records outputs with the replay code path and changes a parameter; it runs on the same 2-worker
cluster (``--address``).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("distributed")
duckdb = pytest.importorskip("duckdb")
psutil = pytest.importorskip("psutil")

from tire_start_ros.bags.reader import BagReader  # noqa: E402
from tire_start_ros.bags.writer import BagWriter  # noqa: E402
from tire_start_ros.cli.main import main  # noqa: E402
from tire_start_ros.fleet.store import Store, rows_as_dicts  # noqa: E402
from tire_start_ros.fleet.summary import summarize  # noqa: E402
from tire_start_ros.testing.input_bags import write_bag, write_input_bag  # noqa: E402
from tire_start_ros.testing.synth import generate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DURATION, RATE, STRENGTH = 5.0, 100.0, 1.5
EFFECTS = ("parameter_mismatch", "tire_warmup", "speed_damping", "progressive_stiffness", "tire_liftoff",
           "flat_spot", "sensor_delay")
N_BAGS, N_RECORDS = 13, 9
# Where each record goes: (vehicle in rosbag2 custom_data, topic namespace).
PLACES = ((None, None), ("car_a", None), (None, "car_b/front_left"), (None, "car_c"), (None, "front_right"))
# Columns that hold wall-clock time or where the run happened (not compared between runs).
WALL_CLOCK = {"seconds", "finished_at", "mtime_ns", "path", "code_version"}
# Keys of the diagnose JSON that are timings (wherever they sit: a candidate's fit_seconds, the
# reference model's seconds), and "data" (the bag's path and load/diagnose times).
TIMING_KEYS = {"fit_seconds", "seconds", "data"}


def _namespaced_copy(src: Path, dst: Path, namespace: str) -> None:
    """The bag ``src`` with every topic moved under ``/namespace`` (as a four-corner car records)."""
    reader = BagReader(src)
    with BagWriter(dst, wall_clock=False) as w:
        for topic, (type_name, _) in sorted(reader.topics().items()):
            w.add_topic(f"{namespace}/{topic.strip('/')}", type_name)
        for topic, _, log_ns, data in reader.raw_messages():
            w.write(f"{namespace}/{topic.strip('/')}", data, log_ns)


def _car_bag(corner_bags: dict[str, Path], dst: Path) -> None:
    """One bag of a whole car: each source bag's topics under its corner's namespace."""
    readers = {ns: BagReader(src) for ns, src in corner_bags.items()}
    with BagWriter(dst, wall_clock=False) as w:
        for ns, reader in readers.items():
            for topic, (type_name, _) in sorted(reader.topics().items()):
                w.add_topic(f"/{ns}/{topic.strip('/')}", type_name)
        events = sorted((log_ns, f"/{ns}/{topic.strip('/')}", data) for ns, reader in readers.items()
                        for topic, _, log_ns, data in reader.raw_messages())
        for log_ns, topic, data in events:
            w.write(topic, data, log_ns)


def _set_vehicle(bag: Path, vehicle: str) -> None:
    """rosbag2's ``custom_data`` (``ros2 bag record --custom-data vehicle=...``) in metadata.yaml."""
    import yaml

    meta = bag / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    doc["rosbag2_bagfile_information"]["custom_data"] = {"vehicle": vehicle}
    meta.write_text(yaml.safe_dump(doc, sort_keys=False))


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> dict:
    """The fleet: bag paths with their truth, written once."""
    root = tmp_path_factory.mktemp("fleet")
    bags = root / "bags"
    scratch = root / "scratch"
    truth: dict[str, str] = {}
    records = [("none", 100 + s) for s in range(2)] + [(e, 200 + 10 * i) for i, e in enumerate(EFFECTS)]
    assert len(records) == N_RECORDS
    for i, (effect, seed) in enumerate(records):
        vehicle, namespace = PLACES[i % len(PLACES)]
        data = generate(effect, STRENGTH, seed=seed, duration=DURATION, rate=RATE).data
        folder = bags / (vehicle or (namespace or "plain").split("/")[0])
        name = f"{i:02d}_{effect}"
        if namespace:
            write_bag(data, scratch / name)
            _namespaced_copy(scratch / name, folder / name, namespace)
        else:
            write_bag(data, folder / name)
            if vehicle:
                _set_vehicle(folder / name, vehicle)
        truth[str(folder / name)] = effect
    bad = bags / "bad"
    bad.mkdir()
    (bad / "empty.mcap").write_bytes(b"")
    good = next((bags / "plain").glob("*/*.mcap")).read_bytes()
    (bad / "corrupt.mcap").write_bytes(good[:8] + bytes(b ^ 0x5A for b in good[8:4000]))
    write_input_bag(bad / "inputs_only", seconds=3.0, rate_hz=100)
    write_bag(generate("none", STRENGTH, seed=99, duration=2.0, rate=RATE).data, bad / "short")
    return {"root": root, "bags": bags, "truth": truth, "bad": bad}


@pytest.fixture(scope="module")
def cluster() -> Any:
    """The 2-worker local cluster of worker processes (the one ``--workers 2`` starts), owned by the
    test so it can kill a worker; the fleet commands reach it with ``--address``."""
    from tire_start_ros.fleet.engine import local_cluster

    c = local_cluster(2, dashboard_address=None)
    yield c
    c.close()


def _kill_a_worker_holding_a_bag(client: Any, pids: dict[str, int], run: threading.Thread) -> tuple[str, int]:
    """SIGKILL a worker process once it has held one bag's task for 0.3 s (a fit takes seconds, an
    error bag milliseconds, so this is a bag being fitted). (task key, pid) killed."""
    seen: dict[tuple[str, str], float] = {}
    t_end = time.monotonic() + 120
    while run.is_alive() and time.monotonic() < t_end:
        now = time.monotonic()
        for w, keys in client.processing().items():
            for key in keys:
                held = w in pids and str(key).startswith("fleet-diagnose-")
                if held and now - seen.setdefault((w, str(key)), now) >= 0.3:
                    os.kill(pids[w], signal.SIGKILL)
                    return str(key), pids[w]
        time.sleep(0.05)
    raise AssertionError("no worker held a bag for 0.3 s")


@pytest.fixture(scope="module")
def two_workers(fleet, cluster) -> dict:
    """``fleet diagnose`` over the whole fleet on the 2-worker cluster; one worker process is
    SIGKILLed while it fits a bag."""
    from distributed import Client

    out = fleet["root"] / "results_2"
    rc: list[int] = []
    with Client(cluster) as client:
        pids = client.run(os.getpid)
        run = threading.Thread(target=lambda: rc.append(main(
            ["fleet", "diagnose", str(fleet["bags"]), "--params", "normal", "--out", str(out),
             "--address", cluster.scheduler_address])))
        run.start()
        try:
            victim, pid = _kill_a_worker_holding_a_bag(client, pids, run)
        finally:
            run.join(timeout=300)
    assert not run.is_alive(), "fleet diagnose did not finish"
    started: dict[str, int] = {}
    for entry in cluster.scheduler.transition_log:
        key, finish = str(entry[0]), entry[2]
        if key.startswith("fleet-diagnose-") and finish == "processing":
            started[key] = started.get(key, 0) + 1
    return {"rc": rc, "out": out, "victim": victim, "victim_pid": pid, "started": started}


def _table(out: Path, table: str) -> list[dict]:
    with Store(out, read_only=True) as store:
        return rows_as_dicts(store, table)


def _without_timings(doc: Any) -> Any:
    """The diagnose JSON without its timing keys, at any depth."""
    if isinstance(doc, dict):
        return {k: _without_timings(v) for k, v in doc.items() if k not in TIMING_KEYS}
    if isinstance(doc, list):
        return [_without_timings(v) for v in doc]
    return doc


def _comparable(out: Path, bag_hashes: set[str] | None = None) -> dict[str, list[dict]]:
    """Every table's rows (of these bags only, if given) without wall-clock columns; result_json
    without its timings."""
    tables = {}
    for t in ("bags", "diagnoses", "candidates", "errors"):
        rows = []
        for r in _table(out, t):
            if bag_hashes is not None and r["bag_hash"] not in bag_hashes:
                continue
            r = {k: v for k, v in r.items() if k not in WALL_CLOCK}
            if "result_json" in r:
                r["result_json"] = _without_timings(json.loads(r["result_json"]))
            rows.append(r)
        tables[t] = rows
    return tables


def _by_path(out: Path) -> dict[str, dict]:
    with Store(out, read_only=True) as store:
        cur = store.con.execute("SELECT b.path, b.vehicle, b.namespace, d.* FROM diagnoses d JOIN bags b "
                                "USING (bag_hash)")
        cols = [c[0] for c in cur.description]
        return {r[0]: dict(zip(cols, r, strict=True)) for r in cur.fetchall()}


def test_fleet_diagnose_names_the_causes_and_keeps_the_errors(fleet, two_workers):
    assert two_workers["rc"] == [0]
    rows = _by_path(two_workers["out"])
    truth = fleet["truth"]
    assert set(rows) == set(truth), "every generated record has a diagnosis row (the killed one too)"
    right = [p for p, effect in truth.items() if rows[p]["cause"] == effect]
    wrong = {Path(p).name: rows[p]["cause"] for p in truth if p not in right}
    # The diagnosis names a moderate effect in 5 s of data almost always (README: detection rate);
    # allow one miss out of 9, but no crash.
    assert len(right) >= len(truth) - 1, wrong
    for r in rows.values():
        causes = json.loads(r["causes"])  # contract 5: every effect kept, best first; cause the first
        assert isinstance(causes, list)
        if r["cause"] not in ("none", "parameter_mismatch", "unexplained"):
            assert causes[0] == r["cause"]
        assert r["baseline_fit_x1"] is not None and r["extended_fit_x2"] is not None
        assert json.loads(r["result_json"])["cause"] == r["cause"]
        assert r["tire_temperature_c"] == pytest.approx(-30.0, abs=5.0)  # modelled, -30 degC soak
    vehicles = {Path(p).name: (r["vehicle"], r["namespace"]) for p, r in rows.items()}
    assert vehicles["00_none"] == (None, None)
    assert vehicles["01_none"] == ("car_a", None)
    assert vehicles["02_parameter_mismatch"] == ("car_b", "car_b/front_left")
    assert vehicles["03_tire_warmup"] == ("car_c", "car_c")
    assert vehicles["04_speed_damping"] == (None, "front_right")  # a corner, not a car
    errors = {Path(e["path"]).name: e for e in _table(two_workers["out"], "errors")}
    assert set(errors) == {"empty.mcap", "corrupt.mcap", "inputs_only", "short"}
    assert errors["empty.mcap"]["reason"] == "empty bag"
    assert errors["inputs_only"]["reason"] == "no measured topic"
    assert "measured/x1" in errors["inputs_only"]["error"]
    assert errors["corrupt.mcap"]["reason"] == "corrupt bag"
    assert errors["short"]["reason"] == "too short" and "2 s" in errors["short"]["error"]
    assert all(e["attempts"] == 1 and not e["transient"] and e["job"] == "diagnose" for e in errors.values())
    candidates = _table(two_workers["out"], "candidates")
    assert {c["bag_hash"] for c in candidates} == {r["bag_hash"] for r in rows.values()}
    parquet = two_workers["out"] / "parquet"
    count = "SELECT count(*) FROM '{}'"
    assert duckdb.sql(count.format(parquet / "diagnoses.parquet")).fetchall()[0][0] == len(truth)
    assert duckdb.sql(count.format(parquet / "errors.parquet")).fetchall()[0][0] == 4


def test_a_killed_worker_loses_only_its_bag_which_is_retried(fleet, two_workers):
    """The worker SIGKILLed in the 2-worker run: dead, its bag given to a worker a second time and
    diagnosed (its row is in the store, no error row); every other bag went to a worker as usual."""
    pid, victim, started = two_workers["victim_pid"], two_workers["victim"], two_workers["started"]
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    assert started[victim] == 2, started
    assert len(started) == N_BAGS and all(n >= 1 for n in started.values()), started
    assert len(_by_path(two_workers["out"])) == N_RECORDS
    assert not [e for e in _table(two_workers["out"], "errors") if e["transient"]]


def _worker_settings() -> dict[str, Any]:
    import dask

    return {"MALLOC_TRIM_THRESHOLD_": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
            "profile": dask.config.get("distributed.worker.profile.enabled")}


def test_local_cluster_workers_run_without_dasks_costly_defaults(cluster, two_workers):
    """The two settings that cost a fit 27 % on a worker (README, Throughput) are off in the
    worker processes themselves, the one the nanny restarted after the kill included; BLAS stays
    on one thread as in the serial loop."""
    from distributed import Client

    with Client(cluster) as client:
        seen = client.run(_worker_settings)
        assert two_workers["victim_pid"] not in client.run(os.getpid).values()
    assert seen and all(v == {"MALLOC_TRIM_THRESHOLD_": None, "OPENBLAS_NUM_THREADS": "1", "profile": False}
                        for v in seen.values()), seen


def test_fleet_summary_counts_them(fleet, two_workers, capsys):
    capsys.readouterr()
    assert main(["fleet", "summary", str(two_workers["out"]), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rows = _by_path(two_workers["out"])
    assert doc["bags"] == N_BAGS and doc["diagnosed"] == N_RECORDS and doc["failed"] == N_BAGS - N_RECORDS
    assert doc["failures_by_reason"] == {"empty bag": 1, "no measured topic": 1, "corrupt bag": 1,
                                         "too short": 1}
    named: dict[str, int] = {}
    for r in rows.values():
        named[r["cause"]] = named.get(r["cause"], 0) + 1
    assert doc["causes"] == named
    assert sum(doc["causes_per_vehicle"]["car_a"].values()) == sum(1 for r in rows.values()
                                                                   if r["vehicle"] == "car_a")
    assert doc["fit_percent"]["extended_x1"]["n"] == N_RECORDS
    assert doc["fit_percent"]["extended_x1"]["p50"] >= doc["fit_percent"]["baseline_x1"]["p50"]
    # The worst bags: every diagnosed bag here (fewer than ten), lowest extended fit % first; cut
    # at the count asked for.
    worst = [min(b["extended_fit_x1"], b["extended_fit_x2"]) for b in doc["worst_bags"]]
    assert len(worst) == N_RECORDS and worst == sorted(worst)
    with Store(two_workers["out"], read_only=True) as store:
        three = summarize(store, worst=3)["worst_bags"]
    assert [b["path"] for b in three] == [b["path"] for b in doc["worst_bags"][:3]]
    assert Path(doc["index_html"]).is_file()
    assert main(["fleet", "summary", str(two_workers["out"])]) == 0
    text = capsys.readouterr().out
    assert f"bags: {N_BAGS}, diagnosed {N_RECORDS}, failed {N_BAGS - N_RECORDS}" in text
    assert "empty bag" in text
    assert doc["parameter_sets"] == 1 and "different parameter sets" not in text


def test_a_whole_cars_bag_is_diagnosed_corner_by_corner(cluster, tmp_path, capsys):
    """Found from outside (session 26): a bag of a whole car (/front_left clean, /front_right with a
    sensor delay, ...) was diagnosed on its most common namespace only, without a word about the
    others. Each corner is now a job of its own, keyed HASH/NAMESPACE, equal to that corner's bag
    diagnosed alone."""
    from tire_start_ros.config.params_file import load_params_file
    from tire_start_ros.fleet.jobs import diagnose_bag

    sources = {}
    for ns, effect, seed in (("front_left", "none", 301), ("front_right", "sensor_delay", 302)):
        sources[ns] = tmp_path / "corners" / ns
        write_bag(generate(effect, STRENGTH, seed=seed, duration=DURATION, rate=RATE).data, sources[ns])
    car = tmp_path / "bags" / "car"
    _car_bag(sources, car)
    out = tmp_path / "results"
    assert main(["fleet", "diagnose", str(car), "--params", "normal", "--out", str(out), "--address",
                 cluster.scheduler_address]) == 0
    err = capsys.readouterr().err
    assert "2 corners (front_left, front_right), each taken on its own" in err, err
    with Store(out, read_only=True) as store:
        rows = store.con.execute(
            "SELECT b.bag_hash, b.path, b.namespace, d.cause, d.extended_fit_x1 FROM diagnoses d "
            "JOIN bags b USING (bag_hash) ORDER BY b.namespace").fetchall()
    path = str(car.resolve())
    assert [(r[1], r[2]) for r in rows] == [(path, "front_left"), (path, "front_right")]
    assert rows[0][0].endswith("/front_left") and rows[0][0].split("/")[0] == rows[1][0].split("/")[0]
    values = load_params_file("normal")
    for (_, _, ns, cause, fit_x1) in rows:
        alone = diagnose_bag(str(sources[ns]), values, "normal")["document"]
        assert (cause, fit_x1) == (alone["cause"], alone["extended"]["fit_percent"]["x1"]), ns
    assert [r[3] for r in rows] == ["none", "sensor_delay"]
    assert main(["fleet", "diagnose", str(car), "--params", "normal", "--out", str(out), "--address",
                 cluster.scheduler_address]) == 0  # resumable per corner
    assert "2 skipped" in capsys.readouterr().err


def test_fleet_replay_of_a_whole_car_fails_on_the_corner_that_is_off(recorded, cluster, tmp_path, capsys):
    """Found from outside (session 26): /front_left right and /front_right recorded with other
    constants, replayed with the right ones, passed with exit 0 (only front_left was compared)."""
    car = tmp_path / "car"
    _car_bag({"fl": Path(recorded["bags"]["a"]), "fr": Path(recorded["bags"]["c"])}, car)
    rc, doc = _replay({"bags": {"car": str(car)}, "root": tmp_path}, cluster.scheduler_address, "rep",
                      "normal")
    assert rc == 1 and doc["passed"] is False
    assert {f["bag"] for f in doc["failures"]} == {f"{car.resolve()} [/fr]"}  # the corner named
    rows = _table(tmp_path / "rep", "replays")
    failing = {(r["bag_hash"].partition("/")[2], r["topic"]) for r in rows if not r["passed"]}
    assert failing == {("fr", t) for t in SUSPENSION}, failing
    assert all(r["passed"] and r["samples"] == 600 for r in rows if r["bag_hash"].endswith("/fl"))


def test_summary_names_the_bags_diagnosed_on_what_a_cut_file_still_held(fleet, cluster, tmp_path, capsys):
    """Found from outside (session 26): a truncated bag was diagnosed on what was left and neither
    the summary nor the page said so (only the notes inside its result)."""
    whole = next(p for p in sorted(fleet["truth"]) if fleet["truth"][p] == "none")
    (mcap,) = Path(whole).glob("*.mcap")
    data = mcap.read_bytes()
    cut = tmp_path / "bags" / "cut.mcap"
    cut.parent.mkdir()
    cut.write_bytes(data[: int(len(data) * 0.8)])
    out = tmp_path / "results"
    assert main(["fleet", "diagnose", whole, str(cut), "--params", "normal", "--out", str(out), "--address",
                 cluster.scheduler_address]) == 0
    capsys.readouterr()
    assert main(["fleet", "summary", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["diagnosed"] == 2 and doc["partly_read"] == [str(cut.resolve())], doc["partly_read"]
    assert main(["fleet", "summary", str(out)]) == 0
    text = capsys.readouterr().out
    assert "partly read: 1 bag(s) cut or damaged, diagnosed on what they still held" in text


def test_summary_says_when_the_counted_diagnoses_were_made_with_different_parameters(fleet, cluster, tmp_path,
                                                                                      capsys):
    """Found from outside (session 26): two bags rediagnosed with the adverse preset into a store
    of normal ones changed the causes' counts without a word (the replay part said it already)."""
    paths = sorted(fleet["truth"])[:2]
    out = tmp_path / "mixed"
    for params, bags in (("normal", paths), ("adverse", paths[:1])):
        assert main(["fleet", "diagnose", *bags, "--params", params, "--out", str(out), "--address",
                     cluster.scheduler_address]) == 0
    capsys.readouterr()
    assert main(["fleet", "summary", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["diagnosed"] == 2 and doc["parameter_sets"] == 2
    assert sorted(doc["bags_per_parameter_set"].values()) == [1, 1]
    assert {k.split(" ")[1] for k in doc["bags_per_parameter_set"]} == {"(normal)", "(adverse)"}
    assert main(["fleet", "summary", str(out)]) == 0
    assert "made with 2 different parameter sets" in capsys.readouterr().out


def test_second_run_recomputes_nothing(fleet, two_workers, capsys):
    before = _table(two_workers["out"], "diagnoses")
    capsys.readouterr()
    assert main(["fleet", "diagnose", str(fleet["bags"]), "--params", "normal", "--out",
                 str(two_workers["out"]), "--workers", "2"]) == 0
    err = capsys.readouterr().err
    assert f"{N_BAGS} bag(s) found, {N_BAGS} skipped" in err and "0 to diagnose" in err
    assert "Dask local cluster" not in err  # nothing to do: no cluster started
    assert _table(two_workers["out"], "diagnoses") == before  # finished_at unchanged: not rewritten


def _wait_done(proc: subprocess.Popen, at_least: int, total: int, timeout: float) -> list[str]:
    """stderr lines of ``proc`` until a progress line says at least ``at_least`` of ``total`` bags
    are done."""
    lines: list[str] = []
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        m = re.search(rf"fleet diagnose: (\d+)/{total} done", line)
        if m and int(m.group(1)) >= at_least:
            return lines
    raise AssertionError(f"no progress line with {at_least} done:\n" + "".join(lines))


def _one_bag_per_place(fleet: dict) -> list[str]:
    """The first record of each place (plain, custom_data vehicle, namespaced car, namespace, corner)
    and the four bad bags: the 1-worker run's share of the fleet."""
    records = sorted(fleet["truth"], key=lambda p: Path(p).name)[:len(PLACES)]
    bad = sorted(str(p) for p in fleet["bad"].iterdir())
    return [*bad, *records]


def test_one_worker_subprocess_killed_resumed_gives_identical_rows(fleet, two_workers):
    """The real entry point on 1 worker, over one bag of each place and the four bad ones (the whole
    fleet is the 2-worker run's: this part is about the kill, the resume and equal rows): SIGKILLed
    after six bags, the store opens with each of them; a rerun does only the rest; the rows equal
    the 2-worker run's rows of those bags."""
    out = fleet["root"] / "results_1"
    share = _one_bag_per_place(fleet)
    total = len(share)
    cmd = [sys.executable, "-m", "tire_start_ros.cli.main", "fleet", "diagnose", *share,
           "--params", "normal", "--out", str(out), "--workers", "1"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = _wait_done(proc, 6, total, timeout=400)  # the four bad bags come first, then real diagnoses
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        _, alive = psutil.wait_procs(children, timeout=20)  # the workers exit with their client
        assert not alive, f"worker processes outlived the killed client: {alive}"
    finally:
        if proc.poll() is None:
            proc.kill()
    text = "".join(lines)
    assert "Dask local cluster: 1 worker process(es)" in text and "dashboard" in text
    with Store(out, read_only=True) as store:
        finished = (store.con.execute("SELECT count(*) FROM diagnoses").fetchone()[0]
                    + store.con.execute("SELECT count(*) FROM errors WHERE NOT transient").fetchone()[0])
        partial = store.con.execute(
            "SELECT count(*) FROM diagnoses d WHERE NOT EXISTS "
            "(SELECT 1 FROM candidates c WHERE c.bag_hash = d.bag_hash)").fetchone()[0]
    assert 6 <= finished < total and partial == 0  # each finished bag whole, nothing half-written
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{total} bag(s) found, {finished} skipped" in done.stderr
    mine = _comparable(out)
    assert len(mine["diagnoses"]) == len(PLACES) and len(mine["errors"]) == 4
    hashes = {r["bag_hash"] for rows in mine.values() for r in rows}
    assert mine == _comparable(two_workers["out"], hashes)


# -- replay ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> dict:
    """Bags holding what the node would have recorded: inputs replayed once through the replay code
    path; ``a``, ``b`` with the normal preset, ``c`` with the suspension damping 10 % higher."""
    from tire_start_ros.config.params_file import load_params_file
    from tire_start_ros.config.settings import settings_from_values
    from tire_start_ros.runtime.replay import replay

    root = tmp_path_factory.mktemp("recorded")
    changed = root / "stiffer_damper.yaml"
    values = load_params_file("normal")
    changed.write_text("suspension_node:\n  ros__parameters:\n" + "".join(
        f"    {k}: {json.dumps(v * 1.1 if k == 'suspension_damping' else v)}\n" for k, v in values.items()))
    bags = {}
    for name, seed, params in (("a", 1, "normal"), ("b", 2, "normal"), ("c", 3, str(changed))):
        write_input_bag(root / f"in_{name}", seconds=3.0, rate_hz=200, seed=seed)
        replay(root / f"in_{name}", settings_from_values(load_params_file(params)), root / "fleet" / name)
        bags[name] = str(root / "fleet" / name)
    return {"root": root, "bags": bags, "changed": str(changed), "inputs": str(root / "in_a")}


def _replay(recorded, address: str, out: str, params: str, *extra: str) -> tuple[int, dict]:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["fleet", "replay", *recorded["bags"].values(), "--params", params, "--out",
                   str(recorded["root"] / out), "--address", address, "--json", *extra])
    return rc, json.loads(buf.getvalue())


SUSPENSION = {"suspension/x1", "suspension/x2", "suspension/tire_wrench", "suspension/strut_wrench"}


def test_fleet_replay_names_the_bags_and_topics_a_parameter_change_moves(recorded, cluster):
    topics = SUSPENSION
    rc, doc = _replay(recorded, cluster.scheduler_address, "replay_normal", "normal")
    assert rc == 1 and doc["passed"] is False
    bags = recorded["bags"]
    assert {(f["bag"], f["topic"]) for f in doc["failures"]} == {(bags["c"], t) for t in topics}
    assert all(f["max_abs_diff"] > 1e-6 and f["samples"] == 600 and f["unmatched"] == 0
               for f in doc["failures"])
    rows = _table(recorded["root"] / "replay_normal", "replays")
    passed = [r for r in rows if r["passed"]]
    assert len(passed) == 8 and all(r["max_abs_diff"] == 0.0 and r["rms_diff"] == 0.0 for r in passed)
    # The changed model, two topics: now a and b fail, on those topics only; c passes.
    rc, doc = _replay(recorded, cluster.scheduler_address, "replay_changed", recorded["changed"], "--against",
                      "suspension/x1", "suspension/x2")
    assert rc == 1
    assert {(f["bag"], f["topic"]) for f in doc["failures"]} == {
        (bags[b], t) for b in ("a", "b") for t in ("suspension/x1", "suspension/x2")}
    worst = {f["bag"]: f["worst_time"] for f in doc["failures"]}
    assert all(0.0 <= w <= 3.0 for w in worst.values())


def test_fleet_replay_unchanged_passes_and_a_bag_without_outputs_fails(recorded, cluster):
    rc = main(["fleet", "replay", recorded["bags"]["a"], recorded["bags"]["b"], "--params", "normal",
               "--out", str(recorded["root"] / "replay_ok"), "--address", cluster.scheduler_address])
    assert rc == 0
    rc = main(["fleet", "replay", recorded["bags"]["a"], recorded["inputs"], "--params", "normal",
               "--out", str(recorded["root"] / "replay_ok"), "--address", cluster.scheduler_address])
    assert rc == 1  # a is skipped (already passed), the input-only bag has nothing to compare
    errors = _table(recorded["root"] / "replay_ok", "errors")
    assert [(Path(e["path"]).name, e["reason"]) for e in errors] == [("in_a", "no recorded outputs")]


def test_fleet_bad_command_lines_are_one_line_errors(tmp_path, capsys):
    assert main(["fleet", "diagnose", str(tmp_path / "nothing"), "--params", "normal", "--out",
                 str(tmp_path / "r")]) == 2
    assert "no such file or directory" in capsys.readouterr().err
    assert main(["fleet", "summary", str(tmp_path / "r")]) == 2
    assert "no fleet.duckdb" in capsys.readouterr().err
    (tmp_path / "truth.json").write_text("{}")  # --out at a file (found from outside, session 17)
    assert main(["fleet", "diagnose", str(tmp_path), "--params", "normal", "--out",
                 str(tmp_path / "truth.json")]) == 2
    assert "truth.json: a file, not a folder (--out names the results folder)" in capsys.readouterr().err


def test_an_address_that_is_not_a_scheduler_is_a_one_line_error(cluster, tmp_path, capsys, monkeypatch):
    """Found from outside (session 17): ``--address`` at a server that accepts and never answers as
    Dask (an HTTP server, the scheduler's dashboard port) hung ``fleet diagnose`` for over 11
    minutes, and a peer sending other bytes ended in a traceback (distributed tried to allocate
    3 EiB). Now: Dask's handshake and the scheduler's identity within the connect timeout, else one
    line and exit 2; a worker's address is named as one."""
    import socket

    from tire_start_ros.fleet import engine

    def server(answer: bytes | None) -> socket.socket:
        sock = socket.socket()
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        if answer is not None:  # accept, send these bytes, keep the connection open
            def serve() -> None:
                conn, _ = sock.accept()
                conn.sendall(answer)
                time.sleep(30)
                conn.close()

            threading.Thread(target=serve, daemon=True).start()
        return sock

    silent, garbage = server(None), server(b"\xff" * 64 + b"HTTP/1.0 400 Bad Request\r\n\r\n")
    try:
        engine.probe_scheduler(cluster.scheduler_address, timeout=5)  # the scheduler passes
        worker = next(iter(cluster.scheduler_info["workers"]))
        with pytest.raises(ConnectionError, match="a Dask Worker answered, not a scheduler"):
            engine.probe_scheduler(worker, timeout=5)
        with pytest.raises(ConnectionError, match="cannot reach a Dask scheduler there"):
            engine.probe_scheduler(f"tcp://127.0.0.1:{garbage.getsockname()[1]}", timeout=5)
        monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 2.0)
        bags = tmp_path / "bags"
        write_bag(generate("none", 0.0, seed=1, duration=2.0, rate=RATE).data, bags / "one")
        t0 = time.monotonic()
        code = main(["fleet", "diagnose", str(bags), "--params", "normal", "--out", str(tmp_path / "r"),
                     "--address", f"tcp://127.0.0.1:{silent.getsockname()[1]}"])
        err = capsys.readouterr().err
        assert code == 2 and time.monotonic() - t0 < 20
        assert "no Dask scheduler answered within 2 s (give the scheduler's own address" in err, err
        assert "Traceback" not in err
    finally:
        silent.close()
        garbage.close()


def test_replay_of_a_truncated_file_gives_the_worst_instant_from_its_start(recorded, tmp_path):
    """Found from outside (session 17): a truncated .mcap (no summary, no metadata) had its worst
    instant stored as an epoch time (1767003608.6 s) where every other bag has seconds from its
    start; without a known start it is taken from the first recorded output."""
    from tire_start_ros.config.params_file import load_params_file
    from tire_start_ros.fleet.jobs import replay_bag

    (mcap,) = Path(recorded["bags"]["c"]).glob("*.mcap")
    data = mcap.read_bytes()
    cut = tmp_path / "truncated.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    out = replay_bag(str(cut), load_params_file("normal"), None, 1e-6)
    assert out["status"] == "ok", out
    worst = [t["worst_time"] for t in out["topics"] if not t["passed"]]
    assert worst and all(0.0 <= w <= 3.0 for w in worst), worst
    # Its span is the messages it still holds (found from outside, session 26: NULL for the bare
    # cut file, the original metadata.yaml's 3 s for the cut file in its directory)
    whole = BagReader(recorded["bags"]["c"]).time_range_ns()
    kept = BagReader(cut).time_range_ns()
    assert kept[1] < whole[1]
    assert out["bag"]["start_time"] == pytest.approx(whole[0] * 1e-9)
    assert out["bag"]["duration_s"] == pytest.approx((kept[1] - kept[0]) * 1e-9)
    folder = tmp_path / "cut_dir"
    folder.mkdir()
    (folder / "metadata.yaml").write_bytes((Path(recorded["bags"]["c"]) / "metadata.yaml").read_bytes())
    (folder / mcap.name).write_bytes(cut.read_bytes())
    in_dir = replay_bag(str(folder), load_params_file("normal"), None, 1e-6)
    assert in_dir["bag"]["duration_s"] == pytest.approx(out["bag"]["duration_s"]), in_dir["bag"]


def test_replay_of_a_corner_recorded_in_a_namespace_compares_its_own_topics(recorded, tmp_path):
    """Found from outside (session 26): a bag recorded under /fl (a corner node's own recording,
    or ``tire-start replay --namespace /fl``) was never compared ("0 samples matched" on every
    topic): the replay wrote /fl/suspension/x1 and was read back at /suspension/x1."""
    from tire_start_ros.config.params_file import load_params_file
    from tire_start_ros.config.settings import settings_from_values
    from tire_start_ros.fleet.jobs import replay_bag
    from tire_start_ros.runtime.replay import replay

    corner = tmp_path / "fl"
    _namespaced_copy(Path(recorded["inputs"]), tmp_path / "in_fl", "fl")
    replay(tmp_path / "in_fl", settings_from_values(load_params_file("normal")), corner, namespace="/fl")
    assert "/fl/suspension/x1" in BagReader(corner).topics()
    out = replay_bag(str(corner), load_params_file("normal"), None, 1e-6)
    assert out["status"] == "ok" and out["bag"]["namespace"] == "fl", out
    assert out["bag"]["vehicle"] is None  # a corner of a car, not a vehicle of its own
    assert len(out["topics"]) == 4 and all(t["passed"] and t["samples"] == 600 for t in out["topics"]), out
    normal = load_params_file("normal")
    moved = replay_bag(str(corner), dict(normal, suspension_damping=normal["suspension_damping"] * 1.1),
                       ["suspension/x1"], 1e-6)
    assert [t["passed"] for t in moved["topics"]] == [False] and moved["topics"][0]["samples"] == 600


def test_summary_of_a_store_of_replays_only_counts_them_and_their_errors(recorded, cluster, capsys):
    """Found from outside (session 17): ``fleet summary`` of a store holding only replays printed
    "bags: 0, diagnosed 0, failed 0", left out the bag that could not be replayed, and gave the
    differences with 17 digits and without the tolerance they failed."""
    out = recorded["root"] / "replays_only"
    bags = recorded["bags"]
    assert main(["fleet", "replay", bags["a"], bags["c"], recorded["inputs"], "--params", "normal",
                 "--out", str(out), "--address", cluster.scheduler_address]) == 1
    capsys.readouterr()
    assert main(["fleet", "summary", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)["replays"]
    assert (doc["bags"], doc["passed"], doc["failed"]) == (2, 1, 1)
    assert [(Path(e["path"]).name, e["reason"]) for e in doc["errors"]] == [("in_a", "no recorded outputs")]
    assert main(["fleet", "summary", str(out)]) == 0
    text = capsys.readouterr().out
    assert "bags: 0" not in text
    assert "fit % (validation data)" not in text  # no diagnosis: no empty table head (session 26)
    assert "replays: 2 bag(s) compared, 1 within tolerance, 1 not; 1 could not be replayed" in text, text
    worst = [line for line in text.splitlines() if "suspension/x1" in line]
    m = re.search(r"max \|diff\| (\S+) \(tolerance 1e-06, parameters \w{8}\)", worst[0]) if worst else None
    assert m and len(m.group(1)) <= 8 and float(m.group(1)) > 1e-6, worst  # {:.3g}, not 17 digits
    assert "no recorded outputs" in text
