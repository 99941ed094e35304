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
//!
//! ## Sampled implementation: the low-pass on ν (`smoothing`)
//! The law is static (ν is a function of the current α) and designed in
//! continuous time, where it is stable for any slope: near a steady slip α_ss,
//! with `k_ν = −dν/dα ≥ 0`, the slip loop is `α̇ = −((B + k_ν)/J)(α − α_ss)`.
//! Sampled every `dt` with a zero-order hold, the wheel is the pole
//! `p = exp(−B·dt/J)` per sample and the same loop is
//!
//! `α_{k+1} − α_ss = (p − (1 − p)·k_ν/B)·(α_k − α_ss)`,
//!
//! stable only for `k_ν < k_max = B(1 + p)/(1 − p)` (≈ 2J/dt when B·dt/J is
//! small). Beyond it the static law over-corrects every sample: a period-2 limit
//! cycle at half the sample rate. On the thesis's wheel (J = 1e-3 kg·m²,
//! B = 0.0406 N·m·s/rad) at 100 Hz, p = 0.67 and k_max ≈ 0.20 N·m per rad/s. The
//! slope of eq. 49 is
//!
//! `k_ν = η|τ|·(3/ε)·sech²(3w/ε)·w′(α)`, `w′ = ((1 − g) + a|α|·g)/Ĵ_s`,
//!
//! of the order of `η|τ|/α_ss` at a steady slip of a few rad/s: with Table 2's
//! ε = 5, a = 0.2 its maximum over α is 0.31·η|τ| per rad/s for Ĵ_s = 1 (at
//! α ≈ 2.2 rad/s) and 1.14·η|τ| for Ĵ_s = 0.1 (α ≈ 0.7 rad/s): a tracker torque
//! of 1 N·m is already beyond k_max, and the printed law limit-cycles on this
//! wheel (`tests::printed_law_limit_cycles_and_smoothing_settles`).
//!
//! With [`Config::with_smoothing`] `T_ν > 0`, ν is low-passed before it is summed
//! with τ ([`Smoother`]):
//!
//! `ν_f,k = c·ν_f,k−1 + (1 − c)·ν_k`, `c = exp(−dt/T_ν)`, `φ_k = τ_k + ν_f,k`
//!
//! (the exact discretisation of a first-order lag, fed by the current sample).
//! Its DC gain is 1, so the equilibria and the neighbourhood above are the static
//! law's. With `K = (1 − p)k_ν/B` the loop's characteristic polynomial becomes
//! `(z − p)(z − c) + K(1 − c)z`; Jury's test gives stability iff
//! `K < (1 + p)(1 + c)/(1 − c)` (its other two conditions hold for every K ≥ 0):
//! the gain margin grows by `(1 + c)/(1 − c)`, 20× for T_ν = 0.1 s at 100 Hz
//! (k_max ≈ 4.1 N·m per rad/s), and the lag cannot destabilise this loop. (This
//! is the loop with α measured; a slip estimator adds its own lag.) The price is
//! the response time: a correction takes ≈ T_ν (10 samples, four wheel time
//! constants J/B = 25 ms at 0.1 s) instead of one sample. `smoothing = 0` is the
//! law as printed, with no state.
//!
//! While the slip is missing the filter keeps running towards the last valid ν
//! (held), and `|φ|` is at most the last applied `|φ|` with a valid slip, so
//! losing the estimate never raises the torque. A bad `dt` does not advance it.
use crate::control::smc::{check_actuator, Actuator};
use crate::error::{check_positive, check_range, ConfigError};
use crate::flags;
use crate::math::{clamp_sym, exp, exp_nonpositive, fabs, sqrt, tanh, DtMemo};
use crate::Real;

/// Parameters of the traction controller (plain data; validate with [`Config::new`]).
///
/// Defaults: Table 2, experiment 5 (ε = 5, η = 1, a = 0.2), the one the thesis
/// shows in time (Fig. 28–29). The low-pass on ν is set on the validated
/// [`Config`] ([`Config::with_smoothing`], default 0 = the law as printed);
/// `scenarios/table2.toml` and [`crate::pipeline::TractionSettings`] use the
/// same `slip_inertia = 1.0` with `smoothing = 0.1` s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Slip-scaling inertia `Ĵ_s` [kg·m²] of `w = (α/Ĵ_s)(1 − g)`, a tuning scale
    /// (not necessarily the wheel's inertia), range (0, 1000]. Default 1 (the
    /// value calibrated on Table 2's row 5, `scenarios/table2.toml`).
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
            slip_inertia: 1.0,
            decay_rate: 0.2,
            epsilon: 5.0,
            eta: 1.0,
            enabled: true,
            actuator: Actuator::default(),
        }
    }
}

/// Largest accepted `smoothing` T_ν \[s\].
pub const MAX_SMOOTHING: f64 = 10.0;

/// Validated traction-controller configuration: the [`Params`] and the low-pass
/// time constant on ν (`smoothing`, module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    p: Params,
    smoothing: Real,
    /// c(max(η, 1)) of [`residual_constant`] (a golden-section search: computed
    /// once here, not at every [`Config::neighbourhood_bound`]).
    residual: Real,
}

impl Config {
    /// Validate every field (dotted paths `traction.<field>`); `smoothing` is 0
    /// (the law as printed), see [`Config::with_smoothing`].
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
        Ok(Config {
            p,
            smoothing: 0.0,
            residual: residual_constant(p.eta),
        })
    }

    /// The same configuration with the low-pass time constant `smoothing` T_ν \[s\]
    /// on ν, range [0, [`MAX_SMOOTHING`]]: `ν_f = c·ν_f + (1 − c)·ν`,
    /// `c = exp(−dt/T_ν)`, `φ = τ + ν_f`. 0 = the static law as printed. A sampled
    /// implementation needs a few samples of it (module docs: the static law's
    /// slope exceeds the sampled loop's gain margin on a light wheel); 0.1 s at
    /// 100 Hz is Table 2's.
    ///
    /// # Bad input
    /// NaN/inf or out of range: an error naming `traction.smoothing`.
    pub fn with_smoothing(self, smoothing: Real) -> Result<Config, ConfigError> {
        check_range("traction.smoothing", smoothing, 0.0, MAX_SMOOTHING)?;
        Ok(Config { smoothing, ..self })
    }

    /// The validated parameters.
    pub fn params(&self) -> &Params {
        &self.p
    }

    /// The low-pass time constant T_ν on ν \[s\] (0 = none).
    pub fn smoothing(&self) -> Real {
        self.smoothing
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
        // `residual` = c(η) for η ≥ 1 and c(1) for η < 1 (residual_constant clamps).
        if p.eta >= 1.0 {
            sqrt(scale * self.residual / damping)
        } else {
            let lin = (1.0 - p.eta) * tau;
            let c = self.residual;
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
    /// Traction correction ν [N·m] summed with τ: the static law (eq. 49) without
    /// smoothing, the low-passed ν_f with it.
    pub nu: Real,
    /// ν of the static law (eq. 49) at this sample, before the low-pass (the held
    /// value while the slip is missing) [N·m]; equal to `nu` without smoothing.
    pub nu_static: Real,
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

/// Last valid (ν, φ, w), repeated while the slip is missing (shared with the
/// slip-ratio baseline).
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

/// What [`Smoother::apply`] commands.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Smoothed {
    /// The correction summed with τ, ν_f [N·m] (ν itself when T_ν = 0).
    pub nu: Real,
    /// Applied torque φ [N·m], within the actuator limit.
    pub torque: Real,
    /// Voltage for φ \[V\], within `±voltage_limit`.
    pub voltage: Real,
    /// φ was clipped at the actuator (or the request was NaN).
    pub saturated: bool,
}

/// The sampled-loop remedy of the module docs: a first-order low-pass on a
/// torque correction ν before it is summed with the tracker torque τ, with the
/// missing-slip hold on the applied torque.
///
/// [`TractionController`] runs one when its `smoothing` is > 0. It is public so
/// that another correction (the slip-ratio baseline in the simulator) is smoothed
/// by the same code.
///
/// Per sample ([`Smoother::apply`]): `ν_f = c·ν_f + (1 − c)·ν`, `c = exp(−dt/T_ν)`
/// (not advanced for a bad `dt` or a non-finite ν; T_ν = 0: ν_f = ν, no state),
/// `φ = τ + ν_f` clipped at the actuator; while the slip is missing
/// `|φ| ≤` the last applied `|φ|` with a valid slip and a good `dt` (0 before
/// the first).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoother {
    time_constant: Real,
    nu: Real,
    last_torque: Real,
    /// exp(−dt/T_ν), by step size.
    coeff: DtMemo<Real>,
}

impl Smoother {
    /// A smoother at rest (ν_f = 0, held |φ| = 0) with time constant
    /// `time_constant` T_ν \[s\], range [0, [`MAX_SMOOTHING`]] (0 = pass ν through).
    ///
    /// # Bad input
    /// NaN/inf or out of range: an error naming `traction.smoothing`.
    pub fn new(time_constant: Real) -> Result<Self, ConfigError> {
        check_range("traction.smoothing", time_constant, 0.0, MAX_SMOOTHING)?;
        Ok(Smoother {
            time_constant,
            nu: 0.0,
            last_torque: 0.0,
            coeff: DtMemo::new(0.0),
        })
    }

    /// The time constant T_ν \[s\].
    pub fn time_constant(&self) -> Real {
        self.time_constant
    }

    /// The low-passed correction ν_f [N·m] (0 while T_ν = 0).
    pub fn nu(&self) -> Real {
        self.nu
    }

    /// Back to rest (ν_f = 0, held |φ| = 0).
    pub fn reset(&mut self) {
        self.nu = 0.0;
        self.last_torque = 0.0;
    }

    /// Low-pass `nu` [N·m], add it to `tau` [N·m] and command the sum through
    /// `actuator`. `slip_valid = false` (the slip estimate is missing, `nu` is the
    /// held one): `|φ|` at most the last valid `|φ|`. `dt` \[s\] since the last call.
    ///
    /// # Bad input
    /// `dt <= 0`/non-finite or non-finite `nu`: ν_f is not advanced (and with a bad
    /// `dt` the held `|φ|` is not updated). A NaN `tau` gives zero torque,
    /// `saturated`. The torque and voltage are always finite and within the limits.
    #[inline]
    pub fn apply(
        &mut self,
        tau: Real,
        nu: Real,
        slip_valid: bool,
        dt: Real,
        actuator: &Actuator,
    ) -> Smoothed {
        self.apply_checked(tau, nu, slip_valid, dt, flags::dt_ok(dt), false, actuator)
    }

    /// [`Self::apply`] with `dt_good = dt_ok(dt)` given by the caller;
    /// `nu_finite`: the caller guarantees a finite `nu` (not tested again).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // crate-private, inlined: the checks the caller did
    pub(crate) fn apply_checked(
        &mut self,
        tau: Real,
        nu: Real,
        slip_valid: bool,
        dt: Real,
        dt_good: bool,
        nu_finite: bool,
        actuator: &Actuator,
    ) -> Smoothed {
        let nu_f = if self.time_constant > 0.0 {
            if dt_good && (nu_finite || nu.is_finite()) {
                let tc = self.time_constant;
                let c = self.coeff.get(dt, |t| exp(-t / tc));
                self.nu = c * self.nu + (1.0 - c) * nu;
            }
            self.nu
        } else {
            nu // the static law: no state
        };
        let mut request = tau + nu_f;
        if !slip_valid {
            request = clamp_sym(request, self.last_torque);
        }
        let cmd = actuator.command(request);
        if slip_valid && dt_good {
            self.last_torque = fabs(cmd.torque);
        }
        Smoothed {
            nu: nu_f,
            torque: cmd.torque,
            voltage: cmd.voltage,
            saturated: cmd.saturated,
        }
    }
}

/// Traction controller state: the last valid ν and w (the missing-slip hold) and
/// the low-pass on ν ([`Smoother`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TractionController {
    cfg: Config,
    held_nu: Real,
    held_w: Real,
    smoother: Smoother,
}

impl TractionController {
    /// A controller whose hold is at zero torque and whose low-pass is at ν_f = 0.
    pub fn new(cfg: Config) -> Self {
        TractionController {
            cfg,
            held_nu: 0.0,
            held_w: 0.0,
            smoother: Smoother {
                time_constant: cfg.smoothing,
                nu: 0.0,
                last_torque: 0.0,
                coeff: DtMemo::new(0.0),
            },
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Back to the state of [`TractionController::new`].
    pub fn reset(&mut self) {
        *self = TractionController::new(self.cfg);
    }

    /// Combine the tracker torque with the traction correction for one sample:
    /// ν of the static law (eq. 49), low-passed with `smoothing` T_ν (module docs;
    /// T_ν = 0: the law as printed, static), φ = τ + ν (eq. 42). `dt` \[s\] is the
    /// time since the last step (the low-pass's step; it also gates the state
    /// update).
    ///
    /// # Bad input
    /// * non-finite `alpha` (enabled): [`flags::MISSING_SLIP`]; the static ν is the
    ///   last valid one (the low-pass keeps running towards it) and `|φ|` is at
    ///   most the last valid `|φ|` (0 before the first): no torque increase.
    /// * non-finite `tau`: [`flags::MISSING_INPUT`]; zero torque, state unchanged.
    /// * `dt <= 0` or non-finite: [`flags::BAD_DT`]; the output is computed (with
    ///   the current ν_f) but no state is updated.
    /// * φ beyond the actuator: clipped, [`flags::SATURATED`] (the applied φ, i.e.
    ///   τ + ν_f with smoothing). The torque and voltage are always finite and
    ///   within the limits.
    #[inline]
    pub fn step(&mut self, input: Input, dt: Real) -> Output {
        self.update(input, dt, flags::dt_ok(dt), false)
    }

    /// [`Self::step`] with `dt_good = dt_ok(dt)` given by the caller (the
    /// pipeline checks `dt` once).
    #[inline(always)]
    /// `tau_in_range`: the caller guarantees a finite τ within this actuator's
    /// limit (the pipeline's trackers command through the same actuator), so it
    /// is neither checked nor clipped.
    pub(crate) fn update(
        &mut self,
        input: Input,
        dt: Real,
        dt_good: bool,
        tau_in_range: bool,
    ) -> Output {
        let p = &self.cfg.p;
        let mut fl = 0;
        if !dt_good {
            fl |= flags::BAD_DT;
        }
        if !tau_in_range && !input.tau.is_finite() {
            return Output {
                flags: fl | flags::MISSING_INPUT,
                ..Output::default()
            };
        }
        // η is relative to what the actuator can actually deliver.
        let tau = if tau_in_range {
            input.tau
        } else {
            clamp_sym(input.tau, p.actuator.torque_limit())
        };
        let eta_abs = p.eta * fabs(tau);
        if !p.enabled {
            // Table 2, experiment 7: the tracker alone.
            let cmd = p.actuator.command(tau);
            if cmd.saturated {
                fl |= flags::SATURATED;
            }
            return Output {
                nu: 0.0,
                nu_static: 0.0,
                torque: cmd.torque,
                voltage: cmd.voltage,
                w: 0.0,
                eta_abs,
                flags: fl,
            };
        }
        let (nu, w, valid) = if input.alpha.is_finite() {
            // Eq. 47 is evaluated as α(1 − g)/Ĵ_s: α/Ĵ_s first overflows to ±inf for
            // a tiny Ĵ_s, and inf·(1 − g) is NaN when g rounds to 1 (found by fuzzing).
            // g(α) of eq. 40 (`traction_mapping`); only 1 − g is used.
            let g = exp_nonpositive(-p.decay_rate * fabs(input.alpha));
            let w = input.alpha * (1.0 - g) / p.slip_inertia; // eq. 47
            let nu = -eta_abs * tanh(3.0 * w / p.epsilon); // eq. 49
            (nu, w, true)
        } else {
            fl |= flags::MISSING_SLIP;
            (self.held_nu, self.held_w, false)
        };
        debug_assert!(nu.is_finite(), "ν = {nu}");
        // φ = τ + ν_f (eq. 42), clipped; the missing-slip hold on |φ|.
        let out = self
            .smoother
            // ν is finite: −η|τ|·tanh(·) with τ finite and |tanh| ≤ 1 (w = ±inf
            // gives ±1), or the held one.
            .apply_checked(tau, nu, valid, dt, dt_good, true, &p.actuator);
        if out.saturated {
            fl |= flags::SATURATED;
        }
        if valid && dt_good {
            self.held_nu = nu;
            self.held_w = w;
        }
        Output {
            nu: out.nu,
            nu_static: nu,
            torque: out.torque,
            voltage: out.voltage,
            // Clipped here, not in the state: only this diagnostic reads it.
            w: clamp_sym(w, Real::MAX),
            eta_abs,
            flags: fl,
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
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
        let base = Params {
            slip_inertia: 0.1,
            ..Params::default()
        };
        let cfg = Config::new(base).unwrap();
        // η = 1: sqrt(Ĵ_s |τ| c ε / B); with |τ| = 1 N·m, Ĵ_s = Ĵ and c → 1/4 it is eq. 51.
        let b = cfg.neighbourhood_bound(1.0, 0.12);
        assert!(fabs(b - sqrt(0.1 * 5.0 * residual_constant(1.0) / 0.12)) < 1e-6);
        assert!(fabs(b / a - sqrt(4.0 * residual_constant(1.0))) < 1e-5);
        // Grows with ε and |τ| (Table 2's trend: α_ss grows with ε), shrinks with η.
        let wide = Config::new(Params {
            epsilon: 10.0,
            ..base
        })
        .unwrap();
        assert!(wide.neighbourhood_bound(1.0, 0.12) > b);
        assert!(cfg.neighbourhood_bound(2.0, 0.12) > b);
        let strong = Config::new(Params { eta: 1.2, ..base }).unwrap();
        assert!(strong.neighbourhood_bound(1.0, 0.12) < b);
        // η = 0: the open-loop equilibrium of eq. 41 with g → 0, |τ|/B.
        let off = Config::new(Params { eta: 0.0, ..base }).unwrap();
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

    /// The thesis's wheel (wheel side): J = 1e-3 kg·m², B = 0.0406 N·m·s/rad,
    /// K = 0.117 N·m/V, 12 V.
    const J: Real = 1.0e-3;
    const B: Real = 0.002 + 0.117 * 0.33;
    const DT: Real = 0.01;
    /// Rounding tolerance of a few operations (f64 / f32).
    const TOL: Real = if cfg!(feature = "f32") { 1e-5 } else { 1e-9 };

    fn rig_actuator() -> Actuator {
        Actuator::new(0.117, 12.0).unwrap()
    }

    /// Table 2, experiment 5 as in scenarios/table2.toml.
    fn table2(smoothing: Real) -> TractionController {
        let cfg = Config::new(Params {
            slip_inertia: 1.0,
            actuator: rig_actuator(),
            ..Params::default()
        })
        .unwrap()
        .with_smoothing(smoothing)
        .unwrap();
        TractionController::new(cfg)
    }

    /// The robot held in place (v = 0, so α = ω), the wheel spinning against a
    /// sliding friction torque 0.3·tanh(α/0.05) N·m, a constant tracker torque of
    /// 1 N·m; the wheel is integrated exactly over each zero-order-hold interval
    /// at 100 Hz. Returns α at every sample.
    fn spinning_wheel(c: &mut TractionController, steps: usize) -> std::vec::Vec<Real> {
        let p = exp(-B * DT / J);
        let (tau, mut alpha) = (1.0, 0.0);
        let mut out = std::vec::Vec::new();
        for _ in 0..steps {
            let phi = c.step(Input { alpha, tau }, DT).torque;
            let load = 0.3 * tanh(alpha / 0.05);
            alpha = p * alpha + (1.0 - p) * (phi - load) / B;
            out.push(alpha);
        }
        out
    }

    #[test]
    fn printed_law_limit_cycles_and_smoothing_settles() {
        // Static equilibrium −Bα + τ + ν(α) − load(α) = 0 (bisection on [0.5, 10]).
        let f = |a: Real| {
            let w = a * (1.0 - traction_mapping(0.2, a));
            -B * a + 1.0 * (1.0 - tanh(3.0 * w / 5.0)) - 0.3 * tanh(a / 0.05)
        };
        let (mut lo, mut hi): (Real, Real) = (0.5, 10.0);
        for _ in 0..100 {
            let m = 0.5 * (lo + hi);
            if f(m) > 0.0 {
                lo = m;
            } else {
                hi = m;
            }
        }
        let alpha_eq = 0.5 * (lo + hi);
        assert!(alpha_eq > 2.0 && alpha_eq < 3.5, "α_eq = {alpha_eq}");
        // Its slope is beyond the sampled loop's gain margin B(1 + p)/(1 − p) ≈ 0.20.
        let p = exp(-B * DT / J);
        let k_max = B * (1.0 + p) / (1.0 - p);
        let g = traction_mapping(0.2, alpha_eq);
        let w = alpha_eq * (1.0 - g);
        let sech2 = 1.0 - tanh(0.6 * w) * tanh(0.6 * w);
        let slope = 0.6 * sech2 * ((1.0 - g) + 0.2 * alpha_eq * g);
        assert!(
            fabs(k_max - 0.2027) < 1e-3 && slope > 1.2 * k_max,
            "{slope} vs {k_max}"
        );

        // As printed: a period-2 limit cycle at half the sample rate.
        let a = spinning_wheel(&mut table2(0.0), 500);
        let tail = &a[400..];
        let (min, max) = tail.iter().fold((Real::MAX, Real::MIN), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
        assert!(max - min > 2.0, "printed: α in [{min}, {max}]");
        for k in 2..tail.len() {
            let (d0, d1) = (tail[k - 1] - tail[k - 2], tail[k] - tail[k - 1]);
            assert!(d0 * d1 < 0.0, "period 2: α alternates ({k})");
            assert!(fabs(tail[k] - tail[k - 2]) < 1e-3 * (max - min), "period 2");
        }
        // Smoothing 0.1 s: settles on the static law's own equilibrium (unit DC gain).
        let a = spinning_wheel(&mut table2(0.1), 500);
        let tail = &a[400..];
        for &x in tail {
            assert!(
                fabs(x - alpha_eq) < 1e3 * TOL,
                "smoothed: α = {x}, α_eq = {alpha_eq}"
            );
        }
    }

    #[test]
    fn smoothing_widens_the_gain_margin_as_documented() {
        // The linearised loop of the module docs: ν = −k(α − α_ss) (a stand-in
        // correction through the same Smoother), α_{k+1} = pα_k + (1 − p)φ/B.
        // Stable just below k_max·(1 + c)/(1 − c), unstable just above.
        let p = exp(-B * DT / J);
        let big = Actuator::new(1.0, 1e3).unwrap();
        for t in [0.0, 0.05, 0.1, 0.3] {
            let c = if t > 0.0 { exp(-DT / t) } else { 0.0 };
            let k_crit = B * (1.0 + p) * (1.0 + c) / ((1.0 - p) * (1.0 - c));
            for (factor, stable) in [(0.97, true), (1.03, false)] {
                let k = factor * k_crit;
                let mut s = Smoother::new(t).unwrap();
                let mut alpha: Real = 1.0;
                let mut peak_late: Real = 0.0;
                for step in 0..3000 {
                    let phi = s.apply(0.0, -k * alpha, true, DT, &big).torque;
                    alpha = p * alpha + (1.0 - p) * phi / B;
                    if step >= 2900 {
                        peak_late = peak_late.max(fabs(alpha));
                    }
                }
                assert_eq!(peak_late < 1.0, stable, "T = {t}, k = {k}: |α| {peak_late}");
            }
        }
        // The margin for Table 2's 0.1 s at 100 Hz: 20× the printed law's.
        let c = exp(-DT / 0.1);
        assert!(fabs((1.0 + c) / (1.0 - c) - 20.0) < 0.1);
    }

    #[test]
    fn smoothing_is_a_first_order_lag_of_the_static_law() {
        let mut c = table2(0.1);
        let x = Input {
            alpha: 4.0,
            tau: 1.0,
        };
        let nu_static = table2(0.0).step(x, DT).nu;
        let coef = exp(-DT / 0.1);
        for n in 1..=30 {
            let out = c.step(x, DT);
            assert_eq!(out.nu_static, nu_static);
            let want = nu_static * (1.0 - pow(coef, n));
            assert!(fabs(out.nu - want) < TOL, "step {n}: {} vs {want}", out.nu);
            assert!(fabs(out.torque - (1.0 + out.nu)) < TOL);
        }
        // smoothing = 0: ν_f = ν (the printed law, no state).
        let mut s = table2(0.0);
        let out = s.step(x, DT);
        assert_eq!(out.nu, out.nu_static);
        assert_eq!(s, {
            let mut fresh = table2(0.0);
            fresh.step(x, DT);
            fresh
        });
        // Reset: back to ν_f = 0.
        c.reset();
        assert_eq!(c, table2(0.1));
    }

    fn pow(x: Real, n: i32) -> Real {
        (0..n).fold(1.0, |acc, _| acc * x)
    }

    #[test]
    fn smoothed_missing_slip_never_increases_torque() {
        let mut c = table2(0.1);
        // Before any valid slip |φ| is held at 0.
        let out = c.step(
            Input {
                alpha: Real::NAN,
                tau: 1.0,
            },
            DT,
        );
        assert_eq!((out.torque, out.voltage), (0.0, 0.0));
        assert_ne!(out.flags & flags::MISSING_SLIP, 0);
        let mut last = Output::default();
        for _ in 0..50 {
            last = c.step(
                Input {
                    alpha: 3.0,
                    tau: 0.8,
                },
                DT,
            );
        }
        assert!(last.nu < 0.0 && last.torque > 0.0);
        let mut nu_f = last.nu;
        for (k, (alpha, tau)) in [
            (Real::NAN, 1.4),
            (Real::INFINITY, 1.4),
            (Real::NEG_INFINITY, -1.4),
            (Real::NAN, 0.2),
            (Real::NAN, 5.0),
        ]
        .into_iter()
        .cycle()
        .take(100)
        .enumerate()
        {
            let out = c.step(Input { alpha, tau }, DT);
            assert_ne!(out.flags & flags::MISSING_SLIP, 0);
            assert!(
                fabs(out.torque) <= fabs(last.torque),
                "{k}: {} > {}",
                out.torque,
                last.torque
            );
            // ν_f keeps converging to the held static ν (it never moves away).
            assert_eq!(out.nu_static, last.nu_static);
            assert!(fabs(out.nu - out.nu_static) <= fabs(nu_f - out.nu_static));
            nu_f = out.nu;
            assert!(out.voltage.is_finite() && fabs(out.voltage) <= 12.0);
        }
        // Valid again: the hold is released.
        let out = c.step(
            Input {
                alpha: 0.0,
                tau: 1.2,
            },
            DT,
        );
        assert_eq!(out.flags & flags::MISSING_SLIP, 0);
        assert!(out.torque > last.torque);
    }

    #[test]
    fn smoothed_bad_dt_and_missing_tau_keep_the_state() {
        let mut c = table2(0.1);
        for _ in 0..10 {
            c.step(
                Input {
                    alpha: 2.0,
                    tau: 0.5,
                },
                DT,
            );
        }
        let held = c;
        for dt in [0.0, -1.0, Real::NAN, Real::INFINITY] {
            let out = c.step(
                Input {
                    alpha: 5.0,
                    tau: 1.5,
                },
                dt,
            );
            assert_ne!(out.flags & flags::BAD_DT, 0);
            assert!(out.torque.is_finite());
            assert_eq!(out.nu, held.smoother.nu(), "ν_f not advanced");
            assert_eq!(c, held);
        }
        let out = c.step(
            Input {
                alpha: 5.0,
                tau: Real::NAN,
            },
            DT,
        );
        assert_eq!((out.torque, out.voltage), (0.0, 0.0));
        assert_ne!(out.flags & flags::MISSING_INPUT, 0);
        assert_eq!(c, held);
    }

    #[test]
    fn saturation_flags_the_applied_torque() {
        // A negative slip with a positive τ: the static ν adds to τ; φ = τ + ν_f is
        // clipped only once ν_f has grown.
        let mut c = table2(0.1);
        let x = Input {
            alpha: -20.0,
            tau: 1.0,
        };
        let first = c.step(x, DT);
        assert!(1.0 + first.nu_static > 1.404, "the static φ would saturate");
        assert_eq!(first.flags & flags::SATURATED, 0, "φ = {}", first.torque);
        let mut later = first;
        for _ in 0..50 {
            later = c.step(x, DT);
        }
        assert_ne!(later.flags & flags::SATURATED, 0);
        assert!(fabs(later.torque - 1.404) < TOL);
    }

    #[test]
    fn smoothing_config_errors_name_the_field() {
        let cfg = Config::new(Params::default()).unwrap();
        assert_eq!(cfg.smoothing(), 0.0);
        for bad in [-0.1, 10.5, Real::NAN, Real::INFINITY] {
            let e = cfg.with_smoothing(bad).unwrap_err();
            let field = match e {
                ConfigError::NotFinite { field } | ConfigError::OutOfRange { field, .. } => field,
                _ => "",
            };
            assert_eq!(field, "traction.smoothing", "{bad}");
            assert!(Smoother::new(bad).is_err());
        }
        let ok = cfg.with_smoothing(0.1).unwrap();
        assert_eq!(ok.smoothing(), 0.1);
        assert_eq!(ok.params(), cfg.params());
        assert_eq!(Smoother::new(0.1).unwrap().time_constant(), 0.1);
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

        /// With smoothing, any stream of inputs (missing slips, bad dt, extreme
        /// values): finite command within the limit; |ν_f| ≤ η·(largest |τ| so far);
        /// a missing slip never raises |φ| above the last valid one.
        #[test]
        fn smoothed_output_finite_within_limit(
            smoothing in prop_oneof![Just(0.0f64), 1e-6f64..10.0],
            eta in 0.0f64..100.0,
            steps in proptest::collection::vec(
                (prop_oneof![4 => finite(), 1 => Just(Real::NAN), 1 => Just(Real::INFINITY)],
                 finite(),
                 prop_oneof![6 => Just(0.01f64), 2 => 1e-6f64..1.0, 1 => Just(0.0), 1 => Just(f64::NAN)]),
                1..60),
        ) {
            let p = Params { eta: eta as Real, ..Params::default() };
            let mut c = TractionController::new(
                Config::new(p).unwrap().with_smoothing(smoothing as Real).unwrap());
            let limit = p.actuator.torque_limit();
            let (mut tau_max, mut last_valid): (Real, Real) = (0.0, 0.0);
            for (alpha, tau, dt) in steps {
                let dt = dt as Real;
                let out = c.step(Input { alpha, tau }, dt);
                prop_assert!(out.torque.is_finite() && out.voltage.is_finite());
                prop_assert!(fabs(out.voltage) <= p.actuator.voltage_limit);
                prop_assert!(fabs(out.torque) <= limit);
                prop_assert!(out.nu.is_finite() && out.nu_static.is_finite() && out.w.is_finite());
                tau_max = tau_max.max(fabs(clamp_sym(tau, limit)));
                prop_assert!(fabs(out.nu) <= p.eta * tau_max * (1.0 + 1e-6) + 1e-30);
                if alpha.is_finite() {
                    if flags::dt_ok(dt) {
                        last_valid = fabs(out.torque);
                    }
                } else {
                    prop_assert!(fabs(out.torque) <= last_valid);
                }
            }
        }
    }
}
