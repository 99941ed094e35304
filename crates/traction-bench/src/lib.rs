//! Benchmark programs of `make bench` (driven by `python/traction/bench.py`).
//!
//! * [`pipeline`]: the per-wheel pipeline (`traction_core::pipeline`) with every
//!   block on, fed with the inputs of a closed loop on the simulated Table 2 rig;
//!   its cost per step is measured by replaying the recorded inputs (callgrind
//!   instruction counts and wall-clock time).
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod pipeline;
