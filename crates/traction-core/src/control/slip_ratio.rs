//! Baseline: the conventional slip-*ratio* traction controller the thesis argues
//! against (Sec. 2: sliding-mode TCS/ABS designs whose surface is the error
//! between the desired and the actual slip ratio).
//!
//! * Slip ratio (eq. 2): `λ = 1 − v/(ωr)`, computed with only the guard the
//!   automotive and tire codes use: below a rim speed `|ωr| < v_min`
//!   (DLR PlanarMechanics' `max(|rω|, v_min)`, TMeasy's `r|ω| + 0.01`, MFeval's
//!   VXLOW) λ is undefined and taken as 0 (no action; the tracker drives alone).
//!   The default `v_min = 1 mm/s` (0.02 rad/s on a 0.05 m wheel) is deliberately
//!   small: above it λ is used as is, so the baseline *shows* the low-speed
//!   ill-posedness (λ jumps by O(1) for one encoder count at ω ≈ 0.05 rad/s,
//!   thesis Fig. 43–44) instead of hiding it.
//! * Surface: `s_λ = λ − λ*` (λ* = 0.2 near the peak of the μ-slip curve).
//! * Law: `ν = −sgn(ω)·η·|τ|·sat(s_λ/Φ)` for `s_λ > 0`, else 0; applied torque
//!   `φ = τ + ν`, the same combination, relative gain and low-pass on ν
//!   ([`super::traction::Smoother`]) as the slip-velocity controller
//!   ([`super::traction`]), so both run in the same scenarios with the same tracker
//!   and differ only in λ vs α.
//!
//! ## Why this law and not an equivalent-control SMC
//! An equivalent-control design needs λ̇ = (v/(ω²r))ω̇ − v̇/(ωr): it divides by ω²
//! and needs v̇ and a tire-force model, so at low speed it is unbounded (the
//! objection the thesis raises against Tomizuka and Tai's controller, Sec. 2) and
//! its behaviour would be decided by the actuator clip, not by the slip signal.
//! The boundary-layer torque cut keeps the bounded-output guarantee of the α
//! controller, so a comparison measures the slip variable. It acts only above
//! λ* (a TCS cuts torque, it never adds to the demand, Sec. 2: "mitigate traction
//! loss by reducing the wheel torque"); the cut is against the slip direction
//! (`−sgn(ω)`), which for λ > 0 is `−sgn(α)` — the sign of the α controller's ν.
use super::actuator::Actuator;
use super::traction::{Smoother, MAX_SMOOTHING};
use crate::error::{check_positive, check_range, ConfigError};
use crate::flags;
use crate::math::{clamp_sym, fabs};
use crate::tire;
use crate::wheel::Wheel;
use crate::{Dt, Real};

/// Parameters of the slip-ratio baseline (the radius is the wheel's).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct SlipRatioParams {
    /// Rim speed `v_min` [m/s] below which λ̂ = 1 − v̂/(ω̂r) is undefined (no action),
    /// (0, 10]. Default 1e-3 (0.02 rad/s on a 0.05 m wheel).
    pub min_rim_speed: Real,
    /// Target slip ratio λ* [-], [0, 0.999]. Default 0.2.
    pub lambda_target: Real,
    /// Boundary layer Φ of sat((λ − λ*)/Φ) [-], (0, 10]. Default 0.05.
    pub boundary_layer: Real,
    /// Relative gain η [-], [0, 100]: the cut is η·|τ| at full saturation. Default 1
    /// (cancels the tracker).
    pub eta: Real,
    /// Time constant T_ν of the low-pass on ν \[s\], [0, 10] (as the slip-velocity
    /// controller's, [`super::traction::SlipVelocityParams::smoothing`]); 0 = static.
    /// Default 0.1.
    pub smoothing: Real,
}

impl Default for SlipRatioParams {
    fn default() -> Self {
        Self {
            min_rim_speed: 1e-3,
            lambda_target: 0.2,
            boundary_layer: 0.05,
            eta: 1.0,
            smoothing: 0.1,
        }
    }
}

impl SlipRatioParams {
    /// Check every field's range.
    ///
    /// # Bad input
    /// A non-finite or out-of-range field is an error naming it (`slip_ratio.<field>`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive("slip_ratio.min_rim_speed", self.min_rim_speed, 10.0)?;
        check_range("slip_ratio.lambda_target", self.lambda_target, 0.0, 0.999)?;
        check_positive("slip_ratio.boundary_layer", self.boundary_layer, 10.0)?;
        check_range("slip_ratio.eta", self.eta, 0.0, 100.0)?;
        check_range("slip_ratio.smoothing", self.smoothing, 0.0, MAX_SMOOTHING)?;
        Ok(())
    }
}

/// One sample of the slip-ratio controller's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Input {
    /// Wheel speed ω [rad/s]; NaN/inf = missing.
    pub omega: Real,
    /// Vehicle speed estimate v [m/s]; NaN/inf = missing.
    pub v: Real,
    /// Tracker torque τ [N·m], before this controller.
    pub tau: Real,
}

/// Applied command and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Output {
    /// Correction ν [N·m] summed with τ (low-passed with `smoothing`).
    pub nu: Real,
    /// Applied torque φ = τ + ν [N·m], within the actuator limit.
    pub torque: Real,
    /// Voltage for φ \[V\], within `±voltage_limit`.
    pub voltage: Real,
    /// Slip ratio λ [-] used this step (0 when undefined; the held value when
    /// missing).
    pub lambda: Real,
    /// `false` when `|ωr| < v_min` (λ undefined, taken as 0).
    pub lambda_defined: bool,
    /// Sliding variable s_λ = λ − λ* [-].
    pub s: Real,
    /// Diagnostic flags ([`crate::flags`]).
    pub flags: u32,
}

/// Slip-ratio controller state: the held ν and λ, and the low-pass with its
/// missing-slip hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlipRatioController {
    p: SlipRatioParams,
    actuator: Actuator,
    radius: Real,
    smoother: Smoother,
    held_nu: Real,
    last_lambda: Real,
}

impl SlipRatioController {
    /// A controller whose hold is at zero torque.
    ///
    /// # Bad input
    /// See [`SlipRatioParams::validate`]; the wheel must be drivable
    /// ([`Actuator::new`]).
    pub fn new(p: &SlipRatioParams, wheel: &Wheel) -> Result<Self, ConfigError> {
        p.validate()?;
        Ok(Self {
            p: *p,
            actuator: Actuator::new(wheel)?,
            radius: wheel.radius(),
            smoother: Smoother::new(p.smoothing)?,
            held_nu: 0.0,
            last_lambda: 0.0,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SlipRatioParams {
        &self.p
    }

    /// Combine the tracker torque with the slip-ratio correction for one sample.
    ///
    /// # Bad input
    /// * non-finite `omega` or `v`: [`flags::MISSING_SLIP`]; the last valid ν is kept
    ///   and `|φ|` is at most the last valid `|φ|` (0 before the first), as in
    ///   [`super::traction`].
    /// * `|ωr| < v_min` (including ω = 0): not an error; λ = 0, no correction.
    /// * non-finite `tau`: [`flags::MISSING_INPUT`]; zero torque.
    /// * φ beyond the actuator: clipped, [`flags::SATURATED`]. Torque and voltage are
    ///   always finite and within the limits.
    pub fn step(&mut self, input: Input, dt: Dt) -> Output {
        let p = self.p;
        if !input.tau.is_finite() {
            return Output {
                flags: flags::MISSING_INPUT,
                ..Output::default()
            };
        }
        let mut fl = 0;
        let tau = clamp_sym(input.tau, self.actuator.torque_limit());
        let measured = input.omega.is_finite() && input.v.is_finite();
        let (lambda, defined) = if measured {
            match tire::slip_ratio(input.omega, input.v, self.radius, p.min_rim_speed) {
                // eq. 2; |ωr| ≥ v_min > 0 keeps it finite unless v is astronomically large.
                Some(l) => (clamp_sym(l, Real::MAX), true),
                None => (0.0, false),
            }
        } else {
            (self.last_lambda, false)
        };
        let s = lambda - p.lambda_target;
        let nu = if !measured {
            fl |= flags::MISSING_SLIP;
            self.held_nu
        } else if s > 0.0 && defined {
            let cut = p.eta * fabs(tau) * clamp_sym(s / p.boundary_layer, 1.0);
            if input.omega > 0.0 {
                -cut
            } else {
                cut
            }
        } else {
            0.0
        };
        let out = self.smoother.apply(tau, nu, measured, dt, &self.actuator);
        if out.saturated {
            fl |= flags::SATURATED;
        }
        if measured {
            self.held_nu = nu;
            self.last_lambda = lambda;
        }
        Output {
            nu: out.nu,
            torque: out.torque,
            voltage: out.voltage,
            lambda,
            lambda_defined: defined,
            s,
            flags: fl,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::traction;
    use crate::math::PI;
    use proptest::prelude::*;

    use crate::wheel::WheelParams;

    fn rig() -> Wheel {
        Wheel::new(&WheelParams::default()).unwrap()
    }

    /// The static law (no low-pass) on the rig's wheel (r = 0.05 m, 1.404 N·m).
    fn controller(p: SlipRatioParams) -> SlipRatioController {
        SlipRatioController::new(
            &SlipRatioParams {
                smoothing: 0.0,
                ..p
            },
            &rig(),
        )
        .unwrap()
    }

    fn dt(x: Real) -> Dt {
        Dt::new(x).unwrap()
    }

    /// v [m/s] that gives slip ratio `lambda` at wheel speed `omega` (r = 0.05 m).
    fn v_for(lambda: Real, omega: Real) -> Real {
        (1.0 - lambda) * omega * 0.05
    }

    #[test]
    fn reduces_torque_above_target() {
        let mut c = controller(SlipRatioParams::default());
        // Half way into the boundary layer: half the tracker torque is cut.
        let out = c.step(
            Input {
                omega: 5.0,
                v: v_for(0.225, 5.0),
                tau: 1.0,
            },
            dt(0.01),
        );
        assert!(out.lambda_defined && fabs(out.lambda - 0.225) < 1e-5);
        assert!(fabs(out.nu + 0.5) < 1e-3, "ν = {}", out.nu);
        assert!(out.torque < 1.0);
        // Beyond λ* + Φ the cut is complete (η = 1).
        let out = c.step(
            Input {
                omega: 5.0,
                v: v_for(0.6, 5.0),
                tau: 1.0,
            },
            dt(0.01),
        );
        assert!(fabs(out.torque) < 1e-5, "φ = {}", out.torque);
        // Reverse driving: the cut is against the (negative) slip direction.
        let out = c.step(
            Input {
                omega: -5.0,
                v: v_for(0.6, -5.0),
                tau: -1.0,
            },
            dt(0.01),
        );
        assert!(out.nu > 0.99 && fabs(out.torque) < 1e-5);
    }

    #[test]
    fn no_action_at_or_below_target() {
        let mut c = controller(SlipRatioParams::default());
        for lambda in [-0.5, 0.0, 0.1, 0.2] {
            let out = c.step(
                Input {
                    omega: 5.0,
                    v: v_for(lambda, 5.0),
                    tau: 0.8,
                },
                dt(0.01),
            );
            assert_eq!(out.nu, 0.0, "λ = {lambda}");
            assert!(fabs(out.torque - 0.8) < 1e-6);
        }
    }

    #[test]
    fn finite_at_standstill() {
        let mut c = controller(SlipRatioParams::default());
        for (omega, v) in [
            (0.0, 0.0),
            (0.0, 0.1),
            (1e-9, 0.1),
            (-0.0, -0.1),
            (0.019, 0.0),
        ] {
            let out = c.step(Input { omega, v, tau: 0.5 }, dt(0.01));
            assert!(!out.lambda_defined, "ω = {omega}");
            assert_eq!(out.lambda, 0.0);
            assert!(out.nu == 0.0 && fabs(out.torque - 0.5) < 1e-6);
            assert!(out.voltage.is_finite() && out.s.is_finite());
            assert_eq!(out.flags, 0);
        }
    }

    #[test]
    fn slip_ratio_is_ill_posed_at_low_speed_while_alpha_is_not() {
        // One encoder count of speed at 100 Hz: 2π/(4096·0.01) ≈ 0.153 rad/s.
        let count = 2.0 * PI / (4096.0 * 0.01);
        let (omega, r) = (0.05, 0.05);
        let v = v_for(0.2, omega); // v/r = 0.04 rad/s: sitting exactly at λ*
        let lam = |w: Real| tire::slip_ratio(w, v, r, 1e-3).unwrap();
        let alpha = |w: Real| tire::slip_velocity(w, v, r);
        let (l0, l1) = (lam(omega), lam(omega + count));
        let (a0, a1) = (alpha(omega), alpha(omega + count));
        assert!(fabs(l0 - 0.2) < 1e-5);
        assert!(l1 - l0 > 0.5, "λ: {l0} → {l1}");
        assert!(
            fabs((a1 - a0) - count) < 1e-5,
            "α moves by exactly the count"
        );
        // A count the other way makes λ leave its physical range altogether.
        assert!(lam(omega - count) > 1.0);

        // The controllers: the λ baseline jumps from no action to a full cut,
        // the α controller (Table 2's calibration) moves by a few per cent of τ.
        let tau = 1.0;
        let mut sr = controller(SlipRatioParams::default());
        let before = sr.step(Input { omega, v, tau }, dt(0.01));
        let after = sr.step(
            Input {
                omega: omega + count,
                v,
                tau,
            },
            dt(0.01),
        );
        assert!(fabs(before.nu) < 1e-4 * tau, "at λ*: ν = {}", before.nu);
        assert!(fabs(after.nu + tau) < 1e-5, "λ cut: {}", after.nu);
        let mut tc = traction::TractionController::new(
            &traction::SlipVelocityParams {
                smoothing: 0.0,
                ..traction::SlipVelocityParams::table2()
            },
            &rig(),
        )
        .unwrap();
        let inp = |alpha: Real| traction::Input {
            alpha,
            tau,
            ..traction::Input::default()
        };
        let b = tc.step(inp(a0), dt(0.01));
        let a = tc.step(inp(a1), dt(0.01));
        assert!(fabs(a.nu - b.nu) < 0.05 * tau, "α: ν {} → {}", b.nu, a.nu);
    }

    #[test]
    fn missing_measurement_never_increases_torque() {
        let mut c = controller(SlipRatioParams::default());
        let out = c.step(
            Input {
                omega: Real::NAN,
                v: 0.0,
                tau: 1.0,
            },
            dt(0.01),
        );
        assert_eq!(out.torque, 0.0);
        let last = c.step(
            Input {
                omega: 5.0,
                v: v_for(0.22, 5.0),
                tau: 1.0,
            },
            dt(0.01),
        );
        for (omega, v, tau) in [
            (Real::NAN, 0.1, 1.8),
            (5.0, Real::INFINITY, -1.8),
            (Real::NEG_INFINITY, Real::NAN, 1.0),
        ] {
            let out = c.step(Input { omega, v, tau }, dt(0.01));
            assert_ne!(out.flags & flags::MISSING_SLIP, 0);
            assert!(fabs(out.torque) <= fabs(last.torque));
            assert_eq!(out.nu, last.nu);
            assert_eq!(out.lambda, last.lambda);
        }
        let out = c.step(
            Input {
                omega: 1.0,
                v: 0.0,
                tau: Real::NAN,
            },
            dt(0.01),
        );
        assert_eq!(out.torque, 0.0);
        assert_ne!(out.flags & flags::MISSING_INPUT, 0);
    }

    #[test]
    fn config_errors_name_the_field() {
        let err = |p: SlipRatioParams| SlipRatioController::new(&p, &rig()).unwrap_err();
        assert!(matches!(
            err(SlipRatioParams {
                lambda_target: 1.0,
                ..SlipRatioParams::default()
            }),
            ConfigError::OutOfRange {
                field: "slip_ratio.lambda_target",
                ..
            }
        ));
        assert!(matches!(
            err(SlipRatioParams {
                min_rim_speed: 0.0,
                ..SlipRatioParams::default()
            }),
            ConfigError::OutOfRange {
                field: "slip_ratio.min_rim_speed",
                ..
            }
        ));
        assert_eq!(
            err(SlipRatioParams {
                smoothing: Real::NAN,
                ..SlipRatioParams::default()
            }),
            ConfigError::NotFinite {
                field: "slip_ratio.smoothing"
            }
        );
    }

    fn finite() -> impl Strategy<Value = Real> {
        prop_oneof![
            (-1e2f64..1e2).prop_map(|x| x as Real),
            (-0.1f64..0.1).prop_map(|x| x as Real),
            (-1e30f64..1e30).prop_map(|x| x as Real),
            Just(Real::MAX),
            Just(-Real::MAX),
            Just(0.0),
        ]
    }

    proptest! {
        /// Any finite input: finite command within the actuator limit.
        #[test]
        fn output_finite_within_limit(omega in finite(), v in finite(), tau in finite(),
                                      eta in 0.0f64..100.0) {
            let p = SlipRatioParams { eta: eta as Real, ..SlipRatioParams::default() };
            let mut c = controller(p);
            let out = c.step(Input { omega, v, tau }, dt(0.01));
            prop_assert!(out.torque.is_finite() && out.voltage.is_finite());
            prop_assert!(fabs(out.voltage) <= 12.0);
            prop_assert!(fabs(out.torque) <= 0.117 * 12.0 * (1.0 + 1e-6));
            prop_assert!(out.lambda.is_finite() && out.s.is_finite() && out.nu.is_finite());
        }
    }
}
