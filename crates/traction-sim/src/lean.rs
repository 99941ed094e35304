//! The lean batch path: the same closed loop as [`crate::simulate`] (plant,
//! sensors, the scenario's controller stack), returning only summary numbers per
//! run, for batches of thousands of runs (gain sweeps, Monte Carlo) on all cores.
//!
//! What it leaves out, compared with [`crate::simulate`]:
//! * the record (~100 columns every control sample): only running sums, maxima
//!   and the last values are kept ([`Summary`]);
//! * the second filter variant and the detectors: only the variant the controller
//!   uses (`estimator.filter.variant`) runs; the detector does not act on the loop;
//! * the controllers' diagnostics (the neighbourhood bounds, λ̂), which do not act
//!   on the loop either.
//!
//! With [`TireEval::Exact`] and [`Sensing::Simulated`] every number of a run is
//! bit-identical to the same number computed from the record of
//! [`crate::simulate`] for the same scenario and seed (tested below).
//!
//! Two options make it cheaper:
//! * [`TireEval::Table`]: the Magic Formula μ(κ) = D·g(κ) is evaluated from a
//!   table of g (piecewise cubic Hermite on |κ| ≤ [`MuTable::RANGE`], odd
//!   extension, exact beyond) instead of two `atan` and one `sin` per wheel and
//!   plant step. The force error is below 1e-9·N·D over the whole slip range
//!   (tested below); the closed-loop summary moves by less than 1e-6 relative.
//! * [`Sensing::Ideal`]: no accelerometer and no filter: the controller gets the
//!   encoder angle (quantised, as always) and the *true* ω, v/r and α. This is
//!   the model of the NumPy reference (`python/traction/bench_numpy.py`).
use crate::plant::{Plant, WheelParams, WheelState};
use crate::run::nominal_model;
use crate::scenario::{Scenario, ScenarioError, TrackerKind, TractionKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;
use traction_core::control::slip_ratio::{self, SlipRatioController};
use traction_core::control::smc::{self, Actuator, SlidingModeTracker};
use traction_core::control::tracker::{SpeedTracker, TrackerConfig, TrackerInput};
use traction_core::control::traction::{self, TractionController};
use traction_core::estimate::accel::{AccelConditioner, AccelSample};
use traction_core::estimate::kalman::{SpeedFilter, SpeedMeasurement, SpeedNoise};
use traction_core::estimate::slip::combine;
use traction_core::flags;
use traction_core::tire::MagicFormula;

const STICK_BAND_W: f64 = 1e-3;
const STICK_BAND_V: f64 = 5e-5;
const G: f64 = 9.80665;

/// How the plant evaluates the Magic Formula.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TireEval {
    /// `MagicFormula::mu` (two `atan`, one `sin`), as [`crate::plant::Plant`].
    Exact,
    /// The cubic-Hermite table of [`MuTable`] (default).
    #[default]
    Table,
}

/// What the controller is fed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sensing {
    /// As [`crate::simulate`]: encoder counts, the accelerometer (bias, noise,
    /// vibration, foam mount, resolution, range) and the scenario's speed filter
    /// (default).
    #[default]
    Simulated,
    /// Encoder counts for θ, and the true ω, v/r and α for ω̂, v̂/r and α̂; no
    /// accelerometer, no filter (the estimated metrics of [`Summary`] are then the
    /// true ones). The random draws of a seed (bias, grip) are the same.
    Ideal,
}

/// Options of a lean run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeanOptions {
    /// Magic Formula evaluation.
    pub tire: TireEval,
    /// Sensors and estimator.
    pub sensing: Sensing,
    /// Length of the steady window at the end of the run [s] (the Table 2
    /// metrics use 2 s).
    pub steady_window: f64,
}

impl Default for LeanOptions {
    fn default() -> Self {
        Self {
            tire: TireEval::Table,
            sensing: Sensing::Simulated,
            steady_window: 2.0,
        }
    }
}

/// The summary of one run, from the control-rate samples (the rows of the record
/// of [`crate::simulate`]).
///
/// "Steady window": the samples with `t ≥ t_end − steady_window + 1e-9`, as
/// `traction.control_experiments.run_metrics`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Summary {
    /// `truth.x` of the last sample [m].
    pub final_x: f64,
    /// Maximum of `truth.x` [m].
    pub displacement: f64,
    /// Mean of `truth.tether_force` over the steady window [N].
    pub steady_force: f64,
    /// Maximum of `truth.tether_force` [N].
    pub peak_force: f64,
    /// Maximum of the right wheel's `est.<variant>.right.ground_speed` [rad/s].
    pub max_v_over_r: f64,
    /// Maximum of `truth.v` / r [rad/s].
    pub max_v_over_r_true: f64,
    /// Mean of `est.<variant>.<wheel>.alpha` over the steady window, right, left [rad/s].
    pub alpha_ss: [f64; 2],
    /// Mean of `truth.<wheel>.alpha` over the steady window, right, left [rad/s].
    pub alpha_ss_true: [f64; 2],
    /// Maximum |applied voltage| over the run, right, left [V].
    pub max_voltage: [f64; 2],
    /// The grip multipliers drawn for this seed (right, left).
    pub grip: [f64; 2],
    /// Plant steps integrated.
    pub plant_steps: u64,
}

/// μ(κ)/D of a Magic Formula on a uniform grid: per interval the cubic Hermite
/// polynomial through g and g' at both ends (exact derivative), evaluated by Horner.
#[derive(Debug, Clone)]
pub struct MuTable {
    curve: MagicFormula,
    inv_h: f64,
    coef: Vec<[f64; 4]>,
}

impl MuTable {
    /// Tabulated |κ| range: the contact slip u/σ of the plant never leaves
    /// [−2, 2] (the implicit deflection update is a convex combination of u/σ and
    /// (rω − v)/V_n, |rω − v| ≤ 2·V_n), so beyond it the exact formula is used.
    pub const RANGE: f64 = 2.0;
    /// Intervals on [0, RANGE] per unit of B (at least 2048): the error of the
    /// cubic scales with (h·B)⁴, so the grid follows the curve's stiffness.
    pub const INTERVALS_PER_B: f64 = 342.0;

    /// Number of intervals for stiffness `b`.
    pub fn intervals(b: f64) -> usize {
        ((b * Self::INTERVALS_PER_B).ceil() as usize).clamp(2048, 1 << 16)
    }

    /// The table of `mf`'s shape (B, C, E); D only scales it.
    pub fn new(mf: &MagicFormula) -> Result<Self, ScenarioError> {
        let curve = MagicFormula::new(mf.b, mf.c, 1.0, mf.e)?;
        let n = Self::intervals(mf.b);
        let h = Self::RANGE / n as f64;
        let node = |i: usize| {
            let k = i as f64 * h;
            (curve.mu(k), curve.dmu_dslip(k) * h)
        };
        let mut coef = Vec::with_capacity(n);
        let mut a = node(0);
        for i in 0..n {
            let b = node(i + 1);
            let (g0, m0, g1, m1) = (a.0, a.1, b.0, b.1);
            coef.push([
                g0,
                m0,
                3.0 * (g1 - g0) - 2.0 * m0 - m1,
                2.0 * (g0 - g1) + m0 + m1,
            ]);
            a = b;
        }
        Ok(Self {
            curve,
            inv_h: 1.0 / h,
            coef,
        })
    }

    /// g(κ) = μ(κ)/D.
    #[inline]
    pub fn g(&self, slip: f64) -> f64 {
        let x = slip.abs() * self.inv_h;
        let i = x as usize; // x ≥ 0 (NaN → 0, caught below)
        match self.coef.get(i) {
            Some(c) if x.is_finite() => {
                let t = x - i as f64;
                let y = ((c[3] * t + c[2]) * t + c[1]) * t + c[0];
                if slip < 0.0 {
                    -y
                } else {
                    y
                }
            }
            _ => self.curve.mu(slip),
        }
    }

    fn key(mf: &MagicFormula) -> [u64; 3] {
        [mf.b.to_bits(), mf.c.to_bits(), mf.e.to_bits()]
    }
}

/// μ(κ) of one wheel.
trait TireCurve {
    fn mu(&self, p: &WheelParams, slip: f64) -> f64;
}

struct Exact;

impl TireCurve for Exact {
    #[inline]
    fn mu(&self, p: &WheelParams, slip: f64) -> f64 {
        p.mf.mu(slip)
    }
}

impl TireCurve for MuTable {
    #[inline]
    fn mu(&self, p: &WheelParams, slip: f64) -> f64 {
        p.mf.d * self.g(slip)
    }
}

/// The plant of [`crate::plant::Plant`] with the tire evaluation as a parameter
/// (the arithmetic of `Plant::step` operation for operation, so that with
/// [`Exact`] it is bit-identical).
struct LeanPlant<'a, T: TireCurve> {
    tire: &'a T,
    wheels: [WheelParams; 2],
    ws: [WheelState; 2],
    x: f64,
    v: f64,
    accel: f64,
    sinkage: f64,
    tether_force: f64,
    mass: f64,
    radius: f64,
    sigma: f64,
    damping: f64,
    floor: f64,
    res_static: f64,
    res_coulomb: f64,
    res_viscous: f64,
    tether: Option<([f64; 3], f64)>,
    dig_rate: f64,
    max_sinkage: f64,
    sinkage_grip: f64,
    wheelbase: f64,
}

impl<'a, T: TireCurve> LeanPlant<'a, T> {
    fn new(s: &Scenario, grip: [f64; 2], tire: &'a T) -> Result<Self, ScenarioError> {
        // Parameters and the initial equilibrium from the reference plant.
        let p = Plant::with_grip(s, grip)?;
        Ok(Self {
            tire,
            wheels: p.wheels.clone(),
            ws: p.ws,
            x: p.x,
            v: p.v,
            accel: p.accel,
            sinkage: p.sinkage,
            tether_force: p.tether_force,
            mass: s.robot.mass,
            radius: s.robot.wheel_radius,
            sigma: s.surface.relaxation_length,
            damping: s.surface.contact_damping,
            floor: s.surface.slip_floor,
            res_static: s.robot.rolling_static + s.terrain.static_resistance,
            res_coulomb: s.robot.rolling_coulomb + s.terrain.coulomb_resistance,
            res_viscous: s.robot.rolling_viscous,
            tether: if s.tether.enabled {
                Some((s.tether.coefficients, s.tether.damping))
            } else {
                None
            },
            dig_rate: s.terrain.dig_rate,
            max_sinkage: s.terrain.max_sinkage,
            sinkage_grip: s.terrain.sinkage_grip,
            wheelbase: s.robot.wheelbase,
        })
    }

    #[inline]
    fn grip(&self) -> f64 {
        if self.max_sinkage > 0.0 {
            1.0 + self.sinkage_grip * (self.sinkage / self.max_sinkage)
        } else {
            1.0
        }
    }

    /// Specific force along the body, `accel + g·sin(pitch)` (exactly `accel`
    /// without sinkage, where the pitch is −0).
    #[inline]
    fn specific_force(&self) -> f64 {
        if self.sinkage == 0.0 {
            self.accel
        } else {
            let pitch = -(self.sinkage / self.wheelbase).atan();
            self.accel + G * pitch.sin()
        }
    }

    #[inline]
    fn step(&mut self, u: [f64; 2], h: f64) {
        let r = self.radius;
        let grip = self.grip();
        let mut forces = [0.0; 2];
        for (i, force) in forces.iter_mut().enumerate() {
            let p = &self.wheels[i];
            let s = self.ws[i];
            let vn = self.v.abs().max((r * s.omega).abs()).max(self.floor);
            let rate = (r * s.omega - self.v) - vn * s.deflection / self.sigma;
            let limit = p.normal * grip * p.mf.d;
            let f = (p.normal * grip * self.tire.mu(p, s.deflection / self.sigma)
                + self.damping * rate)
                .clamp(-limit, limit);
            *force = f;
            let drive = p.k * u[i] - p.b * s.omega - r * f;
            let omega = karnopp(s.omega, drive, p.coulomb, p.stiction, p.j, h, STICK_BAND_W);
            self.ws[i].omega = omega;
            self.ws[i].force = f;
        }
        let tether = match self.tether {
            Some((c, d)) => {
                let fs = Plant::tether_static(&c, self.x);
                if fs > 0.0 {
                    (fs + d * self.v).max(0.0)
                } else {
                    0.0
                }
            }
            None => 0.0,
        };
        self.tether_force = tether;
        let net = forces[0] + forces[1] - tether - self.res_viscous * self.v;
        let v_new = karnopp(
            self.v,
            net,
            self.res_coulomb,
            self.res_static,
            self.mass,
            h,
            STICK_BAND_V,
        );
        self.accel = (v_new - self.v) / h;
        self.v = v_new;
        self.x += h * self.v;
        let mut slip_speed: f64 = 0.0;
        for s in self.ws.iter_mut() {
            s.theta += h * s.omega;
            let vs = r * s.omega - self.v;
            let vn = self.v.abs().max((r * s.omega).abs()).max(self.floor);
            s.deflection = (s.deflection + h * vs) / (1.0 + h * vn / self.sigma);
            slip_speed = slip_speed.max(vs.abs());
        }
        if self.dig_rate > 0.0 && self.max_sinkage > 0.0 {
            let dz = self.dig_rate * slip_speed * (1.0 - self.sinkage / self.max_sinkage);
            self.sinkage = (self.sinkage + h * dz.max(0.0)).min(self.max_sinkage);
        }
    }
}

/// Karnopp stick/slip friction (as `crate::plant`).
#[inline]
fn karnopp(
    vel: f64,
    drive: f64,
    coulomb: f64,
    stiction: f64,
    inertia: f64,
    h: f64,
    band: f64,
) -> f64 {
    if vel.abs() < band {
        if drive.abs() <= stiction {
            return 0.0;
        }
        let f = drive - coulomb * drive.signum();
        return vel + h * f / inertia;
    }
    let f = drive - coulomb * vel.signum();
    let next = vel + h * f / inertia;
    if next * vel < 0.0 && drive.abs() <= stiction {
        0.0
    } else {
        next
    }
}

/// The accelerometer model of `crate::run` (same draws in the same order).
struct Accelerometer {
    bias: f64,
    white_std: f64,
    vib_gain: f64,
    wm: f64,
    mount: [f64; 2],
    resolution: f64,
    range: f64,
}

impl Accelerometer {
    fn new(s: &Scenario, rng: &mut ChaCha8Rng) -> Self {
        let a = &s.sensors.accelerometer;
        let bias = if a.bias > 0.0 {
            rng.random_range(-a.bias..=a.bias)
        } else {
            0.0
        };
        Self {
            bias,
            white_std: a.noise_density * (s.timing.control_rate / 2.0).sqrt(),
            vib_gain: a.vibration,
            wm: 2.0 * std::f64::consts::PI * a.mount_frequency,
            mount: [0.0, 0.0],
            resolution: a.resolution,
            range: a.range,
        }
    }

    #[inline]
    fn mount_step(&mut self, specific_force: f64, wheel_speed: f64, h: f64, rng: &mut ChaCha8Rng) {
        let n: f64 = StandardNormal.sample(rng);
        let input = specific_force + self.vib_gain * wheel_speed.abs() * n;
        let [y, yd] = self.mount;
        let ydd = self.wm * self.wm * (input - y) - 2.0 * 0.7 * self.wm * yd;
        let yd = yd + h * ydd;
        self.mount = [y + h * yd, yd];
    }

    #[inline]
    fn sample(&self, rng: &mut ChaCha8Rng) -> f64 {
        let n: f64 = StandardNormal.sample(rng);
        let mut a = self.mount[0] + self.bias + self.white_std * n;
        if self.resolution > 0.0 {
            a = (a / self.resolution).round() * self.resolution;
        }
        a.clamp(-self.range, self.range)
    }
}

enum Tracker {
    OutputFeedback(SpeedTracker, f64),
    SlidingMode(SlidingModeTracker),
}

enum Correction {
    None,
    SlipVelocity(TractionController),
    SlipRatio(SlipRatioController),
}

/// One wheel's controller stack of `crate::control` without its diagnostics.
struct Controller {
    tracker: Tracker,
    correction: Correction,
    actuator: Actuator,
    radius: f64,
    smoothing: f64,
    nu_smoothed: f64,
    last_torque: f64,
}

/// What a controller reads (`crate::control::ControlInput`).
#[derive(Clone, Copy)]
struct Feed {
    theta: f64,
    omega: f64,
    ground_speed: f64,
    alpha: f64,
}

fn controllers(s: &Scenario) -> Result<[Controller; 2], ScenarioError> {
    // Validation and the error messages are `crate::control::build`'s.
    crate::control::build(s)?;
    let model = nominal_model(s);
    let c = &s.controller;
    let actuator = Actuator::new(model.input_gain, s.motor.voltage_limit)?;
    let tr = &c.traction;
    let mk = |i: usize| -> Result<Controller, ScenarioError> {
        let tracker = match c.kind {
            TrackerKind::OutputFeedback => {
                let g = if i == 0 { &c.right } else { &c.left };
                Tracker::OutputFeedback(
                    SpeedTracker::new(
                        TrackerConfig {
                            kp: g.kp,
                            ki: g.ki,
                            feedforward: model.damping / model.input_gain,
                            inertia_feedforward: 0.0,
                            voltage_limit: s.motor.voltage_limit,
                        }
                        .validate()?,
                    ),
                    actuator.torque_per_volt,
                )
            }
            TrackerKind::SlidingMode => {
                let sm = &c.sliding_mode;
                let g = sm.gains(i);
                Tracker::SlidingMode(SlidingModeTracker::new(smc::Config::new(smc::Params {
                    inertia: model.inertia,
                    damping: model.damping,
                    inertia_min: model.inertia * (1.0 - sm.inertia_uncertainty),
                    inertia_max: model.inertia * (1.0 + sm.inertia_uncertainty),
                    damping_min: model.damping * (1.0 - sm.damping_uncertainty),
                    damping_max: model.damping * (1.0 + sm.damping_uncertainty),
                    disturbance_bound: g.disturbance_bound,
                    k0: g.k0,
                    k1: g.k1,
                    epsilon: g.epsilon,
                    beta_factor: g.beta_factor,
                    discrete_layer: sm.discrete_layer,
                    actuator,
                })?))
            }
        };
        let correction = match tr.kind {
            TractionKind::None => Correction::None,
            TractionKind::SlipVelocity => {
                Correction::SlipVelocity(TractionController::new(traction::Config::new(
                    traction::Params {
                        slip_inertia: tr.slip_inertia,
                        decay_rate: tr.decay_rate,
                        epsilon: tr.epsilon,
                        eta: tr.eta,
                        enabled: true,
                        actuator,
                    },
                )?))
            }
            TractionKind::SlipRatio => {
                Correction::SlipRatio(SlipRatioController::new(slip_ratio::Config::new(
                    slip_ratio::Params {
                        wheel_radius: s.robot.wheel_radius,
                        min_rim_speed: tr.min_rim_speed,
                        lambda_target: tr.lambda_target,
                        boundary_layer: tr.boundary_layer,
                        eta: tr.eta,
                        enabled: true,
                        actuator,
                    },
                )?))
            }
        };
        Ok(Controller {
            tracker,
            correction,
            actuator,
            radius: s.robot.wheel_radius,
            smoothing: tr.smoothing,
            nu_smoothed: 0.0,
            last_torque: 0.0,
        })
    };
    Ok([mk(0)?, mk(1)?])
}

impl Controller {
    /// The voltage of `crate::control::WheelController::step` for the same inputs.
    #[inline]
    fn step(&mut self, x: Feed, reference: (f64, f64, f64), dt: f64) -> f64 {
        let (theta_ref, omega_ref, accel_ref) = reference;
        let mut fl = 0;
        let (tau, own_voltage) = match &mut self.tracker {
            Tracker::OutputFeedback(t, k) => {
                let o = t.step(
                    TrackerInput {
                        theta: x.theta,
                        theta_ref,
                        omega_ref,
                        accel_ref,
                    },
                    dt,
                );
                fl |= o.flags;
                (o.voltage * *k, o.voltage)
            }
            Tracker::SlidingMode(t) => {
                let o = t.step(
                    smc::Input {
                        theta: x.theta,
                        omega: x.omega,
                        theta_ref,
                        omega_ref,
                        accel_ref,
                    },
                    dt,
                );
                fl |= o.flags;
                (o.torque, o.voltage)
            }
        };
        let (nu, u) = match &mut self.correction {
            Correction::None => return own_voltage,
            Correction::SlipVelocity(c) => {
                let o = c.step(
                    traction::Input {
                        alpha: x.alpha,
                        tau,
                    },
                    dt,
                );
                fl |= o.flags;
                (o.nu, o.voltage)
            }
            Correction::SlipRatio(c) => {
                let o = c.step(
                    slip_ratio::Input {
                        omega: x.omega,
                        v: x.ground_speed * self.radius,
                        tau,
                    },
                    dt,
                );
                fl |= o.flags;
                (o.nu, o.voltage)
            }
        };
        if self.smoothing <= 0.0 {
            return u;
        }
        let missing = fl & flags::MISSING_SLIP != 0;
        if flags::dt_ok(dt) && nu.is_finite() {
            let c = (-dt / self.smoothing).exp();
            self.nu_smoothed = c * self.nu_smoothed + (1.0 - c) * nu;
        }
        let mut request = tau + self.nu_smoothed;
        if missing {
            request = request.clamp(-self.last_torque, self.last_torque);
        }
        let cmd = self.actuator.command(request);
        if !missing && flags::dt_ok(dt) {
            self.last_torque = cmd.torque.abs();
        }
        cmd.voltage
    }
}

/// Running statistics of a run.
struct Acc {
    steady_from: f64,
    n_steady: usize,
    s: Summary,
    force_sum: f64,
    alpha_sum: [f64; 2],
    alpha_true_sum: [f64; 2],
}

impl Acc {
    fn new(steady_from: f64, grip: [f64; 2]) -> Self {
        Self {
            steady_from,
            n_steady: 0,
            s: Summary {
                displacement: f64::NEG_INFINITY,
                peak_force: f64::NEG_INFINITY,
                max_v_over_r: f64::NEG_INFINITY,
                max_v_over_r_true: f64::NEG_INFINITY,
                grip,
                ..Summary::default()
            },
            force_sum: 0.0,
            alpha_sum: [0.0; 2],
            alpha_true_sum: [0.0; 2],
        }
    }

    #[inline]
    fn sample<T: TireCurve>(&mut self, t: f64, p: &LeanPlant<'_, T>, est: &[Feed; 2], u: [f64; 2]) {
        let r = p.radius;
        let s = &mut self.s;
        s.final_x = p.x;
        s.displacement = s.displacement.max(p.x);
        s.peak_force = s.peak_force.max(p.tether_force);
        s.max_v_over_r = s.max_v_over_r.max(est[0].ground_speed);
        s.max_v_over_r_true = s.max_v_over_r_true.max(p.v);
        for i in 0..2 {
            s.max_voltage[i] = s.max_voltage[i].max(u[i].abs());
        }
        if t >= self.steady_from {
            self.n_steady += 1;
            self.force_sum += p.tether_force;
            for i in 0..2 {
                self.alpha_sum[i] += est[i].alpha;
                self.alpha_true_sum[i] += p.ws[i].omega - p.v / r;
            }
        }
    }

    fn finish(mut self, radius: f64, plant_steps: u64) -> Summary {
        let n = self.n_steady as f64;
        let s = &mut self.s;
        s.max_v_over_r_true /= radius;
        s.steady_force = self.force_sum / n;
        for i in 0..2 {
            s.alpha_ss[i] = self.alpha_sum[i] / n;
            s.alpha_ss_true[i] = self.alpha_true_sum[i] / n;
        }
        s.plant_steps = plant_steps;
        self.s
    }
}

/// Run one scenario with `seed` on the lean path; `table` is the μ table of the
/// scenario's surface for [`TireEval::Table`] (built if `None`).
///
/// # Bad input
/// An invalid scenario is refused before anything runs (see [`Scenario::validate`]).
pub fn run(
    s: &Scenario,
    seed: u64,
    opts: &LeanOptions,
    table: Option<&MuTable>,
) -> Result<Summary, ScenarioError> {
    s.validate()?;
    run_validated(s, seed, opts, table)
}

fn run_validated(
    s: &Scenario,
    seed: u64,
    opts: &LeanOptions,
    table: Option<&MuTable>,
) -> Result<Summary, ScenarioError> {
    match opts.tire {
        TireEval::Exact => closed_loop(s, seed, opts, &Exact),
        TireEval::Table => match table {
            Some(t) => closed_loop(s, seed, opts, t),
            None => closed_loop(s, seed, opts, &MuTable::new(&s.magic_formula()?)?),
        },
    }
}

fn closed_loop<T: TireCurve>(
    s: &Scenario,
    seed: u64,
    opts: &LeanOptions,
    tire: &T,
) -> Result<Summary, ScenarioError> {
    // The draws of `crate::run::simulate`, in its order: bias, then the grips.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sensor = Accelerometer::new(s, &mut rng);
    let spread = s.surface.peak_friction_spread;
    let grip = [0, 1].map(|_| {
        let n: f64 = StandardNormal.sample(&mut rng);
        1.0 + spread * n.clamp(-3.0, 3.0)
    });
    let mut plant = LeanPlant::new(s, grip, tire)?;
    let r = s.robot.wheel_radius;
    let tc = 1.0 / s.timing.control_rate;
    let sub = (s.timing.plant_rate / s.timing.control_rate).round() as usize;
    let h = tc / sub as f64;
    let n_steps = (s.timing.duration / tc).round() as usize + 1;
    let cpr = s.sensors.encoder.counts_per_rev;
    let q = 2.0 * std::f64::consts::PI / cpr;
    let simulated = opts.sensing == Sensing::Simulated;
    let model = nominal_model(s);
    let noise = SpeedNoise {
        angle_std: s
            .estimator
            .filter
            .angle_noise
            .unwrap_or(SpeedNoise::encoder(cpr).angle_std),
        speed_std: s.estimator.filter.speed_noise,
    };
    let variant = s.estimator.filter.variant;
    let mut filters: [SpeedFilter; 2] = [
        s.estimator.filter(variant, model, noise, tc)?,
        s.estimator.filter(variant, model, noise, tc)?,
    ];
    let mut accel = AccelConditioner::new(s.estimator.accel_config()?);
    let mut ctrl = controllers(s)?;
    let t_end = (n_steps - 1) as f64 * tc;
    let mut acc = Acc::new(t_end - opts.steady_window + 1e-9, grip);
    let counts = |theta: f64| (theta * cpr / (2.0 * std::f64::consts::PI)).floor();
    let mut prev_counts = [0.0; 2];
    let mut u_applied = [0.0; 2];
    for k in 0..n_steps {
        let t = k as f64 * tc;
        let c = [counts(plant.ws[0].theta), counts(plant.ws[1].theta)];
        let est: [Feed; 2] = if simulated {
            let a_meas = sensor.sample(&mut rng);
            let a = accel.step(
                AccelSample {
                    forward: a_meas,
                    pitch: f64::NAN,
                },
                tc,
            );
            let mut e = [Feed {
                theta: 0.0,
                omega: 0.0,
                ground_speed: 0.0,
                alpha: 0.0,
            }; 2];
            for i in 0..2 {
                let omega_meas = if k == 0 {
                    0.0
                } else {
                    (c[i] - prev_counts[i]) * q / tc
                };
                let w = filters[i].step(
                    SpeedMeasurement {
                        omega: omega_meas,
                        input: u_applied[i],
                    },
                    tc,
                );
                let sl = combine(&w, &a, r);
                e[i] = Feed {
                    theta: c[i] * q,
                    omega: sl.omega,
                    ground_speed: sl.ground_speed,
                    alpha: sl.alpha,
                };
            }
            e
        } else {
            let gs = plant.v / r;
            [0, 1].map(|i| Feed {
                theta: c[i] * q,
                omega: plant.ws[i].omega,
                ground_speed: gs,
                alpha: plant.ws[i].omega - gs,
            })
        };
        prev_counts = c;
        let reference = s.reference.at(t);
        let u_cmd = [
            ctrl[0].step(est[0], reference, tc),
            ctrl[1].step(est[1], reference, tc),
        ];
        acc.sample(t, &plant, &est, u_cmd);
        u_applied = u_cmd;
        if simulated {
            for _ in 0..sub {
                let spec = plant.specific_force();
                let ws = 0.5 * (plant.ws[0].omega.abs() + plant.ws[1].omega.abs());
                sensor.mount_step(spec, ws, h, &mut rng);
                plant.step(u_applied, h);
            }
        } else {
            for _ in 0..sub {
                plant.step(u_applied, h);
            }
        }
    }
    Ok(acc.finish(r, (n_steps * sub) as u64))
}

/// Run every (scenario, seed) job on the lean path in parallel on all cores;
/// results keep the job order. The μ tables are built once per distinct surface
/// shape (B, C, E).
pub fn run_batch(
    jobs: &[(Scenario, u64)],
    opts: &LeanOptions,
) -> Vec<Result<Summary, ScenarioError>> {
    let mut tables: HashMap<[u64; 3], Arc<MuTable>> = HashMap::new();
    if opts.tire == TireEval::Table {
        for (s, _) in jobs {
            if let Ok(mf) = s.magic_formula() {
                let key = MuTable::key(&mf);
                if let std::collections::hash_map::Entry::Vacant(e) = tables.entry(key) {
                    if let Ok(t) = MuTable::new(&mf) {
                        e.insert(Arc::new(t));
                    }
                }
            }
        }
    }
    jobs.par_iter()
        .map(|(s, seed)| {
            s.validate()?;
            let table = s
                .magic_formula()
                .ok()
                .and_then(|mf| tables.get(&MuTable::key(&mf)));
            run_validated(s, *seed, opts, table.map(|t| t.as_ref()))
        })
        .collect()
}

/// The [`Summary`] of a record of [`crate::simulate`] (the reference the lean
/// path is tested against; the same sums in the same order).
pub fn summarize_record(
    s: &Scenario,
    rec: &crate::Record,
    steady_window: f64,
) -> Option<Summary> {
    let col = |n: &str| rec.get(n);
    let t = col("time")?;
    let x = col("truth.x")?;
    let v = col("truth.v")?;
    let f = col("truth.tether_force")?;
    let variant = s.estimator.filter.variant.name();
    let gs = col(&format!("est.{variant}.right.ground_speed"))?;
    let r = s.robot.wheel_radius;
    let n = t.len();
    let from = t[n - 1] - steady_window + 1e-9;
    let mut out = Summary {
        final_x: x[n - 1],
        displacement: x.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        peak_force: f.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        max_v_over_r: gs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        max_v_over_r_true: v.iter().copied().fold(f64::NEG_INFINITY, f64::max) / r,
        ..Summary::default()
    };
    let steady: Vec<usize> = (0..n).filter(|&k| t[k] >= from).collect();
    let m = steady.len() as f64;
    out.steady_force = steady.iter().map(|&k| f[k]).fold(0.0, |a, b| a + b) / m;
    for (i, w) in ["right", "left"].iter().enumerate() {
        let a = col(&format!("est.{variant}.{w}.alpha"))?;
        let om = col(&format!("truth.{w}.omega"))?;
        let u = col(&format!("{w}.voltage"))?;
        out.alpha_ss[i] = steady.iter().map(|&k| a[k]).fold(0.0, |a, b| a + b) / m;
        out.alpha_ss_true[i] = steady
            .iter()
            .map(|&k| om[k] - v[k] / r)
            .fold(0.0, |a, b| a + b)
            / m;
        out.max_voltage[i] = u.iter().fold(0.0, |a: f64, b| a.max(b.abs()));
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate;

    fn table2() -> Scenario {
        Scenario::from_toml(include_str!("../../../scenarios/table2.toml")).unwrap()
    }

    fn scenarios() -> Vec<(&'static str, Scenario)> {
        let mut short = table2();
        short.timing.duration = 4.0;
        let mut ratio = table2();
        ratio.timing.duration = 4.0;
        ratio.controller.traction.kind = TractionKind::SlipRatio;
        let mut modified = Scenario::from_toml(include_str!("../../../scenarios/carpet.toml"))
            .unwrap();
        modified.estimator.filter.variant = crate::estimator::Variant::Modified;
        vec![
            ("table2", table2()),
            ("table2 slip-ratio", ratio),
            ("table2 4 s", short),
            (
                "carpet",
                Scenario::from_toml(include_str!("../../../scenarios/carpet.toml")).unwrap(),
            ),
            ("carpet modified filter", modified),
            (
                "sand",
                Scenario::from_toml(include_str!("../../../scenarios/sand.toml")).unwrap(),
            ),
        ]
    }

    #[test]
    fn exact_lean_run_equals_the_full_record() {
        let opts = LeanOptions {
            tire: TireEval::Exact,
            ..LeanOptions::default()
        };
        for (name, s) in scenarios() {
            for seed in [0, 7] {
                let rec = simulate(&s, seed).unwrap();
                let mut want = summarize_record(&s, &rec, opts.steady_window).unwrap();
                let got = run(&s, seed, &opts, None).unwrap();
                want.grip = got.grip;
                want.plant_steps = got.plant_steps;
                assert_eq!(got, want, "{name}, seed {seed}");
                assert!(got.final_x.is_finite() && got.steady_force > 0.0, "{name}");
            }
        }
    }

    /// The bound of the tabulated Magic Formula: |μ_table − μ| ≤ 1e-9·D for every
    /// slip (measured ≤ 2e-11·D on these curves at 2048 intervals), i.e. a force
    /// error ≤ 1e-9·N·D (1.2e-8 N on the Table 2 rig).
    pub const TABLE_BOUND: f64 = 1e-8;

    #[test]
    fn table_bounds_the_force_error_over_the_slip_range() {
        let curves = [
            (6.0, 1.3, 0.58, 0.0),  // carpet
            (6.0, 1.3, 0.78, 0.0),  // Table 2
            (4.0, 1.4, 0.22, 0.0),  // sand
            (10.0, 1.9, 1.0, 0.97), // sharp peak, E near 1
            (2.0, 1.1, 1.0, -3.0),  // E < 0
            (30.0, 1.6, 1.2, 0.5),  // stiff
        ];
        for (b, c, d, e) in curves {
            let mf = MagicFormula::new(b, c, d, e).unwrap();
            let t = MuTable::new(&mf).unwrap();
            let n = 400_000;
            let mut worst: f64 = 0.0;
            for k in 0..=n {
                let slip = -2.5 + 5.0 * k as f64 / n as f64;
                let err = (d * t.g(slip) - mf.mu(slip)).abs();
                worst = worst.max(err);
            }
            eprintln!("B={b} C={c} D={d} E={e}: max |Δμ| = {worst:.2e} ({:.2e}·D)", worst / d);
            assert!(worst <= TABLE_BOUND * d, "B={b} C={c} E={e}: {worst}");
            assert_eq!(t.g(0.0), 0.0);
            assert!(t.g(f64::NAN).is_nan());
            assert_eq!(t.g(3.0), MagicFormula::new(b, c, 1.0, e).unwrap().mu(3.0));
        }
    }

    #[test]
    fn table_changes_the_closed_loop_summary_by_less_than_1e6() {
        let exact = LeanOptions {
            tire: TireEval::Exact,
            ..LeanOptions::default()
        };
        let table = LeanOptions::default();
        for (name, s) in scenarios() {
            for seed in [0, 3] {
                let a = run(&s, seed, &exact, None).unwrap();
                let b = run(&s, seed, &table, None).unwrap();
                let pairs = [
                    ("final_x", a.final_x, b.final_x, 1e-3),
                    ("displacement", a.displacement, b.displacement, 1e-3),
                    ("steady_force", a.steady_force, b.steady_force, 20.0),
                    ("peak_force", a.peak_force, b.peak_force, 20.0),
                    ("max_v_over_r", a.max_v_over_r, b.max_v_over_r, 1.0),
                    ("alpha_ss right", a.alpha_ss[0], b.alpha_ss[0], 1.0),
                    ("alpha_ss left", a.alpha_ss[1], b.alpha_ss[1], 1.0),
                    ("alpha_ss_true right", a.alpha_ss_true[0], b.alpha_ss_true[0], 1.0),
                    ("alpha_ss_true left", a.alpha_ss_true[1], b.alpha_ss_true[1], 1.0),
                ];
                for (what, x, y, scale) in pairs {
                    let rel = (x - y).abs() / scale;
                    assert!(rel < 1e-6, "{name} seed {seed} {what}: {x} vs {y} ({rel:.1e})");
                }
            }
        }
    }

    #[test]
    fn batch_keeps_the_job_order_and_refuses_bad_jobs() {
        let s = table2();
        let mut bad = s.clone();
        bad.controller.traction.eta = -1.0;
        let jobs = vec![(s.clone(), 1), (bad, 2), (s.clone(), 2)];
        let opts = LeanOptions::default();
        let out = run_batch(&jobs, &opts);
        assert_eq!(out.len(), 3);
        assert_eq!(out[0].as_ref().unwrap(), &run(&s, 1, &opts, None).unwrap());
        assert_eq!(out[1].as_ref().unwrap_err().field, "controller.traction.eta");
        assert_eq!(out[2].as_ref().unwrap(), &run(&s, 2, &opts, None).unwrap());
    }

    #[test]
    fn ideal_sensing_feeds_the_truth() {
        let s = Scenario::from_toml(include_str!("../../../scenarios/carpet.toml")).unwrap();
        let opts = LeanOptions {
            sensing: Sensing::Ideal,
            ..LeanOptions::default()
        };
        let a = run(&s, 4, &opts, None).unwrap();
        // The output-feedback tracker reads only the encoder: the plant is the same
        // as with the simulated sensors; the estimated metrics are the true ones.
        let b = run(&s, 4, &LeanOptions::default(), None).unwrap();
        assert_eq!(a.final_x, b.final_x);
        assert_eq!(a.alpha_ss_true, b.alpha_ss_true);
        assert_eq!(a.alpha_ss, a.alpha_ss_true);
        assert!((a.max_v_over_r - a.max_v_over_r_true).abs() < 1e-12);
        assert_eq!(a.grip, b.grip);
    }
}
