//! Posterior of "traversable" and the MAP decision (eq. 1–2), in log space.
//!
//! For superpixel `k` with cues `x_jk` and prior log odds
//! `t_k = ln P(θ₂) − ln P(θ₁)` (the row prior of eq. 4, or given values),
//! naive Bayes over the active cues (eq. 2) gives the log posterior ratio
//!
//! `L_k = ln P(θ₁|x_k) − ln P(θ₂|x_k) = −t_k + Σ_j [ln P(x_jk|θ₁) − ln P(x_jk|θ₂)]`.
//!
//! Every term is finite (prior odds clamped, decays bounded, cues inside
//! `[0, g]`), so `L_k` is finite and never NaN; the posterior is the
//! logistic `P(θ₁|x_k) = 1 / (1 + e^{−L_k})` and the MAP label is
//! "traversable" iff `L_k ≥ 0`. The paper's ROC curves sweep the threshold
//! on `L`.

use super::prior::{RowPrior, MAX_LOG_ODDS};
use super::truncexp::{LogDensity, MAX_DECAY};
use super::Model;
use crate::error::{Result, TravError};

/// The cue matrix of `n` superpixels and each one's weight in the fit.
#[derive(Debug, Clone, Copy)]
pub struct CueData<'a> {
    /// Row-major `n × n_cues` cue values (≥ 0).
    pub x: &'a [f64],
    /// Number of cue columns.
    pub n_cues: usize,
    /// Weight of each superpixel in the M-step, its size `|S_k|` (eq. 7).
    pub weights: &'a [f64],
}

impl CueData<'_> {
    /// Number of superpixels.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// True without superpixels.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Cue `j` of superpixel `k`.
    #[inline]
    pub fn at(&self, k: usize, j: usize) -> f64 {
        self.x[k * self.n_cues + j]
    }

    /// Checks shapes and values.
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] / [`TravError::InvalidData`].
    pub fn validate(&self) -> Result<()> {
        if self.n_cues == 0 {
            return Err(TravError::shape("cues", "at least one cue column", 0));
        }
        if self.x.len() != self.weights.len() * self.n_cues {
            return Err(TravError::shape(
                "cues",
                format!("{} × {} values (one row per weight)", self.weights.len(), self.n_cues),
                format!("{} values", self.x.len()),
            ));
        }
        if self.x.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(TravError::data("cues", "cue values must be finite and >= 0"));
        }
        if self.weights.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(TravError::data("sizes", "weights must be finite and >= 0"));
        }
        Ok(())
    }
}

/// Where the class prior of each superpixel comes from.
#[derive(Debug, Clone, Copy)]
pub enum Prior<'a> {
    /// The row prior of eq. 3–4: `rows[k]` is superpixel `k`'s mean row
    /// from the bottom (`C`), `height` the image's number of rows; λ is the
    /// model's (and re-estimated by EM).
    Rows { rows: &'a [f64], height: usize },
    /// Given `P(θ₁)` per superpixel, in [0, 1] (kept fixed by EM).
    Fixed { traversable: &'a [f64] },
}

impl Prior<'_> {
    /// Checks the length against `n` and the values.
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] / [`TravError::InvalidData`].
    pub fn validate(&self, n: usize) -> Result<()> {
        match self {
            Prior::Rows { rows, height } => {
                if rows.len() != n {
                    return Err(TravError::shape("rows", format!("{n} values, one per superpixel"), rows.len()));
                }
                if *height == 0 {
                    return Err(TravError::param("height", "at least 1 row", height));
                }
                if rows.iter().any(|c| !c.is_finite() || *c < 0.0) {
                    return Err(TravError::data("rows", "mean rows must be finite and >= 0"));
                }
            }
            Prior::Fixed { traversable } => {
                if traversable.len() != n {
                    return Err(TravError::shape("prior", format!("{n} values, one per superpixel"), traversable.len()));
                }
                if traversable.iter().any(|p| !(0.0..=1.0).contains(p)) {
                    return Err(TravError::data("prior", "probabilities must be in [0, 1]"));
                }
            }
        }
        Ok(())
    }

    /// Log prior odds `ln P(θ₂) − ln P(θ₁)` of every superpixel under
    /// row-prior rate `lambda`, into `out`.
    pub fn log_odds_into(&self, lambda: f64, out: &mut [f64]) {
        match self {
            Prior::Rows { rows, height } => {
                let p = RowPrior::new(lambda, *height);
                for (o, &c) in out.iter_mut().zip(rows.iter()) {
                    *o = p.log_odds_not_traversable(c);
                }
            }
            Prior::Fixed { traversable } => {
                for (o, &p) in out.iter_mut().zip(traversable.iter()) {
                    let t = (1.0 - p).ln() - p.ln();
                    *o = if t.is_nan() { 0.0 } else { t.clamp(-MAX_LOG_ODDS, MAX_LOG_ODDS) };
                }
            }
        }
    }
}

/// The two classes' log densities of cue `j` under `model`.
///
/// A decay `α·g` beyond ±[`MAX_DECAY`] (the bound the EM's M-step keeps) is
/// read as ±[`MAX_DECAY`]: numerically the same law, all its mass within
/// `g/1000` of one end, and every log density stays finite (`α·g` could
/// otherwise overflow to infinity and the log ratio be NaN).
#[inline]
pub fn class_densities(model: &Model, j: usize) -> (LogDensity, LogDensity) {
    let g = model.g[j];
    let [a1, a2] = model.rates[j];
    let decay = |u: f64| u.clamp(-MAX_DECAY, MAX_DECAY);
    (LogDensity::new(decay(a1 * g), g), LogDensity::new(decay(-a2 * g), g))
}

/// Log posterior ratios `L_k` (eq. 1–2) of every superpixel into `out`,
/// using the cues with `active[j]` true (the others contribute nothing:
/// a cue without information is marginalised out).
///
/// Cue values above `model.g[j]` have no density under the model: they are
/// read as `g` (the caller should pass `g ≥` every cue, as [`super::em`]
/// does).
pub fn log_ratios(data: &CueData<'_>, prior: &Prior<'_>, model: &Model, active: &[bool], out: &mut [f64]) {
    prior.log_odds_into(model.lambda, out);
    for o in out.iter_mut() {
        *o = -*o;
    }
    for (j, &on) in active.iter().enumerate().take(data.n_cues) {
        if !on || model.g[j] <= 0.0 {
            continue;
        }
        let (d1, d2) = class_densities(model, j);
        let g = model.g[j];
        for (k, o) in out.iter_mut().enumerate() {
            let x = data.at(k, j).min(g);
            *o += d1.at(x) - d2.at(x);
        }
    }
}

/// `P(θ₁|x) = 1 / (1 + e^{−L})`, in [0, 1] for every finite or infinite `L`.
#[inline]
pub fn probability(log_ratio: f64) -> f64 {
    if log_ratio.is_nan() {
        0.5
    } else {
        1.0 / (1.0 + (-log_ratio).exp())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_decays_give_finite_log_ratios() {
        // α·g overflowed to ±inf: the log ratio was NaN.
        let x = [0.0, 0.5e300, 1e300];
        let w = [1.0; 3];
        let data = CueData { x: &x, n_cues: 1, weights: &w };
        let prior = Prior::Fixed { traversable: &[0.5; 3] };
        for rates in [[1e300, 1e300], [1e308, -1e308], [-1e300, 5.0]] {
            let model = Model { rates: vec![rates], g: vec![1e300], lambda: 1.0 };
            let mut out = [0.0; 3];
            log_ratios(&data, &prior, &model, &[true], &mut out);
            assert!(out.iter().all(|l| l.is_finite()), "{rates:?}: {out:?}");
            // The same as the decays at the bound.
            let u = |v: f64| (v * 1e300).clamp(-MAX_DECAY, MAX_DECAY) / 1e300;
            let bounded = Model { rates: vec![[u(rates[0]), u(rates[1])]], g: vec![1e300], lambda: 1.0 };
            let mut want = [0.0; 3];
            log_ratios(&data, &prior, &bounded, &[true], &mut want);
            for (o, w) in out.iter().zip(&want) {
                assert!((o - w).abs() <= 1e-9 * (1.0 + w.abs()), "{rates:?}: {out:?} against {want:?}");
            }
        }
    }

    #[test]
    fn probability_is_logistic_and_safe() {
        assert_eq!(probability(0.0), 0.5);
        assert_eq!(probability(f64::INFINITY), 1.0);
        assert_eq!(probability(f64::NEG_INFINITY), 0.0);
        assert_eq!(probability(-1e6), 0.0);
        assert!((probability(2.0) - 1.0 / (1.0 + (-2f64).exp())).abs() < 1e-15);
    }

    #[test]
    fn log_ratio_by_hand() {
        // One cue, uniform traversable prior 0.5, rates α₁ = 2, α₂ = 1, g = 1.
        let x = [0.25];
        let w = [1.0];
        let data = CueData { x: &x, n_cues: 1, weights: &w };
        let p = [0.5];
        let model = Model { rates: vec![[2.0, 1.0]], g: vec![1.0], lambda: 1.0 };
        let mut out = [0.0];
        log_ratios(&data, &Prior::Fixed { traversable: &p }, &model, &[true], &mut out);
        let f1 = 2.0 * (-0.5f64).exp() / (1.0 - (-2f64).exp());
        let f2 = 1.0 * (0.25f64).exp() / (1f64.exp() - 1.0);
        assert!((out[0] - (f1 / f2).ln()).abs() < 1e-12);
        log_ratios(&data, &Prior::Fixed { traversable: &p }, &model, &[false], &mut out);
        assert_eq!(out[0], 0.0);
    }
}
