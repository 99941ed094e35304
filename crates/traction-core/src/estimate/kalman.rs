//! Wheel-speed filters.
//!
//! * [`ModifiedKalman`]: the thesis's *modified Kalman filter* (Sec. 3.4.2): a
//!   steady-state scalar Kalman filter on the motor model (eq. 15–18) whose
//!   prediction is corrected by a disturbance-torque observer (eq. 19–22).
//! * [`AugmentedKalman`]: the principled version (DESIGN.md 3.3): state [ω, d],
//!   d a random walk, steady-state gain from the discrete Riccati equation.
//!
//! Both take the measured wheel speed (e.g. the encoder finite difference) and the
//! input applied over the interval that ends at this sample (zero-order hold: the
//! command computed at the *previous* step), and return ω̂, ω̇̂ and the disturbance.
//!
//! The gain is the steady-state gain *for the interval since the last measurement*
//! (the DARE solved for that sampling period, cached): a loop that runs faster
//! than its wheel-speed sensor (e.g. 100 Hz IMU, 6.5 Hz wheel odometry, NaN in
//! between) predicts at every step and corrects with the gain that is optimal for
//! the sensor's own period. A gain computed for every-step measurements would be
//! far too large for a correction after many predictions, and unstable.
//!
//! [`SpeedFilter`] is the one the pipeline runs: built from [`FilterParams`] and the
//! [`Wheel`] (its motor model, encoder resolution and nominal sample period), with
//! [`FilterVariant::None`] passing the measured speed through (ideal sensing, or a
//! wheel driver that already filters).
//!
//! # Bad input
//! A NaN/inf speed is a missing measurement: predict only, flag
//! [`MISSING_MEASUREMENT`]. A NaN/inf input: the last valid input is used, flag
//! [`MISSING_INPUT`]. If the state ever became non-finite it is reset to the last
//! measurement (or 0), [`STATE_RESET`].
use super::dare::{dare_2x2, dare_scalar, gain_2x2, Mat2};
use super::WheelModel;
use crate::error::{check_range, ConfigError};
use crate::flags::{MISSING_INPUT, MISSING_MEASUREMENT, STATE_RESET};
use crate::math::{fabs, lowpass_coeff};
use crate::wheel::Wheel;
use crate::{Dt, Real};

/// Which wheel-speed filter runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum FilterVariant {
    /// Augmented-state [ω, d] Kalman filter with the DARE gain (default: it
    /// estimates α̇ better, docs/benchmarks.md, `traction demo`'s summary).
    #[default]
    Augmented = 0,
    /// The thesis's modified Kalman filter (eq. 15–22).
    Modified = 1,
    /// No filter: ω̂ is the measured speed (held while missing), ω̇̂ = d̂ = 0.
    None = 2,
}

/// Wheel-speed filter parameters (both Kalman variants; the unused one is still
/// validated, so that switching `variant` never turns a valid configuration invalid).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct FilterParams {
    /// Which filter. Default [`FilterVariant::Augmented`].
    pub variant: FilterVariant,
    /// σ_θ of one angle reading \[rad\], [0, 1]; 0 = the encoder's quantisation
    /// (2π/`wheel.counts_per_rev`)/√12 (none without an encoder). Default 0.
    pub angle_noise: Real,
    /// Extra white noise on the measured speed [rad/s], [0, 100] (a tachometer, a
    /// velocity reported by a motor driver). Default 0.
    pub speed_noise: Real,
    /// Modified filter: process-noise intensity on ω̇ [(rad/s)²/s], [1e-12, 1e6].
    /// Default 50.
    pub process_noise: Real,
    /// Modified filter: disturbance-observer bandwidth [rad/s], [1e-6, 1e4]. Default 30.
    pub observer_cutoff: Real,
    /// Modified filter: hand-tuned discrete gain L in [1e-6, 1] (the thesis: 0.1);
    /// 0 = the steady-state DARE gain. Default 0.
    pub gain: Real,
    /// Augmented filter: process-noise intensity on ω̇ [(rad/s)²/s], [0, 1e6]. Default 1.
    pub augmented_process_noise: Real,
    /// Augmented filter: random-walk intensity of the disturbance d [(rad/s²)²/s],
    /// [1e-12, 1e12]. Default 2e5.
    pub disturbance_noise: Real,
}

impl Default for FilterParams {
    fn default() -> Self {
        Self {
            variant: FilterVariant::Augmented,
            angle_noise: 0.0,
            speed_noise: 0.0,
            process_noise: 50.0,
            observer_cutoff: 30.0,
            gain: 0.0,
            augmented_process_noise: 1.0,
            disturbance_noise: 2e5,
        }
    }
}

/// Measurement noise of a wheel-speed measurement that is a finite difference of
/// angles: var = 2·σ_θ²/dt² + σ_ω² [(rad/s)²].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedNoise {
    /// σ_θ, standard deviation of one angle reading \[rad\], [0, 1]. For an encoder
    /// of N counts/rev, quantisation gives (2π/N)/√12 (see [`SpeedNoise::encoder`]).
    pub angle_std: Real,
    /// σ_ω, extra white noise on the speed itself [rad/s], [0, 100] (a tachometer or a
    /// velocity reported by a motor driver).
    pub speed_std: Real,
}

impl SpeedNoise {
    /// Quantisation noise of an encoder with `counts_per_rev` counts per wheel revolution.
    pub fn encoder(counts_per_rev: Real) -> Self {
        Self {
            angle_std: 2.0 * crate::math::PI / counts_per_rev / crate::math::sqrt(12.0),
            speed_std: 0.0,
        }
    }

    /// Variance of the speed measurement at step `dt` [(rad/s)²].
    #[inline]
    pub fn variance(&self, dt: Real) -> Real {
        2.0 * self.angle_std * self.angle_std / (dt * dt) + self.speed_std * self.speed_std
    }

    fn validate(&self) -> Result<(), ConfigError> {
        check_range("filter.angle_noise", self.angle_std, 0.0, 1.0)?;
        check_range("filter.speed_noise", self.speed_std, 0.0, 100.0)?;
        if self.angle_std == 0.0 && self.speed_std == 0.0 {
            return Err(ConfigError::Inconsistent {
                fields: "filter.angle_noise, filter.speed_noise",
                reason: "at least one measurement noise must be > 0",
            });
        }
        Ok(())
    }
}

/// Inputs of one filter step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedMeasurement {
    /// Measured wheel speed [rad/s]; NaN = missing.
    pub omega: Real,
    /// Input applied over the last interval [V, A or N·m, as the model's `input_gain`].
    pub input: Real,
}

/// Output of one filter step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpeedEstimate {
    /// ω̂ [rad/s].
    pub omega: Real,
    /// ω̇̂ = a ω̂ + b u + d̂ [rad/s²] (model derivative; no numeric differentiation).
    pub omega_dot: Real,
    /// d̂ [rad/s²]; the disturbance torque is Ĵ·d̂ [N·m].
    pub disturbance: Real,
    /// Innovation y − ω⁻ [rad/s] (0 when the measurement was missing).
    pub innovation: Real,
    /// Variance of this step's speed measurement [(rad/s)²] (the noise model at the
    /// interval since the previous measurement); NaN when there was none, or without
    /// a noise model (the pass-through).
    pub measurement_variance: Real,
    /// Diagnostic flags ([`crate::flags`]).
    pub flags: u32,
}

/// Configuration of [`ModifiedKalman`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModifiedKalmanConfig {
    /// Wheel model (eq. 15).
    pub model: WheelModel,
    /// Measurement noise.
    pub noise: SpeedNoise,
    /// q, intensity of the white process noise on ω̇ [(rad/s)²/s], (0, 1e6].
    /// Default 50: the model error that the disturbance observer leaves.
    pub process_noise: Real,
    /// Bandwidth of the disturbance observer's low-pass [rad/s], (0, 1e4]. Eq. 21
    /// differentiates the speed error; a real observer must low-pass that
    /// derivative. Default 30 rad/s.
    pub observer_cutoff: Real,
    /// Hand-tuned discrete gain L ∈ (0, 1] replacing the Riccati gain (the thesis
    /// used L = 0.1 at 100 Hz, Sec. 3.7.1). `None` = steady-state gain from the DARE.
    pub gain_override: Option<Real>,
}

impl ModifiedKalmanConfig {
    /// Validate.
    ///
    /// # Bad input
    /// An error names the field (`filter.process_noise`, `filter.observer_cutoff`,
    /// `filter.gain`, `filter.angle_noise`, `filter.speed_noise`).
    pub fn new(
        model: WheelModel,
        noise: SpeedNoise,
        process_noise: Real,
        observer_cutoff: Real,
        gain_override: Option<Real>,
    ) -> Result<Self, ConfigError> {
        noise.validate()?;
        check_range("filter.process_noise", process_noise, 1e-12, 1e6)?;
        check_range("filter.observer_cutoff", observer_cutoff, 1e-6, 1e4)?;
        if let Some(l) = gain_override {
            check_range("filter.gain", l, 1e-6, 1.0)?;
        }
        Ok(Self {
            model,
            noise,
            process_noise,
            observer_cutoff,
            gain_override,
        })
    }
}

/// Cache of a steady-state gain computed for one step size.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GainCache<G: Copy> {
    dt: Real,
    gain: G,
}

/// Relative change of the measurement interval above which the steady-state gain
/// is recomputed (timing jitter below this does not change the gain appreciably).
const DT_REGAIN: Real = 0.01;

#[inline]
fn matches(cached: Real, dt: Real) -> bool {
    cached > 0.0 && fabs(dt - cached) <= DT_REGAIN * cached
}

/// Two most recent (interval, gain) pairs: a sensor whose period alternates
/// between two values (6.5 Hz odometry in a 100 Hz loop: 15 or 16 steps) hits
/// the cache every time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gains<G: Copy> {
    slots: [GainCache<G>; 2],
    next: usize,
    /// The slot of the last hit (checked first, by exact equality).
    hit: usize,
}

impl<G: Copy> Gains<G> {
    const fn new(zero: G) -> Self {
        Self {
            slots: [GainCache {
                dt: 0.0,
                gain: zero,
            }; 2],
            next: 0,
            hit: 0,
        }
    }

    /// The gain for interval `dt`, computed by `f` on a miss (`None` keeps no entry).
    #[inline]
    fn get(&mut self, dt: Real, f: impl FnOnce(Real) -> Option<G>) -> Option<G> {
        // Fast path: a fixed-rate sensor repeats the interval exactly (an empty
        // slot's dt = 0 never equals a valid interval, which is > 0; compared as
        // bits, one integer comparison).
        let last = &self.slots[self.hit];
        if last.dt.to_bits() == dt.to_bits() {
            return Some(last.gain);
        }
        for (i, s) in self.slots.iter().enumerate() {
            if matches(s.dt, dt) {
                self.hit = i;
                return Some(s.gain);
            }
        }
        let g = f(dt)?;
        self.slots[self.next] = GainCache { dt, gain: g };
        self.hit = self.next;
        self.next ^= 1;
        Some(g)
    }
}

/// The thesis's modified Kalman filter (eq. 15–22).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModifiedKalman {
    cfg: ModifiedKalmanConfig,
    omega: Real,
    omega_model: Real,
    err_prev: Real,
    err_valid: bool,
    dt_since_err: Real,
    disturbance: Real,
    last_input: Real,
    gains: Gains<Real>,
    since_update: Real,
    initialized: bool,
}

impl ModifiedKalman {
    /// A filter at rest (ω̂ = 0); the first valid measurement initialises it.
    pub fn new(cfg: ModifiedKalmanConfig) -> Self {
        Self {
            cfg,
            omega: 0.0,
            omega_model: 0.0,
            err_prev: 0.0,
            err_valid: false,
            dt_since_err: 0.0,
            disturbance: 0.0,
            last_input: 0.0,
            gains: Gains::new(0.0),
            since_update: 0.0,
            initialized: false,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &ModifiedKalmanConfig {
        &self.cfg
    }

    /// Steady-state discrete gain for step `dt` (eq. 17–18, discretised): the scalar
    /// DARE with φ = e^{a dt}, Q = q·dt, R = noise variance at dt.
    pub fn steady_gain(&self, dt: Real) -> Real {
        Self::gain_for(&self.cfg, dt)
    }

    fn gain_for(cfg: &ModifiedKalmanConfig, dt: Real) -> Real {
        if let Some(l) = cfg.gain_override {
            return l;
        }
        let (phi, _) = cfg.model.discretize(dt);
        let r = cfg.noise.variance(dt);
        match dare_scalar(phi, cfg.process_noise * dt, r) {
            Some(p) => p / (p + r),
            None => 1.0,
        }
    }

    /// One filter step, `dt` after the previous one.
    #[inline]
    pub fn step(&mut self, m: SpeedMeasurement, dt: Dt) -> SpeedEstimate {
        let dt = dt.get();
        let (u, y, have_y, mut flags) = read(m, &mut self.last_input);
        if !self.initialized && have_y {
            self.omega = y;
            self.omega_model = y;
            self.initialized = true;
        }
        self.since_update += dt;
        let model = self.cfg.model;
        let (a, b) = (model.a(), model.b());
        let (phi, gamma) = model.discretize(dt);
        // Eq. 19: the ideal motor model, run open loop on u.
        self.omega_model = phi * self.omega_model + gamma * b * u;
        self.dt_since_err += dt;
        if have_y {
            // Eq. 21: τ_D = ė + (B̂/Ĵ) e, e = ω − ω_model. The derivative is taken
            // over the time since the last valid error and low-passed (observer
            // bandwidth), since ė of a quantised speed is pure noise otherwise.
            let e = y - self.omega_model;
            if self.err_valid {
                let raw = (e - self.err_prev) / self.dt_since_err - a * e;
                let wc = self.cfg.observer_cutoff;
                let c = lowpass_coeff(wc, self.dt_since_err);
                self.disturbance += c * (raw - self.disturbance);
            }
            self.err_prev = e;
            self.err_valid = true;
            self.dt_since_err = 0.0;
        }
        // Eq. 22: prediction with the disturbance added to the model (the printed
        // "τ̇_D" is the disturbance term itself, DESIGN.md 3.3).
        let prior = phi * self.omega + gamma * (b * u + self.disturbance);
        let mut innovation = 0.0;
        let mut measurement_variance = Real::NAN;
        self.omega = if have_y {
            innovation = y - prior;
            let interval = self.since_update;
            measurement_variance = self.cfg.noise.variance(interval);
            self.since_update = 0.0;
            let cfg = &self.cfg;
            let l = self
                .gains
                .get(interval, |t| Some(Self::gain_for(cfg, t)))
                .unwrap_or(1.0);
            prior + l * innovation
        } else {
            prior
        };
        if !(self.omega.is_finite() && self.disturbance.is_finite() && self.omega_model.is_finite())
        {
            let reset = if have_y { y } else { 0.0 };
            self.omega = reset;
            self.omega_model = reset;
            self.disturbance = 0.0;
            self.err_valid = false;
            flags |= STATE_RESET;
        }
        SpeedEstimate {
            omega: self.omega,
            omega_dot: a * self.omega + b * u + self.disturbance,
            disturbance: self.disturbance,
            innovation,
            measurement_variance,
            flags,
        }
    }
}

/// Configuration of [`AugmentedKalman`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AugmentedKalmanConfig {
    /// Wheel model (eq. 15).
    pub model: WheelModel,
    /// Measurement noise.
    pub noise: SpeedNoise,
    /// q_ω, white-noise intensity on ω̇ [(rad/s)²/s], [0, 1e6]. Default 1.
    pub process_noise: Real,
    /// q_d, white-noise intensity on ḋ (d is a random walk) [(rad/s²)²/s], (0, 1e12].
    /// Sets how fast the filter follows a changing load. Default 2e5.
    pub disturbance_noise: Real,
}

impl AugmentedKalmanConfig {
    /// Validate; also checks that the Riccati equation has a solution at `nominal_dt`.
    ///
    /// # Bad input
    /// Errors name `filter.process_noise`, `filter.disturbance_noise`,
    /// `filter.angle_noise`, `filter.speed_noise`, or `filter.riccati` when no
    /// steady-state gain exists.
    pub fn new(
        model: WheelModel,
        noise: SpeedNoise,
        process_noise: Real,
        disturbance_noise: Real,
        nominal_dt: Real,
    ) -> Result<Self, ConfigError> {
        noise.validate()?;
        check_range("filter.process_noise", process_noise, 0.0, 1e6)?;
        check_range("filter.disturbance_noise", disturbance_noise, 1e-12, 1e12)?;
        check_range("dt", nominal_dt, 1e-6, 10.0)?;
        let cfg = Self {
            model,
            noise,
            process_noise,
            disturbance_noise,
        };
        if cfg.steady_gain(nominal_dt).is_none() {
            return Err(ConfigError::NoConvergence {
                field: "filter.riccati",
            });
        }
        Ok(cfg)
    }

    /// Discrete model (F, G) over `dt`: ω' = φω + γ(bu + d), d' = d.
    pub fn discrete(&self, dt: Real) -> (Mat2, [Real; 2]) {
        let (phi, gamma) = self.model.discretize(dt);
        ([[phi, gamma], [0.0, 1.0]], [gamma * self.model.b(), 0.0])
    }

    /// Discrete process covariance over `dt` (white noise on ω̇ and ḋ, first
    /// order in the coupling): Q = [[q_ω dt + q_d dt³/3, q_d dt²/2], [q_d dt²/2, q_d dt]].
    pub fn process_covariance(&self, dt: Real) -> Mat2 {
        let qd = self.disturbance_noise;
        [
            [
                self.process_noise * dt + qd * dt * dt * dt / 3.0,
                qd * dt * dt / 2.0,
            ],
            [qd * dt * dt / 2.0, qd * dt],
        ]
    }

    /// Steady-state Kalman gain [K_ω, K_d] at step `dt` (DARE, SDA solver).
    pub fn steady_gain(&self, dt: Real) -> Option<[Real; 2]> {
        let (f, _) = self.discrete(dt);
        let h = [1.0, 0.0];
        let r = self.noise.variance(dt);
        let p = dare_2x2(&f, &h, &self.process_covariance(dt), r)?;
        Some(gain_2x2(&p, &h, r))
    }
}

/// Augmented-state [ω, d] steady-state Kalman filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AugmentedKalman {
    cfg: AugmentedKalmanConfig,
    x: [Real; 2],
    last_input: Real,
    gains: Gains<[Real; 2]>,
    gain: [Real; 2],
    /// The model's a = −B̂/Ĵ and b = G/Ĵ (eq. 15), computed once.
    a: Real,
    b: Real,
    since_update: Real,
    initialized: bool,
}

impl AugmentedKalman {
    /// A filter at rest; the first valid measurement initialises ω̂.
    pub fn new(cfg: AugmentedKalmanConfig) -> Self {
        Self {
            cfg,
            x: [0.0, 0.0],
            last_input: 0.0,
            gains: Gains::new([0.0, 0.0]),
            gain: [0.0, 0.0],
            a: cfg.model.a(),
            b: cfg.model.b(),
            since_update: 0.0,
            initialized: false,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &AugmentedKalmanConfig {
        &self.cfg
    }

    /// The gain of the last correction.
    pub fn gain(&self) -> [Real; 2] {
        self.gain
    }

    /// One filter step, `dt` after the previous one.
    #[inline]
    pub fn step(&mut self, m: SpeedMeasurement, dt: Dt) -> SpeedEstimate {
        let dt = dt.get();
        let (u, y, have_y, mut flags) = read(m, &mut self.last_input);
        if !self.initialized && have_y {
            self.x = [y, 0.0];
            self.initialized = true;
        }
        self.since_update += dt;
        let (a, b) = (self.a, self.b);
        let model = &self.cfg.model;
        // The first row of `AugmentedKalmanConfig::discrete`: ω' = φω + γ(bu + d).
        let (phi, gamma) = model.discretize(dt);
        let gamma_b = gamma * b;
        let prior = [phi * self.x[0] + gamma * self.x[1] + gamma_b * u, self.x[1]];
        let mut innovation = 0.0;
        let mut measurement_variance = Real::NAN;
        self.x = if have_y {
            innovation = y - prior[0];
            let interval = self.since_update;
            measurement_variance = self.cfg.noise.variance(interval);
            self.since_update = 0.0;
            let cfg = &self.cfg;
            // An interval without a Riccati solution keeps the previous gain (the
            // config was checked at its nominal dt).
            if let Some(k) = self.gains.get(interval, |t| cfg.steady_gain(t)) {
                self.gain = k;
            }
            [
                prior[0] + self.gain[0] * innovation,
                prior[1] + self.gain[1] * innovation,
            ]
        } else {
            prior
        };
        if !self.x.iter().all(|x| x.is_finite()) {
            self.x = [if have_y { y } else { 0.0 }, 0.0];
            flags |= STATE_RESET;
        }
        SpeedEstimate {
            omega: self.x[0],
            omega_dot: a * self.x[0] + b * u + self.x[1],
            disturbance: self.x[1],
            innovation,
            measurement_variance,
            flags,
        }
    }
}

/// The step's inputs, shared by both filters: `u` (the last finite input when
/// this one is not: [`MISSING_INPUT`]), the measurement `y`, whether it is usable
/// ([`MISSING_MEASUREMENT`] if not), and the flags so far.
#[inline(always)]
fn read(m: SpeedMeasurement, last_input: &mut Real) -> (Real, Real, bool, u32) {
    let mut flags = 0;
    let u = if m.input.is_finite() {
        *last_input = m.input;
        m.input
    } else {
        flags |= MISSING_INPUT;
        *last_input
    };
    let have_y = m.omega.is_finite();
    if !have_y {
        flags |= MISSING_MEASUREMENT;
    }
    (u, m.omega, have_y, flags)
}

/// No filter: the measured speed itself (held while missing).
///
/// It still reports the variance of the speed it passes on (the configured noise
/// model at the interval since the previous measurement), so that what fuses ω̂
/// (the vehicle's v̂) weighs a pass-through speed as it would the filter's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Passthrough {
    omega: Real,
    noise: SpeedNoise,
    since_update: Real,
}

impl Passthrough {
    /// At rest, with the noise model of the measured speed.
    pub fn new(noise: SpeedNoise) -> Self {
        Self {
            omega: 0.0,
            noise,
            since_update: 0.0,
        }
    }

    /// One step: ω̂ = the measured speed (the last one while missing), ω̇̂ = d̂ = 0.
    #[inline]
    pub fn step(&mut self, m: SpeedMeasurement, dt: Dt) -> SpeedEstimate {
        let (_, y, have_y, flags) = read(m, &mut 0.0);
        self.since_update += dt.get();
        let mut measurement_variance = Real::NAN;
        if have_y {
            self.omega = y;
            measurement_variance = self.noise.variance(self.since_update);
            self.since_update = 0.0;
        }
        SpeedEstimate {
            omega: self.omega,
            omega_dot: 0.0,
            disturbance: 0.0,
            innovation: 0.0,
            measurement_variance,
            flags: flags & MISSING_MEASUREMENT,
        }
    }
}

/// The wheel-speed filter of a chain, of the configured variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedFilter {
    /// The thesis's modified Kalman filter.
    Modified(ModifiedKalman),
    /// The augmented-state [ω, d] filter.
    Augmented(AugmentedKalman),
    /// No filter.
    None(Passthrough),
}

impl SpeedFilter {
    /// The filter of `p.variant` for `wheel` (its model Ĵ, B̂, K; its encoder's
    /// quantisation as the default angle noise; the Riccati gain designed at its
    /// nominal sample period). At rest; the first valid measurement initialises it.
    ///
    /// # Bad input
    /// A field out of range names it (`filter.<field>`); `filter.angle_noise,
    /// filter.speed_noise` when both noises are 0 (no encoder and no speed noise);
    /// `filter.riccati` when no steady-state gain exists at the sample period. Both
    /// Kalman variants are checked whatever `variant` is.
    pub fn new(p: &FilterParams, wheel: &Wheel) -> Result<Self, ConfigError> {
        check_range("filter.angle_noise", p.angle_noise, 0.0, 1.0)?;
        let angle_std = if p.angle_noise > 0.0 {
            p.angle_noise
        } else {
            match wheel.rad_per_count() {
                Some(q) => q / crate::math::sqrt(12.0),
                None => 0.0,
            }
        };
        let noise = SpeedNoise {
            angle_std,
            speed_std: p.speed_noise,
        };
        let model = WheelModel::of(wheel);
        let gain = if p.gain == 0.0 { None } else { Some(p.gain) };
        let modified =
            ModifiedKalmanConfig::new(model, noise, p.process_noise, p.observer_cutoff, gain)?;
        let augmented = AugmentedKalmanConfig::new(
            model,
            noise,
            p.augmented_process_noise,
            p.disturbance_noise,
            wheel.sample_period(),
        )?;
        Ok(match p.variant {
            FilterVariant::Augmented => SpeedFilter::Augmented(AugmentedKalman::new(augmented)),
            FilterVariant::Modified => SpeedFilter::Modified(ModifiedKalman::new(modified)),
            FilterVariant::None => SpeedFilter::None(Passthrough::new(noise)),
        })
    }

    /// One step of whichever variant this is.
    #[inline]
    pub fn step(&mut self, m: SpeedMeasurement, dt: Dt) -> SpeedEstimate {
        match self {
            SpeedFilter::Modified(f) => f.step(m, dt),
            SpeedFilter::Augmented(f) => f.step(m, dt),
            SpeedFilter::None(f) => f.step(m, dt),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dt(x: Real) -> Dt {
        Dt::new(x).unwrap()
    }

    #[test]
    fn the_passthrough_reports_the_variance_of_what_it_passes() {
        // var = 2 σ_θ²/T² + σ_ω², T the interval since the previous measurement.
        let noise = SpeedNoise {
            angle_std: 1e-3,
            speed_std: 0.05,
        };
        let mut f = Passthrough::new(noise);
        let m = |omega| SpeedMeasurement { omega, input: 0.0 };
        let e = f.step(m(1.5), dt(0.01));
        assert_eq!(e.omega, 1.5);
        let expect = |t: Real| 2.0 * 1e-6 / (t * t) + 0.05 * 0.05;
        assert!(
            (e.measurement_variance - expect(0.01)).abs() < 16.0 * Real::EPSILON * expect(0.01)
        );
        // Missing for two steps: ω̂ held, no variance; then over the 0.03 s since.
        for _ in 0..2 {
            let e = f.step(m(Real::NAN), dt(0.01));
            assert_eq!(e.omega, 1.5);
            assert!(e.measurement_variance.is_nan());
            assert_ne!(e.flags & MISSING_MEASUREMENT, 0);
        }
        let e = f.step(m(2.0), dt(0.01));
        assert_eq!(e.omega, 2.0);
        assert!(
            (e.measurement_variance - expect(0.03)).abs() < 16.0 * Real::EPSILON * expect(0.03)
        );
    }

    fn filters(model: WheelModel, noise: SpeedNoise) -> [SpeedFilter; 2] {
        [
            SpeedFilter::Augmented(AugmentedKalman::new(
                AugmentedKalmanConfig::new(model, noise, 1.0, 2e5, 0.01).unwrap(),
            )),
            SpeedFilter::Modified(ModifiedKalman::new(
                ModifiedKalmanConfig::new(model, noise, 50.0, 30.0, None).unwrap(),
            )),
        ]
    }

    /// A wheel speed sampled every 15th step (6.5 Hz odometry in a 100 Hz loop)
    /// must not destabilise the filter: the gain is the one for the real interval.
    #[test]
    fn sparse_measurements_stay_bounded() {
        let noise = SpeedNoise {
            angle_std: 0.0,
            speed_std: 0.05,
        };
        for model in [
            WheelModel::kinematic(),
            WheelModel::new(1e-3, 0.04, 0.117).unwrap(),
        ] {
            for mut f in filters(model, noise) {
                let mut worst: Real = 0.0;
                for k in 0..3000 {
                    let t = k as Real * 0.01;
                    let truth = 3.0 * crate::math::sin(0.5 * t);
                    let y = if k % 15 == 0 { truth } else { Real::NAN };
                    let o = f.step(
                        SpeedMeasurement {
                            omega: y,
                            input: 0.0,
                        },
                        dt(0.01),
                    );
                    if k > 100 {
                        worst = worst.max(fabs(o.omega - truth));
                    }
                }
                assert!(worst < 1.0, "{model:?}: max error {worst}");
            }
        }
    }

    #[test]
    fn nan_is_missing_and_the_passthrough_holds() {
        let noise = SpeedNoise::encoder(4096.0);
        for mut f in filters(WheelModel::new(1e-3, 0.04, 0.117).unwrap(), noise) {
            f.step(
                SpeedMeasurement {
                    omega: 1.0,
                    input: 2.0,
                },
                dt(0.01),
            );
            let c = f.step(
                SpeedMeasurement {
                    omega: Real::NAN,
                    input: Real::INFINITY,
                },
                dt(0.01),
            );
            assert!(c.flags & MISSING_MEASUREMENT != 0 && c.flags & MISSING_INPUT != 0);
            assert!(c.omega.is_finite());
        }
        let w = Wheel::new(&crate::wheel::WheelParams::default()).unwrap();
        let mut f = SpeedFilter::new(
            &FilterParams {
                variant: FilterVariant::None,
                ..FilterParams::default()
            },
            &w,
        )
        .unwrap();
        let m = |omega| SpeedMeasurement { omega, input: 0.0 };
        assert_eq!(f.step(m(2.5), dt(0.01)).omega, 2.5);
        let held = f.step(m(Real::NAN), dt(0.01));
        assert_eq!((held.omega, held.flags), (2.5, MISSING_MEASUREMENT));
    }

    #[test]
    fn params_build_both_variants_and_name_errors() {
        let w = Wheel::new(&crate::wheel::WheelParams::default()).unwrap();
        for variant in [FilterVariant::Augmented, FilterVariant::Modified] {
            let p = FilterParams {
                variant,
                ..FilterParams::default()
            };
            assert!(SpeedFilter::new(&p, &w).is_ok());
            // The other variant's bad field refuses the configuration too.
            let bad = FilterParams { gain: 2.0, ..p };
            assert!(matches!(
                SpeedFilter::new(&bad, &w),
                Err(ConfigError::OutOfRange {
                    field: "filter.gain",
                    ..
                })
            ));
        }
        // No encoder and no speed noise: nothing to weigh the measurement with.
        let none = Wheel::new(&crate::wheel::WheelParams {
            counts_per_rev: 0.0,
            ..crate::wheel::WheelParams::default()
        })
        .unwrap();
        assert!(matches!(
            SpeedFilter::new(&FilterParams::default(), &none),
            Err(ConfigError::Inconsistent { .. })
        ));
        assert!(SpeedFilter::new(
            &FilterParams {
                speed_noise: 0.05,
                ..FilterParams::default()
            },
            &none
        )
        .is_ok());
    }
}
