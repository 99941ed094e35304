//! Estimator configuration (serde) shared by scenarios (`[estimator]`) and by
//! `traction analyze` (the JSON built from a ROBOT.toml), and the per-wheel
//! estimation chain built from it: speed filter → α̂, α̇̂ → detector.
use crate::scenario::{check, ScenarioError};
use serde::{Deserialize, Serialize};
use traction_core::detect::{
    DetectorConfig, DetectorInput, DetectorOutput, TractionDetector, TractionState,
};
use traction_core::estimate::accel::{
    AccelConditioner, AccelConfig, AccelOutput, AccelSample, VelocityConfig,
};
use traction_core::estimate::kalman::{
    AugmentedKalman, AugmentedKalmanConfig, ModifiedKalman, ModifiedKalmanConfig, SpeedEstimate,
    SpeedFilter, SpeedMeasurement, SpeedNoise,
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
    /// σ_θ of one angle reading \[rad\], [0, 1]. Default: encoder quantisation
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
    /// Stationary calibration window at the start \[s\], [0, 60]. Default 0.5.
    pub bias_window: f64,
    /// Low-pass cutoff [rad/s], (0, 1e5]. Default 50.
    pub cutoff: f64,
    /// Bias used without a window [m/s²], [−100, 100]. Default 0.
    pub initial_bias: f64,
    /// v̂ at the start [m/s], [−100, 100]. Default 0 (the run starts at rest); for a
    /// log that starts moving (then use `bias_window` = 0). Logs only (`traction
    /// analyze`); a scenario refuses a non-zero value.
    pub initial_velocity: f64,
    /// Odometry aiding of v̂ \[s\], [0, 1e4]; 0 = off (default). In the offline chain
    /// v̂ ← v̂ + (dt/τ)(r·ω̂ − v̂) while the detector says grip (state 0), none
    /// otherwise: the accelerometer's drift is bounded (a bias b gives b·τ instead of
    /// b·t) at the price of pulling α̂ toward 0 with time constant τ during grip.
    /// Choose τ several times longer than a traction-loss episode. Logs only; a
    /// scenario refuses a non-zero value.
    pub aiding_time_constant: f64,
}

impl Default for AccelSpec {
    fn default() -> Self {
        let d = AccelConfig::default();
        let v = VelocityConfig::default();
        Self {
            bias_window: d.bias_window,
            cutoff: d.cutoff,
            initial_bias: d.initial_bias,
            initial_velocity: v.initial_velocity,
            aiding_time_constant: v.aiding_time_constant,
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
    /// \[s\]
    pub onset_hold: f64,
    /// [rad/s]
    pub pure_slip_ground_speed: f64,
    /// [rad/s²]
    pub pure_slip_rate: f64,
    /// \[s\]
    pub pure_slip_hold: f64,
    /// [rad/s]
    pub release_slip: f64,
    /// \[s\]
    pub release_hold: f64,
    /// \[s\]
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
    /// Validate against a nominal step `dt` \[s\].
    pub fn validate(&self, dt: f64) -> Result<(), ScenarioError> {
        let f = &self.filter;
        if let Some(a) = f.angle_noise {
            check("estimator.filter.angle_noise", a, 0.0, 1.0)?;
        }
        check("estimator.filter.speed_noise", f.speed_noise, 0.0, 100.0)?;
        self.accel_config()?;
        self.velocity_config()?;
        // The simulator's chain (run.rs) has no odometry reference and starts at rest:
        // refuse rather than ignore the log-only options.
        let d = AccelSpec::default();
        for (name, v, dv) in [
            (
                "estimator.accel.initial_velocity",
                self.accel.initial_velocity,
                d.initial_velocity,
            ),
            (
                "estimator.accel.aiding_time_constant",
                self.accel.aiding_time_constant,
                d.aiding_time_constant,
            ),
        ] {
            if v != dv {
                return Err(ScenarioError {
                    field: name.into(),
                    message: format!(
                        "{name} = {v}: only for logs (`traction analyze`); a simulated run \
                         starts at rest and is not aided"
                    ),
                });
            }
        }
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

    /// The validated initial velocity and aiding of v̂.
    pub fn velocity_config(&self) -> Result<VelocityConfig, ScenarioError> {
        VelocityConfig::new(self.accel.initial_velocity, self.accel.aiding_time_constant)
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
        self.judge(&w, accel, radius, dt)
    }

    /// The rest of a step once the filter has run: α̂, α̇̂ from the filtered speed `w`
    /// and the accelerometer output, then the detector.
    #[inline]
    pub fn judge(
        &mut self,
        w: &SpeedEstimate,
        accel: &AccelOutput,
        radius: f64,
        dt: f64,
    ) -> ChainOutput {
        let slip = combine(w, accel, radius);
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
    /// Wheel radius \[m\].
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

/// One wheel's whole offline chain — accelerometer conditioner, speed filter, α̂,
/// detector — with its state kept between calls, so a log can be run in chunks:
/// [`OfflineChain::run`] over consecutive pieces of a log gives exactly what one call
/// over the whole log gives (and [`run_offline`] is one such call).
///
/// Order within a step: the speed filter first (ω̂ₖ), then the accelerometer with the
/// odometry reference v_ref = r·ω̂ₖ when `accel.aiding_time_constant` > 0 and the
/// detector said grip at the previous step (NaN otherwise: a suspected slip is not
/// aided away), then α̂ = ω̂ − v̂/r and the detector. Without aiding the filter and
/// the accelerometer are independent, so this is the order of [`WheelChain::step`].
#[derive(Debug, Clone)]
pub struct OfflineChain {
    radius: f64,
    dt_nom: f64,
    aided: bool,
    accel: AccelConditioner,
    chain: WheelChain,
    grip: bool,
    last_t: Option<f64>,
}

impl OfflineChain {
    /// A chain at the start of a log. `dt_nom` \[s\], (0, 1e3]: the step used for the
    /// first sample and for the augmented filter's gain (the median step of the log,
    /// [`nominal_dt`], for results equal to [`run_offline`]'s).
    ///
    /// # Errors
    /// A field out of range (named), no speed noise, or a bad `dt_nom`.
    pub fn new(spec: &OfflineSpec, dt_nom: f64) -> Result<Self, ScenarioError> {
        check("wheel_radius", spec.wheel_radius, 1e-4, 10.0)?;
        let model = match &spec.model {
            Some(m) => {
                WheelModel::new(m.inertia, m.damping, m.input_gain).map_err(ScenarioError::from)?
            }
            None => WheelModel::kinematic(),
        };
        check("dt", dt_nom, 1e-9, 1e3)?;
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
        let chain = WheelChain {
            filter,
            detector: TractionDetector::new(est.detector.config()?),
        };
        let acc = est.accel_config()?;
        let vel = est.velocity_config()?;
        Ok(Self {
            radius: spec.wheel_radius,
            dt_nom,
            aided: vel.aided(),
            accel: AccelConditioner::with_velocity(acc, vel),
            chain,
            grip: true,
            last_t: None,
        })
    }

    /// The nominal step \[s\] given to [`OfflineChain::new`].
    pub fn nominal_dt(&self) -> f64 {
        self.dt_nom
    }

    /// Steps run so far have ended at this time \[s\] (None before the first).
    pub fn last_time(&self) -> Option<f64> {
        self.last_t
    }

    /// One step at time `t` \[s\]: `omega` [rad/s] (NaN = no sample), `input` (NaN =
    /// unknown), `accel` forward specific force [m/s²] (NaN = missing), `pitch` \[rad\]
    /// (NaN = unknown). Returns the values of [`OFFLINE_COLUMNS`], in order. The step's
    /// dt is `t` minus the previous call's `t` (the nominal step for the first; a
    /// non-increasing step is flagged `BAD_DT` and held).
    #[inline]
    pub fn step(
        &mut self,
        t: f64,
        omega: f64,
        input: f64,
        accel: f64,
        pitch: f64,
    ) -> [f64; OFFLINE_COLUMNS.len()] {
        let dt = match self.last_t {
            None => self.dt_nom,
            Some(prev) => t - prev,
        };
        self.last_t = Some(t);
        let w = self
            .chain
            .filter
            .step(SpeedMeasurement { omega, input }, dt);
        // Odometry reference only while the wheel grips (state of the previous step).
        let v_ref = if self.aided && self.grip && w.omega.is_finite() {
            self.radius * w.omega
        } else {
            f64::NAN
        };
        let a = self.accel.step_aided(
            AccelSample {
                forward: accel,
                pitch,
            },
            v_ref,
            dt,
        );
        let o = self.chain.judge(&w, &a, self.radius, dt);
        self.grip = o.detector.state == TractionState::Grip;
        [
            o.slip.omega,
            o.slip.ground_speed,
            o.slip.alpha,
            o.slip.alpha_dot,
            o.slip.disturbance,
            a.accel,
            a.velocity,
            o.detector.state as u8 as f64,
            (o.slip.flags | o.detector.flags) as f64,
            omega,
        ]
    }

    /// Run consecutive samples (the arrays of [`run_offline`]) and return the columns
    /// of [`OFFLINE_COLUMNS`] for them; the state carries over to the next call.
    ///
    /// # Errors
    /// An array whose length differs from `t`'s (nothing is run).
    pub fn run(
        &mut self,
        t: &[f64],
        omega: &[f64],
        input: &[f64],
        accel: &[f64],
        pitch: &[f64],
    ) -> Result<Vec<Vec<f64>>, ScenarioError> {
        let n = t.len();
        check_lengths(n, omega, input, accel, pitch)?;
        let mut cols = vec![Vec::with_capacity(n); OFFLINE_COLUMNS.len()];
        for k in 0..n {
            let row = self.step(t[k], omega[k], input[k], accel[k], pitch[k]);
            for (c, v) in cols.iter_mut().zip(row) {
                c.push(v);
            }
        }
        Ok(cols)
    }
}

fn check_lengths(
    n: usize,
    omega: &[f64],
    input: &[f64],
    accel: &[f64],
    pitch: &[f64],
) -> Result<(), ScenarioError> {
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
    Ok(())
}

/// Run one wheel's estimation chain over a log already on one timeline: an
/// [`OfflineChain`] with the log's [`nominal_dt`], run once over all of it.
///
/// `t` \[s\] (increasing; a non-increasing step is flagged `BAD_DT` and held),
/// `omega` [rad/s] (NaN = no sample at this step), `input` (NaN = unknown),
/// `accel` forward specific force [m/s²] (NaN = missing), `pitch` \[rad\] or NaN.
/// Returns the columns of [`OFFLINE_COLUMNS`].
pub fn run_offline(
    spec: &OfflineSpec,
    t: &[f64],
    omega: &[f64],
    input: &[f64],
    accel: &[f64],
    pitch: &[f64],
) -> Result<Vec<Vec<f64>>, ScenarioError> {
    check_lengths(t.len(), omega, input, accel, pitch)?;
    OfflineChain::new(spec, nominal_dt(t))?.run(t, omega, input, accel, pitch)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(accel: AccelSpec) -> OfflineSpec {
        OfflineSpec {
            wheel_radius: 0.1,
            model: None,
            filter: FilterSpec {
                speed_noise: 0.05,
                ..FilterSpec::default()
            },
            accel,
            detector: DetectorSpec::default(),
        }
    }

    /// A log that starts moving at 0.2 m/s (2 rad/s), wheel speed at 1/10 of the
    /// accelerometer's rate, a biased accelerometer, and a spin-up (slip) at 6–7 s.
    fn log(n: usize) -> [Vec<f64>; 5] {
        let dt = 0.01;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
        let omega = t
            .iter()
            .enumerate()
            .map(|(k, &tk)| {
                if k % 10 != 0 {
                    f64::NAN
                } else if (6.0..7.0).contains(&tk) {
                    2.0 + 20.0 * (tk - 6.0)
                } else {
                    2.0
                }
            })
            .collect();
        let input = vec![f64::NAN; n];
        let accel = t.iter().map(|&tk| 0.04 + 0.05 * (7.0 * tk).sin()).collect();
        let pitch = vec![f64::NAN; n];
        [t, omega, input, accel, pitch]
    }

    fn col<'a>(cols: &'a [Vec<f64>], name: &str) -> &'a [f64] {
        &cols[OFFLINE_COLUMNS.iter().position(|c| *c == name).unwrap()]
    }

    #[test]
    fn chunks_equal_one_call() {
        let [t, om, u, a, p] = log(1234);
        let accel = AccelSpec {
            bias_window: 0.0,
            initial_velocity: 0.2,
            aiding_time_constant: 3.0,
            ..AccelSpec::default()
        };
        let s = spec(accel);
        let whole = run_offline(&s, &t, &om, &u, &a, &p).unwrap();
        let mut chain = OfflineChain::new(&s, nominal_dt(&t)).unwrap();
        let mut got = vec![Vec::new(); OFFLINE_COLUMNS.len()];
        let mut k = 0;
        for len in [1, 0, 7, 100, 333, 1000] {
            let e = (k + len).min(t.len());
            let c = chain
                .run(&t[k..e], &om[k..e], &u[k..e], &a[k..e], &p[k..e])
                .unwrap();
            for (g, c) in got.iter_mut().zip(c) {
                g.extend(c);
            }
            k = e;
        }
        assert_eq!(k, t.len());
        for (g, w) in got.iter().zip(&whole) {
            assert_eq!(g.len(), w.len());
            for (x, y) in g.iter().zip(w) {
                assert!(x.to_bits() == y.to_bits(), "{x} vs {y}");
            }
        }
    }

    #[test]
    fn aiding_bounds_the_drift_and_initial_velocity_removes_the_start_offset() {
        let [t, om, u, a, p] = log(2000);
        let base = AccelSpec {
            bias_window: 0.0,
            ..AccelSpec::default()
        };
        let plain = run_offline(&spec(base.clone()), &t, &om, &u, &a, &p).unwrap();
        let v0 = AccelSpec {
            initial_velocity: 0.2,
            ..base.clone()
        };
        let started = run_offline(&spec(v0.clone()), &t, &om, &u, &a, &p).unwrap();
        let aided_spec = AccelSpec {
            aiding_time_constant: 2.0,
            ..v0
        };
        let aided = run_offline(&spec(aided_spec), &t, &om, &u, &a, &p).unwrap();
        // At the start α̂ ≈ ω − 0 = 2 rad/s without v₀, ≈ 0 with it.
        assert!((col(&plain, "alpha")[5] - 2.0).abs() < 0.1);
        assert!(col(&started, "alpha")[5].abs() < 0.1);
        // The bias 0.04 m/s² drifts v̂ by 0.04·t: at 5.9 s (before the slip)
        // 0.24 m/s, α̂ ≈ −2.4 rad/s unaided; aided, the error tends to b·τ/r = 0.8
        // rad/s (0.95 of it after 2.95 τ), plus ≈ 0.1 rad/s from the sine.
        let k = 590;
        let (free, aid) = (col(&started, "alpha")[k], col(&aided, "alpha")[k]);
        assert!((free + 2.4).abs() < 0.2, "{free}");
        assert!((aid + 0.8).abs() < 0.15, "{aid}");
        // The spin-up at 6–7 s is still a traction loss when aided.
        let state = col(&aided, "state");
        assert!((600..720).any(|k| state[k] != 0.0));
        // Defaults: the aided machinery changes nothing.
        let d = run_offline(&spec(base.clone()), &t, &om, &u, &a, &p).unwrap();
        assert_eq!(format!("{d:?}"), format!("{plain:?}"));
    }

    #[test]
    fn scenario_refuses_log_only_options_and_ranges_are_named() {
        let mut e = EstimatorSpec::default();
        assert!(e.validate(0.01).is_ok());
        e.accel.aiding_time_constant = 2.0;
        assert_eq!(
            e.validate(0.01).unwrap_err().field,
            "estimator.accel.aiding_time_constant"
        );
        let s = spec(AccelSpec {
            aiding_time_constant: -1.0,
            ..AccelSpec::default()
        });
        let err = OfflineChain::new(&s, 0.01).unwrap_err();
        assert_eq!(err.field, "estimator.accel.aiding_time_constant");
        let s = spec(AccelSpec {
            initial_velocity: f64::NAN,
            ..AccelSpec::default()
        });
        let err = OfflineChain::new(&s, 0.01).unwrap_err();
        assert_eq!(err.field, "estimator.accel.initial_velocity");
        assert_eq!(
            OfflineChain::new(&spec(AccelSpec::default()), 0.0)
                .unwrap_err()
                .field,
            "dt"
        );
    }
}
