//! Fuzz target: a configuration and an input stream built from arbitrary bytes,
//! driven through the Rust pipeline and, in lockstep, through the C ABI.
//!
//! Asserted on every step:
//! * nothing panics (libFuzzer aborts on a panic, also inside `catch_unwind`);
//! * the voltage to the actuator is finite and within ±`wheel.voltage_limit`;
//! * torques and the main estimates (ω̂, α̂) are finite;
//! * the C ABI returns `TR_OK` and the same output as the Rust pipeline, bit for bit;
//! * a configuration refused by Rust is refused by the C ABI with a matching status.
//!
//! Run: `scripts/fuzz.sh 60` (or `cargo +nightly fuzz run pipeline` in fuzz/).
#![no_main]

use arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;
use traction_core::pipeline::{Pipeline, PipelineConfig, PipelineInput, Position};
use traction_ffi::*;

/// A real derived from `default`: mostly a log-scaled perturbation of it, sometimes any
/// bit pattern (NaN, ±inf, subnormals, huge), sometimes the default itself.
fn real(u: &mut Unstructured, default: f64) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=15)? {
        0..=2 => f64::from_bits(u.arbitrary()?),
        3..=9 => {
            let e: i16 = u.int_in_range(-3000..=3000)?;
            let base = if default == 0.0 { 1.0 } else { default };
            let sign = if u.ratio(1u8, 16)? { -1.0 } else { 1.0 };
            sign * base * 10f64.powf(e as f64 / 1000.0)
        }
        10 => 0.0,
        _ => default,
    })
}

fn flag(u: &mut Unstructured, default: u8) -> Result<u8> {
    Ok(match u.int_in_range(0u8..=3)? {
        0 => u.arbitrary()?,
        _ => default,
    })
}

fn code(u: &mut Unstructured, default: u32) -> Result<u32> {
    Ok(match u.int_in_range(0u8..=7)? {
        0 => u.arbitrary()?,
        1..=3 => u.int_in_range(0..=2)?,
        _ => default,
    })
}

fn config(u: &mut Unstructured) -> Result<tr_pipeline_config> {
    let mut c = unsafe {
        let mut c = core::mem::MaybeUninit::<tr_pipeline_config>::uninit();
        assert_eq!(tr_pipeline_config_default(c.as_mut_ptr()), TR_OK);
        c.assume_init()
    };
    // Each field is perturbed with probability ~1/4, so that most configs stay valid
    // and the stream part gets exercised.
    macro_rules! maybe {
        ($($f:ident).+) => {
            if u.ratio(1u8, 4)? {
                c.$($f).+ = real(u, c.$($f).+)?;
            }
        };
    }
    maybe!(wheel.radius);
    maybe!(wheel.inertia);
    maybe!(wheel.damping);
    maybe!(wheel.torque_per_volt);
    maybe!(wheel.voltage_limit);
    maybe!(wheel.counts_per_rev);
    maybe!(wheel.sample_period);
    maybe!(max_dt);
    c.speed_source = code(u, c.speed_source)?;
    c.velocity_source = code(u, c.velocity_source)?;
    c.voltage_source = code(u, c.voltage_source)?;
    if u.ratio(1u8, 3)? {
        c.encoder.counter_bits = u.int_in_range(0..=70)?;
    }
    c.encoder.angle_wraps = flag(u, c.encoder.angle_wraps)?;
    maybe!(encoder.max_wheel_speed);
    c.filter.variant = code(u, c.filter.variant)?;
    maybe!(filter.angle_noise);
    maybe!(filter.speed_noise);
    maybe!(filter.process_noise);
    maybe!(filter.observer_cutoff);
    maybe!(filter.gain);
    maybe!(filter.augmented_process_noise);
    maybe!(filter.disturbance_noise);
    maybe!(accel.bias_window);
    maybe!(accel.cutoff);
    maybe!(accel.initial_bias);
    maybe!(accel.limit);
    maybe!(accel.initial_velocity);
    maybe!(accel.aiding_time_constant);
    maybe!(detector.onset_slip);
    maybe!(detector.onset_slip_rate);
    maybe!(detector.loss_slip);
    maybe!(detector.onset_hold);
    maybe!(detector.pure_slip_ground_speed);
    maybe!(detector.pure_slip_rate);
    maybe!(detector.pure_slip_hold);
    maybe!(detector.release_slip);
    maybe!(detector.release_hold);
    maybe!(detector.rate_time_constant);
    c.detector.thresholds = code(u, c.detector.thresholds)?;
    maybe!(detector.grip_time_constant);
    maybe!(detector.noise_time_constant);
    maybe!(detector.noise_factor);
    maybe!(detector.grip_slip_ratio);
    maybe!(detector.loss_slip_ratio);
    maybe!(detector.pure_slip_ratio);
    maybe!(detector.release_fraction);
    maybe!(detector.stuck_time);
    c.tracker = code(u, c.tracker)?;
    maybe!(output_feedback.kp);
    maybe!(output_feedback.ki);
    c.output_feedback.inertia_feedforward = flag(u, c.output_feedback.inertia_feedforward)?;
    maybe!(sliding_mode.k0);
    maybe!(sliding_mode.k1);
    maybe!(sliding_mode.epsilon);
    maybe!(sliding_mode.beta_factor);
    maybe!(sliding_mode.inertia_uncertainty);
    maybe!(sliding_mode.damping_uncertainty);
    maybe!(sliding_mode.disturbance_bound);
    c.sliding_mode.discrete_layer = flag(u, c.sliding_mode.discrete_layer)?;
    c.traction = code(u, c.traction)?;
    maybe!(slip_velocity.slip_inertia);
    maybe!(slip_velocity.decay_rate);
    maybe!(slip_velocity.epsilon);
    maybe!(slip_velocity.eta);
    maybe!(slip_velocity.smoothing);
    maybe!(slip_velocity.release);
    maybe!(slip_velocity.engagement_ratio);
    maybe!(slip_velocity.engagement_floor);
    c.slip_velocity.peak_seeking = flag(u, c.slip_velocity.peak_seeking)?;
    maybe!(slip_velocity.seek_rate);
    maybe!(slip_velocity.seek_window);
    maybe!(slip_velocity.seek_range);
    maybe!(slip_ratio.min_rim_speed);
    maybe!(slip_ratio.lambda_target);
    maybe!(slip_ratio.boundary_layer);
    maybe!(slip_ratio.eta);
    maybe!(slip_ratio.smoothing);
    Ok(c)
}

/// One step's input: mostly a plausible evolution of the previous one, sometimes
/// anything at all.
fn input(u: &mut Unstructured, prev: &mut tr_pipeline_input) -> Result<(tr_pipeline_input, f64)> {
    let mut x = *prev;
    x.position_kind = match u.int_in_range(0u8..=15)? {
        0 => u.arbitrary()?,
        1 => TR_POSITION_NONE,
        2 => TR_POSITION_ANGLE,
        _ => TR_POSITION_COUNTS,
    };
    x.counts = match u.int_in_range(0u8..=7)? {
        0 => u.arbitrary()?,
        _ => x.counts.wrapping_add(u.int_in_range(-200i64..=200)?),
    };
    x.angle = real(
        u,
        if x.angle.is_finite() {
            x.angle + 0.05
        } else {
            0.0
        },
    )?;
    x.speed = real(u, 2.0)?;
    x.accel = real(u, 0.3)?;
    x.velocity = real(u, 0.1)?;
    x.acceleration = real(u, 0.3)?;
    x.pitch = if u.ratio(1u8, 4)? {
        real(u, 0.05)?
    } else {
        f64::NAN
    };
    x.applied_voltage = real(u, 2.0)?;
    x.theta_ref = real(u, x.theta_ref.abs().min(1e3) + 0.05)?;
    x.omega_ref = real(u, 5.0)?;
    x.accel_ref = real(u, 3.0)?;
    let dt = match u.int_in_range(0u8..=15)? {
        0 => f64::from_bits(u.arbitrary()?),
        1 => real(u, 0.01)?,
        2 => -0.01,
        3 => 0.0,
        _ => 0.01,
    };
    *prev = x;
    Ok((x, dt))
}

fn run(data: &[u8]) -> Result<()> {
    let mut u = Unstructured::new(data);
    let c = config(&mut u)?;

    // The C side: state in caller memory (here the heap, to keep the fuzzer's stack
    // small; the ABI itself never allocates).
    let mut state: Box<tr_pipeline> = Box::new(unsafe { core::mem::zeroed() });
    let mut err = unsafe { core::mem::zeroed::<tr_config_error>() };
    let status = unsafe { tr_pipeline_init(&mut *state, &c, &mut err) };
    assert_eq!(status, err.status);
    let rust_cfg = match status {
        TR_OK => c,
        TR_ERR_CONFIG_BAD_ENUM
        | TR_ERR_CONFIG_NOT_FINITE
        | TR_ERR_CONFIG_OUT_OF_RANGE
        | TR_ERR_CONFIG_INCONSISTENT
        | TR_ERR_CONFIG_NO_CONVERGENCE => {
            // The message is a NUL-terminated string within its buffer.
            assert!(err.message.contains(&0) && err.field.contains(&0));
            let mut out = unsafe { core::mem::zeroed::<tr_pipeline_output>() };
            let x = unsafe { core::mem::zeroed::<tr_pipeline_input>() };
            assert_eq!(
                unsafe { tr_pipeline_step(&mut *state, &x, 0.01, &mut out) },
                TR_ERR_NOT_INITIALIZED
            );
            assert_eq!(out.voltage, 0.0);
            return Ok(());
        }
        s => panic!("unexpected init status {s}"),
    };
    let limit = rust_cfg.wheel.voltage_limit;
    let cfg = to_rust(&rust_cfg);
    let mut rust = Pipeline::new(cfg).expect("the C ABI accepted it, so must Rust");

    let mut prev = unsafe {
        let mut x = core::mem::zeroed::<tr_pipeline_input>();
        tr_pipeline_input_default(&mut x);
        x
    };
    for _ in 0..4000 {
        if u.is_empty() {
            break;
        }
        let (x, dt) = input(&mut u, &mut prev)?;
        let mut out = unsafe { core::mem::zeroed::<tr_pipeline_output>() };
        assert_eq!(
            unsafe { tr_pipeline_step(&mut *state, &x, dt, &mut out) },
            TR_OK
        );
        let o = rust.step(rust_input(&x), dt);
        assert!(out.voltage.is_finite(), "non-finite voltage {out:?}");
        assert!(
            out.voltage.abs() <= limit,
            "voltage {} beyond ±{limit}",
            out.voltage
        );
        assert!(
            out.torque.is_finite() && out.tracker_torque.is_finite(),
            "torque {out:?}"
        );
        assert!(
            out.traction_torque.is_finite(),
            "ν {out:?} after {x:?}, dt {dt}, config {rust_cfg:?}"
        );
        assert!(
            out.omega.is_finite() && out.alpha.is_finite(),
            "estimate {out:?}"
        );
        assert_eq!(out.voltage.to_bits(), o.voltage.to_bits());
        assert_eq!(out.flags, o.flags);
        assert_eq!(out.state, o.state as u32);
        assert_eq!(out.loss_time.to_bits(), o.loss_time.to_bits());
        assert!(out.loss_time.is_finite() && out.loss_time >= 0.0, "{out:?}");
        if u.ratio(1u8, 200)? {
            assert_eq!(unsafe { tr_pipeline_reset(&mut *state) }, TR_OK);
            rust.reset();
        }
    }
    Ok(())
}

/// The Rust config of a C config (the ABI's own conversion is private), written
/// out again here so that a slip in either mapping shows as a lockstep mismatch.
fn to_rust(c: &tr_pipeline_config) -> PipelineConfig {
    use traction_core::estimate::kalman::FilterVariant;
    use traction_core::pipeline::*;
    let pick = |code: u32, options: [u32; 3]| options.iter().position(|&o| o == code).unwrap_or(0);
    let mut p = PipelineConfig::default();
    let w = &c.wheel;
    p.wheel.radius = w.radius;
    p.wheel.inertia = w.inertia;
    p.wheel.damping = w.damping;
    p.wheel.torque_per_volt = w.torque_per_volt;
    p.wheel.voltage_limit = w.voltage_limit;
    p.wheel.counts_per_rev = w.counts_per_rev;
    p.wheel.sample_period = w.sample_period;
    p.max_dt = c.max_dt;
    p.speed_source = if c.speed_source == TR_SPEED_MEASURED {
        SpeedSource::Measured
    } else {
        SpeedSource::Encoder
    };
    p.velocity_source = if c.velocity_source == TR_VELOCITY_EXTERNAL {
        VelocitySource::External
    } else {
        VelocitySource::Accelerometer
    };
    p.voltage_source = if c.voltage_source == TR_VOLTAGE_MEASURED {
        VoltageSource::Measured
    } else {
        VoltageSource::OwnCommand
    };
    p.encoder.counter_bits = c.encoder.counter_bits;
    p.encoder.angle_wraps = c.encoder.angle_wraps != 0;
    p.encoder.max_wheel_speed = c.encoder.max_wheel_speed;
    p.filter.variant = [
        FilterVariant::Augmented,
        FilterVariant::Modified,
        FilterVariant::None,
    ][pick(
        c.filter.variant,
        [TR_FILTER_AUGMENTED, TR_FILTER_MODIFIED, TR_FILTER_NONE],
    )];
    p.filter.angle_noise = c.filter.angle_noise;
    p.filter.speed_noise = c.filter.speed_noise;
    p.filter.process_noise = c.filter.process_noise;
    p.filter.observer_cutoff = c.filter.observer_cutoff;
    p.filter.gain = c.filter.gain;
    p.filter.augmented_process_noise = c.filter.augmented_process_noise;
    p.filter.disturbance_noise = c.filter.disturbance_noise;
    let a = &c.accel;
    p.accel.bias_window = a.bias_window;
    p.accel.cutoff = a.cutoff;
    p.accel.initial_bias = a.initial_bias;
    p.accel.limit = a.limit;
    p.accel.initial_velocity = a.initial_velocity;
    p.accel.aiding_time_constant = a.aiding_time_constant;
    let d = &c.detector;
    p.detector.onset_slip = d.onset_slip;
    p.detector.onset_slip_rate = d.onset_slip_rate;
    p.detector.loss_slip = d.loss_slip;
    p.detector.onset_hold = d.onset_hold;
    p.detector.pure_slip_ground_speed = d.pure_slip_ground_speed;
    p.detector.pure_slip_rate = d.pure_slip_rate;
    p.detector.pure_slip_hold = d.pure_slip_hold;
    p.detector.release_slip = d.release_slip;
    p.detector.release_hold = d.release_hold;
    p.detector.rate_time_constant = d.rate_time_constant;
    p.detector.thresholds = if d.thresholds == TR_THRESHOLDS_ABSOLUTE {
        traction_core::detect::ThresholdMode::Absolute
    } else {
        traction_core::detect::ThresholdMode::Derived
    };
    p.detector.grip_time_constant = d.grip_time_constant;
    p.detector.noise_time_constant = d.noise_time_constant;
    p.detector.noise_factor = d.noise_factor;
    p.detector.grip_slip_ratio = d.grip_slip_ratio;
    p.detector.loss_slip_ratio = d.loss_slip_ratio;
    p.detector.pure_slip_ratio = d.pure_slip_ratio;
    p.detector.release_fraction = d.release_fraction;
    p.detector.stuck_time = d.stuck_time;
    p.tracker = [
        TrackerKind::SlidingMode,
        TrackerKind::OutputFeedback,
        TrackerKind::None,
    ][pick(
        c.tracker,
        [
            TR_TRACKER_SLIDING_MODE,
            TR_TRACKER_OUTPUT_FEEDBACK,
            TR_TRACKER_NONE,
        ],
    )];
    p.output_feedback.kp = c.output_feedback.kp;
    p.output_feedback.ki = c.output_feedback.ki;
    p.output_feedback.inertia_feedforward = c.output_feedback.inertia_feedforward != 0;
    let sm = &c.sliding_mode;
    p.sliding_mode.k0 = sm.k0;
    p.sliding_mode.k1 = sm.k1;
    p.sliding_mode.epsilon = sm.epsilon;
    p.sliding_mode.beta_factor = sm.beta_factor;
    p.sliding_mode.inertia_uncertainty = sm.inertia_uncertainty;
    p.sliding_mode.damping_uncertainty = sm.damping_uncertainty;
    p.sliding_mode.disturbance_bound = sm.disturbance_bound;
    p.sliding_mode.discrete_layer = sm.discrete_layer != 0;
    p.traction = [
        TractionKind::SlipVelocity,
        TractionKind::SlipRatio,
        TractionKind::None,
    ][pick(
        c.traction,
        [
            TR_TRACTION_SLIP_VELOCITY,
            TR_TRACTION_SLIP_RATIO,
            TR_TRACTION_NONE,
        ],
    )];
    let sv = &c.slip_velocity;
    p.slip_velocity.slip_inertia = sv.slip_inertia;
    p.slip_velocity.decay_rate = sv.decay_rate;
    p.slip_velocity.epsilon = sv.epsilon;
    p.slip_velocity.eta = sv.eta;
    p.slip_velocity.smoothing = sv.smoothing;
    p.slip_velocity.release = sv.release;
    p.slip_velocity.engagement_ratio = sv.engagement_ratio;
    p.slip_velocity.engagement_floor = sv.engagement_floor;
    p.slip_velocity.peak_seeking = sv.peak_seeking != 0;
    p.slip_velocity.seek_rate = sv.seek_rate;
    p.slip_velocity.seek_window = sv.seek_window;
    p.slip_velocity.seek_range = sv.seek_range;
    let sr = &c.slip_ratio;
    p.slip_ratio.min_rim_speed = sr.min_rim_speed;
    p.slip_ratio.lambda_target = sr.lambda_target;
    p.slip_ratio.boundary_layer = sr.boundary_layer;
    p.slip_ratio.eta = sr.eta;
    p.slip_ratio.smoothing = sr.smoothing;
    p
}

fn rust_input(x: &tr_pipeline_input) -> PipelineInput {
    PipelineInput {
        position: match x.position_kind {
            TR_POSITION_COUNTS => Position::Counts(x.counts),
            TR_POSITION_ANGLE => Position::Angle(x.angle),
            _ => Position::None,
        },
        speed: x.speed,
        accel: x.accel,
        pitch: x.pitch,
        velocity: x.velocity,
        acceleration: x.acceleration,
        applied_voltage: x.applied_voltage,
        theta_ref: x.theta_ref,
        omega_ref: x.omega_ref,
        accel_ref: x.accel_ref,
    }
}

fuzz_target!(|data: &[u8]| {
    let _ = run(data);
});
