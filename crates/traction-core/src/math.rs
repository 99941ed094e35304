//! Scalar math on [`Real`] through `libm` (no `std`), so that the same code builds
//! for f64 and f32.
use crate::Real;

macro_rules! unary {
    ($name:ident, $f64:ident, $f32:ident, $doc:expr) => {
        #[doc = $doc]
        #[inline]
        pub fn $name(x: Real) -> Real {
            #[cfg(not(feature = "f32"))]
            {
                libm::$f64(x)
            }
            #[cfg(feature = "f32")]
            {
                libm::$f32(x)
            }
        }
    };
}

unary!(sin, sin, sinf, "Sine.");
unary!(cos, cos, cosf, "Cosine.");
unary!(atan, atan, atanf, "Arctangent.");
unary!(tan, tan, tanf, "Tangent.");
unary!(sqrt, sqrt, sqrtf, "Square root.");
unary!(fabs, fabs, fabsf, "Absolute value.");
unary!(floor, floor, floorf, "Largest integer not greater than x.");
unary!(ln, log, logf, "Natural logarithm.");

unary!(
    exp,
    exp,
    expf,
    "Exponential (the laws' e^x of the state, eq. 40)."
);
unary!(
    tanh,
    tanh,
    tanhf,
    "Hyperbolic tangent (the control laws' smooth sign, eq. 34, 49)."
);

/// π.
#[cfg(not(feature = "f32"))]
pub const PI: Real = core::f64::consts::PI;
/// π.
#[cfg(feature = "f32")]
pub const PI: Real = core::f32::consts::PI;

/// Clamp `x` to `[-limit, limit]`; a NaN `x` maps to 0 (never forward a NaN).
#[inline]
pub fn clamp_sym(x: Real, limit: Real) -> Real {
    // One comparison on the common path (|x| ≤ limit); NaN fails it too.
    if fabs(x) <= limit {
        x
    } else if x.is_nan() {
        0.0
    } else if x > 0.0 {
        limit
    } else {
        -limit
    }
}

/// `x` if finite, else `fallback`.
#[inline]
pub fn finite_or(x: Real, fallback: Real) -> Real {
    if x.is_finite() {
        x
    } else {
        fallback
    }
}

/// Discrete first-order low-pass coefficient for cutoff `wc` [rad/s] and step `dt`
/// \[s\]: the exact zero-order-hold pole, `1 - exp(-wc dt)`.
#[inline]
pub fn lowpass_coeff(wc: Real, dt: Real) -> Real {
    1.0 - exp(-wc * dt)
}

/// Widen a [`Real`] to `f64` (a no-op without the `f32` feature).
#[inline]
#[allow(clippy::unnecessary_cast)]
pub fn to_f64(x: Real) -> f64 {
    x as f64
}
