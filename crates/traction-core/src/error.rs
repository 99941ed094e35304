//! Configuration errors: one variant per cause, each naming the field.
use core::fmt;

/// Why a configuration was refused. Every variant names the offending field
/// (a `'static` dotted path such as `"kalman.process_noise"`) so that a user can
/// find it in a scenario or robot file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConfigError {
    /// A field is NaN or infinite.
    NotFinite {
        /// Dotted path of the field.
        field: &'static str,
    },
    /// A field is outside its allowed range `[min, max]` (bounds inclusive unless
    /// stated otherwise in the field's documentation).
    OutOfRange {
        /// Dotted path of the field.
        field: &'static str,
        /// The value given.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// Two or more fields are individually valid but inconsistent together.
    Inconsistent {
        /// The fields involved.
        fields: &'static str,
        /// Why they are inconsistent.
        reason: &'static str,
    },
    /// A numerical routine (e.g. the Riccati solver) did not converge for these
    /// parameters.
    NoConvergence {
        /// The routine or field that failed.
        field: &'static str,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ConfigError::NotFinite { field } => write!(f, "{field}: must be a finite number"),
            ConfigError::OutOfRange {
                field,
                value,
                min,
                max,
            } => write!(f, "{field} = {value}: out of range, allowed [{min}, {max}]"),
            ConfigError::Inconsistent { fields, reason } => write!(f, "{fields}: {reason}"),
            ConfigError::NoConvergence { field } => {
                write!(
                    f,
                    "{field}: the Riccati solver did not converge for these noise levels"
                )
            }
        }
    }
}

/// Check `min <= value <= max` and finiteness; used by every `Config::new`.
pub fn check_range(
    field: &'static str,
    value: crate::Real,
    min: f64,
    max: f64,
) -> Result<crate::Real, ConfigError> {
    if !value.is_finite() {
        return Err(ConfigError::NotFinite { field });
    }
    let v = crate::math::to_f64(value);
    if v < min || v > max {
        return Err(ConfigError::OutOfRange {
            field,
            value: v,
            min,
            max,
        });
    }
    Ok(value)
}

/// Check `value > 0` (strict) and `value <= max`.
pub fn check_positive(
    field: &'static str,
    value: crate::Real,
    max: f64,
) -> Result<crate::Real, ConfigError> {
    check_range(field, value, f64::MIN_POSITIVE, max)
}
