//! Accelerometer conditioning (thesis Sec. 3.6.1, 3.6.4): bias from a stationary
//! window at the start of the run, a first-order low-pass (50 rad/s in the
//! thesis), integration to the vehicle speed v and v/r.
//!
//! The sensed specific force along the forward axis of a robot pitched nose-up by
//! θ is f = v̇ + g·sin θ (+ bias). With a single-axis sensor θ is unknown and a
//! change of pitch after calibration (sand: the robot digs in, Sec. 3.7.2) biases
//! v̇ and makes v drift — the thesis's observed failure. If a pitch estimate is
//! available (3-axis IMU, the thesis's future work) pass it and g·sin θ is removed.
//!
//! # Bad input
//! NaN/inf acceleration: v is held (not integrated), [`MISSING_ACCEL`]. NaN pitch:
//! treated as unknown (no gravity removal). `dt <= 0`: state held, [`BAD_DT`].
use crate::error::{check_range, ConfigError};
use crate::flags::{dt_ok, BAD_DT, CALIBRATING, MISSING_ACCEL};
use crate::math::{lowpass_coeff, sin};
use crate::{Real, STANDARD_GRAVITY};

/// Configuration of [`AccelConditioner`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelConfig {
    /// Length of the stationary window at the start whose mean is the bias [s],
    /// [0, 60]. Default 0.5 (the thesis: the robot stands still 1 s, the first
    /// 0.5 s give the bias). 0 = no calibration (use `initial_bias`).
    pub bias_window: Real,
    /// Low-pass cutoff [rad/s], (0, 1e5]. Default 50.
    pub cutoff: Real,
    /// Bias used when `bias_window` = 0, or before the window ends [m/s²], [−100, 100].
    pub initial_bias: Real,
}

impl Default for AccelConfig {
    fn default() -> Self {
        Self {
            bias_window: 0.5,
            cutoff: 50.0,
            initial_bias: 0.0,
        }
    }
}

impl AccelConfig {
    /// Validate.
    ///
    /// # Bad input
    /// Errors name `accel.bias_window`, `accel.cutoff`, `accel.initial_bias`.
    pub fn new(bias_window: Real, cutoff: Real, initial_bias: Real) -> Result<Self, ConfigError> {
        check_range("accel.bias_window", bias_window, 0.0, 60.0)?;
        check_range("accel.cutoff", cutoff, 1e-6, 1e5)?;
        check_range("accel.initial_bias", initial_bias, -100.0, 100.0)?;
        Ok(Self {
            bias_window,
            cutoff,
            initial_bias,
        })
    }
}

/// One accelerometer sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelSample {
    /// Specific force along the forward axis [m/s²] (gravity included, REP-145); NaN = missing.
    pub forward: Real,
    /// Pitch θ, nose up positive [rad]; NaN = unknown (single-axis sensor).
    pub pitch: Real,
}

/// Output of one conditioning step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AccelOutput {
    /// Low-passed, bias-free acceleration v̇̂ [m/s²].
    pub accel: Real,
    /// Integrated speed v̂ [m/s].
    pub velocity: Real,
    /// The bias in use [m/s²].
    pub bias: Real,
    /// Diagnostic flags.
    pub flags: u32,
}

/// Bias removal, low-pass and integration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelConditioner {
    cfg: AccelConfig,
    elapsed: Real,
    sum: Real,
    count: u32,
    bias: Real,
    calibrated: bool,
    filtered: Real,
    velocity: Real,
    last: AccelOutput,
}

impl AccelConditioner {
    /// A conditioner at the start of its calibration window, v̂ = 0.
    pub fn new(cfg: AccelConfig) -> Self {
        Self {
            cfg,
            elapsed: 0.0,
            sum: 0.0,
            count: 0,
            bias: cfg.initial_bias,
            calibrated: cfg.bias_window <= 0.0,
            filtered: 0.0,
            velocity: 0.0,
            last: AccelOutput {
                bias: cfg.initial_bias,
                ..AccelOutput::default()
            },
        }
    }

    /// `true` once the bias window is over.
    pub fn calibrated(&self) -> bool {
        self.calibrated
    }

    /// One step.
    pub fn step(&mut self, s: AccelSample, dt: Real) -> AccelOutput {
        if !dt_ok(dt) {
            let mut out = self.last;
            out.flags = BAD_DT;
            return out;
        }
        let mut flags = 0;
        self.elapsed += dt;
        let gravity = if s.pitch.is_finite() {
            STANDARD_GRAVITY * sin(s.pitch)
        } else {
            0.0
        };
        if !s.forward.is_finite() {
            flags |= MISSING_ACCEL;
            if !self.calibrated {
                flags |= CALIBRATING;
            }
        } else if !self.calibrated {
            // Robot at rest: the mean is the bias (Sec. 3.6.4).
            self.sum += s.forward - gravity;
            self.count += 1;
            flags |= CALIBRATING;
            if self.elapsed >= self.cfg.bias_window - 1e-9 {
                if self.count > 0 {
                    self.bias = self.sum / self.count as Real;
                }
                self.calibrated = true;
            }
        } else {
            let a = s.forward - gravity - self.bias;
            let c = lowpass_coeff(self.cfg.cutoff, dt);
            let prev = self.filtered;
            self.filtered += c * (a - self.filtered);
            // Trapezoidal integration of the filtered acceleration.
            self.velocity += 0.5 * dt * (prev + self.filtered);
        }
        if !(self.velocity.is_finite() && self.filtered.is_finite()) {
            self.velocity = 0.0;
            self.filtered = 0.0;
            flags |= crate::flags::STATE_RESET;
        }
        self.last = AccelOutput {
            accel: self.filtered,
            velocity: self.velocity,
            bias: self.bias,
            flags,
        };
        self.last
    }
}
