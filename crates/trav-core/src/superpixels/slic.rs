//! SLIC superpixels (Achanta et al., "SLIC superpixels compared to
//! state-of-the-art superpixel methods", TPAMI 2012), in CIELAB.
//!
//! # Algorithm as implemented
//!
//! 1. **Colour.** The image is converted to planar CIELAB
//!    ([`crate::color::lab_planes`]; a grey image is L with a = b = 0).
//! 2. **Seeds.** `n_segments = K` seeds on a regular grid of `ny × nx` cells
//!    (`nx·ny ≈ K`, cells as square as the image allows; the nominal spacing
//!    is `S = sqrt(N / K)` for `N` pixels), one at the centre pixel of each
//!    cell. As in the paper (§III), each seed is then moved to the
//!    lowest-gradient position of its 3×3 neighbourhood, the gradient being
//!    `‖I(x+1,y) − I(x−1,y)‖² + ‖I(x,y+1) − I(x,y−1)‖²` in Lab (skipped when
//!    cells are narrower than 3 pixels). Every pixel starts with the label of
//!    its grid cell.
//! 3. **Assignment.** Each pixel takes the label of the centre minimising
//!    the paper's distance (eq. 1 with `N_s = S`, `N_c = m`):
//!    `D² = d_lab² + (d_xy / S)² · m²`, `m = compactness`, over the centres
//!    whose `2S × 2S` search window (± one cell step around the centre)
//!    contains the pixel. Ties go to the lower centre index. A pixel that no
//!    window reaches keeps its previous label (as in the authors' reference
//!    implementation, which resets the distances but not the labels).
//! 4. **Update.** Each centre moves to the mean (L, a, b, x, y) of its
//!    pixels; a centre left without pixels stays where it is.
//! 5. Steps 3–4 repeat `max_iter` times (the paper: 10), or stop early when
//!    an assignment changes no pixel, which is a fixed point: further
//!    iterations would return the same labels.
//! 6. **Connectivity** ([`super::connectivity`]): each 4-connected fragment
//!    becomes its own superpixel, and fragments smaller than
//!    `min_size_factor · N / (number of seeds)` pixels join the neighbouring
//!    superpixel met earlier in raster order.
//!
//! # Parallel schedule and determinism
//!
//! Rows are cut into bands of [`BAND`] rows; a band is processed by one
//! task, which visits, for each of its rows, the centres whose window meets
//! the row in increasing index order. No two tasks write the same pixel, and
//! the visiting order does not depend on the schedule. Centre means are
//! summed per row (runs of equal labels) and then added row by row in one
//! fixed order, so the result is bit-identical whatever the number of
//! threads. The per-pixel distance loop is compiled for the x86-64 baseline
//! and for AVX2 (chosen at run time, [`crate::simd`]); both give the same
//! bits.
//!
//! # Mask
//!
//! With a mask, only pixels where it is true are segmented; the others get
//! label −1. `N` becomes the number of pixels in the mask, the seed grid
//! covers the mask's bounding box with spacing `sqrt(N / K)`, and a cell
//! whose centre pixel lies outside the mask is seeded at the in-mask pixel
//! of the cell nearest its centre (cells without in-mask pixels get no
//! seed). An all-true mask gives exactly the result without a mask.

use rayon::prelude::*;

use super::connectivity::enforce_connectivity;
use super::slic_kernel::{self, Kernel, Probe, Row, LANES};
use crate::color::{lab_planes, LabPlanes};
use crate::error::{require_positive, Result, TravError};
use crate::image::ImageU8;
use crate::labels::compact_labels;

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
    /// Make every superpixel one 4-connected region (see module docs).
    /// When false, the raw k-means labels are returned (renumbered from 0),
    /// and a label may consist of several disconnected pieces.
    pub enforce_connectivity: bool,
    /// Fragments smaller than this fraction of the nominal superpixel size
    /// `N / seeds` are merged into a neighbour (scikit-image's default 0.5;
    /// fast-slic uses 0.25). In [0, 1]; only used with connectivity
    /// enforcement.
    pub min_size_factor: f64,
}

impl Default for SlicParams {
    fn default() -> Self {
        Self { n_segments: 400, compactness: 30.0, max_iter: 10, enforce_connectivity: true, min_size_factor: 0.5 }
    }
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
/// `max_iter` is 0 or `min_size_factor` is outside [0, 1];
/// [`TravError::InvalidShape`] when the mask's length is not `height·width`.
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
    let lab = lab_planes(&image);
    Ok(run(&lab, mask, params))
}

/// [`slic`] on an image already converted to Lab planes.
///
/// # Errors
/// As [`slic`].
pub fn slic_lab(lab: &LabPlanes, mask: Option<&[bool]>, params: &SlicParams) -> Result<Vec<i32>> {
    validate(lab.height, lab.width, mask, params)?;
    Ok(run(lab, mask, params))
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
    if p.max_iter < 1 {
        return Err(TravError::param("max_iter", "an integer >= 1", p.max_iter));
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

/// Initial state: seeds, the labels of the grid cells, the search radii.
struct Seeding {
    centers: Vec<Center>,
    labels: Vec<i32>,
    /// Search radius in x and y: one cell step.
    rx: f64,
    ry: f64,
    /// Number of pixels segmented (the mask's, or all).
    pixels: usize,
}

fn run(lab: &LabPlanes, mask: Option<&[bool]>, p: &SlicParams) -> Vec<i32> {
    let (h, w) = (lab.height, lab.width);
    let Some(seeding) = seed(lab, mask, p.n_segments) else {
        return vec![-1; h * w]; // an empty mask: nothing to segment
    };
    let Seeding { mut centers, mut labels, rx, ry, pixels } = seeding;
    let k_eff = p.n_segments.min(pixels);
    let spacing = (pixels as f64 / k_eff as f64).sqrt();
    let weight = ((p.compactness / spacing) * (p.compactness / spacing)) as f32;
    let xs: Vec<f32> = (0..w).map(|x| x as f32).collect();
    let kernel = slic_kernel::best();

    let n_bands = h.div_ceil(BAND);
    let mut band_lists: Vec<Vec<u32>> = vec![Vec::new(); n_bands];
    let mut row_runs: Vec<Vec<RunSum>> = vec![Vec::new(); h];
    let mut windows = vec![Window::default(); centers.len()];

    for it in 0..p.max_iter {
        let accumulate = it + 1 < p.max_iter;
        for (win, c) in windows.iter_mut().zip(&centers) {
            *win = window(c, rx, ry, w, h);
        }
        for l in band_lists.iter_mut() {
            l.clear();
        }
        for (k, win) in windows.iter().enumerate() {
            if win.y0 < win.y1 {
                for list in &mut band_lists[win.y0 / BAND..=(win.y1 - 1) / BAND] {
                    list.push(k as u32);
                }
            }
        }

        let changes: usize = labels
            .par_chunks_mut(BAND * w)
            .zip(row_runs.par_chunks_mut(BAND))
            .zip(band_lists.par_iter())
            .enumerate()
            .map(|(band, ((lab_band, runs_band), list))| {
                let mut scratch = RowScratch::new(w);
                let mut changes = 0;
                for (r, (row_labels, runs)) in lab_band.chunks_mut(w).zip(runs_band.iter_mut()).enumerate() {
                    let y = band * BAND + r;
                    let row_mask = mask.map(|m| &m[y * w..(y + 1) * w]);
                    changes += assign_row(
                        y,
                        lab.row(y),
                        &xs,
                        row_mask,
                        list,
                        &centers,
                        &windows,
                        weight,
                        kernel,
                        row_labels,
                        &mut scratch,
                    );
                    let (l, a, b) = lab.row(y);
                    runs.clear();
                    if accumulate {
                        row_sums(row_labels, l, a, b, runs);
                    }
                }
                changes
            })
            .sum();

        // Unchanged labels after an update: the centres would not move again.
        if it > 0 && changes == 0 {
            break;
        }
        if accumulate {
            update_centers(&mut centers, &row_runs);
        }
    }

    if p.enforce_connectivity {
        let min_size = (p.min_size_factor * pixels as f64 / centers.len() as f64) as usize;
        enforce_connectivity(&mut labels, h, w, min_size);
    } else {
        compact_labels(&mut labels, centers.len());
    }
    labels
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

// --------------------------------------------------------------- seeding

/// Grid seeds (see module docs); `None` for an empty mask.
fn seed(lab: &LabPlanes, mask: Option<&[bool]>, n_segments: usize) -> Option<Seeding> {
    let (h, w) = (lab.height, lab.width);
    let (pixels, (bx0, bx1, by0, by1)) = match mask {
        None => (h * w, (0, w, 0, h)),
        Some(m) => mask_extent(m, h, w)?,
    };
    let k = n_segments.min(pixels);
    let (bw, bh) = (bx1 - bx0, by1 - by0);
    // Cells over the bounding box so that about K of them meet the mask.
    let kb = k as f64 * (bw * bh) as f64 / pixels as f64;
    let clamp = |v: f64, n: usize| (v.round() as usize).clamp(1, n);
    let nx = clamp((kb * bw as f64 / bh as f64).sqrt(), bw);
    let ny = clamp(kb / nx as f64, bh);
    let nx = clamp(kb / ny as f64, bw);
    let (sx, sy) = (bw as f64 / nx as f64, bh as f64 / ny as f64);
    // A pixel belongs to the cell containing its centre (x + 0.5).
    let cell_col: Vec<usize> = (0..bw).map(|x| (((x as f64 + 0.5) / sx) as usize).min(nx - 1)).collect();
    let cell_row: Vec<usize> = (0..bh).map(|y| (((y as f64 + 0.5) / sy) as usize).min(ny - 1)).collect();

    // The seed pixel of each cell: the pixel containing the cell's centre,
    // or with a mask that excludes it, the in-mask pixel nearest to it.
    const NONE: usize = usize::MAX;
    let centre = |i: usize, j: usize| (bx0 as f64 + (j as f64 + 0.5) * sx, by0 as f64 + (i as f64 + 0.5) * sy);
    let mut cell_seed = vec![NONE; nx * ny];
    for i in 0..ny {
        for j in 0..nx {
            let (cx, cy) = centre(i, j);
            let (px, py) = ((cx as usize).min(w - 1), (cy as usize).min(h - 1));
            if mask.map_or(true, |m| m[py * w + px]) {
                cell_seed[i * nx + j] = py * w + px;
            }
        }
    }
    if let Some(m) = mask {
        let mut best = vec![f64::INFINITY; nx * ny];
        for y in by0..by1 {
            for x in bx0..bx1 {
                if !m[y * w + x] {
                    continue;
                }
                let cell = cell_row[y - by0] * nx + cell_col[x - bx0];
                if cell_seed[cell] != NONE && best[cell].is_infinite() {
                    continue; // centre pixel is in the mask
                }
                let (cx, cy) = centre(cell_row[y - by0], cell_col[x - bx0]);
                let d = (x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2);
                if d < best[cell] {
                    best[cell] = d;
                    cell_seed[cell] = y * w + x;
                }
            }
        }
    }

    let perturb = sx >= 3.0 && sy >= 3.0;
    let mut seed_of_cell = vec![-1i32; nx * ny];
    let mut centers = Vec::with_capacity(k);
    for (cell, &s) in cell_seed.iter().enumerate() {
        if s == NONE {
            continue;
        }
        let s = if perturb { lowest_gradient(lab, mask, s) } else { s };
        seed_of_cell[cell] = centers.len() as i32;
        centers.push(Center { l: lab.l[s], a: lab.a[s], b: lab.b[s], x: (s % w) as f32, y: (s / w) as f32 });
    }

    let mut labels = vec![-1i32; h * w];
    labels.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        if y < by0 || y >= by1 {
            return;
        }
        let base = cell_row[y - by0] * nx;
        for x in bx0..bx1 {
            if mask.map_or(true, |m| m[y * w + x]) {
                row[x] = seed_of_cell[base + cell_col[x - bx0]];
            }
        }
    });
    Some(Seeding { centers, labels, rx: sx, ry: sy, pixels })
}

/// In-mask pixel count and bounding box `(x0, x1, y0, y1)`; `None` if empty.
fn mask_extent(m: &[bool], h: usize, w: usize) -> Option<(usize, (usize, usize, usize, usize))> {
    let (mut x0, mut x1, mut y0, mut y1, mut n) = (w, 0, h, 0, 0);
    for (y, row) in m.chunks(w).enumerate() {
        let c = row.iter().filter(|&&v| v).count();
        if c == 0 {
            continue;
        }
        n += c;
        y0 = y0.min(y);
        y1 = y + 1;
        x0 = x0.min(row.iter().position(|&v| v).unwrap_or(w));
        x1 = x1.max(row.iter().rposition(|&v| v).map_or(0, |p| p + 1));
    }
    (n > 0).then_some((n, (x0, x1, y0, y1)))
}

/// The paper's seed perturbation: the position of lowest Lab gradient in
/// the 3×3 neighbourhood of pixel `s` (inside the mask), `s` itself on ties.
fn lowest_gradient(lab: &LabPlanes, mask: Option<&[bool]>, s: usize) -> usize {
    let (w, h) = (lab.width, lab.height);
    let (sx, sy) = (s % w, s / w);
    let sq = |i: usize, j: usize| {
        let d = [lab.l[i] - lab.l[j], lab.a[i] - lab.a[j], lab.b[i] - lab.b[j]];
        d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    };
    let gradient = |x: usize, y: usize| {
        let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
        let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
        sq(y * w + xr, y * w + xl) + sq(yd * w + x, yu * w + x)
    };
    let mut best = (gradient(sx, sy), s);
    for y in sy.saturating_sub(1)..=(sy + 1).min(h - 1) {
        for x in sx.saturating_sub(1)..=(sx + 1).min(w - 1) {
            let i = y * w + x;
            if mask.is_some_and(|m| !m[i]) {
                continue;
            }
            let g = gradient(x, y);
            if g < best.0 {
                best = (g, i);
            }
        }
    }
    best.1
}

// ------------------------------------------------------------ assignment

/// Per-task scratch rows (best distances and labels), padded by one block.
struct RowScratch {
    dist: Vec<f32>,
    labels: Vec<i32>,
}

impl RowScratch {
    fn new(w: usize) -> Self {
        Self { dist: vec![0.0; w + LANES], labels: vec![0; w + LANES] }
    }
}

/// Assigns one row: for each centre of `list` whose window covers row `y`,
/// the pixels of its window where `D²` beats the best so far take its label
/// (ties: the lower index, listed first). `xs` holds the column coordinates.
/// Returns the number of pixels whose label changed.
#[allow(clippy::too_many_arguments)]
fn assign_row(
    y: usize,
    lab: (&[f32], &[f32], &[f32]),
    xs: &[f32],
    mask: Option<&[bool]>,
    list: &[u32],
    centers: &[Center],
    windows: &[Window],
    weight: f32,
    kernel: Kernel,
    labels: &mut [i32],
    s: &mut RowScratch,
) -> usize {
    let w = labels.len();
    match mask {
        None => s.dist[..w].fill(f32::INFINITY),
        // Nothing beats -inf: pixels outside the mask keep their -1.
        Some(m) => {
            for (d, &inside) in s.dist.iter_mut().zip(m) {
                *d = if inside { f32::INFINITY } else { f32::NEG_INFINITY };
            }
        }
    }
    s.labels[..w].copy_from_slice(labels);

    let yf = y as f32;
    for &k in list {
        let win = windows[k as usize];
        if y < win.y0 || y >= win.y1 {
            continue;
        }
        let c = centers[k as usize];
        let dy = yf - c.y;
        let probe = Probe {
            l: c.l,
            a: c.a,
            b: c.b,
            x: c.x,
            label: k as i32,
            weight,
            wy: weight * (dy * dy),
            x1: win.x1 as f32,
            n: win.x1 - win.x0,
        };
        let x0 = win.x0;
        let row = Row { l: &lab.0[x0..], a: &lab.1[x0..], b: &lab.2[x0..], x: &xs[x0..w] };
        kernel(&row, &mut s.dist[x0..], &mut s.labels[x0..], &probe);
    }
    let mut changes = 0;
    for (old, &new) in labels.iter_mut().zip(s.labels.iter()) {
        changes += (*old != new) as usize;
        *old = new;
    }
    changes
}

// ---------------------------------------------------------------- update

/// Sums of one run of equal labels in one row.
#[derive(Debug, Clone, Copy)]
struct RunSum {
    label: i32,
    x0: u32,
    x1: u32,
    l: f32,
    a: f32,
    b: f32,
}

/// Sum in a fixed order (eight lanes, then a fixed tree), so that the
/// vectorised and portable builds agree bit for bit.
#[inline(always)]
fn sum_fixed(v: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (s, &x) in acc.iter_mut().zip(c) {
            *s += x;
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for &x in rest {
        s += x;
    }
    s
}

/// Per-run colour sums of one assigned row (label −1 skipped).
fn row_sums(labels: &[i32], l: &[f32], a: &[f32], b: &[f32], out: &mut Vec<RunSum>) {
    let w = labels.len();
    let mut x0 = 0;
    while x0 < w {
        let k = labels[x0];
        let mut x1 = x0 + 1;
        while x1 < w && labels[x1] == k {
            x1 += 1;
        }
        if k >= 0 {
            out.push(RunSum {
                label: k,
                x0: x0 as u32,
                x1: x1 as u32,
                l: sum_fixed(&l[x0..x1]),
                a: sum_fixed(&a[x0..x1]),
                b: sum_fixed(&b[x0..x1]),
            });
        }
        x0 = x1;
    }
}

/// Moves each centre to the mean of its pixels, adding the row sums in row
/// order (one fixed order: deterministic).
fn update_centers(centers: &mut [Center], row_runs: &[Vec<RunSum>]) {
    // n, Σx, Σy, ΣL, Σa, Σb
    let mut acc = vec![[0f64; 6]; centers.len()];
    for (y, runs) in row_runs.iter().enumerate() {
        for r in runs {
            let e = &mut acc[r.label as usize];
            let n = (r.x1 - r.x0) as f64;
            e[0] += n;
            e[1] += (r.x0 + r.x1 - 1) as f64 * n * 0.5; // Σ x over the run, exact
            e[2] += y as f64 * n;
            e[3] += r.l as f64;
            e[4] += r.a as f64;
            e[5] += r.b as f64;
        }
    }
    for (c, e) in centers.iter_mut().zip(&acc) {
        if e[0] > 0.0 {
            let inv = 1.0 / e[0];
            *c = Center {
                l: (e[3] * inv) as f32,
                a: (e[4] * inv) as f32,
                b: (e[5] * inv) as f32,
                x: (e[1] * inv) as f32,
                y: (e[2] * inv) as f32,
            };
        }
    }
}
