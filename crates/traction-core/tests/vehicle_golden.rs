//! The attitude and velocity blocks replay `tests/golden/vehicle_vectors.csv`, written
//! by the independent NumPy/SciPy reference `tests/golden/vehicle_reference.py` (SciPy
//! rotations, `numpy.roots`, the polynomial integral of the process noise, the Joseph
//! form; it never calls this crate).
//!
//! Wiring of one step (as the reference's `run` and docs/estimation.md §3):
//! attitude.step → velocity.step(a_x, or NaN when the accelerometer was missing;
//! `stationary` from the attitude output; `bias_noise` = bn) →
//! update_speed(s1, r1), update_speed(s2, r2), update_external(se, re) for each pair
//! that is not (NaN, NaN) → reopen_bias() where `reopen` = 1 → update_zero_velocity()
//! when the attitude output is `stationary` → velocity.output().
//!
//! Tolerance: |got − want| ≤ tol·max(|want|, scale of the column) with tol = 1e-12 in
//! f64 (the two implementations differ by rounding only: measured worst 5e-14, in the
//! CUSUM, a running sum; the filters are contractive, so it does not grow). In f32
//! (the f64 vectors rounded to f32 on input; 2⁻²⁴ ≈ 6e-8): the attitude 1e-5 (measured
//! worst 2e-6: the gyro bias variance is a sum of q·dt over every moving step, each
//! addition rounded by up to 2⁻²⁴ of the sum; elsewhere ≤ 7e-7), the velocity filter 3e-4
//! (measured 8e-5: its variances are sums of nearly cancelling terms, P₁₁ − 2hP₁₂ +
//! h²P₂₂, at every step), the CUSUM 2e-3 (measured 5e-5 here, 4e-4 with κ = 0.5: a
//! sum of innovations normalised by those variances' roots, innovations that are
//! themselves differences z − v̂). A changed equation moves the values by far more
//! than any of these (a 2 % change of one term of Q fails at step 1). Flags, gate
//! decisions and counts must be equal (the reference keeps every decision ≥ 1e-3
//! relative away from its threshold, so f32 takes the same branches).
use std::collections::HashMap;
use std::path::PathBuf;

use traction_core::estimate::attitude::{Attitude, AttitudeInput, AttitudeParams, MountSource};
use traction_core::estimate::velocity::{
    DisagreeAction, GateDecision, Velocity, VelocityInput, VelocityParams,
};
use traction_core::math::to_f64;
use traction_core::{flags, Dt, Real};

/// The tolerance of a column (module docs).
fn tol(col: &str) -> f64 {
    if cfg!(not(feature = "f32")) {
        return 1e-12;
    }
    match col {
        "cusum_pos" | "cusum_neg" => 2e-3,
        "v" | "v_std" | "b" | "b_std" | "innovation" | "innovation_variance" | "nis" | "weight" => {
            3e-4
        }
        _ => 1e-5,
    }
}

/// The reference's `case_params` (vehicle_reference.py), mirrored.
fn case_params(case: u32) -> (AttitudeParams, VelocityParams) {
    if case == 0 {
        (
            AttitudeParams {
                mount_roll: 0.02,
                mount_pitch: 0.05,
                mount_yaw: 0.1,
                ..Default::default()
            },
            VelocityParams::default(),
        )
    } else {
        (
            AttitudeParams {
                accel_gain: 0.5,
                moving_bias: false,
                imu_bandwidth: 0.0,
                standstill_window: 0.5,
                mount_yaw: -0.3,
                mount_source: MountSource::Stationary,
                mount_window: 0.6,
                ..Default::default()
            },
            VelocityParams {
                accel_bandwidth: 0.0,
                bias_random_walk: 3e-2,
                initial_velocity: 0.2,
                on_disagree: DisagreeAction::Flag,
                huber_threshold: 2.0,
                gate: 4.0,
                ..Default::default()
            },
        )
    }
}

/// The scale below which a column's tolerance stops being relative (its typical
/// magnitude); 0 = purely relative.
fn scale(col: &str) -> f64 {
    match col {
        "ax" | "ay" | "az" => 10.0,
        "bgx" | "bgy" | "bgz" => 0.01,
        "bg_std" | "v_std" | "b_std" | "innovation_variance" => 0.0,
        _ => 1.0,
    }
}

fn flag_bits(names: &str) -> u32 {
    if names == "-" {
        return 0;
    }
    names
        .split('|')
        .map(|n| {
            flags::NAMES
                .iter()
                .find(|(name, _)| *name == n)
                .unwrap_or_else(|| panic!("unknown flag {n}"))
                .1
        })
        .fold(0, |a, b| a | b)
}

fn decision_code(d: GateDecision) -> u32 {
    d as u32
}

#[test]
fn blocks_replay_the_numpy_reference() {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden/vehicle_vectors.csv");
    let text = std::fs::read_to_string(&path).expect("the golden vectors");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col: HashMap<&str, usize> = header.iter().enumerate().map(|(i, c)| (*c, i)).collect();
    let mut state: Option<(u32, Attitude, Velocity)> = None;
    let mut worst: f64 = 0.0;
    let mut worst_at = String::new();
    let mut rows = 0;
    let mut stationary_rows = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let num = |c: &str| -> f64 {
            f[col[c]]
                .parse::<f64>()
                .unwrap_or_else(|_| panic!("{c}: {}", f[col[c]]))
        };
        let r = |c: &str| num(c) as Real;
        let case = num("case") as u32;
        if state.as_ref().map(|s| s.0) != Some(case) {
            let (pa, pv) = case_params(case);
            state = Some((
                case,
                Attitude::new(&pa).unwrap(),
                Velocity::new(&pv).unwrap(),
            ));
        }
        let (_, att, vel) = state.as_mut().unwrap();
        let dt = Dt::new(r("dt")).unwrap();
        let a = att.step(
            AttitudeInput {
                gyro: [r("gx"), r("gy"), r("gz")],
                accel: [r("fx"), r("fy"), r("fz")],
                orientation_xyzw: [r("ox"), r("oy"), r("oz"), r("ow")],
                accel_compensation: [r("cx"), r("cy"), r("cz")],
                standstill: num("standstill") != 0.0,
            },
            dt,
        );
        vel.step(
            VelocityInput {
                accel: a.forward_accel().unwrap_or(Real::NAN),
                stationary: a.stationary,
                motion_noise: Real::NAN,
                bias_noise: r("bn"),
            },
            dt,
        );
        for (kind, z, var) in [(0, "s1", "r1"), (0, "s2", "r2"), (1, "se", "re")] {
            let (z, var) = (r(z), r(var));
            if !(z.is_nan() && var.is_nan()) {
                if kind == 0 {
                    vel.update_speed(z, var);
                } else {
                    vel.update_external(z, var);
                }
            }
        }
        if num("reopen") != 0.0 {
            vel.reopen_bias();
        }
        if a.stationary {
            vel.update_zero_velocity();
            stationary_rows += 1;
        }
        let v = vel.output();
        let k = num("k");
        // Quaternions q and −q are one rotation: align the sign with the reference's.
        let qref = [num("qx"), num("qy"), num("qz"), num("qw")];
        let dot: f64 = (0..4).map(|i| qref[i] * to_f64(a.quaternion_xyzw[i])).sum();
        let sgn = if dot < 0.0 { -1.0 } else { 1.0 };
        let got: [(&str, Real); 39] = [
            ("roll", a.roll),
            ("pitch", a.pitch),
            ("yaw", a.yaw),
            ("qx", sgn * a.quaternion_xyzw[0]),
            ("qy", sgn * a.quaternion_xyzw[1]),
            ("qz", sgn * a.quaternion_xyzw[2]),
            ("qw", sgn * a.quaternion_xyzw[3]),
            ("ax", a.accel_body[0]),
            ("ay", a.accel_body[1]),
            ("az", a.accel_body[2]),
            ("wx", a.rate_body[0]),
            ("wy", a.rate_body[1]),
            ("wz", a.rate_body[2]),
            ("yaw_rate", a.yaw_rate),
            ("euler_yaw_rate", a.euler_yaw_rate),
            ("bgx", a.gyro_bias[0]),
            ("bgy", a.gyro_bias[1]),
            ("bgz", a.gyro_bias[2]),
            ("bg_std", a.gyro_bias_std),
            ("accel_weight", a.accel_weight),
            ("mount_roll", a.mount_roll),
            ("mount_pitch", a.mount_pitch),
            ("v", v.velocity),
            ("v_std", v.velocity_std),
            ("b", v.bias),
            ("b_std", v.bias_std),
            ("innovation", v.last.innovation),
            ("innovation_variance", v.last.variance),
            ("nis", v.last.nis),
            ("weight", v.last.weight),
            ("cusum_pos", v.cusum_positive),
            ("cusum_neg", v.cusum_negative),
            ("quiet", a.quiet as u8 as Real),
            ("stationary", a.stationary as u8 as Real),
            ("decision", decision_code(v.last.decision) as Real),
            ("used", v.used as Real),
            ("rejected", v.rejected as Real),
            ("att_flags", 0.0),
            ("vel_flags", 0.0),
        ];
        for (c, g) in got {
            match c {
                "quiet" | "stationary" | "decision" | "used" | "rejected" => {
                    assert_eq!(to_f64(g), num(c), "case {case} step {k}: {c}");
                }
                "att_flags" => assert_eq!(
                    a.flags,
                    flag_bits(f[col[c]]),
                    "case {case} step {k}: attitude flags {} vs {}",
                    a.flags,
                    f[col[c]]
                ),
                "vel_flags" => assert_eq!(
                    v.flags,
                    flag_bits(f[col[c]]),
                    "case {case} step {k}: velocity flags {} vs {}",
                    v.flags,
                    f[col[c]]
                ),
                _ => {
                    let want = num(c);
                    let g = to_f64(g);
                    let err = (g - want).abs() / want.abs().max(scale(c)).max(f64::MIN_POSITIVE);
                    if err > worst {
                        worst = err;
                        worst_at = format!("case {case} step {k} {c}: {g:e} vs {want:e}");
                    }
                    assert!(
                        err <= tol(c),
                        "case {case} step {k} {c}: {g:e} vs {want:e} ({err:e})"
                    );
                }
            }
        }
        rows += 1;
    }
    assert!(rows >= 500, "{rows} rows");
    assert!(stationary_rows >= 50, "{stationary_rows} stationary rows");
    eprintln!("worst relative difference {worst:.1e} at {worst_at}");
}
