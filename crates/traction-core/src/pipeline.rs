//! The per-wheel pipeline: every block of this crate chained the way a control
//! loop runs them, called once per sample.
//!
//! ```text
//! position ──► unwrap ──► ω_meas = Δθ/Δt ──► speed filter ──► ω̂, ω̇̂, d̂ ─┐
//!                 │          (voltage applied over the last interval) ──┘ │
//!                 │                                                       ├─► α̂ = ω̂ − v̂/r,
//! accelerometer ──────────► bias, low-pass, ∫ ──► v̂, v̇̂ ───────────────────┘   α̇̂ = ω̇̂ − v̇̂/r
//!                 │                                                              │
//!                 │                                                 detector ◄───┤
//!                 └─► θ ──► tracker (eq. 24–29 or 30–36) ──► τ ──► traction (eq. 37–51) ──► u
//! ```
//!
//! One [`Pipeline`] per wheel. It is a plain `Copy` value (no heap, no
//! references): place it in a `static`, on a task's stack, or in C memory through
//! `traction-ffi`.
//!
//! ## One step, in order (the documented discretisation)
//! For a step of length `dt` \[s\] ending at the current sample:
//!
//! 1. **Position.** Counts are unwrapped modulo `2^counter_bits`: the delta
//!    `Δc = sign_extend_{bits}(c − c_prev)` is added to an `i64` position (no
//!    float drift), θ = position·2π/`counts_per_rev`. The first counts reading
//!    sets the position to `sign_extend_{bits}(c)`. An angle input is used as is
//!    (or, with `angle_wraps`, its delta is wrapped into [−π, π)). The measured
//!    speed is `ω_meas = Δθ / T`, `T` the time since the last *valid* position
//!    sample (the sum of the `dt`s since then); there is none on the first sample.
//!    A delta larger than `max_wheel_speed·T` plus one count (or a change between
//!    counts and angle input) is a counter reset: it is discarded (θ stays
//!    continuous), no speed this step, [`ENCODER_JUMP`].
//! 2. **Voltage for the filter** `u`: the voltage applied over the interval that
//!    ends now (zero-order hold). [`VoltageSource::OwnCommand`] (default): the
//!    pipeline's own final voltage of the previous step (0 before the first).
//!    [`VoltageSource::Measured`]: the input's `applied_voltage`; if that is
//!    NaN/inf the own last command is used and [`MISSING_INPUT`] raised.
//! 3. **Speed filter** ([`crate::estimate::kalman`]) on `(ω_meas, u)`.
//! 4. **Accelerometer** ([`crate::estimate::accel`]) on `(accel, pitch)`; a sample
//!    beyond ±`accel_limit` is missing.
//! 5. **Slip** ([`crate::estimate::slip::combine`]): α̂, α̇̂, v̂/r.
//! 6. **Detector** ([`crate::detect`]) on (α̂, α̇̂, v̂/r); while the accelerometer
//!    is calibrating v̂ is unknown and the detector is fed zeros (grip).
//! 7. **Tracker** on (θ, ω̂, reference): output feedback (eq. 24–29, its voltage
//!    is turned into τ = K·u) or sliding mode (eq. 30–36, τ directly).
//! 8. **Traction controller** (eq. 37–51) on (α̂, τ): ν of the static law
//!    (eq. 49), low-passed with `traction.smoothing` T_ν,
//!    `ν_f = c·ν_f + (1 − c)·ν`, `c = exp(−dt/T_ν)` (T_ν = 0: ν_f = ν, the law as
//!    printed), φ = τ + ν_f, clipped, u = φ/K. With `traction.enabled = false`
//!    φ = τ. While α̂ is missing the low-pass runs on towards the last valid ν and
//!    |φ| is at most its last valid value. Why a sampled loop needs the low-pass:
//!    [`crate::control::traction`], "Sampled implementation".
//! 9. **Final guard:** u is clipped to ±`motor.voltage_limit`; a NaN maps to 0.
//!
//! ## Cost
//! ≈ 560–590 instructions per step on x86-64 with every block on (`make bench`,
//! docs/benchmarks.md), no allocation, no panic. The blocks are inlined through
//! crate-private variants that skip what the pipeline already knows, each
//! asserted in the test builds: `dt` is checked once; the filter's voltage is
//! finite (its own clipped command, or a measured one checked here); the
//! accelerometer block holds `accel_limit`, so one comparison refuses NaN, ±inf
//! and implausible samples; the tracker's τ is finite and within the actuator
//! that the traction controller shares, so it is not clipped twice; ν is finite
//! by construction; the final guard is a clamp that changes nothing.
//!
//! # Bad input
//! * `dt <= 0`, non-finite or above `max_dt`: nothing is stepped or stored (not even the position
//!   sample); the previous output is repeated with `flags = BAD_DT`.
//! * Position missing ([`Position::None`], a NaN/inf angle): no speed measurement
//!   (the filter predicts), the trackers hold their command,
//!   [`MISSING_MEASUREMENT`]. The first sample has no speed either
//!   ([`MISSING_MEASUREMENT`] on step one).
//! * NaN/inf or beyond ±`accel_limit` accelerometer: v̂ held, [`MISSING_ACCEL`]. NaN/inf pitch: unknown
//!   (no gravity removal), not flagged (a single-axis sensor has none).
//! * NaN/inf reference component: its last valid value is held, [`MISSING_REFERENCE`].
//! * The final voltage is always finite and within ±`motor.voltage_limit`
//!   ([`SATURATED`] when a block clipped it).
//!
//! [`ENCODER_JUMP`]: crate::flags::ENCODER_JUMP
//! [`MISSING_INPUT`]: crate::flags::MISSING_INPUT
//! [`MISSING_MEASUREMENT`]: crate::flags::MISSING_MEASUREMENT
//! [`MISSING_ACCEL`]: crate::flags::MISSING_ACCEL
//! [`MISSING_REFERENCE`]: crate::flags::MISSING_REFERENCE
//! [`SATURATED`]: crate::flags::SATURATED
use crate::control::smc::{self, Actuator, SlidingModeTracker};
use crate::control::tracker::{SpeedTracker, TrackerConfig, TrackerInput};
use crate::control::traction::{self, TractionController};
use crate::detect::{DetectorConfig, DetectorInput, TractionDetector, TractionState};
use crate::error::{check_positive, check_range, ConfigError};
use crate::estimate::accel::{AccelConditioner, AccelConfig, AccelSample};
use crate::estimate::kalman::{
    AugmentedKalman, AugmentedKalmanConfig, ModifiedKalman, ModifiedKalmanConfig, SpeedFilter,
    SpeedMeasurement, SpeedNoise,
};
use crate::estimate::slip::combine;
use crate::estimate::WheelModel;
use crate::flags;
use crate::math::{clamp_sym, fabs, PI};
use crate::Real;

/// Which wheel-speed filter runs in the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum FilterVariant {
    /// Augmented-state [ω, d] Kalman filter with the DARE gain (default).
    #[default]
    Augmented = 0,
    /// The thesis's modified Kalman filter (eq. 15–22).
    Modified = 1,
}

/// Which speed tracker produces the torque τ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum TrackerKind {
    /// Robust sliding-mode tracker, eq. 30–36 (default: the thesis's traction
    /// control experiments, Sec. 4.5).
    #[default]
    SlidingMode = 0,
    /// Output-feedback tracker with integral action, eq. 24–29.
    OutputFeedback = 1,
}

/// Where the filter's input `u` (the voltage over the last interval) comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum VoltageSource {
    /// The pipeline's own final voltage of the previous step (default): right
    /// when the amplifier applies the command unchanged until the next sample.
    #[default]
    OwnCommand = 0,
    /// [`PipelineInput::applied_voltage`] (e.g. a measured or externally limited
    /// voltage); NaN/inf falls back to the own last command, [`flags::MISSING_INPUT`].
    Measured = 1,
}

/// Encoder geometry and plausibility limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderConfig {
    /// Counts per wheel revolution N [counts/rev], [1, 1e9]. Default 4096 (1024 CPR
    /// quadrature, the thesis's rig).
    pub counts_per_rev: Real,
    /// Width of the hardware counter \[bits\], [2, 64]: counts are unwrapped modulo
    /// 2^bits (16 for a 16-bit timer, 32 for an `int32_t` counter). Default 64.
    pub counter_bits: u32,
    /// An angle input wraps (e.g. an absolute encoder in [0, 2π)): its deltas are
    /// wrapped into [−π, π). Default `false` (the angle is continuous).
    pub angle_wraps: bool,
    /// Largest plausible wheel speed [rad/s], (0, 1e6]: a larger position change
    /// over the interval (plus one count) is a counter reset. Default 200.
    pub max_wheel_speed: Real,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        Self {
            counts_per_rev: 4096.0,
            counter_bits: 64,
            angle_wraps: false,
            max_wheel_speed: 200.0,
        }
    }
}

/// The motor/wheel model shared by the filter and the controllers (wheel side,
/// after the gearbox), model `J ω̇ = −B ω + K u` (eq. 15, 30).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorConfig {
    /// Ĵ, wheel + reflected rotor inertia [kg·m²], [1e-9, 100]. Default 1e-3.
    pub inertia: Real,
    /// B̂, viscous damping including back-EMF (b + K·K_e) [N·m·s/rad], [0, 1e3].
    /// Default 0.04061 (0.002 + 0.117·0.33).
    pub damping: Real,
    /// K, stall torque per volt K_t·N/R_m [N·m/V], (0, 1e3]. Default 0.117.
    pub torque_per_volt: Real,
    /// Amplifier limit u_max \[V\], (0, 1e3]. Default 12. Every output voltage is
    /// within ±`voltage_limit`.
    pub voltage_limit: Real,
}

impl Default for MotorConfig {
    fn default() -> Self {
        Self {
            inertia: 1.0e-3,
            damping: 0.002 + 0.117 * 0.33,
            torque_per_volt: 0.117,
            voltage_limit: 12.0,
        }
    }
}

/// Wheel-speed filter settings (both variants; the unused one is ignored but
/// still validated).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    /// Which filter. Default [`FilterVariant::Augmented`].
    pub variant: FilterVariant,
    /// σ_θ of one angle reading \[rad\], [0, 1]; 0 = the encoder's quantisation
    /// (2π/`counts_per_rev`)/√12. Default 0.
    pub angle_noise: Real,
    /// Extra white noise on the measured speed [rad/s], [0, 100]. Default 0.
    pub speed_noise: Real,
    /// Modified filter: process noise intensity on ω̇ [(rad/s)²/s], [1e-12, 1e6].
    /// Default 50.
    pub process_noise: Real,
    /// Modified filter: disturbance-observer bandwidth [rad/s], [1e-6, 1e4]. Default 30.
    pub observer_cutoff: Real,
    /// Modified filter: hand-tuned discrete gain L in [1e-6, 1] (the thesis: 0.1);
    /// 0 = the steady-state DARE gain. Default 0.
    pub gain: Real,
    /// Augmented filter: process noise intensity on ω̇ [(rad/s)²/s], [0, 1e6]. Default 1.
    pub augmented_process_noise: Real,
    /// Augmented filter: random-walk intensity of d [(rad/s²)²/s], [1e-12, 1e12].
    /// Default 2e5.
    pub disturbance_noise: Real,
}

impl Default for FilterSettings {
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

/// Tracker choice and the output-feedback gains (eq. 24–29).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerSettings {
    /// Which tracker. Default [`TrackerKind::SlidingMode`].
    pub kind: TrackerKind,
    /// Output feedback: K on the angle error [V/rad], [0, 1e4]. Default 2 (thesis).
    pub kp: Real,
    /// Output feedback: K_i [V/(rad·s)], [0, 1e5]. Default 4.
    pub ki: Real,
    /// Output feedback: add the inertia feed-forward (Ĵ/K)·θ̈_r to eq. 24's
    /// (B̂/K)·θ̇_r. Default `false` (eq. 24 as printed).
    pub inertia_feedforward: bool,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        Self {
            kind: TrackerKind::SlidingMode,
            kp: 2.0,
            ki: 4.0,
            inertia_feedforward: false,
        }
    }
}

/// Sliding-mode tracker settings (eq. 30–36); the model is [`MotorConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcSettings {
    /// K0 [1/s²], [0, 1e6]. Default 400 (thesis).
    pub k0: Real,
    /// K1 [1/s], (0, 1e4]. Default 40 (thesis).
    pub k1: Real,
    /// Boundary layer ε of tanh(3s/ε) [rad/s], (0, 1e6]. Default 0.1 (thesis).
    pub epsilon: Real,
    /// β = beta_factor·ρ(x) [-], [0, 100]. Default 1.2 (thesis).
    pub beta_factor: Real,
    /// Relative half-width δ_J of the plant-inertia box Ĵ(1 ± δ_J) [-], [0, 0.9].
    /// Default 0.25.
    pub inertia_uncertainty: Real,
    /// Relative half-width δ_B of the damping box B̂(1 ± δ_B) [-], [0, 0.9]. Default 0.25.
    pub damping_uncertainty: Real,
    /// Bound of a matched load torque d_max [N·m], [0, 1e3]. Default 0.
    pub disturbance_bound: Real,
    /// Widen ε to the sample rate (ε_eff = max(ε, 3β·dt/J_min), see
    /// [`smc::Params::discrete_layer`]). Default `true`: on the default wheel the
    /// printed ε = 0.1 chatters at half the sample rate.
    pub discrete_layer: bool,
}

impl Default for SmcSettings {
    fn default() -> Self {
        Self {
            k0: 400.0,
            k1: 40.0,
            epsilon: 0.1,
            beta_factor: 1.2,
            inertia_uncertainty: 0.25,
            damping_uncertainty: 0.25,
            disturbance_bound: 0.0,
            discrete_layer: true,
        }
    }
}

/// Traction controller settings (eq. 37–51, Table 2).
///
/// The defaults are the controller of the Table 2 reproduction
/// (`scenarios/table2.toml`, experiment 5): Ĵ_s = 1.0 and a 0.1 s low-pass on ν.
/// The law as printed (`smoothing = 0`) limit-cycles at half the sample rate on
/// the default wheel at 100 Hz (J = 1e-3 kg·m²): its slope dν/dα exceeds the
/// sampled loop's gain margin ([`crate::control::traction`], "Sampled
/// implementation").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TractionSettings {
    /// `false`: ν = 0, the tracker drives alone (Table 2, experiment 7). Default `true`.
    pub enabled: bool,
    /// Slip-scaling inertia Ĵ_s of w = (α/Ĵ_s)(1 − g) [kg·m²], (0, 1e3]: a tuning
    /// scale (w depends on ε·Ĵ_s only). Default 1.0 (Table 2's calibration).
    pub slip_inertia: Real,
    /// Decay rate a of g(α) = exp(−a|α|) [s/rad], (0, 1e3]. Default 0.2 (Table 2's
    /// −0.2 read as a rate).
    pub decay_rate: Real,
    /// Boundary layer ε of tanh(3w/ε) [rad/(s·kg·m²)], (0, 1e6]. Default 5 (Table 2, no 5).
    pub epsilon: Real,
    /// Relative robust gain η (η_abs = η·|τ|) [-], [0, 100]. Default 1.
    pub eta: Real,
    /// Time constant T_ν of the first-order low-pass on ν before it is summed
    /// with τ \[s\], [0, 10]; 0 = the static law as printed. Default 0.1 (ten samples
    /// at 100 Hz: the sampled loop's gain margin ×20, the same equilibrium).
    pub smoothing: Real,
}

impl Default for TractionSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            slip_inertia: 1.0,
            decay_rate: 0.2,
            epsilon: 5.0,
            eta: 1.0,
            smoothing: 0.1,
        }
    }
}

/// Everything a [`Pipeline`] needs, as plain data with documented defaults
/// (the thesis's rig: a 0.05 m wheel, 4096 counts/rev, a 12 V gearmotor, 100 Hz).
/// Validated once by [`PipelineConfig::validate`] / [`Pipeline::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineConfig {
    /// Nominal sample period \[s\], [1e-6, 10]: the steady-state filter gain is
    /// checked to exist at this step. The actual `dt` of each step may differ.
    /// Default 0.01 (100 Hz).
    pub sample_period: Real,
    /// Longest usable step \[s\], [`sample_period`, 1e3]: a longer `dt` (the loop
    /// stalled) is refused like `dt <= 0` ([`flags::BAD_DT`], state held), since
    /// integrating the accelerometer or the model over it is meaningless.
    /// Default 1.
    pub max_dt: Real,
    /// Wheel radius r \[m\], [1e-4, 10]. Default 0.05.
    pub wheel_radius: Real,
    /// Largest plausible |accelerometer sample| [m/s²], (0, 1e4]: a larger one is
    /// treated as missing ([`flags::MISSING_ACCEL`]), so that a glitch cannot enter
    /// the bias or the integral. Default 200 (≈ 20 g; the rig's sensor is ±10 g).
    pub accel_limit: Real,
    /// Where the filter's input voltage comes from. Default [`VoltageSource::OwnCommand`].
    pub voltage_source: VoltageSource,
    /// Encoder.
    pub encoder: EncoderConfig,
    /// Motor/wheel model and amplifier limit.
    pub motor: MotorConfig,
    /// Wheel-speed filter.
    pub filter: FilterSettings,
    /// Accelerometer path (bias window 0.5 s, cutoff 50 rad/s, initial bias 0).
    pub accel: AccelConfig,
    /// Traction-loss detector thresholds ([`DetectorConfig::default`]).
    pub detector: DetectorConfig,
    /// Tracker choice and output-feedback gains.
    pub tracker: TrackerSettings,
    /// Sliding-mode gains.
    pub smc: SmcSettings,
    /// Traction controller.
    pub traction: TractionSettings,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            sample_period: 0.01,
            max_dt: 1.0,
            wheel_radius: 0.05,
            accel_limit: 200.0,
            voltage_source: VoltageSource::OwnCommand,
            encoder: EncoderConfig::default(),
            motor: MotorConfig::default(),
            filter: FilterSettings::default(),
            accel: AccelConfig::default(),
            detector: DetectorConfig::default(),
            tracker: TrackerSettings::default(),
            smc: SmcSettings::default(),
            traction: TractionSettings::default(),
        }
    }
}

/// The validated blocks of a configuration.
struct Blocks {
    filter: SpeedFilter,
    accel: AccelConditioner,
    detector: TractionDetector,
    tracker: Tracker,
    traction: TractionController,
}

impl PipelineConfig {
    /// Validate every field once.
    ///
    /// # Bad input
    /// The first offending field is named by its dotted path, e.g.
    /// `encoder.counts_per_rev`, `motor.voltage_limit`, `filter.process_noise`,
    /// `accel.cutoff`, `detector.onset_slip`, `tracker.kp`, `smc.k0`,
    /// `traction.eta`, `traction.smoothing`, or `filter.riccati` when no
    /// steady-state filter gain exists at `sample_period`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.build().map(|_| ())
    }

    /// The encoder's angle per count 2π/N \[rad\].
    #[inline]
    pub fn rad_per_count(&self) -> Real {
        2.0 * PI / self.encoder.counts_per_rev
    }

    fn build(&self) -> Result<Blocks, ConfigError> {
        check_range("sample_period", self.sample_period, 1e-6, 10.0)?;
        check_range(
            "max_dt",
            self.max_dt,
            crate::math::to_f64(self.sample_period),
            1e3,
        )?;
        check_range("wheel_radius", self.wheel_radius, 1e-4, 10.0)?;
        check_positive("accel_limit", self.accel_limit, 1e4)?;
        let e = &self.encoder;
        check_range("encoder.counts_per_rev", e.counts_per_rev, 1.0, 1e9)?;
        if !(2..=64).contains(&e.counter_bits) {
            return Err(ConfigError::OutOfRange {
                field: "encoder.counter_bits",
                value: e.counter_bits as f64,
                min: 2.0,
                max: 64.0,
            });
        }
        check_positive("encoder.max_wheel_speed", e.max_wheel_speed, 1e6)?;
        let m = &self.motor;
        check_range("motor.inertia", m.inertia, 1e-9, 100.0)?;
        check_range("motor.damping", m.damping, 0.0, 1e3)?;
        check_positive("motor.torque_per_volt", m.torque_per_volt, 1e3)?;
        check_positive("motor.voltage_limit", m.voltage_limit, 1e3)?;
        let model = WheelModel::new(m.inertia, m.damping, m.torque_per_volt)?;
        let actuator = Actuator::new(m.torque_per_volt, m.voltage_limit)?;

        let f = &self.filter;
        check_range("filter.angle_noise", f.angle_noise, 0.0, 1.0)?;
        let angle_std = if f.angle_noise > 0.0 {
            f.angle_noise
        } else {
            SpeedNoise::encoder(e.counts_per_rev).angle_std
        };
        let noise = SpeedNoise {
            angle_std,
            speed_std: f.speed_noise,
        };
        let gain = if f.gain == 0.0 { None } else { Some(f.gain) };
        // Both variants are validated so that switching `variant` never turns a
        // valid configuration invalid.
        let modified =
            ModifiedKalmanConfig::new(model, noise, f.process_noise, f.observer_cutoff, gain)?;
        let augmented = AugmentedKalmanConfig::new(
            model,
            noise,
            f.augmented_process_noise,
            f.disturbance_noise,
            self.sample_period,
        )?;
        let filter = match f.variant {
            FilterVariant::Augmented => SpeedFilter::Augmented(AugmentedKalman::new(augmented)),
            FilterVariant::Modified => SpeedFilter::Modified(ModifiedKalman::new(modified)),
        };
        let a = &self.accel;
        let accel = AccelConfig::new(a.bias_window, a.cutoff, a.initial_bias)?;
        let detector = self.detector.validate()?;

        let t = &self.tracker;
        let of = TrackerConfig {
            kp: t.kp,
            ki: t.ki,
            feedforward: m.damping / m.torque_per_volt,
            inertia_feedforward: if t.inertia_feedforward {
                m.inertia / m.torque_per_volt
            } else {
                0.0
            },
            voltage_limit: m.voltage_limit,
        }
        .validate()?;
        let s = &self.smc;
        check_range("smc.inertia_uncertainty", s.inertia_uncertainty, 0.0, 0.9)?;
        check_range("smc.damping_uncertainty", s.damping_uncertainty, 0.0, 0.9)?;
        let sm = smc::Config::new(smc::Params {
            inertia: m.inertia,
            damping: m.damping,
            inertia_min: m.inertia * (1.0 - s.inertia_uncertainty),
            inertia_max: m.inertia * (1.0 + s.inertia_uncertainty),
            damping_min: m.damping * (1.0 - s.damping_uncertainty),
            damping_max: m.damping * (1.0 + s.damping_uncertainty),
            disturbance_bound: s.disturbance_bound,
            k0: s.k0,
            k1: s.k1,
            epsilon: s.epsilon,
            beta_factor: s.beta_factor,
            discrete_layer: s.discrete_layer,
            actuator,
        })?;
        let tracker = match t.kind {
            TrackerKind::SlidingMode => Tracker::SlidingMode(SlidingModeTracker::new(sm)),
            TrackerKind::OutputFeedback => Tracker::OutputFeedback(SpeedTracker::new(of)),
        };
        let tr = &self.traction;
        let traction = TractionController::new(
            traction::Config::new(traction::Params {
                slip_inertia: tr.slip_inertia,
                decay_rate: tr.decay_rate,
                epsilon: tr.epsilon,
                eta: tr.eta,
                enabled: tr.enabled,
                actuator,
            })?
            .with_smoothing(tr.smoothing)?,
        );
        Ok(Blocks {
            filter,
            accel: AccelConditioner::new(accel).with_limit(self.accel_limit),
            detector: TractionDetector::new(detector),
            tracker,
            traction,
        })
    }
}

/// A wheel position sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Position {
    /// No sample this step.
    None,
    /// Raw counter reading \[counts\] (unwrapped modulo 2^`counter_bits`).
    Counts(i64),
    /// Wheel angle \[rad\] (REP-103: positive forward for a wheel on the +y axis
    /// turning about it by the right-hand rule); NaN/inf = missing.
    Angle(Real),
}

/// Inputs of one pipeline step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineInput {
    /// Wheel position.
    pub position: Position,
    /// Forward specific force of the accelerometer [m/s²] (gravity included);
    /// NaN/inf = missing.
    pub accel: Real,
    /// Pitch θ, nose up positive \[rad\]; NaN = unknown (no gravity removal).
    pub pitch: Real,
    /// Voltage applied over the interval ending now \[V\]; read only with
    /// [`VoltageSource::Measured`].
    pub applied_voltage: Real,
    /// Reference angle θ_r \[rad\].
    pub theta_ref: Real,
    /// Reference speed θ̇_r [rad/s].
    pub omega_ref: Real,
    /// Reference acceleration θ̈_r [rad/s²].
    pub accel_ref: Real,
}

impl Default for PipelineInput {
    /// Every sensor missing, reference at rest.
    fn default() -> Self {
        Self {
            position: Position::None,
            accel: Real::NAN,
            pitch: Real::NAN,
            applied_voltage: Real::NAN,
            theta_ref: 0.0,
            omega_ref: 0.0,
            accel_ref: 0.0,
        }
    }
}

/// Outputs of one pipeline step (estimates, detector, commands, diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PipelineOutput {
    /// Unwrapped wheel angle θ used by the tracker \[rad\] (the last valid one
    /// when the position is missing; 0 before the first).
    pub theta: Real,
    /// Finite-difference speed Δθ/T fed to the filter [rad/s]; NaN when there was
    /// none this step.
    pub omega_measured: Real,
    /// ω̂ [rad/s].
    pub omega: Real,
    /// v̂/r, the relative ground speed [rad/s].
    pub ground_speed: Real,
    /// α̂ = ω̂ − v̂/r [rad/s] (eq. 14).
    pub alpha: Real,
    /// α̇̂ = ω̇̂ − v̇̂/r [rad/s²] (eq. 14).
    pub alpha_dot: Real,
    /// d̂, the filter's disturbance [rad/s²].
    pub disturbance: Real,
    /// v̂ [m/s].
    pub velocity: Real,
    /// v̇̂, low-passed bias-free acceleration [m/s²].
    pub acceleration: Real,
    /// Detector state.
    pub state: TractionState,
    /// `true` on the step the detector state changed.
    pub state_changed: bool,
    /// Tracker torque τ [N·m] (clipped to the actuator; output feedback: K·u).
    pub tracker_torque: Real,
    /// Traction correction ν [N·m] summed with τ: the low-passed ν_f with
    /// `traction.smoothing` > 0 (0 when disabled).
    pub traction_torque: Real,
    /// Applied torque φ = τ + ν [N·m], within ±K·u_max.
    pub torque: Real,
    /// Final voltage to the amplifier \[V\], finite, within ±`motor.voltage_limit`.
    pub voltage: Real,
    /// Union of the blocks' flags ([`crate::flags`]).
    pub flags: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Tracker {
    SlidingMode(SlidingModeTracker),
    OutputFeedback(SpeedTracker),
}

/// What the last valid position sample was.
#[derive(Debug, Clone, Copy, PartialEq)]
enum LastPosition {
    None,
    Counts(i64),
    Angle(Real),
}

/// Encoder unwrapping state.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Unwrapper {
    last: LastPosition,
    /// Unwrapped position in counts (counts input).
    counts: i64,
    /// Unwrapped angle [rad] (angle input), or counts·q.
    theta: Real,
    /// Time since the last valid position sample [s].
    since: Real,
    /// [`PipelineConfig::rad_per_count`], computed once.
    q: Real,
    /// 64 − `encoder.counter_bits` (validated 2…64), for [`sign_extend`].
    shift: u32,
}

/// The per-wheel pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pipeline {
    cfg: PipelineConfig,
    filter: SpeedFilter,
    accel: AccelConditioner,
    detector: TractionDetector,
    tracker: Tracker,
    traction: TractionController,
    encoder: Unwrapper,
    last_voltage: Real,
    last: PipelineOutput,
}

/// `x` sign-extended from its low `64 − shift` bits (`shift` = 64 − counter_bits,
/// in 0…62: no branch; 0 is the identity).
#[inline]
fn sign_extend(x: i64, shift: u32) -> i64 {
    x.wrapping_shl(shift).wrapping_shr(shift)
}

#[inline]
fn floor(x: Real) -> Real {
    #[cfg(not(feature = "f32"))]
    {
        libm::floor(x)
    }
    #[cfg(feature = "f32")]
    {
        libm::floorf(x)
    }
}

/// `d` wrapped into [−π, π).
#[inline]
fn wrap_pi(d: Real) -> Real {
    d - 2.0 * PI * floor((d + PI) / (2.0 * PI))
}

impl Pipeline {
    /// Validate `cfg` and build a pipeline at rest (no position yet, filters
    /// uninitialised, accelerometer at the start of its bias window, last command 0).
    ///
    /// # Bad input
    /// See [`PipelineConfig::validate`].
    pub fn new(cfg: PipelineConfig) -> Result<Self, ConfigError> {
        let b = cfg.build()?;
        Ok(Self {
            cfg,
            filter: b.filter,
            accel: b.accel,
            detector: b.detector,
            tracker: b.tracker,
            traction: b.traction,
            encoder: Unwrapper {
                last: LastPosition::None,
                counts: 0,
                theta: 0.0,
                since: 0.0,
                q: cfg.rad_per_count(),
                shift: 64 - cfg.encoder.counter_bits,
            },
            last_voltage: 0.0,
            last: PipelineOutput::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PipelineConfig {
        &self.cfg
    }

    /// The last output (what a `BAD_DT` step repeats).
    pub fn last_output(&self) -> &PipelineOutput {
        &self.last
    }

    /// Back to the state of [`Pipeline::new`] (the configuration is kept). Costs
    /// one validation (a Riccati solve): call it at start-up or on a mode change,
    /// not in every step.
    pub fn reset(&mut self) {
        if let Ok(p) = Pipeline::new(self.cfg) {
            *self = p;
        }
    }

    /// Step 1 of the module docs: unwrap the position, return (θ, ω_meas, flags).
    fn position(&mut self, p: Position, dt: Real) -> (Real, Real, u32) {
        let e = self.cfg.encoder;
        let u = &mut self.encoder;
        let q = u.q;
        u.since += dt;
        let interval = u.since;
        // Largest plausible change over the interval, plus one count of quantisation.
        let limit = e.max_wheel_speed * interval + q;
        let mut flags = 0;
        let mut omega = Real::NAN;
        match (p, u.last) {
            (Position::Counts(c), LastPosition::Counts(prev)) => {
                let d = sign_extend(c.wrapping_sub(prev), u.shift);
                let dtheta = d as Real * q;
                if fabs(dtheta) > limit {
                    flags |= flags::ENCODER_JUMP;
                } else {
                    u.counts = u.counts.wrapping_add(d);
                    omega = dtheta / interval;
                }
                u.theta = u.counts as Real * q;
                u.last = LastPosition::Counts(c);
                u.since = 0.0;
            }
            (Position::Counts(c), last) => {
                if last == LastPosition::None {
                    u.counts = sign_extend(c, u.shift);
                    u.theta = u.counts as Real * q;
                } else {
                    // Angle → counts: keep θ continuous, counts continue from it.
                    flags |= flags::ENCODER_JUMP;
                    u.counts = clamp_sym(u.theta / q, 9.0e18) as i64;
                }
                u.last = LastPosition::Counts(c);
                u.since = 0.0;
            }
            (Position::Angle(a), last) if a.is_finite() => {
                match last {
                    LastPosition::Angle(prev) => {
                        let mut d = a - prev;
                        if e.angle_wraps && d.is_finite() {
                            d = wrap_pi(d);
                        }
                        if d.is_finite() && fabs(d) <= limit {
                            u.theta += d;
                            omega = d / interval;
                        } else {
                            flags |= flags::ENCODER_JUMP;
                        }
                    }
                    LastPosition::None => u.theta = a,
                    LastPosition::Counts(_) => flags |= flags::ENCODER_JUMP,
                }
                u.last = LastPosition::Angle(a);
                u.since = 0.0;
                if !u.theta.is_finite() {
                    // Only reachable with absurd angle inputs: restart from the
                    // sample. (Counts give counts·q, always finite.)
                    u.theta = 0.0;
                    u.counts = 0;
                    flags |= flags::STATE_RESET;
                }
            }
            _ => {
                // Missing: the trackers hold their command, the filter predicts.
                flags |= flags::MISSING_MEASUREMENT;
                return (Real::NAN, Real::NAN, flags);
            }
        }
        (u.theta, omega, flags)
    }

    /// One control step: `dt` \[s\] is the time since the previous call (the
    /// interval over which the previous command was applied). Returns the output,
    /// which stays readable as [`Pipeline::last_output`] until the next step (it is
    /// `Copy`: `*p.step(..)` keeps a copy). By reference, because the output is
    /// 112 bytes and a copy of it was ≈ 25 of the step's instructions.
    ///
    /// # Bad input
    /// See the module docs: nothing panics, the voltage is always finite and
    /// within ±`motor.voltage_limit`, and `dt <= 0` (or > `max_dt`) repeats the last output with
    /// `flags = BAD_DT` without touching any state (only the held output's flags
    /// become `BAD_DT`).
    pub fn step(&mut self, input: PipelineInput, dt: Real) -> &PipelineOutput {
        // max_dt is validated finite: one pair of comparisons refuses NaN, ±inf,
        // dt <= 0 and dt > max_dt (`!dt_ok(dt) || dt > max_dt`).
        if !(dt > 0.0 && dt <= self.cfg.max_dt) {
            self.last.flags = flags::BAD_DT;
            return &self.last;
        }
        let (theta, omega_meas, mut fl) = self.position(input.position, dt);
        // The output is written as its values come (not held to the end of the
        // step, where they would have to be kept in registers or spilled).
        // θ: the last valid one when the position is missing.
        self.last.theta = self.encoder.theta;

        // 2. The voltage over the interval that ends now (zero-order hold).
        let u = match self.cfg.voltage_source {
            VoltageSource::OwnCommand => self.last_voltage,
            VoltageSource::Measured => {
                if input.applied_voltage.is_finite() {
                    input.applied_voltage
                } else {
                    fl |= flags::MISSING_INPUT;
                    self.last_voltage
                }
            }
        };
        // 3–5. Estimation (u is finite: the last command, or a measured finite one).
        let w = self.filter.update(
            SpeedMeasurement {
                omega: omega_meas,
                input: u,
            },
            dt,
            true,
        );
        // NaN, ±inf or beyond `accel_limit`: missing (MISSING_ACCEL, tested by
        // the block, which holds the limit).
        let a = self.accel.update(
            AccelSample {
                forward: input.accel,
                pitch: input.pitch,
            },
            Real::NAN,
            dt,
        );
        let slip = combine(&w, &a, self.cfg.wheel_radius);
        fl |= slip.flags;
        let out = &mut self.last;
        out.omega_measured = omega_meas;
        out.omega = slip.omega;
        out.ground_speed = slip.ground_speed;
        out.alpha = slip.alpha;
        out.alpha_dot = slip.alpha_dot;
        out.disturbance = slip.disturbance;
        out.velocity = a.velocity;
        out.acceleration = a.accel;
        // 6. Detector: v̂ is unknown while the accelerometer calibrates.
        let det_in = if a.flags & flags::CALIBRATING != 0 {
            DetectorInput {
                alpha: 0.0,
                alpha_dot: 0.0,
                ground_speed: 0.0,
            }
        } else {
            DetectorInput {
                alpha: slip.alpha,
                alpha_dot: slip.alpha_dot,
                ground_speed: slip.ground_speed,
            }
        };
        let det = self.detector.update(det_in, dt);
        fl |= det.flags;
        self.last.state = det.state;
        self.last.state_changed = det.changed;
        // 7. Tracker torque τ.
        let tau = match &mut self.tracker {
            Tracker::SlidingMode(t) => {
                let r = t.update(
                    smc::Input {
                        theta,
                        omega: slip.omega,
                        theta_ref: input.theta_ref,
                        omega_ref: input.omega_ref,
                        accel_ref: input.accel_ref,
                    },
                    dt,
                    true,
                );
                match r {
                    Ok(o) => {
                        fl |= o.flags;
                        o.torque
                    }
                    // Missing measurement: repeat the last command, as
                    // `SlidingModeTracker::step` does (this pipeline calls the
                    // tracker on every good-dt step, so its last τ is ours).
                    Err(f) => {
                        fl |= f;
                        self.last.tracker_torque
                    }
                }
            }
            Tracker::OutputFeedback(t) => {
                let o = t.step(
                    TrackerInput {
                        theta,
                        theta_ref: input.theta_ref,
                        omega_ref: input.omega_ref,
                        accel_ref: input.accel_ref,
                    },
                    dt,
                );
                fl |= o.flags;
                o.voltage * self.cfg.motor.torque_per_volt
            }
        };
        // 8. Traction correction φ = τ + ν (eq. 42), clipped. τ is finite and
        // within ±K·u_max: both trackers command through the motor's actuator
        // (the output-feedback one in volts within ±u_max, times K). Checked in
        // the test builds (the property tests drive both trackers).
        debug_assert!(
            fabs(tau) <= self.cfg.motor.torque_per_volt * self.cfg.motor.voltage_limit,
            "τ = {tau}"
        );
        let tc = self.traction.update(
            traction::Input {
                alpha: slip.alpha,
                tau,
            },
            dt,
            true,
            true,
        );
        fl |= tc.flags;
        // 9. Final guard: the contract, kept although the actuator already clips
        // (and flags SATURATED) and never gives NaN: a clamp that, by
        // construction, changes nothing (asserted in the test builds).
        let voltage = clamp_sym(tc.voltage, self.cfg.motor.voltage_limit);
        debug_assert!(voltage == tc.voltage, "guard clipped {}", tc.voltage);
        self.last_voltage = voltage;
        let out = &mut self.last;
        out.tracker_torque = tau;
        out.traction_torque = tc.nu;
        out.torque = tc.torque;
        out.voltage = voltage;
        out.flags = fl;
        &self.last
    }
}

#[cfg(test)]
#[allow(clippy::field_reassign_with_default)]
mod tests {
    extern crate std;
    use super::*;
    use crate::flags::*;
    use proptest::prelude::*;
    use std::format;

    /// |x − y| small relative to y (f32: 1e-4, f64: 1e-9).
    fn close(x: Real, y: Real) -> bool {
        let tol: Real = if cfg!(feature = "f32") { 1e-4 } else { 1e-9 };
        fabs(x - y) <= tol * (1.0 + fabs(y))
    }

    fn input(position: Position, accel: Real, omega_ref: Real, theta_ref: Real) -> PipelineInput {
        PipelineInput {
            position,
            accel,
            pitch: Real::NAN,
            applied_voltage: Real::NAN,
            theta_ref,
            omega_ref,
            accel_ref: 0.0,
        }
    }

    /// A wheel on a simple vehicle: J ω̇ = −Bω + Ku − rF, m v̇ = F − F_load,
    /// F = μ_max·N·tanh(κ/κ0) with κ the floored normalised slip. `grip` scales μ.
    struct Rig {
        omega: Real,
        theta: Real,
        v: Real,
        accel: Real,
    }

    impl Rig {
        fn step(&mut self, u: Real, grip: Real, load: Real, h: Real, n: usize) {
            let m = MotorConfig::default();
            for _ in 0..n {
                let kappa = crate::tire::normalized_slip(self.omega, self.v, 0.05, 0.02);
                let f = grip * 0.58 * 30.0 * crate::math::tanh(kappa / 0.2);
                let wd = (-m.damping * self.omega + m.torque_per_volt * u - 0.05 * f) / m.inertia;
                // The load resists forward motion only (a tether-like pull, no push at rest).
                let resist = load * (self.v / 0.01).clamp(0.0, 1.0);
                let vd = (f - resist) / 3.0;
                self.omega += h * wd;
                self.theta += h * self.omega;
                self.v += h * vd;
                self.accel = vd;
            }
        }
    }

    fn ramp(t: Real) -> (Real, Real) {
        // θ_r, θ̇_r: rest 1 s, 3 rad/s² to 5 rad/s.
        let t0 = 1.0;
        let t1 = t0 + 5.0 / 3.0;
        if t < t0 {
            (0.0, 0.0)
        } else if t < t1 {
            (1.5 * (t - t0) * (t - t0), 3.0 * (t - t0))
        } else {
            (1.5 * (t1 - t0) * (t1 - t0) + 5.0 * (t - t1), 5.0)
        }
    }

    /// Closed loop on the rig; returns (max |α̂| before `t_loss`, (max α̂, min ν)
    /// after it, states seen, last output).
    fn closed_loop(
        cfg: PipelineConfig,
        t_loss: Real,
    ) -> (Real, (Real, Real), [bool; 4], PipelineOutput) {
        let mut p = Pipeline::new(cfg).unwrap();
        let mut rig = Rig {
            omega: 0.0,
            theta: 0.0,
            v: 0.0,
            accel: 0.0,
        };
        let q = cfg.rad_per_count();
        let mut worst: Real = 0.0;
        let mut after: (Real, Real) = (0.0, 0.0);
        let mut seen = [false; 4];
        let mut out = PipelineOutput::default();
        for k in 0..500 {
            let t = k as Real * 0.01;
            let counts = floor(rig.theta / q) as i64;
            let (th, om) = ramp(t);
            out = *p.step(input(Position::Counts(counts), rig.accel, om, th), 0.01);
            assert!(out.voltage.is_finite() && fabs(out.voltage) <= cfg.motor.voltage_limit);
            if t < t_loss && t > 1.0 {
                worst = worst.max(fabs(out.alpha));
            }
            if t > t_loss {
                after = (after.0.max(out.alpha), after.1.min(out.traction_torque));
            }
            seen[out.state as usize] = true;
            let grip = if t < t_loss { 1.0 } else { 0.05 };
            rig.step(out.voltage, grip, 3.0, 1e-4, 100);
        }
        (worst, after, seen, out)
    }

    /// The closed loop of [`closed_loop`], every output (grip lost at `t_loss`).
    fn trace(cfg: PipelineConfig, t_loss: Real, steps: usize) -> std::vec::Vec<PipelineOutput> {
        let mut p = Pipeline::new(cfg).unwrap();
        let mut rig = Rig {
            omega: 0.0,
            theta: 0.0,
            v: 0.0,
            accel: 0.0,
        };
        let q = cfg.rad_per_count();
        let mut outs = std::vec::Vec::new();
        for k in 0..steps {
            let t = k as Real * 0.01;
            let counts = floor(rig.theta / q) as i64;
            let (th, om) = ramp(t);
            let out = *p.step(input(Position::Counts(counts), rig.accel, om, th), 0.01);
            outs.push(out);
            let grip = if t < t_loss { 1.0 } else { 0.05 };
            rig.step(out.voltage, grip, 3.0, 1e-4, 100);
        }
        outs
    }

    /// Mean |Δu| between successive samples [V].
    fn chatter(outs: &[PipelineOutput]) -> Real {
        let sum: Real = outs
            .windows(2)
            .map(|w| fabs(w[1].voltage - w[0].voltage))
            .sum();
        sum / (outs.len() - 1) as Real
    }

    #[test]
    fn defaults_are_table2_and_handle_a_loss_without_chatter() {
        let d = PipelineConfig::default();
        assert_eq!((d.traction.slip_inertia, d.traction.smoothing), (1.0, 0.1));
        // Grip lost at 2 s: over the last 2 s of a 6 s run the default controller
        // holds the slip steady; the law as printed (no low-pass, the former
        // Ĵ_s = 0.1) chatters at half the sample rate.
        let outs = trace(d, 2.0, 600);
        let tail = &outs[400..];
        let du = chatter(tail);
        assert!(du < 0.1, "default: mean |Δu| {du} V");
        let alpha_min = tail.iter().map(|o| o.alpha).fold(Real::MAX, Real::min);
        let nu_max = tail
            .iter()
            .map(|o| o.traction_torque)
            .fold(Real::MIN, Real::max);
        assert!(alpha_min > 1.0, "still slipping: α̂ ≥ {alpha_min}");
        assert!(nu_max < -0.1, "ν cuts the tracker: ν ≤ {nu_max}");
        assert!(tail.iter().all(|o| o.state != TractionState::Grip));
        let mut printed = d;
        printed.traction.slip_inertia = 0.1;
        printed.traction.smoothing = 0.0;
        let du_p = chatter(&trace(printed, 2.0, 600)[400..]);
        assert!(
            du_p > 0.5 && du_p > 20.0 * du,
            "printed: {du_p} V vs {du} V"
        );
    }

    #[test]
    fn defaults_validate_and_fit_in_2k() {
        let p = Pipeline::new(PipelineConfig::default()).unwrap();
        // traction-ffi reserves 2048 bytes for it (`tr_pipeline`).
        assert!(core::mem::size_of::<Pipeline>() <= 2048);
        assert!(core::mem::align_of::<Pipeline>() <= 8);
        assert_eq!(p.last_output().voltage, 0.0);
        let mut c = PipelineConfig::default();
        c.filter.variant = FilterVariant::Modified;
        c.tracker.kind = TrackerKind::OutputFeedback;
        c.traction.enabled = false;
        Pipeline::new(c).unwrap();
    }

    #[test]
    fn config_errors_name_the_field() {
        let field = |c: PipelineConfig| match c.validate().unwrap_err() {
            ConfigError::NotFinite { field } | ConfigError::OutOfRange { field, .. } => field,
            ConfigError::Inconsistent { fields, .. } => fields,
            ConfigError::NoConvergence { field } => field,
        };
        let d = PipelineConfig::default;
        let mut c = d();
        c.encoder.counts_per_rev = 0.0;
        assert_eq!(field(c), "encoder.counts_per_rev");
        let mut c = d();
        c.encoder.counter_bits = 1;
        assert_eq!(field(c), "encoder.counter_bits");
        let mut c = d();
        c.motor.voltage_limit = Real::NAN;
        assert_eq!(field(c), "motor.voltage_limit");
        let mut c = d();
        c.motor.torque_per_volt = 0.0;
        assert_eq!(field(c), "motor.torque_per_volt");
        let mut c = d();
        c.sample_period = 0.0;
        assert_eq!(field(c), "sample_period");
        let mut c = d();
        c.filter.gain = 2.0;
        assert_eq!(field(c), "filter.gain");
        let mut c = d();
        c.smc.inertia_uncertainty = 0.95;
        assert_eq!(field(c), "smc.inertia_uncertainty");
        let mut c = d();
        c.traction.eta = -1.0;
        assert_eq!(field(c), "traction.eta");
        let mut c = d();
        c.traction.smoothing = -0.1;
        assert_eq!(field(c), "traction.smoothing");
        let mut c = d();
        c.traction.smoothing = Real::NAN;
        assert_eq!(field(c), "traction.smoothing");
        let mut c = d();
        c.detector.release_slip = 10.0;
        assert_eq!(field(c), "detector.release_slip");
        let mut c = d();
        c.tracker.kp = -1.0;
        assert_eq!(field(c), "tracker.kp");
        let mut c = d();
        c.accel.cutoff = 0.0;
        assert_eq!(field(c), "accel.cutoff");
    }

    #[test]
    fn counter_wrap_is_continuous() {
        let mut c = PipelineConfig::default();
        c.encoder.counter_bits = 16;
        let q = c.rad_per_count();
        let mut p = Pipeline::new(c).unwrap();
        // 65530, 65535, 4 (= 65540 mod 2^16), ...: +5 counts per step, as i32 or u16 readings.
        let mut raw: i64 = 65530;
        let mut first = true;
        for k in 0..6 {
            let out = p.step(input(Position::Counts(raw), 0.0, 0.0, 0.0), 0.01);
            if first {
                // Sign-extended start: 65530 as a 16-bit counter is −6.
                assert!(close(out.theta, -6.0 * q));
                assert!(out.omega_measured.is_nan());
                first = false;
            } else {
                assert!(close(out.omega_measured, 5.0 * q / 0.01), "{k}");
                assert_eq!(out.flags & ENCODER_JUMP, 0);
            }
            raw = (raw + 5) & 0xffff;
        }
        // A 32-bit counter delivered as i64 through the wrap at i32::MAX.
        let mut c = PipelineConfig::default();
        c.encoder.counter_bits = 32;
        let mut p = Pipeline::new(c).unwrap();
        p.step(
            input(Position::Counts(i32::MAX as i64), 0.0, 0.0, 0.0),
            0.01,
        );
        let out = p.step(
            input(Position::Counts(i32::MIN as i64 + 2), 0.0, 0.0, 0.0),
            0.01,
        );
        assert!(close(out.omega_measured, 3.0 * q / 0.01));
    }

    #[test]
    fn encoder_jump_and_gaps() {
        let c = PipelineConfig::default();
        let q = c.rad_per_count();
        let mut p = Pipeline::new(c).unwrap();
        p.step(input(Position::Counts(100), 0.0, 0.0, 0.0), 0.01);
        let out = p.step(input(Position::Counts(1_000_000), 0.0, 0.0, 0.0), 0.01);
        assert_ne!(out.flags & ENCODER_JUMP, 0);
        assert!(close(out.theta, 100.0 * q), "θ stays continuous");
        assert!(out.omega_measured.is_nan());
        // Counting continues from the new reading.
        let out = p.step(input(Position::Counts(1_000_010), 0.0, 0.0, 0.0), 0.01);
        assert!(close(out.theta, 110.0 * q));
        // A missing sample: the next delta is over both intervals.
        let out = p.step(input(Position::None, 0.0, 0.0, 0.0), 0.01);
        assert_ne!(out.flags & MISSING_MEASUREMENT, 0);
        assert!(close(out.theta, 110.0 * q));
        let out = p.step(input(Position::Counts(1_000_030), 0.0, 0.0, 0.0), 0.01);
        assert!(close(out.omega_measured, 20.0 * q / 0.02));
        // Angles: wrapped deltas.
        let mut c = PipelineConfig::default();
        c.encoder.angle_wraps = true;
        let mut p = Pipeline::new(c).unwrap();
        p.step(input(Position::Angle(2.0 * PI - 0.01), 0.0, 0.0, 0.0), 0.01);
        let out = p.step(input(Position::Angle(0.02), 0.0, 0.0, 0.0), 0.01);
        assert!(close(out.omega_measured, 3.0));
        assert!(close(out.theta, 2.0 * PI + 0.02));
    }

    #[test]
    fn bad_dt_holds_everything() {
        let mut p = Pipeline::new(PipelineConfig::default()).unwrap();
        for k in 0..80 {
            p.step(
                input(Position::Counts(k * 3), 0.1, 1.0, 0.01 * k as Real),
                0.01,
            );
        }
        // Everything stays as it was, except that the held output (what
        // `last_output` and the step return) now carries the BAD_DT flag.
        let mut expected = p;
        expected.last.flags = BAD_DT;
        let expected = format!("{expected:?}");
        let last = *p.last_output();
        for dt in [0.0, -0.01, Real::NAN, Real::INFINITY, 5.0] {
            let out = *p.step(input(Position::Counts(9999), 5.0, 3.0, 3.0), dt);
            assert_eq!(out.flags, BAD_DT);
            assert_eq!(out.voltage, last.voltage);
            assert_eq!(format!("{out:?}"), format!("{:?}", p.last_output()));
        }
        assert_eq!(expected, format!("{p:?}"));
    }

    #[test]
    fn every_unusable_input_is_flagged() {
        let mut c = PipelineConfig::default();
        c.voltage_source = VoltageSource::Measured;
        c.accel.bias_window = 0.0;
        let mut p = Pipeline::new(c).unwrap();
        p.step(input(Position::Counts(0), 0.0, 0.0, 0.0), 0.01);
        let out = p.step(
            PipelineInput {
                position: Position::Angle(Real::NAN),
                accel: Real::INFINITY,
                pitch: Real::NAN,
                applied_voltage: Real::NAN,
                theta_ref: Real::NAN,
                omega_ref: 0.0,
                accel_ref: 0.0,
            },
            0.01,
        );
        for f in [
            MISSING_MEASUREMENT,
            MISSING_ACCEL,
            MISSING_INPUT,
            MISSING_REFERENCE,
        ] {
            assert_ne!(out.flags & f, 0, "flag {f} in {:#x}", out.flags);
        }
        assert!(out.voltage.is_finite());
        // A good step clears them (the first step after a gap has a speed again).
        let out = p.step(
            PipelineInput {
                position: Position::Counts(1),
                accel: 0.0,
                pitch: 0.0,
                applied_voltage: 1.0,
                theta_ref: 0.0,
                omega_ref: 0.0,
                accel_ref: 0.0,
            },
            0.01,
        );
        assert_eq!(
            out.flags & (MISSING_MEASUREMENT | MISSING_ACCEL | MISSING_INPUT | MISSING_REFERENCE),
            0
        );
    }

    #[test]
    fn accel_beyond_the_limit_or_not_finite_is_missing() {
        let mut c = PipelineConfig::default();
        c.accel.bias_window = 0.0;
        let lim = c.accel_limit;
        for (a, missing) in [
            (0.0, false),
            (0.99 * lim, false),
            (-lim, false),
            (1.01 * lim, true),
            (-2.0 * lim, true),
            (Real::MAX, true),
            (Real::INFINITY, true),
            (Real::NEG_INFINITY, true),
            (Real::NAN, true),
        ] {
            let mut p = Pipeline::new(c).unwrap();
            p.step(input(Position::Counts(0), 0.0, 0.0, 0.0), 0.01);
            let out = *p.step(input(Position::Counts(1), a, 0.0, 0.0), 0.01);
            assert_eq!(out.flags & MISSING_ACCEL != 0, missing, "a = {a}");
            // A missing sample leaves v̇̂ where it was (0 here).
            if missing {
                assert_eq!(out.acceleration, 0.0, "a = {a}");
            } else {
                assert!(out.acceleration.is_finite());
            }
        }
    }

    #[test]
    fn grips_tracks_and_detects_a_loss() {
        for kind in [TrackerKind::SlidingMode, TrackerKind::OutputFeedback] {
            for variant in [FilterVariant::Augmented, FilterVariant::Modified] {
                let mut c = PipelineConfig::default();
                c.tracker.kind = kind;
                c.filter.variant = variant;
                // No loss: α̂ small, the wheel follows the ramp, the detector stays in grip.
                let (worst, _, seen, out) = closed_loop(c, 1e9);
                assert!(worst < 1.0, "{kind:?} {variant:?}: α̂ {worst}");
                assert!(!seen[1] && !seen[2], "{kind:?} {variant:?}: {seen:?}");
                assert!((out.omega - 5.0).abs() < 1.0, "{kind:?}: ω̂ = {}", out.omega);
                // Grip lost at 2 s: the detector leaves grip and the traction
                // controller cuts torque (ν opposes the slip).
                let (_, (alpha, nu), seen, _) = closed_loop(c, 2.0);
                assert!(seen[1] || seen[2], "{kind:?} {variant:?}: {seen:?}");
                assert!(alpha > 1.0, "{kind:?} {variant:?}: α̂ {alpha}");
                assert!(nu < -0.1, "{kind:?} {variant:?}: ν = {nu}");
            }
        }
    }

    /// Fuzz finding (fuzz/regressions/traction-w-inf-times-zero): a tiny slip
    /// inertia and decay rate made w = (α/Ĵ_s)(1 − g) = inf·0 = NaN in the traction
    /// controller, so ν was NaN (the voltage was already safe: the actuator maps NaN
    /// to 0 V). Fixed by evaluating α(1 − g)/Ĵ_s.
    #[test]
    fn tiny_slip_inertia_and_decay_keep_nu_finite() {
        // α/Ĵ_s overflows, a·|α| rounds g to 1 (f64 and f32 extremes).
        let (tiny, tinier): (Real, Real) = if cfg!(feature = "f32") {
            (1e-37, 1e-37)
        } else {
            (2e-307, 1e-246)
        };
        let mut c = PipelineConfig::default();
        c.traction.slip_inertia = tiny;
        c.traction.decay_rate = tinier;
        c.traction.epsilon = tiny;
        c.traction.eta = 1e-3;
        let mut p = Pipeline::new(c).unwrap();
        p.step(input(Position::Counts(0), 0.0, 5.0, 0.15), 0.01);
        let out = p.step(input(Position::Counts(-400), 0.0, 5.0, 0.15), 0.01);
        assert!(out.alpha < -40.0, "α = {}", out.alpha);
        assert!(
            out.traction_torque.is_finite(),
            "ν = {}",
            out.traction_torque
        );
        assert!(out.voltage.is_finite());
    }

    fn sample() -> impl Strategy<Value = Real> {
        prop_oneof![
            4 => (-50.0f64..50.0).prop_map(|x| x as Real),
            1 => prop_oneof![
                Just(Real::NAN), Just(Real::INFINITY), Just(-Real::INFINITY),
                Just(Real::MAX), Just(-Real::MAX), Just(0.0), Just(1e30 as Real)
            ],
        ]
    }

    fn position() -> impl Strategy<Value = Position> {
        prop_oneof![
            4 => (-100_000i64..100_000).prop_map(Position::Counts),
            1 => any::<i64>().prop_map(Position::Counts),
            1 => sample().prop_map(Position::Angle),
            1 => Just(Position::None),
        ]
    }

    fn step_input() -> impl Strategy<Value = (PipelineInput, Real)> {
        (
            position(),
            sample(),
            sample(),
            sample(),
            sample(),
            sample(),
            sample(),
            prop_oneof![
                6 => Just(0.01 as Real),
                2 => (1e-4f64..0.5).prop_map(|x| x as Real),
                1 => sample(),
            ],
        )
            .prop_map(|(position, accel, pitch, u, th, om, ac, dt)| {
                (
                    PipelineInput {
                        position,
                        accel,
                        pitch,
                        applied_voltage: u,
                        theta_ref: th,
                        omega_ref: om,
                        accel_ref: ac,
                    },
                    dt,
                )
            })
    }

    fn config() -> impl Strategy<Value = PipelineConfig> {
        (
            any::<bool>(),
            any::<bool>(),
            any::<bool>(),
            any::<bool>(),
            prop_oneof![Just(16u32), Just(32u32), Just(64u32)],
            0.5f64..24.0,
            1e-4f64..1e-1,
            0.0f64..0.5,
            0.0f64..2.0,
        )
            .prop_map(|(smc, aug, on, measured, bits, limit, j, b, eta)| {
                let mut c = PipelineConfig::default();
                c.tracker.kind = if smc {
                    TrackerKind::SlidingMode
                } else {
                    TrackerKind::OutputFeedback
                };
                c.filter.variant = if aug {
                    FilterVariant::Augmented
                } else {
                    FilterVariant::Modified
                };
                c.traction.enabled = on;
                c.voltage_source = if measured {
                    VoltageSource::Measured
                } else {
                    VoltageSource::OwnCommand
                };
                c.encoder.counter_bits = bits;
                c.motor.voltage_limit = limit as Real;
                c.motor.inertia = j as Real;
                c.motor.damping = b as Real;
                c.traction.eta = eta as Real;
                c
            })
    }

    proptest! {
        /// Any valid configuration and any input stream: the voltage is finite and
        /// within the limit, every estimate finite, nothing panics.
        #[test]
        fn voltage_always_finite_and_within_limit(
            cfg in config(),
            steps in proptest::collection::vec(step_input(), 1..120),
        ) {
            let Ok(mut p) = Pipeline::new(cfg) else { return Ok(()); };
            for (x, dt) in steps {
                let out = p.step(x, dt);
                prop_assert!(out.voltage.is_finite());
                prop_assert!(fabs(out.voltage) <= cfg.motor.voltage_limit);
                prop_assert!(out.torque.is_finite() && out.tracker_torque.is_finite());
                prop_assert!(out.omega.is_finite() && out.alpha.is_finite());
            }
        }
    }
}
