"""Fuse the streams of a log onto one timeline for the estimator.

The timeline is the stamps of the fastest stream (normally the IMU) or, on
request, a uniform grid. On it:

* **ω measurements** [rad/s], per wheel. From a logged velocity directly; from an
  angle by a backward finite difference over the true stamp interval,
  ω_i = (θ_i − θ_{i−1}) / (t_i − t_{i−1}), stamped t_i (what a controller computes
  at that sample; none across an encoder reset or a gap). Each measurement is put
  at the timeline step nearest its stamp — it is within half a step of it (half the
  local step interval, so grid jitter loses nothing; half the median step beyond the
  ends or in a timeline gap, an interval > ``gap_periods`` median steps) — and the
  step is NaN elsewhere: NaN is a missing measurement to the estimator (predict
  only). This is how 6.5 Hz wheel speeds fuse with a 100 Hz IMU. Samples not placed
  (outside, in a gap, or a second sample nearest the same step) are counted.
* **u**, the motor input, per wheel, zero-order hold. ``input_alignment =
  "previous"`` (default; ROBOT.toml ``motor.input_alignment``) gives step k the
  input logged at or before step k−1, i.e. the input applied over the interval that
  ends at step k (a robot logs the command it computes at a tick, and it is applied
  until the next tick) — the convention of the native filter. ``"sample"`` gives
  step k the input logged at or before step k (a measured current). NaN before the
  first input and once it is older than ``gap_periods`` of its own period; all NaN
  without ``[motor]``.
* **accel_forward** [m/s²]: the forward specific force, exact on the IMU's stamps,
  linearly interpolated otherwise (NaN across IMU gaps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import LogError
from .robot import RobotConfig
from .streams import LogData, Stream

__all__ = ["Timeline", "TimelineWheel", "build_timeline"]


@dataclass
class TimelineWheel:
    """One wheel on the timeline.

    Attributes
    ----------
    name : str
    omega_meas : ndarray, shape (n,)
        Measured wheel speed [rad/s]; NaN = no measurement at this step.
    u : ndarray, shape (n,)
        Motor input [``input_unit``]; NaN = unknown.
    input_unit : str
    measurements : int
        Speed measurements available from the log.
    placed : int
        Of those, put on the timeline.
    not_placed : dict of str to int
        The others, by reason (outside the timeline, in a timeline gap, two in one step).
    """

    name: str
    omega_meas: np.ndarray
    u: np.ndarray
    input_unit: str = ""
    measurements: int = 0
    placed: int = 0
    not_placed: dict[str, int] = field(default_factory=dict)


@dataclass
class Timeline:
    """The estimator's input.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Step times [s] since ``time_origin_ns``, strictly increasing.
    time_origin_ns : int
    reference : str
        ``"stamps of <stream>"`` or ``"uniform <rate> Hz"``.
    period : float
        Median step [s].
    wheels : dict of str to TimelineWheel
    accel_forward : ndarray, shape (n,)
        [m/s²], NaN = missing.
    warnings : list of str
    """

    t: np.ndarray
    time_origin_ns: int
    reference: str
    period: float
    wheels: dict[str, TimelineWheel]
    accel_forward: np.ndarray
    warnings: list[str] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        """Flat dict: ``t``, ``accel_forward``, ``<wheel>.omega_meas``, ``<wheel>.u``."""
        out = {"t": self.t, "accel_forward": self.accel_forward}
        for w in self.wheels.values():
            out[f"{w.name}.omega_meas"] = w.omega_meas
            out[f"{w.name}.u"] = w.u
        return out

    def summary(self) -> str:
        """Plain-text summary for the terminal."""
        lines = [
            f"timeline: {len(self.t)} steps, {self.reference}, period {self.period * 1e3:.3f} ms"
        ]
        for w in self.wheels.values():
            np_ = ", ".join(f"{k}: {v}" for k, v in w.not_placed.items())
            lines.append(
                f"  {w.name}: {w.placed}/{w.measurements} speed measurements placed"
                + (f" ({np_})" if np_ else "")
            )
        lines += [f"warning: {x}" for x in self.warnings]
        return "\n".join(lines)


def _speed(stream_angle: Stream | None, stream_vel: Stream | None) -> tuple[np.ndarray, np.ndarray]:
    """(t, ω) measurements of a wheel [s], [rad/s]."""
    if stream_vel is not None:
        return stream_vel.t, stream_vel.values
    assert stream_angle is not None
    t, th = stream_angle.t, stream_angle.values
    if len(t) < 2:
        return t[:0], th[:0]
    w = np.diff(th) / np.diff(t)
    ok = np.ones(len(w), dtype=bool)
    if stream_angle.breaks is not None:
        ok = ~stream_angle.breaks[1:]
    return t[1:][ok], w[ok]


def _place(
    grid: np.ndarray, half: float, gap: float, ts: np.ndarray, vs: np.ndarray, out: np.ndarray
) -> dict[str, int]:
    """Put samples at the nearest grid step; return not-placed counts.

    A sample is placed if it is within half the step interval it falls in (so with a
    jittery grid every sample between two steps is placed), unless that interval is a
    gap (> ``gap`` s), where, as beyond the ends, it must be within ``half`` a median step.
    """
    notp: dict[str, int] = {}
    if len(ts) == 0:
        return notp
    if len(grid) > 1:
        r = np.clip(np.searchsorted(grid, ts), 1, len(grid) - 1)
        local = grid[r] - grid[r - 1]
        j = np.where(np.abs(ts - grid[r - 1]) <= np.abs(grid[r] - ts), r - 1, r)
        inside = (ts >= grid[0]) & (ts <= grid[-1]) & (local <= gap)
        allowed = np.where(inside, np.maximum(0.5 * local, half), half)
    else:
        j = np.zeros(len(ts), dtype=int)
        allowed = np.full(len(ts), half)
    dist = np.abs(grid[j] - ts)
    near = dist <= allowed * (1 + 1e-9)
    outside = (ts < grid[0] - half) | (ts > grid[-1] + half)
    if outside.any():
        notp["outside the timeline"] = int(outside.sum())
    ingap = ~near & ~outside
    if ingap.any():
        notp["no step within half a period (timeline gap)"] = int(ingap.sum())
    j, d, v = j[near], dist[near], vs[near]
    # two samples nearest one step: keep the nearer (the wheel is faster than the grid)
    order = np.lexsort((d, j))
    j, v = j[order], v[order]
    first = np.concatenate([[True], j[1:] != j[:-1]])
    if (~first).any():
        notp["two samples in one step (kept the nearer)"] = int((~first).sum())
    out[j[first]] = v[first]
    return notp


def _hold(
    grid: np.ndarray, half: float, s: Stream | None, alignment: str, max_age: float
) -> np.ndarray:
    """Zero-order hold of an input stream on the grid (see the module docstring)."""
    u = np.full(len(grid), np.nan)
    if s is None or len(s) == 0:
        return u
    # the tick each input sample was logged at: the last step at or before its stamp (+half)
    m = np.searchsorted(grid, s.t + half, side="right") - 1
    # for step k, the last sample with m <= k - shift
    shift = 1 if alignment == "previous" else 0
    k = np.arange(len(grid)) - shift
    idx = np.searchsorted(m, k, side="right") - 1
    have = (idx >= 0) & (k >= 0)
    idx_c = np.clip(idx, 0, len(s) - 1)
    age = grid - s.t[idx_c]
    have &= age <= max_age * (1 + 1e-9)  # (float stamps)
    u[have] = s.values[idx_c[have]]
    return u


def build_timeline(
    log: LogData,
    robot: RobotConfig,
    *,
    rate: float | None = None,
    input_alignment: str | None = None,
    moving_threshold: float = 0.2,
) -> Timeline:
    """Fuse a log's streams onto one timeline.

    Parameters
    ----------
    log : LogData
    robot : RobotConfig
    rate : float, optional
        Uniform grid rate [Hz] over the span of all streams. Default: the stamps of
        the fastest stream (smallest median period).
    input_alignment : {"previous", "sample"}, optional
        Which logged input a step gets (module docstring). Default: ROBOT.toml
        ``motor.input_alignment`` ("previous" unless set).
    moving_threshold : float
        [rad/s]: a wheel faster than this in the stationary calibration window is
        reported in ``warnings`` (the accelerometer bias would absorb motion).

    Returns
    -------
    Timeline

    Raises
    ------
    LogError
        ``rate`` not positive, or the grid would exceed 1e8 steps.
    """
    if input_alignment is None:
        input_alignment = robot.motor.input_alignment if robot.motor else "previous"
    if input_alignment not in ("previous", "sample"):
        raise ValueError(f"input_alignment = {input_alignment!r}; allowed: 'previous', 'sample'")
    speed = {name: _speed(w.angle, w.velocity) for name, w in log.wheels.items()}
    acc = log.accel_forward
    gap_periods = robot.log.gap_periods
    if rate is not None:
        if not (rate > 0 and math.isfinite(rate)):
            raise LogError(f"timeline rate = {rate!r} Hz must be > 0")
        starts = [acc.t[0]] + [t[0] for t, _ in speed.values() if len(t)]
        ends = [acc.t[-1]] + [t[-1] for t, _ in speed.values() if len(t)]
        t0, t1 = min(starts), max(ends)
        n = int(math.floor((t1 - t0) * rate + 1e-9)) + 1
        if n > 100_000_000:
            raise LogError(f"timeline of {n} steps at {rate} Hz is too long")
        grid = t0 + np.arange(n) / rate
        reference = f"uniform {rate:g} Hz"
    else:
        cands = [(acc.period, acc.name, acc.t)]
        for w in log.wheels.values():
            s = w.velocity if w.velocity is not None else w.angle
            if s is not None and len(s) > 1:
                cands.append((s.period, s.name, s.t))
        cands = [c for c in cands if math.isfinite(c[0])] or cands[:1]
        period, sname, grid = min(cands, key=lambda c: c[0])
        reference = f"stamps of {sname}"
    grid = np.asarray(grid, dtype=np.float64)
    period = float(np.median(np.diff(grid))) if len(grid) > 1 else math.nan
    half = 0.5 * period if math.isfinite(period) else 0.0

    # accelerometer
    if reference == f"stamps of {acc.name}":
        a = acc.values.copy()
    else:
        a = np.interp(grid, acc.t, acc.values, left=np.nan, right=np.nan)
        if len(acc) > 1:
            j = np.clip(np.searchsorted(acc.t, grid, side="right"), 1, len(acc) - 1)
            span = acc.t[j] - acc.t[j - 1]
            exact = np.isin(grid, acc.t)  # a sample itself is never "across a gap"
            a[(span > gap_periods * acc.period) & ~exact] = np.nan

    wheels = {}
    warnings: list[str] = []
    for name, w in log.wheels.items():
        ts, vs = speed[name]
        om = np.full(len(grid), np.nan)
        notp = _place(grid, half, gap_periods * period, ts, vs, om)
        placed = int(np.isfinite(om).sum())
        max_age = math.inf
        if w.input is not None and len(w.input) > 1:
            max_age = gap_periods * max(w.input.period, period if math.isfinite(period) else 0)
        u = _hold(grid, half, w.input, input_alignment, max_age)
        wheels[name] = TimelineWheel(name, om, u, w.input_unit, len(ts), placed, notp)
        win = robot.calibration.stationary_window
        if win > 0 and len(ts):
            m = ts <= grid[0] + win
            if m.any() and float(np.max(np.abs(vs[m]))) > moving_threshold:
                warnings.append(
                    f"wheel {name!r} turns at up to {float(np.max(np.abs(vs[m]))):.2f} rad/s in "
                    f"the stationary window (first {win:g} s): the accelerometer bias will "
                    "absorb motion; set calibration.stationary_window = 0 if the log starts moving"
                )
    return Timeline(grid, log.time_origin_ns, reference, period, wheels, a, warnings)
