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

/// Exponential, bit-identical to `libm::exp` (f64) and inlined.
///
/// The per-step laws need e^x of the state (eq. 40, and tanh below); a call into
/// libm costs the call, `scalbn` and the spill of every live register around it.
/// For |x| in (2⁻²⁸, 700) this is libm's own algorithm (FreeBSD `e_exp.c`: the
/// reduction x = k·ln2 + r, the degree-5 Remez rational approximation) written
/// out here, with the scaling by 2ᵏ as one multiplication — exact, since the
/// result is normal in that range (`scalbn` does the same then). Any other x
/// (tiny, huge, inf, NaN) goes to `libm::exp`. The tests compare the two bit for
/// bit. f32: `libm::expf`.
#[inline(always)]
pub fn exp(x: Real) -> Real {
    #[cfg(not(feature = "f32"))]
    {
        // libm's constants, by their bit patterns (FreeBSD e_exp.c).
        let ln2hi: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
        let ln2lo: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
        let invln2: f64 = f64::from_bits(0x3ff7_1547_652b_82fe);
        let p1: f64 = f64::from_bits(0x3fc5_5555_5555_553e);
        let p2: f64 = f64::from_bits(0xbf66_c16c_16be_bd93);
        let p3: f64 = f64::from_bits(0x3f11_566a_af25_de2c);
        let p4: f64 = f64::from_bits(0xbebb_bd41_c5d2_6bf1);
        let p5: f64 = f64::from_bits(0x3e66_3769_72be_a4d0);
        let hx = ((x.to_bits() >> 32) as u32) & 0x7fff_ffff;
        // 0x3e30_0000: |x| ≤ 2⁻²⁸; 0x4085_e000: |x| ≥ 700.
        if hx <= 0x3e30_0000 || hx >= 0x4085_e000 {
            return libm::exp(x);
        }
        let (k, hi, lo) = if hx > 0x3fd6_2e42 {
            // |x| > ln2/2
            let k: i32 = if hx >= 0x3ff0_a2b2 {
                // |x| ≥ 1.5·ln2
                (invln2 * x + if x < 0.0 { -0.5 } else { 0.5 }) as i32
            } else if x < 0.0 {
                -1
            } else {
                1
            };
            (k, x - k as f64 * ln2hi, k as f64 * ln2lo)
        } else {
            (0, x, 0.0)
        };
        let r = hi - lo;
        let rr = r * r;
        let c = r - rr * (p1 + rr * (p2 + rr * (p3 + rr * (p4 + rr * p5))));
        let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
        if k == 0 {
            y
        } else {
            y * f64::from_bits(((k + 1023) as u64) << 52)
        }
    }
    #[cfg(feature = "f32")]
    {
        libm::expf(x)
    }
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

    /// The inlined exp is libm's, bit for bit, over every range it handles itself
    /// and at the branch points; and it hands the rest to libm.
    #[test]
    #[cfg(not(feature = "f32"))]
    fn exp_is_libm_bit_for_bit() {
        let mut xs = std::vec::Vec::new();
        let n = 400_000;
        for i in 0..=n {
            let a = 10f64.powf(-12.0 + 15.0 * i as f64 / n as f64); // 1e-12 … 1e3
            xs.push(a);
            xs.push(-a);
        }
        for b in [
            0.5 * core::f64::consts::LN_2,
            1.5 * core::f64::consts::LN_2,
            700.0,
            708.4,
        ] {
            let mut v = b;
            for _ in 0..64 {
                xs.extend([v, -v]);
                v = f64::from_bits(v.to_bits() + 1);
            }
        }
        xs.extend([0.0, -0.0, 1e-300, 3.7e-9, 709.7, 710.0, -745.0, -746.0]);
        xs.extend([f64::INFINITY, f64::NEG_INFINITY, f64::MAX, f64::MIN]);
        for x in xs {
            let (got, want) = (exp(x), libm::exp(x));
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "exp({x:e}) = {got:e}, libm {want:e}"
            );
        }
        assert!(exp(f64::NAN).is_nan());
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
