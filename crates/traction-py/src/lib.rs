//! PyO3 glue only: arrays in, arrays out. All logic lives in `traction-core`
//! and `traction-sim`.
#![deny(missing_docs)]

use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use traction_core::pipeline::PipelineConfig;
use traction_core::tire::MagicFormula;
use traction_core::vehicle::VehicleConfig;
use traction_sim::estimator::{nominal_dt, run_offline, OfflineChain, OFFLINE_COLUMNS};
use traction_sim::offline_vehicle::{
    OfflineVehicle, VehicleLog, VEHICLE_COLUMNS, VEHICLE_WHEEL_COLUMNS,
};
use traction_sim::{Record, Scenario, ScenarioError};

fn err(e: ScenarioError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn record_to_dict<'py>(py: Python<'py>, r: Record) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in r.names.into_iter().zip(r.columns) {
        d.set_item(name, PyArray1::from_vec(py, col))?;
    }
    Ok(d)
}

/// Parse and validate a scenario (TOML text); return it, resolved with all
/// defaults, as JSON. Raises ValueError naming the field on bad input.
#[pyfunction]
fn validate_scenario(toml: &str) -> PyResult<String> {
    let s = Scenario::from_toml(toml).map_err(err)?;
    serde_json::to_string(&s).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The default scenario as TOML (every field with its default).
#[pyfunction]
fn default_scenario() -> PyResult<String> {
    toml_string(&Scenario::default())
}

fn toml_string(s: &Scenario) -> PyResult<String> {
    let v = serde_json::to_value(s).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(serde_json::to_string(&v).unwrap_or_default())
}

/// Simulate one scenario (TOML text) with `seed`; returns a dict of 1-D float64
/// arrays sampled at the control rate (see the docs for the column names).
#[pyfunction]
fn simulate<'py>(py: Python<'py>, toml: &str, seed: u64) -> PyResult<Bound<'py, PyDict>> {
    let s = Scenario::from_toml(toml).map_err(err)?;
    let rec = py
        .detach(|| traction_sim::simulate(&s, seed))
        .map_err(err)?;
    record_to_dict(py, rec)
}

/// Simulate one scenario (TOML text) of any kind with `seed`: a vehicle
/// (`[vehicle] kind = "differential"` or `"skid_steer"`) or the single-axle rig
/// with its 3-axis IMU (`[sensors.imu] enabled = true`, every other column as
/// `simulate`). Returns a dict of 1-D float64 arrays at the control rate.
#[pyfunction]
fn simulate_vehicle<'py>(py: Python<'py>, toml: &str, seed: u64) -> PyResult<Bound<'py, PyDict>> {
    let s = Scenario::from_toml(toml).map_err(err)?;
    let rec = py
        .detach(|| traction_sim::vehicle::simulate(&s, seed))
        .map_err(err)?;
    record_to_dict(py, rec)
}

/// Simulate many (scenario TOML, seed) jobs in parallel on all cores; returns a
/// list of dicts in job order. Invalid scenarios raise before anything runs.
#[pyfunction]
fn simulate_batch<'py>(
    py: Python<'py>,
    tomls: Vec<String>,
    seeds: Vec<u64>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    if tomls.len() != seeds.len() {
        return Err(PyValueError::new_err(format!(
            "simulate_batch: {} scenarios but {} seeds",
            tomls.len(),
            seeds.len()
        )));
    }
    let mut jobs = Vec::with_capacity(tomls.len());
    for (t, seed) in tomls.iter().zip(seeds) {
        jobs.push((Scenario::from_toml(t).map_err(err)?, seed));
    }
    let results = py.detach(|| traction_sim::batch::run_batch(&jobs));
    results
        .into_iter()
        .map(|r| record_to_dict(py, r.map_err(err)?))
        .collect()
}

fn mf(b: f64, c: f64, d: f64, e: f64) -> PyResult<MagicFormula> {
    MagicFormula::new(b, c, d, e).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// μ(κ) of the Magic Formula (eq. 1) for an array of slips.
#[pyfunction]
fn magic_formula<'py>(
    py: Python<'py>,
    b: f64,
    c: f64,
    d: f64,
    e: f64,
    slip: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m = mf(b, c, d, e)?;
    let out: Vec<f64> = slip.as_array().iter().map(|&k| m.mu(k)).collect();
    Ok(PyArray1::from_vec(py, out))
}

/// dμ/dκ of the Magic Formula for an array of slips.
#[pyfunction]
fn magic_formula_slope<'py>(
    py: Python<'py>,
    b: f64,
    c: f64,
    d: f64,
    e: f64,
    slip: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m = mf(b, c, d, e)?;
    let out: Vec<f64> = slip.as_array().iter().map(|&k| m.dmu_dslip(k)).collect();
    Ok(PyArray1::from_vec(py, out))
}

/// (κ_peak, μ_peak) of the Magic Formula.
#[pyfunction]
fn magic_formula_peak(b: f64, c: f64, d: f64, e: f64) -> PyResult<(f64, f64)> {
    let m = mf(b, c, d, e)?;
    Ok((m.peak_slip(), m.peak_mu()))
}

/// Scalar filter DARE: prior covariance for φ, q, r (None if no solution).
#[pyfunction]
fn dare_scalar(phi: f64, q: f64, r: f64) -> Option<f64> {
    traction_core::estimate::dare::dare_scalar(phi, q, r)
}

/// 2-state filter DARE by doubling: prior covariance (2×2 nested list) for
/// transition F (2×2), measurement row h (2), process covariance Q (2×2), variance r.
#[pyfunction]
fn dare_2x2(
    f: PyReadonlyArray2<'_, f64>,
    h: PyReadonlyArray1<'_, f64>,
    q: PyReadonlyArray2<'_, f64>,
    r: f64,
) -> PyResult<Option<[[f64; 2]; 2]>> {
    let f = f.as_array();
    let q = q.as_array();
    let h = h.as_array();
    if f.shape() != [2, 2] || q.shape() != [2, 2] || h.len() != 2 {
        return Err(PyValueError::new_err(
            "dare_2x2: F and Q must be 2×2, h of length 2",
        ));
    }
    let fm = [[f[[0, 0]], f[[0, 1]]], [f[[1, 0]], f[[1, 1]]]];
    let qm = [[q[[0, 0]], q[[0, 1]]], [q[[1, 0]], q[[1, 1]]]];
    Ok(traction_core::estimate::dare::dare_2x2(
        &fm,
        &[h[0], h[1]],
        &qm,
        r,
    ))
}

/// The core pipeline's default configuration (`traction_core::pipeline::PipelineConfig`)
/// as JSON: every block's parameters with their one default.
#[pyfunction]
fn pipeline_defaults() -> PyResult<String> {
    serde_json::to_string(&PipelineConfig::default())
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Run one wheel's estimation chain over a log on one timeline.
///
/// `config_json`: the wheel's pipeline configuration (a `PipelineConfig` as JSON:
/// `wheel`, `filter`, `accel`, `detector`, ...; omitted fields take their defaults;
/// the chain runs it estimation-only). Arrays (equal length): `t` [s], `omega` [rad/s] (NaN = no
/// sample), `input` (NaN = unknown), `accel` [m/s²] forward, optional `pitch` [rad].
/// Returns a dict of arrays: omega_hat, ground_speed, alpha, alpha_dot,
/// disturbance, accel, velocity, state, flags, omega_meas.
#[pyfunction]
#[pyo3(signature = (config_json, t, omega, input, accel, pitch=None))]
fn estimate_offline<'py>(
    py: Python<'py>,
    config_json: &str,
    t: PyReadonlyArray1<'py, f64>,
    omega: PyReadonlyArray1<'py, f64>,
    input: PyReadonlyArray1<'py, f64>,
    accel: PyReadonlyArray1<'py, f64>,
    pitch: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let spec = parse_spec(config_json)?;
    let t = t.as_array().to_vec();
    let omega = omega.as_array().to_vec();
    let input = input.as_array().to_vec();
    let accel = accel.as_array().to_vec();
    let pitch = match pitch {
        Some(p) => p.as_array().to_vec(),
        None => vec![f64::NAN; t.len()],
    };
    let cols = py
        .detach(|| run_offline(&spec, &t, &omega, &input, &accel, &pitch))
        .map_err(err)?;
    let d = PyDict::new(py);
    for (name, col) in OFFLINE_COLUMNS.iter().zip(cols) {
        d.set_item(*name, PyArray1::from_vec(py, col))?;
    }
    Ok(d)
}

/// One wheel's estimation chain with its state kept between calls, for logs read in
/// chunks: `Estimator(config_json, dt=None)` then `.run(t, omega, input, accel,
/// pitch=None)` on consecutive pieces of the log; the outputs equal one
/// `estimate_offline` call over the whole log when `dt` is that log's nominal step
/// (`Estimator.nominal_dt(t)`). Without `dt` the first chunk's nominal step is used.
#[pyclass(module = "traction._native")]
struct Estimator {
    spec: PipelineConfig,
    chain: Option<OfflineChain>,
}

fn parse_spec(config_json: &str) -> PyResult<PipelineConfig> {
    let de = &mut serde_json::Deserializer::from_str(config_json);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        PyValueError::new_err(format!("estimator config: {path}: {}", e.into_inner()))
    })
}

#[pymethods]
impl Estimator {
    #[new]
    #[pyo3(signature = (config_json, dt=None))]
    fn new(config_json: &str, dt: Option<f64>) -> PyResult<Self> {
        let spec = parse_spec(config_json)?;
        // Validate now (with a placeholder step when none is given).
        let probe = OfflineChain::new(&spec, dt.unwrap_or(0.01)).map_err(err)?;
        Ok(Self {
            chain: dt.map(|_| probe),
            spec,
        })
    }

    /// Median step [s] of an increasing time axis (what `estimate_offline` uses).
    #[staticmethod]
    fn nominal_dt(t: PyReadonlyArray1<'_, f64>) -> f64 {
        nominal_dt(&t.as_array().to_vec())
    }

    /// The nominal step [s] in use (None before the first `run` without `dt`).
    #[getter]
    fn dt(&self) -> Option<f64> {
        self.chain.as_ref().map(OfflineChain::nominal_dt)
    }

    /// Time [s] of the last step run (None before the first).
    #[getter]
    fn last_time(&self) -> Option<f64> {
        self.chain.as_ref().and_then(OfflineChain::last_time)
    }

    /// Run the next samples; returns the dict of arrays of `estimate_offline`.
    #[pyo3(signature = (t, omega, input, accel, pitch=None))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        t: PyReadonlyArray1<'py, f64>,
        omega: PyReadonlyArray1<'py, f64>,
        input: PyReadonlyArray1<'py, f64>,
        accel: PyReadonlyArray1<'py, f64>,
        pitch: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let t = t.as_array().to_vec();
        let omega = omega.as_array().to_vec();
        let input = input.as_array().to_vec();
        let accel = accel.as_array().to_vec();
        let pitch = match pitch {
            Some(p) => p.as_array().to_vec(),
            None => vec![f64::NAN; t.len()],
        };
        if self.chain.is_none() {
            self.chain = Some(OfflineChain::new(&self.spec, nominal_dt(&t)).map_err(err)?);
        }
        let chain = self.chain.as_mut().expect("built above");
        let cols = py
            .detach(|| chain.run(&t, &omega, &input, &accel, &pitch))
            .map_err(err)?;
        let d = PyDict::new(py);
        for (name, col) in OFFLINE_COLUMNS.iter().zip(cols) {
            d.set_item(*name, PyArray1::from_vec(py, col))?;
        }
        Ok(d)
    }
}

/// The vehicle-level estimation chain over a log, its state kept between calls:
/// `VehicleEstimator(config_json, dt)` (a `traction_core::vehicle::VehicleConfig`
/// as JSON; `dt` the log's nominal step [s]) then `.run(t, omega, input, imu,
/// velocity=None, velocity_std=None)` on consecutive pieces of the log: `omega`,
/// `input` of shape (wheels, n), `imu` (6, n) = accel x, y, z [m/s²], gyro x, y, z
/// [rad/s] in the IMU's frame. Returns `(wheels, vehicle)`: a list of dicts of
/// arrays per wheel (the columns of `estimate_offline` and `expected_slip`) and a
/// dict of the vehicle's (`velocity`, `velocity_std`, `accel_bias`, `acceleration`,
/// `yaw_rate`, `roll`, `pitch`, `wheel_updates`, `suspects`, `faults`, `flags`).
#[pyclass(module = "traction._native")]
struct VehicleEstimator {
    chain: OfflineVehicle,
}

#[pymethods]
impl VehicleEstimator {
    #[new]
    fn new(config_json: &str, dt: f64) -> PyResult<Self> {
        let de = &mut serde_json::Deserializer::from_str(config_json);
        let cfg: VehicleConfig = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            PyValueError::new_err(format!("vehicle config: {path}: {}", e.into_inner()))
        })?;
        Ok(Self {
            chain: OfflineVehicle::new(&cfg, dt).map_err(err)?,
        })
    }

    /// The vehicle's column names, in order.
    #[staticmethod]
    fn vehicle_columns() -> Vec<&'static str> {
        VEHICLE_COLUMNS.to_vec()
    }

    /// Each wheel's column names, in order.
    #[staticmethod]
    fn wheel_columns() -> Vec<&'static str> {
        VEHICLE_WHEEL_COLUMNS.to_vec()
    }

    /// Run the next samples.
    #[pyo3(signature = (t, omega, input, imu, velocity=None, velocity_std=None))]
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        t: PyReadonlyArray1<'py, f64>,
        omega: PyReadonlyArray2<'py, f64>,
        input: PyReadonlyArray2<'py, f64>,
        imu: PyReadonlyArray2<'py, f64>,
        velocity: Option<PyReadonlyArray1<'py, f64>>,
        velocity_std: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<(Vec<Bound<'py, PyDict>>, Bound<'py, PyDict>)> {
        let t = t.as_array().to_vec();
        let rows = |a: &PyReadonlyArray2<'py, f64>| -> Vec<Vec<f64>> {
            a.as_array().outer_iter().map(|r| r.to_vec()).collect()
        };
        let (omega, input, imu_rows) = (rows(&omega), rows(&input), rows(&imu));
        if imu_rows.len() != 6 {
            return Err(PyValueError::new_err(format!(
                "imu: {} rows, expected 6 (accel x, y, z, gyro x, y, z)",
                imu_rows.len()
            )));
        }
        let imu: [Vec<f64>; 6] = core::array::from_fn(|j| imu_rows[j].clone());
        let ext = match (velocity, velocity_std) {
            (Some(v), Some(s)) => Some((v.as_array().to_vec(), s.as_array().to_vec())),
            (None, None) => None,
            _ => {
                return Err(PyValueError::new_err(
                    "velocity and velocity_std: give both or neither",
                ))
            }
        };
        let chain = &mut self.chain;
        let (wheels, veh) = py
            .detach(|| {
                chain.run(&VehicleLog {
                    t: &t,
                    omega: &omega,
                    input: &input,
                    imu: &imu,
                    external: ext.as_ref().map(|(v, s)| (v.as_slice(), s.as_slice())),
                })
            })
            .map_err(err)?;
        let mut out = Vec::with_capacity(wheels.len());
        for cols in wheels {
            let d = PyDict::new(py);
            for (name, col) in VEHICLE_WHEEL_COLUMNS.iter().zip(cols) {
                d.set_item(*name, PyArray1::from_vec(py, col))?;
            }
            out.push(d);
        }
        let d = PyDict::new(py);
        for (name, col) in VEHICLE_COLUMNS.iter().zip(veh) {
            d.set_item(*name, PyArray1::from_vec(py, col))?;
        }
        Ok((out, d))
    }
}

/// The core's defaults of a vehicle (`traction_core::vehicle::VehicleConfig::default()`)
/// as JSON.
#[pyfunction]
fn vehicle_defaults() -> PyResult<String> {
    serde_json::to_string(&VehicleConfig::default())
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Run `seeds.len()` closed loops of one scenario (TOML text) on the lean path
/// (`traction_sim::lean`) in parallel on all cores; returns a dict of 1-D arrays,
/// one entry per run: final_x, displacement, steady_force, peak_force,
/// max_v_over_r, max_v_over_r_true, alpha_ss_{right,left},
/// alpha_ss_true_{right,left}, max_voltage_{right,left}, effort_tv_{right,left}
/// (Σ|Δu| of the applied voltage [V]), grip_{right,left}, plant_steps; and `wall_s`,
/// the wall time of the batch itself [s].
///
/// `epsilon`, `eta`, `engagement_ratio`, `smoothing` (optional, one per run) override
/// `controller.slip_velocity`; `duration` overrides `timing.duration`. `engine`:
/// "lanes" (default) or "reference"; `tire`: "table" (default) or "exact";
/// `sensing`: "simulated" (default) or "ideal". Raises ValueError naming the run and
/// the field.
#[pyfunction]
#[pyo3(signature = (toml, seeds, epsilon=None, eta=None, duration=None, engine="lanes", tire="table", sensing="simulated", steady_window=2.0, engagement_ratio=None, smoothing=None, release=None))]
#[allow(clippy::too_many_arguments)]
fn lean_batch<'py>(
    py: Python<'py>,
    toml: &str,
    seeds: Vec<u64>,
    epsilon: Option<Vec<f64>>,
    eta: Option<Vec<f64>>,
    duration: Option<f64>,
    engine: &str,
    tire: &str,
    sensing: &str,
    steady_window: f64,
    engagement_ratio: Option<Vec<f64>>,
    smoothing: Option<Vec<f64>>,
    release: Option<Vec<f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    use traction_sim::lean::{self, Engine, LeanOptions, Sensing, TireEval};
    let bad = |what: &str, v: &str, allowed: &str| {
        PyValueError::new_err(format!("lean_batch: {what} = {v:?}, allowed: {allowed}"))
    };
    let opts = LeanOptions {
        engine: match engine {
            "lanes" => Engine::Lanes,
            "reference" => Engine::Reference,
            _ => return Err(bad("engine", engine, "\"lanes\", \"reference\"")),
        },
        tire: match tire {
            "table" => TireEval::Table,
            "exact" => TireEval::Exact,
            _ => return Err(bad("tire", tire, "\"table\", \"exact\"")),
        },
        sensing: match sensing {
            "simulated" => Sensing::Simulated,
            "ideal" => Sensing::Ideal,
            _ => return Err(bad("sensing", sensing, "\"simulated\", \"ideal\"")),
        },
        steady_window,
    };
    let n = seeds.len();
    for (name, v) in [
        ("epsilon", &epsilon),
        ("eta", &eta),
        ("engagement_ratio", &engagement_ratio),
        ("smoothing", &smoothing),
        ("release", &release),
    ] {
        if let Some(v) = v {
            if v.len() != n {
                return Err(PyValueError::new_err(format!(
                    "lean_batch: {} seeds but {} values of {name}",
                    n,
                    v.len()
                )));
            }
        }
    }
    let mut base = Scenario::from_toml(toml).map_err(err)?;
    if !base.surface.patch.is_empty() || base.vehicle.kind != Default::default() {
        // the lean engines model the single-axle rig without friction patches
        return Err(PyValueError::new_err(
            "lean_batch: surface.patch and [vehicle] are not modelled by the lean batch; use simulate",
        ));
    }
    if let Some(d) = duration {
        base.timing.duration = d;
    }
    let jobs: Vec<(Scenario, u64)> = (0..n)
        .map(|j| {
            let mut s = base.clone();
            if let Some(e) = &epsilon {
                s.controller.slip_velocity.epsilon = e[j];
            }
            if let Some(e) = &eta {
                s.controller.slip_velocity.eta = e[j];
            }
            if let Some(e) = &engagement_ratio {
                s.controller.slip_velocity.engagement_ratio = e[j];
            }
            if let Some(e) = &smoothing {
                s.controller.slip_velocity.smoothing = e[j];
            }
            if let Some(e) = &release {
                s.controller.slip_velocity.release = e[j];
            }
            (s, seeds[j])
        })
        .collect();
    let (results, wall) = py.detach(|| {
        let t = std::time::Instant::now();
        let r = lean::run_batch(&jobs, &opts);
        (r, t.elapsed().as_secs_f64())
    });
    let mut cols: Vec<(&str, Vec<f64>)> = [
        "final_x",
        "displacement",
        "steady_force",
        "peak_force",
        "max_v_over_r",
        "max_v_over_r_true",
        "alpha_ss_right",
        "alpha_ss_left",
        "alpha_ss_true_right",
        "alpha_ss_true_left",
        "max_voltage_right",
        "max_voltage_left",
        "effort_tv_right",
        "effort_tv_left",
        "grip_right",
        "grip_left",
        "plant_steps",
    ]
    .iter()
    .map(|&c| (c, Vec::with_capacity(n)))
    .collect();
    for (j, r) in results.into_iter().enumerate() {
        let s = r.map_err(|e| PyValueError::new_err(format!("run {j}: {e}")))?;
        let row = [
            s.final_x,
            s.displacement,
            s.steady_force,
            s.peak_force,
            s.max_v_over_r,
            s.max_v_over_r_true,
            s.alpha_ss[0],
            s.alpha_ss[1],
            s.alpha_ss_true[0],
            s.alpha_ss_true[1],
            s.max_voltage[0],
            s.max_voltage[1],
            s.effort_tv[0],
            s.effort_tv[1],
            s.grip[0],
            s.grip[1],
            s.plant_steps as f64,
        ];
        for (c, v) in cols.iter_mut().zip(row) {
            c.1.push(v);
        }
    }
    let d = PyDict::new(py);
    for (name, col) in cols {
        d.set_item(name, PyArray1::from_vec(py, col))?;
    }
    d.set_item("wall_s", wall)?;
    Ok(d)
}

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(validate_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(default_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_batch, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_vehicle, m)?)?;
    m.add_function(wrap_pyfunction!(magic_formula, m)?)?;
    m.add_function(wrap_pyfunction!(magic_formula_slope, m)?)?;
    m.add_function(wrap_pyfunction!(magic_formula_peak, m)?)?;
    m.add_function(wrap_pyfunction!(dare_scalar, m)?)?;
    m.add_function(wrap_pyfunction!(dare_2x2, m)?)?;
    m.add_function(wrap_pyfunction!(estimate_offline, m)?)?;
    m.add_function(wrap_pyfunction!(pipeline_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(lean_batch, m)?)?;
    m.add_class::<Estimator>()?;
    m.add_class::<VehicleEstimator>()?;
    m.add_function(wrap_pyfunction!(vehicle_defaults, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
