//! The closed loop: plant at `plant_rate`, sensors sampled and controllers run at
//! `control_rate` with a zero-order hold on the voltage, both filter variants on
//! the same data, ground truth recorded with every sample.
use crate::control::{ControlInput, ControlOutput};
use crate::estimator::{Variant, WheelChain};
use crate::faults::FaultKind;
use crate::plant::Plant;
use crate::scenario::{Scenario, ScenarioError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use traction_core::detect::TractionDetector;
use traction_core::estimate::accel::{AccelConditioner, AccelSample};
use traction_core::estimate::kalman::{SpeedMeasurement, SpeedNoise};
use traction_core::estimate::WheelModel;

/// Wheel names, in the order of every per-wheel array.
pub const WHEELS: [&str; 2] = ["right", "left"];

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

/// Column layout of [`Record`], built once per run.
fn column_names() -> Vec<String> {
    let mut n: Vec<String> = [
        "time",
        "accel.x",
        "ref.theta",
        "ref.omega",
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
    for v in Variant::ALL {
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
                n.push(format!("est.{}.{w}.{c}", v.name()));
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
    n
}

/// Per-wheel controller columns `ctrl.<wheel>.<name>` (see
/// [`crate::control::ControlOutput`]): tracker torque τ [N·m], traction correction
/// ν [N·m], applied torque φ [N·m], sliding variable s [rad/s], robust gain β
/// [N·m], λ̂ [-], w (or λ̂ − λ* for the slip-ratio baseline), the slip
/// neighbourhood for the current |τ| [rad/s], the thesis's eq. 51 bound [rad/s],
/// flags.
pub const CONTROL_COLUMNS: [&str; 10] = [
    "tracker_torque",
    "nu",
    "torque",
    "s",
    "beta",
    "lambda",
    "w",
    "bound",
    "bound_thesis",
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

/// The controller/filter model of the motor (nominal, with the scenario's model error).
pub fn nominal_model(s: &Scenario) -> WheelModel {
    let me = &s.controller.model_error;
    let m = &s.motor;
    WheelModel {
        inertia: m.inertia * (1.0 + me.inertia),
        damping: m.damping() * (1.0 + me.damping),
        input_gain: m.torque_per_volt * (1.0 + me.torque_per_volt),
    }
}

/// Run one scenario with `seed`.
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
    let model = nominal_model(s);
    let noise = SpeedNoise {
        angle_std: s
            .estimator
            .filter
            .angle_noise
            .unwrap_or(SpeedNoise::encoder(sensors.cpr).angle_std),
        speed_std: s.estimator.filter.speed_noise,
    };
    let det = s.estimator.detector.config()?;
    let mut chains: Vec<[WheelChain; 2]> = Vec::new();
    for v in Variant::ALL {
        let mk = || -> Result<WheelChain, ScenarioError> {
            Ok(WheelChain {
                filter: s.estimator.filter(v, model, noise, tc)?,
                detector: TractionDetector::new(det),
            })
        };
        chains.push([mk()?, mk()?]);
    }
    let mut accel = AccelConditioner::new(s.estimator.accel_config()?);
    let mut controllers = crate::control::build(s)?;
    // The filter variant the controllers use (`estimator.filter.variant`).
    let ctrl_variant = Variant::ALL
        .iter()
        .position(|v| *v == s.estimator.filter.variant)
        .unwrap_or(0);
    let names = column_names();
    let mut cols: Vec<Vec<f64>> = vec![Vec::with_capacity(n_steps); names.len()];
    let q = 2.0 * std::f64::consts::PI / sensors.cpr;
    // Last valid encoder sample per wheel (count, step index) for the speed difference.
    let mut last_valid: [Option<(f64, usize)>; 2] = [None; 2];
    let mut stuck: Vec<[Option<f64>; 2]> = vec![[None; 2]; s.faults.len()];
    let mut u_applied = [0.0; 2];
    let mut row: Vec<f64> = Vec::with_capacity(names.len());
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
        // --- sample the sensors at t: speed = count difference over the time since
        // the last valid sample (NaN when this one is missing)
        let omega_meas = [0, 1].map(|i| {
            if !counts[i].is_finite() {
                return f64::NAN;
            }
            let w = match last_valid[i] {
                None => 0.0,
                Some((c, j)) => (counts[i] - c) * q / ((k - j) as f64 * tc),
            };
            last_valid[i] = Some((counts[i], k));
            w
        });
        let mut a_meas = sensors.accel_sample(&mut rng) + accel_bias;
        if accel_nan {
            a_meas = f64::NAN;
        }
        // --- estimation (input = the voltage applied over the last interval)
        let acc = accel.step(
            AccelSample {
                forward: a_meas,
                pitch: f64::NAN,
            },
            tc,
        );
        let mut est = [[Default::default(); 2]; 2];
        for (vi, ch) in chains.iter_mut().enumerate() {
            for i in 0..2 {
                est[vi][i] = ch[i].step(
                    SpeedMeasurement {
                        omega: omega_meas[i],
                        input: u_applied[i],
                    },
                    &acc,
                    r,
                    tc,
                );
            }
        }
        // --- control (crate::control: tracker τ + traction ν → voltage)
        let (th_r, om_r, ac_r) = s.reference.at(t);
        let mut u_cmd = [0.0; 2];
        let mut ctrl = [ControlOutput::default(); 2];
        for i in 0..2 {
            let e = &est[ctrl_variant][i].slip;
            ctrl[i] = controllers[i].step(
                ControlInput {
                    theta: counts[i] * q,
                    omega: e.omega,
                    ground_speed: e.ground_speed,
                    alpha: e.alpha,
                    theta_ref: th_r,
                    omega_ref: om_r,
                    accel_ref: ac_r,
                },
                tc,
            );
            u_cmd[i] = ctrl[i].voltage;
        }
        // --- record (truth at t, before the new command acts)
        row.clear();
        row.extend_from_slice(&[
            t,
            a_meas,
            th_r,
            om_r,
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
                omega_meas[i],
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
                    o.slip.omega,
                    o.slip.ground_speed,
                    o.slip.alpha,
                    o.slip.alpha_dot,
                    o.slip.disturbance,
                    o.detector.state as u8 as f64,
                    (o.slip.flags | o.detector.flags) as f64,
                ]);
            }
        }
        for c in &ctrl {
            row.extend_from_slice(&[
                c.tracker_torque,
                c.nu,
                c.torque,
                c.s,
                c.beta,
                c.lambda,
                c.w,
                c.bound,
                c.bound_thesis,
                c.flags as f64,
            ]);
        }
        row.push(f64::from(fault_bits));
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
