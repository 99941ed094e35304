//! `pipeline_steps N [REPEATS] [WORKLOAD]`: record N control steps of the closed
//! loop (WORKLOAD `tethered`, the default, or `free`: see
//! `traction_bench::pipeline::Workload`), then replay them REPEATS times
//! (default 1) and print JSON: steps, wheels, workload, ns per wheel-step of each
//! repeat and their median, and the checksum.
//!
//! Under `valgrind --tool=callgrind --toggle-collect='*replay*'` only the replay
//! is counted; the difference of two N divided by the extra wheel-steps is the
//! instruction cost of one pipeline step.
use std::time::Instant;
use traction_bench::pipeline::{record, replay, Workload};

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args
        .next()
        .and_then(|a| a.parse().ok())
        .expect("usage: pipeline_steps N [REPEATS] [tethered|free]");
    let repeats: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(1);
    let name = args.next().unwrap_or_else(|| "tethered".into());
    let workload =
        Workload::parse(&name).unwrap_or_else(|| panic!("WORKLOAD = {name:?}: tethered or free"));
    let inputs = record(n, workload);
    let mut ns = Vec::with_capacity(repeats);
    let mut sum = 0.0;
    for _ in 0..repeats {
        let t = Instant::now();
        sum = replay(&inputs, 0.01);
        let dt = t.elapsed().as_secs_f64();
        ns.push(dt * 1e9 / (2 * n.max(1)) as f64);
    }
    let mut sorted = ns.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let median = if sorted.is_empty() {
        f64::NAN
    } else {
        sorted[sorted.len() / 2]
    };
    println!(
        "{}",
        serde_json::json!({
            "steps": n,
            "wheels": 2,
            "workload": name,
            "ns_per_wheel_step": ns,
            "median_ns_per_wheel_step": median,
            "checksum": sum,
        })
    );
}
