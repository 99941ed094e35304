//! Diagnostic flags carried by every block's output (a `u32` bit set).
//!
//! A flag says that an input could not be used or a limit was hit *in this
//! step*; the block still produced a finite output.

/// `dt <= 0` or non-finite: the state was held unchanged.
pub const BAD_DT: u32 = 1 << 0;
/// The main measurement (e.g. wheel speed) was NaN/infinite or absent: predicted only.
pub const MISSING_MEASUREMENT: u32 = 1 << 1;
/// The control input (voltage/torque) was NaN/infinite: the model ran with the
/// last valid input.
pub const MISSING_INPUT: u32 = 1 << 2;
/// The accelerometer sample was NaN/infinite: the velocity was held (not integrated).
pub const MISSING_ACCEL: u32 = 1 << 3;
/// The accelerometer bias is still being estimated (calibration window not over).
pub const CALIBRATING: u32 = 1 << 4;
/// A command was clipped at the actuator limit.
pub const SATURATED: u32 = 1 << 5;
/// The reference was NaN/infinite: the last valid reference was held.
pub const MISSING_REFERENCE: u32 = 1 << 6;
/// An encoder angle/count jump was larger than physically plausible and was
/// treated as a wrap-around or reset.
pub const ENCODER_JUMP: u32 = 1 << 7;
/// An internal state became non-finite and the block reset itself to a safe state.
pub const STATE_RESET: u32 = 1 << 8;
/// The slip-velocity estimate was NaN/unavailable (missing upstream data): the
/// traction controller output was held at a safe value (no torque increase).
pub const MISSING_SLIP: u32 = 1 << 9;

/// The gyro sample was NaN/infinite or implausible: the attitude was not propagated
/// (the accelerometer still corrects it) and no gyro-bias sample was taken.
pub const MISSING_GYRO: u32 = 1 << 10;
/// The vehicle stands still: the caller said so (e.g. all wheels ≈ 0) and the IMU is
/// quiet (`estimate::standstill`); the gyro bias was sampled.
pub const STANDSTILL: u32 = 1 << 11;
/// A zero-velocity update was applied (v̂ pulled to 0, the accelerometer bias re-taken).
pub const ZERO_VELOCITY: u32 = 1 << 12;
/// The orientation came from the external input (`sensor_msgs/Imu.orientation`), not
/// from the attitude filter.
pub const EXTERNAL_ORIENTATION: u32 = 1 << 13;
/// A speed measurement (wheel or external) failed the innovation gate and was not used.
pub const MEASUREMENT_REJECTED: u32 = 1 << 14;
/// The accelerometer and the speed measurements disagree persistently (the CUSUM of
/// the normalised innovations crossed its threshold): a sensor fault or a slip that
/// every measured wheel shares.
pub const SENSOR_DISAGREE: u32 = 1 << 15;
/// The wheel is stuck: pure slip with the vehicle not moving for the detector's
/// `stuck_time` or longer (raised on every such step, `crate::detect`).
pub const STUCK: u32 = 1 << 16;
/// The wheel's encoder shows no rotation while the wheel is driven and its contact
/// point moves (for `vehicle.fault_time`): a sensor (or drive) fault, not a traction
/// loss; the wheel's command is limited to `vehicle.fault_command` ([`crate::vehicle`]).
pub const ENCODER_FAULT: u32 = 1 << 17;
/// The accelerometer disagrees persistently with the wheels the detectors call in
/// grip (two [`SENSOR_DISAGREE`] alarms within `vehicle.fault_hold` on grip updates
/// the velocity filter's gate used; an alarm on rejected ones is a slip those wheels
/// share): an accelerometer fault, held `vehicle.fault_hold` after each alarm.
pub const ACCEL_FAULT: u32 = 1 << 18;

/// Human-readable names of the flags, in bit order (for logs and reports).
pub const NAMES: [(&str, u32); 19] = [
    ("bad_dt", BAD_DT),
    ("missing_measurement", MISSING_MEASUREMENT),
    ("missing_input", MISSING_INPUT),
    ("missing_accel", MISSING_ACCEL),
    ("calibrating", CALIBRATING),
    ("saturated", SATURATED),
    ("missing_reference", MISSING_REFERENCE),
    ("encoder_jump", ENCODER_JUMP),
    ("state_reset", STATE_RESET),
    ("missing_slip", MISSING_SLIP),
    ("missing_gyro", MISSING_GYRO),
    ("standstill", STANDSTILL),
    ("zero_velocity", ZERO_VELOCITY),
    ("external_orientation", EXTERNAL_ORIENTATION),
    ("measurement_rejected", MEASUREMENT_REJECTED),
    ("sensor_disagree", SENSOR_DISAGREE),
    ("stuck", STUCK),
    ("encoder_fault", ENCODER_FAULT),
    ("accel_fault", ACCEL_FAULT),
];

/// `true` when `dt` is usable (finite and strictly positive).
#[inline]
pub fn dt_ok(dt: crate::Real) -> bool {
    dt.is_finite() && dt > 0.0
}
