"""CSV reader: robustness (bad samples, stamps, encoders, missing columns, empty logs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from traction.logs import LogError, parse_robot, read_csv, write_sim_log_csv


def robot(**wheel):
    w = {"name": "w"}
    w.update(wheel)
    return parse_robot(
        {
            "robot": {"wheel_radius": 0.1, "counts_per_rev": 1000},
            "wheels": [w],
            "motor": {"input": "voltage"},
        }
    )


def write(path, header, rows):
    lines = [",".join(header)] + [",".join(str(x) for x in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def simple(tmp_path, n=50, name="log.csv"):
    t = np.arange(n) * 0.01
    rows = [(f"{ti:.4f}", 0.5 * ti, 1.0, 0.01 * k) for k, ti in enumerate(t)]
    return write(tmp_path / name, ["time", "w.position", "w.voltage", "accel.x"], rows)


def check_accounting(log):
    for name, r in log.report.streams.items():
        assert r.read == r.used + r.n_rejected, name


def test_read_simple(tmp_path):
    log = read_csv(simple(tmp_path), robot())
    w = log.wheels["w"]
    assert w.speed_source == "position"
    assert len(w.angle) == 50 and len(w.input) == 50 and len(log.accel_forward) == 50
    np.testing.assert_allclose(w.angle.values, 0.5 * w.angle.t)
    rep = log.report.streams["w.angle"]
    assert (rep.read, rep.used, rep.rejected, rep.gaps) == (50, 50, {}, [])
    assert rep.period == pytest.approx(0.01)
    check_accounting(log)


def test_bad_samples_counted_per_signal(tmp_path):
    rows = [
        (0.00, 0.0, 1.0, 0.0),
        (0.01, "nan", 1.0, 0.0),  # position non-finite
        (0.02, 0.02, "", 0.0),  # voltage empty
        (0.03, "inf", "abc", 0.0),  # position inf, voltage text
        (0.04, 0.04, 1.0, "-inf"),  # accel -inf
        ("", 0.05, 1.0, 0.0),  # no stamp: every signal of the row
        (0.06, 0.06, 1.0, 0.0),
        (0.07, 0.07),
    ]  # short row (truncated last line)
    p = write(tmp_path / "bad.csv", ["time", "w.position", "w.voltage", "accel.x"], rows)
    log = read_csv(p, robot())
    s = log.report.streams
    assert s["w.angle"].rejected == {"non-finite stamp": 1, "non-finite value": 2}
    assert s["w.angle"].used == 5
    assert s["w.input"].rejected == {
        "non-finite stamp": 1,
        "empty field": 1,
        "unparseable text": 1,
        "short row (truncated line)": 1,
    }
    assert s["imu.accel.x"].rejected == {
        "non-finite stamp": 1,
        "non-finite value": 1,
        "short row (truncated line)": 1,
    }
    check_accounting(log)
    assert "non-finite value: 2" in log.report.summary()


def test_out_of_order_and_duplicates(tmp_path):
    t = [0.00, 0.01, 0.03, 0.02, 0.04, 0.04, 0.05, 0.01, 0.06]
    rows = [(ti, 10 * ti, 1.0, k) for k, ti in enumerate(t)]
    p = write(tmp_path / "o.csv", ["time", "w.position", "w.voltage", "accel.x"], rows)
    log = read_csv(p, robot())
    r = log.report.streams["imu.accel.x"]
    assert r.corrected == {"out-of-order (sorted)": 2}
    assert r.rejected == {"duplicate stamp": 2}  # 0.04 twice, 0.01 twice: the first is kept
    a = log.accel_forward
    np.testing.assert_array_equal(a.t, [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    # stable sort: the first-logged sample of a duplicate stamp is kept
    np.testing.assert_array_equal(a.values, [0, 1, 3, 2, 4, 6, 8])
    assert np.all(np.diff(log.wheels["w"].angle.t) > 0)
    check_accounting(log)


def test_gaps_reported(tmp_path):
    # a 0.51 s gap at 1 s; 2.5 periods at 2 s is not a gap (threshold: 3 periods)
    t = np.r_[np.arange(0, 1, 0.01), np.arange(1.5, 2, 0.01), np.arange(2.015, 3, 0.01)]
    rows = [(f"{x:.3f}", x, 1.0, 0.0) for x in t]
    p = write(tmp_path / "g.csv", ["time", "w.position", "w.voltage", "accel.x"], rows)
    log = read_csv(p, robot())
    gaps = log.report.streams["w.angle"].gaps
    assert len(gaps) == 1
    assert gaps[0] == pytest.approx((0.99, 1.5))
    # the speed is not computed across a gap of an angle stream
    assert log.wheels["w"].angle.breaks[100]


def test_position_wrap_pm_pi_unwrapped(tmp_path):
    t = np.arange(400) * 0.01
    true = 4.0 * t - 1.0  # 4 rad/s for 4 s: crosses +pi and +3 pi
    wrapped = (true + math.pi) % (2 * math.pi) - math.pi
    rows = [(f"{a:.2f}", repr(float(b)), 1.0, 0.0) for a, b in zip(t, wrapped, strict=True)]
    p = write(tmp_path / "wrap.csv", ["time", "w.position", "w.voltage", "accel.x"], rows)
    log = read_csv(p, robot())
    np.testing.assert_allclose(log.wheels["w"].angle.values, true, atol=1e-12)
    rep = log.report.streams["w.angle"]
    assert rep.corrected == {"wrap-around (unwrapped)": 2}
    assert not log.wheels["w"].angle.breaks.any()


@pytest.mark.parametrize("bits, signed", [(16, False), (16, True), (32, False)])
def test_counter_wrap_and_reset(tmp_path, bits, signed):
    t = np.arange(600) * 0.01
    counts = np.round(t * 40000.0).astype(np.int64) + (2**bits - 30000)  # fast: 40k counts/s
    counts[400:] -= counts[400] - 5  # an encoder reset at sample 400 (driver restart)
    true = counts.copy()
    m = 2**bits
    raw = counts % m
    if signed:
        raw = (raw + m // 2) % m - m // 2
    rows = [(f"{a:.2f}", int(c), 1.0, 0.0) for a, c in zip(t, raw, strict=True)]
    p = write(tmp_path / "c.csv", ["time", "w.counts", "w.voltage", "accel.x"], rows)
    rb = parse_robot(
        {
            "robot": {"wheel_radius": 0.1, "counts_per_rev": 1000, "max_wheel_speed": 500.0},
            "wheels": [{"name": "w"}],
            "motor": {"input": "voltage"},
        }
    )
    log = read_csv(p, rb)
    ang = log.wheels["w"].angle
    rep = log.report.streams["w.angle"]
    assert rep.corrected.get("encoder reset (re-based)") == 1
    assert rep.events == [("encoder reset", pytest.approx(4.0))]
    assert rep.corrected.get("wrap-around (unwrapped)", 0) >= 1
    assert ang.breaks[400] and ang.breaks.sum() == 1
    # speed is right on both sides of the reset (4 counts per ms -> 80 pi rad/s)
    d = np.diff(ang.values) / np.diff(ang.t)
    ok = ~ang.breaks[1:]
    # (rtol: a 32-bit count near 2**32 is an angle of 2.7e7 rad, ulp 4e-9 rad)
    np.testing.assert_allclose(d[ok], 40000 * 2 * math.pi / 1000, rtol=1e-8)
    # the angle is continuous across the reset and matches the true motion elsewhere
    scale = 2 * math.pi / 1000
    np.testing.assert_allclose(
        ang.values[:400] - ang.values[0], (true[:400] - true[0]) * scale, atol=1e-9
    )


def test_missing_column_names_it_and_lists_columns(tmp_path):
    p = write(tmp_path / "m.csv", ["time", "w.position", "accel.x"], [(0, 0, 0), (1, 1, 1)])
    with pytest.raises(LogError) as e:
        read_csv(p, robot())
    msg = str(e.value)
    assert "'w.voltage'" in msg and "m.csv: time, w.position, accel.x" in msg
    p = write(tmp_path / "n.csv", ["time", "w.voltage", "accel.x"], [(0, 0, 0), (1, 1, 1)])
    with pytest.raises(LogError, match="no speed signal.*looked for velocity, position, counts"):
        read_csv(p, robot())
    p = write(tmp_path / "t.csv", ["stamp", "w.position"], [(0, 0)])
    with pytest.raises(LogError, match="no time column 'time'.*columns: stamp, w.position"):
        read_csv(p, robot())


def test_empty_logs(tmp_path):
    (tmp_path / "zero.csv").write_bytes(b"")
    with pytest.raises(LogError, match="empty log"):
        read_csv(tmp_path / "zero.csv", robot())
    write(tmp_path / "hdr.csv", ["time", "w.position", "w.voltage", "accel.x"], [])
    with pytest.raises(LogError, match="empty log.*no data rows"):
        read_csv(tmp_path / "hdr.csv", robot())
    write(
        tmp_path / "nan.csv",
        ["time", "w.position", "w.voltage", "accel.x"],
        [(0, "nan", 1, 0), (1, "nan", 1, 0)],
    )
    with pytest.raises(LogError, match=r"empty log: stream 'w.angle'.*non-finite value: 2"):
        read_csv(tmp_path / "nan.csv", robot())
    with pytest.raises(LogError, match="does not exist"):
        read_csv(tmp_path / "nope.csv", robot())


def test_several_files_own_time_bases(tmp_path):
    """Wheels at 6.5 Hz in one file, IMU at 100 Hz in another: each keeps its stamps."""
    tw = np.arange(30) / 6.5
    ti = np.arange(450) / 100.0
    write(
        tmp_path / "pro.csv",
        ["time", "w.velocity", "w.voltage"],
        [(repr(float(a)), 2.0, 1.0) for a in tw],
    )
    write(
        tmp_path / "imu.csv",
        ["time", "accel.x", "accel.z"],
        [(repr(float(a)), 0.1, 9.8) for a in ti],
    )
    log = read_csv([tmp_path / "pro.csv", tmp_path / "imu.csv"], robot())
    np.testing.assert_array_equal(log.wheels["w"].velocity.t, tw)
    np.testing.assert_array_equal(log.accel_forward.t, ti)
    assert set(log.imu) == {"accel.x", "accel.z"}
    # the same column in two files is ambiguous
    write(tmp_path / "imu2.csv", ["time", "accel.x", "w.voltage"], [(0, 0, 0)])
    with pytest.raises(LogError, match="'w.voltage' is in several files"):
        read_csv([tmp_path / "pro.csv", tmp_path / "imu2.csv"], robot())


def test_velocity_units_signs_and_mapping(tmp_path):
    rb = parse_robot(
        {
            "robot": {"wheel_radius": 0.2},
            "wheels": [
                {
                    "name": "l",
                    "velocity_column": "velL",
                    "velocity_unit": "m/s",
                    "sign": -1,
                    "current_column": "curL",
                }
            ],
            "imu": {"forward_axis": "y", "forward_sign": -1, "accel_y_column": "ay"},
            "motor": {"input": "current"},
        }
    )
    write(tmp_path / "f.csv", ["time", "velL", "curL", "ay"], [(0, 0.4, 2.0, 1.5), (1, 0.4, 2, 1)])
    log = read_csv(tmp_path / "f.csv", rb)
    np.testing.assert_allclose(log.wheels["l"].velocity.values, [-2.0, -2.0])  # -0.4 / 0.2
    np.testing.assert_allclose(log.wheels["l"].input.values, [-2.0, -2.0])
    np.testing.assert_allclose(log.accel_forward.values, [-1.5, -1.0])
    assert log.wheels["l"].input_unit == "A"


def test_position_preferred_only_if_configured(tmp_path):
    rows = [(k * 0.01, 5.0 * k * 0.01, 4.0, 1.0, 0.0) for k in range(20)]
    hdr = ["time", "w.position", "w.velocity", "w.voltage", "accel.x"]
    p = write(tmp_path / "b.csv", hdr, rows)
    assert read_csv(p, robot()).wheels["w"].speed_source == "velocity"
    log = read_csv(p, robot(speed_source="position"))
    assert log.wheels["w"].speed_source == "position" and log.wheels["w"].velocity is None


def test_sim_csv_roundtrip(tmp_path, sim_robot, sim_run):
    p = write_sim_log_csv(tmp_path / "sim.csv", sim_run, sim_robot)
    header = p.read_text().splitlines()[0].split(",")
    assert header[:4] == ["time", "right.position", "right.counts", "right.voltage"]
    assert not any(h.startswith(("truth", "est")) for h in header)
    log = read_csv(p, sim_robot)
    for w in ("right", "left"):
        wl = log.wheels[w]
        np.testing.assert_array_equal(wl.angle.t, sim_run["time"])
        np.testing.assert_allclose(wl.angle.values, sim_run[f"{w}.position"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(wl.input.values, sim_run[f"{w}.voltage"], atol=1e-12)
    np.testing.assert_allclose(log.accel_forward.values, sim_run["accel.x"], atol=1e-15)
    with pytest.raises(ValueError, match="unknown keys"):
        write_sim_log_csv(
            tmp_path / "x.csv", {**sim_run, "rigth.position": sim_run["time"]}, sim_robot
        )


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 30), st.sampled_from(["1.0", "nan", "", "x", "inf"])),
        min_size=1,
        max_size=60,
    )
)
def test_every_sample_accounted(tmp_path_factory, rows):
    """read == used + rejected for every stream, whatever the stamps and values."""
    d = tmp_path_factory.mktemp("acc")
    body = [(t * 0.01, v, v, v) for t, v in rows]
    p = write(d / "a.csv", ["time", "w.position", "w.voltage", "accel.x"], body)
    try:
        log = read_csv(p, robot())
    except LogError as e:
        assert "empty log" in str(e)
        return
    check_accounting(log)
    for r in log.report.streams.values():
        assert r.read == len(rows)
