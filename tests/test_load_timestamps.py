"""The loader's grid follows real-world stamps (issue 11, D13).

One record (the generator's, no hidden effect, true constants) is written twice: with exact integer
nanosecond stamps by this project's writer, and with float-second stamps near 1.7e9 s by rosbags (a
writer this project did not write), the way a real logger stamps: ``sec = int(t)``,
``nanosec = int((t - sec) * 1e9)``. Each kind of stamp trouble is added to the float-stamp bag; the
loaded data must give the same baseline fit % (x1, x2) to 0.1 point as the exact bag, and the same
diagnosis.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rosbags import rosbag2, typesys

from tire_start_ros.analysis import stats
from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.analysis.diagnosis import diagnose
from tire_start_ros.analysis.diagnosis.prepare import (
    HOLDOUT_FRACTION,
    MODE_OVERSAMPLING,
    decimate,
    highest_mode_hz,
)
from tire_start_ros.analysis.effects import linear_outputs
from tire_start_ros.analysis.load import load_bag
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth
from tire_start_ros.testing.input_bags import write_bag

NORMAL = load_model_params("normal")
# On float stamps the old loader's median-interval grid failed the 0.1-point check at every length
# tried (x1 fit 98.31 instead of 98.63 % at 10 s, 98.28 / 98.84 at 20 s, 97.71 / 98.82 at 30 s,
# 95.69 / 98.99 at 150 s and 500 Hz) and named a wrong cause (parameter_mismatch at 10 s, tire_warmup
# at 20 s and more, instead of none). 20 s keeps the two diagnoses at ~8 s each.
DURATION, RATE, SEED = 20.0, 200.0, 7
T0 = 1.7e9 + 0.123  # s, float, like time.time() on a logger
TS = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


def _stamp(t: float) -> tuple[int, int]:
    sec = int(t)
    return sec, int((t - sec) * 1e9)


def write_float_bag(data: Dataset, path, jitter: float = 0.0, drop=(), repeat=(), input_offset: float = 0.0,
                    seed: int = 0, x2_late: float = 0.0, latency: float = 0.0, relog=None,
                    x2_every: int = 1):
    """``data`` as an MCAP bag written by rosbags, stamped from float seconds near 1.7e9.

    ``jitter``: stamps moved by uniform ±jitter of the interval (the samples stay uniform);
    ``drop``: sample indices not written (all topics); ``repeat``: indices written twice;
    ``input_offset``: inputs stamped this many intervals after the outputs (another clock);
    ``x2_late``: measured/x2 logged this many intervals after measured/x1 (Float64 has no header);
    ``latency``: every message logged a uniform 0..latency intervals after its stamp, drawn per
    message (a software logger's latency; a Float64's stamp is its log time);
    ``relog``: {index: fraction}: that measured/x1 message logged again, the fraction of an interval
    later (a recorder writing a message twice); ``x2_every``: measured/x2 written for every
    n-th sample only (a body sensor at a lower rate).
    """
    rng = np.random.default_rng(seed)
    types = TS.types
    header, stamp_t = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    float64, vector3 = types["std_msgs/msg/Float64"], types["geometry_msgs/msg/Vector3"]
    wrench, wrench_stamped = types["geometry_msgs/msg/Wrench"], types["geometry_msgs/msg/WrenchStamped"]
    temperature = types["sensor_msgs/msg/Temperature"]
    dt = data.dt
    every_1hz, every_10hz = int(round(RATE)), int(round(RATE / 10.0))
    events = []
    for k in range(data.n):
        if k in drop:
            continue
        t_out = T0 + k * dt
        if jitter:
            t_out += rng.uniform(-jitter, jitter) * dt
        t_in = t_out + input_offset * dt
        so, no = _stamp(t_out)
        si, ni = _stamp(t_in)
        log_out, log_in = so * 10**9 + no, si * 10**9 + ni
        force = wrench(vector3(0.0, 0.0, float(data.force[k])), vector3(0.0, 0.0, 0.0))
        msgs = [
            ("/road/height", log_in, float64(float(data.road_height[k]))),
            ("/wheel/force", log_in, wrench_stamped(header(stamp_t(si, ni), ""), force)),
            ("/measured/x1", log_out, float64(float(data.x1[k]))),
            ("/measured/x2", log_out + int(round(x2_late * dt * 1e9)), float64(float(data.x2[k]))),
        ][: 4 if k % x2_every == 0 else 3]
        if k % every_1hz == 0:
            msgs.append(("/ambient/temperature", log_in,
                         temperature(header(stamp_t(si, ni), ""), float(data.ambient_c[k]), 0.0)))
        if k % every_10hz == 0:
            msgs.append(("/vehicle/speed", log_in, float64(float(data.speed[k]))))
        if latency:
            msgs = [(topic, log + int(rng.uniform(0.0, latency) * dt * 1e9), msg) for topic, log, msg in msgs]
        for m in msgs * (2 if k in repeat else 1):
            events.append(m)
        if relog and k in relog:
            events.append(("/measured/x1", log_out + int(round(relog[k] * dt * 1e9)), msgs[2][2]))
    events.sort(key=lambda e: e[1])  # in log-time order, as a recorder writes
    with rosbag2.Writer(path, version=9, storage_plugin=rosbag2.StoragePlugin.MCAP) as w:
        conns = {}
        for topic, log, msg in events:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
            w.write(conns[topic], log, TS.serialize_cdr(msg, msg.__msgtype__))
    return path


def baseline_fit(d: Dataset) -> dict[str, float]:
    """The diagnosis's baseline fit %: nominal model simulated over the (decimated) record, fit % on the
    last 30 % (analysis/diagnosis; the same number while the first recalibration does not change the
    decimation, as at 200 Hz where there is none; test_diagnosis_on_float_stamps checks it)."""
    q = max(1, int(math.floor(1.0 / d.dt / (MODE_OVERSAMPLING * highest_mode_hz(NORMAL)))))
    w = decimate(d, q)
    split = int(round((1.0 - HOLDOUT_FRACTION) * w.n))
    y = linear_outputs(NORMAL, w.dt, w.inputs)
    return {o: stats.fit_percent(getattr(w, o)[split:], y[split:, i]) for i, o in enumerate(("x1", "x2"))}


@pytest.fixture(scope="module")
def record() -> Dataset:
    return synth.generate("none", 0.0, SEED, DURATION, RATE, NORMAL).data


@pytest.fixture(scope="module")
def exact(record, tmp_path_factory) -> Dataset:
    return load_bag(write_bag(record, tmp_path_factory.mktemp("exact") / "bag"))


@pytest.fixture(scope="module")
def float_stamped(record, tmp_path_factory) -> Dataset:
    return load_bag(write_float_bag(record, tmp_path_factory.mktemp("float") / "bag"))


def _same_fit(d: Dataset, exact: Dataset) -> None:
    got, want = baseline_fit(d), baseline_fit(exact)
    for o in ("x1", "x2"):
        assert got[o] == pytest.approx(want[o], abs=0.1), (o, got, want, d.notes)


def test_float_second_stamps_keep_the_samples(record, exact, float_stamped):
    d = float_stamped
    assert exact.n == record.n and d.n == record.n
    assert d.dt == pytest.approx(1.0 / RATE, rel=1e-9)
    for k in ("x1", "x2", "force", "road_height", "speed", "ambient_c"):  # no interpolation at all
        np.testing.assert_array_equal(getattr(d, k), getattr(exact, k), err_msg=k)
    assert any("stamps scatter by up to" in n and "kept as they are" in n for n in d.notes), d.notes
    assert not any("resampled" in n for n in d.notes), d.notes
    _same_fit(d, exact)


def test_jitter_of_three_percent(record, exact, tmp_path):
    d = load_bag(write_float_bag(record, tmp_path / "bag", jitter=0.03, seed=1))
    assert d.n == record.n
    assert any("stamps scatter" in n and "% of a sample" in n for n in d.notes), d.notes
    np.testing.assert_array_equal(d.x1, exact.x1)
    np.testing.assert_array_equal(d.force, exact.force)
    _same_fit(d, exact)


def test_inputs_logged_with_a_latency_like_the_outputs_keep_their_samples(record, exact, tmp_path):
    """Each message logged 0-35 % of a sample after its stamp, independently (an outside simulator's
    30-400 µs at 1 kHz): road/height (a Float64, stamped by its log time) scatters by ±17 % about its
    line like the outputs, and is placed by index as they are. It was held from its stamps, which
    put about half of its samples one sample late, and a clean record at 1 kHz was named
    sensor_delay (found from outside, session 19)."""
    d = load_bag(write_float_bag(record, tmp_path / "bag", latency=0.35, seed=3))
    assert d.n == record.n - 1  # x1 and x2 do not start and end together: the grid spans both
    assert not any("held from its stamps" in n for n in d.notes), d.notes
    assert any(n.startswith("road/height: stamps scatter by up to") for n in d.notes), d.notes
    offset = round(float(np.argmin([np.abs(d.x1 - exact.x1[k:k + d.n]).max() for k in range(2)])))
    for k in ("x1", "road_height", "force"):  # the same samples, none a sample late
        np.testing.assert_array_equal(getattr(d, k), getattr(exact, k)[offset:offset + d.n], err_msg=k)


def test_outputs_logged_a_fraction_of_a_sample_apart_are_said_so_with_the_numbers(record, tmp_path):
    """x2 logged 0.3 of a sample after x1 (no header: the log time is its stamp). The grid keeps
    the samples both cover, and the note gives the offsets (was "cover different times", which an
    outside check read as a loss when only log-time jitter did it)."""
    d = load_bag(write_float_bag(record, tmp_path / "bag", x2_late=0.3))
    assert d.n == record.n - 1
    note = next(n for n in d.notes if "do not start and end together" in n)
    assert "x2's first stamp +0.30 and its last +0.30 samples from x1's" in note, note
    assert f"spans the {d.n} samples both cover" in note


def test_a_few_dropped_samples_are_bridged_and_said(record, exact, tmp_path):
    # Lost samples are lost information: on a 30 s record one lost sample in the validation part
    # moved x1's fit by up to 0.3 point whatever a loader does (20 random places, interpolated), so
    # the gaps are in the fit part. The check is that the grid runs on unbroken after them.
    drop = {500, 1000, 1001, 1500, 1501, 1502}  # at 2.5, 5 and 7.5 s; validation from 14 s
    d = load_bag(write_float_bag(record, tmp_path / "bag", drop=drop))
    assert d.n == record.n
    kept = np.setdiff1d(np.arange(record.n), sorted(drop))
    for k in ("x1", "x2", "force", "road_height"):
        np.testing.assert_array_equal(getattr(d, k)[kept], getattr(exact, k)[kept], err_msg=k)
    for k in ("x2", "force"):  # outputs and inputs interpolated across a short gap
        a, b = getattr(exact, k)[999], getattr(exact, k)[1002]
        assert getattr(d, k)[1000] == pytest.approx(a + (b - a) / 3.0, rel=1e-12), k
    assert any("measured/x1: 6 missing sample(s) in 3 gap(s) (1 at 2.500 s, 2 at 5.000 s, 3 at 7.500 s"
               in n and "interpolation" in n for n in d.notes), d.notes
    assert any("wheel/force: 6 missing" in n and "interpolated (linear)" in n for n in d.notes), d.notes
    _same_fit(d, exact)


def test_repeated_stamps_are_dropped_and_said(record, exact, tmp_path):
    d = load_bag(write_float_bag(record, tmp_path / "bag", repeat={10, 1000, 3210, 3999}))
    assert d.n == record.n
    np.testing.assert_array_equal(d.x2, exact.x2)
    np.testing.assert_array_equal(d.road_height, exact.road_height)
    assert any("measured/x1: 4 repeated stamp(s)" in n for n in d.notes), d.notes
    assert any("wheel/force: 4 repeated stamp(s)" in n for n in d.notes), d.notes
    assert not any("missing sample" in n for n in d.notes), d.notes
    _same_fit(d, exact)


def test_a_message_logged_twice_at_another_time_is_dropped_and_said(record, exact, tmp_path):
    """Found from outside: one x1 message of 8000 logged again 0.3 ms later (200 Hz) put every
    later sample one index late, tilted the grid (+160 ppm), resampled the record and a clean
    record was named ``unexplained``."""
    d = load_bag(write_float_bag(record, tmp_path / "bag", relog={1000: 0.06, 2500: 0.3}))
    assert d.n == record.n
    np.testing.assert_array_equal(d.x1, exact.x1)
    np.testing.assert_array_equal(d.force, exact.force)
    assert any(n.startswith("measured/x1: 2 sample(s) stamped less than 0.5 of an interval after the one "
                            "before with its value (first at 5.000 s") for n in d.notes), d.notes
    assert not any("resampled" in n or "ppm" in n for n in d.notes), d.notes
    _same_fit(d, exact)


def test_an_output_at_half_the_rate_is_resampled_without_inventing_structure(record, exact, tmp_path):
    """Found from outside: x2 at 100 Hz beside x1 at 200 Hz, resampled linearly, cut its wheel-hop
    peaks by up to 11 %, an error that follows the force, and a perfect-model record was named
    ``unexplained`` (tire damping 22 × nominal). A cubic spline through the slower output's own
    uniform samples: the baseline fits as on the exact record, to 0.1 point (linear: x2 98.98
    against 98.82 %, half the noise averaged away at the points between), and `none`."""
    d = load_bag(write_float_bag(record, tmp_path / "bag", x2_every=2))
    assert any("measured/x2 at 100 Hz" in n and "resampled (cubic spline)" in n for n in d.notes), d.notes
    np.testing.assert_array_equal(d.x1, exact.x1[: d.n])
    _same_fit(d, exact)
    result = diagnose(d, NORMAL)
    assert result.cause == "none", (result.cause, result.causes, [n for n in result.notes if "tire" in n])


@pytest.mark.parametrize("offset", [0.35, -0.4])
def test_inputs_on_another_clock_a_fraction_of_a_sample_off(record, exact, tmp_path, offset):
    d = load_bag(write_float_bag(record, tmp_path / "bag", input_offset=offset))
    assert d.n == record.n
    np.testing.assert_array_equal(d.force, exact.force)  # each held input meets the same output sample
    np.testing.assert_array_equal(d.road_height, exact.road_height)
    assert any(f"wheel/force: stamped {offset:+.2f} of a sample" in n and "nearest measurement instant" in n
               for n in d.notes), d.notes
    _same_fit(d, exact)


def test_a_whole_sample_offset_is_kept_and_said(record, exact, tmp_path):
    """Inputs one sample later than the outputs look just like a delay: left for the analysis."""
    d = load_bag(write_float_bag(record, tmp_path / "bag", input_offset=1.0))
    np.testing.assert_array_equal(d.force[1:], exact.force[:-1])
    assert d.force[0] == 0.0
    assert any("wheel/force: its samples are the measurements' shifted by +1 sample(s)" in n
               and "left as stamped" in n for n in d.notes), d.notes


def test_diagnosis_on_float_stamps(exact, float_stamped):
    want, got = diagnose(exact, NORMAL), diagnose(float_stamped, NORMAL)
    assert got.cause == want.cause == "none", (got.cause, [(c.effect, c.delta_criterion)
                                                          for c in got.candidates])
    for o in ("x1", "x2"):
        assert got.baseline.fit_percent[o] == pytest.approx(want.baseline.fit_percent[o], abs=0.1)
        assert got.baseline.fit_percent[o] == pytest.approx(baseline_fit(float_stamped)[o], abs=1e-9)


def test_a_truncated_rosbags_file_keeps_the_whole_records_of_its_cut_chunk(record, tmp_path):
    """rosbags writes large uncompressed chunks: cut in half, no chunk is whole. The records before
    the cut are read one by one, they equal the record's first samples, and the note says so."""
    src = next(write_float_bag(record, tmp_path / "bag").glob("*.mcap"))
    cut = tmp_path / "cut"
    cut.mkdir()
    data = src.read_bytes()
    (cut / "cut.mcap").write_bytes(data[: len(data) // 2])
    d = load_bag(cut)
    note = next(n for n in d.notes if "no valid summary (truncated or unfinished)" in n)
    assert "whole messages were read from it record by record" in note
    assert 0.25 * record.n < d.n < 0.9 * record.n  # half the bytes: the indexes and summary are lost too
    np.testing.assert_array_equal(d.x1, record.x1[: d.n])
    np.testing.assert_array_equal(d.force, record.force[: d.n])


def test_a_rosbags_file_cut_before_any_message_says_so(record, tmp_path):
    """Cut a few hundred bytes into the first chunk: no topic survives, and the error names the
    cut, not only the missing topics (the fleet counts it as a truncated bag)."""
    from tire_start_ros.analysis.load import LoadError
    from tire_start_ros.fleet.jobs import classify

    src = next(write_float_bag(record, tmp_path / "bag").glob("*.mcap"))
    cut = tmp_path / "cut"
    cut.mkdir()
    data = src.read_bytes()
    chunk = data.index(b"\x06", 8)  # the first record after the header is rosbags' first chunk
    (cut / "cut.mcap").write_bytes(data[: chunk + 120])
    with pytest.raises(LoadError, match="no valid summary \\(truncated or unfinished\\)") as err:
        load_bag(cut)
    assert classify(str(err.value)) == "truncated bag"
