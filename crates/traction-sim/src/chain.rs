//! The scenario's wheels as core pipelines: `[controller]` and `[estimator]` are the
//! core's own parameter sets (`traction_core::pipeline::PipelineConfig`'s blocks),
//! the wheel is the motor and robot of the scenario seen through the controller's
//! model (`controller.model_error`); [`vehicle_config`] puts the wheels into the
//! core's vehicle-level estimator (`traction_core::vehicle::Vehicle`) with the
//! scenario's geometry and `[estimator.vehicle]`, `[estimator.attitude]`,
//! `[estimator.velocity]`. [`crate::simulate`] (the rig) and the planar vehicle step
//! [`Vehicle`]; the lean batch and the log analysis step [`Pipeline`] (the
//! thesis's per-wheel chain, which is what `Vehicle` runs with `imu =
//! "forward_axis"`): one chain, configured here.
use crate::scenario::{check, Scenario, ScenarioError};
use serde::{Deserialize, Serialize};
use traction_core::control::output_feedback::OutputFeedbackParams;
use traction_core::control::slip_ratio::SlipRatioParams;
use traction_core::control::smc::SlidingModeParams;
use traction_core::control::traction::SlipVelocityParams;
use traction_core::detect::DetectorParams;
use traction_core::estimate::accel::AccelParams;
use traction_core::estimate::attitude::AttitudeParams;
use traction_core::estimate::kalman::{FilterParams, FilterVariant};
use traction_core::estimate::velocity::VelocityParams;
use traction_core::estimate::WheelModel;
use traction_core::pipeline::{
    Pipeline, PipelineConfig, SpeedSource, TrackerKind, TractionKind, VelocitySource, VoltageSource,
};
use traction_core::vehicle::{
    ImuKind, Side, Vehicle, VehicleConfig, VehicleConfigError, VehicleKind as CoreKind,
    VehicleParams, MAX_WHEELS,
};
use traction_core::wheel::WheelParams;
use traction_core::ConfigError;

/// Wheel names, in the order of every per-wheel array.
pub const WHEELS: [&str; 2] = ["right", "left"];

/// The controller's model of the motor may differ from the plant (that is the
/// point of the robust controllers): relative errors of Ĵ, B̂, K̂.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ModelError {
    /// Relative error of the controller's/filter's inertia Ĵ vs the plant [-], [−0.9, 10].
    pub inertia: f64,
    /// Relative error of the damping B̂ [-], [−0.9, 10].
    pub damping: f64,
    /// Relative error of the torque per volt [-], [−0.9, 10].
    pub torque_per_volt: f64,
}

/// `[controller]`: the control blocks of each wheel's pipeline (the core's
/// parameter sets, with the core's defaults), the model error, and per-wheel
/// overrides (`[controller.left]`, `[controller.right]`: any table or key of
/// `[controller]`, e.g. `[controller.left.sliding_mode] k0 = 1600`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Controller {
    /// Speed tracker: "sliding_mode" (eq. 30–36; default), "output_feedback"
    /// (eq. 24–29) or "none".
    pub tracker: TrackerKind,
    /// Traction controller summed with the tracker: "slip_velocity" (eq. 37–51;
    /// default), "slip_ratio" (the baseline) or "none".
    pub traction: TractionKind,
    /// `[controller.output_feedback]`: kp, ki, inertia_feedforward.
    pub output_feedback: OutputFeedbackParams,
    /// `[controller.sliding_mode]`: k0, k1, epsilon, beta_factor, the uncertainty
    /// box, disturbance_bound, discrete_layer.
    pub sliding_mode: SlidingModeParams,
    /// `[controller.slip_velocity]`: slip_inertia, decay_rate, epsilon, eta, smoothing.
    pub slip_velocity: SlipVelocityParams,
    /// `[controller.slip_ratio]`: min_rim_speed, lambda_target, boundary_layer, eta,
    /// smoothing.
    pub slip_ratio: SlipRatioParams,
    /// Error of the model used by the controllers and filters.
    pub model_error: ModelError,
    /// Damping B of the α model for the recorded eq. 51 bounds (`ctrl.<wheel>.bound`,
    /// a diagnostic) [N·m·s/rad], [0, 1e3]; omitted = the model's B̂.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bound_damping: Option<f64>,
    /// Right-wheel overrides of the fields above.
    #[serde(skip_serializing_if = "toml::Table::is_empty")]
    pub right: toml::Table,
    /// Left-wheel overrides (the thesis did not tune the left wheel, Sec. 4.5.1).
    #[serde(skip_serializing_if = "toml::Table::is_empty")]
    pub left: toml::Table,
}

/// `[estimator]`: the estimation blocks of each wheel's pipeline (the core's
/// parameter sets, with the core's defaults), shared by both wheels, and the
/// vehicle-level estimator around them (`traction_core::vehicle`, docs/vehicle.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorSpec {
    /// `[estimator.filter]`: the wheel-speed filter (`variant` is the one the
    /// controllers use; the other Kalman variant is run beside it and recorded).
    pub filter: FilterParams,
    /// `[estimator.accel]`: bias window, low-pass, limit, initial velocity, aiding
    /// (the single-axis path, `estimator.vehicle.imu = "forward_axis"`).
    pub accel: AccelParams,
    /// `[estimator.detector]`: the traction-loss thresholds.
    pub detector: DetectorParams,
    /// `[estimator.vehicle]`: the core's `VehicleParams` (each field documented
    /// there: fusion noise figures, fault diagnosis, the effective track), over the
    /// simulated vehicle's geometry: `kind`, `wheel_count`, `sides` and
    /// `track_width` are the plant's (`[vehicle]`; refused here), `imu` defaults to
    /// `"three_axis"` on a vehicle (it always carries the IMU) and to
    /// `"forward_axis"` (the thesis's single-axis path) on the rig, where
    /// `"three_axis"` needs `[sensors.imu] enabled` (which alone only records the
    /// IMU beside the thesis's estimator), `effective_track` to `vehicle.reference_track` on a skid
    /// steer (the robot's own figure of its effective track), 0 (= the track)
    /// otherwise, `imu_position` to a vehicle's `[sensors.imu] position`; every
    /// other field the core's default. Unknown keys are refused
    /// naming the field ([`vehicle_config`]).
    #[serde(skip_serializing_if = "toml::Table::is_empty")]
    pub vehicle: toml::Table,
    /// `[estimator.attitude]`: the attitude filter (core `AttitudeParams`, its
    /// defaults; with `imu = "three_axis"`).
    pub attitude: AttitudeParams,
    /// `[estimator.velocity]`: the vehicle's velocity filter (core
    /// `VelocityParams`, its defaults; with `imu = "three_axis"`).
    pub velocity: VelocityParams,
}

/// Deep-merge `over` into `base` (tables key by key; anything else replaces).
fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

impl Controller {
    /// The controller of wheel `i` (0 right, 1 left): `[controller]` with that
    /// wheel's overrides applied.
    ///
    /// # Bad input
    /// An unknown key or a wrong type in an override names it
    /// (`controller.left.sliding_mode.k00`).
    pub fn for_wheel(&self, i: usize) -> Result<Controller, ScenarioError> {
        let over = if i == 0 { &self.right } else { &self.left };
        if over.is_empty() {
            return Ok(self.clone());
        }
        let prefix = format!("controller.{}", WHEELS[i]);
        if over.contains_key("right") || over.contains_key("left") {
            return Err(ScenarioError {
                field: prefix,
                message: "a wheel's overrides cannot hold other wheels' overrides".into(),
            });
        }
        let base = Controller {
            right: toml::Table::new(),
            left: toml::Table::new(),
            ..self.clone()
        };
        let mut table = toml::Table::try_from(&base).map_err(|e| ScenarioError {
            field: "controller".into(),
            message: e.to_string(),
        })?;
        merge(&mut table, over);
        serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
            let path = e.path().to_string();
            ScenarioError {
                field: format!("{prefix}.{path}"),
                message: e.into_inner().to_string(),
            }
        })
    }
}

/// The controllers' and filters' model of the motor: the plant's right motor with
/// `controller.model_error` (the left wheel uses the same model, so the rig's
/// `[mismatch]` is a model error on that wheel, as on the thesis's rig whose
/// controller was tuned on the right wheel, Sec. 4.5.1).
pub fn nominal_model(s: &Scenario) -> WheelModel {
    let me = &s.controller.model_error;
    let m = &s.motor;
    WheelModel {
        inertia: m.inertia * (1.0 + me.inertia),
        damping: m.damping() * (1.0 + me.damping),
        input_gain: m.torque_per_volt * (1.0 + me.torque_per_volt),
    }
}

/// The scenario path of a core field of wheel `i`'s pipeline, and the message with
/// the core's name replaced by it.
fn scenario_error(e: ConfigError, s: &Scenario, i: usize) -> ScenarioError {
    let core = ScenarioError::from(e);
    let field = core.field.clone();
    let wheel_key = |table: &str, key: &str| {
        let over = if i == 0 {
            &s.controller.right
        } else {
            &s.controller.left
        };
        over.get(table)
            .and_then(|t| t.as_table())
            .is_some_and(|t| t.contains_key(key))
    };
    let mapped = if let Some((table, key)) = field.split_once('.') {
        match table {
            "filter" | "accel" | "detector" => format!("estimator.{field}"),
            "output_feedback" | "sliding_mode" | "slip_velocity" | "slip_ratio" => {
                if wheel_key(table, key) {
                    format!("controller.{}.{field}", WHEELS[i])
                } else {
                    format!("controller.{field}")
                }
            }
            "wheel" => match key {
                "radius" => "robot.wheel_radius".into(),
                "counts_per_rev" => "sensors.encoder.counts_per_rev".into(),
                "sample_period" => "timing.control_rate".into(),
                "voltage_limit" => "motor.voltage_limit".into(),
                k => format!("motor.{k} (with controller.model_error)"),
            },
            _ => field.clone(),
        }
    } else if field == "traction, tracker" {
        "controller.traction".into()
    } else {
        field.clone()
    };
    let mut message = core.message;
    if mapped.ends_with("slip_velocity.decay_rate") {
        if let ConfigError::OutOfRange { value, .. } = e {
            if value < 0.0 {
                message = format!(
                    "{value} is negative, allowed (0, 1000]: g(α) = exp(−a·|α|) must stay \
                     in (0, 1] (eq. 39–40), which needs a positive decay rate. Table 2 \
                     prints a = −0.2: that sign belongs to the exponent, enter \
                     decay_rate = {}",
                    -value
                );
            }
        }
    }
    ScenarioError {
        field: mapped,
        message,
    }
}

/// The configuration of wheel `i`'s controlling pipeline (0 right, 1 left): the
/// scenario's estimator and that wheel's controller on the controllers' model of the
/// motor, encoder counts in, the accelerometer's forward axis, the pipeline's own
/// command as the filter's input.
///
/// # Bad input
/// Any field the core refuses, named by its scenario path.
pub fn pipeline_config(s: &Scenario, i: usize) -> Result<PipelineConfig, ScenarioError> {
    let c = s.controller.for_wheel(i)?;
    let model = nominal_model(s);
    let cfg = PipelineConfig {
        wheel: WheelParams {
            radius: s.robot.wheel_radius,
            inertia: model.inertia,
            damping: model.damping,
            torque_per_volt: model.input_gain,
            voltage_limit: s.motor.voltage_limit,
            counts_per_rev: s.sensors.encoder.counts_per_rev,
            sample_period: 1.0 / s.timing.control_rate,
        },
        speed_source: SpeedSource::Encoder,
        velocity_source: VelocitySource::Accelerometer,
        voltage_source: VoltageSource::OwnCommand,
        filter: s.estimator.filter,
        accel: s.estimator.accel,
        detector: s.estimator.detector,
        tracker: c.tracker,
        output_feedback: c.output_feedback,
        sliding_mode: c.sliding_mode,
        traction: c.traction,
        slip_velocity: c.slip_velocity,
        slip_ratio: c.slip_ratio,
        ..PipelineConfig::default()
    };
    Pipeline::new(cfg).map_err(|e| scenario_error(e, s, i))?;
    if let Some(b) = s.controller.bound_damping {
        check("controller.bound_damping", b, 0.0, 1e3)?;
    }
    Ok(cfg)
}

/// Whether scenario `s` has the 3-axis IMU: a vehicle always, the rig when
/// `[sensors.imu] enabled`.
pub fn has_imu(s: &Scenario) -> bool {
    s.vehicle.kind != crate::vehicle::scenario::VehicleKind::SingleAxle || s.sensors.imu.enabled
}

/// The keys of `[estimator.vehicle]` that the simulated vehicle's geometry sets.
const GEOMETRY_KEYS: [(&str, &str); 4] = [
    ("kind", "vehicle.kind"),
    ("wheel_count", "the plant's motors (two)"),
    ("sides", "the plant's motors (right, left)"),
    ("track_width", "vehicle.track"),
];

/// The estimator's `VehicleParams` of scenario `s`: the plant's geometry, the
/// scenario's IMU choice and effective track, `[estimator.vehicle]` over them
/// (see [`EstimatorSpec::vehicle`]).
///
/// # Bad input
/// A geometry key, an unknown key or a wrong type in `[estimator.vehicle]` names it
/// (`estimator.vehicle.fault_tme`); `imu = "three_axis"` without the IMU names
/// `estimator.vehicle.imu`.
pub fn vehicle_params(s: &Scenario) -> Result<VehicleParams, ScenarioError> {
    use crate::vehicle::scenario::VehicleKind as K;
    let over = &s.estimator.vehicle;
    for (key, from) in GEOMETRY_KEYS {
        if over.contains_key(key) {
            return Err(ScenarioError {
                field: format!("estimator.vehicle.{key}"),
                message: format!("is the simulated vehicle's, set by {from}: leave it out"),
            });
        }
    }
    let kind = match s.vehicle.kind {
        K::SingleAxle => CoreKind::SingleAxle,
        K::Differential => CoreKind::Differential,
        K::SkidSteer => CoreKind::SkidSteer,
    };
    let base = VehicleParams {
        kind,
        // A vehicle carries the IMU and uses it; the rig keeps the thesis's
        // single-axis path unless told (its shipped files record the IMU beside it).
        imu: if s.vehicle.kind == K::SingleAxle {
            ImuKind::ForwardAxis
        } else {
            ImuKind::ThreeAxis
        },
        wheel_count: 2,
        sides: [Side::Right, Side::Left, Side::Right, Side::Left],
        track_width: s.vehicle.track,
        effective_track: match (s.vehicle.kind, s.vehicle.reference_track) {
            (K::SkidSteer, Some(b)) => b,
            _ => 0.0,
        },
        // Where the robot's IMU sits (a vehicle's; the rig's pitch rate is too small
        // for a lever arm, its IMU is at the reference point).
        imu_position: if s.vehicle.kind == K::SingleAxle {
            [0.0; 3]
        } else {
            s.sensors.imu.position
        },
        ..VehicleParams::default()
    };
    let p = if over.is_empty() {
        base
    } else {
        let mut table = toml::Table::try_from(base).map_err(|e| ScenarioError {
            field: "estimator.vehicle".into(),
            message: e.to_string(),
        })?;
        merge(&mut table, over);
        serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
            let path = e.path().to_string();
            ScenarioError {
                field: format!("estimator.vehicle.{path}"),
                message: e.into_inner().to_string(),
            }
        })?
    };
    if p.imu == ImuKind::ThreeAxis && !has_imu(s) {
        return Err(ScenarioError {
            field: "estimator.vehicle.imu".into(),
            message: "\"three_axis\" needs the 3-axis IMU: set [sensors.imu] enabled = true \
                      (allowed without it: \"forward_axis\", the rig's accelerometer)"
                .into(),
        });
    }
    Ok(p)
}

/// The vehicle-level estimator of scenario `s` with the wheels' pipelines `wheels`
/// (right, left: [`pipeline_config`], or [`shadow_config`] of them).
///
/// # Bad input
/// See [`vehicle_params`]; a field the core refuses is named by its scenario path
/// (`estimator.vehicle.effective_track`, `estimator.attitude.gyro_noise`).
pub fn vehicle_config(
    s: &Scenario,
    wheels: [PipelineConfig; 2],
) -> Result<VehicleConfig, ScenarioError> {
    let mut all = [PipelineConfig::default(); MAX_WHEELS];
    all[..2].copy_from_slice(&wheels);
    let cfg = VehicleConfig {
        vehicle: vehicle_params(s)?,
        attitude: s.estimator.attitude,
        velocity: s.estimator.velocity,
        wheels: all,
    };
    Vehicle::new(&cfg).map_err(|e| vehicle_error(e, s))?;
    Ok(cfg)
}

/// A refusal of the core's vehicle configuration, named by its scenario path.
fn vehicle_error(e: VehicleConfigError, s: &Scenario) -> ScenarioError {
    if let Some(i) = e.wheel {
        return scenario_error(e.error, s, usize::from(i));
    }
    let core = ScenarioError::from(e.error);
    let field = match core.field.split_once('.') {
        Some(("vehicle", "track_width")) => "vehicle.track".to_string(),
        Some(("vehicle", _)) if core.field.contains("effective_track") => {
            "estimator.vehicle.effective_track".to_string()
        }
        Some(("vehicle" | "attitude" | "velocity", _)) => format!("estimator.{}", core.field),
        _ => core.field.clone(),
    };
    ScenarioError {
        field,
        message: core.message,
    }
}

/// The other Kalman variant of a controlling configuration, estimating only: the
/// same wheel and inputs, no tracker or traction controller, the controlling
/// pipeline's applied voltage as its input ([`VoltageSource::Measured`]).
pub fn shadow_config(ctrl: &PipelineConfig) -> PipelineConfig {
    PipelineConfig {
        filter: FilterParams {
            variant: other_variant(ctrl.filter.variant),
            ..ctrl.filter
        },
        tracker: TrackerKind::None,
        traction: TractionKind::None,
        voltage_source: VoltageSource::Measured,
        ..*ctrl
    }
}

/// The Kalman variant recorded beside `v` (augmented ↔ modified).
pub fn other_variant(v: FilterVariant) -> FilterVariant {
    match v {
        FilterVariant::Augmented => FilterVariant::Modified,
        _ => FilterVariant::Augmented,
    }
}

/// The record's name of a filter variant.
pub fn variant_name(v: FilterVariant) -> &'static str {
    match v {
        FilterVariant::Augmented => "augmented",
        FilterVariant::Modified => "modified",
        FilterVariant::None => "none",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::simulate;

    /// carpet_free with the SMC tracker (thesis gains, the sample-rate layer) and the
    /// gearbox friction (breakaway 0.15 N·m) as the matched load bound.
    fn free_smc(extra: &str) -> Scenario {
        let text = format!(
            "[tether]\nenabled = false\n[controller]\ntracker = \"sliding_mode\"\n\
             traction = \"none\"\n[controller.sliding_mode]\ndisturbance_bound = 0.15\n{extra}"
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
        for w in WHEELS {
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
    /// 0.15 N·m; the worst case being Ĵ 20 % low, i.e. the plant at the edge of the
    /// ±25 % box), then by ω̂'s lag and encoder quantisation.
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
    fn output_feedback_alone_sends_its_own_voltage() {
        let s = Scenario::from_toml(include_str!(
            "../../../python/traction/scenarios/carpet.toml"
        ))
        .unwrap();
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
        // The shipped Table 2 rig (experiment 5); and with the traction controller
        // off (row 7).
        let on = Scenario::from_toml(include_str!(
            "../../../python/traction/scenarios/table2.toml"
        ))
        .unwrap();
        let mut off = on.clone();
        off.controller.traction = TractionKind::None;
        let run = |s: &Scenario| simulate(s, 0).unwrap();
        let tail_mean = |r: &crate::Record, col: &str| {
            let a = r.get(col).unwrap();
            a[a.len() - 200..].iter().sum::<f64>() / 200.0
        };
        let (r_on, r_off) = (run(&on), run(&off));
        for w in WHEELS {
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
    fn validation_names_the_scenario_fields() {
        let cases = [
            (
                "[controller.slip_velocity]\neta = -1.0\n",
                "controller.slip_velocity.eta",
            ),
            (
                "[controller.slip_velocity]\nepsilon = -1.0\n",
                "controller.slip_velocity.epsilon",
            ),
            (
                "[controller.slip_velocity]\nslip_inertia = 1e9\n",
                "controller.slip_velocity.slip_inertia",
            ),
            (
                "[controller.slip_ratio]\nlambda_target = 1.0\n",
                "controller.slip_ratio.lambda_target",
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
                "[controller.left.sliding_mode]\nk0 = -5.0\n",
                "controller.left.sliding_mode.k0",
            ),
            (
                "[controller.sliding_mode]\ninertia_uncertainty = 1.0\n",
                "controller.sliding_mode.inertia_uncertainty",
            ),
            (
                "[controller.right.output_feedback]\nkp = -1.0\n",
                "controller.right.output_feedback.kp",
            ),
            (
                "[estimator.detector]\nonset_slip = -1.0\n",
                "estimator.detector.onset_slip",
            ),
            (
                "[estimator.accel]\ncutoff = 0.0\n",
                "estimator.accel.cutoff",
            ),
            ("[controller]\ntracker = \"none\"\n", "controller.traction"),
        ];
        for (text, field) in cases {
            let e = Scenario::from_toml(text).unwrap_err();
            assert_eq!(e.field, field, "{text}: {e}");
            assert!(
                e.message.contains("allowed") || e.message.contains("traction controller"),
                "{e}"
            );
            assert!(e.to_string().starts_with(&format!("{field}: ")), "{e}");
        }
        let e = Scenario::from_toml("[controller.slip_velocity]\ndecay_rate = -0.2\n").unwrap_err();
        assert_eq!(e.field, "controller.slip_velocity.decay_rate");
        assert!(e.message.contains("decay_rate = 0.2"), "{e}");
        // Unknown keys and variants name their table path and the line.
        for (bad, field) in [
            ("[controller]\ntracker = \"pid\"\n", "controller.tracker"),
            ("[controller]\ntraction = \"abs\"\n", "controller.traction"),
            (
                "[controller.slip_velocity]\ngain = 1.0\n",
                "controller.slip_velocity.gain",
            ),
        ] {
            let e = Scenario::from_toml(bad).unwrap_err();
            assert_eq!(e.field, field, "{bad}");
            assert!(e.message.starts_with("line 2: unknown"), "{e}");
        }
        // An unknown key in a wheel's overrides is named with the wheel.
        let e = Scenario::from_toml("[controller.left.sliding_mode]\nk00 = 1.0\n").unwrap_err();
        assert_eq!(e.field, "controller.left.sliding_mode.k00", "{e}");
        let e = Scenario::from_toml("[surface\nd = 1\n").unwrap_err();
        assert_eq!(e.field, "toml", "a syntax error has no field: {e}");
    }

    #[test]
    fn wheel_overrides_apply_to_their_wheel_only() {
        let s = Scenario::from_toml(include_str!(
            "../../../python/traction/scenarios/table2.toml"
        ))
        .unwrap();
        let (r, l) = (
            pipeline_config(&s, 0).unwrap(),
            pipeline_config(&s, 1).unwrap(),
        );
        assert_eq!((r.sliding_mode.k0, r.sliding_mode.k1), (400.0, 40.0));
        assert_eq!((l.sliding_mode.k0, l.sliding_mode.k1), (1600.0, 80.0));
        assert_eq!(l.sliding_mode.disturbance_bound, 1.0);
        assert_eq!(r.slip_velocity, l.slip_velocity);
    }

    /// The estimator's vehicle is the plant's: kind, two wheels right/left, the
    /// track; `imu` from the scenario (the rig: the thesis's single axis unless told,
    /// a vehicle: the IMU); a skid steer's effective track from its reference track;
    /// `[estimator.vehicle]` over them with the core's defaults for the rest.
    #[test]
    fn vehicle_params_come_from_the_scenario() {
        let rig = vehicle_params(&Scenario::default()).unwrap();
        assert_eq!(rig.kind, CoreKind::SingleAxle);
        assert_eq!(rig.imu, ImuKind::ForwardAxis);
        assert_eq!(
            (rig.wheel_count, rig.sides[0], rig.sides[1]),
            (2, Side::Right, Side::Left)
        );
        let d = VehicleParams::default();
        assert_eq!(
            (rig.slip_noise, rig.fault_time),
            (d.slip_noise, d.fault_time)
        );
        let imu = "[sensors.imu]\nenabled = true\n[estimator.vehicle]\nimu = \"three_axis\"\n\
                   fault_time = 0.3\n";
        let p = vehicle_params(&Scenario::from_toml(imu).unwrap()).unwrap();
        assert_eq!((p.imu, p.fault_time), (ImuKind::ThreeAxis, 0.3));
        let veh = "[tether]\nenabled = false\n[vehicle]\nkind = \"differential\"\ntrack = 0.3\n";
        let p = vehicle_params(&Scenario::from_toml(veh).unwrap()).unwrap();
        assert_eq!(
            (p.kind, p.imu, p.track_width, p.effective_track),
            (CoreKind::Differential, ImuKind::ThreeAxis, 0.3, 0.0)
        );
        let skid = "[tether]\nenabled = false\n[motor]\ninertia = 2e-3\n[vehicle]\n\
                    kind = \"skid_steer\"\nreference_track = 0.35\n";
        let p = vehicle_params(&Scenario::from_toml(skid).unwrap()).unwrap();
        assert_eq!((p.kind, p.effective_track), (CoreKind::SkidSteer, 0.35));
        let own = format!("{skid}[estimator.vehicle]\neffective_track = 0.4\n");
        let p = vehicle_params(&Scenario::from_toml(&own).unwrap()).unwrap();
        assert_eq!(p.effective_track, 0.4);
        // the attitude and velocity tables are the core's, straight
        let s = Scenario::from_toml(
            "[estimator.attitude]\ngyro_noise = 1e-4\n[estimator.velocity]\naccel_noise = 1.5e-3\n",
        )
        .unwrap();
        let c = vehicle_config(
            &s,
            [
                pipeline_config(&s, 0).unwrap(),
                pipeline_config(&s, 1).unwrap(),
            ],
        )
        .unwrap();
        assert_eq!(
            (c.attitude.gyro_noise, c.velocity.accel_noise),
            (1e-4, 1.5e-3)
        );
        assert_eq!(
            c.attitude.accel_noise,
            AttitudeParams::default().accel_noise
        );
    }

    #[test]
    fn vehicle_estimator_errors_name_the_scenario_field() {
        let veh = "[tether]\nenabled = false\n[vehicle]\nkind = \"differential\"\n";
        for (text, field, says) in [
            (
                "[estimator.vehicle]\nfault_tme = 0.2\n",
                "estimator.vehicle.fault_tme",
                "unknown",
            ),
            (
                "[estimator.vehicle]\ntrack_width = 0.3\n",
                "estimator.vehicle.track_width",
                "vehicle.track",
            ),
            (
                "[estimator.vehicle]\nkind = \"skid_steer\"\n",
                "estimator.vehicle.kind",
                "vehicle.kind",
            ),
            (
                "[estimator.vehicle]\nsides = [\"left\", \"right\"]\n",
                "estimator.vehicle.sides",
                "motors",
            ),
            (
                "[estimator.vehicle]\nimu = \"three_axis\"\n",
                "estimator.vehicle.imu",
                "[sensors.imu]",
            ),
            (
                "[estimator.vehicle]\nimu = \"two_axis\"\n",
                "estimator.vehicle.imu",
                "unknown variant",
            ),
            (
                "[estimator.vehicle]\nfault_time = 0.0\n",
                "estimator.vehicle.fault_time",
                "allowed",
            ),
            (
                "[estimator.vehicle]\nfault_time = \"fast\"\n",
                "estimator.vehicle.fault_time",
                "invalid type",
            ),
            (
                "[estimator.attitude]\ngyro_noise = -1.0\n",
                "estimator.attitude.gyro_noise",
                "allowed",
            ),
            (
                "[estimator.velocity]\ngate = 0.5\n",
                "estimator.velocity.gate",
                "allowed",
            ),
            (
                "[estimator.velocity]\ngaet = 5.0\n",
                "estimator.velocity.gaet",
                "unknown",
            ),
        ] {
            let e = Scenario::from_toml(text).unwrap_err();
            assert_eq!(e.field, field, "{text}: {e}");
            assert!(e.message.contains(says), "{text}: {e}");
        }
        // a differential drive's effective track is its track
        let e = Scenario::from_toml(&format!(
            "{veh}[estimator.vehicle]\neffective_track = 0.5\n"
        ))
        .unwrap_err();
        assert_eq!(e.field, "estimator.vehicle.effective_track", "{e}");
        assert!(e.message.contains("skid steer"), "{e}");
    }
}
