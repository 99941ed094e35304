//! Attitude from a 3-axis accelerometer and a 3-axis gyro: roll, pitch, gravity removed
//! from the specific force, the body yaw rate, the gyro bias learned at standstill, and
//! the IMU's mounting rotation (docs/estimation.md §1).
//!
//! # Frames (REP-103, REP-145)
//! Body frame B: x forward, y left, z up. Sensor frame S: the IMU's own axes; its
//! samples are in S, with the specific force f = a − g (+g on the up axis at rest).
//! The mount R_BS (sensor → body) is Rz(ψ_m)·Ry(θ_m)·Rx(φ_m) from `mount_roll`,
//! `mount_pitch`, `mount_yaw`, or its roll and pitch are estimated from the mean of f
//! over a stationary window ([`MountSource::Stationary`]: gravity gives the mount's
//! roll and pitch *relative to the ground the vehicle stands on*, so take it on level
//! ground; the yaw of a mount is invisible to gravity and stays the configured one).
//! The attitude q = R_WB (body → a level world frame W, z up) has ZYX Euler angles
//! roll φ, pitch θ, yaw ψ. **Pitch is positive nose down** (right hand about y =
//! left), so at rest on a slope f_x = −g·sin θ and the gravity-free forward
//! acceleration is a_x = f_x + g·sin θ. (`estimate::accel`'s single-axis path takes its
//! pitch positive nose *up*: negate this block's pitch to feed it.)
//!
//! # The filter (Mahony, Hamel, Pflimlin 2008, "Nonlinear complementary filters on
//! the special orthogonal group", IEEE TAC 53(5), the explicit complementary filter)
//! Why not an EKF: the tilt error of a level-ish ground vehicle is a small rotation
//! with first-order dynamics; the complementary filter is the steady-state form of
//! the tilt Kalman filter (its gain is chosen below from the same noise model),
//! globally convergent on SO(3), and costs a few dozen multiplications without a
//! covariance to keep positive definite. One step of length dt, in order:
//!
//! 1. gyro-bias variance predicted: P_b ← min(P_b + (B²/T_B)·dt, P_b0) (a random walk
//!    that wanders by the bias instability B in T_B = 100 s, [`BIAS_WANDER_TIME`]);
//! 2. the standstill detector ([`crate::estimate::standstill`]) on ω_S − b̂, f_S;
//!    *stationary* = the caller's `standstill` ∧ the IMU is quiet;
//! 3. stationary: the gyro reads its bias (the vehicle does not rotate), so each axis
//!    is a scalar Kalman update b̂ ← b̂ + K(ω_S − b̂), K = P_b/(P_b + R_g),
//!    P_b ← P_b R_g/(P_b + R_g), R_g = N_g²·B (one sample's noise, B its noise
//!    bandwidth: [`crate::estimate::standstill::noise_bandwidth`]); the mount window
//!    (if estimating) sums f_S;
//! 4. ω_B = R_BS (ω_S − b̂), f_B = R_BS f_S;
//! 5. an external orientation q_WS (valid `sensor_msgs/Imu.orientation`): q = q_WS ⊗
//!    q_BS⁻¹, and the filter's own steps 6–7 are skipped;
//! 6. gyro propagation, exact for ω_B constant over dt: q ← q ⊗ exp(½ ω_B dt);
//! 7. accelerometer correction: r = f_B − a_c (a_c the caller's kinematic acceleration
//!    estimate, `accel_compensation`), u_m = r/‖r‖, u_p = R_WBᵀ e_z (predicted up),
//!    e = u_m × u_p, φ = atan2(‖e‖, u_m·u_p) (the tilt error angle), weight
//!    w = min(1, (3σ_f/|‖r‖ − g|)²), σ_f² = (N_a² + N_m²)·B; then
//!    q ← q ⊗ exp(½ (1 − e^{−k_P w dt}) φ ê): the error angle decays as
//!    φ̇ = −k_P w φ, discretised exactly (stable for any dt). Mahony's form uses
//!    k_P e (the sine of the angle); the angle itself makes the decay linear, hence
//!    exactly discretisable, and is the same to first order. While moving (not
//!    stationary) and `moving_bias`, Mahony's integral term b̂ ← b̂ − k_I w φ R_BSᵀ ê dt,
//!    k_I = k_P²/4 (a critically damped loop), learns the roll/pitch gyro bias too
//!    (never the bias about gravity: ê ⊥ u_m);
//! 8. outputs from the new q: a_B = f_B − g u_p, φ, θ, ψ.
//!
//! # The gain k_P from the sensors' physics (docs §1.2)
//! The tilt error e of a complementary filter obeys ė = −k_P e + n_g + k_P n_a + b_r:
//! gyro white noise n_g (intensity N_g²/2), the accelerometer reference's noise n_a
//! (intensity (N_a² + N_m²)/(2g²), N_m the vehicle's own unmodelled acceleration,
//! `motion_accel_noise`) and a residual gyro bias b_r (its instability B). Its mean
//! square b_r²/k² + N_g²/(4k) + k (N_a² + N_m²)/(4g²) is smallest at the positive
//! root of q_t k³ − q_g k − 4B² = 0 (q_g = N_g²/2, q_t = (N_a² + N_m²)/(2g²)), which
//! [`Attitude::new`] solves (Newton, from above: monotone). The defaults give
//! k_P ≈ 0.099 rad/s (a 10 s time constant) and a tilt error of ≈ 2e-3 rad RMS
//! (≈ 0.02 m/s² of gravity leak).
//!
//! # Bad input
//! A gyro sample with a non-finite or implausible component ([`GYRO_LIMIT`]): no
//! propagation, no bias sample, rates output 0, [`MISSING_GYRO`]. Accelerometer
//! likewise ([`ACCEL_LIMIT`]): no correction, `accel_body` = 0, [`MISSING_ACCEL`]
//! (use [`AttitudeOutput::forward_accel`], which is `None` then). An orientation with a
//! NaN component is absent (no flag); a finite one whose norm is not 1 within 1 %
//! is refused ([`MISSING_MEASUREMENT`]). A non-finite compensation is none. A state
//! that became non-finite resets (level attitude from the accelerometer, bias 0,
//! [`STATE_RESET`]). Nothing returns NaN.
use crate::error::{check_positive, check_range, ConfigError};
use crate::estimate::standstill::{
    noise_bandwidth, norm2, plausible, Standstill, StandstillInput, StandstillNames,
    StandstillParams, ACCEL_LIMIT, DEFAULT_ACCEL_NOISE, DEFAULT_GYRO_NOISE, DEFAULT_IMU_BANDWIDTH,
    GYRO_LIMIT,
};
use crate::flags::{
    CALIBRATING, EXTERNAL_ORIENTATION, MISSING_ACCEL, MISSING_GYRO, MISSING_MEASUREMENT,
    STANDSTILL, STATE_RESET,
};
use crate::math::{cos, exp, fabs, sin, sqrt, PI};
use crate::{Dt, Real, STANDARD_GRAVITY};

/// T_B: the gyro bias is modelled as a random walk that wanders by its instability B
/// in this time \[s\] (the Allan-deviation minimum of MEMS gyros lies at 10–1000 s).
pub const BIAS_WANDER_TIME: Real = 100.0;

macro_rules! libm2 {
    ($name:ident, $f64:ident, $f32:ident, $doc:expr) => {
        #[doc = $doc]
        #[inline]
        pub(crate) fn $name(y: Real, x: Real) -> Real {
            #[cfg(not(feature = "f32"))]
            {
                libm::$f64(y, x)
            }
            #[cfg(feature = "f32")]
            {
                libm::$f32(y, x)
            }
        }
    };
}
macro_rules! libm1 {
    ($name:ident, $f64:ident, $f32:ident, $doc:expr) => {
        #[doc = $doc]
        #[inline]
        pub(crate) fn $name(x: Real) -> Real {
            #[cfg(not(feature = "f32"))]
            {
                libm::$f64(x)
            }
            #[cfg(feature = "f32")]
            {
                libm::$f32(x)
            }
        }
    };
}
libm2!(atan2, atan2, atan2f, "Four-quadrant arctangent of y/x.");
libm1!(asin, asin, asinf, "Arcsine.");
libm1!(cbrt, cbrt, cbrtf, "Cube root.");

/// Where the mount's roll and pitch come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum MountSource {
    /// `mount_roll`, `mount_pitch`, `mount_yaw` as given (e.g. ROBOT.toml).
    Configured = 0,
    /// Roll and pitch from the mean specific force over the first `mount_window`
    /// seconds of standstill (on level ground); yaw the configured one.
    Stationary = 1,
}

/// The attitude starts from the mean specific force of its first samples over this
/// long \[s\] (roll and pitch; yaw from the gyro), not from one: a single sample of a
/// vibrating or moving robot is off by tenths of a radian (the BorealTC Husky's
/// first samples: −0.39 rad of roll, +0.54 of pitch), which k_P ≈ 0.1 rad/s would take
/// tens of seconds to remove.
pub const INITIAL_WINDOW: Real = 0.5;

/// Parameters of [`Attitude`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct AttitudeParams {
    /// Gyro white-noise density N_g [rad/s/√Hz], (0, 1]. Default 5.2e-4 (0.03 °/s/√Hz,
    /// the upper end of MEMS data sheets: Xsens MTi 10-series 0.03, BMI088 0.014,
    /// ICM-20948 0.015 °/s/√Hz).
    pub gyro_noise: Real,
    /// Gyro in-run bias instability B [rad/s], (0, 0.1]. Default 9.7e-5 (20 °/h: Xsens
    /// MTi 10-series 18 °/h, ADIS16470 8 °/h; consumer parts do not state it).
    pub gyro_bias_instability: Real,
    /// Prior standard deviation of the gyro bias (turn-on bias) [rad/s], (0, 1].
    /// Default 0.0175 (1 °/s: BMI088 ±1 °/s, ICM-42688-P ±0.5 °/s).
    pub gyro_bias_initial: Real,
    /// Accelerometer white-noise density N_a [m/s²/√Hz], (0, 10]. Default 3e-3
    /// (300 µg/√Hz: MPU-9250 300, ICM-20948 230, BMI088 175, MTi 10-series 60 µg/√Hz).
    pub accel_noise: Real,
    /// N_m, density of the vehicle's non-gravitational acceleration that
    /// `accel_compensation` does not remove (bumps, vibration, unmodelled
    /// acceleration) [m/s²/√Hz], [0, 100]. Default 0.1 (a ground robot below ≈ 2 m/s:
    /// ≈ 0.3 m/s² RMS over a 10 Hz band).
    pub motion_accel_noise: Real,
    /// Noise bandwidth of the IMU's samples \[Hz\], [0, 1e5]; 0 = each sample is the
    /// mean over its interval. Default 100 (a point sample of a MEMS part with its
    /// ≈ 100 Hz digital low-pass; `standstill::noise_bandwidth`).
    pub imu_bandwidth: Real,
    /// k_P, the accelerometer correction gain [rad/s], [0, 100]; 0 = derived from the
    /// noise model above (module docs; ≈ 0.099 with the defaults). Default 0.
    pub accel_gain: Real,
    /// Learn the roll/pitch gyro bias while moving too (Mahony's integral term,
    /// k_I = k_P²/4). Default true.
    pub moving_bias: bool,
    /// Time constant of the standstill detector's window \[s\], (0, 60]. Default 0.5
    /// (`StandstillParams::window`).
    pub standstill_window: Real,
    /// How many times its own noise the IMU may move and still be quiet \[-\],
    /// [1, 100]. Default 3.
    pub quiet_factor: Real,
    /// Largest |‖f̄‖ − g| at rest [m/s²], (0, 10]. Default 0.5.
    pub gravity_tolerance: Real,
    /// Mount roll φ_m of the sensor in the body frame \[rad\], [−π, π]. Default 0.
    pub mount_roll: Real,
    /// Mount pitch θ_m \[rad\], [−π/2, π/2]. Default 0.
    pub mount_pitch: Real,
    /// Mount yaw ψ_m \[rad\], [−π, π]. Default 0.
    pub mount_yaw: Real,
    /// Where the mount's roll and pitch come from. Default `Configured`.
    pub mount_source: MountSource,
    /// Standstill time averaged for a [`MountSource::Stationary`] mount \[s\], (0, 600].
    /// Default 2 (the tilt of the mean is then known to ≈ σ_f/(g√(2B·2 s)) ≈ 1e-4 rad).
    pub mount_window: Real,
}

impl Default for AttitudeParams {
    fn default() -> Self {
        let s = StandstillParams::default();
        Self {
            gyro_noise: DEFAULT_GYRO_NOISE,
            gyro_bias_instability: 9.7e-5,
            gyro_bias_initial: 0.0175,
            accel_noise: DEFAULT_ACCEL_NOISE,
            motion_accel_noise: 0.1,
            imu_bandwidth: DEFAULT_IMU_BANDWIDTH,
            accel_gain: 0.0,
            moving_bias: true,
            standstill_window: s.window,
            quiet_factor: s.quiet_factor,
            gravity_tolerance: s.gravity_tolerance,
            mount_roll: 0.0,
            mount_pitch: 0.0,
            mount_yaw: 0.0,
            mount_source: MountSource::Configured,
            mount_window: 2.0,
        }
    }
}

impl AttitudeParams {
    /// The standstill detector's parameters (the same noise model).
    pub fn standstill(&self) -> StandstillParams {
        StandstillParams {
            window: self.standstill_window,
            gyro_noise: self.gyro_noise,
            accel_noise: self.accel_noise,
            imu_bandwidth: self.imu_bandwidth,
            quiet_factor: self.quiet_factor,
            gravity_tolerance: self.gravity_tolerance,
        }
    }
}

/// One step's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeInput {
    /// Angular rate in the sensor frame [rad/s]; a non-finite component = missing.
    pub gyro: [Real; 3],
    /// Specific force in the sensor frame [m/s²] (+g up at rest); non-finite = missing.
    pub accel: [Real; 3],
    /// External orientation of the sensor frame in a world frame (z up), a unit
    /// quaternion in the ROS order (x, y, z, w) (`sensor_msgs/Imu.orientation` when
    /// its `orientation_covariance[0]` ≠ −1, REP-145); a NaN component = none.
    pub orientation_xyzw: [Real; 4],
    /// The vehicle's kinematic acceleration in the body frame [m/s²], removed from
    /// the specific force before it is used as the gravity reference: forward the
    /// grip wheels' r·ω̇, left ψ̇·v̂ (centripetal), up 0. A non-finite component = none.
    pub accel_compensation: [Real; 3],
    /// The caller says the vehicle stands still (e.g. every wheel ≈ 0).
    pub standstill: bool,
}

impl AttitudeInput {
    /// An IMU sample without external orientation or compensation.
    pub fn imu(gyro: [Real; 3], accel: [Real; 3], standstill: bool) -> Self {
        Self {
            gyro,
            accel,
            orientation_xyzw: [Real::NAN; 4],
            accel_compensation: [Real::NAN; 3],
            standstill,
        }
    }
}

/// One step's output (every field finite).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeOutput {
    /// Roll φ \[rad\] (ZYX Euler, right hand about x forward: left side up positive).
    pub roll: Real,
    /// Pitch θ \[rad\] (right hand about y left: nose **down** positive).
    pub pitch: Real,
    /// Yaw ψ \[rad\]: integrated gyro (drifts; the world's when the orientation is
    /// external).
    pub yaw: Real,
    /// q = R_WB (body → level world) in the ROS order (x, y, z, w).
    pub quaternion_xyzw: [Real; 4],
    /// Gravity-free acceleration a_B = f_B − g·R_WBᵀ e_z in the body frame [m/s²];
    /// a_B\[0\] is the forward a_x. 0 when the accelerometer sample was missing.
    pub accel_body: [Real; 3],
    /// Angular rate in the body frame, bias removed [rad/s]; 0 when the gyro was missing.
    pub rate_body: [Real; 3],
    /// Body yaw rate ψ̇ = rate_body\[2\] (about the body's up axis: what skid-steer
    /// kinematics relate to the wheel-speed difference) [rad/s].
    pub yaw_rate: Real,
    /// Euler yaw rate (ω_y sin φ + ω_z cos φ)/cos θ [rad/s] (heading change in the
    /// level frame); the body rate when |cos θ| < 1e-3.
    pub euler_yaw_rate: Real,
    /// Gyro bias estimate in the sensor frame [rad/s].
    pub gyro_bias: [Real; 3],
    /// Standard deviation of each component of `gyro_bias` [rad/s].
    pub gyro_bias_std: Real,
    /// w, the accelerometer's weight in this step's correction \[-\], [0, 1].
    pub accel_weight: Real,
    /// The IMU is quiet (standstill detector).
    pub quiet: bool,
    /// Quiet and the caller's standstill: use for zero-velocity updates.
    pub stationary: bool,
    /// Still in the initial window ([`INITIAL_WINDOW`]): roll and pitch are the mean
    /// specific force's so far, not yet a filtered attitude.
    pub initialising: bool,
    /// The mount roll in use \[rad\].
    pub mount_roll: Real,
    /// The mount pitch in use \[rad\].
    pub mount_pitch: Real,
    /// Diagnostic flags ([`MISSING_GYRO`], [`MISSING_ACCEL`], [`MISSING_MEASUREMENT`],
    /// [`EXTERNAL_ORIENTATION`], [`STANDSTILL`], [`CALIBRATING`] while a mount is
    /// being estimated, [`STATE_RESET`]).
    pub flags: u32,
}

impl AttitudeOutput {
    /// The forward acceleration a_x [m/s²] for the velocity filter, `None` when this
    /// step's accelerometer sample was missing.
    pub fn forward_accel(&self) -> Option<Real> {
        if self.flags & MISSING_ACCEL != 0 {
            None
        } else {
            Some(self.accel_body[0])
        }
    }
}

type Quat = [Real; 4]; // (w, x, y, z), Hamilton
type Mat3 = [[Real; 3]; 3];

#[inline]
fn qmul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

#[inline]
fn qconj(q: Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// exp(½ v): the unit quaternion of the rotation vector v (angle ‖v‖ about v/‖v‖).
#[inline]
fn qexp(v: [Real; 3]) -> Quat {
    let t2 = norm2(v);
    let t = sqrt(t2);
    // sin(t/2)/t, by its series below 1e-3 rad (next term t⁶/645120 < 2e-24).
    let (c, s) = if t < 1e-3 {
        (
            1.0 - t2 / 8.0 + t2 * t2 / 384.0,
            0.5 - t2 / 48.0 + t2 * t2 / 3840.0,
        )
    } else {
        (cos(0.5 * t), sin(0.5 * t) / t)
    };
    [c, s * v[0], s * v[1], s * v[2]]
}

#[inline]
fn qnormalize(q: Quat) -> Quat {
    let n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// Unit quaternion of ZYX Euler angles: Rz(yaw)·Ry(pitch)·Rx(roll).
fn qeuler(roll: Real, pitch: Real, yaw: Real) -> Quat {
    let (cr, sr) = (cos(0.5 * roll), sin(0.5 * roll));
    let (cp, sp) = (cos(0.5 * pitch), sin(0.5 * pitch));
    let (cy, sy) = (cos(0.5 * yaw), sin(0.5 * yaw));
    [
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ]
}

/// Rotation matrix of a unit quaternion.
fn qmat(q: Quat) -> Mat3 {
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

#[inline]
fn mul(m: &Mat3, v: [Real; 3]) -> [Real; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

#[inline]
fn mul_t(m: &Mat3, v: [Real; 3]) -> [Real; 3] {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

#[inline]
fn cross(a: [Real; 3], b: [Real; 3]) -> [Real; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Up in the body frame, R_WBᵀ e_z (the third row of R_WB).
#[inline]
fn up_in_body(q: Quat) -> [Real; 3] {
    let [w, x, y, z] = q;
    [
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

/// (roll, pitch, yaw), ZYX, of a unit quaternion.
fn euler(q: Quat) -> (Real, Real, Real) {
    let [w, x, y, z] = q;
    let roll = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    let s = 2.0 * (w * y - x * z);
    let pitch = asin(s.clamp(-1.0, 1.0));
    let yaw = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
    (roll, pitch, yaw)
}

/// Roll and pitch of the frame whose up axis reads the specific force `f` at rest:
/// φ = atan2(f_y, f_z), θ = atan2(−f_x, √(f_y² + f_z²)).
fn tilt_of(f: [Real; 3]) -> (Real, Real) {
    (
        atan2(f[1], f[2]),
        atan2(-f[0], sqrt(f[1] * f[1] + f[2] * f[2])),
    )
}

/// The positive root of q_t k³ − q_g k − 4B² = 0 (module docs), by Newton's method
/// from k₀ = √(q_g/q_t) + ∛(4B²/q_t) ≥ the root (f(k₀) ≥ 0, f convex on k > 0: the
/// iterates decrease monotonically to it), clamped to [1e-6, 100] rad/s.
///
/// # Bad input
/// Any positive inputs give a finite gain in the clamp's range (a vanishing reference
/// noise gives 100); the fields are validated by [`Attitude::new`].
pub fn derived_accel_gain(
    gyro_noise: Real,
    gyro_bias_instability: Real,
    accel_noise: Real,
    motion_accel_noise: Real,
) -> Real {
    let g2 = STANDARD_GRAVITY * STANDARD_GRAVITY;
    let qg = 0.5 * gyro_noise * gyro_noise;
    let qt = 0.5 * (accel_noise * accel_noise + motion_accel_noise * motion_accel_noise) / g2;
    let a = qg / qt;
    let c = 4.0 * gyro_bias_instability * gyro_bias_instability / qt;
    // A vanishing reference noise (q_t → 0, or below the type's range): trust the
    // accelerometer as much as allowed.
    if !(qt > 0.0 && a <= Real::MAX && c <= Real::MAX) {
        return 100.0;
    }
    // The root exceeds both √a and ∛c (f is negative at each): beyond the clamp,
    // no iteration is needed (and none overflows).
    let (ra, rc) = (sqrt(a), cbrt(c));
    if ra >= 100.0 || rc >= 100.0 {
        return 100.0;
    }
    let mut k = ra + rc;
    for _ in 0..100 {
        let f = (k * k - a) * k - c;
        let d = 3.0 * k * k - a;
        if !(f > 0.0 && d > 0.0 && f <= Real::MAX) {
            break;
        }
        let next = k - f / d;
        if next.is_nan() || next >= k {
            break; // converged to the last bit
        }
        k = next;
    }
    if k.is_nan() || k < 1e-6 {
        1e-6
    } else if k > 100.0 {
        100.0
    } else {
        k
    }
}

const NAMES: StandstillNames = StandstillNames {
    window: "attitude.standstill_window",
    gyro_noise: "attitude.gyro_noise",
    accel_noise: "attitude.accel_noise",
    imu_bandwidth: "attitude.imu_bandwidth",
    quiet_factor: "attitude.quiet_factor",
    gravity_tolerance: "attitude.gravity_tolerance",
};

/// The attitude filter (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    p: AttitudeParams,
    k_p: Real,
    k_i: Real,
    /// R_BS and its quaternion.
    mount: Mat3,
    mount_q: Quat,
    mount_roll: Real,
    mount_pitch: Real,
    /// R_WB, (w, x, y, z).
    q: Quat,
    initialised: bool,
    /// ∫f_B dt and its time over the initial window.
    init_sum: [Real; 3],
    init_time: Real,
    bias: [Real; 3],
    bias_var: Real,
    bias_var0: Real,
    detector: Standstill,
    mount_sum: [Real; 3],
    mount_time: Real,
    mount_pending: bool,
}

impl Attitude {
    /// A filter with a level attitude, zero bias (variance `gyro_bias_initial²`);
    /// the first accelerometer sample sets roll and pitch.
    ///
    /// # Bad input
    /// A field out of range is an error naming it (`attitude.gyro_noise`, …).
    pub fn new(params: &AttitudeParams) -> Result<Self, ConfigError> {
        let p = params;
        p.standstill().check(&NAMES)?;
        check_positive(
            "attitude.gyro_bias_instability",
            p.gyro_bias_instability,
            0.1,
        )?;
        check_positive("attitude.gyro_bias_initial", p.gyro_bias_initial, 1.0)?;
        check_range(
            "attitude.motion_accel_noise",
            p.motion_accel_noise,
            0.0,
            100.0,
        )?;
        check_range("attitude.accel_gain", p.accel_gain, 0.0, 100.0)?;
        let pi = crate::math::to_f64(PI);
        check_range("attitude.mount_roll", p.mount_roll, -pi, pi)?;
        check_range("attitude.mount_pitch", p.mount_pitch, -pi / 2.0, pi / 2.0)?;
        check_range("attitude.mount_yaw", p.mount_yaw, -pi, pi)?;
        check_positive("attitude.mount_window", p.mount_window, 600.0)?;
        let k_p = if p.accel_gain > 0.0 {
            p.accel_gain
        } else {
            derived_accel_gain(
                p.gyro_noise,
                p.gyro_bias_instability,
                p.accel_noise,
                p.motion_accel_noise,
            )
        };
        let mount_q = qeuler(p.mount_roll, p.mount_pitch, p.mount_yaw);
        let var0 = p.gyro_bias_initial * p.gyro_bias_initial;
        Ok(Self {
            p: *p,
            k_p,
            k_i: if p.moving_bias { 0.25 * k_p * k_p } else { 0.0 },
            mount: qmat(mount_q),
            mount_q,
            mount_roll: p.mount_roll,
            mount_pitch: p.mount_pitch,
            q: [1.0, 0.0, 0.0, 0.0],
            initialised: false,
            init_sum: [0.0; 3],
            init_time: 0.0,
            bias: [0.0; 3],
            bias_var: var0,
            bias_var0: var0,
            detector: Standstill::unchecked(&p.standstill()),
            mount_sum: [0.0; 3],
            mount_time: 0.0,
            mount_pending: p.mount_source == MountSource::Stationary,
        })
    }

    /// k_P in use [rad/s] (given, or derived from the noise model).
    pub fn accel_gain(&self) -> Real {
        self.k_p
    }

    /// One IMU sample (module docs, "The filter", for the order).
    ///
    /// # Bad input
    /// See the module docs: missing samples are flagged and skipped, a non-unit
    /// external orientation is refused, a non-finite state resets itself.
    pub fn step(&mut self, input: AttitudeInput, dt: Dt) -> AttitudeOutput {
        let h = dt.get();
        let mut flags = 0;
        let gyro = plausible(input.gyro, GYRO_LIMIT);
        let accel = plausible(input.accel, ACCEL_LIMIT);
        if gyro.is_none() {
            flags |= MISSING_GYRO;
        }
        if accel.is_none() {
            flags |= MISSING_ACCEL;
        }
        let band = noise_bandwidth(self.p.imu_bandwidth, h);

        // 1. Gyro-bias variance: random walk, capped at the prior.
        let q_b = self.p.gyro_bias_instability * self.p.gyro_bias_instability / BIAS_WANDER_TIME;
        self.bias_var += q_b * h;
        if self.bias_var > self.bias_var0 {
            self.bias_var = self.bias_var0;
        }

        // 2. Standstill.
        let det = self.detector.step(
            StandstillInput {
                gyro: input.gyro,
                accel: input.accel,
                gyro_bias: self.bias,
                gyro_bias_variance: self.bias_var,
            },
            dt,
        );
        flags |= det.flags & STATE_RESET;
        let stationary = input.standstill && det.quiet;

        // 3. At standstill the gyro reads its bias.
        if stationary {
            flags |= STANDSTILL;
            if let Some(w) = gyro {
                let r = self.p.gyro_noise * self.p.gyro_noise * band;
                let k = self.bias_var / (self.bias_var + r);
                for (b, wi) in self.bias.iter_mut().zip(w) {
                    *b += k * (wi - *b);
                }
                self.bias_var = self.bias_var * r / (self.bias_var + r);
            }
            if let (true, Some(f)) = (self.mount_pending, accel) {
                for (s, fi) in self.mount_sum.iter_mut().zip(f) {
                    *s += fi * h;
                }
                self.mount_time += h;
                if self.mount_time >= self.p.mount_window {
                    self.finish_mount();
                }
            }
        }
        if self.mount_pending {
            flags |= CALIBRATING;
        }

        // 4. Into the body frame.
        let rate = gyro.map(|w| {
            mul(
                &self.mount,
                [
                    w[0] - self.bias[0],
                    w[1] - self.bias[1],
                    w[2] - self.bias[2],
                ],
            )
        });
        let f_b = accel.map(|f| mul(&self.mount, f));
        // The initial window: roll and pitch of the mean specific force so far (yaw
        // kept), no correction (INITIAL_WINDOW).
        let mut initialising = false;
        if !self.initialised {
            if let Some(f) = f_b {
                // Less the known kinematic acceleration, as the correction does.
                let c = plausible(input.accel_compensation, ACCEL_LIMIT).unwrap_or([0.0; 3]);
                for ((s, fi), ci) in self.init_sum.iter_mut().zip(f).zip(c) {
                    *s += (fi - ci) * h;
                }
                self.init_time += h;
                let (roll, pitch) = tilt_of(self.init_sum);
                let (_, _, yaw) = euler(self.q);
                self.q = qeuler(roll, pitch, yaw);
                initialising = true;
                if self.init_time >= INITIAL_WINDOW {
                    self.initialised = true;
                }
            }
        }

        // 5. External orientation, or 6–7. the filter.
        let mut weight = 0.0;
        match self.external(input.orientation_xyzw) {
            Ok(Some(q_ws)) => {
                flags |= EXTERNAL_ORIENTATION;
                self.q = qnormalize(qmul(q_ws, qconj(self.mount_q)));
                self.initialised = true;
            }
            bad => {
                if bad.is_err() {
                    flags |= MISSING_MEASUREMENT;
                }
                if let Some(w) = rate {
                    self.q = qmul(self.q, qexp([w[0] * h, w[1] * h, w[2] * h]));
                }
                if let (Some(f), false) = (f_b, initialising) {
                    weight = self.correct(
                        f,
                        input.accel_compensation,
                        band,
                        h,
                        stationary,
                        gyro.is_some(),
                    );
                }
                self.q = qnormalize(self.q);
            }
        }

        // A state that is no longer a number restarts from the accelerometer.
        if ![
            self.q[0],
            self.q[1],
            self.q[2],
            self.q[3],
            self.bias[0],
            self.bias[1],
            self.bias[2],
            self.bias_var,
        ]
        .iter()
        .all(|x| x.is_finite())
        {
            flags |= STATE_RESET;
            self.bias = [0.0; 3];
            self.bias_var = self.bias_var0;
            self.q = match f_b {
                Some(f) => {
                    let (roll, pitch) = tilt_of(f);
                    qeuler(roll, pitch, 0.0)
                }
                None => [1.0, 0.0, 0.0, 0.0],
            };
            if !self.q.iter().all(|x| x.is_finite()) {
                self.q = [1.0, 0.0, 0.0, 0.0];
            }
        }

        // 8. Outputs from the new attitude.
        let (roll, pitch, yaw) = euler(self.q);
        let up = up_in_body(self.q);
        let accel_body = match f_b {
            Some(f) => [
                f[0] - STANDARD_GRAVITY * up[0],
                f[1] - STANDARD_GRAVITY * up[1],
                f[2] - STANDARD_GRAVITY * up[2],
            ],
            None => [0.0; 3],
        };
        let rate_body = match rate {
            Some(w) if w.iter().all(|x| x.is_finite()) => w,
            _ => [0.0; 3],
        };
        let cp = cos(pitch);
        let euler_yaw_rate = if fabs(cp) < 1e-3 {
            rate_body[2]
        } else {
            (rate_body[1] * sin(roll) + rate_body[2] * cos(roll)) / cp
        };
        AttitudeOutput {
            roll,
            pitch,
            yaw,
            quaternion_xyzw: [self.q[1], self.q[2], self.q[3], self.q[0]],
            accel_body,
            rate_body,
            yaw_rate: rate_body[2],
            euler_yaw_rate,
            gyro_bias: self.bias,
            gyro_bias_std: sqrt(self.bias_var),
            accel_weight: weight,
            quiet: det.quiet,
            stationary,
            initialising,
            mount_roll: self.mount_roll,
            mount_pitch: self.mount_pitch,
            flags,
        }
    }

    /// `Ok(Some(q))` for a usable orientation (normalised, as (w, x, y, z)), `Ok(None)`
    /// when absent (a NaN component), `Err` when finite but not a unit quaternion
    /// within 1 % (or implausibly large).
    fn external(&self, xyzw: [Real; 4]) -> Result<Option<Quat>, ()> {
        if xyzw.iter().any(|c| c.is_nan()) {
            return Ok(None);
        }
        // fabs(±inf) <= 2 is false: ±inf is refused here too.
        if !xyzw.iter().all(|c| fabs(*c) <= 2.0) {
            return Err(());
        }
        let n2 = xyzw[0] * xyzw[0] + xyzw[1] * xyzw[1] + xyzw[2] * xyzw[2] + xyzw[3] * xyzw[3];
        if fabs(n2 - 1.0) > 0.02 {
            return Err(());
        }
        Ok(Some(qnormalize([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])))
    }

    /// Step 7: the accelerometer correction (and Mahony's integral term); returns
    /// the weight w.
    fn correct(
        &mut self,
        f: [Real; 3],
        comp: [Real; 3],
        band: Real,
        h: Real,
        stationary: bool,
        gyro_ok: bool,
    ) -> Real {
        let c = plausible(comp, ACCEL_LIMIT).unwrap_or([0.0; 3]);
        let r = [f[0] - c[0], f[1] - c[1], f[2] - c[2]];
        let n = sqrt(norm2(r));
        if n.is_nan() || n <= 1e-3 * STANDARD_GRAVITY {
            return 0.0; // free fall: no gravity reference
        }
        let sig = sqrt(
            (self.p.accel_noise * self.p.accel_noise
                + self.p.motion_accel_noise * self.p.motion_accel_noise)
                * band,
        );
        let dev = fabs(n - STANDARD_GRAVITY);
        let weight = if dev <= 3.0 * sig {
            1.0
        } else {
            let x = 3.0 * sig / dev;
            x * x
        };
        let um = [r[0] / n, r[1] / n, r[2] / n];
        let up = up_in_body(self.q);
        let e = cross(um, up);
        let s = sqrt(norm2(e));
        if s.is_nan() || s <= 0.0 {
            return weight; // aligned (or exactly opposite: no defined axis)
        }
        let phi = atan2(s, um[0] * up[0] + um[1] * up[1] + um[2] * up[2]);
        let frac = 1.0 - exp(-self.k_p * weight * h);
        let g = frac * phi / s;
        self.q = qmul(self.q, qexp([g * e[0], g * e[1], g * e[2]]));
        if self.k_i > 0.0 && !stationary && gyro_ok {
            // ḃ = −k_I w φ ê (Mahony's integral), in the sensor frame.
            let es = mul_t(&self.mount, e);
            let gi = self.k_i * weight * h * phi / s;
            for (b, ei) in self.bias.iter_mut().zip(es) {
                *b -= gi * ei;
            }
        }
        weight
    }

    /// The stationary window is complete: the mount's roll and pitch from its mean
    /// specific force, yaw the configured one; the attitude re-levelled through it.
    fn finish_mount(&mut self) {
        let (roll, pitch) = tilt_of(self.mount_sum);
        self.mount_roll = roll;
        self.mount_pitch = pitch;
        self.mount_q = qeuler(roll, pitch, self.p.mount_yaw);
        self.mount = qmat(self.mount_q);
        self.mount_pending = false;
        let (_, _, yaw) = euler(self.q);
        let (r, p) = tilt_of(mul(&self.mount, self.mount_sum));
        self.q = qeuler(r, p, yaw);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    const G: Real = STANDARD_GRAVITY;

    fn dt(x: Real) -> Dt {
        Dt::new(x).unwrap()
    }

    /// The specific force at rest of a body with this roll and pitch.
    fn f_at_rest(roll: Real, pitch: Real) -> [Real; 3] {
        [
            -G * sin(pitch),
            G * sin(roll) * cos(pitch),
            G * cos(roll) * cos(pitch),
        ]
    }

    #[cfg(not(feature = "f32"))]
    const TILT_TOL: Real = 1e-12;
    /// f32: the tilt from atan2 of components rounded to 2⁻²⁴ relative, and the
    /// quaternion's rounding (a few ulps of 1): ≈ 1e-7 rad; 1e-6 states it with margin.
    #[cfg(feature = "f32")]
    const TILT_TOL: Real = 1e-6;

    #[test]
    fn static_tilts_are_read_exactly() {
        for &(roll, pitch) in &[
            (0.0, 0.0),
            (0.1, -0.2),
            (-0.5, 0.3),
            (1.2, 0.7),
            (-2.5, -1.0),
            (0.02, -0.0244),
        ] {
            let mut a = Attitude::new(&AttitudeParams::default()).unwrap();
            let mut o = AttitudeOutput::default();
            for k in 0..500 {
                o = a.step(
                    AttitudeInput::imu([0.0; 3], f_at_rest(roll, pitch), k > 100),
                    dt(0.01),
                );
            }
            assert!((o.roll - roll).abs() < TILT_TOL, "{roll} {pitch}: {o:?}");
            assert!((o.pitch - pitch).abs() < TILT_TOL, "{roll} {pitch}: {o:?}");
            // Gravity removed on the slope leaves a = 0 at rest.
            for ai in o.accel_body {
                assert!(ai.abs() < 10.0 * G * TILT_TOL, "{o:?}");
            }
        }
    }

    #[test]
    fn the_tilt_error_decays_as_exp_minus_kp_t() {
        // A filter that believes it is level while the body is pitched 0.2 rad (a
        // tilt that happened without a gyro reading it): with k_P = 0.5 rad/s the
        // error after t is 0.2·e^{−k_P t} exactly (the correction's axis is fixed).
        let p = AttitudeParams {
            accel_gain: 0.5,
            moving_bias: false,
            ..Default::default()
        };
        let mut a = Attitude::new(&p).unwrap();
        // Level over the initial window (INITIAL_WINDOW), and one step more: fifty
        // f32 sums of 0.01 s fall short of 0.5 s (the pitched sample would then be
        // averaged into the start instead of corrected).
        for _ in 0..51 {
            a.step(
                AttitudeInput::imu([0.0; 3], f_at_rest(0.0, 0.0), false),
                dt(0.01),
            );
        }
        let h = 0.02;
        let mut o = AttitudeOutput::default();
        for k in 1..=250 {
            o = a.step(
                AttitudeInput::imu([0.0; 3], f_at_rest(0.0, 0.2), false),
                dt(h),
            );
            let want = 0.2 - 0.2 * exp(-0.5 * h * k as Real);
            assert!(
                (o.pitch - want).abs() < 10.0 * TILT_TOL,
                "{k}: {} {want}",
                o.pitch
            );
        }
        assert!(o.roll.abs() < TILT_TOL);
    }

    #[test]
    fn gyro_bias_converges_at_standstill_as_the_closed_form() {
        // Noise-free standstill with bias b and a negligible random walk: the Kalman
        // update is the recursive mean with prior P0, b̂_n = b·nP0/(R + nP0) (R one
        // sample's variance, N_g²·B), the "time constant" of the error R·dt/P0.
        let p = AttitudeParams {
            gyro_bias_instability: 1e-12,
            ..Default::default()
        };
        let b = [0.012, -0.02, 0.0075];
        let mut a = Attitude::new(&AttitudeParams {
            moving_bias: false,
            ..p
        })
        .unwrap();
        let h = 0.01;
        let r = p.gyro_noise * p.gyro_noise * 100.0; // B = 100 Hz > Nyquist 50 Hz
        let p0 = p.gyro_bias_initial * p.gyro_bias_initial;
        let mut n = 0;
        for k in 0..300 {
            let o = a.step(AttitudeInput::imu(b, [0.0, 0.0, G], true), dt(h));
            if o.stationary {
                n += 1;
            }
            let want = n as Real * p0 / (r + n as Real * p0);
            let tol = if cfg!(feature = "f32") { 1e-6 } else { 1e-12 };
            for (got, bi) in o.gyro_bias.iter().zip(b) {
                assert!((got - bi * want).abs() <= tol * bi.abs(), "{k}");
            }
            let sd = sqrt(p0 * r / (r + n as Real * p0));
            assert!((o.gyro_bias_std / sd - 1.0).abs() < 1e-5, "{k}");
        }
        // The detector needs one window (0.5 s) before it calls the IMU quiet: the
        // 0.02 rad/s bias is within its prior (the bias variance widens the test).
        assert!(n >= 245, "{n}");
    }

    #[test]
    fn a_constant_yaw_rate_is_read_exactly_after_the_bias_converges() {
        let b = [0.003, -0.004, 0.01];
        // A short detector window, so that the bias is sampled from the 5th sample on
        // (before, the unknown bias tilts the attitude a little: ≈ 3e-4 rad, which
        // the accelerometer then corrects at k_P).
        let mut a = Attitude::new(&AttitudeParams {
            standstill_window: 0.05,
            ..Default::default()
        })
        .unwrap();
        let h = 0.01;
        let mut yaw0 = 0.0;
        for _ in 0..500 {
            // (the yaw the unknown bias turned before it was sampled, ≈ 5e-4 rad)
            yaw0 = a
                .step(AttitudeInput::imu(b, [0.0, 0.0, G], true), dt(h))
                .yaw;
        }
        let rate = 0.3;
        let mut o = AttitudeOutput::default();
        let steps = 1000;
        for _ in 0..steps {
            o = a.step(
                AttitudeInput::imu([b[0], b[1], b[2] + rate], [0.0, 0.0, G], false),
                dt(h),
            );
        }
        // The residual bias after 5 s of standstill at 100 Hz: |b|·R/(R + nP0) with
        // n ≈ 495 quiet samples: 0.01·2.7e-5/0.15 ≈ 2e-6 (the random walk's share,
        // √(R·q_b·dt)-ish, is smaller).
        let tol = 5e-6;
        assert!((o.yaw_rate - rate).abs() < tol, "{o:?}");
        // The Euler rate differs by the residual tilt (≲ 3e-4 rad): ω_z·θ²/2, ω_y·φ.
        assert!((o.euler_yaw_rate - rate).abs() < 1e-5, "{o:?}");
        assert!(o.roll.abs() < 1e-3 && o.pitch.abs() < 1e-3, "{o:?}");
        let yaw = yaw0 + rate * steps as Real * h; // 10 s at 0.3 rad/s = 3 rad < π
        assert!(
            (o.yaw - yaw).abs() < 10.0 * tol * steps as Real * h,
            "{} {yaw}",
            o.yaw
        );
    }

    #[test]
    fn the_mount_is_estimated_from_gravity() {
        let (mr, mp, my) = (0.05, -0.09, 1.2);
        let p = AttitudeParams {
            mount_yaw: my,
            mount_source: MountSource::Stationary,
            ..Default::default()
        };
        let r_bs = qmat(qeuler(mr, mp, my));
        // The vehicle level: the sensor reads R_BSᵀ (0, 0, g).
        let f_level = mul_t(&r_bs, [0.0, 0.0, G]);
        let mut a = Attitude::new(&p).unwrap();
        let mut o = AttitudeOutput::default();
        for _ in 0..400 {
            o = a.step(AttitudeInput::imu([0.0; 3], f_level, true), dt(0.01));
        }
        assert_eq!(o.flags & CALIBRATING, 0, "{o:?}");
        assert!((o.mount_roll - mr).abs() < TILT_TOL, "{o:?}");
        assert!((o.mount_pitch - mp).abs() < TILT_TOL, "{o:?}");
        assert!(o.roll.abs() < TILT_TOL && o.pitch.abs() < TILT_TOL, "{o:?}");
        // The estimated mount is the true one (its yaw the configured one).
        for (row, want) in a.mount.iter().zip(r_bs) {
            for (m, w) in row.iter().zip(want) {
                assert!((m - w).abs() < 4.0 * TILT_TOL, "{:?} {r_bs:?}", a.mount);
            }
        }
        // Read through a yawed mount (its yaw mixes the sensor's roll and pitch), a
        // body on a 0.1 rad nose-down slope, rolled −0.05.
        let f_b = f_at_rest(-0.05, 0.1);
        let mut c = Attitude::new(&AttitudeParams {
            mount_roll: mr,
            mount_pitch: mp,
            mount_yaw: my,
            ..Default::default()
        })
        .unwrap();
        let o = c.step(
            AttitudeInput::imu([0.0; 3], mul_t(&r_bs, f_b), false),
            dt(0.01),
        );
        assert!(
            (o.roll + 0.05).abs() < TILT_TOL && (o.pitch - 0.1).abs() < TILT_TOL,
            "{o:?}"
        );
    }

    #[test]
    fn an_external_orientation_is_used_through_the_mount() {
        let (mr, mp, my) = (0.02, 0.03, -0.4);
        let p = AttitudeParams {
            mount_roll: mr,
            mount_pitch: mp,
            mount_yaw: my,
            ..Default::default()
        };
        let mut a = Attitude::new(&p).unwrap();
        let q_wb = qeuler(0.1, -0.15, 2.0);
        let q_ws = qmul(q_wb, qeuler(mr, mp, my)); // R_WS = R_WB R_BS
        let mut input = AttitudeInput::imu([0.0; 3], [0.0, 0.0, G], false);
        input.orientation_xyzw = [q_ws[1], q_ws[2], q_ws[3], q_ws[0]];
        let o = a.step(input, dt(0.01));
        assert_ne!(o.flags & EXTERNAL_ORIENTATION, 0);
        assert!((o.roll - 0.1).abs() < TILT_TOL, "{o:?}");
        assert!((o.pitch + 0.15).abs() < TILT_TOL, "{o:?}");
        assert!((o.yaw - 2.0).abs() < TILT_TOL, "{o:?}");
        // A non-unit quaternion is refused and flagged; the filter runs on.
        input.orientation_xyzw = [0.0, 0.0, 0.0, 1.5];
        let o = a.step(input, dt(0.01));
        assert_eq!(
            o.flags & (EXTERNAL_ORIENTATION | MISSING_MEASUREMENT),
            MISSING_MEASUREMENT
        );
    }

    #[test]
    fn the_derived_gain_is_the_minimum_of_the_tilt_error() {
        let p = AttitudeParams::default();
        let k = derived_accel_gain(
            p.gyro_noise,
            p.gyro_bias_instability,
            p.accel_noise,
            p.motion_accel_noise,
        );
        assert!((0.09..0.11).contains(&k), "{k}");
        let mse = |k: Real| {
            let g2 = G * G;
            let b = p.gyro_bias_instability;
            b * b / (k * k)
                + p.gyro_noise * p.gyro_noise / (4.0 * k)
                + k * (p.accel_noise * p.accel_noise + p.motion_accel_noise * p.motion_accel_noise)
                    / (4.0 * g2)
        };
        assert!(mse(k) < mse(0.99 * k) && mse(k) < mse(1.01 * k));
        assert_eq!(Attitude::new(&p).unwrap().accel_gain(), k);
        // Extremes stay finite and clamped.
        assert_eq!(derived_accel_gain(1.0, 1e-30, 1e-30, 0.0), 100.0);
        assert_eq!(derived_accel_gain(1.0, 1e-15, 1e-15, 0.0), 100.0);
        let tiny = derived_accel_gain(1e-30, 1e-30, 10.0, 100.0);
        assert!(tiny >= 1e-6 && tiny.is_finite());
    }

    #[test]
    fn missing_samples_are_flagged_and_outputs_stay_finite() {
        let mut a = Attitude::new(&AttitudeParams::default()).unwrap();
        let o = a.step(
            AttitudeInput::imu([Real::NAN, 0.0, 0.0], [0.0, 0.0, G], false),
            dt(0.01),
        );
        assert_eq!(o.flags & MISSING_GYRO, MISSING_GYRO);
        assert_eq!(o.rate_body, [0.0; 3]);
        let o = a.step(
            AttitudeInput::imu([0.0; 3], [0.0, Real::INFINITY, G], false),
            dt(0.01),
        );
        assert_eq!(o.flags & MISSING_ACCEL, MISSING_ACCEL);
        assert_eq!(o.forward_accel(), None);
        let o = a.step(AttitudeInput::imu([0.0; 3], [0.0, 0.0, G], false), dt(0.01));
        assert_eq!(o.forward_accel(), Some(o.accel_body[0]));
    }

    #[test]
    fn bad_params_name_the_field() {
        for (p, name) in [
            (
                AttitudeParams {
                    gyro_noise: 0.0,
                    ..Default::default()
                },
                "attitude.gyro_noise",
            ),
            (
                AttitudeParams {
                    mount_pitch: 2.0,
                    ..Default::default()
                },
                "attitude.mount_pitch",
            ),
            (
                AttitudeParams {
                    standstill_window: Real::NAN,
                    ..Default::default()
                },
                "attitude.standstill_window",
            ),
        ] {
            let e = Attitude::new(&p).unwrap_err();
            let field = match e {
                ConfigError::OutOfRange { field, .. } | ConfigError::NotFinite { field } => field,
                other => panic!("{other:?}"),
            };
            assert_eq!(field, name);
        }
    }

    use proptest::prelude::*;

    /// A sample value: mostly plausible, sometimes NaN, ±inf, huge or tiny.
    pub(crate) fn wild(scale: f64) -> impl Strategy<Value = Real> {
        prop_oneof![
            6 => (-scale..scale).prop_map(|x| x as Real),
            1 => Just(Real::NAN),
            1 => Just(Real::INFINITY),
            1 => Just(Real::NEG_INFINITY),
            1 => (-1e300f64..1e300).prop_map(|x| x as Real),
            1 => (-1e-300f64..1e-300).prop_map(|x| x as Real),
        ]
    }

    pub(crate) fn any_dt() -> impl Strategy<Value = Dt> {
        prop_oneof![
            8 => 1e-4f64..0.3,
            1 => 1e-9f64..1e-4,
            1 => 0.3f64..1e6,
        ]
        .prop_map(|x| Dt::new(x as Real).unwrap_or(Dt::new(0.01).unwrap()))
    }

    fn params() -> impl Strategy<Value = AttitudeParams> {
        (
            -3.0f64..3.0,
            -1.5f64..1.5,
            -3.0f64..3.0,
            any::<bool>(),
            any::<bool>(),
            prop_oneof![Just(0.0f64), 1e-3f64..100.0],
            1e-6f64..1.0,
        )
            .prop_map(|(r, p, y, est, mb, kp, noise)| AttitudeParams {
                mount_roll: r as Real,
                mount_pitch: p as Real,
                mount_yaw: y as Real,
                mount_source: if est {
                    MountSource::Stationary
                } else {
                    MountSource::Configured
                },
                moving_bias: mb,
                accel_gain: kp as Real,
                gyro_noise: noise as Real,
                mount_window: 0.05,
                standstill_window: 0.05,
                ..Default::default()
            })
    }

    fn input() -> impl Strategy<Value = AttitudeInput> {
        (
            proptest::array::uniform3(wild(5.0)),
            proptest::array::uniform3(wild(20.0)),
            proptest::array::uniform4(wild(1.2)),
            proptest::array::uniform3(wild(5.0)),
            any::<bool>(),
        )
            .prop_map(|(gyro, accel, q, comp, standstill)| AttitudeInput {
                gyro,
                accel,
                orientation_xyzw: q,
                accel_compensation: comp,
                standstill,
            })
    }

    proptest! {
        /// Any parameters, any input stream (NaN, ±inf, huge, tiny): every output is
        /// finite, the angles in range, the quaternion a unit one, nothing panics.
        #[test]
        fn outputs_always_finite(
            p in params(),
            steps in proptest::collection::vec((input(), any_dt()), 1..80),
        ) {
            let Ok(mut a) = Attitude::new(&p) else { return Ok(()); };
            for (x, dt) in steps {
                let o = a.step(x, dt);
                let mut all = [0.0 as Real; 24];
                all[..4].copy_from_slice(&o.quaternion_xyzw);
                all[4..7].copy_from_slice(&o.accel_body);
                all[7..10].copy_from_slice(&o.rate_body);
                all[10..13].copy_from_slice(&o.gyro_bias);
                all[13..].copy_from_slice(&[o.roll, o.pitch, o.yaw, o.yaw_rate,
                    o.euler_yaw_rate, o.gyro_bias_std, o.accel_weight, o.mount_roll,
                    o.mount_pitch, 0.0, 0.0]);
                prop_assert!(all.iter().all(|x| x.is_finite()), "{o:?}");
                prop_assert!(o.roll.abs() <= PI && o.yaw.abs() <= PI);
                prop_assert!(o.pitch.abs() <= 0.5 * PI + 1e-6);
                prop_assert!((0.0..=1.0).contains(&o.accel_weight));
                let n2: Real = o.quaternion_xyzw.iter().map(|c| c * c).sum();
                prop_assert!((n2 - 1.0).abs() < 1e-4, "{n2}");
            }
        }
    }
}
