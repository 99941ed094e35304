"""Metrics of a simulated run against its ground truth (issue 2's numbers).

Definitions (all times in s, from the start of the run):

* **true intervals** — where the simulator's operating point is past the μ peak
  (``truth.<wheel>.past_peak``: |κ_c| > κ_peak), gaps shorter than
  :data:`MERGE_GAP` merged.
* **detected intervals** — where the detector is not in *grip* (state ≠ 0).
* **t1** — first entry into *losing traction*; **t2** — first entry into *pure
  slip* after t1 (the thesis's neighbourhood N = [t1, t2], Sec. 3.7.2).
* **onset latency** — t1 − start of the first true interval (negative = early
  warning: the thesis's N starts while α rises steeply, before the peak).
* **false alarm** — detected time outside every true interval.
* **α̂ RMSE during grip** — over samples after the accelerometer's bias window
  where the truth is not past the peak (likewise ω̂, and α̇̂ against the numerical
  derivative of the true α).
* **steady** values — means over the last :data:`STEADY_WINDOW` of the run.
"""

from __future__ import annotations

import math

import numpy as np

MERGE_GAP = 0.05
STEADY_WINDOW = 1.0
WHEELS = ("right", "left")
VARIANTS = ("augmented", "modified")


def intervals(mask: np.ndarray, t: np.ndarray, merge_gap: float = 0.0) -> list[list[float]]:
    """Contiguous ``True`` runs of ``mask`` as ``[start, end]`` times.

    ``end`` is the time of the last ``True`` sample; runs separated by less than
    ``merge_gap`` seconds are merged.
    """
    m = np.asarray(mask, dtype=bool)
    if m.size == 0 or not m.any():
        return []
    d = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    out: list[list[float]] = []
    for s, e in zip(starts, ends, strict=True):
        if out and t[s] - out[-1][1] <= merge_gap + 1e-12:
            out[-1][1] = float(t[e])
        else:
            out.append([float(t[s]), float(t[e])])
    return out


def total_time(iv: list[list[float]], dt: float) -> float:
    """Total duration of intervals (each counts its samples × dt)."""
    return float(sum(e - s + dt for s, e in iv))


def _first(t: np.ndarray, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def wheel_metrics(
    run: dict[str, np.ndarray], wheel: str, variant: str, bias_window: float = 0.5
) -> dict:
    """Detector and estimate quality of one wheel and filter variant (see module doc)."""
    t = run["time"]
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    pre = f"est.{variant}.{wheel}"
    state = run[f"{pre}.state"]
    past = run[f"truth.{wheel}.past_peak"] > 0.5
    true_iv = intervals(past, t, MERGE_GAP)
    det_iv = intervals(state != 0, t)
    t1 = _first(t, state == 1)
    t2 = _first(t, (state == 2) & (t >= (t1 if t1 is not None else math.inf)))
    true_on = true_iv[0][0] if true_iv else None
    latency = (t1 - true_on) if (t1 is not None and true_on is not None) else None
    outside = (state != 0) & ~past
    alpha_hat = run[f"{pre}.alpha"]
    alpha = run[f"truth.{wheel}.alpha"]
    grip = (t > bias_window) & ~past
    rmse = float(np.sqrt(np.mean((alpha_hat[grip] - alpha[grip]) ** 2))) if grip.any() else None
    before = t < (t1 if t1 is not None else math.inf)
    after = t > (t2 if t2 is not None else math.inf)
    omega_hat = run[f"{pre}.omega"]
    alpha_dot_true = np.gradient(alpha, t) if t.size > 1 else np.zeros_like(alpha)
    return {
        "detected_intervals": det_iv,
        "true_intervals": true_iv,
        "t1": t1,
        "t2": t2,
        "true_onset": true_on,
        "onset_latency_s": latency,
        "false_alarm_s": float(outside.sum() * dt),
        "alpha_rmse_rad_s": rmse,
        "omega_rmse_rad_s": float(
            np.sqrt(np.mean((omega_hat[grip] - run[f"truth.{wheel}.omega"][grip]) ** 2))
        )
        if grip.any()
        else None,
        "alpha_dot_rmse_rad_s2": float(
            np.sqrt(np.mean((run[f"{pre}.alpha_dot"][grip] - alpha_dot_true[grip]) ** 2))
        )
        if grip.any()
        else None,
        "max_alpha_before_t1": float(np.max(alpha_hat[before & (t > bias_window)]))
        if (before & (t > bias_window)).any()
        else None,
        "pure_slip_error_after_t2": float(np.mean(np.abs(alpha_hat[after] - omega_hat[after])))
        if after.any()
        else None,
    }


def run_metrics(run: dict[str, np.ndarray], bias_window: float = 0.5) -> dict:
    """All per-wheel/per-variant metrics plus the run's displacement and force."""
    t = run["time"]
    steady = t >= t[-1] - STEADY_WINDOW
    x = run["truth.x"]
    moved = np.abs(x - x[0]) > 0.5e-3
    out = {
        "wheels": {w: {v: wheel_metrics(run, w, v, bias_window) for v in VARIANTS} for w in WHEELS},
        "max_displacement_m": float(np.max(x)),
        "steady_displacement_m": float(np.mean(x[steady])),
        "steady_force_n": float(np.mean(run["truth.tether_force"][steady])),
        "motion_start_s": float(t[np.argmax(moved)]) if moved.any() else None,
        "max_pitch_rad": float(np.max(np.abs(run["truth.pitch"]))),
    }
    return out


def mean_std(values: list[float | None]) -> dict:
    """Mean and standard deviation of the non-None values, and how many were None."""
    v = np.array([x for x in values if x is not None], dtype=float)
    return {
        "mean": float(v.mean()) if v.size else None,
        "std": float(v.std(ddof=1)) if v.size > 1 else (0.0 if v.size else None),
        "n": int(v.size),
        "missing": int(len(values) - v.size),
    }


def aggregate(runs_metrics: list[dict]) -> dict:
    """Mean ± std over seeds of every scalar metric (per wheel and variant)."""
    agg: dict = {"wheels": {}}
    for key in (
        "max_displacement_m",
        "steady_displacement_m",
        "steady_force_n",
        "motion_start_s",
        "max_pitch_rad",
    ):
        agg[key] = mean_std([m[key] for m in runs_metrics])
    scalar_keys = (
        "t1",
        "t2",
        "true_onset",
        "onset_latency_s",
        "false_alarm_s",
        "alpha_rmse_rad_s",
        "omega_rmse_rad_s",
        "alpha_dot_rmse_rad_s2",
        "max_alpha_before_t1",
        "pure_slip_error_after_t2",
    )
    for w in WHEELS:
        agg["wheels"][w] = {}
        for v in VARIANTS:
            per = [m["wheels"][w][v] for m in runs_metrics]
            agg["wheels"][w][v] = {k: mean_std([p[k] for p in per]) for k in scalar_keys}
            agg["wheels"][w][v]["detections"] = sum(1 for p in per if p["detected_intervals"])
    return agg
