//! Online detector of the traction-loss neighbourhood N = [t1, t2]
//! (thesis Sec. 3.7.2, DESIGN.md 3.5):
//!
//! * **grip** (before t1): α̂ small, α̇̂ ≈ 0 on average;
//! * **losing traction** (in N): α̂ rises steeply, α̇̂ large and positive;
//! * **pure slip** (after t2): α̂ ≈ ω̂ (v̂/r ≈ 0) and α̇̂ ≈ 0;
//! * **recovering**: α̂ falling back after a loss.
//!
//! The thresholds are configuration in physical units (rad/s, rad/s², s). They
//! scale with the robot's wheel speeds: see `docs/detector.md` for how to choose
//! them for another robot.
//!
//! # Bad input
//! NaN/inf α̂ or α̇̂: the state and its timers are held, the sample is flagged
//! [`MISSING_SLIP`]. `dt <= 0`: held, [`BAD_DT`].
use crate::error::{check_range, ConfigError};
use crate::flags::{dt_ok, BAD_DT, MISSING_SLIP};
use crate::math::{fabs, DtMemo};
use crate::Real;

/// Detector state (stable integer codes for logs and the C ABI).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum TractionState {
    /// Traction available (region D).
    #[default]
    Grip = 0,
    /// Inside the neighbourhood N: slip rising steeply.
    LosingTraction = 1,
    /// Pure slip: the wheel spins, the vehicle does not move (α ≈ ω).
    PureSlip = 2,
    /// Slip falling back after a loss.
    Recovering = 3,
}

/// Detector thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// α̂ above which, with α̇̂ above `onset_slip_rate`, the neighbourhood starts
    /// [rad/s], (0, 1e3]. Default 0.5.
    pub onset_slip: Real,
    /// α̇̂ above which the slip is "rising steeply" [rad/s²], (0, 1e4]. Default 1.5.
    pub onset_slip_rate: Real,
    /// α̂ above which traction is lost whatever α̇̂ (a slow rise) [rad/s],
    /// must be ≥ `onset_slip`. Default 2.0.
    pub loss_slip: Real,
    /// The onset condition must hold this long before the state changes \[s\],
    /// [0, 10]. Default 0.03.
    pub onset_hold: Real,
    /// |v̂/r| below which, with a large α̂, the wheel is in pure slip [rad/s],
    /// (0, 1e3]. Default 0.5.
    pub pure_slip_ground_speed: Real,
    /// |α̇̂| below which the slip is steady (pure slip) [rad/s²], (0, 1e4]. Default 3.0.
    pub pure_slip_rate: Real,
    /// The pure-slip condition must hold this long \[s\], [0, 10]. Default 0.1.
    pub pure_slip_hold: Real,
    /// α̂ below which the wheel counts as gripping again [rad/s], (0, onset_slip].
    /// Default 0.3.
    pub release_slip: Real,
    /// α̂ must stay below `release_slip` this long to return to grip \[s\], [0, 10].
    /// Default 0.2.
    pub release_hold: Real,
    /// Time constant of the low-pass on α̇̂ before it is compared with the rate
    /// thresholds \[s\], [0, 10]; 0 = none. The thesis judges the *time average* of
    /// α̇ (Sec. 3.7.2): a raw α̇̂ carries the accelerometer's vibration. Default 0.05.
    pub rate_time_constant: Real,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            onset_slip: 0.5,
            onset_slip_rate: 1.5,
            loss_slip: 2.0,
            onset_hold: 0.03,
            pure_slip_ground_speed: 0.5,
            pure_slip_rate: 3.0,
            pure_slip_hold: 0.1,
            release_slip: 0.3,
            release_hold: 0.2,
            rate_time_constant: 0.05,
        }
    }
}

impl DetectorConfig {
    /// Validate every field and their ordering.
    ///
    /// # Bad input
    /// Errors name the field as `detector.<name>`.
    pub fn validate(self) -> Result<Self, ConfigError> {
        check_range("detector.onset_slip", self.onset_slip, 1e-9, 1e3)?;
        check_range("detector.onset_slip_rate", self.onset_slip_rate, 1e-9, 1e4)?;
        check_range(
            "detector.loss_slip",
            self.loss_slip,
            crate::math::to_f64(self.onset_slip),
            1e3,
        )?;
        check_range("detector.onset_hold", self.onset_hold, 0.0, 10.0)?;
        check_range(
            "detector.pure_slip_ground_speed",
            self.pure_slip_ground_speed,
            1e-9,
            1e3,
        )?;
        check_range("detector.pure_slip_rate", self.pure_slip_rate, 1e-9, 1e4)?;
        check_range("detector.pure_slip_hold", self.pure_slip_hold, 0.0, 10.0)?;
        check_range(
            "detector.release_slip",
            self.release_slip,
            1e-9,
            crate::math::to_f64(self.onset_slip),
        )?;
        check_range("detector.release_hold", self.release_hold, 0.0, 10.0)?;
        check_range(
            "detector.rate_time_constant",
            self.rate_time_constant,
            0.0,
            10.0,
        )?;
        Ok(self)
    }
}

/// Detector input: the slip estimate of one wheel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorInput {
    /// α̂ [rad/s].
    pub alpha: Real,
    /// α̇̂ [rad/s²].
    pub alpha_dot: Real,
    /// v̂/r [rad/s].
    pub ground_speed: Real,
}

/// Detector output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DetectorOutput {
    /// Current state.
    pub state: TractionState,
    /// `true` on the step the state changed.
    pub changed: bool,
    /// Time spent in the current state \[s\].
    pub time_in_state: Real,
    /// The low-passed α̇̂ the thresholds were compared with [rad/s²].
    pub alpha_dot_mean: Real,
    /// Diagnostic flags.
    pub flags: u32,
}

/// The traction-loss state machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TractionDetector {
    cfg: DetectorConfig,
    state: TractionState,
    time_in_state: Real,
    cond_time: Real,
    rate: Real,
    /// The α̇ low-pass coefficient, by step size.
    rate_coeff: DtMemo<Real>,
}

impl TractionDetector {
    /// A detector in [`TractionState::Grip`].
    pub fn new(cfg: DetectorConfig) -> Self {
        Self {
            cfg,
            state: TractionState::Grip,
            time_in_state: 0.0,
            cond_time: 0.0,
            rate: 0.0,
            rate_coeff: DtMemo::new(0.0),
        }
    }

    /// Current state.
    pub fn state(&self) -> TractionState {
        self.state
    }

    fn onset(&self, x: &DetectorInput) -> bool {
        (x.alpha > self.cfg.onset_slip && x.alpha_dot > self.cfg.onset_slip_rate)
            || x.alpha > self.cfg.loss_slip
    }

    /// One step.
    #[inline]
    pub fn step(&mut self, x: DetectorInput, dt: Real) -> DetectorOutput {
        if !dt_ok(dt) {
            return self.output(false, BAD_DT);
        }
        self.update(x, dt)
    }

    /// [`Self::step`] for a `dt` the caller has checked (finite, > 0).
    #[inline(always)]
    pub(crate) fn update(&mut self, x: DetectorInput, dt: Real) -> DetectorOutput {
        if !(x.alpha.is_finite() && x.alpha_dot.is_finite() && x.ground_speed.is_finite()) {
            return self.output(false, MISSING_SLIP);
        }
        let c = &self.cfg;
        self.time_in_state += dt;
        self.rate = if c.rate_time_constant > 0.0 {
            let tc = c.rate_time_constant;
            let k = self.rate_coeff.get(dt, |t| 1.0 - crate::math::exp(-t / tc));
            self.rate + k * (x.alpha_dot - self.rate)
        } else {
            x.alpha_dot
        };
        let x = DetectorInput {
            alpha_dot: self.rate,
            ..x
        };
        let (cond, hold, next) = match self.state {
            TractionState::Grip => (self.onset(&x), c.onset_hold, TractionState::LosingTraction),
            TractionState::LosingTraction => {
                if x.alpha < c.release_slip {
                    (true, 0.0, TractionState::Recovering)
                } else {
                    let pure = fabs(x.ground_speed) < c.pure_slip_ground_speed
                        && fabs(x.alpha_dot) < c.pure_slip_rate
                        && x.alpha > c.onset_slip;
                    (pure, c.pure_slip_hold, TractionState::PureSlip)
                }
            }
            TractionState::PureSlip => {
                if x.alpha < c.release_slip {
                    (true, 0.0, TractionState::Recovering)
                } else {
                    // The vehicle moves again while the wheel still slips: back in N.
                    let moving = fabs(x.ground_speed) > 2.0 * c.pure_slip_ground_speed
                        && x.alpha_dot > c.onset_slip_rate;
                    (moving, c.onset_hold, TractionState::LosingTraction)
                }
            }
            TractionState::Recovering => {
                if self.onset(&x) {
                    (true, c.onset_hold, TractionState::LosingTraction)
                } else {
                    (
                        x.alpha < c.release_slip,
                        c.release_hold,
                        TractionState::Grip,
                    )
                }
            }
        };
        if cond {
            self.cond_time += dt;
        } else {
            self.cond_time = 0.0;
        }
        if cond && self.cond_time >= hold - 1e-9 {
            self.state = next;
            self.time_in_state = 0.0;
            self.cond_time = 0.0;
            return self.output(true, 0);
        }
        self.output(false, 0)
    }

    fn output(&self, changed: bool, flags: u32) -> DetectorOutput {
        DetectorOutput {
            state: self.state,
            changed,
            time_in_state: self.time_in_state,
            alpha_dot_mean: self.rate,
            flags,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(trace: &[(Real, Real, Real)], dt: Real) -> [TractionState; 2] {
        let mut d = TractionDetector::new(DetectorConfig::default().validate().unwrap());
        let mut seen = [TractionState::Grip; 2];
        for &(a, ad, g) in trace {
            let o = d.step(
                DetectorInput {
                    alpha: a,
                    alpha_dot: ad,
                    ground_speed: g,
                },
                dt,
            );
            if o.state == TractionState::PureSlip {
                seen[1] = o.state;
            }
            seen[0] = o.state;
        }
        seen
    }

    #[test]
    fn nan_holds_and_flags() {
        let mut d = TractionDetector::new(DetectorConfig::default());
        let o = d.step(
            DetectorInput {
                alpha: Real::NAN,
                alpha_dot: 0.0,
                ground_speed: 0.0,
            },
            0.01,
        );
        assert_eq!(o.flags, MISSING_SLIP);
        assert_eq!(o.state, TractionState::Grip);
        let o = d.step(
            DetectorInput {
                alpha: 5.0,
                alpha_dot: 50.0,
                ground_speed: 0.0,
            },
            -1.0,
        );
        assert_eq!(o.flags, BAD_DT);
        assert_eq!(o.state, TractionState::Grip);
    }

    #[test]
    fn steady_small_slip_never_triggers() {
        let trace: [(Real, Real, Real); 500] = [(0.4, 0.0, 3.0); 500];
        assert_eq!(run(&trace, 0.01), [TractionState::Grip; 2]);
    }

    #[test]
    fn bad_ordering_is_refused() {
        let c = DetectorConfig {
            release_slip: 1.0,
            onset_slip: 0.5,
            ..DetectorConfig::default()
        };
        assert!(matches!(
            c.validate(),
            Err(ConfigError::OutOfRange {
                field: "detector.release_slip",
                ..
            })
        ));
    }
}
