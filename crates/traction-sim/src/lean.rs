//! The lean batch path: the same closed loop as [`crate::simulate`] (plant,
//! sensors, the scenario's controller stack), returning only summary numbers per
//! run, for batches of thousands of runs (gain sweeps, Monte Carlo) on all cores.
//!
//! The controller side of every run is each wheel's core
//! [`traction_core::pipeline::Pipeline`], configured as in
//! [`crate::simulate`] ([`crate::chain::pipeline_config`]): the same chain the C ABI
//! and the log analysis run. What the lean path leaves out, compared with
//! [`crate::simulate`]:
//! * the record (~100 columns every control sample): only running sums, maxima
//!   and the last values are kept ([`Summary`]);
//! * the second filter variant: only the pipeline of the variant the controller
//!   uses (`estimator.filter.variant`) runs;
//! * the diagnostics that do not act on the loop (the neighbourhood bounds, λ̂;
//!   the bound's golden-section search was 75 % of the time of `simulate` on the
//!   Table 2 rig).
//!
//! With [`Engine::Reference`] and [`TireEval::Exact`] every number of a run is
//! bit-identical to the same number computed from the record of
//! [`crate::simulate`] for the same scenario and seed (tested below).
//!
//! The defaults make it cheaper, each within a tested tolerance:
//! * [`TireEval::Table`]: μ(κ) = D·g(κ) from a table of g (piecewise cubic
//!   Hermite with the exact derivative, |κ| ≤ [`MuTable::RANGE`], odd extension,
//!   exact beyond) instead of two `atan` and one `sin` per wheel and plant step:
//!   |Δμ| ≤ 1e-9·D over the whole slip range, i.e. a force error ≤ 1e-9·N·D;
//! * [`Engine::Lanes`]: [`LANES`] runs stepped side by side (structure of arrays,
//!   branch-free Karnopp and tether, reciprocals precomputed), which the compiler
//!   vectorises and the processor overlaps;
//! * together they move the closed-loop summary by less than 1e-6 (relative to
//!   the scale of each number, tested below).
//!
//! [`Sensing::Ideal`] configures the pipeline without the accelerometer and the
//! filter (a measured speed, `filter.variant = "none"`, an external ground
//! velocity): the controller gets the encoder angle (quantised, as always) and the
//! *true* ω, v/r and α. This is the model of the NumPy reference
//! (`python/traction/bench_numpy.py`).
use crate::chain::pipeline_config;
use crate::plant::{Exact, Plant, TireCurve, WheelParams};
use crate::run::{sample_input, Sensors};
use crate::scenario::{Scenario, ScenarioError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;
use traction_core::estimate::kalman::FilterVariant;
use traction_core::pipeline::{Pipeline, PipelineInput, SpeedSource, VelocitySource};
use traction_core::tire::MagicFormula;

const STICK_BAND_W: f64 = 1e-3;
const STICK_BAND_V: f64 = 5e-5;
const G: f64 = 9.80665;
/// 1.5·2^52: adding it rounds a double below 2^51 to an integer.
const MAGIC: f64 = 6_755_399_441_055_744.0;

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

/// How the plant is stepped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Engine {
    /// One run at a time with the arithmetic of [`crate::plant::Plant::step`],
    /// operation for operation (with [`TireEval::Exact`] bit-identical to
    /// [`crate::simulate`]).
    Reference,
    /// [`LANES`] runs side by side, branch-free, with the reciprocals of σ, J, m
    /// precomputed (default): the same equations, rounded differently.
    #[default]
    Lanes,
}

/// Options of a lean run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeanOptions {
    /// Plant stepping.
    pub engine: Engine,
    /// Magic Formula evaluation.
    pub tire: TireEval,
    /// Sensors and estimator.
    pub sensing: Sensing,
    /// Length of the steady window at the end of the run \[s\] (the Table 2
    /// metrics use 2 s).
    pub steady_window: f64,
}

impl Default for LeanOptions {
    fn default() -> Self {
        Self {
            engine: Engine::Lanes,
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
    /// `truth.x` of the last sample \[m\].
    pub final_x: f64,
    /// Maximum of `truth.x` \[m\].
    pub displacement: f64,
    /// Mean of `truth.tether_force` over the steady window \[N\].
    pub steady_force: f64,
    /// Maximum of `truth.tether_force` \[N\].
    pub peak_force: f64,
    /// Maximum of the right wheel's `est.<variant>.right.ground_speed` [rad/s].
    pub max_v_over_r: f64,
    /// Maximum of `truth.v` / r [rad/s].
    pub max_v_over_r_true: f64,
    /// Mean of `est.<variant>.<wheel>.alpha` over the steady window, right, left [rad/s].
    pub alpha_ss: [f64; 2],
    /// Mean of `truth.<wheel>.alpha` over the steady window, right, left [rad/s].
    pub alpha_ss_true: [f64; 2],
    /// Maximum |applied voltage| over the run, right, left \[V\].
    pub max_voltage: [f64; 2],
    /// Total variation of the applied voltage over the control samples,
    /// Σ_{k≥1} |u_k − u_{k−1}|, right, left \[V\] (the actuator effort's chatter:
    /// `np.sum(np.abs(np.diff(r["<wheel>.voltage"])))` of the record).
    pub effort_tv: [f64; 2],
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
    n: f64,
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
            n: n as f64,
            coef,
        })
    }

    /// g(κ) = μ(κ)/D.
    #[inline]
    pub fn g(&self, slip: f64) -> f64 {
        let x = slip.abs() * self.inv_h;
        if x < self.n {
            // floor(x) for 0 ≤ x < 2^31 without a float → integer conversion:
            // x + 1.5·2^52 rounds x to the nearest integer, which sits in the low
            // bits of the sum; one less if that rounded up.
            let r = x + MAGIC;
            let near = r - MAGIC;
            let up = near > x;
            let i = (r.to_bits() as u32).wrapping_sub(up as u32) as usize;
            let t = x - if up { near - 1.0 } else { near };
            let c = &self.coef[i];
            let y = ((c[3] * t + c[2]) * t + c[1]) * t + c[0];
            if slip < 0.0 {
                -y
            } else {
                y
            }
        } else {
            self.curve.mu(slip)
        }
    }

    fn key(mf: &MagicFormula) -> [u64; 3] {
        [mf.b.to_bits(), mf.c.to_bits(), mf.e.to_bits()]
    }
}

impl TireCurve for MuTable {
    #[inline]
    fn mu(&self, p: &WheelParams, slip: f64) -> f64 {
        p.mf.d * self.g(slip)
    }
}

/// The truth a control sample sees (the plant state at the sample).
#[derive(Clone, Copy)]
struct Truth {
    theta: [f64; 2],
    omega: [f64; 2],
    x: f64,
    v: f64,
    tether_force: f64,
}

/// Running statistics of a run.
struct Acc {
    steady_from: f64,
    n_steady: usize,
    s: Summary,
    force_sum: f64,
    alpha_sum: [f64; 2],
    alpha_true_sum: [f64; 2],
    /// The previous sample's voltages (NaN before the first sample: no difference).
    last_u: [f64; 2],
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
            last_u: [f64::NAN; 2],
        }
    }

    /// One control sample: the truth, the right wheel's v̂/r, each wheel's α̂ and
    /// voltage.
    #[inline]
    #[allow(clippy::needless_range_loop)]
    fn sample(
        &mut self,
        t: f64,
        p: &Truth,
        r: f64,
        ground_speed: f64,
        alpha: [f64; 2],
        u: [f64; 2],
    ) {
        let s = &mut self.s;
        s.final_x = p.x;
        s.displacement = s.displacement.max(p.x);
        s.peak_force = s.peak_force.max(p.tether_force);
        s.max_v_over_r = s.max_v_over_r.max(ground_speed);
        s.max_v_over_r_true = s.max_v_over_r_true.max(p.v);
        for i in 0..2 {
            s.max_voltage[i] = s.max_voltage[i].max(u[i].abs());
            // The voltage is always finite (the pipeline's guard): NaN only before
            // the first sample.
            if !self.last_u[i].is_nan() {
                s.effort_tv[i] += (u[i] - self.last_u[i]).abs();
            }
            self.last_u[i] = u[i];
        }
        if t >= self.steady_from {
            self.n_steady += 1;
            self.force_sum += p.tether_force;
            for i in 0..2 {
                self.alpha_sum[i] += alpha[i];
                self.alpha_true_sum[i] += p.omega[i] - p.v / r;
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

/// Timing of a run: control period, plant sub-steps per control step, plant
/// step, control samples.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Timing {
    tc: f64,
    sub: usize,
    h: f64,
    n_steps: usize,
}

impl Timing {
    fn of(s: &Scenario) -> Self {
        let tc = 1.0 / s.timing.control_rate;
        let sub = (s.timing.plant_rate / s.timing.control_rate).round() as usize;
        Self {
            tc,
            sub,
            h: tc / sub as f64,
            n_steps: (s.timing.duration / tc).round() as usize + 1,
        }
    }

    fn key(&self) -> [u64; 4] {
        [
            self.tc.to_bits(),
            self.sub as u64,
            self.h.to_bits(),
            self.n_steps as u64,
        ]
    }
}

/// What every run of one scenario shares: validated once, copied per run.
#[derive(Clone)]
struct Prepared {
    timing: Timing,
    /// Each wheel's pipeline at rest, for the options' sensing.
    pipelines: [Pipeline; 2],
    mf: MagicFormula,
    peak_slip: f64,
}

impl Prepared {
    /// Everything but the random draws (`s` validated by the caller).
    fn new(s: &Scenario, sensing: Sensing) -> Result<Self, ScenarioError> {
        // The lean loop steps the per-wheel pipelines: the rig's estimator with
        // imu = "forward_axis" (crate::run steps the same through its Vehicle).
        if crate::chain::vehicle_params(s)?.imu != traction_core::vehicle::ImuKind::ForwardAxis {
            return Err(ScenarioError {
                field: "estimator.vehicle.imu".into(),
                message: "\"three_axis\" is not modelled by the lean batch (it runs the thesis's \
                          per-wheel pipelines); use simulate"
                    .into(),
            });
        }
        let mf = s.magic_formula()?;
        let pipeline = |i: usize| -> Result<Pipeline, ScenarioError> {
            let mut cfg = pipeline_config(s, i)?;
            if sensing == Sensing::Ideal {
                cfg.speed_source = SpeedSource::Measured;
                cfg.filter.variant = FilterVariant::None;
                cfg.velocity_source = VelocitySource::External;
            }
            Ok(Pipeline::new(cfg)?)
        };
        Ok(Self {
            timing: Timing::of(s),
            pipelines: [pipeline(0)?, pipeline(1)?],
            peak_slip: mf.peak_slip(),
            mf,
        })
    }
}

/// Everything of a run but the plant: random draws, sensors, the pipelines, the
/// statistics.
struct Loop<'s> {
    s: &'s Scenario,
    rng: ChaCha8Rng,
    /// The sensor models of `crate::run` (same draws in the same order).
    sensor: Sensors,
    grip: [f64; 2],
    pipelines: [Pipeline; 2],
    acc: Acc,
    timing: Timing,
    cpr: f64,
    simulated: bool,
}

impl<'s> Loop<'s> {
    fn new(
        s: &'s Scenario,
        prep: &Prepared,
        seed: u64,
        opts: &LeanOptions,
    ) -> Result<Self, ScenarioError> {
        // The draws of `crate::run::simulate`, in its order: bias, then the grips.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sensor = Sensors::new(s, &mut rng);
        let spread = s.surface.peak_friction_spread;
        let grip = [0, 1].map(|_| {
            let n: f64 = StandardNormal.sample(&mut rng);
            1.0 + spread * n.clamp(-3.0, 3.0)
        });
        let timing = prep.timing;
        let t_end = (timing.n_steps - 1) as f64 * timing.tc;
        Ok(Self {
            s,
            rng,
            sensor,
            grip,
            pipelines: prep.pipelines,
            acc: Acc::new(t_end - opts.steady_window + 1e-9, grip),
            timing,
            cpr: s.sensors.encoder.counts_per_rev,
            simulated: opts.sensing == Sensing::Simulated,
        })
    }

    /// Control sample `k` (the body of `crate::run::simulate`'s loop up to the
    /// zero-order hold): returns the voltages to hold over the next interval.
    #[inline]
    fn control(&mut self, k: usize, p: &Truth) -> [f64; 2] {
        let tc = self.timing.tc;
        let r = self.s.robot.wheel_radius;
        let t = k as f64 * tc;
        let cpr = self.cpr;
        let reference = self.s.reference.at(t);
        let a_meas = if self.simulated {
            self.sensor.accel_sample(&mut self.rng)
        } else {
            f64::NAN
        };
        let mut u = [0.0; 2];
        let mut alpha = [0.0; 2];
        let mut ground_speed = 0.0;
        for i in 0..2 {
            let counts = (p.theta[i] * cpr / (2.0 * std::f64::consts::PI)).floor();
            let x = sample_input(counts, a_meas, reference);
            let x = if self.simulated {
                x
            } else {
                PipelineInput {
                    speed: p.omega[i],
                    velocity: p.v,
                    ..x
                }
            };
            let o = self.pipelines[i].step(x, tc);
            u[i] = o.voltage;
            alpha[i] = o.alpha;
            if i == 0 {
                ground_speed = o.ground_speed;
            }
        }
        self.acc.sample(t, p, r, ground_speed, alpha, u);
        u
    }

    /// One plant step of the accelerometer's foam mount (simulated sensing only).
    #[inline]
    fn mount(&mut self, specific_force: f64, omega: [f64; 2], h: f64) {
        let ws = 0.5 * (omega[0].abs() + omega[1].abs());
        self.sensor.mount_step(specific_force, ws, h, &mut self.rng);
    }

    fn finish(self) -> Summary {
        let t = self.timing;
        self.acc
            .finish(self.s.robot.wheel_radius, (t.n_steps * t.sub) as u64)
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
    let prep = Prepared::new(s, opts.sensing)?;
    let own;
    let table = match (opts.tire, table) {
        (TireEval::Table, None) => {
            own = MuTable::new(&prep.mf)?;
            Some(&own)
        }
        (_, t) => t,
    };
    run_prepared(s, &prep, seed, opts, table)
}

fn run_prepared(
    s: &Scenario,
    prep: &Prepared,
    seed: u64,
    opts: &LeanOptions,
    table: Option<&MuTable>,
) -> Result<Summary, ScenarioError> {
    match opts.engine {
        Engine::Reference => match (opts.tire, table) {
            (TireEval::Table, Some(t)) => reference_loop(s, prep, seed, opts, t),
            _ => reference_loop(s, prep, seed, opts, &Exact),
        },
        Engine::Lanes => {
            let out = match (opts.tire, table) {
                (TireEval::Table, Some(t)) => lanes_loop::<MuTable, 1>(&[(s, prep, seed)], opts, t),
                _ => lanes_loop::<Exact, 1>(&[(s, prep, seed)], opts, &Exact),
            }?;
            Ok(out[0])
        }
    }
}

/// The closed loop on [`Plant`] with the tire curve `tire`.
fn reference_loop<T: TireCurve>(
    s: &Scenario,
    prep: &Prepared,
    seed: u64,
    opts: &LeanOptions,
    tire: &T,
) -> Result<Summary, ScenarioError> {
    let mut lp = Loop::new(s, prep, seed, opts)?;
    let mut plant = Plant::with_grip(s, lp.grip)?;
    let Timing {
        sub, h, n_steps, ..
    } = lp.timing;
    for k in 0..n_steps {
        let truth = Truth {
            theta: [plant.ws[0].theta, plant.ws[1].theta],
            omega: [plant.ws[0].omega, plant.ws[1].omega],
            x: plant.x,
            v: plant.v,
            tether_force: plant.tether_force,
        };
        let u = lp.control(k, &truth);
        for _ in 0..sub {
            if lp.simulated {
                let spec = plant.specific_force();
                lp.mount(spec, [plant.ws[0].omega, plant.ws[1].omega], h);
            }
            plant.step_with(tire, u, h);
        }
    }
    Ok(lp.finish())
}

/// `a > b ? a : b` (one `maxsd`; the operands are never NaN here).
#[inline(always)]
fn max2(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// `a < b ? a : b` (one `minsd`).
#[inline(always)]
fn min2(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// μ of a wheel in [`Lanes`]: tabulated (`D·g(κ)`) or exact.
trait LaneTire {
    fn mu(&self, mf: &MagicFormula, slip: f64) -> f64;
}

impl LaneTire for MuTable {
    #[inline(always)]
    fn mu(&self, mf: &MagicFormula, slip: f64) -> f64 {
        mf.d * self.g(slip)
    }
}

impl LaneTire for Exact {
    #[inline(always)]
    fn mu(&self, mf: &MagicFormula, slip: f64) -> f64 {
        mf.mu(slip)
    }
}

/// The parameters and initial state of one wheel for a grip draw (the formulas
/// of `Plant::with_grip`; the preload's deflection by bisection on the lane's μ).
struct WheelInit {
    k: f64,
    b: f64,
    j: f64,
    coulomb: f64,
    stiction: f64,
    normal: f64,
    mf: MagicFormula,
    deflection: f64,
}

fn wheel_init<T: LaneTire>(
    s: &Scenario,
    prep: &Prepared,
    grip: [f64; 2],
    tire: &T,
) -> Result<[WheelInit; 2], ScenarioError> {
    let m = &s.motor;
    let mm = &s.mismatch;
    let load = s.robot.mass * G * s.robot.drive_load_fraction / 2.0;
    let base = prep.mf;
    let wheel =
        |k_rel: f64, f_rel: f64, n_rel: f64, d_rel: f64| -> Result<WheelInit, ScenarioError> {
            let k = m.torque_per_volt * (1.0 + k_rel);
            Ok(WheelInit {
                k,
                b: m.viscous + k * m.back_emf,
                j: m.inertia,
                coulomb: m.coulomb * (1.0 + f_rel) + s.terrain.wheel_coulomb_resistance,
                stiction: m.stiction * (1.0 + f_rel) + s.terrain.wheel_static_resistance,
                normal: load * (1.0 + n_rel),
                mf: MagicFormula::new(base.b, base.c, base.d * (1.0 + d_rel), base.e)?,
                deflection: 0.0,
            })
        };
    let mut w = [
        wheel(0.0, 0.0, 0.0, grip[0] - 1.0)?,
        wheel(
            mm.torque_per_volt,
            mm.friction,
            mm.normal_load,
            (1.0 + mm.peak_friction) * grip[1] - 1.0,
        )?,
    ];
    let preload = if s.tether.enabled {
        Plant::tether_static(&s.tether.coefficients, 0.0)
    } else {
        0.0
    };
    let total = w[0].normal + w[1].normal;
    let hi0 = if prep.peak_slip.is_finite() {
        prep.peak_slip
    } else {
        10.0
    };
    // velocity-strengthening friction at standstill: φ = φ₀, μ_eff(κ) = φ₀·μ(κ/φ₀)
    let phi0 = s.velocity_strengthening().0;
    for p in w.iter_mut() {
        let mu = preload * p.normal / total / (p.normal * phi0);
        let kappa = if mu <= 0.0 {
            0.0
        } else if tire.mu(&p.mf, hi0) <= mu {
            hi0
        } else {
            let (mut lo, mut hi) = (0.0, hi0);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if tire.mu(&p.mf, mid) < mu {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        };
        p.deflection = (phi0 * kappa) * s.surface.relaxation_length;
    }
    Ok(w)
}

/// `L` plants side by side (structure of arrays), stepped together so that the
/// independent runs fill the processor's pipelines: branch-free Karnopp and
/// tether, the reciprocals of σ, J, m and h precomputed, μ from the table (or
/// exact). Lane `l` computes exactly what it would compute alone.
struct Lanes<'t, T: LaneTire, const L: usize> {
    tire: &'t T,
    mf: [[MagicFormula; 2]; L],
    // per wheel and lane
    k: [[f64; L]; 2],
    b: [[f64; L]; 2],
    h_over_j: [[f64; L]; 2],
    coulomb: [[f64; L]; 2],
    stiction: [[f64; L]; 2],
    normal: [[f64; L]; 2],
    peak: [[f64; L]; 2],
    theta: [[f64; L]; 2],
    omega: [[f64; L]; 2],
    deflection: [[f64; L]; 2],
    // per lane
    radius: [f64; L],
    inv_sigma: [f64; L],
    h_over_sigma: [f64; L],
    damping: [f64; L],
    floor: [f64; L],
    phi0: [f64; L],
    sliding_speed: [f64; L],
    res_static: [f64; L],
    res_coulomb: [f64; L],
    res_viscous: [f64; L],
    h_over_m: [f64; L],
    c0: [f64; L],
    c1: [f64; L],
    c2: [f64; L],
    x_vertex: [f64; L],
    tether_damping: [f64; L],
    dig_rate: [f64; L],
    max_sinkage: [f64; L],
    inv_max_sinkage: [f64; L],
    sinkage_grip: [f64; L],
    wheelbase: [f64; L],
    x: [f64; L],
    v: [f64; L],
    accel: [f64; L],
    sinkage: [f64; L],
    tether_force: [f64; L],
}

/// Karnopp stick/slip, branch-free (the same cases as [`karnopp`]; `h_over_inertia`
/// premultiplied).
#[inline(always)]
fn karnopp_bf(
    vel: f64,
    drive: f64,
    coulomb: f64,
    stiction: f64,
    h_over_inertia: f64,
    band: f64,
) -> f64 {
    let in_band = vel.abs() < band;
    let dir = if in_band { drive } else { vel };
    let f = drive - coulomb * 1f64.copysign(dir);
    let next = vel + f * h_over_inertia;
    let weak = drive.abs() <= stiction;
    if weak & (in_band | (next * vel < 0.0)) {
        0.0
    } else {
        next
    }
}

impl<'t, T: LaneTire, const L: usize> Lanes<'t, T, L> {
    fn new(scen: [&Scenario; L], wheels: &[[WheelInit; 2]; L], tire: &'t T, h: f64) -> Self {
        let per_wheel = |f: &dyn Fn(&WheelInit) -> f64| {
            [0, 1].map(|i| std::array::from_fn(|l| f(&wheels[l][i])))
        };
        let lane =
            |f: &dyn Fn(&Scenario) -> f64| -> [f64; L] { std::array::from_fn(|l| f(scen[l])) };
        let tether = |s: &Scenario, i: usize| {
            if s.tether.enabled {
                s.tether.coefficients[i]
            } else {
                0.0
            }
        };
        let preload = lane(&|s| {
            if s.tether.enabled {
                Plant::tether_static(&s.tether.coefficients, 0.0)
            } else {
                0.0
            }
        });
        Self {
            tire,
            mf: std::array::from_fn(|l| [wheels[l][0].mf, wheels[l][1].mf]),
            k: per_wheel(&|p| p.k),
            b: per_wheel(&|p| p.b),
            h_over_j: per_wheel(&|p| h / p.j),
            coulomb: per_wheel(&|p| p.coulomb),
            stiction: per_wheel(&|p| p.stiction),
            normal: per_wheel(&|p| p.normal),
            peak: per_wheel(&|p| p.mf.d),
            theta: [[0.0; L]; 2],
            omega: [[0.0; L]; 2],
            deflection: per_wheel(&|p| p.deflection),
            radius: lane(&|s| s.robot.wheel_radius),
            inv_sigma: lane(&|s| 1.0 / s.surface.relaxation_length),
            h_over_sigma: lane(&|s| h / s.surface.relaxation_length),
            damping: lane(&|s| s.surface.contact_damping),
            floor: lane(&|s| s.surface.slip_floor),
            phi0: lane(&|s| s.velocity_strengthening().0),
            sliding_speed: lane(&|s| s.velocity_strengthening().1),
            res_static: lane(&|s| s.robot.rolling_static + s.terrain.static_resistance),
            res_coulomb: lane(&|s| s.robot.rolling_coulomb + s.terrain.coulomb_resistance),
            res_viscous: lane(&|s| s.robot.rolling_viscous),
            h_over_m: lane(&|s| h / s.robot.mass),
            c0: lane(&|s| tether(s, 0)),
            c1: lane(&|s| tether(s, 1)),
            c2: lane(&|s| tether(s, 2)),
            x_vertex: lane(&|s| {
                let [_, c1, c2] = s.tether.coefficients;
                let vertex = -c1 / (2.0 * c2);
                if s.tether.enabled && c2 < 0.0 && vertex > 0.0 {
                    vertex
                } else {
                    f64::INFINITY
                }
            }),
            tether_damping: lane(&|s| {
                if s.tether.enabled {
                    s.tether.damping
                } else {
                    0.0
                }
            }),
            dig_rate: lane(&|s| {
                if s.terrain.max_sinkage > 0.0 {
                    s.terrain.dig_rate
                } else {
                    0.0
                }
            }),
            max_sinkage: lane(&|s| s.terrain.max_sinkage),
            inv_max_sinkage: lane(&|s| {
                if s.terrain.max_sinkage > 0.0 {
                    1.0 / s.terrain.max_sinkage
                } else {
                    0.0
                }
            }),
            sinkage_grip: lane(&|s| s.terrain.sinkage_grip),
            wheelbase: lane(&|s| s.robot.wheelbase),
            x: [0.0; L],
            v: [0.0; L],
            accel: [0.0; L],
            sinkage: [0.0; L],
            tether_force: preload,
        }
    }

    fn truth(&self, l: usize) -> Truth {
        Truth {
            theta: [self.theta[0][l], self.theta[1][l]],
            omega: [self.omega[0][l], self.omega[1][l]],
            x: self.x[l],
            v: self.v[l],
            tether_force: self.tether_force[l],
        }
    }

    #[inline]
    fn specific_force(&self, l: usize) -> f64 {
        if self.sinkage[l] == 0.0 {
            self.accel[l]
        } else {
            let pitch = -(self.sinkage[l] / self.wheelbase[l]).atan();
            self.accel[l] + G * pitch.sin()
        }
    }

    /// One plant step of every lane with voltages `u[l]`. Kept out of line (one
    /// call per `LANES` plant steps) so that a profile shows it on its own.
    ///
    /// On x86-64 with AVX2 (detected once, at run time) the same body is compiled
    /// with AVX2 enabled: the lane loops vectorise 4 wide instead of 2, also in the
    /// Python extension, which is built for baseline x86-64. The results are the
    /// same bits (Rust does not contract a·b + c into an FMA; the tests compare the
    /// lean runs with `simulate` bit for bit on this machine, which has AVX2).
    #[inline(never)]
    fn step(&mut self, u: &[[f64; 2]; L], h: f64) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above (the detection is
            // cached by std: one load and a test).
            #[allow(unsafe_code)]
            return unsafe { self.step_avx2(u, h) };
        }
        self.step_body(u, h)
    }

    /// [`Self::step`] compiled with AVX2.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    unsafe fn step_avx2(&mut self, u: &[[f64; 2]; L], h: f64) {
        self.step_body(u, h)
    }

    #[inline(always)]
    // Index loops over the lanes of several arrays at once: the shape the
    // vectoriser wants.
    #[allow(clippy::needless_range_loop)]
    fn step_body(&mut self, u: &[[f64; 2]; L], h: f64) {
        let inv_h = 1.0 / h;
        let mut grip = [0.0; L];
        for l in 0..L {
            grip[l] = 1.0 + self.sinkage_grip[l] * (self.sinkage[l] * self.inv_max_sinkage[l]);
        }
        let mut force = [[0.0; L]; 2];
        for i in 0..2 {
            // Velocity-strengthening friction (plant.rs): μ_eff = φ·μ(κ/φ), φ in its
            // own branch-free lane loop, so that it vectorises.
            let mut phi = [0.0; L];
            for l in 0..L {
                let vs = self.radius[l] * self.omega[i][l] - self.v[l];
                phi[l] = crate::plant::sliding_factor(self.phi0[l], vs, self.sliding_speed[l]);
            }
            let mut mu = [0.0; L];
            for l in 0..L {
                let slip = self.deflection[i][l] * self.inv_sigma[l];
                mu[l] = phi[l] * self.tire.mu(&self.mf[l][i], slip / phi[l]);
            }
            for l in 0..L {
                let rw = self.radius[l] * self.omega[i][l];
                let vn = max2(max2(self.v[l].abs(), rw.abs()), self.floor[l]);
                let rate = (rw - self.v[l]) - vn * (self.deflection[i][l] * self.inv_sigma[l]);
                let ng = self.normal[i][l] * grip[l];
                let limit = ng * self.peak[i][l];
                let f = min2(max2(ng * mu[l] + self.damping[l] * rate, -limit), limit);
                force[i][l] = f;
                let drive =
                    self.k[i][l] * u[l][i] - self.b[i][l] * self.omega[i][l] - self.radius[l] * f;
                self.omega[i][l] = karnopp_bf(
                    self.omega[i][l],
                    drive,
                    self.coulomb[i][l],
                    self.stiction[i][l],
                    self.h_over_j[i][l],
                    STICK_BAND_W,
                );
            }
        }
        for l in 0..L {
            let x = self.x[l];
            let xc = min2(x, self.x_vertex[l]);
            let fs = max2(self.c0[l] + self.c1[l] * xc + self.c2[l] * xc * xc, 0.0);
            let pull = max2(fs + self.tether_damping[l] * self.v[l], 0.0);
            let tether = if fs > 0.0 { pull } else { 0.0 };
            self.tether_force[l] = tether;
            let net = force[0][l] + force[1][l] - tether - self.res_viscous[l] * self.v[l];
            let v_new = karnopp_bf(
                self.v[l],
                net,
                self.res_coulomb[l],
                self.res_static[l],
                self.h_over_m[l],
                STICK_BAND_V,
            );
            self.accel[l] = (v_new - self.v[l]) * inv_h;
            self.v[l] = v_new;
            self.x[l] = x + h * v_new;
        }
        let mut slip_speed = [0.0f64; L];
        for i in 0..2 {
            for l in 0..L {
                let om = self.omega[i][l];
                self.theta[i][l] += h * om;
                let rw = self.radius[l] * om;
                let vs = rw - self.v[l];
                let vn = max2(max2(self.v[l].abs(), rw.abs()), self.floor[l]);
                self.deflection[i][l] =
                    (self.deflection[i][l] + h * vs) / (1.0 + self.h_over_sigma[l] * vn);
                slip_speed[l] = max2(slip_speed[l], vs.abs());
            }
        }
        for l in 0..L {
            let dz = self.dig_rate[l]
                * slip_speed[l]
                * (1.0 - self.sinkage[l] * self.inv_max_sinkage[l]);
            self.sinkage[l] = min2(self.sinkage[l] + h * max2(dz, 0.0), self.max_sinkage[l]);
        }
    }
}

/// `L` runs of the same timing in lock step on [`Lanes`].
fn lanes_loop<T: LaneTire, const L: usize>(
    jobs: &[(&Scenario, &Prepared, u64); L],
    opts: &LeanOptions,
    tire: &T,
) -> Result<[Summary; L], ScenarioError> {
    let mut loops = Vec::with_capacity(L);
    let mut wheels = Vec::with_capacity(L);
    for (s, prep, seed) in jobs.iter() {
        let lp = Loop::new(s, prep, *seed, opts)?;
        wheels.push(wheel_init(s, prep, lp.grip, tire)?);
        loops.push(lp);
    }
    let timing = loops[0].timing;
    if loops.iter().any(|lp| lp.timing != timing) {
        return Err(ScenarioError {
            field: "timing".into(),
            message: "runs stepped together need the same timing".into(),
        });
    }
    let wheels: [[WheelInit; 2]; L] = match wheels.try_into() {
        Ok(w) => w,
        Err(_) => unreachable!("one entry per lane"),
    };
    let mut lanes = Lanes::<T, L>::new(std::array::from_fn(|l| jobs[l].0), &wheels, tire, timing.h);
    let simulated = opts.sensing == Sensing::Simulated;
    let mut u = [[0.0; 2]; L];
    for k in 0..timing.n_steps {
        for (l, lp) in loops.iter_mut().enumerate() {
            u[l] = lp.control(k, &lanes.truth(l));
        }
        for _ in 0..timing.sub {
            if simulated {
                for (l, lp) in loops.iter_mut().enumerate() {
                    let spec = lanes.specific_force(l);
                    lp.mount(spec, [lanes.omega[0][l], lanes.omega[1][l]], timing.h);
                }
            }
            lanes.step(&u, timing.h);
        }
    }
    let mut out = [Summary::default(); L];
    for (o, lp) in out.iter_mut().zip(loops) {
        *o = lp.finish();
    }
    Ok(out)
}

/// Runs stepped together by [`run_batch`] with [`Engine::Lanes`].
pub const LANES: usize = 8;

type GroupResult = Result<[Summary; LANES], ScenarioError>;

/// Run every (scenario, seed) job on the lean path in parallel on all cores;
/// results keep the job order. Each distinct scenario (compared with the previous
/// job's) is validated and prepared once, its μ table built once per surface
/// shape (B, C, E); with [`Engine::Lanes`] runs of the same timing and surface
/// are stepped [`LANES`] at a time (a short group is padded with copies of its
/// last run).
pub fn run_batch(
    jobs: &[(Scenario, u64)],
    opts: &LeanOptions,
) -> Vec<Result<Summary, ScenarioError>> {
    // Distinct scenarios, in order (a job equal to the previous one shares it).
    let mut proto: Vec<usize> = Vec::with_capacity(jobs.len());
    let mut distinct: Vec<usize> = Vec::new();
    for (j, (s, _)) in jobs.iter().enumerate() {
        match distinct.last() {
            Some(&d) if jobs[d].0 == *s => {}
            _ => distinct.push(j),
        }
        proto.push(distinct.len() - 1);
    }
    let prepared: Vec<Result<Prepared, ScenarioError>> = distinct
        .par_iter()
        .map(|&j| {
            let s = &jobs[j].0;
            s.validate()?;
            Prepared::new(s, opts.sensing)
        })
        .collect();
    let mut tables: HashMap<[u64; 3], Arc<MuTable>> = HashMap::new();
    if opts.tire == TireEval::Table {
        for p in prepared.iter().flatten() {
            if let std::collections::hash_map::Entry::Vacant(e) = tables.entry(MuTable::key(&p.mf))
            {
                if let Ok(t) = MuTable::new(&p.mf) {
                    e.insert(Arc::new(t));
                }
            }
        }
    }
    let table_of =
        |p: &Prepared| -> Option<&MuTable> { tables.get(&MuTable::key(&p.mf)).map(|t| t.as_ref()) };
    let mut out: Vec<Result<Summary, ScenarioError>> = proto
        .iter()
        .map(|&p| match &prepared[p] {
            Ok(_) => Ok(Summary::default()),
            Err(e) => Err(e.clone()),
        })
        .collect();
    let prep_of = |j: usize| prepared[proto[j]].as_ref().ok();
    match opts.engine {
        Engine::Reference => {
            let done: Vec<(usize, Result<Summary, ScenarioError>)> = (0..jobs.len())
                .into_par_iter()
                .filter_map(|j| {
                    let p = prep_of(j)?;
                    let (s, seed) = &jobs[j];
                    Some((j, run_prepared(s, p, *seed, opts, table_of(p))))
                })
                .collect();
            for (j, r) in done {
                out[j] = r;
            }
        }
        Engine::Lanes => {
            // Groups of LANES valid jobs of the same timing and surface shape.
            let mut by_key: HashMap<([u64; 4], [u64; 3]), Vec<usize>> = HashMap::new();
            let mut order = Vec::new();
            for j in 0..jobs.len() {
                if let Some(p) = prep_of(j) {
                    let key = (p.timing.key(), MuTable::key(&p.mf));
                    by_key
                        .entry(key)
                        .or_insert_with(|| {
                            order.push(key);
                            Vec::new()
                        })
                        .push(j);
                }
            }
            let groups: Vec<&[usize]> =
                order.iter().flat_map(|k| by_key[k].chunks(LANES)).collect();
            let done: Vec<(&[usize], GroupResult)> = groups
                .into_par_iter()
                .map(|g| {
                    let pick = |l: usize| g[l.min(g.len() - 1)];
                    let lane_jobs: [(&Scenario, &Prepared, u64); LANES] =
                        std::array::from_fn(|l| {
                            let j = pick(l);
                            (&jobs[j].0, prep_of(j).expect("valid job"), jobs[j].1)
                        });
                    let r = match (opts.tire, table_of(lane_jobs[0].1)) {
                        (TireEval::Table, Some(t)) => {
                            lanes_loop::<MuTable, LANES>(&lane_jobs, opts, t)
                        }
                        _ => lanes_loop::<Exact, LANES>(&lane_jobs, opts, &Exact),
                    };
                    (g, r)
                })
                .collect();
            for (g, r) in done {
                for (l, &j) in g.iter().enumerate() {
                    out[j] = match &r {
                        Ok(s) => Ok(s[l]),
                        Err(e) => Err(e.clone()),
                    };
                }
            }
        }
    }
    out
}

/// The [`Summary`] of a record of [`crate::simulate`] (the reference the lean
/// path is tested against; the same sums in the same order).
pub fn summarize_record(s: &Scenario, rec: &crate::Record, steady_window: f64) -> Option<Summary> {
    let col = |n: &str| rec.get(n);
    let t = col("time")?;
    let x = col("truth.x")?;
    let v = col("truth.v")?;
    let f = col("truth.tether_force")?;
    let variant = crate::chain::variant_name(s.estimator.filter.variant);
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
        out.effort_tv[i] = u
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, |a, b| a + b);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate;

    fn table2() -> Scenario {
        Scenario::from_toml(include_str!(
            "../../../python/traction/scenarios/table2.toml"
        ))
        .unwrap()
    }

    fn scenarios() -> Vec<(&'static str, Scenario)> {
        let mut short = table2();
        short.timing.duration = 4.0;
        let mut ratio = table2();
        ratio.timing.duration = 4.0;
        ratio.controller.traction = traction_core::pipeline::TractionKind::SlipRatio;
        let mut modified = Scenario::from_toml(include_str!(
            "../../../python/traction/scenarios/carpet.toml"
        ))
        .unwrap();
        modified.estimator.filter.variant = FilterVariant::Modified;
        // Robot 2 with the traction controller at its defaults (the law scaled from
        // the wheel), and with peak seeking.
        let mut robot2 = Scenario::from_toml(include_str!(
            "../../../python/traction/scenarios/robot2/pull.toml"
        ))
        .unwrap();
        robot2.timing.duration = 5.0;
        robot2.controller.traction = traction_core::pipeline::TractionKind::SlipVelocity;
        let mut seeking = robot2.clone();
        seeking.controller.slip_velocity.peak_seeking = true;
        vec![
            ("robot2 defaults", robot2),
            ("robot2 peak seeking", seeking),
            ("table2", table2()),
            ("table2 slip-ratio", ratio),
            ("table2 4 s", short),
            (
                "carpet",
                Scenario::from_toml(include_str!(
                    "../../../python/traction/scenarios/carpet.toml"
                ))
                .unwrap(),
            ),
            ("carpet modified filter", modified),
            (
                "sand",
                Scenario::from_toml(include_str!("../../../python/traction/scenarios/sand.toml"))
                    .unwrap(),
            ),
        ]
    }

    #[test]
    fn exact_lean_run_equals_the_full_record() {
        let opts = LeanOptions {
            engine: Engine::Reference,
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
    /// slip (measured 4.2e-11·D on the carpet and Table 2 curves, 1e-11·D on sand,
    /// ≤ 2e-10·D on the others below), i.e. a force error ≤ 1e-9·N·D (1.2e-8 N on
    /// the Table 2 rig).
    pub const TABLE_BOUND: f64 = 1e-9;

    #[test]
    fn table_bounds_the_force_error_over_the_slip_range() {
        let curves = [
            (6.0, 1.3, 0.58, 0.0),  // carpet
            (6.0, 1.3, 0.78, 0.0),  // Table 2
            (4.0, 1.4, 0.22, 0.0),  // sand
            (10.0, 1.9, 1.0, 0.97), // sharp peak, E near 1
            (2.0, 1.1, 1.0, -3.0),  // E < 0
            (30.0, 1.6, 1.2, 0.5),  // stiff
            (100.0, 1.5, 1.0, 0.0), // the stiffest allowed B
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
            eprintln!(
                "B={b} C={c} D={d} E={e}: max |Δμ| = {worst:.2e} ({:.2e}·D)",
                worst / d
            );
            assert!(worst <= TABLE_BOUND * d, "B={b} C={c} E={e}: {worst}");
            assert_eq!(t.g(0.0), 0.0);
            assert!(t.g(f64::NAN).is_nan());
            assert_eq!(t.g(3.0), MagicFormula::new(b, c, 1.0, e).unwrap().mu(3.0));
        }
    }

    #[test]
    fn fast_path_changes_the_closed_loop_summary_by_less_than_1e6() {
        // Reference arithmetic and exact μ (= simulate) against the default: lanes,
        // reciprocals, tabulated μ.
        let exact = LeanOptions {
            engine: Engine::Reference,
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
                    ("effort_tv right", a.effort_tv[0], b.effort_tv[0], 100.0),
                    ("effort_tv left", a.effort_tv[1], b.effort_tv[1], 100.0),
                    (
                        "alpha_ss_true right",
                        a.alpha_ss_true[0],
                        b.alpha_ss_true[0],
                        1.0,
                    ),
                    (
                        "alpha_ss_true left",
                        a.alpha_ss_true[1],
                        b.alpha_ss_true[1],
                        1.0,
                    ),
                ];
                for (what, x, y, scale) in pairs {
                    let rel = (x - y).abs() / scale;
                    assert!(
                        rel < 1e-6,
                        "{name} seed {seed} {what}: {x} vs {y} ({rel:.1e})"
                    );
                }
            }
        }
    }

    #[test]
    fn a_lane_computes_what_it_computes_alone() {
        let mut s = table2();
        s.timing.duration = 2.5;
        let mut other = s.clone();
        other.controller.slip_velocity.epsilon = 2.0;
        other.surface.d = Some(0.6);
        // 11 jobs: one full group of 8 and a padded group of 3.
        let jobs: Vec<(Scenario, u64)> = (0..11)
            .map(|j| (if j % 3 == 0 { other.clone() } else { s.clone() }, j as u64))
            .collect();
        for tire in [TireEval::Table, TireEval::Exact] {
            let opts = LeanOptions {
                tire,
                ..LeanOptions::default()
            };
            let batch = run_batch(&jobs, &opts);
            for (j, (sj, seed)) in jobs.iter().enumerate() {
                let alone = run(sj, *seed, &opts, None).unwrap();
                assert_eq!(batch[j].as_ref().unwrap(), &alone, "job {j}, {tire:?}");
            }
        }
        // Reference engine with the table: the same as the lanes up to rounding.
        let r = LeanOptions {
            engine: Engine::Reference,
            ..LeanOptions::default()
        };
        let a = run(&s, 1, &r, None).unwrap();
        let b = run(&s, 1, &LeanOptions::default(), None).unwrap();
        assert!(
            (a.final_x - b.final_x).abs() < 1e-9,
            "{} {}",
            a.final_x,
            b.final_x
        );
    }

    #[test]
    fn batch_keeps_the_job_order_and_refuses_bad_jobs() {
        let s = table2();
        let mut bad = s.clone();
        bad.controller.slip_velocity.eta = -1.0;
        let jobs = vec![(s.clone(), 1), (bad, 2), (s.clone(), 2)];
        let opts = LeanOptions::default();
        let out = run_batch(&jobs, &opts);
        assert_eq!(out.len(), 3);
        assert_eq!(out[0].as_ref().unwrap(), &run(&s, 1, &opts, None).unwrap());
        assert_eq!(
            out[1].as_ref().unwrap_err().field,
            "controller.slip_velocity.eta"
        );
        assert_eq!(out[2].as_ref().unwrap(), &run(&s, 2, &opts, None).unwrap());
    }

    #[test]
    fn ideal_sensing_feeds_the_truth() {
        let s = Scenario::from_toml(include_str!(
            "../../../python/traction/scenarios/carpet.toml"
        ))
        .unwrap();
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
