"""Traction control on a robot it was not tuned on (issue 14): the defaults scaled from
the robot meet the issue's first target on robot 2, ``traction tune`` finds gains within
its bounds and writes them, peak seeking finds the carpet's better operating point.

The numbers come from the lean batch engine (``traction._native.lean_batch``, within a
tested 1e-6 of ``traction.simulate``); each claim is on the mean of 8 seeded runs, the
steady values over the last 2 s (docs/control.md, "Tuning guide" has the tables)."""

from __future__ import annotations

import json

import pytest

from traction import _toml, cli, load_scenario, tune
from traction._api import ScenarioError, shipped_scenario_text

SEEDS = range(8)
DEFAULTS = {"engagement_ratio": 0.1, "eta": 1.0, "smoothing": 0.1, "release": 2.0}


def _doc(name: str, tracker_defaults: bool = False) -> dict:
    d = _toml.loads(shipped_scenario_text(name))
    if tracker_defaults:
        d["controller"] = {}  # every pipeline default: the C ABI's tr_pipeline_config_default
    d.setdefault("controller", {}).pop("slip_velocity", None)
    return d


def _off(doc: dict) -> dict:
    return tune.evaluate(doc, SEEDS, [DEFAULTS], traction="none")[0]


def test_the_documented_defaults_are_the_ones_swept_here():
    d = load_scenario('name = "x"').resolved["controller"]["slip_velocity"]
    assert {k: d[k] for k in DEFAULTS} == DEFAULTS
    assert (d["slip_inertia"], d["decay_rate"], d["epsilon"]) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("tracker_defaults", [True, False], ids=["c-abi-defaults", "preset"])
def test_robot2_defaults_bound_the_slip_pull_harder_and_do_not_chatter(tracker_defaults):
    """Issue 14, first target: robot 2 with the C ABI's defaults (the sliding-mode
    tracker) and with its own output-feedback tracker, the traction controller at its
    defaults: slip over the last 2 s ≤ 0.45 × the tracker alone's, steady pull ≥ its,
    effort Σ|Δu| ≤ 2 × its, every command within the 24 V limit."""
    doc = _doc("robot2/pull", tracker_defaults)
    off = _off(doc)
    on = tune.evaluate(doc, SEEDS, [DEFAULTS])[0]
    assert on["alpha"] <= 0.45 * off["alpha"], (on, off)
    assert on["pull"] >= off["pull"], (on, off)
    assert on["effort"] <= 2.0 * off["effort"], (on, off)
    assert on["max_voltage"] <= 24.0


def test_tune_finds_gains_within_its_bounds_and_writes_them(tmp_path, capsys):
    out = tmp_path / "tune"
    assert cli.main(["tune", "robot2/pull", "--seeds", "4", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "tune.json").read_text())
    best, off = summary["best"], summary["off"]
    assert best is not None and summary["feasible"] > 0
    assert best["alpha"] <= 0.45 * off["alpha"] and best["effort"] <= 2.0 * off["effort"]
    assert best["pull"] >= off["pull"] and best["max_voltage"] <= 24.0
    # the chosen point is the feasible one that pulls hardest
    pulls = [p for p in _rows(out / "tune.csv") if p["feasible"] == "True"]
    assert best["pull"] == pytest.approx(max(float(p["pull"]) for p in pulls))
    # the snippet is a [controller.slip_velocity] table a scenario accepts, and runs
    snippet = (out / "tune.toml").read_text()
    fields = _toml.loads(snippet)["controller"]["slip_velocity"]
    assert set(fields) == set(tune.TUNED)
    sc = load_scenario("robot2/pull").with_overrides(snippet)
    assert sc.resolved["controller"]["slip_velocity"]["eta"] == best["eta"]
    c = (out / "tune_c.txt").read_text()
    for k in tune.TUNED:
        assert f"cfg.slip_velocity.{k} = " in c
    assert (out / "tune.png").stat().st_size > 10_000
    assert "chosen:" in printed and "[controller.slip_velocity]" in printed


def _rows(path):
    import csv

    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_tune_builds_the_pull_test_of_a_robot_without_one(tmp_path):
    """A robot file without [tether] and [reference] gets a tether that reaches the drive
    wheels' weight at 0.2 m and a ramp to half the wheel's free speed."""
    d = _toml.loads(shipped_scenario_text("robot2/pull"))
    for k in ("tether", "reference"):
        d.pop(k)
    d["timing"].pop("duration")
    p = tmp_path / "robot.toml"
    p.write_text(_toml.dumps(d))
    doc, built = tune.robot_rig(p)
    k = 8.0 * 9.80665 * 0.82 / 0.2
    assert doc["tether"]["coefficients"] == pytest.approx([3.0, k, 0.0])
    free = 0.185 * 24.0 / (0.005 + 0.185 * 1.887)
    assert doc["reference"]["target"] == pytest.approx(0.5 * free)
    assert set(built) == {"tether", "reference", "duration"}
    # a surface preset replaces [surface]; a fitted [surface] file overrides its keys
    doc, _ = tune.robot_rig(p, "sand")
    assert doc["surface"] == {"preset": "sand"}
    mf = tmp_path / "magic_formula.toml"
    mf.write_text("[surface]\nb = 10.0\nc = 1.5\nd = 0.6\ne = 0.0\n")
    doc, _ = tune.robot_rig(p, str(mf))
    assert doc["surface"]["b"] == 10.0 and doc["surface"]["relaxation_length"] == 0.015
    bad = tmp_path / "bad.toml"
    bad.write_text("[tether]\nenabled = true\n")
    with pytest.raises(ScenarioError, match="no \\[surface\\] table"):
        tune.robot_rig(p, str(bad))


def test_peak_seeking_finds_the_carpets_operating_point():
    """On carpet (the Table 2 rig, its scales derived) the rubber's sliding friction rises
    with the slip speed: the defaults hold the slip low and pull 20 % less than the
    tracker alone; peak seeking raises the engagement slip and comes within 5 % of the
    best fixed-gain point of the sweep."""
    doc = _doc("table2")
    off, points = tune.sweep(
        doc,
        SEEDS,
        ratios=(0.1, 0.3, 0.5, 1.0),
        etas=(1.0,),
        smoothing=(0.1, 0.4),
        release=(0.0, 2.0),
    )
    best = max(p.pull for p in points)
    fixed = tune.evaluate(doc, SEEDS, [DEFAULTS])[0]
    seek_doc = json.loads(json.dumps(doc))
    seek_doc["controller"]["slip_velocity"] = {"peak_seeking": True}
    seek = tune.evaluate(seek_doc, SEEDS, [DEFAULTS])[0]
    assert fixed["pull"] < 0.9 * best
    assert seek["pull"] >= 0.95 * best, (seek, best)
    assert seek["alpha"] > 2.0 * fixed["alpha"]
    assert seek["alpha"] <= 0.45 * off["alpha"]
