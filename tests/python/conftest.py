"""Shared fixtures: a fake simulated run and the ROBOT.toml of the simulated robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

SIM_ROBOT_TOML = """
[robot]
name = "sim"
wheel_radius = 0.05
counts_per_rev = 2048

[[wheels]]
name = "right"

[[wheels]]
name = "left"
sign = -1

[imu]
topic = "/imu/data"

[motor]
input = "voltage"
inertia = 0.01
damping = 0.002
torque_constant = 0.02
resistance = 1.5
gear_ratio = 30.0
"""


def write_sim_log(tmp_path, sc, seed: int, kind: str = "csv", **accel):
    """Simulate scenario `sc` with `seed` and write the run as `traction sim --log
    csv|rosbag` does; `accel` overrides fields of the robot's [estimator.accel].
    Returns (path of the log, RobotConfig)."""
    import dataclasses

    import traction
    from traction.logs import writers

    run = traction.simulate(sc, seed)
    robot = writers.sim_robot_config(sc.resolved)
    if kind == "csv":
        path = writers.write_sim_log_csv(tmp_path / "log.csv", run, robot)
    else:
        path = writers.write_sim_log_bag(tmp_path / "bag", run, robot)
    if accel:
        est = dict(robot.estimator)
        est["accel"] = {**est.get("accel", {}), **accel}
        robot = dataclasses.replace(robot, estimator=est)
    return path, robot


@pytest.fixture
def sim_robot():
    """RobotConfig of a two-wheel simulated robot (left wheel mirrored: sign -1)."""
    from traction.logs import parse_robot

    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    return parse_robot(tomllib.loads(SIM_ROBOT_TOML), source="sim")


def make_run(n: int = 400, rate: float = 100.0, seed: int = 0) -> dict[str, np.ndarray]:
    """A simulated run as the simulator hands it to the log writers (see writers.py)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    run = {"time": t, "accel.x": 0.3 * np.sin(2 * t) + 0.01 * rng.standard_normal(n)}
    cpr = 2048
    for k, w in enumerate(("right", "left")):
        omega = 3.0 + np.sin(1.5 * t + k)  # rad/s
        theta = np.cumsum(omega) / rate
        counts = np.floor(theta / (2 * math.pi) * cpr).astype(np.int64)
        run[f"{w}.counts"] = counts
        run[f"{w}.position"] = counts * 2 * math.pi / cpr
        run[f"{w}.voltage"] = 6.0 + np.sin(t + k)
        run[f"truth.{w}.omega"] = omega
    run["est.alpha"] = np.zeros(n)
    return run


@pytest.fixture
def sim_run():
    """A fake simulated run, 4 s at 100 Hz."""
    return make_run()
