//! The vehicle's longitudinal speed v̂ and the forward accelerometer bias b̂: a
//! two-state Kalman filter predicted with the gravity-free forward acceleration a_x and
//! updated with wheel speeds (each with the variance its caller gives it), zero-velocity
//! updates at standstill and an external velocity (docs/estimation.md §2).
//!
//! # Model
//! x = [v, b]ᵀ, v̇ = a_x − b + n_a, ḃ = n_b (a random walk): a_x is the sample the
//! attitude block gives (or a single-axis accelerometer's), held over the interval it
//! ends (zero-order hold), n_a the sample's noise, n_b of intensity σ_b²
//! (`bias_random_walk`; plus the caller's [`VelocityInput::bias_noise`] over a step,
//! another independent random walk). b is the *effective* forward bias: the sensor's own plus the
//! gravity the attitude filter leaves in a_x (g·δθ, which dominates it: docs §2.3).
//!
//! # Prediction over dt = h (exact for this model, any h)
//! ```text
//! v ← v + (a_x − b) h,   F = [[1, −h], [0, 1]],   P ← F P Fᵀ + Q
//! Q = [[σ_a² h² + σ_b² h³/3, −σ_b² h²/2], [−σ_b² h²/2, σ_b² h]]
//! ```
//! σ_a² = (N_a² + N_m²)·B is one sample's noise variance (the sensor's and the
//! vehicle's vibration, B = max(`accel_bandwidth`, 1/(2h)),
//! `standstill::noise_bandwidth`); its h² is the sample's error held over h, exact for
//! a sample; with `accel_bandwidth` = 0 it is (N_a² + N_m²) h/2, continuous white
//! noise, and predictions compose (two steps of h are one of 2h). The σ_b² terms are
//! Van Loan's integral ∫₀ʰ F(s) diag(0, σ_b²) F(s)ᵀ ds in closed form. A missing a_x: v held
//! (the acceleration is unknown, uniform in ±`max_accel`), P₁₁ += max_accel² h²/3.
//! P₂₂ is capped at its prior and P₁₁ at `max_speed`² (rescaling P₁₂ with them:
//! the covariance stays positive semi-definite), |v̂| at `max_speed`.
//!
//! # A speed measurement z with variance R (wheel: r·ω̂ ∓ ψ̇·b_eff/2; external)
//! ```text
//! ν = z − v,  S = P₁₁ + R,  NIS = ν²/S
//! NIS ≤ k²        accepted,      w = 1
//! k² < NIS ≤ γ²   down-weighted, w = k/√NIS   (Huber: the innovation's influence is
//!                                              capped at k√S)
//! NIS > γ²        rejected (no update)
//! S_w = S/w,  K = [P₁₁, P₁₂]ᵀ/S_w,  x ← x + K ν,  P ← P − K Kᵀ S_w
//! ```
//! (k = `huber_threshold`, γ = `gate`). The down-weighted update is the Kalman update
//! for the inflated variance R_w = S/w − P₁₁, so P stays the covariance of the
//! estimate it goes with.
//!
//! # Persistent disagreement (a sensor fault, or a slip every measured wheel shares)
//! Each speed or external innovation, normalised and clipped, u = clamp(ν/√S, ±γ),
//! feeds a two-sided CUSUM (Page 1954; Basseville & Nikiforov 1993, §2.2):
//! g⁺ ← max(0, g⁺ + u − κ), g⁻ ← max(0, g⁻ − u − κ). Under the model the sequential
//! innovations are white N(0, 1) and the CUSUM rarely crosses h (κ = 1, h = 5: mean
//! run to a false alarm ≈ 5·10⁴ samples); a bias step makes the innovations
//! one-signed and growing, and it crosses within a few samples (3.1 on average at a
//! 3σ shift). Crossing raises [`SENSOR_DISAGREE`], resets g±, and with
//! [`DisagreeAction::ReopenBias`] reopens the state: P₂₂ ← max(P₂₂, prior),
//! P₁₁ ← max(P₁₁, ν²), so that the next measurements re-learn the bias instead of
//! being gated away while v̂ drifts. The clip at γ makes one outlier unable to cross
//! h alone (γ − κ = 4 < 5); two consecutive ones do.
//!
//! # Zero-velocity update
//! z = 0 with R = `zupt_std`², never gated (the caller asserted the standstill: every
//! wheel ≈ 0 and the IMU quiet, `AttitudeOutput::stationary`). Repeated at standstill
//! it pins v̂ to 0 and, through P₁₂, re-takes the bias (b̂ → the mean of a_x). It
//! resets the CUSUM (the disagreement is resolved by the ground truth v = 0).
//!
//! # One step, in order
//! [`Velocity::step`] (the prediction to the time of the measurements that follow),
//! then any number of [`Velocity::update_speed`] (one per grip wheel),
//! [`Velocity::update_external`], [`Velocity::update_zero_velocity`], then
//! [`Velocity::output`] (the step's flags and last innovation accumulate from `step`
//! on). Measurements at other instants than the IMU's: `step` to their time with the
//! last a_x, update, and `step` on with the rest of the interval.
//!
//! # Bad input
//! A non-finite or implausible a_x ([`ACCEL_LIMIT`]) is missing ([`MISSING_ACCEL`],
//! prediction without it). A non-finite or implausible (|z| > 10·`max_speed`)
//! measurement, or a variance that is not finite and > 0, is missing
//! ([`GateDecision::Missing`], [`MISSING_MEASUREMENT`]) and changes nothing. A state
//! that became non-finite resets to the initial one ([`STATE_RESET`]). |v̂| beyond
//! `max_speed` is clamped ([`SATURATED`]). Nothing returns NaN.
use crate::error::{check_positive, check_range, ConfigError};
use crate::estimate::standstill::{noise_bandwidth, ACCEL_LIMIT, DEFAULT_ACCEL_NOISE};
use crate::flags::{
    MEASUREMENT_REJECTED, MISSING_ACCEL, MISSING_MEASUREMENT, SATURATED, SENSOR_DISAGREE,
    STATE_RESET, ZERO_VELOCITY,
};
use crate::math::{fabs, sqrt};
use crate::{Dt, Real};

/// What the gate decided about one measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum GateDecision {
    /// No measurement of this kind in this step.
    #[default]
    None = 0,
    /// Used with its own variance (NIS ≤ k²).
    Accepted = 1,
    /// Used with its variance inflated (k² < NIS ≤ γ², Huber).
    DownWeighted = 2,
    /// Not used (NIS > γ²).
    Rejected = 3,
    /// Not a number, implausible, or without a usable variance: not used.
    Missing = 4,
}

/// What a persistent disagreement ([`SENSOR_DISAGREE`]) does besides the flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum DisagreeAction {
    /// Flag only; the gate goes on deciding.
    Flag = 0,
    /// Flag, and reopen the bias (and v̂'s) variance so the speeds re-teach it.
    ReopenBias = 1,
}

/// Parameters of [`Velocity`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct VelocityParams {
    /// Accelerometer white-noise density N_a [m/s²/√Hz], (0, 10]. Default 3e-3
    /// (300 µg/√Hz: MPU-9250 300, ICM-20948 230, BMI088 175, MTi 10-series 60 µg/√Hz).
    pub accel_noise: Real,
    /// Noise bandwidth of the a_x samples \[Hz\], [0, 1e5]; 0 = each sample is the mean
    /// over its interval. Default 100 (point samples of a MEMS part's ≈ 100 Hz band).
    pub accel_bandwidth: Real,
    /// N_m, density of the error of a_x beyond the sensor's own while the vehicle
    /// moves: its vibration and bumps folded into point samples, the lateral and
    /// vertical acceleration leaking through tilt errors [m/s²/√Hz], [0, 100]; dropped
    /// while `VelocityInput::stationary`. Default 0.05 (a ground robot's driving
    /// vibration, ≈ 0.5 m/s² RMS over a 100 Hz band: the DRIVE logs' Warthog shows
    /// 0.5–0.7 m/s² std of the specific force while driving, 0.02–0.03 standing;
    /// docs §2.3).
    pub motion_accel_noise: Real,
    /// σ_b, random-walk density of the effective forward bias [m/s²/√s], [0, 10].
    /// Default 1e-2: the gravity the attitude filter leaves, g·δθ with δθ ≈ 2e-3 rad
    /// RMS correlated over 1/k_P ≈ 10 s (its defaults), a Gauss–Markov process of
    /// density g·δθ·√(2k_P) ≈ 9e-3 (the sensor's own bias instability, 15–40 µg,
    /// is 100× less). For a single-axis accelerometer (pitch unknown), larger: docs §2.3.
    pub bias_random_walk: Real,
    /// v̂ at the start [m/s], [−100, 100]. Default 0.
    pub initial_velocity: Real,
    /// Prior standard deviation of v [m/s], (0, 100]. Default 1 (a first wheel
    /// update then sets v̂ almost entirely).
    pub initial_velocity_std: Real,
    /// b̂ at the start [m/s²], [−100, 100]. Default 0.
    pub initial_bias: Real,
    /// Prior standard deviation of the bias [m/s²], (0, 100]; also the cap of its
    /// variance and what a reopened bias gets. Default 0.5 (a MEMS zero-g offset of
    /// ±20…60 mg plus a degree of unknown tilt, 0.17 m/s²).
    pub initial_bias_std: Real,
    /// Standard deviation of a zero-velocity update [m/s], (0, 10]. Default 0.01 (a
    /// standing wheel is 0 within one encoder count per sample: 2πr/(CPR·dt) =
    /// 0.009 m/s for r = 0.3 m, 4096 counts, 20 Hz).
    pub zupt_std: Real,
    /// Largest acceleration of the vehicle [m/s²], (0, 1e3]: the spread of the
    /// unknown a_x when a sample is missing. Default 10 (μ·g with μ ≈ 1: no wheeled
    /// vehicle accelerates harder on its own traction).
    pub max_accel: Real,
    /// Largest plausible |v| [m/s], (0, 1e3]: |v̂| and √P₁₁ are capped there. Default 10.
    pub max_speed: Real,
    /// k, the Huber threshold on |ν|/√S \[-\], [0.1, 100]. Default 1.345 (Huber 1981:
    /// 95 % efficiency at the normal).
    pub huber_threshold: Real,
    /// γ, the rejection gate on |ν|/√S \[-\], [huber_threshold, 100]. Default 5 (PX4
    /// EKF2's velocity innovation gate, EKF2_GPS_V_GATE = 5 SD).
    pub gate: Real,
    /// κ, the CUSUM's drift (half the normalised shift it is tuned to) \[-\], [0, 10].
    /// Default 1 (a 2σ shift; the textbook 0.5 alarms on normal driving: real wheel
    /// innovations are correlated, lag-1 ≈ 0.7 on the DRIVE logs at 4 Hz, which
    /// multiplies the variance of their sums by (1 + ρ)/(1 − ρ) ≈ 5; docs §2.5).
    pub cusum_drift: Real,
    /// h, the CUSUM's threshold \[-\], (0, 1e3]. Default 5 (with κ = 1 and white
    /// N(0, 1) innovations: mean run to a false alarm ≈ 5·10⁴ samples, to the alarm
    /// after a 3σ shift 3.1 samples, after 2σ 5.8; docs §2.5).
    pub cusum_threshold: Real,
    /// What a persistent disagreement does. Default `ReopenBias`. (A
    /// [`crate::vehicle::Vehicle`] runs its filter flag-only and reopens the bias
    /// itself, only when it concludes an accelerometer fault; `Flag` here: never.)
    pub on_disagree: DisagreeAction,
}

impl Default for VelocityParams {
    fn default() -> Self {
        Self {
            accel_noise: DEFAULT_ACCEL_NOISE,
            accel_bandwidth: 100.0,
            motion_accel_noise: 0.05,
            bias_random_walk: 1e-2,
            initial_velocity: 0.0,
            initial_velocity_std: 1.0,
            initial_bias: 0.0,
            initial_bias_std: 0.5,
            zupt_std: 0.01,
            max_accel: 10.0,
            max_speed: 10.0,
            huber_threshold: 1.345,
            gate: 5.0,
            cusum_drift: 1.0,
            cusum_threshold: 5.0,
            on_disagree: DisagreeAction::ReopenBias,
        }
    }
}

/// One step's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityInput {
    /// Gravity-free forward acceleration a_x [m/s²] (`AttitudeOutput::forward_accel`);
    /// NaN = missing.
    pub accel: Real,
    /// The vehicle stands still and its IMU is quiet (`AttitudeOutput::stationary`):
    /// a_x carries the sensor's noise only, not the vehicle's vibration (N_m dropped).
    pub stationary: bool,
    /// A measured N_m [m/s²/√Hz] (the vehicle's vibration as its IMU shows it now,
    /// [`crate::vehicle`]) used instead of `motion_accel_noise` while moving; NaN =
    /// the parameter.
    pub motion_noise: Real,
    /// Extra random-walk intensity of the bias over this step [(m/s²)²/s], added to
    /// σ_b² (the vehicle's: an accelerometer bias taken as tilt turns with the yaw,
    /// docs §3.2); NaN or ≤ 0 = none.
    pub bias_noise: Real,
}

impl VelocityInput {
    /// A sample of a moving (or possibly moving) vehicle, N_m the parameter's.
    pub fn moving(accel: Real) -> Self {
        Self {
            accel,
            stationary: false,
            motion_noise: Real::NAN,
            bias_noise: Real::NAN,
        }
    }
}

/// The outcome of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Innovation {
    /// ν = z − v̂ before the update [m/s] (0 when missing).
    pub innovation: Real,
    /// S = P₁₁ + R [(m/s)²] (0 when missing).
    pub variance: Real,
    /// ν²/S \[-\] (0 when missing).
    pub nis: Real,
    /// The Huber weight w \[-\] (1 accepted, k/√NIS down-weighted, 0 rejected/missing).
    pub weight: Real,
    /// The gate's decision.
    pub decision: GateDecision,
}

/// The filter's state after a step and its updates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VelocityOutput {
    /// v̂ [m/s].
    pub velocity: Real,
    /// √P₁₁ [m/s].
    pub velocity_std: Real,
    /// b̂, the effective forward accelerometer bias [m/s²].
    pub bias: Real,
    /// √P₂₂ [m/s²].
    pub bias_std: Real,
    /// The last speed or external update of this step (decision `None` if none).
    pub last: Innovation,
    /// Speed and external measurements used (accepted or down-weighted) in this step.
    pub used: u32,
    /// Speed and external measurements rejected in this step.
    pub rejected: u32,
    /// g⁺, the CUSUM of positive innovations (speeds above v̂) \[-\].
    pub cusum_positive: Real,
    /// g⁻, the CUSUM of negative innovations \[-\].
    pub cusum_negative: Real,
    /// Diagnostic flags of this step ([`MISSING_ACCEL`], [`MISSING_MEASUREMENT`],
    /// [`MEASUREMENT_REJECTED`], [`SENSOR_DISAGREE`], [`ZERO_VELOCITY`], [`SATURATED`],
    /// [`STATE_RESET`]).
    pub flags: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Speed,
    External,
    Zero,
}

/// The velocity filter (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Velocity {
    p: VelocityParams,
    v: Real,
    b: Real,
    p11: Real,
    p12: Real,
    p22: Real,
    g_pos: Real,
    g_neg: Real,
    /// This step's record.
    last: Innovation,
    used: u32,
    rejected: u32,
    flags: u32,
}

impl Velocity {
    /// A filter at its prior (`initial_velocity`, `initial_bias`, their variances,
    /// uncorrelated).
    ///
    /// # Bad input
    /// A field out of range is an error naming it (`velocity.accel_noise`, …);
    /// `gate` < `huber_threshold` is [`ConfigError::OutOfRange`] on `velocity.gate`.
    pub fn new(params: &VelocityParams) -> Result<Self, ConfigError> {
        let p = params;
        check_positive("velocity.accel_noise", p.accel_noise, 10.0)?;
        check_range("velocity.accel_bandwidth", p.accel_bandwidth, 0.0, 1e5)?;
        check_range(
            "velocity.motion_accel_noise",
            p.motion_accel_noise,
            0.0,
            100.0,
        )?;
        check_range("velocity.bias_random_walk", p.bias_random_walk, 0.0, 10.0)?;
        check_range(
            "velocity.initial_velocity",
            p.initial_velocity,
            -100.0,
            100.0,
        )?;
        check_positive(
            "velocity.initial_velocity_std",
            p.initial_velocity_std,
            100.0,
        )?;
        check_range("velocity.initial_bias", p.initial_bias, -100.0, 100.0)?;
        check_positive("velocity.initial_bias_std", p.initial_bias_std, 100.0)?;
        check_positive("velocity.zupt_std", p.zupt_std, 10.0)?;
        check_positive("velocity.max_accel", p.max_accel, 1e3)?;
        check_positive("velocity.max_speed", p.max_speed, 1e3)?;
        check_range("velocity.huber_threshold", p.huber_threshold, 0.1, 100.0)?;
        check_range(
            "velocity.gate",
            p.gate,
            crate::math::to_f64(p.huber_threshold),
            100.0,
        )?;
        check_range("velocity.cusum_drift", p.cusum_drift, 0.0, 10.0)?;
        check_positive("velocity.cusum_threshold", p.cusum_threshold, 1e3)?;
        if fabs(p.initial_velocity) > p.max_speed {
            return Err(ConfigError::Inconsistent {
                fields: "velocity.initial_velocity, velocity.max_speed",
                reason: "|initial_velocity| must not exceed max_speed",
            });
        }
        Ok(Self::at_prior(p))
    }

    fn at_prior(p: &VelocityParams) -> Self {
        Self {
            p: *p,
            v: p.initial_velocity,
            b: p.initial_bias,
            p11: p.initial_velocity_std * p.initial_velocity_std,
            p12: 0.0,
            p22: p.initial_bias_std * p.initial_bias_std,
            g_pos: 0.0,
            g_neg: 0.0,
            last: Innovation::default(),
            used: 0,
            rejected: 0,
            flags: 0,
        }
    }

    /// Predict over `dt` with the forward acceleration (module docs); starts this
    /// step's record (flags, last innovation) and returns the predicted state.
    ///
    /// # Bad input
    /// A non-finite or implausible `input.accel` is missing: v̂ held, its variance
    /// grown by `max_accel`² dt²/3, [`MISSING_ACCEL`].
    pub fn step(&mut self, input: VelocityInput, dt: Dt) -> VelocityOutput {
        let h = dt.get();
        self.last = Innovation::default();
        self.used = 0;
        self.rejected = 0;
        self.flags = 0;
        // σ_b² plus the caller's extra intensity (a sum of independent random walks).
        let extra = if input.bias_noise > 0.0 && input.bias_noise <= Real::MAX {
            input.bias_noise
        } else {
            0.0
        };
        let qb = self.p.bias_random_walk * self.p.bias_random_walk + extra;
        let a = input.accel;
        if fabs(a) <= ACCEL_LIMIT {
            let nm = if input.stationary {
                0.0
            } else if input.motion_noise.is_finite() {
                input.motion_noise
            } else {
                self.p.motion_accel_noise
            };
            let n2 = self.p.accel_noise * self.p.accel_noise + nm * nm;
            let var_a = n2 * noise_bandwidth(self.p.accel_bandwidth, h);
            self.v += (a - self.b) * h;
            // F P Fᵀ + Q, F = [[1, −h], [0, 1]].
            let p11 = self.p11 - 2.0 * h * self.p12
                + h * h * self.p22
                + var_a * h * h
                + qb * h * h * h / 3.0;
            let p12 = self.p12 - h * self.p22 - 0.5 * qb * h * h;
            self.p11 = p11;
            self.p12 = p12;
        } else {
            self.flags |= MISSING_ACCEL;
            self.p11 += self.p.max_accel * self.p.max_accel * h * h / 3.0;
        }
        self.p22 += qb * h;
        self.finish();
        self.cap();
        self.output()
    }

    /// A wheel's speed `speed` [m/s] at the vehicle's reference point (r·ω̂ ∓ ψ̇·b_eff/2)
    /// with its `variance` [(m/s)²] (inflated by the caller as the wheel's slip grows).
    ///
    /// # Bad input
    /// Non-finite or implausible `speed`, or `variance` not finite and > 0: missing
    /// (nothing changes, [`MISSING_MEASUREMENT`]).
    pub fn update_speed(&mut self, speed: Real, variance: Real) -> Innovation {
        self.update(Kind::Speed, speed, variance)
    }

    /// A speed measured `delay` \[s\] ago, z = v(t − delay) [m/s], with its `variance`
    /// [(m/s)²] (a wheel speed that is late, or kept since its sample): predicted as
    /// v̂ − A + b̂·delay with `accel_integral` A = ∫a_x dτ over the filter's predictions
    /// of that interval [m/s] and `delay` the time those predictions covered with an
    /// a_x (v(t) − v(t − d) = A − b·d), so H = [1, d]; gated, down-weighted and fed to
    /// the CUSUM as [`Self::update_speed`], which is this with `delay` = 0.
    ///
    /// # Bad input
    /// As [`Self::update_speed`]; a non-finite `accel_integral` or a `delay` not in
    /// [0, 1e3] is missing.
    pub fn update_speed_delayed(
        &mut self,
        speed: Real,
        variance: Real,
        delay: Real,
        accel_integral: Real,
    ) -> Innovation {
        if delay == 0.0 && accel_integral == 0.0 {
            return self.update(Kind::Speed, speed, variance);
        }
        if !(accel_integral.is_finite() && (0.0..=1e3).contains(&delay)) {
            return self.update(Kind::Speed, Real::NAN, variance);
        }
        self.update_h(Kind::Speed, speed, variance, delay, accel_integral)
    }

    /// An external velocity (visual/lidar odometry, GNSS) along the vehicle's forward
    /// axis [m/s] with its `variance` [(m/s)²]: gated and fed to the CUSUM as a wheel.
    ///
    /// # Bad input
    /// As [`Self::update_speed`].
    pub fn update_external(&mut self, speed: Real, variance: Real) -> Innovation {
        self.update(Kind::External, speed, variance)
    }

    /// A zero-velocity update (module docs): v = 0 with variance `zupt_std`², never
    /// gated; resets the CUSUM; raises [`ZERO_VELOCITY`].
    ///
    /// # Bad input
    /// None possible (no argument).
    pub fn update_zero_velocity(&mut self) -> Innovation {
        let r = self.p.zupt_std * self.p.zupt_std;
        self.update(Kind::Zero, 0.0, r)
    }

    /// The state after this step's prediction and updates, with the step's record.
    ///
    /// # Bad input
    /// None possible (every field is finite by construction).
    pub fn output(&self) -> VelocityOutput {
        VelocityOutput {
            velocity: self.v,
            velocity_std: sqrt(self.p11),
            bias: self.b,
            bias_std: sqrt(self.p22),
            last: self.last,
            used: self.used,
            rejected: self.rejected,
            cusum_positive: self.g_pos,
            cusum_negative: self.g_neg,
            flags: self.flags,
        }
    }

    fn update(&mut self, kind: Kind, z: Real, r: Real) -> Innovation {
        self.update_h(kind, z, r, 0.0, 0.0)
    }

    /// The update with H = [1, d] and the prediction v̂ − A + b̂·d (d = A = 0: a
    /// measurement of v now).
    fn update_h(&mut self, kind: Kind, z: Real, r: Real, d: Real, a_int: Real) -> Innovation {
        // fabs(NaN) <= x is false: one comparison refuses NaN, ±inf and the implausible.
        if !(fabs(z) <= 10.0 * self.p.max_speed && r > 0.0 && r <= Real::MAX) {
            self.flags |= MISSING_MEASUREMENT;
            let out = Innovation {
                decision: GateDecision::Missing,
                ..Innovation::default()
            };
            if kind != Kind::Zero {
                self.last = out;
            }
            return out;
        }
        let delayed = d != 0.0;
        let nu = if delayed {
            z - (self.v - a_int + self.b * d)
        } else {
            z - self.v
        };
        // P Hᵀ = [P₁₁ + d P₁₂, P₁₂ + d P₂₂], S = H P Hᵀ + R.
        let (c1, c2) = (self.p11 + d * self.p12, self.p12 + d * self.p22);
        let s = if delayed {
            c1 + d * c2 + r
        } else {
            self.p11 + r
        };
        // (a ratio beyond the type's range, with a vanishing S, is still a rejection)
        let nis = nu * nu / s;
        let nis = if nis <= Real::MAX { nis } else { Real::MAX };
        let k = self.p.huber_threshold;
        let gate = self.p.gate;
        let (decision, weight) = if kind == Kind::Zero || nis <= k * k {
            (GateDecision::Accepted, 1.0)
        } else if nis <= gate * gate {
            (GateDecision::DownWeighted, k / sqrt(nis))
        } else {
            (GateDecision::Rejected, 0.0)
        };
        if weight > 0.0 && delayed {
            let sw = s / weight;
            let (k1, k2) = (c1 / sw, c2 / sw);
            self.v += k1 * nu;
            self.b += k2 * nu;
            // P − (P Hᵀ)(P Hᵀ)ᵀ/S_w; S_w ≥ H P Hᵀ keeps the diagonal ≥ 0 up to rounding.
            let p11 = self.p11 - k1 * c1;
            let p12 = self.p12 - k1 * c2;
            let p22 = self.p22 - k2 * c2;
            self.p11 = if p11 > 0.0 { p11 } else { 0.0 };
            self.p22 = if p22 > 0.0 { p22 } else { 0.0 };
            let lim = sqrt(self.p11 * self.p22);
            self.p12 = if p12 > lim {
                lim
            } else if p12 < -lim {
                -lim
            } else {
                p12
            };
        } else if weight > 0.0 {
            let sw = s / weight;
            let (k1, k2) = (self.p11 / sw, self.p12 / sw);
            self.v += k1 * nu;
            self.b += k2 * nu;
            // P − K Kᵀ S_w, written so that each term keeps its sign under rounding.
            let rw = sw - self.p11;
            let p22 = self.p22 - k2 * self.p12;
            self.p11 *= rw / sw;
            self.p12 *= rw / sw;
            self.p22 = p22;
        }
        match kind {
            Kind::Zero => {
                self.flags |= ZERO_VELOCITY;
                self.g_pos = 0.0;
                self.g_neg = 0.0;
            }
            Kind::Speed | Kind::External => {
                if weight > 0.0 {
                    self.used += 1;
                } else {
                    self.rejected += 1;
                    self.flags |= MEASUREMENT_REJECTED;
                }
                self.cusum(nu, s);
            }
        }
        self.finish();
        self.cap();
        let out = Innovation {
            innovation: nu,
            variance: s,
            nis,
            weight,
            decision,
        };
        if kind != Kind::Zero {
            self.last = out;
        }
        out
    }

    /// The two-sided CUSUM of the clipped normalised innovation (module docs).
    fn cusum(&mut self, nu: Real, s: Real) {
        let gate = self.p.gate;
        let u = nu / sqrt(s);
        let u = if u > gate {
            gate
        } else if u < -gate {
            -gate
        } else {
            u
        };
        let kappa = self.p.cusum_drift;
        let gp = self.g_pos + u - kappa;
        let gn = self.g_neg - u - kappa;
        self.g_pos = if gp > 0.0 { gp } else { 0.0 };
        self.g_neg = if gn > 0.0 { gn } else { 0.0 };
        if self.g_pos > self.p.cusum_threshold || self.g_neg > self.p.cusum_threshold {
            self.flags |= SENSOR_DISAGREE;
            self.g_pos = 0.0;
            self.g_neg = 0.0;
            if self.p.on_disagree == DisagreeAction::ReopenBias {
                self.reopen(nu);
            }
        }
    }

    /// Reopen the state as [`DisagreeAction::ReopenBias`] does on an alarm (module
    /// docs): P₂₂ ← max(P₂₂, `initial_bias_std`²), P₁₁ ← max(P₁₁, ν²) with ν this
    /// step's last speed or external innovation (0 without one). For a caller that
    /// runs the filter with [`DisagreeAction::Flag`] and decides itself what a
    /// disagreement means ([`crate::vehicle`]: an accelerometer fault, not a slip
    /// every wheel shares).
    ///
    /// # Bad input
    /// None possible (no argument).
    pub fn reopen_bias(&mut self) {
        let nu = self.last.innovation;
        self.reopen(nu);
        self.cap();
    }

    fn reopen(&mut self, nu: Real) {
        let prior = self.p.initial_bias_std * self.p.initial_bias_std;
        if self.p22 < prior {
            self.p22 = prior;
        }
        if self.p11 < nu * nu {
            self.p11 = nu * nu;
        }
    }

    /// What a speed measured `delay` ago would be predicted as, without updating
    /// ([`Self::update_speed_delayed`]'s prediction): (v̂ − A + b̂·d, H P Hᵀ) [m/s],
    /// [(m/s)²]. The caller's own test of one wheel against v̂ (its NIS is
    /// (z − first)²/(second + R)).
    ///
    /// # Bad input
    /// A non-finite argument gives a non-finite prediction (the caller's test fails).
    pub fn predict_delayed(&self, delay: Real, accel_integral: Real) -> (Real, Real) {
        let d = delay;
        let c1 = self.p11 + d * self.p12;
        let c2 = self.p12 + d * self.p22;
        (self.v - accel_integral + self.b * d, c1 + d * c2)
    }

    /// Keep P symmetric positive semi-definite and bounded, and |v̂| ≤ max_speed.
    fn cap(&mut self) {
        let p22_max = self.p.initial_bias_std * self.p.initial_bias_std;
        let p11_max = self.p.max_speed * self.p.max_speed;
        if self.p22 > p22_max {
            // Shrinking one coordinate's spread: P₁₂ scales by the same factor's root.
            self.p12 *= sqrt(p22_max / self.p22);
            self.p22 = p22_max;
        }
        if self.p11 > p11_max {
            self.p12 *= sqrt(p11_max / self.p11);
            self.p11 = p11_max;
        }
        // Rounding must not leave P indefinite: |P₁₂| ≤ √(P₁₁ P₂₂), diagonals > 0.
        let tiny = Real::MIN_POSITIVE * 1e3;
        if self.p11.is_nan() || self.p11 <= tiny {
            self.p11 = tiny;
        }
        if self.p22.is_nan() || self.p22 <= tiny {
            self.p22 = tiny;
        }
        let lim = sqrt(self.p11) * sqrt(self.p22);
        if self.p12 > lim {
            self.p12 = lim;
        } else if self.p12 < -lim {
            self.p12 = -lim;
        }
        let vmax = self.p.max_speed;
        if self.v > vmax {
            self.v = vmax;
            self.flags |= SATURATED;
        } else if self.v < -vmax {
            self.v = -vmax;
            self.flags |= SATURATED;
        }
    }

    /// A state that is no longer a number restarts at the prior.
    fn finish(&mut self) {
        if ![
            self.v, self.b, self.p11, self.p12, self.p22, self.g_pos, self.g_neg,
        ]
        .iter()
        .all(|x| x.is_finite())
        {
            let keep = (self.last, self.used, self.rejected, self.flags);
            *self = Self::at_prior(&self.p);
            (self.last, self.used, self.rejected, self.flags) = keep;
            self.flags |= STATE_RESET;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dt(x: Real) -> Dt {
        Dt::new(x).unwrap()
    }

    /// A small deterministic generator (xorshift64*, Box–Muller) for the noise.
    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            ((self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> Real {
            let (u1, u2) = (self.uniform(), self.uniform());
            ((-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()) as Real
        }
    }

    /// Two predictions of h equal one of 2h when the sample noise is continuous
    /// (accel_bandwidth = 0): the discretisation is exact.
    #[test]
    fn predictions_compose() {
        let p = VelocityParams {
            accel_bandwidth: 0.0,
            ..Default::default()
        };
        let mut a = Velocity::new(&p).unwrap();
        for _ in 0..100 {
            a.step(VelocityInput::moving(0.3), dt(0.05));
            a.update_speed(0.4, 1e-3);
        }
        assert!(a.p22 < 0.5 * 0.25, "not at the cap");
        let mut b = a;
        for _ in 0..2 {
            a.step(VelocityInput::moving(0.3), dt(0.05));
        }
        b.step(VelocityInput::moving(0.3), dt(0.1));
        let tol = if cfg!(feature = "f32") { 1e-6 } else { 1e-14 };
        for (x, y) in [
            (a.v, b.v),
            (a.b, b.b),
            (a.p11, b.p11),
            (a.p12, b.p12),
            (a.p22, b.p22),
        ] {
            assert!((x - y).abs() <= tol * y.abs().max(1e-12), "{x} {y}");
        }
    }

    /// A speed measured `d` ago (H = [1, d]) updates the filter as re-filtering does
    /// without process noise: go back to the state of that time, update it with the
    /// measurement there, and predict again over the same samples (an independent
    /// route to the same posterior; with process noise they differ by the noise
    /// added in between).
    #[test]
    #[cfg(not(feature = "f32"))]
    fn a_delayed_speed_equals_re_filtering_from_its_time() {
        let p = VelocityParams {
            accel_noise: 1e-9,
            motion_accel_noise: 0.0,
            accel_bandwidth: 0.0,
            bias_random_walk: 0.0,
            huber_threshold: 100.0,
            gate: 100.0,
            cusum_threshold: 1e3,
            ..Default::default()
        };
        let mut f = Velocity::new(&p).unwrap();
        let h = 0.01;
        for k in 0..50 {
            f.step(VelocityInput::moving(0.1 + 0.01 * k as Real), dt(h));
            f.update_speed(0.02 * k as Real, 1e-3);
        }
        let back = f; // the state at the measurement's time
        let samples: [Real; 15] = core::array::from_fn(|k| 0.3 - 0.02 * k as Real);
        for &a in &samples {
            f.step(VelocityInput::moving(a), dt(h));
        }
        let integral: Real = samples.iter().map(|a| a * h).sum();
        let d = h * samples.len() as Real;
        let (z, r) = (1.05, 4e-4);
        f.update_speed_delayed(z, r, d, integral);
        let mut g = back;
        g.update_speed(z, r);
        for &a in &samples {
            g.step(VelocityInput::moving(a), dt(h));
        }
        for (x, y) in [
            (f.v, g.v),
            (f.b, g.b),
            (f.p11, g.p11),
            (f.p12, g.p12),
            (f.p22, g.p22),
        ] {
            assert!((x - y).abs() <= 1e-9 * y.abs().max(1e-6), "{x} {y}");
        }
        // d = 0 is the plain update, bit for bit.
        let (mut a, mut b) = (back, back);
        a.update_speed_delayed(0.7, 1e-3, 0.0, 0.0);
        b.update_speed(0.7, 1e-3);
        assert_eq!(a, b);
    }

    /// With no process noise the Kalman filter is the batch weighted least-squares
    /// estimate of (v₀, b) from the prior and every update (an independent closed
    /// form): z_k − A_k = v₀ − t_k b, A_k = Σ a_j h (the integrated samples).
    #[test]
    #[cfg(not(feature = "f32"))]
    fn equals_batch_least_squares_without_process_noise() {
        let p = VelocityParams {
            accel_noise: 1e-12,
            motion_accel_noise: 0.0,
            accel_bandwidth: 0.0,
            bias_random_walk: 0.0,
            huber_threshold: 100.0,
            gate: 100.0,
            cusum_threshold: 1e3,
            ..Default::default()
        };
        let mut f = Velocity::new(&p).unwrap();
        let h = 0.01;
        let (b_true, r) = (0.2, 0.02 * 0.02);
        let mut rng = Rng(7);
        // Information form of the prior N((0, 0), diag(1, 0.25)).
        let mut lam = [[1.0, 0.0], [0.0, 1.0 / 0.25]];
        let mut eta = [0.0, 0.0];
        let mut acc = 0.0;
        let mut v_true = 0.3;
        for k in 1..=400 {
            let a_true = 0.5 * (k as f64 * 0.02).sin();
            let a_meas = a_true + b_true;
            acc += a_meas * h;
            v_true += a_true * h;
            f.step(VelocityInput::moving(a_meas), dt(h));
            if k % 5 == 0 {
                let (z, rk) = if k > 300 {
                    (0.0, 1e-4)
                } else {
                    (v_true + 0.02 * rng.normal(), r)
                };
                if k > 300 {
                    v_true = 0.0; // (a ZUPT's "measurement"; the truth is irrelevant here)
                    f.update_zero_velocity();
                } else {
                    f.update_speed(z, rk);
                }
                let t = k as f64 * h;
                let hrow = [1.0, -t];
                let y = z - acc;
                for i in 0..2 {
                    eta[i] += hrow[i] * y / rk;
                    for j in 0..2 {
                        lam[i][j] += hrow[i] * hrow[j] / rk;
                    }
                }
            }
        }
        let det = lam[0][0] * lam[1][1] - lam[0][1] * lam[1][0];
        let v0 = (lam[1][1] * eta[0] - lam[0][1] * eta[1]) / det;
        let b = (lam[0][0] * eta[1] - lam[1][0] * eta[0]) / det;
        let v_end = v0 - 400.0 * h * b + acc;
        let o = f.output();
        assert!((o.bias - b).abs() < 1e-9, "{} {b}", o.bias);
        assert!((o.velocity - v_end).abs() < 1e-9, "{} {v_end}", o.velocity);
        // The covariance is the inverse information, mapped to the end: var(b) = Λ⁻¹₂₂.
        assert!((o.bias_std * o.bias_std / (lam[0][0] / det) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn zero_velocity_updates_take_v_to_0_and_the_bias_to_the_true_one() {
        let mut f = Velocity::new(&VelocityParams::default()).unwrap();
        let mut rng = Rng(3);
        let b_true = -0.23;
        let h = 0.01;
        // Arriving at a stop with v̂ off by 0.4 m/s.
        f.v = 0.4;
        let mut o = VelocityOutput::default();
        for _ in 0..300 {
            // At rest the sample is the bias plus its noise (σ = N_a·√100 = 0.03).
            f.step(
                VelocityInput {
                    accel: b_true + 0.03 * rng.normal(),
                    stationary: true,
                    motion_noise: Real::NAN,
                    bias_noise: Real::NAN,
                },
                dt(h),
            );
            f.update_zero_velocity();
            o = f.output();
        }
        assert_ne!(o.flags & ZERO_VELOCITY, 0);
        assert!(o.velocity.abs() < 3.0 * 0.01, "{o:?}");
        // After 3 s: b̂ within 3σ of its own variance, and that σ small.
        assert!((o.bias - b_true).abs() < 3.0 * o.bias_std, "{o:?}");
        assert!(o.bias_std < 0.02, "{o:?}");
    }

    #[test]
    fn the_gate_rejects_a_spinning_wheel_and_down_weights_a_doubtful_one() {
        let mut f = Velocity::new(&VelocityParams::default()).unwrap();
        let h = 0.05;
        for _ in 0..200 {
            f.step(VelocityInput::moving(0.0), dt(h));
            f.update_speed(1.0, 0.02 * 0.02);
        }
        let before = f;
        f.step(VelocityInput::moving(0.0), dt(h));
        let predicted = f;
        // A wheel spinning at 3 m/s while the vehicle does 1: rejected, nothing moves.
        let i = f.update_speed(3.0, 0.02 * 0.02);
        assert_eq!(i.decision, GateDecision::Rejected);
        assert_eq!((f.v, f.b, f.p11), (predicted.v, predicted.b, predicted.p11));
        assert_ne!(f.output().flags & MEASUREMENT_REJECTED, 0);
        assert_eq!(f.output().rejected, 1);
        // 3σ off: used with weight k/√NIS, i.e. the innovation's influence capped.
        let s = predicted.p11 + 0.02 * 0.02;
        let z = predicted.v + 3.0 * sqrt(s);
        let i = f.update_speed(z, 0.02 * 0.02);
        assert_eq!(i.decision, GateDecision::DownWeighted);
        assert!((i.weight - 1.345 / 3.0).abs() < 1e-5, "{i:?}");
        let moved = f.v - predicted.v;
        let full = predicted.p11 / s * 3.0 * sqrt(s);
        assert!((moved / full - 1.345 / 3.0).abs() < 1e-4, "{moved} {full}");
        let _ = before;
    }

    #[test]
    fn missing_and_implausible_inputs_change_nothing_but_flags() {
        let mut f = Velocity::new(&VelocityParams::default()).unwrap();
        f.step(VelocityInput::moving(0.1), dt(0.01));
        let held = f;
        for (z, r) in [
            (Real::NAN, 1e-3),
            (1.0, Real::NAN),
            (1.0, 0.0),
            (1.0, -1.0),
            (Real::INFINITY, 1.0),
            (1e6, 1.0),
            (1.0, Real::INFINITY),
        ] {
            let i = f.update_speed(z, r);
            assert_eq!(i.decision, GateDecision::Missing, "{z} {r}");
            assert_eq!(
                (f.v, f.b, f.p11, f.p12, f.p22),
                (held.v, held.b, held.p11, held.p12, held.p22)
            );
        }
        assert_ne!(f.output().flags & MISSING_MEASUREMENT, 0);
        let v = f.v;
        let p11 = f.p11;
        let o = f.step(VelocityInput::moving(Real::NAN), dt(0.1));
        assert_eq!(o.flags, MISSING_ACCEL);
        assert_eq!(o.velocity, v);
        let want = p11 + 100.0 * 0.01 / 3.0;
        assert!((f.p11 / want - 1.0).abs() < 1e-4, "{} {want}", f.p11);
    }

    /// A step of −0.3 m/s² in the accelerometer bias while the wheels grip: the
    /// CUSUM flags it, the bias is reopened and re-learned, v̂ does not drift. A
    /// vehicle that does not vibrate (N_m = 0: the accelerometer's own noise, as the
    /// simulator's; a vibrating one hides the step longer, docs §2.5), wheels at
    /// 20 Hz and at 4 Hz.
    #[test]
    fn an_accelerometer_bias_step_is_a_flagged_disagreement_not_a_drift() {
        let p = VelocityParams {
            motion_accel_noise: 0.0,
            ..Default::default()
        };
        for (wheel_period, r_std) in [(0.05, 0.02), (0.25, 0.02)] {
            let mut f = Velocity::new(&p).unwrap();
            let mut rng = Rng(11);
            let h = 0.05; // 20 Hz IMU
            let per = (wheel_period / h) as u32;
            let mut v = 0.0;
            let mut flagged_at = None;
            let mut worst_after: Real = 0.0;
            for k in 0..2400u32 {
                let t = k as Real * h;
                let a = 0.3 * crate::math::sin(0.2 * t);
                v += a * h;
                let bias = 0.05 + if t >= 60.0 { -0.3 } else { 0.0 };
                f.step(VelocityInput::moving(a + bias + 0.03 * rng.normal()), dt(h));
                if k % per == 0 {
                    f.update_speed(v + r_std * rng.normal(), r_std * r_std);
                }
                let o = f.output();
                if t >= 60.0 && flagged_at.is_none() && o.flags & SENSOR_DISAGREE != 0 {
                    flagged_at = Some(t - 60.0);
                }
                if t > 60.0 {
                    worst_after = worst_after.max((o.velocity - v).abs());
                }
                if t > 65.0 {
                    assert!((o.bias - bias).abs() < 0.05, "{t}: {o:?}");
                }
            }
            let delay = flagged_at.expect("flagged");
            assert!(
                delay <= 0.5 + 1e-6,
                "{wheel_period}: flagged after {delay} s"
            );
            // The error v̂ − v never exceeds what 0.3 m/s² builds up before the flag
            // plus a few wheel sigmas.
            assert!(
                worst_after < 0.3 * (delay + wheel_period) + 5.0 * r_std,
                "{worst_after}"
            );
        }
    }

    /// `reopen_bias` called by the caller after a flag-only alarm is the same state as
    /// the `ReopenBias` policy's own (the same innovation's ν², the bias prior); the
    /// extra bias noise is σ_b² + q: the same filter as one with that random walk.
    #[test]
    fn reopen_by_the_caller_and_extra_bias_noise() {
        let flag = VelocityParams {
            on_disagree: DisagreeAction::Flag,
            ..Default::default()
        };
        let mut a = Velocity::new(&VelocityParams::default()).unwrap();
        let mut b = Velocity::new(&flag).unwrap();
        let mut alarms = 0;
        for k in 0..40 {
            let z = if k < 20 { 0.0 } else { 0.3 };
            for f in [&mut a, &mut b] {
                f.step(VelocityInput::moving(0.0), dt(0.01));
                f.update_speed(z, 1e-4);
            }
            let (oa, ob) = (a.output(), b.output());
            assert_eq!(oa.flags, ob.flags);
            if ob.flags & SENSOR_DISAGREE != 0 {
                alarms += 1;
                assert_ne!(oa.bias_std, ob.bias_std);
                b.reopen_bias();
            }
            assert_eq!(a, Velocity { p: a.p, ..b }, "{k}");
        }
        assert!(alarms > 0);
        // The prediction the caller tests a wheel against is the delayed update's.
        let (pred, var) = a.predict_delayed(0.1, 0.02);
        let mut tmp = a;
        let inn = tmp.update_speed_delayed(pred + 0.01, 1e-4, 0.1, 0.02);
        let eps = 100.0 * Real::EPSILON;
        assert!((inn.innovation - 0.01).abs() < eps);
        assert!((inn.variance - var - 1e-4).abs() < eps * inn.variance);
        let q = 0.02;
        let wide = VelocityParams {
            bias_random_walk: sqrt(flag.bias_random_walk * flag.bias_random_walk + q),
            ..flag
        };
        let (mut c, mut d) = (Velocity::new(&flag).unwrap(), Velocity::new(&wide).unwrap());
        for k in 0..50 {
            let a_x = if k == 7 { Real::NAN } else { 0.1 };
            let input = VelocityInput {
                bias_noise: q,
                ..VelocityInput::moving(a_x)
            };
            c.step(input, dt(0.02));
            d.step(VelocityInput::moving(a_x), dt(0.02));
            let (oc, od) = (c.update_speed(0.05, 4e-4), d.update_speed(0.05, 4e-4));
            // (σ_b² + q against the square of its root: rounding only)
            assert!(
                (oc.nis - od.nis).abs() <= 1e3 * eps * od.nis.max(1.0),
                "{k}"
            );
            let (bc, bd) = (c.output().bias_std, d.output().bias_std);
            assert!((bc - bd).abs() <= 1e3 * eps * bd, "{k}");
        }
        // NaN, negative and infinite are none.
        for bad in [Real::NAN, -1.0, Real::INFINITY] {
            let (mut e, mut f) = (Velocity::new(&flag).unwrap(), Velocity::new(&flag).unwrap());
            let input = VelocityInput {
                bias_noise: bad,
                ..VelocityInput::moving(0.1)
            };
            e.step(input, dt(0.02));
            f.step(VelocityInput::moving(0.1), dt(0.02));
            assert_eq!(e, f);
        }
    }

    /// Three hours at 20 Hz with a biased, drifting accelerometer and wheels that come
    /// and go (30 s without any every 5 min, 4 Hz otherwise): v̂ stays within 5σ of its
    /// own variance at every step, that σ stays bounded (a 30 s gap: the integrated
    /// noise 0.5·0.05·√600 ≈ 0.6 m/s and the bias random walk's σ_b·T^{3/2}/√3 ≈
    /// 0.95 m/s, with the bias known to ≈ 0.03 before it: ≈ 1.6 m/s), and falls back
    /// once the wheels return.
    #[test]
    fn bounded_over_a_three_hour_drive() {
        let mut f = Velocity::new(&VelocityParams::default()).unwrap();
        let mut rng = Rng(2024);
        let h = 0.05;
        let mut bias: Real = 0.08;
        let (mut worst, mut worst_std): (Real, Real) = (0.0, 0.0);
        let mut after_gap_std: Real = 0.0;
        let (mut steady, mut loose) = (0u32, 0u32);
        let steps = (3.0 * 3600.0 / h) as u32;
        use crate::math::{cos, sin};
        for k in 0..steps {
            let t = k as Real * h;
            // 0.2 … 1.8 m/s, accelerations up to 0.1 m/s².
            let v = 1.0 + 0.6 * sin(0.05 * t) + 0.2 * sin(0.31 * t);
            let a = 0.03 * cos(0.05 * t) + 0.062 * cos(0.31 * t);
            bias += 2e-3 * crate::math::sqrt(h) * rng.normal(); // a drifting bias
            f.step(
                // The default noise model: σ = √(N_a² + N_m²)·√(100 Hz) ≈ 0.5 m/s².
                VelocityInput::moving(a + bias + 0.5 * rng.normal()),
                dt(h),
            );
            let phase = t % 300.0;
            let in_gap = phase >= 270.0;
            if !in_gap && k % 5 == 0 {
                f.update_speed(v + 0.03 * rng.normal(), 0.03 * 0.03);
            }
            let o = f.output();
            let err = (o.velocity - v).abs();
            assert!(
                err < 5.0 * o.velocity_std,
                "{t}: {err} vs σ {}",
                o.velocity_std
            );
            worst = worst.max(err);
            worst_std = worst_std.max(o.velocity_std);
            if t > 300.0 && (2.0..30.0).contains(&phase) {
                after_gap_std = after_gap_std.max(o.velocity_std);
            }
            if (60.0..270.0).contains(&phase) {
                steady += 1;
                loose += (o.velocity_std > 0.1) as u32;
            }
        }
        assert!(worst_std < 2.0, "{worst_std}");
        assert!(worst < 5.0 * worst_std, "{worst}");
        // With the wheels (σ 0.03 at 4 Hz) and the accelerometer's 0.5 m/s² per sample
        // integrated between them, σ ≈ 0.07 m/s (above 0.1 only briefly, after a CUSUM
        // alarm reopens the state: ARL₀ ≈ 5·10⁴ updates, ≈ 1 in these 4·10⁴); from 2 s
        // after a gap on (the bias being re-learned) below 0.3.
        assert!(loose * 100 < steady, "{loose} of {steady}");
        assert!(after_gap_std < 0.3, "{after_gap_std}");
    }

    #[test]
    fn bad_params_name_the_field() {
        let p = VelocityParams {
            gate: 1.0,
            ..Default::default()
        };
        match Velocity::new(&p) {
            Err(ConfigError::OutOfRange { field, .. }) => assert_eq!(field, "velocity.gate"),
            other => panic!("{other:?}"),
        }
        let p = VelocityParams {
            zupt_std: Real::INFINITY,
            ..Default::default()
        };
        assert_eq!(
            Velocity::new(&p).unwrap_err(),
            ConfigError::NotFinite {
                field: "velocity.zupt_std"
            }
        );
    }

    use crate::estimate::attitude::tests::{any_dt, wild};
    use proptest::prelude::*;

    #[derive(Debug, Clone, Copy)]
    enum Op {
        Step(Real, Dt),
        Speed(Real, Real),
        External(Real, Real),
        Zero,
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            4 => (wild(5.0), any_dt()).prop_map(|(a, d)| Op::Step(a, d)),
            3 => (wild(3.0), wild(0.1)).prop_map(|(z, r)| Op::Speed(z, r.abs())),
            1 => (wild(3.0), wild(1.0)).prop_map(|(z, r)| Op::External(z, r)),
            1 => Just(Op::Zero),
        ]
    }

    fn params() -> impl Strategy<Value = VelocityParams> {
        (
            0.0f64..1.0,
            0.1f64..5.0,
            1e-4f64..1.0,
            any::<bool>(),
            0.0f64..1e3,
        )
            .prop_map(|(rw, k, zupt, reopen, band)| VelocityParams {
                bias_random_walk: rw as Real,
                huber_threshold: k as Real,
                gate: (k + 3.0) as Real,
                zupt_std: zupt as Real,
                accel_bandwidth: band as Real,
                on_disagree: if reopen {
                    DisagreeAction::ReopenBias
                } else {
                    DisagreeAction::Flag
                },
                ..Default::default()
            })
    }

    proptest! {
        /// Any parameters, any sequence of predictions and updates with any values:
        /// every output finite, |v̂| ≤ max_speed, P's diagonal > 0, nothing panics.
        #[test]
        fn outputs_always_finite(p in params(), ops in proptest::collection::vec(op(), 1..150)) {
            let Ok(mut f) = Velocity::new(&p) else { return Ok(()); };
            for o in ops {
                let i = match o {
                    Op::Step(a, dt) => {
                        f.step(VelocityInput { accel: a, stationary: a > 0.0, motion_noise: Real::NAN, bias_noise: Real::NAN }, dt);
                        Innovation::default()
                    }
                    Op::Speed(z, r) => f.update_speed(z, r),
                    Op::External(z, r) => f.update_external(z, r),
                    Op::Zero => f.update_zero_velocity(),
                };
                prop_assert!([i.innovation, i.variance, i.nis, i.weight].iter().all(|x| x.is_finite()), "{i:?}");
                let out = f.output();
                prop_assert!([out.velocity, out.velocity_std, out.bias,
                    out.bias_std, out.cusum_positive, out.cusum_negative].iter().all(|x| x.is_finite()), "{out:?}");
                prop_assert!(out.velocity.abs() <= p.max_speed);
                prop_assert!(out.velocity_std > 0.0 && out.bias_std > 0.0);
                prop_assert!(f.p12 * f.p12 <= f.p11 * f.p22 * (1.0 + 1e-4));
            }
        }
    }
}
