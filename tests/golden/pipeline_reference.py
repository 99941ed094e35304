"""Independent NumPy/SciPy reference of the per-wheel pipeline, and the generator of
``tests/golden/pipeline_vectors.csv`` that ``tests/c/golden.c`` replays through the C ABI.

Written from the equations (thesis eq. 14-36, 37-51; DESIGN.md 3.2-3.8) and from the
discretisation documented in the Rust doc comments of ``traction-core``
(``pipeline/mod.rs`` "One step, in stages", ``encoder.rs``, ``estimate/kalman.rs``,
``estimate/accel.rs``, ``detect.rs``, ``reference.rs``,
``control/{output_feedback,smc,traction}.rs``). It never
imports or calls the Rust code. The steady-state gains come from
``scipy.linalg.solve_discrete_are`` (the Rust core uses a closed form and a doubling
algorithm).

One step of length dt, in order:

1. position: counts unwrap modulo 2**bits into an int64 position, theta = n * 2 pi/N;
   omega_meas = dtheta / T (T = time since the last valid position sample); a jump
   beyond max_wheel_speed*T + one count is discarded (encoder_jump);
2. u = the pipeline's own previous voltage (own_command) or the measured one (a NaN
   measured voltage is held by the filter: its last valid input, missing_input);
3. speed filter (augmented [w, d] DARE filter, or the thesis's modified filter with a
   disturbance observer), gain for the interval since the last measurement, cached
   (two slots, reused within 1 %);
4. accelerometer: mean over the bias window, 1st-order low-pass 1 - e^{-wc dt},
   trapezoidal integration;
5. alpha = w - v/r, alpha_dot = w_dot - a/r;
6. detector state machine (fed zeros while calibrating);
6b. reference: each non-finite component holds its last valid value;
7. tracker: sliding mode tau = J[(B/J)w - K0 e1 - K1 e2 + th_r''] - beta tanh(3 s/eps)
   with rho(x) of eq. 36, conditional anti-windup; or output feedback
   u = (B/K) th_r' - K e - Ki int e, tau = K u;
8. traction: nu = -eta |tau| tanh(3 w/eps), w = (alpha/Js)(1 - e^{-a|alpha|}); each of
   Js, a, eps left at 0 is derived from the engagement slip
   a* = max(m max(kappa* |omega_ref|, a*_min), a*_min) (Js = the wheel's J, a = 1/a*,
   eps Js = 3(1 - e^-1) a*), a*_min the larger of one encoder count per sample and the
   slip at which the law's steepest slope 1.034 eta K u_max / a* is half the sampled
   loop's gain margin B(1 + p)/(1 - p) (1 + c)/(1 - c); low-passed nu_f = c nu_f +
   (1 - c) nu, c = e^{-dt/T} (T = traction.smoothing, traction.release while |nu| <
   |nu_f|; smoothing 0: nu_f = nu), phi = tau + nu_f
   clipped at K*u_max, u = phi/K; a missing alpha holds the static nu (the low-pass runs
   on towards it) and never raises |phi| above its last valid value; peak seeking moves
   ln m by seek_rate dt clamp(e, +-1), e the elasticity of the load -d_hat against alpha
   (covariance of their 0.05 s low-passes about their means over seek_window), while the
   law is engaged (|nu| >= 0.1 eta |tau|) and excited (spread >= 0.1 a*); without a
   traction controller the tracker's own command is sent (output feedback: its
   voltage u; sliding mode: tau/K);
9. final clip to +-u_max.

Usage::

    python tests/golden/pipeline_reference.py            # rewrite the CSV
    python tests/golden/pipeline_reference.py --check    # exit 1 if the CSV changed beyond
                                                         # CHECK_RTOL (1e-12 relative)
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

HERE = Path(__file__).resolve().parent
CSV_PATH = HERE / "pipeline_vectors.csv"

# Flag bits (traction.h TR_FLAG_*).
BAD_DT = 1
MISSING_MEASUREMENT = 2
MISSING_INPUT = 4
MISSING_ACCEL = 8
CALIBRATING = 16
SATURATED = 32
MISSING_REFERENCE = 64
ENCODER_JUMP = 128
STATE_RESET = 256
MISSING_SLIP = 512
STUCK = 1 << 16

GRIP, LOSING, PURE, RECOVERING = 0, 1, 2, 3
POS_NONE, POS_COUNTS, POS_ANGLE = 0, 1, 2
G0 = 9.80665
PI = math.pi


# ------------------------------------------------------------------ configuration
@dataclass
class Config:
    """The documented defaults of tr_pipeline_config_default / PipelineConfig::default."""

    sample_period: float = 0.01
    max_dt: float = 1.0
    wheel_radius: float = 0.05
    accel_limit: float = 200.0
    voltage_source: str = "own_command"  # or "measured"
    # encoder
    counts_per_rev: float = 4096.0
    counter_bits: int = 64
    angle_wraps: bool = False
    max_wheel_speed: float = 200.0
    # motor
    inertia: float = 1.0e-3
    damping: float = 0.002 + 0.117 * 0.33
    torque_per_volt: float = 0.117
    voltage_limit: float = 12.0
    # filter
    variant: str = "augmented"  # or "modified"
    angle_noise: float = 0.0  # 0 = encoder quantisation
    speed_noise: float = 0.0
    process_noise: float = 50.0
    observer_cutoff: float = 30.0
    gain: float = 0.0  # 0 = DARE
    augmented_process_noise: float = 1.0
    disturbance_noise: float = 2e5
    # accelerometer
    bias_window: float = 0.5
    cutoff: float = 50.0
    initial_bias: float = 0.0
    # detector
    onset_slip: float = 0.5
    onset_slip_rate: float = 1.5
    loss_slip: float = 2.0
    onset_hold: float = 0.03
    pure_slip_ground_speed: float = 0.5
    pure_slip_rate: float = 3.0
    pure_slip_hold: float = 0.1
    release_slip: float = 0.3
    release_hold: float = 0.2
    rate_time_constant: float = 0.05
    thresholds: str = "derived"  # or "absolute"
    grip_time_constant: float = 1.0
    noise_time_constant: float = 0.05
    noise_factor: float = 3.0
    grip_slip_ratio: float = 0.1
    loss_slip_ratio: float = 0.5
    pure_slip_ratio: float = 0.1
    release_fraction: float = 0.25
    stuck_time: float = 2.0
    # tracker
    tracker: str = "sliding_mode"  # or "output_feedback"
    kp: float = 2.0
    ki: float = 4.0
    inertia_feedforward: bool = False
    # sliding mode
    k0: float = 400.0
    k1: float = 40.0
    smc_epsilon: float = 0.1
    beta_factor: float = 1.2
    inertia_uncertainty: float = 0.25
    damping_uncertainty: float = 0.25
    disturbance_bound: float = 0.0
    discrete_layer: bool = True
    # traction (0 = derived from the engagement slip a*)
    traction_enabled: bool = True
    slip_inertia: float = 0.0
    decay_rate: float = 0.0
    traction_epsilon: float = 0.0
    eta: float = 1.0
    smoothing: float = 0.1  # low-pass time constant on nu [s]; 0 = the law as printed
    release: float = 2.0  # ... while the cut |nu| shrinks [s]; 0 = smoothing
    engagement_ratio: float = 0.1
    engagement_floor: float = 0.0
    peak_seeking: bool = False
    seek_rate: float = 0.3
    seek_window: float = 1.0
    seek_range: float = 4.0


def clamp_sym(x: float, limit: float) -> float:
    """Clip to [-limit, limit]; NaN -> 0 (never forward a NaN)."""
    if math.isnan(x):
        return 0.0
    return min(max(x, -limit), limit)


def i64(x: int) -> int:
    """Wrap a Python int to int64 (two's complement)."""
    x &= (1 << 64) - 1
    return x - (1 << 64) if x >= 1 << 63 else x


def sign_extend(x: int, bits: int) -> int:
    x = i64(x)
    if bits >= 64:
        return x
    m = 1 << bits
    x &= m - 1
    return x - m if x >= m >> 1 else x


# ------------------------------------------------------------------- estimation
class Model:
    """w' = a w + b u + d, a = -B/J, b = K/J; exact ZOH phi = e^{a dt}, gamma = (phi-1)/a."""

    def __init__(self, cfg: Config):
        self.a = -cfg.damping / cfg.inertia
        self.b = cfg.torque_per_volt / cfg.inertia

    def zoh(self, dt: float) -> tuple[float, float]:
        phi = float(np.exp(self.a * dt))
        if abs(self.a * dt) > 1e-6:
            gamma = (phi - 1.0) / self.a
        else:
            gamma = dt * (1.0 + 0.5 * self.a * dt)
        return phi, gamma


class GainCache:
    """Two most recent (interval, gain) pairs, reused when within 1 % of the interval."""

    def __init__(self):
        self.slots = [(0.0, None), (0.0, None)]
        self.next = 0

    def get(self, dt: float, fn):
        for cached, g in self.slots:
            if cached > 0.0 and abs(dt - cached) <= 0.01 * cached:
                return g
        g = fn(dt)
        if g is None:
            return None
        self.slots[self.next] = (dt, g)
        self.next ^= 1
        return g


class Noise:
    def __init__(self, cfg: Config):
        self.angle = (
            cfg.angle_noise
            if cfg.angle_noise > 0.0
            else 2.0 * PI / cfg.counts_per_rev / math.sqrt(12.0)
        )
        self.speed = cfg.speed_noise

    def variance(self, dt: float) -> float:
        """Finite difference of two angle readings: 2 s_theta^2/dt^2 + s_w^2."""
        return 2.0 * self.angle * self.angle / (dt * dt) + self.speed * self.speed


def polish(p: np.ndarray, f: np.ndarray, q: np.ndarray, r: float) -> np.ndarray:
    """Refine a DARE solution (Schur method, accurate to a few 1e-15 here) by the
    Riccati recursion P <- F P F' - F P h'(h P h' + r)^-1 h P F' + Q, h = [1, 0], until
    it stops changing: the fixed point to the last bit."""
    for _ in range(200):
        fp = f @ p
        nxt = f @ p @ f.T - np.outer(fp[:, 0], fp[:, 0]) / (p[0, 0] + r) + q
        if np.array_equal(nxt, p):
            break
        p = nxt
    return p


class AugmentedFilter:
    """[w, d] with d a random walk; steady-state gain from the filter DARE."""

    def __init__(self, cfg: Config):
        self.m = Model(cfg)
        self.noise = Noise(cfg)
        self.qw, self.qd = cfg.augmented_process_noise, cfg.disturbance_noise
        self.x = [0.0, 0.0]
        self.last_input = 0.0
        self.cache = GainCache()
        self.k = [0.0, 0.0]
        self.since = 0.0
        self.init = False

    def steady_gain(self, dt: float):
        phi, gamma = self.m.zoh(dt)
        f = np.array([[phi, gamma], [0.0, 1.0]])
        qd = self.qd
        q = np.array(
            [
                [self.qw * dt + qd * dt * dt * dt / 3.0, qd * dt * dt / 2.0],
                [qd * dt * dt / 2.0, qd * dt],
            ]
        )
        r = self.noise.variance(dt)
        h = np.array([[1.0], [0.0]])
        p = polish(scipy.linalg.solve_discrete_are(f.T, h, q, np.array([[r]])), f, q, r)
        ph = p @ h[:, 0]
        s = ph[0] + r
        return [float(ph[0] / s), float(ph[1] / s)]

    def step(self, y: float, u: float, dt: float):
        flags = 0
        if math.isfinite(u):
            self.last_input = u
        else:
            flags |= MISSING_INPUT
            u = self.last_input
        have = math.isfinite(y)
        if not have:
            flags |= MISSING_MEASUREMENT
        if not self.init and have:
            self.x = [y, 0.0]
            self.init = True
        self.since += dt
        phi, gamma = self.m.zoh(dt)
        prior = [phi * self.x[0] + gamma * self.x[1] + gamma * self.m.b * u, self.x[1]]
        if have:
            innov = y - prior[0]
            interval, self.since = self.since, 0.0
            k = self.cache.get(interval, self.steady_gain)
            if k is not None:
                self.k = k
            self.x = [prior[0] + self.k[0] * innov, prior[1] + self.k[1] * innov]
        else:
            self.x = prior
        if not (math.isfinite(self.x[0]) and math.isfinite(self.x[1])):
            self.x = [y if have else 0.0, 0.0]
            flags |= STATE_RESET
        w_dot = self.m.a * self.x[0] + self.m.b * u + self.x[1]
        return self.x[0], w_dot, self.x[1], flags


class ModifiedFilter:
    """Thesis eq. 15-22: open-loop model w_m on u, disturbance observer
    d = de/dt - a e (e = y - w_m, derivative over the time since the last valid error,
    low-passed at the observer cutoff), prediction phi w + gamma (b u + d), scalar
    steady-state gain."""

    def __init__(self, cfg: Config):
        self.m = Model(cfg)
        self.noise = Noise(cfg)
        self.q = cfg.process_noise
        self.wc = cfg.observer_cutoff
        self.override = cfg.gain if cfg.gain != 0.0 else None
        self.w = 0.0
        self.w_model = 0.0
        self.e_prev = 0.0
        self.e_valid = False
        self.dt_err = 0.0
        self.d = 0.0
        self.last_input = 0.0
        self.cache = GainCache()
        self.since = 0.0
        self.init = False

    def steady_gain(self, dt: float) -> float:
        if self.override is not None:
            return self.override
        phi, _ = self.m.zoh(dt)
        r = self.noise.variance(dt)
        f, q = np.array([[phi]]), np.array([[self.q * dt]])
        p0 = scipy.linalg.solve_discrete_are(f, np.array([[1.0]]), q, np.array([[r]]))
        p = float(polish(p0, f, q, r)[0, 0])
        return p / (p + r)

    def step(self, y: float, u: float, dt: float):
        flags = 0
        if math.isfinite(u):
            self.last_input = u
        else:
            flags |= MISSING_INPUT
            u = self.last_input
        have = math.isfinite(y)
        if not have:
            flags |= MISSING_MEASUREMENT
        if not self.init and have:
            self.w = y
            self.w_model = y
            self.init = True
        self.since += dt
        a, b = self.m.a, self.m.b
        phi, gamma = self.m.zoh(dt)
        self.w_model = phi * self.w_model + gamma * b * u  # eq. 19
        self.dt_err += dt
        if have:
            e = y - self.w_model  # eq. 21
            if self.e_valid:
                raw = (e - self.e_prev) / self.dt_err - a * e
                c = 1.0 - float(np.exp(-self.wc * self.dt_err))
                self.d += c * (raw - self.d)
            self.e_prev = e
            self.e_valid = True
            self.dt_err = 0.0
        prior = phi * self.w + gamma * (b * u + self.d)  # eq. 22
        if have:
            innov = y - prior
            interval, self.since = self.since, 0.0
            gain = self.cache.get(interval, self.steady_gain)
            self.w = prior + (1.0 if gain is None else gain) * innov
        else:
            self.w = prior
        if not (math.isfinite(self.w) and math.isfinite(self.d) and math.isfinite(self.w_model)):
            reset = y if have else 0.0
            self.w = self.w_model = reset
            self.d = 0.0
            self.e_valid = False
            flags |= STATE_RESET
        return self.w, a * self.w + b * u + self.d, self.d, flags


class Accel:
    """Bias = mean over the stationary window, low-pass, trapezoidal integral to v."""

    def __init__(self, cfg: Config):
        self.window, self.wc = cfg.bias_window, cfg.cutoff
        self.elapsed = 0.0
        self.sum = 0.0
        self.count = 0
        self.bias = cfg.initial_bias
        self.calibrated = cfg.bias_window <= 0.0
        self.filtered = 0.0
        self.v = 0.0

    def step(self, forward: float, pitch: float, dt: float):
        flags = 0
        self.elapsed += dt
        grav = G0 * float(np.sin(pitch)) if math.isfinite(pitch) else 0.0
        if not math.isfinite(forward):
            flags |= MISSING_ACCEL
            if not self.calibrated:
                flags |= CALIBRATING
        elif not self.calibrated:
            self.sum += forward - grav
            self.count += 1
            flags |= CALIBRATING
            if self.elapsed >= self.window - 1e-9:
                if self.count > 0:
                    self.bias = self.sum / self.count
                self.calibrated = True
        else:
            a = forward - grav - self.bias
            c = 1.0 - float(np.exp(-self.wc * dt))
            prev = self.filtered
            self.filtered += c * (a - self.filtered)
            self.v += 0.5 * dt * (prev + self.filtered)
        if not (math.isfinite(self.v) and math.isfinite(self.filtered)):
            self.v = self.filtered = 0.0
            flags |= STATE_RESET
        return self.filtered, self.v, flags


class Detector:
    """grip -> losing traction -> pure slip -> recovering (DESIGN.md 3.5), with the
    thresholds derived from |w| and the grip statistics (docs/detector.md) or absolute.

    Grip statistics, exponentially weighted (time constant grip_time_constant) while in
    grip, not calibrating, and |averaged rate| <= k sigma_rate: m = mean of alpha,
    sigma_alpha^2 = mean square of alpha minus its low-pass (noise_time_constant, the
    residual before the low-pass takes the sample), sigma_rate^2 = mean square of the
    averaged rate; seeded m = 0, sigma_alpha = onset_slip/k, sigma_rate =
    onset_slip_rate/k. Thresholds from the statistics before the step's update."""

    def __init__(self, cfg: Config):
        self.c = cfg
        k = cfg.noise_factor
        self.state = GRIP
        self.time = 0.0
        self.cond_time = 0.0
        self.rate = 0.0
        self.alpha_lp = 0.0
        self.m = 0.0
        self.var_a = (cfg.onset_slip / k) ** 2
        self.var_r = (cfg.onset_slip_rate / k) ** 2
        self.peak = 0.0
        self.loss_time = 0.0
        self.still = 0.0
        self.stuck = False

    def thresholds(self, speed: float) -> dict:
        """onset, onset_rate, loss, ground, pure_rate, release."""
        c = self.c
        if c.thresholds == "absolute":
            return {
                "onset": c.onset_slip,
                "onset_rate": c.onset_slip_rate,
                "loss": c.loss_slip,
                "ground": c.pure_slip_ground_speed,
                "pure_rate": c.pure_slip_rate,
                "release": c.release_slip,
            }
        k = c.noise_factor
        n_a, n_r = k * math.sqrt(self.var_a), k * math.sqrt(self.var_r)
        loss = max(c.loss_slip, c.loss_slip_ratio * speed)
        m0 = max(self.m, 0.0)
        release = max(
            c.release_slip,
            min(0.5 * loss, m0 + max(n_a, c.release_fraction * (self.peak - m0))),
        )
        return {
            "onset": max(c.onset_slip, c.grip_slip_ratio * speed, self.m + n_a),
            "onset_rate": max(c.onset_slip_rate, n_r),
            "loss": loss,
            "ground": max(c.pure_slip_ground_speed, c.pure_slip_ratio * speed, n_a),
            "pure_rate": max(c.pure_slip_rate, 2.0 * n_r),
            "release": release,
        }

    def step(self, alpha, alpha_dot, ground, omega, dt, calibrating=False):
        """(state, changed, flags); flags has STUCK while stuck."""
        c = self.c
        if not all(math.isfinite(v) for v in (alpha, alpha_dot, ground, omega)):
            return self.state, False, MISSING_SLIP | (STUCK if self.stuck else 0)
        self.time += dt
        if self.state != GRIP:
            self.loss_time += dt
            self.peak = max(self.peak, alpha)
        if c.rate_time_constant > 0.0:
            k = 1.0 - float(np.exp(-dt / c.rate_time_constant))
            self.rate = self.rate + k * (alpha_dot - self.rate)
        else:
            self.rate = alpha_dot
        resid = alpha - self.alpha_lp
        self.alpha_lp += (1.0 - float(np.exp(-dt / c.noise_time_constant))) * resid
        rate = self.rate
        th = self.thresholds(abs(omega))

        def onset():
            return (alpha > th["onset"] and rate > th["onset_rate"]) or alpha > th["loss"]

        # derived: no release while the averaged rate still counts as a steep rise
        falling = c.thresholds == "absolute" or rate <= th["onset_rate"]
        released = alpha < th["release"] and falling
        if self.state == GRIP:
            cond, hold, nxt = onset(), c.onset_hold, LOSING
        elif self.state == LOSING:
            if released:
                cond, hold, nxt = True, 0.0, RECOVERING
            else:
                pure = abs(ground) < th["ground"] and abs(rate) < th["pure_rate"]
                cond, hold, nxt = pure and alpha > th["onset"], c.pure_slip_hold, PURE
        elif self.state == PURE:
            if released:
                cond, hold, nxt = True, 0.0, RECOVERING
            else:
                moving = abs(ground) > 2.0 * th["ground"] and rate > th["onset_rate"]
                cond, hold, nxt = moving, c.onset_hold, LOSING
        else:
            if onset():
                cond, hold, nxt = True, c.onset_hold, LOSING
            else:
                cond, hold, nxt = alpha < th["release"], c.release_hold, GRIP
        self.cond_time = self.cond_time + dt if cond else 0.0
        changed = cond and self.cond_time >= hold - 1e-9
        if changed:
            if nxt == LOSING and self.state != PURE:
                self.peak = alpha
            if self.state == GRIP or nxt == GRIP:
                self.loss_time = 0.0
            self.state = nxt
            self.time = 0.0
            self.cond_time = 0.0
        still = self.state == PURE and abs(ground) < th["ground"]
        if not still:
            self.still = 0.0
        elif not changed:
            self.still += dt
        self.stuck = still and self.still >= c.stuck_time - 1e-9
        gate = abs(rate) <= c.noise_factor * math.sqrt(self.var_r)
        if self.state == GRIP and not changed and not calibrating and gate:
            g = 1.0 - float(np.exp(-dt / c.grip_time_constant))
            self.m += g * (alpha - self.m)
            self.var_a += g * (resid * resid - self.var_a)
            self.var_r += g * (rate * rate - self.var_r)
        return self.state, changed, STUCK if self.stuck else 0


# -------------------------------------------------------------------- control
def actuator(torque: float, k: float, umax: float):
    """Clip a torque at K*u_max, convert to volts; (applied, voltage, saturated)."""
    limit = k * umax
    applied = clamp_sym(torque, limit)
    voltage = clamp_sym(applied / k, umax)
    return applied, voltage, math.isnan(torque) or abs(torque) > limit


class SlidingMode:
    """Eq. 30-36: s = K0 e0 + K1 e1 + e2, tau = J[(B/J) w - K0 e1 - K1 e2 + th_r''] -
    beta tanh(3 s/eps), beta = beta_factor * rho(x),
    rho = dJ (|K0 e1 + K1 e2| + |th_r''|) + dB (|e2| + |th_r'|) + d_max."""

    def __init__(self, cfg: Config):
        self.c = cfg
        j, b = cfg.inertia, cfg.damping
        self.j_min = j * (1.0 - cfg.inertia_uncertainty)
        j_max = j * (1.0 + cfg.inertia_uncertainty)
        b_min = b * (1.0 - cfg.damping_uncertainty)
        b_max = b * (1.0 + cfg.damping_uncertainty)
        self.dj = max(j_max - j, j - self.j_min)
        self.db = max(b_max - b, b - b_min)
        self.e0 = 0.0
        self.ref = [0.0, 0.0, 0.0]
        self.last = (0.0, 0)  # (torque, flags)

    def step(self, theta, omega, th_r, om_r, ac_r, dt):
        c = self.c
        fl = 0
        r = list(self.ref)
        for i, v in enumerate((th_r, om_r, ac_r)):
            if math.isfinite(v):
                r[i] = v
            else:
                fl |= MISSING_REFERENCE
        th_r, om_r, ac_r = r
        if not (math.isfinite(theta) and math.isfinite(omega)):
            self.ref = r
            return self.last[0], fl | MISSING_MEASUREMENT
        e1 = theta - th_r
        e2 = omega - om_r
        rho = (
            self.dj * (abs(c.k0 * e1 + c.k1 * e2) + abs(ac_r))
            + self.db * (abs(e2) + abs(om_r))
            + c.disturbance_bound
        )
        beta = c.beta_factor * rho
        eps = c.smc_epsilon
        if c.discrete_layer:
            floor = 3.0 * beta * dt / self.j_min
            if floor > eps and math.isfinite(floor):
                eps = floor
        tau_eq = c.damping * omega + c.inertia * (ac_r - (c.k0 * e1 + c.k1 * e2))

        def law(e0):
            s = c.k0 * e0 + c.k1 * e1 + e2
            return tau_eq - beta * float(np.tanh(3.0 * s / eps))

        e0 = self.e0 + e1 * dt
        if not math.isfinite(e0):
            e0 = 0.0
            fl |= STATE_RESET
        tau = law(e0)
        limit = c.torque_per_volt * c.voltage_limit
        if (tau > limit and e1 < 0.0) or (tau < -limit and e1 > 0.0):
            e0 = self.e0  # conditional integration (anti-windup)
            tau = law(e0)
        if math.isnan(tau):
            tau = 0.0
            fl |= STATE_RESET
        applied, _, sat = actuator(tau, c.torque_per_volt, c.voltage_limit)
        if sat:
            fl |= SATURATED
        self.e0 = e0
        self.ref = r
        self.last = (applied, fl)
        return applied, fl


class OutputFeedback:
    """Eq. 24-29 with integral action: u = (B/K) th_r' [+ (J/K) th_r''] - Kp e - Ki int e."""

    def __init__(self, cfg: Config):
        self.c = cfg
        self.ff = cfg.damping / cfg.torque_per_volt
        self.iff = cfg.inertia / cfg.torque_per_volt if cfg.inertia_feedforward else 0.0
        self.integral = 0.0
        self.ref = [0.0, 0.0, 0.0]
        self.last_voltage = 0.0

    def step(self, theta, th_r, om_r, ac_r, dt):
        c = self.c
        fl = 0
        if all(math.isfinite(v) for v in (th_r, om_r, ac_r)):
            self.ref = [th_r, om_r, ac_r]
        else:
            fl |= MISSING_REFERENCE
        th_r, om_r, ac_r = self.ref
        if not math.isfinite(theta):
            return self.last_voltage, fl | MISSING_MEASUREMENT
        e = theta - th_r
        ff = self.ff * om_r + self.iff * ac_r
        unsat = ff - c.kp * e - c.ki * (self.integral + e * dt)
        lim = c.voltage_limit
        winding = (unsat > lim and e < 0.0) or (unsat < -lim and e > 0.0)
        if not winding:
            self.integral += e * dt
        u = ff - c.kp * e - c.ki * self.integral
        v = clamp_sym(u, lim)
        if v != u:
            fl |= SATURATED
        self.last_voltage = v
        return v, fl


#: 3 (1 - e^-1): eps Js = ENGAGEMENT_LAYER a* puts 3 w/eps = 1 at alpha = a* (a = 1/a*).
ENGAGEMENT_LAYER = 1.896361676485673
#: Upper bound of max_x sech^2(f(x)) f'(x), f(x) = x (1 - e^-|x|)/(1 - e^-1) (1.0333).
MAX_SLOPE = 1.034
MARGIN_SHARE = 0.5
MIN_ENGAGEMENT = 1e-3
SEEK_FILTER, SEEK_EXCITATION, SEEK_ENGAGED = 0.05, 0.1, 0.1
REAL_MAX = sys.float_info.max


def engagement_floor(c: Config) -> float:
    """a*_min [rad/s]: the larger of one encoder count per sample and the slip at which
    the derived law's steepest slope is MARGIN_SHARE of the sampled loop's gain margin
    (Jury: B (1 + p)/(1 - p) (1 + c)/(1 - c), p = e^{-B T/J}, c = e^{-T/T_nu})."""
    if c.engagement_floor > 0.0:
        return c.engagement_floor
    t, j, b = c.sample_period, c.inertia, c.damping
    resolution = (2.0 * PI / c.counts_per_rev) / t if c.counts_per_rev >= 1.0 else 0.0
    x = b * t / j
    if x > 1e-6:
        p = math.exp(-x)
        wheel = b * (1.0 + p) / (1.0 - p)
    else:
        wheel = 2.0 * j / t
    if c.smoothing > 0.0:
        cc = math.exp(-t / c.smoothing)
        wheel *= (1.0 + cc) / (1.0 - cc)
    stability = MAX_SLOPE * c.eta * (c.torque_per_volt * c.voltage_limit) / (MARGIN_SHARE * wheel)
    f = resolution if resolution > stability else stability
    return f if f > MIN_ENGAGEMENT else MIN_ENGAGEMENT


class Traction:
    """Eq. 37-51: nu = -eta |tau| tanh(3 w/eps), w = (alpha/Js)(1 - g), g = exp(-a |alpha|);
    Js, a, eps derived from the engagement slip a* where 0 (module docstring, stage 8);
    phi = tau + nu_f with nu_f = c nu_f + (1 - c) nu, c = exp(-dt/T_nu), the first-order
    low-pass of ``traction.smoothing`` (T_nu = 0: nu_f = nu, no state). A missing alpha
    holds the static nu (nu_f keeps converging to it) and caps |phi| at the last |phi|
    applied with a valid alpha (0 before the first): losing the slip never raises the
    torque. Peak seeking adapts ln m (the factor on a*) on the slope of -d_hat against
    alpha. The pipeline never steps it with a bad dt (those steps return early)."""

    def __init__(self, cfg: Config):
        self.c = cfg
        self.hold_nu = 0.0  # static nu of the last valid alpha
        self.hold_abs_phi = 0.0  # |phi| applied at the last valid alpha
        self.nu_f = 0.0
        self.js = cfg.slip_inertia if cfg.slip_inertia > 0.0 else cfg.inertia
        self.floor = engagement_floor(cfg)
        self.ln_range = math.log(cfg.seek_range)
        self.ln_m = 0.0
        self.seek_state = None  # [alpha, load, mean_alpha, mean_load, var_alpha, cov]

    def engagement(self, omega_ref: float) -> float:
        c = self.c
        speed = abs(omega_ref) if math.isfinite(omega_ref) else 0.0
        raw = c.engagement_ratio * speed
        base = raw if raw > self.floor else self.floor
        a = float(np.exp(self.ln_m)) * base
        return min(a, REAL_MAX) if a > self.floor else self.floor

    def seek(self, alpha: float, load: float, engagement: float, engaged: bool, dt: float):
        c = self.c
        if not math.isfinite(load):
            return
        cf, cs = float(np.exp(-dt / SEEK_FILTER)), float(np.exp(-dt / c.seek_window))
        if self.seek_state is None:
            self.seek_state = [alpha, load, alpha, load, 0.0, 0.0]
        fa, fl, ma, ml, va, cov = self.seek_state
        fa = cf * fa + (1.0 - cf) * alpha
        fl = cf * fl + (1.0 - cf) * load
        ma = cs * ma + (1.0 - cs) * fa
        ml = cs * ml + (1.0 - cs) * fl
        da, dl = fa - ma, fl - ml
        va = cs * va + (1.0 - cs) * da * da
        cov = cs * cov + (1.0 - cs) * da * dl
        if not all(math.isfinite(v) for v in (va, cov, ma, ml)):
            self.seek_state = None
            return
        self.seek_state = [fa, fl, ma, ml, va, cov]
        spread = SEEK_EXCITATION * engagement
        level = abs(ml)
        if engaged and va > spread * spread and level > 0.0:
            e = cov / va * engagement / level
            step = c.seek_rate * dt * clamp_sym(e, 1.0)
            self.ln_m = clamp_sym(self.ln_m + step, self.ln_range)

    def step(self, alpha, tau, dt, omega_ref=0.0, disturbance=math.nan):
        c = self.c
        fl = 0
        k, umax = c.torque_per_volt, c.voltage_limit
        if not math.isfinite(tau):
            return 0.0, 0.0, 0.0, fl | MISSING_INPUT
        tau = clamp_sym(tau, k * umax)
        if not c.traction_enabled:
            applied, voltage, sat = actuator(tau, k, umax)
            return 0.0, applied, voltage, fl | (SATURATED if sat else 0)
        eta_abs = c.eta * abs(tau)
        engagement = self.engagement(omega_ref)
        valid = math.isfinite(alpha)
        if valid:
            a = c.decay_rate if c.decay_rate > 0.0 else 1.0 / engagement
            g = float(np.exp(-a * abs(alpha)))  # eq. 40
            z = alpha * (1.0 - g)
            w = z / self.js  # eq. 47
            if c.traction_epsilon > 0.0:
                arg = 3.0 * w / c.traction_epsilon
            else:  # eps = 3 (1 - e^-1) a*/Js: Js cancels
                arg = (z / engagement) * (3.0 / ENGAGEMENT_LAYER)
            nu = -eta_abs * float(np.tanh(arg))  # eq. 49
        else:
            fl |= MISSING_SLIP
            nu = self.hold_nu
        if c.smoothing > 0.0:
            release = c.release if c.release > 0.0 else c.smoothing
            # A shrinking cut |nu| is followed with the release time constant.
            t = release if abs(nu) < abs(self.nu_f) and release != c.smoothing else c.smoothing
            coef = float(np.exp(-dt / t))
            self.nu_f = coef * self.nu_f + (1.0 - coef) * nu
            nu_out = self.nu_f
        else:
            nu_out = nu
        phi = tau + nu_out  # eq. 42
        if not valid:
            phi = clamp_sym(phi, self.hold_abs_phi)
        applied, voltage, sat = actuator(phi, k, umax)
        if sat:
            fl |= SATURATED
        if valid:
            self.hold_nu, self.hold_abs_phi = nu, abs(applied)
            if c.peak_seeking:
                engaged = eta_abs > 0.0 and abs(nu) >= SEEK_ENGAGED * eta_abs
                # d_hat is the load's deceleration: the traction torque is -J d_hat.
                self.seek(alpha, -disturbance, engagement, engaged, dt)
        return nu_out, applied, voltage, fl


# ------------------------------------------------------------------- pipeline
OUTPUTS = [
    "theta",
    "omega_measured",
    "omega",
    "ground_speed",
    "alpha",
    "alpha_dot",
    "disturbance",
    "velocity",
    "acceleration",
    "state",
    "state_changed",
    "tracker_torque",
    "traction_torque",
    "torque",
    "voltage",
    "flags",
]


@dataclass
class Input:
    position_kind: int = POS_NONE
    counts: int = 0
    angle: float = math.nan
    accel: float = math.nan
    pitch: float = math.nan
    applied_voltage: float = math.nan
    theta_ref: float = 0.0
    omega_ref: float = 0.0
    accel_ref: float = 0.0


@dataclass
class Pipeline:
    cfg: Config
    last: dict = field(default_factory=lambda: {k: 0.0 for k in OUTPUTS})

    def __post_init__(self):
        c = self.cfg
        self.q = 2.0 * PI / c.counts_per_rev
        self.filter = AugmentedFilter(c) if c.variant == "augmented" else ModifiedFilter(c)
        self.accel = Accel(c)
        self.detector = Detector(c)
        self.tracker = SlidingMode(c) if c.tracker == "sliding_mode" else OutputFeedback(c)
        self.traction = Traction(c)
        self.last_kind = None  # None, "counts" or "angle"
        self.last_pos = 0
        self.pos_counts = 0
        self.pos_theta = 0.0
        self.since = 0.0
        self.last_voltage = 0.0
        self.ref = [0.0, 0.0, 0.0]
        self.last = {k: 0.0 for k in OUTPUTS}
        self.last["state"] = GRIP
        self.last["state_changed"] = 0
        self.last["flags"] = 0

    def _position(self, x: Input, dt: float):
        c = self.cfg
        q = self.q
        self.since += dt
        interval = self.since
        limit = c.max_wheel_speed * interval + q
        fl = 0
        omega = math.nan
        if x.position_kind == POS_COUNTS:
            cnt = i64(x.counts)
            if self.last_kind == "counts":
                d = sign_extend(cnt - self.last_pos, c.counter_bits)
                dtheta = float(d) * q
                if abs(dtheta) > limit:
                    fl |= ENCODER_JUMP
                else:
                    self.pos_counts = i64(self.pos_counts + d)
                    omega = dtheta / interval
                self.pos_theta = float(self.pos_counts) * q
            elif self.last_kind is None:
                self.pos_counts = sign_extend(cnt, c.counter_bits)
                self.pos_theta = float(self.pos_counts) * q
            else:
                fl |= ENCODER_JUMP
                self.pos_counts = int(clamp_sym(self.pos_theta / q, 9.0e18))
            self.last_kind, self.last_pos = "counts", cnt
            self.since = 0.0
        elif x.position_kind == POS_ANGLE and math.isfinite(x.angle):
            a = x.angle
            if self.last_kind == "angle":
                d = a - self.last_pos
                if c.angle_wraps and math.isfinite(d):
                    d = d - 2.0 * PI * float(np.floor((d + PI) / (2.0 * PI)))
                if math.isfinite(d) and abs(d) <= limit:
                    self.pos_theta += d
                    omega = d / interval
                else:
                    fl |= ENCODER_JUMP
            elif self.last_kind is None:
                self.pos_theta = a
            else:
                fl |= ENCODER_JUMP
            self.last_kind, self.last_pos = "angle", a
            self.since = 0.0
        else:
            return math.nan, math.nan, MISSING_MEASUREMENT
        return self.pos_theta, omega, fl

    def step(self, x: Input, dt: float) -> dict:
        c = self.cfg
        if not (math.isfinite(dt) and dt > 0.0) or dt > c.max_dt:
            out = dict(self.last)
            out["flags"] = BAD_DT
            return out
        theta, omega_meas, fl = self._position(x, dt)
        # The measured voltage goes to the filter as logged: a NaN is held there (the
        # filter's last valid input, MISSING_INPUT).
        u = self.last_voltage if c.voltage_source == "own_command" else x.applied_voltage
        w, w_dot, dist, ffl = self.filter.step(omega_meas, u, dt)
        forward = x.accel if abs(x.accel) <= c.accel_limit else math.nan
        acc, vel, afl = self.accel.step(forward, x.pitch, dt)
        ground = vel / c.wheel_radius
        alpha = w - ground  # eq. 14
        alpha_dot = w_dot - acc / c.wheel_radius
        fl |= ffl | afl
        if afl & CALIBRATING:
            state, changed, dfl = self.detector.step(0.0, 0.0, 0.0, 0.0, dt, calibrating=True)
        elif (u < 0) if (math.isfinite(u) and u != 0) else (w < -c.onset_slip):
            # a wheel driven backwards: its slip judged in the direction it is driven
            state, changed, dfl = self.detector.step(-alpha, -alpha_dot, -ground, -w, dt)
        else:
            state, changed, dfl = self.detector.step(alpha, alpha_dot, ground, w, dt)
        fl |= dfl
        # The reference: each non-finite component holds its last valid value.
        ref = [x.theta_ref, x.omega_ref, x.accel_ref]
        if not all(math.isfinite(v) for v in ref):
            fl |= MISSING_REFERENCE
        self.ref = [v if math.isfinite(v) else h for v, h in zip(ref, self.ref, strict=True)]
        th_r, om_r, ac_r = self.ref
        if c.tracker == "sliding_mode":
            tau, tfl = self.tracker.step(theta, w, th_r, om_r, ac_r, dt)
            own = None
        else:
            own, tfl = self.tracker.step(theta, th_r, om_r, ac_r, dt)
            tau = own * c.torque_per_volt
        fl |= tfl
        if c.traction_enabled:
            nu, phi, voltage, cfl = self.traction.step(alpha, tau, dt, om_r, dist)
        elif own is not None:
            # No traction controller: the tracker's own command.
            nu, phi, voltage, cfl = 0.0, tau, own, 0
        else:
            applied, voltage, sat = actuator(tau, c.torque_per_volt, c.voltage_limit)
            nu, phi, cfl = 0.0, applied, SATURATED if sat else 0
        fl |= cfl
        final = clamp_sym(voltage, c.voltage_limit)
        if final != voltage:
            fl |= SATURATED
        self.last_voltage = final
        self.last = {
            "theta": theta if math.isfinite(theta) else self.pos_theta,
            "omega_measured": omega_meas,
            "omega": w,
            "ground_speed": ground,
            "alpha": alpha,
            "alpha_dot": alpha_dot,
            "disturbance": dist,
            "velocity": vel,
            "acceleration": acc,
            "state": state,
            "state_changed": int(changed),
            "tracker_torque": tau,
            "traction_torque": nu,
            "torque": phi,
            "voltage": final,
            "flags": fl,
        }
        return dict(self.last)


# ------------------------------------------------------------------- scenario
CASES = {
    # Case 0: every default (augmented filter, sliding-mode tracker, traction control on
    # with its scales derived from the wheel: the engagement slip max(0.1 |omega_ref|,
    # 0.72 rad/s), a low-pass that cuts in 0.1 s and releases in 2 s). The tether stalls
    # the robot, the wheel loses grip (detector: losing traction) and the traction
    # controller cuts the saturated tracker's torque, holding the slip near the
    # engagement slip (check_loss_handled).
    0: {},
    # Case 1: the thesis's estimation experiment: modified filter, output-feedback
    # tracker, traction controller off; a 12-bit counter that wraps every revolution,
    # the measured voltage fed to the filter.
    # tests/c/golden.c applies the same changes to tr_pipeline_config_default.
    1: {
        "variant": "modified",
        "tracker": "output_feedback",
        "counter_bits": 12,
        "voltage_source": "measured",
        "traction_enabled": False,
    },
    # Case 2: the traction controller with Table 2's explicit calibration (experiment 5:
    # eps = 5, a = 0.2, Js = 1, a 0.1 s low-pass; scenarios/table2.toml).
    2: {
        "slip_inertia": 1.0,
        "decay_rate": 0.2,
        "traction_epsilon": 5.0,
        "smoothing": 0.1,
        "release": 0.0,
    },
    # Case 3: the defaults with peak seeking (a short window and a fast rate, so that the
    # engagement slip moves within the 4 s run).
    3: {"peak_seeking": True, "seek_window": 0.3, "seek_rate": 2.0},
}


class Rig:
    """One wheel of the tethered rig (generates the sensor samples; not under test):
    J w' = -B w + K u - r F, m v' = F - F_tether(x) - c v, F = N mu(kappa), Magic Formula
    on the floored symmetric slip, explicit Euler at 10 kHz."""

    def __init__(self):
        self.theta = 0.0
        self.omega = 0.0
        self.x = 0.0
        self.v = 0.0
        self.a = 0.0

    def step(self, u: float, h: float, n: int):
        j, b, k, r = 1.0e-3, 0.002 + 0.117 * 0.33, 0.117, 0.05
        mass, normal = 1.9, 15.0
        bb, cc, dd = 6.0, 1.3, 0.58
        acc = 0.0
        for _ in range(n):
            rim = self.omega * r
            den = max(abs(self.v), abs(rim), 0.02)
            kappa = (rim - self.v) / den
            bk = bb * kappa
            f = normal * dd * math.sin(cc * math.atan(bk))
            pull = 70.0 * max(self.x, 0.0) + 2.0 * self.v
            wd = (-b * self.omega + k * u - r * f) / j
            vd = (f - pull) / mass
            acc += vd / n
            self.omega += h * wd
            self.theta += h * self.omega
            self.v += h * vd
            self.x += h * self.v
        # The sensor's mount low-passes: the sample is the interval's mean.
        self.a = acc


def reference(t: float):
    """Rest 1 s, then 3 rad/s^2 to 5 rad/s: (theta_r, omega_r, accel_r)."""
    t0, rate, top = 1.0, 3.0, 5.0
    t1 = t0 + top / rate
    if t < t0:
        return 0.0, 0.0, 0.0
    if t < t1:
        return 0.5 * rate * (t - t0) ** 2, rate * (t - t0), rate
    return 0.5 * rate * (t1 - t0) ** 2 + top * (t - t1), top, 0.0


N_STEPS = 400


def scenario(case: int):
    """Closed loop of the rig and the reference pipeline; returns rows of inputs+outputs.

    Bad data injected on purpose: accelerometer NaN (steps 150-152), a glitch beyond
    accel_limit (160), missing position (200, 201), bad dt (0 at 250, -0.01 at 300,
    NaN at 301, 2 s > max_dt at 350), a NaN reference (320), a NaN applied voltage
    (case 1, 330), an encoder jump (case 0: 370), timing jitter (every 7th step)."""
    cfg = Config(**CASES[case])
    pipe = Pipeline(cfg)
    rig = Rig()
    rng = np.random.default_rng(20240605 + case)
    bias = 0.12
    q = 2.0 * PI / cfg.counts_per_rev
    u_applied = 0.0
    jump = 0
    t = 0.0
    rows = []
    for k in range(N_STEPS):
        dt = 0.01 * (1.0 + 0.03 * math.sin(0.7 * k)) if k % 7 == 3 else 0.01
        if k > 0:
            rig.step(u_applied, dt / 100.0, 100)
            t += dt
        th_r, om_r, ac_r = reference(t)
        raw = math.floor(rig.theta / q) + jump
        if k == 370 and case == 0:
            jump = 10_000_000
            raw += jump
        counts = raw & ((1 << cfg.counter_bits) - 1) if cfg.counter_bits < 64 else raw
        x = Input(
            position_kind=POS_COUNTS,
            counts=int(counts),
            accel=round((rig.a + bias + 0.01 * rng.standard_normal()) / 0.003) * 0.003,
            pitch=math.nan,
            applied_voltage=u_applied,
            theta_ref=th_r,
            omega_ref=om_r,
            accel_ref=ac_r,
        )
        if 150 <= k <= 152:
            x.accel = math.nan
        if k == 160:
            x.accel = 1.0e6
        if k in (200, 201):
            x.position_kind = POS_NONE
        if k == 320:
            x.omega_ref = math.nan
        if k == 330 and case == 1:
            x.applied_voltage = math.nan
        step_dt = {250: 0.0, 300: -0.01, 301: math.nan, 350: 2.0}.get(k, dt)
        out = pipe.step(x, step_dt)
        rows.append((case, k, step_dt, x, out))
        # Zero-order hold: the new command acts over the next interval.
        u_applied = out["voltage"]
    return rows


INPUT_COLUMNS = [
    "position_kind",
    "counts",
    "angle",
    "accel",
    "pitch",
    "applied_voltage",
    "theta_ref",
    "omega_ref",
    "accel_ref",
]
INT_OUTPUTS = {"state", "state_changed", "flags"}


def fmt(v: float) -> str:
    """Shortest round-trip representation (17 significant digits at most); nan/inf as
    C's strtod reads them."""
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(float(v))


def render() -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["case", "step", "dt", *INPUT_COLUMNS, *OUTPUTS])
    for case in CASES:
        for c, k, dt, x, out in scenario(case):
            ins = [
                str(x.position_kind),
                str(x.counts),
                fmt(x.angle),
                fmt(x.accel),
                fmt(x.pitch),
                fmt(x.applied_voltage),
                fmt(x.theta_ref),
                fmt(x.omega_ref),
                fmt(x.accel_ref),
            ]
            outs = [str(int(out[n])) if n in INT_OUTPUTS else fmt(out[n]) for n in OUTPUTS]
            w.writerow([str(c), str(k), fmt(dt), *ins, *outs])
    return buf.getvalue()


def summary(text: str) -> str:
    rows = list(csv.DictReader(io.StringIO(text)))
    lines = []
    for case in CASES:
        rs = [r for r in rows if int(r["case"]) == case]
        states = sorted({int(r["state"]) for r in rs})
        flags = 0
        for r in rs:
            flags |= int(r["flags"])
        amax = max(float(r["alpha"]) for r in rs)
        vmax = max(abs(float(r["voltage"])) for r in rs)
        numin = min(float(r["traction_torque"]) for r in rs)
        lines.append(
            f"case {case}: {len(rs)} steps, detector states {states}, max alpha {amax:.2f} "
            f"rad/s, min nu {numin:.2f} N*m, max |u| {vmax:.2f} V, flags seen {flags:#x}"
        )
    return "\n".join(lines)


#: Where each case with a traction controller must hold the slip over its last 0.25 s
#: [rad/s]: the defaults near their engagement slip (the floor, 0.72 rad/s, above
#: 0.1 * 5 rad/s); Table 2's calibration at a few rad/s.
HELD_SLIP = {0: (0.2 * 0.72, 2.0 * 0.72), 2: (1.0, 5.0)}


def check_loss_handled(text: str, case: int = 0) -> str | None:
    """None if `case` leaves grip and the traction controller handles it: alpha beyond
    the detector's onset_slip, the correction cutting at least half of the tracker's
    torque while not in grip, and alpha held within HELD_SLIP[case]; else what is
    missing."""
    rows = [r for r in csv.DictReader(io.StringIO(text)) if int(r["case"]) == case]
    lost = [r for r in rows if int(r["state"]) != GRIP]
    if not lost:
        return f"case {case}: the detector never leaves grip"
    if max(float(r["alpha"]) for r in lost) <= Config().onset_slip:
        return f"case {case}: no slip beyond the detector's onset_slip"
    cut = max(
        -float(r["traction_torque"]) / abs(float(r["tracker_torque"]))
        for r in lost
        if abs(float(r["tracker_torque"])) > 0.1
    )
    if cut < 0.5:
        return f"case {case}: the traction controller cuts at most {cut:.0%} of tau"
    tail = [float(r["alpha"]) for r in rows[-25:]]
    lo, hi = HELD_SLIP[case]
    if max(tail) > hi or min(tail) < lo:
        return f"case {case}: slip not held in [{lo:g}, {hi:g}] rad/s over the last 0.25 s"
    return None


def _tail(text: str, case: int, n: int = 25) -> list[dict]:
    return [r for r in csv.DictReader(io.StringIO(text)) if int(r["case"]) == case][-n:]


# ------------------------------------------------------------------ --check
#: Tolerance of ``--check`` on every real column: |new - old| <= CHECK_RTOL * max(1, |old|),
#: the form and value of the C replay's (tests/c/golden.c). What it guards: that the
#: committed CSV is still this reference's output to the precision the replay holds the
#: C ABI to. What it lets through: the last bits that another CPU rounds differently
#: (BLAS kernels in solve_discrete_are, NumPy's SIMD and libm transcendental functions).
#: Measured: at most 2.8e-13 relative on an AMD EPYC without AVX-512 (issue 11) and
#: 1.1e-13 here under OPENBLAS_CORETYPE=Haswell/Prescott and NumPy's AVX-512 paths
#: disabled; a change of the model moves values by orders of magnitude more. Integer
#: columns (case, step, position kind, counts, state, state_changed, flags) and the
#: NaN/inf pattern must be identical: a flipped detector state is a real difference.
CHECK_RTOL = 1e-12
_INT_COLUMNS = {"case", "step", "position_kind", "counts", *INT_OUTPUTS}


def compare(old: str, new: str, rtol: float = CHECK_RTOL) -> tuple[list[str], dict]:
    """Compare two renderings of the golden CSV.

    Returns
    -------
    problems : list of str
        One line per difference beyond the tolerance (empty: the same within it).
    stats : dict
        ``rows``, ``rows_differing`` (in any bit), ``max_rel`` (largest
        |new - old| / max(1, |old|) over the real columns).
    """
    a = list(csv.reader(io.StringIO(old)))
    b = list(csv.reader(io.StringIO(new)))
    stats = {"rows": max(len(b) - 1, 0), "rows_differing": 0, "max_rel": 0.0}
    if not a or a[0] != b[0]:
        return [f"header {a[0] if a else None} != {b[0]}"], stats
    if len(a) != len(b):
        return [f"{len(a) - 1} rows, the reference now gives {len(b) - 1}"], stats
    head = b[0]
    problems: list[str] = []
    for i, (ra, rb) in enumerate(zip(a[1:], b[1:], strict=True), start=2):
        if ra != rb:
            stats["rows_differing"] += 1
        for col, x, y in zip(head, ra, rb, strict=True):
            if x == y:
                continue
            where = f"line {i} (case {rb[0]}, step {rb[1]}) {col}"
            if col in _INT_COLUMNS:
                problems.append(f"{where}: {x} != {y}")
                continue
            fx, fy = float(x), float(y)
            if not (math.isfinite(fx) and math.isfinite(fy)):
                problems.append(f"{where}: {x} != {y}")
                continue
            rel = abs(fy - fx) / max(1.0, abs(fx))
            stats["max_rel"] = max(stats["max_rel"], rel)
            if rel > rtol:
                problems.append(f"{where}: {x} -> {y} ({rel:.2g} relative > {rtol:g})")
    return problems, stats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="fail if the CSV would change")
    ap.add_argument("--out", type=Path, default=CSV_PATH)
    args = ap.parse_args(argv)
    text = render()
    for case in HELD_SLIP:
        problem = check_loss_handled(text, case)
        if problem is not None:
            print(f"the golden scenario lost its traction-loss coverage: {problem}")
            return 1
    if not any(int(r["case"]) == 3 and abs(float(r["alpha"])) > 2.0 for r in _tail(text, 3)):
        print("the golden scenario lost its peak-seeking coverage: case 3's slip did not move")
        return 1
    if args.check:
        old = args.out.read_text() if args.out.exists() else ""
        problems, st = compare(old, text)
        if problems:
            print(
                f"{args.out}: the reference output changed beyond {CHECK_RTOL:g} relative in "
                f"{len(problems)} value(s) (run without --check to rewrite it):"
            )
            print("\n".join(f"  {p}" for p in problems[:20]))
            return 1
        print(
            f"{args.out}: unchanged within {CHECK_RTOL:g} relative ({st['rows_differing']} of "
            f"{st['rows']} rows differ in the last bits, largest {st['max_rel']:.2g})"
        )
    else:
        args.out.write_text(text)
        print(f"wrote {args.out}")
    print(summary(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
