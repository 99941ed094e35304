//! `record_inputs N WORKLOAD`: the inputs of N control steps of the closed loop
//! (`traction_bench::pipeline::record`, WORKLOAD `tethered` or `free`), both
//! wheels interleaved, as CSV with the input columns of
//! tests/golden/pipeline_vectors.csv (`case` is the wheel). The Cortex-M4F
//! benchmark (scripts/m4.py, crates/traction-m4) embeds them, so that the M4
//! replays the steps whose x86-64 cost `pipeline_steps` measures.
//!
//! The M4 harness configures these wheels as the default pipeline with
//! `sliding_mode.disturbance_bound = 1` (`traction_m4::core_api::wheel`); this program
//! exits with status 1 if `pipeline::config(table2.toml)` is not that.
use traction_bench::pipeline::{config, record, scenario, Workload};
use traction_core::control::smc::SlidingModeParams;
use traction_core::control::traction::SlipVelocityParams;
use traction_core::pipeline::{PipelineConfig, Position};

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args
        .next()
        .and_then(|a| a.parse().ok())
        .expect("usage: record_inputs N [tethered|free]");
    let name = args.next().unwrap_or_else(|| "tethered".into());
    let workload =
        Workload::parse(&name).unwrap_or_else(|| panic!("WORKLOAD = {name:?}: tethered or free"));
    let d = PipelineConfig::default();
    let m4 = PipelineConfig {
        sliding_mode: SlidingModeParams {
            disturbance_bound: 1.0,
            ..d.sliding_mode
        },
        slip_velocity: SlipVelocityParams::table2(),
        ..d
    };
    if config(&scenario(workload)) != m4 {
        eprintln!(
            "record_inputs: the Table 2 rig's pipeline configuration is no longer the default \
             with sliding_mode.disturbance_bound = 1 and Table 2's slip_velocity: update traction_m4::core_api::wheel"
        );
        std::process::exit(1);
    }
    let dt = 0.01;
    println!("# record_inputs {n} {name}: both wheels interleaved, dt = {dt} s");
    println!(
        "case,step,dt,position_kind,counts,angle,accel,pitch,applied_voltage,theta_ref,omega_ref,accel_ref"
    );
    for (k, pair) in record(n, workload).iter().enumerate() {
        for (wheel, x) in pair.iter().enumerate() {
            let (kind, counts, angle) = match x.position {
                Position::None => (0, 0, f64::NAN),
                Position::Counts(c) => (1, c, f64::NAN),
                Position::Angle(a) => (2, 0, a),
            };
            println!(
                "{wheel},{k},{dt:?},{kind},{counts},{angle:?},{:?},{:?},{:?},{:?},{:?},{:?}",
                x.accel, x.pitch, x.applied_voltage, x.theta_ref, x.omega_ref, x.accel_ref
            );
        }
    }
}
