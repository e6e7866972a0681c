//! The row prior of the generative model (eq. 3–4).
//!
//! `C` is a superpixel's mean row measured from the bottom of the image
//! (`C = 0` on the bottom row). With rate `λ`,
//! `P(C|θ₁) = e^{−λC} / Y₁` and `P(C|θ₂) = (1 − e^{−λC}) / Y₂`, normalised
//! over the image's rows `c = 0 … H−1`: `Y₁ = Σ_c e^{−λc}`,
//! `Y₂ = Σ_c (1 − e^{−λc}) = H − Y₁`. With equal class priors Bayes' rule
//! gives eq. 4, `P(θ₁|C) = 1 / (1 + (Y₁/Y₂)(e^{λC} − 1))`.
//!
//! Everything is computed as the log prior odds
//! `t = ln P(θ₂|C) − ln P(θ₁|C) = ln(Y₁/Y₂) + ln(e^{λC} − 1)`, stably for
//! every `λC` (no overflow of `e^{λC}`), and clamped to ±[`MAX_LOG_ODDS`]:
//! at `C = 0` the prior of θ₂ is exactly 0, which would make the posterior
//! ratio infinite; the clamp floors both prior probabilities at `e^{−700}`
//! (≈ 1e−304), so every log posterior ratio stays finite.
//!
//! `λ` is re-estimated as the paper says, `λ̂ = 1 / C̄` with `C̄` the mean
//! `C` of the traversable superpixels, here weighted like eq. 7 by each
//! superpixel's responsibility and size; it is kept in
//! [[`MIN_LAMBDA`], [`MAX_LAMBDA`]].

/// Bound of the log prior odds (see the module documentation).
pub const MAX_LOG_ODDS: f64 = 700.0;
/// Smallest rate λ (an almost flat prior).
pub const MIN_LAMBDA: f64 = 1e-6;
/// Largest rate λ (traversable only on the bottom row).
pub const MAX_LAMBDA: f64 = 1e3;

/// The row prior for an image of `height` rows with rate `lambda`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowPrior {
    ln_y1_over_y2: f64,
    lambda: f64,
}

impl RowPrior {
    /// The prior with `lambda` clamped to [[`MIN_LAMBDA`], [`MAX_LAMBDA`]]
    /// (NaN reads as [`MIN_LAMBDA`]) over `height ≥ 1` rows.
    pub fn new(lambda: f64, height: usize) -> Self {
        let lambda = if lambda.is_nan() { MIN_LAMBDA } else { lambda.clamp(MIN_LAMBDA, MAX_LAMBDA) };
        let h = height.max(1) as f64;
        // Y₁ = (1 − e^{−λH}) / (1 − e^{−λ});  Y₂ = H − Y₁.
        let y1 = (-lambda * h).exp_m1() / (-lambda).exp_m1();
        let y2 = h - y1;
        let ln_ratio = if y2 > 0.0 { (y1 / y2).ln() } else { f64::INFINITY };
        Self { ln_y1_over_y2: ln_ratio, lambda }
    }

    /// The (clamped) rate λ.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// Log prior odds `ln P(θ₂|C) − ln P(θ₁|C)`, in ±[`MAX_LOG_ODDS`].
    #[inline]
    pub fn log_odds_not_traversable(&self, c: f64) -> f64 {
        let z = self.lambda * c.max(0.0);
        // ln(e^z − 1) = z + ln(1 − e^{−z}); −∞ at z = 0.
        let ln_em1 = if z > 0.0 { z + (-(-z).exp_m1()).ln() } else { f64::NEG_INFINITY };
        let t = self.ln_y1_over_y2 + ln_em1;
        if t.is_nan() {
            0.0 // ∞ · 0 on a one-row image: even odds
        } else {
            t.clamp(-MAX_LOG_ODDS, MAX_LOG_ODDS)
        }
    }

    /// `P(θ₁|C)` of eq. 4.
    pub fn traversable(&self, c: f64) -> f64 {
        1.0 / (1.0 + self.log_odds_not_traversable(c).exp())
    }
}

/// `λ̂ = Σ wₖ / Σ wₖ Cₖ` (eq. 3's MLE with weights `wₖ`, the
/// responsibilities times sizes); `None` when the weights sum to 0. A zero
/// weighted mean (all weight on the bottom row) gives [`MAX_LAMBDA`].
pub fn lambda_estimate(weights: &[f64], rows: &[f64]) -> Option<f64> {
    let (mut sw, mut swc) = (0.0, 0.0);
    for (&w, &c) in weights.iter().zip(rows) {
        sw += w;
        swc += w * c;
    }
    if sw <= 0.0 || sw.is_nan() {
        return None;
    }
    Some(if swc > 0.0 { (sw / swc).clamp(MIN_LAMBDA, MAX_LAMBDA) } else { MAX_LAMBDA })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eq4(c: f64, lambda: f64, h: usize) -> f64 {
        let y1: f64 = (0..h).map(|r| (-lambda * r as f64).exp()).sum();
        let y2: f64 = (0..h).map(|r| 1.0 - (-lambda * r as f64).exp()).sum();
        1.0 / (1.0 + (y1 / y2) * ((lambda * c).exp() - 1.0))
    }

    #[test]
    fn matches_equation_4() {
        for &lambda in &[1e-4, 0.02, 0.045, 0.3] {
            let p = RowPrior::new(lambda, 120);
            for &c in &[0.5, 3.0, 20.0, 60.0, 119.0] {
                assert!((p.traversable(c) - eq4(c, lambda, 120)).abs() < 1e-10, "λ={lambda} C={c}");
            }
        }
    }

    #[test]
    fn finite_everywhere() {
        for &lambda in &[0.0, f64::NAN, -1.0, 1e-300, 1e9, f64::INFINITY] {
            let p = RowPrior::new(lambda, 120);
            for &c in &[0.0, 1e-9, 1.0, 1e6, f64::INFINITY] {
                let t = p.log_odds_not_traversable(c);
                assert!(t.is_finite() && t.abs() <= MAX_LOG_ODDS);
            }
        }
        assert_eq!(RowPrior::new(0.05, 120).log_odds_not_traversable(0.0), -MAX_LOG_ODDS);
        assert!(RowPrior::new(0.05, 1).log_odds_not_traversable(0.0).is_finite());
    }

    #[test]
    fn lambda_is_reciprocal_mean() {
        assert_eq!(lambda_estimate(&[1.0, 3.0], &[10.0, 30.0]), Some(4.0 / 100.0));
        assert_eq!(lambda_estimate(&[0.0, 0.0], &[10.0, 30.0]), None);
        assert_eq!(lambda_estimate(&[1.0], &[0.0]), Some(MAX_LAMBDA));
    }
}
