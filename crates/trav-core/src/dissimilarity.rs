//! The G-statistic, the generative model's dissimilarity measure (§2.3):
//! each superpixel's histograms against the safe window's give the
//! traversability cues `X` (superpixels × cues).
//!
//! `G(s‖m) = 2 Σᵢ sᵢ ln(sᵢ / m̃ᵢ)`, `m̃ᵢ = max(mᵢ, ε)`, over the bins of two
//! L1-normalised histograms `s` (the superpixel's) and `m` (the safe
//! window's). Terms with `sᵢ = 0` are 0 (the limit of `s ln s`); the floor
//! `ε` (the authors' 1e-6, [`DEFAULT_FLOOR`]) keeps `G` finite when the
//! window has no pixel in a bin the superpixel has. With the floor the
//! floored `m̃` sums to slightly more than 1, which can make the sum
//! negative by up to `2 ln(1 + Bε)`; `G` is clamped at 0. It is at most
//! `2 ln(1/ε)` (≈ 27.6 for ε = 1e-6), reached by a superpixel whose pixels
//! all fall in one bin that the window lacks.

use std::sync::OnceLock;

use rayon::prelude::*;

use crate::descriptors::{Cue, Histograms, N_CUES};
use crate::error::{Result, TravError};

/// The floor of the authors: 1e-6.
pub const DEFAULT_FLOOR: f64 = 1e-6;

/// Checks a floor: finite, in (0, 1).
///
/// # Errors
/// [`TravError::InvalidParameter`] naming `floor`.
pub fn check_floor(floor: f64) -> Result<()> {
    if floor.is_finite() && floor > 0.0 && floor < 1.0 {
        Ok(())
    } else {
        Err(TravError::param("floor", "a number in (0, 1)", floor))
    }
}

/// `G(s‖m) = 2 Σᵢ sᵢ ln(sᵢ / max(mᵢ, floor))`, clamped at 0.
///
/// `s` and `m` are histograms of the same length, normally L1-normalised;
/// bins with `sᵢ ≤ 0` contribute nothing.
///
/// # Errors
/// [`TravError::InvalidShape`] for different lengths;
/// [`TravError::InvalidData`] for a negative or non-finite bin;
/// [`TravError::InvalidParameter`] for a bad floor.
pub fn g_statistic(s: &[f64], m: &[f64], floor: f64) -> Result<f64> {
    check_floor(floor)?;
    if s.len() != m.len() {
        return Err(TravError::shape("m", format!("{} bins like s", s.len()), format!("{} bins", m.len())));
    }
    if s.iter().chain(m).any(|v| !v.is_finite() || *v < 0.0) {
        return Err(TravError::data("histogram", "bins must be finite and >= 0"));
    }
    let mut g = 0.0;
    for (&si, &mi) in s.iter().zip(m) {
        if si > 0.0 {
            g += si * (si / mi.max(floor)).ln();
        }
    }
    Ok((2.0 * g).max(0.0))
}

/// `c ln c` for small counts.
fn c_ln_c(c: u64) -> f64 {
    static LUT: OnceLock<Vec<f64>> = OnceLock::new();
    let lut = LUT.get_or_init(|| (0..4096u64).map(|c| if c == 0 { 0.0 } else { c as f64 * (c as f64).ln() }).collect());
    match lut.get(c as usize) {
        Some(&v) => v,
        None => c as f64 * (c as f64).ln(),
    }
}

/// Regions from which the cue matrix is computed in parallel: a region's
/// six G-statistics take about a microsecond, and a split that wakes the
/// pool costs a few hundred on a busy machine.
const PARALLEL_REGIONS: usize = 512;

/// G-statistics at most this are reported as 0. The closed form
/// `(Σ c ln c − Σ c ln m̃)/t − ln t` below cancels to about 1e-14 where a
/// region's histogram is exactly the window's in proportion (a grey image's
/// saturation, all in bin 0), so values this small cannot be told from
/// rounding; the cues that matter are above 1e-3.
pub const ROUNDING: f64 = 1e-12;

/// The traversability cues of every region: `X[k·6 + j] = G(h_j^{S_k} ‖ h_j^M)`
/// (row-major, regions × the six cues of [`Cue::ALL`]), each histogram
/// L1-normalised from its weights ([`Histograms::weights_into`]), an empty
/// one uniform (see [`crate::descriptors`]). Writes into `out`, resized to
/// fit.
///
/// # Errors
/// [`TravError::InvalidParameter`] for a bad floor;
/// [`TravError::OutOfMemory`] when `out` (48 bytes a region) cannot grow.
pub fn cue_matrix(hists: &Histograms, floor: f64, out: &mut Vec<f64>) -> Result<()> {
    check_floor(floor)?;
    let n = hists.n_regions();
    // ln m̃ of the window, per cue.
    let mut ln_m: Vec<Vec<f64>> = Vec::with_capacity(N_CUES);
    for cue in Cue::ALL {
        let mut m = vec![0.0f64; cue.bins()];
        hists.normalized_into(None, cue, &mut m);
        ln_m.push(m.iter().map(|&v| v.max(floor).ln()).collect());
    }
    out.clear();
    crate::fallible::try_resize("cues: the cue matrix", out, n.saturating_mul(N_CUES), 0.0)?;
    let row = |k: usize, x: &mut [f64]| {
        let mut counts = [0u64; 32];
        for (j, cue) in Cue::ALL.iter().enumerate() {
            let total = hists.weights_into(Some(k), *cue, &mut counts);
            let counts = &counts[..cue.bins()];
            let lm = &ln_m[j];
            let g = if total == 0 {
                let b = cue.bins() as f64;
                let ln_s = -(b.ln());
                lm.iter().map(|&l| (ln_s - l) / b).sum::<f64>()
            } else {
                let t = total as f64;
                let mut a = 0.0; // Σ c ln c
                let mut bsum = 0.0; // Σ c ln m̃
                for (&c, &l) in counts.iter().zip(lm) {
                    if c > 0 {
                        a += c_ln_c(c);
                        bsum += c as f64 * l;
                    }
                }
                (a - bsum) / t - t.ln()
            };
            let g = 2.0 * g;
            x[j] = if g > ROUNDING { g } else { 0.0 };
        }
    };
    if n >= PARALLEL_REGIONS {
        out.par_chunks_mut(N_CUES).enumerate().for_each(|(k, x)| row(k, x));
    } else {
        for (k, x) in out.chunks_mut(N_CUES).enumerate() {
            row(k, x);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_worked_values() {
        // Identical histograms: 0.
        assert_eq!(g_statistic(&[0.5, 0.5], &[0.5, 0.5], 1e-6).unwrap(), 0.0);
        // s = (1, 0), m = (0.5, 0.5): 2 ln 2.
        let g = g_statistic(&[1.0, 0.0], &[0.5, 0.5], 1e-6).unwrap();
        assert!((g - 2.0 * 2f64.ln()).abs() < 1e-12);
        // Disjoint: the floor bounds it at 2 ln(1/ε).
        let g = g_statistic(&[1.0, 0.0], &[0.0, 1.0], 1e-6).unwrap();
        assert!((g - 2.0 * 1e6f64.ln()).abs() < 1e-9);
        // The floor can only push the raw sum below 0 slightly: clamped.
        let g = g_statistic(&[0.5, 0.5, 0.0], &[0.5, 0.5, 0.0], 0.1).unwrap();
        assert_eq!(g, 0.0);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(g_statistic(&[1.0], &[0.5, 0.5], 1e-6).is_err());
        assert!(g_statistic(&[f64::NAN, 1.0], &[0.5, 0.5], 1e-6).is_err());
        assert!(g_statistic(&[0.5, 0.5], &[0.5, 0.5], 0.0).is_err());
        assert!(g_statistic(&[0.5, 0.5], &[0.5, 0.5], 1.0).is_err());
    }
}
