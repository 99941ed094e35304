//! `lean_batch SCENARIO.toml RUNS DURATION SENSING [REPEATS]`: a batch of RUNS
//! closed loops (seeds 0…RUNS−1) of the scenario on the lean path
//! (`traction_sim::lean`, all cores), SENSING = `ideal` or `simulated`; prints
//! JSON: run-steps per second of each repeat and their median.
//!
//! The same code as `traction._native.lean_batch`, in a binary that can be
//! built for the machine it runs on (`RUSTFLAGS="-C target-cpu=native"`).
use std::time::Instant;
use traction_sim::lean::{run_batch, LeanOptions, Sensing};
use traction_sim::Scenario;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.len() < 4 {
        eprintln!("usage: lean_batch SCENARIO.toml RUNS DURATION SENSING [REPEATS]");
        std::process::exit(2);
    }
    let text = std::fs::read_to_string(&a[0]).expect("scenario file");
    let mut s = Scenario::from_toml(&text).unwrap_or_else(|e| panic!("{e}"));
    let runs: u64 = a[1].parse().expect("RUNS");
    s.timing.duration = a[2].parse().expect("DURATION");
    let sensing = match a[3].as_str() {
        "ideal" => Sensing::Ideal,
        "simulated" => Sensing::Simulated,
        other => panic!("SENSING = {other:?}: ideal or simulated"),
    };
    let repeats: usize = a.get(4).map(|r| r.parse().expect("REPEATS")).unwrap_or(3);
    let opts = LeanOptions {
        sensing,
        ..LeanOptions::default()
    };
    let jobs: Vec<(Scenario, u64)> = (0..runs).map(|i| (s.clone(), i)).collect();
    let mut rates = Vec::new();
    let mut final_x = 0.0;
    for _ in 0..repeats {
        let t = Instant::now();
        let out = run_batch(&jobs, &opts);
        let wall = t.elapsed().as_secs_f64();
        let steps: u64 = out
            .iter()
            .map(|r| r.as_ref().map(|s| s.plant_steps).unwrap_or(0))
            .sum();
        final_x = out
            .iter()
            .filter_map(|r| r.as_ref().ok())
            .map(|s| s.final_x)
            .sum::<f64>()
            / runs as f64;
        rates.push(steps as f64 / wall);
    }
    let mut sorted = rates.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    println!(
        "{}",
        serde_json::json!({
            "runs": runs,
            "steps_per_s": rates,
            "median_steps_per_s": sorted[sorted.len() / 2],
            "mean_final_x": final_x,
            "threads": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        })
    );
}
