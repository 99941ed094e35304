"""``traction`` command line.

Commands
--------
demo      the thesis's estimation experiments (carpet, sand), figures, summary.json
sim       run any scenario file
table2    the thesis's Table 2 (traction controller gains) reproduced
compare   slip-ratio baseline vs slip-velocity traction controller
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_demo(a: argparse.Namespace) -> int:
    from traction.experiments import run_demo

    run_demo(Path(a.out), seeds=range(a.seeds), progress=not a.quiet)
    return 0


def _cmd_sim(a: argparse.Namespace) -> int:
    import json

    from traction import metrics, plots
    from traction._api import load_scenario, simulate
    from traction.experiments import _clean

    sc = load_scenario(a.scenario)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    run = simulate(sc, a.seed)
    names = list(run)
    import numpy as np

    data = np.column_stack([run[k] for k in names])
    csv = out / f"{sc.name}_seed{a.seed}.csv"
    np.savetxt(csv, data, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
    m = metrics.run_metrics(run, sc.resolved["estimator"]["accel"]["bias_window"])
    (out / "summary.json").write_text(
        json.dumps(_clean({"scenario": sc.source, "seed": a.seed, **m}), indent=1)
    )
    variant = sc.resolved["estimator"]["filter"]["variant"]
    figs = plots.estimation_figures(run, m, out, 1, sc.name, variant=variant)
    if a.log:
        from traction.logs import writers

        robot = writers.sim_robot_config(sc.resolved)
        if a.log == "csv":
            path = writers.write_sim_log_csv(out / f"{sc.name}_seed{a.seed}_log.csv", run, robot)
        else:
            path = writers.write_sim_log_bag(out / f"{sc.name}_seed{a.seed}_bag", run, robot)
        print(f"robot log: {path}")
    w = m["wheels"]["right"][variant]
    print(
        f"{sc.name} seed {a.seed}: t1={w['t1']} t2={w['t2']} true onset={w['true_onset']} "
        f"steady force={m['steady_force_n']:.2f} N "
        f"steady x={1e3 * m['steady_displacement_m']:.1f} mm"
    )
    print(f"wrote {csv.name}, summary.json and {len(figs)} figures to {out}")
    return 0


def _cmd_table2(a: argparse.Namespace) -> int:
    from traction.control_experiments import run_table2

    run_table2(a.runs, Path(a.out), progress=not a.quiet)
    return 0


def _cmd_compare(a: argparse.Namespace) -> int:
    from traction.control_experiments import run_comparison

    run_comparison(a.runs, Path(a.out), progress=not a.quiet)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (documented in the README)."""
    p = argparse.ArgumentParser(
        prog="traction",
        description="Traction estimation and control for low-speed wheeled robots "
        "(wheel slip velocity α = ω − v/r).",
    )
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="the thesis's carpet and sand estimation experiments")
    d.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    d.add_argument("--seeds", type=int, default=11, help="seeds 0..N-1 per scenario (default 11)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_cmd_demo)
    s = sub.add_parser("sim", help="simulate a scenario file")
    s.add_argument("scenario", help="scenario .toml (or a shipped name: carpet, sand, ...)")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    s.add_argument("--out", default="out/sim", help="output directory (default out/sim)")
    s.add_argument(
        "--log",
        choices=("csv", "rosbag"),
        help="also write the run as a robot would log it (CSV or a ROS 2 bag)",
    )
    s.set_defaults(func=_cmd_sim)
    t = sub.add_parser("table2", help="the thesis's Table 2 (traction controller gains)")
    t.add_argument("--runs", type=int, default=11, help="seeded runs per row (default 11)")
    t.add_argument("--out", default="out/table2", help="output directory")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_table2)
    c = sub.add_parser("compare", help="slip-ratio baseline vs slip-velocity controller")
    c.add_argument("--runs", type=int, default=11, help="seeded runs (default 11)")
    c.add_argument("--out", default="out/compare", help="output directory")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_compare)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # ScenarioError, LogError, RobotConfigError subclass ValueError
        print(f"traction {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"traction {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
