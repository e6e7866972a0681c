//! Cosine similarity of superpixel features to the prototype, min–max
//! normalised (TARTS §3.4.2).
//!
//! `c_k = v_k · p / (‖v_k‖ ‖p‖)`; with several prototypes (an extension of
//! the paper) a superpixel scores its best match, `max_j cos(v_k, p_j)`.
//! A superpixel whose feature is the zero vector scores 0 (cosine is
//! undefined there; 0 is "unrelated").

use rayon::prelude::*;

use crate::error::{Result, TravError};
use crate::fallible::{try_collect, try_par_collect};

/// What the scores are called in an out-of-memory error.
const WHAT: &str = "matching: the superpixels' similarities";

/// Scores whose range `max − min` is at most this are "constant": the
/// normalised map is undefined and [`min_max_normalise`] reports no contrast.
pub const MIN_RANGE: f64 = 1e-6;

/// A borrowed `P × D` array of prototypes, each finite and non-zero.
#[derive(Debug, Clone, Copy)]
pub struct Prototypes<'a> {
    data: &'a [f32],
    count: usize,
    dim: usize,
}

impl<'a> Prototypes<'a> {
    /// Wraps `data` as `count` prototypes of dimension `dim`.
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] for an empty array or a length mismatch;
    /// [`TravError::InvalidData`] for a non-finite value or a zero vector
    /// (whose cosine with anything is undefined).
    pub fn new(data: &'a [f32], count: usize, dim: usize) -> Result<Self> {
        if count == 0 || dim == 0 || data.len() != count * dim {
            return Err(TravError::shape(
                "prototype",
                format!("{count} x {dim} values (k prototypes of the features' dimension)"),
                format!("{} values", data.len()),
            ));
        }
        for (j, p) in data.chunks(dim).enumerate() {
            if p.iter().any(|v| !v.is_finite()) {
                return Err(TravError::data("prototype", format!("prototype {j} holds NaN or infinite values")));
            }
            if p.iter().all(|&v| v == 0.0) {
                return Err(TravError::data("prototype", format!("prototype {j} is the zero vector; cosine similarity is undefined")));
            }
        }
        Ok(Self { data, count, dim })
    }

    /// Number of prototypes.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Dimension `D`.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Prototype `j`.
    pub fn get(&self, j: usize) -> &'a [f32] {
        &self.data[j * self.dim..(j + 1) * self.dim]
    }
}

fn norm(v: &[f32]) -> f64 {
    v.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>().sqrt()
}

/// Cosine similarity of each row of `regions` (`K × D`) to its best
/// prototype.
///
/// # Errors
/// [`TravError::InvalidShape`] when the dimensions differ;
/// [`TravError::OutOfMemory`] when the scores cannot be allocated.
pub fn cosine_scores(regions: &[f32], prototypes: &Prototypes) -> Result<Vec<f64>> {
    let d = prototypes.dim();
    if regions.len() % d != 0 {
        return Err(TravError::shape(
            "features",
            format!("feature dimension {d} (the prototype's)"),
            format!("{} values, not a multiple of {d}", regions.len()),
        ));
    }
    let pn = try_collect(WHAT, (0..prototypes.count()).map(|j| norm(prototypes.get(j))))?;
    let scores = regions
        .par_chunks(d)
        .map(|v| {
            let vn = norm(v);
            if vn == 0.0 {
                return 0.0;
            }
            (0..prototypes.count())
                .map(|j| {
                    let dot: f64 = v.iter().zip(prototypes.get(j)).map(|(&a, &b)| a as f64 * b as f64).sum();
                    (dot / (vn * pn[j])).clamp(-1.0, 1.0)
                })
                .fold(f64::NEG_INFINITY, f64::max)
        });
    try_par_collect(WHAT, scores)
}

/// Min–max normalises the scores of the labels marked `present` to `[0, 1]`
/// (absent labels get 0). Returns `None` when fewer than two distinct
/// values exist (range ≤ [`MIN_RANGE`]): constant similarities carry no
/// contrast, the "target absent" case of TARTS §5.
///
/// # Errors
/// [`TravError::OutOfMemory`] when the normalised scores cannot be
/// allocated.
pub fn min_max_normalise(scores: &[f64], present: &[bool]) -> Result<Option<Vec<f64>>> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (&s, &p) in scores.iter().zip(present) {
        if p {
            lo = lo.min(s);
            hi = hi.max(s);
        }
    }
    // written so that NaN (no present label) also means "no contrast"
    if hi - lo <= MIN_RANGE || (hi - lo).is_nan() {
        return Ok(None);
    }
    let r = hi - lo;
    let normalised = scores.iter().zip(present).map(|(&s, &p)| if p { ((s - lo) / r).clamp(0.0, 1.0) } else { 0.0 });
    try_collect(WHAT, normalised).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_of_known_vectors() {
        let p = [1.0f32, 0.0];
        let protos = Prototypes::new(&p, 1, 2).unwrap();
        let regions = [2.0f32, 0.0, 0.0, 3.0, -1.0, 1.0, 0.0, 0.0];
        let c = cosine_scores(&regions, &protos).unwrap();
        assert!((c[0] - 1.0).abs() < 1e-12);
        assert!(c[1].abs() < 1e-12);
        assert!((c[2] + 0.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(c[3], 0.0);
    }

    #[test]
    fn several_prototypes_take_the_best() {
        let p = [1.0f32, 0.0, 0.0, 1.0];
        let protos = Prototypes::new(&p, 2, 2).unwrap();
        let c = cosine_scores(&[0.0, 5.0], &protos).unwrap();
        assert!((c[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_prototypes_are_rejected() {
        assert!(Prototypes::new(&[0.0, 0.0], 1, 2).is_err());
        assert!(Prototypes::new(&[f32::NAN, 1.0], 1, 2).is_err());
        assert!(Prototypes::new(&[1.0, 1.0, 1.0], 1, 2).is_err());
    }

    #[test]
    fn normalisation_and_constant_scores() {
        let s = [0.2, 0.6, 0.4, 9.0];
        let present = [true, true, true, false];
        let n = min_max_normalise(&s, &present).unwrap().unwrap();
        let want = [0.0, 1.0, 0.5, 0.0];
        assert!(n.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{n:?}");
        assert!(min_max_normalise(&[0.3, 0.3], &[true, true]).unwrap().is_none());
        assert!(min_max_normalise(&[0.3], &[true]).unwrap().is_none());
    }
}
