//! Separable Gaussian smoothing of `f64` image planes.
//!
//! Conventions are those of `scipy.ndimage.gaussian_filter` (which
//! scikit-image's `gaussian` calls), so that results can be compared with it:
//!
//! * taps `exp(-x² / 2σ²)` for `x = -r..=r`, normalised to sum 1, with the
//!   radius `r = floor(4σ + 0.5)` (scipy's `truncate = 4.0`);
//! * `reflect` borders (half-sample symmetric: `… c b a | a b c …`), applied
//!   repeatedly when the kernel is wider than the image;
//! * `σ = 0` (or any σ whose radius is 0) leaves the plane unchanged.
//!
//! The horizontal pass runs before the vertical one; both are plain sums of
//! shifted rows (`axpy`), which the compiler vectorises for any x86-64.
//! Planes are `f64`, like scipy's arithmetic: segmentation decides merges
//! on near-ties of neighbouring differences, and `f32` rounding is enough to
//! flip some of them.

use crate::error::{Result, TravError};

/// Largest σ accepted: at σ = 100 the kernel spans 801 pixels, which blurs
/// any image of practical size to near-uniform; beyond, only time is wasted.
pub const MAX_SIGMA: f64 = 100.0;

/// Planes with fewer pixels (a megapixel) are smoothed on the calling
/// thread: on two shared cores, threads for less work cost more (moving
/// the data between cores' caches) than they saved.
const PAR_MIN_PIXELS: usize = 1 << 20;

/// A normalised, symmetric, truncated Gaussian kernel.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianKernel {
    taps: Vec<f64>,
    radius: usize,
}

impl GaussianKernel {
    /// The kernel of standard deviation `sigma` (pixels).
    ///
    /// # Errors
    /// [`TravError::InvalidParameter`] unless `sigma` is finite and in
    /// `[0, MAX_SIGMA]`.
    pub fn new(sigma: f64) -> Result<Self> {
        if !(sigma.is_finite() && (0.0..=MAX_SIGMA).contains(&sigma)) {
            return Err(TravError::param("sigma", format!("a finite number in [0, {MAX_SIGMA}]"), sigma));
        }
        let radius = (4.0 * sigma + 0.5).floor() as usize;
        if radius == 0 {
            return Ok(Self { taps: vec![1.0], radius: 0 });
        }
        let raw: Vec<f64> = (0..=2 * radius)
            .map(|i| {
                let x = i as f64 - radius as f64;
                (-0.5 * x * x / (sigma * sigma)).exp()
            })
            .collect();
        let sum: f64 = raw.iter().sum();
        let taps = raw.iter().map(|v| v / sum).collect();
        Ok(Self { taps, radius })
    }

    /// Kernel radius `r`: the kernel has `2r + 1` taps.
    pub fn radius(&self) -> usize {
        self.radius
    }

    /// The taps, from offset `-r` to `+r`.
    pub fn taps(&self) -> &[f64] {
        &self.taps
    }

    /// True when smoothing with this kernel changes nothing (radius 0).
    pub fn is_identity(&self) -> bool {
        self.radius == 0
    }
}

/// Index of `i` reflected into `0..n` (scipy's `reflect` mode), for any `i`.
#[inline]
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    if (0..n).contains(&i) {
        return i as usize;
    }
    if (-n..0).contains(&i) {
        return (-1 - i) as usize; // the common case: just past the start
    }
    let m = i.rem_euclid(2 * n);
    if m < n {
        m as usize
    } else {
        (2 * n - 1 - m) as usize
    }
}

/// Smooths the `height × width` row-major `plane` in place; `tmp` is scratch
/// (resized as needed, so a caller can reuse it across calls).
pub fn blur_in_place(plane: &mut [f64], height: usize, width: usize, kernel: &GaussianKernel, tmp: &mut Vec<f64>) {
    let parallel = plane.len() >= PAR_MIN_PIXELS;
    blur_on(plane, height, width, kernel, tmp, parallel);
}

/// [`blur_in_place`], row-parallel or not (tests use both).
fn blur_on(plane: &mut [f64], height: usize, width: usize, kernel: &GaussianKernel, tmp: &mut Vec<f64>, parallel: bool) {
    debug_assert_eq!(plane.len(), height * width);
    if kernel.is_identity() || plane.is_empty() {
        return;
    }
    tmp.resize(plane.len(), 0.0);
    // Horizontal pass plane -> tmp, then vertical pass tmp -> plane (each
    // output row a weighted sum of whole rows). Rows are independent, so the
    // result does not depend on how they are split between threads.
    if parallel {
        use rayon::prelude::*;
        plane
            .par_chunks(width)
            .zip(tmp.par_chunks_mut(width))
            .with_min_len(8)
            .for_each(|(src, dst)| horizontal_row(src, dst, kernel));
        let src: &[f64] = tmp;
        plane
            .par_chunks_mut(width)
            .enumerate()
            .with_min_len(8)
            .for_each(|(y, dst)| vertical_row(src, y, height, width, dst, kernel));
    } else {
        for (src, dst) in plane.chunks(width).zip(tmp.chunks_mut(width)) {
            horizontal_row(src, dst, kernel);
        }
        let src: &[f64] = tmp;
        for (y, dst) in plane.chunks_mut(width).enumerate() {
            vertical_row(src, y, height, width, dst, kernel);
        }
    }
}

fn horizontal_row(src: &[f64], dst: &mut [f64], kernel: &GaussianKernel) {
    let (w, r, taps) = (src.len(), kernel.radius, kernel.taps());
    // Interior: every tap lands inside the row.
    if w > 2 * r {
        let out = &mut dst[r..w - r];
        out.fill(0.0);
        let n = out.len();
        for (i, &t) in taps.iter().enumerate() {
            for (o, &s) in out.iter_mut().zip(&src[i..i + n]) {
                *o += t * s;
            }
        }
    }
    // Borders (or the whole row when it is shorter than the kernel).
    let border = |x: usize| -> f64 {
        taps.iter()
            .enumerate()
            .map(|(i, &t)| t * src[reflect(x as isize + i as isize - r as isize, w)])
            .sum()
    };
    let left_end = r.min(w);
    let right_start = w.saturating_sub(r).max(left_end);
    for (x, o) in dst.iter_mut().enumerate().take(left_end) {
        *o = border(x);
    }
    for (x, o) in dst.iter_mut().enumerate().skip(right_start) {
        *o = border(x);
    }
}

fn vertical_row(src: &[f64], y: usize, height: usize, width: usize, dst: &mut [f64], kernel: &GaussianKernel) {
    let r = kernel.radius as isize;
    dst.fill(0.0);
    for (i, &t) in kernel.taps().iter().enumerate() {
        let sy = reflect(y as isize + i as isize - r, height);
        let row = &src[sy * width..(sy + 1) * width];
        for (o, &s) in dst.iter_mut().zip(row) {
            *o += t * s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct 2-D reference: separable sum with reflected indices, in f64.
    fn reference(plane: &[f64], h: usize, w: usize, sigma: f64) -> Vec<f64> {
        let k = GaussianKernel::new(sigma).unwrap();
        let r = k.radius() as isize;
        let taps: Vec<f64> = k.taps().to_vec();
        let mut out = vec![0.0; h * w];
        for y in 0..h {
            for x in 0..w {
                let mut s = 0.0;
                for (i, ti) in taps.iter().enumerate() {
                    for (j, tj) in taps.iter().enumerate() {
                        let sy = reflect(y as isize + i as isize - r, h);
                        let sx = reflect(x as isize + j as isize - r, w);
                        s += ti * tj * plane[sy * w + sx];
                    }
                }
                out[y * w + x] = s;
            }
        }
        out
    }

    #[test]
    fn kernel_matches_scipy() {
        // scipy.ndimage._gaussian_kernel1d(0.5, 0, 2), normalised.
        let k = GaussianKernel::new(0.5).unwrap();
        assert_eq!(k.radius(), 2);
        let expect = [0.000_263_865, 0.106_450_771, 0.786_570_727, 0.106_450_771, 0.000_263_865];
        for (a, b) in k.taps().iter().zip(expect) {
            assert!((a - b).abs() < 1e-7, "{a} vs {b}");
        }
        assert_eq!(GaussianKernel::new(0.8).unwrap().radius(), 3);
        assert!(GaussianKernel::new(0.1).unwrap().is_identity());
        assert!(GaussianKernel::new(0.0).unwrap().is_identity());
    }

    #[test]
    fn rejects_bad_sigma() {
        for s in [-0.1, f64::NAN, f64::INFINITY, MAX_SIGMA * 1.01] {
            let e = GaussianKernel::new(s).unwrap_err();
            assert!(e.to_string().starts_with("sigma: expected"), "{e}");
        }
    }

    #[test]
    fn reflect_is_half_sample_symmetric() {
        let n = 4;
        let got: Vec<usize> = (-6..10).map(|i| reflect(i, n)).collect();
        assert_eq!(got, vec![2, 3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0, 1]);
    }

    #[test]
    fn blur_matches_direct_sum() {
        // Includes planes narrower than the kernel (3 < 2r+1 at σ = 1.5).
        for &(h, w, sigma) in &[(7usize, 9usize, 0.5f64), (5, 3, 1.5), (1, 6, 0.8), (12, 11, 2.0)] {
            let plane: Vec<f64> = (0..h * w).map(|i| ((i * 37 + 11) % 256) as f64).collect();
            let mut got = plane.clone();
            let mut tmp = Vec::new();
            blur_in_place(&mut got, h, w, &GaussianKernel::new(sigma).unwrap(), &mut tmp);
            let want = reference(&plane, h, w, sigma);
            for (a, b) in got.iter().zip(&want) {
                assert!((a - b).abs() < 1e-9, "{h}x{w} σ={sigma}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn constant_plane_is_unchanged_and_parallel_matches_serial() {
        let (h, w) = (300, 260);
        let plane: Vec<f64> = (0..h * w).map(|i| ((i * 7919) % 251) as f64).collect();
        let k = GaussianKernel::new(0.7).unwrap();
        let mut a = plane.clone();
        blur_in_place(&mut a, h, w, &k, &mut Vec::new());
        for threads in [1, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut b = plane.clone();
            pool.install(|| blur_on(&mut b, h, w, &k, &mut Vec::new(), true));
            assert_eq!(a, b);
        }
        let mut c = vec![42.0f64; 35];
        blur_in_place(&mut c, 5, 7, &k, &mut Vec::new());
        assert!(c.iter().all(|v| (v - 42.0).abs() < 1e-9));
    }
}
