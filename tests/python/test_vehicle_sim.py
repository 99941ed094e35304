"""The planar vehicle simulator and the 3-axis IMU (traction.vehicle), checked
against independent references: scipy's rotations for the IMU on a slope, the
statics of a three-point vehicle solved with NumPy for the normal loads, and the
kinematics of a turn."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import traction
from traction import _native, vehicle

G = 9.80665
QUIET_IMU = """
[sensors.imu]
accel_bias = 0.0
gyro_bias = 0.0
accel_noise_density = 0.0
gyro_noise_density = 0.0
accel_resolution = 0.0
gyro_resolution = 0.0
vibration = 0.0
mounting = [{roll}, {pitch}, {yaw}]
"""


def test_rig_path_unchanged_and_sand_records_its_imu():
    carpet = traction.load_scenario("carpet")
    a = traction.simulate(carpet, 1)
    b = _native.simulate(carpet.text, 1)
    assert a.keys() == b.keys()
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in b)
    # sand.toml records the IMU beside the thesis's single-axis estimator: every
    # column of the run without it is bit-identical, the IMU's are added
    sand = traction.load_scenario("sand")
    assert vehicle.uses_vehicle_path(sand.resolved)
    a = traction.simulate(sand, 1)
    b = traction.simulate(sand.with_overrides("[sensors.imu]\nenabled = false"), 1)
    assert set(b) < set(a) and {k for k in a if k not in b} == {
        f"{p}imu.{s}.{c}" for p in ("", "truth.") for s in ("accel", "gyro") for c in "xyz"
    }
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in b)
    # at rest before the ramp the IMU reads +g on z; dug in, its x axis g·sin(pitch) < 0
    t = a["time"]
    assert abs(np.mean(a["imu.accel.z"][t < 0.5]) - G) < 0.25
    pitch = a["truth.pitch"][-1]
    assert pitch < -0.02
    assert a["truth.imu.accel.x"][-1] == pytest.approx(G * np.sin(pitch), abs=0.02)


@pytest.mark.parametrize(
    ("angle", "direction", "mount"),
    [(0.12, 0.7, (0.1, -0.2, 0.5)), (0.2, -2.0, (0.0, 0.3, -1.0))],
)
def test_imu_at_rest_on_a_slope_matches_scipy(angle, direction, mount):
    text = f"""
[tether]
enabled = false
[timing]
duration = 1.0
[vehicle]
kind = "differential"
[vehicle.slope]
angle = {angle}
direction = {direction}
[vehicle.reference]
mode = "wheels"
time = [0.0]
right = [0.0]
left = [0.0]
""" + QUIET_IMU.format(roll=mount[0], pitch=mount[1], yaw=mount[2])
    r = traction.simulate(text, 0)
    k = -1
    # the ground plane: the uphill direction u rotated up by θ about u × z
    u = np.array([np.cos(direction), np.sin(direction), 0.0])
    ground = Rotation.from_rotvec(angle * np.cross(u, [0.0, 0.0, 1.0]))
    body = ground * Rotation.from_euler("z", r["truth.yaw"][k])
    sensor = body * Rotation.from_euler("ZYX", [mount[2], mount[1], mount[0]])
    want = sensor.inv().apply([0.0, 0.0, G])
    got = np.array([r[f"imu.accel.{c}"][k] for c in "xyz"])
    np.testing.assert_allclose(got, want, atol=2e-4)
    yaw, pitch, roll = body.as_euler("ZYX")
    assert r["truth.pitch"][k] == pytest.approx(-pitch, abs=1e-9)  # nose up positive
    assert r["truth.roll"][k] == pytest.approx(roll, abs=1e-9)
    assert np.all(np.abs([r[f"imu.gyro.{c}"][k] for c in "xyz"]) < 1e-3)


def test_normal_loads_are_the_statics_of_three_contacts():
    sc = traction.load_scenario("vehicle/slope_across")
    r = traction.simulate(sc, 0)
    res = sc.resolved
    m, b, wb, h = res["robot"]["mass"], 0.2, 0.15, res["vehicle"]["cg_height"]
    f = res["robot"]["drive_load_fraction"]
    mn = res["mismatch"]["normal_load"]
    cg = np.array([-(1 - f) * wb, b * f * mn / (2 * (2 + mn))])
    pts = np.array([[0.0, -b / 2], [0.0, b / 2], [-wb, 0.0]]) - cg
    t = r["time"]
    for k in np.flatnonzero((t > 3.0) & (t < 7.0))[::50]:
        th, psi = r["truth.slope"][k], r["truth.yaw"][k]
        d = res["vehicle"]["slope"]["direction"]
        gx, gy, gz = (
            -G * np.sin(th) * np.cos(d - psi),
            -G * np.sin(th) * np.sin(d - psi),
            -G * np.cos(th),
        )
        ax, ay = r["truth.accel_x"][k], r["truth.accel_y"][k]
        # Σ N = m g cos θ; moments about the CG's y and x axes of the ground forces
        a = np.vstack([np.ones(3), pts[:, 0], pts[:, 1]])
        rhs = [-m * gz, h * m * (gx - ax), h * m * (gy - ay)]
        want = np.linalg.solve(a, rhs)
        got = [r["truth.right.normal"][k], r["truth.left.normal"][k], r["truth.caster_normal"][k]]
        np.testing.assert_allclose(got, want, rtol=2e-3)
    # across the slope the downhill (right) wheel carries more
    assert np.mean(r["truth.right.normal"][t > 3]) > np.mean(r["truth.left.normal"][t > 3]) + 1.0


def _steady(r, t0, t1):
    t = r["time"]
    return (t > t0) & (t < t1)


def test_differential_turns_kinematically_skid_steer_does_not():
    turn = traction.load_scenario("vehicle/turn_carpet")
    r = traction.simulate(turn, 2)
    m = _steady(r, 5.0, 7.0)
    rad, b = turn.resolved["robot"]["wheel_radius"], turn.resolved["vehicle"]["track"]
    yaw = r["truth.yaw_rate"][m]
    kin = rad * (r["truth.right.omega"][m] - r["truth.left.omega"][m]) / b
    assert np.mean(kin / yaw) == pytest.approx(1.0, abs=0.03)
    # the gyroscope reads ψ̇ (within its bias bound and noise), the y axis ψ̇·v
    assert np.mean(r["imu.gyro.z"][m] - yaw) == pytest.approx(0.0, abs=0.012)
    ay = r["truth.imu.accel.y"][m]
    np.testing.assert_allclose(ay, yaw * r["truth.v_x"][m], atol=0.02)
    assert r["truth.right.past_peak"].max() == 0 and r["truth.left.past_peak"].max() == 0
    spin = traction.load_scenario("vehicle/spin_skid_steer")
    s = traction.simulate(spin, 2)
    m = _steady(s, 4.0, 6.0)
    ratio = rad * (s["truth.right.omega"][m] - s["truth.left.omega"][m]) / s["truth.yaw_rate"][m]
    assert np.mean(ratio) / spin.resolved["vehicle"]["track"] > 1.3
    assert np.max(np.hypot(s["truth.v_x"][m], s["truth.v_y"][m])) < 0.01


def test_vehicle_runs_are_seeded():
    a = traction.simulate("vehicle/stick_slip", 4)
    b = vehicle.simulate_vehicle("vehicle/stick_slip", 4)
    c = traction.simulate("vehicle/stick_slip", 5)
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
    assert not np.array_equal(a["imu.accel.x"], c["imu.accel.x"])
    losses = [vehicle.loss_intervals(a, w) for w in ("right", "left")]
    assert [len(v) for v in losses] == [4, 4]


def test_bad_vehicle_input_names_the_field(tmp_path):
    with pytest.raises(traction.ScenarioError, match="trakc"):
        traction.load_scenario(
            "[tether]\nenabled = false\n[vehicle]\nkind = 'differential'\ntrakc = 0.2\n"
        )
    with pytest.raises(traction.ScenarioError, match="tether.enabled"):
        traction.load_scenario("[vehicle]\nkind = 'skid_steer'\n")
    from traction.cli import main

    assert main(["sim", "vehicle/turn_carpet", "--out", str(tmp_path), "--log", "csv"]) == 2
    assert main(["sim", "vehicle/turn_carpet", "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["kind"] == "differential" and s["wheels"]["right"]["losses"] == []


# --- the vehicle-level estimator in the closed loop (issue 13 targets) ---------------

LOSING = 1  # detector state "losing traction": the entry into it is a traction-loss event


def _events(run, variant="augmented"):
    """Traction-loss events per motor: entries into the detector's "losing" state."""
    out = {}
    for m in ("right", "left"):
        st = run[f"est.{variant}.{m}.state"]
        out[m] = int(np.sum((st[1:] == LOSING) & (st[:-1] != LOSING)))
    return out


@pytest.mark.parametrize("name", ["vehicle/turn_carpet", "robot2/turn"])
def test_turn_in_grip_raises_no_event_and_alpha_is_small(name):
    """A turn in grip: no traction-loss event, α̂ RMSE ≤ 0.3 rad/s (against the truth
    and as |α̂|, the truth being ≈ 0.02 rad/s) while moving, seeds 0-4; the gyro's yaw
    rate in use, v̂ within 1 cm/s. Measured: 0.06-0.12 rad/s."""
    sc = traction.load_scenario(name)
    for seed in range(5):
        r = traction.simulate(sc, seed)
        moving = np.abs(r["truth.v_x"]) > 0.02
        assert _events(r) == {"right": 0, "left": 0}, (name, seed)
        for m in ("right", "left"):
            a = r[f"est.augmented.{m}.alpha"][moving]
            assert np.sqrt(np.mean((a - r[f"truth.{m}.alpha"][moving]) ** 2)) <= 0.3
            assert np.sqrt(np.mean(a**2)) <= 0.3
        assert np.sqrt(np.mean((r["est.vehicle.velocity"] - r["truth.v_x"]) ** 2)) < 0.01
        err = r["est.vehicle.yaw_rate"] - r["truth.yaw_rate"]
        assert np.sqrt(np.mean(err**2)) < 0.01
        assert np.all(r["est.vehicle.faults"] == 0)
        # no false ACCEL_FAULT: the bias the attitude took as tilt turns with the body
        # (the bias noise σ_h²|ψ̇| while turning; before it: 2-3 of 6 seeds)
        assert not np.any(r["est.vehicle.flags"].astype(np.int64) & vehicle.ACCEL_FAULT), seed


def test_skid_steer_spin_expected_skid_is_not_an_event():
    """The spin in place: each side's α̂ is its skid (truth ±1.4 rad/s) within 0.3 rad/s
    RMSE over the spin, the expected slip from the effective track matches it within
    0.15 rad/s, and no traction-loss event is raised (seeds 0-4)."""
    sc = traction.load_scenario("vehicle/spin_skid_steer")
    for seed in range(5):
        r = traction.simulate(sc, seed)
        t = r["time"]
        spin = (t > 2.5) & (t < 6.0)
        assert _events(r) == {"right": 0, "left": 0}, seed
        for m, sign in (("right", 1.0), ("left", -1.0)):
            a, at = r[f"est.augmented.{m}.alpha"], r[f"truth.{m}.alpha"]
            assert sign * np.mean(at[spin]) > 1.2  # the skid is real slip
            assert np.sqrt(np.mean((a - at)[spin] ** 2)) <= 0.3, (seed, m)
            ex = r[f"est.vehicle.{m}.expected_slip"][spin]
            assert np.mean(ex) == pytest.approx(np.mean(at[spin]), abs=0.15)
        assert np.max(np.abs(r["est.vehicle.velocity"])) < 0.05
        assert not np.any(r["est.vehicle.flags"].astype(np.int64) & vehicle.ACCEL_FAULT), seed


def test_sand_imu_is_sand_with_the_vehicle_estimator():
    sand = traction.load_scenario("sand").resolved
    imu = traction.load_scenario("vehicle/sand_imu").resolved
    assert imu["estimator"].pop("vehicle") == {"imu": "three_axis"}
    for k in ("name", "description"):
        sand.pop(k), imu.pop(k)
    assert imu == sand


def _sand_rmse_after_digging(name: str, seeds) -> float:
    """α̂ RMSE after digging in: t > 3 s, both wheels (as the demo's sand table,
    traction.thesis.estimation), the mean over `seeds`."""
    out = []
    for seed in seeds:
        r = traction.simulate(name, seed)
        late = r["time"] > 3.0
        for m in ("right", "left"):
            e = r[f"est.augmented.{m}.alpha"] - r[f"truth.{m}.alpha"]
            out.append(np.sqrt(np.mean(e[late] ** 2)))
    return float(np.mean(out))


def test_sand_single_axis_alpha_after_digging_is_the_thesis_failure():
    # The README's 7.2 rad/s (seeds 0-10; here 0-2): the tilt's g·sin θ in the one axis.
    assert 6.5 < _sand_rmse_after_digging("sand", range(3)) < 8.0


def test_sand_three_axis_shared_slip_is_not_an_accelerometer_fault():
    """Both wheels break free together (≈ 1.9 s): the velocity filter's alarm on the
    grip wheels' rejected speeds is a shared slip, not an ACCEL_FAULT (none in seeds
    0-2; before: 17 % of the run), and v̂ stays the IMU's instead of being pulled to
    the spinning wheels: α̂ RMSE after digging ≤ 1 rad/s (measured 0.37-0.48; 4.95
    before, the single-axis path 7.2)."""
    for seed in range(3):
        r = traction.simulate("vehicle/sand_imu", seed)
        assert not np.any(r["est.vehicle.flags"].astype(np.int64) & vehicle.ACCEL_FAULT), seed
    assert _sand_rmse_after_digging("vehicle/sand_imu", range(3)) <= 1.0


@pytest.mark.xfail(
    strict=True,
    reason="the IMU alone carries v̂ while both wheels spin (3 s here): its tilt error "
    "and vibration integrate to 0.01-0.03 m/s (0.2-0.6 rad/s of α at r = 0.05 m); "
    "measured 0.41 rad/s (seeds 0-2), docs/vehicle.md 'What does not hold'",
)
def test_sand_three_axis_alpha_after_digging_meets_the_target():
    assert _sand_rmse_after_digging("vehicle/sand_imu", range(3)) <= 0.3


@pytest.mark.parametrize("name", ["vehicle/slope_up", "vehicle/slope_across"])
def test_slope_in_grip_gravity_removed(name):
    """On a slope in grip the 3-axis estimator removes gravity: α̂ RMSE ≤ 0.3 rad/s and
    no traction-loss event (the single-axis path on the IMU's x axis: 80 and 6 rad/s).
    Measured 0.18 and 0.06 rad/s."""
    sc = traction.load_scenario(name)
    single = sc.with_overrides('[estimator.vehicle]\nimu = "forward_axis"')
    for seed in range(2):
        r = traction.simulate(sc, seed)
        moving = np.abs(r["truth.v_x"]) > 0.02
        assert _events(r) == {"right": 0, "left": 0}
        for m in ("right", "left"):
            e = (r[f"est.augmented.{m}.alpha"] - r[f"truth.{m}.alpha"])[moving]
            assert np.sqrt(np.mean(e**2)) <= 0.3
    r = traction.simulate(single, 0)
    e = r["est.augmented.right.alpha"] - r["truth.right.alpha"]
    assert np.sqrt(np.mean(e[np.abs(r["truth.v_x"]) > 0.02] ** 2)) > 3.0


def test_imu_lever_arm_is_the_rigid_body_s():
    """The IMU away from the reference point feels ω̇ × p + ω × (ω × p) of the body's
    whole rotation (yaw, and the pitch of the ramp's transitions): the difference of
    two quiet IMUs (at p and at the reference point) against the closed form on the
    recorded rate (the estimator reads only ω̂, so the plant is the same run)."""
    base = traction.load_scenario("vehicle/slope_up")
    p = np.array([-0.05, 0.04, 0.12])
    quiet = QUIET_IMU.format(roll=0.0, pitch=0.0, yaw=0.0)
    runs = [
        traction.simulate(base.with_overrides(quiet + f"position = [{x}, {y}, {z}]\n"), 0)
        for x, y, z in (p, (0.0, 0.0, 0.0))
    ]
    a, b = runs
    assert np.array_equal(a["truth.pitch"], b["truth.pitch"])
    f = np.column_stack([a[f"truth.imu.accel.{c}"] - b[f"truth.imu.accel.{c}"] for c in "xyz"])
    w = np.column_stack([a[f"truth.imu.gyro.{c}"] for c in "xyz"])
    dt = a["time"][1] - a["time"][0]
    # A sample is the mean over its interval: compare the velocity the lever arm
    # gives the sensor, Σ f·T = ω × p + Σ ω × (ω × p)·T, where the rate is steady
    # (at a step of the rate the mean of ω differs from its value at the end).
    got = np.cumsum(f, axis=0) * dt
    want = np.cross(w, p) + np.cumsum(np.cross(w, np.cross(w, p)), axis=0) * dt
    steady = np.zeros(len(w), bool)
    steady[1:] = np.max(np.abs(np.diff(w, axis=0)), axis=1) < 1e-3
    pitching = steady & (np.abs(w[:, 1]) > 0.05)
    assert pitching.sum() >= 10 and np.max(np.abs(want[pitching, 0])) > 0.01
    np.testing.assert_allclose(got[steady], want[steady], atol=1e-4)
