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

/// Images with fewer pixels (a megapixel) are processed on the calling
/// thread (see `edge_order::PAR_MIN_SLOTS` for why).
const PAR_MIN_PIXELS: usize = 1 << 20;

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

/// Key of a weight `w` (grey levels, `0 ≤ w ≤ 255·√3`).
#[inline]
fn to_key(w: f64) -> u32 {
    // Through i32: keys are below 2^25, and the signed conversion
    // vectorises on any x86-64.
    (w * STEPS + 0.5) as i32 as u32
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

/// The edge keys of one image, by edge id; the buffer is reused.
#[derive(Debug, Clone, Default)]
pub struct GridGraph {
    width: usize,
    height: usize,
    /// `keys[e]` for every id `e < 4·H·W`; [`MISSING`] where no edge is.
    keys: Vec<u32>,
    max_key: u32,
}

impl GridGraph {
    /// Computes the keys of a `height × width` image given as 1 or 3 planes
    /// (each `height·width` values, row-major). Rows are independent, so
    /// they are split between threads for large images; the keys do not
    /// depend on the split.
    ///
    /// # Panics
    /// When the planes do not have `height·width` values or `4·height·width`
    /// does not fit `u32` (callers validate image sizes first).
    pub fn build(&mut self, planes: &[&[f64]], height: usize, width: usize) {
        self.build_on(planes, height, width, height * width >= PAR_MIN_PIXELS);
    }

    /// [`build`](GridGraph::build), row-parallel or not (tests use both).
    fn build_on(&mut self, planes: &[&[f64]], height: usize, width: usize, parallel: bool) {
        let n = height * width;
        assert!(planes.len() == 1 || planes.len() == 3, "1 or 3 planes");
        assert!(planes.iter().all(|p| p.len() == n), "plane size");
        assert!(n.checked_mul(DIRECTIONS).is_some_and(|m| m <= u32::MAX as usize), "image too large");
        self.width = width;
        self.height = height;
        self.keys.resize(DIRECTIONS * n, MISSING);
        let row = |buf: &mut Vec<u32>, (y, out): (usize, &mut [u32])| key_row(planes, height, width, y, buf, out);
        let max = if parallel {
            self.keys
                .par_chunks_mut(DIRECTIONS * width)
                .enumerate()
                .with_min_len(4)
                .map_init(Vec::new, row)
                .max()
        } else {
            let mut buf = Vec::new();
            self.keys.chunks_mut(DIRECTIONS * width).enumerate().map(|r| row(&mut buf, r)).max()
        };
        self.max_key = max.unwrap_or(0);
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

/// The keys of row `y`'s edges, written to `out` (`4·width` ids) by id;
/// returns their maximum. `buf` is per-thread scratch.
fn key_row(planes: &[&[f64]], height: usize, width: usize, y: usize, buf: &mut Vec<u32>, out: &mut [u32]) -> u32 {
    buf.clear();
    buf.resize(DIRECTIONS * width, MISSING);
    let mut max = 0;
    for (d, dir) in buf.chunks_mut(width).enumerate() {
        max = max.max(direction_row(planes, height, width, d, y, dir));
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

/// Keys of direction `d` for the pixels of row `y` that have that edge
/// (other entries are left as they were: [`MISSING`]); returns their
/// maximum (0 without edges).
fn direction_row(planes: &[&[f64]], height: usize, width: usize, d: usize, y: usize, out: &mut [u32]) -> u32 {
    if (y + 1 == height && d != 0) || (width == 1 && d != 2) {
        return 0;
    }
    let base = y * width;
    // (first pixel x, number of pixels, offset to the neighbour)
    let (x0, len, off) = match d {
        0 => (0, width - 1, 1),
        1 => (1, width - 1, width - 1),
        2 => (0, width, width),
        _ => (0, width - 1, width + 1),
    };
    let a = base + x0;
    let out = &mut out[x0..x0 + len];
    match planes {
        [g] => {
            for ((o, &p), &q) in out.iter_mut().zip(&g[a..a + len]).zip(&g[a + off..a + off + len]) {
                *o = grey_key(p, q);
            }
        }
        [r, g, b] => {
            let (ar, ag, ab) = (&r[a..a + len], &g[a..a + len], &b[a..a + len]);
            let (br, bg, bb) = (&r[a + off..a + off + len], &g[a + off..a + off + len], &b[a + off..a + off + len]);
            for i in 0..len {
                out[i] = rgb_key(br[i] - ar[i], bg[i] - ag[i], bb[i] - ab[i]);
            }
        }
        _ => unreachable!("1 or 3 planes"),
    }
    out.iter().copied().max().unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn graph_of(values: &[f64], h: usize, w: usize) -> GridGraph {
        let mut g = GridGraph::default();
        g.build(&[values], h, w);
        g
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
        let mut g = GridGraph::default();
        g.build(&[&r, &gr, &b], 1, 3);
        assert_eq!(edges(&g), vec![(5 * 65536, 0), (5 * 65536, 4)]);
        let white = [255.0f64, 0.0];
        let black = [0.0f64, 255.0];
        g.build(&[&white, &black, &white], 1, 2);
        assert!(g.max_key() <= MAX_KEY);
    }

    #[test]
    fn parallel_build_matches_serial() {
        let (h, w) = (260, 300);
        let vals: Vec<f64> = (0..h * w).map(|i| ((i * 7919) % 251) as f64).collect();
        let a = graph_of(&vals, h, w);
        for threads in [1, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut b = GridGraph::default();
            pool.install(|| b.build_on(&[&vals], h, w, true));
            assert_eq!(a.keys(), b.keys());
            assert_eq!(a.max_key(), b.max_key());
        }
    }
}
