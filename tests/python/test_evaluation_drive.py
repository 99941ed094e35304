"""The evaluation on the real DRIVE Warthog logs (../shared/data/drive/, skipped with a
message when absent): the files read as they are, the truth's latency in the documented
0.2-0.45 s, the kinematic baseline's scores in a stated band, the vehicle estimator's
scores as examples/drive/README.md reports them, b_eff, the wheel latency and the IMU
position from `fit track`."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / "shared" / "data" / "drive"
RUNS = sorted(DATA.glob("warthog_*.csv")) if DATA.is_dir() else []

pytestmark = pytest.mark.skipif(
    not RUNS, reason=f"DRIVE logs not found in {DATA} (see examples/drive/README.md)"
)


@pytest.fixture(scope="module")
def robot():
    from traction.logs import load_robot

    return load_robot(REPO / "examples" / "drive" / "ROBOT.toml")


@pytest.fixture(scope="module", params=RUNS, ids=[p.stem for p in RUNS])
def evaluated(request, robot):
    from traction.analysis import analyze
    from traction.evaluation import evaluate

    a = analyze(request.param, robot)
    return a, evaluate(a)


def test_read_as_they_are(evaluated):
    a, _ = evaluated
    rep = a.report.streams
    n = rep["imu.gyro.z"].read
    assert a.time_origin_ns > 2**53  # integer ns, read exactly
    for name, r in rep.items():
        assert r.read == n == r.used + r.n_rejected, name
    for w in ("left", "right"):  # the 4 Hz drive reports held for ~5 rows
        r = rep[f"{w}.velocity"]
        assert set(r.rejected) == {"repeated value (sample-and-hold)"}
        assert 3.5 < 1 / r.period < 4.5
    assert rep["imu.gyro.z"].rejected == {}


def test_truth_latency_and_validity(evaluated):
    _, ev = evaluated
    lat = ev.truth.latency
    assert 0.2 <= lat.latency <= 0.45  # SOURCE.md: 0.2-0.45 s
    assert lat.sharpness > 0.1 and not any("end of the searched" in w for w in lat.warnings)
    assert abs(lat.halves[0] - lat.halves[1]) < 0.06
    assert 0.75 < ev.truth.valid_fraction <= 1.0
    # no 3-9 m/s spikes: the Warthog's top speed is ~2 m/s
    import numpy as np

    assert np.nanmax(np.abs(ev.truth.v[ev.truth.valid])) < 2.5


def test_kinematic_baseline_in_band(evaluated):
    """Measured 0.66-0.89 / 0.215-0.272 rad/s (examples/drive/README.md); the band is
    where a change of the truth pipeline must stop and be explained."""
    _, ev = evaluated
    for w in ("left", "right"):
        k = ev.metrics["baselines"]["kinematic"]["wheels"][w]["alpha"]
        assert 0.60 <= k["corr"] <= 0.95, (w, k)
        assert 0.15 <= k["rmse"] <= 0.30, (w, k)
        assert 0.25 <= k["truth_std"] <= 0.55


#: examples/drive/README.md: the vehicle estimator (examples/drive/ROBOT.toml), alpha per
#: side where the truth is valid and the robot moves: corr L, corr R, RMSE L, RMSE R
#: [rad/s]; v-hat RMSE [m/s] where valid.
VEHICLE = {
    "warthog_asphalt_2024_9_25_12h8s57": (0.86, 0.73, 0.265, 0.263, 0.052),
    "warthog_grass_2024_7_29_14h46s15": (0.70, 0.66, 0.227, 0.247, 0.053),
    "warthog_grass_2024_8_8_16h11s19": (0.62, 0.69, 0.282, 0.262, 0.059),
}


def test_vehicle_estimator_scores_as_reported(evaluated):
    """The numbers of the README within a margin (corr ±0.03, RMSE ±0.02 rad/s, v̂ ±0.01
    m/s): a change of the estimator or the evaluation that moves them has to be said."""
    a, ev = evaluated
    assert a.mode == "vehicle" and a.wheel_latency == pytest.approx(0.078)
    want = VEHICLE[Path(a.sources[0]).stem]
    m = ev.metrics["estimator"]
    got = [m["wheels"][w]["alpha"]["corr"] for w in ("left", "right")]
    got += [m["wheels"][w]["alpha"]["rmse"] for w in ("left", "right")]
    for g, w, tol in zip(got, want[:4], (0.03, 0.03, 0.02, 0.02), strict=True):
        assert abs(g - w) <= tol, (got, want)
    assert abs(m["velocity"]["rmse"] - want[4]) <= 0.01, m["velocity"]


def test_fit_track_drive(robot):
    from traction.evaluation import fit_track_log

    f = fit_track_log(RUNS[0], robot)
    # SOURCE.md: 1.3-1.7 x the geometric 1.08 m; measured 1.80-1.94 m on the three runs
    assert 1.6 < f.effective_track < 2.1
    assert f.ci95[0] < f.effective_track < f.ci95[1] and f.stderr < 0.05
    # measured 0.076-0.081 s on the three runs (README.md)
    assert f.latency is not None and 0.06 <= f.latency.latency <= 0.10
    # measured (-0.47..-0.59, 0.02..0.27, 0.36..0.43) m: ~0.4 m above the axles, behind
    x, y, z = f.lever.position
    assert -0.8 <= x <= -0.2 and abs(y) <= 0.3 and 0.3 <= z <= 0.5, f.lever
