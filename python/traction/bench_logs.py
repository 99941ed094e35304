"""Benchmark of ``traction analyze`` on a ROS 2 bag of ~1 M messages.

Writes a bag (MCAP storage) of a two-wheel robot: per tick one
``sensor_msgs/msg/JointState`` (both wheels), one ``sensor_msgs/msg/Imu`` and two
``std_msgs/msg/Float64`` voltages, i.e. 4 messages per tick at 1 kHz. Then, in the
same process and on the same file, the median of ``repeats`` runs of

* **plain rosbags**: ``AnyReader.messages()`` + ``reader.deserialize()`` of every
  message of those topics (what a Python tool built on rosbags does at the least);
* **analyze (read)**: :func:`traction.logs.read_bag` (the bulk CDR decoder, cleaning,
  unwrapping, the read report);
* **analyze (end to end)**: what ``traction analyze --no-plots`` does: read, timeline,
  the native estimator per wheel, events, and writing CSV, Parquet, events.json,
  report.json and the MCAP of results.

Rates are messages of the bag per second of wall time. Run::

    python -m traction.bench_logs [--messages N] [--out DIR] [--repeats K]
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["BENCH_ROBOT_TOML", "make_bag", "run"]

#: ROBOT.toml of the benchmark robot.
BENCH_ROBOT_TOML = """
[robot]
name = "bench"
wheel_radius = 0.05
counts_per_rev = 4096

[[wheels]]
name = "right"

[[wheels]]
name = "left"

[calibration]
stationary_window = 0.0   # the synthetic robot moves from the first sample

[motor]
input = "voltage"
inertia = 0.001
damping = 0.04
torque_per_volt = 0.117
"""
MESSAGES_PER_TICK = 4
RATE = 1000.0


def _robot():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]

    from traction.logs import parse_robot

    return parse_robot(tomllib.loads(BENCH_ROBOT_TOML), source="bench")


def make_bag(path: Path, n_messages: int, seed: int = 0) -> int:
    """Write the benchmark bag at ``path`` (a directory); returns the message count."""
    from traction.logs import write_sim_log_bag

    n = max(2, int(math.ceil(n_messages / MESSAGES_PER_TICK)))
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    run: dict[str, np.ndarray] = {"time": t}
    cpr = 4096
    # drive, lose traction for a while, recover
    for k, w in enumerate(("right", "left")):
        omega = 3.0 + 2.0 * np.sin(0.2 * t + k) + 0.05 * rng.standard_normal(n)
        theta = np.cumsum(omega) / RATE
        counts = np.floor(theta / (2 * math.pi) * cpr)
        run[f"{w}.counts"] = counts
        run[f"{w}.position"] = counts * 2 * math.pi / cpr
        run[f"{w}.voltage"] = 4.0 + np.sin(0.3 * t + k)
    run["accel.x"] = 0.4 * np.cos(0.2 * t) + 0.05 * rng.standard_normal(n)
    write_sim_log_bag(path, run, _robot(), time_origin_ns=1_700_000_000 * 10**9)
    return n * MESSAGES_PER_TICK


def _plain_rosbags(path: Path, topics: set[str]) -> int:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    n = 0
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        deser = reader.deserialize
        for conn, _ts, raw in reader.messages(connections=conns):
            deser(raw, conn.msgtype)
            n += 1
    return n


def _analyze_read(path: Path, robot) -> None:
    from traction.logs import read_bag

    read_bag(path, robot)


def _analyze_all(path: Path, robot, out: Path) -> dict[str, float]:
    from traction.analysis import analyze, write_outputs

    t0 = time.perf_counter()
    a = analyze(path, robot)
    t1 = time.perf_counter()
    write_outputs(a, out, plots=False)
    t2 = time.perf_counter()
    return {"analysis_s": t1 - t0, "write_s": t2 - t1}


def _max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run(n_messages: int = 1_000_000, out: Path | None = None, repeats: int = 3) -> dict:
    """Write the bag, time the three readers (module docstring), return the numbers.

    Parameters
    ----------
    n_messages : int
        Messages in the bag (rounded up to whole ticks of 4 messages).
    out : Path, optional
        Working directory (the bag and the analysis outputs); default a temporary
        directory, removed afterwards.
    repeats : int
        Timed runs of each reader; the median is reported.

    Returns
    -------
    dict
        ``messages``, ``bag_mb``, ``write_bag_s``, and per reader ``<name>_s``
        (median seconds), ``<name>_msgs_per_s``, ``<name>_runs_s``; ``speedup`` =
        plain rosbags time / analyze end-to-end time; ``analyze_phases_s`` (analysis
        vs writing results, of the median run); ``max_rss_mb`` of the process.
    """
    tmp = None
    if out is None:
        tmp = Path(tempfile.mkdtemp(prefix="traction-bench-logs-"))
        out = tmp
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "bench_bag"
    if bag.exists():
        shutil.rmtree(bag)
    try:
        t0 = time.perf_counter()
        n = make_bag(bag, n_messages)
        write_s = time.perf_counter() - t0
        bag_mb = sum(f.stat().st_size for f in bag.rglob("*") if f.is_file()) / 1e6
        robot = _robot()
        topics = {"/joint_states", "/imu/data", "/right/voltage", "/left/voltage"}
        res: dict = {
            "messages": n,
            "bag_mb": bag_mb,
            "write_bag_s": write_s,
            "repeats": repeats,
        }
        runs: dict[str, list[float]] = {"rosbags_plain": [], "analyze_read": [], "analyze": []}
        phases: list[dict[str, float]] = []
        for _ in range(repeats):
            gc.collect()
            t = time.perf_counter()
            got = _plain_rosbags(bag, topics)
            runs["rosbags_plain"].append(time.perf_counter() - t)
            if got != n:
                raise RuntimeError(f"rosbags read {got} messages, expected {n}")
            gc.collect()
            t = time.perf_counter()
            _analyze_read(bag, robot)
            runs["analyze_read"].append(time.perf_counter() - t)
            gc.collect()
            t = time.perf_counter()
            phases.append(_analyze_all(bag, robot, out / "analysis"))
            runs["analyze"].append(time.perf_counter() - t)
        for k, v in runs.items():
            med = statistics.median(v)
            res[f"{k}_s"] = med
            res[f"{k}_msgs_per_s"] = n / med
            res[f"{k}_runs_s"] = v
        res["speedup"] = res["rosbags_plain_s"] / res["analyze_s"]
        mid = sorted(range(repeats), key=lambda i: runs["analyze"][i])[repeats // 2]
        res["analyze_phases_s"] = phases[mid]
        res["max_rss_mb"] = _max_rss_mb()
        return res
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _format(res: dict) -> str:
    lines = [
        f"bag: {res['messages']} messages, {res['bag_mb']:.1f} MB (written in "
        f"{res['write_bag_s']:.1f} s); median of {res['repeats']} runs",
        f"  plain rosbags read + deserialize : {res['rosbags_plain_s']:7.2f} s "
        f"{res['rosbags_plain_msgs_per_s']:>12,.0f} msg/s",
        f"  traction read_bag                : {res['analyze_read_s']:7.2f} s "
        f"{res['analyze_read_msgs_per_s']:>12,.0f} msg/s",
        f"  traction analyze (end to end)    : {res['analyze_s']:7.2f} s "
        f"{res['analyze_msgs_per_s']:>12,.0f} msg/s   ({res['speedup']:.2f}x plain rosbags)",
        f"    of which analysis {res['analyze_phases_s']['analysis_s']:.2f} s, writing results "
        f"{res['analyze_phases_s']['write_s']:.2f} s; max RSS {res['max_rss_mb']:.0f} MB",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: print the numbers (and ``--json`` them)."""
    p = argparse.ArgumentParser(prog="python -m traction.bench_logs", description=__doc__)
    p.add_argument("--messages", type=int, default=1_000_000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=None, help="working directory (default: temporary)")
    p.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    a = p.parse_args(argv)
    res = run(a.messages, Path(a.out) if a.out else None, repeats=a.repeats)
    print(_format(res))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
