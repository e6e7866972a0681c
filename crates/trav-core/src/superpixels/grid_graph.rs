//! The 8-neighbour grid graph of an image and its quantised edge weights.
//!
//! **Edges.** Each pixel `p = y·W + x` owns the four edges of the forward
//! half of its 8-neighbourhood, numbered `e = 4p + d`:
//! `d = 0` right `(x+1, y)`, `d = 1` down-left `(x−1, y+1)`, `d = 2` down
//! `(x, y+1)`, `d = 3` down-right `(x+1, y+1)`. Edges that would leave the
//! image do not exist. Every undirected 8-neighbour pair is one edge.
//!
//! **Weights.** The weight of an edge is the Euclidean distance of the two
//! pixels' values (one or three `f64` channels, 0–255 scale), rounded to the
//! nearest multiple of [`WEIGHT_STEP`] (1/65536 of a grey level) and kept as the integer key
//! `round(w / WEIGHT_STEP)` (25 bits). Keys order the edges and are the
//! weights the segmentation compares, so order and comparisons agree.
//! Coarser steps move the result away from float weights — near-ties decide
//! merges, and a merge decided differently cascades: at 1/64 the adjusted
//! Rand index against scikit-image drops to about 0.96 on 160×120 images,
//! at 1/4096 to about 0.97 on 480×360 ones.

use rayon::prelude::*;

use crate::error::Result;
use crate::fallible::try_resize;
use crate::gaussian::{self, GaussianKernel, RowScratch};

use super::edge_order::HOLE;

/// Quantisation step of edge weights, in grey levels (0–255 scale).
pub const WEIGHT_STEP: f64 = 1.0 / 65536.0;

/// Keys per grey level.
const STEPS: f64 = 65536.0;

/// Bound on keys: the largest weight, 255·√3 ≈ 441.67, has key
/// 28 944 560, so keys fit 25 bits.
pub const MAX_KEY: u32 = (1 << 25) - 1;
const _: () = assert!((441.7 * STEPS) < MAX_KEY as f64);

/// Key of edges that do not exist (border pixels' missing neighbours).
pub const MISSING: u32 = HOLE;

/// Number of edge directions per pixel.
pub const DIRECTIONS: usize = 4;

/// Images with fewer pixels (about 360×360) are processed on the calling
/// thread, like the edge order's (`edge_order::PAR_MIN_SLOTS`).
pub(crate) const PAR_MIN_PIXELS: usize = 1 << 17;

/// Most bands of rows an image is split into.
const MAX_BANDS: usize = 8;

/// Maps edge ids to their pixels for an image of a given width.
///
/// A table rather than a `match` on the direction: the directions of
/// consecutive sorted edges are unpredictable, and a jump table would
/// mispredict on most edges.
#[derive(Debug, Clone, Copy)]
pub struct Endpoints([u32; DIRECTIONS]);

impl Endpoints {
    /// The table for an image `width` pixels wide (`width >= 1`).
    pub fn new(width: usize) -> Self {
        let w = width as u32;
        Self([1, w.wrapping_sub(1), w, w + 1])
    }

    /// The two pixels `(p, q)`, `p < q`, joined by edge `e`.
    #[inline]
    pub fn of(&self, e: u32) -> (u32, u32) {
        let p = e >> 2;
        (p, p.wrapping_add(self.0[(e & 3) as usize]))
    }
}

/// Whether pixel `(x, y)` of a `height × width` image has edge `d`.
#[inline]
pub fn edge_exists(d: usize, x: usize, y: usize, height: usize, width: usize) -> bool {
    let (right, down) = (x + 1 < width, y + 1 < height);
    match d {
        0 => right,
        1 => x > 0 && down,
        2 => down,
        _ => right && down,
    }
}

/// Key of a weight `w` (grey levels, `0 ≤ w ≤ 255·√3`): `round(w / step)`,
/// halves up. Anything outside that range (or NaN, which a caller's
/// planes could hold) is clamped into `0..=MAX_KEY`.
#[inline(always)]
fn to_key(w: f64) -> u32 {
    let k = w * STEPS + 0.5;
    // Written so that they become `maxpd`/`minpd` (NaN gives 0), and then
    // the conversion `cvttpd2dq`: all vectorised on any x86-64, where
    // Rust's saturating `as` takes eight scalar instructions a key.
    let k = if k > 0.0 { k } else { 0.0 };
    let k = if k < MAX_KEY as f64 { k } else { MAX_KEY as f64 };
    // SAFETY: 0 ≤ k ≤ MAX_KEY < 2^31, so the truncation fits an i32.
    unsafe { k.to_int_unchecked::<i32>() as u32 }
}

/// Key of the edge between pixels `a` and `b` of 1 or 3 planes: the same
/// arithmetic, operation for operation, as the vectorised row loops, so the
/// key is bit-identical.
#[inline]
pub fn edge_key(planes: &[&[f64]], a: usize, b: usize) -> u32 {
    match planes {
        [g] => grey_key(g[a], g[b]),
        [r, g, bl] => rgb_key(r[b] - r[a], g[b] - g[a], bl[b] - bl[a]),
        _ => unreachable!("1 or 3 planes"),
    }
}

#[inline]
fn grey_key(a: f64, b: f64) -> u32 {
    to_key((b - a).abs())
}

#[inline]
fn rgb_key(dr: f64, dg: f64, db: f64) -> u32 {
    to_key((dr * dr + dg * dg + db * db).sqrt())
}
// (`direction_row` spells out the same arithmetic in its loops.)

/// The edge keys of one image, by edge id; the buffers are reused.
#[derive(Debug, Clone, Default)]
pub struct GridGraph {
    width: usize,
    height: usize,
    /// `keys[e]` for every id `e < 4·H·W`; [`MISSING`] where no edge is.
    keys: Vec<u32>,
    max_key: u32,
    /// Smoothing buffers, one per band of rows.
    scratch: Vec<(RowScratch, Vec<u32>)>,
}

impl GridGraph {
    /// Computes the keys of a `height × width` image of `channels` (1 or
    /// 3) planes smoothed by `kernel`, whose rows `input(y, raw)` writes
    /// (channel `c` of row `y` at `raw[c·width ..]`, see
    /// [`gaussian::blur_rows`]). The image is streamed: smoothed rows are
    /// made as the keys need them, never whole planes. For large images,
    /// bands of rows go to different threads (each smoothing a few rows
    /// above it again); the keys do not depend on the split.
    ///
    /// # Errors
    /// [`crate::TravError::OutOfMemory`] when the keys (16 bytes a pixel)
    /// or the smoothing rows cannot be allocated.
    ///
    /// # Panics
    /// When `channels` is not 1 or 3 or `4·height·width` does not fit
    /// `u32` (callers validate image sizes first).
    pub fn build(
        &mut self,
        height: usize,
        width: usize,
        channels: usize,
        kernel: &GaussianKernel,
        input: impl Fn(usize, &mut [f64]) + Sync,
    ) -> Result<()> {
        self.build_with(height, width, channels, kernel, input, rayon::current_num_threads())
    }

    /// [`build`](GridGraph::build) using at most `threads` threads (1: all
    /// on the calling thread); the keys are the same whatever `threads`.
    ///
    /// # Errors
    /// As [`build`](GridGraph::build).
    pub fn build_with(
        &mut self,
        height: usize,
        width: usize,
        channels: usize,
        kernel: &GaussianKernel,
        input: impl Fn(usize, &mut [f64]) + Sync,
        threads: usize,
    ) -> Result<()> {
        let bands = if height * width >= PAR_MIN_PIXELS { threads.clamp(1, MAX_BANDS) } else { 1 };
        self.build_on(height, width, channels, kernel, input, bands)
    }

    /// [`build`](GridGraph::build) in `bands` bands of rows (tests use several).
    fn build_on(
        &mut self,
        height: usize,
        width: usize,
        channels: usize,
        kernel: &GaussianKernel,
        input: impl Fn(usize, &mut [f64]) + Sync,
        bands: usize,
    ) -> Result<()> {
        let n = height * width;
        assert!(channels == 1 || channels == 3, "1 or 3 channels");
        assert!(n.checked_mul(DIRECTIONS).is_some_and(|m| m <= u32::MAX as usize), "image too large");
        try_resize("felzenszwalb: edge keys of the image graph", &mut self.keys, DIRECTIONS * n, MISSING)?;
        self.width = width;
        self.height = height;
        let bands = bands.clamp(1, height.max(1));
        if self.scratch.len() < bands {
            self.scratch.resize_with(bands, Default::default);
        }
        // Band b computes the keys of rows bounds[b]..bounds[b + 1], which
        // need the smoothed rows up to one below the last.
        let band = |b: usize, keys: &mut [u32], (scratch, buf): &mut (RowScratch, Vec<u32>)| -> Result<u32> {
            let (y0, y1) = (height * b / bands, height * (b + 1) / bands);
            let mut max = 0;
            let rows = y0..(y1 + 1).min(height);
            try_resize("felzenszwalb: edge keys of a row", buf, DIRECTIONS * width, MISSING)?;
            let mut keyed = |y: usize, cur: &[f64], next: Option<&[f64]>| {
                let out = &mut keys[(y - y0) * DIRECTIONS * width..][..DIRECTIONS * width];
                max = max.max(key_row(cur, next, width, channels, buf, out));
            };
            let mut input = |y: usize, raw: &mut [f64]| input(y, raw);
            gaussian::blur_rows(kernel, height, width, channels, rows, scratch, &mut input, |y, prev, row| {
                if let Some(prev) = prev {
                    keyed(y - 1, prev, Some(row));
                }
                // The last row has no row below; it may belong to the next band.
                if y + 1 == height && y < y1 {
                    keyed(y, row, None);
                }
            })?;
            Ok(max)
        };
        let max = if bands == 1 {
            band(0, &mut self.keys, &mut self.scratch[0])?
        } else {
            // Split the keys at the bands' first rows.
            let mut pieces = Vec::with_capacity(bands);
            let mut rest = &mut self.keys[..];
            for b in 0..bands {
                let rows = height * (b + 1) / bands - height * b / bands;
                let (piece, tail) = rest.split_at_mut(rows * DIRECTIONS * width);
                pieces.push(piece);
                rest = tail;
            }
            pieces
                .into_par_iter()
                .zip(self.scratch[..bands].par_iter_mut())
                .enumerate()
                .map(|(b, (keys, scratch))| band(b, keys, scratch))
                .try_reduce(|| 0, |a, b| Ok(a.max(b)))?
        };
        self.max_key = max;
        Ok(())
    }

    /// Image width the graph was built for.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height the graph was built for.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Largest key of an existing edge (0 without edges).
    pub fn max_key(&self) -> u32 {
        self.max_key
    }

    /// Number of existing edges.
    pub fn edge_count(&self) -> usize {
        let (h, w) = (self.height, self.width);
        h * (w - 1) + (h - 1) * w + 2 * (h - 1) * (w - 1)
    }

    /// One past the largest edge id.
    pub fn id_limit(&self) -> u32 {
        (DIRECTIONS * self.width * self.height) as u32
    }

    /// The keys by edge id ([`MISSING`] for ids without an edge).
    pub fn keys(&self) -> &[u32] {
        &self.keys
    }

    /// The weight a key stands for, in grey levels.
    pub fn weight_of(key: u32) -> f64 {
        key as f64 * WEIGHT_STEP
    }

    /// The id-to-pixels table of this graph.
    pub fn endpoint_table(&self) -> Endpoints {
        Endpoints::new(self.width)
    }
}

/// The keys of the edges of a row whose smoothed values are `cur`, the
/// next row's being `next` (`None` for the last row), written to `out`
/// (`4·width` ids) by id; returns their maximum. Rows hold `channels`
/// consecutive runs of `width` values. `buf` is scratch of `4·width` ids.
fn key_row(cur: &[f64], next: Option<&[f64]>, width: usize, channels: usize, buf: &mut [u32], out: &mut [u32]) -> u32 {
    let buf = &mut buf[..DIRECTIONS * width];
    let mut max = 0;
    for (d, dir) in buf.chunks_exact_mut(width).enumerate() {
        max = max.max(direction_row(cur, next, width, channels, d, dir));
    }
    // Interleave the four direction rows into id order.
    let (b0, rest) = buf.split_at(width);
    let (b1, rest) = rest.split_at(width);
    let (b2, b3) = rest.split_at(width);
    for ((((o, &k0), &k1), &k2), &k3) in out.chunks_exact_mut(DIRECTIONS).zip(b0).zip(b1).zip(b2).zip(b3) {
        o.copy_from_slice(&[k0, k1, k2, k3]);
    }
    max
}

crate::simd::multiversion! {
/// Keys of direction `d` for the pixels of a row, [`MISSING`] for pixels
/// without that edge; returns their maximum (0 without edges). Compiled for
/// the baseline and for AVX2 (IEEE operations only, no fused multiply-add:
/// the same keys either way).
fn direction_row(cur: &[f64], next: Option<&[f64]>, width: usize, channels: usize, d: usize, out: &mut [u32]) -> u32 {
    // (first pixel x, number of pixels, the neighbours' row and first x)
    let (x0, len, other, b0): (usize, usize, &[f64], usize) = match (d, next) {
        (_, _) if width == 1 && d != 2 => (0, 0, cur, 0),
        (0, _) => (0, width - 1, cur, 1),
        (_, None) => (0, 0, cur, 0),
        (1, Some(n)) => (1, width - 1, n, 0),
        (2, Some(n)) => (0, width, n, 0),
        (_, Some(n)) => (0, width - 1, n, 1),
    };
    out[..x0].fill(MISSING);
    out[x0 + len..].fill(MISSING);
    let out = &mut out[x0..x0 + len];
    fn plane(row: &[f64], width: usize, c: usize, from: usize, len: usize) -> &[f64] {
        &row[c * width + from..][..len]
    }
    match channels {
        1 => {
            let (a, b) = (plane(cur, width, 0, x0, len), plane(other, width, 0, b0, len));
            for i in 0..len {
                out[i] = to_key((b[i] - a[i]).abs());
            }
        }
        3 => {
            let (ar, ag, ab) = (plane(cur, width, 0, x0, len), plane(cur, width, 1, x0, len), plane(cur, width, 2, x0, len));
            let (br, bg, bb) =
                (plane(other, width, 0, b0, len), plane(other, width, 1, b0, len), plane(other, width, 2, b0, len));
            for i in 0..len {
                let (dr, dg, db) = (br[i] - ar[i], bg[i] - ag[i], bb[i] - ab[i]);
                out[i] = to_key((dr * dr + dg * dg + db * db).sqrt());
            }
        }
        _ => unreachable!("1 or 3 channels"),
    }
    out.iter().copied().max().unwrap_or(0)
}
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The graph of unsmoothed planes, in `bands` bands.
    fn graph_in(planes: &[&[f64]], h: usize, w: usize, kernel: &GaussianKernel, bands: usize) -> GridGraph {
        let mut g = GridGraph::default();
        let input = |y: usize, raw: &mut [f64]| {
            for (c, p) in planes.iter().enumerate() {
                raw[c * w..(c + 1) * w].copy_from_slice(&p[y * w..(y + 1) * w]);
            }
        };
        g.build_on(h, w, planes.len(), kernel, input, bands).unwrap();
        g
    }

    fn graph_of(values: &[f64], h: usize, w: usize) -> GridGraph {
        graph_in(&[values], h, w, &GaussianKernel::new(0.0).unwrap(), 1)
    }

    fn edges(g: &GridGraph) -> Vec<(u32, u32)> {
        g.keys().iter().enumerate().filter(|(_, &k)| k != MISSING).map(|(e, &k)| (k, e as u32)).collect()
    }

    #[test]
    fn edge_count_and_endpoints_are_the_8_neighbourhood() {
        for &(h, w) in &[(1usize, 1usize), (1, 5), (4, 1), (3, 4), (5, 5)] {
            let g = graph_of(&vec![0.0; h * w], h, w);
            let ends = g.endpoint_table();
            // Horizontal, vertical and two diagonal families.
            let want = h * (w - 1) + (h - 1) * w + 2 * (h - 1) * (w - 1);
            let es = edges(&g);
            assert_eq!(es.len(), want, "{h}x{w}");
            assert_eq!(g.edge_count(), want);
            let mut pairs: Vec<(u32, u32)> = es.iter().map(|&(_, e)| ends.of(e)).collect();
            for (&(_, e), &(a, b)) in es.iter().zip(&pairs) {
                let (ay, ax) = (a as usize / w, a as usize % w);
                let (by, bx) = (b as usize / w, b as usize % w);
                assert!(b > a && (b as usize) < h * w);
                assert!(ay.abs_diff(by) <= 1 && ax.abs_diff(bx) <= 1, "{h}x{w}: {a}-{b}");
                assert!(edge_exists((e & 3) as usize, ax, ay, h, w));
            }
            pairs.sort();
            pairs.dedup();
            assert_eq!(pairs.len(), want);
        }
    }

    #[test]
    fn keys_are_quantised_distances() {
        let (h, w) = (6, 7);
        let vals: Vec<f64> = (0..h * w).map(|i| ((i * 53 + 7) % 97) as f64 * 0.37).collect();
        let g = graph_of(&vals, h, w);
        let ends = g.endpoint_table();
        let es = edges(&g);
        for &(k, e) in &es {
            let (a, b) = ends.of(e);
            let d = (vals[b as usize] - vals[a as usize]).abs();
            assert!((GridGraph::weight_of(k) - d).abs() <= WEIGHT_STEP / 2.0 + 1e-9);
            assert_eq!(k, edge_key(&[&vals], a as usize, b as usize));
        }
        assert_eq!(g.max_key(), es.iter().map(|&(k, _)| k).max().unwrap());
    }

    #[test]
    fn rgb_weight_is_euclidean() {
        let r = [0.0f64, 3.0, 6.0];
        let gr = [0.0f64, 4.0, 8.0];
        let b = [10.0f64, 10.0, 10.0];
        let none = GaussianKernel::new(0.0).unwrap();
        let g = graph_in(&[&r, &gr, &b], 1, 3, &none, 1);
        assert_eq!(edges(&g), vec![(5 * 65536, 0), (5 * 65536, 4)]);
        let white = [255.0f64, 0.0];
        let black = [0.0f64, 255.0];
        let g = graph_in(&[&white, &black, &white], 1, 2, &none, 1);
        assert!(g.max_key() <= MAX_KEY);
    }

    #[test]
    fn streamed_smoothing_matches_smoothed_planes() {
        // Every key equals the key of the planes smoothed whole, for
        // images shorter and narrower than the kernel too.
        for &(h, w, sigma) in &[(37usize, 23usize, 0.5f64), (9, 40, 1.3), (3, 5, 1.0), (1, 6, 0.8), (12, 1, 0.7)] {
            let planes: Vec<Vec<f64>> =
                (0..3).map(|c| (0..h * w).map(|i| ((i * 7919 + c * 131) % 251) as f64).collect()).collect();
            let kernel = GaussianKernel::new(sigma).unwrap();
            let mut tmp = Vec::new();
            let smoothed: Vec<Vec<f64>> = planes
                .iter()
                .map(|p| {
                    let mut p = p.clone();
                    gaussian::blur_in_place(&mut p, h, w, &kernel, &mut tmp).unwrap();
                    p
                })
                .collect();
            for channels in [1, 3] {
                let src: Vec<&[f64]> = planes[..channels].iter().map(|p| p.as_slice()).collect();
                let want: Vec<&[f64]> = smoothed[..channels].iter().map(|p| p.as_slice()).collect();
                let g = graph_in(&src, h, w, &kernel, 1);
                let ends = g.endpoint_table();
                let es = edges(&g);
                assert_eq!(es.len(), g.edge_count());
                for &(k, e) in &es {
                    let (a, b) = ends.of(e);
                    assert_eq!(k, edge_key(&want, a as usize, b as usize), "{h}x{w} σ={sigma}, edge {e}");
                }
            }
        }
    }

    #[test]
    fn avx2_and_portable_keys_are_identical() {
        // Smoothing (both passes) and keys, colour and grey, several kernels.
        for &(h, w, sigma) in &[(23usize, 37usize, 0.5f64), (17, 64, 0.8), (9, 30, 1.1), (12, 40, 0.0)] {
            let planes: Vec<Vec<f64>> =
                (0..3).map(|c| (0..h * w).map(|i| ((i * 7919 + c * 131) % 251) as f64 * 1.013).collect()).collect();
            let kernel = GaussianKernel::new(sigma).unwrap();
            for channels in [1, 3] {
                let src: Vec<&[f64]> = planes[..channels].iter().map(|p| p.as_slice()).collect();
                crate::simd::force_portable(true);
                let portable = graph_in(&src, h, w, &kernel, 1);
                crate::simd::force_portable(false);
                let detected = graph_in(&src, h, w, &kernel, 1);
                assert_eq!(portable.keys(), detected.keys(), "{h}x{w} σ={sigma}, {channels} channels");
            }
        }
    }

    #[test]
    fn bands_match_one_pass() {
        let (h, w) = (61, 50);
        let vals: Vec<f64> = (0..h * w).map(|i| ((i * 7919) % 251) as f64).collect();
        let kernel = GaussianKernel::new(1.2).unwrap();
        let a = graph_in(&[&vals], h, w, &kernel, 1);
        for (threads, bands) in [(1, 3), (2, 2), (4, 7), (3, 61)] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let b = pool.install(|| graph_in(&[&vals], h, w, &kernel, bands));
            assert_eq!(a.keys(), b.keys(), "{bands} bands");
            assert_eq!(a.max_key(), b.max_key());
        }
    }
}
