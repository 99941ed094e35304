//! The pipeline's own tests: the chain on a simple rig, its flags and its contract
//! (the blocks have theirs in their modules).
#![allow(clippy::field_reassign_with_default)]
extern crate std;
use super::*;
use crate::control::traction::SlipVelocityParams;
use crate::flags::*;
use crate::math::{fabs, floor};
use crate::{ConfigError, Real};
use proptest::prelude::*;
use std::format;

fn input(position: Position, accel: Real, omega_ref: Real, theta_ref: Real) -> PipelineInput {
    PipelineInput {
        position,
        accel,
        theta_ref,
        omega_ref,
        ..PipelineInput::default()
    }
}

fn rad_per_count(c: &PipelineConfig) -> Real {
    crate::wheel::Wheel::new(&c.wheel)
        .unwrap()
        .rad_per_count()
        .unwrap()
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
        let m = crate::wheel::WheelParams::default();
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
    let q = rad_per_count(&cfg);
    let mut worst: Real = 0.0;
    let mut after: (Real, Real) = (0.0, 0.0);
    let mut seen = [false; 4];
    let mut out = PipelineOutput::default();
    for k in 0..500 {
        let t = k as Real * 0.01;
        let counts = floor(rig.theta / q) as i64;
        let (th, om) = ramp(t);
        out = *p.step(input(Position::Counts(counts), rig.accel, om, th), 0.01);
        assert!(out.voltage.is_finite() && fabs(out.voltage) <= cfg.wheel.voltage_limit);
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
    let q = rad_per_count(&cfg);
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
fn defaults_scale_from_the_wheel_and_handle_a_loss_without_chatter() {
    let d = PipelineConfig::default();
    let sv = d.slip_velocity;
    // Derived from the robot: Ĵ_s = the wheel's, a and ε from α* = 0.1·|ω_ref| (at
    // least its floor, 0.72 rad/s on this wheel at 100 Hz).
    assert_eq!(
        (sv.slip_inertia, sv.decay_rate, sv.epsilon),
        (0.0, 0.0, 0.0)
    );
    assert_eq!(
        (sv.engagement_ratio, sv.smoothing, sv.release),
        (0.1, 0.1, 2.0)
    );
    let wheel = crate::wheel::Wheel::new(&d.wheel).unwrap();
    let astar = crate::control::traction::derived_engagement_floor(&sv, &wheel).max(0.5);
    assert!(astar > 0.7 && astar < 0.75, "α* = {astar}");
    // Grip lost at 2 s: over the last 2 s of a 6 s run the default controller
    // holds the slip steady near α* (without it the wheel spins up to the
    // reference, 5 rad/s); the law as printed (no low-pass, Table 2's constants
    // with Ĵ_s = 0.1) chatters at half the sample rate.
    let outs = trace(d, 2.0, 600);
    let tail = &outs[400..];
    let du = chatter(tail);
    assert!(du < 0.1, "default: mean |Δu| {du} V");
    let n = tail.len() as Real;
    let alpha_mean = tail.iter().map(|o| o.alpha).sum::<Real>() / n;
    let alpha_max = tail.iter().map(|o| o.alpha).fold(Real::MIN, Real::max);
    let nu_max = tail
        .iter()
        .map(|o| o.traction_torque)
        .fold(Real::MIN, Real::max);
    assert!(
        alpha_mean > 0.2 * astar && alpha_max < 2.0 * astar,
        "slip held near α*: mean {alpha_mean}, max {alpha_max}"
    );
    assert!(nu_max < -0.1, "ν cuts the tracker: ν ≤ {nu_max}");
    let mut off = d;
    off.traction = TractionKind::None;
    let off_tail = &trace(off, 2.0, 600)[400..];
    let off_mean = off_tail.iter().map(|o| o.alpha).sum::<Real>() / n;
    assert!(
        off_mean > 4.0 * alpha_mean,
        "off: {off_mean} vs {alpha_mean}"
    );
    let mut printed = d;
    printed.slip_velocity = SlipVelocityParams {
        slip_inertia: 0.1,
        smoothing: 0.0,
        ..SlipVelocityParams::table2()
    };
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
    c.filter.variant = crate::estimate::kalman::FilterVariant::Modified;
    c.tracker = TrackerKind::OutputFeedback;
    c.traction = TractionKind::None;
    Pipeline::new(c).unwrap();
    // Estimation only: no motor model needed, any step up to 1000 s.
    let mut e = PipelineConfig::default().estimation_only();
    e.wheel.torque_per_volt = 0.0;
    e.filter.speed_noise = 0.05;
    e.wheel.counts_per_rev = 0.0;
    Pipeline::new(e).unwrap();
    // A traction controller needs a tracker, and a tracker a motor model.
    let mut bad = e;
    bad.traction = TractionKind::SlipVelocity;
    assert!(matches!(
        Pipeline::new(bad),
        Err(ConfigError::Inconsistent { .. })
    ));
    bad.tracker = TrackerKind::SlidingMode;
    assert!(matches!(
        Pipeline::new(bad),
        Err(ConfigError::Inconsistent {
            fields: "wheel.torque_per_volt",
            ..
        })
    ));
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
    c.wheel.counts_per_rev = 0.5;
    assert_eq!(field(c), "wheel.counts_per_rev");
    let mut c = d();
    c.encoder.counter_bits = 1;
    assert_eq!(field(c), "encoder.counter_bits");
    let mut c = d();
    c.wheel.voltage_limit = Real::NAN;
    assert_eq!(field(c), "wheel.voltage_limit");
    let mut c = d();
    c.wheel.sample_period = 0.0;
    assert_eq!(field(c), "wheel.sample_period");
    let mut c = d();
    c.max_dt = 0.001;
    assert_eq!(field(c), "max_dt");
    let mut c = d();
    c.filter.gain = 2.0;
    assert_eq!(field(c), "filter.gain");
    let mut c = d();
    c.sliding_mode.inertia_uncertainty = 0.95;
    assert_eq!(field(c), "sliding_mode.inertia_uncertainty");
    let mut c = d();
    c.slip_velocity.eta = -1.0;
    assert_eq!(field(c), "slip_velocity.eta");
    let mut c = d();
    c.slip_velocity.smoothing = Real::NAN;
    assert_eq!(field(c), "slip_velocity.smoothing");
    let mut c = d();
    c.detector.release_slip = 10.0;
    assert_eq!(field(c), "detector.release_slip");
    let mut c = d();
    c.output_feedback.kp = -1.0;
    assert_eq!(field(c), "output_feedback.kp");
    let mut c = d();
    c.accel.cutoff = 0.0;
    assert_eq!(field(c), "accel.cutoff");
    // Off blocks are validated too: switching a kind never invalidates.
    let mut c = d();
    c.traction = TractionKind::None;
    c.slip_ratio.lambda_target = 2.0;
    assert_eq!(field(c), "slip_ratio.lambda_target");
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
            theta_ref: Real::NAN,
            ..PipelineInput::default()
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
            ..PipelineInput::default()
        },
        0.01,
    );
    assert_eq!(
        out.flags & (MISSING_MEASUREMENT | MISSING_ACCEL | MISSING_INPUT | MISSING_REFERENCE),
        0
    );
}

#[test]
fn grips_tracks_and_detects_a_loss() {
    use crate::estimate::kalman::FilterVariant;
    for kind in [TrackerKind::SlidingMode, TrackerKind::OutputFeedback] {
        for variant in [FilterVariant::Augmented, FilterVariant::Modified] {
            let mut c = PipelineConfig::default();
            c.tracker = kind;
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
    c.slip_velocity.slip_inertia = tiny;
    c.slip_velocity.decay_rate = tinier;
    c.slip_velocity.epsilon = tiny;
    c.slip_velocity.eta = 1e-3;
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
                    speed: accel,
                    accel,
                    pitch,
                    velocity: pitch,
                    acceleration: u,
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
    use crate::estimate::kalman::FilterVariant;
    (
        (0u8..3, 0u8..3, 0u8..3),
        (any::<bool>(), any::<bool>(), any::<bool>(), any::<bool>()),
        prop_oneof![Just(16u32), Just(32u32), Just(64u32)],
        0.5f64..24.0,
        1e-4f64..1e-1,
        0.0f64..0.5,
        0.0f64..2.0,
    )
        .prop_map(
            |((tr, tc, fv), (measured, speed, ext, aided), bits, limit, j, b, eta)| {
                let mut c = PipelineConfig::default();
                c.tracker = [
                    TrackerKind::SlidingMode,
                    TrackerKind::OutputFeedback,
                    TrackerKind::None,
                ][tr as usize];
                c.traction = [
                    TractionKind::SlipVelocity,
                    TractionKind::SlipRatio,
                    TractionKind::None,
                ][tc as usize];
                c.filter.variant = [
                    FilterVariant::Augmented,
                    FilterVariant::Modified,
                    FilterVariant::None,
                ][fv as usize];
                c.voltage_source = if measured {
                    VoltageSource::Measured
                } else {
                    VoltageSource::OwnCommand
                };
                c.speed_source = if speed {
                    SpeedSource::Measured
                } else {
                    SpeedSource::Encoder
                };
                c.velocity_source = if ext {
                    VelocitySource::External
                } else {
                    VelocitySource::Accelerometer
                };
                if aided {
                    c.accel.aiding_time_constant = 0.5;
                }
                c.encoder.counter_bits = bits;
                c.wheel.voltage_limit = limit as Real;
                c.wheel.inertia = j as Real;
                c.wheel.damping = b as Real;
                c.slip_velocity.eta = eta as Real;
                c.slip_ratio.eta = eta as Real;
                c
            },
        )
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
            prop_assert!(fabs(out.voltage) <= cfg.wheel.voltage_limit);
            prop_assert!(out.torque.is_finite() && out.tracker_torque.is_finite());
            prop_assert!(out.omega.is_finite() && out.alpha.is_finite(), "{out:?} {x:?} {dt}");
        }
    }
}
