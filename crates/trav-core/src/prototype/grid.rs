//! Geometry of a ViT patch-feature grid laid over the image it came from.
//!
//! A backbone turns an `H × W` image into an `h × w` grid of feature vectors
//! (it resizes each side to a multiple of the patch size first, so a cell need
//! not be a whole number of pixels). Cell `(i, j)` describes the image region
//! rows `[i·H/h, (i+1)·H/h)`, columns `[j·W/w, (j+1)·W/w)`, with real-valued
//! boundaries. Pixel `(x, y)` is the unit square `[x, x+1) × [y, y+1)`.
//!
//! This is the mapping of TARTS §3.4.1 ("map its spatial extent onto the
//! h × w patch grid") and of the footprint downsampling of §3.5.2
//! ([`crate::footprint::patch_grid`], which computes the same overlaps from
//! floating-point extents; a test below checks that the two agree).

use crate::error::{Result, TravError};

/// A borrowed `h × w × D` grid of `f32` features, row-major, channels last
/// (the NumPy C-contiguous layout of a backbone's output).
#[derive(Debug, Clone, Copy)]
pub struct FeatureGrid<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    dim: usize,
}

impl<'a> FeatureGrid<'a> {
    /// Wraps `data` (length `rows * cols * dim`).
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] when a size is zero or the length differs.
    pub fn new(data: &'a [f32], rows: usize, cols: usize, dim: usize) -> Result<Self> {
        if rows == 0 || cols == 0 || dim == 0 {
            return Err(TravError::shape(
                "features",
                "a non-empty (h, w, D) grid",
                format!("({rows}, {cols}, {dim})"),
            ));
        }
        let n = rows
            .checked_mul(cols)
            .and_then(|n| n.checked_mul(dim))
            .ok_or_else(|| TravError::shape("features", "a size that fits in memory", format!("({rows}, {cols}, {dim})")))?;
        if data.len() != n {
            return Err(TravError::shape(
                "features",
                format!("{n} values for ({rows}, {cols}, {dim})"),
                format!("{} values", data.len()),
            ));
        }
        Ok(Self { data, rows, cols, dim })
    }

    /// Grid height `h` (patch rows).
    #[inline]
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Grid width `w` (patch columns).
    #[inline]
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Feature dimension `D`.
    #[inline]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of cells `h · w`.
    #[inline]
    pub fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// The feature of cell `c` (row-major index `i · w + j`).
    #[inline]
    pub fn cell(&self, c: usize) -> &'a [f32] {
        &self.data[c * self.dim..(c + 1) * self.dim]
    }

    /// All values, row-major.
    #[inline]
    pub fn data(&self) -> &'a [f32] {
        self.data
    }

    /// Checks that every value is finite.
    ///
    /// # Errors
    /// [`TravError::InvalidData`] naming how many values are NaN or infinite
    /// and the first patch that holds one: a model that produces them is
    /// broken, and no similarity computed from them would mean anything.
    pub fn require_finite(&self, name: &'static str) -> Result<()> {
        let bad = self.data.iter().filter(|v| !v.is_finite()).count();
        if bad == 0 {
            return Ok(());
        }
        let first = self.data.iter().position(|v| !v.is_finite()).unwrap_or(0) / self.dim;
        Err(TravError::data(
            name,
            format!(
                "{bad} values are NaN or infinite (first in patch ({}, {})); the backbone produced invalid features",
                first / self.cols,
                first % self.cols
            ),
        ))
    }
}

/// The patch grid of an `h × w` feature map over an `H × W` image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PatchGrid {
    /// Patch rows `h`.
    pub rows: usize,
    /// Patch columns `w`.
    pub cols: usize,
    /// Image height `H` in pixels.
    pub height: usize,
    /// Image width `W` in pixels.
    pub width: usize,
}

/// One pixel's share of a cell along one axis: pixel index and the length of
/// `[p, p+1) ∩ cell` (in pixels, in `(0, 1]`).
pub type Share = (usize, f64);

impl PatchGrid {
    /// The grid of `rows × cols` cells over a `height × width` image.
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] unless `1 ≤ rows ≤ height` and
    /// `1 ≤ cols ≤ width` (every patch must span at least one pixel: a grid
    /// finer than the image does not come from a patch-based backbone).
    pub fn new(rows: usize, cols: usize, height: usize, width: usize) -> Result<Self> {
        if rows == 0 || cols == 0 || rows > height || cols > width {
            return Err(TravError::shape(
                "features",
                format!("a patch grid of at most {height}x{width} cells (one pixel per patch or more) for a {height}x{width} image"),
                format!("a {rows}x{cols} grid"),
            ));
        }
        Ok(Self { rows, cols, height, width })
    }

    /// Number of cells.
    #[inline]
    pub fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// Height of one cell in pixels, `H / h`.
    #[inline]
    pub fn cell_height(&self) -> f64 {
        self.height as f64 / self.rows as f64
    }

    /// Width of one cell in pixels, `W / w`.
    #[inline]
    pub fn cell_width(&self) -> f64 {
        self.width as f64 / self.cols as f64
    }

    /// Area of one cell in pixels, `(H / h)(W / w)`.
    #[inline]
    pub fn cell_area(&self) -> f64 {
        self.cell_height() * self.cell_width()
    }

    /// Centre `(x, y)` of cell `(row, col)` in image coordinates (pixel
    /// `(x, y)` spans `[x, x+1) × [y, y+1)`, so pixel centres are at `+0.5`).
    #[inline]
    pub fn cell_centre(&self, row: usize, col: usize) -> (f64, f64) {
        ((col as f64 + 0.5) * self.cell_width(), (row as f64 + 0.5) * self.cell_height())
    }

    /// The pixels along one axis that overlap cell `cell` of `n_cells` over
    /// `n_px` pixels, each with the length of its overlap. Boundaries are
    /// computed in exact rational arithmetic (`cell · n_px / n_cells`), so
    /// integer boundaries give shares of exactly 1.
    pub fn shares(n_px: usize, n_cells: usize, cell: usize) -> Vec<Share> {
        let lo_num = cell * n_px; // boundary = lo_num / n_cells
        let hi_num = (cell + 1) * n_px;
        let first = lo_num / n_cells;
        let last = hi_num.div_ceil(n_cells); // exclusive
        let mut out = Vec::with_capacity(last - first);
        for p in first..last.min(n_px) {
            // overlap of [p, p+1) with [lo, hi), scaled by n_cells to stay integral
            let a = (p * n_cells).max(lo_num);
            let b = ((p + 1) * n_cells).min(hi_num);
            if b > a {
                out.push((p, (b - a) as f64 / n_cells as f64));
            }
        }
        out
    }

    /// Pixel rows overlapping patch row `row`, with their overlap lengths.
    pub fn row_shares(&self, row: usize) -> Vec<Share> {
        Self::shares(self.height, self.rows, row)
    }

    /// Pixel columns overlapping patch column `col`, with their overlap lengths.
    pub fn col_shares(&self, col: usize) -> Vec<Share> {
        Self::shares(self.width, self.cols, col)
    }

    /// The patch row whose span holds the centre of pixel row `y`.
    #[inline]
    pub fn row_of_pixel(&self, y: usize) -> usize {
        // centre y + 0.5 lies in cell floor((y + 0.5) h / H) = floor((2y + 1) h / 2H)
        ((2 * y + 1) * self.rows / (2 * self.height)).min(self.rows - 1)
    }

    /// The patch column whose span holds the centre of pixel column `x`.
    #[inline]
    pub fn col_of_pixel(&self, x: usize) -> usize {
        ((2 * x + 1) * self.cols / (2 * self.width)).min(self.cols - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_cells_have_unit_shares() {
        let s = PatchGrid::shares(480, 30, 2);
        assert_eq!(s.len(), 16);
        assert_eq!(s[0], (32, 1.0));
        assert!(s.iter().all(|&(_, f)| f == 1.0));
    }

    #[test]
    fn fractional_cells_split_pixels() {
        // 10 pixels over 4 cells: boundaries 0, 2.5, 5, 7.5, 10
        let s = PatchGrid::shares(10, 4, 1);
        assert_eq!(s, vec![(2, 0.5), (3, 1.0), (4, 1.0)]);
        let total: f64 = (0..4).flat_map(|c| PatchGrid::shares(10, 4, c)).map(|(_, f)| f).sum();
        assert_eq!(total, 10.0);
    }

    #[test]
    fn pixel_to_cell_uses_the_centre() {
        let g = PatchGrid::new(4, 3, 10, 9).unwrap();
        // rows: cells of 2.5 px; pixel 2 has centre 2.5 -> cell 1; pixel 1 centre 1.5 -> cell 0
        assert_eq!(g.row_of_pixel(1), 0);
        assert_eq!(g.row_of_pixel(2), 1);
        assert_eq!(g.row_of_pixel(9), 3);
        assert_eq!(g.col_of_pixel(2), 0);
        assert_eq!(g.col_of_pixel(3), 1);
        assert_eq!(g.cell_centre(0, 0), (1.5, 1.25));
    }

    #[test]
    fn agrees_with_the_footprint_patch_coverage() {
        // the coverage of a mask computed from these shares equals
        // footprint::patch_grid::patch_coverage on the same geometry
        for (hh, ww, h, w) in [(48usize, 64usize, 3usize, 4usize), (45, 61, 4, 5), (37, 29, 37, 29)] {
            let mask: Vec<bool> = (0..hh * ww).map(|i| ((i * 2654435761usize) >> 5) % 3 == 0).collect();
            let g = PatchGrid::new(h, w, hh, ww).unwrap();
            let theirs = crate::footprint::patch_grid::patch_coverage(&mask, hh, ww, (h, w)).unwrap();
            for r in 0..h {
                for c in 0..w {
                    let mut a = 0.0;
                    for &(y, fy) in &g.row_shares(r) {
                        for &(x, fx) in &g.col_shares(c) {
                            if mask[y * ww + x] {
                                a += fy * fx;
                            }
                        }
                    }
                    assert!((a / g.cell_area() - theirs[r * w + c]).abs() < 1e-9, "{hh}x{ww} / {h}x{w} at ({r}, {c})");
                }
            }
        }
    }

    #[test]
    fn rejects_grids_finer_than_the_image() {
        assert!(PatchGrid::new(11, 3, 10, 9).is_err());
        assert!(PatchGrid::new(0, 3, 10, 9).is_err());
        assert!(FeatureGrid::new(&[0.0; 6], 1, 2, 3).is_ok());
        assert!(FeatureGrid::new(&[0.0; 6], 1, 2, 2).is_err());
        let bad = [0.0, f32::NAN, 0.0, 0.0, f32::INFINITY, 0.0];
        let e = FeatureGrid::new(&bad, 1, 2, 3).unwrap().require_finite("features").unwrap_err();
        assert!(e.to_string().contains("2 values are NaN or infinite"), "{e}");
    }
}
