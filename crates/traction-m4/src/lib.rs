//! The core on the embedded target: the replay shared by the Cortex-M4F program
//! (`src/bin/m4_golden.rs`, under QEMU) and its host twin (`examples/host.rs`).
//!
//! The inputs of the golden vectors (and, for the benchmark, of two closed-loop
//! recordings) are embedded at build time (`build.rs`). The replay prints, per
//! step, the case, the step and the 16 outputs as the raw bits of `Real` (and the
//! integers in decimal): the host compares them with the f64 reference
//! (`scripts/m4.py`), and with the host's own f32 build of the same core.
//!
//! Everything this crate uses of `traction-core` is in [`core_api`].
#![no_std]
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use core::fmt::{self, Write};

pub use traction_core::Real;

/// The inputs of one step, as the golden CSV's columns (`Real` rounded from
/// the CSV's f64 once, at build time).
#[derive(Debug, Clone, Copy)]
pub struct Row {
    /// Case of the golden vectors (0, 1), or wheel of a recording (0, 1).
    pub case: u8,
    /// Step within the case.
    pub step: u32,
    /// Step length \[s\].
    pub dt: Real,
    /// 0 none, 1 counts, 2 angle (`TR_POSITION_*`).
    pub position_kind: u8,
    /// Counter reading \[counts\].
    pub counts: i64,
    /// Wheel angle \[rad\].
    pub angle: Real,
    /// Forward specific force [m/s²].
    pub accel: Real,
    /// Pitch \[rad\].
    pub pitch: Real,
    /// Measured voltage \[V\].
    pub applied_voltage: Real,
    /// θ_r \[rad\].
    pub theta_ref: Real,
    /// θ̇_r [rad/s].
    pub omega_ref: Real,
    /// θ̈_r [rad/s²].
    pub accel_ref: Real,
}

include!(concat!(env!("OUT_DIR"), "/vectors.rs"));

/// What is replayed, and so which configuration each case gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Set {
    /// tests/golden/pipeline_vectors.csv: case 0 and case 1 of
    /// `pipeline_reference.py`'s CASES.
    Golden,
    /// A closed loop on the simulated Table 2 rig (traction-bench's
    /// `record_inputs`): two wheels of the same configuration, interleaved.
    Recording,
}

/// The golden CSV's output columns, in the order of [`core_api::outputs`].
pub const OUTPUTS: [&str; 16] = [
    "theta",
    "omega_measured",
    "omega",
    "ground_speed",
    "alpha",
    "alpha_dot",
    "disturbance",
    "velocity",
    "acceleration",
    "state",
    "state_changed",
    "tracker_torque",
    "traction_torque",
    "torque",
    "voltage",
    "flags",
];

/// The indices of [`OUTPUTS`] that are integers (state, state_changed, flags).
pub const INTEGER_OUTPUTS: [usize; 3] = [9, 10, 15];

/// One value of [`core_api::outputs`]: a real or an integer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A real output.
    Real(Real),
    /// An integer output (state, flag).
    Int(u32),
}

// ==================================================================================
/// The core's API: everything this crate calls of traction-core is in this
/// module (the configuration of each case, the step, the reading of the output),
/// so that a change of the core's API is a change here alone.
// ==================================================================================
pub mod core_api {
    use super::{Row, Set, Value};
    use traction_core::control::traction::SlipVelocityParams;
    use traction_core::estimate::kalman::FilterVariant;
    use traction_core::pipeline::{
        Pipeline, PipelineConfig, PipelineInput, PipelineOutput, Position, TrackerKind,
        TractionKind, VoltageSource,
    };
    use traction_core::Real;

    pub use traction_core::pipeline::Pipeline as Wheel;
    pub use traction_core::pipeline::PipelineInput as Input;

    /// A pipeline at rest for `case` of `set`; `None` for an unknown case or
    /// a configuration the core refuses.
    pub fn wheel(set: Set, case: u8) -> Option<Pipeline> {
        let mut cfg = PipelineConfig::default();
        match (set, case) {
            // Case 0 of pipeline_reference.py: every default.
            (Set::Golden, 0) => {}
            // Case 1: modified filter, output feedback, 12-bit counter, measured
            // voltage, no traction controller (as tests/c/golden.c).
            (Set::Golden, 1) => {
                cfg.filter.variant = FilterVariant::Modified;
                cfg.tracker = TrackerKind::OutputFeedback;
                cfg.encoder.counter_bits = 12;
                cfg.voltage_source = VoltageSource::Measured;
                cfg.traction = TractionKind::None;
            }
            // Case 2: Table 2's calibration of the traction controller.
            (Set::Golden, 2) => cfg.slip_velocity = SlipVelocityParams::table2(),
            // Case 3: the defaults with peak seeking (a short window, a fast rate).
            (Set::Golden, 3) => {
                cfg.slip_velocity.peak_seeking = true;
                cfg.slip_velocity.seek_window = 0.3;
                cfg.slip_velocity.seek_rate = 2.0;
            }
            // The Table 2 rig (traction-bench `pipeline::config(table2.toml)`,
            // which `record_inputs` checks is the default with these changes).
            (Set::Recording, 0 | 1) => {
                cfg.sliding_mode.disturbance_bound = 1.0;
                cfg.slip_velocity = SlipVelocityParams::table2();
            }
            _ => return None,
        }
        Pipeline::new(cfg).ok()
    }

    /// The inputs of `r`.
    pub fn input(r: &Row) -> PipelineInput {
        PipelineInput {
            position: match r.position_kind {
                1 => Position::Counts(r.counts),
                2 => Position::Angle(r.angle),
                _ => Position::None,
            },
            accel: r.accel,
            pitch: r.pitch,
            applied_voltage: r.applied_voltage,
            theta_ref: r.theta_ref,
            omega_ref: r.omega_ref,
            accel_ref: r.accel_ref,
            // Not read by these configurations (encoder speed, accelerometer).
            ..PipelineInput::default()
        }
    }

    /// One wheel-step (kept out of line: the instruction count of a step is
    /// what runs between the call and its return).
    #[inline(never)]
    pub fn wheel_step<'a>(p: &'a mut Pipeline, x: &PipelineInput, dt: Real) -> &'a PipelineOutput {
        p.step(*x, dt)
    }

    /// The outputs in the order of [`super::OUTPUTS`].
    pub fn outputs(o: &PipelineOutput) -> [Value; 16] {
        let r = Value::Real;
        [
            r(o.theta),
            r(o.omega_measured),
            r(o.omega),
            r(o.ground_speed),
            r(o.alpha),
            r(o.alpha_dot),
            r(o.disturbance),
            r(o.velocity),
            r(o.acceleration),
            Value::Int(o.state as u32),
            Value::Int(o.state_changed as u32),
            r(o.tracker_torque),
            r(o.traction_torque),
            r(o.torque),
            r(o.voltage),
            Value::Int(o.flags),
        ]
    }

    /// `size_of` of one wheel's state, the [`Pipeline`] [bytes].
    pub const WHEEL_BYTES: usize = core::mem::size_of::<Pipeline>();
}
// ==================================================================================

/// `Real` is f32 in this build.
pub const IS_F32: bool = core::mem::size_of::<Real>() == 4;

/// Raw bits of a real, as the printed hex (8 digits for f32, 16 for f64).
#[allow(clippy::unnecessary_cast)]
fn bits(x: Real) -> u64 {
    if IS_F32 {
        (x as f32).to_bits() as u64
    } else {
        (x as f64).to_bits()
    }
}

/// Print one step's line: `s CASE STEP v0 … v15` (reals as hex bits).
pub fn print_step<W: Write>(out: &mut W, r: &Row, values: &[Value; 16]) -> fmt::Result {
    write!(out, "s {} {}", r.case, r.step)?;
    for v in values {
        match *v {
            Value::Real(x) if IS_F32 => write!(out, " {:08x}", bits(x))?,
            Value::Real(x) => write!(out, " {:016x}", bits(x))?,
            Value::Int(i) => write!(out, " {i}")?,
        }
    }
    out.write_char('\n')
}

/// The header: the replay's name, the scalar type and one wheel's state size.
pub fn print_header<W: Write>(out: &mut W, name: &str, rows: usize) -> fmt::Result {
    writeln!(
        out,
        "m4 set={name} rows={rows} real={} wheel_bytes={}",
        if IS_F32 { "f32" } else { "f64" },
        core_api::WHEEL_BYTES
    )
}

/// FNV-1a over 32-bit words: a digest of a replay's outputs (the recordings
/// are compared between the M4 and the host by it, not step by step).
#[derive(Debug, Clone, Copy)]
pub struct Digest(pub u64);

impl Digest {
    /// The empty digest.
    pub const fn new() -> Self {
        Digest(0xcbf2_9ce4_8422_2325)
    }

    /// Fold in one step's outputs.
    pub fn add(&mut self, values: &[Value; 16]) {
        for v in values {
            let w = match *v {
                Value::Real(x) => bits(x),
                Value::Int(i) => i as u64,
            };
            self.0 = (self.0 ^ w).wrapping_mul(0x0100_0000_01b3);
        }
    }
}

impl Default for Digest {
    fn default() -> Self {
        Self::new()
    }
}

/// Replay `rows` of `set` (printed as `name`): a fresh pipeline for each case
/// on its first row (the golden cases follow each other; a recording's two
/// wheels interleave). `step` runs one wheel-step (the caller wraps it in its
/// markers). With `each`, every step's line is printed (`s CASE STEP v0 … v15`);
/// the digest of all outputs closes the replay either way (`d NAME STEPS HEX`).
/// `Err` on an unknown case or a refused configuration.
pub fn replay<W: Write>(
    set: Set,
    name: &str,
    rows: &[Row],
    each: bool,
    out: &mut W,
    mut step: impl FnMut(&mut core_api::Wheel, &core_api::Input, Real) -> [Value; 16],
) -> Result<(), &'static str> {
    let mut wheels: [Option<core_api::Wheel>; 4] = [None, None, None, None];
    let mut digest = Digest::new();
    print_header(out, name, rows.len()).map_err(|_| "print")?;
    for r in rows {
        let slot = wheels.get_mut(r.case as usize).ok_or("case out of range")?;
        if slot.is_none() {
            *slot = Some(core_api::wheel(set, r.case).ok_or("configuration refused")?);
        }
        let p = slot.as_mut().ok_or("no pipeline")?;
        let x = core_api::input(r);
        let values = step(p, &x, r.dt);
        digest.add(&values);
        if each {
            print_step(out, r, &values).map_err(|_| "print")?;
        }
    }
    writeln!(out, "d {name} {} {:016x}", rows.len(), digest.0).map_err(|_| "print")
}
