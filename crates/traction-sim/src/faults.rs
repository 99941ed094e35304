//! Fault injection (`[[faults]]` in a scenario): sensor and actuator failures and
//! a wheel lifted off the ground, each active over a time window, so the
//! estimator, detector and controllers can be tested against them.
//!
//! A scenario without faults runs bit-identically to one from before this
//! module existed (no extra random draws, multiplications by exactly 1).
use crate::scenario::{check, ScenarioError};
use serde::{Deserialize, Serialize};

/// What fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The encoder keeps reporting the count it had when the fault began.
    EncoderStuck,
    /// Each encoder sample is lost with probability `value` ∈ [0, 1] (NaN to the estimator).
    EncoderDropout,
    /// The encoder returns NaN for the whole window.
    EncoderNan,
    /// The accelerometer's bias steps by `value` [m/s²] at `start`.
    AccelBiasStep,
    /// The accelerometer returns NaN for the whole window.
    AccelNan,
    /// The wheel's normal load is scaled by `value` ∈ [0, 1] (0 = lifted off the ground).
    WheelLift,
    /// The amplifier saturates at ±`value` \[V\] (below the controller's own limit).
    ActuatorLimit,
}

/// Which wheel a fault acts on (sensor faults of the accelerometer ignore it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum WheelSelect {
    /// Both wheels.
    #[default]
    Both,
    /// The right wheel.
    Right,
    /// The left wheel.
    Left,
}

/// One `[[faults]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    /// What fails.
    pub kind: FaultKind,
    /// Which wheel ("both", "right", "left"). Default "both".
    #[serde(default)]
    pub wheel: WheelSelect,
    /// Start of the window \[s\], [0, 600].
    pub start: f64,
    /// End of the window \[s\], > start; omitted = until the end of the run.
    #[serde(default)]
    pub end: Option<f64>,
    /// The fault's magnitude (see [`FaultKind`]; unused by stuck/NaN faults). Default 0.
    #[serde(default)]
    pub value: f64,
}

impl Fault {
    /// Whether the fault is active at time `t`.
    #[inline]
    pub fn active(&self, t: f64) -> bool {
        t >= self.start && self.end.map_or(true, |e| t < e)
    }

    /// Whether it acts on wheel `i` (0 right, 1 left).
    #[inline]
    pub fn on_wheel(&self, i: usize) -> bool {
        match self.wheel {
            WheelSelect::Both => true,
            WheelSelect::Right => i == 0,
            WheelSelect::Left => i == 1,
        }
    }

    /// Bit of this kind in the `truth.faults` column.
    pub fn bit(&self) -> u32 {
        1 << (self.kind as u32)
    }

    /// Validate entry `index` of the list.
    pub fn validate(&self, index: usize) -> Result<(), ScenarioError> {
        let f = |name: &str| format!("faults[{index}].{name}");
        check(&f("start"), self.start, 0.0, 600.0)?;
        if let Some(e) = self.end {
            check(&f("end"), e, self.start + 1e-9, 1e6)?;
        }
        let (lo, hi) = match self.kind {
            FaultKind::EncoderDropout | FaultKind::WheelLift => (0.0, 1.0),
            FaultKind::AccelBiasStep => (-100.0, 100.0),
            FaultKind::ActuatorLimit => (0.0, 1e3),
            FaultKind::EncoderStuck | FaultKind::EncoderNan | FaultKind::AccelNan => {
                (f64::MIN, f64::MAX)
            }
        };
        check(&f("value"), self.value, lo, hi)
    }
}
