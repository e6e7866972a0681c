//! Truncated exponential distributions on `[0, g]` (eq. 5–6) and the
//! estimates of their rates (eq. 7–8).
//!
//! # Parametrisation
//!
//! Both likelihoods of the paper are members of one family on `[0, g]`,
//! written here with a signed, dimensionless *decay* `u`:
//!
//! `f(x; u, g) = (u / g) e^{−u x / g} / (1 − e^{−u})`,
//!
//! decreasing for `u > 0`, uniform for `u = 0`, increasing for `u < 0`. The
//! traversable likelihood (eq. 5) is `u = α₁ g`; the non-traversable one
//! (eq. 6, `α₂ e^{α₂ x} / (e^{α₂ g} − 1)`) is `u = −α₂ g`. The mean of
//! `x / g` is `φ(u) = 1/u − 1/(e^u − 1)` (`φ(0) = ½`, `φ(−u) = 1 − φ(u)`),
//! strictly decreasing from 1 to 0.
//!
//! # Rate estimates
//!
//! * Exact maximum likelihood ([`mle_decay`]): the weighted-sample mean `x̄`
//!   of eq. 7 determines the rate through `x̄ / g = φ(u)` — the paper's
//!   `x̄ = 1/α − g / (e^{αg} − 1)` — solved by safeguarded Newton. Every
//!   mean in (0, g) has exactly one solution `u ∈ ℝ`; where the sign is
//!   constrained (`α > 0` as printed in eq. 5–6) a mean on the wrong side of
//!   `g/2` has no solution with that sign, and the constrained maximum is
//!   the uniform density, `u = 0`. A mean at (or within `g/MAX_DECAY` of)
//!   an end of the interval is a point mass that the family approaches as
//!   `|u| → ∞`: the decay stops at [`MAX_DECAY`] and the caller is told.
//! * The printed eq. 8 step ([`paper_decay`]): from `α = 1/x̄` (eq. 7) take
//!   `x̄′ = 1/α − g/(e^{αg} − 1)` and `α′ = 1/x̄′`. Since `x̄′ < x̄` this
//!   moves the rate *up*, away from the maximum-likelihood rate (which is
//!   below `1/x̄`, the truncated mean being below the untruncated one): it
//!   agrees with the MLE only when truncation is negligible (`αg ≫ 1`),
//!   and it never yields a uniform or reversed density.

/// Largest magnitude of the decay `u = α g`: a class whose mean lies within
/// `g / MAX_DECAY` of an end of `[0, g]` (a point mass, for which the MLE is
/// infinite) is given this decay. The bound is the cues' resolution: the
/// G-statistic of an `N`-pixel histogram fluctuates by about `(B − 1)/N`
/// (≥ 0.03 for `B = 32` bins and the largest superpixels of a 160×120 frame),
/// while `g` is at most `2 ln(1/ε) ≈ 27.6`, so structure finer than `g/1000`
/// is noise; an unbounded rate would instead make a superpixel that differs
/// from the window by a rounding error certainly non-traversable.
pub const MAX_DECAY: f64 = 1e3;

/// Below this `|u|` the series forms are used.
const SMALL: f64 = 1e-3;

/// `ln(u / (1 − e^{−u}))`, the log normaliser of the family (0 at `u = 0`).
#[inline]
fn log_norm(u: f64) -> f64 {
    if u.abs() < SMALL {
        // u/2 − u²/24 + u⁴/2880 (the odd terms beyond u vanish)
        let u2 = u * u;
        u / 2.0 - u2 / 24.0 + u2 * u2 / 2880.0
    } else {
        let a = u.abs();
        a.ln() - (-(-a).exp_m1()).ln() + u.min(0.0)
    }
}

/// Precomputed log density `ln f(x; u, g) = c − s·x` of one class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogDensity {
    /// `ln(u / (g (1 − e^{−u})))`.
    pub c: f64,
    /// `u / g`.
    pub s: f64,
}

impl LogDensity {
    /// The log density of decay `u` on `[0, g]`, `g > 0`.
    #[inline]
    pub fn new(u: f64, g: f64) -> Self {
        Self { c: log_norm(u) - g.ln(), s: u / g }
    }

    /// `ln f(x)`.
    #[inline]
    pub fn at(&self, x: f64) -> f64 {
        self.c - self.s * x
    }
}

/// `ln f(x; u, g)` for `0 ≤ x ≤ g`.
pub fn log_density(x: f64, u: f64, g: f64) -> f64 {
    LogDensity::new(u, g).at(x)
}

/// `φ(u)`: the mean of `x / g` under decay `u`.
pub fn mean_fraction(u: f64) -> f64 {
    if u.abs() < SMALL {
        let u2 = u * u;
        0.5 - u / 12.0 + u * u2 / 720.0 - u * u2 * u2 / 30240.0
    } else if u > 0.0 {
        let e = (-u).exp();
        1.0 / u - e / (-(-u).exp_m1())
    } else {
        1.0 - mean_fraction(-u)
    }
}

/// `φ′(u)` (even in `u`).
fn mean_fraction_slope(u: f64) -> f64 {
    let a = u.abs();
    if a < SMALL {
        let a2 = a * a;
        -1.0 / 12.0 + a2 / 240.0 - a2 * a2 / 6048.0
    } else {
        let e = (-a).exp();
        let d = -(-a).exp_m1();
        -1.0 / (a * a) + e / (d * d)
    }
}

/// A decay estimate, with whether it stopped at ±[`MAX_DECAY`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decay {
    /// The decay `u = α g` (signed as in the module documentation).
    pub u: f64,
    /// True when the mean was too close to an end of `[0, g]` and `u` was
    /// stopped at ±[`MAX_DECAY`].
    pub at_bound: bool,
}

/// Solves `φ(u) = ρ` for `ρ ∈ (0, ½)`, `u > 0`, safeguarded Newton on
/// `1/φ(u) = 1/ρ` (nearly linear in `u`: slope ⅓ at 0, 1 at infinity).
fn solve_positive(rho: f64) -> Decay {
    let rho_min = mean_fraction(MAX_DECAY);
    if rho <= rho_min {
        return Decay { u: MAX_DECAY, at_bound: true };
    }
    let target = 1.0 / rho;
    let (mut lo, mut hi) = (0.0f64, MAX_DECAY);
    let mut u = if target - 2.0 < 1.0 { 3.0 * (target - 2.0) } else { target - 1.0 };
    u = u.clamp(0.0, MAX_DECAY);
    for _ in 0..100 {
        let p = mean_fraction(u);
        let f = 1.0 / p - target; // increasing in u
        if f > 0.0 {
            hi = hi.min(u);
        } else {
            lo = lo.max(u);
        }
        let slope = -mean_fraction_slope(u) / (p * p);
        let mut next = u - f / slope;
        if !(next > lo && next < hi && next.is_finite()) {
            next = 0.5 * (lo + hi);
        }
        if (next - u).abs() <= 1e-13 * u.max(1.0) {
            u = next;
            break;
        }
        u = next;
    }
    Decay { u, at_bound: false }
}

/// Exact maximum-likelihood decay for a class whose weighted mean of
/// `x / g` is `rho` (clamped to [0, 1]): `u` with `φ(u) = rho`.
///
/// `allow_negative` / `allow_positive` restrict the sign (the paper's
/// `α > 0` makes the traversable class non-increasing and the
/// non-traversable one non-decreasing); a mean on the excluded side of ½
/// gives the constrained maximum `u = 0` (uniform).
pub fn mle_decay(rho: f64, allow_positive: bool, allow_negative: bool) -> Decay {
    let rho = if rho.is_nan() { 0.5 } else { rho.clamp(0.0, 1.0) };
    if rho < 0.5 {
        if allow_positive {
            solve_positive(rho)
        } else {
            Decay { u: 0.0, at_bound: false }
        }
    } else if rho > 0.5 {
        if allow_negative {
            let d = solve_positive(1.0 - rho);
            Decay { u: -d.u, at_bound: d.at_bound }
        } else {
            Decay { u: 0.0, at_bound: false }
        }
    } else {
        Decay { u: 0.0, at_bound: false }
    }
}

/// The paper's eq. 8 step as printed, for a decreasing density with weighted
/// mean `rho = x̄ / g`: `u₀ = 1/ρ` (eq. 7), `ρ′ = 1/u₀ − 1/(e^{u₀} − 1)`,
/// `u = 1/ρ′`. Always positive; stopped at [`MAX_DECAY`] for `ρ → 0`.
pub fn paper_decay(rho: f64) -> Decay {
    let rho = if rho.is_nan() { 0.5 } else { rho.clamp(0.0, 1.0) };
    if rho * MAX_DECAY <= 1.0 {
        return Decay { u: MAX_DECAY, at_bound: true };
    }
    let u0 = 1.0 / rho;
    let e = (-u0).exp();
    let rho1 = rho - e / (-(-u0).exp_m1());
    let u = 1.0 / rho1;
    if u >= MAX_DECAY {
        Decay { u: MAX_DECAY, at_bound: true }
    } else {
        Decay { u, at_bound: false }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phi_direct(u: f64) -> f64 {
        1.0 / u - 1.0 / u.exp_m1()
    }

    #[test]
    fn mean_fraction_is_continuous_and_symmetric() {
        for &u in &[1e-8, 1e-4, 9.99e-4, 1.001e-3, 0.01, 0.5, 3.0, 50.0, 700.0] {
            assert!((mean_fraction(u) + mean_fraction(-u) - 1.0).abs() < 1e-14);
            if (1e-2..700.0).contains(&u) {
                assert!((mean_fraction(u) - phi_direct(u)).abs() < 1e-12, "{u}");
            }
        }
        assert!((mean_fraction(SMALL * 0.999) - mean_fraction(SMALL * 1.001)).abs() < 1e-6);
        assert_eq!(mean_fraction(0.0), 0.5);
    }

    #[test]
    fn log_normaliser_series_meets_the_closed_form() {
        // The series had the signs of its u² and u⁴ terms swapped: the
        // density was off by a factor 1 + u²/12 below |u| = 1e-3, and jumped
        // there. The closed form, with exp_m1, is accurate to ~1e-15 here.
        let direct = |u: f64| u.abs().ln() - (-(-u.abs()).exp_m1()).ln() + u.min(0.0);
        for &u in &[9.99e-4, -9.99e-4, 5e-4, -5e-4, 2e-4, -2e-4] {
            assert!((log_norm(u) - direct(u)).abs() < 1e-13, "{u}: {} against {}", log_norm(u), direct(u));
        }
        assert!((log_norm(SMALL * 0.999_999) - log_norm(SMALL * 1.000_001)).abs() < 1e-9);
        assert_eq!(log_norm(0.0), 0.0);
    }

    #[test]
    fn density_integrates_to_one() {
        for &u in &[-40.0, -3.0, -1e-5, 0.0, 1e-5, 0.7, 12.0, 300.0] {
            let g = 2.5;
            let n = 200_000;
            let dx = g / n as f64;
            let total: f64 = (0..n).map(|i| log_density((i as f64 + 0.5) * dx, u, g).exp() * dx).sum();
            assert!((total - 1.0).abs() < 1e-6, "u={u}: {total}");
        }
    }

    #[test]
    fn mle_inverts_the_mean() {
        for &u in &[-950.0, -30.0, -2.0, -1e-4, 1e-4, 0.3, 2.0, 15.0, 400.0, 990.0] {
            let d = mle_decay(mean_fraction(u), true, true);
            assert!(!d.at_bound);
            assert!((d.u - u).abs() <= 1e-8 * u.abs().max(1.0), "{u} -> {}", d.u);
        }
        assert_eq!(mle_decay(0.7, true, false).u, 0.0);
        assert_eq!(mle_decay(0.2, false, true).u, 0.0);
        assert_eq!(mle_decay(0.0, true, true), Decay { u: MAX_DECAY, at_bound: true });
        assert_eq!(mle_decay(1.0, true, true), Decay { u: -MAX_DECAY, at_bound: true });
        assert_eq!(mle_decay(f64::NAN, true, true).u, 0.0);
    }

    #[test]
    fn paper_step_moves_the_rate_up() {
        // Negligible truncation: both agree with 1/x̄.
        let rho = 1.0 / 15.0;
        let p = paper_decay(rho).u;
        let m = mle_decay(rho, true, true).u;
        assert!((p - 15.0).abs() < 1e-4 && (m - 15.0).abs() < 1e-4);
        // Heavy truncation: rate 0.5 on [0, 5] (u = 2.5).
        let rho = mean_fraction(2.5);
        assert!((mle_decay(rho, true, true).u - 2.5).abs() < 1e-9);
        let p = paper_decay(rho).u;
        assert!(p > 1.0 / rho && 1.0 / rho > 2.5);
        // By hand: ρ = 0.4, u₀ = 2.5, ρ′ = 0.4 − 1/(e^2.5 − 1) = 0.3105745, u = 1/ρ′.
        assert!((paper_decay(0.4).u - 3.219_839_256_818_05).abs() < 1e-12, "{:?}", paper_decay(0.4));
        assert!(paper_decay(0.9).u > 0.0);
        assert!(paper_decay(0.0).at_bound);
    }
}
