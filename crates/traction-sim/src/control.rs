//! The per-wheel controller stack of a scenario: a speed tracker (output
//! feedback, eq. 24–29, or sliding mode, eq. 30–36) whose torque τ is summed
//! with a traction correction ν (slip velocity, eq. 37–51, or the slip-ratio
//! baseline), φ = τ + ν (eq. 42), then turned into a voltage with the model's
//! torque per volt and clipped at the amplifier limit.
//!
//! ## What each block sees (thesis Fig. 22)
//! * angle θ: the encoder (counts × 2π/CPR), for e0, e1 (eq. 31) and the
//!   output-feedback tracker;
//! * speed ω̂: the scenario's filter variant (`estimator.filter.variant`), for e2
//!   and the feedback-linearising term of eq. 34 (the raw encoder difference is
//!   one count = 0.15 rad/s at 100 Hz: too coarse for a derivative gain);
//! * α̂ = ω̂ − v̂/r from the same variant for the slip-velocity controller;
//!   ω̂ and v̂ for the slip-ratio baseline;
//! * reference θ_r, θ̇_r, θ̈_r.
//!
//! The model (Ĵ, B̂, K̂) is the right motor's with `controller.model_error`;
//! the left wheel uses the same model, so the rig's left/right mismatch
//! (`[mismatch]`) is a model error on that wheel, as on the thesis's rig where
//! the controller was tuned on the right wheel only (Sec. 4.5.1).
//!
//! With `traction.kind = "none"` and the output-feedback tracker the voltage is
//! the tracker's own (bit-identical to the estimation scenarios).
//!
//! `controller.traction.smoothing` (the low-pass T_ν on ν that a sampled
//! implementation of the continuous law needs, `traction_core::control::traction`
//! module docs) is the core's: the slip-velocity controller is built with
//! `Config::with_smoothing`, and the slip-ratio baseline's ν goes through the same
//! `traction::Smoother`; ν, φ and the missing-slip hold are the core's in both.
use crate::run::nominal_model;
use crate::scenario::{Scenario, ScenarioError, TrackerKind, TractionKind};
use traction_core::control::slip_ratio::{self, SlipRatioController};
use traction_core::control::smc::{self, Actuator, SlidingModeTracker};
use traction_core::control::tracker::{SpeedTracker, TrackerConfig, TrackerInput};
use traction_core::control::traction::{
    self, thesis_neighbourhood_bound, Smoother, TractionController,
};
use traction_core::flags;

/// One sample of a wheel controller's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlInput {
    /// Encoder angle θ \[rad\].
    pub theta: f64,
    /// Filtered wheel speed ω̂ [rad/s].
    pub omega: f64,
    /// Relative ground velocity v̂/r [rad/s].
    pub ground_speed: f64,
    /// Slip velocity α̂ [rad/s].
    pub alpha: f64,
    /// Reference angle θ_r \[rad\].
    pub theta_ref: f64,
    /// Reference speed θ̇_r [rad/s].
    pub omega_ref: f64,
    /// Reference acceleration θ̈_r [rad/s²].
    pub accel_ref: f64,
}

/// A wheel controller's command and diagnostics (recorded as `ctrl.<wheel>.*`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlOutput {
    /// Voltage to the amplifier \[V\], within the limit.
    pub voltage: f64,
    /// Tracker torque τ [N·m] (clipped to the actuator).
    pub tracker_torque: f64,
    /// Traction correction ν [N·m] summed with τ (low-passed with
    /// `controller.traction.smoothing`; 0 without a traction controller).
    pub nu: f64,
    /// Applied torque φ = τ + ν after the actuator limit [N·m] (as the model
    /// K̂ sees it; the plant's torque is K·u).
    pub torque: f64,
    /// Sliding variable s [rad/s] (sliding mode), NaN for output feedback.
    pub s: f64,
    /// Robust gain β [N·m] (sliding mode), NaN for output feedback.
    pub beta: f64,
    /// λ̂ = 1 − (v̂/r)/ω̂ [-], NaN where |ω̂r| < `controller.traction.min_rim_speed`.
    pub lambda: f64,
    /// Slip-velocity controller's w [rad/(s·kg·m²)]; for the slip-ratio baseline
    /// its sliding variable λ̂ − λ*; NaN without a traction controller.
    pub w: f64,
    /// Radius [rad/s] of the slip neighbourhood outside which V = α²/2 decreases
    /// for the current |τ| (`traction::Config::neighbourhood_bound`); NaN unless
    /// slip_velocity.
    pub bound: f64,
    /// The thesis's eq. 51 bound sqrt(ε·Ĵ_s/(4B)) [rad/s]; NaN unless slip_velocity.
    pub bound_thesis: f64,
    /// Union of the blocks' diagnostic flags (`traction_core::flags`).
    pub flags: u32,
}

#[derive(Debug, Clone)]
enum Tracker {
    OutputFeedback(SpeedTracker),
    SlidingMode(SlidingModeTracker),
}

#[derive(Debug, Clone)]
enum TractionBlock {
    None,
    /// The core controller, smoothing included.
    SlipVelocity(TractionController),
    /// The baseline and, with smoothing, the core's low-pass on its ν.
    SlipRatio(SlipRatioController, Option<Smoother>),
}

/// The controller stack of one wheel.
#[derive(Debug, Clone)]
pub struct WheelController {
    tracker: Tracker,
    traction: TractionBlock,
    actuator: Actuator,
    radius: f64,
    min_rim_speed: f64,
    bound_damping: f64,
    bound_thesis: f64,
}

fn prefixed(e: traction_core::ConfigError, prefix: &str) -> ScenarioError {
    let mut e = ScenarioError::from(e);
    // The core names fields `smc.k0`, `traction.eta`, ...: map them to the scenario's paths.
    for (core, scen) in [
        ("smc.", "controller.sliding_mode."),
        ("traction.", "controller.traction."),
        ("slip_ratio.", "controller.traction."),
    ] {
        if e.field.starts_with(core) {
            e.field = e.field.replacen(core, scen, 1);
            e.message = e.message.replace(core, scen);
        }
    }
    if !e.field.starts_with("controller.") {
        e.field = format!("{prefix}.{}", e.field);
    }
    e
}

/// The blocks' validated configurations for wheel `i` (0 right, 1 left) of a
/// scenario, with errors named by the scenario's paths: shared by [`build`] and
/// the lean batch (`crate::lean`), which steps the same blocks.
pub(crate) struct BlockConfigs {
    /// Torque → voltage map of the (nominal) motor.
    pub actuator: Actuator,
    /// The output-feedback tracker's (eq. 24–29), when `controller.kind` selects it.
    pub output_feedback: Option<TrackerConfig>,
    /// The sliding-mode tracker's (eq. 30–36), when `controller.kind` selects it.
    pub sliding_mode: Option<smc::Config>,
    /// The slip-velocity controller's (eq. 37–49), without its ν smoothing.
    pub slip_velocity: Option<traction::Config>,
    /// The slip-ratio baseline's.
    pub slip_ratio: Option<slip_ratio::Config>,
}

/// [`BlockConfigs`] of wheel `i`; `s.controller` is validated first.
pub(crate) fn block_configs(s: &Scenario, i: usize) -> Result<BlockConfigs, ScenarioError> {
    s.controller.validate()?;
    let model = nominal_model(s);
    let c = &s.controller;
    let tr = &c.traction;
    let actuator =
        Actuator::new(model.input_gain, s.motor.voltage_limit).map_err(|e| prefixed(e, "motor"))?;
    let mut b = BlockConfigs {
        actuator,
        output_feedback: None,
        sliding_mode: None,
        slip_velocity: None,
        slip_ratio: None,
    };
    match c.kind {
        TrackerKind::OutputFeedback => {
            let g = if i == 0 { &c.right } else { &c.left };
            b.output_feedback = Some(
                TrackerConfig {
                    kp: g.kp,
                    ki: g.ki,
                    feedforward: model.damping / model.input_gain,
                    inertia_feedforward: 0.0,
                    voltage_limit: s.motor.voltage_limit,
                }
                .validate()
                .map_err(|e| prefixed(e, "controller"))?,
            );
        }
        TrackerKind::SlidingMode => {
            let sm = &c.sliding_mode;
            let g = sm.gains(i);
            b.sliding_mode = Some(
                smc::Config::new(smc::Params {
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
                })
                .map_err(|e| prefixed(e, "controller.sliding_mode"))?,
            );
        }
    }
    match tr.kind {
        TractionKind::None => {}
        TractionKind::SlipVelocity => {
            b.slip_velocity = Some(
                traction::Config::new(traction::Params {
                    slip_inertia: tr.slip_inertia,
                    decay_rate: tr.decay_rate,
                    epsilon: tr.epsilon,
                    eta: tr.eta,
                    enabled: true,
                    actuator,
                })
                .map_err(|e| prefixed(e, "controller.traction"))?,
            );
        }
        TractionKind::SlipRatio => {
            b.slip_ratio = Some(
                slip_ratio::Config::new(slip_ratio::Params {
                    wheel_radius: s.robot.wheel_radius,
                    min_rim_speed: tr.min_rim_speed,
                    lambda_target: tr.lambda_target,
                    boundary_layer: tr.boundary_layer,
                    eta: tr.eta,
                    enabled: true,
                    actuator,
                })
                .map_err(|e| prefixed(e, "controller.traction"))?,
            );
        }
    }
    Ok(b)
}

/// Build the right and left wheel controllers of a (validated) scenario.
///
/// # Bad input
/// A field out of range is an error naming it (see `Controller::validate`).
pub fn build(s: &Scenario) -> Result<[WheelController; 2], ScenarioError> {
    let model = nominal_model(s);
    let tr = &s.controller.traction;
    let bound_damping = tr.bound_damping.unwrap_or(model.damping);
    let mk = |i: usize| -> Result<WheelController, ScenarioError> {
        let b = block_configs(s, i)?;
        let tracker = match (b.output_feedback, b.sliding_mode) {
            (Some(cfg), _) => Tracker::OutputFeedback(SpeedTracker::new(cfg)),
            (None, Some(cfg)) => Tracker::SlidingMode(SlidingModeTracker::new(cfg)),
            (None, None) => unreachable!("block_configs sets one tracker"),
        };
        let smoother =
            || Smoother::new(tr.smoothing).map_err(|e| prefixed(e, "controller.traction"));
        let traction = match (b.slip_velocity, b.slip_ratio) {
            (Some(cfg), _) => TractionBlock::SlipVelocity(TractionController::new(
                cfg.with_smoothing(tr.smoothing)
                    .map_err(|e| prefixed(e, "controller.traction"))?,
            )),
            (None, Some(cfg)) => TractionBlock::SlipRatio(
                SlipRatioController::new(cfg),
                if tr.smoothing > 0.0 {
                    Some(smoother()?)
                } else {
                    None
                },
            ),
            (None, None) => TractionBlock::None,
        };
        Ok(WheelController {
            tracker,
            traction,
            actuator: b.actuator,
            radius: s.robot.wheel_radius,
            min_rim_speed: tr.min_rim_speed,
            bound_damping,
            bound_thesis: thesis_neighbourhood_bound(tr.epsilon, tr.slip_inertia, bound_damping),
        })
    };
    Ok([mk(0)?, mk(1)?])
}

impl WheelController {
    /// One control step (`dt` \[s\] since the last one).
    pub fn step(&mut self, x: ControlInput, dt: f64) -> ControlOutput {
        let mut out = ControlOutput {
            s: f64::NAN,
            beta: f64::NAN,
            w: f64::NAN,
            bound: f64::NAN,
            bound_thesis: f64::NAN,
            ..ControlOutput::default()
        };
        // λ̂ (eq. 2) with the baseline's rim-speed guard, recorded for every stack.
        out.lambda = traction_core::tire::slip_ratio(
            x.omega,
            x.ground_speed * self.radius,
            self.radius,
            self.min_rim_speed,
        )
        .unwrap_or(f64::NAN);
        // --- tracker: torque τ (and, alone, its voltage)
        let own_voltage = match &mut self.tracker {
            Tracker::OutputFeedback(t) => {
                let o = t.step(
                    TrackerInput {
                        theta: x.theta,
                        theta_ref: x.theta_ref,
                        omega_ref: x.omega_ref,
                        accel_ref: x.accel_ref,
                    },
                    dt,
                );
                out.flags |= o.flags;
                out.tracker_torque = o.voltage * self.actuator.torque_per_volt;
                o.voltage
            }
            Tracker::SlidingMode(t) => {
                let o = t.step(
                    smc::Input {
                        theta: x.theta,
                        omega: x.omega,
                        theta_ref: x.theta_ref,
                        omega_ref: x.omega_ref,
                        accel_ref: x.accel_ref,
                    },
                    dt,
                );
                out.flags |= o.flags;
                out.tracker_torque = o.torque;
                out.s = o.s;
                out.beta = o.beta;
                o.voltage
            }
        };
        let tau = out.tracker_torque;
        // --- traction correction: φ = τ + ν (eq. 42)
        let corrected = match &mut self.traction {
            TractionBlock::None => None,
            TractionBlock::SlipVelocity(c) => {
                let o = c.step(
                    traction::Input {
                        alpha: x.alpha,
                        tau,
                    },
                    dt,
                );
                out.flags |= o.flags;
                out.w = o.w;
                out.bound = c.config().neighbourhood_bound(tau, self.bound_damping);
                out.bound_thesis = self.bound_thesis;
                Some((o.nu, o.torque, o.voltage))
            }
            TractionBlock::SlipRatio(c, smoother) => {
                let o = c.step(
                    slip_ratio::Input {
                        omega: x.omega,
                        v: x.ground_speed * self.radius,
                        tau,
                    },
                    dt,
                );
                out.w = o.s;
                match smoother {
                    None => {
                        out.flags |= o.flags;
                        Some((o.nu, o.torque, o.voltage))
                    }
                    Some(sm) => {
                        // The baseline's own φ = τ + ν is replaced by τ + ν_f: its
                        // saturation flag is the smoothed command's.
                        out.flags |= o.flags & !flags::SATURATED;
                        let missing = o.flags & flags::MISSING_SLIP != 0;
                        let f = sm.apply(tau, o.nu, !missing, dt, &self.actuator);
                        if f.saturated {
                            out.flags |= flags::SATURATED;
                        }
                        Some((f.nu, f.torque, f.voltage))
                    }
                }
            }
        };
        match corrected {
            None => {
                out.torque = tau;
                out.voltage = own_voltage;
            }
            Some((nu, phi, u)) => {
                out.nu = nu;
                out.torque = phi;
                out.voltage = u;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::simulate;
    use crate::scenario::Scenario;

    /// carpet_free with the SMC tracker (thesis gains), the gearbox friction
    /// (breakaway 0.15 N·m) as the matched load bound and the sample-rate layer.
    fn free_smc(extra: &str) -> Scenario {
        let text = format!(
            "[tether]\nenabled = false\n[controller]\nkind = \"sliding_mode\"\n\
             [controller.sliding_mode]\ndiscrete_layer = true\ndisturbance_bound = 0.15\n{extra}"
        );
        Scenario::from_toml(&text).unwrap()
    }

    /// Speed error e = ω − θ̇_r (truth) over the run: (max |e| on the ramp and
    /// the plateau after 0.5 s of settling, mean |e| on the plateau) [rad/s].
    fn tracking(s: &Scenario, seed: u64) -> (f64, f64, f64) {
        let r = simulate(s, seed).unwrap();
        let t = r.get("time").unwrap();
        let w_ref = r.get("ref.omega").unwrap();
        let (mut max_ramp, mut max_plateau, mut sum, mut n) = (0.0f64, 0.0f64, 0.0, 0);
        let t_plateau = s.reference.start + s.reference.target / s.reference.ramp_rate;
        for w in ["right", "left"] {
            let om = r.get(&format!("truth.{w}.omega")).unwrap();
            for k in 0..t.len() {
                let e = (om[k] - w_ref[k]).abs();
                if t[k] > s.reference.start + 0.3 && t[k] < t_plateau {
                    max_ramp = max_ramp.max(e);
                } else if t[k] > t_plateau + 0.5 {
                    max_plateau = max_plateau.max(e);
                    sum += e;
                    n += 1;
                }
            }
        }
        (max_ramp, max_plateau, sum / n as f64)
    }

    /// Bounds for the free-running SMC on carpet (ramp 3 rad/s² from 1 s to
    /// 5 rad/s), true wheel speed vs θ̇_r. The ramp needs ≈ J·3 + B·ω + friction
    /// ≤ 0.3 N·m, well within the actuator (1.4 N·m), so the error is set by the
    /// gearbox's breakaway at the ramp start (the wheel jumps when the torque passes
    /// 0.15 N·m; measured ≤ 0.72 rad/s after 0.3 s, the worst case being Ĵ 20 %
    /// low, i.e. the plant at the edge of the ±25 % box), then by ω̂'s lag and
    /// encoder quantisation (measured ≤ 0.11 rad/s on the plateau, mean ≤ 0.04 rad/s).
    const MAX_RAMP: f64 = 0.8; // rad/s, ramp from start + 0.3 s (16 % of the plateau)
    const MAX_PLATEAU: f64 = 0.15; // rad/s, single samples, from plateau + 0.5 s (3 %)
    const MEAN_PLATEAU: f64 = 0.05; // rad/s (1 %)

    #[test]
    fn smc_follows_reference_nominal_and_with_model_error() {
        for (dj, db) in [
            (0.0, 0.0),
            (0.2, 0.2),
            (0.2, -0.2),
            (-0.2, 0.2),
            (-0.2, -0.2),
        ] {
            let s = free_smc(&format!(
                "[controller.model_error]\ninertia = {dj}\ndamping = {db}\n"
            ));
            let (ramp, plateau, mean) = tracking(&s, 1);
            let case = (dj, db);
            eprintln!("{case:?}: ramp {ramp:.3}, plateau {plateau:.3}, mean {mean:.3} rad/s");
            assert!(ramp < MAX_RAMP, "{case:?}: ramp |e| = {ramp}");
            assert!(plateau < MAX_PLATEAU, "{case:?}: plateau |e| = {plateau}");
            assert!(mean < MEAN_PLATEAU, "{case:?}: mean plateau |e| = {mean}");
        }
    }

    #[test]
    fn default_stack_is_the_output_feedback_tracker_alone() {
        let s = Scenario::default();
        let r = simulate(&s, 3).unwrap();
        let nu = r.get("ctrl.right.nu").unwrap();
        assert!(nu.iter().all(|&x| x == 0.0));
        let u = r.get("right.voltage").unwrap();
        let tau = r.get("ctrl.right.tracker_torque").unwrap();
        let k = nominal_model(&s).input_gain;
        for (a, b) in u.iter().zip(tau) {
            assert!((a * k - b).abs() < 1e-12);
        }
    }

    #[test]
    fn table2_rig_bounds_slip_and_records_the_controller() {
        // The shipped Table 2 rig (experiment 5), shortened; and with the traction
        // controller off (row 7).
        let text = include_str!("../../../scenarios/table2.toml");
        let on = Scenario::from_toml(text).unwrap();
        let mut off = on.clone();
        off.controller.traction.kind = TractionKind::None;
        let run = |s: &Scenario| simulate(s, 0).unwrap();
        let tail_mean = |r: &crate::Record, col: &str| {
            let a = r.get(col).unwrap();
            a[a.len() - 200..].iter().sum::<f64>() / 200.0
        };
        let (r_on, r_off) = (run(&on), run(&off));
        for w in ["right", "left"] {
            let col = format!("est.augmented.{w}.alpha");
            let (a_on, a_off) = (tail_mean(&r_on, &col), tail_mean(&r_off, &col));
            assert!(a_off > 6.0, "{w} off: α_ss = {a_off}");
            assert!(
                a_on < 2.5 && a_on < 0.45 * a_off,
                "{w} on: {a_on} vs off {a_off}"
            );
            // Inside both predicted neighbourhoods.
            let b = tail_mean(&r_on, &format!("ctrl.{w}.bound"));
            let bt = tail_mean(&r_on, &format!("ctrl.{w}.bound_thesis"));
            assert!(a_on < b && b < bt, "α {a_on}, tanh bound {b}, eq. 51 {bt}");
        }
        // φ = τ + ν within the actuator; |ν| ≤ η·|τ| (η = 1: at most cancels the
        // tracker; the smoothed ν lags, so compare with the largest |τ| so far).
        let tau = r_on.get("ctrl.right.tracker_torque").unwrap();
        let nu = r_on.get("ctrl.right.nu").unwrap();
        let phi = r_on.get("ctrl.right.torque").unwrap();
        let limit = nominal_model(&on).input_gain * on.motor.voltage_limit;
        let mut tau_max: f64 = 0.0;
        for k in 0..tau.len() {
            tau_max = tau_max.max(tau[k].abs());
            assert!(phi[k].abs() <= limit + 1e-12);
            assert!(
                nu[k].abs() <= tau_max + 1e-12,
                "ν = {} > max|τ| {tau_max}",
                nu[k]
            );
        }
        assert!(r_on
            .get("ctrl.right.s")
            .unwrap()
            .iter()
            .all(|x| x.is_finite()));
        assert!(r_off
            .get("ctrl.right.nu")
            .unwrap()
            .iter()
            .all(|&x| x == 0.0));
    }

    #[test]
    fn missing_slip_with_smoothing_never_raises_the_torque() {
        // Both traction kinds run the core's low-pass and hold (Table 2's 0.1 s).
        for kind in [TractionKind::SlipVelocity, TractionKind::SlipRatio] {
            let mut s =
                Scenario::from_toml(include_str!("../../../scenarios/table2.toml")).unwrap();
            s.controller.traction.kind = kind;
            assert_eq!(s.controller.traction.smoothing, 0.1);
            let mut c = build(&s).unwrap();
            let mut x = ControlInput {
                theta: 0.0,
                omega: 2.0,
                ground_speed: 0.0,
                alpha: 2.0,
                theta_ref: 5.0,
                omega_ref: 7.0,
                accel_ref: 0.0,
            };
            let mut last = ControlOutput::default();
            for _ in 0..50 {
                last = c[0].step(x, 0.01);
            }
            assert!(last.nu < 0.0 && last.torque > 0.0, "{kind:?}: {last:?}");
            // The slip estimate is lost (α̂ and v̂ missing).
            x.alpha = f64::NAN;
            x.ground_speed = f64::NAN;
            let mut nu = last.nu;
            for k in 0..50 {
                x.theta_ref += 0.07; // the tracker pushes harder and harder
                let o = c[0].step(x, 0.01);
                assert_ne!(o.flags & flags::MISSING_SLIP, 0);
                assert!(
                    o.torque.abs() <= last.torque.abs() + 1e-12,
                    "{kind:?} step {k}: {}",
                    o.torque
                );
                assert!(o.voltage.is_finite());
                // ν_f keeps converging to the held ν: it does not jump.
                assert!((o.nu - nu).abs() < 0.2 * last.nu.abs(), "{kind:?} step {k}");
                nu = o.nu;
            }
        }
    }

    #[test]
    fn validation_names_the_fields() {
        let cases = [
            (
                "[controller.traction]\neta = -1.0\n",
                "controller.traction.eta",
            ),
            (
                "[controller.traction]\nepsilon = 0.0\n",
                "controller.traction.epsilon",
            ),
            (
                "[controller.traction]\nslip_inertia = 1e9\n",
                "controller.traction.slip_inertia",
            ),
            (
                "[controller.traction]\nlambda_target = 1.0\n",
                "controller.traction.lambda_target",
            ),
            (
                "[controller.sliding_mode]\nk1 = 0.0\n",
                "controller.sliding_mode.k1",
            ),
            (
                "[controller.sliding_mode]\nbeta_factor = 200.0\n",
                "controller.sliding_mode.beta_factor",
            ),
            (
                "[controller.sliding_mode.left]\nk0 = -5.0\n",
                "controller.sliding_mode.left.k0",
            ),
            (
                "[controller.sliding_mode]\ninertia_uncertainty = 1.0\n",
                "controller.sliding_mode.inertia_uncertainty",
            ),
            ("[controller.right]\nkp = -1.0\n", "controller.right.kp"),
        ];
        for (text, field) in cases {
            let e = Scenario::from_toml(text).unwrap_err();
            assert_eq!(e.field, field, "{text}: {e}");
            assert!(e.message.contains("allowed"), "{e}");
        }
        let e = Scenario::from_toml("[controller.traction]\ndecay_rate = -0.2\n").unwrap_err();
        assert_eq!(e.field, "controller.traction.decay_rate");
        assert!(e.message.contains("decay_rate = 0.2"), "{e}");
        // Unknown keys and variants name their table path and the line.
        for (bad, field) in [
            ("[controller]\nkind = \"pid\"\n", "controller.kind"),
            (
                "[controller.traction]\nkind = \"abs\"\n",
                "controller.traction.kind",
            ),
            (
                "[controller.traction]\ngain = 1.0\n",
                "controller.traction.gain",
            ),
        ] {
            let e = Scenario::from_toml(bad).unwrap_err();
            assert_eq!(e.field, field, "{bad}");
            assert!(e.message.starts_with("line 2: unknown"), "{e}");
        }
        let e = Scenario::from_toml("[surface\nd = 1\n").unwrap_err();
        assert_eq!(e.field, "toml", "a syntax error has no field: {e}");
    }
}
