"""`traction analyze` with the vehicle-level estimator, and what `traction fit track` finds
from the log alone: the IMU's six axes on the timeline (against an independent per-step
interpolation, streamed = batch to the bit), ROBOT.toml's vehicle keys (errors name the
field), the analysis of a closed-form skid-steer log with a lever-armed IMU and 4 Hz wheel
speeds late by L (α̂, v̂, events against the closed form; chunks, streaming and a LogData
give the same results; the outputs), and the fit of L and the IMU position."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import synthetic_imu as S
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from traction.analysis import analyze
from traction.cli import main
from traction.logs import (
    IMU_AXES,
    LogReader,
    RobotConfigError,
    TimelineBuilder,
    build_timeline,
    parse_robot,
    read_log,
)

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

LATENCY = 0.1  # [s] of the synthetic wheel speeds
LEVER = (-0.4, 0.1, 0.35)  # [m] of the synthetic IMU


# --------------------------------------------------------------------------- timeline
TL_ROBOT = """
[robot]
wheel_radius = 0.2
[[wheels]]
name = "w"
speed_source = "velocity"
[imu]
accel_x_column = "ax"
accel_z_column = "az"
gyro_x_column = "gx"
gyro_z_column = "gz"
"""


def _two_files(tmp_path):
    """Wheel speeds at 10 Hz in one file; an IMU at 100 Hz (jittered) in another, its
    gyro silent for 2 s (a gap, then a gap longer than a read chunk), one accel x row
    missing, no accel y / gyro y columns."""
    rng = np.random.default_rng(3)
    tw = np.arange(0.0, 30.0, 0.1).tolist()
    (tmp_path / "wheels.csv").write_text(
        "time,w.velocity\n" + "".join(f"{t!r},{math.sin(t)!r}\n" for t in tw)
    )
    ti = np.arange(0.0, 30.0, 0.01) + rng.uniform(-0.002, 0.002, 3000)
    ti[0] = 0.0
    ti = ti.tolist()
    lines = ["time,ax,az,gx,gz"]
    for i, t in enumerate(ti):
        ax = "" if i == 777 else repr(math.cos(3 * t))
        g = ("", "") if 12.0 < t < 14.0 else (repr(0.1 * t), repr(math.sin(2 * t)))
        lines.append(f"{t!r},{ax},{9.8 + 0.01 * i!r},{g[0]},{g[1]}")
    (tmp_path / "imu.csv").write_text("\n".join(lines) + "\n")
    return [tmp_path / "wheels.csv", tmp_path / "imu.csv"]


def _reference(grid, ts, vs, gap_periods):
    """Per step, by hand: exact on a sample, linear between the two samples around it,
    NaN outside the stream or across an interval > gap_periods x the median period."""
    period = float(np.median(np.diff(ts[:1001])))
    out = np.full(len(grid), np.nan)
    for k, g in enumerate(grid):
        if g < ts[0] or g > ts[-1]:
            continue
        i = int(np.searchsorted(ts, g, side="right")) - 1
        if ts[i] == g:
            out[k] = vs[i]
        elif ts[i + 1] - ts[i] <= gap_periods * period:
            out[k] = vs[i] + (vs[i + 1] - vs[i]) * (g - ts[i]) / (ts[i + 1] - ts[i])
    return out


@pytest.mark.parametrize("rate", [None, 37.0])
def test_timeline_imu_axes_match_a_per_step_interpolation(tmp_path, rate):
    files = _two_files(tmp_path)
    robot = parse_robot(tomllib.loads(TL_ROBOT))
    log = read_log(files, robot)
    tl = build_timeline(log, robot, rate=rate)
    assert tl.imu_axes == ("accel.x", "accel.z", "gyro.x", "gyro.z")
    assert tl.info().imu_axes == tl.imu_axes
    for ax in IMU_AXES:
        got = tl.imu[ax]
        assert got.shape == tl.t.shape
        if ax not in tl.imu_axes:
            assert np.isnan(got).all(), ax
            continue
        s = log.imu[ax]
        want = _reference(tl.t, s.t, s.values, robot.log.gap_periods)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want), err_msg=ax)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=ax)
    # the gyro's silence is NaN on the timeline, the accelerometer goes on
    silent = (tl.t > 12.05) & (tl.t < 13.95)
    assert np.isnan(tl.imu["gyro.z"][silent]).all()
    assert np.isfinite(tl.imu["accel.z"][silent]).all()


@pytest.mark.parametrize("rate", [None, 37.0])
@pytest.mark.parametrize("rows", [7, 300, 10**6])
def test_timeline_imu_axes_streamed_equal_batch(tmp_path, rate, rows):
    files = _two_files(tmp_path)
    robot = parse_robot(tomllib.loads(TL_ROBOT))
    tl = build_timeline(read_log(files, robot), robot, rate=rate)
    b = TimelineBuilder(LogReader(files, robot, rows=rows), robot, rate=rate)
    pieces = list(b)
    np.testing.assert_array_equal(np.concatenate([p.t for p in pieces]), tl.t)
    for ax in IMU_AXES:
        got = np.concatenate([p.imu[ax] for p in pieces])
        assert got.tobytes() == tl.imu[ax].tobytes(), ax  # bit for bit, NaN included
    assert b.info.imu_axes == tl.imu_axes


# --------------------------------------------------------------------------- ROBOT.toml
def _doc(**over):
    d = tomllib.loads(S.robot_toml(LATENCY, LEVER))
    for key, table in over.items():
        d.setdefault(key, {}).update(table)
    return d


def test_vehicle_config_from_robot_toml():
    robot = parse_robot(_doc())
    assert robot.vehicle.wheel_latency == LATENCY and robot.vehicle.imu_position == LEVER
    on, why = robot.vehicle_mode(IMU_AXES)
    assert on and "vehicle-level" in why
    assert not robot.vehicle_mode(("accel.x", "accel.z", "gyro.z"))[0]  # no accel y
    c = robot.vehicle_config()
    v = c["vehicle"]
    assert (v["kind"], v["imu"], v["wheel_count"]) == ("skid_steer", "three_axis", 2)
    assert v["sides"][:2] == ["left", "right"]
    assert (v["track_width"], v["effective_track"]) == (1.0, 1.6)
    assert v["wheel_latency"] == LATENCY and v["imu_position"] == list(LEVER)
    # [imu] forward_axis = "y": the sensor's y onto the body's x, R_BS = Rz(-pi/2)
    assert c["attitude"]["mount_yaw"] == pytest.approx(-math.pi / 2)
    assert c["attitude"]["mount_source"] == "stationary"  # a 3 s stationary window
    assert len(c["wheels"]) == 2 and c["wheels"][0]["filter"]["speed_noise"] == 0.05
    for axis, sign, yaw in (("x", 1, 0.0), ("x", -1, math.pi), ("y", -1, math.pi / 2)):
        r = parse_robot(_doc(imu={"forward_axis": axis, "forward_sign": sign}))
        assert r.vehicle_config()["attitude"]["mount_yaw"] == pytest.approx(yaw)
    short = parse_robot(_doc(calibration={"stationary_window": 1.0}))
    assert short.vehicle_config()["attitude"]["mount_source"] == "configured"
    given = parse_robot(
        _doc(estimator={"attitude": {"mount_roll": 0.1, "mount_pitch": 0.0, "mount_yaw": 3.0}})
    )
    assert given.vehicle_config()["attitude"]["mount_yaw"] == 3.0
    passed = parse_robot(_doc(estimator={"vehicle": {"slip_noise": 0.05}, "velocity": {"gate": 6}}))
    c = passed.vehicle_config()
    assert c["vehicle"]["slip_noise"] == 0.05 and c["velocity"] == {"gate": 6}


@pytest.mark.parametrize(
    "over, match",
    [
        ({"vehicle": {"wheel_latency": 3.0}}, r"vehicle\.wheel_latency = 3\.0 is out of range"),
        ({"vehicle": {"imu_position": [0.1, 0.2]}}, r"vehicle\.imu_position = \[0\.1, 0\.2\]"),
        (
            {"estimator": {"vehicle": {"bogus": 1}}},
            r"unknown key 'bogus' in \[estimator\.vehicle\]",
        ),
        ({"estimator": {"attitude": {"gyro_nois": 1}}}, r"'gyro_nois' in \[estimator\.attitude\]"),
        ({"estimator": {"velocity": {"zupt": 1}}}, r"'zupt' in \[estimator\.velocity\]"),
        (
            {"estimator": {"vehicle": {"track_width": 2.0}}},
            r"estimator\.vehicle\.track_width is set by vehicle\.track_width",
        ),
        (
            {"estimator": {"attitude": {"mount_yaw": 1.0}}},
            r"estimator\.attitude\.mount_roll is required with estimator\.attitude\.mount_yaw",
        ),
    ],
)
def test_robot_toml_vehicle_errors_name_the_field(over, match):
    with pytest.raises(RobotConfigError, match=match):
        parse_robot(_doc(**over))


@pytest.mark.parametrize(
    "over, field",
    [
        ({"estimator": {"velocity": {"gate": 0.5}}}, "estimator.velocity.gate"),
        ({"estimator": {"attitude": {"mount_window": 0.0}}}, "estimator.attitude.mount_window"),
        ({"estimator": {"vehicle": {"slip_noise": 2.0}}}, "estimator.vehicle.slip_noise"),
        ({"vehicle": {"effective_track": 50.0}}, "vehicle.effective_track"),
    ],
)
def test_core_range_errors_name_the_robot_toml_field(tmp_path, capsys, over, field):
    """The core refuses them before anything is read; the CLI says which field (exit 2)."""
    from traction.logs.robot import dumps_toml

    p = tmp_path / "ROBOT.toml"
    p.write_text(dumps_toml(_doc(**over)))
    log = tmp_path / "never_read.csv"
    log.write_text("time\n0\n")
    assert main(["analyze", str(log), "--robot", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_forward_axis_z_needs_the_mount(tmp_path):
    run = tmp_path / "run.csv"
    S.make_run(run, duration=12.0)
    robot = parse_robot(_doc(imu={"forward_axis": "z"}))
    with pytest.raises(RobotConfigError, match=r"imu\.forward_axis = 'z'.*mount_roll"):
        analyze(run, robot)


# --------------------------------------------------------------------------- the analysis
_TURN_SLIP = (
    "the bias noise sigma_h^2 |psi_dot| while turning (sigma_h = 0.5 m/s^2, "
    "against false ACCEL_FAULTs in turns) lets the slips of this log, which happen while it "
    "turns at 0.3-0.6 rad/s, pass into b-hat: v-hat follows the slipping wheels (RMS 0.17 "
    "m/s, max 0.40 over 39-42 s; 0.06 over 24-27 s): v-hat RMSE 0.044 m/s (0.009 before), "
    "alpha-hat 0.15 / 0.16 rad/s (0.09 / 0.10); docs/vehicle.md 'What does not hold' 4"
)


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    d = tmp_path_factory.mktemp("vehicle")
    run = d / "run.csv"
    S.make_run(run, latency=LATENCY, imu_position=LEVER)
    robot_path = d / "ROBOT.toml"
    robot_path.write_text(S.robot_toml(LATENCY, LEVER))
    robot = parse_robot(_doc(), source=str(robot_path))
    a = analyze(run, robot, out_dir=d / "out")
    return d, run, robot_path, robot, a


def _scores(a, without_slips=False):
    """v̂ RMSE [m/s] and per side the RMSE of α̂ read at t + L against the closed form,
    while moving (``without_slips``: outside the two slips and 2 s after each)."""
    t = a.timeline.t
    le = a.wheel_latency
    moving = (t > S.STILL + 2) & (t < t[-1] - 1)
    if without_slips:
        moving &= ~(((t > 24.0) & (t < 28.5)) | ((t > 39.0) & (t < 43.5)))
    v = a.vehicle.estimates["velocity"]
    out = {"v": float(np.sqrt(np.mean((v - S.speed(t))[moving] ** 2)))}
    for w in ("left", "right"):
        ah = np.interp(t + le, t, a.wheels[w].estimates["alpha"])
        out[w] = float(np.sqrt(np.mean((ah - S.alpha_true(w, t))[moving] ** 2)))
    return out


@pytest.mark.xfail(strict=True, reason=_TURN_SLIP)
def test_vehicle_mode_through_the_slips_in_turns(synthetic):
    """The bounds of the test below over the whole log, slips included (0.009 m/s and
    0.09 / 0.10 rad/s before the turn's bias noise)."""
    *_, a = synthetic
    sc = _scores(a)
    assert sc["v"] <= 0.03 and sc["left"] <= 0.15 and sc["right"] <= 0.15, sc


@pytest.mark.xfail(strict=True, reason=_TURN_SLIP)
def test_the_slip_both_sides_share_in_a_turn_is_an_event_on_both(synthetic):
    """The 1 rad/s slip of both sides at 40-41.5 s, while the robot turns: one event on
    each side (the left's is lost with the turn's bias noise)."""
    *_, a = synthetic
    for w in ("left", "right"):
        ev = [
            e for e in a.wheels[w].events if e.start - LATENCY <= 42.0 and e.end - LATENCY >= 39.5
        ]
        assert len(ev) == 1, (w, a.wheels[w].events)


def test_vehicle_mode_against_the_closed_form(synthetic):
    """The truth's true α has a 2 rad/s bump on the right (25-26.5 s), a 1 rad/s bump on
    both sides (40-41.5 s) and turns of up to 0.65 rad/s that a 1.6 m effective track on
    a 1 m track turns into α of up to 0.32 rad/s (not traction losses). Measured outside
    the slips: v̂ RMSE 0.0077 m/s, α̂ RMSE 0.086 / 0.085 rad/s (most of it the 4 Hz hold:
    ω̂ between reports); the right's own slip one event, no event in the turns in grip."""
    *_, a = synthetic
    assert a.mode == "vehicle" and a.wheel_latency == LATENCY
    sc = _scores(a, without_slips=True)
    assert sc["v"] <= 0.03, sc
    assert sc["left"] <= 0.15 and sc["right"] <= 0.15, sc
    ev = {w: [(e.start - LATENCY, e.end - LATENCY) for e in a.wheels[w].events] for w in a.wheels}

    def hits(w, t0, t1):
        return [e for e in ev[w] if e[0] <= t1 + 0.5 and e[1] >= t0 - 0.5]

    assert len(hits("right", 25.0, 26.5)) == 1 and not hits("left", 25.0, 26.5)
    # the shared slip at 40-41.5 s: at most one event per side (both: the xfail above)
    assert len(hits("right", 40.0, 41.5)) <= 1 and len(hits("left", 40.0, 41.5)) <= 1
    for w in ev:  # nothing else: the turns in grip raise no event
        assert len(ev[w]) == len(hits(w, 25.0, 26.5)) + len(hits(w, 40.0, 41.5)), ev
    assert a.vehicle.encoder_faults == {"left": [], "right": []}
    # the slip a turn needs: -y psi_dot (b_eff/b - 1)/r, with the gyro's psi_dot at t - L
    t = a.timeline.t
    exp = a.wheels["right"].estimates["expected_slip"]
    want = S.yaw_rate(t - LATENCY) * 0.5 * (1.6 / 1.0 - 1) / 0.3
    np.testing.assert_allclose(exp[t > 8], want[t > 8], atol=0.03)


@pytest.mark.xfail(
    strict=True,
    reason="the detector's derived thresholds (crates/traction-core, 5c4102d) flag neither "
    "slip on 4 Hz wheel speeds: onset rate 3 x the rate noise of the held steps, loss 0.5 x "
    "|omega| = 1.5 rad/s that alpha-hat never reaches once v-hat follows the slipping wheel "
    "(measured: no event, v-hat RMSE 0.054 m/s, alpha-hat 0.19 / 0.17 rad/s, an accelerometer "
    "fault at 26.3 and 40.6 s); with the absolute thresholds 0.009 m/s, 0.09 / 0.10 rad/s",
)
def test_derived_thresholds_on_the_closed_form(synthetic):
    """The same log with the detector's defaults: the test above's bounds."""
    _, run, _, _, _ = synthetic
    doc = _doc()
    doc["estimator"].pop("detector")
    a = analyze(run, parse_robot(doc))
    sc = _scores(a)
    assert sc["v"] <= 0.03 and sc["left"] <= 0.15 and sc["right"] <= 0.15, sc
    assert len(a.wheels["right"].events) >= 2, a.wheels["right"].events


@pytest.mark.parametrize(
    "over",
    [
        {"vehicle": {"imu_position": [0.0, 0.0, 0.0]}},
        {"vehicle": {"wheel_latency": 0.0}},
    ],
    ids=["no lever arm", "no latency"],
)
def test_each_vehicle_key_reaches_the_estimator(synthetic, over):
    """Without the lever arm the body's rocking enters v̂, without the latency the wheels'
    late speeds do; either doubles the α̂ error. Scored outside the two slips, which the
    turn's bias noise lets into v̂ whatever the keys (test below). Measured: v̂ 0.0077 m/s
    with both, 0.063 without the lever arm, 0.018 without the latency."""
    _, run, _, _, a = synthetic
    sc = _scores(analyze(run, parse_robot(_doc(**over))), without_slips=True)
    sc0 = _scores(a, without_slips=True)
    assert sc["v"] > 1.8 * sc0["v"] and sc["left"] > 1.5 * sc0["left"], (sc, sc0)


def test_vehicle_results_do_not_depend_on_chunks_or_streaming(synthetic, tmp_path):
    _, run, _, robot, a = synthetic
    b = analyze(run, robot, chunk_steps=613, read_rows=311, out_dir=tmp_path / "b", plots=False)
    c = analyze(read_log(run, robot), robot, chunk_steps=10**9)
    for other in (b, c):
        assert other.mode == "vehicle"
        for w in a.wheels:
            assert a.wheels[w].events == other.wheels[w].events
            for k, x in a.wheels[w].estimates.items():
                assert x.tobytes() == other.wheels[w].estimates[k].tobytes(), (w, k)
        for k, x in a.vehicle.estimates.items():
            assert x.tobytes() == other.vehicle.estimates[k].tobytes(), k
        assert a.vehicle.to_dict() == other.vehicle.to_dict()
    for name in ("estimates_left.csv", "vehicle.csv", "events.json", "traction.mcap"):
        assert (tmp_path / "b" / name).read_bytes() == a.outputs[_key(name)].read_bytes(), name


def _key(name):
    return {
        "estimates_left.csv": "csv:left",
        "vehicle.csv": "csv:vehicle",
        "events.json": "events",
        "traction.mcap": "mcap",
    }[name]


def test_vehicle_outputs(synthetic):
    import pyarrow.parquet as pq

    d, _, _, _, a = synthetic
    out = d / "out"
    for f in ("vehicle.csv", "vehicle.parquet", "vehicle.png", "wheel_left.png", "report.json"):
        assert (out / f).is_file(), f
    rep = json.loads((out / "report.json").read_text())
    assert rep["estimator"]["mode"] == "vehicle"
    assert rep["estimator"]["wheel_latency_s"] == LATENCY
    assert "t - wheel_latency_s" in rep["estimator"]["wheel_rows_describe"]
    assert rep["vehicle_config"]["vehicle"]["imu_position"] == list(LEVER)
    ev = json.loads((out / "events.json").read_text())
    assert ev["metadata"]["wheel_latency_s"] == LATENCY
    tab = pq.read_table(out / "vehicle.parquet")
    assert tab.schema.metadata[b"wheel_latency_s"] == b"0.1"
    assert tab.column_names == ["time", *a.vehicle.estimates]
    np.testing.assert_array_equal(
        tab.column("velocity").to_numpy(), a.vehicle.estimates["velocity"]
    )
    assert str(tab.schema.field("faults").type) == "uint32"
    left = pq.read_table(out / "estimates_left.parquet")
    assert "expected_slip" in left.column_names and "alpha" in left.column_names
    # the mcap library opens it: the wheels' slip and the vehicle's state, schemas embedded
    with (out / "traction.mcap").open("rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert sorted(s.name for s in summary.schemas.values()) == [
            "traction_msgs/msg/VehicleState",
            "traction_msgs/msg/WheelSlip",
        ]
        got = [m for _s, c, _m, m in reader.iter_decoded_messages(topics=["/traction/vehicle"])]
    v = a.vehicle.estimates
    assert len(got) == len(v["velocity"])
    for k in (0, 1000, len(got) - 1):
        assert got[k].velocity == v["velocity"][k] and got[k].pitch == v["pitch"][k]
        assert got[k].flags == v["flags"][k] and got[k].wheel_updates == v["wheel_updates"][k]


# --------------------------------------------------------------------------- fit track
def test_fit_track_recovers_latency_and_lever_arm(synthetic, capsys):
    """Measured on this log: L = 0.095 s (true 0.1), r = (-0.35 ± 0.08, 0.083 ± 0.007,
    0.334 ± 0.005) m (true (-0.4, 0.1, 0.35)): r_x is seen only through psi_dot², the
    least excited regressor. Tolerances: L within 15 ms; each component within 0.05 m or
    2 standard errors (r_z, the one the rocking excites, within 0.03 m)."""
    d, run, robot_path, _, _ = synthetic
    out = d / "track"
    assert main(["fit", "track", str(run), "--robot", str(robot_path), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "wheel latency L_w" in said and "IMU position r" in said
    j = json.loads((out / "track.json").read_text())
    lat = j["wheel_latency"]
    assert abs(lat["wheel_latency_s"] - LATENCY) <= 0.015, lat
    assert lat["stderr_s"] < 0.02 and lat["correlation"] > 0.95
    lev = j["imu_position"]
    for k in range(3):
        tol = max(0.05, 2 * lev["stderr_m"][k])
        assert abs(lev["imu_position_m"][k] - LEVER[k]) <= tol, (k, lev)
    assert abs(lev["imu_position_m"][2] - LEVER[2]) <= 0.03, lev
    snippet = tomllib.loads((out / "track.toml").read_text())["vehicle"]
    assert snippet["wheel_latency"] == pytest.approx(lat["wheel_latency_s"], abs=1e-3)
    assert snippet["imu_position"] == pytest.approx(lev["imu_position_m"], abs=1e-3)
    assert snippet["effective_track"] == pytest.approx(1.6, rel=0.03)
