//! Adaptive thresholds of the normalised similarity scores (TARTS §3.4.2,
//! ablated in Table 3).
//!
//! A superpixel is traversable when its score passes the threshold
//! (`M(s_k) = 1` iff `c_k ≥ τ`). The methods:
//!
//! * [`ThresholdMethod::Median`], [`ThresholdMethod::Mean`]: `τ` is the
//!   (weighted) median or mean of the scores; positive iff `c ≥ τ`. The
//!   weighted median is the lowest score whose cumulative weight exceeds half
//!   the total, or the midpoint of two neighbouring scores when the
//!   cumulative weight equals half exactly (with equal weights this is
//!   `numpy.median`).
//! * Histogram methods: scores in `[0, 1]` are quantised like a grey image
//!   to `B` levels, `i = min(⌊c·B⌋, B − 1)`, and the histogram `p_i` is the
//!   (weighted) mass of each level. A split `t ∈ [0, B − 2]` puts levels
//!   `≤ t` in class 1 and levels `> t` (traversable) in class 2, with masses
//!   `ω₁, ω₂` and mean levels `μ₁, μ₂`; `τ = (t + 1)/B` is reported and a
//!   score is positive iff its level is `> t`. The first (lowest) `t` of
//!   maximal criterion wins.
//!   * [`ThresholdMethod::Otsu`]: `ω₁ω₂(μ₁ − μ₂)²` (Otsu 1979), `B = 256`;
//!   * [`ThresholdMethod::Valley`] (the paper's choice, the default):
//!     valley-emphasis Otsu of Ng (2006), `(1 − p_t)(ω₁μ₁² + ω₂μ₂²)`,
//!     `B = 256`, levels `i` as in Ng's grey-level formulation;
//!   * [`ThresholdMethod::ValleyCode`] (the authors' code):
//!     `(1 − p_t)·ω₁ω₂(μ₁ − μ₂)²` on `B = 100` bins over `[0, 1]`.
//!
//! Weights are one per superpixel ([`Weighting::Superpixel`], the paper's
//! distribution `{c_k}`, the default) or its pixel count
//! ([`Weighting::Pixel`]).

use crate::error::{Result, TravError};

/// Histogram size of the paper's Otsu variants.
pub const BINS: usize = 256;
/// Histogram size of the authors' code.
pub const CODE_BINS: usize = 100;

/// The threshold strategies of TARTS Table 3, plus the authors' code form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ThresholdMethod {
    Median,
    Mean,
    Otsu,
    /// Valley-emphasis Otsu (Ng 2006), the paper's method.
    #[default]
    Valley,
    /// The authors' code: `(1 − p_t)·ω₁ω₂(μ₁ − μ₂)²`, 100 bins.
    ValleyCode,
}

/// How much each superpixel counts in the threshold's statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Weighting {
    /// Each superpixel once (the paper's `{c_k}`).
    #[default]
    Superpixel,
    /// Each superpixel by its pixel count.
    Pixel,
}

/// A chosen threshold and the rule that applies it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Threshold {
    /// `τ`: the score at and above which a superpixel is traversable (for
    /// histogram methods, the upper edge of the last level of class 1).
    pub value: f64,
    /// For histogram methods `(B, t)`: positive iff level `> t`.
    pub split: Option<(usize, usize)>,
}

impl Threshold {
    /// Whether score `c` is on the traversable side.
    #[inline]
    pub fn accepts(&self, c: f64) -> bool {
        match self.split {
            Some((bins, t)) => level(c, bins) > t,
            None => c >= self.value,
        }
    }
}

/// Quantisation level of a score in `[0, 1]`: `min(⌊c·B⌋, B − 1)`.
#[inline]
pub fn level(c: f64, bins: usize) -> usize {
    ((c * bins as f64).floor().max(0.0) as usize).min(bins - 1)
}

/// The normalised histogram (mass per level, summing to 1) of `scores`
/// weighted by `weights`.
pub fn histogram(scores: &[f64], weights: &[f64], bins: usize) -> Vec<f64> {
    let mut h = vec![0f64; bins];
    let mut total = 0.0;
    for (&c, &w) in scores.iter().zip(weights) {
        if w > 0.0 {
            h[level(c, bins)] += w;
            total += w;
        }
    }
    if total > 0.0 {
        h.iter_mut().for_each(|v| *v /= total);
    }
    h
}

/// The criterion of a histogram method at each split, or `None` for a split
/// leaving a class empty.
fn best_split(hist: &[f64], criterion: impl Fn(f64, f64, f64, f64, f64) -> f64) -> Option<usize> {
    let b = hist.len();
    let total_mass: f64 = hist.iter().sum();
    let total_moment: f64 = hist.iter().enumerate().map(|(i, &p)| i as f64 * p).sum();
    let (mut w1, mut m1) = (0.0, 0.0);
    let mut best: Option<(usize, f64)> = None;
    for (t, &p) in hist.iter().enumerate().take(b.saturating_sub(1)) {
        w1 += p;
        m1 += t as f64 * p;
        let w2 = total_mass - w1;
        if w1 <= 0.0 || w2 <= 1e-15 {
            continue;
        }
        let (mu1, mu2) = (m1 / w1, (total_moment - m1) / w2);
        let v = criterion(w1, w2, mu1, mu2, p);
        if best.map_or(true, |(_, bv)| v > bv) {
            best = Some((t, v));
        }
    }
    best.map(|(t, _)| t)
}

/// Otsu's split: argmax `ω₁ω₂(μ₁ − μ₂)²`.
pub fn otsu_split(hist: &[f64]) -> Option<usize> {
    best_split(hist, |w1, w2, m1, m2, _| w1 * w2 * (m1 - m2) * (m1 - m2))
}

/// Ng's valley-emphasis split: argmax `(1 − p_t)(ω₁μ₁² + ω₂μ₂²)`.
pub fn valley_split(hist: &[f64]) -> Option<usize> {
    best_split(hist, |w1, w2, m1, m2, p| (1.0 - p) * (w1 * m1 * m1 + w2 * m2 * m2))
}

/// The authors' code: argmax `(1 − p_t)·ω₁ω₂(μ₁ − μ₂)²`.
pub fn code_valley_split(hist: &[f64]) -> Option<usize> {
    best_split(hist, |w1, w2, m1, m2, p| (1.0 - p) * w1 * w2 * (m1 - m2) * (m1 - m2))
}

fn weighted_median(scores: &[f64], weights: &[f64]) -> Result<f64> {
    let mut pairs: Vec<(f64, f64)> = crate::fallible::try_with_capacity("threshold: the weighted scores", scores.len())?;
    pairs.extend(scores.iter().copied().zip(weights.iter().copied()).filter(|p| p.1 > 0.0));
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = pairs.iter().map(|p| p.1).sum();
    let half = total / 2.0;
    let mut cum = 0.0;
    for (i, &(c, w)) in pairs.iter().enumerate() {
        cum += w;
        if cum > half {
            return Ok(c);
        }
        if cum == half {
            return Ok(pairs.get(i + 1).map_or(c, |n| 0.5 * (c + n.0)));
        }
    }
    Ok(pairs.last().map_or(0.0, |p| p.0))
}

/// Chooses the threshold of `scores` (each in `[0, 1]`) under `method`;
/// entries of zero weight (labels without pixels) are left out.
///
/// # Errors
/// [`TravError::InvalidShape`] when the lengths differ;
/// [`TravError::InvalidData`] when no entry has a positive weight, or a
/// score is outside `[0, 1]` or not finite.
pub fn threshold(scores: &[f64], weights: &[f64], method: ThresholdMethod) -> Result<Threshold> {
    if scores.len() != weights.len() {
        return Err(TravError::shape("weights", format!("{} weights", scores.len()), weights.len()));
    }
    if scores.iter().any(|c| !(0.0..=1.0).contains(c)) {
        return Err(TravError::data("scores", "expected normalised scores in [0, 1]"));
    }
    let total: f64 = weights.iter().filter(|&&w| w > 0.0).sum();
    if total <= 0.0 || total.is_nan() {
        return Err(TravError::data("scores", "no superpixel to threshold"));
    }
    let hist_method = |bins: usize, split: fn(&[f64]) -> Option<usize>| {
        let h = histogram(scores, weights, bins);
        // with fewer than two occupied levels there is no split: nothing passes
        let t = split(&h).unwrap_or(bins - 1);
        Threshold { value: (t + 1) as f64 / bins as f64, split: Some((bins, t)) }
    };
    Ok(match method {
        ThresholdMethod::Mean => {
            let m = scores.iter().zip(weights).filter(|p| *p.1 > 0.0).map(|(c, w)| c * w).sum::<f64>() / total;
            Threshold { value: m, split: None }
        }
        ThresholdMethod::Median => Threshold { value: weighted_median(scores, weights)?, split: None },
        ThresholdMethod::Otsu => hist_method(BINS, otsu_split),
        ThresholdMethod::Valley => hist_method(BINS, valley_split),
        ThresholdMethod::ValleyCode => hist_method(CODE_BINS, code_valley_split),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_and_histogram() {
        assert_eq!(level(0.0, 256), 0);
        assert_eq!(level(1.0, 256), 255);
        assert_eq!(level(0.5, 256), 128);
        assert_eq!(level(0.999, 100), 99);
        let h = histogram(&[0.0, 1.0, 1.0, 0.5], &[1.0, 1.0, 2.0, 0.0], 4);
        assert_eq!(h, vec![0.25, 0.0, 0.0, 0.75]);
    }

    #[test]
    fn mean_and_median() {
        let s = [0.0, 0.2, 0.4, 1.0];
        let t = threshold(&s, &[1.0; 4], ThresholdMethod::Median).unwrap();
        assert!((t.value - 0.3).abs() < 1e-12);
        let t = threshold(&s, &[1.0, 1.0, 1.0, 0.0], ThresholdMethod::Median).unwrap();
        assert_eq!(t.value, 0.2);
        let t = threshold(&s, &[1.0, 1.0, 1.0, 5.0], ThresholdMethod::Median).unwrap();
        assert_eq!(t.value, 1.0);
        let t = threshold(&s, &[1.0, 1.0, 1.0, 1.0], ThresholdMethod::Mean).unwrap();
        assert!((t.value - 0.4).abs() < 1e-12);
        assert!(t.accepts(0.4) && !t.accepts(0.39));
    }

    #[test]
    fn two_clusters_split_between_them() {
        // 3 scores near 0.1, 5 near 0.9: every Otsu form splits in the gap.
        let s = [0.0, 0.1, 0.15, 0.85, 0.9, 0.9, 0.95, 1.0];
        for m in [ThresholdMethod::Otsu, ThresholdMethod::Valley, ThresholdMethod::ValleyCode] {
            let t = threshold(&s, &[1.0; 8], m).unwrap();
            let pos: Vec<bool> = s.iter().map(|&c| t.accepts(c)).collect();
            assert_eq!(pos, [false, false, false, true, true, true, true, true], "{m:?}");
            assert!(t.value > 0.15 && t.value <= 0.85, "{m:?} {t:?}");
        }
    }

    #[test]
    fn valley_emphasis_hand_worked() {
        // 4 levels, masses p = [0.4, 0.1, 0.1, 0.4]
        // t=0: w1=.4 m1=0, w2=.6 m2=(.1+.2+1.2)/.6=2.5  -> (1-.4)(0 + .6*6.25)=2.25
        // t=1: w1=.5 m1=.2,  w2=.5 m2=2.8 -> (1-.1)(.5*.04+.5*7.84)=3.546
        // t=2: w1=.6 m1=.5,  w2=.4 m2=3   -> (1-.1)(.6*.25+.4*9)=3.375
        assert_eq!(valley_split(&[0.4, 0.1, 0.1, 0.4]), Some(1));
        // Otsu: t=0: .4*.6*6.25=1.5; t=1: .25*6.76=1.69; t=2: .24*6.25=1.5 -> 1
        assert_eq!(otsu_split(&[0.4, 0.1, 0.1, 0.4]), Some(1));
        // a shifted valley: p = [.5, .3, .05, .15]: Otsu and valley disagree
        // Otsu t=0: .5*.5*(0-1.7)^2=.7225 ; t=1: .8*.2*(.375-2.75)^2=.9025 ; t=2: .85*.15*(.4706-3)^2=.816
        // valley t=1: (1-.3)(.8*.140625+.2*7.5625)=1.1375 ; t=2: (1-.05)(.85*.2215+.15*9)=1.4614
        assert_eq!(otsu_split(&[0.5, 0.3, 0.05, 0.15]), Some(1));
        assert_eq!(valley_split(&[0.5, 0.3, 0.05, 0.15]), Some(2));
        // p = [.1, .3, .2, .4]: Ng, Otsu and the authors' code all disagree.
        // t=0: w1=.1 m1=0,     w2=.9 m2=1.9/.9=2.1111
        // t=1: w1=.4 m1=.75,   w2=.6 m2=2.6667
        // t=2: w1=.6 m1=1.1667, w2=.4 m2=3
        // Ng    (1-p_t)(w1 m1² + w2 m2²):  .9*4.0111=3.610; .7*4.4917=3.144; .8*4.4167=3.533 -> 0
        // Otsu  w1 w2 (m1-m2)²:            .4011;           .8817;           .8067           -> 1
        // code  (1-p_t) w1 w2 (m1-m2)²:    .3610;           .6172;           .6453           -> 2
        let p = [0.1, 0.3, 0.2, 0.4];
        assert_eq!(valley_split(&p), Some(0));
        assert_eq!(otsu_split(&p), Some(1));
        assert_eq!(code_valley_split(&p), Some(2));
    }

    #[test]
    fn degenerate_inputs() {
        assert!(threshold(&[0.5], &[0.0], ThresholdMethod::Otsu).is_err());
        assert!(threshold(&[1.5], &[1.0], ThresholdMethod::Otsu).is_err());
        assert!(threshold(&[f64::NAN], &[1.0], ThresholdMethod::Mean).is_err());
        // one occupied level: no split, nothing passes
        let t = threshold(&[0.3, 0.3], &[1.0, 1.0], ThresholdMethod::Valley).unwrap();
        assert!(!t.accepts(0.3) && !t.accepts(1.0));
    }
}
