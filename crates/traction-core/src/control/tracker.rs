//! Output-feedback speed tracker with feed-forward and integral action
//! (thesis Sec. 3.5, eq. 23–29; the experiments added integral action, Sec. 3.6.1).
//!
//! u = u_r − K·(θ − θ_r) − K_i·∫(θ − θ_r) dt, with the steady-state feed-forward
//! u_r = (B̂ R_m / K_t)·θ̇_r (eq. 24) and an optional inertia term (Ĵ R_m/K_t)·θ̈_r.
//! The feedback acts on the measured *angle* (y = x₁, eq. 26–27), so it needs no
//! differentiated encoder signal.
//!
//! # Bad input
//! NaN/inf angle: the last command is held, the integrator frozen,
//! [`MISSING_MEASUREMENT`]. NaN/inf reference: the last valid reference is held,
//! [`MISSING_REFERENCE`]. `dt <= 0`: state and command held, [`BAD_DT`]. The
//! command is always finite and within ±`voltage_limit` ([`SATURATED`] when clipped).
use crate::error::{check_range, ConfigError};
use crate::flags::{dt_ok, BAD_DT, MISSING_MEASUREMENT, MISSING_REFERENCE, SATURATED};
use crate::math::clamp_sym;
use crate::Real;

/// Configuration of [`SpeedTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// K, proportional gain on the angle error [V/rad], [0, 1e4]. Thesis: 2.
    pub kp: Real,
    /// K_i, integral gain [V/(rad·s)], [0, 1e5]. Default 10.
    pub ki: Real,
    /// Steady-state feed-forward B̂·R_m/K_t [V·s/rad] (eq. 24), [0, 1e3].
    pub feedforward: Real,
    /// Inertia feed-forward Ĵ·R_m/K_t [V·s²/rad], [0, 1e3]. Default 0 (not in eq. 24).
    pub inertia_feedforward: Real,
    /// Actuator limit \[V\], (0, 1e4]. Default 12.
    pub voltage_limit: Real,
}

impl TrackerConfig {
    /// Validate.
    ///
    /// # Bad input
    /// Errors name `tracker.kp`, `tracker.ki`, `tracker.feedforward`,
    /// `tracker.inertia_feedforward`, `tracker.voltage_limit`.
    pub fn validate(self) -> Result<Self, ConfigError> {
        check_range("tracker.kp", self.kp, 0.0, 1e4)?;
        check_range("tracker.ki", self.ki, 0.0, 1e5)?;
        check_range("tracker.feedforward", self.feedforward, 0.0, 1e3)?;
        check_range(
            "tracker.inertia_feedforward",
            self.inertia_feedforward,
            0.0,
            1e3,
        )?;
        check_range("tracker.voltage_limit", self.voltage_limit, 1e-6, 1e4)?;
        Ok(self)
    }
}

/// Tracker input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerInput {
    /// Measured wheel angle θ \[rad\].
    pub theta: Real,
    /// Reference angle θ_r \[rad\].
    pub theta_ref: Real,
    /// Reference speed θ̇_r [rad/s].
    pub omega_ref: Real,
    /// Reference acceleration θ̈_r [rad/s²].
    pub accel_ref: Real,
}

/// Tracker output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackerOutput {
    /// Saturated voltage command u \[V\] (eq. 29).
    pub voltage: Real,
    /// Feed-forward part u_r \[V\] (eq. 24).
    pub feedforward: Real,
    /// Angle error θ − θ_r \[rad\] (x₁, eq. 25).
    pub error: Real,
    /// Integral of the angle error [rad·s].
    pub integral: Real,
    /// Diagnostic flags.
    pub flags: u32,
}

/// The output-feedback tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedTracker {
    cfg: TrackerConfig,
    integral: Real,
    last_ref: [Real; 3],
    last: TrackerOutput,
}

impl SpeedTracker {
    /// A tracker with zero integral.
    pub fn new(cfg: TrackerConfig) -> Self {
        Self {
            cfg,
            integral: 0.0,
            last_ref: [0.0; 3],
            last: TrackerOutput::default(),
        }
    }

    /// One step.
    #[inline]
    pub fn step(&mut self, x: TrackerInput, dt: Real) -> TrackerOutput {
        if !dt_ok(dt) {
            let mut o = self.last;
            o.flags = BAD_DT;
            return o;
        }
        let mut flags = 0;
        let r = [x.theta_ref, x.omega_ref, x.accel_ref];
        if r.iter().all(|v| v.is_finite()) {
            self.last_ref = r;
        } else {
            flags |= MISSING_REFERENCE;
        }
        let [theta_r, omega_r, accel_r] = self.last_ref;
        if !x.theta.is_finite() {
            let mut o = self.last;
            o.flags = flags | MISSING_MEASUREMENT;
            return o;
        }
        let c = self.cfg;
        let e = x.theta - theta_r; // eq. 25
        let ff = c.feedforward * omega_r + c.inertia_feedforward * accel_r; // eq. 24
        let unsat = ff - c.kp * e - c.ki * (self.integral + e * dt); // eq. 29 + integral
                                                                     // Conditional integration: freeze the integrator while saturated and the
                                                                     // error would push further into the limit (anti-windup).
        let winding = (unsat > c.voltage_limit && e < 0.0) || (unsat < -c.voltage_limit && e > 0.0);
        if !winding {
            self.integral += e * dt;
        }
        let u = ff - c.kp * e - c.ki * self.integral;
        let voltage = clamp_sym(u, c.voltage_limit);
        if voltage != u {
            flags |= SATURATED;
        }
        self.last = TrackerOutput {
            voltage,
            feedforward: ff,
            error: e,
            integral: self.integral,
            flags,
        };
        self.last
    }
}
