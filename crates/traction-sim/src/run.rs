//! The closed loop: plant at `plant_rate`, sensors sampled and the core's
//! vehicle-level estimator ([`Vehicle`], around each wheel's pipeline) stepped at
//! `control_rate` with a zero-order hold on the voltage, the other Kalman variant
//! run beside it on the same data, ground truth recorded with every sample.
//!
//! Per control sample: the encoder counts (NaN = no sample) of both wheels, the
//! accelerometer's forward axis and, with `[sensors.imu] enabled`, the 3-axis IMU
//! sampled from the plant's state ([`crate::vehicle::imu`]) go into the
//! controlling [`Vehicle`] ([`crate::chain::vehicle_config`] of the wheels'
//! [`crate::chain::pipeline_config`]), whose voltages are held over the next
//! interval; the same inputs and those voltages go into the estimation-only
//! vehicle of the other variant ([`crate::chain::shadow_config`]). With
//! `estimator.vehicle.imu = "forward_axis"` (the default without the IMU) that is
//! the thesis's per-wheel pipelines on the rig's single-axis accelerometer, bit for
//! bit; with `"three_axis"` one v̂ fused from the IMU, the grip wheels and ZUPTs, and
//! the sensor-fault diagnosis.
//!
//! Why the other variant runs as a second [`Vehicle`] rather than two plain
//! pipelines: what is recorded beside the controlling variant must see the same
//! ground (the same v̂ source, the same fault exclusion), or the two variants'
//! α̂ would differ by their accelerometer paths and not by their filters. With
//! `"forward_axis"` the two are the same thing (and cost the same).
use crate::chain::{pipeline_config, shadow_config, variant_name, vehicle_config, WHEELS};
use crate::faults::FaultKind;
use crate::plant::Plant;
use crate::scenario::{Scenario, ScenarioError};
use crate::vehicle::imu::{single_axle_motion, Imu, ImuSample, IMU_COLUMNS};
use crate::vehicle::plant::{BodyMotion, G};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use traction_core::control::traction::{thesis_neighbourhood_bound, TractionController};
use traction_core::encoder::Position;
use traction_core::pipeline::{PipelineInput, PipelineOutput, TractionKind};
use traction_core::vehicle::{ImuKind, Vehicle, VehicleInput, VehicleOutput};
use traction_core::wheel::Wheel;

pub use crate::chain::nominal_model;

/// A recorded run: named columns sampled at the control rate.
#[derive(Debug, Clone, Default)]
pub struct Record {
    /// Column names.
    pub names: Vec<String>,
    /// Columns (same order as `names`), all of equal length.
    pub columns: Vec<Vec<f64>>,
}

impl Record {
    /// The column called `name`.
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, |c| c.len())
    }

    /// `true` when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Column layout of [`Record`], built once per run; `variants` are the record
/// names of the controlling filter variant and the other one; `imu`: the 3-axis
/// IMU's columns are recorded.
fn column_names(variants: [&str; 2], imu: bool) -> Vec<String> {
    let mut n: Vec<String> = [
        "time",
        "accel.x",
        "ref.theta",
        "ref.omega",
        "ref.accel",
        "truth.x",
        "truth.v",
        "truth.accel",
        "truth.tether_force",
        "truth.pitch",
        "truth.sinkage",
        "tether.volts",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for w in WHEELS {
        for c in ["counts", "position", "voltage", "omega_meas"] {
            n.push(format!("{w}.{c}"));
        }
        for c in [
            "theta",
            "omega",
            "ground_speed",
            "alpha",
            "lambda",
            "kappa",
            "contact_slip",
            "mu",
            "force",
            "past_peak",
        ] {
            n.push(format!("truth.{w}.{c}"));
        }
    }
    for v in variants {
        for w in WHEELS {
            for c in [
                "omega",
                "ground_speed",
                "alpha",
                "alpha_dot",
                "disturbance",
                "state",
                "flags",
            ] {
                n.push(format!("est.{v}.{w}.{c}"));
            }
        }
    }
    // Controller signals (crate::control::ControlOutput), per wheel.
    for w in WHEELS {
        for c in CONTROL_COLUMNS {
            n.push(format!("ctrl.{w}.{c}"));
        }
    }
    // Bit set of the injected faults active at the sample (1 << FaultKind as u32).
    n.push("truth.faults".into());
    if imu {
        n.extend(IMU_COLUMNS.iter().map(|s| s.to_string()));
    }
    push_vehicle_columns(&mut n, &WHEELS);
    n
}

/// The vehicle-level estimate's columns `est.vehicle.<name>` (the controlling
/// [`Vehicle`]'s [`VehicleOutput`]): v̂ [m/s], its standard deviation [m/s], a_x − b̂
/// [m/s²], b̂ [m/s²], ψ̇ [rad/s], pitch (nose up positive, as `truth.pitch`: the
/// core's REP-103 pitch negated) \[rad\], roll (left side up positive) \[rad\], the
/// vehicle's flags (`traction_core::flags`: ACCEL_FAULT, ENCODER_FAULT, …), and
/// bit sets over the motors (bit 0 right, bit 1 left): wheels whose speed updated
/// v̂, wheels suspected or faulted, wheels faulted (ENCODER_FAULT). With
/// `imu = "forward_axis"` the core gives v̂ as the wheels' mean, 0 for the standard
/// deviation, b̂, ψ̇, pitch, roll and the updates. Then per motor
/// `est.vehicle.<motor>.expected_slip` [rad/s]: the slip its turn is expected to
/// need (kept out of its detector; 0 unless a skid steer turns).
pub const VEHICLE_COLUMNS: [&str; 11] = [
    "velocity",
    "velocity_std",
    "acceleration",
    "accel_bias",
    "yaw_rate",
    "pitch",
    "roll",
    "flags",
    "wheel_updates",
    "suspects",
    "faults",
];

/// Append the names of [`VEHICLE_COLUMNS`] and the per-motor expected slip.
pub(crate) fn push_vehicle_columns(n: &mut Vec<String>, motors: &[&str]) {
    for c in VEHICLE_COLUMNS {
        n.push(format!("est.vehicle.{c}"));
    }
    for m in motors {
        n.push(format!("est.vehicle.{m}.expected_slip"));
    }
}

/// Append the values of [`push_vehicle_columns`]'s columns.
pub(crate) fn push_vehicle_values(row: &mut Vec<f64>, o: &VehicleOutput, motors: usize) {
    row.extend_from_slice(&[
        o.velocity,
        o.velocity_std,
        o.acceleration,
        o.accel_bias,
        o.yaw_rate,
        -o.pitch,
        o.roll,
        f64::from(o.flags),
        f64::from(o.wheel_updates),
        f64::from(o.suspects),
        f64::from(o.faults),
    ]);
    row.extend_from_slice(&o.expected_slip[..motors]);
}

/// Per-wheel controller columns `ctrl.<wheel>.<name>` (the controlling pipeline's
/// [`PipelineOutput`]): tracker torque τ [N·m], traction correction ν [N·m],
/// applied torque φ [N·m], sliding variable s [rad/s] (NaN unless sliding mode),
/// robust gain β [N·m] (idem), λ̂ = 1 − (v̂/r)/ω̂ [-] (NaN below
/// `controller.slip_ratio.min_rim_speed`), w (or λ̂ − λ* for the slip-ratio
/// baseline; NaN without a traction controller), the slip neighbourhood for the
/// current |τ| [rad/s] and the thesis's eq. 51 bound [rad/s] at the current
/// engagement slip, the engagement slip α* [rad/s] (peak seeking's factor included;
/// these three NaN unless slip_velocity), the pipeline's flags.
pub const CONTROL_COLUMNS: [&str; 11] = [
    "tracker_torque",
    "nu",
    "torque",
    "s",
    "beta",
    "lambda",
    "w",
    "bound",
    "bound_thesis",
    "engagement",
    "flags",
];

/// Sensor models (encoder quantisation, accelerometer with bias, noise, vibration,
/// tilt, a foam mount low-pass, resolution and range). Also the lean batch's.
pub(crate) struct Sensors {
    cpr: f64,
    bias: f64,
    white_std: f64,
    vib_gain: f64,
    wm: f64,
    mount: [f64; 2],
    resolution: f64,
    range: f64,
}

impl Sensors {
    pub(crate) fn new(s: &Scenario, rng: &mut ChaCha8Rng) -> Self {
        let a = &s.sensors.accelerometer;
        let bias = if a.bias > 0.0 {
            rng.random_range(-a.bias..=a.bias)
        } else {
            0.0
        };
        Self {
            cpr: s.sensors.encoder.counts_per_rev,
            bias,
            white_std: a.noise_density * (s.timing.control_rate / 2.0).sqrt(),
            vib_gain: a.vibration,
            wm: 2.0 * std::f64::consts::PI * a.mount_frequency,
            mount: [0.0, 0.0],
            resolution: a.resolution,
            range: a.range,
        }
    }

    /// Counts of an angle (floor quantisation, like a quadrature counter).
    fn counts(&self, theta: f64) -> f64 {
        (theta * self.cpr / (2.0 * std::f64::consts::PI)).floor()
    }

    /// Advance the foam mount (2nd order, ζ = 0.7) at the plant rate; input is the
    /// specific force plus motor vibration.
    #[inline]
    pub(crate) fn mount_step(
        &mut self,
        specific_force: f64,
        wheel_speed: f64,
        h: f64,
        rng: &mut ChaCha8Rng,
    ) {
        let n: f64 = StandardNormal.sample(rng);
        let input = specific_force + self.vib_gain * wheel_speed.abs() * n;
        let [y, yd] = self.mount;
        let ydd = self.wm * self.wm * (input - y) - 2.0 * 0.7 * self.wm * yd;
        let yd = yd + h * ydd;
        self.mount = [y + h * yd, yd];
    }

    #[inline]
    pub(crate) fn accel_sample(&self, rng: &mut ChaCha8Rng) -> f64 {
        let n: f64 = StandardNormal.sample(rng);
        let mut a = self.mount[0] + self.bias + self.white_std * n;
        if self.resolution > 0.0 {
            a = (a / self.resolution).round() * self.resolution;
        }
        a.clamp(-self.range, self.range)
    }
}

/// The diagnostics of a wheel's controller that do not act on the loop: λ̂ with the
/// baseline's rim-speed guard, and the slip-velocity controller's neighbourhood
/// bounds (eq. 50–51) for the current tracker torque and engagement slip.
pub(crate) struct Diagnostics {
    radius: f64,
    min_rim_speed: f64,
    /// The slip-velocity controller (its bound) and the bound's damping, when the
    /// wheel runs one.
    bound: Option<(TractionController, f64)>,
}

impl Diagnostics {
    pub(crate) fn new(s: &Scenario, i: usize) -> Result<Self, ScenarioError> {
        let cfg = pipeline_config(s, i)?;
        let damping = s
            .controller
            .bound_damping
            .unwrap_or(nominal_model(s).damping);
        let bound = if cfg.traction == TractionKind::SlipVelocity {
            let wheel = Wheel::new(&cfg.wheel)?;
            Some((
                TractionController::new(&cfg.slip_velocity, &wheel)?,
                damping,
            ))
        } else {
            None
        };
        Ok(Self {
            radius: s.robot.wheel_radius,
            min_rim_speed: cfg.slip_ratio.min_rim_speed,
            bound,
        })
    }

    /// (λ̂, bound, eq. 51 bound) of an output, at the pipeline's engagement slip
    /// `engagement` [rad/s].
    fn of(&self, o: &PipelineOutput, engagement: f64) -> [f64; 3] {
        let lambda = traction_core::tire::slip_ratio(
            o.omega,
            o.ground_speed * self.radius,
            self.radius,
            self.min_rim_speed,
        )
        .unwrap_or(f64::NAN);
        match &self.bound {
            // Eq. 51 with ε·Ĵ = the law's ε·Ĵ_s at this engagement slip.
            Some((c, damping)) => [
                lambda,
                c.neighbourhood_bound_at(o.tracker_torque, *damping, engagement),
                thesis_neighbourhood_bound(c.layer_at(engagement), 1.0, *damping),
            ],
            None => [lambda, f64::NAN, f64::NAN],
        }
    }
}

/// The pipeline input of one control sample: the encoder counts (NaN = no
/// sample), the accelerometer's forward axis, the reference.
#[inline]
pub(crate) fn sample_input(counts: f64, accel: f64, reference: (f64, f64, f64)) -> PipelineInput {
    PipelineInput {
        position: if counts.is_finite() {
            Position::Counts(counts as i64)
        } else {
            Position::None
        },
        accel,
        theta_ref: reference.0,
        omega_ref: reference.1,
        accel_ref: reference.2,
        ..PipelineInput::default()
    }
}

/// The rig's body motion for the IMU at control sample `k`: over the interval
/// that ends now from the truth at both ends ([`single_axle_motion`]), at `k = 0`
/// the state itself.
fn rig_motion(k: usize, prev: (f64, f64), now: (f64, f64), accel: f64, tc: f64) -> BodyMotion {
    if k == 0 {
        // no interval before the first sample: the state at t = 0
        let (sn, c) = now.1.sin_cos();
        BodyMotion {
            specific_force: [accel * c + G * sn, 0.0, -accel * sn + G * c],
            angular_rate: [0.0; 3],
        }
    } else {
        single_axle_motion([prev.0, now.0], [prev.1, now.1], tc)
    }
}

/// Run one scenario with `seed`.
///
/// Random draws: the accelerometer's bias, the peak-friction spread and, per plant
/// step and sample, the accelerometer's noise and the encoder dropouts from the
/// seed's stream 0; the 3-axis IMU (when enabled) from its own stream
/// ([`crate::vehicle::imu::IMU_STREAM`]), so enabling it changes no other draw.
/// The accelerometer faults (`accel_bias_step`, `accel_nan`) act on the
/// accelerometer the estimator reads: the rig's single-axis sensor with
/// `estimator.vehicle.imu = "forward_axis"`, the IMU (bias on its x axis, NaN on
/// all three) with `"three_axis"`.
///
/// # Bad input
/// An invalid scenario is refused before anything runs (see [`Scenario::validate`]).
pub fn simulate(s: &Scenario, seed: u64) -> Result<Record, ScenarioError> {
    s.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sensors = Sensors::new(s, &mut rng);
    let spread = s.surface.peak_friction_spread;
    let grip = [0, 1].map(|_| {
        let n: f64 = StandardNormal.sample(&mut rng);
        1.0 + spread * n.clamp(-3.0, 3.0)
    });
    let mut plant = Plant::with_grip(s, grip)?;
    let r = s.robot.wheel_radius;
    let tc = 1.0 / s.timing.control_rate;
    let sub = (s.timing.plant_rate / s.timing.control_rate).round() as usize;
    let h = tc / sub as f64;
    let n_steps = (s.timing.duration / tc).round() as usize + 1;
    let cfgs = [pipeline_config(s, 0)?, pipeline_config(s, 1)?];
    let shadow_cfgs = [shadow_config(&cfgs[0]), shadow_config(&cfgs[1])];
    let ctrl_cfg = vehicle_config(s, cfgs)?;
    let three_axis = ctrl_cfg.vehicle.imu == ImuKind::ThreeAxis;
    // Validated by vehicle_config: `new` cannot refuse them here.
    let built = |c| Vehicle::new(&c).map_err(|e| ScenarioError::from(e.error));
    let mut ctrl = built(ctrl_cfg)?;
    let mut shadow = built(vehicle_config(s, shadow_cfgs)?)?;
    let mut imu = s
        .sensors
        .imu
        .enabled
        .then(|| Imu::new(&s.sensors.imu, s.timing.control_rate, seed));
    let diag = [Diagnostics::new(s, 0)?, Diagnostics::new(s, 1)?];
    let variants = [
        variant_name(cfgs[0].filter.variant),
        variant_name(shadow_cfgs[0].filter.variant),
    ];
    let names = column_names(variants, imu.is_some());
    let mut cols: Vec<Vec<f64>> = vec![Vec::with_capacity(n_steps); names.len()];
    let q = 2.0 * std::f64::consts::PI / sensors.cpr;
    let mut stuck: Vec<[Option<f64>; 2]> = vec![[None; 2]; s.faults.len()];
    let mut u_applied = [0.0; 2];
    let mut row: Vec<f64> = Vec::with_capacity(names.len());
    // The truth (v, pitch) at the previous sample (the IMU's interval).
    let mut prev = (plant.v, plant.pitch());
    // The vehicles' input, its every field set each step (reused: it is large).
    let mut input = VehicleInput::default();
    for k in 0..n_steps {
        let t = k as f64 * tc;
        // --- faults active at t (none: everything below is exactly the fault-free path)
        let mut fault_bits = 0u32;
        let mut accel_bias = 0.0;
        let mut accel_nan = false;
        let mut amp_limit = f64::INFINITY;
        let mut lift = [1.0; 2];
        let mut counts = [0, 1].map(|i| sensors.counts(plant.ws[i].theta));
        for (fi, f) in s.faults.iter().enumerate() {
            if !f.active(t) {
                continue;
            }
            fault_bits |= f.bit();
            for i in 0..2 {
                if !f.on_wheel(i) {
                    continue;
                }
                match f.kind {
                    FaultKind::EncoderStuck => {
                        counts[i] = *stuck[fi][i].get_or_insert(counts[i]);
                    }
                    FaultKind::EncoderNan => counts[i] = f64::NAN,
                    FaultKind::EncoderDropout if rng.random::<f64>() < f.value => {
                        counts[i] = f64::NAN;
                    }
                    FaultKind::WheelLift => lift[i] = f.value,
                    _ => {}
                }
            }
            match f.kind {
                FaultKind::AccelBiasStep => accel_bias += f.value,
                FaultKind::AccelNan => accel_nan = true,
                FaultKind::ActuatorLimit => amp_limit = amp_limit.min(f.value),
                _ => {}
            }
        }
        plant.normal_scale = lift;
        // --- sample the sensors at t (the faulted accelerometer: the one in use)
        let mut a_meas = sensors.accel_sample(&mut rng);
        let now = (plant.v, plant.pitch());
        let imu_sample: Option<ImuSample> = imu.as_mut().map(|imu| {
            let m = rig_motion(k, prev, now, plant.accel, tc);
            let mut x = imu.sample(
                &m,
                0.5 * (plant.ws[0].omega.abs() + plant.ws[1].omega.abs()),
            );
            if three_axis {
                if accel_bias != 0.0 {
                    // (only then: −0 + 0 is +0, and the IMU's columns are those of
                    // the recording-only run bit for bit)
                    x.accel[0] += accel_bias;
                }
                if accel_nan {
                    x.accel = [f64::NAN; 3];
                }
            }
            x
        });
        prev = now;
        if !three_axis {
            a_meas += accel_bias;
            if accel_nan {
                a_meas = f64::NAN;
            }
        }
        // --- the vehicle (the shadow is told the voltage applied over the interval
        // that ends now, the controlling vehicle's previous commands)
        let reference = s.reference.at(t);
        let (th_r, om_r, ac_r) = reference;
        for (w, &c) in input.wheels.iter_mut().zip(&counts) {
            *w = sample_input(c, a_meas, reference);
        }
        match (three_axis, &imu_sample) {
            (true, Some(x)) => {
                input.accel = x.accel;
                input.gyro = x.gyro;
            }
            _ => input.accel[0] = a_meas,
        }
        ctrl.step(&input, tc);
        let vo = ctrl.last_output();
        for (w, &u) in input.wheels.iter_mut().zip(&u_applied) {
            w.applied_voltage = u;
        }
        let so = shadow.step(&input, tc);
        let out = [vo.wheels[0], vo.wheels[1]];
        let est = [out, [so.wheels[0], so.wheels[1]]];
        let u_cmd = out.map(|o| o.voltage);
        // --- record (truth at t, before the new command acts)
        row.clear();
        row.extend_from_slice(&[
            t,
            a_meas,
            th_r,
            om_r,
            ac_r,
            plant.x,
            plant.v,
            plant.accel,
            plant.tether_force,
            plant.pitch(),
            plant.sinkage,
            plant.x / s.tether.meters_per_volt,
        ]);
        for i in 0..2 {
            let w = plant.ws[i];
            let p = &plant.wheels[i];
            let kc = plant.contact_slip(i);
            let lambda = if (w.omega * r).abs() > 1e-4 {
                1.0 - plant.v / (w.omega * r)
            } else {
                f64::NAN
            };
            row.extend_from_slice(&[
                counts[i],
                counts[i] * q,
                u_cmd[i],
                out[i].omega_measured,
                w.theta,
                w.omega,
                plant.v / r,
                w.omega - plant.v / r,
                lambda,
                plant.kinematic_slip(i),
                kc,
                p.mf.mu(kc),
                w.force,
                if kc.abs() > p.peak_slip { 1.0 } else { 0.0 },
            ]);
        }
        for e in &est {
            for o in e {
                row.extend_from_slice(&[
                    o.omega,
                    o.ground_speed,
                    o.alpha,
                    o.alpha_dot,
                    o.disturbance,
                    o.state as u8 as f64,
                    o.flags as f64,
                ]);
            }
        }
        for ((c, d), p) in out.iter().zip(&diag).zip(ctrl.pipelines()) {
            let engagement = p.traction_engagement();
            let [lambda, bound, bound_thesis] = d.of(c, engagement);
            row.extend_from_slice(&[
                c.tracker_torque,
                c.traction_torque,
                c.torque,
                c.s,
                c.beta,
                lambda,
                c.w,
                bound,
                bound_thesis,
                engagement,
                c.flags as f64,
            ]);
        }
        row.push(f64::from(fault_bits));
        if let Some(x) = &imu_sample {
            row.extend(
                x.accel
                    .iter()
                    .chain(&x.gyro)
                    .chain(&x.accel_true)
                    .chain(&x.gyro_true),
            );
        }
        push_vehicle_values(&mut row, vo, 2);
        debug_assert_eq!(row.len(), cols.len());
        for (c, v) in cols.iter_mut().zip(row.iter()) {
            c.push(*v);
        }
        // --- apply (zero-order hold) and integrate the plant to the next sample;
        // the filters are told the commanded voltage (an amplifier fault is unknown to them)
        u_applied = u_cmd;
        let u_plant = u_cmd.map(|u| u.clamp(-amp_limit, amp_limit));
        for _ in 0..sub {
            let spec = plant.specific_force();
            let ws = 0.5 * (plant.ws[0].omega.abs() + plant.ws[1].omega.abs());
            sensors.mount_step(spec, ws, h, &mut rng);
            plant.step(u_plant, h);
        }
    }
    Ok(Record {
        names,
        columns: cols,
    })
}
