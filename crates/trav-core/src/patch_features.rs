//! Weights-free patch descriptors on a ViT-like grid: the features of
//! `travrs.HandcraftedBackbone`, so that TARTS runs, is tested and is
//! benchmarked with no model at all.
//!
//! The image is divided into the `h × w` cells of [`PatchGrid`] (a pixel
//! belongs to the cell holding its centre). Each cell gets `D = 25` values:
//!
//! | index | feature | scaling |
//! |---|---|---|
//! | 0–2 | CIELAB mean `L, a, b` | `(L − 50)/50`, `a/50`, `b/50` |
//! | 3–5 | CIELAB standard deviation | `σ_L/25 − 0.2`, `σ_a/10 − 0.1`, `σ_b/10 − 0.1` |
//! | 6–13 | gradient-orientation histogram: 8 unsigned bins over `[0, π)`, Sobel on `L`, magnitude-weighted, L1-normalised (uniform when flat) | minus `1/8` |
//! | 14 | mean Sobel gradient magnitude `m̄` of `L` (per pixel) | `ln(1 + m̄)/ln(11) − 0.5` |
//! | 15–24 | rotation-invariant uniform LBP (8 neighbours at radius 1, bit set when neighbour `≥` centre; codes 0–8 = number of set bits of a uniform pattern, 9 = non-uniform), L1-normalised | minus `0.1` |
//!
//! The affine scalings roughly centre each value; then (by default) each
//! dimension is standardised, `(v − MODEL_CENTRE) / MODEL_SCALE`, with the
//! mean and standard deviation that the value has under a simple
//! data-free model of its range ([`MODEL_CENTRE`], [`MODEL_SCALE`]), so
//! that no dimension dominates the cosine (TARTS's score, which weighs
//! dimensions by their spread and is blind to a shared offset):
//!
//! * Lab mean: a colour drawn uniformly from the sRGB cube (the
//!   statistics of `rgb_to_lab` over all colours, recomputed by a test);
//! * Lab spread and mean gradient magnitude: uniform over the unit-wide
//!   interval their scaling maps them to (standard deviation `1/√12`);
//! * an `n`-bin L1-normalised histogram: uniform on the simplex
//!   (Dirichlet(1, …, 1)), each bin of mean `1/n` and standard deviation
//!   `√((n − 1) / (n² (n + 1)))`.
//!
//! No image set enters these constants.
//! Borders replicate the edge pixels. `L, a, b` follow
//! [`crate::color::rgb_to_lab`] (scikit-image's `rgb2lab`).

use rayon::prelude::*;

use crate::color::lab_planes;
use crate::error::{Result, TravError};
use crate::fallible::{try_collect, try_vec, try_zeroed};
use crate::image::ImageU8;
use crate::prototype::grid::PatchGrid;

/// What the working buffers are called in an out-of-memory error.
const WHAT: &str = "patch features: the working planes";

/// Number of values per cell.
pub const DIM: usize = 25;
const ORIENT_BINS: usize = 8;
const LBP_BINS: usize = 10;

#[derive(Clone, Copy, Default)]
struct CellStats {
    n: f64,
    sum: [f64; 3],
    sq: [f64; 3],
    orient: [f64; ORIENT_BINS],
    mag: f64,
    lbp: [f64; LBP_BINS],
}

/// Rotation-invariant uniform LBP class of 8 neighbour bits (in circular
/// order): the number of set bits when the pattern has at most two 0/1
/// transitions, else 9.
pub fn lbp_riu2(bits: u8) -> usize {
    let transitions = (bits ^ bits.rotate_left(1)).count_ones();
    if transitions <= 2 {
        bits.count_ones() as usize
    } else {
        9
    }
}

/// Standard deviation of a value uniform on an interval of width 1.
const UNIT_UNIFORM_SD: f32 = 0.288_675_13;
/// Standard deviation of one bin of an 8-bin histogram uniform on the simplex.
const DIRICHLET8_SD: f32 = 0.110_239_64;
/// Standard deviation of one bin of a 10-bin histogram uniform on the simplex.
const DIRICHLET10_SD: f32 = 0.090_453_4;

/// The mean of each scaled descriptor under the model of the module docs:
/// the Lab mean of a uniformly drawn sRGB colour (`(L − 50)/50`, `a/50`,
/// `b/50`), 0 for the other (already centred) values.
pub const MODEL_CENTRE: [f32; DIM] = {
    let mut c = [0.0; DIM];
    c[0] = 0.139_13;
    c[1] = 0.140_35;
    c[2] = 0.073_52;
    c
};

/// The standard deviation of each scaled descriptor under the model of the
/// module docs.
pub const MODEL_SCALE: [f32; DIM] = {
    let mut s = [0.0; DIM];
    s[0] = 0.404_22;
    s[1] = 0.876_20;
    s[2] = 0.900_77;
    let mut i = 3;
    while i < DIM {
        s[i] = if i < 6 || i == 14 {
            UNIT_UNIFORM_SD
        } else if i < 14 {
            DIRICHLET8_SD
        } else {
            DIRICHLET10_SD
        };
        i += 1;
    }
    s
};

/// The `rows × cols × DIM` descriptors of an RGB image (see the module
/// docs); with `standardise`, each value `v` becomes
/// `(v − MODEL_CENTRE) / MODEL_SCALE`.
///
/// # Errors
/// [`TravError::InvalidShape`] for a grey image or a grid finer than the
/// image (`rows > H` or `cols > W`); [`TravError::OutOfMemory`] when the
/// image is too large for the memory available (about 16 bytes a pixel).
pub fn patch_features(image: ImageU8, rows: usize, cols: usize, standardise: bool) -> Result<Vec<f32>> {
    if !image.is_rgb() {
        return Err(TravError::shape("image", "an RGB image (H, W, 3)", "a grey image"));
    }
    let (h, w) = (image.height(), image.width());
    let grid = PatchGrid::new(rows, cols, h, w)?;
    // CIELAB of every pixel: the conversion SLIC uses, which calls no libm
    // function, so that the features are the same bits on every platform
    // (a libm `cbrt` differs by an ulp between x86-64 and aarch64).
    let planes = lab_planes(&image)?;
    let lab_at = |i: usize| [planes.l[i], planes.a[i], planes.b[i]];
    // L with a one-pixel replicated border, so that neighbours need no clamping
    let pw = w + 2;
    let mut lpad = try_zeroed::<f32>(WHAT, (h + 2) * pw)?;
    for yp in 0..h + 2 {
        let y = yp.saturating_sub(1).min(h - 1);
        for xp in 0..pw {
            let x = xp.saturating_sub(1).min(w - 1);
            lpad[yp * pw + xp] = planes.l[y * w + x];
        }
    }
    // pixel (x, y) is lpad[(y + 1) * pw + x + 1]; offsets dx, dy in -1..=1
    let l_at = |x: isize, y: isize| -> f32 { lpad[((y + 1) as usize) * pw + (x + 1) as usize] };
    // rows of pixels of each cell row
    let mut bands = try_vec(WHAT, rows, (usize::MAX, 0usize))?;
    for y in 0..h {
        let r = grid.row_of_pixel(y);
        bands[r].0 = bands[r].0.min(y);
        bands[r].1 = y + 1;
    }
    let col_of = try_collect(WHAT, (0..w).map(|x| grid.col_of_pixel(x)))?;
    let mut stats: Vec<Vec<CellStats>> = try_vec(WHAT, rows, Vec::new())?;
    stats
        .par_iter_mut()
        .zip(bands.par_iter())
        .try_for_each(|(cells, &(y0, y1))| -> Result<()> {
            *cells = try_vec(WHAT, cols, CellStats::default())?;
            for y in y0..y1 {
                let yi = y as isize;
                for x in 0..w {
                    let xi = x as isize;
                    let s = &mut cells[col_of[x]];
                    let p = lab_at(y * w + x);
                    s.n += 1.0;
                    for ((sum, sq), &v) in s.sum.iter_mut().zip(s.sq.iter_mut()).zip(p.iter()) {
                        *sum += v as f64;
                        *sq += (v as f64) * (v as f64);
                    }
                    // Sobel, normalised to L units per pixel
                    // differences first, so that a flat image gives exactly 0
                    let gx = ((l_at(xi + 1, yi - 1) - l_at(xi - 1, yi - 1))
                        + 2.0 * (l_at(xi + 1, yi) - l_at(xi - 1, yi))
                        + (l_at(xi + 1, yi + 1) - l_at(xi - 1, yi + 1)))
                        / 8.0;
                    let gy = ((l_at(xi - 1, yi + 1) - l_at(xi - 1, yi - 1))
                        + 2.0 * (l_at(xi, yi + 1) - l_at(xi, yi - 1))
                        + (l_at(xi + 1, yi + 1) - l_at(xi + 1, yi - 1)))
                        / 8.0;
                    let m = ((gx * gx + gy * gy) as f64).sqrt();
                    if m > 0.0 {
                        // unsigned: atan2 is in [-π, π]; both ends, and every
                        // pair θ, θ ± π, fold to one angle in [0, π)
                        let mut theta = (gy as f64).atan2(gx as f64);
                        if theta < 0.0 {
                            theta += std::f64::consts::PI;
                        }
                        if theta >= std::f64::consts::PI {
                            theta -= std::f64::consts::PI;
                        }
                        let b = ((theta / std::f64::consts::PI * ORIENT_BINS as f64) as usize).min(ORIENT_BINS - 1);
                        s.orient[b] += m;
                        s.mag += m;
                    }
                    // LBP, neighbours in circular order starting east, counter-clockwise
                    let c = p[0];
                    const NB: [(isize, isize); 8] = [(1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1)];
                    let mut bits = 0u8;
                    for (i, (dx, dy)) in NB.iter().enumerate() {
                        if l_at(xi + dx, yi + dy) >= c {
                            bits |= 1 << i;
                        }
                    }
                    s.lbp[lbp_riu2(bits)] += 1.0;
                }
            }
            Ok(())
        })?;
    planes.recycle();
    let mut out = try_zeroed::<f32>("patch features: the features", rows * cols * DIM)?;
    for (r, band) in stats.iter().enumerate() {
        for (c, s) in band.iter().enumerate() {
            let o = &mut out[(r * cols + c) * DIM..(r * cols + c + 1) * DIM];
            let n = s.n.max(1.0);
            let mean: Vec<f64> = s.sum.iter().map(|v| v / n).collect();
            let sd: Vec<f64> = (0..3).map(|k| (s.sq[k] / n - mean[k] * mean[k]).max(0.0).sqrt()).collect();
            o[0] = ((mean[0] - 50.0) / 50.0) as f32;
            o[1] = (mean[1] / 50.0) as f32;
            o[2] = (mean[2] / 50.0) as f32;
            o[3] = (sd[0] / 25.0 - 0.2) as f32;
            o[4] = (sd[1] / 10.0 - 0.1) as f32;
            o[5] = (sd[2] / 10.0 - 0.1) as f32;
            for b in 0..ORIENT_BINS {
                let frac = if s.mag > 0.0 { s.orient[b] / s.mag } else { 1.0 / ORIENT_BINS as f64 };
                o[6 + b] = (frac - 1.0 / ORIENT_BINS as f64) as f32;
            }
            o[14] = ((s.mag / n).ln_1p() / 11f64.ln() - 0.5) as f32;
            for b in 0..LBP_BINS {
                o[15 + b] = (s.lbp[b] / n - 0.1) as f32;
            }
        }
    }
    if standardise {
        for cell in out.chunks_mut(DIM) {
            for ((v, m), sd) in cell.iter_mut().zip(MODEL_CENTRE).zip(MODEL_SCALE) {
                *v = (*v - m) / sd;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::color::rgb_to_lab;

    #[test]
    fn model_constants_follow_their_definitions() {
        // Lab mean of a uniform sRGB colour: every 4th level of each channel.
        let (mut sum, mut sq, mut n) = ([0f64; 3], [0f64; 3], 0f64);
        for r in (0..256).step_by(4) {
            for g in (0..256).step_by(4) {
                for b in (0..256).step_by(4) {
                    let lab = rgb_to_lab(r as u8, g as u8, b as u8);
                    let v = [(lab[0] as f64 - 50.0) / 50.0, lab[1] as f64 / 50.0, lab[2] as f64 / 50.0];
                    for k in 0..3 {
                        sum[k] += v[k];
                        sq[k] += v[k] * v[k];
                    }
                    n += 1.0;
                }
            }
        }
        for k in 0..3 {
            let mean = sum[k] / n;
            let sd = (sq[k] / n - mean * mean).sqrt();
            assert!((mean - MODEL_CENTRE[k] as f64).abs() < 2e-3, "centre {k}: {mean}");
            assert!((sd - MODEL_SCALE[k] as f64).abs() < 2e-3, "scale {k}: {sd}");
        }
        assert!((UNIT_UNIFORM_SD as f64 - 12f64.sqrt().recip()).abs() < 1e-7);
        for (bins, sd) in [(8.0f64, DIRICHLET8_SD), (10.0, DIRICHLET10_SD)] {
            assert!((((bins - 1.0) / (bins * bins * (bins + 1.0))).sqrt() - f64::from(sd)).abs() < 1e-7);
        }
        assert_eq!(&MODEL_SCALE[6..14], &[DIRICHLET8_SD; 8]);
        assert_eq!(&MODEL_SCALE[15..25], &[DIRICHLET10_SD; 10]);
        assert_eq!(MODEL_SCALE[14], UNIT_UNIFORM_SD);
        assert!(MODEL_CENTRE[3..].iter().all(|&c| c == 0.0));
    }

    #[test]
    fn lbp_classes() {
        assert_eq!(lbp_riu2(0), 0);
        assert_eq!(lbp_riu2(0xff), 8);
        assert_eq!(lbp_riu2(0b0000_0111), 3);
        assert_eq!(lbp_riu2(0b1000_0011), 3); // wraps around
        assert_eq!(lbp_riu2(0b0101_0101), 9);
    }

    #[test]
    fn flat_image_has_flat_texture() {
        let buf = vec![128u8; 32 * 48 * 3];
        let img = ImageU8::new(&buf, 32, 48, 3).unwrap();
        let f = patch_features(img, 2, 3, false).unwrap();
        assert_eq!(f.len(), 6 * DIM);
        let lab = rgb_to_lab(128, 128, 128);
        for cell in f.chunks(DIM) {
            assert!((cell[0] - (lab[0] - 50.0) / 50.0).abs() < 1e-5);
            assert!((cell[3] + 0.2).abs() < 1e-4);
            assert!(cell[6..14].iter().all(|v| v.abs() < 1e-7), "{cell:?}"); // uniform orientation
            assert!((cell[14] + 0.5).abs() < 1e-7);
            assert!((cell[15 + 8] - 0.9).abs() < 1e-6); // every neighbour >= centre
        }
    }

    #[test]
    fn same_result_on_any_thread_count() {
        let (h, w) = (45usize, 70usize);
        let buf: Vec<u8> = (0..h * w * 3).map(|i| ((i * 2654435761usize) >> 7) as u8).collect();
        let img = ImageU8::new(&buf, h, w, 3).unwrap();
        let run = |t: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
            pool.install(|| patch_features(img, 3, 4, true).unwrap())
        };
        assert_eq!(run(1), run(4));
    }

    #[test]
    fn vertical_edge_orients_horizontally() {
        // Left half black, right half white: gradient along x, theta = 0 -> bin 0.
        // Mirrored (white to black: theta = atan2(+0, -g) = π), the unsigned
        // orientation is the same: it used to land in bin 7.
        let (h, w) = (16usize, 16usize);
        for (dark, light) in [(0u8, 255u8), (255, 0)] {
            let mut buf = vec![dark; h * w * 3];
            for y in 0..h {
                for x in w / 2..w {
                    buf[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[light; 3]);
                }
            }
            let img = ImageU8::new(&buf, h, w, 3).unwrap();
            let f = patch_features(img, 1, 1, false).unwrap();
            assert!((f[6] - (1.0 - 0.125)).abs() < 1e-6, "{dark}->{light}: {:?}", &f[6..14]);
            assert!(patch_features(img, 17, 1, false).is_err());
        }
    }
}
