//! The vehicle-level estimator (issue 13): one v̂ for the vehicle, fused from a 3-axis
//! IMU and the wheels in grip; per wheel the slip of its contact point with the
//! yaw-rate term; the slip a skid-steer turn is expected to need kept out of the
//! detector; sensor faults diagnosed from the redundancy. Around the wheels'
//! [`Pipeline`]s, so each wheel keeps its speed filter, detector, tracker and
//! traction controller (the one chain: firmware, simulator and log analysis run
//! this type).
//!
//! # One step (docs/estimation.md §3 has the derivations)
//! With `imu = ThreeAxis`:
//! 1. every wheel's [`Pipeline::measure`] (encoder, speed filter);
//! 2. the attitude filter on the gyro and accelerometer, told the vehicle stands when
//!    every wheel's last speed is below its standstill speed, compensated with the
//!    least-accelerating grip wheel's rim acceleration; ψ̇ the body yaw rate (or,
//!    without a gyro, the wheels' (r·ω_right − r·ω_left)/b_eff);
//! 3. the velocity filter predicts with a_x (gravity removed);
//! 4. a wheel whose speed was measured this step, that its detector called in grip at
//!    the previous step and that is not suspected faulty updates v̂ with
//!    z = r·ω_meas + y_i·ψ̇·b_eff/b (its rim speed moved to the vehicle's centre with
//!    the effective track: the speed of a wheel turning in grip) and
//!    R = r²·σ²_ω + σ²_floor + (κ·r·ω)² + (ψ̇·σ_beff/2)²; with a wheel latency L the
//!    measurement is moved to now with the IMU's integrated acceleration over L. If
//!    no wheel grips, the slowest with its own noise: below |v̂| as a bound, above it
//!    only within k·√S (docs §3.1, 5);
//! 5. an external velocity, when given; a zero-velocity update at standstill;
//! 6. each wheel's [`Pipeline::complete`] with the contact point's ground velocity
//!    v̂ − y_i·ψ̇ (at the wheels' time, t − L) and the expected slip
//!    −y_i·ψ̇·(b_eff/b − 1)/r_i.
//!
//! With `imu = ForwardAxis` (the thesis's rig) each wheel runs its own accelerometer
//! path on `accel[0]` ([`Pipeline::own_ground`]), as [`Pipeline::step`] does.
//!
//! # Sensor faults
//! * **Encoder** ([`flags::ENCODER_FAULT`]): a wheel whose speed stays at standstill
//!   while it is driven (|u| ≥ `fault_voltage`, in the direction its contact point
//!   moves) and its contact point moves faster than 4 counts per sample (from v̂ and
//!   ψ̇; with `ForwardAxis`, from the fastest other wheel in grip) is *suspected* at once — it
//!   feeds neither v̂ nor its detector — and *faulted* after `fault_time`: its command
//!   is then held within ±`fault_command`. It clears after turning again for
//!   `fault_time`. A driven wheel that does not turn while the ground under it moves
//!   is never a traction loss (which spins a driven wheel faster, not slower).
//! * **Accelerometer** ([`flags::ACCEL_FAULT`]) or a **shared slip** (docs §3.2): the
//!   velocity filter only flags its CUSUM alarm ([`flags::SENSOR_DISAGREE`]). An alarm
//!   on a grip update its gate used, a second within `fault_hold`: an accelerometer
//!   fault, held `fault_hold`, the bias reopened ([`Velocity::reopen_bias`]) with
//!   `on_disagree = ReopenBias`. An alarm on one it rejected: the grip wheels beyond
//!   the gate are judged slipping (not grip wheels until they agree with v̂ again or
//!   their detector leaves grip), the bias kept.
//! * **Turns**: the velocity filter's bias gets the extra random walk σ_h²·|ψ̇|
//!   (σ_h = `velocity.initial_bias_std`): the accelerometer bias the attitude took as
//!   tilt turns with the body.
//!
//! # Bad input
//! A `dt` not in (0, the smallest of the wheels' `max_dt`] repeats the last output
//! with [`flags::BAD_DT`] and touches no state; missing samples are missing (flags);
//! nothing panics or allocates, every voltage is finite and within its limit.
mod config;
#[cfg(test)]
mod tests;

pub use config::{
    ImuKind, Side, VehicleConfig, VehicleConfigError, VehicleKind, VehicleParams, MAX_WHEELS,
};

use crate::estimate::attitude::{Attitude, AttitudeInput};
use crate::estimate::velocity::{
    DisagreeAction, GateDecision, Velocity, VelocityInput, VelocityParams,
};
use crate::flags;
use crate::math::fabs;
use crate::pipeline::{
    Ground, Pipeline, PipelineConfig, PipelineInput, PipelineOutput, VoltageSource, WheelSpeed,
};
use crate::{Dt, Real};

/// One step's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleInput {
    /// Each wheel's input (position or speed, applied voltage, reference; entries
    /// beyond `wheel_count` unused). With `ThreeAxis` its `accel`, `pitch`,
    /// `velocity` and `acceleration` are not read (the vehicle's sensors below are);
    /// with `ForwardAxis` its `accel` is replaced by `accel\[0\]` and its `pitch` read
    /// (nose up positive, as the thesis's single-axis path).
    pub wheels: [PipelineInput; MAX_WHEELS],
    /// Angular rate, IMU frame [rad/s]; a non-finite component = missing.
    pub gyro: [Real; 3],
    /// Specific force, IMU frame [m/s²] (+g up at rest; with `ForwardAxis` only
    /// `accel[0]`, the forward axis); non-finite = missing.
    pub accel: [Real; 3],
    /// The IMU's own orientation (x, y, z, w), when valid (`sensor_msgs/Imu` with
    /// `orientation_covariance[0]` ≠ −1); NaN = none.
    pub orientation_xyzw: [Real; 4],
    /// The vehicle's own forward velocity [m/s] (visual or lidar odometry, GNSS along
    /// the heading; never an evaluation's ground truth); NaN = none.
    pub velocity: Real,
    /// Its standard deviation [m/s]; not > 0 = none.
    pub velocity_std: Real,
}

impl Default for VehicleInput {
    /// Every sensor missing, every reference at rest.
    fn default() -> Self {
        Self {
            wheels: [PipelineInput::default(); MAX_WHEELS],
            gyro: [Real::NAN; 3],
            accel: [Real::NAN; 3],
            orientation_xyzw: [Real::NAN; 4],
            velocity: Real::NAN,
            velocity_std: Real::NAN,
        }
    }
}

/// One step's output (every field finite).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleOutput {
    /// Each wheel's output (its `ground_speed`, `alpha`, `velocity` at the contact
    /// point, at the wheels' time t − `wheel_latency`; `flags` with
    /// [`flags::ENCODER_FAULT`]).
    pub wheels: [PipelineOutput; MAX_WHEELS],
    /// The slip each wheel's turn is expected to need [rad/s] (0 for a differential
    /// drive; the detector judges α̂ minus it).
    pub expected_slip: [Real; MAX_WHEELS],
    /// v̂, the vehicle's forward velocity now [m/s].
    pub velocity: Real,
    /// Its standard deviation [m/s] (`ThreeAxis`; 0 with `ForwardAxis`).
    pub velocity_std: Real,
    /// b̂, the forward accelerometer bias [m/s²] (`ThreeAxis`).
    pub accel_bias: Real,
    /// a_x − b̂, the vehicle's forward acceleration [m/s²].
    pub acceleration: Real,
    /// ψ̇ in use [rad/s] (the gyro's, or the wheels').
    pub yaw_rate: Real,
    /// Roll \[rad\] (`ThreeAxis`).
    pub roll: Real,
    /// Pitch, nose down positive (REP-103) \[rad\] (`ThreeAxis`).
    pub pitch: Real,
    /// Bit i: wheel i's speed updated v̂ in this step.
    pub wheel_updates: u32,
    /// Bit i: wheel i is suspected or faulted (its speed feeds neither v̂ nor its
    /// detector).
    pub suspects: u32,
    /// Bit i: wheel i is faulted ([`flags::ENCODER_FAULT`]).
    pub faults: u32,
    /// The vehicle's flags: attitude's and velocity's ([`flags`]), and
    /// [`flags::ACCEL_FAULT`], [`flags::ENCODER_FAULT`] (any wheel), [`flags::BAD_DT`].
    pub flags: u32,
}

/// How many counts per sample the contact point of a wheel must move for "the
/// wheel should turn": far from the quantisation of a slowly turning wheel.
const MOVING_COUNTS: Real = 4.0;
/// Entries of the delay line (spaced `wheel_latency`/32: it spans ≥ 2 L).
const HISTORY: usize = 64;
/// Rebase the delay line's clock this often \[s\] (keeps f32 time exact enough).
const REBASE: Real = 100.0;
/// A wheel speed older than this is not used for v̂ \[s\]: the IMU would have to carry it
/// further than its vibration allows (0.5 m/s² RMS at 20 Hz integrates to ≈ 0.03 m/s
/// in a second, as much as the wheel's own noise).
const MAX_SPEED_AGE: Real = 1.0;
/// Memory of the vibration measured on a_x \[s\]: it changes with the surface and
/// the speed within seconds.
const VIBRATION_TIME: Real = 1.0;
/// Weight of the parameter's N_m in that measurement, as seconds of samples \[s\].
const VIBRATION_PRIOR: Real = 0.1;
/// Time constant of the IMU noise's adaptation to the wheel innovations \[s\]: slower
/// than a slip (a second or two), so a slip does not teach it.
const ADAPT_TIME: Real = 10.0;
/// The most the IMU's noise variance is scaled up by the wheel innovations \[-\].
const ADAPT_MAX: Real = 1e4;

/// What the delay line keeps of a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Past {
    /// Time \[s\] (since the last rebase).
    t: Real,
    /// ∫a_x dt since the start over the steps that had an a_x [m/s] (the velocity
    /// filter's predictions: v̂ changed by it less b̂ times `accel_time`).
    integral: Real,
    /// The time those steps covered \[s\].
    accel_time: Real,
    /// a_x − b̂ [m/s²].
    accel: Real,
    /// ψ̇ [rad/s].
    yaw_rate: Real,
}

/// A fixed delay line of [`Past`] samples, linear interpolation between them.
#[derive(Debug, Clone, Copy, PartialEq)]
struct History {
    buf: [Past; HISTORY],
    next: usize,
    len: usize,
    spacing: Real,
}

impl History {
    fn new(latency: Real) -> Self {
        Self {
            buf: [Past::default(); HISTORY],
            next: 0,
            len: 0,
            spacing: latency / (HISTORY as Real / 2.0),
        }
    }

    fn newest(&self) -> Option<&Past> {
        (self.len > 0).then(|| &self.buf[(self.next + HISTORY - 1) % HISTORY])
    }

    fn push(&mut self, p: Past) {
        if let Some(n) = self.newest() {
            if p.t - n.t < self.spacing {
                return;
            }
        }
        self.buf[self.next] = p;
        self.next = (self.next + 1) % HISTORY;
        self.len = (self.len + 1).min(HISTORY);
    }

    /// Subtract `t`, `integral` and `accel_time` from every entry (only differences
    /// are read).
    fn rebase(&mut self, t: Real, integral: Real, accel_time: Real) {
        for p in self.buf.iter_mut() {
            p.t -= t;
            p.integral -= integral;
            p.accel_time -= accel_time;
        }
    }

    /// The state at time `t` (`now` is the present one; older than the line: its
    /// oldest).
    fn at(&self, t: Real, now: Past) -> Past {
        if t >= now.t {
            return now;
        }
        let mut later = now;
        for k in 0..self.len {
            let p = self.buf[(self.next + HISTORY - 1 - k) % HISTORY];
            if p.t <= t {
                let span = later.t - p.t;
                let w = if span > 0.0 { (t - p.t) / span } else { 0.0 };
                let lerp = |a: Real, b: Real| a + w * (b - a);
                return Past {
                    t,
                    integral: lerp(p.integral, later.integral),
                    accel_time: lerp(p.accel_time, later.accel_time),
                    accel: lerp(p.accel, later.accel),
                    yaw_rate: lerp(p.yaw_rate, later.yaw_rate),
                };
            }
            later = p;
        }
        later
    }
}

/// What [`Vehicle::update_from_wheels`] did (bit i: wheel i).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct WheelUpdates {
    /// The wheels whose speed updated v̂.
    updates: u32,
    /// A grip wheel's speed was used (accepted or down-weighted).
    grip_used: bool,
    /// The grip wheels whose speed was offered to the velocity filter.
    offered: u32,
    /// Those whose own speed was beyond the gate (before the update).
    beyond: u32,
}

/// Per-wheel fault diagnosis state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct WheelWatch {
    /// Suspected now (kept between a slow sensor's samples).
    suspect: bool,
    /// Faulted.
    faulted: bool,
    /// How long suspected \[s\].
    suspect_time: Real,
    /// How long turning again while faulted \[s\].
    clear_time: Real,
    /// The last measured speed [rad/s] (NaN before the first).
    last_speed: Real,
    /// Time since it was measured \[s\].
    since: Real,
    /// The rim's acceleration between its last two measurements [m/s²] (NaN: none).
    rim_slope: Real,
    /// Its last speed as the vehicle's (r·ω + y·ψ̇·b_eff/b) at the wheels' time of its
    /// sample [m/s] (NaN: none).
    anchor: Real,
    /// The velocity filter's ∫a_x and its time at that time (`Past`).
    anchor_integral: Real,
    /// See `anchor_integral` \[s\].
    anchor_accel_time: Real,
    /// That speed's variance, without the turn's part [(m/s)²].
    anchor_var: Real,
    /// The turn's part (b_eff's uncertainty) [(m/s)²]: it cancels in a left-right mean.
    anchor_turn_var: Real,
    /// Out of grip by the vehicle's judgement although its detector still says grip:
    /// the velocity filter alarmed on an update of the grip wheels that its gate
    /// rejected, and this wheel's own speed was beyond the gate (a slip every grip
    /// wheel shares, docs §3.2). Not used as a grip wheel until its speed agrees with
    /// v̂ again (within the gate) or its detector leaves grip.
    slipping: bool,
}

/// The vehicle-level estimator (module docs).
#[derive(Debug, Clone)]
pub struct Vehicle {
    cfg: VehicleConfig,
    n: usize,
    pipes: [Pipeline; MAX_WHEELS],
    attitude: Attitude,
    velocity: Velocity,
    history: History,
    time: Real,
    integral: Real,
    accel_time: Real,
    max_dt: Real,
    b: Real,
    b_eff: Real,
    b_eff_std: Real,
    side: [Real; MAX_WHEELS],
    standstill: [Real; MAX_WHEELS],
    fault_voltage: [Real; MAX_WHEELS],
    watch: [WheelWatch; MAX_WHEELS],
    accel_fault_left: Real,
    /// Time left \[s\] in which a second alarm on a used grip update is an
    /// accelerometer fault (the first one started it).
    disagree_left: Real,
    compensation: [Real; 3],
    /// The last a_x [m/s²] (NaN: none or standing).
    last_accel: Real,
    /// The measured per-sample variance of a_x while moving [(m/s²)²].
    vibration: Real,
    /// How long it has been measured (capped at VIBRATION_TIME) \[s\].
    vibration_time: Real,
    /// The body rate of the previous step [rad/s] (NaN: none), for ω̇.
    last_rate: [Real; 3],
    /// λ ≥ 1, the factor on that variance the wheels' innovations ask for.
    imu_scale: Real,
    /// Time since λ last adapted \[s\].
    adapt_time: Real,
    last: VehicleOutput,
}

impl Vehicle {
    /// A vehicle at rest.
    ///
    /// # Errors
    /// The first refused field: `vehicle.*`, `attitude.*`, `velocity.*`, or a wheel's
    /// (`wheels[1].filter.process_noise`).
    pub fn new(cfg: &VehicleConfig) -> Result<Self, VehicleConfigError> {
        let v = &cfg.vehicle;
        let b_eff = v.check()?;
        let n = v.wheel_count as usize;
        let attitude = Attitude::new(&cfg.attitude)?;
        // The velocity filter only flags a disagreement: the vehicle decides whether it
        // is an accelerometer fault (then reopens the bias itself) or a slip the grip
        // wheels share (then stops using them), docs §3.2.
        let velocity = Velocity::new(&VelocityParams {
            on_disagree: DisagreeAction::Flag,
            ..cfg.velocity
        })?;
        // Unused entries hold a default pipeline (never stepped).
        let unused = Pipeline::new(PipelineConfig::default())?;
        let mut pipes = [unused; MAX_WHEELS];
        for (i, p) in pipes.iter_mut().enumerate().take(n) {
            *p = Pipeline::new(cfg.wheels[i]).map_err(|error| VehicleConfigError {
                wheel: Some(i as u8),
                error,
            })?;
        }
        let mut max_dt = Real::INFINITY;
        let mut standstill = [0.0; MAX_WHEELS];
        let mut fault_voltage = [0.0; MAX_WHEELS];
        let mut side = [0.0; MAX_WHEELS];
        for i in 0..n {
            let w = &cfg.wheels[i].wheel;
            max_dt = max_dt.min(pipes[i].max_dt());
            standstill[i] = if v.standstill_speed > 0.0 {
                v.standstill_speed
            } else if w.counts_per_rev >= 1.0 {
                2.0 * crate::math::PI / w.counts_per_rev / w.sample_period
            } else {
                0.05
            };
            fault_voltage[i] = if v.fault_voltage > 0.0 {
                v.fault_voltage
            } else {
                0.25 * w.voltage_limit
            };
            side[i] = v.sides[i].sign();
        }
        let b = v.track_width;
        let b_eff_std = if v.effective_track_std > 0.0 {
            v.effective_track_std
        } else {
            0.25 * (b_eff - b)
        };
        Ok(Self {
            cfg: *cfg,
            n,
            pipes,
            attitude,
            velocity,
            history: History::new(v.wheel_latency),
            time: 0.0,
            integral: 0.0,
            accel_time: 0.0,
            max_dt,
            b,
            b_eff,
            b_eff_std,
            side,
            standstill,
            fault_voltage,
            watch: [WheelWatch {
                last_speed: Real::NAN,
                rim_slope: Real::NAN,
                anchor: Real::NAN,
                ..WheelWatch::default()
            }; MAX_WHEELS],
            accel_fault_left: 0.0,
            disagree_left: 0.0,
            compensation: [Real::NAN; 3],
            last_accel: Real::NAN,
            vibration: Real::NAN,
            vibration_time: 0.0,
            last_rate: [Real::NAN; 3],
            imu_scale: 1.0,
            adapt_time: 0.0,
            last: VehicleOutput::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &VehicleConfig {
        &self.cfg
    }

    /// The last output.
    pub fn last_output(&self) -> &VehicleOutput {
        &self.last
    }

    /// The wheels' pipelines (configured order): their controllers' state, e.g.
    /// [`Pipeline::traction_engagement`].
    pub fn pipelines(&self) -> &[Pipeline] {
        &self.pipes[..self.n]
    }

    /// The longest step \[s\]: the smallest of the wheels' `max_dt`.
    pub fn max_dt(&self) -> Real {
        self.max_dt
    }

    /// Back to the state of [`Vehicle::new`] (the configuration was validated then).
    pub fn reset(&mut self) {
        if let Ok(v) = Vehicle::new(&self.cfg) {
            *self = v;
        }
    }

    /// One step, `dt` \[s\] after the previous one (the interval over which the
    /// previous commands were applied). See the module docs.
    pub fn step(&mut self, input: &VehicleInput, dt: Real) -> &VehicleOutput {
        let Some(dt) = Dt::at_most(dt, self.max_dt) else {
            self.last.flags = flags::BAD_DT;
            for w in self.last.wheels.iter_mut().take(self.n) {
                w.flags = flags::BAD_DT;
            }
            return &self.last;
        };
        match self.cfg.vehicle.imu {
            ImuKind::ThreeAxis => self.step_fused(input, dt),
            ImuKind::ForwardAxis => self.step_forward_axis(input, dt),
        }
        &self.last
    }

    /// The command over the interval that ends now \[V\] (NaN when unknown).
    fn command(&self, i: usize, input: &PipelineInput) -> Real {
        match self.cfg.wheels[i].voltage_source {
            VoltageSource::OwnCommand => self.pipes[i].last_voltage(),
            VoltageSource::Measured => input.applied_voltage,
        }
    }

    /// Update wheel `i`'s fault diagnosis with this step's measured speed (NaN:
    /// none, the state kept) and the speed of its contact point [m/s] (NaN: unknown).
    fn watch_wheel(&mut self, i: usize, measured: Real, contact: Real, command: Real, dt: Real) {
        let r = self.cfg.wheels[i].wheel.radius;
        let still_limit = self.standstill[i];
        let fault_voltage = self.fault_voltage[i];
        let fault_time = self.cfg.vehicle.fault_time;
        let w = &mut self.watch[i];
        if !measured.is_finite() {
            return;
        }
        let still = fabs(measured) <= still_limit;
        let moving = fabs(contact) >= MOVING_COUNTS * still_limit * r;
        // Driven in the direction the ground under it moves (NaN fails).
        let driven = if contact >= 0.0 {
            command >= fault_voltage
        } else {
            -command >= fault_voltage
        };
        if w.faulted {
            if still {
                w.clear_time = 0.0;
            } else {
                w.clear_time += dt;
                if w.clear_time >= fault_time {
                    w.faulted = false;
                    w.suspect = false;
                    w.suspect_time = 0.0;
                    w.clear_time = 0.0;
                }
            }
            return;
        }
        w.suspect = still && moving && driven;
        if w.suspect {
            w.suspect_time += dt;
            if w.suspect_time >= fault_time {
                w.faulted = true;
                w.clear_time = 0.0;
            }
        } else {
            w.suspect_time = 0.0;
        }
    }

    /// Keep each wheel's last measured speed, and its rim's acceleration between its
    /// last two measurements.
    fn note_speeds(&mut self, speeds: &[WheelSpeed; MAX_WHEELS], h: Real) {
        for (i, s) in speeds.iter().enumerate().take(self.n) {
            let r = self.cfg.wheels[i].wheel.radius;
            let w = &mut self.watch[i];
            w.since += h;
            let om = s.omega_measured;
            if om.is_finite() {
                w.rim_slope = r * (om - w.last_speed) / w.since;
                w.last_speed = om;
                w.since = 0.0;
            }
        }
    }

    fn excluded(&self, i: usize) -> bool {
        self.watch[i].suspect || self.watch[i].faulted
    }

    /// A grip wheel: its detector says grip (previous step), it is not suspected
    /// faulty and the vehicle has not judged it slipping with the others.
    fn in_grip(&self, i: usize) -> bool {
        self.pipes[i].grips() && !self.excluded(i) && !self.watch[i].slipping
    }

    /// ψ̇ from the grip wheels: (mean r·ω right − mean r·ω left)/b_eff (0 without
    /// both sides).
    fn odometry_yaw_rate(&self) -> Real {
        let (mut sum, mut count) = ([0.0; 2], [0.0; 2]);
        for i in 0..self.n {
            let s = self.watch[i].last_speed;
            if !self.in_grip(i) || !s.is_finite() || self.side[i] == 0.0 {
                continue;
            }
            let k = usize::from(self.side[i] > 0.0);
            sum[k] += self.cfg.wheels[i].wheel.radius * s;
            count[k] += 1.0;
        }
        if count[0] > 0.0 && count[1] > 0.0 {
            (sum[0] / count[0] - sum[1] / count[1]) / self.b_eff
        } else {
            0.0
        }
    }

    fn finish_wheel(&mut self, i: usize, out: PipelineOutput) -> PipelineOutput {
        let mut out = out;
        if self.watch[i].faulted {
            self.pipes[i].limit_voltage(self.cfg.vehicle.fault_command);
            out.voltage = self.pipes[i].last_voltage();
            out.flags |= flags::ENCODER_FAULT;
        }
        out
    }

    // The per-wheel arrays (pipes, speeds, watch, side, config) are indexed together.
    #[allow(clippy::needless_range_loop)]
    fn step_fused(&mut self, input: &VehicleInput, dt: Dt) {
        let n = self.n;
        let h = dt.get();
        // 1. Encoders and speed filters.
        let mut speeds = [WheelSpeed::default(); MAX_WHEELS];
        for (i, s) in speeds.iter_mut().enumerate().take(n) {
            *s = self.pipes[i].measure(&input.wheels[i], dt);
        }
        self.note_speeds(&speeds, h);
        // 2. Attitude; the wheels say whether the vehicle stands.
        let standing = (0..n).all(|i| fabs(self.watch[i].last_speed) <= self.standstill[i]);
        let att = self.attitude.step(
            AttitudeInput {
                gyro: input.gyro,
                accel: input.accel,
                orientation_xyzw: input.orientation_xyzw,
                accel_compensation: self.compensation,
                standstill: standing,
            },
            dt,
        );
        // 3. Prediction, with the vibration the IMU shows now.
        let lever = self.lever_arm(att.rate_body, att.flags & flags::MISSING_GYRO == 0, h);
        // Until the attitude is initialised its tilt is a mean of few samples: a_x is
        // not used (v̂ from the wheels alone).
        let a_x = if att.initialising {
            Real::NAN
        } else {
            att.forward_accel().unwrap_or(Real::NAN) - lever[0]
        };
        let motion_noise = self.measure_vibration(a_x, att.stationary, h);
        // ψ̇ now (the gyro's; the wheels' without one, from their last speeds).
        let yaw_now = if att.flags & flags::MISSING_GYRO == 0 {
            att.yaw_rate
        } else {
            self.odometry_yaw_rate()
        };
        // An accelerometer bias the attitude took as tilt stays in the world frame
        // while the sensor turns: the forward leak changes by up to |β|·|Δψ| (docs
        // §3.2). As a random walk over the turn: intensity σ_h²·|ψ̇| (a variance of
        // σ_h² per radian turned; σ_h = the bias prior, `initial_bias_std`).
        let sigma_h = self.cfg.velocity.initial_bias_std;
        let predicted = self.velocity.step(
            VelocityInput {
                accel: a_x,
                stationary: att.stationary,
                motion_noise,
                bias_noise: sigma_h * sigma_h * fabs(yaw_now),
            },
            dt,
        );
        // The same test as the filter's own for "a_x present".
        let have_accel = predicted.flags & flags::MISSING_ACCEL == 0;
        let accel_now = if have_accel {
            a_x - predicted.bias
        } else {
            0.0
        };
        self.time += h;
        self.adapt_time += h;
        if have_accel {
            self.integral += a_x * h;
            self.accel_time += h;
        }
        if self.time > REBASE {
            // Keep the running sums small (f32): the anchors move with them.
            let (i0, a0) = (self.integral, self.accel_time);
            self.history.rebase(REBASE, i0, a0);
            for w in self.watch.iter_mut() {
                w.anchor_integral -= i0;
                w.anchor_accel_time -= a0;
            }
            self.time -= REBASE;
            self.integral = 0.0;
            self.accel_time = 0.0;
        }
        let now = Past {
            t: self.time,
            integral: self.integral,
            accel_time: self.accel_time,
            accel: accel_now,
            yaw_rate: yaw_now,
        };
        // The wheels' time: t − L (their speeds are that old).
        let then = self
            .history
            .at(self.time - self.cfg.vehicle.wheel_latency, now);
        // v(t) − v(t − L) by the filter's own prediction: ∫a_x − b̂·(its time).
        let shift = |v: &Velocity, then: &Past| {
            (now.integral - then.integral) - v.output().bias * (now.accel_time - then.accel_time)
        };
        // 4. Fault diagnosis, then the wheels in grip update v̂.
        let change = shift(&self.velocity, &then);
        for i in 0..n {
            let contact = predicted.velocity - change - self.side[i] * then.yaw_rate * self.b / 2.0;
            let u = self.command(i, &input.wheels[i]);
            self.watch_wheel(i, speeds[i].omega_measured, contact, u, h);
        }
        let wheels = self.update_from_wheels(&speeds, then, now, h);
        let (updates, grip_used) = (wheels.updates, wheels.grip_used);
        // 5. External velocity, zero-velocity update.
        if input.velocity.is_finite() && input.velocity_std > 0.0 {
            self.velocity
                .update_external(input.velocity, input.velocity_std * input.velocity_std);
        }
        if att.stationary {
            self.velocity.update_zero_velocity();
        }
        // What a disagreement means (docs §3.2): the velocity filter's alarm on an
        // update of grip wheels that its gate *used* is a slow divergence (an
        // accelerometer's bias grows v̂ − v at its size per second); a second one
        // within `fault_hold` while they are still used: an accelerometer fault, the
        // bias reopened. An alarm on one it *rejected* is a jump beyond 5σ (a wheel
        // spinning up): a slip the grip wheels share, they stop being grip wheels.
        let hold = self.cfg.vehicle.fault_hold;
        let alarm = self.velocity.output().flags & flags::SENSOR_DISAGREE != 0;
        self.disagree_left = (self.disagree_left - h).max(0.0);
        self.accel_fault_left = (self.accel_fault_left - h).max(0.0);
        if alarm && grip_used {
            if self.disagree_left > 0.0 || self.accel_fault_left > 0.0 {
                self.accel_fault_left = hold;
                if self.cfg.velocity.on_disagree == DisagreeAction::ReopenBias {
                    self.velocity.reopen_bias();
                }
            }
            self.disagree_left = hold;
        } else if alarm && wheels.offered != 0 {
            let marked = if wheels.beyond != 0 {
                wheels.beyond
            } else {
                wheels.offered
            };
            for i in 0..n {
                if marked & (1 << i) != 0 {
                    self.watch[i].slipping = true;
                }
            }
            self.disagree_left = 0.0;
        }
        let vo = self.velocity.output();
        // 6. Each wheel at its contact point, at the wheels' time.
        let v_then = vo.velocity - shift(&self.velocity, &then);
        // (The attitude's CALIBRATING, a mount being measured, stays the vehicle's:
        // the wheels keep v̂, so the detectors are not blinded by it.)
        let ground_flags = (att.flags | vo.flags) & (flags::MISSING_ACCEL | flags::SENSOR_DISAGREE);
        let mut out = self.last;
        // The grip wheel whose rim accelerates least (a wheel spinning up before its
        // detector says so is the faster one; NaN: none grips).
        let mut rim_accel = Real::NAN;
        for i in 0..n {
            let r = self.cfg.wheels[i].wheel.radius;
            let y = self.side[i] * self.b / 2.0;
            let expected = -y * then.yaw_rate * (self.b_eff / self.b - 1.0) / r;
            let ground = Ground {
                velocity: v_then - then.yaw_rate * y,
                acceleration: then.accel,
                expected_slip: expected,
                suspect: self.excluded(i),
                flags: ground_flags,
            };
            let o = *self.pipes[i].complete(&input.wheels[i], &speeds[i], &ground, dt);
            out.wheels[i] = self.finish_wheel(i, o);
            out.expected_slip[i] = expected;
            let slope = self.watch[i].rim_slope;
            let least = rim_accel.is_nan() || fabs(slope) < fabs(rim_accel);
            if self.in_grip(i) && slope.is_finite() && least {
                rim_accel = slope;
            }
        }
        // The attitude's next compensation: a grip wheel's acceleration (between its
        // last two speeds: independent of the IMU), the centripetal ψ̇·v̂. The IMU's
        // own motion about the reference point is part of what it feels.
        self.compensation = [
            rim_accel + lever[0],
            yaw_now * vo.velocity + lever[1],
            lever[2],
        ];
        self.history.push(now);
        let (suspects, faults) = self.fault_bits();
        out.velocity = vo.velocity;
        out.velocity_std = vo.velocity_std;
        out.accel_bias = vo.bias;
        out.acceleration = accel_now;
        out.yaw_rate = yaw_now;
        out.roll = att.roll;
        out.pitch = att.pitch;
        out.wheel_updates = updates;
        out.suspects = suspects;
        out.faults = faults;
        out.flags = att.flags
            | vo.flags
            | if self.accel_fault_left > 0.0 {
                flags::ACCEL_FAULT
            } else {
                0
            }
            | if faults != 0 { flags::ENCODER_FAULT } else { 0 };
        self.last = out;
    }

    /// ω̇ × r + ω × (ω × r) at the IMU's position r (`vehicle.imu_position`) [m/s²],
    /// ω̇ the body rate's change since the previous step (zero without two gyro
    /// samples in a row).
    fn lever_arm(&mut self, rate: [Real; 3], have: bool, h: Real) -> [Real; 3] {
        let r = self.cfg.vehicle.imu_position;
        let prev = self.last_rate;
        self.last_rate = if have { rate } else { [Real::NAN; 3] };
        if !have || r == [0.0; 3] {
            return [0.0; 3];
        }
        let wd: [Real; 3] = core::array::from_fn(|k| {
            let d = (rate[k] - prev[k]) / h;
            if d.is_finite() {
                d
            } else {
                0.0
            }
        });
        let cross = |a: [Real; 3], b: [Real; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let t = cross(wd, r);
        let c = cross(rate, cross(rate, r));
        [t[0] + c[0], t[1] + c[1], t[2] + c[2]]
    }

    /// N_m [m/s²/√Hz] from the spread of a_x while moving: half the mean square of
    /// its first differences (the variance of white noise, insensitive to the
    /// vehicle's own slow acceleration), over the last `VIBRATION_TIME`, less the
    /// sensor's own noise; starting from the parameter's. NaN while standing or
    /// without samples (the velocity filter then uses its parameter).
    fn measure_vibration(&mut self, a_x: Real, stationary: bool, h: Real) -> Real {
        let p = &self.cfg.velocity;
        let band = crate::estimate::standstill::noise_bandwidth(p.accel_bandwidth, h);
        let own = p.accel_noise * p.accel_noise * band;
        if self.vibration.is_nan() {
            self.vibration = own + p.motion_accel_noise * p.motion_accel_noise * band;
        }
        let previous = self.last_accel;
        self.last_accel = if stationary { Real::NAN } else { a_x };
        if stationary || !a_x.is_finite() {
            return Real::NAN;
        }
        if previous.is_finite() {
            let d = a_x - previous;
            self.vibration_time = (self.vibration_time + h).min(VIBRATION_TIME);
            let c = h / (self.vibration_time + VIBRATION_PRIOR);
            self.vibration += c * (0.5 * d * d - self.vibration);
        }
        crate::math::sqrt(self.imu_scale * (self.vibration - own).max(0.0) / band)
    }

    /// λ, the factor on the measured vibration's variance, adapts so that the wheels'
    /// normalised innovations u = ν/√S of grip updates have E[u²] = 1 (Robbins–Monro,
    /// λ ← λ·(1 + c(u² − 1)), c = Δt/ADAPT_TIME, u² clipped at the gate's²): the
    /// vibration's first differences miss its slow part (a body rocking on its
    /// suspension), which is what the IMU carries between two wheel speeds. It only
    /// raises the noise (λ ≥ 1): a quiet model is never made quieter.
    fn adapt(&mut self, inn: &crate::estimate::velocity::Innovation) {
        if inn.variance.is_nan() || inn.variance <= 0.0 {
            return;
        }
        let g = self.cfg.velocity.gate;
        let u2 = (inn.innovation * inn.innovation / inn.variance).min(g * g);
        let c = (self.adapt_time / ADAPT_TIME).min(1.0);
        self.adapt_time = 0.0;
        self.imu_scale = (self.imu_scale * (1.0 + c * (u2 - 1.0))).clamp(1.0, ADAPT_MAX);
    }

    /// The wheels' speeds update v̂ (module docs, step 4). Each wheel's latest speed is
    /// kept as an anchor (moved to now by the IMU's velocity integral); when a wheel in
    /// grip has a new one, and both sides have a wheel in grip, the mean of the left and
    /// right sides' means is the measurement: the effective track cancels in it (its
    /// error, and the asymmetry of a skid-steer turn's skid, would bias each side's own
    /// speed). Without both sides, each new speed alone (with b_eff's uncertainty); with
    /// no wheel in grip, the slowest with its own noise: below |v̂| as a bound (a driven
    /// wheel that spins is faster than the ground), above it only within k·√S.
    #[allow(clippy::needless_range_loop)]
    fn update_from_wheels(
        &mut self,
        speeds: &[WheelSpeed; MAX_WHEELS],
        then: Past,
        now: Past,
        h: Real,
    ) -> WheelUpdates {
        let n = self.n;
        let gate2 = self.cfg.velocity.gate * self.cfg.velocity.gate;
        let used =
            |d: GateDecision| matches!(d, GateDecision::Accepted | GateDecision::DownWeighted);
        // Anchors of this step's new speeds.
        for (i, s) in speeds.iter().enumerate().take(n) {
            if s.omega_measured.is_finite() {
                let (z, var, turn) = self.wheel_measurement(i, s, then.yaw_rate);
                let w = &mut self.watch[i];
                w.anchor = z;
                w.anchor_integral = then.integral;
                w.anchor_accel_time = then.accel_time;
                w.anchor_var = var;
                w.anchor_turn_var = turn;
            }
        }
        // Each usable anchor's own test against v̂ (NIS ≤ γ²): a wheel judged slipping
        // is a grip wheel again once its speed agrees, or once its detector leaves grip
        // (the detector judges it from then on).
        let mut beyond = 0u32;
        for i in 0..n {
            let w = &self.watch[i];
            let (z, var, d, a) = self.delayed(i, now);
            let (pred, p) = self.velocity.predict_delayed(d, a);
            let age = self.imu_scale * self.vibration * h * w.since;
            let nu = z - pred;
            let agrees = nu * nu <= gate2 * (p + var + age + w.anchor_turn_var);
            if !agrees && w.anchor.is_finite() {
                beyond |= 1 << i;
            }
            let clear = !self.pipes[i].grips() || (speeds[i].omega_measured.is_finite() && agrees);
            if self.watch[i].slipping && clear {
                self.watch[i].slipping = false;
            }
        }
        let mut new_grip = false;
        let mut any_grip = false;
        // Per side (right, left): Σ anchor, Σ ∫a_x since, Σ its time, Σ var, count, any new.
        let mut sides = [(0.0, 0.0, 0.0, 0.0, 0.0, false); 2];
        let mut usable = [false; MAX_WHEELS];
        let mut slowest: Option<(usize, Real)> = None;
        for i in 0..n {
            if self.excluded(i) {
                continue;
            }
            let w = &self.watch[i];
            let fresh = speeds[i].omega_measured.is_finite();
            let grips = self.in_grip(i);
            any_grip |= grips;
            if !grips {
                if fresh {
                    let v = fabs(self.cfg.wheels[i].wheel.radius * speeds[i].omega_measured);
                    if slowest.map_or(true, |(_, s)| v < s) {
                        slowest = Some((i, v));
                    }
                }
                continue;
            }
            if !(w.anchor.is_finite() && w.since <= MAX_SPEED_AGE) {
                continue;
            }
            usable[i] = true;
            new_grip |= fresh;
            if self.side[i] != 0.0 {
                let k = usize::from(self.side[i] > 0.0);
                // The IMU carries an older speed to now: its vibration integrated.
                let age = self.imu_scale * self.vibration * h * w.since;
                sides[k].0 += w.anchor;
                sides[k].1 += now.integral - w.anchor_integral;
                sides[k].2 += now.accel_time - w.anchor_accel_time;
                sides[k].3 += w.anchor_var + age;
                sides[k].4 += 1.0;
                sides[k].5 |= fresh;
            }
        }
        let mut out = WheelUpdates::default();
        if new_grip && sides[0].4 > 0.0 && sides[1].4 > 0.0 {
            // Each side's mean, then the mean of the two (the model is linear in each
            // wheel's z, ∫a_x and delay: the means are its terms).
            // The wheels of one side share its ground and, often, their encoders'
            // phase: their errors are taken as fully correlated (the side's variance
            // is its wheels' mean, not divided by their number).
            let mean = |k: usize| {
                let s = sides[k];
                (s.0 / s.4, s.1 / s.4, s.2 / s.4, s.3 / s.4)
            };
            let (r, l) = (mean(0), mean(1));
            // A side's sample enters every update until its next one: twice on
            // average when the sides report in turn.
            let reuse = if sides[0].5 && sides[1].5 { 1.0 } else { 2.0 };
            let inn = self.velocity.update_speed_delayed(
                0.5 * (r.0 + l.0),
                reuse * 0.25 * (r.3 + l.3),
                0.5 * (r.2 + l.2),
                0.5 * (r.1 + l.1),
            );
            let sided = usable
                .iter()
                .enumerate()
                .filter(|&(i, u)| *u && self.side[i] != 0.0)
                .fold(0u32, |m, (i, _)| m | 1 << i);
            out.offered |= sided;
            if used(inn.decision) {
                self.adapt(&inn);
                out.grip_used = true;
                out.updates |= sided;
            }
            // Centre wheels on their own.
            for i in (0..n).filter(|&i| usable[i] && self.side[i] == 0.0) {
                if speeds[i].omega_measured.is_finite() {
                    let (z, var, d, a) = self.delayed(i, now);
                    let inn = self.velocity.update_speed_delayed(z, var, d, a);
                    out.offered |= 1 << i;
                    if used(inn.decision) {
                        out.updates |= 1 << i;
                    }
                }
            }
        } else if new_grip {
            for i in (0..n).filter(|&i| usable[i] && speeds[i].omega_measured.is_finite()) {
                let (z, var, d, a) = self.delayed(i, now);
                let var = var + self.watch[i].anchor_turn_var;
                let inn = self.velocity.update_speed_delayed(z, var, d, a);
                out.offered |= 1 << i;
                if used(inn.decision) {
                    self.adapt(&inn);
                    out.updates |= 1 << i;
                    out.grip_used = true;
                }
            }
        } else if !any_grip {
            if let Some((i, _)) = slowest {
                // No wheel grips: the slowest, with its own noise (docs §3.1, 5). A
                // driven wheel that spins is faster than the ground: below |v̂| it
                // bounds v̂ (used); above, only while it is within the Huber threshold
                // k of v̂ (NIS ≤ k²: no spin established against v̂'s own uncertainty,
                // as a v̂ carried by a vibrating IMU for seconds has), never pulling v̂
                // toward a wheel that spins.
                let (z, var, d, a) = self.delayed(i, now);
                let var = var + self.watch[i].anchor_turn_var;
                let (pred, p) = self.velocity.predict_delayed(d, a);
                let k = self.cfg.velocity.huber_threshold;
                let nu = z - pred;
                if fabs(pred) > fabs(z) || nu * nu <= k * k * (p + var) {
                    let inn = self.velocity.update_speed_delayed(z, var, d, a);
                    if used(inn.decision) {
                        out.updates |= 1 << i;
                    }
                }
            }
        }
        out.beyond = beyond & out.offered;
        out
    }

    /// Wheel `i`'s anchor as a delayed measurement now: (z, its variance without the
    /// turn's part, the delay, ∫a_x over it).
    fn delayed(&self, i: usize, now: Past) -> (Real, Real, Real, Real) {
        let w = &self.watch[i];
        (
            w.anchor,
            w.anchor_var,
            now.accel_time - w.anchor_accel_time,
            now.integral - w.anchor_integral,
        )
    }

    /// Wheel `i`'s speed as the vehicle's at the wheels' time, its variance without
    /// and with the turn's part.
    fn wheel_measurement(&self, i: usize, s: &WheelSpeed, yaw_rate: Real) -> (Real, Real, Real) {
        let v = &self.cfg.vehicle;
        let r = self.cfg.wheels[i].wheel.radius;
        let om = s.omega_measured;
        let z = r * om + self.side[i] * yaw_rate * self.b_eff / 2.0;
        // Every speed filter (the pass-through too) reports the variance of a speed it
        // was given; the guard keeps a NaN out of v̂ whatever happens.
        let mv = s.estimate.measurement_variance;
        let own = if mv.is_finite() { r * r * mv } else { 0.0 };
        let slip = v.slip_noise * r * om;
        let turn = yaw_rate * self.b_eff_std / 2.0;
        let var = own + v.wheel_speed_noise * v.wheel_speed_noise + slip * slip;
        (z, var, turn * turn)
    }

    fn fault_bits(&self) -> (u32, u32) {
        let (mut s, mut f) = (0, 0);
        for i in 0..self.n {
            if self.excluded(i) {
                s |= 1 << i;
            }
            if self.watch[i].faulted {
                f |= 1 << i;
            }
        }
        (s, f)
    }

    #[allow(clippy::needless_range_loop)]
    fn step_forward_axis(&mut self, input: &VehicleInput, dt: Dt) {
        let n = self.n;
        let h = dt.get();
        let mut speeds = [WheelSpeed::default(); MAX_WHEELS];
        let mut inputs = input.wheels;
        for i in 0..n {
            inputs[i].accel = input.accel[0];
            speeds[i] = self.pipes[i].measure(&inputs[i], dt);
        }
        self.note_speeds(&speeds, h);
        // The ground under wheel i: the fastest other healthy wheel's rim in grip (the
        // rig drives straight: no yaw term without a gyro). A wheel out of grip is no
        // evidence that the ground moves: a stalled wheel beside a spinning one is not
        // a frozen encoder.
        for i in 0..n {
            let mut contact = Real::NAN;
            for j in (0..n).filter(|&j| j != i && self.in_grip(j)) {
                let v = self.cfg.wheels[j].wheel.radius * self.watch[j].last_speed;
                if v.is_finite() && (contact.is_nan() || fabs(v) > fabs(contact)) {
                    contact = v;
                }
            }
            let u = self.command(i, &inputs[i]);
            self.watch_wheel(i, speeds[i].omega_measured, contact, u, h);
        }
        let mut out = self.last;
        let mut v_sum = 0.0;
        let mut a_sum = 0.0;
        let mut flags_all = 0;
        for i in 0..n {
            let mut ground = self.pipes[i].own_ground(&inputs[i], speeds[i].estimate.omega, dt);
            ground.suspect = self.excluded(i);
            let o = *self.pipes[i].complete(&inputs[i], &speeds[i], &ground, dt);
            out.wheels[i] = self.finish_wheel(i, o);
            out.expected_slip[i] = 0.0;
            v_sum += ground.velocity;
            a_sum += ground.acceleration;
            flags_all |= ground.flags;
        }
        let (suspects, faults) = self.fault_bits();
        out.velocity = v_sum / n as Real;
        out.velocity_std = 0.0;
        out.accel_bias = 0.0;
        out.acceleration = a_sum / n as Real;
        out.yaw_rate = 0.0;
        out.roll = 0.0;
        out.pitch = 0.0;
        out.wheel_updates = 0;
        out.suspects = suspects;
        out.faults = faults;
        out.flags = flags_all | if faults != 0 { flags::ENCODER_FAULT } else { 0 };
        self.last = out;
    }
}
