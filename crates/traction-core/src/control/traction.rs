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
//!   (DESIGN.md 3.8), kept apart from the plant's inertia: only ε·Ĵ_s matters, and
//!   the derived law below does not depend on it (by default Ĵ_s = the wheel's Ĵ,
//!   which only scales the diagnostic w).
//!
//! ## The scale from the robot: the engagement slip α*
//! `w` enters eq. 49 only through `3w/ε = 3α(1 − e^{−a|α|})/(ε·Ĵ_s)`: only `ε·Ĵ_s`
//! and `a` matter, and both are slip scales. With `a = 1/α*` and
//! `ε·Ĵ_s = 3(1 − e^{−1})·α*` ([`ENGAGEMENT_LAYER`]) the law is dimensionless in
//! `x = α/α*`:
//!
//! `ν = −η|τ|·tanh(x(1 − e^{−|x|})/(1 − e^{−1}))`,
//!
//! which cuts 10 % of τ at x ≈ 0.27, 50 % at x ≈ 0.69 and 76 % (tanh 1) at x = 1:
//! α* is the slip at which the controller takes over. The force of a tyre peaks at
//! a slip ratio κ_p, i.e. at `α ≈ κ_p·|ω|` while the wheel rolls at about the
//! reference speed, so the default scales α* with the reference,
//! `α* = max(κ*·|ω_ref|, α*_min)`. `engagement_ratio` κ* = 0.1 sits below the peak
//! slip of most surfaces (Burckhardt's friction curves, as tabulated by Kiencke &
//! Nielsen, *Automotive Control Systems*, 2005, peak at κ ≈ 0.17 on dry asphalt, 0.16
//! dry concrete, 0.13 wet asphalt, 0.06 snow; the shipped Magic Formulas: 0.2 robot 2's
//! rubber on concrete, 0.44 carpet, 0.52 sand), so that the slip is held on the
//! rising, stable side of the curve; docs/control.md has the sweep behind it. Its
//! floor `α*_min` (`engagement_floor` = 0) is the larger of
//! * the wheel's speed resolution, one encoder count per sample `2π/(N·T)`: a slip
//!   the sensor cannot resolve cannot be controlled, and
//! * the slip at which the law's steepest slope, `MAX_SLOPE·η·|τ|_max/α*`
//!   ([`MAX_SLOPE`]), uses half ([`MARGIN_SHARE`]) of the sampled loop's gain
//!   margin ([`sampled_gain_margin`], next section): at the floor the linearised
//!   sampled loop keeps a gain margin of 2.
//!
//! Setting `slip_inertia`, `decay_rate` and `epsilon` (all three > 0) gives the
//! law as printed with those constants (Table 2's calibration,
//! `python/traction/scenarios/table2.toml`); each one left at 0 is derived (Ĵ_s =
//! the wheel's Ĵ, `a = 1/α*`, `ε = 3(1 − e^{−1})α*/Ĵ_s`).
//!
//! ## Peak seeking (`peak_seeking`)
//! The speed filter's disturbance d̂ is the load on the wheel: the traction torque
//! is `−Ĵ·d̂` (plus the wheel's friction). Its slope against α̂ is the slope of
//! the force–slip curve at the operating point. With `peak_seeking` the
//! engagement slip is `m·α*`, and `ln m` follows the sign of that slope:
//!
//! * α̂ and −d̂ are low-passed over 0.05 s (the encoder's sample-to-sample noise
//!   removed), their means taken over `seek_window` T_s, and the slope is the
//!   ratio of the exponentially weighted covariance and variance of the
//!   deviations (same window);
//! * the normalised slope `e = slope·α*/|mean load|` (the elasticity of the load
//!   torque with respect to the slip) moves `ln m` by `seek_rate·dt·clamp(e, ±1)`:
//!   at most `seek_rate` per second, and `m` stays in `[1/seek_range, seek_range]`;
//! * the update is frozen unless the controller is engaged (the static ν cuts at
//!   least 10 % of |τ|: the operating point is where the slip is limited) and the
//!   slope is excited (the deviations of α̂ spread by at least 0.1·α*: natural
//!   excitation — the loss of traction itself, the robot's motion, the surface;
//!   no dither is injected, so peak seeking adds no command activity of its own),
//!   and while d̂ is missing.
//!
//! It is an extremum-seeking update on closed-loop data: the correlation of slip
//! and force includes the loop's own response to a changing load (a robot rocking on
//! a tether), so the slope it sees is not the static curve's. The bounds on rate
//! and range keep a wrong estimate from going far. docs/control.md has what it
//! finds on the shipped surfaces.
//!
//! ## The neighbourhood (eq. 50–51)
//! Outside `α_b = sqrt(Ĵ_s·ε·|τ|·c(η) / B)` (η ≥ 1; [`TractionController::neighbourhood_bound`],
//! `c(η) = max_x x(1 − η tanh 3x)`, [`residual_constant`]) `V = α²/2` decreases on the
//! model `α̇ = −(B/J)α + (1/J)(1 − g(α))φ`, for any `a` (the bound uses `1 − g ≤ 1`)
//! and so for the derived law with `Ĵ_s·ε = 3(1 − e^{−1})α*`. The thesis's eq. 51,
//! `(B̂/Ĵ)α² ≤ ε/4`, is this result with c replaced by 1/4, |τ| by 1 and Ĵ_s = Ĵ
//! ([`thesis_neighbourhood_bound`]). The derivation, and the η < 1 case, are in
//! docs/control.md ("The neighbourhood of eq. 50–51").
//!
//! ## Sampled implementation: the low-pass on ν (`smoothing`)
//! The law is static and designed in continuous time. Sampled with a zero-order hold
//! on a wheel whose time constant J/B is a few samples, its slope −dν/dα at a steady
//! slip exceeds the sampled loop's gain margin `B(1 + p)/(1 − p)` (p = e^{−B·dt/J})
//! and the loop limit-cycles at half the sample rate. A first-order low-pass on ν,
//! `ν_f = c·ν_f + (1 − c)·ν`, `c = exp(−dt/T_ν)`, `φ = τ + ν_f` ([`Smoother`]), keeps
//! the static equilibrium (unit DC gain) and multiplies the gain margin by
//! `(1 + c)/(1 − c)` (Jury's test; 20× for T_ν = 0.1 s at 100 Hz). Derivation and
//! numbers: docs/control.md ("Sampled implementation").
//!
//! With `release` T_r > T_ν the filter follows a *shrinking* cut |ν| with `exp(−dt/T_r)`
//! instead (cut fast, give the torque back slowly, as an automotive TCS does): a
//! robot rocking on its load (a tether, a bump) makes α̂, and with it the static ν,
//! oscillate; the slow release holds the cut through the oscillation instead of
//! following it, which is most of the command's activity (docs/control.md, "What
//! limits chatter"). Both directions have unit DC gain, so the equilibria and the
//! neighbourhood are the static law's.
//!
//! While the slip is missing the filter keeps running towards the last valid ν
//! (held), and `|φ|` is at most the last applied `|φ|` with a valid slip, so
//! losing the estimate never raises the torque.
use super::actuator::Actuator;
use crate::error::{check_range, ConfigError};
use crate::flags;
use crate::math::{clamp_sym, exp, fabs, ln, sqrt, tanh};
use crate::wheel::Wheel;
use crate::{Dt, Real};

/// `3(1 − e^{−1})`: with `a = 1/α*` and `ε·Ĵ_s = ENGAGEMENT_LAYER·α*` the argument of
/// eq. 49 is `3w/ε = x(1 − e^{−|x|})/(1 − e^{−1})`, `x = α/α*` (1 at `α = α*`).
#[allow(clippy::excessive_precision)] // f64's digits; f32 rounds them
pub const ENGAGEMENT_LAYER: Real = 1.896_361_676_485_673;

/// An upper bound of `max_x sech²(f(x))·f′(x)`, `f(x) = x(1 − e^{−|x|})/(1 − e^{−1})`
/// (1.0333 at x ≈ 0.598): the derived law's steepest slope is
/// `|dν/dα| ≤ MAX_SLOPE·η|τ|/α*`.
pub const MAX_SLOPE: Real = 1.034;

/// The share of the sampled loop's gain margin ([`sampled_gain_margin`]) that the
/// derived floor of α* leaves to the law's steepest slope.
pub const MARGIN_SHARE: Real = 0.5;

/// Smallest engagement slip α* [rad/s] (a guard against dividing by zero).
pub const MIN_ENGAGEMENT: Real = 1e-3;

/// Peak seeking: time constant of the low-pass on α̂ and d̂ before the slope
/// \[s\] (removes the encoder's sample-to-sample noise).
pub const SEEK_FILTER: Real = 0.05;
/// Peak seeking adapts only while the deviations of α̂ spread by at least this
/// share of α* (excitation).
pub const SEEK_EXCITATION: Real = 0.1;
/// Peak seeking adapts only while the static ν cuts at least this share of |τ|
/// (engaged).
pub const SEEK_ENGAGED: Real = 0.1;

/// Parameters of the slip-velocity traction controller.
///
/// Defaults: the law scaled by the engagement slip α* = max(0.1·|ω_ref|, α*_min)
/// (module docs), η = 1 (cancels the tracker), a low-pass on ν that cuts in 0.1 s and
/// gives the torque back in 2 s, no peak seeking. Table 2's calibration (ε = 5,
/// a = 0.2, Ĵ_s = 1, a symmetric 0.1 s low-pass: [`SlipVelocityParams::table2`]) is set
/// explicitly in `python/traction/scenarios/table2.toml`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct SlipVelocityParams {
    /// Slip-scaling inertia Ĵ_s of w = (α/Ĵ_s)(1 − g) (eq. 47) [kg·m²], [0, 1000]:
    /// a tuning scale (w depends on ε·Ĵ_s only, so Ĵ_s sets the scale of ε);
    /// 0 = the wheel's inertia Ĵ (`wheel.inertia`). Default 0 (Table 2: 1).
    pub slip_inertia: Real,
    /// Decay rate a of g(α) = exp(−a|α|) (eq. 40) [s/rad], [0, 1000]; 0 = 1/α*. Table 2
    /// prints a = −0.2; g must stay in (0, 1] (eq. 39), so the sign is the exponent's
    /// and the rate is entered positive. Default 0 (Table 2: 0.2).
    pub decay_rate: Real,
    /// Boundary layer ε of tanh(3w/ε) (eq. 49), in the units of w [rad/(s·kg·m²)],
    /// [0, 1e6]; 0 = 3(1 − e^{−1})·α*/Ĵ_s (3w/ε = 1 at α = α* with a = 1/α*).
    /// Default 0 (Table 2: 1–5).
    pub epsilon: Real,
    /// Relative robust gain η [-], [0, 100]: the correction saturates at η·|τ| (η = 1
    /// cancels the tracker's command at large slip, Sec. 4.3). Default 1.
    pub eta: Real,
    /// Time constant T_ν of the first-order low-pass on ν before φ = τ + ν \[s\],
    /// [0, 10]; 0 = the static law as printed, which limit-cycles at half the sample
    /// rate on a light wheel (module docs). Default 0.1 (Table 2's).
    pub smoothing: Real,
    /// Release time constant T_r of the low-pass on ν \[s\], [0, 10]: the filter
    /// follows a growing cut |ν| with `smoothing` T_ν and a shrinking one with T_r
    /// (cut fast, give the torque back slowly; module docs); 0 = T_ν (symmetric).
    /// Default 2 (Table 2: 0).
    pub release: Real,
    /// Engagement slip ratio κ* [-], (0, 1]: the engagement slip is
    /// α* = max(κ*·|ω_ref|, α*_min), the slip at which 3w/ε = 1 (76 % of τ cut) with
    /// the derived a and ε. Default 0.1 (below a tyre's peak slip ratio, module docs).
    pub engagement_ratio: Real,
    /// Floor α*_min of the engagement slip [rad/s], [0, 1000]; 0 = derived: the
    /// larger of one encoder count per sample 2π/(N·T) and the slip at which the
    /// law's steepest slope uses half the sampled loop's gain margin (module docs).
    /// Default 0.
    pub engagement_floor: Real,
    /// Peak seeking: adapt the engagement slip so that the slope of the traction
    /// force against the slip (d̂ against α̂) goes to zero (module docs). Default `false`.
    pub peak_seeking: bool,
    /// Peak seeking's largest rate of ln α* [1/s], (0, 100]. Default 0.3.
    pub seek_rate: Real,
    /// Peak seeking's window T_s: the mean and the slope of α̂ and d̂ are
    /// exponentially weighted over T_s \[s\], [0.01, 100]. Default 1.
    pub seek_window: Real,
    /// Peak seeking's range [-], [1, 1000]: the engagement slip stays within
    /// [1/range, range] × its value without peak seeking. Default 4.
    pub seek_range: Real,
}

impl Default for SlipVelocityParams {
    fn default() -> Self {
        Self {
            slip_inertia: 0.0,
            decay_rate: 0.0,
            epsilon: 0.0,
            eta: 1.0,
            smoothing: 0.1,
            release: 2.0,
            engagement_ratio: 0.1,
            engagement_floor: 0.0,
            peak_seeking: false,
            seek_rate: 0.3,
            seek_window: 1.0,
            seek_range: 4.0,
        }
    }
}

/// Largest accepted `smoothing` T_ν \[s\].
pub const MAX_SMOOTHING: f64 = 10.0;

impl SlipVelocityParams {
    /// Table 2's calibration of the thesis's rig (experiment 5: ε = 5, η = 1,
    /// a = 0.2, Ĵ_s = 1 kg·m², a 0.1 s low-pass; `python/traction/scenarios/table2.toml`).
    pub fn table2() -> Self {
        Self {
            slip_inertia: 1.0,
            decay_rate: 0.2,
            epsilon: 5.0,
            eta: 1.0,
            smoothing: 0.1,
            release: 0.0,
            ..Self::default()
        }
    }

    /// Check every field's range.
    ///
    /// # Bad input
    /// A non-finite or out-of-range field is an error naming it (`slip_velocity.<field>`;
    /// in particular a negative `slip_velocity.decay_rate`, see the module docs).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_range("slip_velocity.slip_inertia", self.slip_inertia, 0.0, 1e3)?;
        check_range("slip_velocity.decay_rate", self.decay_rate, 0.0, 1e3)?;
        check_range("slip_velocity.epsilon", self.epsilon, 0.0, 1e6)?;
        check_range("slip_velocity.eta", self.eta, 0.0, 100.0)?;
        check_range(
            "slip_velocity.smoothing",
            self.smoothing,
            0.0,
            MAX_SMOOTHING,
        )?;
        check_range("slip_velocity.release", self.release, 0.0, MAX_SMOOTHING)?;
        check_range(
            "slip_velocity.engagement_ratio",
            self.engagement_ratio,
            f64::MIN_POSITIVE,
            1.0,
        )?;
        check_range(
            "slip_velocity.engagement_floor",
            self.engagement_floor,
            0.0,
            1e3,
        )?;
        check_range(
            "slip_velocity.seek_rate",
            self.seek_rate,
            f64::MIN_POSITIVE,
            100.0,
        )?;
        check_range("slip_velocity.seek_window", self.seek_window, 0.01, 100.0)?;
        check_range("slip_velocity.seek_range", self.seek_range, 1.0, 1e3)?;
        Ok(())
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
/// and uses the saturation constant 1/4; see
/// [`TractionController::neighbourhood_bound`] for the bound of the tanh law.
/// `inf` for `damping <= 0`.
pub fn thesis_neighbourhood_bound(epsilon: Real, inertia: Real, damping: Real) -> Real {
    if damping > 0.0 {
        sqrt(epsilon * inertia / (4.0 * damping))
    } else {
        Real::INFINITY
    }
}

/// The largest slope `k = −dν/dα` [N·m per rad/s] at which the sampled slip loop with
/// the low-pass on ν is still stable (Jury's test, docs/control.md "Sampled
/// implementation"): `B(1 + p)/(1 − p)·(1 + c)/(1 − c)` with `p = exp(−B·T/J)`,
/// `c = exp(−T/T_ν)` for the wheel's model (J, B) at its nominal sample period T
/// (`smoothing` T_ν = 0: the first factor alone; B → 0: 2J/T).
pub fn sampled_gain_margin(wheel: &Wheel, smoothing: Real) -> Real {
    let (j, b, t) = (wheel.inertia(), wheel.damping(), wheel.sample_period());
    let x = b * t / j;
    let wheel_part = if x > 1e-6 {
        let p = exp(-x);
        b * (1.0 + p) / (1.0 - p)
    } else {
        2.0 * j / t
    };
    let lag = if smoothing > 0.0 {
        let c = exp(-t / smoothing);
        (1.0 + c) / (1.0 - c)
    } else {
        1.0
    };
    wheel_part * lag
}

/// The derived floor α*_min of the engagement slip [rad/s] (`engagement_floor` = 0):
/// the larger of the wheel's speed resolution, one encoder count per sample
/// `2π/(N·T)` (0 without an encoder), and the slip at which the derived law's
/// steepest slope `MAX_SLOPE·η·K·u_max/α*` is [`MARGIN_SHARE`] of
/// [`sampled_gain_margin`]; at least [`MIN_ENGAGEMENT`].
pub fn derived_engagement_floor(p: &SlipVelocityParams, wheel: &Wheel) -> Real {
    let resolution = match wheel.rad_per_count() {
        Some(q) => q / wheel.sample_period(),
        None => 0.0,
    };
    let torque_limit = wheel.torque_per_volt() * wheel.voltage_limit();
    let margin = sampled_gain_margin(wheel, p.smoothing);
    let stability = MAX_SLOPE * p.eta * torque_limit / (MARGIN_SHARE * margin);
    let f = if resolution > stability {
        resolution
    } else {
        stability
    };
    if f > MIN_ENGAGEMENT {
        f
    } else {
        MIN_ENGAGEMENT
    }
}

/// One sample of a traction controller's inputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Input {
    /// Wheel slip velocity α = ω − v/r [rad/s] (eq. 38); NaN/inf = missing.
    pub alpha: Real,
    /// Tracker torque τ [N·m] (eq. 34), before this controller.
    pub tau: Real,
    /// Reference wheel speed ω_ref [rad/s]: the scale of the engagement slip
    /// (`α* = max(κ*·|ω_ref|, α*_min)`); NaN/inf = 0 (α* at its floor).
    pub omega_ref: Real,
    /// The speed filter's disturbance d̂ [rad/s²] (the traction torque is −Ĵ·d̂),
    /// for peak seeking; NaN/inf = missing (peak seeking holds).
    pub disturbance: Real,
}

/// Applied command and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Output {
    /// Traction correction ν [N·m] summed with τ: the low-passed ν_f (the static law
    /// of eq. 49 itself when `smoothing` = 0).
    pub nu: Real,
    /// ν of the static law (eq. 49) at this sample, before the low-pass (the held
    /// value while the slip is missing) [N·m].
    pub nu_static: Real,
    /// Applied torque φ = τ + ν [N·m] (eq. 42), within the actuator limit.
    pub torque: Real,
    /// Voltage for φ \[V\], within `±voltage_limit`.
    pub voltage: Real,
    /// Control variable w [rad/(s·kg·m²)] (eq. 47).
    pub w: Real,
    /// Absolute robust gain η_abs = η·|τ| [N·m].
    pub eta_abs: Real,
    /// Engagement slip α* of this sample, peak seeking's factor included [rad/s]
    /// (the last one when τ is missing).
    pub engagement: Real,
    /// Diagnostic flags ([`crate::flags`]).
    pub flags: u32,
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

/// The sampled-loop remedy of the module docs, shared by both traction
/// controllers: a first-order low-pass on a torque correction ν before it is
/// summed with the tracker torque τ, with the missing-slip hold on the applied
/// torque.
///
/// Per sample ([`Smoother::apply`]): `ν_f = c·ν_f + (1 − c)·ν`, `c = exp(−dt/T_ν)`
/// (T_ν = 0: ν_f = ν, no state), `φ = τ + ν_f` clipped at the actuator; while the
/// slip is missing `|φ| ≤` the last applied `|φ|` with a valid slip (0 before the
/// first).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoother {
    time_constant: Real,
    release: Real,
    nu: Real,
    last_torque: Real,
}

impl Smoother {
    /// A smoother at rest (ν_f = 0, held |φ| = 0) with time constant
    /// `time_constant` T_ν \[s\], [0, [`MAX_SMOOTHING`]] (0 = pass ν through).
    ///
    /// # Bad input
    /// NaN/inf or out of range: an error naming `smoothing`.
    pub fn new(time_constant: Real) -> Result<Self, ConfigError> {
        check_range("smoothing", time_constant, 0.0, MAX_SMOOTHING)?;
        Ok(Smoother {
            time_constant,
            release: time_constant,
            nu: 0.0,
            last_torque: 0.0,
        })
    }

    /// A smoother whose low-pass follows a shrinking |ν| with the time constant
    /// `release` T_r \[s\], [0, [`MAX_SMOOTHING`]] (0 = `time_constant`), a growing
    /// one with `time_constant` T_ν.
    ///
    /// # Bad input
    /// NaN/inf or out of range: an error naming `smoothing` or `release`.
    pub fn with_release(time_constant: Real, release: Real) -> Result<Self, ConfigError> {
        check_range("release", release, 0.0, MAX_SMOOTHING)?;
        let mut s = Self::new(time_constant)?;
        if release > 0.0 {
            s.release = release;
        }
        Ok(s)
    }

    /// The time constant T_ν \[s\].
    pub fn time_constant(&self) -> Real {
        self.time_constant
    }

    /// The low-passed correction ν_f [N·m] (0 while T_ν = 0).
    pub fn nu(&self) -> Real {
        self.nu
    }

    /// Low-pass `nu` [N·m], add it to `tau` [N·m] and command the sum through
    /// `actuator`. `slip_valid = false` (the slip estimate is missing, `nu` is the
    /// held one): `|φ|` at most the last valid `|φ|`.
    ///
    /// # Bad input
    /// A non-finite `nu` does not advance ν_f. A NaN `tau` gives zero torque,
    /// `saturated`. The torque and voltage are always finite and within the limits.
    #[inline]
    pub fn apply(
        &mut self,
        tau: Real,
        nu: Real,
        slip_valid: bool,
        dt: Dt,
        actuator: &Actuator,
    ) -> Smoothed {
        let nu_f = if self.time_constant > 0.0 {
            if nu.is_finite() {
                // Cut with T_ν, give the torque back with T_r (module docs).
                let t = if fabs(nu) < fabs(self.nu) {
                    self.release
                } else {
                    self.time_constant
                };
                let c = exp(-dt.get() / t);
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
        if slip_valid {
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

/// Peak seeking's state (module docs): the low-passed α̂ and load, their means,
/// variance and covariance, and the adaptation `ln m` of the engagement slip.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Seeker {
    ln_m: Real,
    alpha: Real,
    load: Real,
    mean_alpha: Real,
    mean_load: Real,
    var_alpha: Real,
    cov: Real,
    started: bool,
}

/// The slip-velocity traction controller: the last valid ν and w (the missing-slip
/// hold), the low-pass on ν ([`Smoother`]) and peak seeking's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TractionController {
    p: SlipVelocityParams,
    actuator: Actuator,
    /// c(max(η, 1)) of [`residual_constant`] (a golden-section search: computed
    /// once here, not at every [`Self::neighbourhood_bound`]).
    residual: Real,
    /// Ĵ_s [kg·m²] (the wheel's Ĵ when `slip_inertia` = 0).
    slip_inertia: Real,
    /// α*_min [rad/s] (`engagement_floor`, or [`derived_engagement_floor`]).
    floor: Real,
    /// ln(`seek_range`).
    ln_range: Real,
    /// α* of the last step [rad/s].
    engagement: Real,
    held_nu: Real,
    held_w: Real,
    smoother: Smoother,
    seeker: Seeker,
}

impl TractionController {
    /// A controller whose hold is at zero torque and whose low-pass is at ν_f = 0.
    ///
    /// # Bad input
    /// See [`SlipVelocityParams::validate`]; the wheel must be drivable
    /// ([`Actuator::new`]).
    pub fn new(p: &SlipVelocityParams, wheel: &Wheel) -> Result<Self, ConfigError> {
        p.validate()?;
        let floor = if p.engagement_floor > 0.0 {
            p.engagement_floor
        } else {
            derived_engagement_floor(p, wheel)
        };
        Ok(Self {
            p: *p,
            actuator: Actuator::new(wheel)?,
            residual: residual_constant(p.eta),
            slip_inertia: if p.slip_inertia > 0.0 {
                p.slip_inertia
            } else {
                wheel.inertia()
            },
            floor,
            ln_range: ln(p.seek_range),
            engagement: floor,
            held_nu: 0.0,
            held_w: 0.0,
            smoother: Smoother::with_release(p.smoothing, p.release)?,
            seeker: Seeker::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SlipVelocityParams {
        &self.p
    }

    /// The low-passed correction ν_f [N·m].
    pub fn smoothed_nu(&self) -> Real {
        self.smoother.nu()
    }

    /// The slip-scaling inertia Ĵ_s in use [kg·m²].
    pub fn slip_inertia(&self) -> Real {
        self.slip_inertia
    }

    /// The floor α*_min of the engagement slip [rad/s].
    pub fn engagement_floor(&self) -> Real {
        self.floor
    }

    /// The engagement slip α* of the last step [rad/s] (its floor before the first).
    pub fn engagement(&self) -> Real {
        self.engagement
    }

    /// Peak seeking's factor m on the engagement slip [-] (1 without peak seeking).
    pub fn seek_factor(&self) -> Real {
        exp(self.seeker.ln_m)
    }

    /// The engagement slip for the reference speed `omega_ref` [rad/s] with peak
    /// seeking's current factor: `max(m·max(κ*·|ω_ref|, α*_min), α*_min)`
    /// (NaN/inf `omega_ref`: 0).
    pub fn engagement_at(&self, omega_ref: Real) -> Real {
        let speed = if omega_ref.is_finite() {
            fabs(omega_ref)
        } else {
            0.0
        };
        let raw = self.p.engagement_ratio * speed;
        let base = if raw > self.floor { raw } else { self.floor };
        let a = exp(self.seeker.ln_m) * base;
        // Peak seeking may lower α* toward its floor, never below it (and an
        // absurd reference does not overflow it).
        if a > self.floor {
            clamp_sym(a, Real::MAX)
        } else {
            self.floor
        }
    }

    /// ε·Ĵ_s of eq. 49 at the engagement slip `engagement` [rad/s]: `epsilon·Ĵ_s`, or
    /// 3(1 − e^{−1})·α* when `epsilon` = 0 [rad/s].
    pub fn layer_at(&self, engagement: Real) -> Real {
        if self.p.epsilon > 0.0 {
            self.p.epsilon * self.slip_inertia
        } else {
            ENGAGEMENT_LAYER * engagement
        }
    }

    /// Radius [rad/s] of the slip neighbourhood outside which `V = α²/2` decreases
    /// (module docs), at the last step's engagement slip: see
    /// [`Self::neighbourhood_bound_at`].
    pub fn neighbourhood_bound(&self, tracker_torque: Real, damping: Real) -> Real {
        self.neighbourhood_bound_at(tracker_torque, damping, self.engagement)
    }

    /// Radius [rad/s] of the slip neighbourhood outside which `V = α²/2` decreases
    /// (module docs): `sqrt(Ĵ_s·ε·|τ|·c(η) / B)` for η ≥ 1, the positive root of
    /// `Bα² = (1 − η)|τ||α| + η|τ|Ĵ_s·ε·c(1)` for η < 1, with `Ĵ_s·ε` at the
    /// engagement slip `engagement` [rad/s] ([`Self::layer_at`]).
    ///
    /// `tracker_torque` [N·m]: bound on |τ| (e.g. the actuator's torque limit);
    /// `damping` [N·m·s/rad]: the α-model's damping B. Returns `inf` for
    /// `damping <= 0` or non-finite arguments; 0 when τ = 0.
    pub fn neighbourhood_bound_at(
        &self,
        tracker_torque: Real,
        damping: Real,
        engagement: Real,
    ) -> Real {
        let tau = fabs(tracker_torque);
        if !(damping > 0.0 && tau.is_finite() && damping.is_finite() && engagement.is_finite()) {
            return Real::INFINITY;
        }
        let p = &self.p;
        let scale = self.layer_at(engagement) * tau;
        // `residual` = c(η) for η ≥ 1 and c(1) for η < 1 (residual_constant clamps).
        if p.eta >= 1.0 {
            sqrt(scale * self.residual / damping)
        } else {
            let lin = (1.0 - p.eta) * tau;
            let c = self.residual;
            (lin + sqrt(lin * lin + 4.0 * damping * p.eta * scale * c)) / (2.0 * damping)
        }
    }

    /// Combine the tracker torque with the traction correction for one sample:
    /// the engagement slip α*, ν of the static law (eq. 49) with its scales, low-passed
    /// with `smoothing` T_ν, φ = τ + ν (eq. 42), then peak seeking's update.
    ///
    /// # Bad input
    /// * non-finite `alpha`: [`flags::MISSING_SLIP`]; the static ν is the last valid
    ///   one (the low-pass keeps running towards it) and `|φ|` is at most the last
    ///   valid `|φ|` (0 before the first): no torque increase. Peak seeking holds.
    /// * non-finite `tau`: [`flags::MISSING_INPUT`]; zero torque, state unchanged.
    /// * non-finite `omega_ref`: α* at its floor; non-finite `disturbance`: peak
    ///   seeking holds.
    /// * φ beyond the actuator: clipped, [`flags::SATURATED`]. The torque and voltage
    ///   are always finite and within the limits.
    #[inline]
    pub fn step(&mut self, input: Input, dt: Dt) -> Output {
        if !input.tau.is_finite() {
            return Output {
                flags: flags::MISSING_INPUT,
                engagement: self.engagement,
                ..Output::default()
            };
        }
        let mut fl = 0;
        // η is relative to what the actuator can actually deliver.
        let tau = clamp_sym(input.tau, self.actuator.torque_limit());
        let p = &self.p;
        let eta_abs = p.eta * fabs(tau);
        let engagement = self.engagement_at(input.omega_ref);
        let (nu, w, valid) = if input.alpha.is_finite() {
            let a = if p.decay_rate > 0.0 {
                p.decay_rate
            } else {
                1.0 / engagement
            };
            // Eq. 47 is evaluated as α(1 − g)/Ĵ_s: α/Ĵ_s first overflows to ±inf for
            // a tiny Ĵ_s, and inf·(1 − g) is NaN when g rounds to 1 (found by fuzzing).
            let g = traction_mapping(a, input.alpha); // eq. 40
            let z = input.alpha * (1.0 - g);
            let w = z / self.slip_inertia; // eq. 47
            let arg = if p.epsilon > 0.0 {
                3.0 * w / p.epsilon
            } else {
                // ε = 3(1 − e^{−1})α*/Ĵ_s: Ĵ_s cancels, 3w/ε = x(1 − g)/(1 − e^{−1})
                // (w may overflow where z does not; z/α* is never NaN).
                (z / engagement) * (3.0 / ENGAGEMENT_LAYER)
            };
            let nu = -eta_abs * tanh(arg); // eq. 49
            (nu, w, true)
        } else {
            fl |= flags::MISSING_SLIP;
            (self.held_nu, self.held_w, false)
        };
        // φ = τ + ν_f (eq. 42), clipped; the missing-slip hold on |φ|.
        let out = self.smoother.apply(tau, nu, valid, dt, &self.actuator);
        if out.saturated {
            fl |= flags::SATURATED;
        }
        if valid {
            self.held_nu = nu;
            self.held_w = w;
            if self.p.peak_seeking {
                let engaged = eta_abs > 0.0 && fabs(nu) >= SEEK_ENGAGED * eta_abs;
                // d̂ is the load's deceleration: the traction torque is −Ĵ·d̂.
                self.seek(input.alpha, -input.disturbance, engagement, engaged, dt);
            }
        }
        self.engagement = engagement;
        Output {
            nu: out.nu,
            nu_static: nu,
            torque: out.torque,
            voltage: out.voltage,
            // Clipped here, not in the state: only this diagnostic reads it.
            w: clamp_sym(w, Real::MAX),
            eta_abs,
            engagement,
            flags: fl,
        }
    }

    /// One step of peak seeking (module docs) on a valid slip `alpha` [rad/s] and
    /// load `load` = −d̂ [rad/s²] at the engagement slip `engagement` [rad/s].
    fn seek(&mut self, alpha: Real, load: Real, engagement: Real, engaged: bool, dt: Dt) {
        if !load.is_finite() {
            return;
        }
        let window = self.p.seek_window;
        let (cf, cs) = (exp(-dt.get() / SEEK_FILTER), exp(-dt.get() / window));
        let s = &mut self.seeker;
        if !s.started {
            (s.alpha, s.load, s.mean_alpha, s.mean_load) = (alpha, load, alpha, load);
            s.started = true;
        }
        s.alpha = cf * s.alpha + (1.0 - cf) * alpha;
        s.load = cf * s.load + (1.0 - cf) * load;
        s.mean_alpha = cs * s.mean_alpha + (1.0 - cs) * s.alpha;
        s.mean_load = cs * s.mean_load + (1.0 - cs) * s.load;
        let (da, dl) = (s.alpha - s.mean_alpha, s.load - s.mean_load);
        s.var_alpha = cs * s.var_alpha + (1.0 - cs) * da * da;
        s.cov = cs * s.cov + (1.0 - cs) * da * dl;
        if ![s.var_alpha, s.cov, s.mean_alpha, s.mean_load]
            .iter()
            .all(|x| x.is_finite())
        {
            // An absurd sample overflowed the statistics: start them again (ln m kept).
            *s = Seeker {
                ln_m: s.ln_m,
                ..Seeker::default()
            };
            return;
        }
        let spread = SEEK_EXCITATION * engagement;
        let level = fabs(s.mean_load);
        if engaged && s.var_alpha > spread * spread && level > 0.0 {
            // The elasticity of the load torque with respect to the slip at α*.
            let e = s.cov / s.var_alpha * engagement / level;
            let step = self.p.seek_rate * dt.get() * clamp_sym(e, 1.0);
            s.ln_m = clamp_sym(s.ln_m + step, self.ln_range);
        }
    }
}
#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use proptest::prelude::*;

    use crate::control::actuator::Actuator;
    use crate::math::PI;
    use crate::wheel::WheelParams;

    /// The thesis's wheel (the wheel's defaults): J = 1e-3 kg·m², B = 0.0406 N·m·s/rad,
    /// K = 0.117 N·m/V, 12 V, 4096 counts, 100 Hz.
    fn rig() -> Wheel {
        Wheel::new(&WheelParams::default()).unwrap()
    }

    /// The static law (no low-pass) on the rig's wheel.
    fn controller(p: SlipVelocityParams) -> TractionController {
        TractionController::new(
            &SlipVelocityParams {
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

    /// Table 2's explicit calibration (the law as printed with its constants).
    fn base() -> SlipVelocityParams {
        SlipVelocityParams::table2()
    }

    /// An input with only the slip and the tracker torque (ω_ref = 0, d̂ = 0).
    fn inp(alpha: Real, tau: Real) -> Input {
        Input {
            alpha,
            tau,
            ..Input::default()
        }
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
        let b0 = SlipVelocityParams {
            slip_inertia: 0.1,
            ..base()
        };
        let cfg = controller(b0);
        // η = 1: sqrt(Ĵ_s |τ| c ε / B); with |τ| = 1 N·m, Ĵ_s = Ĵ and c → 1/4 it is eq. 51.
        let b = cfg.neighbourhood_bound(1.0, 0.12);
        assert!(fabs(b - sqrt(0.1 * 5.0 * residual_constant(1.0) / 0.12)) < 1e-6);
        assert!(fabs(b / a - sqrt(4.0 * residual_constant(1.0))) < 1e-5);
        // Grows with ε and |τ| (Table 2's trend: α_ss grows with ε), shrinks with η.
        let wide = controller(SlipVelocityParams {
            epsilon: 10.0,
            ..b0
        });
        assert!(wide.neighbourhood_bound(1.0, 0.12) > b);
        assert!(cfg.neighbourhood_bound(2.0, 0.12) > b);
        let strong = controller(SlipVelocityParams { eta: 1.2, ..b0 });
        assert!(strong.neighbourhood_bound(1.0, 0.12) < b);
        // η = 0: the open-loop equilibrium of eq. 41 with g → 0, |τ|/B.
        let off = controller(SlipVelocityParams { eta: 0.0, ..b0 });
        assert!(fabs(off.neighbourhood_bound(0.6, 0.12) - 5.0) < 1e-4);
        assert_eq!(cfg.neighbourhood_bound(0.0, 0.12), 0.0);
        assert_eq!(cfg.neighbourhood_bound(1.0, 0.0), Real::INFINITY);
    }

    #[test]
    fn bound_is_tight_when_g_vanishes() {
        // With a large decay rate, z = α(1 − g) ≈ α, and V̇ > 0 must occur within
        // the bound: the bound is not vacuous (within a factor 2 of the true edge).
        let p = SlipVelocityParams {
            decay_rate: 100.0,
            slip_inertia: 0.1,
            epsilon: 5.0,
            ..base()
        };
        let mut c = controller(p);
        let (tau, b, j) = (0.5, 0.12, 0.02);
        let bound = c.neighbourhood_bound(tau, b);
        let mut edge: Real = 0.0;
        for i in 1..2000 {
            let alpha = bound * i as Real / 2000.0;
            let out = c.step(inp(alpha, tau), dt(0.01));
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
        let mut c = controller(base());
        let out = c.step(inp(20.0, 1.0), dt(0.01));
        assert!(fabs(out.torque) < 1e-3, "η = 1 cancels: φ = {}", out.torque);
        let mut c = controller(SlipVelocityParams { eta: 1.2, ..base() });
        let out = c.step(inp(20.0, 1.0), dt(0.01));
        assert!(
            fabs(out.torque + 0.2) < 1e-3,
            "η = 1.2 reverses 20 %: {}",
            out.torque
        );
        // While gripping (small α) the tracker passes almost unchanged.
        let out = c.step(inp(0.05, 1.0), dt(0.01));
        assert!(fabs(out.nu) < 0.01, "ν = {} (< 1 % of τ)", out.nu);
        // Negative slip (wheel slower than the ground): ν pushes the other way.
        let out = c.step(inp(-20.0, 1.0), dt(0.01));
        assert!(out.nu > 1.1);
    }

    #[test]
    fn missing_slip_never_increases_torque() {
        let mut c = controller(base());
        // Before any valid slip the hold is at zero torque.
        let out = c.step(inp(Real::NAN, 1.0), dt(0.01));
        assert_eq!(out.torque, 0.0);
        assert_ne!(out.flags & flags::MISSING_SLIP, 0);
        let last = c.step(inp(3.0, 0.8), dt(0.01));
        assert!(last.nu < 0.0 && last.torque > 0.0);
        for (alpha, tau) in [
            (Real::NAN, 1.8),
            (Real::INFINITY, 1.5),
            (Real::NEG_INFINITY, -1.8),
            (Real::NAN, 0.2),
        ] {
            let out = c.step(inp(alpha, tau), dt(0.01));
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
        let out = c.step(inp(1.0, Real::NAN), dt(0.01));
        assert_eq!((out.torque, out.voltage), (0.0, 0.0));
        assert_ne!(out.flags & flags::MISSING_INPUT, 0);
    }

    #[test]
    fn config_errors_name_the_field() {
        let err = |p: SlipVelocityParams| TractionController::new(&p, &rig()).unwrap_err();
        assert!(matches!(
            err(SlipVelocityParams {
                decay_rate: -0.2, // Table 2 as printed
                ..base()
            }),
            ConfigError::OutOfRange {
                field: "slip_velocity.decay_rate",
                ..
            }
        ));
        assert_eq!(
            err(SlipVelocityParams {
                slip_inertia: Real::INFINITY,
                ..base()
            }),
            ConfigError::NotFinite {
                field: "slip_velocity.slip_inertia"
            }
        );
        assert!(matches!(
            err(SlipVelocityParams {
                eta: -1.0,
                ..base()
            }),
            ConfigError::OutOfRange {
                field: "slip_velocity.eta",
                ..
            }
        ));
        for bad in [-0.1, 10.5, Real::NAN, Real::INFINITY] {
            let field = match err(SlipVelocityParams {
                smoothing: bad,
                ..base()
            }) {
                ConfigError::NotFinite { field } | ConfigError::OutOfRange { field, .. } => field,
                _ => "",
            };
            assert_eq!(field, "slip_velocity.smoothing", "{bad}");
            assert!(Smoother::new(bad).is_err());
        }
        assert_eq!(Smoother::new(0.1).unwrap().time_constant(), 0.1);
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

    /// Table 2, experiment 5 as in python/traction/scenarios/table2.toml, with the
    /// low-pass `smoothing`.
    fn table2(smoothing: Real) -> TractionController {
        TractionController::new(
            &SlipVelocityParams {
                smoothing,
                ..base()
            },
            &rig(),
        )
        .unwrap()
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
            let phi = c.step(inp(alpha, tau), dt(DT)).torque;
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
        let big = Actuator::new(
            &Wheel::new(&WheelParams {
                torque_per_volt: 1.0,
                voltage_limit: 1e3,
                ..WheelParams::default()
            })
            .unwrap(),
        )
        .unwrap();
        for t in [0.0, 0.05, 0.1, 0.3] {
            let c = if t > 0.0 { exp(-DT / t) } else { 0.0 };
            let k_crit = B * (1.0 + p) * (1.0 + c) / ((1.0 - p) * (1.0 - c));
            for (factor, stable) in [(0.97, true), (1.03, false)] {
                let k = factor * k_crit;
                let mut s = Smoother::new(t).unwrap();
                let mut alpha: Real = 1.0;
                let mut peak_late: Real = 0.0;
                for step in 0..3000 {
                    let phi = s.apply(0.0, -k * alpha, true, dt(DT), &big).torque;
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
        let x = inp(4.0, 1.0);
        let nu_static = table2(0.0).step(x, dt(DT)).nu;
        let coef = exp(-DT / 0.1);
        for n in 1..=30 {
            let out = c.step(x, dt(DT));
            assert_eq!(out.nu_static, nu_static);
            let want = nu_static * (1.0 - pow(coef, n));
            assert!(fabs(out.nu - want) < TOL, "step {n}: {} vs {want}", out.nu);
            assert!(fabs(out.torque - (1.0 + out.nu)) < TOL);
        }
        // smoothing = 0: ν_f = ν (the printed law, no state).
        let mut s = table2(0.0);
        let out = s.step(x, dt(DT));
        assert_eq!(out.nu, out.nu_static);
        assert_eq!(s, {
            let mut fresh = table2(0.0);
            fresh.step(x, dt(DT));
            fresh
        });
    }

    fn pow(x: Real, n: i32) -> Real {
        (0..n).fold(1.0, |acc, _| acc * x)
    }

    #[test]
    fn smoothed_missing_slip_never_increases_torque() {
        let mut c = table2(0.1);
        // Before any valid slip |φ| is held at 0.
        let out = c.step(inp(Real::NAN, 1.0), dt(DT));
        assert_eq!((out.torque, out.voltage), (0.0, 0.0));
        assert_ne!(out.flags & flags::MISSING_SLIP, 0);
        let mut last = Output::default();
        for _ in 0..50 {
            last = c.step(inp(3.0, 0.8), dt(DT));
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
            let out = c.step(inp(alpha, tau), dt(DT));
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
        let out = c.step(inp(0.0, 1.2), dt(DT));
        assert_eq!(out.flags & flags::MISSING_SLIP, 0);
        assert!(out.torque > last.torque);
    }

    #[test]
    fn missing_tau_keeps_the_state() {
        let mut c = table2(0.1);
        for _ in 0..10 {
            c.step(inp(2.0, 0.5), dt(DT));
        }
        let held = c;
        let out = c.step(inp(5.0, Real::NAN), dt(DT));
        assert_eq!((out.torque, out.voltage), (0.0, 0.0));
        assert_ne!(out.flags & flags::MISSING_INPUT, 0);
        assert_eq!(c, held);
    }

    #[test]
    fn saturation_flags_the_applied_torque() {
        // A negative slip with a positive τ: the static ν adds to τ; φ = τ + ν_f is
        // clipped only once ν_f has grown.
        let mut c = table2(0.1);
        let x = inp(-20.0, 1.0);
        let first = c.step(x, dt(DT));
        assert!(1.0 + first.nu_static > 1.404, "the static φ would saturate");
        assert_eq!(first.flags & flags::SATURATED, 0, "φ = {}", first.torque);
        let mut later = first;
        for _ in 0..50 {
            later = c.step(x, dt(DT));
        }
        assert_ne!(later.flags & flags::SATURATED, 0);
        assert!(fabs(later.torque - 1.404) < TOL);
    }

    /// Robot 2's wheel (python/traction/scenarios/robot2/pull.toml): J = 4e-3 kg·m²,
    /// B = 0.354 N·m·s/rad, K = 0.185 N·m/V, 24 V, 3168 counts, 200 Hz.
    fn robot2() -> Wheel {
        Wheel::new(&WheelParams {
            radius: 0.075,
            inertia: 4.0e-3,
            damping: 0.005 + 0.185 * 1.887,
            torque_per_volt: 0.185,
            voltage_limit: 24.0,
            counts_per_rev: 3168.0,
            sample_period: 0.005,
        })
        .unwrap()
    }

    /// ν/(η|τ|) of the dimensionless law at x = α/α* (module docs), computed here
    /// from its formula.
    fn dimensionless(x: Real) -> Real {
        let k = 1.0 - exp(-1.0);
        -tanh(x * (1.0 - exp(-fabs(x))) / k)
    }

    #[test]
    fn derived_law_is_dimensionless_in_the_engagement_slip() {
        for wheel in [rig(), robot2()] {
            for (omega_ref, tau) in [(6.0, 1.0), (-3.0, 0.4), (20.0, 1.3)] {
                // The static law (no low-pass) and a floor below α*: the shape alone.
                let p = SlipVelocityParams {
                    smoothing: 0.0,
                    engagement_floor: 0.01,
                    ..SlipVelocityParams::default()
                };
                let mut c = TractionController::new(&p, &wheel).unwrap();
                let astar = p.engagement_ratio * fabs(omega_ref);
                assert!(astar > c.engagement_floor());
                for x in [-3.0, -1.0, -0.3, 0.0, 0.2, 0.69, 1.0, 2.5, 10.0] {
                    let out = c.step(
                        Input {
                            alpha: x * astar,
                            tau,
                            omega_ref,
                            ..Input::default()
                        },
                        dt(0.01),
                    );
                    assert!(fabs(out.engagement - astar) < 1e3 * TOL * astar);
                    let want = fabs(tau) * dimensionless(x);
                    assert!(
                        fabs(out.nu - want) < 1e3 * TOL,
                        "x = {x}: ν = {} vs {want}",
                        out.nu
                    );
                }
                // At α = α*, 3w/ε = 1: tanh(1) = 76 % of τ cut.
                let out = c.step(
                    Input {
                        alpha: astar,
                        tau,
                        omega_ref,
                        ..Input::default()
                    },
                    dt(0.01),
                );
                assert!(fabs(out.nu / fabs(tau) + tanh(1.0)) < 1e3 * TOL);
                // Ĵ_s only rescales w: the same ν for any slip_inertia.
                let mut other = TractionController::new(
                    &SlipVelocityParams {
                        slip_inertia: 7.5,
                        ..p
                    },
                    &wheel,
                )
                .unwrap();
                let o2 = other.step(
                    Input {
                        alpha: 0.7 * astar,
                        tau,
                        omega_ref,
                        ..Input::default()
                    },
                    dt(0.01),
                );
                assert!(fabs(o2.nu - fabs(tau) * dimensionless(0.7)) < 1e3 * TOL);
            }
        }
    }

    #[test]
    fn engagement_slip_scales_with_the_reference_above_its_floor() {
        let c = TractionController::new(&SlipVelocityParams::default(), &robot2()).unwrap();
        let floor = c.engagement_floor();
        for (w, want) in [
            (0.0, floor),
            (Real::NAN, floor),
            (Real::INFINITY, floor),
            (1.0, floor),
            (10.0, 1.0),
            (-10.0, 1.0),
            (3.0, floor),
        ] {
            assert!(fabs(c.engagement_at(w) - want) < TOL, "ω_ref = {w}");
        }
        // An explicit floor replaces the derived one.
        let fixed = TractionController::new(
            &SlipVelocityParams {
                engagement_floor: 0.05,
                ..SlipVelocityParams::default()
            },
            &robot2(),
        )
        .unwrap();
        assert_eq!(fixed.engagement_floor(), 0.05);
        assert!(fabs(fixed.engagement_at(1.0) - 0.1) < TOL);
    }

    #[test]
    fn derived_floor_is_the_encoder_resolution_or_the_sampled_margin() {
        // The thesis's wheel at 100 Hz, η = 1, 0.1 s: one count per sample is
        // 2π/(4096·0.01) = 0.153 rad/s; the margin B(1 + p)/(1 − p)·(1 + c)/(1 − c)
        // = 0.2027·20.0, so the stability floor 1.034·1.404/(0.5·4.06) = 0.715 rad/s.
        let p = SlipVelocityParams::default();
        let m = sampled_gain_margin(&rig(), p.smoothing);
        assert!(fabs(m - 0.2027 * 20.0) < 0.01, "margin {m}");
        let f = derived_engagement_floor(&p, &rig());
        assert!(fabs(f - MAX_SLOPE * 1.404 / (0.5 * m)) < 1e3 * TOL && f > 0.153);
        // Robot 2 at 200 Hz: the encoder's 0.397 rad/s dominates.
        let f2 = derived_engagement_floor(&p, &robot2());
        assert!(fabs(f2 - 2.0 * PI / (3168.0 * 0.005)) < 1e3 * TOL, "{f2}");
        // Without the low-pass the stability floor is 40× larger; η scales it.
        let printed = SlipVelocityParams {
            smoothing: 0.0,
            ..p
        };
        assert!(derived_engagement_floor(&printed, &rig()) > 5.0);
        let half = SlipVelocityParams { eta: 0.5, ..p };
        assert!(derived_engagement_floor(&half, &rig()) < f);
        // No encoder, no motor torque to speak of: the guard.
        let weak = Wheel::new(&WheelParams {
            counts_per_rev: 0.0,
            torque_per_volt: 1e-9,
            ..WheelParams::default()
        })
        .unwrap();
        assert_eq!(derived_engagement_floor(&p, &weak), MIN_ENGAGEMENT);
    }

    #[test]
    fn max_slope_bounds_the_dimensionless_law() {
        // sech²(f(x))·f′(x) by brute force: its maximum is just below MAX_SLOPE.
        let k = 1.0 - exp(-1.0);
        let mut best: Real = 0.0;
        for i in 0..60_000 {
            let x = i as Real * 1e-4;
            let f = x * (1.0 - exp(-x)) / k;
            let fp = ((1.0 - exp(-x)) + x * exp(-x)) / k;
            let s = 1.0 - tanh(f) * tanh(f);
            best = best.max(s * fp);
        }
        assert!(best < MAX_SLOPE && best > MAX_SLOPE - 2e-3, "{best}");
        assert!(fabs(ENGAGEMENT_LAYER - 3.0 * k) < 1e3 * TOL);
    }

    /// The wheel of [`spinning_wheel`] at the tracker's full torque against a steady
    /// 0.9 N·m, the derived law at the engagement floor `floor` (ω_ref = 0): the
    /// range of α over the last 100 samples.
    fn at_the_floor(floor: Real) -> (Real, Real) {
        let p = SlipVelocityParams {
            engagement_floor: floor,
            ..SlipVelocityParams::default()
        };
        let mut c = TractionController::new(&p, &rig()).unwrap();
        let tau = Actuator::new(&rig()).unwrap().torque_limit();
        let pole = exp(-B * DT / J);
        let mut alpha: Real = 0.0;
        let (mut lo, mut hi) = (Real::MAX, Real::MIN);
        for k in 0..3000 {
            let phi = c.step(inp(alpha, tau), dt(DT)).torque;
            // A steady pull that puts the equilibrium near the law's steepest slope
            // (x ≈ 0.55).
            let load = 0.9;
            alpha = pole * alpha + (1.0 - pole) * (phi - load) / B;
            if k >= 2900 {
                lo = lo.min(alpha);
                hi = hi.max(alpha);
            }
        }
        (lo, hi)
    }

    #[test]
    fn the_derived_floor_does_not_chatter_and_a_lower_one_does() {
        let floor = derived_engagement_floor(&SlipVelocityParams::default(), &rig());
        let (lo, hi) = at_the_floor(floor);
        assert!(
            hi - lo < 1e-4 && lo > 0.0,
            "derived floor: α in [{lo}, {hi}]"
        );
        let (lo, hi) = at_the_floor(floor / 4.0);
        assert!(hi - lo > 0.05, "a quarter of it: α in [{lo}, {hi}]");
    }

    /// Peak seeking on a synthetic load: α̂ = α0 + 0.4·α*·sin(2πt/2 s) (excited) and
    /// the load −d̂ = `load(α)`, ω_ref = 10 rad/s at full torque (engaged). Returns
    /// the factor m after `seconds`, and the largest change of ln m in one step.
    fn seek_on(load: impl Fn(Real) -> Real, seconds: Real, p: SlipVelocityParams) -> (Real, Real) {
        let mut c = TractionController::new(&p, &robot2()).unwrap();
        let tau = 4.0;
        let mut last = 0.0;
        let mut largest: Real = 0.0;
        let n = (seconds / 0.005) as usize;
        for k in 0..n {
            let t = k as Real * 0.005;
            let astar = c.engagement_at(10.0);
            let alpha = 1.2 * astar + 0.4 * astar * crate::math::sin(2.0 * PI * t / 2.0);
            c.step(
                Input {
                    alpha,
                    tau,
                    omega_ref: 10.0,
                    disturbance: -load(alpha),
                },
                dt(0.005),
            );
            let l = ln(c.seek_factor());
            largest = largest.max(fabs(l - last));
            last = l;
        }
        (c.seek_factor(), largest)
    }

    fn seeking() -> SlipVelocityParams {
        SlipVelocityParams {
            peak_seeking: true,
            ..SlipVelocityParams::default()
        }
    }

    #[test]
    fn peak_seeking_follows_the_slope_within_its_rate_and_range() {
        let p = seeking();
        // Rising curve (the force still grows with slip): α* goes up, at most
        // seek_rate per second, and stops at the range.
        let (m, step) = seek_on(|a| 300.0 + 400.0 * a, 4.0, p);
        assert!(m > 1.5, "rising: m = {m}");
        assert!(step <= p.seek_rate * 0.005 * (1.0 + 1e-9), "step {step}");
        let (m, _) = seek_on(|a| 300.0 + 400.0 * a, 60.0, p);
        assert!(fabs(m - p.seek_range) < 1e-6, "range: m = {m}");
        // Falling curve (beyond the peak): α* goes down, to the floor at most.
        let (m, _) = seek_on(|a| 900.0 - 300.0 * a, 4.0, p);
        assert!(m < 0.8, "falling: m = {m}");
        // A flat curve leaves it where it is.
        let (m, _) = seek_on(|_| 700.0, 10.0, p);
        assert!(fabs(m - 1.0) < 1e-9, "flat: m = {m}");
        // Off: never adapts.
        let (m, _) = seek_on(|a| 500.0 + 200.0 * a, 10.0, SlipVelocityParams::default());
        assert_eq!(m, 1.0);
    }

    #[test]
    fn peak_seeking_freezes_without_excitation_engagement_or_disturbance() {
        let p = seeking();
        let run = |alpha_of: &dyn Fn(Real, Real) -> Real, tau: Real, d: Real| {
            let mut c = TractionController::new(&p, &robot2()).unwrap();
            for k in 0..2000 {
                let t = k as Real * 0.005;
                let astar = c.engagement_at(10.0);
                c.step(
                    Input {
                        alpha: alpha_of(t, astar),
                        tau,
                        omega_ref: 10.0,
                        disturbance: d,
                    },
                    dt(0.005),
                );
            }
            c.seek_factor()
        };
        // A steady slip (not excited), however large the slope would be.
        assert_eq!(run(&|_, a| 1.2 * a, 4.0, -700.0), 1.0);
        // Excited, but at a slip where the law barely acts (not engaged).
        let tiny = |t: Real, a: Real| 0.05 * a * (1.0 + crate::math::sin(2.0 * PI * t));
        assert_eq!(run(&tiny, 4.0, -700.0), 1.0);
        // Excited and engaged, but without a disturbance estimate.
        let wavy = |t: Real, a: Real| a * (1.2 + 0.4 * crate::math::sin(PI * t));
        assert_eq!(run(&wavy, 4.0, Real::NAN), 1.0);
        // A missing slip holds it too.
        assert_eq!(run(&|_, _| Real::NAN, 4.0, -700.0), 1.0);
    }

    #[test]
    fn the_cut_is_fast_and_the_release_slow() {
        // A slip step up then down at constant τ: ν_f follows the growing cut with
        // T_ν = 0.1 s and the shrinking one with T_r = 2 s (first-order lags).
        let p = SlipVelocityParams {
            engagement_floor: 1.0,
            ..SlipVelocityParams::default()
        };
        let mut c = TractionController::new(&p, &rig()).unwrap();
        let tau = 1.0;
        let target = c.step(inp(5.0, tau), dt(DT)).nu_static;
        let mut c = TractionController::new(&p, &rig()).unwrap();
        let (ca, cr) = (exp(-DT / 0.1), exp(-DT / 2.0));
        let mut out = Output::default();
        for n in 1..=50 {
            out = c.step(inp(5.0, tau), dt(DT));
            let want = target * (1.0 - pow(ca, n));
            assert!(fabs(out.nu - want) < 1e3 * TOL, "cut, step {n}");
        }
        let held = out.nu;
        for n in 1..=50 {
            out = c.step(inp(0.0, tau), dt(DT));
            let want = held * pow(cr, n);
            assert!(fabs(out.nu - want) < 1e3 * TOL, "release, step {n}");
        }
        // Symmetric when release = 0 (Table 2's).
        let mut s =
            TractionController::new(&SlipVelocityParams { release: 0.0, ..p }, &rig()).unwrap();
        for _ in 0..50 {
            s.step(inp(5.0, tau), dt(DT));
        }
        let held = s.smoothed_nu();
        let o = s.step(inp(0.0, tau), dt(DT));
        assert!(fabs(o.nu - held * ca) < 1e3 * TOL);
        assert!(Smoother::with_release(0.1, -1.0).is_err());
        assert!(Smoother::with_release(0.1, 11.0).is_err());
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
            derived in any::<bool>(), ratio in 0.01f64..1.0, omega_ref in -30.0f64..30.0,
        ) {
            // Table 2's explicit constants, or the law derived from α* (any κ*, ω_ref).
            let p = if derived {
                SlipVelocityParams {
                    eta: eta as Real,
                    engagement_ratio: ratio as Real,
                    ..SlipVelocityParams::default()
                }
            } else {
                SlipVelocityParams {
                    slip_inertia: slip_inertia as Real,
                    decay_rate: decay as Real,
                    epsilon: epsilon as Real,
                    eta: eta as Real,
                    ..base()
                }
            };
            let mut c = controller(p);
            let (b, j) = (b as Real, j as Real);
            let omega_ref = omega_ref as Real;
            let tau = tau_frac as Real * Actuator::new(&rig()).unwrap().torque_limit();
            let engagement = c.engagement_at(omega_ref);
            let bound = c.neighbourhood_bound_at(tau, b, engagement);
            let mut alpha = out_by as Real * bound + 1e-6;
            if negative {
                alpha = -alpha;
            }
            let out = c.step(Input { alpha, tau, omega_ref, ..Input::default() }, dt(0.01));
            prop_assert_eq!(out.engagement, engagement);
            prop_assert_eq!(c.neighbourhood_bound(tau, b), bound);
            let a = if derived { 1.0 / engagement } else { p.decay_rate };
            let g = traction_mapping(a, alpha);
            let alpha_dot = (-b * alpha + (1.0 - g) * out.torque) / j;
            prop_assert!(alpha * alpha_dot < 0.0,
                "α = {alpha}, bound = {bound}, φ = {}, V̇ = {}", out.torque, alpha * alpha_dot);
        }

        /// Any finite input: finite command within the actuator limit.
        #[test]
        fn output_finite_within_limit(alpha in finite(), tau in finite(), eta in 0.0f64..100.0,
                                      epsilon in 1e-3f64..1e3) {
            let p = SlipVelocityParams { eta: eta as Real, epsilon: epsilon as Real, ..base() };
            let mut c = controller(p);
            let a = Actuator::new(&rig()).unwrap();
            for _ in 0..2 {
                let out = c.step(inp(alpha, tau), dt(0.01));
                prop_assert!(out.torque.is_finite() && out.voltage.is_finite());
                prop_assert!(fabs(out.voltage) <= a.voltage_limit());
                prop_assert!(fabs(out.torque) <= a.torque_limit());
                prop_assert!(out.nu.is_finite() && out.w.is_finite());
            }
        }

        /// With smoothing, any stream of inputs (missing slips, extreme values, step
        /// lengths; a bad dt never reaches the block: it is skipped, as the pipeline
        /// does): finite command within the limit; |ν_f| ≤ η·(largest |τ| so far); a
        /// missing slip never raises |φ| above the last valid one.
        #[test]
        fn smoothed_output_finite_within_limit(
            smoothing in prop_oneof![Just(0.0f64), 1e-6f64..10.0],
            eta in 0.0f64..100.0,
            derived in any::<bool>(), seek in any::<bool>(),
            window in 0.02f64..100.0, rate in 1e-6f64..100.0,
            steps in proptest::collection::vec(
                (prop_oneof![4 => finite(), 1 => Just(Real::NAN), 1 => Just(Real::INFINITY)],
                 finite(),
                 prop_oneof![6 => Just(0.01f64), 2 => 1e-6f64..1.0, 1 => Just(0.0), 1 => Just(f64::NAN)],
                 prop_oneof![4 => finite(), 1 => Just(Real::NAN)],
                 prop_oneof![4 => finite(), 1 => Just(Real::NAN), 1 => Just(Real::NEG_INFINITY)]),
                1..60),
        ) {
            // Table 2's constants or the derived law; peak seeking on or off.
            let start = if derived { SlipVelocityParams::default() } else { base() };
            let p = SlipVelocityParams {
                eta: eta as Real,
                smoothing: smoothing as Real,
                peak_seeking: seek,
                seek_window: window as Real,
                seek_rate: rate as Real,
                ..start
            };
            let mut c = TractionController::new(&p, &rig()).unwrap();
            let a = Actuator::new(&rig()).unwrap();
            let limit = a.torque_limit();
            let (mut tau_max, mut last_valid): (Real, Real) = (0.0, 0.0);
            for (alpha, tau, dt_s, omega_ref, disturbance) in steps {
                let Some(dt) = Dt::new(dt_s as Real) else { continue };
                let out = c.step(Input { alpha, tau, omega_ref, disturbance }, dt);
                prop_assert!(out.engagement.is_finite() && out.engagement >= c.engagement_floor());
                prop_assert!(c.seek_factor() <= p.seek_range * (1.0 + 1e-9));
                prop_assert!(c.seek_factor() >= (1.0 - 1e-9) / p.seek_range);
                prop_assert!(out.torque.is_finite() && out.voltage.is_finite());
                prop_assert!(fabs(out.voltage) <= a.voltage_limit());
                prop_assert!(fabs(out.torque) <= limit);
                prop_assert!(out.nu.is_finite() && out.nu_static.is_finite() && out.w.is_finite());
                tau_max = tau_max.max(fabs(clamp_sym(tau, limit)));
                prop_assert!(fabs(out.nu) <= p.eta * tau_max * (1.0 + 1e-6) + 1e-30);
                if alpha.is_finite() {
                    last_valid = fabs(out.torque);
                } else {
                    prop_assert!(fabs(out.torque) <= last_valid);
                }
            }
        }
    }
}
