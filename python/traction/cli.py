"""``traction`` command line.

Commands
--------
demo      the thesis's estimation experiments (carpet, sand), figures, summary.json
sim       run any scenario file
table2    the thesis's Table 2 (traction controller gains) reproduced
compare   slip-ratio baseline vs slip-velocity traction controller
tune      traction-controller gains for a robot from a simulated gain sweep
faults    fault scenarios (sensor/actuator failures, a lifted wheel)
analyze   traction loss in a real robot log
fit       Magic Formula / tether calibration fits
analyze   a robot log (CSV or ROS 2 bag) through ROBOT.toml: estimates, events, plots, MCAP;
          or many (a directory, glob, manifest): a summary table and HTML reports
sweep     a parameter sweep of a scenario (grid or random), locally or on Ray
fit       Magic Formula to (slip, μ or force) data; tether potentiometer calibration;
          the effective track of a skid-steer robot (fit track)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from traction import _args


def _cmd_demo(a: argparse.Namespace) -> int:
    from traction.thesis.estimation import run_demo

    run_demo(Path(a.out), seeds=range(a.seeds), progress=not a.quiet)
    return 0


def _cmd_sim(a: argparse.Namespace) -> int:
    import json

    from traction import metrics
    from traction._api import load_scenario, simulate
    from traction.thesis import figures

    sc = load_scenario(a.scenario)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    vehicle = sc.resolved.get("vehicle", {}).get("kind", "single_axle") != "single_axle"
    if vehicle and a.log:
        raise ValueError(f"--log {a.log}: robot logs are written for the single-axle rig only")
    run = simulate(sc, a.seed)
    names = list(run)
    import numpy as np

    data = np.column_stack([run[k] for k in names])
    csv = out / f"{sc.name}_seed{a.seed}.csv"
    np.savetxt(csv, data, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
    if vehicle:  # a planar vehicle (traction.vehicle): its own summary, no rig figures
        from traction.vehicle import summary

        s = summary(run, sc.resolved)
        (out / "summary.json").write_text(
            json.dumps(metrics.json_safe({"scenario": sc.source, **s}), indent=1)
        )
        losses = {w: len(v["losses"]) for w, v in s["wheels"].items()}
        print(f"{sc.name} seed {a.seed}: final pose {s['final_pose']}, true losses {losses}")
        print(f"wrote {csv.name} and summary.json to {out}")
        return 0
    m = metrics.estimation_metrics(run, sc.resolved["estimator"]["accel"]["bias_window"])
    (out / "summary.json").write_text(
        json.dumps(metrics.json_safe({"scenario": sc.source, "seed": a.seed, **m}), indent=1)
    )
    variant = sc.resolved["estimator"]["filter"]["variant"]
    figs = figures.estimation_figures(run, m, out, 1, sc.name, variant=variant)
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
    from traction.thesis.control import run_table2

    run_table2(a.runs, Path(a.out), progress=not a.quiet)
    return 0


def _cmd_compare(a: argparse.Namespace) -> int:
    from traction.thesis.control import run_comparison

    run_comparison(a.runs, Path(a.out), progress=not a.quiet)
    return 0


def _cmd_tune(a: argparse.Namespace) -> int:
    from traction import tune

    if a.surface_preset and a.surface_file:
        raise ValueError("--surface-preset and --surface-file: give one of them")
    surface = a.surface_preset or (str(a.surface_file) if a.surface_file else None)
    res = tune.tune(
        a.robot,
        Path(a.out),
        seeds=a.seeds,
        surface=surface,
        alpha_ratio=a.alpha_ratio,
        effort_ratio=a.effort_ratio,
        plot=not a.no_plots,
    )
    print(tune.report(res))
    print(res.snippet(), end="")
    print(res.c_fields(), end="")
    print(
        f"wrote tune.toml, tune_c.txt, tune.csv, tune.json{'' if a.no_plots else ', tune.png'} "
        f"to {a.out}"
    )
    return 0


def _cmd_analyze(a: argparse.Namespace) -> int:
    from traction.analysis import analyze
    from traction.fleet import cli as fleet
    from traction.logs import load_robot

    rc = fleet.analyze_batch(a)  # many runs (a directory, glob, manifest): traction.fleet
    if rc is not None:
        return rc
    robot = load_robot(fleet.single_run_robot(a))
    log = a.log[0] if len(a.log) == 1 else a.log
    if a.truth is not None:  # refuse a --truth that cannot be scored before writing anything
        from traction.evaluation.truth import read_truth

        if robot.truth is None:
            raise ValueError(
                f"argument --truth: {robot.source} has no [truth] table (where the ground "
                "truth is; docs/evaluation.md)"
            )
        if a.truth is not True:
            try:
                read_truth(a.truth, robot, 0)
            except ValueError as err:
                raise ValueError(f"argument --truth: {err}") from None
    try:  # one streamed pass: read, fuse, estimate, write
        res = analyze(log, robot, rate=a.rate, out_dir=Path(a.out), plots=not a.no_plots)
        page = fleet.single_run_extras(res, Path(a.out))
    except OSError as err:
        raise ValueError(f"cannot write the results to {str(a.out)!r}: {err}") from None
    print(res.summary())
    print(f"  {page.name}")
    if a.truth is not None:  # after the estimation, apart from it: nothing reaches the estimator
        from traction.evaluation import evaluate, write_evaluation

        ev = evaluate(res, None if a.truth is True else a.truth)
        try:
            paths = write_evaluation(ev, Path(a.out), plots=not a.no_plots)
        except OSError as err:
            raise ValueError(f"cannot write the evaluation to {a.out!r}: {err}") from None
        print()
        print(ev.summary())
        print(f"wrote {', '.join(p.name for p in paths.values())} to {a.out}")
    return 0


def _cmd_fit_track(a: argparse.Namespace) -> int:
    from traction.evaluation import fit_track_log, write_track_fit
    from traction.logs import load_robot

    if a.robot is None:
        raise ValueError("traction fit track needs --robot ROBOT.toml")
    if not a.min_yaw_rate > 0:
        raise ValueError(f"--min-yaw-rate {a.min_yaw_rate!r}: allowed > 0 [rad/s]")
    robot = load_robot(a.robot)
    fit = fit_track_log(
        a.data if len(a.data) > 1 else a.data[0], robot, min_yaw_rate=a.min_yaw_rate
    )
    try:
        paths = write_track_fit(fit, Path(a.out))
    except OSError as err:
        raise ValueError(f"cannot write the results to {a.out!r}: {err}") from None
    print(fit.summary())
    print(fit.toml(), end="")
    print(f"wrote {', '.join(p.name for p in paths.values())} to {a.out}")
    return 0


def _cmd_fit(a: argparse.Namespace) -> int:
    from traction import fit

    if a.kind == "track":
        return _cmd_fit_track(a)
    if a.robot is not None:
        raise ValueError(f"--robot does not apply to `traction fit {a.kind}`")
    if len(a.data) != 1:
        raise ValueError(f"`traction fit {a.kind}` takes one DATA file, got {len(a.data)}")
    try:
        a.data = _args.input_file(str(a.data[0]))
    except argparse.ArgumentTypeError as err:
        raise ValueError(f"argument data: {err}") from None

    slip_opts = {
        "--slip-column": a.slip_column,
        "--mu-column": a.mu_column,
        "--force-column": a.force_column,
        "--normal-load": a.normal_load,
    }
    tether_opts = {
        "--load-unit": a.load_unit != "N",
        "--displacement-unit": a.displacement_unit != "m",
    }
    wrong = [k for k, v in (slip_opts if a.kind == "tether" else tether_opts).items() if v]
    if wrong:
        raise ValueError(f"{', '.join(wrong)} do(es) not apply to `traction fit {a.kind}`")
    if a.kind == "slip":
        res = fit.fit_slip_table(
            a.data,
            slip_column=a.slip_column,
            mu_column=a.mu_column,
            force_column=a.force_column,
            normal_load=a.normal_load,
            wheel=a.wheel,
        )
        paths = fit.write_slip_fit(res, Path(a.out))
    else:
        res = fit.fit_tether_table(
            a.data, load_unit=a.load_unit, displacement_unit=a.displacement_unit
        )
        paths = fit.write_tether_fit(res, Path(a.out))
    print(res.summary())
    print(f"wrote {', '.join(p.name for p in paths.values())} to {a.out}")
    return 0


def _paragraphs(text: str) -> str:
    """Wrap each line of ``text`` (a paragraph) for a RawDescriptionHelpFormatter."""
    import textwrap

    return "\n\n".join(textwrap.fill(par, 79) for par in text.split("\n"))


def _add_analyze_fit(sub) -> None:
    an = sub.add_parser(
        "analyze",
        help="analyse a robot log (CSV or ROS 2 bag): slip velocity, traction-loss events",
        description=_paragraphs(
            "Read a robot log through ROBOT.toml, fuse its streams by time, run the "
            "estimator per wheel (speed filter -> slip velocity alpha = omega - v/r -> detector) "
            "and report the traction-loss events. Writes to --out: estimates_<wheel>.csv and "
            ".parquet (time [s], omega_meas, omega_hat, v_over_r, alpha [rad/s], alpha_dot "
            "[rad/s^2], state 0 grip/1 losing/2 pure slip/3 recovering, flags, input, ...), "
            "events.json, traction.mcap (traction_msgs/msg/WheelSlip on /traction/<wheel>/slip, "
            "same clock as the log), report.json and wheel_<wheel>.png; prints the read report "
            "(every sample read, used, rejected and why) and the events.\n"
            "It streams in one pass (read, fuse, estimate, write chunk by chunk): memory does "
            "not grow with the length of the log. A sample stamped more than [log] "
            "reorder_window (default 1 s) before the newest one read before it is rejected "
            "and counted; later ones are sorted in.\n"
            "Many runs (directories searched for bags and CSV runs, globs, manifests with a run "
            "per line): each run gets a folder under --out with the files above and "
            "report.html; the batch writes summary.parquet|csv (a row per run x wheel x event), "
            "runs.json and report.html (traction.fleet). Runs go in parallel (--engine, --jobs); "
            "a failed run is listed with its error (exit status 1), complete runs are reused "
            "(--force redoes them)."
        ),
        epilog="examples:\n"
        "  traction analyze run.csv --robot ROBOT.toml\n"
        "  traction analyze run_bag/ --robot ROBOT.toml --out out/run\n"
        "  traction analyze ICE_pro_02.csv ICE_imu_02.csv --robot examples/borealtc/ROBOT.toml\n"
        "  traction analyze logs/ --out out/fleet             # every run below logs/\n"
        "  traction analyze 'logs/**/*.mcap' runs.txt --engine ray --address auto",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    an.add_argument(
        "log",
        nargs="+",
        type=_args.log_or_runs,
        help="CSV file(s) sharing one time base, or one ROS 2 bag (directory with "
        "metadata.yaml, .mcap or .db3); or many runs: directories searched for logs, "
        "globs, manifests (.txt: a run per line), several bags",
    )
    an.add_argument(
        "--robot",
        default=None,
        type=_args.text_file,
        help="ROBOT.toml describing the robot and the log (default: <log>.robot.toml next "
        "to each log, or a robot.toml in its folder)",
    )
    an.add_argument(
        "--out",
        default="out/analyze",
        type=_args.output_dir,
        help="output directory (default out/analyze)",
    )
    an.add_argument(
        "--rate",
        type=_args.positive(1e6, "Hz"),
        default=None,
        help="uniform timeline rate [Hz] (default: the stamps of the fastest stream)",
    )
    an.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")
    an.add_argument(
        "--truth",
        nargs="?",
        const=True,
        type=_args.log_path,
        default=None,
        metavar="FILE",
        help="also score the estimates against the ground truth that ROBOT.toml [truth] "
        "describes (in the log itself, or in FILE): evaluation.json, truth.csv, "
        "evaluation_<wheel>.png (docs/evaluation.md); one run only",
    )
    from traction.fleet.cli import add_batch_options, add_sweep_parser

    add_batch_options(an)  # many runs: --engine, --jobs, --address, --force, --quiet
    an.set_defaults(func=_cmd_analyze)
    add_sweep_parser(sub)

    fi = sub.add_parser(
        "fit",
        help="fit the Magic Formula to slip data, or the tether potentiometer calibration",
        description=_paragraphs(
            "traction fit slip DATA: least-squares fit of Pacejka's Magic Formula "
            "mu = D sin(C atan(B k - E (B k - atan B k))) to (slip, mu) or (slip, force) rows; "
            "reports B, C, D, E with standard errors (covariance s^2 (J^T J)^-1) and writes "
            "magic_formula.json, magic_formula.toml ([surface] snippet) and magic_formula.png.\n"
            "traction fit tether DATA: the tether potentiometer calibration (thesis 3.6.3) from "
            "(volts, displacement, load) rows: displacement per volt (linear through 0) and the "
            "parabolic force profile F = c0 + c1 x + c2 x^2 (and vs volts); writes tether.toml "
            "(the [tether] table of a scenario file), tether.json and tether.png.\n"
            "traction fit track LOG... --robot ROBOT.toml: the effective track b_eff of a "
            "skid-steer robot, from the gyro yaw rate against r(omega_right - omega_left) while "
            "it turns (robust regression through the origin, block-bootstrap standard error); "
            "the wheel latency (the lag that best aligns the gyro with the wheels' yaw rate) "
            "and, with a 3-axis IMU, the IMU's position (its lever arm, by least squares); "
            "writes track.toml (a [vehicle] snippet), track.json, track.png."
        ),
        epilog="DATA is a CSV file with a header line.\n"
        "  slip:   columns slip [-] and mu [-], or slip and force [N] with --normal-load N;\n"
        "          a `traction sim` CSV works as is: truth.<wheel>.contact_slip and\n"
        "          truth.<wheel>.mu (--wheel right|left) are used when slip/mu are absent.\n"
        "  tether: columns volts [V], displacement [m] (--displacement-unit mm), load [N]\n"
        "          (--load-unit kg for hung masses).\n"
        "examples:\n"
        "  traction fit slip out/sim/carpet_seed0.csv --wheel right\n"
        "  traction fit slip tyre.csv --force-column Fx --normal-load 14.9\n"
        "  traction fit tether calibration.csv --load-unit kg --displacement-unit mm\n"
        "  traction fit track run.csv --robot examples/drive/ROBOT.toml",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    fi.add_argument("kind", choices=("slip", "tether", "track"), help="what to fit")
    fi.add_argument(
        "data",
        nargs="+",
        type=_args.log_path,
        help="CSV table (columns: see below); track: the log (as analyze)",
    )
    fi.add_argument(
        "--robot", default=None, type=_args.text_file, help="track: ROBOT.toml of the log"
    )
    fi.add_argument(
        "--min-yaw-rate",
        type=_args.positive(100.0, "rad/s"),
        default=0.1,
        help="track: steps turning at least this fast are used [rad/s] (default 0.1)",
    )
    fi.add_argument(
        "--out", default="out/fit", type=_args.output_dir, help="output directory (default out/fit)"
    )
    fi.add_argument("--slip-column", type=_args.name, help="slip column (default slip)")
    fi.add_argument("--mu-column", type=_args.name, help="friction coefficient column (default mu)")
    fi.add_argument("--force-column", type=_args.name, help="longitudinal force column [N]")
    fi.add_argument(
        "--normal-load",
        type=_args.positive(1e6, "N"),
        default=None,
        help="normal load [N] to turn force into mu",
    )
    fi.add_argument(
        "--wheel",
        default="right",
        type=_args.name,
        help="wheel of a `traction sim` CSV (default right)",
    )
    fi.add_argument(
        "--load-unit", choices=("N", "kg"), default="N", help="tether: unit of load (default N)"
    )
    fi.add_argument(
        "--displacement-unit",
        choices=("m", "mm"),
        default="m",
        help="tether: unit of displacement (default m)",
    )
    fi.set_defaults(func=_cmd_fit)


def _cmd_faults(a: argparse.Namespace) -> int:
    from traction.thesis.faults import run_faults

    run_faults(Path(a.out), seed=a.seed, progress=not a.quiet)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (documented in the README)."""
    p = _args.Parser(
        prog="traction",
        description="Traction estimation and control for low-speed wheeled robots "
        "(wheel slip velocity α = ω − v/r).",
    )
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="the thesis's carpet and sand estimation experiments")
    d.add_argument(
        "--out",
        default="out/demo",
        type=_args.output_dir,
        help="output directory (default out/demo)",
    )
    d.add_argument(
        "--seeds",
        type=_args.count(),
        default=11,
        help=f"seeds 0..N-1 per scenario, N in [1, {_args.MAX_RUNS}] (default 11)",
    )
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_cmd_demo)
    s = sub.add_parser("sim", help="simulate a scenario file")
    s.add_argument(
        "scenario",
        type=_args.scenario,
        help="scenario .toml (or a shipped name: carpet, sand, ...)",
    )
    s.add_argument(
        "--seed", type=_args.seed, default=0, help="random seed in [0, 2^64) (default 0)"
    )
    s.add_argument(
        "--out", default="out/sim", type=_args.output_dir, help="output directory (default out/sim)"
    )
    s.add_argument(
        "--log",
        choices=("csv", "rosbag"),
        help="also write the run as a robot would log it (CSV or a ROS 2 bag)",
    )
    s.set_defaults(func=_cmd_sim)
    t = sub.add_parser("table2", help="the thesis's Table 2 (traction controller gains)")
    t.add_argument(
        "--runs", type=_args.count(), default=11, help="seeded runs per row (default 11)"
    )
    t.add_argument("--out", default="out/table2", type=_args.output_dir, help="output directory")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_table2)
    c = sub.add_parser("compare", help="slip-ratio baseline vs slip-velocity controller")
    c.add_argument("--runs", type=_args.count(), default=11, help="seeded runs (default 11)")
    c.add_argument("--out", default="out/compare", type=_args.output_dir, help="output directory")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_compare)
    tu = sub.add_parser(
        "tune",
        help="traction-controller gains for a robot (a simulated gain sweep)",
        description=_paragraphs(
            "Build the tethered pull test of a robot described in the scenario format "
            "(ROBOT: [robot], [motor], [timing], [sensors], [surface], optionally "
            "[controller] with the tracker; e.g. robot2/pull), sweep the slip-velocity "
            "controller's engagement_ratio, eta, smoothing and release on the lean batch engine, "
            "and write the point with the largest steady pull whose slip and effort stay "
            "within the bounds: tune.toml ([controller.slip_velocity]), tune_c.txt (C-ABI "
            "fields), tune.csv, tune.json, tune.png (docs/control.md, tuning guide)."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    tu.add_argument("robot", type=_args.scenario, help="robot description (.toml or shipped name)")
    tu.add_argument(
        "--surface-preset", choices=("carpet", "sand"), help="replace [surface] with a preset"
    )
    tu.add_argument(
        "--surface-file",
        type=_args.text_file,
        help="a TOML file with [surface] (e.g. traction fit slip's magic_formula.toml)",
    )
    tu.add_argument(
        "--seeds", type=_args.count(1, 64), default=8, help="seeded runs per point (default 8)"
    )
    tu.add_argument(
        "--alpha-ratio",
        type=_args.positive(1.0, ""),
        default=0.45,
        help="bound on the slip, x the tracker alone's (default 0.45)",
    )
    tu.add_argument(
        "--effort-ratio",
        type=_args.positive(100.0, ""),
        default=2.0,
        help="bound on the effort sum|du|, x the tracker alone's (default 2)",
    )
    tu.add_argument("--out", default="out/tune", type=_args.output_dir, help="output directory")
    tu.add_argument("--no-plots", action="store_true", help="do not write tune.png")
    tu.set_defaults(func=_cmd_tune)
    fl = sub.add_parser("faults", help="fault scenarios: sensor/actuator failures, a lifted wheel")
    fl.add_argument("--out", default="out/faults", type=_args.output_dir, help="output directory")
    fl.add_argument(
        "--seed", type=_args.seed, default=0, help="random seed in [0, 2^64) (default 0)"
    )
    fl.add_argument("--quiet", action="store_true", help="no progress bar")
    fl.set_defaults(func=_cmd_faults)
    _add_analyze_fit(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad input, 1 an I/O error)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # a bad argument (one line printed: _args.Parser), or --help
        return int(exc.code or 0)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # ScenarioError, LogError, RobotConfigError subclass ValueError
        print(f"traction {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"traction {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # reading or writing failed (disk full, permissions, ...)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"traction {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
