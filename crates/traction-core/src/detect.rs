//! Online detector of the traction-loss neighbourhood N = [t1, t2]
//! (thesis Sec. 3.7.2, DESIGN.md 3.5):
//!
//! * **grip** (before t1): α̂ small, α̇̂ ≈ 0 on average;
//! * **losing traction** (in N): α̂ rises steeply, α̇̂ large and positive;
//! * **pure slip** (after t2): α̂ ≈ ω̂ (v̂/r ≈ 0) and α̇̂ ≈ 0;
//! * **recovering**: α̂ falling back after a loss.
//!
//! Every entry into *losing traction* from grip or recovering is a new loss (an
//! event); *stuck* is pure slip that lasts ([`DetectorParams::stuck_time`]).
//!
//! # Thresholds that fit the robot
//! With [`ThresholdMode::Derived`] (the default) each threshold is derived at every
//! step from the wheel speed |ω̂| and from what the detector measured on this robot
//! while it gripped; the threshold fields of [`DetectorParams`] are then floors (the
//! absolute values of the first release, so that a quiet, slow robot behaves as
//! before). With [`ThresholdMode::Absolute`] the fields are the thresholds, exactly
//! as in the first release. `docs/detector.md` derives each one; in short, with
//! k = `noise_factor`, m the grip slip level, σ̂_α and σ̂_ȧ the grip noise of α̂ and
//! of the averaged α̇̂, α_peak the largest α̂ since the loss began:
//!
//! ```text
//! onset       max(onset_slip, κ_g·|ω̂|, m + k·σ̂_α)        with  ȧ > max(onset_slip_rate, k·σ̂_ȧ)
//! loss        max(loss_slip, κ_l·|ω̂|)                     (whatever the rate)
//! pure slip   |v̂/r| < max(pure_slip_ground_speed, κ_p·|ω̂|, k·σ̂_α),  |ȧ| < max(pure_slip_rate, 2k·σ̂_ȧ)
//! release     max(release_slip, min(loss/2, m⁺ + max(k·σ̂_α, ρ·(α_peak − m⁺))))     m⁺ = max(m, 0)
//!             and ȧ ≤ the onset rate (the slip no longer rises steeply)
//! ```
//!
//! κ_g, κ_l, κ_p, ρ are `grip_slip_ratio`, `loss_slip_ratio`, `pure_slip_ratio`,
//! `release_fraction`; ȧ is α̇̂ averaged over `rate_time_constant`.
//!
//! # Grip statistics
//! While the state is grip (not calibrating, and the averaged rate within k·σ̂_ȧ: a
//! sample that looks like the start of a loss does not teach the detector what grip
//! looks like), exponentially weighted with the time constant
//! [`DetectorParams::grip_time_constant`]:
//! * m, the mean of α̂ (the grip slip level: κ·ω plus the estimator's offset);
//! * σ̂_α², the mean square of α̂ about its own low-pass
//!   ([`DetectorParams::noise_time_constant`]): the fast noise, which a ramp or a
//!   level step of α̂ barely enters;
//! * σ̂_ȧ², the mean square of the averaged α̇̂.
//!
//! They are frozen outside grip (the release compares with the level *before* the
//! loss) and start at m = 0, σ̂_α = `onset_slip`/k, σ̂_ȧ = `onset_slip_rate`/k: the
//! derived thresholds start at their floors. A gate at k·σ̂ passes enough of the
//! noise for σ̂ to grow toward the true noise from any start (a gated exponentially
//! weighted variance converges upward for k > √3; k ≥ 2 is enforced).
//!
//! # Calibration
//! While the estimate is [`CALIBRATING`] (the accelerometer's bias window: v̂ is not
//! known yet, the robot is assumed at rest) the detector judges nothing: it steps as
//! on a wheel at rest in grip (α̂ = α̇̂ = v̂/r = ω̂ = 0) and does not learn from it.
//!
//! # Bad input
//! NaN/inf α̂, α̇̂, v̂/r or ω̂: the state, its timers and its statistics are held,
//! the sample is flagged [`MISSING_SLIP`].
//!
//! [`CALIBRATING`]: crate::flags::CALIBRATING
use crate::error::{check_range, ConfigError};
use crate::estimate::slip::SlipEstimate;
use crate::flags::{CALIBRATING, MISSING_SLIP, STUCK};
use crate::math::{exp, fabs, sqrt, to_f64};
use crate::{Dt, Real};

/// Detector state (stable integer codes for logs and the C ABI).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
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

/// How the detector's threshold fields are used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum ThresholdMode {
    /// Each threshold is derived from the wheel speed and the grip statistics (module
    /// docs); the threshold fields are its floor (default).
    #[default]
    Derived = 0,
    /// The threshold fields are the thresholds (the first release's detector).
    Absolute = 1,
}

/// Detector parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct DetectorParams {
    /// How the threshold fields below (`onset_slip`, `onset_slip_rate`, `loss_slip`,
    /// `pure_slip_ground_speed`, `pure_slip_rate`, `release_slip`) are used:
    /// derived thresholds with these as floors, or these as the thresholds. Default
    /// [`ThresholdMode::Derived`].
    pub thresholds: ThresholdMode,
    /// α̂ above which, with α̇̂ above `onset_slip_rate`, the neighbourhood starts
    /// [rad/s], (0, 1e3]; derived: its floor. Default 0.5.
    pub onset_slip: Real,
    /// α̇̂ above which the slip is "rising steeply" [rad/s²], (0, 1e4]; derived: its
    /// floor. Default 1.5.
    pub onset_slip_rate: Real,
    /// α̂ above which traction is lost whatever α̇̂ (a slow rise) [rad/s],
    /// [onset_slip, 1e3]; derived: its floor. Default 2.0.
    pub loss_slip: Real,
    /// The onset condition must hold this long before the state changes \[s\],
    /// [0, 10]. Default 0.03.
    pub onset_hold: Real,
    /// |v̂/r| below which, with a large α̂, the wheel is in pure slip [rad/s],
    /// (0, 1e3]; derived: its floor. Default 0.5.
    pub pure_slip_ground_speed: Real,
    /// |α̇̂| below which the slip is steady (pure slip) [rad/s²], (0, 1e4]; derived:
    /// its floor. Default 3.0.
    pub pure_slip_rate: Real,
    /// The pure-slip condition must hold this long \[s\], [0, 10]. Default 0.1.
    pub pure_slip_hold: Real,
    /// α̂ below which the wheel counts as gripping again [rad/s], (0, onset_slip];
    /// derived: its floor. Default 0.3.
    pub release_slip: Real,
    /// α̂ must stay below the release level this long to return to grip \[s\],
    /// [0, 10]. Default 0.2.
    pub release_hold: Real,
    /// Time constant of the low-pass on α̇̂ before it is compared with the rate
    /// thresholds \[s\], [0, 10]; 0 = none. The thesis judges the *time average* of
    /// α̇ (Sec. 3.7.2): a raw α̇̂ carries the accelerometer's vibration. Default 0.05.
    pub rate_time_constant: Real,
    /// Time constant of the grip statistics (level m, noise σ̂_α, σ̂_ȧ) \[s\],
    /// [1e-3, 1e3]: about the time the detector needs on a new robot or terrain
    /// before its thresholds are its own. Default 1.0.
    pub grip_time_constant: Real,
    /// Time constant of the low-pass of α̂ whose residual is the α̂ noise σ̂_α \[s\],
    /// [1e-3, 10]: the time average of α̇̂ (`rate_time_constant`) is the scale on
    /// which the detector judges, faster changes of α̂ are noise. Default 0.05.
    pub noise_time_constant: Real,
    /// k, the number of standard deviations of the grip noise a derived threshold
    /// keeps above the grip level [-], [2, 10] (the gate of the statistics too).
    /// Default 3.0.
    pub noise_factor: Real,
    /// κ_g, the slip ratio below which every terrain grips [-], [0, 1]: the onset
    /// level is at least κ_g·|ω̂| (α = κω in grip). Default 0.1.
    pub grip_slip_ratio: Real,
    /// κ_l, the slip ratio beyond which no terrain grips [-], [grip_slip_ratio, 1]:
    /// α̂ > κ_l·|ω̂| is traction loss whatever α̇̂. Default 0.5.
    pub loss_slip_ratio: Real,
    /// κ_p, pure slip: |v̂/r| below this fraction of |ω̂| [-], [0, 1]. Default 0.1.
    pub pure_slip_ratio: Real,
    /// ρ, the release level is at least this fraction of the loss's excursion
    /// (α_peak − m) above the grip level m [-], [0, 1]: the estimator over-reads α
    /// while v̂ catches up after a loss. Default 0.25.
    pub release_fraction: Real,
    /// Pure slip with |v̂/r| below the pure-slip ground speed held this long (from
    /// t2) raises `stuck` \[s\], [0, 3600]. Default 2.0 (ArduPilot Rover's crash
    /// check: blocked for 2 s).
    pub stuck_time: Real,
}

impl Default for DetectorParams {
    fn default() -> Self {
        Self {
            thresholds: ThresholdMode::Derived,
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
            grip_time_constant: 1.0,
            noise_time_constant: 0.05,
            noise_factor: 3.0,
            grip_slip_ratio: 0.1,
            loss_slip_ratio: 0.5,
            pure_slip_ratio: 0.1,
            release_fraction: 0.25,
            stuck_time: 2.0,
        }
    }
}

impl DetectorParams {
    /// Check every field and their ordering.
    ///
    /// # Bad input
    /// Errors name the field as `detector.<name>`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_range("detector.onset_slip", self.onset_slip, 1e-9, 1e3)?;
        check_range("detector.onset_slip_rate", self.onset_slip_rate, 1e-9, 1e4)?;
        check_range(
            "detector.loss_slip",
            self.loss_slip,
            to_f64(self.onset_slip),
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
            to_f64(self.onset_slip),
        )?;
        check_range("detector.release_hold", self.release_hold, 0.0, 10.0)?;
        check_range(
            "detector.rate_time_constant",
            self.rate_time_constant,
            0.0,
            10.0,
        )?;
        check_range(
            "detector.grip_time_constant",
            self.grip_time_constant,
            1e-3,
            1e3,
        )?;
        check_range(
            "detector.noise_time_constant",
            self.noise_time_constant,
            1e-3,
            10.0,
        )?;
        check_range("detector.noise_factor", self.noise_factor, 2.0, 10.0)?;
        check_range("detector.grip_slip_ratio", self.grip_slip_ratio, 0.0, 1.0)?;
        check_range(
            "detector.loss_slip_ratio",
            self.loss_slip_ratio,
            to_f64(self.grip_slip_ratio),
            1.0,
        )?;
        check_range("detector.pure_slip_ratio", self.pure_slip_ratio, 0.0, 1.0)?;
        check_range("detector.release_fraction", self.release_fraction, 0.0, 1.0)?;
        check_range("detector.stuck_time", self.stuck_time, 0.0, 3600.0)?;
        Ok(())
    }
}

/// The thresholds in force at a step (derived, or the absolute fields).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Thresholds {
    /// α̂ onset level [rad/s].
    pub onset_slip: Real,
    /// Averaged α̇̂ of a steep rise [rad/s²].
    pub onset_slip_rate: Real,
    /// α̂ that is a loss whatever the rate [rad/s].
    pub loss_slip: Real,
    /// |v̂/r| of pure slip [rad/s].
    pub pure_slip_ground_speed: Real,
    /// |averaged α̇̂| of steady (pure) slip [rad/s²].
    pub pure_slip_rate: Real,
    /// α̂ release level [rad/s].
    pub release_slip: Real,
}

/// What the detector measured while the wheel gripped (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GripStatistics {
    /// m, the grip slip level (mean of α̂) [rad/s].
    pub level: Real,
    /// σ̂_α, the α̂ noise [rad/s].
    pub slip_noise: Real,
    /// σ̂_ȧ, the noise of the averaged α̇̂ [rad/s²].
    pub rate_noise: Real,
}

/// What the state machine compares with its thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DetectorInput {
    alpha: Real,
    alpha_dot: Real,
    ground_speed: Real,
    omega: Real,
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
    /// Pure slip with the vehicle not moving for `stuck_time` or longer (also the
    /// [`STUCK`] flag).
    pub stuck: bool,
    /// Time since the wheel last left grip (the first loss of this episode) \[s\]; 0
    /// in grip. At the first `stuck` step: the time from the first loss to stuck.
    pub loss_time: Real,
    /// Diagnostic flags ([`MISSING_SLIP`], [`STUCK`]).
    pub flags: u32,
}

/// The traction-loss state machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TractionDetector {
    cfg: DetectorParams,
    state: TractionState,
    time_in_state: Real,
    cond_time: Real,
    /// The averaged α̇̂.
    rate: Real,
    /// The low-pass of α̂ (the noise residual's reference).
    alpha_mean: Real,
    /// Grip statistics: m, σ̂_α², σ̂_ȧ².
    level: Real,
    slip_var: Real,
    rate_var: Real,
    /// Largest α̂ since the current loss began.
    peak: Real,
    loss_time: Real,
    /// Time in pure slip with |v̂/r| below the pure-slip ground speed.
    still_time: Real,
    stuck: bool,
    thresholds: Thresholds,
    /// The step length [s] the three low-pass gains below were computed for (0: none).
    gains_dt: Real,
    /// 1 − e^{−dt/τ} of the rate, noise and grip low-passes at `gains_dt`.
    gains: [Real; 3],
}

impl TractionDetector {
    /// A detector in [`TractionState::Grip`].
    ///
    /// # Bad input
    /// See [`DetectorParams::validate`].
    pub fn new(p: &DetectorParams) -> Result<Self, ConfigError> {
        p.validate()?;
        let k = p.noise_factor;
        let mut d = Self {
            cfg: *p,
            state: TractionState::Grip,
            time_in_state: 0.0,
            cond_time: 0.0,
            rate: 0.0,
            alpha_mean: 0.0,
            // The prior: the derived thresholds start at their floors.
            level: 0.0,
            slip_var: (p.onset_slip / k) * (p.onset_slip / k),
            rate_var: (p.onset_slip_rate / k) * (p.onset_slip_rate / k),
            peak: 0.0,
            loss_time: 0.0,
            still_time: 0.0,
            stuck: false,
            thresholds: Thresholds::default(),
            gains_dt: 0.0,
            gains: [0.0; 3],
        };
        d.thresholds = d.thresholds_at(0.0);
        Ok(d)
    }

    /// The parameters.
    pub fn params(&self) -> &DetectorParams {
        &self.cfg
    }

    /// Current state.
    pub fn state(&self) -> TractionState {
        self.state
    }

    /// The thresholds the last step compared with.
    pub fn thresholds(&self) -> &Thresholds {
        &self.thresholds
    }

    /// What the detector has measured in grip so far.
    pub fn grip_statistics(&self) -> GripStatistics {
        GripStatistics {
            level: self.level,
            slip_noise: sqrt(self.slip_var),
            rate_noise: sqrt(self.rate_var),
        }
    }

    /// The thresholds at wheel speed |ω̂| = `speed` (module docs).
    fn thresholds_at(&self, speed: Real) -> Thresholds {
        let c = &self.cfg;
        if c.thresholds == ThresholdMode::Absolute {
            return Thresholds {
                onset_slip: c.onset_slip,
                onset_slip_rate: c.onset_slip_rate,
                loss_slip: c.loss_slip,
                pure_slip_ground_speed: c.pure_slip_ground_speed,
                pure_slip_rate: c.pure_slip_rate,
                release_slip: c.release_slip,
            };
        }
        let k = c.noise_factor;
        let noise = k * sqrt(self.slip_var);
        let rate_noise = k * sqrt(self.rate_var);
        let loss = c.loss_slip.max(c.loss_slip_ratio * speed);
        // The release compares with the grip level before the loss (frozen outside
        // grip), and with the loss's own excursion: the estimator over-reads α while v̂
        // catches up after a loss. Capped at half the loss level (hysteresis against
        // the slow-loss test) — in pure slip α̂ ≈ |ω̂| stays above it.
        let level = self.level.max(0.0);
        let excursion = c.release_fraction * (self.peak - level);
        let release = c
            .release_slip
            .max((0.5 * loss).min(level + noise.max(excursion)));
        Thresholds {
            onset_slip: c
                .onset_slip
                .max(c.grip_slip_ratio * speed)
                .max(self.level + noise),
            onset_slip_rate: c.onset_slip_rate.max(rate_noise),
            loss_slip: loss,
            pure_slip_ground_speed: c
                .pure_slip_ground_speed
                .max(c.pure_slip_ratio * speed)
                .max(noise),
            pure_slip_rate: c.pure_slip_rate.max(2.0 * rate_noise),
            release_slip: release,
        }
    }

    fn onset(&self, x: &DetectorInput) -> bool {
        let t = &self.thresholds;
        (x.alpha > t.onset_slip && x.alpha_dot > t.onset_slip_rate) || x.alpha > t.loss_slip
    }

    /// Judge one wheel's slip estimate, `dt` after the previous step.
    #[inline]
    pub fn step(&mut self, slip: &SlipEstimate, dt: Dt) -> DetectorOutput {
        let calibrating = slip.flags & CALIBRATING != 0;
        let x = if calibrating {
            DetectorInput {
                alpha: 0.0,
                alpha_dot: 0.0,
                ground_speed: 0.0,
                omega: 0.0,
            }
        } else {
            DetectorInput {
                alpha: slip.alpha,
                alpha_dot: slip.alpha_dot,
                ground_speed: slip.ground_speed,
                omega: slip.omega,
            }
        };
        let dt = dt.get();
        if !(x.alpha.is_finite()
            && x.alpha_dot.is_finite()
            && x.ground_speed.is_finite()
            && x.omega.is_finite())
        {
            return self.output(false, MISSING_SLIP);
        }
        let c = self.cfg;
        // The gains depend on dt alone: computed again only when it changes (a
        // fixed-rate loop computes them once; `make bench`: the three exps were 6 % of
        // a lean batch run, whose ≥ 5× NumPy ratio issue 12 requires).
        if dt != self.gains_dt {
            let lp = |tau: Real| 1.0 - exp(-dt / tau);
            let k_rate = if c.rate_time_constant > 0.0 {
                lp(c.rate_time_constant)
            } else {
                1.0
            };
            self.gains = [k_rate, lp(c.noise_time_constant), lp(c.grip_time_constant)];
            self.gains_dt = dt;
        }
        let [k_rate, k_noise, k_grip] = self.gains;
        self.time_in_state += dt;
        if self.state != TractionState::Grip {
            self.loss_time += dt;
            self.peak = self.peak.max(x.alpha);
        }
        self.rate = if c.rate_time_constant > 0.0 {
            self.rate + k_rate * (x.alpha_dot - self.rate)
        } else {
            x.alpha_dot
        };
        let residual = x.alpha - self.alpha_mean;
        self.alpha_mean += k_noise * residual;
        let x = DetectorInput {
            alpha_dot: self.rate,
            ..x
        };
        self.thresholds = self.thresholds_at(fabs(x.omega));
        let t = self.thresholds;
        // Derived: a loss ends only once the slip has stopped rising steeply, so that
        // a dip of α̂ while the averaged α̇̂ still says "rising" (a speed sample that
        // snaps ω̂ back, on a slow odometry) is not a recovery and a new loss.
        let falling = c.thresholds == ThresholdMode::Absolute || x.alpha_dot <= t.onset_slip_rate;
        let released = x.alpha < t.release_slip && falling;
        let (cond, hold, next) = match self.state {
            TractionState::Grip => (self.onset(&x), c.onset_hold, TractionState::LosingTraction),
            TractionState::LosingTraction => {
                if released {
                    (true, 0.0, TractionState::Recovering)
                } else {
                    let pure = fabs(x.ground_speed) < t.pure_slip_ground_speed
                        && fabs(x.alpha_dot) < t.pure_slip_rate
                        && x.alpha > t.onset_slip;
                    (pure, c.pure_slip_hold, TractionState::PureSlip)
                }
            }
            TractionState::PureSlip => {
                if released {
                    (true, 0.0, TractionState::Recovering)
                } else {
                    // The vehicle moves again while the wheel still slips: back in N.
                    let moving = fabs(x.ground_speed) > 2.0 * t.pure_slip_ground_speed
                        && x.alpha_dot > t.onset_slip_rate;
                    (moving, c.onset_hold, TractionState::LosingTraction)
                }
            }
            TractionState::Recovering => {
                if self.onset(&x) {
                    (true, c.onset_hold, TractionState::LosingTraction)
                } else {
                    (
                        x.alpha < t.release_slip,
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
        let changed = cond && self.cond_time >= hold - 1e-9;
        if changed {
            let from = self.state;
            if next == TractionState::LosingTraction && from != TractionState::PureSlip {
                // A new loss: its own excursion.
                self.peak = x.alpha;
            }
            if from == TractionState::Grip || next == TractionState::Grip {
                self.loss_time = 0.0;
            }
            self.state = next;
            self.time_in_state = 0.0;
            self.cond_time = 0.0;
        }
        // Stuck: pure slip with the vehicle not moving, counted from t2.
        let still = self.state == TractionState::PureSlip
            && fabs(x.ground_speed) < t.pure_slip_ground_speed;
        if !still {
            self.still_time = 0.0;
        } else if !changed {
            self.still_time += dt;
        }
        self.stuck = still && self.still_time >= c.stuck_time - 1e-9;
        // Grip statistics: in grip, from what the estimator says (not the
        // calibration's zeros), gated on a steady rate.
        if self.state == TractionState::Grip
            && !changed
            && !calibrating
            && fabs(self.rate) <= c.noise_factor * sqrt(self.rate_var)
        {
            self.level += k_grip * (x.alpha - self.level);
            self.slip_var += k_grip * (residual * residual - self.slip_var);
            self.rate_var += k_grip * (self.rate * self.rate - self.rate_var);
        }
        self.output(changed, 0)
    }

    fn output(&self, changed: bool, flags: u32) -> DetectorOutput {
        let stuck = self.stuck;
        DetectorOutput {
            state: self.state,
            changed,
            time_in_state: self.time_in_state,
            alpha_dot_mean: self.rate,
            stuck,
            loss_time: self.loss_time,
            flags: flags | if stuck { STUCK } else { 0 },
        }
    }
}

#[cfg(test)]
mod tests;
