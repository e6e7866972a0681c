//! SLIC superpixels (Achanta et al., "SLIC superpixels compared to
//! state-of-the-art superpixel methods", TPAMI 2012), in CIELAB.
//!
//! # Algorithm as implemented
//!
//! 1. **Colour.** The image is converted to planar CIELAB
//!    ([`crate::color::lab_planes`], scikit-image's `rgb2lab` formula; a grey
//!    image is L with a = b = 0).
//! 2. **Seeds** (module `seeds`). `n_segments = K` seeds on a regular grid of
//!    `ny × nx` cells (`nx·ny ≈ K`, cells as square as the image allows), one
//!    at the centre pixel of each cell. As in the paper (§3.1), each seed is
//!    then moved to the lowest-gradient position of its 3×3 neighbourhood,
//!    the gradient being `‖I(x+1,y) − I(x−1,y)‖² + ‖I(x,y+1) − I(x,y−1)‖²` in
//!    Lab (skipped when cells are narrower than 3 pixels). Every pixel starts
//!    with the label of its grid cell.
//! 3. **Assignment.** Each pixel takes the label of the centre minimising
//!    the paper's distance (eq. 1 with `N_s = S`, `N_c = m`):
//!    `D² = d_lab² + (d_xy / S)² · m²`, `S = sqrt(N / K)` for `N` pixels,
//!    `m = compactness`, among the centres whose `2S × 2S` search window (±
//!    one cell step around the centre, as in the paper; scikit-image
//!    searches ± 2 steps) contains the pixel. Ties go to the lower centre
//!    index. A pixel that no window reaches keeps its previous label (as in
//!    the authors' reference code, which resets the distances but not the
//!    labels). [`Distance::Manhattan`] replaces `D` by fast-slic's metric.
//! 4. **Update.** Each centre moves to the mean (L, a, b, x, y) of its
//!    pixels; a centre left without pixels stays where it is.
//! 5. Steps 3–4 repeat `max_iter` times (the paper: 10). With
//!    [`SlicParams::subsample`] `= s > 1` (default 4; fast-slic uses 3), the
//!    iterations before the last assign and average only one row in `s`
//!    (rows `y ≡ i mod s` in iteration `i`); the last assigns every row.
//!    With `s = 1` (the paper's k-means) the loop stops early when an
//!    assignment changes no label: a fixed point, so the result is the one
//!    of all iterations.
//! 6. **Connectivity** ([`super::connectivity`]): each 4-connected piece of
//!    a label is a component; the largest component of each label (the
//!    superpixel's body) and every component of at least `min_size_factor ·
//!    N / seeds` pixels keep a label of their own, and the smaller disjoint
//!    fragments join a neighbouring superpixel ([`FragmentMerge`]: by default
//!    the one met earlier in raster order, as in the authors' code).
//!
//! # Parallel schedule and determinism
//!
//! Rows are cut into bands of [`BAND`] rows; a band is processed by one
//! task, which visits, for each of its rows, the centres whose window meets
//! the row in increasing index order. No two tasks write the same pixel, and
//! the visiting order does not depend on the schedule. Centre means are
//! summed per row (runs of equal labels, in a fixed order) and then added
//! row by row in one fixed order, so the result is bit-identical whatever
//! the number of threads. The distance loop (module `kernel`) exists for AVX2
//! (chosen at run time), SSE2 and portable code, all giving the same bits.
//!
//! # Mask
//!
//! With a mask, only pixels where it is true are segmented; the others get
//! label −1. `N` becomes the number of pixels in the mask, the seed grid
//! covers the mask's bounding box with spacing `sqrt(N / K)`, and a cell
//! whose centre pixel lies outside the mask is seeded at the in-mask pixel
//! of the cell nearest its centre (cells without in-mask pixels get no
//! seed). An all-true mask gives exactly the result without a mask; an
//! all-false mask gives −1 everywhere; `K` above the mask's pixel count is
//! lowered to it. Pixels outside the mask cost nothing in the distance loop
//! (their best distance starts at −∞).

mod kernel;
mod seeds;
mod sums;

use rayon::prelude::*;

use super::connectivity::enforce_connectivity;
pub use super::connectivity::FragmentMerge;
use crate::color::{lab_planes, LabPlanes};
use crate::error::{require_iterations, require_positive, Result, TravError};
use crate::fallible::{try_collect, try_push, try_vec, try_zeroed};
use crate::image::ImageU8;
use crate::labels::compact_labels;
use kernel::{Kernel, Probe, Row};
use seeds::{seed, Seeding};
use sums::{row_sums, update_centers, RowPrefix, RunSum};

/// Rows per parallel task.
pub const BAND: usize = 8;

/// Parameters of [`slic`]; `Default` gives the TARTS settings (K = 400,
/// compactness 30) with the paper's 10 iterations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlicParams {
    /// Number of seeds requested, `K`; the number of superpixels returned
    /// is close to it (connectivity enforcement adds and removes a few).
    pub n_segments: usize,
    /// `m` of the paper: weight of the spatial distance against the Lab
    /// distance; larger values give more compact, regular superpixels.
    pub compactness: f64,
    /// Maximum number of assignment/update iterations (≥ 1).
    pub max_iter: usize,
    /// Make every superpixel one 4-connected region (see module docs, step
    /// 6). When false, the raw k-means labels are returned (renumbered from
    /// 0 in raster order), and a label may consist of several disconnected
    /// pieces.
    pub enforce_connectivity: bool,
    /// Disjoint fragments smaller than this fraction of the nominal
    /// superpixel size `N / seeds` are merged into a neighbour
    /// (scikit-image's default 0.5; fast-slic uses 0.25). In [0, 1]; only
    /// used with connectivity enforcement.
    pub min_size_factor: f64,
    /// Where fragments below the minimum size go (only used with
    /// connectivity enforcement).
    pub merge: FragmentMerge,
    /// The distance `D` (see [`Distance`]).
    pub distance: Distance,
    /// Row subsampling of the iterations before the last: iteration `i`
    /// assigns and averages only the rows `y ≡ i (mod subsample)`; the last
    /// iteration assigns every row. 1 is the paper's full k-means; larger
    /// values trade accuracy of the intermediate centres for speed. At
    /// least 1; default 4 (fast-slic uses 3): on the labelled images,
    /// boundary recall and undersegmentation error do not change between 1
    /// and 5 (`docs/slic.md`).
    pub subsample: usize,
}

impl Default for SlicParams {
    fn default() -> Self {
        Self {
            n_segments: 400,
            compactness: 30.0,
            max_iter: 10,
            enforce_connectivity: true,
            min_size_factor: 0.5,
            merge: FragmentMerge::Earlier,
            distance: Distance::Euclidean,
            subsample: 4,
        }
    }
}

/// The distance between a pixel and a cluster centre.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Distance {
    /// The paper's eq. 1: `D = sqrt(d_lab² + (d_xy / S)² · m²)`, Euclidean in
    /// Lab and in the image plane (scikit-image's metric and scale).
    #[default]
    Euclidean,
    /// `D = |ΔL| + |Δa| + |Δb| + (m / S)(|Δx| + |Δy|)`: Manhattan in both, the
    /// metric of fast-slic (which the TARTS authors use), with the same
    /// meaning of `m` as its `compactness`.
    Manhattan,
}

/// SLIC superpixels of an 8-bit RGB or grey image (Achanta et al., 2012).
///
/// Returns a row-major `height × width` label map, contiguous from 0 in
/// raster order of first appearance; with a `mask`, pixels outside it are −1.
/// With `enforce_connectivity`, every label is one 4-connected region.
///
/// # Errors
/// [`TravError::InvalidParameter`] when `n_segments` is outside
/// `[1, height·width]`, `compactness` is not finite and positive,
/// `max_iter` or `subsample` is 0, or `min_size_factor` is outside [0, 1];
/// [`TravError::InvalidShape`] when the mask's length is not `height·width`;
/// [`TravError::OutOfMemory`] when the image (or `n_segments`) is too large
/// for the memory available (about 70 bytes a pixel, and over 100 a seed).
///
/// # Example
/// ```
/// use trav_core::{ImageU8, superpixels::slic::{slic, SlicParams}};
/// let data: Vec<u8> = (0..64 * 48 * 3).map(|i| (i % 251) as u8).collect();
/// let img = ImageU8::new(&data, 48, 64, 3).unwrap();
/// let params = SlicParams { n_segments: 12, ..Default::default() };
/// let labels = slic(img, None, &params).unwrap();
/// assert_eq!(labels.len(), 64 * 48);
/// ```
pub fn slic(image: ImageU8<'_>, mask: Option<&[bool]>, params: &SlicParams) -> Result<Vec<i32>> {
    validate(image.height(), image.width(), mask, params)?;
    let lab = lab_planes(&image)?;
    let labels = run(&lab, mask, params);
    lab.recycle();
    labels
}

/// [`slic`] on an image already converted to Lab planes.
///
/// # Errors
/// As [`slic`].
pub fn slic_lab(lab: &LabPlanes, mask: Option<&[bool]>, params: &SlicParams) -> Result<Vec<i32>> {
    validate(lab.height, lab.width, mask, params)?;
    run(lab, mask, params)
}

fn validate(height: usize, width: usize, mask: Option<&[bool]>, p: &SlicParams) -> Result<()> {
    let n = height * width;
    if p.n_segments < 1 || p.n_segments > n {
        return Err(TravError::param(
            "n_segments",
            format!("an integer in [1, {n}] (the number of pixels)"),
            p.n_segments,
        ));
    }
    require_positive("compactness", p.compactness)?;
    require_iterations("max_iter", p.max_iter, 1)?;
    if p.subsample < 1 {
        return Err(TravError::param("subsample", "an integer >= 1", p.subsample));
    }
    if !(p.min_size_factor.is_finite() && (0.0..=1.0).contains(&p.min_size_factor)) {
        return Err(TravError::param("min_size_factor", "a number in [0, 1]", p.min_size_factor));
    }
    if let Some(m) = mask {
        if m.len() != n {
            return Err(TravError::shape(
                "mask",
                format!("{n} values ({height}x{width}, the image's shape)"),
                format!("{} values", m.len()),
            ));
        }
    }
    Ok(())
}

/// A cluster centre: mean colour and position (pixel-index coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Center {
    l: f32,
    a: f32,
    b: f32,
    x: f32,
    y: f32,
}

/// A centre's search window, `[x0, x1) × [y0, y1)`, clipped to the image.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

/// What SLIC's buffers are called in an out-of-memory error.
const WHAT: &str = "slic: the centres' search windows";

fn run(lab: &LabPlanes, mask: Option<&[bool]>, p: &SlicParams) -> Result<Vec<i32>> {
    let (h, w) = (lab.height, lab.width);
    let Some(seeding) = seed(lab, mask, p.n_segments)? else {
        return try_vec("slic: the labels", h * w, -1); // an empty mask: nothing to segment
    };
    let Seeding { mut centers, mut labels, rx, ry, pixels } = seeding;
    let k_eff = p.n_segments.min(pixels);
    let spacing = (pixels as f64 / k_eff as f64).sqrt();
    let manhattan = p.distance == Distance::Manhattan;
    let weight = if manhattan { p.compactness / spacing } else { (p.compactness / spacing).powi(2) };
    // A huge compactness must not overflow f32 (inf · 0 would be NaN): capped
    // far above any colour distance, it still makes space decide alone.
    let weight = weight.min(1e30);
    let xs = try_collect("slic: the column coordinates", (0..w).map(|x| x as f32))?;
    let prefix = RowPrefix::new(lab)?;
    let mut pass = Pass {
        lab,
        prefix: &prefix,
        mask,
        xs: &xs,
        windows: try_vec(WHAT, centers.len(), Window::default())?,
        band_lists: try_vec(WHAT, h.div_ceil(BAND), Vec::new())?,
        weight: weight as f32,
        manhattan,
        kernel: kernel::best(manhattan),
        count_changes: p.subsample == 1,
    };
    let mut row_runs: Vec<Vec<RunSum>> = try_vec("slic: runs of the assigned rows", h, Vec::new())?;

    for it in 0..p.max_iter {
        let last = it + 1 == p.max_iter;
        // Early iterations visit one row in `subsample`; the last, all rows.
        let rows = if last { (1, 0) } else { (p.subsample, it % p.subsample) };
        pass.plan(&centers, rx, ry)?;
        let changes = pass.assign(&centers, &mut labels, &mut row_runs, rows, !last)?;
        // Unchanged labels right after an update on all rows: a fixed point,
        // later iterations would return the same labels.
        if it > 0 && changes == 0 && p.subsample == 1 {
            break;
        }
        if !last {
            update_centers(&mut centers, &row_runs)?;
        }
    }

    prefix.recycle();
    if p.enforce_connectivity {
        let min_size = (p.min_size_factor * pixels as f64 / centers.len() as f64) as usize;
        enforce_connectivity(&mut labels, h, w, min_size, p.merge)?;
    } else {
        compact_labels(&mut labels, centers.len())?;
    }
    Ok(labels)
}

/// What one assignment step reads: the image, the centres' windows and, for
/// each band of rows, the centres whose window meets it.
struct Pass<'a> {
    lab: &'a LabPlanes,
    /// Running sums of the Lab rows, for the update's run sums.
    prefix: &'a RowPrefix,
    mask: Option<&'a [bool]>,
    /// Column coordinates `0, 1, …, w − 1` as floats.
    xs: &'a [f32],
    windows: Vec<Window>,
    band_lists: Vec<Vec<u32>>,
    weight: f32,
    manhattan: bool,
    kernel: Kernel,
    /// Count changed labels (only needed for the early stop).
    count_changes: bool,
}

impl Pass<'_> {
    /// Windows of the current centres and the centres listed per band (in
    /// increasing index order).
    fn plan(&mut self, centers: &[Center], rx: f64, ry: f64) -> Result<()> {
        let (w, h) = (self.lab.width, self.lab.height);
        for (win, c) in self.windows.iter_mut().zip(centers) {
            *win = window(c, rx, ry, w, h);
        }
        for l in self.band_lists.iter_mut() {
            l.clear();
        }
        for (k, win) in self.windows.iter().enumerate() {
            if win.y0 < win.y1 {
                for list in &mut self.band_lists[win.y0 / BAND..=(win.y1 - 1) / BAND] {
                    try_push(WHAT, list, k as u32)?;
                }
            }
        }
        Ok(())
    }

    /// Assigns the rows `y ≡ phase (mod step)` of `labels`, bands in
    /// parallel, and (with `accumulate`) fills their run sums. Returns the
    /// number of pixels whose label changed (0 unless `count_changes`).
    fn assign(
        &self,
        centers: &[Center],
        labels: &mut [i32],
        row_runs: &mut [Vec<RunSum>],
        (step, phase): (usize, usize),
        accumulate: bool,
    ) -> Result<usize> {
        let w = self.lab.width;
        labels
            .par_chunks_mut(BAND * w)
            .zip(row_runs.par_chunks_mut(BAND))
            .zip(self.band_lists.par_iter())
            .enumerate()
            // One scratch per rayon job (a run of bands), not per band.
            .map_init(
                || RowScratch::new(w),
                |scratch, (band, ((lab_band, runs_band), list))| -> Result<usize> {
                    let scratch = scratch.as_mut().map_err(|e| e.clone())?;
                    let mut changes = 0;
                    for (r, (row_labels, runs)) in lab_band.chunks_mut(w).zip(runs_band.iter_mut()).enumerate() {
                        let y = band * BAND + r;
                        runs.clear();
                        if y % step != phase {
                            continue;
                        }
                        changes += self.assign_row(y, list, centers, row_labels, scratch)?;
                        if accumulate {
                            row_sums(row_labels, self.prefix.row(y), runs)?;
                        }
                    }
                    Ok(changes)
                },
            )
            .try_reduce(|| 0, |a, b| Ok(a + b))
    }

    /// Assigns one row: for each centre of `list` whose window covers row
    /// `y`, the pixels of its window where the distance beats the best so
    /// far take its label (ties: the lower index, listed first). Returns the
    /// number of pixels whose label changed.
    fn assign_row(&self, y: usize, list: &[u32], centers: &[Center], labels: &mut [i32], s: &mut RowScratch) -> Result<usize> {
        let w = labels.len();
        let (l, a, b) = self.lab.row(y);
        match self.mask {
            None => s.dist[..w].fill(f32::INFINITY),
            // Nothing beats -inf: pixels outside the mask keep their -1.
            Some(m) => {
                for (d, &inside) in s.dist.iter_mut().zip(&m[y * w..(y + 1) * w]) {
                    *d = if inside { f32::INFINITY } else { f32::NEG_INFINITY };
                }
            }
        }
        if self.count_changes {
            s.labels[..w].copy_from_slice(labels);
        }
        let yf = y as f32;
        s.probes.clear();
        for &k in list {
            let win = self.windows[k as usize];
            if y < win.y0 || y >= win.y1 {
                continue;
            }
            let c = centers[k as usize];
            let dy = yf - c.y;
            let wy = if self.manhattan { self.weight * dy.abs() } else { self.weight * (dy * dy) };
            let probe = Probe {
                l: c.l,
                a: c.a,
                b: c.b,
                x: c.x,
                label: k as i32,
                weight: self.weight,
                wy,
                x0: win.x0,
                x1: win.x1 as f32,
                n: win.x1 - win.x0,
            };
            try_push("slic: the centres of a row", &mut s.probes, probe)?;
        }
        let row = Row { l, a, b, x: self.xs };
        // The kernel writes a label only where a centre wins, so pixels that
        // no window reaches keep their previous label.
        (self.kernel)(&row, &mut s.dist, labels, &s.probes);
        Ok(if self.count_changes {
            labels.iter().zip(s.labels.iter()).map(|(&n, &o)| (o != n) as u32).sum::<u32>() as usize
        } else {
            0
        })
    }
}

/// The search window of a centre: ± one cell step, clipped to the image.
fn window(c: &Center, rx: f64, ry: f64, w: usize, h: usize) -> Window {
    let (cx, cy) = (c.x as f64, c.y as f64);
    let lo = |v: f64| v.ceil().max(0.0) as usize;
    let hi = |v: f64, n: usize| ((v.floor() + 1.0).max(0.0) as usize).min(n);
    let (x0, x1) = (lo(cx - rx).min(w), hi(cx + rx, w));
    let (y0, y1) = (lo(cy - ry).min(h), hi(cy + ry, h));
    Window { x0, x1: x1.max(x0), y0, y1: y1.max(y0) }
}

// ------------------------------------------------------------ assignment

/// Per-task scratch: one row's best distances, its previous labels (to count
/// changes) and the probes (centres) of the row being assigned.
struct RowScratch {
    dist: Vec<f32>,
    labels: Vec<i32>,
    probes: Vec<Probe>,
}

impl RowScratch {
    fn new(w: usize) -> Result<Self> {
        const WHAT: &str = "slic: the distances of a row";
        Ok(Self { dist: try_zeroed(WHAT, w)?, labels: try_zeroed(WHAT, w)?, probes: Vec::with_capacity(64) })
    }
}

// ---------------------------------------------------------------- update

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::{check_label_map, count_labels, Connectivity};

    /// A synthetic scene: colour gradients, a disc, a bar and a bright
    /// rectangle, plus deterministic noise.
    fn scene(h: usize, w: usize) -> Vec<u8> {
        let mut s = 0x9e37_79b9u32;
        let mut data = Vec::with_capacity(h * w * 3);
        for y in 0..h {
            for x in 0..w {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                let noise = (s >> 27) as i32 - 16;
                let (fx, fy) = (x as f32 / w as f32, y as f32 / h as f32);
                let mut px = [(255.0 * fx) as i32, (255.0 * fy) as i32, 128];
                let (dx, dy) = (x as f32 - 0.3 * w as f32, y as f32 - 0.6 * h as f32);
                if dx * dx + dy * dy < (0.2 * h as f32).powi(2) {
                    px = [220, 40, 40];
                }
                if (0.55..0.65).contains(&fx) {
                    px = [30, 30, 200];
                }
                if (0.7..0.9).contains(&fx) && (0.1..0.4).contains(&fy) {
                    px = [250, 250, 120];
                }
                data.extend(px.iter().map(|&v| (v + noise).clamp(0, 255) as u8));
            }
        }
        data
    }

    fn run_on(data: &[u8], h: usize, w: usize, c: usize, mask: Option<&[bool]>, p: &SlicParams) -> Vec<i32> {
        slic(ImageU8::new(data, h, w, c).unwrap(), mask, p).unwrap()
    }

    #[test]
    fn two_colour_halves_split_at_the_colour_edge() {
        // 10 rows × 20 columns, blue from column 7 on; K = 2 seeds at the
        // centres of two 10×10 cells, (5, 5) and (15, 5). With a small
        // compactness colour decides: the boundary follows column 7, not the
        // grid's column 10.
        let (h, w) = (10, 20);
        let data: Vec<u8> = (0..h * w).flat_map(|i| if i % w < 7 { [200, 30, 30] } else { [30, 30, 200] }).collect();
        for distance in [Distance::Euclidean, Distance::Manhattan] {
            let p = SlicParams { n_segments: 2, compactness: 1.0, distance, subsample: 1, ..Default::default() };
            let labels = run_on(&data, h, w, 3, None, &p);
            for (i, &l) in labels.iter().enumerate() {
                assert_eq!(l, (i % w >= 7) as i32, "{distance:?}: pixel {i}");
            }
        }
    }

    #[test]
    fn labels_are_contiguous_4_connected_and_near_k() {
        let (h, w) = (120, 160);
        let data = scene(h, w);
        for &k in &[20, 50, 100, 200, 400] {
            for distance in [Distance::Euclidean, Distance::Manhattan] {
                let p = SlicParams { n_segments: k, distance, ..Default::default() };
                let labels = run_on(&data, h, w, 3, None, &p);
                let n = check_label_map(&labels, h, w, Connectivity::Four).unwrap();
                let ratio = n as f64 / k as f64;
                assert!((0.85..=1.15).contains(&ratio), "K = {k}, {distance:?}: {n} labels");
            }
        }
    }

    #[test]
    fn identical_labels_whatever_the_number_of_threads() {
        let (h, w) = (97, 131); // not multiples of the band height or lanes
        let data = scene(h, w);
        let mask: Vec<bool> = (0..h * w).map(|i| (i / w + i % w) % 50 != 0 && i % w > 5).collect();
        let configs = [
            SlicParams { n_segments: 150, ..Default::default() },
            SlicParams {
                n_segments: 150,
                distance: Distance::Manhattan,
                merge: FragmentMerge::Largest,
                ..Default::default()
            },
            SlicParams { n_segments: 60, subsample: 1, max_iter: 20, ..Default::default() },
            SlicParams { n_segments: 150, enforce_connectivity: false, ..Default::default() },
        ];
        for p in &configs {
            for m in [None, Some(mask.as_slice())] {
                let reference = rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .build()
                    .unwrap()
                    .install(|| run_on(&data, h, w, 3, m, p));
                for threads in [2, 3, 4, 7] {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                    let labels = pool.install(|| run_on(&data, h, w, 3, m, p));
                    assert_eq!(labels, reference, "{threads} threads, {p:?}, mask {}", m.is_some());
                }
            }
        }
    }

    #[test]
    fn portable_and_avx2_paths_agree() {
        let (h, w) = (60, 83);
        let data = scene(h, w);
        for distance in [Distance::Euclidean, Distance::Manhattan] {
            let p = SlicParams { n_segments: 40, distance, ..Default::default() };
            crate::simd::force_portable(true);
            let portable = run_on(&data, h, w, 3, None, &p);
            crate::simd::force_portable(false);
            let detected = run_on(&data, h, w, 3, None, &p);
            assert_eq!(portable, detected, "{distance:?}");
        }
    }

    #[test]
    fn grey_image_gives_the_labels_of_its_rgb_copy() {
        let (h, w) = (50, 70);
        let grey: Vec<u8> = scene(h, w).chunks(3).map(|p| p[1]).collect();
        let rgb: Vec<u8> = grey.iter().flat_map(|&g| [g, g, g]).collect();
        let p = SlicParams { n_segments: 30, ..Default::default() };
        let a = run_on(&grey, h, w, 1, None, &p);
        let b = run_on(&rgb, h, w, 3, None, &p);
        assert_eq!(a, b);
        check_label_map(&a, h, w, Connectivity::Four).unwrap();
    }

    #[test]
    fn mask_limits_superpixels_to_its_pixels() {
        let (h, w) = (80, 100);
        let data = scene(h, w);
        // A disc: superpixels inside, -1 outside.
        let mask: Vec<bool> = (0..h * w)
            .map(|i| {
                let (y, x) = ((i / w) as f32 - 40.0, (i % w) as f32 - 55.0);
                x * x + y * y < 35.0 * 35.0
            })
            .collect();
        let p = SlicParams { n_segments: 60, ..Default::default() };
        let labels = run_on(&data, h, w, 3, Some(&mask), &p);
        for (l, &m) in labels.iter().zip(&mask) {
            assert_eq!(*l < 0, !m);
        }
        // Inside: each label one 4-connected region, contiguous from 0, and
        // about K of them.
        let n = count_labels(&labels);
        for l in 0..n as i32 {
            let one: Vec<i32> = labels.iter().map(|&v| (v != l) as i32).collect();
            let c = crate::superpixels::connectivity::tests::components_of(&one, h, w, 0);
            assert_eq!(c, 1, "label {l}");
        }
        assert!((51..=69).contains(&n), "{n} labels for K = 60");
    }

    #[test]
    fn all_true_mask_equals_no_mask_and_empty_mask_gives_minus_one() {
        let (h, w) = (40, 57);
        let data = scene(h, w);
        let p = SlicParams { n_segments: 25, ..Default::default() };
        let full = vec![true; h * w];
        assert_eq!(run_on(&data, h, w, 3, Some(&full), &p), run_on(&data, h, w, 3, None, &p));
        let empty = vec![false; h * w];
        assert!(run_on(&data, h, w, 3, Some(&empty), &p).iter().all(|&l| l == -1));
        // K above the mask's pixel count: one superpixel per pixel at most.
        let mut few = vec![false; h * w];
        few[3] = true;
        few[4] = true;
        let labels =
            run_on(&data, h, w, 3, Some(&few), &SlicParams { n_segments: 25, enforce_connectivity: false, ..p });
        assert_eq!((labels[3], labels[4]), (0, 1));
        assert_eq!(labels.iter().filter(|&&l| l >= 0).count(), 2);
    }

    #[test]
    fn without_connectivity_labels_are_raw_but_contiguous() {
        let (h, w) = (60, 80);
        let data = scene(h, w);
        let p = SlicParams { n_segments: 48, enforce_connectivity: false, ..Default::default() };
        let labels = run_on(&data, h, w, 3, None, &p);
        let n = count_labels(&labels);
        let mut seen = vec![false; n];
        for &l in &labels {
            seen[l as usize] = true;
        }
        assert!(seen.iter().all(|&s| s));
        // The seed grid for K = 48 on 60×80 is 6×8 = 48 cells.
        assert!(n <= 48);
    }

    #[test]
    fn early_stop_is_a_fixed_point() {
        let (h, w) = (40, 40);
        let data = scene(h, w);
        let p = SlicParams { n_segments: 16, subsample: 1, max_iter: 200, ..Default::default() };
        let a = run_on(&data, h, w, 3, None, &p);
        let b = run_on(&data, h, w, 3, None, &SlicParams { max_iter: 400, ..p });
        assert_eq!(a, b);
    }

    #[test]
    fn bad_parameters_are_errors_naming_the_argument() {
        let data = vec![0u8; 4 * 5 * 3];
        let img = ImageU8::new(&data, 4, 5, 3).unwrap();
        let d = SlicParams::default();
        let cases: Vec<(SlicParams, &str)> = vec![
            (SlicParams { n_segments: 0, ..d }, "n_segments"),
            (SlicParams { n_segments: 21, ..d }, "n_segments"),
            (SlicParams { n_segments: 4, compactness: 0.0, ..d }, "compactness"),
            (SlicParams { n_segments: 4, compactness: -1.0, ..d }, "compactness"),
            (SlicParams { n_segments: 4, compactness: f64::NAN, ..d }, "compactness"),
            (SlicParams { n_segments: 4, compactness: f64::INFINITY, ..d }, "compactness"),
            (SlicParams { n_segments: 4, max_iter: 0, ..d }, "max_iter"),
            (SlicParams { n_segments: 4, subsample: 0, ..d }, "subsample"),
            (SlicParams { n_segments: 4, min_size_factor: -0.1, ..d }, "min_size_factor"),
            (SlicParams { n_segments: 4, min_size_factor: 1.5, ..d }, "min_size_factor"),
            (SlicParams { n_segments: 4, min_size_factor: f64::NAN, ..d }, "min_size_factor"),
        ];
        for (p, name) in cases {
            let e = slic(img, None, &p).unwrap_err();
            assert!(e.to_string().starts_with(&format!("{name}: expected")), "{e}");
        }
        let short_mask = vec![true; 19];
        let e = slic(img, Some(&short_mask), &SlicParams { n_segments: 4, ..d }).unwrap_err();
        assert!(e.to_string().starts_with("mask: expected"), "{e}");
        // The extremes are valid: one superpixel, or one per pixel.
        for k in [1, 20] {
            let labels = slic(img, None, &SlicParams { n_segments: k, ..d }).unwrap();
            check_label_map(&labels, 4, 5, Connectivity::Four).unwrap();
        }
    }

    #[test]
    fn tiny_and_thin_images() {
        for (h, w, k) in [(1, 1, 1), (1, 50, 5), (50, 1, 7), (2, 3, 6), (3, 300, 30)] {
            let data = scene(h, w);
            let labels = run_on(&data, h, w, 3, None, &SlicParams { n_segments: k, ..Default::default() });
            let n = check_label_map(&labels, h, w, Connectivity::Four).unwrap();
            assert!(n >= 1 && n <= h * w, "{h}x{w}, K = {k}: {n}");
        }
    }
}
