//! Tire/terrain force: Pacejka's Magic Formula for the longitudinal friction
//! coefficient (thesis Sec. 2.1, eq. 1–4), the slip ratio (eq. 2), the wheel slip
//! velocity (eq. 9, 14) and the floored, symmetric slip normaliser used by the
//! simulator at low speed (DESIGN.md 3.1).
use crate::error::{check_positive, check_range, ConfigError};
use crate::math::{atan, cos, fabs, sin, tan, PI};
use crate::Real;

/// Magic Formula coefficients, μ(κ) = D sin(C atan(Bκ − E(Bκ − atan Bκ))).
///
/// `κ` is a (dimensionless) longitudinal slip; μ is the friction coefficient
/// (traction force over normal load).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagicFormula {
    /// Stiffness factor B [-], (0, 100].
    pub b: Real,
    /// Shape factor C [-], (0, 2): C < 2 keeps a single peak on κ ∈ [0, ∞).
    pub c: Real,
    /// Peak factor D [-] (peak friction coefficient μ_max), (0, 3].
    pub d: Real,
    /// Curvature factor E [-], [−10, 1].
    pub e: Real,
}

/// Which side of the μ peak an operating point is on (thesis Sec. 2.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    /// Region D: dμ/dκ > 0, traction still available.
    Traction,
    /// Region G: dμ/dκ < 0, past the peak: traction loss.
    Loss,
}

impl MagicFormula {
    /// Validated coefficients.
    ///
    /// # Bad input
    /// Each coefficient outside its range (see the field docs) is an error naming it.
    pub fn new(b: Real, c: Real, d: Real, e: Real) -> Result<Self, ConfigError> {
        check_positive("magic_formula.b", b, 100.0)?;
        check_range("magic_formula.c", c, 1e-3, 1.999)?;
        check_positive("magic_formula.d", d, 3.0)?;
        check_range("magic_formula.e", e, -10.0, 1.0)?;
        Ok(Self { b, c, d, e })
    }

    /// Friction coefficient μ(κ) (eq. 1, Fig. 2). Odd in κ.
    #[inline]
    pub fn mu(&self, slip: Real) -> Real {
        let bx = self.b * slip;
        self.d * sin(self.c * atan(bx - self.e * (bx - atan(bx))))
    }

    /// dμ/dκ, analytic (eq. 3 uses its sign to tell regions D and G apart).
    #[inline]
    pub fn dmu_dslip(&self, slip: Real) -> Real {
        let bx = self.b * slip;
        let phi = bx - self.e * (bx - atan(bx));
        // dφ/dκ = B[(1 − E) + E/(1 + (Bκ)²)]
        let dphi = self.b * ((1.0 - self.e) + self.e / (1.0 + bx * bx));
        self.d * cos(self.c * atan(phi)) * self.c * dphi / (1.0 + phi * phi)
    }

    /// Slip κ_peak > 0 at which μ peaks: C·atan(φ) = π/2, i.e.
    /// (1 − E)Bκ + E·atan(Bκ) = tan(π/(2C)); solved by bisection (φ is monotone in κ
    /// for E ≤ 1). Returns `Real::INFINITY` when there is no peak and μ rises for
    /// ever: C ≤ 1, or E = 1 (φ = atan(Bκ) < π/2) with atan(π/2)·C < π/2.
    pub fn peak_slip(&self) -> Real {
        if self.c <= 1.0 {
            return Real::INFINITY;
        }
        let target = tan(PI / (2.0 * self.c));
        // sup φ = (1 − E)·∞ + E·π/2: finite only for E = 1.
        if self.e >= 1.0 && 0.5 * PI <= target {
            return Real::INFINITY;
        }
        let f = |k: Real| {
            let bx = self.b * k;
            (1.0 - self.e) * bx + self.e * atan(bx) - target
        };
        let (mut lo, mut hi): (Real, Real) = (0.0, 1.0);
        let mut n = 0;
        while f(hi) < 0.0 {
            if n == 100 {
                return Real::INFINITY;
            }
            hi *= 2.0;
            n += 1;
        }
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if f(mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// Peak friction coefficient μ(κ_peak) (equal to D when a peak exists); when μ
    /// has no peak, μ at full slip κ = 1.
    pub fn peak_mu(&self) -> Real {
        let k = self.peak_slip();
        if k.is_finite() {
            self.mu(k)
        } else {
            self.mu(1.0)
        }
    }

    /// Region of an operating point: D below the peak, G beyond it (|κ| > κ_peak).
    pub fn region(&self, slip: Real) -> Region {
        if fabs(slip) > self.peak_slip() {
            Region::Loss
        } else {
            Region::Traction
        }
    }
}

/// Surface presets for the thesis's rig (a 0.05 m rubber wheel at low speed).
///
/// These are *this project's calibration* (the thesis gives no coefficients):
/// chosen so that the simulated experiments show the thesis's time histories
/// (DESIGN.md 3.10). See `docs/model.md` for the derivation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// Carpet: κ_peak ≈ 0.44, μ_max 0.58, a flat tail μ(κ=1)/μ_max ≈ 0.97 (the
    /// thesis's force-vs-α data saturate without a visible decrease, Fig. 45).
    Carpet,
    /// 1 cm of sand on a hard floor: low grip, κ_peak ≈ 0.55, μ_max 0.22.
    Sand,
}

impl Surface {
    /// The preset's Magic Formula coefficients.
    pub const fn magic_formula(self) -> MagicFormula {
        match self {
            Surface::Carpet => MagicFormula {
                b: 6.0,
                c: 1.3,
                d: 0.58,
                e: 0.0,
            },
            Surface::Sand => MagicFormula {
                b: 4.0,
                c: 1.4,
                d: 0.22,
                e: 0.0,
            },
        }
    }
}

/// Slip ratio λ = 1 − v/(ωr) (eq. 2). `None` when |ωr| < `min_rim_speed` [m/s]:
/// λ is undefined there (the thesis's whole point, Sec. 2.1).
#[inline]
pub fn slip_ratio(omega: Real, v: Real, radius: Real, min_rim_speed: Real) -> Option<Real> {
    let rim = omega * radius;
    if fabs(rim) < min_rim_speed || !rim.is_finite() || !v.is_finite() {
        None
    } else {
        Some(1.0 - v / rim)
    }
}

/// Wheel slip velocity α = ω − v/r [rad/s] (eq. 9, 14): a pure error state, no division
/// by a speed.
#[inline]
pub fn slip_velocity(omega: Real, v: Real, radius: Real) -> Real {
    omega - v / radius
}

/// Symmetric, floored slip κ = (rω − v)/max(|v|, |rω|, v_floor) ∈ [−1, 1]
/// (DESIGN.md 3.1): a wheel spinning in place has κ = 1 (full slip), a locked wheel
/// sliding forward κ = −1, and the floor `v_floor` [m/s] keeps it finite at rest.
#[inline]
pub fn normalized_slip(omega: Real, v: Real, radius: Real, v_floor: Real) -> Real {
    let rim = omega * radius;
    let mut den = fabs(v);
    if fabs(rim) > den {
        den = fabs(rim);
    }
    if v_floor > den {
        den = v_floor;
    }
    (rim - v) / den
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_matches_closed_form_when_e_is_zero() {
        let mf = MagicFormula::new(6.0, 1.45, 0.62, 0.0).unwrap();
        let closed = tan(PI / (2.0 * 1.45)) / 6.0;
        let tol: Real = if cfg!(feature = "f32") { 1e-5 } else { 1e-9 };
        assert!((mf.peak_slip() - closed).abs() < tol);
        assert!((mf.peak_mu() - 0.62).abs() < tol);
        assert!(mf.dmu_dslip(closed * 0.9) > 0.0 && mf.dmu_dslip(closed * 1.1) < 0.0);
    }

    #[test]
    fn derivative_matches_central_difference() {
        let mf = MagicFormula::new(4.0, 1.4, 0.35, -0.5).unwrap();
        for i in 0..50 {
            let k = -1.0 + 0.04 * i as Real;
            let (h, tol): (Real, Real) = if cfg!(feature = "f32") {
                (1e-2, 2e-3)
            } else {
                (1e-6, 1e-6)
            };
            let num = (mf.mu(k + h) - mf.mu(k - h)) / (2.0 * h);
            assert!((num - mf.dmu_dslip(k)).abs() < tol, "k={k}");
        }
    }

    #[test]
    fn bad_coefficients_name_the_field() {
        let e = MagicFormula::new(6.0, 2.5, 0.6, 0.0).unwrap_err();
        assert!(matches!(
            e,
            ConfigError::OutOfRange {
                field: "magic_formula.c",
                ..
            }
        ));
        let e = MagicFormula::new(Real::NAN, 1.5, 0.6, 0.0).unwrap_err();
        assert!(matches!(
            e,
            ConfigError::NotFinite {
                field: "magic_formula.b"
            }
        ));
    }

    #[test]
    fn slip_definitions() {
        assert_eq!(slip_ratio(0.0, 0.0, 0.05, 1e-3), None);
        assert!((slip_ratio(5.0, 0.125, 0.05, 1e-3).unwrap() - 0.5).abs() < 1e-12);
        assert!((slip_velocity(5.0, 0.125, 0.05) - 2.5).abs() < 1e-12);
        assert!((normalized_slip(5.0, 0.0, 0.05, 1e-3) - 1.0).abs() < 1e-12);
        assert!((normalized_slip(0.0, 0.1, 0.05, 1e-3) + 1.0).abs() < 1e-12);
        assert_eq!(normalized_slip(0.0, 0.0, 0.05, 1e-3), 0.0);
    }
}
