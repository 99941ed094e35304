//! # traction-sim
//!
//! Simulator of the thesis's traction test rig (single axle, two geared DC
//! motors, tether, carpet and sand, encoder and accelerometer models) with
//! ground truth, and the estimator configuration shared with log analysis.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod batch;
pub mod control;
pub mod estimator;
pub mod faults;
pub mod lean;
pub mod plant;
pub mod run;
pub mod scenario;

pub use run::{simulate, Record};
pub use scenario::{Scenario, ScenarioError};
