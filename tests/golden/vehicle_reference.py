"""Independent NumPy/SciPy reference of the vehicle-level estimation blocks of
``traction-core`` (``estimate/standstill.rs``, ``estimate/attitude.rs``,
``estimate/velocity.rs``), and the generator of ``tests/golden/vehicle_vectors.csv``
that ``crates/traction-core/tests/vehicle_golden.rs`` replays.

Written from the equations of docs/estimation.md and the blocks' module docs; it never
imports or calls the Rust code. Where it can, it computes them another way:

* rotations with ``scipy.spatial.transform.Rotation`` (rotation vectors, ZYX Euler
  angles, composition), not the hand-written quaternion algebra of attitude.rs;
* the accelerometer-gain cubic q_t k^3 - q_g k - 4 B^2 = 0 with ``numpy.roots``, not
  Newton's method;
* the velocity filter's process noise as the exact integral
  int_0^h F(s) diag(0, s_b^2) F(s)^T ds of polynomials (``numpy.polynomial``), checked
  against Van Loan's matrix exponential (``scipy.linalg.expm``), and the update in the
  Joseph form (I - K H) P (I - K H)^T + K R K^T, not the scalar closed forms.

One step of the wiring the engineer will build (docs/estimation.md section 3), in order:
attitude.step(imu) -> velocity.step(a_x or NaN, stationary, bias noise ``bn``) ->
velocity.update_speed(wheel 1), update_speed(wheel 2), update_external(ext) for the columns
present -> velocity.reopen_bias() where ``reopen`` is 1 (the caller's reopening, case 1:
flag only) -> velocity.update_zero_velocity() if the attitude output is ``stationary`` ->
velocity.output().

Usage::

    python tests/golden/vehicle_reference.py            # rewrite the CSV
    python tests/golden/vehicle_reference.py --check    # exit 1 if it differs (1e-9)

``--check`` compares numerically (relative 1e-9 of max(|value|, the column's scale),
flags and decisions exactly): another CPU or NumPy/SciPy build rounds the last bits
differently; the algorithm changing moves the numbers by far more. It also checks that
every discrete decision of the scenario (gate, Huber, standstill, CUSUM, trust weight)
is at least 1e-3 relative away from its threshold, so that the f32 build and another
machine take the same branches.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg
from numpy.polynomial import Polynomial
from scipy.spatial.transform import Rotation

HERE = Path(__file__).resolve().parent
CSV_PATH = HERE / "vehicle_vectors.csv"

G = 9.80665
GYRO_LIMIT = 100.0
ACCEL_LIMIT = 1000.0
BIAS_WANDER_TIME = 100.0
REAL_MAX = sys.float_info.max
TINY = sys.float_info.min * 1e3
MARGIN = 1e-3  # required relative distance of every decision from its threshold
# The noise seed: the first from 1 whose scenario keeps every decision MARGIN away
# from its threshold (a decision on the edge would differ between f64 and f32).
SEED = 2

FLAG_BITS = {
    "bad_dt": 1 << 0,
    "missing_measurement": 1 << 1,
    "missing_input": 1 << 2,
    "missing_accel": 1 << 3,
    "calibrating": 1 << 4,
    "saturated": 1 << 5,
    "missing_reference": 1 << 6,
    "encoder_jump": 1 << 7,
    "state_reset": 1 << 8,
    "missing_slip": 1 << 9,
    "missing_gyro": 1 << 10,
    "standstill": 1 << 11,
    "zero_velocity": 1 << 12,
    "external_orientation": 1 << 13,
    "measurement_rejected": 1 << 14,
    "sensor_disagree": 1 << 15,
}
DECISIONS = {"none": 0, "accepted": 1, "down_weighted": 2, "rejected": 3, "missing": 4}


def flag_names(bits: int) -> str:
    return "|".join(n for n, b in FLAG_BITS.items() if bits & b) or "-"


class Margins:
    """The smallest relative distance of a decision from its threshold, per kind."""

    def __init__(self) -> None:
        self.worst: dict[str, tuple[float, str]] = {}

    def note(self, kind: str, value: float, threshold: float, where: str) -> None:
        if not (math.isfinite(value) and math.isfinite(threshold)) or threshold == 0:
            return
        d = abs(value - threshold) / abs(threshold)
        if kind not in self.worst or d < self.worst[kind][0]:
            self.worst[kind] = (d, where)


# ------------------------------------------------------------------ parameters
@dataclass
class AttitudeParams:
    gyro_noise: float = 5.2e-4
    gyro_bias_instability: float = 9.7e-5
    gyro_bias_initial: float = 0.0175
    accel_noise: float = 3e-3
    motion_accel_noise: float = 0.1
    imu_bandwidth: float = 100.0
    accel_gain: float = 0.0
    moving_bias: bool = True
    standstill_window: float = 0.5
    quiet_factor: float = 3.0
    gravity_tolerance: float = 0.5
    mount_roll: float = 0.0
    mount_pitch: float = 0.0
    mount_yaw: float = 0.0
    mount_stationary: bool = False
    mount_window: float = 2.0


@dataclass
class VelocityParams:
    accel_noise: float = 3e-3
    accel_bandwidth: float = 100.0
    motion_accel_noise: float = 0.05
    bias_random_walk: float = 1e-2
    initial_velocity: float = 0.0
    initial_velocity_std: float = 1.0
    initial_bias: float = 0.0
    initial_bias_std: float = 0.5
    zupt_std: float = 0.01
    max_accel: float = 10.0
    max_speed: float = 10.0
    huber_threshold: float = 1.345
    gate: float = 5.0
    cusum_drift: float = 1.0
    cusum_threshold: float = 5.0
    reopen_bias: bool = True


def case_params(case: int) -> tuple[AttitudeParams, VelocityParams]:
    """The two parameter sets of the golden scenario (mirrored in vehicle_golden.rs)."""
    if case == 0:
        return (
            AttitudeParams(mount_roll=0.02, mount_pitch=0.05, mount_yaw=0.1),
            VelocityParams(),
        )
    return (
        AttitudeParams(
            accel_gain=0.5,
            moving_bias=False,
            imu_bandwidth=0.0,
            standstill_window=0.5,
            mount_yaw=-0.3,
            mount_stationary=True,
            mount_window=0.6,
        ),
        VelocityParams(
            accel_bandwidth=0.0,
            bias_random_walk=3e-2,
            initial_velocity=0.2,
            reopen_bias=False,
            huber_threshold=2.0,
            gate=4.0,
        ),
    )


def noise_bandwidth(bandwidth: float, dt: float) -> float:
    nyquist = 0.5 / dt
    return bandwidth if bandwidth > nyquist else nyquist


def derived_gain(p: AttitudeParams) -> float:
    """Positive real root of q_t k^3 - q_g k - 4 B^2 = 0 (numpy.roots), clamped."""
    qg = 0.5 * p.gyro_noise**2
    qt = 0.5 * (p.accel_noise**2 + p.motion_accel_noise**2) / G**2
    roots = np.roots([qt, 0.0, -qg, -4.0 * p.gyro_bias_instability**2])
    k = max(r.real for r in roots if abs(r.imag) < 1e-9 * abs(r) and r.real > 0)
    # Polish to the last bit (numpy.roots goes through an eigenvalue solver).
    for _ in range(3):
        k -= (qt * k**3 - qg * k - 4 * p.gyro_bias_instability**2) / (3 * qt * k**2 - qg)
    return min(max(k, 1e-6), 100.0)


def plausible(v, limit):
    v = np.asarray(v, dtype=float)
    return v if np.all(np.abs(v) <= limit) else None


# ------------------------------------------------------------------ standstill
class Standstill:
    def __init__(self, p: AttitudeParams):
        self.p = p
        self.gyro_stat = 0.0
        self.accel_stat = 0.0
        self.mean = np.zeros(3)
        self.valid_time = 0.0
        self.started = False

    def step(self, gyro, accel, bias, bias_var, dt, margins, where):
        w = plausible(gyro, GYRO_LIMIT)
        f = plausible(accel, ACCEL_LIMIT)
        if w is None or f is None:
            return False
        b = plausible(bias, GYRO_LIMIT)
        b = np.zeros(3) if b is None else b
        pb = bias_var if math.isfinite(bias_var) and bias_var > 0 else 0.0
        band = noise_bandwidth(self.p.imu_bandwidth, dt)
        q2 = self.p.quiet_factor**2
        var_w = q2 * self.p.gyro_noise**2 * band + pb
        var_f = q2 * self.p.accel_noise**2 * band
        e_w = float(np.sum((w - b) ** 2)) / (3.0 * var_w)
        if not self.started:
            self.started = True
            self.mean = f.copy()
            self.gyro_stat = e_w
            self.accel_stat = 0.0
        else:
            c = 1.0 - math.exp(-dt / self.p.standstill_window)
            d = f - self.mean
            e_f = float(np.sum(d**2)) / (3.0 * var_f)
            self.gyro_stat += c * (e_w - self.gyro_stat)
            self.accel_stat += c * (e_f - self.accel_stat)
            self.mean = self.mean + c * d
        self.valid_time += dt
        if self.valid_time > self.p.standstill_window:
            self.valid_time = self.p.standstill_window
        gerr = float(np.linalg.norm(self.mean)) - G
        full = self.valid_time >= self.p.standstill_window
        if full:
            margins.note("standstill.gyro", self.gyro_stat, 1.0, where)
            margins.note("standstill.accel", self.accel_stat, 1.0, where)
            margins.note("standstill.gravity", abs(gerr), self.p.gravity_tolerance, where)
        else:
            margins.note("standstill.time", self.valid_time, self.p.standstill_window, where)
        return (
            full
            and self.gyro_stat <= 1.0
            and self.accel_stat <= 1.0
            and abs(gerr) <= self.p.gravity_tolerance
        )


# ------------------------------------------------------------------ attitude
def tilt_of(f):
    return math.atan2(f[1], f[2]), math.atan2(-f[0], math.hypot(f[1], f[2]))


def level(f, yaw=0.0) -> Rotation:
    roll, pitch = tilt_of(f)
    return Rotation.from_euler("ZYX", [yaw, pitch, roll])


INITIAL_WINDOW = 0.5  # [s]: the attitude starts from the mean specific force over it


class Attitude:
    def __init__(self, p: AttitudeParams):
        self.p = p
        self.k_p = p.accel_gain if p.accel_gain > 0 else derived_gain(p)
        self.k_i = 0.25 * self.k_p**2 if p.moving_bias else 0.0
        self.set_mount(p.mount_roll, p.mount_pitch)
        self.R = Rotation.identity()
        self.initialised = False
        self.init_sum = np.zeros(3)
        self.init_time = 0.0
        self.bias = np.zeros(3)
        self.var0 = p.gyro_bias_initial**2
        self.bias_var = self.var0
        self.det = Standstill(p)
        self.mount_sum = np.zeros(3)
        self.mount_time = 0.0
        self.mount_pending = p.mount_stationary

    def set_mount(self, roll, pitch):
        self.mount_roll, self.mount_pitch = roll, pitch
        self.mount = Rotation.from_euler("ZYX", [self.p.mount_yaw, pitch, roll])  # R_BS

    def step(self, x, dt, margins, where):
        p = self.p
        flags = 0
        gyro = plausible(x["gyro"], GYRO_LIMIT)
        accel = plausible(x["accel"], ACCEL_LIMIT)
        if gyro is None:
            flags |= FLAG_BITS["missing_gyro"]
        if accel is None:
            flags |= FLAG_BITS["missing_accel"]
        band = noise_bandwidth(p.imu_bandwidth, dt)
        self.bias_var = min(
            self.bias_var + p.gyro_bias_instability**2 / BIAS_WANDER_TIME * dt, self.var0
        )
        quiet = self.det.step(x["gyro"], x["accel"], self.bias, self.bias_var, dt, margins, where)
        stationary = bool(x["standstill"]) and quiet
        if stationary:
            flags |= FLAG_BITS["standstill"]
            if gyro is not None:
                r = p.gyro_noise**2 * band
                k = self.bias_var / (self.bias_var + r)
                self.bias = self.bias + k * (gyro - self.bias)
                self.bias_var = self.bias_var * r / (self.bias_var + r)
            if self.mount_pending and accel is not None:
                self.mount_sum = self.mount_sum + accel * dt
                self.mount_time += dt
                margins.note("mount.time", self.mount_time, p.mount_window, where)
                if self.mount_time >= p.mount_window:
                    roll, pitch = tilt_of(self.mount_sum)
                    self.set_mount(roll, pitch)
                    self.mount_pending = False
                    yaw = self.R.as_euler("ZYX")[0]
                    self.R = level(self.mount.apply(self.mount_sum), yaw)
        if self.mount_pending:
            flags |= FLAG_BITS["calibrating"]
        rate = None if gyro is None else self.mount.apply(gyro - self.bias)
        f_b = None if accel is None else self.mount.apply(accel)
        initialising = False
        if not self.initialised and f_b is not None:
            # roll and pitch of the mean specific force so far, the yaw kept
            c = plausible(x["comp"], ACCEL_LIMIT)
            c = np.zeros(3) if c is None else c
            self.init_sum = self.init_sum + (f_b - c) * dt
            self.init_time += dt
            self.R = level(self.init_sum, self.R.as_euler("ZYX")[0])
            initialising = True
            if self.init_time >= INITIAL_WINDOW:
                self.initialised = True
        weight = 0.0
        q = np.asarray(x["orientation"], dtype=float)  # x, y, z, w
        if np.any(np.isnan(q)):
            ext = None
        elif not np.all(np.abs(q) <= 2.0) or abs(float(np.sum(q**2)) - 1.0) > 0.02:
            ext = "bad"
        else:
            ext = Rotation.from_quat(q)  # R_WS
        if isinstance(ext, Rotation):
            flags |= FLAG_BITS["external_orientation"]
            self.R = ext * self.mount.inv()
            self.initialised = True
        else:
            if ext == "bad":
                flags |= FLAG_BITS["missing_measurement"]
            if rate is not None:
                self.R = self.R * Rotation.from_rotvec(rate * dt)
            if f_b is not None and not initialising:
                weight = self.correct(f_b, x["comp"], band, dt, stationary, gyro is not None)
                margins.note("attitude.weight", self.last_dev, self.last_3sig, where)
        yaw, pitch, roll = self.R.as_euler("ZYX")
        up = self.R.inv().apply([0.0, 0.0, 1.0])
        accel_body = np.zeros(3) if f_b is None else f_b - G * up
        rate_body = np.zeros(3) if rate is None else rate
        cp = math.cos(pitch)
        if abs(cp) < 1e-3:
            eyr = rate_body[2]
        else:
            eyr = (rate_body[1] * math.sin(roll) + rate_body[2] * math.cos(roll)) / cp
        quat = self.R.as_quat()  # x, y, z, w
        return {
            "roll": roll,
            "pitch": pitch,
            "yaw": yaw,
            "qx": quat[0],
            "qy": quat[1],
            "qz": quat[2],
            "qw": quat[3],
            "ax": accel_body[0],
            "ay": accel_body[1],
            "az": accel_body[2],
            "wx": rate_body[0],
            "wy": rate_body[1],
            "wz": rate_body[2],
            "yaw_rate": rate_body[2],
            "euler_yaw_rate": eyr,
            "bgx": self.bias[0],
            "bgy": self.bias[1],
            "bgz": self.bias[2],
            "bg_std": math.sqrt(self.bias_var),
            "accel_weight": weight,
            "quiet": int(quiet),
            "stationary": int(stationary),
            "mount_roll": self.mount_roll,
            "mount_pitch": self.mount_pitch,
            "att_flags": flags,
            "_forward": None if f_b is None else accel_body[0],
        }

    def correct(self, f, comp, band, dt, stationary, gyro_ok):
        p = self.p
        c = plausible(comp, ACCEL_LIMIT)
        c = np.zeros(3) if c is None else c
        r = f - c
        n = float(np.linalg.norm(r))
        self.last_dev, self.last_3sig = math.nan, math.nan
        if not n > 1e-3 * G:
            return 0.0
        sig = math.sqrt((p.accel_noise**2 + p.motion_accel_noise**2) * band)
        dev = abs(n - G)
        self.last_dev, self.last_3sig = dev, 3.0 * sig
        weight = 1.0 if dev <= 3.0 * sig else (3.0 * sig / dev) ** 2
        um = r / n
        up = self.R.inv().apply([0.0, 0.0, 1.0])
        e = np.cross(um, up)
        s = float(np.linalg.norm(e))
        if not s > 0:
            return weight
        phi = math.atan2(s, float(um @ up))
        frac = 1.0 - math.exp(-self.k_p * weight * dt)
        self.R = self.R * Rotation.from_rotvec(frac * phi / s * e)
        if self.k_i > 0 and not stationary and gyro_ok:
            es = self.mount.inv().apply(e)
            self.bias = self.bias - self.k_i * weight * dt * phi / s * es
        return weight


# ------------------------------------------------------------------ velocity
def process_noise(h: float, qb: float, var_a: float) -> tuple[np.ndarray, np.ndarray]:
    """F and Q = int_0^h F(s) diag(0, qb) F(s)^T ds + diag(var_a h^2, 0), exactly."""
    s = Polynomial([0.0, 1.0])
    one = Polynomial([1.0])
    fs = [[one, -s], [Polynomial([0.0]), one]]  # F(s)
    q = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            integrand = fs[i][1] * fs[j][1] * qb  # only the bias noise enters
            anti = integrand.integ()
            q[i, j] = anti(h) - anti(0.0)
    q[0, 0] += var_a * h * h
    return np.array([[1.0, -h], [0.0, 1.0]]), q


def van_loan(h: float, qb: float) -> np.ndarray:
    a = np.array([[0.0, -1.0], [0.0, 0.0]])
    m = np.zeros((4, 4))
    m[:2, :2] = -a
    m[:2, 2:] = np.diag([0.0, qb])
    m[2:, 2:] = a.T
    e = scipy.linalg.expm(m * h)
    f = e[2:, 2:].T
    return f @ e[:2, 2:]


class Velocity:
    def __init__(self, p: VelocityParams):
        self.p = p
        self.reset()
        self.record()

    def reset(self):
        p = self.p
        self.x = np.array([p.initial_velocity, p.initial_bias])
        self.P = np.diag([p.initial_velocity_std**2, p.initial_bias_std**2])
        self.g = [0.0, 0.0]

    def record(self):
        self.last = (0.0, 0.0, 0.0, 0.0, 0)
        self.used = 0
        self.rejected = 0
        self.flags = 0

    def step(self, a, h, stationary=False, bias_noise=math.nan):
        p = self.p
        self.record()
        # the bias's random walk plus the caller's (independent) one; NaN, <= 0 = none
        extra = bias_noise if bias_noise > 0 and bias_noise <= REAL_MAX else 0.0
        qb = p.bias_random_walk**2 + extra
        if abs(a) <= ACCEL_LIMIT:
            nm = 0.0 if stationary else p.motion_accel_noise
            var_a = (p.accel_noise**2 + nm**2) * noise_bandwidth(p.accel_bandwidth, h)
            f, q = process_noise(h, qb, var_a)
            self.x = f @ self.x + np.array([a * h, 0.0])
            self.P = f @ self.P @ f.T + q
        else:
            self.flags |= FLAG_BITS["missing_accel"]
            self.P = self.P + np.diag([p.max_accel**2 * h * h / 3.0, qb * h])
        self.finish()
        self.cap()

    def update(self, kind, z, r, margins, where):
        p = self.p
        if not (abs(z) <= 10.0 * p.max_speed and 0.0 < r <= REAL_MAX):
            self.flags |= FLAG_BITS["missing_measurement"]
            if kind != "zero":
                self.last = (0.0, 0.0, 0.0, 0.0, DECISIONS["missing"])
            return
        hm = np.array([[1.0, 0.0]])
        nu = z - self.x[0]
        s = self.P[0, 0] + r
        nis = min(nu * nu / s, REAL_MAX)
        k = p.huber_threshold
        if kind == "zero":
            decision, w = "accepted", 1.0
        else:
            margins.note("velocity.huber", math.sqrt(nis), k, where)
            margins.note("velocity.gate", math.sqrt(nis), p.gate, where)
            if nis <= k * k:
                decision, w = "accepted", 1.0
            elif nis <= p.gate**2:
                decision, w = "down_weighted", k / math.sqrt(nis)
            else:
                decision, w = "rejected", 0.0
        if w > 0:
            r_eff = s / w - self.P[0, 0]
            gain = self.P @ hm.T / (s / w)
            self.x = self.x + (gain * nu).ravel()
            ikh = np.eye(2) - gain @ hm
            self.P = ikh @ self.P @ ikh.T + gain @ gain.T * r_eff
        if kind == "zero":
            self.flags |= FLAG_BITS["zero_velocity"]
            self.g = [0.0, 0.0]
        else:
            if w > 0:
                self.used += 1
            else:
                self.rejected += 1
                self.flags |= FLAG_BITS["measurement_rejected"]
            self.cusum(nu, s, margins, where)
        self.finish()
        self.cap()
        if kind != "zero":
            self.last = (nu, s, nis, w, DECISIONS[decision])

    def cusum(self, nu, s, margins, where):
        p = self.p
        u = min(max(nu / math.sqrt(s), -p.gate), p.gate)
        self.g = [max(0.0, self.g[0] + u - p.cusum_drift), max(0.0, self.g[1] - u - p.cusum_drift)]
        for gi in self.g:
            if gi > 0:
                margins.note("velocity.cusum", gi, p.cusum_threshold, where)
        if max(self.g) > p.cusum_threshold:
            self.flags |= FLAG_BITS["sensor_disagree"]
            self.g = [0.0, 0.0]
            if p.reopen_bias:
                self.reopen(nu)

    def reopen(self, nu):
        self.P[1, 1] = max(self.P[1, 1], self.p.initial_bias_std**2)
        self.P[0, 0] = max(self.P[0, 0], nu * nu)

    def reopen_bias(self):
        """The caller's reopening (after a flag-only alarm): with the step's last speed
        or external innovation."""
        self.reopen(self.last[0])
        self.cap()

    def cap(self):
        p = self.p
        P = self.P
        p11, p12, p22 = P[0, 0], 0.5 * (P[0, 1] + P[1, 0]), P[1, 1]
        if p22 > p.initial_bias_std**2:
            p12 *= math.sqrt(p.initial_bias_std**2 / p22)
            p22 = p.initial_bias_std**2
        if p11 > p.max_speed**2:
            p12 *= math.sqrt(p.max_speed**2 / p11)
            p11 = p.max_speed**2
        p11 = p11 if p11 > TINY else TINY
        p22 = p22 if p22 > TINY else TINY
        lim = math.sqrt(p11) * math.sqrt(p22)
        p12 = min(max(p12, -lim), lim)
        self.P = np.array([[p11, p12], [p12, p22]])
        if self.x[0] > p.max_speed:
            self.x[0] = p.max_speed
            self.flags |= FLAG_BITS["saturated"]
        elif self.x[0] < -p.max_speed:
            self.x[0] = -p.max_speed
            self.flags |= FLAG_BITS["saturated"]

    def finish(self):
        if not (np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.P))):
            self.reset()
            self.flags |= FLAG_BITS["state_reset"]

    def output(self):
        nu, s, nis, w, dec = self.last
        return {
            "v": self.x[0],
            "v_std": math.sqrt(self.P[0, 0]),
            "b": self.x[1],
            "b_std": math.sqrt(self.P[1, 1]),
            "innovation": nu,
            "innovation_variance": s,
            "nis": nis,
            "weight": w,
            "decision": dec,
            "used": self.used,
            "rejected": self.rejected,
            "cusum_pos": self.g[0],
            "cusum_neg": self.g[1],
            "vel_flags": self.flags,
        }


# ------------------------------------------------------------------ scenario
INPUTS = (
    "case k dt gx gy gz fx fy fz ox oy oz ow cx cy cz standstill s1 r1 s2 r2 se re bn reopen"
).split()
OUTPUTS = (
    "roll pitch yaw qx qy qz qw ax ay az wx wy wz yaw_rate euler_yaw_rate bgx bgy bgz bg_std "
    "accel_weight quiet stationary mount_roll mount_pitch att_flags v v_std b b_std innovation "
    "innovation_variance nis weight decision used rejected cusum_pos cusum_neg vel_flags"
).split()


def scenario(case: int) -> list[dict]:
    """A scripted drive with variable dt (0.01-0.05 s): standstill on a slope; a
    smooth start, a changing pitch, a turn (3-5 s) and a stop; NaN samples; wheel
    speeds (one of them spinning once, doubtful once, missing twice); an external
    velocity now and then. Case 0: the configured mount, the defaults, an external
    orientation for ten steps, the kinematic compensation, and an accelerometer bias
    step of -0.3 m/s^2 at 6 s. Case 1: a mount estimated at standstill, other
    parameters (case_params), no compensation."""
    rng = np.random.default_rng(SEED + case)
    p_att, _ = case_params(case)
    if case == 0:
        mount = Rotation.from_euler("ZYX", [p_att.mount_yaw, p_att.mount_pitch, p_att.mount_roll])
        gyro_bias = np.array([0.004, -0.003, 0.006])
        t0, t1, n = 1.5, 8.5, 480  # moving between t0 and t1
    else:
        mount = Rotation.from_euler("ZYX", [p_att.mount_yaw, 0.04, -0.03])
        gyro_bias = np.array([-0.002, 0.005, 0.001])
        t0, t1, n = 1.5, 5.5, 300
    dts = [0.01, 0.02, 0.013, 0.05, 0.017, 0.033]
    rows = []
    t = 0.0
    R_prev = None
    for k in range(n):
        dt = dts[(k * 7 + k // 5) % len(dts)] if k > 5 else 0.011
        t += dt
        moving = t0 < t < t1
        # v = vmax (1 - cos(2 pi (t - t0)/T))/2 from rest to rest over T = t1 - t0.
        om = 2.0 * math.pi / (t1 - t0)
        v = 0.4 * (1.0 - math.cos(om * (t - t0))) if moving else 0.0
        acc = 0.4 * om * math.sin(om * (t - t0)) if moving else 0.0
        roll = 0.03 + (0.02 * math.sin(0.7 * (t - t0)) if moving else 0.0)
        pitch = -0.02 + (0.05 * math.sin(0.4 * (t - t0)) if moving else 0.0)
        yaw_rate = 0.3 if 3.0 < t < 5.0 else 0.0
        yaw = 0.3 * (min(max(t, 3.0), 5.0) - 3.0)
        R = Rotation.from_euler("ZYX", [yaw, pitch, roll])
        # The gyro sample moves the attitude of the previous sample to this one's.
        w_b = np.zeros(3) if R_prev is None else (R_prev.inv() * R).as_rotvec() / dt
        R_prev = R
        up = R.inv().apply([0.0, 0.0, 1.0])
        a_b = np.array([acc, yaw_rate * v, 0.0])
        f_b = a_b + G * up
        if case == 0 and t > 6.0:
            f_b[0] -= 0.3  # the accelerometer bias step
        gyro = mount.inv().apply(w_b) + gyro_bias + 2e-3 * rng.standard_normal(3)
        accel = mount.inv().apply(f_b) + 0.02 * rng.standard_normal(3)
        comp = [acc, yaw_rate * v, 0.0] if (moving and case == 0) else [math.nan] * 3
        orient = [math.nan] * 4
        s1 = r1 = s2 = r2 = se = re = math.nan
        if moving:
            s1, r1 = v + 0.02 * rng.standard_normal(), 0.02**2
            if k % 2 == 0:
                s2, r2 = v + 0.03 * rng.standard_normal(), 0.03**2
            if k % 25 == 3:
                se, re = v + 0.01 * rng.standard_normal(), 0.01**2
        if k == 60:
            gyro[1] = math.nan
        if k == 61:
            accel[2] = math.inf
        if k == 120:
            s2, r2 = v + 2.0, 0.03**2  # a spinning wheel: rejected
        if k == 122:
            s2, r2 = None, 0.03**2  # a doubtful one: 2.5 sigma off, set when it is used
        if k == 150:
            s1 = math.nan
        if k == 152:
            s2, r2 = v, -1.0
        if case == 0 and 200 <= k < 210:
            orient = list((R * mount).as_quat())  # R_WS = R_WB R_BS
        if k == 211:
            orient = [0.0, 0.0, 0.0, 1.3]
        # the vehicle's extra bias noise while turning, sigma_h^2 |yaw rate| (sigma_h =
        # the bias prior); and, in case 1 (flag only), the caller reopening the bias once
        bn = 0.5**2 * yaw_rate if yaw_rate > 0 else math.nan
        reopen = int(case == 1 and k == 180)
        rows.append(
            {
                "case": case,
                "k": k,
                "dt": dt,
                "gx": gyro[0],
                "gy": gyro[1],
                "gz": gyro[2],
                "fx": accel[0],
                "fy": accel[1],
                "fz": accel[2],
                "ox": orient[0],
                "oy": orient[1],
                "oz": orient[2],
                "ow": orient[3],
                "cx": comp[0],
                "cy": comp[1],
                "cz": comp[2],
                "standstill": int(not moving),
                "s1": s1,
                "r1": r1,
                "s2": s2,
                "r2": r2,
                "se": se,
                "re": re,
                "bn": bn,
                "reopen": reopen,
            }
        )
    return rows


def run(rows: list[dict], margins: Margins) -> list[dict]:
    out = []
    case = rows[0]["case"]
    p_att, p_vel = case_params(case)
    att = Attitude(p_att)
    vel = Velocity(p_vel)
    for r in rows:
        where = f"case {case} step {r['k']}"
        x = {
            "gyro": [r["gx"], r["gy"], r["gz"]],
            "accel": [r["fx"], r["fy"], r["fz"]],
            "orientation": [r["ox"], r["oy"], r["oz"], r["ow"]],
            "comp": [r["cx"], r["cy"], r["cz"]],
            "standstill": r["standstill"],
        }
        a = att.step(x, r["dt"], margins, where)
        vel.step(
            math.nan if a["_forward"] is None else a["_forward"],
            r["dt"],
            bool(a["stationary"]),
            r["bn"],
        )
        for kind, z, var in (("speed", "s1", "r1"), ("speed", "s2", "r2"), ("ext", "se", "re")):
            if r[z] is None:
                # 2.5 sigma above v-hat: down-weighted (Huber), not rejected.
                r[z] = float(vel.x[0] + 2.5 * math.sqrt(vel.P[0, 0] + r[var]))
            if not (math.isnan(r[z]) and math.isnan(r[var])):
                vel.update(kind, r[z], r[var], margins, where)
        if r["reopen"]:
            vel.reopen_bias()
        if a["stationary"]:
            vel.update("zero", 0.0, p_vel.zupt_std**2, margins, where)
        o = {k: v for k, v in a.items() if not k.startswith("_")}
        o.update(vel.output())
        out.append(o)
    return out


def generate() -> tuple[str, Margins]:
    margins = Margins()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(INPUTS + OUTPUTS)
    for case in (0, 1):
        rows = scenario(case)
        outs = run(rows, margins)
        for r, o in zip(rows, outs, strict=True):
            line = [
                repr(float(r[c])) if c not in ("case", "k", "standstill", "reopen") else str(r[c])
                for c in INPUTS
            ]
            for c in OUTPUTS:
                if c in ("att_flags", "vel_flags"):
                    line.append(flag_names(int(o[c])))
                elif c in ("quiet", "stationary", "decision", "used", "rejected"):
                    line.append(str(int(o[c])))
                else:
                    line.append(repr(float(o[c])))
            w.writerow(line)
    return buf.getvalue(), margins


def coverage(text: str) -> list[str]:
    """What the scenario must exercise; a list of what it does not."""
    rows = list(csv.DictReader(io.StringIO(text)))
    flags = set()
    for r in rows:
        flags |= set(r["att_flags"].split("|")) | set(r["vel_flags"].split("|"))
    want = [
        "missing_gyro",
        "missing_accel",
        "missing_measurement",
        "standstill",
        "zero_velocity",
        "external_orientation",
        "measurement_rejected",
        "sensor_disagree",
        "calibrating",
    ]
    missing = [f"flag {f}" for f in want if f not in flags]
    decisions = {int(r["decision"]) for r in rows}
    missing += [f"decision {d}" for d, v in DECISIONS.items() if v not in decisions]
    if max(abs(float(r["yaw_rate"])) for r in rows) < 0.2:
        missing.append("a turn")
    return missing


def compare(old: str, new: str, rel: float) -> list[str]:
    a = list(csv.DictReader(io.StringIO(old)))
    b = list(csv.DictReader(io.StringIO(new)))
    if len(a) != len(b):
        return [f"{len(a)} rows committed, {len(b)} generated"]
    errs = []
    exact = {
        "case",
        "k",
        "standstill",
        "reopen",
        "quiet",
        "stationary",
        "decision",
        "used",
        "rejected",
        "att_flags",
        "vel_flags",
    }
    for i, (ra, rb) in enumerate(zip(a, b, strict=True)):
        for c in ra:
            if c in exact:
                if ra[c] != rb[c]:
                    errs.append(f"row {i} {c}: {ra[c]} vs {rb[c]}")
                continue
            x, y = float(ra[c]), float(rb[c])
            if x == y or (math.isnan(x) and math.isnan(y)):
                continue
            if not abs(x - y) <= rel * max(abs(y), 1e-3):
                errs.append(f"row {i} {c}: {x!r} vs {y!r}")
    return errs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="fail if the CSV would change")
    ap.add_argument("--out", type=Path, default=CSV_PATH)
    args = ap.parse_args(argv)
    # The closed-form process noise against Van Loan's expm (its own rounding is
    # relative to the block matrix's norm: 1e-9 is its accuracy here, not ours).
    for h in (0.01, 0.05, 0.3):
        _, q = process_noise(h, 1e-4, 0.0)
        vl = van_loan(h, 1e-4)
        assert np.allclose(q, vl, rtol=1e-6, atol=1e-18), (q, vl)
    text, margins = generate()
    problems = [f"scenario lacks {m}" for m in coverage(text)]
    for kind, (d, where) in sorted(margins.worst.items()):
        if d < MARGIN:
            problems.append(f"{kind} within {d:.1e} of its threshold at {where}")
    if args.check:
        if not args.out.exists():
            problems.append(f"{args.out} missing (run without --check)")
        else:
            errs = compare(args.out.read_text(), text, 1e-9)
            problems += errs[:20]
    else:
        args.out.write_text(text)
    for p in problems:
        print(p, file=sys.stderr)
    if not problems:
        closest = ", ".join(f"{k} {d:.1e}" for k, (d, _) in sorted(margins.worst.items()))
        print(
            f"{args.out.name}: ok ({text.count(chr(10)) - 1} rows; closest to a threshold: "
            f"{closest})"
        )
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
