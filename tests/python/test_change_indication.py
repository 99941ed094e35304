"""Closed-loop change indication: a short carpet run's key signals must equal the
committed file tests/golden/carpet_short.csv. A failure means the numbers of the
closed loop changed; if that is intended, run `make regen-golden` and commit the
diff with the reason (the file is change indication, not a correctness oracle)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _regen_module():
    spec = importlib.util.spec_from_file_location(
        "regen", ROOT / "scripts" / "regen_change_indication.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_short_carpet_run_is_unchanged():
    regen = _regen_module()
    header = regen.PATH.read_text().splitlines()[0].split(",")
    assert header == regen.COLUMNS
    golden = np.loadtxt(regen.PATH, delimiter=",", skiprows=1)
    run = regen.run()
    assert golden.shape[0] == run["time"].shape[0]
    for i, col in enumerate(regen.COLUMNS):
        want = golden[:, i]
        got = run[col]
        bad = ~np.isclose(got, want, rtol=1e-9, atol=1e-12)
        assert not bad.any(), (
            f"{col} changed first at t = {run['time'][np.argmax(bad)]:.2f} s "
            f"({got[np.argmax(bad)]!r} vs {want[np.argmax(bad)]!r}); "
            "if deliberate: make regen-golden"
        )
