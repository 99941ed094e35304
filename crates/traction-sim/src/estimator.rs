//! Estimator configuration (serde) shared by scenarios (`[estimator]`) and by
//! `traction analyze` (the JSON built from a ROBOT.toml), and the per-wheel
//! estimation chain built from it: speed filter → α̂, α̇̂ → detector.
use crate::scenario::{check, ScenarioError};
use serde::{Deserialize, Serialize};
use traction_core::detect::{DetectorConfig, DetectorInput, DetectorOutput, TractionDetector};
use traction_core::estimate::accel::{AccelConditioner, AccelConfig, AccelOutput, AccelSample};
use traction_core::estimate::kalman::{
    AugmentedKalman, AugmentedKalmanConfig, ModifiedKalman, ModifiedKalmanConfig, SpeedFilter,
    SpeedMeasurement, SpeedNoise,
};
use traction_core::estimate::slip::{combine, SlipEstimate};
use traction_core::estimate::WheelModel;

/// Which wheel-speed filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// The thesis's modified Kalman filter (eq. 15–22).
    Modified,
    /// The augmented-state [ω, d] filter (DARE gain).
    Augmented,
}

impl Variant {
    /// Both variants, in a fixed order.
    pub const ALL: [Variant; 2] = [Variant::Augmented, Variant::Modified];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Modified => "modified",
            Variant::Augmented => "augmented",
        }
    }
}

/// `[estimator.filter]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterSpec {
    /// Filter used by controllers and reported first: "augmented" or "modified".
    /// Default "augmented" (it estimates α better: docs/benchmarks.md, summary.json).
    pub variant: Variant,
    /// σ_θ of one angle reading [rad], [0, 1]. Default: encoder quantisation
    /// (2π/counts_per_rev)/√12; required (or `speed_noise`) for logs without counts.
    pub angle_noise: Option<f64>,
    /// Extra white noise on the measured speed [rad/s], [0, 100]. Default 0.
    pub speed_noise: f64,
    /// Modified filter: process-noise intensity on ω̇ [(rad/s)²/s], (0, 1e6]. Default 50.
    pub process_noise: f64,
    /// Modified filter: disturbance-observer bandwidth [rad/s], (0, 1e4]. Default 30.
    pub observer_cutoff: f64,
    /// Modified filter: hand-tuned discrete gain in (0, 1] instead of the Riccati gain
    /// (the thesis used 0.1). Default none.
    pub gain: Option<f64>,
    /// Augmented filter: process-noise intensity on ω̇ [(rad/s)²/s], [0, 1e6]. Default 1.
    pub augmented_process_noise: f64,
    /// Augmented filter: random-walk intensity of the disturbance d
    /// [(rad/s²)²/s], (0, 1e12]. Default 2e5.
    pub disturbance_noise: f64,
}

impl Default for FilterSpec {
    fn default() -> Self {
        Self {
            variant: Variant::Augmented,
            angle_noise: None,
            speed_noise: 0.0,
            process_noise: 50.0,
            observer_cutoff: 30.0,
            gain: None,
            augmented_process_noise: 1.0,
            disturbance_noise: 2e5,
        }
    }
}

/// `[estimator.accel]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AccelSpec {
    /// Stationary calibration window at the start [s], [0, 60]. Default 0.5.
    pub bias_window: f64,
    /// Low-pass cutoff [rad/s], (0, 1e5]. Default 50.
    pub cutoff: f64,
    /// Bias used without a window [m/s²], [−100, 100]. Default 0.
    pub initial_bias: f64,
}

impl Default for AccelSpec {
    fn default() -> Self {
        let d = AccelConfig::default();
        Self {
            bias_window: d.bias_window,
            cutoff: d.cutoff,
            initial_bias: d.initial_bias,
        }
    }
}

/// `[estimator.detector]`: see [`DetectorConfig`] for each threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorSpec {
    /// [rad/s]
    pub onset_slip: f64,
    /// [rad/s²]
    pub onset_slip_rate: f64,
    /// [rad/s]
    pub loss_slip: f64,
    /// [s]
    pub onset_hold: f64,
    /// [rad/s]
    pub pure_slip_ground_speed: f64,
    /// [rad/s²]
    pub pure_slip_rate: f64,
    /// [s]
    pub pure_slip_hold: f64,
    /// [rad/s]
    pub release_slip: f64,
    /// [s]
    pub release_hold: f64,
    /// [s]
    pub rate_time_constant: f64,
}

impl Default for DetectorSpec {
    fn default() -> Self {
        let d = DetectorConfig::default();
        Self {
            onset_slip: d.onset_slip,
            onset_slip_rate: d.onset_slip_rate,
            loss_slip: d.loss_slip,
            onset_hold: d.onset_hold,
            pure_slip_ground_speed: d.pure_slip_ground_speed,
            pure_slip_rate: d.pure_slip_rate,
            pure_slip_hold: d.pure_slip_hold,
            release_slip: d.release_slip,
            release_hold: d.release_hold,
            rate_time_constant: d.rate_time_constant,
        }
    }
}

impl DetectorSpec {
    /// The validated core config.
    pub fn config(&self) -> Result<DetectorConfig, ScenarioError> {
        DetectorConfig {
            onset_slip: self.onset_slip,
            onset_slip_rate: self.onset_slip_rate,
            loss_slip: self.loss_slip,
            onset_hold: self.onset_hold,
            pure_slip_ground_speed: self.pure_slip_ground_speed,
            pure_slip_rate: self.pure_slip_rate,
            pure_slip_hold: self.pure_slip_hold,
            release_slip: self.release_slip,
            release_hold: self.release_hold,
            rate_time_constant: self.rate_time_constant,
        }
        .validate()
        .map_err(|e| prefix(e.into()))
    }
}

fn prefix(mut e: ScenarioError) -> ScenarioError {
    if !e.field.starts_with("estimator.") {
        e.field = format!("estimator.{}", e.field);
        e.message = format!("estimator.{}", e.message);
    }
    e
}

/// `[estimator]` of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorSpec {
    /// Wheel-speed filter.
    pub filter: FilterSpec,
    /// Accelerometer path.
    pub accel: AccelSpec,
    /// Traction-loss detector.
    pub detector: DetectorSpec,
}

impl EstimatorSpec {
    /// Validate against a nominal step `dt` [s].
    pub fn validate(&self, dt: f64) -> Result<(), ScenarioError> {
        let f = &self.filter;
        if let Some(a) = f.angle_noise {
            check("estimator.filter.angle_noise", a, 0.0, 1.0)?;
        }
        check("estimator.filter.speed_noise", f.speed_noise, 0.0, 100.0)?;
        self.accel_config()?;
        self.detector.config()?;
        // Build both filters with a dummy model to run the core's checks.
        let noise = SpeedNoise {
            angle_std: f.angle_noise.unwrap_or(1e-3),
            speed_std: f.speed_noise,
        };
        for v in Variant::ALL {
            self.filter(v, WheelModel::kinematic(), noise, dt)?;
        }
        Ok(())
    }

    /// The validated accelerometer config.
    pub fn accel_config(&self) -> Result<AccelConfig, ScenarioError> {
        AccelConfig::new(
            self.accel.bias_window,
            self.accel.cutoff,
            self.accel.initial_bias,
        )
        .map_err(|e| prefix(e.into()))
    }

    /// A speed filter of `variant` for `model`.
    pub fn filter(
        &self,
        variant: Variant,
        model: WheelModel,
        noise: SpeedNoise,
        dt: f64,
    ) -> Result<SpeedFilter, ScenarioError> {
        let f = &self.filter;
        Ok(match variant {
            Variant::Modified => SpeedFilter::Modified(ModifiedKalman::new(
                ModifiedKalmanConfig::new(model, noise, f.process_noise, f.observer_cutoff, f.gain)
                    .map_err(|e| prefix(e.into()))?,
            )),
            Variant::Augmented => SpeedFilter::Augmented(AugmentedKalman::new(
                AugmentedKalmanConfig::new(
                    model,
                    noise,
                    f.augmented_process_noise,
                    f.disturbance_noise,
                    dt,
                )
                .map_err(|e| prefix(e.into()))?,
            )),
        })
    }
}

/// The estimation chain of one wheel for one filter variant.
#[derive(Debug, Clone)]
pub struct WheelChain {
    /// Speed filter.
    pub filter: SpeedFilter,
    /// Detector.
    pub detector: TractionDetector,
}

/// One step's result of a [`WheelChain`].
#[derive(Debug, Clone, Copy, Default)]
pub struct ChainOutput {
    /// α̂ and friends.
    pub slip: SlipEstimate,
    /// Detector.
    pub detector: DetectorOutput,
}

impl WheelChain {
    /// One step given a speed measurement and the (shared) accelerometer output.
    #[inline]
    pub fn step(
        &mut self,
        m: SpeedMeasurement,
        accel: &AccelOutput,
        radius: f64,
        dt: f64,
    ) -> ChainOutput {
        let w = self.filter.step(m, dt);
        let slip = combine(&w, accel, radius);
        // Before the accelerometer is calibrated v̂ is not known: do not judge traction.
        let det = if accel.flags & traction_core::flags::CALIBRATING != 0 {
            self.detector.step(
                DetectorInput {
                    alpha: 0.0,
                    alpha_dot: 0.0,
                    ground_speed: 0.0,
                },
                dt,
            )
        } else {
            self.detector.step(
                DetectorInput {
                    alpha: slip.alpha,
                    alpha_dot: slip.alpha_dot,
                    ground_speed: slip.ground_speed,
                },
                dt,
            )
        };
        ChainOutput {
            slip,
            detector: det,
        }
    }
}

/// `model` of an offline spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// Ĵ [kg·m²].
    pub inertia: f64,
    /// B̂ [N·m·s/rad].
    pub damping: f64,
    /// N·m per unit of the logged input.
    pub input_gain: f64,
}

/// Estimator configuration for logs (`traction analyze`): JSON built from ROBOT.toml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OfflineSpec {
    /// Wheel radius [m].
    pub wheel_radius: f64,
    /// Motor model, or null for a kinematic filter.
    #[serde(default)]
    pub model: Option<ModelSpec>,
    /// Filter.
    #[serde(default)]
    pub filter: FilterSpec,
    /// Accelerometer path.
    #[serde(default)]
    pub accel: AccelSpec,
    /// Detector.
    #[serde(default)]
    pub detector: DetectorSpec,
}

/// Columns produced by [`run_offline`], in order.
pub const OFFLINE_COLUMNS: [&str; 10] = [
    "omega_hat",
    "ground_speed",
    "alpha",
    "alpha_dot",
    "disturbance",
    "accel",
    "velocity",
    "state",
    "flags",
    "omega_meas",
];

/// Run one wheel's estimation chain over a log already on one timeline.
///
/// `t` [s] (increasing; a non-increasing step is flagged `BAD_DT` and held),
/// `omega` [rad/s] (NaN = no sample at this step), `input` (NaN = unknown),
/// `accel` forward specific force [m/s²] (NaN = missing), `pitch` [rad] or NaN.
/// Returns the columns of [`OFFLINE_COLUMNS`].
pub fn run_offline(
    spec: &OfflineSpec,
    t: &[f64],
    omega: &[f64],
    input: &[f64],
    accel: &[f64],
    pitch: &[f64],
) -> Result<Vec<Vec<f64>>, ScenarioError> {
    let n = t.len();
    for (name, len) in [
        ("omega", omega.len()),
        ("input", input.len()),
        ("accel", accel.len()),
        ("pitch", pitch.len()),
    ] {
        if len != n {
            return Err(ScenarioError {
                field: name.into(),
                message: format!("has {len} samples, the time axis has {n}"),
            });
        }
    }
    check("wheel_radius", spec.wheel_radius, 1e-4, 10.0)?;
    let model = match &spec.model {
        Some(m) => {
            WheelModel::new(m.inertia, m.damping, m.input_gain).map_err(ScenarioError::from)?
        }
        None => WheelModel::kinematic(),
    };
    let dt_nom = nominal_dt(t);
    let est = EstimatorSpec {
        filter: spec.filter.clone(),
        accel: spec.accel.clone(),
        detector: spec.detector.clone(),
    };
    let angle = spec.filter.angle_noise.unwrap_or(0.0);
    if angle == 0.0 && spec.filter.speed_noise == 0.0 {
        return Err(ScenarioError {
            field: "estimator.filter.angle_noise".into(),
            message: "set filter.angle_noise [rad] (encoder resolution/√12) or filter.speed_noise [rad/s] for this log".into(),
        });
    }
    let noise = SpeedNoise {
        angle_std: angle,
        speed_std: spec.filter.speed_noise,
    };
    let filter = est.filter(spec.filter.variant, model, noise, dt_nom)?;
    let mut chain = WheelChain {
        filter,
        detector: TractionDetector::new(est.detector.config()?),
    };
    let mut acc = AccelConditioner::new(est.accel_config()?);
    let mut cols = vec![Vec::with_capacity(n); OFFLINE_COLUMNS.len()];
    for k in 0..n {
        let dt = if k == 0 { dt_nom } else { t[k] - t[k - 1] };
        let a = acc.step(
            AccelSample {
                forward: accel[k],
                pitch: pitch[k],
            },
            dt,
        );
        let o = chain.step(
            SpeedMeasurement {
                omega: omega[k],
                input: input[k],
            },
            &a,
            spec.wheel_radius,
            dt,
        );
        let row = [
            o.slip.omega,
            o.slip.ground_speed,
            o.slip.alpha,
            o.slip.alpha_dot,
            o.slip.disturbance,
            a.accel,
            a.velocity,
            o.detector.state as u8 as f64,
            (o.slip.flags | o.detector.flags) as f64,
            omega[k],
        ];
        for (c, v) in cols.iter_mut().zip(row) {
            c.push(v);
        }
    }
    Ok(cols)
}

/// Median step of an increasing time axis (a robust nominal dt).
pub fn nominal_dt(t: &[f64]) -> f64 {
    let mut d: Vec<f64> = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    if d.is_empty() {
        return 0.01;
    }
    d.sort_by(|a, b| a.partial_cmp(b).unwrap());
    d[d.len() / 2]
}
