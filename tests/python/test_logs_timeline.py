"""Timeline: fusion by time of streams at different rates, finite differences, input hold."""

from __future__ import annotations

import numpy as np
import pytest

from traction.logs import (
    LogData,
    ReadReport,
    Stream,
    WheelLog,
    build_timeline,
    parse_robot,
    read_csv,
)

ROBOT = parse_robot(
    {
        "robot": {"wheel_radius": 0.1},
        "wheels": [{"name": "w"}],
        "motor": {"input": "voltage"},
        "calibration": {"stationary_window": 0.0},
    }
)


def log_of(accel_t, wheel=None, angle=None, inp=None):
    """LogData from (t, values) pairs; ``angle`` may carry breaks as a third item."""
    wl = WheelLog("w", "velocity" if wheel is not None else "position", input_unit="V")
    if wheel is not None:
        wl.velocity = Stream("w.velocity", "rad/s", *map(np.asarray, wheel))
    if angle is not None:
        t, v = angle[:2]
        br = angle[2] if len(angle) > 2 else np.zeros(len(t), dtype=bool)
        wl.angle = Stream("w.angle", "rad", np.asarray(t), np.asarray(v), breaks=br)
    if inp is not None:
        wl.input = Stream("w.input", "V", *map(np.asarray, inp))
    acc = Stream("imu.accel_forward", "m/s^2", np.asarray(accel_t), np.sin(accel_t))
    return LogData(["mem"], 0, {"w": wl}, acc, {}, ReadReport())


def test_slow_wheels_fuse_with_fast_imu_by_time():
    rng = np.random.default_rng(1)
    ti = np.arange(1000) * 0.01 + rng.uniform(-1e-3, 1e-3, 1000)  # 100 Hz, jitter
    tw = np.arange(60) / 6.5 + rng.uniform(-4e-3, 4e-3, 60)  # 6.5 Hz, jitter
    vw = rng.standard_normal(60)
    tl = build_timeline(log_of(ti, wheel=(tw, vw)), ROBOT)
    assert tl.reference == "stamps of imu.accel_forward"
    np.testing.assert_array_equal(tl.t, ti)
    om = tl.wheels["w"].omega_meas
    assert np.isfinite(om).sum() == 60 and tl.wheels["w"].placed == 60
    for t, v in zip(tw, vw, strict=True):  # each at the step nearest its stamp
        k = int(np.argmin(np.abs(ti - t)))
        assert om[k] == v
        assert abs(ti[k] - t) <= 0.006  # half the local step (jitter: steps of 8-12 ms)
    np.testing.assert_array_equal(tl.accel_forward, np.sin(ti))
    assert tl.arrays()["w.omega_meas"] is om


def test_angle_to_speed_over_true_intervals():
    t = np.cumsum(np.r_[0.0, np.full(99, 0.01) + np.linspace(-2e-3, 2e-3, 99)])
    th = 0.5 * t**2 + 3.0 * t
    br = np.zeros(100, dtype=bool)
    br[50] = True  # an encoder reset between samples 49 and 50
    tl = build_timeline(log_of(t, angle=(t, th, br)), ROBOT)
    om = tl.wheels["w"].omega_meas
    expect = np.diff(th) / np.diff(t)
    assert np.isnan(om[0]) and np.isnan(om[50])
    ok = np.r_[False, ~br[1:]]
    np.testing.assert_allclose(om[ok], expect[~br[1:]], rtol=1e-12)
    assert tl.wheels["w"].measurements == 98


def test_input_zero_order_hold():
    t = np.arange(20) * 0.01
    u = np.arange(20.0)
    keep = np.r_[np.arange(10), np.arange(16, 20)]  # input gap 0.09 -> 0.16 s
    log = log_of(t, wheel=(t, np.ones(20)), inp=(t[keep], u[keep]))
    prev = build_timeline(log, ROBOT).wheels["w"].u
    samp = build_timeline(log, ROBOT, input_alignment="sample").wheels["w"].u
    assert np.isnan(prev[0])
    np.testing.assert_array_equal(prev[1:11], u[0:10])  # u[k] = input logged at step k-1
    np.testing.assert_array_equal(samp[:10], u[:10])  # u[k] = input logged at step k
    # held for gap_periods (3) input periods, then unknown until the next input
    np.testing.assert_array_equal(samp[10:13], [9, 9, 9])
    assert np.isnan(samp[13:16]).all()
    np.testing.assert_array_equal(samp[16:], u[16:])
    np.testing.assert_array_equal(prev[17:], u[16:19])


def test_input_robot_alignment_default():
    r = parse_robot(
        {
            "robot": {"wheel_radius": 0.1},
            "wheels": [{"name": "w"}],
            "motor": {"input": "current", "input_alignment": "sample"},
        }
    )
    t = np.arange(5) * 0.01
    tl = build_timeline(log_of(t, wheel=(t, t), inp=(t, t + 1)), r)
    np.testing.assert_array_equal(tl.wheels["w"].u, t + 1)
    with pytest.raises(ValueError, match="input_alignment"):
        build_timeline(log_of(t, wheel=(t, t)), r, input_alignment="next")


def test_uniform_grid_interpolates_accel_and_counts_collisions():
    ti = np.r_[np.arange(0, 1, 0.01), np.arange(1.5, 2.0, 0.01)]  # IMU gap 1.0 -> 1.5 s
    tw = np.arange(0, 2.0, 0.002)  # wheel at 500 Hz: faster than the 50 Hz grid
    tl = build_timeline(log_of(ti, wheel=(tw, tw)), ROBOT, rate=50.0)
    assert tl.reference == "uniform 50 Hz"
    np.testing.assert_allclose(np.diff(tl.t), 0.02)
    a = tl.accel_forward
    inside = (tl.t < 0.99) | (tl.t > 1.5)
    np.testing.assert_allclose(a[inside], np.sin(tl.t[inside]), atol=1e-4)
    assert np.isnan(a[(tl.t > 1.0) & (tl.t < 1.5)]).all()
    w = tl.wheels["w"]
    # nearest sample to each step is the one at the step itself
    np.testing.assert_allclose(w.omega_meas, tl.t, atol=1e-12)
    assert w.placed == len(tl.t)
    assert w.not_placed["outside the timeline"] == 4  # 1.992 ... 1.998 s, after the last step
    assert w.not_placed["two samples in one step (kept the nearer)"] == len(tw) - len(tl.t) - 4
    assert w.measurements == w.placed + sum(w.not_placed.values())
    with pytest.raises(ValueError, match="rate"):
        build_timeline(log_of(ti, wheel=(tw, tw)), ROBOT, rate=0.0)


def test_wheel_samples_outside_or_in_gaps_are_counted():
    ti = np.r_[np.arange(0, 1, 0.01), np.arange(1.5, 2.0, 0.01)]
    tw = np.arange(0, 3.0, 0.1)
    w = build_timeline(log_of(ti, wheel=(tw, tw)), ROBOT).wheels["w"]
    assert w.not_placed == {
        "outside the timeline": 10,  # 2.0 ... 2.9 s
        "no step within half a period (timeline gap)": 5,
    }  # 1.0 ... 1.4 s
    assert w.placed == 15


def test_fastest_stream_is_the_reference():
    ti = np.arange(100) * 0.01
    tw = np.arange(1000) * 0.001
    tl = build_timeline(log_of(ti, angle=(tw, tw * 2.0)), ROBOT)
    assert tl.reference == "stamps of w.angle"
    np.testing.assert_allclose(tl.wheels["w"].omega_meas[1:], 2.0)
    assert np.isfinite(tl.accel_forward).sum() == 991  # exact at IMU stamps, interpolated between


def test_stationary_window_warning(tmp_path):
    r = parse_robot({"robot": {"wheel_radius": 0.1}, "wheels": [{"name": "w"}]})
    t = np.arange(100) * 0.01
    tl = build_timeline(log_of(t, wheel=(t, np.full(100, 1.0))), r)
    assert any("stationary window" in x for x in tl.warnings)
    tl = build_timeline(log_of(t, wheel=(t, np.r_[np.zeros(60), np.ones(40)])), r)
    assert tl.warnings == []


def test_sim_log_timeline_matches_run(tmp_path, sim_robot, sim_run):
    """The CSV a robot logs gives the estimator the encoder finite difference and u[k-1]."""
    from traction.logs import write_sim_log_csv

    log = read_csv(write_sim_log_csv(tmp_path / "s.csv", sim_run, sim_robot), sim_robot)
    tl = build_timeline(log, sim_robot)
    t = sim_run["time"]
    np.testing.assert_array_equal(tl.t, t)
    for w in ("right", "left"):
        om = tl.wheels[w].omega_meas
        np.testing.assert_allclose(
            om[1:], np.diff(sim_run[f"{w}.position"]) / np.diff(t), rtol=1e-9
        )
        np.testing.assert_array_equal(tl.wheels[w].u[1:], sim_run[f"{w}.voltage"][:-1])
    np.testing.assert_array_equal(tl.accel_forward, sim_run["accel.x"])
