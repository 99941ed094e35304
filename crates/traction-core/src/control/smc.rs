//! Robust sliding-mode tracker (thesis Sec. 4.2.1, eq. 30–36), and the
//! torque → voltage [`Actuator`] map shared by every controller of this module.
//!
//! The wheel is modelled as `J ω̇ = −B ω + τ − d` (eq. 30, plus an optional
//! matched load torque `d`), with the controller's nominal model `Ĵ`, `B̂` and
//! the true plant somewhere in the box `J ∈ [J_min, J_max]`, `B ∈ [B_min, B_max]`.
//!
//! Errors (eq. 31): `e0 = ∫e1 dt`, `e1 = θ − θ_r`, `e2 = ω − θ̇_r`;
//! manifold (eq. 35): `s = K0·e0 + K1·e1 + e2`. On `s = 0` the errors obey
//! `ë0 + K1 ė0 + K0 e0 = 0`, i.e. the poles of `p² + K1 p + K0` (a double pole at
//! −20 rad/s for the thesis's `K0 = 400`, `K1 = 40`).
//!
//! ## Eq. 34 (garbled in the source)
//! The printed law mixes `x1` for `x2` and `s` for the error feedback. It is
//! re-derived here (DESIGN.md 3.7) so that the nominal closed loop is
//! `ṡ = −(β/Ĵ)·tanh(3s/ε)`:
//!
//! `τ = Ĵ[(B̂/Ĵ)ω − K0·e1 − K1·e2 + θ̈_r] − β·tanh(3s/ε)`.
//!
//! ## Eq. 36 (the robust gain), as read here
//! On the *true* plant the same law gives, exactly,
//!
//! `J ṡ = (J − Ĵ)(K0 e1 + K1 e2 − θ̈_r) + (B̂ − B) ω − d − β tanh(3s/ε)`.
//!
//! So `s ṡ < 0` whenever `β |tanh(3s/ε)| > ρ` with
//!
//! `ρ(x) = ΔJ·(|K0 e1 + K1 e2| + |θ̈_r|) + ΔB·(|e2| + |θ̇_r|) + d_max`,
//! `ΔJ = max(J_max − Ĵ, Ĵ − J_min)`, `ΔB = max(B_max − B̂, B̂ − B_min)`.
//!
//! The printed eq. 36 has the same four terms, each multiplied by `Ĵ` (its
//! "÷ 1/Ĵ") and with the mismatch written as `|1 − Ĵ/J|` and `|B/J − B̂/Ĵ|`.
//! Multiplying by `Ĵ` instead of `J` under-estimates the inertia term by `Ĵ/J`
//! when the plant is heavier than the model, so the exact `J ṡ` form above is
//! used. The printed pair `|δ|·|…| + |x2|·|…|` multiplies the damping mismatch by
//! the wheel speed `x2 = ω = e2 + θ̇_r`; `δ` is read as the (garbled) reference
//! rate `θ̇_r` and `x2` as its error part `e2`, so the pair is
//! `(|e2| + |θ̇_r|) ≥ |ω|` — a valid, slightly conservative bound that does not
//! grow with encoder noise on `ω`. A matched load torque (e.g. the tether) is not
//! in the thesis; `disturbance_bound` (default 0) adds it to `ρ`.
//!
//! With `β = β_factor·ρ` (thesis: 1.2) the manifold reaches, and stays in,
//! `|s| ≤ (ε/3)·atanh(1/β_factor)` ([`Config::sliding_layer`], 0.040 rad/s for
//! the thesis's ε = 0.1).
use crate::error::{check_positive, check_range, ConfigError};
use crate::flags;
use crate::math::{all_finite, clamp_sym, fabs, tanh};
use crate::Real;

/// The voltage-driven motor seen as a torque source: `τ = K·u` with `|u| ≤ u_max`.
///
/// Shared by the tracker and the traction controllers, so that every command
/// is clipped the same way and the reported torque is the one actually applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuator {
    /// Torque per volt `K` [N·m/V] (motor torque constant × gear ratio / armature
    /// resistance, at the wheel), range (0, 1000]. Default 0.15.
    pub torque_per_volt: Real,
    /// Amplifier voltage limit `u_max` \[V\], range (0, 1000]. Default 12.
    pub voltage_limit: Real,
}

impl Default for Actuator {
    fn default() -> Self {
        Actuator {
            torque_per_volt: 0.15,
            voltage_limit: 12.0,
        }
    }
}

/// A torque command after the actuator limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorCommand {
    /// Applied torque [N·m], within `±K·u_max`.
    pub torque: Real,
    /// Voltage to send \[V\], `torque / K`, within `±u_max`.
    pub voltage: Real,
    /// The requested torque was clipped (or was not a number).
    pub saturated: bool,
}

impl Actuator {
    /// Validated actuator (fields named `actuator.torque_per_volt`,
    /// `actuator.voltage_limit`).
    ///
    /// # Bad input
    /// A field that is non-finite or outside its range is an error naming it.
    pub fn new(torque_per_volt: Real, voltage_limit: Real) -> Result<Self, ConfigError> {
        check_actuator(
            Actuator {
                torque_per_volt,
                voltage_limit,
            },
            "actuator.torque_per_volt",
            "actuator.voltage_limit",
        )
    }

    /// Largest torque the amplifier can produce, `K·u_max` [N·m].
    #[inline]
    pub fn torque_limit(&self) -> Real {
        self.torque_per_volt * self.voltage_limit
    }

    /// Clip a torque request [N·m] and convert it to a voltage \[V\].
    ///
    /// # Bad input
    /// `±inf` clips to the limit; NaN gives zero torque and `saturated = true`
    /// (it never reaches the amplifier).
    #[inline]
    pub fn command(&self, torque: Real) -> ActuatorCommand {
        let limit = self.torque_limit();
        // One comparison when nothing is clipped (NaN fails it: 0, saturated).
        let (applied, saturated) = if fabs(torque) <= limit {
            (torque, false)
        } else {
            (clamp_sym(torque, limit), true)
        };
        // The second clamp only absorbs the rounding of the division.
        let voltage = clamp_sym(applied / self.torque_per_volt, self.voltage_limit);
        ActuatorCommand {
            torque: applied,
            voltage,
            saturated,
        }
    }
}

/// Validate an actuator with the caller's dotted field names.
pub(crate) fn check_actuator(
    a: Actuator,
    k_field: &'static str,
    u_field: &'static str,
) -> Result<Actuator, ConfigError> {
    check_positive(k_field, a.torque_per_volt, 1e3)?;
    check_positive(u_field, a.voltage_limit, 1e3)?;
    Ok(a)
}

/// Parameters of the sliding-mode tracker (plain data; validate with [`Config::new`]).
///
/// The defaults are the thesis's gains (Sec. 4.5.1: `K = [400, 40]`, ε = 0.1,
/// β = 1.2ρ) on a plausible rig wheel (the thesis gives no motor data): Ĵ = 0.02
/// kg·m², B̂ = 0.12 N·m·s, true parameters within ±25 %.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Nominal inertia `Ĵ` [kg·m²] at the wheel, range (0, 1000]. Default 0.02.
    pub inertia: Real,
    /// Nominal damping `B̂` [N·m·s/rad] including back-EMF, range [0, 1000]. Default 0.12.
    pub damping: Real,
    /// Smallest true inertia `J_min` [kg·m²], (0, 1000], ≤ `inertia`. Default 0.015.
    pub inertia_min: Real,
    /// Largest true inertia `J_max` [kg·m²], (0, 1000], ≥ `inertia`. Default 0.025.
    pub inertia_max: Real,
    /// Smallest true damping `B_min` [N·m·s/rad], [0, 1000], ≤ `damping`. Default 0.09.
    pub damping_min: Real,
    /// Largest true damping `B_max` [N·m·s/rad], [0, 1000], ≥ `damping`. Default 0.15.
    pub damping_max: Real,
    /// Bound `d_max` [N·m] of a matched load torque (not in the thesis), [0, 1000].
    /// Default 0.
    pub disturbance_bound: Real,
    /// Integral gain `K0` [1/s²] of the manifold (eq. 35), [0, 1e6]. Default 400.
    pub k0: Real,
    /// Proportional gain `K1` [1/s] of the manifold (eq. 35), (0, 1e4]. Default 40.
    pub k1: Real,
    /// Boundary-layer width ε [rad/s] of `tanh(3s/ε)` (eq. 34), (0, 1e6]. Default 0.1.
    pub epsilon: Real,
    /// `β = beta_factor·ρ(x)` [-], [0, 100]. Default 1.2. Below 1 the sliding
    /// guarantee is void (kept for experiments).
    pub beta_factor: Real,
    /// Widen the boundary layer to the sample rate: `ε_eff = max(ε, 3β·dt/J_min)`.
    /// Sampled at `dt`, the tanh term alone is a loop gain of `3β·dt/(ε·J)`; above 2
    /// it is a period-2 limit cycle (chattering at half the sample rate), which the
    /// thesis's ε = 0.1 at 100 Hz produces on this wheel. `ε_eff` keeps that gain
    /// ≤ 1 for every plant in the box, at the price of a wider layer
    /// (`|s| ≤ (ε_eff/3)·atanh(1/β_factor)`). Default `false` (the law as printed).
    pub discrete_layer: bool,
    /// Torque → voltage map and limit (also used by the anti-windup).
    pub actuator: Actuator,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            inertia: 0.02,
            damping: 0.12,
            inertia_min: 0.015,
            inertia_max: 0.025,
            damping_min: 0.09,
            damping_max: 0.15,
            disturbance_bound: 0.0,
            k0: 400.0,
            k1: 40.0,
            epsilon: 0.1,
            beta_factor: 1.2,
            discrete_layer: false,
            actuator: Actuator::default(),
        }
    }
}

/// Validated tracker configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    p: Params,
    /// `max(J_max − Ĵ, Ĵ − J_min)`, precomputed for eq. 36.
    d_inertia: Real,
    /// `max(B_max − B̂, B̂ − B_min)`, precomputed for eq. 36.
    d_damping: Real,
}

impl Config {
    /// Validate every field (dotted paths `smc.<field>`, `smc.actuator.<field>`).
    ///
    /// # Bad input
    /// A non-finite or out-of-range field is an error naming it and its range; a
    /// nominal value outside its `[min, max]` box is `Inconsistent`.
    pub fn new(p: Params) -> Result<Config, ConfigError> {
        check_positive("smc.inertia", p.inertia, 1e3)?;
        check_range("smc.damping", p.damping, 0.0, 1e3)?;
        check_positive("smc.inertia_min", p.inertia_min, 1e3)?;
        check_positive("smc.inertia_max", p.inertia_max, 1e3)?;
        check_range("smc.damping_min", p.damping_min, 0.0, 1e3)?;
        check_range("smc.damping_max", p.damping_max, 0.0, 1e3)?;
        check_range("smc.disturbance_bound", p.disturbance_bound, 0.0, 1e3)?;
        check_range("smc.k0", p.k0, 0.0, 1e6)?;
        check_positive("smc.k1", p.k1, 1e4)?;
        check_positive("smc.epsilon", p.epsilon, 1e6)?;
        check_range("smc.beta_factor", p.beta_factor, 0.0, 100.0)?;
        check_actuator(
            p.actuator,
            "smc.actuator.torque_per_volt",
            "smc.actuator.voltage_limit",
        )?;
        if !(p.inertia_min <= p.inertia && p.inertia <= p.inertia_max) {
            return Err(ConfigError::Inconsistent {
                fields: "smc.inertia_min, smc.inertia, smc.inertia_max",
                reason: "need inertia_min <= inertia <= inertia_max",
            });
        }
        if !(p.damping_min <= p.damping && p.damping <= p.damping_max) {
            return Err(ConfigError::Inconsistent {
                fields: "smc.damping_min, smc.damping, smc.damping_max",
                reason: "need damping_min <= damping <= damping_max",
            });
        }
        let d_inertia = (p.inertia_max - p.inertia).max(p.inertia - p.inertia_min);
        let d_damping = (p.damping_max - p.damping).max(p.damping - p.damping_min);
        Ok(Config {
            p,
            d_inertia,
            d_damping,
        })
    }

    /// The validated parameters.
    pub fn params(&self) -> &Params {
        &self.p
    }

    /// Half-width [rad/s] of the layer `|s| ≤ (ε/3)·atanh(1/β_factor)` that the
    /// continuous-time loop reaches and keeps for any plant in the parameter box:
    /// outside it `β|tanh(3s/ε)| > ρ`, so `s ṡ < 0`. `inf` when `β_factor ≤ 1`.
    /// With [`Params::discrete_layer`] use [`Output::epsilon`] for ε.
    pub fn sliding_layer(&self) -> Real {
        self.sliding_layer_for(self.p.epsilon)
    }

    /// [`Config::sliding_layer`] for a given boundary-layer width ε [rad/s].
    pub fn sliding_layer_for(&self, epsilon: Real) -> Real {
        if self.p.beta_factor <= 1.0 {
            Real::INFINITY
        } else {
            epsilon / 3.0 * atanh(1.0 / self.p.beta_factor)
        }
    }

    /// ρ(x) [N·m] of eq. 36 as read in the module docs.
    #[inline]
    fn rho(&self, e1: Real, e2: Real, omega_ref: Real, accel_ref: Real) -> Real {
        let p = &self.p;
        self.d_inertia * (fabs(p.k0 * e1 + p.k1 * e2) + fabs(accel_ref))
            + self.d_damping * (fabs(e2) + fabs(omega_ref))
            + p.disturbance_bound
    }
}

#[inline]
fn atanh(x: Real) -> Real {
    #[cfg(not(feature = "f32"))]
    {
        libm::atanh(x)
    }
    #[cfg(feature = "f32")]
    {
        libm::atanhf(x)
    }
}

/// One sample of the tracker's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Input {
    /// Wheel angle θ \[rad\] (encoder, unwrapped).
    pub theta: Real,
    /// Wheel speed ω [rad/s] (measured or estimated).
    pub omega: Real,
    /// Reference angle θ_r \[rad\].
    pub theta_ref: Real,
    /// Reference speed θ̇_r [rad/s].
    pub omega_ref: Real,
    /// Reference acceleration θ̈_r [rad/s²] (feed-forward).
    pub accel_ref: Real,
}

/// The tracker's command and diagnostics for one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Output {
    /// Tracker torque τ [N·m] (eq. 34), already clipped to the actuator limit: the
    /// command the traction controller scales against.
    pub torque: Real,
    /// Voltage \[V\] for τ alone (when no traction controller follows), within the limit.
    pub voltage: Real,
    /// Sliding variable s [rad/s] (eq. 35).
    pub s: Real,
    /// Robust gain β [N·m] (`beta_factor·ρ`).
    pub beta: Real,
    /// Uncertainty bound ρ(x) [N·m] (eq. 36).
    pub rho: Real,
    /// Boundary-layer width ε [rad/s] used this step (differs from the configured
    /// one only with [`Params::discrete_layer`]).
    pub epsilon: Real,
    /// Integral error e0 [rad·s] after this step.
    pub e0: Real,
    /// Angle error e1 = θ − θ_r \[rad\].
    pub e1: Real,
    /// Speed error e2 = ω − θ̇_r [rad/s].
    pub e2: Real,
    /// Diagnostic flags ([`crate::flags`]).
    pub flags: u32,
}

/// Robust sliding-mode tracker state (eq. 30–36).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlidingModeTracker {
    cfg: Config,
    e0: Real,
    /// Last valid (θ_r, θ̇_r, θ̈_r), held through missing reference samples.
    reference: [Real; 3],
    last: Output,
}

impl SlidingModeTracker {
    /// A tracker at rest (e0 = 0, reference 0, last command 0).
    pub fn new(cfg: Config) -> Self {
        SlidingModeTracker {
            cfg,
            e0: 0.0,
            reference: [0.0; 3],
            last: Output::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Integral error e0 [rad·s].
    pub fn integral_error(&self) -> Real {
        self.e0
    }

    /// Back to the state of [`SlidingModeTracker::new`].
    pub fn reset(&mut self) {
        *self = SlidingModeTracker::new(self.cfg);
    }

    /// Compute the torque for one sample; `dt` \[s\] is the time since the last step.
    ///
    /// # Bad input
    /// * `dt <= 0` or non-finite: [`flags::BAD_DT`]; nothing is stored (e0, held
    ///   reference, last command); the command is still computed from the inputs.
    /// * non-finite `theta` or `omega`: [`flags::MISSING_MEASUREMENT`]; the last
    ///   command is repeated and e0 is not integrated.
    /// * non-finite reference component: [`flags::MISSING_REFERENCE`]; its last
    ///   valid value is used.
    /// * the command is clipped to `±K·u_max` ([`flags::SATURATED`]); a non-finite
    ///   intermediate (absurd but finite inputs) gives zero torque and
    ///   [`flags::STATE_RESET`]. The torque and voltage are always finite.
    #[inline]
    pub fn step(&mut self, input: Input, dt: Real) -> Output {
        let dt_good = flags::dt_ok(dt);
        match self.update(input, dt, dt_good) {
            Ok(out) => {
                if dt_good {
                    self.last = out;
                }
                out
            }
            Err(fl) => {
                let mut out = self.last;
                out.flags = fl;
                out
            }
        }
    }

    /// [`SlidingModeTracker::step`] without the held copy of the output: `Err(flags)`
    /// when the measurement is missing (the caller repeats its last command). With
    /// `dt_good = false` nothing is stored. Inlined into the pipeline, which checks
    /// `dt` once and never reads the diagnostics it does not need.
    #[inline(always)]
    pub(crate) fn update(&mut self, input: Input, dt: Real, dt_good: bool) -> Result<Output, u32> {
        let mut fl = 0;
        if !dt_good {
            fl |= flags::BAD_DT;
        }

        let new = [input.theta_ref, input.omega_ref, input.accel_ref];
        let mut r = new;
        // The common case, everything finite, is one test.
        if !all_finite([input.theta, input.omega, new[0], new[1], new[2]]) {
            if !all_finite(new) {
                r = self.reference;
                for (held, new) in r.iter_mut().zip(new) {
                    if new.is_finite() {
                        *held = new;
                    } else {
                        fl |= flags::MISSING_REFERENCE;
                    }
                }
            }
            if !(input.theta.is_finite() && input.omega.is_finite()) {
                if dt_good {
                    self.reference = r;
                }
                return Err(fl | flags::MISSING_MEASUREMENT);
            }
        }
        let [theta_ref, omega_ref, accel_ref] = r;

        let p = &self.cfg.p;
        let e1 = input.theta - theta_ref; // eq. 31
        let e2 = input.omega - omega_ref; // eq. 31
        let rho = self.cfg.rho(e1, e2, omega_ref, accel_ref); // eq. 36
        let beta = p.beta_factor * rho;
        let mut epsilon = p.epsilon;
        if p.discrete_layer && dt_good {
            let floor = 3.0 * beta * dt / p.inertia_min;
            if floor > epsilon && floor < Real::INFINITY {
                epsilon = floor;
            }
        }
        // Feedback-linearising part of eq. 34: cancels the model damping and
        // imposes ė2 = −K0 e1 − K1 e2 + θ̈_r, which makes ṡ = 0 on the model.
        let tau_eq = p.damping * input.omega + p.inertia * (accel_ref - (p.k0 * e1 + p.k1 * e2));
        let sliding = |e0: Real| p.k0 * e0 + p.k1 * e1 + e2; // eq. 35
        let law = |e0: Real| {
            let s = sliding(e0);
            (tau_eq - beta * tanh(3.0 * s / epsilon), s) // eq. 34
        };

        let mut e0 = self.e0;
        if dt_good {
            e0 += e1 * dt; // ė0 = e1 (eq. 32)
        }
        if !e0.is_finite() {
            e0 = 0.0;
            fl |= flags::STATE_RESET;
        }
        let limit = p.actuator.torque_limit();
        // Saturated whatever the tanh: τ lies in [τ_eq − β, τ_eq + β] (|tanh| ≤ 1),
        // so when that interval is beyond the limit the command is ±limit and
        // τ_eq stands in for τ (same side, same clipping, same anti-windup
        // decision); the tanh is not evaluated. This is the saturated case (a
        // robot held by its tether, stuck, or far behind its reference). The
        // factor 1 + 1e-9 leaves |τ_eq| − β − limit > 0.5e-9·(|τ_eq| + β), far
        // above the rounding of τ (≈ 4e-16·(|τ_eq| + β)); NaN/inf fail the test.
        let saturated = fabs(tau_eq) > (limit + beta) * (1.0 + 1e-9);
        let (mut tau, mut s) = if saturated {
            (tau_eq, sliding(e0))
        } else {
            law(e0)
        };
        // Conditional-integration anti-windup: e0 lowers τ (∂τ/∂e0 ≤ 0), so
        // integrating e1 < 0 while clipped high (or e1 > 0 while clipped low)
        // would only store error the actuator cannot act on.
        if dt_good && ((tau > limit && e1 < 0.0) || (tau < -limit && e1 > 0.0)) {
            e0 = self.e0;
            let s_held = sliding(e0);
            // τ at the held e0 differs from this τ by at most β·min(2, 3|Δs|/ε)
            // (tanh is 1-Lipschitz, bounded by 1): when that cannot bring τ back
            // within the limit, the command is the same ±limit either way and
            // the tanh is not evaluated again.
            let lipschitz = 3.0 * fabs(s_held - s) / epsilon;
            let change = beta * if lipschitz < 2.0 { lipschitz } else { 2.0 };
            // The margin covers the rounding of both evaluations of τ.
            let margin = 1e-9 * (fabs(tau_eq) + beta);
            if saturated || fabs(tau) - (change + margin) > limit {
                s = s_held;
            } else {
                (tau, s) = law(e0);
            }
        }
        // A NaN τ commands zero torque (`Actuator::command`), flagged as a reset,
        // not as saturation; tested only on the clipped path, where it lands.
        let cmd = p.actuator.command(tau);
        if cmd.saturated {
            if tau.is_nan() {
                fl |= flags::STATE_RESET;
            } else {
                fl |= flags::SATURATED;
            }
        }

        let out = Output {
            torque: cmd.torque,
            voltage: cmd.voltage,
            s: clamp_sym(s, Real::MAX),
            beta: clamp_sym(beta, Real::MAX),
            rho: clamp_sym(rho, Real::MAX),
            epsilon,
            e0,
            e1: clamp_sym(e1, Real::MAX),
            e2: clamp_sym(e2, Real::MAX),
            flags: fl,
        };
        if dt_good {
            self.e0 = e0;
            self.reference = r;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Wheel `J ω̇ = −B ω + τ − d`, state (θ, ω).
    fn plant_rhs(j: Real, b: Real, tau: Real, d: Real, x: [Real; 2]) -> [Real; 2] {
        [x[1], (-b * x[1] + tau - d) / j]
    }

    fn rk4(j: Real, b: Real, tau: Real, d: Real, x: [Real; 2], h: Real) -> [Real; 2] {
        let k1 = plant_rhs(j, b, tau, d, x);
        let k2 = plant_rhs(
            j,
            b,
            tau,
            d,
            [x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1]],
        );
        let k3 = plant_rhs(
            j,
            b,
            tau,
            d,
            [x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1]],
        );
        let k4 = plant_rhs(j, b, tau, d, [x[0] + h * k3[0], x[1] + h * k3[1]]);
        [
            x[0] + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            x[1] + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        ]
    }

    /// Reference: rest for 0.5 s, ramp to 5 rad/s over 1 s, hold (DESIGN 3.6).
    fn reference(t: Real) -> (Real, Real, Real) {
        let (t0, t1, w) = (0.5, 1.5, 5.0);
        let acc = w / (t1 - t0);
        if t < t0 {
            (0.0, 0.0, 0.0)
        } else if t < t1 {
            let u = t - t0;
            (0.5 * acc * u * u, acc * u, acc)
        } else {
            (0.5 * acc * (t1 - t0) * (t1 - t0) + w * (t - t1), w, 0.0)
        }
    }

    struct Run {
        max_e1: Real,
        max_e2: Real,
        max_s: Real,
        /// max |e2| on the 5 rad/s plateau (t ≥ 2.5 s).
        plateau_e2: Real,
        /// max − min of τ on the plateau [N·m].
        plateau_ripple: Real,
        saturated: bool,
    }

    /// Plant at 1 kHz (RK4), controller at 100 Hz with zero-order hold, 4 s.
    fn simulate(cfg: Config, j: Real, b: Real) -> Run {
        let mut smc = SlidingModeTracker::new(cfg);
        let mut x = [0.0, 0.0];
        let mut tau = 0.0;
        let mut run = Run {
            max_e1: 0.0,
            max_e2: 0.0,
            max_s: 0.0,
            plateau_e2: 0.0,
            plateau_ripple: 0.0,
            saturated: false,
        };
        let (mut tau_min, mut tau_max) = (Real::MAX, -Real::MAX);
        for k in 0..4000 {
            let t = k as Real * 1e-3;
            if k % 10 == 0 {
                let (th, om, acc) = reference(t);
                let out = smc.step(
                    Input {
                        theta: x[0],
                        omega: x[1],
                        theta_ref: th,
                        omega_ref: om,
                        accel_ref: acc,
                    },
                    0.01,
                );
                tau = out.torque;
                run.max_e1 = run.max_e1.max(fabs(out.e1));
                run.max_e2 = run.max_e2.max(fabs(out.e2));
                run.max_s = run.max_s.max(fabs(out.s));
                if t >= 2.5 {
                    run.plateau_e2 = run.plateau_e2.max(fabs(out.e2));
                    tau_min = tau_min.min(tau);
                    tau_max = tau_max.max(tau);
                }
                run.saturated |= out.flags & flags::SATURATED != 0;
            }
            x = rk4(j, b, tau, 0.0, x, 1e-3);
        }
        run.plateau_ripple = tau_max - tau_min;
        run
    }

    /// Tracking bounds for the ramp, from the design: the continuous-time layer
    /// is |s| ≤ 0.04 rad/s and the manifold's filter s → e2 has an L1 gain of ≈ 3.5
    /// (s → e1: ≈ 0.037 s; double pole at −20 rad/s), i.e. |e2| ≲ 0.14 rad/s and
    /// |e1| ≲ 1.5e-3 rad. The printed law, sampled at 100 Hz, also chatters on the
    /// plateau with an amplitude of about one step of the robust term, β·dt/(2J) ≈
    /// 0.05 rad/s here (see `discrete_layer_removes_chattering`).
    const MAX_E2: Real = 0.15; // rad/s, 3 % of the plateau
    const MAX_E1: Real = 2e-3; // rad
    const MAX_PLATEAU_E2: Real = 0.1; // rad/s

    #[test]
    fn tracks_ramp_on_nominal_plant() {
        let cfg = Config::new(Params::default()).unwrap();
        let r = simulate(cfg, 0.02, 0.12);
        assert!(!r.saturated, "the ramp must be within the actuator's reach");
        assert!(r.max_e2 < MAX_E2, "max |e2| = {}", r.max_e2);
        assert!(r.max_e1 < MAX_E1, "max |e1| = {}", r.max_e1);
        assert!(
            r.plateau_e2 < MAX_PLATEAU_E2,
            "plateau e2 = {}",
            r.plateau_e2
        );
    }

    #[test]
    fn tracks_ramp_with_20_percent_model_error() {
        for discrete_layer in [false, true] {
            let cfg = Config::new(Params {
                discrete_layer,
                ..Params::default()
            })
            .unwrap();
            for (jf, bf) in [(0.8, 0.8), (0.8, 1.2), (1.2, 0.8), (1.2, 1.2)] {
                let r = simulate(cfg, 0.02 * jf, 0.12 * bf);
                let case = (discrete_layer, jf, bf);
                assert!(!r.saturated);
                assert!(r.max_e2 < MAX_E2, "{case:?}: max |e2| = {}", r.max_e2);
                assert!(r.max_e1 < MAX_E1, "{case:?}: max |e1| = {}", r.max_e1);
                assert!(r.plateau_e2 < MAX_PLATEAU_E2, "{case:?}: {}", r.plateau_e2);
            }
        }
    }

    #[test]
    fn discrete_layer_removes_chattering() {
        // The printed law's sampled tanh loop gain on the plateau: 3β·dt/(εJ) with
        // β = 1.2·ΔB·5 rad/s = 0.18 N·m → ≈ 2.7 > 2: a period-2 limit cycle.
        let thesis = Config::new(Params::default()).unwrap();
        let gain = 3.0 * 1.2 * 0.03 * 5.0 * 0.01 / (0.1 * 0.02);
        assert!(gain > 2.0);
        let r = simulate(thesis, 0.02, 0.12);
        assert!(r.plateau_ripple > 0.2, "ripple = {} N·m", r.plateau_ripple);
        // ε_eff = 3β·dt/J_min keeps that gain ≤ 1: the plateau is quiet.
        let widened = Config::new(Params {
            discrete_layer: true,
            ..Params::default()
        })
        .unwrap();
        let r = simulate(widened, 0.02, 0.12);
        assert!(r.plateau_ripple < 1e-3, "ripple = {} N·m", r.plateau_ripple);
        assert!(r.plateau_e2 < 1e-3, "plateau e2 = {}", r.plateau_e2);
        assert!(r.max_e2 < 0.05, "max |e2| = {}", r.max_e2);
    }

    #[test]
    fn without_robust_term_model_error_costs_accuracy() {
        // Guards the previous test against passing for the wrong reason: with
        // β = 0 the same mismatch must leave a visibly larger speed error.
        let robust = Config::new(Params::default()).unwrap();
        let bare = Config::new(Params {
            beta_factor: 0.0,
            ..Params::default()
        })
        .unwrap();
        let (j, b) = (0.02 * 1.2, 0.12 * 1.2);
        let with = simulate(robust, j, b);
        let without = simulate(bare, j, b);
        assert!(
            without.max_s > 2.0 * with.max_s,
            "β=0: {} vs β=1.2ρ: {}",
            without.max_s,
            with.max_s
        );
    }

    #[test]
    fn nan_inputs_give_finite_output_and_flags() {
        let cfg = Config::new(Params::default()).unwrap();
        let mut smc = SlidingModeTracker::new(cfg);
        let good = Input {
            theta: 0.1,
            omega: 1.0,
            theta_ref: 0.2,
            omega_ref: 2.0,
            accel_ref: 1.0,
        };
        let first = smc.step(good, 0.01);
        let e0 = smc.integral_error();
        for bad in [Real::NAN, Real::INFINITY, Real::NEG_INFINITY] {
            let out = smc.step(Input { omega: bad, ..good }, 0.01);
            assert_ne!(out.flags & flags::MISSING_MEASUREMENT, 0);
            assert_eq!(
                out.torque, first.torque,
                "missing ω repeats the last command"
            );
            assert_eq!(
                smc.integral_error(),
                e0,
                "no integration without a measurement"
            );
            let out = smc.step(Input { theta: bad, ..good }, 0.01);
            assert_ne!(out.flags & flags::MISSING_MEASUREMENT, 0);
            assert!(out.torque.is_finite() && out.voltage.is_finite());
        }
        // A missing reference holds the last valid one: same command as `good`
        // (up to the integrator, which advances by e1·dt per step).
        let before = smc.step(good, 0.01);
        for field in 0..3 {
            let mut inp = good;
            match field {
                0 => inp.theta_ref = Real::NAN,
                1 => inp.omega_ref = Real::NAN,
                _ => inp.accel_ref = Real::INFINITY,
            }
            let out = smc.step(inp, 0.01);
            assert_ne!(out.flags & flags::MISSING_REFERENCE, 0);
            assert_eq!(out.e1, before.e1);
            assert_eq!(out.e2, before.e2);
            assert!(out.torque.is_finite() && fabs(out.voltage) <= 12.0);
        }
        // Finite inputs whose law overflows to NaN (inf − inf): zero torque,
        // flagged as a reset, not as saturation.
        let mut smc = SlidingModeTracker::new(cfg);
        let huge = Input {
            theta: Real::MAX, // e1 = +inf
            omega: -Real::MAX,
            theta_ref: -Real::MAX,
            omega_ref: Real::MAX, // e2 = −inf: K0·e1 + K1·e2 is NaN
            accel_ref: 0.0,
        };
        let out = smc.step(huge, 0.01);
        assert_eq!((out.torque, out.voltage), (0.0, 0.0), "{out:?}");
        assert_ne!(out.flags & flags::STATE_RESET, 0, "{:#x}", out.flags);
        assert_eq!(out.flags & flags::SATURATED, 0, "{:#x}", out.flags);
    }

    #[test]
    fn bad_dt_holds_state() {
        let cfg = Config::new(Params::default()).unwrap();
        let mut smc = SlidingModeTracker::new(cfg);
        let inp = Input {
            theta: 0.0,
            omega: 0.0,
            theta_ref: 1e-3,
            omega_ref: 0.0,
            accel_ref: 0.0,
        };
        smc.step(inp, 0.01);
        let held = smc;
        for dt in [0.0, -0.01, Real::NAN, Real::INFINITY] {
            let out = smc.step(inp, dt);
            assert_ne!(out.flags & flags::BAD_DT, 0, "dt = {dt}");
            assert_eq!(smc, held, "state changed for dt = {dt}");
            assert!(out.torque.is_finite());
        }
        smc.step(inp, 0.01);
        assert_ne!(smc.integral_error(), held.integral_error());
    }

    #[test]
    fn anti_windup_freezes_integral_while_saturated() {
        let cfg = Config::new(Params::default()).unwrap();
        let mut smc = SlidingModeTracker::new(cfg);
        // A stalled wheel far behind a fast reference: the command is clipped high
        // and e1 < 0, so e0 must not move.
        for _ in 0..100 {
            let out = smc.step(
                Input {
                    theta: 0.0,
                    omega: 0.0,
                    theta_ref: 10.0,
                    omega_ref: 5.0,
                    accel_ref: 0.0,
                },
                0.01,
            );
            assert_ne!(out.flags & flags::SATURATED, 0);
            assert_eq!(out.torque, cfg.params().actuator.torque_limit());
        }
        assert_eq!(smc.integral_error(), 0.0);
        // Unsaturated, the integrator does run.
        smc.step(
            Input {
                theta: 0.0,
                omega: 0.0,
                theta_ref: 1e-4,
                omega_ref: 0.0,
                accel_ref: 0.0,
            },
            0.01,
        );
        assert!(smc.integral_error() < 0.0);
    }

    #[test]
    fn config_errors_name_the_field() {
        let e = Config::new(Params {
            inertia: 0.0,
            ..Params::default()
        })
        .unwrap_err();
        assert!(matches!(
            e,
            ConfigError::OutOfRange {
                field: "smc.inertia",
                ..
            }
        ));
        let e = Config::new(Params {
            epsilon: Real::NAN,
            ..Params::default()
        })
        .unwrap_err();
        assert_eq!(
            e,
            ConfigError::NotFinite {
                field: "smc.epsilon"
            }
        );
        let e = Config::new(Params {
            actuator: Actuator {
                torque_per_volt: 0.15,
                voltage_limit: -1.0,
            },
            ..Params::default()
        })
        .unwrap_err();
        assert!(matches!(
            e,
            ConfigError::OutOfRange {
                field: "smc.actuator.voltage_limit",
                ..
            }
        ));
        let e = Config::new(Params {
            inertia_max: 0.019,
            ..Params::default()
        })
        .unwrap_err();
        assert!(matches!(e, ConfigError::Inconsistent { .. }));
        assert!(Actuator::new(0.15, 12.0).is_ok());
        assert!(matches!(
            Actuator::new(0.0, 12.0),
            Err(ConfigError::OutOfRange {
                field: "actuator.torque_per_volt",
                ..
            })
        ));
    }

    #[test]
    fn actuator_clips_and_converts() {
        let a = Actuator::default();
        let c = a.command(0.9);
        assert!(!c.saturated && fabs(c.voltage - 6.0) < 1e-5);
        let c = a.command(100.0);
        assert!(c.saturated && c.voltage == 12.0 && fabs(c.torque - 1.8) < 1e-6);
        let c = a.command(Real::NEG_INFINITY);
        assert!(c.saturated && c.voltage == -12.0);
        let c = a.command(Real::NAN);
        assert!(c.saturated && c.voltage == 0.0 && c.torque == 0.0);
    }

    fn finite() -> impl Strategy<Value = Real> {
        prop_oneof![
            (-1e4f64..1e4).prop_map(|x| x as Real),
            Just(Real::MAX),
            Just(-Real::MAX),
            Just(0.0),
            (-1e30f64..1e30).prop_map(|x| x as Real),
        ]
    }

    proptest! {
        /// Any finite input, any dt: the command is finite and within the limit.
        #[test]
        fn output_finite_and_within_limit(
            theta in finite(), omega in finite(), theta_ref in finite(),
            omega_ref in finite(), accel_ref in finite(), dt in -1.0f64..1.0,
            steps in 1usize..4,
        ) {
            let cfg = Config::new(Params::default()).unwrap();
            let mut smc = SlidingModeTracker::new(cfg);
            let inp = Input { theta, omega, theta_ref, omega_ref, accel_ref };
            for _ in 0..steps {
                let out = smc.step(inp, dt as Real);
                prop_assert!(out.torque.is_finite() && out.voltage.is_finite());
                prop_assert!(fabs(out.voltage) <= 12.0);
                prop_assert!(fabs(out.torque) <= cfg.params().actuator.torque_limit());
                prop_assert!(out.s.is_finite() && out.beta.is_finite() && out.rho.is_finite());
                prop_assert!(smc.integral_error().is_finite());
            }
        }

        /// The shortcuts that skip the tanh when the command is saturated anyway
        /// give the command of the law evaluated in full: a direct reference of
        /// eq. 31–36 with the conditional-integration anti-windup, which always
        /// evaluates the tanh (libm's), over states that are saturated, inside
        /// the limit and in between, with and without the discrete layer.
        #[test]
        fn saturation_shortcuts_match_the_full_law(
            e0 in -0.2f64..0.2, e1 in -0.5f64..0.5, e2 in -20.0f64..20.0,
            omega_ref in -10.0f64..10.0, accel_ref in -200.0f64..200.0,
            dt in prop_oneof![Just(0.01f64), 1e-4f64..0.02],
            discrete_layer in any::<bool>(), limit in 0.2f64..12.0,
            aim in prop_oneof![Just(None), (-1.6f64..1.6).prop_map(Some)],
        ) {
            let p = Params {
                discrete_layer,
                actuator: Actuator { torque_per_volt: 0.15, voltage_limit: limit as Real },
                ..Params::default()
            };
            let cfg = Config::new(p).unwrap();
            let mut smc = SlidingModeTracker::new(cfg);
            smc.e0 = e0 as Real;
            let (e1, e2, omega_ref, accel_ref, dt) =
                (e1 as Real, e2 as Real, omega_ref as Real, accel_ref as Real, dt as Real);
            let omega = omega_ref + e2;
            // Aimed: θ̈_r puts τ_eq at `aim` × the torque limit (near the limit
            // is where the anti-windup's re-evaluation may or may not come back).
            let accel_ref = match aim {
                Some(a) => (a as Real * p.actuator.torque_limit() - p.damping * omega) / p.inertia
                    + p.k0 * e1 + p.k1 * (omega - omega_ref),
                None => accel_ref,
            };
            let out = smc.step(Input { theta: e1, omega, theta_ref: 0.0, omega_ref, accel_ref }, dt);
            let e2 = omega - omega_ref; // as the tracker forms it (eq. 31)

            // The reference, written out from the equations.
            let rho = cfg.d_inertia * (fabs(p.k0 * e1 + p.k1 * e2) + fabs(accel_ref))
                + cfg.d_damping * (fabs(e2) + fabs(omega_ref)) + p.disturbance_bound;
            let beta = p.beta_factor * rho;
            let eps = if discrete_layer {
                p.epsilon.max(3.0 * beta * dt / p.inertia_min)
            } else {
                p.epsilon
            };
            let law = |e0: Real| {
                let s = p.k0 * e0 + p.k1 * e1 + e2;
                let tau_eq = p.damping * omega + p.inertia * (accel_ref - (p.k0 * e1 + p.k1 * e2));
                (tau_eq - beta * libm::tanh((3.0 * s / eps) as f64) as Real, s)
            };
            let lim = p.actuator.torque_limit();
            let mut e0_new = e0 as Real + e1 * dt;
            let (mut tau, mut s) = law(e0_new);
            if (tau > lim && e1 < 0.0) || (tau < -lim && e1 > 0.0) {
                e0_new = e0 as Real;
                (tau, s) = law(e0_new);
            }
            let want = tau.clamp(-lim, lim);
            let tol = if cfg!(feature = "f32") { 1e-4 } else { 1e-12 } * lim;
            prop_assert!(fabs(out.torque - want) <= tol, "τ {} vs {want} (unclipped {tau})", out.torque);
            prop_assert_eq!(out.flags & flags::SATURATED != 0, fabs(tau) > lim);
            prop_assert_eq!(out.e0, e0_new);
            prop_assert_eq!(out.s, s);
        }

        /// Eq. 36 as read here: for every plant in the box and any matched load up
        /// to d_max, s·ṡ < 0 outside the sliding layer (unsaturated command).
        /// J·ṡ is affine in (J, B, d), so the 8 corners of the box are the worst
        /// cases; s is aimed near the layer, where β's margin over ρ is thinnest.
        #[test]
        fn sliding_condition_outside_layer(
            e1 in -0.05f64..0.05, s_target in -0.3f64..0.3, omega_ref in -10.0f64..10.0,
            accel_ref in -20.0f64..20.0,
        ) {
            let p = Params {
                disturbance_bound: 0.05,
                actuator: Actuator { torque_per_volt: 1.0, voltage_limit: 1e3 },
                ..Params::default()
            };
            let cfg = Config::new(p).unwrap();
            let mut smc = SlidingModeTracker::new(cfg);
            let (e1, omega_ref, accel_ref) = (e1 as Real, omega_ref as Real, accel_ref as Real);
            let e2 = s_target as Real - p.k1 * e1;
            let omega = omega_ref + e2;
            let out = smc.step(
                Input { theta: e1, omega, theta_ref: 0.0, omega_ref, accel_ref },
                1e-6,
            );
            prop_assume!(out.flags & flags::SATURATED == 0);
            prop_assume!(fabs(out.s) > 1.05 * cfg.sliding_layer());
            for j in [p.inertia_min, p.inertia_max] {
                for b in [p.damping_min, p.damping_max] {
                    for d in [-p.disturbance_bound, p.disturbance_bound] {
                        // ṡ = K0 e1 + K1 e2 + ω̇ − θ̈_r on the true plant.
                        let s_dot = p.k0 * e1 + p.k1 * e2 + (-b * omega + out.torque - d) / j
                            - accel_ref;
                        prop_assert!(out.s * s_dot < 0.0, "J={j} B={b} d={d}: s={}, ṡ={s_dot}", out.s);
                    }
                }
            }
        }
    }
}
