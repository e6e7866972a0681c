//! From a pixel mask to the backbone's patch grid, and the masked mean of
//! a feature grid (TARTS §3.5.2: `M_patch`, "each patch is labeled
//! positive if the majority of its pixels are traversable", and
//! `f_new = (1/|M⁺_patch|) Σ_{(i,j) ∈ M⁺_patch} F_t(i, j)`).
//!
//! Cell geometry (shared with the TARTS alignment kernels): on an `H × W`
//! image and an `h × w` grid, cell `(i, j)` covers rows `[i·H/h, (i+1)·H/h)`
//! and columns `[j·W/w, (j+1)·W/w)`, real-valued. Pixel `(r, c)` is the unit
//! square `[r, r+1) × [c, c+1)`. A cell's **coverage** is the area of its
//! masked pixels inside it over its area; a cell is **positive** when its
//! coverage is strictly greater than the threshold (0.5: a strict majority).

use rayon::prelude::*;

use crate::error::{Result, TravError};
use crate::fallible::{try_collect, try_zeroed};
use crate::prototype::grid::{PatchGrid, Share};

fn check_dims(height: usize, width: usize, grid: (usize, usize)) -> Result<()> {
    if height == 0 || width == 0 {
        return Err(TravError::shape("mask", "a non-empty H×W mask", format!("{height}×{width}")));
    }
    if grid.0 == 0 || grid.1 == 0 {
        return Err(TravError::param("grid_shape", "two positive sizes (h, w)", format!("{:?}", grid)));
    }
    Ok(())
}

/// Coverage of each cell of an `h × w` grid by the row-major `height ×
/// width` mask (see the module docs), row-major `h·w` values in `[0, 1]`.
///
/// # Errors
/// `InvalidShape` for an empty mask or a mask buffer of the wrong length;
/// `InvalidParameter` for a zero grid size; `OutOfMemory` when the grid
/// (8 bytes a cell) cannot be allocated.
pub fn patch_coverage(mask: &[bool], height: usize, width: usize, grid: (usize, usize)) -> Result<Vec<f64>> {
    check_dims(height, width, grid)?;
    if mask.len() != height * width {
        return Err(TravError::shape("mask", format!("{} values ({height}×{width})", height * width), mask.len()));
    }
    let (gh, gw) = grid;
    const WHAT: &str = "patch grid: the coverage of the cells";
    // The cell geometry of the TARTS alignment kernels (exact boundaries).
    let cols: Vec<Vec<Share>> = try_collect(WHAT, (0..gw).map(|j| PatchGrid::shares(width, gw, j)))?;
    let cell_area = (height as f64 / gh as f64) * (width as f64 / gw as f64);
    let mut out = try_zeroed::<f64>(WHAT, gh.saturating_mul(gw))?;
    out.par_chunks_mut(gw).enumerate().for_each(|(i, acc)| {
        for (r, wr) in PatchGrid::shares(height, gh, i) {
            let line = &mask[r * width..(r + 1) * width];
            for (a, shares) in acc.iter_mut().zip(&cols) {
                let covered: f64 = shares.iter().filter(|&&(p, _)| line[p]).map(|&(_, len)| len).sum();
                *a += wr * covered;
            }
        }
        acc.iter_mut().for_each(|a| *a = (*a / cell_area).clamp(0.0, 1.0));
    });
    Ok(out)
}

/// The positive cells: coverage strictly above `threshold`.
///
/// # Errors
/// As [`patch_coverage`]; `threshold` outside `[0, 1)`.
pub fn patch_mask(mask: &[bool], height: usize, width: usize, grid: (usize, usize), threshold: f64) -> Result<Vec<bool>> {
    if !(0.0..1.0).contains(&threshold) {
        return Err(TravError::param("threshold", "a number in [0, 1)", threshold));
    }
    try_collect("patch grid: the positive cells", patch_coverage(mask, height, width, grid)?.into_iter().map(|c| c > threshold))
}

/// The mean feature vector over the positive cells of `mask` (`h·w`
/// values) of the row-major `h × w × d` grid `features`; accumulated in
/// f64. `None` when no cell is positive.
///
/// # Errors
/// `InvalidShape` when the buffers do not match `h × w × d` or `d = 0`;
/// `InvalidData` naming the first non-finite feature under the mask.
pub fn masked_mean<T>(features: &[T], h: usize, w: usize, d: usize, mask: &[bool]) -> Result<Option<Vec<f64>>>
where
    T: Copy + Into<f64>,
{
    if d == 0 || h == 0 || w == 0 || features.len() != h * w * d {
        return Err(TravError::shape("features", "a non-empty h×w×D grid", format!("{} values for {h}×{w}×{d}", features.len())));
    }
    if mask.len() != h * w {
        return Err(TravError::shape("mask", format!("an h×w = {h}×{w} mask, like the feature grid"), format!("{} values", mask.len())));
    }
    let mut sum = try_zeroed::<f64>("masked mean: the sums", d)?;
    let mut count = 0usize;
    for (k, _) in mask.iter().enumerate().filter(|(_, &m)| m) {
        let f = &features[k * d..(k + 1) * d];
        for (s, &v) in sum.iter_mut().zip(f) {
            let v: f64 = v.into();
            if !v.is_finite() {
                return Err(TravError::data("features", format!("patch ({}, {}) holds {v}, expected finite values", k / w, k % w)));
            }
            *s += v;
        }
        count += 1;
    }
    if count == 0 {
        return Ok(None);
    }
    Ok(Some(sum.into_iter().map(|s| s / count as f64).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_cells_are_pixel_counts() {
        // 4×4 mask, 2×2 grid: each cell is 2×2 pixels.
        let m = [
            true, true, false, false, //
            true, false, false, false, //
            false, false, true, true, //
            false, false, true, true,
        ];
        assert_eq!(patch_coverage(&m, 4, 4, (2, 2)).unwrap(), vec![0.75, 0.0, 0.0, 1.0]);
        assert_eq!(patch_mask(&m, 4, 4, (2, 2), 0.5).unwrap(), vec![true, false, false, true]);
    }

    #[test]
    fn fractional_cells() {
        // 3 columns into 2 cells of 1.5: cell 0 = pixel 0 + half of pixel 1.
        let m = [false, true, false];
        let c = patch_coverage(&m, 1, 3, (1, 2)).unwrap();
        assert!((c[0] - 0.5 / 1.5).abs() < 1e-15 && (c[1] - 0.5 / 1.5).abs() < 1e-15);
        // Exactly half is not a majority.
        assert_eq!(patch_mask(&[true, false], 1, 2, (1, 1), 0.5).unwrap(), vec![false]);
        // More cells than pixels: each cell takes the pixel it lies in.
        assert_eq!(patch_coverage(&[true, false], 1, 2, (1, 4)).unwrap(), vec![1.0, 1.0, 0.0, 0.0]);
    }

    #[test]
    fn masked_mean_and_empty() {
        let f: Vec<f32> = (0..12).map(|v| v as f32).collect(); // 2×2×3
        let m = [true, false, false, true];
        assert_eq!(masked_mean(&f, 2, 2, 3, &m).unwrap().unwrap(), vec![4.5, 5.5, 6.5]);
        assert_eq!(masked_mean(&f, 2, 2, 3, &[false; 4]).unwrap(), None);
        let mut g = f.clone();
        g[10] = f32::NAN;
        assert!(masked_mean(&g, 2, 2, 3, &m).unwrap_err().to_string().contains("patch (1, 1)"));
        // NaN outside the mask does not matter.
        assert!(masked_mean(&g, 2, 2, 3, &[true, false, false, false]).is_ok());
        assert!(masked_mean(&f, 2, 2, 3, &[true; 3]).is_err());
    }

    #[test]
    fn same_coverage_on_any_thread_count() {
        let m: Vec<bool> = (0..97 * 131).map(|i| (i * 7919) % 11 < 5).collect();
        let run = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap().install(|| patch_coverage(&m, 97, 131, (13, 17)).unwrap());
        let one = run(1);
        assert_eq!(one, run(4));
    }

    #[test]
    fn bad_dims() {
        assert!(patch_coverage(&[], 0, 4, (1, 1)).is_err());
        assert!(patch_coverage(&[true; 4], 2, 2, (0, 1)).unwrap_err().to_string().starts_with("grid_shape"));
        assert!(patch_mask(&[true; 4], 2, 2, (1, 1), 1.0).is_err());
    }
}
