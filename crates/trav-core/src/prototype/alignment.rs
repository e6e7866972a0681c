//! Patch-level alignment of a feature grid to superpixels (TARTS §3.4.1,
//! ablated in Table 4).
//!
//! Every rule gives each superpixel `s_k` a set of cell weights that sum to
//! one; its representative feature is `v_k = Σ_c w_kc f_c`
//! ([`aggregate`]). The rules:
//!
//! * [`Alignment::Coverage`] (the paper): the patches whose area is covered
//!   by `s_k` for **more than** `η` (default 0.85) of their area are averaged
//!   with equal weights; when there is none, the single patch of largest
//!   overlap is taken, ties broken by the patch centre nearest the
//!   superpixel's centroid (then by the lower row-major index).
//! * [`Alignment::CodeCoverage`] (the authors' code): a patch counts as
//!   covered at **≥ 0.999** of its area; when none is, every patch of maximal
//!   overlap is averaged.
//! * [`Alignment::Bilinear`] (the ablation baseline): the grid is upsampled
//!   bilinearly to every pixel and the per-pixel features are averaged over
//!   the superpixel. Sample positions follow the half-pixel convention of
//!   `torch.nn.functional.interpolate(mode="bilinear", align_corners=False)`
//!   and `cv2.resize(INTER_LINEAR)`: pixel `x` samples grid column
//!   `u = (x + 0.5)·w/W − 0.5`, clamped to `[0, w − 1]` (edge cells are
//!   replicated), likewise rows. Because interpolation is linear, the mean of
//!   the upsampled features equals the grid features weighted by the mean
//!   bilinear weights, which is what is computed (no `H×W×D` image is built).
//!
//! Overlap areas are exact: a pixel is the unit square `[x, x+1) × [y, y+1)`
//! and a patch the real-valued rectangle of [`PatchGrid`]; a pixel that
//! straddles two patches contributes the matching fraction to each. Two
//! overlaps are "equal" when they differ by less than `1e-9` of a patch area.

use rayon::prelude::*;

use crate::error::{Result, TravError};
use crate::fallible::{try_collect, try_par_collect, try_reserve, try_to_vec, try_vec, try_zeroed};
use crate::prototype::grid::{FeatureGrid, PatchGrid};

/// What the alignment's buffers are called in an out-of-memory error.
const WHAT: &str = "alignment: the superpixels' cells";

/// Threshold of "covered" in the authors' code ([`Alignment::CodeCoverage`]).
pub const CODE_COVERAGE: f64 = 0.999;
/// The paper's η_cov (§3.4.1).
pub const PAPER_ETA: f64 = 0.85;

/// How a superpixel's feature is taken from the patch grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Alignment {
    /// The paper's coverage rule with threshold `eta` in `[0, 1)`.
    Coverage { eta: f64 },
    /// The authors' code: covered at ≥ 0.999, else all maximal-overlap patches averaged.
    CodeCoverage,
    /// Bilinear upsampling of the grid, averaged per superpixel.
    Bilinear,
}

impl Default for Alignment {
    fn default() -> Self {
        Alignment::Coverage { eta: PAPER_ETA }
    }
}

/// Per-superpixel cell weights in compressed-row form: the weights of
/// superpixel `k` are `cells[offsets[k]..offsets[k+1]]` with
/// `weights[...]`, cells ascending, weights summing to one. A label with no
/// pixel has no weights.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AlignWeights {
    pub offsets: Vec<usize>,
    pub cells: Vec<u32>,
    pub weights: Vec<f64>,
    /// Pixel count of each label.
    pub pixels: Vec<u64>,
}

impl AlignWeights {
    /// Number of labels (superpixels, including empty ones).
    pub fn labels(&self) -> usize {
        self.pixels.len()
    }

    /// `(cell, weight)` pairs of label `k`.
    pub fn of(&self, k: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.offsets[k]..self.offsets[k + 1];
        self.cells[r.clone()].iter().map(|&c| c as usize).zip(self.weights[r].iter().copied())
    }
}

/// Validates a label map and returns its number of labels (maximum + 1).
///
/// # Errors
/// [`TravError::InvalidShape`] when `labels.len() != height * width`;
/// [`TravError::InvalidData`] for a negative label or one ≥ `height * width`
/// (a label map cannot have more regions than pixels).
pub fn count_regions(labels: &[i32], height: usize, width: usize) -> Result<usize> {
    let n = height * width;
    if labels.len() != n || n == 0 {
        return Err(TravError::shape(
            "labels",
            format!("a {height}x{width} label map (the image's size)"),
            format!("{} values", labels.len()),
        ));
    }
    let (mut lo, mut hi) = (i32::MAX, i32::MIN);
    for &l in labels {
        lo = lo.min(l);
        hi = hi.max(l);
    }
    if lo < 0 || hi as i64 >= n as i64 {
        return Err(TravError::data(
            "labels",
            format!("expected labels in [0, {n}), got values in [{lo}, {hi}]"),
        ));
    }
    Ok(hi as usize + 1)
}

/// One label's overlap with one cell: area and area-weighted pixel-centre sums.
#[derive(Debug, Clone, Copy)]
struct Slot {
    label: u32,
    area: f64,
    sx: f64,
    sy: f64,
}

fn slot_index(slots: &mut Vec<Slot>, label: u32, last: &mut usize) -> usize {
    if *last < slots.len() && slots[*last].label == label {
        return *last;
    }
    let i = match slots.iter().position(|s| s.label == label) {
        Some(i) => i,
        None => {
            slots.push(Slot { label, area: 0.0, sx: 0.0, sy: 0.0 });
            slots.len() - 1
        }
    };
    *last = i;
    i
}

/// Exact overlaps of every label with every cell, per cell in row-major order.
fn cell_overlaps(labels: &[i32], grid: &PatchGrid) -> Result<Vec<Vec<Slot>>> {
    let rows = try_collect(WHAT, (0..grid.rows).map(|r| grid.row_shares(r)))?;
    let cols = try_collect(WHAT, (0..grid.cols).map(|c| grid.col_shares(c)))?;
    let w = grid.width;
    let per_cell = (0..grid.cells())
        .into_par_iter()
        .map(|cell| {
            let (r, c) = (cell / grid.cols, cell % grid.cols);
            let mut slots: Vec<Slot> = Vec::with_capacity(4);
            let mut last = 0;
            for &(y, fy) in &rows[r] {
                let row = &labels[y * w..(y + 1) * w];
                let cy = y as f64 + 0.5;
                for &(x, fx) in &cols[c] {
                    let a = fy * fx;
                    let i = slot_index(&mut slots, row[x] as u32, &mut last);
                    let s = &mut slots[i];
                    s.area += a;
                    s.sx += a * (x as f64 + 0.5);
                    s.sy += a * cy;
                }
            }
            slots
        });
    try_par_collect(WHAT, per_cell)
}

/// Per-label lists of `(cell, value)` entries: label `k`'s are
/// `entries[offsets[k]..offsets[k + 1]]`.
type ByLabel<T> = (Vec<usize>, Vec<(u32, T)>);

/// Gathers per-cell entries `(label, cell, a, b, c)` into per-label lists,
/// in cell order (a counting sort: deterministic whatever the thread count).
fn by_label<T: Copy + Default>(per_cell: &[Vec<(u32, T)>], n_labels: usize) -> Result<ByLabel<T>> {
    let mut offsets = try_zeroed::<usize>(WHAT, n_labels + 1)?;
    for entries in per_cell {
        for &(l, _) in entries {
            offsets[l as usize + 1] += 1;
        }
    }
    for k in 0..n_labels {
        offsets[k + 1] += offsets[k];
    }
    let total = offsets[n_labels];
    // Every entry is written once: `next` runs through each label's range.
    let mut out: Vec<(u32, T)> = try_vec(WHAT, total, (0, T::default()))?;
    let mut next = try_to_vec(WHAT, &offsets)?;
    for (cell, entries) in per_cell.iter().enumerate() {
        for &(l, v) in entries {
            out[next[l as usize]] = (cell as u32, v);
            next[l as usize] += 1;
        }
    }
    Ok((offsets, out))
}

/// Computes the cell weights of every superpixel under `alignment`.
///
/// `labels` is the `grid.height × grid.width` label map (values in
/// `[0, n_labels)`, see [`count_regions`]).
///
/// # Errors
/// [`TravError::InvalidParameter`] for `eta` outside `[0, 1)`;
/// [`TravError::InvalidShape`] when the label map does not fit the grid.
pub fn align(labels: &[i32], n_labels: usize, grid: &PatchGrid, alignment: Alignment) -> Result<AlignWeights> {
    if labels.len() != grid.height * grid.width {
        return Err(TravError::shape(
            "labels",
            format!("a {}x{} label map", grid.height, grid.width),
            format!("{} values", labels.len()),
        ));
    }
    match alignment {
        Alignment::Coverage { eta } => {
            if !(eta.is_finite() && (0.0..1.0).contains(&eta)) {
                return Err(TravError::param("eta", "a coverage fraction in [0, 1)", eta));
            }
            coverage(labels, n_labels, grid, Some(eta))
        }
        Alignment::CodeCoverage => coverage(labels, n_labels, grid, None),
        Alignment::Bilinear => bilinear(labels, n_labels, grid),
    }
}

/// The two coverage rules; `eta = None` is the authors' code rule.
fn coverage(labels: &[i32], n_labels: usize, grid: &PatchGrid, eta: Option<f64>) -> Result<AlignWeights> {
    type Entry = (u32, (f64, f64, f64));
    let per_cell = cell_overlaps(labels, grid)?
        .into_iter()
        .map(|v| v.into_iter().map(|s| (s.label, (s.area, s.sx, s.sy))).collect());
    let per_cell: Vec<Vec<Entry>> = try_collect(WHAT, per_cell)?;
    let (offsets, entries) = by_label(&per_cell, n_labels)?;
    let area = grid.cell_area();
    let tol = 1e-9 * area;
    let choose = |k: usize| -> (Vec<u32>, Vec<f64>, u64) {
        let list = &entries[offsets[k]..offsets[k + 1]];
        if list.is_empty() {
            return (Vec::new(), Vec::new(), 0);
        }
        let total: f64 = list.iter().map(|e| e.1 .0).sum();
        let pixels = total.round() as u64;
        let covered: Vec<u32> = list
            .iter()
            .filter(|e| match eta {
                Some(eta) => e.1 .0 / area > eta,
                None => e.1 .0 / area >= CODE_COVERAGE,
            })
            .map(|e| e.0)
            .collect();
        if !covered.is_empty() {
            let w = 1.0 / covered.len() as f64;
            let n = covered.len();
            return (covered, vec![w; n], pixels);
        }
        let best = list.iter().map(|e| e.1 .0).fold(f64::MIN, f64::max);
        let ties: Vec<u32> = list.iter().filter(|e| e.1 .0 >= best - tol).map(|e| e.0).collect();
        if eta.is_none() || ties.len() == 1 {
            let w = 1.0 / ties.len() as f64;
            let n = ties.len();
            return (ties, vec![w; n], pixels);
        }
        // Paper: nearest patch centre to the superpixel centroid, then lowest index.
        let (sx, sy): (f64, f64) = list.iter().fold((0.0, 0.0), |a, e| (a.0 + e.1 .1, a.1 + e.1 .2));
        let (cx, cy) = (sx / total, sy / total);
        let mut pick = ties[0];
        let mut dmin = f64::INFINITY;
        for &c in &ties {
            let (px, py) = grid.cell_centre(c as usize / grid.cols, c as usize % grid.cols);
            let d = (px - cx).powi(2) + (py - cy).powi(2);
            if d < dmin {
                dmin = d;
                pick = c;
            }
        }
        (vec![pick], vec![1.0], pixels)
    };
    let chosen = try_par_collect(WHAT, (0..n_labels).into_par_iter().map(choose))?;
    assemble(chosen)
}

fn assemble(chosen: Vec<(Vec<u32>, Vec<f64>, u64)>) -> Result<AlignWeights> {
    let mut out = AlignWeights { offsets: vec![0], ..Default::default() };
    let total = chosen.iter().map(|c| c.0.len()).sum();
    try_reserve(WHAT, &mut out.cells, total)?;
    try_reserve(WHAT, &mut out.weights, total)?;
    try_reserve(WHAT, &mut out.offsets, chosen.len())?;
    try_reserve(WHAT, &mut out.pixels, chosen.len())?;
    for (cells, weights, pixels) in chosen {
        out.cells.extend_from_slice(&cells);
        out.weights.extend_from_slice(&weights);
        out.offsets.push(out.cells.len());
        out.pixels.push(pixels);
    }
    Ok(out)
}

/// Bilinear sample position along one axis: `(i0, i1, λ)` so that pixel `p`
/// takes `(1 − λ)·f[i0] + λ·f[i1]` (half-pixel convention, edges clamped).
fn bilinear_taps(n_px: usize, n_cells: usize) -> Result<Vec<(usize, usize, f64)>> {
    let scale = n_cells as f64 / n_px as f64;
    let taps = (0..n_px)
        .map(|p| {
            let u = ((p as f64 + 0.5) * scale - 0.5).max(0.0);
            let i0 = (u.floor() as usize).min(n_cells - 1);
            let i1 = (i0 + 1).min(n_cells - 1);
            let lam = if i1 == i0 { 0.0 } else { u - i0 as f64 };
            (i0, i1, lam)
        });
    try_collect(WHAT, taps)
}

fn bilinear(labels: &[i32], n_labels: usize, grid: &PatchGrid) -> Result<AlignWeights> {
    let ty = bilinear_taps(grid.height, grid.rows)?;
    let tx = bilinear_taps(grid.width, grid.cols)?;
    let (w, cols) = (grid.width, grid.cols);
    // Pixels are processed in blocks of the cell holding their centre; every
    // tap of such a pixel lies in the 3x3 cells around its block.
    let row_ranges = pixel_ranges(grid.height, |y| grid.row_of_pixel(y), grid.rows)?;
    let col_ranges = pixel_ranges(grid.width, |x| grid.col_of_pixel(x), grid.cols)?;
    type Acc = (u32, [f64; 9], u64);
    let per_block = (0..grid.cells())
        .into_par_iter()
        .map(|cell| {
            let (br, bc) = (cell / cols, cell % cols);
            let mut acc: Vec<Acc> = Vec::with_capacity(4);
            let mut last = 0usize;
            for y in row_ranges[br].clone() {
                let (r0, r1, ly) = ty[y];
                for x in col_ranges[bc].clone() {
                    let (c0, c1, lx) = tx[x];
                    let l = labels[y * w + x] as u32;
                    if !(last < acc.len() && acc[last].0 == l) {
                        last = acc.iter().position(|a| a.0 == l).unwrap_or_else(|| {
                            acc.push((l, [0.0; 9], 0));
                            acc.len() - 1
                        });
                    }
                    let a = &mut acc[last];
                    a.2 += 1;
                    let slot = |r: usize, c: usize| (r + 1 - br) * 3 + (c + 1 - bc);
                    a.1[slot(r0, c0)] += (1.0 - ly) * (1.0 - lx);
                    a.1[slot(r0, c1)] += (1.0 - ly) * lx;
                    a.1[slot(r1, c0)] += ly * (1.0 - lx);
                    a.1[slot(r1, c1)] += ly * lx;
                }
            }
            acc
        });
    let per_block: Vec<Vec<Acc>> = try_par_collect(WHAT, per_block)?;
    type Entry = (u32, ([f64; 9], u64));
    let per_cell = per_block.into_iter().map(|v| v.into_iter().map(|(l, a, n)| (l, (a, n))).collect());
    let per_cell: Vec<Vec<Entry>> = try_collect(WHAT, per_cell)?;
    let (offsets, entries) = by_label(&per_cell, n_labels)?;
    let chosen = (0..n_labels)
        .into_par_iter()
        .map(|k| {
            let list = &entries[offsets[k]..offsets[k + 1]];
            let pixels: u64 = list.iter().map(|e| e.1 .1).sum();
            let mut pairs: Vec<(u32, f64)> = Vec::with_capacity(list.len() * 4);
            for &(block, (acc, _)) in list {
                let (br, bc) = (block as usize / cols, block as usize % cols);
                for (s, &v) in acc.iter().enumerate() {
                    if v != 0.0 {
                        let (r, c) = (br + s / 3 - 1, bc + s % 3 - 1);
                        pairs.push(((r * cols + c) as u32, v));
                    }
                }
            }
            pairs.sort_by_key(|p| p.0); // stable: equal cells keep block order
            let mut cells: Vec<u32> = Vec::new();
            let mut weights: Vec<f64> = Vec::new();
            for (c, v) in pairs {
                if cells.last() == Some(&c) {
                    *weights.last_mut().unwrap_or(&mut 0.0) += v;
                } else {
                    cells.push(c);
                    weights.push(v);
                }
            }
            let inv = if pixels > 0 { 1.0 / pixels as f64 } else { 0.0 };
            weights.iter_mut().for_each(|v| *v *= inv);
            (cells, weights, pixels)
        });
    assemble(try_par_collect(WHAT, chosen)?)
}

/// For each cell along an axis, the range of pixels whose centre it holds.
fn pixel_ranges(n_px: usize, cell_of: impl Fn(usize) -> usize, n_cells: usize) -> Result<Vec<std::ops::Range<usize>>> {
    let mut ranges = try_vec(WHAT, n_cells, 0..0)?;
    let mut start = 0;
    for p in 0..=n_px {
        if p == n_px || (p > start && cell_of(p) != cell_of(start)) {
            ranges[cell_of(start)] = start..p;
            start = p;
        }
    }
    Ok(ranges)
}

/// The representative feature of every superpixel, `v_k = Σ_c w_kc f_c`
/// (TARTS §3.4.1 `AlignAndAggregate`), as a `K × D` row-major array. A label
/// with no pixel gets the zero vector.
///
/// # Errors
/// [`TravError::OutOfMemory`] when the `K × D` array cannot be allocated.
pub fn aggregate(weights: &AlignWeights, features: &FeatureGrid) -> Result<Vec<f32>> {
    let d = features.dim();
    let mut out = try_zeroed::<f32>("superpixel features: the aligned features", weights.labels().saturating_mul(d))?;
    out.par_chunks_mut(d).enumerate().for_each(|(k, row)| {
        let mut acc = vec![0f64; d];
        for (c, w) in weights.of(k) {
            for (a, &f) in acc.iter_mut().zip(features.cell(c)) {
                *a += w * f as f64;
            }
        }
        for (o, a) in row.iter_mut().zip(acc) {
            *o = a as f32;
        }
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(h: usize, w: usize, hh: usize, ww: usize) -> PatchGrid {
        PatchGrid::new(h, w, hh, ww).unwrap()
    }

    #[test]
    fn one_label_covers_all_patches() {
        let g = grid(2, 3, 4, 6);
        let labels = vec![0; 24];
        for a in [Alignment::default(), Alignment::CodeCoverage] {
            let w = align(&labels, 1, &g, a).unwrap();
            assert_eq!(w.cells, vec![0, 1, 2, 3, 4, 5]);
            assert!(w.weights.iter().all(|&v| (v - 1.0 / 6.0).abs() < 1e-12));
            assert_eq!(w.pixels, vec![24]);
        }
    }

    #[test]
    fn partial_coverage_uses_eta_and_falls_back() {
        // 1x2 grid over a 2x4 image: patches are 2x2 pixels. Label 1 covers
        // 3 of 4 pixels of each patch (0.75 < 0.85); label 0 the other two.
        let labels = vec![1, 1, 1, 1, 1, 0, 1, 0];
        let g = grid(1, 2, 2, 4);
        // paper: nothing covered -> largest overlap, a tie (3 vs 3) broken by
        // the centroid x = 11/6, nearer patch 0's centre (x = 1) than patch 1's (x = 3)
        let w = align(&labels, 2, &g, Alignment::default()).unwrap();
        assert_eq!(w.of(1).collect::<Vec<_>>(), vec![(0, 1.0)]);
        // authors' code: the tie is averaged
        let w = align(&labels, 2, &g, Alignment::CodeCoverage).unwrap();
        assert_eq!(w.of(1).collect::<Vec<_>>(), vec![(0, 0.5), (1, 0.5)]);
        // eta = 0.7: both patches count as covered and are averaged
        let w = align(&labels, 2, &g, Alignment::Coverage { eta: 0.7 }).unwrap();
        assert_eq!(w.of(1).collect::<Vec<_>>(), vec![(0, 0.5), (1, 0.5)]);
        assert!(align(&labels, 2, &g, Alignment::Coverage { eta: 1.0 }).is_err());
        assert!(align(&labels, 2, &g, Alignment::Coverage { eta: f64::NAN }).is_err());
    }

    #[test]
    fn ties_go_to_the_nearest_centre_or_are_averaged() {
        // 1x2 grid over 2x4; label 0 is the middle 2x2 block: 2 px in each patch.
        let labels = vec![1, 0, 0, 2, 1, 0, 0, 2];
        let g = grid(1, 2, 2, 4);
        // centroid x = 2.0 is equidistant from both centres (1, 3): lowest index wins
        let w = align(&labels, 3, &g, Alignment::default()).unwrap();
        assert_eq!(w.of(0).collect::<Vec<_>>(), vec![(0, 1.0)]);
        let w = align(&labels, 3, &g, Alignment::CodeCoverage).unwrap();
        assert_eq!(w.of(0).collect::<Vec<_>>(), vec![(0, 0.5), (1, 0.5)]);
        // shift the tie: label 0 = columns 1,2 of row 0 and column 2 of row 1 -> 2 px vs 1 px
        let labels = vec![1, 0, 0, 2, 1, 1, 0, 2];
        let w = align(&labels, 3, &g, Alignment::default()).unwrap();
        assert_eq!(w.of(0).collect::<Vec<_>>(), vec![(1, 1.0)]);
    }

    #[test]
    fn centroid_breaks_ties() {
        // 2x2 grid over 4x4 (2x2-pixel patches). Label 0 holds one pixel in
        // each patch: (1,1), (2,1), (1,2), (3,3) -> a four-way tie of overlap 1.
        let mut labels = vec![1; 16];
        for (x, y) in [(1, 1), (2, 1), (1, 2), (3, 3)] {
            labels[y * 4 + x] = 0;
        }
        let g = grid(2, 2, 4, 4);
        // patches 0,1,2,3 each hold one pixel; centroid = mean of centres (1.5,1.5),(2.5,1.5),(1.5,2.5),(3.5,3.5)
        // = (2.25, 2.25): nearest patch centre among (1,1),(3,1),(1,3),(3,3) is (3,3) -> patch 3
        let w = align(&labels, 2, &g, Alignment::default()).unwrap();
        assert_eq!(w.of(0).collect::<Vec<_>>(), vec![(3, 1.0)]);
    }

    #[test]
    fn fractional_patches_split_pixel_area() {
        // 1x2 grid over a 1x3 image: patch 0 = [0, 1.5), patch 1 = [1.5, 3).
        let labels = vec![0, 0, 1];
        let g = grid(1, 2, 1, 3);
        let w = align(&labels, 2, &g, Alignment::Coverage { eta: 0.5 }).unwrap();
        // label 0 covers patch 0 entirely and half of patch 1's area (0.5 / 1.5 = 1/3)
        assert_eq!(w.of(0).collect::<Vec<_>>(), vec![(0, 1.0)]);
        // label 1 covers 1.0 of patch 1 (2/3 > 0.5)
        assert_eq!(w.of(1).collect::<Vec<_>>(), vec![(1, 1.0)]);
        assert_eq!(w.pixels, vec![2, 1]);
    }

    #[test]
    fn bilinear_weights_match_hand_computation() {
        // 1x2 grid over a 1x4 image: u = (x + .5)/2 - .5 = -0.25, 0.25, 0.75, 1.25
        // -> clamped 0, 0.25, 0.75, 1 ; weights on cell 1: 0, .25, .75, 1
        let labels = vec![0, 0, 1, 1];
        let g = grid(1, 2, 1, 4);
        let w = align(&labels, 2, &g, Alignment::Bilinear).unwrap();
        let l0: Vec<_> = w.of(0).collect();
        assert_eq!(l0.len(), 2);
        assert!((l0[0].1 - 0.875).abs() < 1e-12 && (l0[1].1 - 0.125).abs() < 1e-12);
        let l1: Vec<_> = w.of(1).collect();
        assert!((l1[0].1 - 0.125).abs() < 1e-12 && (l1[1].1 - 0.875).abs() < 1e-12);
    }

    #[test]
    fn empty_labels_and_bad_maps() {
        let labels = vec![0, 0, 2, 2];
        assert_eq!(count_regions(&labels, 2, 2).unwrap(), 3);
        let w = align(&labels, 3, &grid(1, 1, 2, 2), Alignment::default()).unwrap();
        assert_eq!(w.of(1).count(), 0);
        assert_eq!(w.pixels, vec![2, 0, 2]);
        assert!(count_regions(&[0, -1, 0, 0], 2, 2).is_err());
        assert!(count_regions(&[0, 4, 0, 0], 2, 2).is_err());
        assert!(count_regions(&[0, 0, 0], 2, 2).is_err());
    }

    #[test]
    fn aggregate_weights_features() {
        let labels = vec![0, 0, 2, 2];
        let g = grid(1, 2, 1, 4);
        let w = align(&labels, 3, &g, Alignment::default()).unwrap();
        let f = [1.0f32, 0.0, 0.0, 2.0];
        let v = aggregate(&w, &FeatureGrid::new(&f, 1, 2, 2).unwrap()).unwrap();
        assert_eq!(v, vec![1.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
    }

    #[test]
    fn same_result_on_any_thread_count() {
        let (hh, ww) = (37, 53);
        let labels: Vec<i32> = (0..hh * ww).map(|i| (((i / ww) / 7) * 8 + (i % ww) / 7) as i32).collect();
        let n = count_regions(&labels, hh, ww).unwrap();
        let g = grid(5, 7, hh, ww);
        for a in [Alignment::default(), Alignment::CodeCoverage, Alignment::Bilinear] {
            let run = |t: usize| {
                rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap().install(|| align(&labels, n, &g, a).unwrap())
            };
            assert_eq!(run(1), run(4));
        }
    }
}
