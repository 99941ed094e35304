"""``make bench``: the speed figures of the project beside the alternatives.

Every figure is measured in one run of this module, on this machine, and written
to a markdown page (``docs/benchmarks.md``) with the machine it came from::

    python benchmarks/bench.py --out docs/benchmarks.md [--quick]

1. **Per-wheel pipeline** (``traction_core::pipeline``, every block on), fed
   with the inputs of a closed loop on the simulated Table 2 rig, tethered (the
   thesis's experiment) and free (the same rig without its tether):
   instructions per wheel-step under ``valgrind --tool=callgrind`` (two run
   lengths, difference) and ns per wheel-step (median of repeats); beside it
   ``filterpy.kalman.KalmanFilter`` predict + update (2 states) in Python.
2. **Simulator throughput**, run-steps per second (plant steps × runs / wall
   time) for a batch of closed-loop runs of the carpet rig (3 s, plant 1 kHz,
   controller 100 Hz): the Rust lean path (``traction_sim::lean``, all cores),
   the NumPy model vectorised over the batch (``tests/python/reference_rig.py``,
   the NumPy oracle of the rig),
   ``scipy.integrate.solve_ivp`` on the same plant, MuJoCo on a comparable
   model (``benchmarks/bench_mujoco.py``), and the full recording ``simulate``.
3. **Table 2** (``run_table2(11)``) wall time, and a tuning sweep of ε × η ×
   seeds on ``python/traction/scenarios/table2.toml`` on the lean path, with a heat map of α_ss.
4. **Log analysis**: ``bench_logs.run`` (``traction analyze`` on a ROS 2
   bag against plain rosbags; the MCAP readers compared).

Timings are medians of repeats; ratios are of medians measured in this run.
``--quick`` runs every section on small sizes (a smoke test, seconds).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import json
import math
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# The benchmarks run from the repository: their siblings, and the NumPy oracle of
# the rig that the tests also use (tests/python/reference_rig.py).
for _p in (ROOT / "benchmarks", ROOT / "tests" / "python"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))
#: The shipped scenarios (a folder of the installed package; benchmarks need paths).
SCENARIOS = ROOT / "python" / "traction" / "scenarios"

#: Python packages only the benchmark needs (``pip install -e '.[bench]'``).
BENCH_DEPS = {"filterpy": "filterpy", "mujoco": "mujoco<4.1"}


class MissingDependency(RuntimeError):
    """A package the benchmark needs is not installed."""


def check_deps() -> dict[str, str]:
    """Import the benchmark-only packages; return their versions.

    Raises
    ------
    MissingDependency
        Naming the packages and the command that installs them.
    """
    missing, versions = [], {}
    for mod, spec in BENCH_DEPS.items():
        try:
            m = importlib.import_module(mod)
            versions[mod] = str(getattr(m, "__version__", "?"))
        except ImportError:
            missing.append(spec)
    if missing:
        specs = " ".join(f'"{s}"' for s in missing)
        raise MissingDependency(
            f"benchmarks/bench.py needs {', '.join(missing)}: install the bench extra with "
            f"`pip install -e '.[bench]'` (or `pip install {specs}`) in this environment "
            f"({sys.executable})"
        )
    return versions


# --------------------------------------------------------------------------- helpers


def _median(xs):
    return float(statistics.median(xs)) if xs else math.nan


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw)


def _loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def _spin_ns() -> float:
    """ns per iteration of a fixed pure-Python loop (a probe of the machine's speed
    at this moment: on a quiet core it changes little between runs)."""
    t = time.perf_counter()
    s = 0
    for i in range(200_000):
        s = (s + (i ^ (s >> 3))) & 0xFFFFFFFF
    return (time.perf_counter() - t) * 1e9 / 200_000


def machine() -> dict:
    """The machine and toolchain the figures come from."""
    info: dict = {"date": _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")}
    try:
        cpu = Path("/proc/cpuinfo").read_text()
        m = re.search(r"^model name\s*:\s*(.+)$", cpu, re.M)
        info["cpu"] = m.group(1).strip() if m else platform.processor()
        flags = re.search(r"^flags\s*:\s*(.+)$", cpu, re.M)
        fl = set(flags.group(1).split()) if flags else set()
        info["simd"] = " ".join(f for f in ("sse4_2", "avx2", "fma", "avx512f") if f in fl)
    except OSError:
        info["cpu"] = platform.processor()
    info["cores"] = os.cpu_count()
    try:
        mem = Path("/proc/meminfo").read_text()
        kb = int(re.search(r"MemTotal:\s*(\d+)", mem).group(1))
        info["memory"] = f"{kb / 2**20:.1f} GiB"
    except (OSError, AttributeError):
        info["memory"] = "?"
    try:
        osr = Path("/etc/os-release").read_text()
        info["os"] = re.search(r'PRETTY_NAME="([^"]+)"', osr).group(1)
    except (OSError, AttributeError):
        info["os"] = platform.platform()
    info["kernel"] = platform.release()
    try:
        info["rustc"] = _run(["rustc", "--version"]).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        info["rustc"] = "?"
    info["python"] = platform.python_version()
    import scipy

    info["numpy"] = np.__version__
    info["scipy"] = scipy.__version__
    return info


# --------------------------------------------------------------------------- 1. pipeline


def _target_dir() -> Path:
    env = os.environ.get("CARGO_TARGET_DIR")
    if env:
        return Path(env)
    try:
        meta = json.loads(
            _run(["cargo", "metadata", "--format-version", "1", "--no-deps"], cwd=ROOT).stdout
        )
        return Path(meta["target_directory"])
    except (OSError, subprocess.CalledProcessError, KeyError, ValueError):
        return ROOT / "target"


def _bench_binary(name: str, build: bool, target: Path, rustflags: str = "") -> Path | None:
    """``target/release/<name>`` of traction-bench, built first when ``build``
    (with ``RUSTFLAGS=rustflags`` in its own ``target`` directory when given)."""
    exe = target / "release" / name
    if build:
        env = dict(os.environ)
        if rustflags:
            env.update(CARGO_TARGET_DIR=str(target), RUSTFLAGS=rustflags)
        cmd = ["cargo", "build", "--release", "-q", "-p", "traction-bench", "--bin", name]
        _run(cmd, cwd=ROOT, env=env)
    return exe if exe.exists() else None


def _pipeline_binary(build: bool) -> Path | None:
    return _bench_binary("pipeline_steps", build, _target_dir())


def _pipeline_binary_v3(build: bool) -> Path | None:
    """``pipeline_steps`` built for x86-64-v3 (AVX2, FMA: three-operand SSE/AVX
    encoding) in its own target directory, when this CPU runs it; else None."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    if platform.machine() != "x86_64" or not all(
        re.search(rf"\b{f}\b", flags) for f in ("avx2", "fma", "bmi2", "movbe")
    ):
        return None
    target = _target_dir() / "bench-x86-64-v3"
    return _bench_binary("pipeline_steps", build, target, "-C target-cpu=x86-64-v3")


def _native_lean_binary(build: bool) -> tuple[Path | None, str]:
    """``lean_batch`` built for this CPU (``-C target-cpu=native``) in its own target
    directory; (path or None, note)."""
    target = _target_dir() / "bench-native"
    try:
        exe = _bench_binary("lean_batch", build, target, "-C target-cpu=native")
    except (OSError, subprocess.CalledProcessError) as e:
        return None, f"native build failed: {getattr(e, 'stderr', e)}"
    if exe is None:
        return None, "not built (run without --quick/--no-build)"
    return exe, ""


def _native_lean(
    exe: Path, scenario: Path, n: int, duration: float, sensing: str, threads: int = 0
) -> float:
    """Run-steps/s of the native ``lean_batch``; ``threads`` > 0 caps rayon's pool
    (``RAYON_NUM_THREADS``), 0 uses every core."""
    env = dict(os.environ)
    if threads > 0:
        env["RAYON_NUM_THREADS"] = str(threads)
    out = _run([str(exe), str(scenario), str(n), f"{duration}", sensing, "1"], env=env).stdout
    return float(json.loads(out)["median_steps_per_s"])


def _callgrind(exe: Path, n: int, out: Path, workload: str = "tethered") -> tuple[int, str]:
    _run(
        [
            "valgrind",
            "--tool=callgrind",
            "--toggle-collect=*replay_on*",
            f"--callgrind-out-file={out}",
            str(exe),
            str(n),
            "1",
            workload,
        ]
    )
    text = out.read_text(errors="replace")
    m = re.search(r"^(?:summary|totals):\s*(\d+)", text, re.M)
    annotate = ""
    if shutil.which("callgrind_annotate"):
        annotate = _run(["callgrind_annotate", str(out)]).stdout
    return int(m.group(1)) if m else 0, annotate


def _self_costs(annotate: str) -> dict[str, int]:
    """Exclusive instruction counts per source file and function.

    The blocks are inlined into ``Pipeline::step``, so the source file says which
    block the instructions belong to (``smc.rs`` inlined in ``Pipeline::step`` is the
    sliding-mode tracker)."""
    costs: dict[str, int] = {}
    for line in annotate.splitlines():
        m = re.match(r"^\s*([\d,]+)\s+\([^)]*\)\s+(\S+?):(\S+)", line)
        if not m:
            continue
        key = f"{Path(m.group(2)).name} · {_short(m.group(3))}"
        costs[key] = costs.get(key, 0) + int(m.group(1).replace(",", ""))
    return costs


def _short(fn: str) -> str:
    parts = fn.split("::")
    return "::".join(parts[-2:]) if len(parts) > 1 else fn


#: The recordings the pipeline is measured on (``pipeline_steps``' WORKLOAD):
#: the Table 2 rig as in the thesis, and the same rig without its tether.
WORKLOADS = ("tethered", "free")


def bench_pipeline(quick: bool, build: bool, workdir: Path) -> dict:
    """Section 1: the pipeline's cost per wheel-step on both recordings, and
    filterpy's Kalman filter.

    ``res["workloads"][name]`` holds ``instructions`` (baseline x86-64),
    ``instructions_v3`` (x86-64-v3 build, when this CPU runs it), ``ns`` and
    ``ns_runs``; ``top_functions`` is the tethered recording's breakdown."""
    res: dict = {"workloads": {w: {} for w in WORKLOADS}}
    exe = None
    try:
        exe = _pipeline_binary(build)
    except (OSError, subprocess.CalledProcessError) as e:
        res["error"] = f"building traction-bench failed: {e}"
    if exe is not None:
        n_time = 1000 if quick else 5000
        reps = 5 if quick else 21
        for w in WORKLOADS:
            out = json.loads(_run([str(exe), str(n_time), str(reps), w]).stdout)
            res["workloads"][w]["ns"] = out["median_ns_per_wheel_step"]
            res["workloads"][w]["ns_runs"] = out["ns_per_wheel_step"]
        if shutil.which("valgrind"):
            n1, n2 = (100, 300) if quick else (500, 2500)
            res["callgrind_steps"] = (n1, n2)
            try:
                v3 = _pipeline_binary_v3(build)
            except (OSError, subprocess.CalledProcessError) as e:
                v3, res["v3_note"] = None, f"x86-64-v3 build failed: {e}"
            for w in WORKLOADS:
                c1, ann1 = _callgrind(exe, n1, workdir / f"cg1{w}.out", w)
                c2, ann2 = _callgrind(exe, n2, workdir / f"cg2{w}.out", w)
                res["workloads"][w]["instructions"] = (c2 - c1) / (2 * (n2 - n1))
                if w == "tethered":
                    s1, s2 = _self_costs(ann1), _self_costs(ann2)
                    rows = []
                    for fn, v in s2.items():
                        d = (v - s1.get(fn, 0)) / (2 * (n2 - n1))
                        if d >= 5:
                            rows.append((fn, d))
                    rows.sort(key=lambda r: -r[1])
                    res["top_functions"] = rows[:10]
                if v3 is not None:
                    d1, _ = _callgrind(v3, n1, workdir / f"cg1v3{w}.out", w)
                    d2, _ = _callgrind(v3, n2, workdir / f"cg2v3{w}.out", w)
                    res["workloads"][w]["instructions_v3"] = (d2 - d1) / (2 * (n2 - n1))
        else:
            res["callgrind_note"] = "valgrind not installed (apt-get install valgrind)"
    res.update(_filterpy(quick))
    ns = res["workloads"]["tethered"].get("ns")
    if ns:
        res["ratio_filterpy"] = res["filterpy_ns_per_step"] / ns
    return res


def _filterpy(quick: bool) -> dict:
    from filterpy.kalman import KalmanFilter

    dt, inertia, damping, k = 0.01, 1e-3, 0.04061, 0.117
    phi = math.exp(-damping / inertia * dt)
    gamma = (1.0 - phi) * inertia / damping
    n = 500 if quick else 3000
    rng = np.random.default_rng(0)
    z = 3.0 + 0.15 * np.floor(rng.standard_normal(n) * 2.0)
    u = 4.0 + np.sin(np.arange(n) * 0.01)
    runs = []
    for _ in range(3 if quick else 7):
        kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        kf.F = np.array([[phi, gamma], [0.0, 1.0]])
        kf.B = np.array([[gamma * k / inertia], [0.0]])
        kf.H = np.array([[1.0, 0.0]])
        kf.Q = np.array([[0.01 + 2e5 * dt**3 / 3, 2e5 * dt**2 / 2], [2e5 * dt**2 / 2, 2e5 * dt]])
        kf.R = np.array([[(0.0015 / dt) ** 2 / 6]])
        zs = [np.array([[x]]) for x in z]
        us = [np.array([[x]]) for x in u]
        t = time.perf_counter()
        for i in range(n):
            kf.predict(u=us[i])
            kf.update(zs[i])
        runs.append((time.perf_counter() - t) * 1e9 / n)
    return {"filterpy_ns_per_step": _median(runs), "filterpy_runs": runs}


# --------------------------------------------------------------------------- 2. simulator


def _carpet(duration: float) -> tuple[str, dict]:
    from traction import _native

    text = (SCENARIOS / "carpet.toml").read_text(encoding="utf-8")
    doc = json.loads(_native.validate_scenario(text))
    doc["timing"]["duration"] = duration
    return text, doc


def bench_simulator(quick: bool, build: bool) -> dict:
    """Section 2: run-steps per second of each simulator on the carpet rig."""
    import bench_mujoco
    import reference_rig as bench_numpy

    from traction import _native

    native_exe, native_note = _native_lean_binary(build)

    duration = 3.0
    n = 200 if quick else 10_000
    reps = 2 if quick else 5
    text, doc = _carpet(duration)
    rig = bench_numpy.rig_from_scenario(doc)
    res: dict = {"runs": n, "duration": duration, "repeats": reps}
    seeds = list(range(n))

    def lean(**kw):
        r = _native.lean_batch(text, seeds[: kw.pop("n", n)], duration=duration, **kw)
        return r, float(r["plant_steps"].sum()) / r["wall_s"]

    rows: dict[str, list[float]] = {"lean_ideal": [], "numpy": [], "lean_simulated": []}
    if native_exe is not None:
        rows["native_ideal"], rows["native_simulated"] = [], []
        rows["native_ideal_1thread"] = []
    res["native_note"] = native_note
    ref = None
    np_out = None
    carpet = SCENARIOS / "carpet.toml"
    for _ in range(reps):
        if native_exe is not None:
            rows["native_ideal"].append(_native_lean(native_exe, carpet, n, duration, "ideal"))
            rows["native_ideal_1thread"].append(
                _native_lean(native_exe, carpet, n, duration, "ideal", threads=1)
            )
        r, rate = lean(sensing="ideal")
        rows["lean_ideal"].append(rate)
        ref = r
        grip = np.stack([r["grip_right"], r["grip_left"]], axis=1)
        t = time.perf_counter()
        np_out = bench_numpy.simulate_batch(rig, grip)
        rows["numpy"].append(float(np_out["plant_steps"].sum()) / (time.perf_counter() - t))
        _, rate = lean(sensing="simulated")
        rows["lean_simulated"].append(rate)
        if native_exe is not None:
            rows["native_simulated"].append(
                _native_lean(native_exe, carpet, n, duration, "simulated")
            )
    # Agreement of the NumPy model with the Rust lean path (same plants, same loop).
    keys = [
        "final_x",
        "displacement",
        "steady_force",
        "peak_force",
        "max_v_over_r_true",
        "alpha_ss_true_right",
        "alpha_ss_true_left",
    ]
    res["numpy_max_abs_diff"] = {k: float(np.max(np.abs(ref[k] - np_out[k]))) for k in keys}
    # Ablations on fewer runs (a rate, not a total).
    m = max(16, n // 5)
    for name, kw in {
        "lean_ideal_exact_mu": {"tire": "exact"},
        "lean_ideal_reference": {"engine": "reference", "tire": "exact"},
    }.items():
        rows[name] = [lean(sensing="ideal", n=m, **kw)[1] for _ in range(reps)]
    res["ablation_runs"] = m
    # The full recording simulator (both filters, ~100 columns every 10 ms).
    k = 16 if quick else 200
    full = []
    for _ in range(reps):
        t = time.perf_counter()
        recs = _native.simulate_batch([_with_duration(text, duration)] * k, list(range(k)))
        full.append(k * len(recs[0]["time"]) * 10 / (time.perf_counter() - t))
    rows["simulate"] = full
    res["simulate_runs"] = k
    # solve_ivp on the same plant, one process.
    ivp_runs = 1 if quick else 3
    ivp, diffs = [], []
    for i in range(ivp_runs):
        t = time.perf_counter()
        o = bench_numpy.simulate_ivp(rig, (ref["grip_right"][i], ref["grip_left"][i]))
        ivp.append(o["plant_steps"] / (time.perf_counter() - t))
        diffs.append(abs(o["final_x"] - ref["final_x"][i]))
        res["ivp_rhs_evals"] = o["rhs_evals"]
    rows["solve_ivp"] = ivp
    res["ivp_runs"] = ivp_runs
    res["ivp_final_x_diff"] = max(diffs)
    # MuJoCo, a worker process per core.
    mj_runs = 4 if quick else 40
    mj = [bench_mujoco.throughput(mj_runs, duration) for _ in range(1 if quick else 2)]
    rows["mujoco"] = [x["steps_per_s"] for x in mj]
    res["mujoco_runs"] = mj_runs
    res["mujoco_processes"] = mj[0]["processes"]
    res["mujoco_final_x_mean"] = float(np.mean(mj[0]["final_x"]))
    res["rust_final_x_mean"] = float(np.mean(ref["final_x"]))
    res["rates"] = {k: _median(v) for k, v in rows.items()}
    res["rate_runs"] = rows
    res["vs_numpy"] = {k: v / res["rates"]["numpy"] for k, v in res["rates"].items()}
    res["vs_mujoco"] = {k: v / res["rates"]["mujoco"] for k, v in res["rates"].items()}
    return res


def _with_duration(text: str, duration: float) -> str:
    from traction import _toml

    doc = _toml.loads(text)
    doc.setdefault("timing", {})["duration"] = duration
    return _toml.dumps(doc)


# --------------------------------------------------------------------------- 3. sweeps


def bench_sweeps(quick: bool, img: Path, workdir: Path) -> dict:
    """Section 3: run_table2 wall time; the ε × η × seeds sweep on the lean path."""
    from traction import _native
    from traction.thesis.control import run_table2

    res: dict = {}
    runs = 2 if quick else 11
    import contextlib

    t = time.perf_counter()
    with open(workdir / "table2.log", "w") as log, contextlib.redirect_stdout(log):
        run_table2(runs, workdir / "table2", progress=False)
    res["table2_s"] = time.perf_counter() - t
    res["table2_runs"] = 7 * runs
    ne, nh, ns = (4, 4, 2) if quick else (20, 20, 11)
    eps = np.linspace(0.5, 10.0, ne)
    eta = np.linspace(0.2, 1.5, nh)
    ee, hh, _ = np.meshgrid(eps, eta, np.arange(ns), indexing="ij")
    seeds = np.tile(np.arange(ns), ne * nh).tolist()
    text = (SCENARIOS / "table2.toml").read_text(encoding="utf-8")
    t = time.perf_counter()
    r = _native.lean_batch(text, seeds, epsilon=ee.ravel().tolist(), eta=hh.ravel().tolist())
    res["sweep_s"] = time.perf_counter() - t
    res["sweep_batch_s"] = r["wall_s"]
    res["sweep_runs"] = len(seeds)
    res["sweep_shape"] = (ne, nh, ns)
    res["sweep_steps_per_s"] = float(r["plant_steps"].sum()) / r["wall_s"]
    alpha = 0.5 * (r["alpha_ss_right"] + r["alpha_ss_left"])
    grid = alpha.reshape(ne, nh, ns).mean(axis=2)
    res["alpha_min"], res["alpha_max"] = float(grid.min()), float(grid.max())
    i5 = int(np.argmin(np.abs(eps - 5.0)))
    i1 = int(np.argmin(np.abs(eta - 1.0)))
    res["alpha_near_exp5"] = (float(eps[i5]), float(eta[i1]), float(grid[i5, i1]))
    # The same sweep with the recording simulator, from its cost per Table 2 run.
    k = 8 if quick else 22
    t = time.perf_counter()
    _native.simulate_batch([text] * k, list(range(k)))
    per_run = (time.perf_counter() - t) / k
    res["simulate_per_run_s"] = per_run
    res["sweep_simulate_estimate_s"] = per_run * len(seeds)
    res["figure"] = _heatmap(eps, eta, grid, ns, img / "bench_sweep_alpha_ss.png")
    return res


def _heatmap(eps, eta, grid, ns, path: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    de, dh = (eps[1] - eps[0]) / 2, (eta[1] - eta[0]) / 2
    im = ax.imshow(
        grid.T,
        origin="lower",
        aspect="auto",
        extent=(eps[0] - de, eps[-1] + de, eta[0] - dh, eta[-1] + dh),
        cmap="viridis",
    )
    fig.colorbar(im, ax=ax, label="α_ss, mean of both wheels and seeds [rad/s]")
    ax.plot([5.0], [1.0], "w+", ms=12, mew=2)
    ax.annotate("Table 2, exp. 5", (5.0, 1.0), color="w", xytext=(6, 6), textcoords="offset points")
    ax.set_xlabel("ε of tanh(3w/ε) [rad/(s·kg·m²)]")
    ax.set_ylabel("η [-]")
    ax.set_title(f"Steady slip velocity over (ε, η), {ns} seeds each (lean path)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def _throughput_figure(sim: dict, path: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {
        "native_ideal": "Rust lean, ideal sensing (native build)",
        "native_ideal_1thread": "Rust lean, ideal, native, one thread",
        "lean_ideal": "Rust lean, ideal sensing (extension)",
        "native_simulated": "Rust lean, sensors + filter (native)",
        "lean_simulated": "Rust lean, sensors + filter (extension)",
        "lean_ideal_exact_mu": "Rust lean, exact μ",
        "lean_ideal_reference": "Rust lean, one run at a time, exact μ",
        "simulate": "Rust simulate (full record)",
        "numpy": "NumPy, vectorised over the batch",
        "mujoco": "MuJoCo (comparable model)",
        "solve_ivp": "scipy solve_ivp (RK45)",
    }
    items = [(labels[k], sim["rates"][k]) for k in labels if k in sim["rates"]]
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8.5, 4.2))
    y = np.arange(len(items))[::-1]
    colors = ["C0" if "Rust" in n else "C1" for n, _ in items]
    ax.barh(y, [v for _, v in items], color=colors)
    ax.set_yticks(y, [n for n, _ in items])
    ax.set_xscale("log")
    ax.set_xlabel("run-steps per second (plant steps × runs / wall time), log scale")
    for yi, (_, v) in zip(y, items, strict=True):
        ax.text(v, yi, f" {v:.2g}", va="center", fontsize=8)
    ax.set_title("Closed-loop rig: 1 kHz plant, 100 Hz control (medians)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


# --------------------------------------------------------------------------- 4. logs


def bench_logs(quick: bool, workdir: Path) -> dict:
    """Section 4: ``bench_logs.run``."""
    import bench_logs as bl

    n = 20_000 if quick else 1_000_000
    repeats = 1 if quick else 3
    rss = (n, 4 * n)
    t = time.perf_counter()
    res = bl.run(n_messages=n, out=workdir / "logs", repeats=repeats, rss_messages=rss)
    res["total_s"] = time.perf_counter() - t
    res["quick"] = quick
    return res


# --------------------------------------------------------------------------- report


def _fmt(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    t = f"{x:.{digits}g}"
    if "e" in t:
        m, e = t.split("e")
        return f"{m}e{int(e)}"
    return t


def render_logs(lg: dict) -> list[str]:
    """Section 4 of the page."""
    lines = [
        "## 4. Log analysis",
        "",
        f"`bench_logs.run(n_messages={lg['messages']:,})`: a ROS 2 bag (MCAP) of "
        f"{lg['messages']:,} messages ({lg['bag_mb']:.0f} MB; joint states, IMU, two voltages "
        f"at 1 kHz), median of {lg['repeats']} timed run(s) of each reader, alternating.",
        "",
        "| reader | wall time | messages/s | vs plain rosbags |",
        "| --- | ---: | ---: | ---: |",
        f"| plain rosbags (`AnyReader.messages` + `deserialize`) | {lg['rosbags_plain_s']:.1f} s "
        f"| {_fmt(lg['rosbags_plain_msgs_per_s'])} | 1 |",
        f"| `traction.logs.read_bag` (one pass, whole-log arrays) | {lg['analyze_read_s']:.1f} s"
        f" | {_fmt(lg['analyze_read_msgs_per_s'])} | "
        f"{lg['rosbags_plain_s'] / lg['analyze_read_s']:.1f}× |",
        f"| `traction analyze` end to end, streamed (read, fuse, estimate, events, write "
        f"CSV/Parquet/MCAP) | {lg['analyze_s']:.1f} s | {_fmt(lg['analyze_msgs_per_s'])} | "
        f"**{lg['speedup']:.1f}×** |",
        "",
    ]
    if "mcap_analyze_s" in lg:
        keep = lg["lean_reader_speedup"] >= 1.5
        lines += [
            "The MCAP storage is read by a hand-written reader (`traction.logs._mcap`: "
            "memory-mapped, a chunk at a time, raw messages in batches). The same runs with "
            "the `mcap` library's reader in its place (`iter_messages`, file order; the same "
            "bulk CDR decoder after it):",
            "",
            "| MCAP reader | `read_bag` | `traction analyze` end to end |",
            "| --- | ---: | ---: |",
            f"| hand-written (`_mcap.iter_batches`) | {lg['analyze_read_s']:.2f} s | "
            f"{lg['analyze_s']:.2f} s |",
            f"| `mcap` library (`_mcap.iter_batches_mcap`) | {lg['mcap_read_s']:.2f} s | "
            f"{lg['mcap_analyze_s']:.2f} s |",
            f"| hand-written faster by | {lg['lean_read_speedup']:.2f}× | "
            f"**{lg['lean_reader_speedup']:.2f}×** |",
            "",
            "Rule (issue 12): the hand-written reader stays only while it is ≥ 1.5× faster "
            "end to end: "
            + (
                "no verdict from `--quick` sizes."
                if lg.get("quick")
                else f"**{'met, it stays' if keep else 'not met: replace it by the library'}**."
            ),
            "",
        ]
    rss = lg.get("rss") or []
    if rss:
        lines += [
            "Peak resident memory (VmHWM) of a fresh process doing only that, on bags "
            "of the same kind: `traction analyze` streams (memory independent of the log's "
            "length), the one-pass `read_bag` keeps whole-log arrays; the floor is the "
            "interpreter with NumPy, rosbags and traction imported (pyarrow, which the "
            "writers import, not included).",
            "",
            "| messages | bag | `traction analyze` | one-pass `read_bag` | imports alone |",
            "| ---: | ---: | ---: | ---: | ---: |",
        ]
        for r in rss:
            lines.append(
                f"| {r['messages']:,} | {r['bag_mb']:.0f} MB | **{r['analyze_mb']:.0f} MB** | "
                f"{r['read_bag_mb']:.0f} MB | {r['imports_mb']:.0f} MB |"
            )
        lines.append("")
    return lines


def splice_logs(page: str, lg: dict, note: str) -> str:
    """``page`` with its section 4 replaced by :func:`render_logs` of ``lg`` (``note``
    appended to it)."""
    head, sep, rest = page.partition("## 4. Log analysis")
    if not sep:
        raise ValueError("the page has no section '## 4. Log analysis'")
    nxt = rest.find("\n## ")
    tail = rest[nxt + 1 :] if nxt >= 0 else ""
    body = "\n".join([*render_logs(lg), note, ""]) + "\n"
    return head + body + (("\n" + tail) if tail else "")


def render_pipeline(p: dict) -> list[str]:
    """Section 1 of the page: the pipeline's cost per step on both recordings."""
    wl = p.get("workloads", {})
    teth, free = wl.get("tethered", {}), wl.get("free", {})
    lines = [
        "## 1. Per-wheel pipeline, cost per step",
        "",
        "`traction_core::pipeline::Pipeline::step` with every block on: encoder "
        "unwrapping, the augmented [ω, d] Kalman filter, the accelerometer path (bias "
        "window, low-pass, integration), α̂ and α̇̂, the traction detector, the sliding-mode "
        "tracker (eq. 30–36) and the traction controller (eq. 37–51, ν smoothed), the "
        "final guard. Inputs: the encoder counts, accelerometer samples (with noise and "
        "3 mg resolution) and references of a closed loop on the simulated Table 2 rig "
        "(`crates/traction-bench/src/pipeline.rs`), replayed through fresh pipelines "
        "(two wheels), on two recordings, because the cost depends on the regime:",
        "",
        "* **tethered**: the thesis's experiment; the robot pulls on its tether, the "
        "wheels go through grip, traction loss and pure slip, and the tracker is "
        "saturated while the robot is held (where it needs no tanh: τ is ±limit "
        "whatever it is);",
        "* **free**: the same rig without the tether; the robot follows the reference, "
        "the wheels keep their grip, the tracker works inside its boundary layer (one "
        "tanh per step, and the traction controller's).",
        "",
        "Release build, baseline x86-64 (SSE2) unless the row says otherwise.",
        "",
        "| per wheel and step | tethered | free | |",
        "| --- | ---: | ---: | --- |",
    ]

    def row(label: str, key: str, fmt: str, note: str = "") -> None:
        if key in teth or key in free:
            cells = [fmt.format(d[key]) if key in d else "–" for d in (teth, free)]
            lines.append(f"| {label} | **{cells[0]}** | **{cells[1]}** | {note} |")

    if "callgrind_steps" in p:
        n1, n2 = p["callgrind_steps"]
        row(
            f"instructions (callgrind, ({n2} − {n1}) steps × 2 wheels)",
            "instructions",
            "{:.0f}",
            "goal ≤ 600",
        )
    else:
        lines.append(f"| instructions (callgrind) | – | – | {p.get('callgrind_note', 'not run')} |")
    row(
        "instructions, the same code built for x86-64-v3 (`-C target-cpu=x86-64-v3`: "
        "AVX2's three-operand encoding, no register copies before each operation; "
        "results bit-identical, Rust does not contract to FMA)",
        "instructions_v3",
        "{:.0f}",
    )
    if "ns_runs" in teth:
        row(f"time, Rust pipeline (median of {len(teth['ns_runs'])})", "ns", "{:.0f} ns")
    lines.append(
        f"| time, `filterpy.kalman.KalmanFilter` predict + update, 2 states "
        f"(median of {len(p['filterpy_runs'])}) | **{p['filterpy_ns_per_step'] / 1e3:.1f} µs** "
        "| | the filter alone |"
    )
    if "ratio_filterpy" in p:
        lines.append(
            f"| ratio filterpy / whole Rust pipeline | **{p['ratio_filterpy']:.0f}×** | | |"
        )
    if p.get("error"):
        lines.append(f"| | | | {p['error']} |")
    counts = [d["instructions"] for d in (teth, free) if "instructions" in d]
    if counts:
        met = max(counts) <= 600
        lines += [
            "",
            f"The goal of ≤ 600 is **{'met' if met else 'not met'}** on "
            f"{'both recordings' if met else 'the recording(s) above 600'} "
            f"(largest: {max(counts):.0f}). `dt` is checked once per step, each block "
            "once per step. The hand-written kernels and shortcuts that used to keep the "
            "step short (a table-driven exp, Cephes' tanh, the sliding-mode tracker's "
            "saturation shortcuts, coefficients memoised per step size, finiteness as one "
            "comparison) were deleted (issue 12 §4): the embedded target, a Cortex-M4F in "
            "f32, was within its budget without them (docs/benchmarks_m4.md: its budget "
            "today), and x86 "
            "has no such budget (one cache is back: the detector's low-pass gains per step "
            "length, for the simulator's throughput, section 2). What remains is the "
            "arithmetic of the laws, libm's exp and "
            "tanh, the state's loads and stores, and the register copies of the "
            "two-operand SSE2 encoding (the x86-64-v3 row).",
        ]
    if p.get("top_functions"):
        lines += [
            "",
            "Where the instructions go on the tethered recording (callgrind, exclusive "
            "counts per wheel-step, by source file · function: the blocks are inlined "
            "into `Pipeline::step`, so the file names the block — `smc.rs` the tracker, "
            "`kalman.rs` the filter, `traction.rs` the traction controller, `math.rs` "
            "the shared helpers, exp and tanh, `f64.rs`/`bit.rs` the standard "
            "library's float tests and flag operations):",
            "",
            "| source file · function | instructions |",
            "| --- | ---: |",
        ]
        lines += [f"| `{fn}` | {v:.0f} |" for fn, v in p["top_functions"]]
    return lines


def render(res: dict) -> str:
    """The markdown page of the results."""
    m = res["machine"]
    q = res["quick"]
    lines = [
        "# Benchmarks",
        "",
        "Written by `make bench` (`python benchmarks/bench.py --out docs/benchmarks.md`"
        + (" --quick: small sizes, a smoke test, **not** the figures of record" if q else "")
        + "). Every number below was measured in that one run, on this machine; ratios are "
        "of medians from the same run.",
        "",
        "## Machine",
        "",
        "| | |",
        "| --- | --- |",
        f"| date | {m['date']} |",
        f"| CPU | {m['cpu']} ({m.get('simd', '')}) |",
        f"| cores | {m['cores']} |",
        f"| memory | {m['memory']} |",
        f"| OS | {m['os']}, kernel {m['kernel']} |",
        f"| toolchain | {m['rustc']}; Python {m['python']}, NumPy {m['numpy']}, "
        f"SciPy {m['scipy']}, filterpy {res['deps'].get('filterpy')}, "
        f"MuJoCo {res['deps'].get('mujoco')} |",
        f"| load average (1, 5, 15 min) | {res['load_start']} at the start, "
        f"{res['load_end']} at the end |",
        f"| speed probe (pure-Python loop, ns/iteration) | {res['spin_start']:.1f} at the "
        f"start, {res['spin_end']:.1f} at the end |",
        f"| wall time of this run | {res['wall_s']:.0f} s |",
        "",
        "**Noise.** The machine is small (2 cores) and shared: other jobs run on it, so a "
        "wall-clock figure can move by a factor of 2–3 between runs (compare the load "
        "average and the speed probe above, taken at the start and at the end). Read the "
        "medians and, above all, the ratios: the two "
        "sides of a ratio are measured alternately in the same minutes. A multi-threaded "
        "figure (the Rust batch on 2 cores) suffers more from a busy neighbour than a "
        "single-threaded one (NumPy), so the ratios are conservative when the load "
        "average is above 1. Instruction counts under callgrind do not depend on the "
        "load: they are the stable figure of section 1.",
        "",
    ]
    p = res["pipeline"]
    lines += render_pipeline(p)
    s = res["simulator"]
    r = s["rates"]
    lines += [
        "",
        "## 2. Simulator throughput",
        "",
        f"A batch of **{s['runs']:,} closed-loop runs** of the carpet rig "
        f"(`python/traction/scenarios/carpet.toml`, {s['duration']:g} s each, plant 1 kHz, "
        "output-feedback "
        "tracker at 100 Hz on the quantised encoder angle with a zero-order hold, tether, "
        "2 % grip spread per run). Run-steps per second = plant steps × runs / wall time, "
        f"median of {s['repeats']} repeats (the Rust and NumPy batches alternate).",
        "",
        "What is compared exactly:",
        "",
        "* **Rust lean, ideal sensing** (`traction._native.lean_batch(sensing='ideal')`, "
        "`crates/traction-sim/src/lean.rs`) and **NumPy** (`tests/python/reference_rig.py`) "
        "integrate the same equations — DC motors with Karnopp gearbox friction, the Magic "
        "Formula contact with its tread-deflection state (implicit relaxation), the "
        "tether, Karnopp rolling resistance, semi-implicit Euler — under the same tracker "
        "(eq. 24–29 with integral action and anti-windup) on the same quantised encoder "
        "angle, for the same per-run grips; no accelerometer, no speed filter (the tracker "
        "reads only the encoder). Their summaries agree to "
        f"{max(s['numpy_max_abs_diff'].values()):.1e} (largest absolute difference over "
        "final x, max x, steady and peak tether force, max v/r, α_ss of both wheels and "
        "every run). Rust: all cores (rayon), 8 runs stepped side by side per thread, "
        "μ(κ) from a cubic table (force error ≤ 1e-9·N·D). NumPy: one process, every "
        "array one entry per run.",
        "* **Rust lean, simulated sensors**: the same plus what `simulate` feeds the "
        "controller — the accelerometer on its foam mount with noise, vibration, bias, "
        "resolution (a Gaussian draw per plant step), the accelerometer path and the "
        "augmented Kalman filter of each wheel (bit-identical to `simulate` with the exact "
        "μ and the one-run-at-a-time engine, tested).",
        f"* **Rust simulate**: the recording simulator (`simulate_batch`, {s['simulate_runs']} "
        "runs): both filter variants, detectors, ~100 columns every 10 ms.",
        f"* **solve_ivp**: `scipy.integrate.solve_ivp` (RK45, rtol 1e-6, atol 1e-9) on the "
        "same plant in continuous time (Karnopp as a switched right-hand side), one call "
        f"per 10 ms control interval, {s['ivp_runs']} run(s) in one process; its rate is "
        "the plant-rate steps the runs stand for per second "
        f"({s['ivp_rhs_evals']:,} right-hand-side evaluations for one run); final x "
        f"within {s['ivp_final_x_diff']:.1e} m of the discrete plant's.",
        f"* **MuJoCo**: a comparable MJCF model (`python/traction/bench_mujoco.py`: chassis "
        "on x and z slides, two hinge wheels with motors, damping and frictionloss, a "
        "tendon tether, a frictionless caster, contact friction 0.78), 1 kHz, the same "
        "tracker in Python at 100 Hz around `mj_step(nstep=10)`, "
        f"{s['mujoco_runs']} runs over {s['mujoco_processes']} processes (final x "
        f"{s['mujoco_final_x_mean']:.3f} m vs {s['rust_final_x_mean']:.3f} m for the "
        "discrete plant: comparable, not the same contact).",
        "",
        "| simulator | run-steps/s | × NumPy | × MuJoCo |",
        "| --- | ---: | ---: | ---: |",
    ]
    names = [
        ("native_ideal", "**Rust lean, ideal sensing, built for this CPU**"),
        ("native_ideal_1thread", "Rust lean, ideal sensing, built for this CPU, one thread"),
        ("lean_ideal", "**Rust lean, ideal sensing, Python extension**"),
        ("native_simulated", "Rust lean, simulated sensors + filter, built for this CPU"),
        ("lean_simulated", "Rust lean, simulated sensors + filter, Python extension"),
        ("lean_ideal_exact_mu", f"Rust lean, ideal, exact μ (ablation, {s['ablation_runs']} runs)"),
        ("lean_ideal_reference", "Rust lean, ideal, exact μ, one run at a time (ablation)"),
        ("simulate", "Rust simulate (full record)"),
        ("numpy", f"NumPy, vectorised over {s['runs']:,} runs"),
        ("mujoco", "MuJoCo (comparable model)"),
        ("solve_ivp", "scipy solve_ivp (RK45)"),
    ]
    for key, label in names:
        if key not in r:
            continue
        vn, vm = s["vs_numpy"][key], s["vs_mujoco"][key]
        lines.append(f"| {label} | {_fmt(r[key])} | {vn:.3g} | {vm:.3g} |")
    best = "native_ideal" if "native_ideal" in r else "lean_ideal"
    lines += [
        "",
        f"Goals: ≥ 5× the NumPy batch — **{s['vs_numpy'][best]:.1f}×** "
        f"({'met' if s['vs_numpy'][best] >= 5 else 'not met'}; the Python extension, "
        f"built for baseline x86-64, its plant step picking an AVX2 copy at run time: "
        f"{s['vs_numpy']['lean_ideal']:.1f}×); ≥ 100× MuJoCo — "
        f"**{s['vs_mujoco'][best]:.0f}×** ({'met' if s['vs_mujoco'][best] >= 100 else 'not met'}). "
        '"Built for this CPU": the `lean_batch` program of `crates/traction-bench`, the '
        "same `lean.rs`, compiled with `-C target-cpu=native` (AVX-512 here; NumPy's "
        "ufuncs dispatch to it at run time too)"
        + (f" — {s['native_note']}" if s.get("native_note") else "")
        + "."
        + (
            f" One thread of it runs {s['vs_numpy']['native_ideal_1thread']:.1f}× the "
            f"NumPy batch (one process); the two threads scaled "
            f"{r['native_ideal'] / r['native_ideal_1thread']:.2f}× over one (2 when both "
            "cores are free: below it the other core was busy with other jobs, and the "
            "all-core ratio above moves with it)."
            if "native_ideal_1thread" in r
            else ""
        ),
        "",
        f"![throughput](img/{res['figures']['throughput']})",
        "",
    ]
    w = res["sweeps"]
    ne, nh, ns = w["sweep_shape"]
    e5 = w["alpha_near_exp5"]
    lines += [
        "## 3. Table 2 and a tuning sweep",
        "",
        "| job | runs | wall time |",
        "| --- | ---: | ---: |",
        f"| `traction.thesis.control.run_table2({w['table2_runs'] // 7}, out)` "
        f"(7 rows, recording simulator, metrics, table, figures) | {w['table2_runs']} | "
        f"{w['table2_s']:.1f} s |",
        f"| sweep {ne} ε × {nh} η × {ns} seeds on `python/traction/scenarios/table2.toml`, "
        "lean path "
        f"(simulated sensors + filter, `[controller.slip_velocity]` overridden per run) | "
        f"{w['sweep_runs']:,} | **{w['sweep_s']:.1f} s** ({_fmt(w['sweep_steps_per_s'])} "
        "run-steps/s) |",
        f"| the same sweep with the recording `simulate` (estimated from "
        f"{w['simulate_per_run_s'] * 1e3:.0f} ms per run) | {w['sweep_runs']:,} | "
        f"≈ {w['sweep_simulate_estimate_s']:.0f} s "
        f"({w['sweep_simulate_estimate_s'] / w['sweep_s']:.0f}× longer) |",
        "",
        "The recording simulator also computes the diagnostics that do not act on "
        "the loop (both filter variants, detectors, the controllers' bounds, ~100 "
        "columns every 10 ms); the lean path computes none of them. Of "
        "`run_table2`'s wall time the 77 simulations are now a small part (≈ 0.25 s: "
        "the neighbourhood bound's c(η), a golden-section search, is computed once per "
        "configuration instead of every step); the rest is metrics and figures.",
        "",
        f"ε ∈ [0.5, 10], η ∈ [0.2, 1.5]; α_ss (mean of both wheels, the estimate the "
        f"controller uses, over the last 2 s) ranges from {w['alpha_min']:.2f} to "
        f"{w['alpha_max']:.2f} rad/s; at ε = {e5[0]:.1f}, η = {e5[1]:.2f} it is "
        f"{e5[2]:.2f} rad/s.",
        "",
        f"![sweep](img/{w['figure']})",
        "",
    ]
    lines += render_logs(res["logs"])
    if "fleet" in res:
        lines += _bench_fleet().render(res["fleet"])
    return "\n".join(lines) + "\n"


def _bench_fleet():
    """Section 5 lives in benchmarks/bench_fleet.py (many logs and a large sweep on Ray)."""
    import bench_fleet

    return bench_fleet


def run(out: Path, quick: bool = False, build: bool = True) -> dict:
    """Run every section and write the page to ``out``; return the results."""
    t0 = time.perf_counter()
    res: dict = {"quick": quick, "deps": check_deps()}
    res["machine"] = machine()
    res["load_start"], res["spin_start"] = _loadavg(), _spin_ns()
    out = Path(out)
    img = out.parent / "img"
    with tempfile.TemporaryDirectory(prefix="traction-bench-") as tmp:
        work = Path(tmp)
        sections = [
            ("pipeline", lambda: bench_pipeline(quick, build and not quick, work)),
            ("simulator", lambda: bench_simulator(quick, build and not quick)),
            ("sweeps", lambda: bench_sweeps(quick, img, work)),
            ("logs", lambda: bench_logs(quick, work)),
            ("fleet", lambda: _bench_fleet().run(quick, work / "fleet")),
        ]
        for name, fn in sections:
            t = time.perf_counter()
            print(f"[bench] {name} …", flush=True)
            res[name] = fn()
            print(f"[bench] {name}: {time.perf_counter() - t:.1f} s", flush=True)
    res["figures"] = {
        "throughput": _throughput_figure(res["simulator"], img / "bench_throughput.png")
    }
    res["load_end"], res["spin_end"] = _loadavg(), _spin_ns()
    res["wall_s"] = time.perf_counter() - t0
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render(res), encoding="utf-8")
    return res


def main(argv: list[str] | None = None) -> int:
    """Command line."""
    p = argparse.ArgumentParser(
        prog="python benchmarks/bench.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default="docs/benchmarks.md", help="markdown page to write")
    p.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    p.add_argument("--no-build", action="store_true", help="do not build traction-bench")
    p.add_argument(
        "--section",
        choices=["logs"],
        default=None,
        help="run only this section and replace it in the existing page (the other "
        "sections keep the numbers of their last full run)",
    )
    a = p.parse_args(argv)
    if a.section == "logs":
        out = Path(a.out)
        page = out.read_text(encoding="utf-8")
        with tempfile.TemporaryDirectory(prefix="traction-bench-") as tmp:
            t = time.perf_counter()
            lg = bench_logs(a.quick, Path(tmp))
        m = machine()
        note = (
            f"_Section 4 re-run alone (`python benchmarks/bench.py --section logs`) on "
            f"{m['date']} in {time.perf_counter() - t:.0f} s, load average {_loadavg()}; "
            "the other sections are from the full run dated above._"
        )
        out.write_text(splice_logs(page, lg, note), encoding="utf-8")
        print(f"wrote section 4 of {a.out}")
        return 0
    try:
        run(Path(a.out), quick=a.quick, build=not a.no_build)
    except MissingDependency as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
