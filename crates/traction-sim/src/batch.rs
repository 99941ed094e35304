//! Many runs in parallel (rayon), e.g. seeds × gain sweeps.
use crate::run::{simulate, Record};
use crate::scenario::{Scenario, ScenarioError};
use rayon::prelude::*;

/// Run every (scenario, seed) job in parallel on all cores; results keep the job order.
pub fn run_batch(jobs: &[(Scenario, u64)]) -> Vec<Result<Record, ScenarioError>> {
    jobs.par_iter()
        .map(|(s, seed)| simulate(s, *seed))
        .collect()
}
