//! The 8-neighbour grid graph of an image, its quantised edge weights, and
//! the edges in a stable non-decreasing weight order.
//!
//! **Edges.** Each pixel `p = y·W + x` owns the four edges of the forward
//! half of its 8-neighbourhood, numbered `e = 4p + d`:
//! `d = 0` right `(x+1, y)`, `d = 1` down-left `(x−1, y+1)`, `d = 2` down
//! `(x, y+1)`, `d = 3` down-right `(x+1, y+1)`. Edges that would leave the
//! image do not exist. Every undirected 8-neighbour pair is one edge.
//!
//! **Weights.** The weight of an edge is the Euclidean distance of the two
//! pixels' values (one or three `f32` channels, 0–255 scale), rounded to the
//! nearest multiple of [`WEIGHT_STEP`] (1/64 of a grey level) and stored as
//! the integer key `round(w / WEIGHT_STEP)`. Keys order the edges and are
//! the weights the segmentation compares, so order and comparisons agree.
//!
//! **Order.** A counting sort by key, scanning edges by increasing index:
//! edges are ordered by weight, ties by edge index. The order is a pure
//! function of the keys, whatever the number of threads.

use rayon::prelude::*;

/// Quantisation step of edge weights, in grey levels (0–255 scale).
pub const WEIGHT_STEP: f32 = 1.0 / 64.0;

/// Keys per grey level.
const STEPS: f32 = 1.0 / WEIGHT_STEP;

// The largest possible weight, 255·√3, must leave room for the sentinel.
const _: () = assert!((442.0 * STEPS) < (u16::MAX - 1) as f32);

/// Key of edges that do not exist (border pixels' missing neighbours).
const MISSING: u16 = u16::MAX;

/// Number of edge directions per pixel.
pub const DIRECTIONS: usize = 4;

/// Images with fewer pixels are processed on the calling thread.
const PAR_MIN_PIXELS: usize = 1 << 16;

/// The edges of one image, sorted; buffers are reused across images.
#[derive(Debug, Clone, Default)]
pub struct GridGraph {
    width: usize,
    height: usize,
    /// `DIRECTIONS` planes of `height·width` keys: `keys[d·N + p]`.
    keys: Vec<u16>,
    /// Edge ids sorted by (key, id); the missing edges sit at the end.
    order: Vec<u32>,
    /// `starts[k]..starts[k + 1]` is the range of `order` with key `k`.
    starts: Vec<u32>,
    max_key: u16,
    /// Edge ids selected by [`GridGraph::retain_sorted`], before sorting.
    scratch: Vec<u32>,
}

impl GridGraph {
    /// Builds the graph of a `height × width` image given as 1 or 3 planes
    /// (each `height·width` values, row-major).
    ///
    /// # Panics
    /// When the planes do not have `height·width` values or `4·height·width`
    /// does not fit `u32` (callers validate image sizes first).
    pub fn build(&mut self, planes: &[&[f32]], height: usize, width: usize) {
        let n = height * width;
        assert!(planes.iter().all(|p| p.len() == n), "plane size");
        assert!(n.checked_mul(DIRECTIONS).is_some_and(|m| m <= u32::MAX as usize), "image too large");
        self.width = width;
        self.height = height;
        self.keys.resize(DIRECTIONS * n, 0);
        self.max_key = compute_keys(planes, height, width, &mut self.keys);
        self.sort();
    }

    /// Image width the graph was built for.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Largest key of an existing edge (0 for a 1×1 image).
    pub fn max_key(&self) -> u16 {
        self.max_key
    }

    /// The weight a key stands for, in grey levels.
    pub fn weight_of(key: u16) -> f32 {
        key as f32 * WEIGHT_STEP
    }

    /// Ids of the existing edges whose key is `key`, by increasing id.
    #[inline]
    pub fn bucket(&self, key: u16) -> &[u32] {
        let k = key as usize;
        &self.order[self.starts[k] as usize..self.starts[k + 1] as usize]
    }

    /// All existing edges, sorted by (key, id).
    pub fn sorted(&self) -> &[u32] {
        &self.order[..self.starts[self.max_key as usize + 1] as usize]
    }

    /// Replaces the sorted edges by those for which `keep(p, q)` holds, in
    /// the same order (key, then id), and returns them. [`bucket`] and
    /// [`sorted`] are meaningless afterwards.
    ///
    /// The selection scans edges by id (raster order, cache-friendly), then
    /// counting-sorts the survivors: much cheaper than walking the full
    /// sorted order when few edges survive.
    ///
    /// [`bucket`]: GridGraph::bucket
    /// [`sorted`]: GridGraph::sorted
    pub fn retain_sorted(&mut self, mut keep: impl FnMut(u32, u32) -> bool) -> &[u32] {
        let n = self.width * self.height;
        let ends = self.endpoint_table();
        let kept = &mut self.scratch;
        kept.clear();
        for p in 0..n {
            for d in 0..DIRECTIONS {
                if self.keys[d * n + p] != MISSING {
                    let e = (DIRECTIONS * p + d) as u32;
                    let (a, b) = ends.of(e);
                    if keep(a, b) {
                        kept.push(e);
                    }
                }
            }
        }
        let buckets = self.max_key as usize + 1;
        let starts = &mut self.starts;
        starts[..=buckets].fill(0);
        for &e in kept.iter() {
            starts[key_of(&self.keys, n, e) as usize + 1] += 1;
        }
        for i in 1..=buckets {
            starts[i] += starts[i - 1];
        }
        for &e in kept.iter() {
            let k = key_of(&self.keys, n, e) as usize;
            self.order[starts[k] as usize] = e;
            starts[k] += 1;
        }
        // Leave `sorted()` consistent: everything is now in one range.
        let m = kept.len();
        starts[..buckets].fill(0);
        starts[buckets] = m as u32;
        &self.order[..m]
    }

    /// The two pixels joined by edge `e`.
    #[inline]
    pub fn endpoints(&self, e: u32) -> (u32, u32) {
        self.endpoint_table().of(e)
    }

    /// The id-to-pixels table of this graph.
    pub fn endpoint_table(&self) -> Endpoints {
        Endpoints::new(self.width)
    }

    /// Key of edge `e` (`u16::MAX` for an edge that does not exist).
    pub fn key(&self, e: u32) -> u16 {
        key_of(&self.keys, self.width * self.height, e)
    }

    /// Stable counting sort of the edge ids by key.
    fn sort(&mut self) {
        let n = self.width * self.height;
        let missing = self.max_key as usize + 1; // bucket of missing edges
        let buckets = missing + 1;
        let planes: Vec<&[u16]> = self.keys.chunks(n).collect();
        let starts = &mut self.starts;
        starts.clear();
        starts.resize(buckets + 1, 0);
        for plane in &planes {
            for &k in plane.iter() {
                starts[(k as usize).min(missing) + 1] += 1;
            }
        }
        for i in 1..=buckets {
            starts[i] += starts[i - 1];
        }
        // `pos[k]` is the next free slot of bucket k: the scatter below
        // visits ids in increasing order, which makes the sort stable.
        let mut pos: Vec<u32> = starts[..buckets].to_vec();
        self.order.resize(DIRECTIONS * n, 0);
        let order = &mut self.order;
        for p in 0..n {
            for (d, plane) in planes.iter().enumerate() {
                let k = (plane[p] as usize).min(missing);
                order[pos[k] as usize] = (DIRECTIONS * p + d) as u32;
                pos[k] += 1;
            }
        }
    }
}

#[inline]
fn key_of(keys: &[u16], n: usize, e: u32) -> u16 {
    keys[(e as usize & 3) * n + (e as usize >> 2)]
}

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

/// Fills the key planes; returns the largest key of an existing edge.
fn compute_keys(planes: &[&[f32]], height: usize, width: usize, keys: &mut [u16]) -> u16 {
    let row = |(i, out): (usize, &mut [u16])| -> u16 {
        let (d, y) = (i / height, i % height);
        direction_row(planes, height, width, d, y, out)
    };
    if height * width >= PAR_MIN_PIXELS {
        keys.par_chunks_mut(width).enumerate().with_min_len(16).map(row).max()
    } else {
        keys.chunks_mut(width).enumerate().map(row).max()
    }
    .unwrap_or(0)
}

/// Keys of direction `d` for the pixels of row `y`; returns their maximum.
fn direction_row(planes: &[&[f32]], height: usize, width: usize, d: usize, y: usize, out: &mut [u16]) -> u16 {
    out.fill(MISSING);
    if y + 1 == height && d != 0 {
        return 0; // the last row has only rightward edges
    }
    if width == 1 && d != 2 {
        return 0; // a single column has only downward edges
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
        [g] => keys_grey(&g[a..a + len], &g[a + off..a + off + len], out),
        [r, g, b] => keys_rgb(
            [&r[a..a + len], &g[a..a + len], &b[a..a + len]],
            [&r[a + off..a + off + len], &g[a + off..a + off + len], &b[a + off..a + off + len]],
            out,
        ),
        _ => unreachable!("1 or 3 planes"),
    }
}

#[inline]
fn to_key(w: f32) -> u16 {
    // w <= 255·√3, so the key fits (checked at compile time above).
    (w * STEPS + 0.5) as u16
}

fn keys_grey(a: &[f32], b: &[f32], out: &mut [u16]) -> u16 {
    let mut max = 0;
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        let k = to_key((y - x).abs());
        *o = k;
        max = max.max(k);
    }
    max
}

fn keys_rgb(a: [&[f32]; 3], b: [&[f32]; 3], out: &mut [u16]) -> u16 {
    let mut max = 0;
    let n = out.len();
    let (ar, ag, ab) = (&a[0][..n], &a[1][..n], &a[2][..n]);
    let (br, bg, bb) = (&b[0][..n], &b[1][..n], &b[2][..n]);
    for i in 0..n {
        let (dr, dg, db) = (br[i] - ar[i], bg[i] - ag[i], bb[i] - ab[i]);
        let k = to_key((dr * dr + dg * dg + db * db).sqrt());
        out[i] = k;
        max = max.max(k);
    }
    max
}

#[cfg(test)]
mod tests {
    use super::*;

    fn graph_of(values: &[f32], h: usize, w: usize) -> GridGraph {
        let mut g = GridGraph::default();
        g.build(&[values], h, w);
        g
    }

    #[test]
    fn edge_count_and_endpoints_are_the_8_neighbourhood() {
        for &(h, w) in &[(1usize, 1usize), (1, 5), (4, 1), (3, 4), (5, 5)] {
            let g = graph_of(&vec![0.0; h * w], h, w);
            let edges = g.sorted();
            // Horizontal, vertical and two diagonal families.
            let want = h * (w - 1) + (h - 1) * w + 2 * (h - 1) * (w - 1);
            assert_eq!(edges.len(), want, "{h}x{w}");
            let mut pairs: Vec<(u32, u32)> = edges.iter().map(|&e| g.endpoints(e)).collect();
            for &(a, b) in &pairs {
                let (ay, ax) = (a as usize / w, a as usize % w);
                let (by, bx) = (b as usize / w, b as usize % w);
                assert!(b as usize >= a as usize && (b as usize) < h * w);
                assert!(ay.abs_diff(by) <= 1 && ax.abs_diff(bx) <= 1 && a != b, "{h}x{w}: {a}-{b}");
            }
            pairs.sort();
            pairs.dedup();
            assert_eq!(pairs.len(), want);
        }
    }

    #[test]
    fn sorted_by_key_then_id_and_keys_are_quantised_distances() {
        let (h, w) = (6, 7);
        let vals: Vec<f32> = (0..h * w).map(|i| ((i * 53 + 7) % 97) as f32 * 0.37).collect();
        let g = graph_of(&vals, h, w);
        let edges = g.sorted();
        for pair in edges.windows(2) {
            let (k0, k1) = (g.key(pair[0]), g.key(pair[1]));
            assert!(k0 < k1 || (k0 == k1 && pair[0] < pair[1]));
        }
        for &e in edges {
            let (a, b) = g.endpoints(e);
            let d = (vals[b as usize] - vals[a as usize]).abs();
            assert!((GridGraph::weight_of(g.key(e)) - d).abs() <= WEIGHT_STEP / 2.0 + 1e-4);
        }
        assert_eq!(g.max_key(), edges.iter().map(|&e| g.key(e)).max().unwrap());
    }

    #[test]
    fn rgb_weight_is_euclidean() {
        let r = [0.0f32, 3.0];
        let gr = [0.0f32, 4.0];
        let b = [10.0f32, 10.0];
        let mut g = GridGraph::default();
        g.build(&[&r, &gr, &b], 1, 2);
        assert_eq!(g.sorted().len(), 1);
        assert_eq!(GridGraph::weight_of(g.key(g.sorted()[0])), 5.0);
    }

    #[test]
    fn parallel_build_matches_serial() {
        let (h, w) = (260, 300);
        let vals: Vec<f32> = (0..h * w).map(|i| ((i * 7919) % 251) as f32).collect();
        let a = graph_of(&vals, h, w);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let b = pool.install(|| graph_of(&vals, h, w));
        assert_eq!(a.sorted(), b.sorted());
        assert_eq!(a.max_key(), b.max_key());
    }
}
