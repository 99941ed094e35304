"""The streamed analysis: chunk sizes change nothing, memory does not grow with the
log, and the bounded reorder window sorts late samples in or rejects them (counted)."""

from __future__ import annotations

import dataclasses
import gc
import json
import math
import tracemalloc

import numpy as np
import pytest
from conftest import SIM_ROBOT_TOML, make_run, write_sim_log

import traction
from traction.analysis import analyze
from traction.logs import (
    LogError,
    LogReader,
    RobotConfigError,
    TimelineBuilder,
    build_timeline,
    parse_robot,
    read_csv,
    read_log,
    writers,
)
from traction.logs.streams import OUT_OF_ORDER, OUT_OF_WINDOW

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib


def _sim(tmp_path, kind, **accel):
    """A 15 s simulated run (1501 steps: past the period prefix, a bag past the bag
    prefix) written as `traction sim --log csv|rosbag` writes it, with a spin-up."""
    sc = traction.load_scenario("carpet").with_overrides("[timing]\nduration = 15.0\n")
    return write_sim_log(tmp_path, sc, 0, kind, **accel)


def _same_analysis(a, b):
    assert a.report.to_dict() == b.report.to_dict()
    assert dataclasses.asdict(a.timeline_info) == dataclasses.asdict(b.timeline_info)
    assert a.nominal_dt == b.nominal_dt and a.time_origin_ns == b.time_origin_ns
    for w in a.wheels:
        x, y = a.wheels[w], b.wheels[w]
        assert x.events == y.events
        assert x.max_abs_alpha == y.max_abs_alpha and x.flag_counts() == y.flag_counts()
        assert x.initial_velocity == y.initial_velocity
        assert x.steps == y.steps
        for k in ("speed", "slip", "state", "meas"):
            for p, q in zip(x.plot[k], y.plot[k], strict=True):
                np.testing.assert_array_equal(p, q)
        assert x.plot["pure_slip"] == y.plot["pure_slip"]


@pytest.mark.parametrize("kind", ["csv", "rosbag"])
@pytest.mark.parametrize("accel", [{}, {"initial_velocity": "wheels", "aiding_time_constant": 1.5}])
def test_chunked_equals_one_pass(tmp_path, kind, accel):
    path, robot = _sim(tmp_path, kind, **accel)
    tiny = analyze(
        path, robot, chunk_steps=37, read_rows=37, out_dir=tmp_path / "tiny", plots=False
    )
    huge = analyze(
        path, robot, chunk_steps=10**9, read_rows=10**9, out_dir=tmp_path / "huge", plots=False
    )
    # the one-pass path: whole-log streams, build_timeline, then the estimator
    log = read_log(path, robot)
    one = analyze(log, robot, out_dir=tmp_path / "one", plots=False)
    n = tiny.timeline_info.steps
    assert n == len(one.timeline.t) > 1000  # past PERIOD_INTERVALS: the prefixes are used
    assert sum(len(w.events) for w in one.wheels.values()) >= 1
    if kind == "rosbag":
        assert sum(r.read for r in log.report.streams.values()) > 4096  # past PREFIX_MESSAGES
    _same_analysis(tiny, huge)
    _same_analysis(tiny, one)
    for k, p in one.outputs.items():
        if k.startswith("parquet:") or k == "report":
            continue
        for other in (tiny, huge):  # CSV, events.json, MCAP: byte for byte
            assert other.outputs[k].read_bytes() == p.read_bytes(), k
    r1, r2 = (json.loads(a.outputs["report"].read_text()) for a in (tiny, one))
    assert r1.pop("chunk_steps") != r2.pop("chunk_steps")
    r1.pop("sources"), r2.pop("sources")
    assert r1 == r2
    # the streamed timeline is build_timeline of the whole log, to the bit, and the
    # estimates are one native call over it (to 1e-12)
    tl = one.timeline
    pieces = list(TimelineBuilder(LogReader(path, robot, rows=37), robot))
    np.testing.assert_array_equal(np.concatenate([p.t for p in pieces]), tl.t)
    af = np.concatenate([p.accel_forward for p in pieces])
    np.testing.assert_array_equal(af, tl.accel_forward)
    est = np.genfromtxt(tiny.outputs["csv:right"], delimiter=",", names=True)
    tw = tl.wheels["right"]
    for col in (0, 1):
        got = np.concatenate([p.wheels["right"][col] for p in pieces])
        np.testing.assert_array_equal(got, tw.omega_meas if col == 0 else tw.u)
    whole = traction.estimate(one.wheel_configs["right"], tl.t, tw.omega_meas, tw.u, af)
    for c_mine, c_one in (("alpha", "alpha"), ("v_over_r", "ground_speed"), ("state", "state")):
        np.testing.assert_allclose(est[c_mine], whole[c_one], rtol=0, atol=1e-9)  # %.17g text
        np.testing.assert_allclose(
            one.wheels["right"].estimates[c_mine], whole[c_one], rtol=0, atol=1e-12
        )


def test_chunked_equals_one_pass_uniform_rate_and_shuffled_stamps(tmp_path):
    """A uniform grid, and rows late by less than the window at many places (some at
    the chunk boundaries): sorted in the same whatever the chunks."""
    robot = parse_robot(tomllib.loads(SIM_ROBOT_TOML), source="sim")
    run = make_run(n=2500)
    path = writers.write_sim_log_csv(tmp_path / "log.csv", run, robot)
    lines = path.read_text().splitlines()
    rng = np.random.default_rng(5)
    for i in rng.integers(2, len(lines) - 2, 40):
        lines[i], lines[i + 1] = lines[i + 1], lines[i]
    path.write_text("\n".join(lines) + "\n")
    a = analyze(path, robot, rate=37.0, chunk_steps=13, read_rows=37)
    b = analyze(path, robot, rate=37.0, chunk_steps=10**9, read_rows=10**9)
    c = analyze(read_log(path, robot), robot, rate=37.0)
    assert a.report.streams["right.angle"].corrected[OUT_OF_ORDER] > 10
    _same_analysis(a, b)
    _same_analysis(a, c)


def _bench_like_csv(path, n, seed=0):
    """A CSV log of n rows at 100 Hz of the conftest robot (counts, voltage, accel)."""
    run = make_run(n=n, seed=seed)
    robot = parse_robot(tomllib.loads(SIM_ROBOT_TOML), source="sim")
    return writers.write_sim_log_csv(path, run, robot), robot


def _peak(fn) -> int:
    gc.collect()
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_memory_stays_bounded(tmp_path, monkeypatch):
    """Peak traced memory (Python and NumPy allocations) of the streamed analysis of N
    and 4N samples with fixed chunk sizes: flat. The one-pass reader, for contrast,
    grows with the log (the measurement can tell).

    The plot decimation is bounded by design (at most _MAX_POINTS / 2 buckets): its
    bound is lowered here so that it is reached already at N (with the default 20 000
    it is reached from ~10^5 samples on, too long a log for a quick test)."""
    import traction.analysis as analysis

    monkeypatch.setattr(analysis, "_MAX_POINTS", 2_000)
    n = 25_000
    small, robot = _bench_like_csv(tmp_path / "small.csv", n)
    big, _ = _bench_like_csv(tmp_path / "big.csv", 4 * n)

    def streamed(p):
        return lambda: analyze(p, robot, chunk_steps=4096, read_rows=4096)

    streamed(small)()  # warm-up: imports, caches
    p_small = _peak(streamed(small))
    p_big = _peak(streamed(big))
    assert p_big < 1.3 * p_small, (p_small, p_big)
    # and far below what the whole log of 4N samples takes as arrays
    whole_big = _peak(lambda: read_csv(big, robot))
    whole_small = _peak(lambda: read_csv(small, robot))
    assert whole_big > 2.5 * whole_small, (whole_small, whole_big)
    # what the streamed peak holds (decimated plot series, prefixes, a chunk) is a
    # constant: +3N samples cost it a small fraction of what they cost the whole log
    assert p_big - p_small < 0.1 * (whole_big - whole_small), (p_small, p_big)


def _csv(tmp_path, rows, name="w.csv"):
    p = tmp_path / name
    p.write_text("time,right.velocity,accel.x\n" + "".join(f"{r}\n" for r in rows))
    return p


ROBOT_V = {
    "robot": {"wheel_radius": 0.05},
    "wheels": [{"name": "right", "speed_source": "velocity"}],
    "calibration": {"stationary_window": 0.0},
}


@pytest.mark.parametrize("rows_per_read", [1, 3, 1000])
def test_reorder_window_sorts_in_or_rejects(tmp_path, rows_per_read):
    # 100 Hz, 3 s; row at 1.505 s comes 0.3 s late (within the 1 s window): sorted in;
    # row at 0.5 s comes at 2 s (1.5 s late, beyond the window): rejected, counted
    t = list(np.round(np.arange(300) * 0.01, 6))
    t.remove(0.5)
    late_ok = 1.505
    t.insert(t.index(1.8), late_ok)
    t.insert(t.index(2.0) + 1, 0.5)
    rows = [f"{x:.3f},{1.0 + x:.6f},{0.1 * x:.6f}" for x in t]
    p = _csv(tmp_path, rows)
    robot = parse_robot(ROBOT_V)
    assert robot.log.reorder_window == 1.0  # the default
    reader = LogReader(p, robot, rows=rows_per_read)
    log = reader.collect()
    rep = log.report.streams["right.velocity"]
    assert rep.read == 301 and rep.used == 300
    assert rep.rejected == {OUT_OF_WINDOW: 1}  # 0.5
    assert rep.corrected == {OUT_OF_ORDER: 1}  # 1.505, within the window
    assert rep.read == rep.used + rep.n_rejected
    v = log.wheels["right"].velocity
    assert late_ok in v.t and 0.5 not in v.t
    assert np.all(np.diff(v.t) > 0)
    np.testing.assert_allclose(v.values, 1.0 + v.t)
    # the same in one pass (read_csv) and in the summary
    one = read_csv(p, robot).report
    assert one.to_dict() == log.report.to_dict()
    assert "out of order beyond reorder window: 1" in one.summary()
    assert "raise [log] reorder_window" in one.summary()
    # a wider window sorts it in
    wide = parse_robot({**ROBOT_V, "log": {"reorder_window": 2.0}})
    rep2 = read_csv(p, wide).report.streams["right.velocity"]
    assert rep2.used == 301 and rep2.rejected == {} and rep2.corrected == {OUT_OF_ORDER: 2}
    # and 0 rejects any late sample
    rep0 = read_csv(p, parse_robot({**ROBOT_V, "log": {"reorder_window": 0.0}})).report
    r0 = rep0.streams["right.velocity"]
    assert r0.rejected == {OUT_OF_WINDOW: 2} and r0.corrected == {} and r0.used == 299


def test_reorder_window_in_a_bag_spans_topics(tmp_path):
    """Bags: the newest stamp received before a message, on any topic."""
    robot = parse_robot(tomllib.loads(SIM_ROBOT_TOML), source="sim")
    run = make_run(n=400)
    bag = writers.write_sim_log_bag(tmp_path / "bag", run, robot)
    log = read_log(bag, robot)
    assert all(OUT_OF_WINDOW not in r.rejected for r in log.report.streams.values())
    tl = build_timeline(log, robot)
    assert len(tl.t) == 400


@pytest.mark.parametrize("bad", [-0.5, 4000.0, "1", math.inf])
def test_reorder_window_validated(bad):
    with pytest.raises(RobotConfigError, match=r"log\.reorder_window"):
        parse_robot({**ROBOT_V, "log": {"reorder_window": bad}})


def test_an_error_late_in_the_log_leaves_no_partial_outputs(tmp_path, monkeypatch):
    """A bag whose last MCAP chunk is corrupt: found after results were written; the
    error says so and the half-written results are removed."""
    robot = parse_robot(tomllib.loads(SIM_ROBOT_TOML), source="sim")
    bag = writers.write_sim_log_bag(tmp_path / "bag", make_run(n=20_000), robot)
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    # a message record late in the file (inside a chunk) claims to be longer than it is
    at = data.index(b"\x05j\x00\x00\x00\x00\x00\x00\x00", int(len(data) * 0.8))
    data[at + 1 : at + 9] = (10**9).to_bytes(8, "little")
    mcap.write_bytes(bytes(data))
    written = []
    real = writers.ResultsWriter.write
    monkeypatch.setattr(
        writers.ResultsWriter,
        "write",
        lambda self, t, e: (written.append(len(t)), real(self, t, e)),
    )
    out = tmp_path / "out"
    with pytest.raises(LogError, match="truncated or corrupt"):
        analyze(bag, robot, chunk_steps=500, read_rows=500, out_dir=out, plots=False)
    assert sum(written) > 1000  # results were being written when the corruption came
    assert not out.exists() or not any(out.iterdir())


def _imu_silent_csv(tmp_path, n, silent, name):
    """A CSV log of n rows at 100 Hz whose accelerometer column is empty over the rows
    `silent` (a slice): the IMU, the timeline's reference stream, stops while the
    wheels go on."""
    path, robot = _bench_like_csv(tmp_path / name, n)
    lines = path.read_text().splitlines()
    ia = lines[0].split(",").index("accel.x")
    for i in range(1 + silent.start, 1 + min(silent.stop, n)):
        cells = lines[i].split(",")
        cells[ia] = ""
        lines[i] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    return path, robot


@pytest.mark.parametrize("silent", [slice(1500, 5500), slice(1500, 6000)])
def test_silent_reference_stream_chunked_equals_one_pass(tmp_path, silent):
    """The IMU stops for 40 s mid-log (then resumes), or stops for good: the wheel
    samples in the silence are counted as not placed — in a timeline gap, or outside the
    timeline when no step follows — the same whatever the chunks."""
    path, robot = _imu_silent_csv(tmp_path, 6000, silent, "silent.csv")
    a = analyze(path, robot, chunk_steps=37, read_rows=37)
    b = analyze(path, robot, chunk_steps=10**9, read_rows=10**9)
    c = analyze(read_log(path, robot), robot)
    _same_analysis(a, b)
    _same_analysis(a, c)
    notp = a.timeline_info.wheels["right"].not_placed
    key = "outside the timeline" if silent.stop >= 6000 else "timeline gap"
    assert sum(n for k, n in notp.items() if key in k) >= 0.99 * (min(silent.stop, 6000) - 1500)


def test_silent_reference_stream_memory_stays_bounded(tmp_path):
    """While the IMU is silent the held wheel samples and inputs do not pile up: the
    streamed timeline's peak memory is the same for a 40 s and a 220 s silence."""

    def peak(n, silent, name):
        path, robot = _imu_silent_csv(tmp_path, n, silent, name)

        def run():
            for _ in TimelineBuilder(LogReader(path, robot, rows=500), robot):
                pass

        run()  # warm-up
        return _peak(run)

    short = peak(6000, slice(1500, 5500), "short.csv")
    long = peak(24000, slice(1500, 23500), "long.csv")
    assert long < 1.2 * short, (short, long)
