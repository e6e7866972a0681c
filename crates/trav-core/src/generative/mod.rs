//! The generative traversability model (Sapienza & Camilleri): a mixture of
//! two truncated exponentials per traversability cue, a row prior, naive
//! Bayes over the cues, fitted to each image by EM.
//!
//! * [`truncexp`] — the likelihoods (eq. 5–6) and their rate estimates
//!   (eq. 7–8);
//! * [`prior`] — the row prior (eq. 3–4);
//! * [`posterior`] — the posterior and the MAP decision (eq. 1–2);
//! * [`em`] — the EM fit (§2.6);
//! * [`pipeline`] — the fused per-frame pipeline (superpixels → descriptors
//!   → cues → EM → posterior), single-image and video (temporal) modes.

pub mod em;
pub mod pipeline;
pub mod posterior;
pub mod prior;
pub mod truncexp;

use crate::error::{Result, TravError};

/// Parameters of the model for `n` cues.
///
/// Rates follow the signs of eq. 5–6: the traversable likelihood is
/// `α₁ e^{−α₁x} / (1 − e^{−α₁g})` and the non-traversable one
/// `α₂ e^{α₂x} / (e^{α₂g} − 1)`, so `α₁ > 0` decreases and `α₂ > 0`
/// increases towards `g`; `0` is the uniform density, and a negative `α₂`
/// (allowed by [`em::ObstacleRate::Free`]) a non-traversable likelihood
/// that decreases too.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// `[α₁, α₂]` per cue, in inverse cue units.
    pub rates: Vec<[f64; 2]>,
    /// Truncation point `g_max` per cue (cue units); must bound the cues.
    pub g: Vec<f64>,
    /// Rate λ of the row prior (per row).
    pub lambda: f64,
}

impl Model {
    /// A model of `n_cues` cues with uniform likelihoods (all rates 0),
    /// `g` to be taken from the data (0), and row-prior rate `lambda`.
    pub fn flat(n_cues: usize, lambda: f64) -> Self {
        Self { rates: vec![[0.0; 2]; n_cues], g: vec![0.0; n_cues], lambda }
    }

    /// Number of cues.
    pub fn n_cues(&self) -> usize {
        self.rates.len()
    }

    /// Checks that every value is finite, `g ≥ 0`, `λ > 0` and the lengths
    /// match `n_cues`.
    ///
    /// # Errors
    /// [`TravError::InvalidParameter`] / [`TravError::InvalidShape`] naming
    /// the field.
    pub fn validate(&self, n_cues: usize) -> Result<()> {
        if self.rates.len() != n_cues || self.g.len() != n_cues {
            return Err(TravError::shape(
                "model",
                format!("rates and g_max for {n_cues} cues"),
                format!("{} rates, {} g_max", self.rates.len(), self.g.len()),
            ));
        }
        if self.rates.iter().flatten().any(|v| !v.is_finite()) {
            return Err(TravError::param("rates", "finite numbers", format!("{:?}", self.rates)));
        }
        if self.g.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(TravError::param("g_max", "finite numbers >= 0", format!("{:?}", self.g)));
        }
        crate::error::require_positive("lambda", self.lambda)
    }
}
