//! Continuous Lyapunov-redesign traction controller on the wheel slip velocity
//! (thesis Sec. 4.3, eq. 37–51).
//!
//! The applied torque is `φ = τ + ν` (eq. 42): `τ` from the tracker
//! ([`super::smc`]), `ν` from this block,
//!
//! `ν = −η_abs·tanh(3w/ε)` (eq. 49), `w = (α/Ĵ_s)(1 − g(α))`,
//! `g(α) = exp(−a|α|)` (eq. 40, 47).
//!
//! `w` vanishes with α (to second order: `1 − g ≈ a|α|`), so the tracker drives
//! the wheel alone while it grips; once α grows, `ν` cancels the tracker's
//! command.
//!
//! ## How the garbled parts are read
//! * **a = −0.2 (Table 2).** `g` must stay in (0, 1] (eq. 39), which needs
//!   `exp(−a|α|)` with a *positive* decay rate. The table's sign is read as the
//!   sign of the exponent: configure `decay_rate = 0.2`; negative values are
//!   refused.
//! * **η (eq. 47, 49, Table 2).** The thesis sizes η against the tracker's command
//!   ("η = τ cancels it exactly as tanh → 1"; η ≥ ρ/(1 − k0) with |τ| ≤ ρ, k0 = 0).
//!   Here η is *relative*: `η_abs = η·|τ|`, τ the tracker's current command
//!   (clipped to the actuator). Table 2's η = 1 cancels, η = 1.2 over-cancels by
//!   20 % (reverses the torque) at large slip.
//! * **Eq. 43, 45 (`+B/J`).** Substituting eq. 42 into the model (41),
//!   `α̇ = −(B̂/Ĵ)α + (1/Ĵ)(1 − g(α))τ`, keeps the *minus* sign: the printed `+`
//!   is a transcription slip (eq. 48 and 50 use `−` again). All analysis here uses
//!   `α̇ = −(B/J)α + (1/J)(1 − g(α))φ`.
//! * **Ĵ_s.** `w`'s inertia is the controller's slip scale, a tuning parameter
//!   (DESIGN.md 3.8), kept apart from the plant's inertia.
//!
//! ## The neighbourhood (eq. 50–51)
//! With `z = α(1 − g(α))` (so `w = z/Ĵ_s`) and the worst tracker sign,
//!
//! `V̇ = αα̇ ≤ (1/J)[−Bα² + |τ|·|z|·(1 − η·tanh(3|w|/ε))]`.
//!
//! For η ≥ 1 the bracket's second term is at most `|τ|·Ĵ_s·c(η)·ε`, where
//! `c(η) = max_x x(1 − η tanh(3x))` ([`residual_constant`]; c(1) ≈ 0.0927, less
//! than the ε/4 of the saturation version the thesis's eq. 50 comes from). So
//! `V̇ < 0` outside
//!
//! `(B/J)α² ≤ (Ĵ_s/J)·|τ|·c(η)·ε`, i.e. `α_b = sqrt(Ĵ_s·|τ|·c(η)·ε / B)`
//!
//! ([`Config::neighbourhood_bound`]). The model inertia `J` cancels; `B` is the
//! α-model's damping (use the smallest plausible value for a guaranteed bound);
//! `|τ|` the largest tracker torque over the interval (at most the actuator
//! limit). For η < 1 the uncancelled part `(1 − η)|τ||α|` adds a linear term and
//! `α_b` solves `Bα² = (1 − η)|τ||α| + η|τ|Ĵ_s c(1) ε` (at η = 0: the open-loop
//! `α = |τ|/B`). Clipping φ at the actuator only lowers `|φ|`, so the bound holds
//! for the applied torque too.
//!
//! The thesis's eq. 51, `(B̂/Ĵ)α² ≤ ε/4`, is this result with c replaced by the
//! saturation constant 1/4, `|τ|` by 1 (η's units dropped) and `Ĵ_s = Ĵ`:
//! [`thesis_neighbourhood_bound`]. Both assume the model's `g` is the controller's.
use crate::control::smc::{check_actuator, Actuator};
use crate::error::{check_positive, check_range, ConfigError};
use crate::flags;
use crate::math::{clamp_sym, exp, fabs, sqrt, tanh};
use crate::Real;

/// Parameters of the traction controller (plain data; validate with [`Config::new`]).
///
/// Defaults: Table 2, experiment 5 (ε = 5, η = 1, a = 0.2), the one the thesis
/// shows in time (Fig. 28–29).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Slip-scaling inertia `Ĵ_s` [kg·m²] of `w = (α/Ĵ_s)(1 − g)`, a tuning scale
    /// (not necessarily the wheel's inertia), range (0, 1000]. Default 0.1.
    pub slip_inertia: Real,
    /// Decay rate `a` [s/rad] of `g(α) = exp(−a|α|)` (eq. 40); Table 2 prints −0.2,
    /// entered here as the positive rate 0.2. Range (0, 1000]. Default 0.2.
    pub decay_rate: Real,
    /// Boundary layer ε [rad/(s·kg·m²)] (units of `w`) of `tanh(3w/ε)` (eq. 49),
    /// range (0, 1e6]. Default 5.
    pub epsilon: Real,
    /// Relative robust gain η [-]: `η_abs = η·|τ|`. Range [0, 100]; ≥ 1 cancels the
    /// tracker at large slip. Default 1.
    pub eta: Real,
    /// `false`: the controller is off, ν = 0 (Table 2, experiment 7). Default `true`.
    pub enabled: bool,
    /// Torque → voltage map and limit applied to φ.
    pub actuator: Actuator,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            slip_inertia: 0.1,
            decay_rate: 0.2,
            epsilon: 5.0,
            eta: 1.0,
            enabled: true,
            actuator: Actuator::default(),
        }
    }
}

/// Validated traction-controller configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    p: Params,
}

impl Config {
    /// Validate every field (dotted paths `traction.<field>`).
    ///
    /// # Bad input
    /// A non-finite or out-of-range field is an error naming it and its range
    /// (in particular a negative `traction.decay_rate`, see the module docs).
    pub fn new(p: Params) -> Result<Config, ConfigError> {
        check_positive("traction.slip_inertia", p.slip_inertia, 1e3)?;
        check_positive("traction.decay_rate", p.decay_rate, 1e3)?;
        check_positive("traction.epsilon", p.epsilon, 1e6)?;
        check_range("traction.eta", p.eta, 0.0, 100.0)?;
        check_actuator(
            p.actuator,
            "traction.actuator.torque_per_volt",
            "traction.actuator.voltage_limit",
        )?;
        Ok(Config { p })
    }

    /// The validated parameters.
    pub fn params(&self) -> &Params {
        &self.p
    }

    /// Radius [rad/s] of the slip neighbourhood outside which `V = α²/2` decreases
    /// (module docs): `sqrt(Ĵ_s·|τ|·c(η)·ε / B)` for η ≥ 1, the positive root of
    /// `Bα² = (1 − η)|τ||α| + η|τ|Ĵ_s c(1) ε` for η < 1.
    ///
    /// `tracker_torque` [N·m]: bound on |τ| (e.g. the actuator's torque limit);
    /// `damping` [N·m·s/rad]: the α-model's damping B. Returns `inf` for
    /// `damping <= 0` or non-finite arguments; 0 when τ = 0.
    pub fn neighbourhood_bound(&self, tracker_torque: Real, damping: Real) -> Real {
        let tau = fabs(tracker_torque);
        if !(damping > 0.0 && tau.is_finite() && damping.is_finite()) {
            return Real::INFINITY;
        }
        let p = &self.p;
        let scale = p.slip_inertia * tau * p.epsilon;
        if p.eta >= 1.0 {
            sqrt(scale * residual_constant(p.eta) / damping)
        } else {
            let lin = (1.0 - p.eta) * tau;
            let c = residual_constant(1.0);
            (lin + sqrt(lin * lin + 4.0 * damping * p.eta * scale * c)) / (2.0 * damping)
        }
    }
}

/// Traction mapping `g(α) = exp(−a|α|)` ∈ (0, 1] (eq. 40): the share of wheel torque
/// that still becomes traction force.
#[inline]
pub fn traction_mapping(decay_rate: Real, alpha: Real) -> Real {
    exp(-decay_rate * fabs(alpha))
}

/// `c(η) = max_{x ≥ 0} x·(1 − η·tanh(3x))`, so that
/// `max_x x(1 − η tanh(3x/ε)) = c(η)·ε` (eq. 50 with the tanh of eq. 49).
/// c(1) ≈ 0.0927 (attained at 3x ≈ 0.639); c decreases with η. For η < 1 the
/// maximum is unbounded; η is then evaluated at 1 (the bound carries the
/// uncancelled `(1 − η)` part separately).
pub fn residual_constant(eta: Real) -> Real {
    let eta = if eta.is_finite() && eta > 1.0 {
        eta
    } else {
        1.0
    };
    // f(u) = u(1 − η tanh u) is unimodal on u ≥ 0 for η ≥ 1 (f' = 1 − η(tanh u +
    // u sech²u) crosses zero once, before u ≈ 1.2): golden-section search.
    let f = |u: Real| u * (1.0 - eta * tanh(u));
    let gr: Real = 0.618_034;
    let (mut lo, mut hi): (Real, Real) = (0.0, 2.0);
    for _ in 0..80 {
        let m1 = hi - gr * (hi - lo);
        let m2 = lo + gr * (hi - lo);
        if f(m1) < f(m2) {
            lo = m1;
        } else {
            hi = m2;
        }
    }
    f(0.5 * (lo + hi)) / 3.0
}

/// The thesis's neighbourhood (eq. 51), `(B̂/Ĵ)α² ≤ ε/4`: `α = sqrt(ε·Ĵ/(4B̂))`
/// [rad/s], with `Ĵ` [kg·m²] the inertia in `w` (the slip scale Ĵ_s) and `B̂`
/// [N·m·s/rad] the α-model's damping. As printed it drops η's units (|τ| = 1 N·m)
/// and uses the saturation constant 1/4; see [`Config::neighbourhood_bound`] for
/// the bound of the tanh law. `inf` for `damping <= 0`.
pub fn thesis_neighbourhood_bound(epsilon: Real, inertia: Real, damping: Real) -> Real {
    if damping > 0.0 {
        sqrt(epsilon * inertia / (4.0 * damping))
    } else {
        Real::INFINITY
    }
}

/// One sample of the traction controller's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Input {
    /// Wheel slip velocity α = ω − v/r [rad/s] (eq. 38); NaN/inf = missing.
    pub alpha: Real,
    /// Tracker torque τ [N·m] (eq. 34), before this controller.
    pub tau: Real,
}

/// Applied command and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Output {
    /// Traction correction ν [N·m] (eq. 49).
    pub nu: Real,
    /// Applied torque φ = τ + ν [N·m] (eq. 42), within the actuator limit.
    pub torque: Real,
    /// Voltage for φ \[V\], within `±voltage_limit`.
    pub voltage: Real,
    /// Control variable w [rad/(s·kg·m²)] (eq. 47).
    pub w: Real,
    /// Absolute robust gain η_abs = η·|τ| [N·m].
    pub eta_abs: Real,
    /// Diagnostic flags ([`crate::flags`]).
    pub flags: u32,
}

/// Traction controller state: the last valid output, for the missing-slip hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TractionController {
    cfg: Config,
    hold: Hold,
}

/// Last valid (ν, φ, w), repeated while the slip is missing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Hold {
    pub(crate) nu: Real,
    pub(crate) torque: Real,
    pub(crate) w: Real,
}

impl Hold {
    /// Missing slip: keep the last ν and never exceed the last |φ|, so losing the
    /// estimate can only lower the torque. Before any valid step |φ| is held at 0.
    pub(crate) fn held_torque(&self, tau: Real) -> Real {
        clamp_sym(tau + self.nu, fabs(self.torque))
    }
}

impl TractionController {
    /// A controller whose hold is at zero torque.
    pub fn new(cfg: Config) -> Self {
        TractionController {
            cfg,
            hold: Hold::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Back to the state of [`TractionController::new`].
    pub fn reset(&mut self) {
        self.hold = Hold::default();
    }

    /// Combine the tracker torque with the traction correction for one sample.
    /// The law is static; `dt` \[s\] only gates the state update.
    ///
    /// # Bad input
    /// * non-finite `alpha` (enabled): [`flags::MISSING_SLIP`]; ν is the last
    ///   valid ν and `|φ|` is at most the last valid `|φ|` (0 before the first).
    /// * non-finite `tau`: [`flags::MISSING_INPUT`]; zero torque.
    /// * `dt <= 0` or non-finite: [`flags::BAD_DT`]; the output is computed but the
    ///   hold is not updated.
    /// * φ beyond the actuator: clipped, [`flags::SATURATED`]. The torque and
    ///   voltage are always finite and within the limits.
    pub fn step(&mut self, input: Input, dt: Real) -> Output {
        let p = self.cfg.p;
        let mut fl = 0;
        let dt_good = flags::dt_ok(dt);
        if !dt_good {
            fl |= flags::BAD_DT;
        }
        if !input.tau.is_finite() {
            return Output {
                flags: fl | flags::MISSING_INPUT,
                ..Output::default()
            };
        }
        // η is relative to what the actuator can actually deliver.
        let tau = clamp_sym(input.tau, p.actuator.torque_limit());
        let eta_abs = p.eta * fabs(tau);
        let (nu, phi, w, valid) = if !p.enabled {
            (0.0, tau, 0.0, true) // Table 2, experiment 7
        } else if input.alpha.is_finite() {
            // Eq. 47 is evaluated as α(1 − g)/Ĵ_s: α/Ĵ_s first overflows to ±inf for
            // a tiny Ĵ_s, and inf·(1 − g) is NaN when g rounds to 1 (found by fuzzing).
            let g = traction_mapping(p.decay_rate, input.alpha); // eq. 40
            let w = input.alpha * (1.0 - g) / p.slip_inertia; // eq. 47
            let nu = -eta_abs * tanh(3.0 * w / p.epsilon); // eq. 49
            (nu, tau + nu, clamp_sym(w, Real::MAX), true) // eq. 42
        } else {
            fl |= flags::MISSING_SLIP;
            (self.hold.nu, self.hold.held_torque(tau), self.hold.w, false)
        };
        let cmd = p.actuator.command(phi);
        if cmd.saturated {
            fl |= flags::SATURATED;
        }
        if valid && dt_good {
            self.hold = Hold {
                nu,
                torque: cmd.torque,
                w,
            };
        }
        Output {
            nu,
            torque: cmd.torque,
            voltage: cmd.voltage,
            w,
            eta_abs,
            flags: fl,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn controller(p: Params) -> TractionController {
        TractionController::new(Config::new(p).unwrap())
    }

    #[test]
    fn residual_constant_matches_tanh_peak() {
        // max_u u(1 − tanh u) ≈ 0.2785 at u ≈ 0.639 → c(1) = 0.0928.
        let c1 = residual_constant(1.0);
        assert!(fabs(c1 - 0.092_84) < 2e-4, "c(1) = {c1}");
        assert!(c1 < 0.25, "tighter than the saturation constant ε/4");
        // Brute-force check of the maximum.
        let mut best: Real = 0.0;
        for i in 0..20_000 {
            let x = i as Real * 1e-4;
            best = best.max(x * (1.0 - tanh(3.0 * x)));
        }
        assert!(fabs(best - c1) < 1e-5);
        assert!(residual_constant(1.2) < c1 && residual_constant(2.0) < residual_constant(1.2));
        assert_eq!(residual_constant(0.5), c1);
    }

    #[test]
    fn bounds_formulas() {
        // Eq. 51 as printed: sqrt(ε Ĵ / (4 B̂)).
        let a = thesis_neighbourhood_bound(5.0, 0.1, 0.12);
        assert!(fabs(a - sqrt(5.0 * 0.1 / 0.48)) < 1e-6);
        assert_eq!(thesis_neighbourhood_bound(5.0, 0.1, 0.0), Real::INFINITY);
        let cfg = Config::new(Params::default()).unwrap();
        // η = 1: sqrt(Ĵ_s |τ| c ε / B); with |τ| = 1 N·m, Ĵ_s = Ĵ and c → 1/4 it is eq. 51.
        let b = cfg.neighbourhood_bound(1.0, 0.12);
        assert!(fabs(b - sqrt(0.1 * 5.0 * residual_constant(1.0) / 0.12)) < 1e-6);
        assert!(fabs(b / a - sqrt(4.0 * residual_constant(1.0))) < 1e-5);
        // Grows with ε and |τ| (Table 2's trend: α_ss grows with ε), shrinks with η.
        let wide = Config::new(Params {
            epsilon: 10.0,
            ..Params::default()
        })
        .unwrap();
        assert!(wide.neighbourhood_bound(1.0, 0.12) > b);
        assert!(cfg.neighbourhood_bound(2.0, 0.12) > b);
        let strong = Config::new(Params {
            eta: 1.2,
            ..Params::default()
        })
        .unwrap();
        assert!(strong.neighbourhood_bound(1.0, 0.12) < b);
        // η = 0: the open-loop equilibrium of eq. 41 with g → 0, |τ|/B.
        let off = Config::new(Params {
            eta: 0.0,
            ..Params::default()
        })
        .unwrap();
        assert!(fabs(off.neighbourhood_bound(0.6, 0.12) - 5.0) < 1e-4);
        assert_eq!(cfg.neighbourhood_bound(0.0, 0.12), 0.0);
        assert_eq!(cfg.neighbourhood_bound(1.0, 0.0), Real::INFINITY);
    }

    #[test]
    fn bound_is_tight_when_g_vanishes() {
        // With a large decay rate, z = α(1 − g) ≈ α, and V̇ > 0 must occur within
        // the bound: the bound is not vacuous (within a factor 2 of the true edge).
        let p = Params {
            decay_rate: 100.0,
            slip_inertia: 0.1,
            epsilon: 5.0,
            ..Params::default()
        };
        let mut c = controller(p);
        let (tau, b, j) = (0.5, 0.12, 0.02);
        let bound = c.config().neighbourhood_bound(tau, b);
        let mut edge: Real = 0.0;
        for i in 1..2000 {
            let alpha = bound * i as Real / 2000.0;
            let out = c.step(Input { alpha, tau }, 0.01);
            let g = traction_mapping(p.decay_rate, alpha);
            let v_dot = alpha * (-b * alpha + (1.0 - g) * out.torque) / j;
            if v_dot > 0.0 {
                edge = alpha;
            }
        }
        assert!(edge > 0.5 * bound, "edge {edge} vs bound {bound}");
    }

    #[test]
    fn cancels_the_tracker_at_large_slip() {
        let mut c = controller(Params::default());
        let out = c.step(
            Input {
                alpha: 20.0,
                tau: 1.0,
            },
            0.01,
        );
        assert!(fabs(out.torque) < 1e-3, "η = 1 cancels: φ = {}", out.torque);
        let mut c = controller(Params {
            eta: 1.2,
            ..Params::default()
        });
        let out = c.step(
            Input {
                alpha: 20.0,
                tau: 1.0,
            },
            0.01,
        );
        assert!(
            fabs(out.torque + 0.2) < 1e-3,
            "η = 1.2 reverses 20 %: {}",
            out.torque
        );
        // While gripping (small α) the tracker passes almost unchanged.
        let out = c.step(
            Input {
                alpha: 0.05,
                tau: 1.0,
            },
            0.01,
        );
        assert!(fabs(out.nu) < 0.01, "ν = {} (< 1 % of τ)", out.nu);
        // Negative slip (wheel slower than the ground): ν pushes the other way.
        let out = c.step(
            Input {
                alpha: -20.0,
                tau: 1.0,
            },
            0.01,
        );
        assert!(out.nu > 1.1);
    }

    #[test]
    fn missing_slip_never_increases_torque() {
        let mut c = controller(Params::default());
        // Before any valid slip the hold is at zero torque.
        let out = c.step(
            Input {
                alpha: Real::NAN,
                tau: 1.0,
            },
            0.01,
        );
        assert_eq!(out.torque, 0.0);
        assert_ne!(out.flags & flags::MISSING_SLIP, 0);
        let last = c.step(
            Input {
                alpha: 3.0,
                tau: 0.8,
            },
            0.01,
        );
        assert!(last.nu < 0.0 && last.torque > 0.0);
        for (alpha, tau) in [
            (Real::NAN, 1.8),
            (Real::INFINITY, 1.5),
            (Real::NEG_INFINITY, -1.8),
            (Real::NAN, 0.2),
        ] {
            let out = c.step(Input { alpha, tau }, 0.01);
            assert_ne!(out.flags & flags::MISSING_SLIP, 0);
            assert!(
                fabs(out.torque) <= fabs(last.torque),
                "{} > {}",
                out.torque,
                last.torque
            );
            assert_eq!(out.nu, last.nu);
            assert!(out.voltage.is_finite());
        }
        // A missing tracker torque: coast.
        let out = c.step(
            Input {
                alpha: 1.0,
                tau: Real::NAN,
            },
            0.01,
        );
        assert_eq!((out.torque, out.voltage), (0.0, 0.0));
        assert_ne!(out.flags & flags::MISSING_INPUT, 0);
    }

    #[test]
    fn disabled_passes_the_tracker_through() {
        let mut c = controller(Params {
            enabled: false,
            ..Params::default()
        });
        for alpha in [0.0, 3.0, -10.0, Real::NAN] {
            let out = c.step(Input { alpha, tau: 0.7 }, 0.01);
            assert_eq!(out.nu, 0.0);
            assert!(fabs(out.torque - 0.7) < 1e-6);
            assert_eq!(out.flags, 0);
        }
    }

    #[test]
    fn bad_dt_keeps_the_hold() {
        let mut c = controller(Params::default());
        c.step(
            Input {
                alpha: 2.0,
                tau: 0.5,
            },
            0.01,
        );
        let held = c;
        for dt in [0.0, -1.0, Real::NAN] {
            let out = c.step(
                Input {
                    alpha: 5.0,
                    tau: 1.5,
                },
                dt,
            );
            assert_ne!(out.flags & flags::BAD_DT, 0);
            assert!(out.torque.is_finite());
            assert_eq!(c, held);
        }
    }

    #[test]
    fn config_errors_name_the_field() {
        let e = Config::new(Params {
            decay_rate: -0.2, // Table 2 as printed
            ..Params::default()
        })
        .unwrap_err();
        assert!(matches!(
            e,
            ConfigError::OutOfRange {
                field: "traction.decay_rate",
                ..
            }
        ));
        let e = Config::new(Params {
            slip_inertia: Real::INFINITY,
            ..Params::default()
        })
        .unwrap_err();
        assert_eq!(
            e,
            ConfigError::NotFinite {
                field: "traction.slip_inertia"
            }
        );
        let e = Config::new(Params {
            eta: -1.0,
            ..Params::default()
        })
        .unwrap_err();
        assert!(matches!(
            e,
            ConfigError::OutOfRange {
                field: "traction.eta",
                ..
            }
        ));
        for alpha in [0.0, 1.0, -50.0, 1e30] {
            let g = traction_mapping(0.2, alpha);
            assert!(g > 0.0 && g <= 1.0 || (alpha == 1e30 && g == 0.0));
        }
    }

    fn finite() -> impl Strategy<Value = Real> {
        prop_oneof![
            (-1e3f64..1e3).prop_map(|x| x as Real),
            (-1e30f64..1e30).prop_map(|x| x as Real),
            Just(Real::MAX),
            Just(-Real::MAX),
            Just(Real::MIN_POSITIVE),
            Just(0.0),
        ]
    }

    proptest! {
        /// V = α²/2 decreases outside the derived neighbourhood, on the nominal
        /// model α̇ = −(B/J)α + (1/J)(1 − g(α))φ (eq. 41, −B/J), for the applied
        /// (clipped) torque φ and any tracker torque within the actuator's reach.
        /// α is placed just outside the bound (and far out), and large decay rates
        /// (g ≈ 0, where the bound is tight) are sampled, so that a bound too small
        /// by a few tens of per cent fails.
        #[test]
        fn lyapunov_decreases_outside_neighbourhood(
            out_by in prop_oneof![1.01f64..1.5, 1.01f64..20.0], negative in any::<bool>(),
            tau_frac in -1.0f64..1.0, eta in prop_oneof![Just(1.0), 0.0f64..2.5],
            epsilon in 0.2f64..10.0, slip_inertia in 0.01f64..1.0,
            decay in prop_oneof![0.05f64..5.0, 5.0f64..500.0],
            b in 0.01f64..1.0, j in 0.005f64..0.5,
        ) {
            let p = Params {
                slip_inertia: slip_inertia as Real,
                decay_rate: decay as Real,
                epsilon: epsilon as Real,
                eta: eta as Real,
                ..Params::default()
            };
            let mut c = controller(p);
            let (b, j) = (b as Real, j as Real);
            let tau = tau_frac as Real * p.actuator.torque_limit();
            let bound = c.config().neighbourhood_bound(tau, b);
            let mut alpha = out_by as Real * bound + 1e-6;
            if negative {
                alpha = -alpha;
            }
            let out = c.step(Input { alpha, tau }, 0.01);
            let g = traction_mapping(p.decay_rate, alpha);
            let alpha_dot = (-b * alpha + (1.0 - g) * out.torque) / j;
            prop_assert!(alpha * alpha_dot < 0.0,
                "α = {alpha}, bound = {bound}, φ = {}, V̇ = {}", out.torque, alpha * alpha_dot);
        }

        /// Any finite input: finite command within the actuator limit.
        #[test]
        fn output_finite_within_limit(alpha in finite(), tau in finite(), eta in 0.0f64..100.0,
                                      epsilon in 1e-3f64..1e3) {
            let p = Params { eta: eta as Real, epsilon: epsilon as Real, ..Params::default() };
            let mut c = controller(p);
            for _ in 0..2 {
                let out = c.step(Input { alpha, tau }, 0.01);
                prop_assert!(out.torque.is_finite() && out.voltage.is_finite());
                prop_assert!(fabs(out.voltage) <= p.actuator.voltage_limit);
                prop_assert!(fabs(out.torque) <= p.actuator.torque_limit());
                prop_assert!(out.nu.is_finite() && out.w.is_finite());
            }
        }
    }
}
