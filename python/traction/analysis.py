"""Analyse a robot log: read, fuse by time, estimate per wheel, find traction-loss events.

The chain behind ``traction analyze LOG --robot ROBOT.toml``:

1. :func:`traction.logs.read_log` reads CSV file(s) or a ROS 2 bag into cleaned
   streams, with a :class:`~traction.logs.ReadReport` that accounts for every sample;
2. :func:`traction.logs.build_timeline` fuses them onto one timeline (the fastest
   stream's stamps, or a uniform ``rate``), NaN where a stream has no sample;
3. per wheel, :func:`traction.estimate` runs the native chain (speed filter → α̂,
   α̇̂ → detector) with ROBOT.toml's estimator configuration;
4. :func:`find_events` turns each wheel's detector state into events: an event is a
   maximal run of consecutive non-grip steps (state ≠ 0), from its first to its last
   non-grip step (the convention of :func:`traction.metrics.intervals`), with the
   signed α̂ of largest magnitude in it and whether pure slip (state 2) occurred;
5. :func:`write_outputs` writes ``estimates_<wheel>.csv|.parquet``, ``events.json``,
   ``traction.mcap`` (:func:`traction.logs.write_results`), ``report.json`` (the read
   report, timeline and configuration) and one PNG per wheel (:func:`plot_wheel`).

Detector states: 0 grip, 1 losing traction, 2 pure slip, 3 recovering.

Memory: the log's samples are held as float64 arrays (a few tens of bytes per
message), not as messages; bag reading decodes in bounded chunks
(:mod:`traction.logs.readers`). The estimator runs over the whole timeline at once, so
the timeline and the estimates (~12 float64 columns per wheel and step) must fit in
memory: bounded by the log's length, not by its size on disk.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from traction.logs import (
    Event,
    LogData,
    RobotConfig,
    RobotConfigError,
    Timeline,
    build_timeline,
    read_log,
    write_results,
)

__all__ = [
    "STATE_NAMES",
    "Analysis",
    "WheelAnalysis",
    "analyze",
    "check_estimator_config",
    "find_events",
    "plot_wheel",
    "write_outputs",
]

#: Detector state codes.
STATE_NAMES = {0: "grip", 1: "losing traction", 2: "pure slip", 3: "recovering"}
#: Native flag bits (crates/traction-core/src/flags.rs).
FLAG_NAMES = (
    ("bad_dt", 1 << 0),
    ("missing_measurement", 1 << 1),
    ("missing_input", 1 << 2),
    ("missing_accel", 1 << 3),
    ("calibrating", 1 << 4),
    ("saturated", 1 << 5),
    ("missing_reference", 1 << 6),
    ("encoder_jump", 1 << 7),
    ("state_reset", 1 << 8),
    ("missing_slip", 1 << 9),
)
#: Output columns of each wheel (after ``time``), with units.
COLUMNS = {
    "omega_meas": "rad/s",
    "omega_hat": "rad/s",
    "v_over_r": "rad/s",
    "alpha": "rad/s",
    "alpha_dot": "rad/s^2",
    "state": "",
    "flags": "",
    "input": "",
    "disturbance": "rad/s^2",
    "accel": "m/s^2",
    "velocity": "m/s",
}


@dataclass
class WheelAnalysis:
    """One wheel's results.

    Attributes
    ----------
    name : str
    estimates : dict of str to ndarray, shape (n,)
        :data:`COLUMNS`: ``omega_meas`` (NaN = no measurement at this step),
        ``omega_hat`` ω̂, ``v_over_r`` v̂/r, ``alpha`` α̂ [rad/s], ``alpha_dot`` α̇̂
        [rad/s²], ``state``, ``flags``, ``input`` (the motor input on the timeline,
        NaN = unknown), ``disturbance``, ``accel`` (conditioned forward
        acceleration [m/s²]), ``velocity`` v̂ [m/s].
    events : list of Event
    input_unit : str
    """

    name: str
    estimates: dict[str, np.ndarray]
    events: list[Event]
    input_unit: str = ""

    def flag_counts(self) -> dict[str, int]:
        """Steps with each native flag set (only flags that occur)."""
        f = self.estimates["flags"].astype(np.int64)
        out = {}
        for name, bit in FLAG_NAMES:
            c = int(np.count_nonzero(f & bit))
            if c:
                out[name] = c
        return out


@dataclass
class Analysis:
    """The result of :func:`analyze`.

    Attributes
    ----------
    sources : list of str
    robot : RobotConfig
    log : LogData
    timeline : Timeline
    config : dict
        The native estimator configuration used (``RobotConfig.estimator_config()``).
    wheels : dict of str to WheelAnalysis
    outputs : dict of str to Path
        Files written (empty until :func:`write_outputs`).
    """

    sources: list[str]
    robot: RobotConfig
    log: LogData
    timeline: Timeline
    config: dict[str, Any]
    wheels: dict[str, WheelAnalysis]
    outputs: dict[str, Path] = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        """Timeline [s] since ``log.time_origin_ns``."""
        return self.timeline.t

    @property
    def events(self) -> dict[str, list[Event]]:
        """Events per wheel."""
        return {w: a.events for w, a in self.wheels.items()}

    def report_dict(self) -> dict[str, Any]:
        """JSON-friendly record of the read, the timeline, the configuration, the events."""
        tl = self.timeline
        return {
            "sources": self.sources,
            "robot": {"name": self.robot.name, "source": self.robot.source},
            "estimator_config": self.config,
            "time_origin_ns": int(self.log.time_origin_ns),
            "read_report": self.log.report.to_dict(),
            "timeline": {
                "steps": len(tl.t),
                "reference": tl.reference,
                "period": tl.period,
                "start": float(tl.t[0]) if len(tl.t) else None,
                "end": float(tl.t[-1]) if len(tl.t) else None,
                "wheels": {
                    w.name: {
                        "measurements": w.measurements,
                        "placed": w.placed,
                        "not_placed": dict(w.not_placed),
                    }
                    for w in tl.wheels.values()
                },
                "warnings": list(tl.warnings),
            },
            "wheels": {
                w.name: {
                    "events": [asdict(e) for e in w.events],
                    "flag_counts": w.flag_counts(),
                    "max_abs_alpha": _nanmax_abs(w.estimates["alpha"]),
                }
                for w in self.wheels.values()
            },
        }

    def summary(self) -> str:
        """The terminal summary: read report, timeline, model, events per wheel, outputs."""
        rep = self.log.report
        tl = self.timeline
        lines = [f"log: {', '.join(self.sources)}"]
        m = self.config.get("model")
        model = (
            f"J = {m['inertia']:.4g} kg m^2, B = {m['damping']:.4g} N m s/rad, "
            f"G = {m['input_gain']:.4g} N m/{_unit(self)}"
            if m
            else "none (kinematic filter)"
        )
        lines.append(
            f"robot: {self.robot.name or '(unnamed)'} ({self.robot.source}); wheel radius "
            f"{self.robot.wheel_radius:g} m; motor model: {model}"
        )
        lines.append("")
        lines.append("samples (every sample read is used or rejected with its reason):")
        lines.append(rep.summary())
        n_read = sum(r.read for r in rep.streams.values())
        n_used = sum(r.used for r in rep.streams.values())
        n_rej = sum(r.n_rejected for r in rep.streams.values())
        lines.append(
            f"{'total':<22} {'':>8} {n_read:>8d} {n_used:>8d} {n_rej:>8d}  "
            f"({len(rep.streams)} streams)"
        )
        lines.append("")
        lines.append(tl.summary())
        if len(tl.t):
            lines.append(f"  time span {tl.t[0]:.3f} .. {tl.t[-1]:.3f} s")
        lines.append("")
        for w in self.wheels.values():
            lines.append(f"wheel {w.name!r}: {len(w.events)} traction-loss event(s)")
            if w.events:
                lines.append(
                    f"  {'#':>3} {'start/s':>9} {'end/s':>9} {'length/s':>9} "
                    f"{'peak α̂/(rad/s)':>16}  pure slip"
                )
                for k, e in enumerate(w.events, 1):
                    lines.append(
                        f"  {k:>3} {e.start:>9.3f} {e.end:>9.3f} {e.end - e.start:>9.3f} "
                        f"{e.peak_alpha:>15.3f}  {'yes' if e.pure_slip else 'no'}"
                    )
            a = w.estimates["alpha"]
            lines.append(f"  max |α̂| {_nanmax_abs(a):.3f} rad/s")
            fc = w.flag_counts()
            n = max(len(a), 1)
            if fc:
                lines.append(
                    "  flags (steps): "
                    + ", ".join(f"{k} {v} ({100 * v / n:.0f} %)" for k, v in fc.items())
                )
        if self.outputs:
            lines.append("")
            out_dir = Path(next(iter(self.outputs.values()))).parent
            lines.append(f"wrote to {out_dir}:")
            for p in self.outputs.values():
                lines.append(f"  {Path(p).name}")
        return "\n".join(lines)


def _unit(a: Analysis) -> str:
    return a.robot.motor.input_unit if a.robot.motor else "unit"


def _nanmax_abs(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    ok = np.isfinite(x)
    return float(np.max(np.abs(x[ok]))) if ok.any() else math.nan


def find_events(t: np.ndarray, state: np.ndarray, alpha: np.ndarray) -> list[Event]:
    """Traction-loss events of one wheel from its detector state.

    Parameters
    ----------
    t : ndarray, shape (n,)
        [s].
    state : ndarray, shape (n,)
        Detector state codes (0 grip, 1 losing traction, 2 pure slip, 3 recovering).
    alpha : ndarray, shape (n,)
        α̂ [rad/s].

    Returns
    -------
    list of Event
        One per maximal run of consecutive steps with state ≠ 0: ``start``/``end`` the
        times of its first and last such step, ``peak_alpha`` the α̂ of largest
        magnitude in it (signed; NaN if α̂ is never finite there), ``pure_slip`` whether
        state 2 occurred in it.
    """
    t = np.asarray(t, dtype=float)
    s = np.asarray(state)
    a = np.asarray(alpha, dtype=float)
    m = s != 0
    if not m.any():
        return []
    d = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    out = []
    for i, j in zip(starts, ends, strict=True):
        seg = a[i : j + 1]
        ok = np.isfinite(seg)
        peak = float(seg[ok][np.argmax(np.abs(seg[ok]))]) if ok.any() else math.nan
        out.append(
            Event(
                start=float(t[i]),
                end=float(t[j]),
                peak_alpha=peak,
                pure_slip=bool(np.any(s[i : j + 1] == 2)),
            )
        )
    return out


def check_estimator_config(robot: RobotConfig) -> dict[str, Any]:
    """Validate ROBOT.toml's estimator configuration with the native code, before reading.

    Returns
    -------
    dict
        ``robot.estimator_config()``.

    Raises
    ------
    RobotConfigError
        The native estimator refuses the configuration (unknown key in
        ``[estimator.*]``, value out of range, no speed noise for a log without
        ``robot.counts_per_rev``); the message names the field.
    """
    from traction._api import ScenarioError, estimate

    cfg = robot.estimator_config()
    t = np.array([0.0, 0.01, 0.02])
    z = np.zeros(3)
    try:
        estimate(json.dumps(cfg), t, z, z, z)
    except ScenarioError as err:
        msg = str(err)
        hint = ""
        if "angle_noise" in msg and robot.counts_per_rev is None:
            hint = (
                " (set robot.counts_per_rev for encoder angles, or [estimator.filter] "
                "angle_noise [rad] or speed_noise [rad/s])"
            )
        raise RobotConfigError(
            f"{robot.source}: the estimator refuses the configuration: {msg}{hint}"
        ) from None
    return cfg


def analyze(
    log: str | os.PathLike | Sequence[str | os.PathLike] | LogData,
    robot: RobotConfig,
    *,
    rate: float | None = None,
) -> Analysis:
    """Run the whole analysis of a log in memory (nothing written).

    Parameters
    ----------
    log : path, sequence of paths, or LogData
        CSV file(s) or one bag (directory, ``.mcap``, ``.db3``), or a log already read.
    robot : RobotConfig
    rate : float, optional
        Uniform timeline rate [Hz]; default the fastest stream's stamps.

    Returns
    -------
    Analysis

    Raises
    ------
    RobotConfigError, LogError
        Bad configuration, unreadable/empty/corrupt log, missing column or topic.
    """
    from traction._api import ScenarioError, estimate

    cfg = check_estimator_config(robot)
    if isinstance(log, LogData):
        data = log
    else:
        data = read_log(log, robot)
    tl = build_timeline(data, robot, rate=rate)
    cfg_json = json.dumps(cfg, sort_keys=True)
    wheels: dict[str, WheelAnalysis] = {}
    for name, tw in tl.wheels.items():
        try:
            e = estimate(cfg_json, tl.t, tw.omega_meas, tw.u, tl.accel_forward)
        except ScenarioError as err:
            raise RobotConfigError(f"{robot.source}: estimator: {err}") from None
        est = {
            "omega_meas": tw.omega_meas,
            "omega_hat": e["omega_hat"],
            "v_over_r": e["ground_speed"],
            "alpha": e["alpha"],
            "alpha_dot": e["alpha_dot"],
            "state": e["state"].astype(np.uint8),
            "flags": e["flags"].astype(np.uint32),
            "input": tw.u,
            "disturbance": e["disturbance"],
            "accel": e["accel"],
            "velocity": e["velocity"],
        }
        wheels[name] = WheelAnalysis(
            name, est, find_events(tl.t, est["state"], est["alpha"]), tw.input_unit
        )
    return Analysis(list(data.sources), robot, data, tl, cfg, wheels)


def write_outputs(
    a: Analysis, out_dir: str | os.PathLike, *, plots: bool = True
) -> dict[str, Path]:
    """Write the results of an analysis (module docstring); returns the files written."""
    out = Path(out_dir)
    units = dict(COLUMNS)
    paths = write_results(
        out,
        a.t,
        {w: wa.estimates for w, wa in a.wheels.items()},
        events=a.events,
        time_origin_ns=a.log.time_origin_ns,
        units={**units, "input": _unit(a) if a.robot.motor else ""},
    )
    p_rep = out / "report.json"
    p_rep.write_text(json.dumps(_json_clean(a.report_dict()), indent=1) + "\n")
    paths["report"] = p_rep
    if plots:
        for w in a.wheels.values():
            paths[f"png:{w.name}"] = plot_wheel(a, w.name, out / f"wheel_{w.name}.png")
    a.outputs = paths
    return paths


def _json_clean(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _json_clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_clean(v) for v in x]
    if isinstance(x, np.generic):
        return _json_clean(x.item())
    return x


# --------------------------------------------------------------------------- plots
_EVENT_COLOR = "#f6d38f"
_PURE_COLOR = "#e8837a"
_MAX_POINTS = 20_000


def _decimate(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """Min/max decimation to about :data:`_MAX_POINTS` points (peaks are kept)."""
    n = len(t)
    if n <= _MAX_POINTS:
        return (t, *ys)
    bucket = int(math.ceil(n / (_MAX_POINTS / 2)))
    idx = set()
    for y in ys:
        yy = np.where(np.isfinite(y), y, np.nan)
        m = (n // bucket) * bucket
        blocks = yy[:m].reshape(-1, bucket)
        base = np.arange(0, m, bucket)
        ok = ~np.all(np.isnan(blocks), axis=1)
        filled_lo = np.where(np.isnan(blocks), np.inf, blocks)
        filled_hi = np.where(np.isnan(blocks), -np.inf, blocks)
        idx.update((base[ok] + np.argmin(filled_lo[ok], axis=1)).tolist())
        idx.update((base[ok] + np.argmax(filled_hi[ok], axis=1)).tolist())
        idx.update(range(m, n))
    sel = np.array(sorted(idx), dtype=np.int64)
    return (t[sel], *(y[sel] for y in ys))


def plot_wheel(a: Analysis, wheel: str, path: str | os.PathLike) -> Path:
    """One wheel's figure: ω̂ with v̂/r and the measurements, α̂, α̇̂, detector state.

    Events are shaded (pure-slip parts darker). SI units on every axis.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = a.wheels[wheel]
    e = w.estimates
    t = a.t
    fig, axes = plt.subplots(
        4, 1, figsize=(10, 9), sharex=True, gridspec_kw={"height_ratios": [3, 2.2, 2.2, 1]}
    )
    meas = np.isfinite(e["omega_meas"])
    tt, om, vr = _decimate(t, e["omega_hat"], e["v_over_r"])
    ax = axes[0]
    if meas.any():
        tm, omm = _decimate(t[meas], e["omega_meas"][meas])
        ax.plot(tm, omm, ".", ms=2.5, color="0.6", label="ω measured", zorder=1)
    ax.plot(tt, om, color="C0", lw=1.2, label="ω̂ (filtered wheel speed)", zorder=3)
    ax.plot(tt, vr, color="C2", lw=1.2, label="v̂/r (ground speed / radius)", zorder=3)
    ax.set_ylabel("wheel speed [rad/s]")
    ta, al, ad = _decimate(t, e["alpha"], e["alpha_dot"])
    axes[1].plot(ta, al, color="C3", lw=1.0)
    axes[1].axhline(0, color="0.5", lw=0.6)
    axes[1].set_ylabel("α̂ = ω̂ − v̂/r [rad/s]")
    axes[2].plot(ta, ad, color="C4", lw=0.8)
    axes[2].axhline(0, color="0.5", lw=0.6)
    axes[2].set_ylabel("dα̂/dt [rad/s²]")
    ts, st = _decimate(t, e["state"].astype(float))
    axes[3].step(ts, st, where="post", color="k", lw=1.0)
    axes[3].set_yticks([0, 1, 2, 3])
    axes[3].set_yticklabels(["grip", "losing", "pure slip", "recover"], fontsize=8)
    axes[3].set_ylim(-0.4, 3.4)
    axes[3].set_ylabel("detector")
    axes[3].set_xlabel("time [s]" + (" since the first stamp" if a.log.time_origin_ns else ""))
    dt = a.timeline.period if math.isfinite(a.timeline.period) else 0.0
    pure = e["state"] == 2
    pure_iv = _runs(t, pure)
    for i, ax in enumerate(axes):
        for k, ev in enumerate(w.events):
            ax.axvspan(
                ev.start,
                ev.end + dt,
                color=_EVENT_COLOR,
                alpha=0.55,
                lw=0,
                zorder=0,
                label="traction-loss event" if k == 0 and i == 0 else None,
            )
        for k, (s0, s1) in enumerate(pure_iv):
            ax.axvspan(
                s0,
                s1 + dt,
                color=_PURE_COLOR,
                alpha=0.45,
                lw=0,
                zorder=0,
                label="pure slip (state 2)" if k == 0 and i == 0 else None,
            )
        ax.grid(True, lw=0.3, alpha=0.6)
    axes[0].legend(loc="upper left", fontsize=8, ncol=2)
    name = a.robot.name or "robot"
    src = ", ".join(Path(s).name for s in a.sources)
    fig.suptitle(
        f"{name} — wheel {wheel!r}: {len(w.events)} traction-loss event(s)\n{src}", fontsize=11
    )
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def _runs(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return []
    d = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
    s = np.flatnonzero(d == 1)
    e = np.flatnonzero(d == -1) - 1
    return [(float(t[i]), float(t[j])) for i, j in zip(s, e, strict=True)]
