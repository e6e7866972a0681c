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
use crate::fallible::try_resize;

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
///
/// # Errors
/// [`TravError::OutOfMemory`] when `tmp` cannot grow to the plane's size.
pub fn blur_in_place(plane: &mut [f64], height: usize, width: usize, kernel: &GaussianKernel, tmp: &mut Vec<f64>) -> Result<()> {
    let parallel = plane.len() >= PAR_MIN_PIXELS;
    blur_on(plane, height, width, kernel, tmp, parallel)
}

/// [`blur_in_place`], row-parallel or not (tests use both).
fn blur_on(plane: &mut [f64], height: usize, width: usize, kernel: &GaussianKernel, tmp: &mut Vec<f64>, parallel: bool) -> Result<()> {
    debug_assert_eq!(plane.len(), height * width);
    if kernel.is_identity() || plane.is_empty() {
        return Ok(());
    }
    try_resize("Gaussian smoothing: the horizontally smoothed plane", tmp, plane.len(), 0.0)?;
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
    Ok(())
}

/// Kernels up to this many taps are smoothed without allocating.
const MAX_STREAM_TAPS: usize = 17;

/// Working buffers of [`blur_rows`], reusable across calls.
#[derive(Debug, Clone, Default)]
pub struct RowScratch {
    /// The horizontally smoothed rows kept (a ring of `min(H, 2r + 1)`).
    ring: Vec<f64>,
    /// One input row, all channels.
    raw: Vec<f64>,
    /// The last two output rows, all channels.
    out: [Vec<f64>; 2],
}

/// Smooths an image of `channels` planes row by row, keeping only the
/// `2r + 1` horizontally smoothed rows the next output row needs instead
/// of whole planes, and hands each output row to `emit` as it is made.
///
/// `input(y, raw)` writes image row `y`: channel `c` at
/// `raw[c·width .. (c+1)·width]`. For each `y` in `rows`, in order,
/// `emit(y, previous, row)` receives smoothed row `y` and, after the first,
/// row `y − 1` (same layout). The arithmetic is [`blur_in_place`]'s,
/// operation for operation, so the rows are bit-identical to its planes.
///
/// # Errors
/// [`TravError::OutOfMemory`] when the scratch rows cannot be allocated
/// (`2r + 1` rows of `channels · width` values: σ = 100 on a wide image
/// asks for hundreds of megabytes).
///
/// # Panics
/// When `rows` reaches past `height`.
#[allow(clippy::too_many_arguments)] // the image's shape, the rows, the buffers and two callbacks
pub fn blur_rows(
    kernel: &GaussianKernel,
    height: usize,
    width: usize,
    channels: usize,
    rows: std::ops::Range<usize>,
    scratch: &mut RowScratch,
    mut input: impl FnMut(usize, &mut [f64]),
    mut emit: impl FnMut(usize, Option<&[f64]>, &[f64]),
) -> Result<()> {
    assert!(rows.end <= height, "rows beyond the image");
    if rows.is_empty() {
        return Ok(());
    }
    let r = kernel.radius;
    let row_len = channels.saturating_mul(width);
    const WHAT: &str = "Gaussian smoothing: rows of the image";
    try_resize(WHAT, &mut scratch.raw, row_len, 0.0)?;
    for o in scratch.out.iter_mut() {
        try_resize(WHAT, o, row_len, 0.0)?;
    }
    // Horizontally smoothed rows, `ring_rows` of them, row i in slot i % ring_rows.
    // With at least 2r + 1 rows, output row y needs rows y − r ..= y + r
    // (reflected ones included, which lie in that window); otherwise all.
    let ring_rows = height.min(2 * r + 1);
    try_resize(WHAT, &mut scratch.ring, ring_rows.saturating_mul(row_len), 0.0)?;
    let window = ring_rows == 2 * r + 1;
    let mut next_row = if window { rows.start.saturating_sub(r) } else { 0 };
    let RowScratch { ring, raw, out } = scratch;
    for (k, y) in rows.enumerate() {
        let last = if window { (y + r).min(height - 1) } else { height - 1 };
        while next_row <= last {
            input(next_row, raw);
            let slot = &mut ring[(next_row % ring_rows) * row_len..][..row_len];
            for (src, dst) in raw.chunks_exact(width).zip(slot.chunks_exact_mut(width)) {
                if r == 0 {
                    dst.copy_from_slice(src);
                } else {
                    horizontal_row(src, dst, kernel);
                }
            }
            next_row += 1;
        }
        let [a, b] = out;
        let (prev, cur) = if k % 2 == 0 { (&*b, &mut *a) } else { (&*a, &mut *b) };
        let taps = kernel.taps();
        if r == 0 {
            cur.copy_from_slice(&ring[(y % ring_rows) * row_len..][..row_len]);
        } else {
            let mut src = [&[][..]; MAX_STREAM_TAPS];
            let src = &mut src[..taps.len().min(MAX_STREAM_TAPS)];
            if taps.len() <= MAX_STREAM_TAPS {
                for (i, row) in src.iter_mut().enumerate() {
                    let sy = reflect(y as isize + i as isize - r as isize, height);
                    *row = &ring[(sy % ring_rows) * row_len..][..row_len];
                }
                weighted_sum_rows(src, taps, cur);
            } else {
                let rows: Vec<&[f64]> = (0..taps.len())
                    .map(|i| {
                        let sy = reflect(y as isize + i as isize - r as isize, height);
                        &ring[(sy % ring_rows) * row_len..][..row_len]
                    })
                    .collect();
                weighted_sum(&rows, taps, cur);
            }
        }
        emit(y, (k > 0).then_some(&prev[..]), cur);
    }
    Ok(())
}

crate::simd::multiversion! {
/// One row smoothed horizontally; compiled for the baseline and for AVX2
/// (IEEE operations only, no fused multiply-add: bit-identical results).
fn horizontal_row(src: &[f64], dst: &mut [f64], kernel: &GaussianKernel) {
    let (w, r, taps) = (src.len(), kernel.radius, kernel.taps());
    // Interior: every tap lands inside the row.
    if w > 2 * r {
        let out = &mut dst[r..w - r];
        match taps.len() {
            3 => horizontal_interior::<3>(src, out, taps),
            5 => horizontal_interior::<5>(src, out, taps),
            7 => horizontal_interior::<7>(src, out, taps),
            9 => horizontal_interior::<9>(src, out, taps),
            _ => {
                let rows: Vec<&[f64]> = (0..taps.len()).map(|i| &src[i..]).collect();
                weighted_sum(&rows, taps, out);
            }
        }
    }
    // Borders (or the whole row when it is shorter than the kernel).
    let border = |x: usize| -> f64 {
        let mut acc = 0.0;
        for (i, &t) in taps.iter().enumerate() {
            acc += t * src[reflect(x as isize + i as isize - r as isize, w)];
        }
        acc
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
}

crate::simd::multiversion! {
/// [`weighted_sum`] compiled for the baseline and for AVX2 (bit-identical).
fn weighted_sum_rows(rows: &[&[f64]], taps: &[f64], out: &mut [f64]) {
    weighted_sum(rows, taps, out)
}
}

/// `out[x] = Σ taps[i]·src[x + i]`, summed in tap order from 0 (as every
/// pass here sums), for a kernel of `T` taps.
#[inline(always)]
fn horizontal_interior<const T: usize>(src: &[f64], out: &mut [f64], taps: &[f64]) {
    // By value: kept in registers (through a reference, reloaded after
    // every store to `out`).
    let taps: [f64; T] = taps.try_into().expect("T taps");
    for (x, o) in out.iter_mut().enumerate() {
        let window: &[f64; T] = src[x..x + T].try_into().expect("T values");
        let mut acc = 0.0;
        for i in 0..T {
            acc += taps[i] * window[i];
        }
        *o = acc;
    }
}

/// `out[x] = Σ taps[i]·rows[i][x]`, summed in tap order from 0 (as every
/// pass here sums); rows as long as `out` or longer.
#[inline(always)]
fn weighted_sum(rows: &[&[f64]], taps: &[f64], out: &mut [f64]) {
    match taps.len() {
        1 => weighted_sum_n::<1>(rows, taps, out),
        3 => weighted_sum_n::<3>(rows, taps, out),
        5 => weighted_sum_n::<5>(rows, taps, out),
        7 => weighted_sum_n::<7>(rows, taps, out),
        9 => weighted_sum_n::<9>(rows, taps, out),
        _ => {
            out.fill(0.0);
            for (row, &t) in rows.iter().zip(taps) {
                for (o, &s) in out.iter_mut().zip(row.iter()) {
                    *o += t * s;
                }
            }
        }
    }
}

#[inline(always)]
fn weighted_sum_n<const T: usize>(rows: &[&[f64]], taps: &[f64], out: &mut [f64]) {
    let n = out.len();
    let taps: [f64; T] = taps.try_into().expect("T taps");
    let rows: [&[f64]; T] = std::array::from_fn(|i| &rows[i][..n]);
    for (x, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for i in 0..T {
            acc += taps[i] * rows[i][x];
        }
        *o = acc;
    }
}

fn vertical_row(src: &[f64], y: usize, height: usize, width: usize, dst: &mut [f64], kernel: &GaussianKernel) {
    let r = kernel.radius as isize;
    let rows: Vec<&[f64]> = (0..kernel.taps().len())
        .map(|i| {
            let sy = reflect(y as isize + i as isize - r, height);
            &src[sy * width..(sy + 1) * width]
        })
        .collect();
    weighted_sum(&rows, kernel.taps(), dst);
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
            blur_in_place(&mut got, h, w, &GaussianKernel::new(sigma).unwrap(), &mut tmp).unwrap();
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
        blur_in_place(&mut a, h, w, &k, &mut Vec::new()).unwrap();
        for threads in [1, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut b = plane.clone();
            pool.install(|| blur_on(&mut b, h, w, &k, &mut Vec::new(), true)).unwrap();
            assert_eq!(a, b);
        }
        let mut c = vec![42.0f64; 35];
        blur_in_place(&mut c, 5, 7, &k, &mut Vec::new()).unwrap();
        assert!(c.iter().all(|v| (v - 42.0).abs() < 1e-9));
    }
}
