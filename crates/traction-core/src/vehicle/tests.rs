//! The vehicle-level estimator on prescribed motions whose wheel speeds, IMU samples
//! and slips are written in closed form (rigid-body kinematics, REP-103 specific
//! force): what it must read, where its faults must be flagged, and its contract.
#![allow(clippy::field_reassign_with_default, clippy::needless_range_loop)]
extern crate std;
use super::*;
use crate::control::output_feedback::OutputFeedbackParams;
use crate::detect::TractionState;
use crate::encoder::Position;
use crate::estimate::kalman::FilterVariant;
use crate::math::{cos, sin};
use crate::pipeline::{SpeedSource, TrackerKind, TractionKind};
use crate::STANDARD_GRAVITY as G;
use proptest::prelude::*;
use std::vec::Vec;

const H: Real = 0.01;

/// A prescribed planar motion: v(t), ψ̇(t), pitch θ(t) (nose down +); the wheels
/// turn as a vehicle in grip with effective track `b_eff` does.
#[derive(Clone, Copy)]
struct Motion {
    b: Real,
    b_eff: Real,
    r: Real,
    v: fn(Real) -> Real,
    yaw_rate: fn(Real) -> Real,
    pitch: fn(Real) -> Real,
}

/// The truth at time t: per wheel (right, left) ω and α of the contact point, and
/// the IMU's gyro and specific force.
struct Sample {
    omega: [Real; 2],
    alpha: [Real; 2],
    v: Real,
    gyro: [Real; 3],
    accel: [Real; 3],
}

impl Motion {
    fn at(&self, t: Real) -> Sample {
        let d = 1e-4;
        let v = (self.v)(t);
        let a = ((self.v)(t + d) - (self.v)(t - d)) / (2.0 * d);
        let yr = (self.yaw_rate)(t);
        let th = (self.pitch)(t);
        let th_rate = ((self.pitch)(t + d) - (self.pitch)(t - d)) / (2.0 * d);
        let y = [-self.b / 2.0, self.b / 2.0];
        let omega = y.map(|y| (v - yr * y * self.b_eff / self.b) / self.r);
        let alpha = [0, 1].map(|i| omega[i] - (v - yr * y[i]) / self.r);
        // Body frame, pitch only: f = a − g, g_B = R_WBᵀ(0, 0, −g).
        Sample {
            omega,
            alpha,
            v,
            gyro: [0.0, th_rate, yr],
            accel: [a - G * sin(th), yr * v, G * cos(th)],
        }
    }
}

fn flat(_: Real) -> Real {
    0.0
}

/// Rest 1 s, 0.5 m/s² to 0.5 m/s, then on.
fn ramp(t: Real) -> Real {
    (0.5 * (t - 1.0)).clamp(0.0, 0.5)
}

/// 0.8 rad/s from 3.5 to 6 s, ramps of 0.5 s.
fn turn(t: Real) -> Real {
    0.8 * ((t - 3.0) / 0.5).clamp(0.0, 1.0) * ((6.5 - t) / 0.5).clamp(0.0, 1.0)
}

/// Estimation only, measured voltage (unknown: NaN), the wheels' angles given.
fn config(b: Real, b_eff: Real, r: Real) -> VehicleConfig {
    let mut c = VehicleConfig::default();
    c.vehicle.kind = if b_eff > b {
        VehicleKind::SkidSteer
    } else {
        VehicleKind::Differential
    };
    c.vehicle.track_width = b;
    c.vehicle.effective_track = if b_eff > b { b_eff } else { 0.0 };
    let mut w = PipelineConfig::default().estimation_only();
    w.speed_source = SpeedSource::Encoder;
    w.wheel.radius = r;
    w.filter.variant = FilterVariant::None;
    c.wheels = [w; MAX_WHEELS];
    c
}

struct Run {
    t: Vec<Real>,
    out: Vec<VehicleOutput>,
    truth: Vec<Sample>,
}

/// Step `veh` over `m` for `seconds`; `edit` may change each input (faults).
fn run(
    veh: &mut Vehicle,
    m: &Motion,
    seconds: Real,
    mut edit: impl FnMut(Real, &mut VehicleInput),
) -> Run {
    let mut theta = [0.0; 2];
    let mut res = Run {
        t: Vec::new(),
        out: Vec::new(),
        truth: Vec::new(),
    };
    let steps = (seconds / H) as usize;
    for k in 1..=steps {
        let t = k as Real * H;
        let s = m.at(t);
        // Exact angles: the trapezoid of ω over the step.
        let prev = m.at(t - H);
        for i in 0..2 {
            theta[i] += 0.5 * (prev.omega[i] + s.omega[i]) * H;
        }
        let mut input = VehicleInput {
            gyro: s.gyro,
            accel: s.accel,
            ..VehicleInput::default()
        };
        for i in 0..2 {
            input.wheels[i].position = Position::Angle(theta[i]);
        }
        edit(t, &mut input);
        res.out.push(*veh.step(&input, H));
        res.t.push(t);
        res.truth.push(s);
    }
    res
}

fn max_after(r: &Run, t0: Real, f: impl Fn(&VehicleOutput, &Sample) -> Real) -> Real {
    r.t.iter()
        .zip(r.out.iter().zip(&r.truth))
        .filter(|(t, _)| **t >= t0)
        .map(|(_, (o, s))| fabs(f(o, s)))
        .fold(0.0, Real::max)
}

#[test]
fn a_turn_in_grip_is_no_slip_and_v_is_the_vehicles() {
    let m = Motion {
        b: 0.2,
        b_eff: 0.2,
        r: 0.05,
        v: ramp,
        yaw_rate: turn,
        pitch: flat,
    };
    let mut veh = Vehicle::new(&config(0.2, 0.2, 0.05)).unwrap();
    let r = run(&mut veh, &m, 8.0, |_, _| {});
    // One sample's Δθ/T is the mean over the step: α̂ and v̂ lag by half a step.
    assert!(max_after(&r, 1.5, |o, s| o.velocity - s.v) < 0.01);
    for i in 0..2 {
        let e = max_after(&r, 1.5, |o, s| o.wheels[i].alpha - s.alpha[i]);
        assert!(e < 0.1, "wheel {i}: |α̂ − α| ≤ {e}");
        assert!(r
            .out
            .iter()
            .all(|o| o.wheels[i].state == TractionState::Grip));
    }
    // The yaw term matters: the wheels' speeds differ by ψ̇·b/r = 3.2 rad/s.
    let spread = max_after(&r, 4.0, |o, _| o.wheels[1].omega - o.wheels[0].omega);
    assert!(spread > 3.0);
}

#[test]
fn a_skid_steer_turn_needs_slip_the_detector_expects() {
    // Husky-like: b = 0.555 m, b_eff = 0.8 m, r = 0.165 m; a spin in place at 3 rad/s:
    // each contact point's slip is ∓ψ̇(b_eff − b)/(2r) = ∓2.23 rad/s, above the
    // default loss threshold (2 rad/s).
    fn spin(t: Real) -> Real {
        3.0 * (t - 1.0).clamp(0.0, 1.0)
    }
    let (b, b_eff, rr) = (0.555, 0.8, 0.165);
    let m = Motion {
        b,
        b_eff,
        r: rr,
        v: flat,
        yaw_rate: spin,
        pitch: flat,
    };
    let closed = -3.0 * (b_eff - b) / (2.0 * rr);
    let mut veh = Vehicle::new(&config(b, b_eff, rr)).unwrap();
    let res = run(&mut veh, &m, 4.0, |_, _| {});
    let last = res.out.last().unwrap();
    // Left wheel (y > 0): α = −ψ̇(b_eff − b)/(2r); right the opposite.
    assert!(
        fabs(last.wheels[1].alpha - closed) < 0.02,
        "{}",
        last.wheels[1].alpha
    );
    assert!(fabs(last.wheels[0].alpha + closed) < 0.02);
    // The expected slip is the closed form at the yaw rate in use (the gyro's, 3 rad/s).
    assert!(fabs(last.yaw_rate - 3.0) < 0.01, "{}", last.yaw_rate);
    let at_rate = -last.yaw_rate * (b_eff - b) / (2.0 * rr);
    assert!(fabs(last.expected_slip[1] - at_rate) < 1e-12);
    assert!(fabs(last.expected_slip[0] + at_rate) < 1e-12);
    let grip = |o: &VehicleOutput| o.wheels[..2].iter().all(|w| w.state == TractionState::Grip);
    assert!(res
        .out
        .iter()
        .all(|o| grip(o) && o.flags & flags::ACCEL_FAULT == 0));
    let judged = |r: &Run| {
        max_after(r, 0.0, |o, _| {
            let e = |i: usize| fabs(o.wheels[i].alpha - o.expected_slip[i]);
            e(0).max(e(1))
        })
    };
    assert!(judged(&res) < 0.1, "{}", judged(&res));
    // Told it is a differential drive (b_eff = b), the same spin is judged as
    // 2.2 rad/s of slip on each wheel.
    let mut naive = Vehicle::new(&config(b, b, rr)).unwrap();
    let res = run(&mut naive, &m, 4.0, |_, _| {});
    assert!(judged(&res) > 2.0, "{}", judged(&res));
}

#[test]
fn a_pitch_change_while_driving_does_not_leak_into_v() {
    // Climbing onto a 0.1 rad slope between 3 and 4 s (nose up: θ < 0).
    fn climb(t: Real) -> Real {
        -0.1 * ((t - 3.0).clamp(0.0, 1.0))
    }
    let m = Motion {
        b: 0.2,
        b_eff: 0.2,
        r: 0.05,
        v: ramp,
        yaw_rate: flat,
        pitch: climb,
    };
    let mut veh = Vehicle::new(&config(0.2, 0.2, 0.05)).unwrap();
    let r = run(&mut veh, &m, 10.0, |_, _| {});
    assert!(max_after(&r, 1.5, |o, s| o.velocity - s.v) < 0.01);
    assert!(max_after(&r, 5.0, |o, _| o.pitch + 0.1) < 0.01);
    // The wheels were cut off from v̂ at 5 s: the IMU alone (tilt removed) keeps v̂
    // within its bias for 2 s; the single-axis thesis path would take g·sin θ ≈
    // 0.98 m/s² as acceleration (1.96 m/s in 2 s).
    let mut veh = Vehicle::new(&config(0.2, 0.2, 0.05)).unwrap();
    let r = run(&mut veh, &m, 7.0, |t, inp| {
        if t >= 5.0 {
            for w in inp.wheels.iter_mut() {
                w.position = Position::None;
            }
        }
    });
    assert!(max_after(&r, 6.9, |o, s| o.velocity - s.v) < 0.1);
}

#[test]
fn late_wheel_speeds_are_moved_to_now() {
    // Wheel speeds 0.2 s late, reported at 4 Hz (a drive's report), 1 m/s² from 1 s.
    fn accel(t: Real) -> Real {
        (t - 1.0).clamp(0.0, 3.0)
    }
    let m = Motion {
        b: 1.0,
        b_eff: 1.0,
        r: 0.3,
        v: accel,
        yaw_rate: flat,
        pitch: flat,
    };
    let lag = 0.2;
    let make = |latency: Real| {
        let mut c = config(1.0, 1.0, 0.3);
        c.vehicle.wheel_latency = latency;
        for w in c.wheels.iter_mut() {
            w.speed_source = SpeedSource::Measured;
        }
        Vehicle::new(&c).unwrap()
    };
    let feed = |t: Real, inp: &mut VehicleInput| {
        let k = (t / H).round() as i64;
        let late = m.at(t - lag);
        for i in 0..2 {
            inp.wheels[i].speed = if k % 25 == 0 {
                late.omega[i]
            } else {
                Real::NAN
            };
        }
    };
    let with = run(&mut make(lag), &m, 3.5, feed);
    let without = run(&mut make(0.0), &m, 3.5, feed);
    let at = |r: &Run| {
        let i = r.t.iter().position(|t| *t >= 3.0).unwrap();
        r.out[i].velocity - r.truth[i].v
    };
    assert!(fabs(at(&with)) < 0.03, "compensated: {}", at(&with));
    assert!(
        at(&without) < -0.1,
        "uncompensated lags by ≈ a·L: {}",
        at(&without)
    );
}

/// Driven wheels on a straight line: output feedback following the truth's wheel
/// speeds (so the commands are real), encoders from the truth.
fn driven() -> (Motion, VehicleConfig) {
    let m = Motion {
        b: 0.2,
        b_eff: 0.2,
        r: 0.05,
        v: ramp,
        yaw_rate: flat,
        pitch: flat,
    };
    let mut c = config(0.2, 0.2, 0.05);
    for w in c.wheels.iter_mut() {
        *w = PipelineConfig::default();
        w.tracker = TrackerKind::OutputFeedback;
        w.traction = TractionKind::None;
        w.output_feedback = OutputFeedbackParams::default();
        w.wheel.radius = 0.05;
    }
    (m, c)
}

fn reference(m: &Motion, t: Real, inp: &mut VehicleInput, theta: &mut [Real; 2]) {
    let s = m.at(t);
    for i in 0..2 {
        theta[i] += s.omega[i] * H;
        inp.wheels[i].theta_ref = theta[i];
        inp.wheels[i].omega_ref = s.omega[i];
    }
}

#[test]
fn a_frozen_encoder_is_a_sensor_fault_not_a_traction_loss() {
    let (m, c) = driven();
    let mut veh = Vehicle::new(&c).unwrap();
    let mut th = [0.0; 2];
    let r = run(&mut veh, &m, 5.0, |t, inp| {
        reference(&m, t, inp, &mut th);
        if t >= 2.0 {
            inp.wheels[0].position = Position::Angle(1.0); // frozen
        }
    });
    let flagged =
        r.t.iter()
            .zip(&r.out)
            .find(|(_, o)| o.wheels[0].flags & flags::ENCODER_FAULT != 0)
            .map(|(t, _)| *t)
            .expect("flagged");
    assert!((2.0..2.5).contains(&flagged), "flagged at {flagged}");
    for (t, o) in r.t.iter().zip(&r.out) {
        assert_eq!(o.wheels[0].state, TractionState::Grip, "t = {t}");
        assert_eq!(o.wheels[1].flags & flags::ENCODER_FAULT, 0);
        if *t > flagged {
            assert_eq!(
                o.wheels[0].voltage, 0.0,
                "t = {t}: limited to fault_command"
            );
        }
    }
    // v̂ followed the healthy wheel.
    assert!(max_after(&r, 1.5, |o, s| o.velocity - s.v) < 0.02);
}

#[test]
fn an_accelerometer_bias_step_is_a_sensor_fault_not_a_traction_loss() {
    let m = Motion {
        b: 0.2,
        b_eff: 0.2,
        r: 0.05,
        v: ramp,
        yaw_rate: flat,
        pitch: flat,
    };
    let mut veh = Vehicle::new(&config(0.2, 0.2, 0.05)).unwrap();
    let r = run(&mut veh, &m, 8.0, |t, inp| {
        if t >= 3.0 {
            inp.accel[0] -= 0.3;
        }
    });
    let flagged =
        r.t.iter()
            .zip(&r.out)
            .find(|(_, o)| o.flags & flags::ACCEL_FAULT != 0)
            .map(|(t, _)| *t)
            .expect("flagged");
    assert!((3.0..3.5).contains(&flagged), "flagged at {flagged}");
    for o in &r.out {
        assert!(o.wheels.iter().all(|w| w.state == TractionState::Grip));
    }
    assert!(max_after(&r, 1.5, |o, s| o.velocity - s.v) < 0.05);
}

#[test]
fn the_forward_axis_path_is_the_thesis_pipeline() {
    let (m, mut c) = driven();
    c.vehicle.imu = ImuKind::ForwardAxis;
    let mut veh = Vehicle::new(&c).unwrap();
    let mut pipes = [
        Pipeline::new(c.wheels[0]).unwrap(),
        Pipeline::new(c.wheels[1]).unwrap(),
    ];
    let mut th = [0.0; 2];
    let r = run(&mut veh, &m, 4.0, |t, inp| reference(&m, t, inp, &mut th));
    // Replay the same inputs through two plain pipelines.
    let mut th = [0.0; 2];
    let mut theta = [0.0; 2];
    for (k, o) in r.out.iter().enumerate() {
        let t = (k + 1) as Real * H;
        let s = m.at(t);
        let prev = m.at(t - H);
        let mut inp = VehicleInput::default();
        reference(&m, t, &mut inp, &mut th);
        for i in 0..2 {
            theta[i] += 0.5 * (prev.omega[i] + s.omega[i]) * H;
            let mut w = inp.wheels[i];
            w.position = Position::Angle(theta[i]);
            w.accel = s.accel[0];
            // Bit for bit (Debug prints every float exactly, NaN as NaN).
            let want = std::format!("{:?}", pipes[i].step(w, H));
            assert_eq!(
                want,
                std::format!("{:?}", o.wheels[i]),
                "step {k} wheel {i}"
            );
        }
    }
}

#[test]
fn a_bad_dt_holds_everything() {
    let mut veh = Vehicle::new(&config(0.2, 0.2, 0.05)).unwrap();
    let mut inp = VehicleInput::default();
    inp.accel = [0.0, 0.0, G];
    inp.gyro = [0.0; 3];
    inp.wheels[0].position = Position::Angle(0.0);
    inp.wheels[1].position = Position::Angle(0.0);
    let first = *veh.step(&inp, H);
    let state = veh.clone();
    for dt in [0.0, -1.0, Real::NAN, Real::INFINITY, 1e9] {
        let o = *veh.step(&inp, dt);
        assert_eq!(o.flags, flags::BAD_DT);
        assert_eq!(o.velocity, first.velocity);
        assert!(o.wheels[..2].iter().all(|w| w.flags == flags::BAD_DT));
        assert!(
            o.wheels[2..].iter().all(|w| w.flags == 0),
            "unused entries stay empty"
        );
    }
    let mut a = veh.clone();
    let mut b = state;
    assert_eq!(a.step(&inp, H).velocity, b.step(&inp, H).velocity);
}

#[test]
fn config_errors_name_the_field_and_the_wheel() {
    let mut c = config(0.2, 0.2, 0.05);
    c.vehicle.wheel_count = 5;
    let e = Vehicle::new(&c).unwrap_err();
    assert!(
        std::format!("{e}").starts_with("vehicle.wheel_count"),
        "{e}"
    );
    let mut c = config(0.2, 0.2, 0.05);
    c.vehicle.effective_track = 0.3;
    let e = Vehicle::new(&c).unwrap_err();
    assert!(std::format!("{e}").contains("vehicle.kind"), "{e}");
    let mut c = config(0.2, 0.2, 0.05);
    c.wheels[1].wheel.radius = -1.0;
    let e = Vehicle::new(&c).unwrap_err();
    assert_eq!(e.wheel, Some(1));
    assert!(
        std::format!("{e}").starts_with("wheels[1].wheel.radius"),
        "{e}"
    );
    let mut c = config(0.2, 0.2, 0.05);
    c.velocity.zupt_std = 0.0;
    assert!(std::format!("{}", Vehicle::new(&c).unwrap_err()).starts_with("velocity.zupt_std"));
    // An unused wheel's configuration is not read.
    let mut c = config(0.2, 0.2, 0.05);
    c.wheels[3].wheel.radius = -1.0;
    assert!(Vehicle::new(&c).is_ok());
}

fn any_real() -> impl Strategy<Value = Real> {
    prop_oneof![
        -1e3 as Real..1e3 as Real,
        Just(Real::NAN),
        Just(Real::INFINITY),
        Just(-Real::INFINITY),
        Just(1e30 as Real),
        Just(0.0),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn any_input_stream_gives_finite_commands_within_the_limit(
        steps in proptest::collection::vec(
            (proptest::array::uniform3(any_real()), proptest::array::uniform3(any_real()),
             any_real(), any_real(), any_real(), 1e-4 as Real..0.05 as Real),
            1..200),
        forward in any::<bool>(),
        latency in 0.0 as Real..0.5 as Real,
    ) {
        let (_, mut c) = driven();
        c.vehicle.wheel_latency = latency;
        if forward {
            c.vehicle.imu = ImuKind::ForwardAxis;
        }
        let mut veh = Vehicle::new(&c).unwrap();
        for (gyro, accel, th, om_ref, v_ext, dt) in steps {
            let mut inp = VehicleInput { gyro, accel, velocity: v_ext, velocity_std: 0.1,
                                         ..VehicleInput::default() };
            for w in inp.wheels.iter_mut() {
                w.position = Position::Angle(th);
                w.omega_ref = om_ref;
                w.theta_ref = th;
            }
            let o = *veh.step(&inp, dt);
            for w in &o.wheels[..2] {
                prop_assert!(w.voltage.is_finite() && fabs(w.voltage) <= 12.0);
                prop_assert!(w.alpha.is_finite() && w.ground_speed.is_finite());
            }
            prop_assert!(o.velocity.is_finite() && o.yaw_rate.is_finite());
        }
    }
}

#[test]
fn the_imu_lever_arm_is_removed() {
    // The body rocks in pitch (0.03 rad at 2 Hz) while driving at 0.5 m/s; the IMU is
    // 0.5 m above the reference point, so it feels θ̈·0.5 ≈ 2.4 m/s² forward and
    // −θ̇²·0.5 up. Wheel speeds at 4 Hz: the IMU carries v̂ between them.
    fn rock(t: Real) -> Real {
        0.03 * sin(2.0 * crate::math::PI * 2.0 * t)
    }
    let m = Motion {
        b: 0.5,
        b_eff: 0.5,
        r: 0.1,
        v: ramp,
        yaw_rate: flat,
        pitch: rock,
    };
    let rz = 0.5;
    let err = |configured: bool| {
        let mut c = config(0.5, 0.5, 0.1);
        for w in c.wheels.iter_mut() {
            w.speed_source = SpeedSource::Measured;
        }
        if configured {
            c.vehicle.imu_position = [0.0, 0.0, rz];
        }
        let mut veh = Vehicle::new(&c).unwrap();
        let r = run(&mut veh, &m, 6.0, |t, inp| {
            let w = 2.0 * crate::math::PI * 2.0;
            let (rate, acc) = (0.03 * w * cos(w * t), -0.03 * w * w * sin(w * t));
            inp.accel[0] += acc * rz;
            inp.accel[2] -= rate * rate * rz;
            let s = m.at(t);
            let k = (t / H).round() as i64;
            for i in 0..2 {
                inp.wheels[i].position = Position::None;
                inp.wheels[i].speed = if k % 25 == 0 { s.omega[i] } else { Real::NAN };
            }
        });
        let e: Vec<Real> =
            r.t.iter()
                .zip(r.out.iter().zip(&r.truth))
                .filter(|(t, _)| **t > 2.0)
                .map(|(_, (o, s))| o.velocity - s.v)
                .collect();
        crate::math::sqrt(e.iter().map(|x| x * x).sum::<Real>() / e.len() as Real)
    };
    let (with, without) = (err(true), err(false));
    assert!(with < 0.02, "with the lever arm: {with}");
    std::println!("v̂ RMSE with the lever arm {with:.4}, without {without:.4}");
    assert!(without > 3.0 * with, "without: {without}, with: {with}");
}

#[test]
fn a_long_log_stays_put_across_the_clock_rebase() {
    // 250 s at 0.5 m/s with 0.2 s late wheel speeds at 4 Hz: the delay line's clock is
    // rebased every 100 s; v̂ stays on the truth and never jumps.
    let m = Motion {
        b: 0.5,
        b_eff: 0.5,
        r: 0.1,
        v: ramp,
        yaw_rate: flat,
        pitch: flat,
    };
    let mut c = config(0.5, 0.5, 0.1);
    c.vehicle.wheel_latency = 0.2;
    for w in c.wheels.iter_mut() {
        w.speed_source = SpeedSource::Measured;
    }
    let mut veh = Vehicle::new(&c).unwrap();
    let r = run(&mut veh, &m, 250.0, |t, inp| {
        let late = m.at(t - 0.2);
        let k = (t / H).round() as i64;
        for i in 0..2 {
            inp.wheels[i].position = Position::None;
            inp.wheels[i].speed = if k % 25 == 0 {
                late.omega[i]
            } else {
                Real::NAN
            };
        }
    });
    assert!(max_after(&r, 3.0, |o, s| o.velocity - s.v) < 0.01);
    // The largest step-to-step change around each rebase is no larger than elsewhere
    // (the wheel updates' own corrections).
    let jump = |lo: Real, hi: Real| {
        (1..r.t.len())
            .filter(|&k| r.t[k] > lo && r.t[k] < hi)
            .map(|k| fabs(r.out[k].velocity - r.out[k - 1].velocity))
            .fold(0.0, Real::max)
    };
    let usual = jump(20.0, 99.0);
    for at in [100.0, 200.0] {
        let j = jump(at - 1.0, at + 1.0);
        assert!(j <= 1.5 * usual, "{j} around {at} s, {usual} elsewhere");
    }
}

/// Both wheels break free together (sand, a stripe): from 4 s each turns 6 rad/s
/// faster than its contact point (within 50 ms) while the vehicle keeps its 0.5 m/s.
/// The velocity filter's CUSUM alarms on the wheels' rejected speeds: that is a slip
/// the grip wheels share, not an accelerometer fault (docs §3.2) — no `ACCEL_FAULT`,
/// the bias not reopened, v̂ from the IMU (not pulled to the wheels' 0.8 m/s, nor by
/// the slowest wheel, which bounds it only from above), both α̂ ≈ 6 rad/s.
#[test]
fn a_slip_both_wheels_share_is_not_an_accelerometer_fault() {
    let m = Motion {
        b: 0.2,
        b_eff: 0.2,
        r: 0.05,
        v: ramp,
        yaw_rate: flat,
        pitch: flat,
    };
    let spin = |t: Real| 6.0 * ((t - 4.0) / 0.05).clamp(0.0, 1.0);
    let mut veh = Vehicle::new(&config(0.2, 0.2, 0.05)).unwrap();
    let mut extra = 0.0;
    let r = run(&mut veh, &m, 7.0, |t, inp| {
        extra += 0.5 * (spin(t - H) + spin(t)) * H;
        for w in inp.wheels.iter_mut().take(2) {
            if let Position::Angle(a) = w.position {
                w.position = Position::Angle(a + extra);
            }
        }
    });
    assert!(r.out.iter().all(|o| o.flags & flags::ACCEL_FAULT == 0));
    // (3 s on the IMU alone: the bias the first slipping sample taught, 1e-3 m/s², and
    // the attitude's 0.3 mrad from the ramp's compensation: 0.011 m/s at 7 s.)
    assert!(max_after(&r, 1.5, |o, s| o.velocity - s.v) < 0.02);
    for (t, o) in r.t.iter().zip(&r.out) {
        if *t > 4.1 {
            assert_eq!(o.wheel_updates, 0, "t = {t}");
            for i in 0..2 {
                assert!((o.wheels[i].alpha - 6.0).abs() < 0.3, "t = {t}: {i}");
            }
        }
    }
    // The bias kept what the standstill and the grip taught it (not reopened).
    assert!(r.out.last().unwrap().accel_bias.abs() < 0.005);
}

/// An accelerometer bias the attitude takes as tilt at the first standstill (0.25
/// m/s² on x and y, within a MEMS part's ±60 mg) stays in the world frame while the
/// body turns: the forward leak changes by 0.27 m/s² over the turn's 2.4 rad.
/// The bias noise σ_h²·|ψ̇| lets the velocity filter follow it: no `ACCEL_FAULT`
/// (without it: raised at 5.7 s), v̂ and α̂ stay the vehicle's.
#[test]
fn a_turn_with_an_accelerometer_bias_raises_no_accel_fault() {
    let m = Motion {
        b: 0.2,
        b_eff: 0.2,
        r: 0.05,
        v: ramp,
        yaw_rate: turn,
        pitch: flat,
    };
    let mut veh = Vehicle::new(&config(0.2, 0.2, 0.05)).unwrap();
    let r = run(&mut veh, &m, 9.0, |_, inp| {
        inp.accel[0] += 0.25;
        inp.accel[1] += 0.25;
    });
    for (t, o) in r.t.iter().zip(&r.out) {
        assert_eq!(o.flags & flags::ACCEL_FAULT, 0, "t = {t}");
    }
    assert!(max_after(&r, 1.5, |o, s| o.velocity - s.v) < 0.02);
    for i in 0..2 {
        let e = max_after(&r, 1.5, |o, s| o.wheels[i].alpha - s.alpha[i]);
        assert!(e < 0.3, "wheel {i}: |α̂ − α| ≤ {e}");
    }
}

/// The single-axis path (`ForwardAxis`, the rig's one accelerometer): the ground
/// under a wheel is judged from the other wheels in grip only. A wheel stalled at 1 s
/// (its encoder still, its command high) beside one that spins up to 20 rad/s while
/// the robot stands (the accelerometer reads nothing) is no encoder fault: the
/// spinning wheel is out of grip, no evidence that the ground moves. The same frozen
/// encoder beside a wheel in grip on a driving robot is one, within 0.5 s.
#[test]
fn forward_axis_a_stalled_wheel_beside_a_spinning_one_is_no_encoder_fault() {
    let (m, mut c) = driven();
    c.vehicle.imu = ImuKind::ForwardAxis;
    let faulted = |stand: bool| {
        let mut veh = Vehicle::new(&c).unwrap();
        let mut th = [0.0; 2];
        let mut spin = 0.0;
        let r = run(&mut veh, &m, 4.0, |t, inp| {
            reference(&m, t, inp, &mut th);
            if t >= 1.0 {
                inp.wheels[0].position = Position::Angle(0.0);
                inp.wheels[0].omega_ref = 10.0; // driven hard: the command saturates
                inp.wheels[0].theta_ref = 10.0 * (t - 1.0);
                if stand {
                    let w = (20.0 * (t - 1.0)).min(20.0);
                    spin += w * H;
                    inp.wheels[1].position = Position::Angle(spin);
                    inp.wheels[1].omega_ref = w; // driven: it spins because it is
                    inp.wheels[1].theta_ref = spin;
                    inp.accel = [0.0, 0.0, G];
                }
            }
        });
        r.t.iter()
            .zip(&r.out)
            .find(|(_, o)| o.wheels[0].flags & flags::ENCODER_FAULT != 0)
            .map(|(t, _)| *t)
    };
    assert_eq!(faulted(true), None, "a stall beside a spinning wheel");
    let t = faulted(false).expect("a frozen encoder beside a gripping wheel");
    assert!((1.0..1.5).contains(&t), "flagged at {t}");
}
