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

/// 2^(j/64) for j = 0…63, correctly rounded (bit patterns; generated with
/// 60-digit decimal arithmetic, checked against `libm::exp2` in the tests).
#[cfg(not(feature = "f32"))]
const EXP2_64THS: [u64; 64] = [
    0x3ff0000000000000,
    0x3ff02c9a3e778061,
    0x3ff059b0d3158574,
    0x3ff0874518759bc8,
    0x3ff0b5586cf9890f,
    0x3ff0e3ec32d3d1a2,
    0x3ff11301d0125b51,
    0x3ff1429aaea92de0,
    0x3ff172b83c7d517b,
    0x3ff1a35beb6fcb75,
    0x3ff1d4873168b9aa,
    0x3ff2063b88628cd6,
    0x3ff2387a6e756238,
    0x3ff26b4565e27cdd,
    0x3ff29e9df51fdee1,
    0x3ff2d285a6e4030b,
    0x3ff306fe0a31b715,
    0x3ff33c08b26416ff,
    0x3ff371a7373aa9cb,
    0x3ff3a7db34e59ff7,
    0x3ff3dea64c123422,
    0x3ff4160a21f72e2a,
    0x3ff44e086061892d,
    0x3ff486a2b5c13cd0,
    0x3ff4bfdad5362a27,
    0x3ff4f9b2769d2ca7,
    0x3ff5342b569d4f82,
    0x3ff56f4736b527da,
    0x3ff5ab07dd485429,
    0x3ff5e76f15ad2148,
    0x3ff6247eb03a5585,
    0x3ff6623882552225,
    0x3ff6a09e667f3bcd,
    0x3ff6dfb23c651a2f,
    0x3ff71f75e8ec5f74,
    0x3ff75feb564267c9,
    0x3ff7a11473eb0187,
    0x3ff7e2f336cf4e62,
    0x3ff82589994cce13,
    0x3ff868d99b4492ed,
    0x3ff8ace5422aa0db,
    0x3ff8f1ae99157736,
    0x3ff93737b0cdc5e5,
    0x3ff97d829fde4e50,
    0x3ff9c49182a3f090,
    0x3ffa0c667b5de565,
    0x3ffa5503b23e255d,
    0x3ffa9e6b5579fdbf,
    0x3ffae89f995ad3ad,
    0x3ffb33a2b84f15fb,
    0x3ffb7f76f2fb5e47,
    0x3ffbcc1e904bc1d2,
    0x3ffc199bdd85529c,
    0x3ffc67f12e57d14b,
    0x3ffcb720dcef9069,
    0x3ffd072d4a07897c,
    0x3ffd5818dcfba487,
    0x3ffda9e603db3285,
    0x3ffdfc97337b9b5f,
    0x3ffe502ee78b3ff6,
    0x3ffea4afa2a490da,
    0x3ffefa1bee615a27,
    0x3fff50765b6e4540,
    0x3fffa7c1819e90d8,
];

/// Exponential (f64: table-driven, within 1 ulp of the exact value; f32: `libm::expf`).
///
/// The per-step laws need e^x of the state (eq. 40, and tanh below). libm's
/// algorithm (a rational approximation with a division) costs ≈ 55 instructions;
/// this one ≈ 25, which matters at three calls per wheel-step.
/// x = (k/64)·ln2 + r with k = round(64x/ln2) and |r| ≤ ln2/128, then
/// e^x = 2^⌊k/64⌋ · 2^((k mod 64)/64) · e^r: the first factor goes into the
/// exponent bits, the second is a table entry, e^r − 1 is its Taylor series to r⁵
/// (truncation < 4e-17). ln2/64 is split in two (libm's `ln2hi`, whose 21
/// trailing zero bits make k·ln2hi exact, and the rest), so r is accurate.
/// Error: the table entry's rounding (½ ulp) plus the final addition's (½ ulp);
/// the tests bound the difference to `libm::exp` (itself < 1 ulp) over 1e-12…700.
/// |x| ≥ 700, ±inf and NaN go to `libm::exp` (the result may not be normal).
#[inline(always)]
pub fn exp(x: Real) -> Real {
    #[cfg(not(feature = "f32"))]
    {
        // One comparison (NaN fails it too).
        if fabs(x) < 700.0 {
            exp_reduced(x)
        } else {
            libm::exp(x) // |x| ≥ 700, ±inf, NaN
        }
    }
    #[cfg(feature = "f32")]
    {
        libm::expf(x)
    }
}

/// [`exp`] for |x| < 700 (not checked): the table and polynomial alone.
#[cfg(not(feature = "f32"))]
#[inline(always)]
fn exp_reduced(x: f64) -> f64 {
    // 64/ln2, and ln2/64 as hi + lo (libm's ln2hi, ln2lo divided by 64: exact).
    const INV_LN2_64: f64 = 92.332_482_616_893_66;
    let ln2hi_64: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000) / 64.0;
    let ln2lo_64: f64 = f64::from_bits(0x3dea_39ef_3579_3c76) / 64.0;
    // 1.5·2⁵²: adding it rounds to an integer held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let kd = x * INV_LN2_64 + SHIFT;
    let ki = kd.to_bits(); // low bits: 2⁵¹ + k (two's complement of k mod 2¹²…)
    let kd = kd - SHIFT; // k as a float
    let r = (x - kd * ln2hi_64) - kd * ln2lo_64;
    // 2^(k mod 64 / 64) from the table; ⌊k/64⌋ added to its exponent field
    // (wrapping: the bits above the exponent fall off).
    let t = EXP2_64THS[(ki & 63) as usize];
    let scale = f64::from_bits(t.wrapping_add((ki >> 6) << 52));
    let r2 = r * r;
    let p = r + r2 * (0.5 + r * (1.0 / 6.0)) + (r2 * r2) * (1.0 / 24.0 + r * (1.0 / 120.0));
    scale + scale * p
}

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
            1.0 - 2.0 / (exp_reduced(2.0 * a) + 1.0) // 2a < 44: in range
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

/// All finite, with one comparison: x − x is +0 for a finite x and NaN for ±inf
/// or NaN, and a sum of zeros is zero.
#[inline(always)]
#[allow(clippy::eq_op)] // x − x is the point: it is not 0 for ±inf and NaN
pub fn all_finite<const N: usize>(xs: [Real; N]) -> bool {
    xs.iter().fold(0.0, |acc, &x| acc + (x - x)) == 0.0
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
    extern crate std;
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

    /// Distance in units in the last place between two finite doubles of one sign.
    #[cfg(not(feature = "f32"))]
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    /// The table is 2^(j/64) to the last bit (against libm's exp2, an independent
    /// implementation: equal or one ulp apart, and then the table is the closer).
    #[test]
    #[cfg(not(feature = "f32"))]
    fn exp_table_is_exp2_of_64ths() {
        for (j, bits) in EXP2_64THS.iter().enumerate() {
            let t = f64::from_bits(*bits);
            let want = libm::exp2(j as f64 / 64.0);
            assert!(ulps(t, want) <= 1, "2^({j}/64): {t:e} vs {want:e}");
            // Cross-check by squaring up: t^(64) ≈ 2^j within the rounding of 6 squarings.
            let mut p = t;
            for _ in 0..6 {
                p *= p;
            }
            assert!((p / 2f64.powi(j as i32) - 1.0).abs() < 64.0 * f64::EPSILON);
        }
    }

    /// The table-driven exp against libm's (an independent implementation) over
    /// 1e-12…700 (log-spaced, both signs), around the reduction's breakpoints
    /// and the fallback edge: at most 2 ulps apart (each is within 1 ulp of e^x),
    /// and exactly libm beyond ±700 and for the special values.
    #[test]
    #[cfg(not(feature = "f32"))]
    fn exp_within_two_ulps_of_libm() {
        let mut xs = std::vec::Vec::new();
        let n = 400_000;
        for i in 0..=n {
            let a = 10f64.powf(-12.0 + 14.845 * i as f64 / n as f64); // 1e-12 … 700
            xs.push(a);
            xs.push(-a);
        }
        // Dense in [−2, 2] (where the laws evaluate it) and at k·ln2/128 (r = ±ln2/128).
        for i in 0..=200_000 {
            xs.push(-2.0 + 4.0 * i as f64 / 200_000.0);
        }
        for k in -2000..=2000 {
            let b = k as f64 * core::f64::consts::LN_2 / 128.0;
            let mut v = b;
            for _ in 0..4 {
                xs.push(v);
                v = f64::from_bits(v.to_bits() + 1);
            }
        }
        xs.extend([0.0, -0.0, 1e-300, -1e-300, 3.7e-9, 699.99, -699.99]);
        let mut worst = 0;
        for x in xs {
            let (got, want) = (exp(x), libm::exp(x));
            let d = ulps(got, want);
            assert!(d <= 2, "exp({x:e}) = {got:e}, libm {want:e}: {d} ulps");
            worst = worst.max(d);
        }
        assert!(
            worst >= 1,
            "a real comparison (the two algorithms differ somewhere)"
        );
        for x in [700.0, 709.7, 710.0, -745.0, -746.0, f64::MAX, f64::MIN] {
            assert_eq!(exp(x).to_bits(), libm::exp(x).to_bits(), "exp({x:e})");
        }
        assert_eq!(exp(f64::INFINITY), f64::INFINITY);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert!(exp(f64::NAN).is_nan());
        assert_eq!(exp(0.0), 1.0);
    }

    #[test]
    fn all_finite_is_each_is_finite() {
        let vals = [
            0.0,
            -0.0,
            1.0,
            -3.5,
            Real::MAX,
            Real::MIN,
            Real::MIN_POSITIVE,
            Real::INFINITY,
            Real::NEG_INFINITY,
            Real::NAN,
        ];
        for a in vals {
            for b in vals {
                for c in vals {
                    let want = a.is_finite() && b.is_finite() && c.is_finite();
                    assert_eq!(all_finite([a, b, c]), want, "{a} {b} {c}");
                    assert_eq!(all_finite([c, 1.0, a, b, 0.0]), want, "{a} {b} {c}");
                    assert_eq!(all_finite([a, b]), a.is_finite() && b.is_finite());
                }
            }
        }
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
