//! The vehicle's configuration: its geometry, its IMU, the fusion's noise figures,
//! the fault diagnosis, and one [`PipelineConfig`] per wheel.
use crate::error::{check_range, ConfigError};
use crate::estimate::attitude::AttitudeParams;
use crate::estimate::velocity::VelocityParams;
use crate::pipeline::PipelineConfig;
use crate::Real;
use core::fmt;

/// The most wheels (motor channels with their own speed sensor) a [`super::Vehicle`]
/// takes. A side of a skid steer whose wheels share one motor and one encoder is one
/// channel.
pub const MAX_WHEELS: usize = 4;

/// What kind of vehicle: how its wheels relate to its motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum VehicleKind {
    /// One driven axle that does not turn (the thesis's rig): the effective track is
    /// the geometric one.
    SingleAxle = 0,
    /// A differential drive (two driven wheels, casters): its instantaneous centres of
    /// rotation are at the wheels, so the effective track is the geometric one
    /// (default).
    #[default]
    Differential = 1,
    /// A skid steer (several wheels per side, no steering): the wheels skid in a
    /// turn, its instantaneous centres of rotation lie outside the wheels
    /// (`effective_track` > `track_width`).
    SkidSteer = 2,
}

/// Which inertial sensors the vehicle has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum ImuKind {
    /// One accelerometer axis along the vehicle's forward direction, no gyro (the
    /// thesis's rig): each wheel's own accelerometer path
    /// ([`crate::estimate::accel`], `accel[0]` of the input), no attitude, no yaw rate.
    ForwardAxis = 0,
    /// A 3-axis accelerometer and a 3-axis gyro (default): attitude, gravity removed,
    /// yaw rate, one fused v̂ ([`crate::estimate::attitude`],
    /// [`crate::estimate::velocity`]).
    #[default]
    ThreeAxis = 1,
}

/// Which side of the vehicle a wheel is on (REP-103: y left).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Side {
    /// Right side, y = −b/2.
    #[default]
    Right = 0,
    /// Left side, y = +b/2.
    Left = 1,
    /// On the centre line, y = 0 (a single wheel, a tricycle's driven wheel).
    Center = 2,
}

impl Side {
    /// y/(b/2): −1 right, +1 left, 0 centre.
    #[inline]
    pub fn sign(self) -> Real {
        match self {
            Side::Right => -1.0,
            Side::Left => 1.0,
            Side::Center => 0.0,
        }
    }
}

/// Parameters of the vehicle-level estimator (module docs of [`super`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct VehicleParams {
    /// What kind of vehicle. Default `Differential`.
    pub kind: VehicleKind,
    /// Which inertial sensors it has. Default `ThreeAxis`.
    pub imu: ImuKind,
    /// Number of wheels (speed channels) in use, [1, 4]. Default 2.
    pub wheel_count: u32,
    /// The side of each wheel (entries beyond `wheel_count` unused). Default
    /// right, left, right, left.
    pub sides: [Side; MAX_WHEELS],
    /// Geometric track b: the lateral distance between the left and right wheels'
    /// contact points \[m\], (0, 100]. Default 0.5. The contact point of wheel i moves
    /// forward at v − ψ̇·y_i (rigid body, y_i = ±b/2): its slip α_i = ω_i −
    /// (v − ψ̇·y_i)/r_i, so a skid-steer turn's skid is slip.
    pub track_width: Real,
    /// Effective track b_eff \[m\]: ψ̇ = (r·ω_right − r·ω_left)/b_eff for a vehicle
    /// turning in grip; 0 = `track_width` (a differential drive). [track_width,
    /// 20·track_width] for a skid steer (`traction fit track` measures it). It gives
    /// the slip a turn is *expected* to need, −y_i·ψ̇·(b_eff/b − 1)/r_i, which the
    /// detector does not report as a traction loss. Default 0.
    pub effective_track: Real,
    /// Standard deviation of b_eff \[m\], [0, 100]: b_eff moves with the surface and the
    /// load; a wheel's speed read as the vehicle's in a turn is uncertain by
    /// |ψ̇|·σ/2. 0 = a quarter of b_eff − b (none for a differential drive). Default 0.
    pub effective_track_std: Real,
    /// How late the wheel speeds are \[s\], [0, 2]: a speed received now is the wheel's
    /// speed `wheel_latency` ago (a drive that averages over its report interval, a
    /// bus); compensated with the IMU's integrated acceleration. `traction fit track`
    /// measures it against the gyro. Default 0.
    pub wheel_latency: Real,
    /// κ, the slip of a wheel in grip as a fraction of its speed \[-\], [0, 1]: the
    /// spread of r·ω around v in grip, part of the variance of a wheel's speed update.
    /// Default 0.02 (the slip of a tyre at a moderate tractive force on firm ground,
    /// 1–3 %: Wong, *Theory of Ground Vehicles*, ch. 1).
    pub slip_noise: Real,
    /// Floor of a wheel speed update's standard deviation [m/s], (0, 10], added to
    /// the speed filter's noise model (with `filter.variant = "none"`, to the
    /// quantisation of Δθ/T). Default 0.002 (below any drive's speed resolution).
    pub wheel_speed_noise: Real,
    /// A wheel slower than this stands still [rad/s], [0, 1e3]; 0 = one encoder count
    /// per sample period (`wheel.counts_per_rev`, `wheel.sample_period`), or 0.05
    /// without a count resolution. Default 0.
    pub standstill_speed: Real,
    /// How long a wheel must show no rotation while driven and moving (its contact
    /// point faster than 4 counts per sample) before it is an encoder fault, and how
    /// long it must turn again to clear it \[s\], (0, 60]. Default 0.2 (longer than a
    /// stall at a step of the command, well inside the 0.5 s a fault must be known).
    pub fault_time: Real,
    /// |command| \[V\] at and above which a wheel counts as driven for the encoder
    /// fault test, [0, 1e3]; 0 = a quarter of `wheel.voltage_limit`. Default 0.
    pub fault_voltage: Real,
    /// The limit of a faulted wheel's command \[V\], [0, 1e3]: its final voltage is
    /// held within ±`fault_command` while the fault lasts. Default 0 (the wheel is
    /// not driven blind).
    pub fault_command: Real,
    /// How long [`crate::flags::ACCEL_FAULT`] stays raised after each alarm \[s\],
    /// (0, 600]. Default 1.
    pub fault_hold: Real,
    /// Where the IMU is \[m\]: x forward, y left, z up from the vehicle's reference point
    /// (midway between the wheels' contact lines, at the axles' height), each in
    /// [−100, 100]. Its specific force includes ω̇ × r + ω × (ω × r) (a body that
    /// pitches on its suspension moves an IMU 0.4 m above the axles by metres per
    /// second squared), removed before a_x is integrated. `traction fit track`
    /// estimates it from a log. Default 0.
    pub imu_position: [Real; 3],
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            kind: VehicleKind::Differential,
            imu: ImuKind::ThreeAxis,
            wheel_count: 2,
            sides: [Side::Right, Side::Left, Side::Right, Side::Left],
            track_width: 0.5,
            effective_track: 0.0,
            effective_track_std: 0.0,
            wheel_latency: 0.0,
            slip_noise: 0.02,
            wheel_speed_noise: 0.002,
            standstill_speed: 0.0,
            fault_time: 0.2,
            fault_voltage: 0.0,
            fault_command: 0.0,
            fault_hold: 1.0,
            imu_position: [0.0; 3],
        }
    }
}

/// Everything a [`super::Vehicle`] needs: the vehicle, its IMU's attitude filter,
/// the velocity filter, and the pipeline of each wheel (entries beyond
/// `vehicle.wheel_count` unused).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct VehicleConfig {
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// The attitude filter (`ThreeAxis`).
    pub attitude: AttitudeParams,
    /// The velocity filter (`ThreeAxis`).
    pub velocity: VelocityParams,
    /// Each wheel's pipeline (its tracker and traction controller included). With
    /// serde, a list of 1 to 4 (the rest default).
    #[cfg_attr(feature = "serde", serde(with = "wheels_serde"))]
    pub wheels: [PipelineConfig; MAX_WHEELS],
}

/// Why a vehicle configuration was refused: the field, and the wheel when it is one
/// of a wheel's (`wheels[1].filter.process_noise`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleConfigError {
    /// The wheel whose pipeline refused its configuration; `None` for the vehicle's
    /// own fields.
    pub wheel: Option<u8>,
    /// The refused field and why.
    pub error: ConfigError,
}

impl fmt::Display for VehicleConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.wheel {
            Some(i) => write!(f, "wheels[{i}].{}", self.error),
            None => write!(f, "{}", self.error),
        }
    }
}

impl From<ConfigError> for VehicleConfigError {
    fn from(error: ConfigError) -> Self {
        Self { wheel: None, error }
    }
}

impl VehicleParams {
    /// Check every field (named `vehicle.<field>`); the effective track in use.
    pub(crate) fn check(&self) -> Result<Real, ConfigError> {
        if self.wheel_count < 1 || self.wheel_count as usize > MAX_WHEELS {
            return Err(ConfigError::OutOfRange {
                field: "vehicle.wheel_count",
                value: self.wheel_count as f64,
                min: 1.0,
                max: MAX_WHEELS as f64,
            });
        }
        let b = check_range("vehicle.track_width", self.track_width, 1e-6, 100.0)?;
        let b_eff = if self.effective_track == 0.0 {
            b
        } else {
            check_range(
                "vehicle.effective_track",
                self.effective_track,
                crate::math::to_f64(b),
                20.0 * crate::math::to_f64(b),
            )?
        };
        if self.kind != VehicleKind::SkidSteer && b_eff != b {
            return Err(ConfigError::Inconsistent {
                fields: "vehicle.kind, vehicle.effective_track",
                reason: "only a skid steer has an effective track wider than its track \
                         (0 = the track)",
            });
        }
        check_range(
            "vehicle.effective_track_std",
            self.effective_track_std,
            0.0,
            100.0,
        )?;
        check_range("vehicle.wheel_latency", self.wheel_latency, 0.0, 2.0)?;
        check_range("vehicle.slip_noise", self.slip_noise, 0.0, 1.0)?;
        check_range(
            "vehicle.wheel_speed_noise",
            self.wheel_speed_noise,
            1e-9,
            10.0,
        )?;
        check_range("vehicle.standstill_speed", self.standstill_speed, 0.0, 1e3)?;
        check_range("vehicle.fault_time", self.fault_time, 1e-6, 60.0)?;
        check_range("vehicle.fault_voltage", self.fault_voltage, 0.0, 1e3)?;
        check_range("vehicle.fault_command", self.fault_command, 0.0, 1e3)?;
        check_range("vehicle.fault_hold", self.fault_hold, 1e-6, 600.0)?;
        for x in self.imu_position {
            check_range("vehicle.imu_position", x, -100.0, 100.0)?;
        }
        Ok(b_eff)
    }
}

#[cfg(feature = "serde")]
mod wheels_serde {
    //! `wheels` as a list of 1 to [`MAX_WHEELS`] pipeline configurations.
    use super::{PipelineConfig, MAX_WHEELS};
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::ser::SerializeSeq;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(
        w: &[PipelineConfig; MAX_WHEELS],
        s: S,
    ) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(MAX_WHEELS))?;
        for c in w {
            seq.serialize_element(c)?;
        }
        seq.end()
    }

    struct Wheels;

    impl<'de> Visitor<'de> for Wheels {
        type Value = [PipelineConfig; MAX_WHEELS];

        fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
            write!(
                f,
                "a list of 1 to {MAX_WHEELS} wheel pipeline configurations"
            )
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut out = [PipelineConfig::default(); MAX_WHEELS];
            let mut n = 0;
            while let Some(c) = seq.next_element::<PipelineConfig>()? {
                if n == MAX_WHEELS {
                    return Err(A::Error::invalid_length(n + 1, &self));
                }
                out[n] = c;
                n += 1;
            }
            if n == 0 {
                return Err(A::Error::invalid_length(0, &self));
            }
            Ok(out)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<[PipelineConfig; MAX_WHEELS], D::Error> {
        d.deserialize_seq(Wheels)
    }
}
