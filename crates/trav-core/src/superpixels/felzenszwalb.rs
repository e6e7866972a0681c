//! Felzenszwalb–Huttenlocher graph-based segmentation (IJCV 2004).
//!
//! The superpixels of the generative traversability model (Sapienza &
//! Camilleri, §2.2: σ = 0.5, k = 100, min = 100 on 160×120 frames).
//!
//! # Algorithm as implemented
//!
//! 1. **Smoothing.** Each channel, in `f64`, is smoothed with a Gaussian of
//!    standard deviation σ ([`crate::gaussian`]: radius `floor(4σ + 0.5)`,
//!    `reflect` borders, scipy's conventions; σ = 0 smooths nothing). With
//!    `grey`, or a 1-channel image, the single channel is the luma
//!    `Y = 0.299 R + 0.587 G + 0.114 B` (not rounded), smoothed.
//! 2. **Graph.** The 8-neighbour grid graph; the weight of an edge is the
//!    Euclidean distance of the smoothed RGB values (0–255 scale), or the
//!    absolute difference of the smoothed luma, rounded to a multiple of
//!    1/65536 grey level ([`grid_graph`](super::grid_graph)).
//! 3. **Order.** Edges by non-decreasing weight, ties by edge index
//!    `4·(y·W + x) + d`, `d` = right, down-left, down, down-right (stable
//!    integer sorts, [`edge_order`](super::edge_order)).
//! 4. **Merging** (the paper's Algorithm 1). For each edge `(a, b)` of
//!    weight `w` in that order, with `C1 ∋ a`, `C2 ∋ b`, `C1 ≠ C2`: merge
//!    when `w ≤ min(Int(C1) + k/|C1|, Int(C2) + k/|C2|)`; `Int` of the union
//!    is `w` (the largest weight of its minimum spanning tree, since edges
//!    come in non-decreasing order).
//! 5. **Minimum size.** The same sorted edges once more: merge the two
//!    components of any edge when either has fewer than `min_size` pixels
//!    (visiting only the edges that can still do so, which the merge step
//!    records).
//!    Afterwards no region is smaller than `min_size`, unless the whole
//!    image is (then it is one region).
//! 6. **Labels.** Regions numbered 0, 1, … in raster order of their first
//!    pixel. Each region is 8-connected: it is a union of graph edges.
//!
//! The output is a pure function of the image and the parameters: the
//! parallel steps (smoothing and weights row by row, bucketing by id range,
//! buckets sorted ahead of the merge by a helper thread) produce the same
//! data whatever the split and whichever thread sorts a bucket, and the
//! merging is sequential, so the number of threads never changes a label.

use super::edge_order::{EdgeOrder, Run, SortedRun};
use super::grid_graph::{Endpoints, GridGraph, MAX_KEY, PAR_MIN_PIXELS, WEIGHT_STEP};
use super::union_find::{DisjointSets, Forest};
use crate::error::{require_positive, Result, TravError};
use crate::fallible::{try_reserve, try_zeroed};
use crate::gaussian::GaussianKernel;
use crate::image::ImageU8;
use std::mem::MaybeUninit;
use std::time::Instant;

/// Largest image handled: edge ids `4·(H·W)` must fit 32 bits.
pub const MAX_PIXELS: usize = (u32::MAX / 4) as usize;

/// Parameters of [`felzenszwalb`]; the defaults are the generative model's
/// (σ = 0.5, k = 100, min = 100, colour).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FelzenszwalbParams {
    /// Standard deviation of the Gaussian pre-smoothing, pixels; `0` smooths
    /// nothing. Finite, in `[0, gaussian::MAX_SIGMA]`.
    pub sigma: f64,
    /// Scale of the threshold function `τ(C) = k / |C|`, in grey levels
    /// (0–255 scale). Finite and > 0; larger gives larger regions.
    pub k: f64,
    /// Regions smaller than this are merged into a neighbour; 0 or 1
    /// disables the pass.
    pub min_size: usize,
    /// Segment the luma instead of the colour (the generative model's
    /// authors do); 1-channel images are always grey.
    pub grey: bool,
}

impl Default for FelzenszwalbParams {
    fn default() -> Self {
        Self { sigma: 0.5, k: 100.0, min_size: 100, grey: false }
    }
}

impl FelzenszwalbParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`TravError::InvalidParameter`] naming `sigma` or `k`.
    pub fn validate(&self) -> Result<()> {
        GaussianKernel::new(self.sigma)?;
        require_positive("k", self.k)
    }
}

/// Segments `image` into regions; returns the `H×W` row-major label map
/// (labels contiguous from 0 in raster order of first appearance).
///
/// # Errors
/// [`TravError::InvalidParameter`] for a bad parameter;
/// [`TravError::InvalidShape`] for an image over [`MAX_PIXELS`];
/// [`TravError::OutOfMemory`] when the image is too large for the memory
/// available (the working buffers take about 75 bytes a pixel).
pub fn felzenszwalb(image: ImageU8<'_>, params: &FelzenszwalbParams) -> Result<Vec<i32>> {
    let mut labels = try_zeroed("felzenszwalb: the labels", image.len())?;
    felzenszwalb_into(image, params, &mut labels)?;
    Ok(labels)
}

/// [`felzenszwalb`] writing into a caller's buffer of `H·W` labels; returns
/// the number of regions.
///
/// # Errors
/// As [`felzenszwalb`], and [`TravError::InvalidShape`] when `labels` does
/// not hold exactly `H·W` values.
pub fn felzenszwalb_into(image: ImageU8<'_>, params: &FelzenszwalbParams, labels: &mut [i32]) -> Result<usize> {
    Felzenszwalb::new(*params)?.segment_into(image, labels)
}

/// A Felzenszwalb segmenter that keeps its working buffers between images,
/// for video: after the first frame of a size, segmenting allocates nothing.
#[derive(Debug, Clone)]
pub struct Felzenszwalb {
    params: FelzenszwalbParams,
    kernel: GaussianKernel,
    graph: GridGraph,
    /// The regions; each one's value is its threshold (see [`threshold`]).
    sets: DisjointSets,
    /// Edges in visiting order.
    order: EdgeOrder,
    /// Edges the minimum-size pass may merge along, in visiting order.
    rejected: EdgeList,
    /// Whether threads have paid off lately.
    threading: ThreadChoice,
    /// Pixels of the largest image segmented: the buffers are sized for it.
    sized_for: usize,
}

/// A kept segmenter's size is the pixels its buffers are sized for (about
/// 75 bytes each).
impl crate::kept::Keep for Felzenszwalb {
    fn size(&self) -> usize {
        self.sized_for
    }
}

/// Chooses between one thread and the pool for images large enough for
/// the parallel steps, by timing: each mode's recent time per pixel is kept
/// (an average weighting the latest run by half), the faster mode is used,
/// and every `EXPLORE`-th call uses the other one, so that the choice
/// follows a changing load. Only speed depends on it, never a label.
#[derive(Debug, Clone, Default)]
struct ThreadChoice {
    /// Seconds per pixel, one thread and pool; 0 until measured.
    time: [f64; 2],
    calls: u32,
}

impl ThreadChoice {
    const EXPLORE: u32 = 16;

    /// True to run on the pool this time.
    fn pick_parallel(&mut self) -> bool {
        self.calls = self.calls.wrapping_add(1);
        let [one, pool] = self.time;
        if pool == 0.0 || one == 0.0 {
            return pool == 0.0; // the pool first, then one thread
        }
        let faster = pool <= one;
        if self.calls % Self::EXPLORE == 0 {
            !faster
        } else {
            faster
        }
    }

    fn record(&mut self, parallel: bool, seconds_per_pixel: f64) {
        let t = &mut self.time[parallel as usize];
        *t = if *t == 0.0 { seconds_per_pixel } else { 0.5 * (*t + seconds_per_pixel) };
    }
}

impl Felzenszwalb {
    /// A segmenter with validated parameters.
    ///
    /// # Errors
    /// As [`FelzenszwalbParams::validate`].
    pub fn new(params: FelzenszwalbParams) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            kernel: GaussianKernel::new(params.sigma)?,
            graph: GridGraph::default(),
            sets: DisjointSets::default(),
            order: EdgeOrder::default(),
            rejected: EdgeList::default(),
            threading: ThreadChoice::default(),
            sized_for: 0,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &FelzenszwalbParams {
        &self.params
    }

    /// Changes the parameters, keeping the buffers.
    ///
    /// # Errors
    /// As [`FelzenszwalbParams::validate`]; the segmenter is unchanged then.
    pub fn set_params(&mut self, params: FelzenszwalbParams) -> Result<()> {
        if params != self.params {
            params.validate()?;
            self.kernel = GaussianKernel::new(params.sigma)?;
            self.params = params;
        }
        Ok(())
    }

    /// Segments `image` into `labels` (`H·W` values); returns the number of
    /// regions. See the [module documentation](self) for the algorithm.
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] when `labels` has the wrong length or the
    /// image exceeds [`MAX_PIXELS`]; [`TravError::OutOfMemory`] when the
    /// working buffers cannot be allocated (the segmenter stays usable).
    pub fn segment_into(&mut self, image: ImageU8<'_>, labels: &mut [i32]) -> Result<usize> {
        let (h, w, n) = (image.height(), image.width(), image.len());
        if n > MAX_PIXELS {
            return Err(TravError::shape("image", format!("at most {MAX_PIXELS} pixels"), format!("{h}x{w}")));
        }
        if labels.len() != n {
            return Err(TravError::shape("labels", format!("{n} values for {h}x{w}"), labels.len()));
        }
        self.sized_for = self.sized_for.max(n);
        let threads = rayon::current_num_threads();
        if n < PAR_MIN_PIXELS || threads < 2 {
            return self.segment_checked(image, labels, 1);
        }
        // Threads pay only when the cores are free: on a loaded machine a
        // descheduled worker stalls the steps that wait for it. So the
        // segmenter times itself and uses whichever of one thread and the
        // pool has been faster (see `ThreadChoice`); the labels are the same
        // either way.
        let parallel = self.threading.pick_parallel();
        let start = Instant::now();
        let regions = if !parallel {
            self.segment_checked(image, labels, 1)
        } else if rayon::current_thread_index().is_none() {
            // From outside a rayon pool, the whole run moves to one of its
            // threads: one hand-over instead of one per parallel step (each
            // a sleep and a wake-up of the calling thread).
            rayon::scope(|_| self.segment_checked(image, labels, threads))
        } else {
            self.segment_checked(image, labels, threads)
        }?;
        self.threading.record(parallel, start.elapsed().as_secs_f64() / n as f64);
        Ok(regions)
    }

    /// [`segment_into`](Felzenszwalb::segment_into) once the shapes are
    /// checked, on at most `threads` threads.
    fn segment_checked(&mut self, image: ImageU8<'_>, labels: &mut [i32], threads: usize) -> Result<usize> {
        self.build_graph(image, threads)?;
        let graph = &self.graph;
        self.order.fill_with(graph.keys(), graph.edge_count(), graph.max_key(), threads)?;
        self.merge(threads)?;
        self.enforce_min_size();
        Ok(self.sets.write_labels(labels))
    }

    /// The graph of `image`: its 1 or 3 channels as `f64`, smoothed, row by
    /// row.
    #[inline(never)]
    fn build_graph(&mut self, image: ImageU8<'_>, threads: usize) -> Result<()> {
        let (h, w) = (image.height(), image.width());
        let data = image.data();
        let grey = self.params.grey || !image.is_rgb();
        let channels = if grey { 1 } else { 3 };
        let input = |y: usize, raw: &mut [f64]| {
            if !image.is_rgb() {
                for (o, &v) in raw.iter_mut().zip(&data[y * w..(y + 1) * w]) {
                    *o = v as f64;
                }
            } else if grey {
                for (o, px) in raw.iter_mut().zip(data[3 * y * w..3 * (y + 1) * w].chunks_exact(3)) {
                    *o = 0.299 * px[0] as f64 + 0.587 * px[1] as f64 + 0.114 * px[2] as f64;
                }
            } else {
                let (r, rest) = raw.split_at_mut(w);
                let (g, b) = rest.split_at_mut(w);
                for (x, px) in data[3 * y * w..3 * (y + 1) * w].chunks_exact(3).enumerate() {
                    r[x] = px[0] as f64;
                    g[x] = px[1] as f64;
                    b[x] = px[2] as f64;
                }
            }
        };
        self.graph.build_with(h, w, channels, &self.kernel, input, threads)
    }

    /// Algorithm 1 of the paper over the sorted edges. Records, in order,
    /// the edges the minimum-size pass may need (see `enforce_min_size`).
    #[inline(never)] // one call per image; keeps profiles readable
    fn merge(&mut self, threads: usize) -> Result<()> {
        // Thresholds in key units: w ≤ Int + k/|C|  ⇔  key ≤ Int_key + (k/step)/|C|.
        // A singleton's is Int = 0 plus k/1.
        let k = self.params.k / WEIGHT_STEP;
        let min = self.min_size();
        let graph = &self.graph;
        self.sets.reset(graph.width() * graph.height(), threshold(0, 1, k))?;
        // The order holds the ids of the graph's edges (ids below
        // `id_limit` whose key is not MISSING), and the ends of each are
        // pixels, elements of `sets`: the merge loop relies on it.
        assert_eq!(graph.id_limit() as usize, 4 * self.sets.len(), "graph and sets disagree");
        let order = &mut self.order;
        let mut sets = self.sets.forest();
        let rejected = &mut self.rejected;
        // Each edge is recorded at most once (and one more slot is written).
        rejected.clear(graph.edge_count() + 1)?;
        let ends = graph.endpoint_table();
        let mut visited = Ok(());
        rejected.append(|slots, mut n| {
            visited = order.for_each_run_with(
                |run| {
                    n = match run {
                        Run::Packed(edges) => merge_run(&mut sets, ends, edges, k, min, slots, n),
                        Run::Bucket(b) => merge_run(&mut sets, ends, b, k, min, slots, n),
                    }
                },
                threads,
            );
            n
        });
        visited
    }

    /// `min_size` as the comparison uses it; 0 when the pass is off.
    fn min_size(&self) -> u32 {
        match self.params.min_size {
            0 | 1 => 0,
            m => m.min(u32::MAX as usize) as u32,
        }
    }

    /// The minimum-size pass over the same sorted edges: merge the two
    /// components of an edge when either has fewer than `min_size` pixels.
    ///
    /// Only the edges `merge` rejected with a small component on either
    /// side are visited, in their recorded (sorted) order. Every other edge
    /// is a no-op here: edges inside a component when the merge pass
    /// reached them (or merged by it) stay inside one, and components that
    /// were both large enough when an edge was rejected stay so, since
    /// components only grow.
    #[inline(never)]
    fn enforce_min_size(&mut self) {
        let min = self.min_size();
        if min == 0 {
            return;
        }
        let ends = self.graph.endpoint_table();
        let mut sets = self.sets.forest();
        let run = IdRun(self.rejected.as_slice());
        for_each_unjoined(&mut sets, ends, run, (), |sets, _, e, ()| {
            let (a, b) = ends.of(e);
            // SAFETY: `rejected` holds edges of the order (see `merge`),
            // whose ends are pixels.
            let (ra, rb) = unsafe { (sets.find_unchecked(a), sets.find_unchecked(b)) };
            let (ca, cb) = (sets.record(ra), sets.record(rb));
            let merge = (ra != rb) & (ca.size.min(cb.size) < min);
            // The union's threshold is no longer used.
            sets.union_if(merge, ra, rb, ca, cb, 0);
        });
    }
}

/// Edge ids appended without a branch on whether to append.
#[derive(Debug, Clone, Default)]
struct EdgeList {
    ids: Vec<u32>,
}

impl EdgeList {
    /// Empties the list and makes room for `capacity` ids.
    fn clear(&mut self, capacity: usize) -> Result<()> {
        self.ids.clear();
        try_reserve("felzenszwalb: the edges of the minimum-size pass", &mut self.ids, capacity)
    }

    /// Appends ids with `f`, which gets the free slots and the number of
    /// ids it has appended so far and returns the new number (a plain
    /// `usize`, which a hot loop keeps in a register).
    #[inline(always)]
    fn append(&mut self, f: impl FnOnce(&mut [MaybeUninit<u32>], usize) -> usize) {
        let spare = self.ids.spare_capacity_mut();
        let n = f(spare, 0);
        assert!(n <= spare.len(), "EdgeList: appended beyond the free slots");
        // SAFETY: `f` wrote the first `n` free slots (push_if writes a slot
        // before counting it), and they are allocated.
        unsafe { self.ids.set_len(self.ids.len() + n) };
    }

    fn as_slice(&self) -> &[u32] {
        &self.ids
    }
}

/// Writes `e` to the free slot `slots[n]` and counts it if `cond`.
///
/// # Panics
/// When no slot is free.
#[inline(always)]
fn push_if(slots: &mut [MaybeUninit<u32>], n: usize, cond: bool, e: u32) -> usize {
    slots[n].write(e);
    n + cond as usize
}


/// The threshold `Int + k/|C|` (keys) of a region of `size` pixels whose
/// largest merged weight is `key`, rounded to `f32` (as scikit-image stores
/// it) and then down to an integer — an integer key `w` satisfies `w ≤ t`
/// exactly when `w ≤ floor(t)` — and capped at [`MAX_KEY`], which every key
/// satisfies.
#[inline(always)]
fn threshold(key: u32, size: u32, k: f64) -> u32 {
    let t = (key as f64 + k / size as f64) as f32 as f64;
    // t ≥ 0 (k > 0), possibly infinite, never NaN.
    let t = if t < MAX_KEY as f64 { t } else { MAX_KEY as f64 };
    // SAFETY: 0 ≤ t ≤ MAX_KEY < 2^32, so the truncation (floor, for t ≥ 0)
    // is representable.
    unsafe { t.to_int_unchecked::<u32>() }
}

/// Algorithm 1's step for each edge of one sorted run: merge the two
/// components when `w ≤ min(Int(C1) + k/|C1|, Int(C2) + k/|C2|)` (each
/// root's record holds its threshold, see [`threshold`]). Edges rejected
/// while a component on either side has fewer than `min` pixels are
/// recorded in the free `slots`, after the `n` recorded so far; returns
/// the new number.
#[inline(always)]
fn merge_run<R: SortedRun>(
    sets: &mut Forest<'_>,
    ends: Endpoints,
    run: R,
    k: f64,
    min: u32,
    slots: &mut [MaybeUninit<u32>],
    n: usize,
) -> usize {
    for_each_unjoined(sets, ends, run, n, |sets, key, e, n| {
        let (a, b) = ends.of(e);
        // SAFETY: the ends of an edge of the graph are pixels (see `merge`).
        let (ra, rb) = unsafe { (sets.find_unchecked(a), sets.find_unchecked(b)) };
        let (ca, cb) = (sets.record(ra), sets.record(rb));
        // No branch on the outcome: the decisions are unpredictable, and a
        // mispredicted branch costs more than the arithmetic of both cases.
        let distinct = ra != rb;
        let merge = distinct & (key <= ca.value) & (key <= cb.value);
        let record = distinct & !merge & (ca.size.min(cb.size) < min);
        sets.union_if(merge, ra, rb, ca, cb, threshold(key, ca.size + cb.size, k));
        push_if(slots, n, record, e)
    })
}

/// Calls `step(sets, key, id, state)` for the edges of `run` in order,
/// except edges whose two ends are certainly in one set already, which no
/// union-find step could change; threads `state` through the calls and
/// returns it.
///
/// Each chunk of edges is first filtered, without branches, down to the
/// edges not already inside one region (about half of them in the merge
/// step, two thirds in the minimum-size pass): an edge whose ends are in
/// one region at the start of the chunk still is when it is reached, since
/// sets only grow. The filter's lookups are independent of each other, so
/// they overlap in memory, and they leave the words in cache for the
/// steps, which then run on the remaining edges only.
///
/// The ends of every edge of `run` must be elements of `sets` (the
/// filter reads their words without bounds checks).
#[inline(always)]
fn for_each_unjoined<R: SortedRun, S>(
    sets: &mut Forest<'_>,
    ends: Endpoints,
    run: R,
    mut state: S,
    mut step: impl FnMut(&mut Forest<'_>, u32, u32, S) -> S,
) -> S {
    const CHUNK: usize = 128;
    // A local view keeps the forest's fields in registers.
    let mut sets = sets.reborrow();
    let mut keys = [0u32; CHUNK];
    let mut ids = [0u32; CHUNK];
    let len = run.len();
    let mut start = 0;
    while start < len {
        let end = len.min(start + CHUNK);
        let mut m = 0;
        for i in start..end {
            let (key, e) = run.edge(i);
            let (a, b) = ends.of(e);
            keys[m] = key;
            ids[m] = e;
            // SAFETY: the ends of the run's edges are elements (the
            // caller's contract).
            m += !unsafe { sets.surely_joined_unchecked(a, b) } as usize;
        }
        for j in 0..m {
            state = step(&mut sets, keys[j], ids[j], state);
        }
        start = end;
    }
    state
}

/// Edge ids in a fixed order, as a [`SortedRun`] whose keys are all 0:
/// the edges the merge step recorded, for the minimum-size pass.
#[derive(Debug, Clone, Copy)]
struct IdRun<'a>(&'a [u32]);

impl SortedRun for IdRun<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.0.len()
    }

    #[inline(always)]
    fn edge(&self, i: usize) -> (u32, u32) {
        (0, self.0[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gaussian;
    use crate::labels::{check_label_map, Connectivity};

    fn params(sigma: f64, k: f64, min_size: usize) -> FelzenszwalbParams {
        FelzenszwalbParams { sigma, k, min_size, grey: false }
    }

    fn run(img: &[u8], h: usize, w: usize, c: usize, p: &FelzenszwalbParams) -> (Vec<i32>, usize) {
        let image = ImageU8::new(img, h, w, c).unwrap();
        let mut labels = vec![-1; h * w];
        let n = felzenszwalb_into(image, p, &mut labels).unwrap();
        (labels, n)
    }

    /// A textured test image: smooth gradients, blocks and hash noise.
    fn texture(h: usize, w: usize, seed: u32) -> Vec<u8> {
        let mut v = Vec::with_capacity(h * w * 3);
        for y in 0..h {
            for x in 0..w {
                let hash = ((x as u32).wrapping_mul(73_856_093) ^ (y as u32).wrapping_mul(19_349_663) ^ seed)
                    .wrapping_mul(2_654_435_761);
                let block = (((x / 9) + (y / 7)) % 3) as u32 * 70;
                for c in 0..3u32 {
                    let noise = (hash >> (8 * c)) & 31;
                    v.push(((block + noise + (x as u32 * (c + 1)) % 40) % 256) as u8);
                }
            }
        }
        v
    }

    /// Reference: the definition, written plainly. Edges in the paper's
    /// order (sorted by quantised weight, then id), a union-find without
    /// balancing, thresholds kept in f64 grey levels.
    fn reference(img: &[u8], h: usize, w: usize, p: &FelzenszwalbParams) -> Vec<i32> {
        let n = h * w;
        let kernel = GaussianKernel::new(p.sigma).unwrap();
        let mut planes: Vec<Vec<f64>> = (0..3).map(|c| (0..n).map(|i| img[3 * i + c] as f64).collect()).collect();
        let mut tmp = Vec::new();
        for pl in planes.iter_mut() {
            gaussian::blur_in_place(pl, h, w, &kernel, &mut tmp).unwrap();
        }
        let mut edges: Vec<(u32, usize, usize, usize)> = Vec::new(); // (key, id, a, b)
        for y in 0..h {
            for x in 0..w {
                let nbrs = [(1isize, 0isize), (-1, 1), (0, 1), (1, 1)];
                for (d, (dx, dy)) in nbrs.iter().enumerate() {
                    let (nx, ny) = (x as isize + dx, y as isize + dy);
                    if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                        continue;
                    }
                    let (a, b) = (y * w + x, ny as usize * w + nx as usize);
                    let df: Vec<f64> = planes.iter().map(|pl| pl[b] - pl[a]).collect();
                    let s = df[0] * df[0] + df[1] * df[1] + df[2] * df[2];
                    let key = (s.sqrt() * 65536.0 + 0.5) as u32;
                    edges.push((key, 4 * a + d, a, b));
                }
            }
        }
        edges.sort();
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &[usize], mut x: usize) -> usize {
            while parent[x] != x {
                x = parent[x];
            }
            x
        }
        let mut size = vec![1usize; n];
        let mut int = vec![0f64; n];
        for &(key, _, a, b) in &edges {
            let wgt = key as f64 / 65536.0;
            let (ra, rb) = (root(&parent, a), root(&parent, b));
            if ra != rb && wgt <= int[ra] + p.k / size[ra] as f64 && wgt <= int[rb] + p.k / size[rb] as f64 {
                parent[rb] = ra;
                size[ra] += size[rb];
                int[ra] = wgt;
            }
        }
        for &(_, _, a, b) in &edges {
            let (ra, rb) = (root(&parent, a), root(&parent, b));
            if ra != rb && (size[ra] < p.min_size || size[rb] < p.min_size) {
                parent[rb] = ra;
                size[ra] += size[rb];
            }
        }
        let mut out: Vec<i32> = (0..n).map(|i| root(&parent, i) as i32).collect();
        crate::labels::relabel_sequential(&mut out);
        out
    }

    #[test]
    fn two_flat_halves_hand_worked() {
        // 20×20, left half 0, right half 200. Smoothing (σ = 0.5) makes
        // columns 9 and 10 ramps (21.3 and 178.6): two 20-pixel strips that
        // k/|C| cannot absorb, so the merge pass leaves 4 regions; the
        // minimum-size pass then joins column 9 to the left (its cheapest
        // edge, weight 21.2·√3 < the 157·√3 across) and column 10 to the right.
        let (h, w) = (20, 20);
        let mut img = vec![0u8; h * w * 3];
        for y in 0..h {
            for x in 10..w {
                img[3 * (y * w + x)..3 * (y * w + x) + 3].fill(200);
            }
        }
        let col = |labels: &[i32], x: usize| -> Vec<i32> { (0..h).map(|y| labels[y * w + x]).collect() };
        let (labels, n) = run(&img, h, w, 3, &params(0.5, 100.0, 0));
        assert_eq!(n, 4);
        for (x, want) in [(0, 0), (8, 0), (9, 1), (10, 2), (11, 3), (19, 3)] {
            assert_eq!(col(&labels, x), vec![want; h], "column {x}");
        }
        let (labels, n) = run(&img, h, w, 3, &params(0.5, 100.0, 100));
        assert_eq!(n, 2);
        for x in 0..w {
            assert_eq!(col(&labels, x), vec![(x >= 10) as i32; h], "column {x}");
        }
        // Without smoothing there is no ramp: two regions straight away.
        let (labels, n) = run(&img, h, w, 3, &params(0.0, 100.0, 0));
        assert_eq!(n, 2);
        assert_eq!(labels, (0..h * w).map(|i| (i % w >= 10) as i32).collect::<Vec<_>>());
    }

    #[test]
    fn large_k_merges_everything_and_flat_image_is_one_region() {
        let (h, w) = (23, 31);
        let img = texture(h, w, 7);
        let (labels, n) = run(&img, h, w, 3, &params(0.5, 1e9, 0));
        assert_eq!(n, 1);
        assert!(labels.iter().all(|&l| l == 0));
        let flat = vec![90u8; h * w * 3];
        assert_eq!(run(&flat, h, w, 3, &params(0.5, 1e-6, 0)).1, 1);
    }

    #[test]
    fn matches_plain_reference_implementation() {
        for (seed, &(h, w, sigma, k, min)) in
            [
                (17usize, 23usize, 0.5, 100.0, 20usize),
                (30, 41, 0.8, 300.0, 50),
                (9, 64, 0.0, 20.0, 5),
                (40, 1, 0.5, 50.0, 3),
                (1, 37, 1.2, 80.0, 0),
                // Over PACKED_MAX edges: the bucketed order.
                (180, 200, 0.5, 100.0, 100),
            ]
                .iter()
                .enumerate()
        {
            let img = texture(h, w, seed as u32);
            let p = params(sigma, k, min);
            let (got, n) = run(&img, h, w, 3, &p);
            assert_eq!(got, reference(&img, h, w, &p), "{h}x{w} σ={sigma} k={k} min={min}");
            assert_eq!(n, crate::labels::count_labels(&got));
        }
    }

    #[test]
    fn regions_are_connected_contiguous_and_large_enough() {
        for &(h, w, min) in &[(60usize, 80usize, 100usize), (33, 47, 30), (120, 160, 100)] {
            let img = texture(h, w, 3);
            let (labels, n) = run(&img, h, w, 3, &params(0.5, 100.0, min));
            assert_eq!(check_label_map(&labels, h, w, Connectivity::Eight).unwrap(), n);
            let mut sizes = vec![0usize; n];
            for &l in &labels {
                sizes[l as usize] += 1;
            }
            assert!(n > 1, "{h}x{w}: the test image should give several regions");
            assert!(sizes.iter().all(|&s| s >= min), "{h}x{w}: sizes {sizes:?}");
        }
        // An image smaller than min_size is one region.
        let img = texture(5, 6, 1);
        assert_eq!(run(&img, 5, 6, 3, &params(0.5, 1.0, 31)).1, 1);
    }

    #[test]
    fn same_labels_whatever_the_thread_count() {
        // Every parallel step runs at both sizes: bands of rows, id ranges
        // of the bucketing and the pipelined bucket sort.
        for (h, w) in [(1030, 1024), (480, 640)] {
            let img = texture(h, w, 11);
            let p = FelzenszwalbParams::default();
            let want = run(&img, h, w, 3, &p).0;
            for threads in [1, 2, 3, 8] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let got = pool.install(|| run(&img, h, w, 3, &p).0);
                assert_eq!(got, want, "{h}x{w}, {threads} threads");
            }
        }
    }

    #[test]
    fn reused_segmenter_gives_the_same_labels_on_one_thread_or_the_pool() {
        // Over 2^17 pixels the segmenter alternates between one thread and
        // the pool as it times them: the labels must not change. The timing
        // record is set before each call, one thread faster on even calls and
        // the pool on odd ones, so that both modes run whatever the machine's
        // load (measured times made this test fail on a busy machine, where
        // the pool won every call that the test looked at).
        let (h, w) = (400, 360);
        let img = texture(h, w, 23);
        let p = FelzenszwalbParams::default();
        let want = run(&img, h, w, 3, &p).0;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let mut seg = Felzenszwalb::new(p).unwrap();
        let mut modes = [0; 2];
        for i in 0..2 * ThreadChoice::EXPLORE {
            seg.threading.time = if i % 2 == 0 { [1.0, 2.0] } else { [2.0, 1.0] };
            let parallel_next = seg.threading.clone().pick_parallel();
            modes[parallel_next as usize] += 1;
            let mut got = vec![0; h * w];
            pool.install(|| seg.segment_into(ImageU8::new(&img, h, w, 3).unwrap(), &mut got)).unwrap();
            assert_eq!(got, want, "call {i}");
            // Called from outside the pool too.
            seg.segment_into(ImageU8::new(&img, h, w, 3).unwrap(), &mut got).unwrap();
            assert_eq!(got, want, "call {i}, outside the pool");
        }
        assert!(modes[0] > 0 && modes[1] > 0, "both modes ran: {modes:?}");
    }

    #[test]
    fn grey_mode_segments_the_luma() {
        let (h, w) = (40, 50);
        let rgb = texture(h, w, 5);
        let luma: Vec<u8> = rgb
            .chunks(3)
            .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).round() as u8)
            .collect();
        // Grey input equals RGB input whose three channels are that grey.
        let grey3: Vec<u8> = luma.iter().flat_map(|&v| [v, v, v]).collect();
        let p = FelzenszwalbParams { grey: true, k: 60.0, min_size: 10, ..Default::default() };
        let a = run(&luma, h, w, 1, &p).0;
        let b = run(&grey3, h, w, 3, &p).0;
        assert_eq!(a, b);
        // `grey` is implied for 1-channel input.
        assert_eq!(run(&luma, h, w, 1, &FelzenszwalbParams { grey: false, ..p }).0, a);
        // Colour mode on the grey3 image sees √3 times the difference.
        let colour = run(&grey3, h, w, 3, &FelzenszwalbParams { grey: false, k: 60.0 * 3f64.sqrt(), ..p }).1;
        assert!(colour > 1);
    }

    #[test]
    fn segmenter_reuses_buffers_across_sizes() {
        let p = FelzenszwalbParams::default();
        let mut seg = Felzenszwalb::new(p).unwrap();
        for &(h, w) in &[(120usize, 160usize), (30, 20), (120, 160), (1, 1), (64, 64)] {
            let img = texture(h, w, (h * w) as u32);
            let mut a = vec![0; h * w];
            let n = seg.segment_into(ImageU8::new(&img, h, w, 3).unwrap(), &mut a).unwrap();
            let b = felzenszwalb(ImageU8::new(&img, h, w, 3).unwrap(), &p).unwrap();
            assert_eq!(a, b, "{h}x{w}");
            assert_eq!(n, crate::labels::count_labels(&b));
        }
    }

    #[test]
    fn bad_parameters_and_buffers_are_errors() {
        let img = vec![0u8; 12];
        let image = ImageU8::new(&img, 2, 2, 3).unwrap();
        for (p, name) in [
            (params(-0.5, 100.0, 0), "sigma"),
            (params(f64::NAN, 100.0, 0), "sigma"),
            (params(f64::INFINITY, 100.0, 0), "sigma"),
            (params(0.5, 0.0, 0), "k"),
            (params(0.5, -1.0, 0), "k"),
            (params(0.5, f64::NAN, 0), "k"),
            (params(0.5, f64::INFINITY, 0), "k"),
        ] {
            let e = felzenszwalb(image, &p).unwrap_err();
            assert!(e.to_string().starts_with(&format!("{name}: expected")), "{e}");
        }
        let e = felzenszwalb_into(image, &FelzenszwalbParams::default(), &mut [0; 3]).unwrap_err();
        assert!(e.to_string().starts_with("labels: expected 4 values"), "{e}");
    }
}
