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
//! The affine scalings roughly centre each value on natural images; then
//! (by default) each dimension is standardised with its mean and standard
//! deviation over a calibration set ([`CALIBRATION_MEAN`],
//! [`CALIBRATION_STD`]), so that no dimension dominates and no common offset
//! remains: cosine similarity, the score of TARTS, weighs dimensions by their
//! spread and is blind to a shared offset.
//! Borders replicate the edge pixels. `L, a, b` follow
//! [`crate::color::rgb_to_lab`] (scikit-image's `rgb2lab`).

use rayon::prelude::*;

use crate::color::rgb_to_lab;
use crate::error::{Result, TravError};
use crate::image::ImageU8;
use crate::prototype::grid::PatchGrid;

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

/// Per-dimension mean of the scaled descriptors over the 50 images of the
/// static-traversability set (`benches/calibrate_handcrafted.py`), a
/// calibration set that the TARTS benchmarks do not evaluate on.
pub const CALIBRATION_MEAN: [f32; DIM] = [0.00382, 0.05058, 0.2282, 0.2227, 0.258, 0.4495, 0.01484, -0.04882, -0.03323, 0.05666, 0.06897, -0.02707, -0.04536, 0.01402, 0.1137, -0.04881, -0.01394, -0.04897, -0.009694, 0.05519, 0.004661, -0.03949, -0.006708, -0.02523, 0.133];
/// Per-dimension standard deviation, same images.
pub const CALIBRATION_STD: [f32; DIM] = [0.3704, 0.1826, 0.3179, 0.2912, 0.3973, 0.4976, 0.1343, 0.06965, 0.0795, 0.1426, 0.1589, 0.08815, 0.07288, 0.1312, 0.2678, 0.02438, 0.03117, 0.02128, 0.04032, 0.09133, 0.05805, 0.02502, 0.02883, 0.04655, 0.08879];

/// The `rows × cols × DIM` descriptors of an RGB image (see the module
/// docs); with `standardise`, each value `v` becomes
/// `(v − CALIBRATION_MEAN) / CALIBRATION_STD`.
///
/// # Errors
/// [`TravError::InvalidShape`] for a grey image or a grid finer than the
/// image (`rows > H` or `cols > W`).
pub fn patch_features(image: ImageU8, rows: usize, cols: usize, standardise: bool) -> Result<Vec<f32>> {
    if !image.is_rgb() {
        return Err(TravError::shape("image", "an RGB image (H, W, 3)", "a grey image"));
    }
    let (h, w) = (image.height(), image.width());
    let grid = PatchGrid::new(rows, cols, h, w)?;
    // CIELAB of every pixel
    let mut lab = vec![[0f32; 3]; h * w];
    lab.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let src = image.row(y);
        for (x, o) in row.iter_mut().enumerate() {
            *o = rgb_to_lab(src[3 * x], src[3 * x + 1], src[3 * x + 2]);
        }
    });
    // L with a one-pixel replicated border, so that neighbours need no clamping
    let pw = w + 2;
    let mut lpad = vec![0f32; (h + 2) * pw];
    for yp in 0..h + 2 {
        let y = yp.saturating_sub(1).min(h - 1);
        for xp in 0..pw {
            let x = xp.saturating_sub(1).min(w - 1);
            lpad[yp * pw + xp] = lab[y * w + x][0];
        }
    }
    // pixel (x, y) is lpad[(y + 1) * pw + x + 1]; offsets dx, dy in -1..=1
    let l_at = |x: isize, y: isize| -> f32 { lpad[((y + 1) as usize) * pw + (x + 1) as usize] };
    // rows of pixels of each cell row
    let mut bands = vec![(usize::MAX, 0usize); rows];
    for y in 0..h {
        let r = grid.row_of_pixel(y);
        bands[r].0 = bands[r].0.min(y);
        bands[r].1 = y + 1;
    }
    let col_of: Vec<usize> = (0..w).map(|x| grid.col_of_pixel(x)).collect();
    let stats: Vec<Vec<CellStats>> = bands
        .par_iter()
        .map(|&(y0, y1)| {
            let mut cells = vec![CellStats::default(); cols];
            for y in y0..y1 {
                let yi = y as isize;
                for x in 0..w {
                    let xi = x as isize;
                    let s = &mut cells[col_of[x]];
                    let p = lab[y * w + x];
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
                        let mut theta = (gy as f64).atan2(gx as f64);
                        if theta < 0.0 {
                            theta += std::f64::consts::PI;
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
            cells
        })
        .collect();
    let mut out = vec![0f32; rows * cols * DIM];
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
            for ((v, m), sd) in cell.iter_mut().zip(CALIBRATION_MEAN).zip(CALIBRATION_STD) {
                *v = (*v - m) / sd;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        // left half black, right half white: gradient along x, theta = 0 -> bin 0
        let (h, w) = (16usize, 16usize);
        let mut buf = vec![0u8; h * w * 3];
        for y in 0..h {
            for x in w / 2..w {
                buf[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[255, 255, 255]);
            }
        }
        let img = ImageU8::new(&buf, h, w, 3).unwrap();
        let f = patch_features(img, 1, 1, false).unwrap();
        assert!((f[6] - (1.0 - 0.125)).abs() < 1e-6, "{:?}", &f[6..14]);
        assert!(patch_features(img, 17, 1, false).is_err());
    }
}
