"""The real BorealTC Husky logs load through examples/borealtc/ROBOT.toml."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from traction.logs import build_timeline, load_robot, read_csv

REPO = Path(__file__).resolve().parents[2]
DATA = (REPO / ".." / "shared" / "data" / "borealtc").resolve()
# run: (pro rows, imu rows, wheel samples after the IMU's last stamp)
RUNS = {"ASPHALT_04": (323, 5062, 0), "ICE_02": (366, 5571, 3), "SNOW_00": (152, 2326, 0)}

pytestmark = pytest.mark.skipif(
    not DATA.is_dir(), reason=f"BorealTC data not found at {DATA} (../shared/data/borealtc)"
)


@pytest.mark.parametrize("run", sorted(RUNS))
def test_borealtc_run_loads(run):
    terrain, number = run.split("_")
    robot = load_robot(REPO / "examples" / "borealtc" / "ROBOT.toml")
    files = [DATA / f"{terrain}_pro_{number}.csv", DATA / f"{terrain}_imu_{number}.csv"]
    n_pro, n_imu, after = RUNS[run]
    log = read_csv(files, robot)

    rep = log.report.streams
    assert set(rep) == {
        "left.velocity",
        "left.input",
        "right.velocity",
        "right.input",
        *(f"imu.{k}.{a}" for k in ("accel", "gyro") for a in "xyz"),
    }
    for name, r in rep.items():
        n = n_imu if name.startswith("imu.") else n_pro
        assert (r.read, r.used, r.rejected, r.corrected, r.gaps) == (n, n, {}, {}, []), name
    assert rep["left.velocity"].period == pytest.approx(1 / 6.5, rel=1e-9)
    assert rep["imu.accel.x"].period == pytest.approx(0.01, rel=1e-9)
    assert log.report.notes == []  # |a| ~ g with gravity included; x carries no gravity

    # m/s at the rim -> rad/s; currents are magnitudes (never negative)
    v = log.wheels["left"].velocity.values
    assert np.abs(v).max() < 0.6 / 0.165
    assert (log.wheels["right"].input.values >= 0).all()
    assert np.median(log.imu["accel.z"].values) == pytest.approx(9.81, abs=0.5)

    tl = build_timeline(log, robot)
    assert tl.reference == "stamps of imu.accel_forward"
    assert tl.t.shape == (n_imu,) and tl.accel_forward.shape == (n_imu,)
    for w in ("left", "right"):
        tw = tl.wheels[w]
        assert tw.omega_meas.shape == tw.u.shape == (n_imu,)
        assert tw.placed == n_pro - after
        assert int(np.isfinite(tw.omega_meas).sum()) == n_pro - after
        assert tw.not_placed == ({"outside the timeline": after} if after else {})
        # current held between its 6.5 Hz samples: known almost everywhere
        assert np.isfinite(tw.u).mean() > 0.97
    assert np.isfinite(tl.accel_forward).all()
    assert tl.warnings == []  # stationary_window = 0: no calibration window to check
