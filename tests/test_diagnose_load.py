"""The diagnose loader: bags written here, every bad input answered with a clear message."""

from __future__ import annotations

import numpy as np
import pytest

from tire_start_ros.analysis.load import LoadError, load_bag
from tire_start_ros.bags import cdr
from tire_start_ros.bags.topics import topic_type
from tire_start_ros.bags.writer import BagWriter

EPOCH_NS = 946_684_800 * 1_000_000_000


def write_bag(path, series, namespace=""):
    """series: topic → (times in s, values). Stamped types carry the time in header.stamp too."""
    with BagWriter(path, wall_clock=False) as w:
        events = []
        for topic, (t, v) in series.items():
            ty = topic_type(topic)
            name = w.add_topic(f"{namespace}/{topic}" if namespace else topic, ty)
            for ti, vi in zip(t, v, strict=True):
                ns = EPOCH_NS + int(round(ti * 1e9))
                events.append((ns, name, cdr.encode_value(ty, float(vi), ns)))
        events.sort(key=lambda e: e[0])
        for ns, name, data in events:
            w.write(name, data, ns)
    return path


def signals(n=1000, rate=250.0):
    t = np.arange(n) / rate
    force = 100 * np.sin(2 * np.pi * 1.3 * t)
    x1 = 1e-4 * np.sin(2 * np.pi * 1.3 * t - 0.2)
    x2 = 5e-3 * np.sin(2 * np.pi * 1.3 * t - 0.5)
    return t, force, x1, x2


def test_uniform_bag_keeps_the_stamps(tmp_path):
    t, f, x1, x2 = signals()
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (t, x1), "measured/x2": (t, x2)})
    d = load_bag(bag)
    assert d.n == 1000 and d.dt == pytest.approx(0.004)
    np.testing.assert_allclose(d.t, t, atol=1e-9)
    np.testing.assert_array_equal(d.x1, x1)
    np.testing.assert_array_equal(d.x2, x2)
    np.testing.assert_array_equal(d.force, f)  # same stamps: each input sample held from its own instant
    assert not d.road_height.any() and not d.actuator_force.any()
    assert d.ambient_c is None and d.speed is None and d.tire_temperature_c is None
    assert any("absent inputs taken as zero: road/height, suspension/actuator_force" in n for n in d.notes)
    assert not any("resampled" in n for n in d.notes)


def test_namespace_and_side_signals(tmp_path):
    t, f, x1, x2 = signals()
    slow = t[::25]
    bag = write_bag(tmp_path / "b", {
        "road/height": (t, x1), "measured/x1": (t, x1), "measured/x2": (t, x2),
        "vehicle/speed": (slow, 10 + slow), "ambient/temperature": (slow, -30 + 0 * slow),
        "measured/tire_temperature": (slow, -30 + slow), "measured/tire_pressure": (slow, 2e5 + slow),
    }, namespace="car1")
    with pytest.raises(LoadError, match="no measured/x1 or measured/x2 topic.*measured topics are under "
                       "/car1: give --namespace /car1$"):  # the way out named (found from outside)
        load_bag(bag)
    d = load_bag(bag, namespace="car1")
    assert d.speed is not None and d.speed[30] == pytest.approx(10 + 0.1)  # held from t = 0.1 s
    # a measurement: interpolated (and its last value held after its last sample at 3.9 s)
    np.testing.assert_allclose(d.tire_temperature_c[:976], -30 + t[:976], atol=1e-9)
    np.testing.assert_allclose(d.tire_pressure_pa[:976], 2e5 + t[:976], atol=1e-6)
    assert d.ambient_c is not None and np.all(d.ambient_c == -30)
    assert any("vehicle/speed at 10 Hz, held per sample" in n for n in d.notes)


def test_zero_order_hold_of_a_slower_input(tmp_path):
    t, _, x1, x2 = signals()
    tin = t[::4] + 0.001  # 62.5 Hz, 1 ms after the output stamps
    bag = write_bag(tmp_path / "b", {"wheel/force": (tin, np.arange(len(tin), dtype=float)),
                                     "measured/x1": (t, x1), "measured/x2": (t, x2)})
    d = load_bag(bag)
    assert d.force[0] == 0.0  # before the first input sample: zero, as for an absent input
    # held from its stamps, each grid cell the mean over it: the sample stamped a quarter of a
    # sample into cell 4 acts over three quarters of it (until session 25 the last sample at or
    # before each grid point: 0 there, a whole cell of the next value late)
    assert d.force[1] == 0.0 and d.force[4] == pytest.approx(0.75) and d.force[5] == 1.0
    assert any("wheel/force at 62.5 Hz" in n and "zero-order hold" in n for n in d.notes)
    assert any("wheel/force: starts 0.004 s after" in n for n in d.notes)


def test_stamps_scattered_by_a_fifth_of_a_sample_keep_the_samples_as_they_are(tmp_path):
    """Software log times jitter: ±0.2 of a sample is scatter in the stamps, and two messages logged
    2.5 samples late are dropped, not a reason to interpolate the other 998."""
    rng = np.random.default_rng(1)
    t, f, x1, x2 = signals()
    tj = t + rng.uniform(-0.0008, 0.0008, len(t))  # dt 4 ms
    tj[0] = 0.0
    tj[[300, 700]] += 0.010  # logged 2.5 samples late
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (tj, x1),
                                     "measured/x2": (tj, x2)})
    d = load_bag(bag)
    assert d.n == 1000 and d.dt == pytest.approx(0.004, rel=1e-3)
    keep = np.ones(1000, bool)
    keep[[300, 700]] = False
    np.testing.assert_array_equal(d.x1[keep], x1[keep])  # exact: no interpolation
    np.testing.assert_array_equal(d.x2[keep], x2[keep])
    np.testing.assert_allclose(d.x1[~keep], x1[~keep], rtol=0, atol=1e-7)  # neighbours; amplitude 1e-4
    assert sum("2 of 1000 samples logged more than 0.3 of a sample off their grid point or behind "
               "a later one (late, reordered): dropped" in n for n in d.notes) == 2
    assert not any("resampled" in n for n in d.notes)


def test_stamps_scattered_beyond_a_quarter_of_a_sample_are_resampled(tmp_path):
    rng = np.random.default_rng(1)
    t, f, x1, x2 = signals()
    tj = t + rng.uniform(-0.0018, 0.0018, len(t))  # ±0.45 of a sample
    tj[0] = 0.0
    bag = write_bag(tmp_path / "b", {"wheel/force": (tj, f), "measured/x1": (tj, x1),
                                     "measured/x2": (tj, x2)})
    d = load_bag(bag)
    assert np.allclose(np.diff(d.t), d.dt)
    assert d.dt == pytest.approx(0.004, rel=0.05)
    assert any("stamps not uniform" in n and "resampled" in n and "median interval" in n for n in d.notes)
    # the resampled outputs stay close to the underlying signal
    truth = 1e-4 * np.sin(2 * np.pi * 1.3 * d.t - 0.2)
    assert np.max(np.abs(d.x1 - truth)) < 5e-6


def test_mismatched_output_rates(tmp_path):
    t, f, x1, x2 = signals(2000, 500.0)
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (t, x1),
                                     "measured/x2": (t[::2], x2[::2])})
    d = load_bag(bag)
    assert d.dt == pytest.approx(0.002)
    assert d.t[-1] == pytest.approx(t[::2][-1], abs=1e-9)  # the time both cover
    assert any("measured/x1 at 500 Hz and measured/x2 at 250 Hz" in n
               and "faster one's uniform 500 Hz grid" in n for n in d.notes)
    np.testing.assert_allclose(d.x2, 5e-3 * np.sin(2 * np.pi * 1.3 * d.t - 0.5), atol=2e-6)


def test_nan_samples_bridged_with_a_note(tmp_path):
    t, f, x1, x2 = signals()
    x1 = x1.copy()
    f = f.copy()
    x1[[100, 101, 500]] = np.nan
    x1[700] = np.inf
    f[300] = np.nan
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (t, x1), "measured/x2": (t, x2)})
    d = load_bag(bag)
    assert np.all(np.isfinite(d.x1)) and np.all(np.isfinite(d.force))
    assert d.n == 1000  # the grid is x2's, which is complete
    assert d.force[300] == d.force[299]
    assert any("measured/x1: 4 of 1000 samples (0.40 %) were NaN/Inf; dropped, interpolated across" in n
               for n in d.notes)
    assert any("wheel/force: 1 of 1000 samples" in n and "previous value held" in n for n in d.notes)


def test_too_many_nans_refused(tmp_path):
    t, f, x1, x2 = signals()
    x2 = x2.copy()
    x2[::10] = np.nan
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (t, x1), "measured/x2": (t, x2)})
    with pytest.raises(LoadError, match=r"measured/x2: 100 of 1000 samples \(10.0 %\) are NaN or Inf"):
        load_bag(bag)


def test_no_measured_topics(tmp_path):
    t, f, _, _ = signals()
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f)})
    with pytest.raises(LoadError, match="no measured/x1 or measured/x2 topic: nothing to compare the model "
                                        r"with \(the bag has /wheel/force\)"):
        load_bag(bag)


def test_no_inputs(tmp_path):
    t, _, x1, x2 = signals()
    bag = write_bag(tmp_path / "b", {"measured/x1": (t, x1), "measured/x2": (t, x2),
                                     "vehicle/speed": (t, 0 * t)})
    with pytest.raises(LoadError, match="no input topic .wheel/force, road/height or "
                                        "suspension/actuator_force.: nothing drives the model"):
        load_bag(bag)


def test_only_one_output_is_enough(tmp_path):
    t, f, x1, _ = signals()
    d = load_bag(write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (t, x1)}))
    assert d.x2 is None and d.outputs.keys() == {"x1"}


@pytest.mark.parametrize("n,rate,what", [(150, 250.0, "150 samples over 0.596 s"),
                                         (300, 250.0, "300 samples over 1.2 s")])
def test_too_short(tmp_path, n, rate, what):
    t, f, x1, x2 = signals(n, rate)
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (t, x1), "measured/x2": (t, x2)})
    with pytest.raises(LoadError, match=f"too short to fit: {what}"):
        load_bag(bag)


def test_outputs_that_do_not_overlap_are_too_short(tmp_path):
    t, f, x1, x2 = signals(2000)
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (t[:1000], x1[:1000]),
                                     "measured/x2": (t[1000:], x2[1000:])})
    with pytest.raises(LoadError, match="too short to fit: 0 samples"):
        load_bag(bag)


def test_unreadable_and_truncated_bags(tmp_path):
    with pytest.raises(LoadError, match="cannot read the bag: .*no such bag"):
        load_bag(tmp_path / "nothing")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(LoadError, match="cannot read the bag: .*not an MCAP file"):
        load_bag(junk)
    t, f, x1, x2 = signals(5000)
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (t, x1), "measured/x2": (t, x2)})
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.6)])
    d = load_bag(bag)  # the complete chunks are recovered, and the notes say what was lost
    assert 200 <= d.n < 5000
    assert any("no valid summary" in n and "recovered" in n for n in d.notes)


def test_corrupt_chunk_is_skipped_and_said(tmp_path):
    t, f, x1, x2 = signals(10000)  # 40 s: one chunk (1 s) is 2.5 % of the record
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f), "measured/x1": (t, x1), "measured/x2": (t, x2)})
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    data[len(data) // 2:len(data) // 2 + 20] = b"\xff" * 20
    mcap.write_bytes(bytes(data))
    d = load_bag(bag)
    assert any("corrupt chunk" in n and "skipped" in n for n in d.notes), d.notes
    assert any("resampled" in n for n in d.notes), d.notes  # the hole is bridged, and said so
    assert d.n == 10000


def test_fast_chunk_path_agrees_with_the_reader(tmp_path, monkeypatch):
    """The bag layer's chunk walk (BagReader.read_arrays) and its general path load the same data."""
    import tire_start_ros.bags.arrays as arrays

    rng = np.random.default_rng(2)
    t, f, x1, x2 = signals(3000)
    slow = t[::50]
    bag = write_bag(tmp_path / "b", {"wheel/force": (t, f),
                                     "measured/x1": (t, x1 + rng.normal(0, 1e-6, 3000)),
                                     "measured/x2": (t, x2), "measured/tire_temperature": (slow, slow)})
    fast = load_bag(bag)
    monkeypatch.setattr(arrays, "walk_chunks", lambda files, topics: None)
    slow_path = load_bag(bag)
    for k in ("t", "force", "x1", "x2", "tire_temperature_c"):
        np.testing.assert_array_equal(getattr(fast, k), getattr(slow_path, k))
    assert fast.notes == slow_path.notes


def test_validation_data_at_the_same_rate_estimated_a_few_ppm_apart_is_not_resampled():
    """Two bags of one logger: stamp-line rates 200 Hz and 200.0004 Hz. The validation samples are
    taken as they are (resampling held every input one sample late once the grids slipped)."""
    from tire_start_ros.analysis.diagnosis.prepare import decimate, prepare, resample
    from tire_start_ros.config.params_file import load_model_params
    from tire_start_ros.testing import synth

    p = load_model_params("normal")
    fit = synth.generate("none", 0.0, 1, 20.0, 200.0, p).data
    other = synth.generate("none", 0.0, 2, 20.0, 200.0, p).data
    val = other.with_signals(t=other.t * (1 - 2e-6))  # 200.0004 Hz
    prep = prepare(fit, p, val, lambda d, o: 0.0)
    assert any("taken sample by sample at the fit data's 200 Hz (-2.0 ppm" in n for n in prep.notes)
    assert not any("resampled" in n for n in prep.notes)
    q = int(round(prep.fit.dt / fit.dt))  # the decimation prepare chose
    np.testing.assert_array_equal(prep.record.x1, decimate(other, q).x1)
    np.testing.assert_array_equal(prep.record.force, decimate(other, q).force)
    # a real rate change is still resampled, and an input stamped a hair after a grid instant is
    # held from that instant, not one sample later
    half = resample(other.with_signals(t=other.t + 1e-9), other.dt * 2)
    np.testing.assert_array_equal(half.force, other.force[::2][: half.n])
