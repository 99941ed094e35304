"""Streams of timestamped samples, the read report, and the cleaning every reader applies.

Each signal of a log (one wheel's angle, one wheel's input, one accelerometer
axis) is its own :class:`Stream` with its own stamps: streams keep their rates and
are fused by time later (:mod:`traction.logs.timeline`), never by index.

Cleaning (:func:`clean`), in this order, each step counted in the stream's
:class:`StreamReport` — nothing is dropped silently (``read == used + rejected``):

1. rejected: non-finite stamp; empty field; unparseable text; short (truncated) row;
   undecodable message; field absent in the message; non-finite value;
2. corrected: out-of-order samples are sorted (stable);
3. rejected: a duplicate stamp (after sorting) keeps the first sample;
4. reported: gaps, intervals longer than ``gap_periods`` x the median period.

Wheel angles are then unwrapped (:func:`unwrap_encoder`): wrap-arounds (±π wrapped
joint angles, 16/32-bit counters) are removed and resets (a jump faster than the
robot's ``max_wheel_speed``) re-based; both counted, and the interval across a
reset or a gap is marked as a *break* (no speed is computed across it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "LogData",
    "ReadReport",
    "Stream",
    "StreamReport",
    "WheelLog",
    "clean",
    "unwrap_encoder",
]

# Rejection reasons (samples not used).
NONFINITE_STAMP = "non-finite stamp"
EMPTY_FIELD = "empty field"
UNPARSEABLE = "unparseable text"
SHORT_ROW = "short row (truncated line)"
UNDECODABLE = "undecodable message"
FIELD_ABSENT = "field absent in message"
NONFINITE_VALUE = "non-finite value"
DUPLICATE_STAMP = "duplicate stamp"
# Corrections (samples used after a fix).
OUT_OF_ORDER = "out-of-order (sorted)"
WRAP = "wrap-around (unwrapped)"
RESET = "encoder reset (re-based)"


@dataclass
class Stream:
    """One signal: strictly increasing stamps and finite values.

    Attributes
    ----------
    name : str
        e.g. ``"right.angle"``, ``"right.input"``, ``"imu.accel_forward"``.
    unit : str
        Unit of ``values`` (``"rad"``, ``"rad/s"``, ``"V"``, ``"m/s^2"``, ...).
    t : ndarray, shape (n,)
        Stamps [s] since ``LogData.time_origin_ns``, strictly increasing.
    values : ndarray, shape (n,)
        Finite samples.
    source : str
        Where it came from: ``file.csv:column`` or ``/topic[joint].field``.
    breaks : ndarray of bool, shape (n,), or None
        Angle streams: True at sample i when the change from sample i-1 is not motion
        (encoder reset, or a gap): no speed is computed across it.
    """

    name: str
    unit: str
    t: np.ndarray
    values: np.ndarray
    source: str = ""
    breaks: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.t)

    @property
    def period(self) -> float:
        """Median sampling period [s] (NaN with fewer than 2 samples)."""
        return _median_period(self.t)


def _median_period(t: np.ndarray) -> float:
    return float(np.median(np.diff(t))) if len(t) >= 2 else math.nan


@dataclass
class StreamReport:
    """What happened to one stream's samples.

    Attributes
    ----------
    stream, source : str
    read : int
        Samples (rows, messages) that carried this stream.
    used : int
        Samples in the cleaned stream; ``read == used + sum(rejected.values())``.
    rejected : dict of str to int
        Samples not used, by reason.
    corrected : dict of str to int
        Samples used after a correction (sorted, unwrapped, re-based), by reason.
    gaps : list of (float, float)
        (start, end) [s] of each interval longer than ``gap_periods`` x ``period``.
    period : float
        Median sampling period [s].
    events : list of (str, float)
        Individual corrections worth locating (``("encoder reset", t)``).
    notes : list of str
    """

    stream: str
    source: str
    read: int = 0
    used: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    corrected: dict[str, int] = field(default_factory=dict)
    gaps: list[tuple[float, float]] = field(default_factory=list)
    period: float = math.nan
    events: list[tuple[str, float]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def n_rejected(self) -> int:
        """Total rejected samples."""
        return sum(self.rejected.values())

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return {
            "stream": self.stream,
            "source": self.source,
            "read": self.read,
            "used": self.used,
            "rejected": dict(self.rejected),
            "corrected": dict(self.corrected),
            "gaps": [list(g) for g in self.gaps],
            "period": self.period,
            "events": [list(e) for e in self.events],
            "notes": list(self.notes),
        }


@dataclass
class ReadReport:
    """Per-stream accounting of a read, plus notes about the whole log.

    Attributes
    ----------
    streams : dict of str to StreamReport
    notes : list of str
    """

    streams: dict[str, StreamReport] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return {
            "streams": {k: v.to_dict() for k, v in self.streams.items()},
            "notes": list(self.notes),
        }

    def summary(self) -> str:
        """A plain-text table for the terminal: every sample read, used, rejected and why."""
        lines = [f"{'stream':<22} {'rate/Hz':>8} {'read':>8} {'used':>8} {'rejected':>8}  details"]
        for r in self.streams.values():
            rate = 1.0 / r.period if r.period and math.isfinite(r.period) else math.nan
            details = [f"{k}: {v}" for k, v in r.rejected.items()]
            details += [f"{k}: {v}" for k, v in r.corrected.items()]
            if r.gaps:
                g = ", ".join(f"{a:.3f}-{b:.3f} s" for a, b in r.gaps[:3])
                more = f" (+{len(r.gaps) - 3} more)" if len(r.gaps) > 3 else ""
                details.append(f"{len(r.gaps)} gap(s): {g}{more}")
            details += r.notes
            lines.append(
                f"{r.stream:<22} {rate:>8.2f} {r.read:>8d} {r.used:>8d} {r.n_rejected:>8d}  "
                + "; ".join(details)
            )
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


@dataclass
class WheelLog:
    """The streams of one wheel (robot frame: the wheel's ``sign`` applied).

    Attributes
    ----------
    name : str
    speed_source : {"velocity", "position", "counts"}
        Where ω comes from (ROBOT.toml ``speed_source`` resolved against the log).
    angle : Stream or None
        Wheel angle [rad], unwrapped (from position or counts).
    velocity : Stream or None
        Wheel speed [rad/s] as logged (m/s divided by the wheel radius).
    input : Stream or None
        Motor input in ``input_unit`` (V, A or N*m); None without ``[motor]``.
    input_unit : str
    """

    name: str
    speed_source: str
    angle: Stream | None = None
    velocity: Stream | None = None
    input: Stream | None = None
    input_unit: str = ""


@dataclass
class LogData:
    """A log read by :func:`~traction.logs.read_csv` or :func:`~traction.logs.read_bag`.

    Attributes
    ----------
    sources : list of str
        The files read.
    time_origin_ns : int
        Absolute time of t = 0 [ns] (CSV: 0, the CSV's own time; bags: the earliest stamp).
    wheels : dict of str to WheelLog
        In ROBOT.toml order.
    accel_forward : Stream
        Forward specific force [m/s²] = forward_sign x accel.<forward_axis>.
    imu : dict of str to Stream
        Raw sensor axes present: ``accel.x|y|z`` [m/s²], ``gyro.x|y|z`` [rad/s].
    report : ReadReport
    """

    sources: list[str]
    time_origin_ns: int
    wheels: dict[str, WheelLog]
    accel_forward: Stream
    imu: dict[str, Stream]
    report: ReadReport


def clean(
    name: str,
    unit: str,
    source: str,
    t: np.ndarray,
    values: np.ndarray,
    *,
    gap_periods: float,
    pre_rejected: Mapping[str, np.ndarray] | None = None,
) -> tuple[Stream, StreamReport]:
    """Clean one stream (see the module docstring) and account for every sample.

    Parameters
    ----------
    name, unit, source : str
    t : ndarray, shape (n,)
        Stamps [s], any order, may be non-finite.
    values : ndarray, shape (n,)
    gap_periods : float
        Gap threshold in median periods.
    pre_rejected : mapping of str to bool ndarray, optional
        Samples a reader already knows are bad, by reason (empty field, undecodable
        message, ...). Checked first, in mapping order.

    Returns
    -------
    Stream, StreamReport
    """
    t = np.asarray(t, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    rep = StreamReport(stream=name, source=source, read=len(t))
    keep = np.ones(len(t), dtype=bool)

    def reject(mask: np.ndarray, reason: str) -> None:
        m = mask & keep
        if m.any():
            rep.rejected[reason] = rep.rejected.get(reason, 0) + int(m.sum())
            keep[m] = False

    reject(~np.isfinite(t), NONFINITE_STAMP)
    for reason, mask in (pre_rejected or {}).items():
        reject(np.asarray(mask, dtype=bool), reason)
    reject(~np.isfinite(v), NONFINITE_VALUE)
    t, v = t[keep], v[keep]

    # out of order: a sample stamped before one that came earlier in the log
    if len(t) > 1:
        late = t[1:] < np.maximum.accumulate(t[:-1])
        n_late = int(late.sum())
        if n_late:
            rep.corrected[OUT_OF_ORDER] = n_late
            order = np.argsort(t, kind="stable")
            t, v = t[order], v[order]
        dup = np.concatenate([[False], t[1:] == t[:-1]])
        if dup.any():
            rep.rejected[DUPLICATE_STAMP] = rep.rejected.get(DUPLICATE_STAMP, 0) + int(dup.sum())
            t, v = t[~dup], v[~dup]

    rep.used = len(t)
    rep.period = _median_period(t)
    if len(t) > 2 and rep.period > 0:
        dt = np.diff(t)
        gi = np.flatnonzero(dt > gap_periods * rep.period)
        rep.gaps = [(float(t[i]), float(t[i + 1])) for i in gi]
    return Stream(name, unit, t, v, source), rep


def _auto_modulus(x: np.ndarray, candidates: list[tuple[float, float, float]]) -> float | None:
    """First modulus whose value range fits and that explains a jump > modulus/2."""
    if len(x) < 2:
        return None
    lo, hi = float(x.min()), float(x.max())
    big = float(np.max(np.abs(np.diff(x))))
    for mod, rlo, rhi in candidates:
        if lo >= rlo and hi <= rhi and big > mod / 2:
            return mod
    return None


def unwrap_encoder(
    stream: Stream,
    report: StreamReport,
    *,
    kind: str,
    wrap: str | float,
    scale: float,
    max_speed: float,
    gap_periods: float,
) -> Stream:
    """Unwrap and re-base an encoder stream, and convert it to a wheel angle [rad].

    Parameters
    ----------
    stream : Stream
        Cleaned raw stream: joint position [rad] (``kind="position"``) or counts.
    report : StreamReport
        Updated in place: ``corrected`` (wraps, resets), ``events`` (reset times).
    kind : {"position", "counts"}
    wrap : "auto" | "none" | float
        Wrap period in the raw unit (rad or counts). auto: position ±π or [0, 2π)
        wrapped; counts 16- or 32-bit (signed or unsigned).
    scale : float
        Raw unit to rad, sign included (``sign`` for position, ``sign·2π/counts_per_rev``
        for counts).
    max_speed : float
        [rad/s]: a jump faster than this (after unwrapping) is a reset, not motion.
    gap_periods : float
        Intervals longer than this many median periods are breaks too.

    Returns
    -------
    Stream
        Angle [rad], with ``breaks`` set at resets and gaps.
    """
    x = stream.values.astype(np.float64)
    t = stream.t
    n = len(x)
    breaks = np.zeros(n, dtype=bool)
    if n < 2:
        return Stream(stream.name, "rad", t, x * scale, stream.source, breaks)
    if wrap == "auto":
        if kind == "position":
            eps = 1e-6
            mod = _auto_modulus(
                x,
                [
                    (2 * math.pi, -math.pi - eps, math.pi + eps),
                    (2 * math.pi, -eps, 2 * math.pi + eps),
                ],
            )
        else:
            mod = _auto_modulus(
                x,
                [
                    (2.0**16, -(2.0**15), 2.0**16 - 1),
                    (2.0**32, -(2.0**31), 2.0**32 - 1),
                ],
            )
        if mod is not None:
            report.notes.append(f"wrap period {mod:g} detected")
    elif wrap == "none":
        mod = None
    else:
        mod = float(wrap)
    d = np.diff(x)
    if mod is not None:
        k = np.round(d / mod)
        wrapped = k != 0
        if wrapped.any():
            report.corrected[WRAP] = report.corrected.get(WRAP, 0) + int(wrapped.sum())
            d = d - k * mod
    # reset: faster than the robot can turn (plus one count of slack for counters)
    dt = np.diff(t)
    slack = 1.0 if kind == "counts" else 1e-9
    reset = np.abs(d * scale) > max_speed * dt + abs(slack * scale)
    if reset.any():
        report.corrected[RESET] = report.corrected.get(RESET, 0) + int(reset.sum())
        report.events += [("encoder reset", float(t[i + 1])) for i in np.flatnonzero(reset)]
        d = np.where(reset, 0.0, d)
        breaks[1:] |= reset
    period = _median_period(t)
    if period > 0:
        breaks[1:] |= dt > gap_periods * period
    angle = (x[0] + np.concatenate([[0.0], np.cumsum(d)])) * scale
    return Stream(stream.name, "rad", t, angle, stream.source, breaks)
