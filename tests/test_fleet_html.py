"""The fleet's page (``tire_start_ros.fleet.html``): numbers read from a real DuckDB store, and the
page opened in a real headless browser (Debian's chromium driven by Playwright).

The unit store is written here with duckdb in the store's fixed schema, from rows shaped like real
``tire-start diagnose`` results; every expected figure is counted from those rows, not typed in.
The end-to-end test runs the fleet runner (when it exists) over a few generated bags.

``UPDATE_SCREENSHOTS=1`` also writes the browser's screenshot to docs/img/fleet_summary.png.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

duckdb = pytest.importorskip("duckdb", reason="duckdb is in the [fleet] extra: pip install '.[fleet]'")

from tire_start_ros.fleet.html import read_figures, write_index  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SCREENSHOT = REPO / "docs" / "img" / "fleet_summary.png"
SCHEMA = """
CREATE TABLE bags(bag_hash TEXT PRIMARY KEY, path TEXT, size_bytes BIGINT, vehicle TEXT, namespace TEXT,
                  start_time DOUBLE, duration_s DOUBLE);
CREATE TABLE diagnoses(bag_hash TEXT, params_hash TEXT, code_version TEXT, cause TEXT, causes TEXT,
    baseline_fit_x1 DOUBLE, baseline_fit_x2 DOUBLE, extended_fit_x1 DOUBLE, extended_fit_x2 DOUBLE,
    reference_fit_x1 DOUBLE, reference_fit_x2 DOUBLE, tire_temperature_c DOUBLE, detail_json TEXT,
    result_json TEXT, seconds DOUBLE, finished_at TIMESTAMP);
CREATE TABLE candidates(bag_hash TEXT, params_hash TEXT, code_version TEXT, effect TEXT, criterion DOUBLE,
    delta_criterion DOUBLE, fit_x1 DOUBLE, fit_x2 DOUBLE, params_json TEXT);
CREATE TABLE replays(bag_hash TEXT, params_hash TEXT, code_version TEXT, topic TEXT, samples BIGINT,
    max_abs_diff DOUBLE, rms_diff DOUBLE, worst_time DOUBLE, tolerance DOUBLE, passed BOOLEAN);
CREATE TABLE errors(bag_hash TEXT, path TEXT, job TEXT, params_hash TEXT, code_version TEXT, error TEXT,
    attempts INT, finished_at TIMESTAMP);
"""
P, V = "p" * 16, "0.1.0+abc"
START = 1_800_000_000.0  # 2027-01-15 08:00 UTC, the generator's first stamp
# (bag, vehicle, namespace, cause, baseline x1/x2, extended x1/x2, tire temperature, fitted params)
DIAGNOSED = [
    ("car_a_01", "car_a", "", "tire_warmup", (97.7, 98.9), (98.8, 98.9), -24.0, {"scale": 0.89}),
    ("car_a_02", "car_a", "", "tire_warmup", (96.1, 98.2), (98.5, 98.6), -18.5, {"scale": 1.05}),
    ("car_b_01", "car_b", "", "tire_warmup", (95.0, 97.9), (98.1, 98.3), -9.0, {"scale": 0.97}),
    ("car_b_02", "car_b", "", "speed_damping", (93.2, 97.5), (97.9, 97.6), -20.0, {"exponent_scale": 1.2}),
    ("ns_front", "", "/front_left", "none", (98.9, 99.0), (98.9, 99.0), None, {}),
    ("anon_01", "", "", "flat_spot", (71.5, 90.2), (80.3, 91.0), -27.5,
     {"amplitude": 4.1e-4, "recovery_rise": 9.5}),
]
CORRUPT = ("corrupt", "/fleet/corrupt.mcap", "not an MCAP file: /fleet/corrupt.mcap (bad magic)")
EMPTY = ("empty", "/fleet/empty", "no measured topics in /fleet/empty: measured/x1, measured/x2 absent")


def _bag_path(name: str) -> str:
    return f"/fleet/{name}"


def build_store(path: Path, *, diagnoses: bool = True, replays: bool = False) -> Path:
    """A store in the fleet schema: the bags above, their diagnoses and candidates, two error rows
    (a corrupt and an empty bag) and one retried bag whose error was followed by a result."""
    con = duckdb.connect(str(path))
    con.execute(SCHEMA)
    for i, (name, vehicle, ns, *_rest) in enumerate(DIAGNOSED):
        con.execute("INSERT INTO bags VALUES (?, ?, ?, ?, ?, ?, ?)",
                    [name, _bag_path(name), 480_000 + i, vehicle or None, ns or None,
                     START + 86400 * i, 30.0])
    con.execute("INSERT INTO bags VALUES (?, ?, 12, NULL, NULL, NULL, NULL)", [CORRUPT[0], CORRUPT[1]])
    if diagnoses:
        for i, (name, _v, _ns, cause, base, ext, temp, params) in enumerate(DIAGNOSED):
            detail = {"effect": cause, "params": params} if params else {}
            result = {"cause": cause, "causes": [cause] if cause != "none" else [],
                      "baseline": {"fit_percent": dict(zip(("x1", "x2"), base, strict=True))},
                      "extended": {"fit_percent": dict(zip(("x1", "x2"), ext, strict=True))}}
            # an older run of the same bag with other parameters: the page must show the latest
            con.execute("INSERT INTO diagnoses VALUES (?, 'old', ?, 'unexplained', '[]', 1, 1, 1, 1, NULL,"
                        " NULL, NULL, '{}', '{}', 1.0, TIMESTAMP '2020-01-01 00:00:00')", [name, V])
            con.execute(
                "INSERT INTO diagnoses VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, "
                "TIMESTAMP '2027-02-01 10:00:00' + to_seconds(?))",
                [name, P, V, cause, json.dumps(result["causes"]), *base, *ext, None, None, temp,
                 json.dumps(detail), json.dumps(result), 6.5, i])
            for effect, prm in (("tire_warmup", {"scale": params.get("scale", 0.01)}),
                                ("speed_damping", {"exponent_scale": 0.3})):
                if effect == cause:
                    prm = params
                con.execute("INSERT INTO candidates VALUES (?, ?, ?, ?, -6e4, ?, 98, 98, ?)",
                            [name, P, V, effect, -800.0 if effect == cause else 5.0, json.dumps(prm)])
    at = "TIMESTAMP '2027-02-01 10:00:00'"
    con.execute(f"INSERT INTO errors VALUES (?, ?, 'diagnose', ?, ?, ?, 1, {at})",
                [CORRUPT[0], CORRUPT[1], P, V, CORRUPT[2]])
    con.execute(f"INSERT INTO errors VALUES (NULL, ?, 'diagnose', ?, ?, ?, 1, {at})",
                [EMPTY[1], P, V, EMPTY[2]])
    if diagnoses:  # a worker died on this one; the retry succeeded, so it is not a failed bag
        con.execute("INSERT INTO errors VALUES (?, ?, 'diagnose', ?, ?, 'worker died', 1, NULL)",
                    ["car_a_02", _bag_path("car_a_02"), P, V])
    if replays:
        for name, *_ in DIAGNOSED[:3]:
            for topic, diff in (("suspension/x1", 2e-9), ("suspension/x2", 1e-9)):
                if name == "car_b_01" and topic == "suspension/x1":
                    diff = 3.4e-4  # the model change shows on this bag's wheel
                con.execute("INSERT INTO replays VALUES (?, ?, ?, ?, 6000, ?, ?, 12.5, 1e-6, ?)",
                            [name, P, V, topic, diff, diff / 3, diff <= 1e-6])
    con.close()
    return path


# ----------------------------------------------------------------------------- numbers


def test_figures_counted_from_the_rows(tmp_path: Path) -> None:
    f = read_figures(build_store(tmp_path / "fleet.duckdb"))
    assert f.bags_total == len(DIAGNOSED) + 2  # the corrupt bag has a bags row, the empty one none
    assert f.bags_diagnosed == len(DIAGNOSED)
    assert sorted(b.path for b in f.failed) == sorted([CORRUPT[1], EMPTY[1]])  # not the retried one
    assert dict(f.failure_reasons()) == {
        "not an MCAP file: BAG (bad magic)": 1,
        "no measured topics in BAG: measured/x1, measured/x2 absent": 1}
    expected = Counter(row[3] for row in DIAGNOSED)  # the latest run, not the older 'unexplained'
    assert dict(f.cause_counts()) == dict(expected)
    assert f.cause_counts()[0] == ("tire_warmup", 3)
    per = f.cause_by_vehicle()
    for row in DIAGNOSED:  # a bag whose vehicle is NULL (a corner's namespace names none) is ""
        assert per[row[1]][row[3]] == sum(1 for r in DIAGNOSED if r[1] == row[1] and r[3] == row[3])
    assert sorted(f.fit_values("baseline", "x1")) == sorted(r[4][0] for r in DIAGNOSED)
    assert sorted(f.fit_values("extended", "x2")) == sorted(r[5][1] for r in DIAGNOSED)
    assert f.fit_values("reference", "x1") == []  # NULL in every row
    worst = f.worst_diagnosed(2)
    by_extended = sorted(DIAGNOSED, key=lambda r: min(r[5]))
    assert [d.path for d in worst] == [_bag_path(r[0]) for r in by_extended[:2]]
    assert f.top_cause == "tire_warmup"
    got = sorted((p.tire_temperature_c, p.value) for p in f.top_cause_params)
    assert got == sorted((r[6], r[7]["scale"]) for r in DIAGNOSED if r[3] == "tire_warmup")


def test_detail_used_when_no_candidate_row(tmp_path: Path) -> None:
    store = build_store(tmp_path / "fleet.duckdb")
    con = duckdb.connect(str(store))
    con.execute("DELETE FROM candidates")
    con.close()
    f = read_figures(store)
    assert sorted(p.value for p in f.top_cause_params) == sorted(
        r[7]["scale"] for r in DIAGNOSED if r[3] == "tire_warmup")


def test_store_extra_columns_used(tmp_path: Path) -> None:
    """The runner's store adds columns (errors.reason, replays.finished_at): the reason groups the
    failures, and only each bag's latest replay run is shown."""
    store = build_store(tmp_path / "fleet.duckdb", replays=True)
    con = duckdb.connect(str(store))
    con.execute("ALTER TABLE errors ADD COLUMN reason TEXT")
    con.execute("UPDATE errors SET reason = 'corrupt bag' WHERE path = ?", [CORRUPT[1]])
    con.execute("ALTER TABLE replays ADD COLUMN finished_at TIMESTAMP")
    con.execute("UPDATE replays SET finished_at = TIMESTAMP '2027-02-02 10:00:00'")
    # an older run with another parameter file that failed every topic: superseded
    con.execute("INSERT INTO replays SELECT bag_hash, 'older', code_version, topic, samples, 1.0, 1.0, "
                "worst_time, tolerance, false, TIMESTAMP '2027-01-01 00:00:00' FROM replays")
    con.close()
    f = read_figures(store)
    reasons = dict(f.failure_reasons())
    assert reasons["corrupt bag"] == 1 and len(reasons) == 2
    assert len(f.replays) == 6 and f.replay_bags_failed() == 1


# ----------------------------------------------------------------------------- the page, offline


def _images(page: str) -> list[str]:
    import re

    return re.findall(r"<img src='([^']+)'", page)


def test_page_and_plots_written(tmp_path: Path) -> None:
    out = write_index(build_store(tmp_path / "fleet.duckdb", replays=True), tmp_path / "index.html")
    page = out.read_text()
    imgs = _images(page)
    assert set(imgs) == {"cause_counts.png", "fit_histograms.png", "top_cause_params.png", "replay_worst.png"}
    from matplotlib.image import imread

    for name in imgs:
        h, w, *_ = imread(tmp_path / name).shape
        assert h > 100 and w > 100, name
    for cause, n in Counter(r[3] for r in DIAGNOSED).items():
        assert f"<td class='l'>{cause}</td><td>{n}</td>" in page
    assert "1 of 3 bag(s) out of tolerance" in page
    assert CORRUPT[2] in page and EMPTY[1] in page
    # self-contained: nothing fetched from anywhere (no script, stylesheet link, or remote URL)
    for needle in ("<script", "<link", "http://", "https://", "@import", "url("):
        assert needle not in page


@pytest.mark.parametrize("kind", ["empty", "replay_only", "errors_only"])
def test_partial_stores(tmp_path: Path, kind: str) -> None:
    store = tmp_path / "fleet.duckdb"
    if kind == "empty":
        con = duckdb.connect(str(store))
        con.execute(SCHEMA)
        con.close()
    else:
        build_store(store, diagnoses=False, replays=(kind == "replay_only"))
    # a stale plot of an earlier run must not survive into a page that has no data for it
    (tmp_path / "cause_counts.png").write_bytes(b"stale")
    page = write_index(store, tmp_path / "index.html").read_text()
    assert not (tmp_path / "cause_counts.png").exists()
    assert "No diagnosis in this store" in page
    assert ("replay_worst.png" in _images(page)) == (kind == "replay_only")
    f = read_figures(store)
    assert f.bags_total == (0 if kind == "empty" else len(DIAGNOSED) + 2)
    assert len(f.failed) == (0 if kind == "empty" else 2)


def test_long_lists_capped(tmp_path: Path) -> None:
    """A fleet of thousands: the page lists the first MAX_LISTED failed bags and says so."""
    from tire_start_ros.fleet.html import MAX_LISTED

    store = build_store(tmp_path / "fleet.duckdb", diagnoses=False)
    con = duckdb.connect(str(store))
    n = MAX_LISTED + 10
    con.executemany("INSERT INTO errors VALUES (?, ?, 'diagnose', 'p', 'v', 'empty file', 1, NULL)",
                    [[f"h{i:04d}", f"/fleet/many/bag_{i:04d}"] for i in range(n)])
    con.close()
    page = write_index(store, tmp_path / "index.html").read_text()
    assert read_figures(store).bags_total == len(DIAGNOSED) + 2 + n
    assert page.count("<td class='l'>diagnose</td>") == MAX_LISTED  # one per listed failed bag
    assert f"The first {MAX_LISTED} of {n + 2}" in page


def test_partly_read_bags_are_listed(tmp_path: Path) -> None:
    """The text and JSON summaries list the bags diagnosed on what a cut or damaged file still held
    (``partly_read``); the page did not. It lists them, with the reader's note, only when there are."""
    from tire_start_ros.fleet import summary
    from tire_start_ros.fleet.html import PARTLY_READ_MARKERS

    for marker in PARTLY_READ_MARKERS:  # the page and the text summary judge a bag the same way
        assert f"'%{marker}%'" in summary.LATEST
    store = build_store(tmp_path / "fleet.duckdb")
    page = write_index(store, tmp_path / "index.html").read_text()
    assert "Partly read" not in page  # every bag read whole: no section
    cut = {"car_b_01": "car_b_01.mcap: no valid summary (truncated or unfinished); recovered 5600 "
                       "messages from 11 complete chunks; the last 3.2 kB (an incomplete chunk) were lost",
           "anon_01": "anon_01.mcap: corrupt chunk at byte 4096 (CRC mismatch): skipped; messages "
                      "logged 1.000–2.000 s are lost, the rest of the file is read"}
    con = duckdb.connect(str(store))
    for name, note in cut.items():  # the latest diagnosis of each: its result carries the note
        con.execute("UPDATE diagnoses SET result_json = ? WHERE bag_hash = ? AND params_hash = ?",
                    [json.dumps({"cause": "x", "notes": ["fit data: " + note]}), name, P])
    con.execute("UPDATE diagnoses SET result_json = ? WHERE bag_hash = 'car_a_01' AND params_hash = 'old'",
                [json.dumps({"notes": [cut["car_b_01"]]})])  # an older run counts for nothing
    con.close()
    f = read_figures(store)
    assert [d.path for d in f.partly_read()] == sorted(_bag_path(n) for n in cut)
    page = write_index(store, tmp_path / "index.html").read_text()
    assert "<h2>Partly read bags</h2>" in page and "2 bag(s) cut or damaged" in page
    section = page.split("<h2>Partly read bags</h2>", 1)[1].split("<h2>", 1)[0]
    import html as html_mod

    for name, note in cut.items():
        assert f"<td class='l'>{_bag_path(name)}</td>" in section
        assert html_mod.escape(note, quote=True) in section
    assert _bag_path("car_a_01") not in section


# ----------------------------------------------------------------------------- the page in a browser


@pytest.fixture(scope="module")
def chromium() -> str:
    """Debian's chromium, installed with apt-get when missing and we are root; else skip, saying why."""
    path = shutil.which("chromium")
    if path is None:
        if os.geteuid() != 0:
            pytest.skip("chromium is not installed and the tests do not run as root to apt-get install it")
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        for cmd in (["apt-get", "install", "-y", "-q", "chromium"],
                    ["apt-get", "update", "-q"], ["apt-get", "install", "-y", "-q", "chromium"]):
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
            if proc.returncode == 0 and cmd[1] == "install":
                break
        path = shutil.which("chromium")
        if path is None:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            pytest.skip("could not install chromium with apt-get: " + " | ".join(tail))
    return path


def open_in_browser(chromium_path: str, page: Path, screenshot: Path) -> dict:
    """Load ``page`` in headless chromium; console errors, page errors, failed and non-file
    requests, and every <img>'s natural size."""
    sync_api = pytest.importorskip("playwright.sync_api",
                                   reason="playwright is in the [dev] extra: pip install '.[dev]'")
    seen: dict = {"console_errors": [], "page_errors": [], "failed": [], "remote": []}
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"])
        try:
            tab = browser.new_page(viewport={"width": 1200, "height": 900})
            tab.on("console", lambda m: m.type == "error" and seen["console_errors"].append(m.text))
            tab.on("pageerror", lambda e: seen["page_errors"].append(str(e)))
            tab.on("requestfailed", lambda r: seen["failed"].append(r.url))
            tab.on("request", lambda r: not r.url.startswith(("file:", "data:"))
                   and seen["remote"].append(r.url))
            tab.goto(page.resolve().as_uri(), wait_until="load")
            seen["images"] = tab.evaluate("() => Array.from(document.images).map("
                                          "i => [i.getAttribute('src'), i.complete, i.naturalWidth])")
            seen["title"] = tab.title()
            tab.screenshot(path=str(screenshot), full_page=True)
        finally:
            browser.close()
    return seen


def _check_in_browser(chromium_path: str, index: Path, tmp_path: Path) -> dict:
    shot = tmp_path / "fleet_summary.png"
    seen = open_in_browser(chromium_path, index, shot)
    assert seen["console_errors"] == [] and seen["page_errors"] == [], seen
    assert seen["failed"] == [] and seen["remote"] == [], seen
    expected = _images(index.read_text())
    assert [s for s, *_ in seen["images"]] == expected and expected
    for src, complete, width in seen["images"]:
        assert complete and width > 0, f"{src} did not render"
    assert shot.stat().st_size > 10_000
    if os.environ.get("UPDATE_SCREENSHOTS") == "1":
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(shot, SCREENSHOT)
    return seen


def test_page_in_chromium(chromium: str, tmp_path: Path) -> None:
    index = write_index(build_store(tmp_path / "fleet.duckdb", replays=True), tmp_path / "index.html")
    seen = _check_in_browser(chromium, index, tmp_path)
    assert len(seen["images"]) == 4


def test_broken_image_is_caught(chromium: str, tmp_path: Path) -> None:
    """The browser check sees a plot that does not render (so a pass above means something)."""
    index = write_index(build_store(tmp_path / "fleet.duckdb"), tmp_path / "index.html")
    (tmp_path / "fit_histograms.png").write_bytes(b"not a png")
    seen = open_in_browser(chromium, index, tmp_path / "shot.png")
    widths = {src: w for src, _c, w in seen["images"]}
    assert widths["fit_histograms.png"] == 0 and widths["cause_counts.png"] > 0


# ----------------------------------------------------------------------------- end to end


def _fleet_runner() -> str | None:
    """Why the fleet runner cannot be used here, or None when it can."""
    try:
        importlib.import_module("tire_start_ros.fleet.engine")
        importlib.import_module("tire_start_ros.cli.fleet")
        importlib.import_module("distributed")
    except Exception as e:  # noqa: BLE001 - any failure means: skip, saying which
        return f"the fleet runner is not importable ({type(e).__name__}: {e})"
    return None


def test_end_to_end_fleet_page(chromium: str, tmp_path: Path) -> None:
    why = _fleet_runner()
    if why:
        pytest.skip(why)
    from tire_start_ros.testing import synth
    from tire_start_ros.testing.input_bags import write_bag

    bags = tmp_path / "bags"
    for i, effect in enumerate(("tire_warmup", "none")):  # short: the page is under test, not the method
        data = synth.generate(effect=effect, strength=1.5, seed=i, duration=6.0, rate=100.0, tpms=True).data
        write_bag(data, bags / f"car_{i}")
    (bags / "corrupt.mcap").write_bytes(b"\x89MCAP0\r\n garbage")
    out = tmp_path / "results"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    run = subprocess.run([sys.executable, "-m", "tire_start_ros.cli.main", "fleet", "diagnose", str(bags),
                          "--params", "normal", "--out", str(out), "--workers", "1"],
                         capture_output=True, text=True, env=env, timeout=600, cwd=REPO)
    assert run.returncode in (0, 1), run.stderr[-2000:]
    summary = subprocess.run([sys.executable, "-m", "tire_start_ros.cli.main", "fleet", "summary", str(out)],
                             capture_output=True, text=True, env=env, timeout=300, cwd=REPO)
    assert summary.returncode == 0, summary.stderr[-2000:]
    index = out / "index.html"
    assert index.exists(), "fleet summary did not write index.html"
    page = index.read_text()
    con = duckdb.connect(str(out / "fleet.duckdb"), read_only=True)
    causes = Counter(c for (c,) in con.execute("SELECT cause FROM diagnoses").fetchall())
    con.close()
    assert sum(causes.values()) == 2
    for cause, n in causes.items():  # the page's counts are the store's
        assert f"<td class='l'>{cause}</td><td>{n}</td>" in page
    assert "corrupt.mcap" in page
    seen = _check_in_browser(chromium, index, tmp_path)
    assert {s for s, *_ in seen["images"]} >= {"cause_counts.png", "fit_histograms.png"}
