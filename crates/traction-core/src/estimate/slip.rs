//! Slip-velocity estimate α̂ = ω̂ − v̂/r and α̇̂ = ω̇̂ − v̇̂/r (eq. 14), from a speed
//! filter and the accelerometer path. α̇̂ uses the filter's model derivative ω̇̂
//! and the *measured* acceleration — no numeric derivative of v̂.
use super::accel::{AccelConditioner, AccelConfig, AccelOutput, AccelSample};
use super::kalman::{SpeedEstimate, SpeedFilter, SpeedMeasurement};
use crate::error::{check_range, ConfigError};
use crate::flags::{dt_ok, BAD_DT};
use crate::Real;

/// One estimate of the slip state of a wheel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SlipEstimate {
    /// ω̂ [rad/s].
    pub omega: Real,
    /// v̂/r, the relative ground velocity [rad/s].
    pub ground_speed: Real,
    /// α̂ = ω̂ − v̂/r [rad/s] (eq. 14).
    pub alpha: Real,
    /// α̇̂ = ω̇̂ − v̇̂/r [rad/s²] (eq. 14).
    pub alpha_dot: Real,
    /// d̂ [rad/s²] from the filter.
    pub disturbance: Real,
    /// Union of the filter's and the accelerometer's flags.
    pub flags: u32,
}

/// Combine a filtered wheel speed and a conditioned acceleration (one wheel, shared
/// accelerometer) into α̂, α̇̂.
#[inline]
pub fn combine(w: &SpeedEstimate, a: &AccelOutput, wheel_radius: Real) -> SlipEstimate {
    let ground = a.velocity / wheel_radius;
    SlipEstimate {
        omega: w.omega,
        ground_speed: ground,
        alpha: w.omega - ground,
        alpha_dot: w.omega_dot - a.accel / wheel_radius,
        disturbance: w.disturbance,
        flags: w.flags | a.flags,
    }
}

/// A single wheel with its own accelerometer path (for a multi-wheel robot share
/// one [`AccelConditioner`] and call [`combine`] per wheel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlipEstimator {
    filter: SpeedFilter,
    accel: AccelConditioner,
    radius: Real,
}

impl SlipEstimator {
    /// New estimator.
    ///
    /// # Bad input
    /// `wheel_radius` outside (0, 10] m: error naming `wheel_radius`.
    pub fn new(
        filter: SpeedFilter,
        accel: AccelConfig,
        wheel_radius: Real,
    ) -> Result<Self, ConfigError> {
        check_range("wheel_radius", wheel_radius, 1e-4, 10.0)?;
        Ok(Self {
            filter,
            accel: AccelConditioner::new(accel),
            radius: wheel_radius,
        })
    }

    /// One step.
    pub fn step(&mut self, m: SpeedMeasurement, a: AccelSample, dt: Real) -> SlipEstimate {
        if !dt_ok(dt) {
            let w = self.filter.step(m, dt);
            let acc = self.accel.step(a, dt);
            let mut out = combine(&w, &acc, self.radius);
            out.flags |= BAD_DT;
            return out;
        }
        let w = self.filter.step(m, dt);
        let acc = self.accel.step(a, dt);
        combine(&w, &acc, self.radius)
    }
}
