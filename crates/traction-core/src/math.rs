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
unary!(exp, exp, expf, "Exponential.");
unary!(sqrt, sqrt, sqrtf, "Square root.");
unary!(fabs, fabs, fabsf, "Absolute value.");

/// Hyperbolic tangent, from one `exp` (f64), or `libm::tanhf` (f32).
///
/// The control laws evaluate a tanh every step (eq. 34, 49) and libm's `tanh`
/// costs an `expm1` plus its own reduction; this costs one `exp`. Accuracy
/// (f64, checked against `libm::tanh` in the tests): relative error ≤ 5e-15,
/// absolute ≤ 4e-16, odd, |tanh| ≤ 1, NaN → NaN.
/// * |x| < 0.05: the Taylor series to x⁹ (truncation < 1e-15 relative);
/// * 0.05 ≤ |x| < 22: `1 − 2/(e^{2|x|} + 1)` with the sign of x (the rounding of
///   e^{2|x|} ≥ 1.1 costs at most ≈ 4e-15 relative, at |x| = 0.05);
/// * |x| ≥ 22: ±1 (1 − tanh < 1e-19).
#[inline]
pub fn tanh(x: Real) -> Real {
    #[cfg(not(feature = "f32"))]
    {
        let a = fabs(x);
        let t = if a < 0.05 {
            let x2 = x * x;
            // x − x³/3 + 2x⁵/15 − 17x⁷/315 + 62x⁹/2835
            return x
                * (1.0
                    + x2 * (-1.0 / 3.0
                        + x2 * (2.0 / 15.0 + x2 * (-17.0 / 315.0 + x2 * (62.0 / 2835.0)))));
        } else if a < 22.0 {
            1.0 - 2.0 / (exp(2.0 * a) + 1.0)
        } else if a >= 22.0 {
            1.0
        } else {
            return x; // NaN
        };
        if x < 0.0 {
            -t
        } else {
            t
        }
    }
    #[cfg(feature = "f32")]
    {
        libm::tanhf(x)
    }
}

/// π.
#[cfg(not(feature = "f32"))]
pub const PI: Real = core::f64::consts::PI;
/// π.
#[cfg(feature = "f32")]
pub const PI: Real = core::f32::consts::PI;

/// Clamp `x` to `[-limit, limit]`; a NaN `x` maps to 0 (never forward a NaN).
#[inline]
pub fn clamp_sym(x: Real, limit: Real) -> Real {
    if x.is_nan() {
        0.0
    } else if x > limit {
        limit
    } else if x < -limit {
        -limit
    } else {
        x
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
/// [s]: the exact zero-order-hold pole, `1 - exp(-wc dt)`.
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

/// A value that depends only on the step `dt`, recomputed when `dt` changes.
///
/// A control loop runs at a fixed rate, so its discretisation coefficients
/// (`exp(−dt/τ)` and the like) are the same at every step; this keeps the last
/// one. The comparison is exact (`dt` bit-equal), so the value is bit-identical
/// to computing it every step. The empty memo (dt = 0) never matches: valid
/// steps have `dt > 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DtMemo<T: Copy> {
    dt: Real,
    value: T,
}

impl<T: Copy> DtMemo<T> {
    /// An empty memo; `zero` is a placeholder never returned.
    pub(crate) const fn new(zero: T) -> Self {
        Self {
            dt: 0.0,
            value: zero,
        }
    }

    /// `f(dt)`, computed only when `dt` differs from the last call's.
    #[inline(always)]
    pub(crate) fn get(&mut self, dt: Real, f: impl FnOnce(Real) -> T) -> T {
        if dt != self.dt {
            self.value = f(dt);
            self.dt = dt;
        }
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-`exp` tanh against libm's (an independent implementation), over a
    /// log-spaced sweep of |x| from 1e-300 to 1e3, both signs, and the special values.
    #[test]
    #[cfg(not(feature = "f32"))]
    fn tanh_matches_libm() {
        let mut worst_rel: f64 = 0.0;
        let mut worst_abs: f64 = 0.0;
        let n = 200_000;
        for i in 0..=n {
            let a = 10f64.powf(-300.0 + 303.0 * i as f64 / n as f64);
            for x in [a, -a] {
                let (got, want) = (tanh(x), libm::tanh(x));
                assert!(got.abs() <= 1.0, "|tanh({x})| = {got}");
                assert_eq!(got.signum(), want.signum(), "sign at {x}");
                worst_abs = worst_abs.max((got - want).abs());
                worst_rel = worst_rel.max((got - want).abs() / want.abs());
            }
        }
        // Dense near the branch points 0.05 and 22.
        for i in 0..=20_000 {
            let x = 0.04 + 0.02 * i as f64 / 20_000.0;
            let (got, want) = (tanh(x), libm::tanh(x));
            worst_rel = worst_rel.max((got - want).abs() / want.abs());
        }
        assert!(worst_rel <= 5e-15, "relative error {worst_rel:e}");
        assert!(worst_abs <= 4e-16, "absolute error {worst_abs:e}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert!(tanh(f64::NAN).is_nan());
    }

    #[test]
    fn dt_memo_recomputes_only_on_a_new_dt() {
        let mut calls = 0;
        let mut m = DtMemo::new(0.0);
        let mut f = |dt: Real| {
            calls += 1;
            lowpass_coeff(3.0, dt)
        };
        for dt in [0.01, 0.01, 0.01, 0.02, 0.02, 0.01] {
            let v = m.get(dt, &mut f);
            assert_eq!(v, lowpass_coeff(3.0, dt));
        }
        assert_eq!(calls, 3);
    }
}
