//! The chain: one [`Pipeline::step`] calls each block in turn.
use super::config::{
    PipelineConfig, SpeedSource, TrackerKind, TractionKind, VelocitySource, VoltageSource,
};
use super::io::{PipelineInput, PipelineOutput};
use crate::control::output_feedback::OutputFeedbackTracker;
use crate::control::slip_ratio::{self, SlipRatioController};
use crate::control::smc::{self, SlidingModeTracker};
use crate::control::traction::{self, TractionController};
use crate::detect::{TractionDetector, TractionState};
use crate::encoder::Encoder;
use crate::error::{check_range, ConfigError};
use crate::estimate::accel::{AccelConditioner, AccelSample};
use crate::estimate::kalman::{SpeedEstimate, SpeedFilter, SpeedMeasurement};
use crate::estimate::slip::{combine_ground, SlipEstimate};
use crate::flags;
use crate::math::clamp_sym;
use crate::reference::{Reference, ReferenceHold};
use crate::wheel::Wheel;
use crate::{Dt, Real};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Tracker {
    SlidingMode(SlidingModeTracker),
    OutputFeedback(OutputFeedbackTracker),
    None,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Traction {
    SlipVelocity(TractionController),
    SlipRatio(SlipRatioController),
    None,
}

/// The ground velocity at the wheel: the accelerometer path, or an external one with
/// the hold of its last valid value.
#[derive(Debug, Clone, Copy, PartialEq)]
enum GroundSource {
    Accelerometer(AccelConditioner),
    External { velocity: Real },
}

/// What the first phase of a step (encoder, speed filter) gives: what a
/// vehicle-level estimator needs from each wheel before it fuses the ground
/// velocity ([`Pipeline::measure`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelSpeed {
    /// This sample's unwrapped angle \[rad\]; NaN when the position is missing.
    pub theta: Real,
    /// The last valid unwrapped angle \[rad\] (0 before the first).
    pub theta_held: Real,
    /// The measured speed fed to the filter [rad/s] (Δθ/T or the speed input); NaN
    /// when there was none this step.
    pub omega_measured: Real,
    /// The filter's estimate (ω̂, ω̇̂, d̂, the measurement's variance, flags).
    pub estimate: SpeedEstimate,
    /// The input over the interval that ended (the filter's u) \[V\]; NaN = unknown.
    pub input: Real,
    /// The encoder's flags.
    pub flags: u32,
}

/// The ground at a wheel's contact point, as the second phase of a step takes it
/// ([`Pipeline::complete`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ground {
    /// Longitudinal velocity of the contact point [m/s].
    pub velocity: Real,
    /// Its rate [m/s²] (for α̇̂).
    pub acceleration: Real,
    /// The slip velocity the wheel needs without losing traction [rad/s] (a
    /// skid-steer turn's skid, from a vehicle-level model): the detector judges α̂ minus it.
    pub expected_slip: Real,
    /// The wheel's own speed sensor is suspected faulty (a vehicle-level diagnosis,
    /// [`crate::vehicle`]): the detector is shown no slip, since a wheel whose speed
    /// is wrong cannot be judged.
    pub suspect: bool,
    /// The source's flags.
    pub flags: u32,
}

/// What the tracker stage hands on: τ, the voltage for τ alone, and diagnostics.
struct TrackerStage {
    tau: Real,
    voltage: Real,
    s: Real,
    beta: Real,
    flags: u32,
}

/// One wheel's chain of blocks, called once per sample. A plain `Copy` value (no
/// heap, no references): place it in a `static`, on a task's stack, or in C memory
/// through `traction-ffi`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pipeline {
    cfg: PipelineConfig,
    wheel: Wheel,
    encoder: Encoder,
    filter: SpeedFilter,
    ground: GroundSource,
    detector: TractionDetector,
    reference: ReferenceHold,
    tracker: Tracker,
    traction: Traction,
    /// The final voltage of the previous step (the filter's input with
    /// [`VoltageSource::OwnCommand`]).
    last_voltage: Real,
    /// The detector said grip at the previous step (the aiding of v̂ needs it).
    grip: bool,
    pub(super) last: PipelineOutput,
}

impl Pipeline {
    /// Validate `cfg` and build a pipeline at rest (no position yet, filters
    /// uninitialised, accelerometer at the start of its bias window, last command 0).
    ///
    /// # Bad input
    /// See [`PipelineConfig::validate`]. A tracker or traction controller on a wheel
    /// without a motor model (`wheel.torque_per_volt` = 0), or a traction controller
    /// without a tracker, is `Inconsistent`.
    pub fn new(cfg: PipelineConfig) -> Result<Self, ConfigError> {
        let wheel = Wheel::new(&cfg.wheel)?;
        check_range(
            "max_dt",
            cfg.max_dt,
            crate::math::to_f64(wheel.sample_period()),
            1e3,
        )?;
        // Every block's parameters, on or not.
        cfg.output_feedback.validate()?;
        cfg.sliding_mode.validate()?;
        cfg.slip_velocity.validate()?;
        cfg.slip_ratio.validate()?;
        cfg.accel.validate()?;
        let tracker = match cfg.tracker {
            TrackerKind::SlidingMode => {
                Tracker::SlidingMode(SlidingModeTracker::new(&cfg.sliding_mode, &wheel)?)
            }
            TrackerKind::OutputFeedback => {
                Tracker::OutputFeedback(OutputFeedbackTracker::new(&cfg.output_feedback, &wheel)?)
            }
            TrackerKind::None => Tracker::None,
        };
        let traction = match (cfg.traction, cfg.tracker) {
            (TractionKind::None, _) => Traction::None,
            (_, TrackerKind::None) => {
                return Err(ConfigError::Inconsistent {
                    fields: "traction, tracker",
                    reason: "a traction controller corrects a tracker's torque: \
                             set tracker, or traction = none",
                })
            }
            (TractionKind::SlipVelocity, _) => {
                Traction::SlipVelocity(TractionController::new(&cfg.slip_velocity, &wheel)?)
            }
            (TractionKind::SlipRatio, _) => {
                Traction::SlipRatio(SlipRatioController::new(&cfg.slip_ratio, &wheel)?)
            }
        };
        let ground = match cfg.velocity_source {
            VelocitySource::Accelerometer => {
                GroundSource::Accelerometer(AccelConditioner::new(&cfg.accel)?)
            }
            VelocitySource::External => GroundSource::External {
                velocity: cfg.accel.initial_velocity,
            },
        };
        Ok(Self {
            cfg,
            wheel,
            encoder: Encoder::new(&cfg.encoder, &wheel)?,
            filter: SpeedFilter::new(&cfg.filter, &wheel)?,
            ground,
            detector: TractionDetector::new(&cfg.detector)?,
            reference: ReferenceHold::new(),
            tracker,
            traction,
            last_voltage: 0.0,
            grip: true,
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

    /// One control step: `dt` \[s\] is the time since the previous call (the
    /// interval over which the previous command was applied). The output stays
    /// readable as [`Pipeline::last_output`] until the next step.
    ///
    /// # Bad input
    /// See the module docs: nothing panics, the voltage is always finite and within
    /// ±`wheel.voltage_limit`, and a `dt` that is not in (0, `max_dt`] repeats the
    /// last output with `flags = BAD_DT` without touching any state.
    pub fn step(&mut self, input: PipelineInput, dt: Real) -> &PipelineOutput {
        // max_dt is validated finite: one pair of comparisons refuses NaN, ±inf,
        // dt <= 0 and dt > max_dt.
        let Some(dt) = Dt::at_most(dt, self.cfg.max_dt) else {
            self.last.flags = flags::BAD_DT;
            return &self.last;
        };
        // 1–2. Encoder and speed filter.
        let speed = self.measure(&input, dt);
        // 3. Ground velocity v̂, v̇̂ at the wheel.
        let ground = self.own_ground(&input, speed.estimate.omega, dt);
        // 4–9. Slip, detector, reference, tracker, traction, guard.
        self.complete(&input, &speed, &ground, dt)
    }

    /// The longest step this pipeline takes \[s\] (`max_dt`): a caller that steps
    /// [`Self::measure`] and [`Self::complete`] itself refuses longer ones.
    pub fn max_dt(&self) -> Real {
        self.cfg.max_dt
    }

    /// The slip-velocity traction controller's engagement slip α* of the last step
    /// [rad/s] (peak seeking's factor included; NaN without that controller).
    pub fn traction_engagement(&self) -> Real {
        match &self.traction {
            Traction::SlipVelocity(c) => c.engagement(),
            _ => Real::NAN,
        }
    }

    /// The detector said grip at the last step.
    pub fn grips(&self) -> bool {
        self.grip
    }

    /// The wheel's radius \[m\].
    pub fn radius(&self) -> Real {
        self.wheel.radius()
    }

    /// The last final voltage \[V\] (the filter's input over the interval that ends
    /// at the next step, with [`VoltageSource::OwnCommand`]).
    pub fn last_voltage(&self) -> Real {
        self.last_voltage
    }

    /// The first phase of a step (stages 1–2): the encoder and the speed filter on
    /// the measured speed (`Δθ/T`, or [`PipelineInput::speed`]) and the voltage over
    /// the interval that ends now. A vehicle-level estimator calls it for every wheel,
    /// fuses the ground velocity, then calls [`Self::complete`] with the same `dt`
    /// (validated by the caller: at most [`Self::max_dt`]).
    pub fn measure(&mut self, input: &PipelineInput, dt: Dt) -> WheelSpeed {
        let enc = self.encoder.step(input.position, dt);
        let omega_measured = match self.cfg.speed_source {
            SpeedSource::Encoder => enc.omega,
            SpeedSource::Measured => input.speed,
        };
        // u is the voltage over the interval that ends now (zero-order hold).
        let u = match self.cfg.voltage_source {
            VoltageSource::OwnCommand => self.last_voltage,
            VoltageSource::Measured => input.applied_voltage,
        };
        let estimate = self.filter.step(
            SpeedMeasurement {
                omega: omega_measured,
                input: u,
            },
            dt,
        );
        WheelSpeed {
            theta: enc.theta,
            theta_held: enc.theta_held,
            omega_measured,
            estimate,
            input: u,
            flags: enc.flags,
        }
    }

    /// The second phase of a step (stages 4–9) given the ground at the wheel's
    /// contact point: slip, detector, reference, tracker, traction controller and the
    /// final guard.
    pub fn complete(
        &mut self,
        input: &PipelineInput,
        speed: &WheelSpeed,
        ground: &Ground,
        dt: Dt,
    ) -> &PipelineOutput {
        let (v, v_dot) = (ground.velocity, ground.acceleration);
        // 4. Slip α̂ = ω̂ − v̂/r, α̇̂ = ω̇̂ − v̇̂/r (eq. 14).
        let slip = combine_ground(&speed.estimate, v, v_dot, ground.flags, self.wheel.radius());
        // 5. Detector, on the slip beyond what the wheel is expected to need.
        let judged = if ground.suspect {
            SlipEstimate {
                alpha: 0.0,
                alpha_dot: 0.0,
                ..slip
            }
        } else if self.drives_backwards(speed.input, slip.omega) {
            // A wheel driven backwards spins the other way: the detector judges the slip
            // in the direction the wheel is driven (forward, the thesis's, as is).
            SlipEstimate {
                alpha: ground.expected_slip - slip.alpha,
                alpha_dot: -slip.alpha_dot,
                ground_speed: -slip.ground_speed,
                omega: -slip.omega,
                ..slip
            }
        } else {
            SlipEstimate {
                alpha: slip.alpha - ground.expected_slip,
                ..slip
            }
        };
        let det = self.detector.step(&judged, dt);
        self.grip = det.state == TractionState::Grip;
        // 6. Reference, its last valid value held.
        let (r, r_flags) = self.reference.apply(Reference {
            theta: input.theta_ref,
            omega: input.omega_ref,
            accel: input.accel_ref,
        });
        // 7. Tracker: τ.
        let t = self.track(speed.theta, slip.omega, &r, dt);
        // 8. Traction controller: φ = τ + ν (eq. 42) and the voltage.
        let (nu, torque, voltage, w_diag, c_flags) = self.correct(&slip, v, &t, &r, dt);
        // 9. Final guard: the voltage is finite and within the limit whatever the
        //    blocks did (a NaN maps to 0).
        let voltage = clamp_sym(voltage, self.wheel.voltage_limit());
        self.last_voltage = voltage;
        self.last = PipelineOutput {
            theta: speed.theta_held,
            omega_measured: speed.omega_measured,
            omega: slip.omega,
            ground_speed: slip.ground_speed,
            alpha: slip.alpha,
            alpha_dot: slip.alpha_dot,
            disturbance: slip.disturbance,
            velocity: v,
            acceleration: v_dot,
            state: det.state,
            state_changed: det.changed,
            loss_time: det.loss_time,
            tracker_torque: t.tau,
            traction_torque: nu,
            torque,
            voltage,
            s: t.s,
            beta: t.beta,
            w: w_diag,
            flags: speed.flags | slip.flags | det.flags | r_flags | t.flags | c_flags,
        };
        &self.last
    }

    /// The wheel is driven backwards: its input is negative, or, unknown or zero, it
    /// turns backwards faster than the detector's onset slip (a wheel at rest, or one
    /// whose speed reading froze near 0, counts as forward).
    #[inline]
    fn drives_backwards(&self, input: Real, omega: Real) -> bool {
        if input.is_finite() && input != 0.0 {
            input < 0.0
        } else {
            omega < -self.cfg.detector.onset_slip
        }
    }

    /// Hold the voltage of the last step at most at `limit` \[V\] in magnitude (a
    /// vehicle-level fault reaction: the command of a wheel whose sensor failed);
    /// the output's voltage is lowered the same way.
    pub fn limit_voltage(&mut self, limit: Real) {
        let u = clamp_sym(self.last_voltage, crate::math::fabs(limit));
        self.last_voltage = u;
        self.last.voltage = u;
    }

    /// Stage 3: the ground from the configured source (`velocity_source`), what
    /// [`Self::step`] passes to [`Self::complete`]. The accelerometer path is
    /// aided by the wheel's own rim speed r·ω̂ while the detector said grip at the
    /// previous step and ω̂ is plausible (|ω̂| ≤ `encoder.max_wheel_speed`), when
    /// `accel.aiding_time_constant` > 0. `omega` is this step's ω̂
    /// ([`WheelSpeed::estimate`]).
    #[inline]
    pub fn own_ground(&mut self, input: &PipelineInput, omega: Real, dt: Dt) -> Ground {
        let (velocity, acceleration, flags) = self.ground_velocity(input, omega, dt);
        Ground {
            velocity,
            acceleration,
            expected_slip: 0.0,
            suspect: false,
            flags,
        }
    }

    #[inline]
    fn ground_velocity(&mut self, input: &PipelineInput, omega: Real, dt: Dt) -> (Real, Real, u32) {
        match &mut self.ground {
            GroundSource::Accelerometer(a) => {
                // NaN fails the comparison: no reference.
                let plausible = crate::math::fabs(omega) <= self.cfg.encoder.max_wheel_speed;
                let v_ref = if self.grip && plausible {
                    self.wheel.radius() * omega
                } else {
                    Real::NAN
                };
                let o = a.step(
                    AccelSample {
                        forward: input.accel,
                        pitch: input.pitch,
                    },
                    v_ref,
                    dt,
                );
                (o.velocity, o.accel, o.flags)
            }
            GroundSource::External { velocity } => {
                // Plausible: the ground at most as fast as the fastest plausible rim
                // (NaN and ±inf fail the comparison).
                let limit = self.cfg.encoder.max_wheel_speed * self.wheel.radius();
                if crate::math::fabs(input.velocity) <= limit {
                    *velocity = input.velocity;
                    let a = input.acceleration;
                    (*velocity, if a.is_finite() { a } else { 0.0 }, 0)
                } else {
                    (*velocity, 0.0, flags::MISSING_ACCEL)
                }
            }
        }
    }

    /// Stage 7: the tracker's torque on the encoder angle θ and the filtered speed.
    #[inline]
    fn track(&mut self, theta: Real, omega: Real, r: &Reference, dt: Dt) -> TrackerStage {
        match &mut self.tracker {
            Tracker::SlidingMode(t) => {
                let o = t.step(smc::Input { theta, omega }, r, dt);
                TrackerStage {
                    tau: o.torque,
                    voltage: o.voltage,
                    s: o.s,
                    beta: o.beta,
                    flags: o.flags,
                }
            }
            Tracker::OutputFeedback(t) => {
                let o = t.step(theta, r, dt);
                TrackerStage {
                    tau: o.torque,
                    voltage: o.voltage,
                    s: Real::NAN,
                    beta: Real::NAN,
                    flags: o.flags,
                }
            }
            Tracker::None => TrackerStage {
                tau: 0.0,
                voltage: 0.0,
                s: Real::NAN,
                beta: Real::NAN,
                flags: 0,
            },
        }
    }

    /// Stage 8: (ν, φ, voltage, w, flags). Without a traction controller the
    /// tracker's own command is sent.
    #[inline]
    fn correct(
        &mut self,
        slip: &SlipEstimate,
        v: Real,
        t: &TrackerStage,
        r: &Reference,
        dt: Dt,
    ) -> (Real, Real, Real, Real, u32) {
        match &mut self.traction {
            Traction::SlipVelocity(c) => {
                let o = c.step(
                    traction::Input {
                        alpha: slip.alpha,
                        tau: t.tau,
                        omega_ref: r.omega,
                        disturbance: slip.disturbance,
                    },
                    dt,
                );
                (o.nu, o.torque, o.voltage, o.w, o.flags)
            }
            Traction::SlipRatio(c) => {
                let o = c.step(
                    slip_ratio::Input {
                        omega: slip.omega,
                        v,
                        tau: t.tau,
                    },
                    dt,
                );
                (o.nu, o.torque, o.voltage, o.s, o.flags)
            }
            Traction::None => (0.0, t.tau, t.voltage, Real::NAN, 0),
        }
    }
}
