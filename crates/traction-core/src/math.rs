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

/// 2^(j/256) for j = 0…255, correctly rounded (bit patterns; generated with
/// 60-digit decimal arithmetic, checked against `libm::exp2` in the tests).
#[cfg(not(feature = "f32"))]
#[rustfmt::skip]
const EXP2_256THS: [u64; 256] = [
    0x3ff0_0000_0000_0000, 0x3ff0_0b1a_fa5a_bcbf, 0x3ff0_163d_a9fb_3335, 0x3ff0_2168_143b_0281,
    0x3ff0_2c9a_3e77_8061, 0x3ff0_37d4_2e11_bbcc, 0x3ff0_4315_e86e_7f85, 0x3ff0_4e5f_72f6_54b1,
    0x3ff0_59b0_d315_8574, 0x3ff0_650a_0e3c_1f89, 0x3ff0_706b_29dd_f6de, 0x3ff0_7bd4_2b72_a836,
    0x3ff0_8745_1875_9bc8, 0x3ff0_92bd_f666_07e0, 0x3ff0_9e3e_cac6_f383, 0x3ff0_a9c7_9b1f_3919,
    0x3ff0_b558_6cf9_890f, 0x3ff0_c0f1_45e4_6c85, 0x3ff0_cc92_2b72_47f7, 0x3ff0_d83b_2339_5dec,
    0x3ff0_e3ec_32d3_d1a2, 0x3ff0_efa5_5fdf_a9c5, 0x3ff0_fb66_affe_d31b, 0x3ff1_0730_28d7_233e,
    0x3ff1_1301_d012_5b51, 0x3ff1_1edb_ab5e_2ab6, 0x3ff1_2abd_c06c_31cc, 0x3ff1_36a8_14f2_04ab,
    0x3ff1_429a_aea9_2de0, 0x3ff1_4e95_934f_312e, 0x3ff1_5a98_c8a5_8e51, 0x3ff1_66a4_5471_c3c2,
    0x3ff1_72b8_3c7d_517b, 0x3ff1_7ed4_8695_bbc0, 0x3ff1_8af9_388c_8dea, 0x3ff1_9726_5837_5d2f,
    0x3ff1_a35b_eb6f_cb75, 0x3ff1_af99_f813_8a1c, 0x3ff1_bbe0_8404_5cd4, 0x3ff1_c82f_9528_1c6b,
    0x3ff1_d487_3168_b9aa, 0x3ff1_e0e7_5eb4_4027, 0x3ff1_ed50_22fc_d91d, 0x3ff1_f9c1_8438_ce4d,
    0x3ff2_063b_8862_8cd6, 0x3ff2_12be_3578_a819, 0x3ff2_1f49_917d_dc96, 0x3ff2_2bdd_a279_12d1,
    0x3ff2_387a_6e75_6238, 0x3ff2_451f_fb82_140a, 0x3ff2_51ce_4fb2_a63f, 0x3ff2_5e85_711e_ce75,
    0x3ff2_6b45_65e2_7cdd, 0x3ff2_780e_341d_df29, 0x3ff2_84df_e1f5_6381, 0x3ff2_91ba_7591_bb70,
    0x3ff2_9e9d_f51f_dee1, 0x3ff2_ab8a_66d1_0f13, 0x3ff2_b87f_d0da_d990, 0x3ff2_c57e_3977_1b2f,
    0x3ff2_d285_a6e4_030b, 0x3ff2_df96_1f64_1589, 0x3ff2_ecaf_a93e_2f56, 0x3ff2_f9d2_4abd_886b,
    0x3ff3_06fe_0a31_b715, 0x3ff3_1432_edee_b2fd, 0x3ff3_2170_fc4c_d831, 0x3ff3_2eb8_3ba8_ea32,
    0x3ff3_3c08_b264_16ff, 0x3ff3_4962_66e3_fa2d, 0x3ff3_56c5_5f92_9ff1, 0x3ff3_6431_a2de_883b,
    0x3ff3_71a7_373a_a9cb, 0x3ff3_7f26_231e_754a, 0x3ff3_8cae_6d05_d866, 0x3ff3_9a40_1b71_40ef,
    0x3ff3_a7db_34e5_9ff7, 0x3ff3_b57f_bfec_6cf4, 0x3ff3_c32d_c313_a8e5, 0x3ff3_d0e5_44ed_e173,
    0x3ff3_dea6_4c12_3422, 0x3ff3_ec70_df1c_5175, 0x3ff3_fa45_04ac_801c, 0x3ff4_0822_c367_a024,
    0x3ff4_160a_21f7_2e2a, 0x3ff4_23fb_2709_468a, 0x3ff4_31f5_d950_a897, 0x3ff4_3ffa_3f84_b9d4,
    0x3ff4_4e08_6061_892d, 0x3ff4_5c20_42a7_d232, 0x3ff4_6a41_ed1d_0057, 0x3ff4_786d_668b_3237,
    0x3ff4_86a2_b5c1_3cd0, 0x3ff4_94e1_e192_aed2, 0x3ff4_a32a_f0d7_d3de, 0x3ff4_b17d_ea6d_b7d7,
    0x3ff4_bfda_d536_2a27, 0x3ff4_ce41_b817_c114, 0x3ff4_dcb2_99fd_dd0d, 0x3ff4_eb2d_81d8_abff,
    0x3ff4_f9b2_769d_2ca7, 0x3ff5_0841_7f45_31ee, 0x3ff5_16da_a2cf_6642, 0x3ff5_257d_e83f_4eef,
    0x3ff5_342b_569d_4f82, 0x3ff5_42e2_f4f6_ad27, 0x3ff5_51a4_ca5d_920f, 0x3ff5_6070_dde9_10d2,
    0x3ff5_6f47_36b5_27da, 0x3ff5_7e27_dbe2_c4cf, 0x3ff5_8d12_d497_c7fd, 0x3ff5_9c08_27ff_07cc,
    0x3ff5_ab07_dd48_5429, 0x3ff5_ba11_fba8_7a03, 0x3ff5_c926_8a59_46b7, 0x3ff5_d845_9099_8b93,
    0x3ff5_e76f_15ad_2148, 0x3ff5_f6a3_20dc_eb71, 0x3ff6_05e1_b976_dc09, 0x3ff6_152a_e6cd_f6f4,
    0x3ff6_247e_b03a_5585, 0x3ff6_33dd_1d19_29fd, 0x3ff6_4346_34cc_c320, 0x3ff6_52b9_febc_8fb7,
    0x3ff6_6238_8255_2225, 0x3ff6_71c1_c708_33f6, 0x3ff6_8155_d44c_a973, 0x3ff6_90f4_b19e_9538,
    0x3ff6_a09e_667f_3bcd, 0x3ff6_b052_fa75_173e, 0x3ff6_c012_750b_dabf, 0x3ff6_cfdc_ddd4_7645,
    0x3ff6_dfb2_3c65_1a2f, 0x3ff6_ef92_9859_3ae5, 0x3ff6_ff7d_f951_9484, 0x3ff7_0f74_66f4_2e87,
    0x3ff7_1f75_e8ec_5f74, 0x3ff7_2f82_86ea_d08a, 0x3ff7_3f9a_48a5_8174, 0x3ff7_4fbd_35d7_cbfd,
    0x3ff7_5feb_5642_67c9, 0x3ff7_7024_b1ab_6e09, 0x3ff7_8069_4fde_5d3f, 0x3ff7_90b9_38ac_1cf6,
    0x3ff7_a114_73eb_0187, 0x3ff7_b17b_0976_cfdb, 0x3ff7_c1ed_0130_c132, 0x3ff7_d26a_62ff_86f0,
    0x3ff7_e2f3_36cf_4e62, 0x3ff7_f387_8491_c491, 0x3ff8_0427_543e_1a12, 0x3ff8_14d2_add1_06d9,
    0x3ff8_2589_994c_ce13, 0x3ff8_364c_1eb9_41f7, 0x3ff8_471a_4623_c7ad, 0x3ff8_57f4_179f_5b21,
    0x3ff8_68d9_9b44_92ed, 0x3ff8_79ca_d931_a436, 0x3ff8_8ac7_d98a_6699, 0x3ff8_9bd0_a478_580f,
    0x3ff8_ace5_422a_a0db, 0x3ff8_be05_bad6_1778, 0x3ff8_cf32_16b5_448c, 0x3ff8_e06a_5e08_66d9,
    0x3ff8_f1ae_9915_7736, 0x3ff9_02fe_d028_2c8a, 0x3ff9_145b_0b91_ffc6, 0x3ff9_25c3_53aa_2fe2,
    0x3ff9_3737_b0cd_c5e5, 0x3ff9_48b8_2b5f_98e5, 0x3ff9_5a44_cbc8_520f, 0x3ff9_6bdd_9a76_70b3,
    0x3ff9_7d82_9fde_4e50, 0x3ff9_8f33_e47a_22a2, 0x3ff9_a0f1_70ca_07ba, 0x3ff9_b2bb_4d53_fe0d,
    0x3ff9_c491_82a3_f090, 0x3ff9_d674_194b_b8d5, 0x3ff9_e863_19e3_2323, 0x3ff9_fa5e_8d07_f29e,
    0x3ffa_0c66_7b5d_e565, 0x3ffa_1e7a_ed8e_b8bb, 0x3ffa_309b_ec4a_2d33, 0x3ffa_42c9_8046_0ad8,
    0x3ffa_5503_b23e_255d, 0x3ffa_674a_8af4_6052, 0x3ffa_799e_1330_b358, 0x3ffa_8bfe_53c1_2e59,
    0x3ffa_9e6b_5579_fdbf, 0x3ffa_b0e5_2135_6eba, 0x3ffa_c36b_bfd3_f37a, 0x3ffa_d5ff_3a3c_2774,
    0x3ffa_e89f_995a_d3ad, 0x3ffa_fb4c_e622_f2ff, 0x3ffb_0e07_298d_b666, 0x3ffb_20ce_6c9a_8952,
    0x3ffb_33a2_b84f_15fb, 0x3ffb_4684_15b7_49b1, 0x3ffb_5972_8de5_593a, 0x3ffb_6c6e_29f1_c52a,
    0x3ffb_7f76_f2fb_5e47, 0x3ffb_928c_f227_49e4, 0x3ffb_a5b0_30a1_064a, 0x3ffb_b8e0_b79a_6f1f,
    0x3ffb_cc1e_904b_c1d2, 0x3ffb_df69_c3f3_a207, 0x3ffb_f2c2_5bd7_1e09, 0x3ffc_0628_6141_b33d,
    0x3ffc_199b_dd85_529c, 0x3ffc_2d1c_d9fa_652c, 0x3ffc_40ab_5fff_d07a, 0x3ffc_5447_78fa_fb22,
    0x3ffc_67f1_2e57_d14b, 0x3ffc_7ba8_8988_c933, 0x3ffc_8f6d_9406_e7b5, 0x3ffc_a340_5751_c4db,
    0x3ffc_b720_dcef_9069, 0x3ffc_cb0f_2e6d_1675, 0x3ffc_df0b_555d_c3fa, 0x3ffc_f315_5b5b_ab74,
    0x3ffd_072d_4a07_897c, 0x3ffd_1b53_2b08_c968, 0x3ffd_2f87_080d_89f2, 0x3ffd_43c8_eaca_a1d6,
    0x3ffd_5818_dcfb_a487, 0x3ffd_6c76_e862_e6d3, 0x3ffd_80e3_16c9_8398, 0x3ffd_955d_71ff_6075,
    0x3ffd_a9e6_03db_3285, 0x3ffd_be7c_d63a_8315, 0x3ffd_d321_f301_b460, 0x3ffd_e7d5_641c_0658,
    0x3ffd_fc97_337b_9b5f, 0x3ffe_1167_6b19_7d17, 0x3ffe_2646_14f5_a129, 0x3ffe_3b33_3b16_ee12,
    0x3ffe_502e_e78b_3ff6, 0x3ffe_6539_2467_6d76, 0x3ffe_7a51_fbc7_4c83, 0x3ffe_8f79_77cd_b740,
    0x3ffe_a4af_a2a4_90da, 0x3ffe_b9f4_867c_ca6e, 0x3ffe_cf48_2d8e_67f1, 0x3ffe_e4aa_a218_8510,
    0x3ffe_fa1b_ee61_5a27, 0x3fff_0f9c_1cb6_412a, 0x3fff_252b_376b_ba97, 0x3fff_3ac9_48dd_7274,
    0x3fff_5076_5b6e_4540, 0x3fff_6632_7988_44f8, 0x3fff_7bfd_ad9c_be14, 0x3fff_91d8_0224_3c89,
    0x3fff_a7c1_819e_90d8, 0x3fff_bdba_3692_d514, 0x3fff_d3c2_2b8f_71f1, 0x3fff_e9d9_6b2a_23d9,
];

/// Exponential (f64: table-driven, within 1 ulp of the exact value; f32: `libm::expf`).
///
/// The per-step laws need e^x of the state (eq. 40, and tanh below). libm's
/// algorithm (a rational approximation with a division) costs ≈ 55 instructions;
/// this one ≈ 25, which matters at two or three calls per wheel-step.
/// x = (k/256)·ln2 + r with k = round(256x/ln2) and |r| ≤ ln2/512, then
/// e^x = 2^⌊k/256⌋ · 2^((k mod 256)/256) · e^r: the first factor goes into the
/// exponent bits, the second is a table entry (2 KB), e^r − 1 is its Taylor
/// series to r⁴ (truncation < 4e-17; the larger table buys the shorter series).
/// ln2/256 is split in two (libm's `ln2hi`, whose 21 trailing zero bits make
/// k·ln2hi exact, and the rest), so r is accurate.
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
    // 256/ln2, and ln2/256 as hi + lo (libm's ln2hi, ln2lo divided by 256: exact;
    // ln2hi's 21 trailing zero bits keep k·ln2hi exact for |k| < 2²¹, and
    // |k| ≤ 700·256/ln2 < 2.6e5).
    const INV_LN2_256: f64 = 369.329_930_467_574_6;
    let ln2hi_256: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000) / 256.0;
    let ln2lo_256: f64 = f64::from_bits(0x3dea_39ef_3579_3c76) / 256.0;
    // 1.5·2⁵²: adding it rounds to an integer held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let kd = x * INV_LN2_256 + SHIFT;
    let ki = kd.to_bits(); // low bits: 2⁵¹ + k (two's complement of k mod 2¹²…)
    let kd = kd - SHIFT; // k as a float
    let r = (x - kd * ln2hi_256) - kd * ln2lo_256;
    // 2^(k mod 256 / 256) from the table; ⌊k/256⌋ added to its exponent field
    // (wrapping: the bits above the exponent fall off).
    let t = EXP2_256THS[(ki & 255) as usize];
    let scale = f64::from_bits(t.wrapping_add((ki >> 8) << 52));
    // e^r − 1 to r⁴: |r| ≤ ln2/512, so the r⁵/120 left out is < 4e-17 relative.
    let r2 = r * r;
    let p = r + r2 * ((0.5 + r * (1.0 / 6.0)) + r2 * (1.0 / 24.0));
    scale + scale * p
}

/// Hyperbolic tangent, from one `exp` (f64), or `libm::tanhf` (f32).
///
/// The control laws evaluate a tanh every step (eq. 34, 49) and libm's `tanh`
/// costs an `expm1` plus its own reduction; this costs one `exp` at most.
/// Accuracy (f64, checked against `libm::tanh` in the tests): relative error
/// ≤ 5e-15, absolute ≤ 4e-16, odd, |tanh| ≤ 1, NaN → NaN.
/// * |x| < 0.625: `x·(1 + z·P(z)/Q(z))`, z = x², the rational approximation of
///   the Cephes library (S. L. Moshier, `tanh.c`; relative error ≈ 1 ulp, checked
///   here against 80-digit decimal arithmetic). The control laws evaluate
///   their tanh here most of the time (inside the boundary layers, |3s/ε| and
///   |3w/ε| < 0.625), at ≈ 15 instructions instead of the exp's ≈ 35;
/// * 0.625 ≤ |x| < 22: `1 − 2/(e^{2|x|} + 1)` with the sign of x (the rounding of
///   e^{2|x|} ≥ 3.4 costs at most ≈ 1e-15 relative);
/// * |x| ≥ 22: ±1 (1 − tanh < 1e-19).
#[inline]
pub fn tanh(x: Real) -> Real {
    #[cfg(not(feature = "f32"))]
    {
        let a = fabs(x);
        let t = if a < 0.625 {
            // Cephes' P (degree 2) and monic Q (degree 3).
            let z = x * x;
            let p = (-0.964_399_179_425_052_3 * z - 99.287_723_100_191_85) * z
                - 1_614.687_684_417_084_5;
            let q = ((z + 112.811_678_491_632_93) * z + 2_235.488_390_601_004_5) * z
                + 4_844.063_053_251_255;
            return x * (1.0 + z * p / q); // x·(…) keeps the sign of ±0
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
    // Summed from the first difference (a leading `0.0 +` is not folded away).
    let Some((&first, rest)) = xs.split_first() else {
        return true;
    };
    rest.iter().fold(first - first, |acc, &x| acc + (x - x)) == 0.0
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
        // Bit equality (one integer comparison; the same as `==` for the valid,
        // positive dt, and `dt` is moved to an integer register once per step).
        if dt.to_bits() != self.dt.to_bits() {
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
        // Dense where the rational approximation is used (and past its end,
        // 0.625): within 2 ulps of libm's (each is within about 1 ulp).
        let mut worst_rational: f64 = 0.0;
        for i in 1..=200_000 {
            let x = 0.7 * i as f64 / 200_000.0;
            let (got, want) = (tanh(x), libm::tanh(x));
            let rel = (got - want).abs() / want.abs();
            worst_rel = worst_rel.max(rel);
            if x < 0.625 {
                worst_rational = worst_rational.max(rel);
            }
            assert_eq!(tanh(-x), -got, "odd at {x}");
        }
        assert!(
            worst_rational <= 2.0 * f64::EPSILON,
            "|x| < 0.625: {worst_rational:e}"
        );
        // Near 22, where it becomes ±1.
        for i in 0..=20_000 {
            let x = 21.0 + 2.0 * i as f64 / 20_000.0;
            let (got, want) = (tanh(x), libm::tanh(x));
            worst_rel = worst_rel.max((got - want).abs() / want.abs());
        }
        assert!(worst_rel <= 5e-15, "relative error {worst_rel:e}");
        assert!(worst_abs <= 4e-16, "absolute error {worst_abs:e}");
        assert_eq!(tanh(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert!(tanh(f64::NAN).is_nan());
    }

    /// Distance in units in the last place between two finite doubles of one sign.
    #[cfg(not(feature = "f32"))]
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    /// The table is 2^(j/256) to the last bit (against libm's exp2, an independent
    /// implementation: equal or one ulp apart, and then the table is the closer).
    #[test]
    #[cfg(not(feature = "f32"))]
    fn exp_table_is_exp2_of_256ths() {
        for (j, bits) in EXP2_256THS.iter().enumerate() {
            let t = f64::from_bits(*bits);
            let want = libm::exp2(j as f64 / 256.0);
            assert!(ulps(t, want) <= 1, "2^({j}/256): {t:e} vs {want:e}");
            // Cross-check by squaring up: t^(256) ≈ 2^j within the rounding of 8 squarings.
            let mut p = t;
            for _ in 0..8 {
                p *= p;
            }
            assert!((p / 2f64.powi(j as i32) - 1.0).abs() < 256.0 * f64::EPSILON);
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
        // Dense in [−2, 2] (where the laws evaluate it) and at k·ln2/512 (r = ±ln2/512).
        for i in 0..=200_000 {
            xs.push(-2.0 + 4.0 * i as f64 / 200_000.0);
        }
        for k in -2000..=2000 {
            let b = k as f64 * core::f64::consts::LN_2 / 512.0;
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
