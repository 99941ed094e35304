"""Regenerate the closed-loop change-indication file tests/golden/carpet_short.csv.

This is *change indication*, not a correctness oracle (PX4-ECL's replay CSVs):
the test `tests/python/test_change_indication.py` fails on any numerical change of
the closed loop, so that every change is deliberate. When a change is intended,
run `make regen-golden` (this script) and commit the diff with the reason.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import traction

COLUMNS = [
    "time",
    "right.counts",
    "left.counts",
    "accel.x",
    "right.voltage",
    "left.voltage",
    "truth.x",
    "truth.tether_force",
    "truth.right.omega",
    "truth.right.alpha",
    "est.augmented.right.omega",
    "est.augmented.right.alpha",
    "est.augmented.right.alpha_dot",
    "est.augmented.right.state",
    "est.modified.right.alpha",
    "est.modified.right.state",
]
SCENARIO_OVERRIDE = "[timing]\nduration = 3.5\n"
SEED = 7
PATH = Path(__file__).resolve().parents[1] / "tests" / "golden" / "carpet_short.csv"


def run() -> dict[str, np.ndarray]:
    """The short carpet run the file records."""
    sc = traction.load_scenario("carpet").with_overrides(SCENARIO_OVERRIDE)
    return traction.simulate(sc, SEED)


def main() -> None:
    r = run()
    data = np.column_stack([r[c] for c in COLUMNS])
    np.savetxt(PATH, data, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.17g")
    print(f"wrote {PATH} ({data.shape[0]} rows)")


if __name__ == "__main__":
    main()
