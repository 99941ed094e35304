//! PyO3 glue only: arrays in, arrays out. All logic lives in `traction-core`
//! and `traction-sim`.
#![deny(missing_docs)]

use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use traction_core::tire::MagicFormula;
use traction_sim::estimator::{run_offline, OfflineSpec, OFFLINE_COLUMNS};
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

/// Run one wheel's estimation chain over a log on one timeline.
///
/// `config_json`: the estimator JSON (wheel_radius, model, filter, accel,
/// detector). Arrays (equal length): `t` [s], `omega` [rad/s] (NaN = no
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
    let spec: OfflineSpec = serde_json::from_str(config_json)
        .map_err(|e| PyValueError::new_err(format!("estimator config: {e}")))?;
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

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(validate_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(default_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_batch, m)?)?;
    m.add_function(wrap_pyfunction!(magic_formula, m)?)?;
    m.add_function(wrap_pyfunction!(magic_formula_slope, m)?)?;
    m.add_function(wrap_pyfunction!(magic_formula_peak, m)?)?;
    m.add_function(wrap_pyfunction!(dare_scalar, m)?)?;
    m.add_function(wrap_pyfunction!(dare_2x2, m)?)?;
    m.add_function(wrap_pyfunction!(estimate_offline, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
