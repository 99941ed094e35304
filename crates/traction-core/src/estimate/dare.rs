//! Steady-state Kalman gains from the discrete algebraic Riccati equation (DARE),
//! heap-free: closed form for the scalar filter, the structure-preserving
//! doubling algorithm (SDA) for the 2-state filter.
//!
//! The filter DARE solved here is the one for the *prior* covariance P:
//! P = F P Fᵀ − F P Hᵀ (H P Hᵀ + R)⁻¹ H P Fᵀ + Q, which is
//! `scipy.linalg.solve_discrete_are(Fᵀ, Hᵀ, Q, R)`.
use crate::math::{fabs, sqrt};
use crate::Real;

/// Scalar prior covariance P of x_{k+1} = φ x_k + w, y = x + v, var w = q, var v = r:
/// the positive root of P² + P(r(1 − φ²) − q) − q r = 0. Returns `None` for
/// non-finite or negative inputs, or r = q = 0.
pub fn dare_scalar(phi: Real, q: Real, r: Real) -> Option<Real> {
    if !(phi.is_finite() && q.is_finite() && r.is_finite()) || q < 0.0 || r < 0.0 {
        return None;
    }
    if r == 0.0 {
        return Some(q);
    }
    let bq = r * (1.0 - phi * phi) - q;
    let disc = bq * bq + 4.0 * q * r;
    // Stable form of the positive root (avoids cancellation when bq > 0).
    let p = if bq > 0.0 {
        2.0 * q * r / (bq + sqrt(disc))
    } else {
        0.5 * (-bq + sqrt(disc))
    };
    if p.is_finite() && p >= 0.0 {
        Some(p)
    } else {
        None
    }
}

/// 2×2 matrix, row-major.
pub type Mat2 = [[Real; 2]; 2];

#[inline]
fn mul(a: &Mat2, b: &Mat2) -> Mat2 {
    [
        [
            a[0][0] * b[0][0] + a[0][1] * b[1][0],
            a[0][0] * b[0][1] + a[0][1] * b[1][1],
        ],
        [
            a[1][0] * b[0][0] + a[1][1] * b[1][0],
            a[1][0] * b[0][1] + a[1][1] * b[1][1],
        ],
    ]
}

#[inline]
fn t(a: &Mat2) -> Mat2 {
    [[a[0][0], a[1][0]], [a[0][1], a[1][1]]]
}

#[inline]
fn add(a: &Mat2, b: &Mat2) -> Mat2 {
    [
        [a[0][0] + b[0][0], a[0][1] + b[0][1]],
        [a[1][0] + b[1][0], a[1][1] + b[1][1]],
    ]
}

#[inline]
fn inv(a: &Mat2) -> Option<Mat2> {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    if !det.is_finite() || fabs(det) < 1e-300 as Real {
        return None;
    }
    let id = 1.0 / det;
    Some([[a[1][1] * id, -a[0][1] * id], [-a[1][0] * id, a[0][0] * id]])
}

const I2: Mat2 = [[1.0, 0.0], [0.0, 1.0]];

/// Prior covariance P of the 2-state filter with transition `f`, scalar
/// measurement row `h` (y = h·x + v), process covariance `q` (symmetric PSD) and
/// measurement variance `r` > 0, by the structure-preserving doubling algorithm
/// (Chu, Fan, Lin & Wang 2004): quadratic convergence, typically < 30 iterations.
/// Returns `None` if it does not converge (e.g. an unobservable unstable mode).
pub fn dare_2x2(f: &Mat2, h: &[Real; 2], q: &Mat2, r: Real) -> Option<Mat2> {
    if r <= 0.0 || !r.is_finite() {
        return None;
    }
    // Control-form DARE on (A, B) = (Fᵀ, Hᵀ): X = AᵀXA − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q.
    let mut a = t(f);
    // G = B R⁻¹ Bᵀ = hᵀ h / r
    let mut g: Mat2 = [
        [h[0] * h[0] / r, h[0] * h[1] / r],
        [h[1] * h[0] / r, h[1] * h[1] / r],
    ];
    let mut x = *q;
    for _ in 0..200 {
        let w = inv(&add(&I2, &mul(&g, &x)))?; // (I + G X)⁻¹
        let aw = mul(&a, &w);
        let a_next = mul(&aw, &a);
        let g_next = add(&g, &mul(&mul(&aw, &g), &t(&a)));
        let x_next = add(&x, &mul(&mul(&t(&a), &x), &mul(&w, &a)));
        let mut delta: Real = 0.0;
        let mut scale: Real = 0.0;
        for i in 0..2 {
            for j in 0..2 {
                delta += fabs(x_next[i][j] - x[i][j]);
                scale += fabs(x_next[i][j]);
            }
        }
        a = a_next;
        g = g_next;
        x = x_next;
        if !(delta.is_finite() && scale.is_finite()) {
            return None;
        }
        let tol: Real = if cfg!(feature = "f32") { 1e-6 } else { 1e-13 };
        if delta <= tol * (1.0 + scale) {
            // Symmetrise against round-off.
            let off = 0.5 * (x[0][1] + x[1][0]);
            x[0][1] = off;
            x[1][0] = off;
            return Some(x);
        }
    }
    None
}

/// Steady-state Kalman gain K = P Hᵀ (H P Hᵀ + R)⁻¹ for a scalar measurement.
pub fn gain_2x2(p: &Mat2, h: &[Real; 2], r: Real) -> [Real; 2] {
    let ph = [
        p[0][0] * h[0] + p[0][1] * h[1],
        p[1][0] * h[0] + p[1][1] * h[1],
    ];
    let s = h[0] * ph[0] + h[1] * ph[1] + r;
    [ph[0] / s, ph[1] / s]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_satisfies_riccati() {
        for &(phi, q, r) in &[(0.67, 1e-3, 4e-3), (1.0, 1e-4, 1e-2), (0.99, 2.0, 1e-6)] {
            let p = dare_scalar(phi, q, r).unwrap();
            let resid = phi * phi * p * r / (p + r) + q - p;
            let tol: Real = if cfg!(feature = "f32") { 1e-5 } else { 1e-9 };
            assert!(resid.abs() < tol * (1.0 + p), "{phi} {q} {r}: {resid}");
        }
    }

    #[test]
    fn sda_satisfies_riccati_and_matches_scalar_limit() {
        let f = [[0.67, 0.0082], [0.0, 1.0]];
        let h = [1.0, 0.0];
        let q = [[1e-3, 0.0], [0.0, 50.0]];
        let r = 4e-3;
        let p = dare_2x2(&f, &h, &q, r).unwrap();
        // Residual of the Riccati equation.
        let fp = mul(&f, &p);
        let fpf = mul(&fp, &t(&f));
        let s = p[0][0] + r;
        let fph = [fp[0][0], fp[1][0]];
        for i in 0..2 {
            for j in 0..2 {
                let v = fpf[i][j] - fph[i] * fph[j] / s + q[i][j] - p[i][j];
                let tol: Real = if cfg!(feature = "f32") { 1e-4 } else { 1e-8 };
                assert!(v.abs() < tol * (1.0 + p[i][j].abs()), "{i}{j}: {v}");
            }
        }
        // Decoupled case equals the scalar closed form.
        let p2 = dare_2x2(
            &[[0.8, 0.0], [0.0, 0.5]],
            &h,
            &[[0.1, 0.0], [0.0, 0.2]],
            0.3,
        )
        .unwrap();
        let tol: Real = if cfg!(feature = "f32") { 1e-5 } else { 1e-10 };
        assert!((p2[0][0] - dare_scalar(0.8, 0.1, 0.3).unwrap()).abs() < tol);
        assert!((p2[1][1] - 0.2 / (1.0 - 0.25)).abs() < tol);
    }
}
