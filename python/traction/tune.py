"""``traction tune ROBOT.toml``: traction-controller gains for a robot, from a gain sweep
in simulation (issue 14 §4).

The robot is described in the simulator's scenario format (the file ``traction sim``
runs; ``scenarios/robot2/pull.toml`` is a complete example): ``[robot]`` (mass, wheel
radius, load on the drive wheels, rolling resistance), ``[motor]`` (K, back-EMF,
friction, J, voltage limit, at the wheel), ``[timing]`` (control and plant rates),
``[sensors]`` (encoder counts, accelerometer), ``[surface]`` (a preset and/or the Magic
Formula B, C, D, E, e.g. the ``magic_formula.toml`` of ``traction fit slip``) and
optionally ``[controller]`` (the tracker and its gains; the traction controller's
table is what is tuned) and ``[estimator]``.

The test is a tethered pull (the thesis's Sec. 3.6 / 4.4 set-up), taken from the file
when it has one (``[tether]``, ``[reference]``, ``timing.duration``), else built
from the robot:

* tether: a spring ``F = 3 N + k·x`` with ``k = m·g·drive_load_fraction / 0.2 m`` (the
  drive wheels' weight, a pull no tyre exceeds (μ ≤ 1), is reached at 0.2 m), damping
  10 N·s/m;
* reference: rest 1 s, then a 2 s ramp to half the wheel's free speed,
  ``ω = 0.5·K·u_max/B`` (B = viscous + K·back-EMF);
* 8 s long; the steady values are the last 2 s.

Each gain point (engagement slip ratio κ*, robust gain η, low-pass T_ν and its
release T_r of ``[controller.slip_velocity]``; the scales a, ε, Ĵ_s stay derived from
the wheel)
runs ``--seeds`` seeded runs on the lean batch engine (``traction._native.lean_batch``),
as does the tracker alone (``traction = "none"``). A point is *feasible* when, on the
seed means, the slip over the last 2 s is at most ``--alpha-ratio`` (default 0.45) × the
tracker alone's, the effort (total variation of the applied voltage, Σ|Δu|, mean of
the two wheels) at most ``--effort-ratio`` (default 2) × the tracker alone's, and every
command stayed within the voltage limit; the chosen point is the feasible one with the
largest steady tether pull (ties: the smaller effort). Written to ``--out``:
``tune.toml`` (the ``[controller.slip_velocity]`` snippet), ``tune_c.txt`` (the same
as ``tr_slip_velocity_config`` field assignments), ``tune.csv`` (every point),
``tune.json`` and ``tune.png`` (the sweep).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from traction import _native, _toml
from traction._api import ScenarioError, load_scenario

__all__ = [
    "ETA",
    "RATIOS",
    "RELEASE",
    "SMOOTHING",
    "Point",
    "TuneResult",
    "evaluate",
    "robot_rig",
    "sweep",
    "tune",
]

#: Engagement slip ratios κ* swept [-].
RATIOS = (0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.5, 0.75, 1.0)
#: Robust gains η swept [-].
ETA = (0.7, 0.85, 1.0, 1.2)
#: Low-pass time constants T_ν swept [s].
SMOOTHING = (0.1, 0.2, 0.4, 0.8)
#: Release time constants T_r swept [s] (0: symmetric, T_r = T_ν).
RELEASE = (0.0, 1.0, 2.0)
#: The drive wheels' weight is reached at this tether stretch [m] (a built tether).
TETHER_REACH = 0.2
G = 9.80665
#: The slip-velocity fields a tuned point sets.
TUNED = ("engagement_ratio", "eta", "smoothing", "release")


@dataclass
class Point:
    """One gain point's seed means (and standard deviations over the seeds)."""

    engagement_ratio: float
    eta: float
    smoothing: float
    release: float
    alpha: float
    alpha_std: float
    pull: float
    pull_std: float
    effort: float
    effort_std: float
    max_voltage: float
    feasible: bool = False

    def fields(self) -> dict:
        """The ``[controller.slip_velocity]`` fields of this point."""
        return {k: float(getattr(self, k)) for k in TUNED}


@dataclass
class TuneResult:
    """What :func:`tune` found."""

    source: str
    off: dict
    points: list[Point]
    best: Point | None
    limits: dict
    seeds: int
    wall_s: float
    rig: dict = field(default_factory=dict)

    def snippet(self) -> str:
        """The ``[controller.slip_velocity]`` TOML snippet of the chosen point."""
        if self.best is None:
            return "# no feasible point: see tune.csv\n"
        b = self.best
        off = self.off
        head = (
            f"# traction tune {self.source}: steady pull {b.pull:.2f} N (tracker alone "
            f"{off['pull']:.2f} N), slip {b.alpha:.2f} rad/s ({b.alpha / off['alpha']:.2f} "
            f"x alone), effort {b.effort:.1f} V ({b.effort / off['effort']:.2f} x alone), "
            f"{self.seeds} seeds\n"
        )
        return head + _toml.dumps({"controller": {"slip_velocity": b.fields()}})

    def c_fields(self) -> str:
        """The chosen point as ``tr_slip_velocity_config`` assignments (C)."""
        if self.best is None:
            return "/* no feasible point: see tune.csv */\n"
        lines = [f"/* traction tune {self.source} (traction.h, tr_pipeline_config cfg) */"]
        for k, v in self.best.fields().items():
            lines.append(f"cfg.slip_velocity.{k} = {v!r};")
        lines.append("cfg.traction = TR_TRACTION_SLIP_VELOCITY;")
        return "\n".join(lines) + "\n"


def robot_rig(robot: str | Path, surface: str | None = None) -> tuple[dict, dict]:
    """The tethered pull test of a robot description (module docstring).

    Parameters
    ----------
    robot : str or path
        A scenario-format TOML file, or a shipped scenario's name (``robot2/pull``).
    surface : str, optional
        ``"carpet"`` or ``"sand"`` (a preset, replacing the file's ``[surface]``), or a
        TOML file with a ``[surface]`` table (``traction fit slip``'s
        ``magic_formula.toml``: its keys override the file's).

    Returns
    -------
    (dict, dict)
        The scenario document of the test, and what was built for it (``tether``,
        ``reference``, ``duration``: "file" or the built values).

    Raises
    ------
    ScenarioError
        The file or the surface does not load (the message names it and the field).
    """
    sc = load_scenario(robot if isinstance(robot, Path) else str(robot))
    doc = _toml.loads(sc.text)
    res = sc.resolved
    built: dict = {}
    if surface is not None:
        if surface in ("carpet", "sand"):
            doc["surface"] = {"preset": surface}
        else:
            p = Path(surface)
            try:
                over = _toml.loads(p.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError) as err:
                raise ScenarioError(
                    f"--surface {surface}: cannot read a TOML file: {err}"
                ) from None
            if not isinstance(over.get("surface"), dict):
                raise ScenarioError(
                    f"--surface {surface}: no [surface] table (allowed: carpet, sand, or a "
                    "TOML file with [surface], e.g. traction fit slip's magic_formula.toml)"
                )
            doc["surface"] = {**doc.get("surface", {}), **over["surface"]}
        built["surface"] = surface
    if "tether" not in doc:
        r = res["robot"]
        k = r["mass"] * G * r["drive_load_fraction"] / TETHER_REACH
        doc["tether"] = {"enabled": True, "coefficients": [3.0, k, 0.0], "damping": 10.0}
        built["tether"] = doc["tether"]
    if "reference" not in doc:
        m = res["motor"]
        b = m["viscous"] + m["torque_per_volt"] * m["back_emf"]
        free = m["torque_per_volt"] * m["voltage_limit"] / b if b > 0 else 10.0
        target = 0.5 * free
        doc["reference"] = {"start": 1.0, "ramp_rate": target / 2.0, "target": target}
        built["reference"] = doc["reference"]
    if "duration" not in doc.get("timing", {}):
        doc.setdefault("timing", {})["duration"] = 8.0
        built["duration"] = 8.0
    ctrl = doc.setdefault("controller", {})
    ctrl.pop("traction", None)
    ctrl.pop("slip_velocity", None)
    for w in ("left", "right"):
        if isinstance(ctrl.get(w), dict):
            ctrl[w].pop("slip_velocity", None)
    # The test must load as it will run (the surface or a built table may be wrong).
    load_scenario(_toml.dumps(doc), source=f"{sc.source} (tune test)")
    return doc, built


def _with_traction(doc: dict, kind: str, fields: dict | None = None) -> str:
    d = json.loads(json.dumps(doc))
    c = d.setdefault("controller", {})
    c["traction"] = kind
    if fields:
        c.setdefault("slip_velocity", {}).update(fields)
    return _toml.dumps(d)


def _means(r: dict, lo: int, hi: int) -> dict:
    a = 0.5 * (r["alpha_ss_right"][lo:hi] + r["alpha_ss_left"][lo:hi])
    e = 0.5 * (r["effort_tv_right"][lo:hi] + r["effort_tv_left"][lo:hi])
    f = r["steady_force"][lo:hi]
    u = np.maximum(r["max_voltage_right"][lo:hi], r["max_voltage_left"][lo:hi])
    finite = all(np.all(np.isfinite(r[k][lo:hi])) for k in r if k != "wall_s")
    return {
        "alpha": float(np.mean(a)),
        "alpha_std": float(np.std(a)),
        "pull": float(np.mean(f)),
        "pull_std": float(np.std(f)),
        "effort": float(np.mean(e)),
        "effort_std": float(np.std(e)),
        "max_voltage": float(np.max(u)) if finite else math.inf,
    }


def evaluate(
    doc: dict, seeds: Sequence[int], points: Sequence[dict], traction: str = "slip_velocity"
) -> list[dict]:
    """Seed means of each point (dicts of :data:`TUNED` fields) on the lean batch.

    One batch for all points (every run on all cores). Returns per point ``alpha``
    (α̂ over the last 2 s, mean of both wheels [rad/s]), ``pull`` (tether force over the
    last 2 s [N]), ``effort`` (Σ|Δu| [V], mean of both wheels), their ``*_std`` over
    the seeds, and ``max_voltage`` (largest |u| of any run [V]; inf if a number was
    not finite).
    """
    if not points:
        return []
    base = _with_traction(doc, traction, {} if traction == "none" else points[0])
    n = len(seeds)
    cols = {k: [p[k] for p in points for _ in seeds] for k in TUNED}
    kw = {} if traction == "none" else {k: cols[k] for k in TUNED}
    r = _native.lean_batch(base, [int(s) for p in points for s in seeds], **kw)
    return [_means(r, i * n, (i + 1) * n) for i in range(len(points))]


def sweep(
    doc: dict,
    seeds: Sequence[int],
    ratios: Sequence[float] = RATIOS,
    etas: Sequence[float] = ETA,
    smoothing: Sequence[float] = SMOOTHING,
    release: Sequence[float] = RELEASE,
) -> tuple[dict, list[Point]]:
    """The tracker alone and every gain point of the grid (seed means)."""
    off = evaluate(doc, seeds, [dict.fromkeys(TUNED, 1.0)], traction="none")[0]
    grid = [
        {"engagement_ratio": k, "eta": e, "smoothing": t, "release": r}
        for k, e, t, r in itertools.product(ratios, etas, smoothing, release)
    ]
    ms = evaluate(doc, seeds, grid)
    return off, [Point(**g, **m) for g, m in zip(grid, ms, strict=True)]


def tune(
    robot: str | Path,
    out: Path,
    seeds: int = 8,
    surface: str | None = None,
    alpha_ratio: float = 0.45,
    effort_ratio: float = 2.0,
    plot: bool = True,
) -> TuneResult:
    """Sweep, choose and write (module docstring). Returns the :class:`TuneResult`."""
    t0 = time.perf_counter()
    doc, built = robot_rig(robot, surface)
    off, points = sweep(doc, range(seeds))
    limit = float(load_scenario(_toml.dumps(doc)).resolved["motor"]["voltage_limit"])
    for p in points:
        p.feasible = (
            p.alpha <= alpha_ratio * off["alpha"]
            and p.effort <= effort_ratio * off["effort"]
            and p.max_voltage <= limit
        )
    ok = [p for p in points if p.feasible]
    best = max(ok, key=lambda p: (p.pull, -p.effort)) if ok else None
    res = TuneResult(
        source=str(robot),
        off=off,
        points=points,
        best=best,
        limits={"alpha_ratio": alpha_ratio, "effort_ratio": effort_ratio, "voltage": limit},
        seeds=seeds,
        wall_s=0.0,
        rig=built,
    )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tune.toml").write_text(res.snippet(), encoding="utf-8")
    (out / "tune_c.txt").write_text(res.c_fields(), encoding="utf-8")
    with (out / "tune.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        names = list(Point.__dataclass_fields__)
        w.writerow(names)
        for p in points:
            w.writerow([getattr(p, k) for k in names])
    if plot:
        _figure(res, out / "tune.png")
    res.wall_s = time.perf_counter() - t0
    summary = {
        "source": res.source,
        "seeds": seeds,
        "limits": res.limits,
        "built": built,
        "off": off,
        "best": None if best is None else best.__dict__,
        "feasible": len(ok),
        "points": len(points),
        "wall_s": res.wall_s,
    }
    (out / "tune.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    return res


def _figure(res: TuneResult, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    off = res.off
    pts = res.points
    fig, ax = plt.subplots(1, 2, figsize=(13, 5.2))
    x = np.array([p.effort / off["effort"] for p in pts])
    y = np.array([p.pull for p in pts])
    c = np.array([p.alpha / off["alpha"] for p in pts])
    sc = ax[0].scatter(x, y, c=c, cmap="viridis", s=22, vmin=0, vmax=1)
    feas = np.array([p.feasible for p in pts])
    ax[0].scatter(
        x[feas], y[feas], facecolors="none", edgecolors="k", s=60, lw=0.8, label="feasible"
    )
    ax[0].axvline(
        res.limits["effort_ratio"], color="tab:red", ls="--", lw=0.8, label="effort bound"
    )
    ax[0].axhline(off["pull"], color="gray", ls=":", lw=1, label="tracker alone")
    ax[0].scatter([1.0], [off["pull"]], marker="s", color="gray", s=50)
    if res.best is not None:
        b = res.best
        ax[0].scatter(
            [b.effort / off["effort"]],
            [b.pull],
            marker="*",
            color="tab:red",
            s=220,
            zorder=5,
            label="chosen",
        )
    fig.colorbar(sc, ax=ax[0], label="slip / tracker alone's [-]")
    ax[0].set_xlabel("effort Σ|Δu| / tracker alone's [-]")
    ax[0].set_ylabel("steady pull (last 2 s) [N]")
    ax[0].set_title("every gain point (seed means)")
    ax[0].legend(fontsize=8, loc="lower right")
    # The chosen η and T_r (or the defaults): pull over (κ*, T_ν), infeasible crossed.
    eta = res.best.eta if res.best is not None else 1.0
    rel = res.best.release if res.best is not None else 2.0
    ks = sorted({p.engagement_ratio for p in pts})
    ts = sorted({p.smoothing for p in pts})
    grid = np.full((len(ts), len(ks)), np.nan)
    mine = [p for p in pts if p.eta == eta and p.release == rel]
    for p in mine:
        grid[ts.index(p.smoothing), ks.index(p.engagement_ratio)] = p.pull
    im = ax[1].imshow(grid, origin="lower", aspect="auto", cmap="magma")
    for p in mine:
        if not p.feasible:
            ax[1].text(
                ks.index(p.engagement_ratio),
                ts.index(p.smoothing),
                "×",
                ha="center",
                va="center",
                color="w",
                fontsize=11,
            )
    if res.best is not None:
        ax[1].scatter(
            [ks.index(res.best.engagement_ratio)],
            [ts.index(res.best.smoothing)],
            marker="*",
            color="tab:cyan",
            s=220,
        )
    ax[1].set_xticks(range(len(ks)), [f"{k:g}" for k in ks])
    ax[1].set_yticks(range(len(ts)), [f"{t:g}" for t in ts])
    ax[1].set_xlabel("engagement slip ratio κ* [-]")
    ax[1].set_ylabel("low-pass on ν, T_ν [s]")
    ax[1].set_title(f"steady pull at η = {eta:g}, T_r = {rel:g} s (× = outside the bounds)")
    fig.colorbar(im, ax=ax[1], label="steady pull [N]")
    fig.suptitle(
        f"traction tune {res.source}: tracker alone {off['pull']:.1f} N, "
        f"slip {off['alpha']:.2f} rad/s, effort {off['effort']:.0f} V"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def report(res: TuneResult) -> str:
    """The terminal summary of a tune."""
    off = res.off
    lines = [
        f"traction tune {res.source}: {len(res.points)} gain points x {res.seeds} seeds "
        f"+ the tracker alone, {res.wall_s:.1f} s",
        f"  tracker alone: pull {off['pull']:.2f} N, slip {off['alpha']:.2f} rad/s, "
        f"effort {off['effort']:.1f} V",
    ]
    if res.rig:
        lines.append(f"  test built from the robot: {json.dumps(res.rig)}")
    n_ok = sum(p.feasible for p in res.points)
    lines.append(
        f"  bounds: slip <= {res.limits['alpha_ratio']:g} x alone, effort <= "
        f"{res.limits['effort_ratio']:g} x alone, |u| <= {res.limits['voltage']:g} V: "
        f"{n_ok} feasible"
    )
    if res.best is None:
        lines.append("  no feasible point (relax --alpha-ratio or --effort-ratio)")
    else:
        b = res.best
        lines.append(
            f"  chosen: engagement_ratio {b.engagement_ratio:g}, eta {b.eta:g}, smoothing "
            f"{b.smoothing:g} s, release {b.release:g} s: pull {b.pull:.2f} ± "
            f"{b.pull_std:.2f} N, slip {b.alpha:.2f} rad/s ({b.alpha / off['alpha']:.2f} x), "
            f"effort {b.effort:.1f} V ({b.effort / off['effort']:.2f} x)"
        )
    return "\n".join(lines)
