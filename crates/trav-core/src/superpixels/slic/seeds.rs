//! SLIC's initial state: grid seeds, moved off edges as in the paper, and
//! the initial labels (see the module docs of [`super`]).

use rayon::prelude::*;

use super::Center;
use crate::color::LabPlanes;
use crate::error::Result;
use crate::fallible::{try_collect, try_push, try_vec, try_with_capacity};

/// What the seeding's buffers are called in an out-of-memory error.
const WHAT: &str = "slic: the seed grid";

/// Initial state: seeds, the labels of the grid cells, the search radii.
pub(super) struct Seeding {
    pub centers: Vec<Center>,
    pub labels: Vec<i32>,
    /// Search radius in x and y: one cell step.
    pub rx: f64,
    pub ry: f64,
    /// Number of pixels segmented (the mask's, or all).
    pub pixels: usize,
}

/// Grid seeds (see module docs); `None` for an empty mask.
///
/// # Errors
/// [`crate::TravError::OutOfMemory`] when the grid (a few words a seed) or
/// the labels cannot be allocated.
pub(super) fn seed(lab: &LabPlanes, mask: Option<&[bool]>, n_segments: usize) -> Result<Option<Seeding>> {
    let (h, w) = (lab.height, lab.width);
    let (pixels, (bx0, bx1, by0, by1)) = match mask {
        None => (h * w, (0, w, 0, h)),
        Some(m) => match mask_extent(m, h, w) {
            Some(extent) => extent,
            None => return Ok(None),
        },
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
    let cell_col = try_collect(WHAT, (0..bw).map(|x| (((x as f64 + 0.5) / sx) as usize).min(nx - 1)))?;
    let cell_row = try_collect(WHAT, (0..bh).map(|y| (((y as f64 + 0.5) / sy) as usize).min(ny - 1)))?;

    // The seed pixel of each cell: the pixel containing the cell's centre,
    // or with a mask that excludes it, the in-mask pixel nearest to it.
    const NONE: usize = usize::MAX;
    let centre = |i: usize, j: usize| (bx0 as f64 + (j as f64 + 0.5) * sx, by0 as f64 + (i as f64 + 0.5) * sy);
    let mut cell_seed = try_vec(WHAT, nx * ny, NONE)?;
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
        let mut best = try_vec(WHAT, nx * ny, f64::INFINITY)?;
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
    let mut seed_of_cell = try_vec(WHAT, nx * ny, -1i32)?;
    let mut centers = try_with_capacity(WHAT, k)?;
    for (cell, &s) in cell_seed.iter().enumerate() {
        if s == NONE {
            continue;
        }
        let s = if perturb { lowest_gradient(lab, mask, s) } else { s };
        seed_of_cell[cell] = centers.len() as i32;
        try_push(WHAT, &mut centers, Center { l: lab.l[s], a: lab.a[s], b: lab.b[s], x: (s % w) as f32, y: (s / w) as f32 })?;
    }

    // Image columns of each cell column.
    let mut col_ranges = try_vec(WHAT, nx, bx1..bx1)?;
    for (x, &j) in cell_col.iter().enumerate() {
        let r = &mut col_ranges[j];
        if r.start == bx1 {
            r.start = bx0 + x;
        }
        r.end = bx0 + x + 1;
    }
    let mut labels = try_vec("slic: the labels", h * w, -1i32)?;
    labels.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        if y < by0 || y >= by1 {
            return;
        }
        let base = cell_row[y - by0] * nx;
        let m = mask.map(|m| &m[y * w..(y + 1) * w]);
        // Cell columns are runs of `cell_col`: fill them whole.
        for (j, cols) in col_ranges.iter().enumerate() {
            let v = seed_of_cell[base + j];
            match m {
                None => row[cols.clone()].fill(v),
                Some(m) => {
                    for (l, &inside) in row[cols.clone()].iter_mut().zip(&m[cols.clone()]) {
                        if inside {
                            *l = v;
                        }
                    }
                }
            }
        }
    });
    Ok(Some(Seeding { centers, labels, rx: sx, ry: sy, pixels }))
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
