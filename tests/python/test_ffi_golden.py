"""The C ABI (crates/traction-ffi, include/traction.h) against the independent NumPy
reference of the pipeline (tests/golden/pipeline_reference.py): tests/c/run.sh builds
the static library, checks that the committed golden vectors are the reference's
current output, compiles the C99 replay and the 100 Hz example with -Werror and runs
them (1e-12 relative)."""

from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VECTORS = ROOT / "tests" / "golden" / "pipeline_vectors.csv"
CC = shutil.which(os.environ.get("CC", "cc"))


@pytest.mark.skipif(CC is None, reason="no C compiler ($CC or cc) on PATH: cannot build tests/c")
@pytest.mark.skipif(shutil.which("cargo") is None, reason="no cargo on PATH: cannot build the lib")
def test_c_abi_replays_the_numpy_reference():
    env = dict(os.environ, PYTHON=sys.executable)
    r = subprocess.run(
        ["bash", str(ROOT / "tests" / "c" / "run.sh")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r"^(\d+) passed, (\d+) failed$", r.stdout, re.M)
    assert m, r.stdout
    assert int(m.group(1)) >= 800 and int(m.group(2)) == 0


def _rows():
    with VECTORS.open() as fh:
        return list(csv.DictReader(fh))


def test_golden_vectors_cover_the_bad_input_paths():
    rows = _rows()
    flags = 0
    for r in rows:
        flags |= int(r["flags"])
    # bad dt, missing position/accel/voltage/reference, calibration, saturation, jump
    for bit in (1, 2, 4, 8, 16, 32, 64, 128):
        assert flags & bit, f"flag {bit} never raised in the golden scenario"
    # A traction loss: the detector leaves grip and the slip grows.
    assert any(int(r["state"]) != 0 for r in rows)
    assert max(float(r["alpha"]) for r in rows) > 2.0


def test_bad_dt_repeats_the_previous_output():
    rows = _rows()
    outputs = ["omega", "alpha", "voltage", "torque", "state"]
    seen = 0
    for prev, r in zip(rows, rows[1:], strict=False):
        if int(r["flags"]) == 1 and r["case"] == prev["case"]:
            seen += 1
            for k in outputs:
                assert float(r[k]) == float(prev[k]) or (r[k] == prev[k] == "nan")
    assert seen >= 4


def test_voltage_within_the_limit_and_finite():
    for r in _rows():
        v = float(r["voltage"])
        assert abs(v) <= 12.0, r
