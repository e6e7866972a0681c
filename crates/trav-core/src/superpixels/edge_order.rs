//! Visiting edges in non-decreasing key order, ties by edge id.
//!
//! The input is a slice of keys indexed by edge id, with [`HOLE`] where an
//! id has no edge; keys have at most 25 bits.
//!
//! A stable sort of `(key, id)` pairs that moves only 4 bytes per edge: a
//! counting sort on the coarse key (`key >> s`) scatters each edge into its
//! bucket as one `u32` holding the key's low `s` bits above the id; each
//! bucket is then finished, while it is in cache, by sorting those `u32`s,
//! whose numeric order is (low key bits, id). The visit order is therefore
//! exactly (key, id) — a pure function of the input. Holes go to a bucket
//! past the last, never visited, so that no step branches on them.
//!
//! For large inputs the counting sort runs on several threads, each over a
//! consecutive id range: each counts its range's buckets, the counts give
//! every range its own stretch of each bucket (in range order, which is id
//! order), and each range then scatters its edges there, into one shared
//! buffer. The buffer is byte for byte the one-thread result, so the number
//! of ranges (it follows the thread count) never changes the order.
//!
//! Small inputs (up to `PACKED_MAX` ids, which fit in cache) are instead
//! packed as `key << 32 | id` and sorted by a two-digit LSD radix sort:
//! no buckets, no per-bucket work, nothing unpredictable. Holes have the
//! largest high digit, so they sort last and are cut off.
//!
//! `s` is `min(10, 32 − id bits)`: 10 (coarse buckets of 1024 keys) for
//! images up to a million pixels, fewer — finer buckets — for larger ones,
//! down to 0 (each bucket one key) when ids need all 32 bits. The order is
//! the same whatever `s`.

use std::sync::atomic::{AtomicU8, Ordering};

use rayon::prelude::*;

use crate::error::Result;
use crate::fallible::{try_reserve, try_resize, try_resize_with};

/// What the order's buffers are called in an out-of-memory error.
const WHAT: &str = "felzenszwalb: the sorted edges";

/// Key of an id without an edge.
pub const HOLE: u32 = u32::MAX;

/// Keys have at most this many bits.
pub const KEY_BITS: u32 = 25;

/// Most low key bits kept in an item.
const MAX_SUB_BITS: u32 = 10;

/// Buckets up to this size are finished by a comparison sort.
const SMALL_BUCKET: usize = 32;

/// Buckets up to this size are finished by two 5-bit counting passes;
/// larger ones by one pass over all the low key bits (its 1024 counters
/// pay off only on large buckets).
const MEDIUM_BUCKET: usize = 1536;

/// Bits per digit of the two-pass bucket sort.
const DIGIT_BITS: u32 = 5;

/// Inputs with fewer ids (about 360×360 pixels' edges) are bucketed on
/// the calling thread; the video-sized frames of the generative model
/// (160×120) stay on one thread, with no synchronisation at all.
const PAR_MIN_SLOTS: usize = 1 << 19;

/// Inputs with at least this many ids (about 360×360 pixels) have their
/// buckets sorted on a second thread while the merge visits them.
const PIPELINE_MIN_SLOTS: usize = 1 << 19;

/// Most id ranges an input's counting sort is split into.
const MAX_RANGES: usize = 4;

/// Inputs with at most this many ids are sorted packed (see the module
/// documentation): 2 × 8 bytes each stay within the L2 cache.
pub const PACKED_MAX: usize = 1 << 17;

/// Bits of the packed sort's low key digit (the high digit has the rest).
/// Its scatter writes to 2^10 places at once, whose cache lines mostly stay
/// in the L1 cache: at 160x120 the sort took 20% less time than with the
/// two 13-bit digits it had before (9 bits measured the same, 8 and 11
/// slower).
const PACKED_LOW_BITS: u32 = 10;

/// How [`EdgeOrder::fill_as`] sorts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Packed pairs, LSD radix sort.
    Packed,
    /// Coarse buckets, counted and scattered in `ranges` id ranges at once.
    Buckets { ranges: usize },
}

/// The edges, bucketed by coarse key.
#[derive(Debug, Clone, Default)]
struct Buckets {
    /// `starts[c]..starts[c + 1]`: the items of coarse key `c`; bucket
    /// `buckets` holds the holes.
    starts: Vec<u32>,
    /// The items; only the first `len` are in use (the buffer never
    /// shrinks, so refilling it does not write it twice).
    items: Vec<u32>,
    len: usize,
    /// Per-range, per-bucket counts, then write positions, while filling.
    next: Vec<u32>,
    /// Size of the largest bucket of edges (holes excluded).
    largest: usize,
}

impl Buckets {
    fn piece(&self, c: usize) -> &[u32] {
        &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
    }

    /// Counts and scatters the edges of `keys` into `buckets` coarse
    /// buckets of `2^s` keys (and one for the holes), in `ranges`
    /// consecutive id ranges at once; returns how many edges (not holes)
    /// there are. Within each bucket the items are in id order, which the
    /// counting sorts in `sorted_bucket` rely on, whatever `ranges`.
    fn fill(&mut self, keys: &[u32], buckets: usize, s: u32, ranges: usize) -> Result<usize> {
        let slots = keys.len();
        let ranges = ranges.clamp(1, MAX_RANGES);
        let range = |r: usize| slots * r / ranges..slots * (r + 1) / ranges;
        // Holes (and only they) have keys beyond 25 bits: the clamp sends
        // them to the hole bucket without a branch.
        let bucket = |key: u32| ((key >> s) as usize).min(buckets);
        let width = buckets + 1;
        let next = &mut self.next;
        next.clear();
        try_resize(WHAT, next, ranges * width, 0)?;
        let count = |r: usize, counts: &mut [u32]| {
            assert_eq!(counts.len(), width, "bucket counts");
            for &key in &keys[range(r)] {
                // SAFETY: bucket(key) <= buckets < counts.len().
                unsafe { *counts.get_unchecked_mut(bucket(key)) += 1 };
            }
        };
        if ranges == 1 {
            count(0, next);
        } else {
            next.par_chunks_mut(width).enumerate().for_each(|(r, counts)| count(r, counts));
        }
        // Bucket c starts after every bucket before it; within it, range r
        // after the ranges before r. The counts become those positions.
        let starts = &mut self.starts;
        starts.clear();
        try_resize(WHAT, starts, buckets + 2, 0)?;
        let mut at = 0u32;
        let mut largest = 0;
        for c in 0..width {
            starts[c] = at;
            for r in 0..ranges {
                let n = next[r * width + c];
                next[r * width + c] = at;
                at += n;
            }
            if c < buckets {
                largest = largest.max((at - starts[c]) as usize);
            }
        }
        starts[width] = at;
        assert_eq!(at as usize, slots, "every id is counted");
        let filled = starts[buckets] as usize;
        if self.items.len() < slots {
            try_resize(WHAT, &mut self.items, slots, 0)?;
        }
        self.len = filled;
        self.largest = largest;
        let out = SharedOut { ptr: self.items.as_mut_ptr(), len: slots };
        let out = &out;
        let sub_mask = (1u32 << s) - 1;
        // With 32-bit ids there are no key bits in an item (s = 0, mask 0),
        // and the shift must stay below 32.
        let shift = (32 - s) & 31;
        let scatter = |r: usize, next: &mut [u32]| {
            assert_eq!(next.len(), width, "bucket positions");
            let ids = range(r);
            let first = ids.start;
            for (i, &key) in keys[ids].iter().enumerate() {
                let c = bucket(key);
                // SAFETY: c <= buckets < next.len(); next[c] starts at this
                // range's first position in bucket c and is bumped once per
                // id of the range in the bucket (counted above), so it stays
                // within the range's own stretch of the bucket, below
                // `slots`: no other range writes there, and nothing reads
                // the buffer until every range is done.
                unsafe {
                    let at = next.get_unchecked_mut(c);
                    out.write(*at as usize, ((key & sub_mask) << shift) | (first + i) as u32);
                    *at += 1;
                }
            }
        };
        if ranges == 1 {
            scatter(0, next);
        } else {
            next.par_chunks_mut(width).enumerate().for_each(|(r, next)| scatter(r, next));
        }
        Ok(filled)
    }
}

/// The bucketed order of a set of edges; buffers are reused.
#[derive(Debug, Clone, Default)]
pub struct EdgeOrder {
    /// Packed mode: the sorted `key << 32 | id`, holes cut off.
    packed: Vec<u64>,
    packed_tmp: Vec<u64>,
    packed_counts: Vec<u32>,
    packed_mode: bool,
    packed_len: usize,
    bucketed: Buckets,
    buckets: usize,
    /// Scratch of the bucket sorts of the sequential visit.
    sorted: Vec<u32>,
    /// Radix-sort ping-pong buffer.
    spare: Vec<u32>,
    /// `s`: low key bits kept in an item (`0..=MAX_SUB_BITS`).
    sub_bits: u32,
    /// Ids of the current fill.
    slots: usize,
    /// Pipelined visit: every bucket sorted, back to back, where it lies
    /// in `bucketed`.
    out: Vec<u32>,
    /// Each bucket's state in the pipelined visit.
    state: BucketStates,
    /// The visitor's scratch for buckets it sorts itself.
    own: Vec<u32>,
    own_spare: Vec<u32>,
}

impl EdgeOrder {
    /// Orders the edges of `keys` (indexed by id, [`HOLE`] for none):
    /// `count` of them, keys `<= max_key`.
    ///
    /// # Errors
    /// [`crate::TravError::OutOfMemory`] when the buffers cannot be
    /// allocated (4 bytes an id, and the buckets' counts); the order is
    /// then empty.
    ///
    /// # Panics
    /// When `keys` holds a different number of edges than `count`, a key
    /// beyond 25 bits other than [`HOLE`], or more than `u32::MAX` ids.
    #[inline(never)]
    pub fn fill(&mut self, keys: &[u32], count: usize, max_key: u32) -> Result<()> {
        self.fill_with(keys, count, max_key, rayon::current_num_threads())
    }

    /// [`fill`](EdgeOrder::fill) using at most `threads` threads; the order
    /// is the same whatever `threads`.
    ///
    /// # Errors
    /// As [`fill`](EdgeOrder::fill).
    pub fn fill_with(&mut self, keys: &[u32], count: usize, max_key: u32, threads: usize) -> Result<()> {
        let mode = if keys.len() <= PACKED_MAX {
            Mode::Packed
        } else if keys.len() >= PAR_MIN_SLOTS {
            Mode::Buckets { ranges: threads.clamp(1, MAX_RANGES) }
        } else {
            Mode::Buckets { ranges: 1 }
        };
        self.fill_as(keys, count, max_key, mode)
    }

    /// [`fill`](EdgeOrder::fill) in the mode asked for (tests use all).
    fn fill_as(&mut self, keys: &[u32], count: usize, max_key: u32, mode: Mode) -> Result<()> {
        assert!(max_key < 1 << KEY_BITS, "keys have at most {KEY_BITS} bits");
        assert!(keys.len() <= u32::MAX as usize, "ids must fit 32 bits");
        self.slots = keys.len();
        // Empty until filled, so that a fill that fails leaves an order
        // that visits nothing.
        self.packed_mode = true;
        self.packed_len = 0;
        if mode == Mode::Packed {
            return self.fill_packed(keys, count, max_key);
        }
        let id_bits = u32::BITS - (keys.len() as u32).saturating_sub(1).leading_zeros();
        self.sub_bits = MAX_SUB_BITS.min(32 - id_bits);
        let s = self.sub_bits;
        self.buckets = (max_key >> s) as usize + 1;
        let ranges = match mode {
            Mode::Buckets { ranges } => ranges,
            Mode::Packed => unreachable!("packed mode returned above"),
        };
        let filled = self.bucketed.fill(keys, self.buckets, s, ranges)?;
        assert_eq!(filled, count, "edge count");
        self.packed_mode = false;
        Ok(())
    }

    /// Sorts the edges, packed, by (key, id) with a stable two-digit LSD
    /// radix sort on the key: the keys are read once to count both digits
    /// and once more, in id order, to scatter by the low digit.
    ///
    /// The low digit is narrow ([`PACKED_LOW_BITS`]), so that its scatter
    /// writes to few enough places to stay mostly in the L1 cache; the high
    /// digit takes the remaining bits up to `max_key`, with one more value,
    /// past every key's, for the holes. Keys are concentrated at small weights,
    /// so the high digit's scatter writes to few places too.
    fn fill_packed(&mut self, keys: &[u32], count: usize, max_key: u32) -> Result<()> {
        const LO: u32 = PACKED_LOW_BITS;
        const LO_MASK: u32 = (1 << LO) - 1;
        // Keys are at most `max_key`; holes, and only they, are beyond.
        let holes = (max_key >> LO) as usize + 1;
        let high_of = |key: u32| ((key >> LO) as usize).min(holes);
        let counts = &mut self.packed_counts;
        counts.clear();
        // Room for any `max_key`, so that frames of one size allocate once.
        counts.reserve((1 << LO) + (1 << (KEY_BITS - LO)) + 1);
        counts.resize((1 << LO) + holes + 1, 0);
        let (low, high) = counts.split_at_mut(1 << LO);
        for &key in keys {
            low[(key & LO_MASK) as usize] += 1;
            high[high_of(key)] += 1;
        }
        let edges = keys.len() - high[holes] as usize;
        assert_eq!(edges, count, "edge count");
        for c in [&mut *low, &mut *high] {
            let mut at = 0;
            for v in c.iter_mut() {
                let here = *v;
                *v = at;
                at += here;
            }
        }
        try_resize(WHAT, &mut self.packed, keys.len(), 0)?;
        try_resize(WHAT, &mut self.packed_tmp, keys.len(), 0)?;
        let tmp = &mut self.packed_tmp[..keys.len()];
        for (id, &key) in keys.iter().enumerate() {
            let d = (key & LO_MASK) as usize;
            tmp[low[d] as usize] = ((key as u64) << 32) | id as u64;
            low[d] += 1;
        }
        let out = &mut self.packed[..keys.len()];
        for &e in tmp.iter() {
            let d = high_of((e >> 32) as u32);
            out[high[d] as usize] = e;
            high[d] += 1;
        }
        self.packed_len = edges;
        Ok(())
    }

    /// Number of edges held.
    pub fn len(&self) -> usize {
        if self.packed_mode {
            return self.packed_len;
        }
        self.bucketed.len
    }

    /// True when no edge is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Calls `f` with each run of edges in turn: visiting the runs' edges
    /// in order visits every edge in (key, id) order. A run is all edges in
    /// packed mode, else one non-empty coarse bucket, sorted just before.
    ///
    /// For inputs of at least `PIPELINE_MIN_SLOTS` ids, on a pool of two
    /// or more threads, the buckets are sorted on another thread, ahead of
    /// `f` (see the private `EdgeOrder::pipelined`); the runs are the
    /// same either way.
    ///
    /// # Errors
    /// [`crate::TravError::OutOfMemory`] when the scratch of the bucket
    /// sorts (up to the largest bucket's size) cannot be allocated; `f` has
    /// not been called then.
    #[inline]
    pub fn for_each_run(&mut self, f: impl FnMut(Run<'_>) + Send) -> Result<()> {
        self.for_each_run_with(f, rayon::current_num_threads())
    }

    /// [`for_each_run`](EdgeOrder::for_each_run) using at most `threads`
    /// threads (the pipeline needs two); the runs are the same whatever
    /// `threads`.
    ///
    /// # Errors
    /// As [`for_each_run`](EdgeOrder::for_each_run).
    pub fn for_each_run_with(&mut self, f: impl FnMut(Run<'_>) + Send, threads: usize) -> Result<()> {
        let pipeline = !self.packed_mode && self.slots >= PIPELINE_MIN_SLOTS && threads >= 2;
        self.for_each_run_as(f, pipeline)
    }

    /// [`for_each_run`](EdgeOrder::for_each_run), pipelined or not (tests use both).
    fn for_each_run_as(&mut self, mut f: impl FnMut(Run<'_>) + Send, pipeline: bool) -> Result<()> {
        if self.packed_mode {
            if self.packed_len > 0 {
                f(Run::Packed(PackedRun { items: &self.packed[..self.packed_len] }));
            }
            return Ok(());
        }
        if pipeline {
            return self.pipelined(f);
        }
        // The bucket sorts' scratch, sized once for the largest bucket that
        // needs it (as `sort_in_place` would grow it).
        let largest = self.bucketed.largest;
        if self.sub_bits != 0 && largest > SMALL_BUCKET && self.sorted.len() < largest {
            try_resize(WHAT, &mut self.sorted, largest, 0)?;
        }
        for c in 0..self.buckets {
            if let Some(bucket) = self.sorted_bucket(c) {
                f(Run::Bucket(bucket));
            }
        }
        Ok(())
    }

    /// Buckets sorted by a helper thread ahead of `f`, which visits them on
    /// the calling thread.
    ///
    /// Each bucket is sorted by whichever thread claims it first (an atomic
    /// compare-exchange on its state): the helper walks the buckets in
    /// order, sorting each one it claims into its place in one output
    /// buffer (buckets back to back) and then marking it done with a
    /// release store. The visitor, reaching bucket `c`, uses the helper's
    /// result if marked done (acquire); claims and sorts the bucket itself,
    /// into its own scratch, if the helper has not claimed it; and when the
    /// helper is sorting it just then, waits briefly and else sorts its own
    /// copy (the helper's is then never read). A descheduled helper (the
    /// machine is shared) therefore never stalls the visitor, and on a pool
    /// of one thread the visitor simply sorts everything. Every bucket is
    /// sorted exactly as in the sequential visit, so the runs are identical.
    fn pipelined(&mut self, mut f: impl FnMut(Run<'_>) + Send) -> Result<()> {
        const FREE: u8 = 0;
        const HELPER: u8 = 1;
        const DONE: u8 = 2;
        const VISITOR: u8 = 3;
        let s = self.sub_bits;
        let buckets = self.buckets;
        let bucketed = &self.bucketed;
        let total = bucketed.len;
        // Each bucket goes where it lies in `bucketed` (holes come last).
        let offsets = &bucketed.starts[..=buckets];
        assert_eq!(offsets[buckets] as usize, total, "bucket sizes");
        if self.out.len() < total {
            try_resize(WHAT, &mut self.out, total, 0)?;
        }
        // Room for the visitor to sort any bucket itself.
        let own_room = bucketed.largest.saturating_sub(self.own.len());
        try_reserve(WHAT, &mut self.own, own_room)?;
        let state = &mut self.state.0;
        state.clear();
        try_resize_with(WHAT, state, buckets, || AtomicU8::new(FREE))?;
        let state = &self.state.0[..];
        let out = SharedOut { ptr: self.out.as_mut_ptr(), len: total };
        let out = &out;
        let spare = &mut self.spare;
        let (own, own_spare) = (&mut self.own, &mut self.own_spare);
        let claim = |c: usize, by: u8| state[c].compare_exchange(FREE, by, Ordering::Acquire, Ordering::Relaxed).is_ok();
        let helper = move || {
            for c in 0..buckets {
                let (lo, hi) = (offsets[c] as usize, offsets[c + 1] as usize);
                if lo == hi || !claim(c, HELPER) {
                    continue;
                }
                // SAFETY: buckets occupy disjoint ranges of the buffer
                // (offsets are non-decreasing, at most `total`); this
                // thread alone writes bucket c's (it claimed it), and the
                // visitor reads them only once they are marked done, which
                // is stored after the last write.
                let dst = unsafe { out.range_mut(lo, hi) };
                sort_bucket_into(bucketed.piece(c), s, dst, spare);
                state[c].store(DONE, Ordering::Release);
            }
        };
        let visitor = move || {
            for c in 0..buckets {
                let (lo, hi) = (offsets[c] as usize, offsets[c + 1] as usize);
                if lo == hi {
                    continue;
                }
                let mut ready = state[c].load(Ordering::Acquire);
                if ready == HELPER {
                    // Being sorted: a bucket takes microseconds.
                    for _ in 0..4096 {
                        std::hint::spin_loop();
                        ready = state[c].load(Ordering::Acquire);
                        if ready == DONE {
                            break;
                        }
                    }
                }
                let items: &[u32] = if ready == DONE {
                    // SAFETY: marked done (acquire pairs with the helper's
                    // release): complete and no longer written.
                    unsafe { out.range(lo, hi) }
                } else {
                    // Claimed here, or the helper's copy is late: sort our own.
                    let _ = ready == FREE && claim(c, VISITOR);
                    own.resize(hi - lo, 0);
                    sort_bucket_into(bucketed.piece(c), s, own, own_spare);
                    own
                };
                f(Run::Bucket(BucketRun { items, base: (c as u32) << s, shift: (32 - s) & 31, sub_mask: (1u32 << s) - 1 }));
            }
        };
        rayon::join(visitor, helper);
        Ok(())
    }

    /// Calls `f(key, id)` for every edge in (key, id) order.
    ///
    /// # Errors
    /// As [`for_each_run`](EdgeOrder::for_each_run).
    pub fn for_each(&mut self, mut f: impl FnMut(u32, u32) + Send) -> Result<()> {
        self.for_each_run(|run| {
            for i in 0..run.len() {
                let (key, id) = run.edge(i);
                f(key, id);
            }
        })
    }

    /// Coarse bucket `c` sorted, if it holds any edge.
    #[inline]
    fn sorted_bucket(&mut self, c: usize) -> Option<BucketRun<'_>> {
        let s = self.sub_bits;
        let b = &mut self.bucketed;
        let (lo, hi) = (b.starts[c] as usize, b.starts[c + 1] as usize);
        if lo == hi {
            return None;
        }
        let items = sort_in_place(&mut b.items[lo..hi], &mut self.sorted, s);
        Some(BucketRun { items, base: (c as u32) << s, shift: (32 - s) & 31, sub_mask: (1u32 << s) - 1 })
    }
}

/// Per-bucket states of [`EdgeOrder::pipelined`]: scratch, so a clone
/// starts empty.
#[derive(Debug, Default)]
struct BucketStates(Vec<AtomicU8>);

impl Clone for BucketStates {
    fn clone(&self) -> Self {
        Self::default()
    }
}

/// A buffer that several threads write in disjoint places: the bucketed
/// items, scattered by the ranges of [`Buckets::fill`], and the sorted
/// buckets of [`EdgeOrder::pipelined`], written by the sorter and read by
/// the visitor.
struct SharedOut {
    ptr: *mut u32,
    len: usize,
}

// SAFETY: its users access disjoint places from each thread, and read a
// place another thread wrote only after synchronising with it: the join of
// the scatter in `Buckets::fill`, a bucket's release/acquire state in
// `EdgeOrder::pipelined` (the methods' contracts say so).
unsafe impl Sync for SharedOut {}

impl SharedOut {
    /// # Safety
    /// No other reference to `lo..hi` may exist while the slice lives.
    #[allow(clippy::mut_from_ref)]
    unsafe fn range_mut(&self, lo: usize, hi: usize) -> &mut [u32] {
        assert!(lo <= hi && hi <= self.len, "SharedOut: range out of bounds");
        std::slice::from_raw_parts_mut(self.ptr.add(lo), hi - lo)
    }

    /// # Safety
    /// No mutable reference to `lo..hi` may exist while the slice lives.
    unsafe fn range(&self, lo: usize, hi: usize) -> &[u32] {
        assert!(lo <= hi && hi <= self.len, "SharedOut: range out of bounds");
        std::slice::from_raw_parts(self.ptr.add(lo), hi - lo)
    }

    /// Writes `v` at `i`.
    ///
    /// # Safety
    /// `i < len`, and no reference to position `i` may exist, nor another
    /// thread access it, until the writers are joined.
    #[inline(always)]
    unsafe fn write(&self, i: usize, v: u32) {
        debug_assert!(i < self.len, "SharedOut: write out of bounds");
        *self.ptr.add(i) = v;
    }
}

/// `bucket` (items in id order) sorted into `dst` (exactly its size), in
/// the order [`EdgeOrder::sorted_bucket`] gives it.
fn sort_bucket_into(bucket: &[u32], s: u32, dst: &mut [u32], spare: &mut Vec<u32>) {
    let n = dst.len();
    assert_eq!(bucket.len(), n, "bucket size");
    if s != 0 && n > SMALL_BUCKET && !(n <= MEDIUM_BUCKET && s > DIGIT_BITS) {
        // The one-pass counting sort, straight into dst.
        counting_sort_into(bucket, dst, s);
        return;
    }
    dst.copy_from_slice(bucket);
    if s == 0 {
        // One key per bucket: id order is the order.
    } else if n <= SMALL_BUCKET {
        dst.sort_unstable();
    } else {
        radix_sort_two(dst, spare, s);
    }
}

/// Sorts `bucket` — items `sub << id_bits | id` in id order — by their top
/// `s` bits (the low key bits), stably; returns the sorted items, in
/// `bucket` itself or in `tmp`.
#[inline]
fn sort_in_place<'a>(bucket: &'a mut [u32], tmp: &'a mut Vec<u32>, s: u32) -> &'a [u32] {
    if s == 0 {
        bucket // one key per bucket: id order is the order
    } else if bucket.len() <= SMALL_BUCKET {
        bucket.sort_unstable(); // items are unique: same order as stable
        bucket
    } else if bucket.len() <= MEDIUM_BUCKET && s > DIGIT_BITS {
        radix_sort_two(bucket, tmp, s)
    } else {
        counting_sort_one(bucket, tmp, s)
    }
}

/// Stable LSD radix sort of `bucket` on its items' top `s` bits
/// (`5 < s <= 10`) in two digits, both counted in one pass; the result
/// lands in `bucket` itself (via `tmp`).
#[inline(never)] // one call per large bucket; keeps the visiting loop small
fn radix_sort_two<'a>(bucket: &'a mut [u32], tmp: &mut Vec<u32>, s: u32) -> &'a [u32] {
    let n = bucket.len();
    if tmp.len() < n {
        tmp.resize(n, 0);
    }
    let tmp = &mut tmp[..n];
    debug_assert!(DIGIT_BITS < s && s <= 2 * DIGIT_BITS);
    let (shift0, shift1) = (32 - s, 32 - s + DIGIT_BITS);
    let (mask0, mask1) = ((1u32 << DIGIT_BITS) - 1, (1u32 << (s - DIGIT_BITS)) - 1);
    let mut c0 = [0u32; 1 << DIGIT_BITS];
    let mut c1 = [0u32; 1 << DIGIT_BITS];
    for &v in bucket.iter() {
        c0[((v >> shift0) & mask0) as usize] += 1;
        c1[((v >> shift1) & mask1) as usize] += 1;
    }
    let prefix = |c: &mut [u32; 1 << DIGIT_BITS]| {
        let mut at = 0;
        for v in c.iter_mut() {
            let here = *v;
            *v = at;
            at += here;
        }
    };
    prefix(&mut c0);
    prefix(&mut c1);
    for &v in bucket.iter() {
        let d = ((v >> shift0) & mask0) as usize;
        tmp[c0[d] as usize] = v;
        c0[d] += 1;
    }
    for &v in tmp.iter() {
        let d = ((v >> shift1) & mask1) as usize;
        bucket[c1[d] as usize] = v;
        c1[d] += 1;
    }
    bucket
}

/// Stable counting sort of `bucket` on its items' top `s` bits
/// (`s <= 10`) in one pass; the result lands in `out`.
fn counting_sort_one<'a>(bucket: &[u32], out: &'a mut Vec<u32>, s: u32) -> &'a [u32] {
    let n = bucket.len();
    if out.len() < n {
        out.resize(n, 0);
    }
    let out = &mut out[..n];
    counting_sort_into(bucket, out, s);
    out
}

/// [`counting_sort_one`] into `out`, of `bucket`'s length.
#[inline(never)]
fn counting_sort_into(bucket: &[u32], out: &mut [u32], s: u32) {
    assert_eq!(bucket.len(), out.len(), "counting sort: lengths");
    let shift = 32 - s;
    let mut counts = [0u32; 1 << MAX_SUB_BITS];
    for &v in bucket {
        counts[(v >> shift) as usize] += 1;
    }
    let mut at = 0;
    for c in counts.iter_mut() {
        let here = *c;
        *c = at;
        at += here;
    }
    for &v in bucket {
        let d = (v >> shift) as usize;
        out[counts[d] as usize] = v;
        counts[d] += 1;
    }
}

/// A sorted run of edges: in packed mode all of them, else one bucket.
#[derive(Debug, Clone, Copy)]
pub enum Run<'a> {
    /// All edges.
    Packed(PackedRun<'a>),
    /// One coarse bucket.
    Bucket(BucketRun<'a>),
}

impl Run<'_> {
    /// Number of edges in the run.
    #[inline]
    pub fn len(&self) -> usize {
        match self {
            Run::Packed(p) => p.len(),
            Run::Bucket(b) => b.len(),
        }
    }

    /// True for an empty run.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `(key, id)` of the `i`-th edge.
    #[inline]
    pub fn edge(&self, i: usize) -> (u32, u32) {
        match self {
            Run::Packed(p) => p.edge(i),
            Run::Bucket(b) => b.edge(i),
        }
    }
}

/// Random access to a sorted run.
pub trait SortedRun: Copy {
    /// Number of edges.
    fn len(&self) -> usize;
    /// `(key, id)` of the `i`-th edge.
    ///
    /// # Panics
    /// When `i >= len`.
    fn edge(&self, i: usize) -> (u32, u32);
    /// True without edges.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// All edges, sorted, as `key << 32 | id`.
#[derive(Debug, Clone, Copy)]
pub struct PackedRun<'a> {
    items: &'a [u64],
}

impl SortedRun for PackedRun<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.items.len()
    }

    #[inline(always)]
    fn edge(&self, i: usize) -> (u32, u32) {
        let e = self.items[i];
        ((e >> 32) as u32, e as u32)
    }

}

/// One coarse bucket of an [`EdgeOrder`], sorted.
#[derive(Debug, Clone, Copy)]
pub struct BucketRun<'a> {
    items: &'a [u32],
    base: u32,
    shift: u32,
    sub_mask: u32,
}

impl BucketRun<'_> {
    /// The id of an item of this bucket.
    #[inline(always)]
    fn id_of(&self, v: u32) -> u32 {
        v & !(self.sub_mask << self.shift)
    }
}

impl SortedRun for BucketRun<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.items.len()
    }

    #[inline(always)]
    fn edge(&self, i: usize) -> (u32, u32) {
        // Item = sub << id_bits | id; with no sub bits the mask is 0.
        let v = self.items[i];
        (self.base | ((v >> self.shift) & self.sub_mask), self.id_of(v))
    }

}

#[cfg(test)]
mod tests {
    use super::*;

    /// Keys by id from `(key, id)` pairs (holes elsewhere).
    fn by_id(edges: &[(u32, u32)], slots: usize) -> Vec<u32> {
        let mut keys = vec![HOLE; slots];
        for &(k, id) in edges {
            keys[id as usize] = k;
        }
        keys
    }

    fn visit_as(keys: &[u32], max_key: u32, mode: Mode) -> Vec<(u32, u32)> {
        visit_with(keys, max_key, mode, false)
    }

    fn visit_with(keys: &[u32], max_key: u32, mode: Mode, pipeline: bool) -> Vec<(u32, u32)> {
        let count = keys.iter().filter(|&&k| k != HOLE).count();
        let mut o = EdgeOrder::default();
        o.fill_as(keys, count, max_key, mode).unwrap();
        assert_eq!(o.len(), count);
        let mut out = Vec::new();
        o.for_each_run_as(
            |run| {
                for i in 0..run.len() {
                    out.push(run.edge(i));
                }
            },
            pipeline,
        )
        .unwrap();
        out
    }

    /// Every mode, sequential and pipelined, which must agree.
    fn visit(keys: &[u32], max_key: u32) -> Vec<(u32, u32)> {
        let packed = visit_as(keys, max_key, Mode::Packed);
        for ranges in 1..=MAX_RANGES {
            for pipeline in [false, true] {
                let got = visit_with(keys, max_key, Mode::Buckets { ranges }, pipeline);
                assert!(packed == got, "packed and buckets in {ranges} ranges (pipelined: {pipeline}) disagree");
            }
        }
        packed
    }

    #[test]
    fn pipelined_visit_is_the_sequential_one() {
        // Buckets of every size class, on pools of 1 (the visitor sorts
        // everything), 2 and 3 threads (the helper races it); repeated, so
        // that the race goes different ways.
        let n = 400_000u32;
        let edges = scrambled(n, 3_000_000, 2);
        let mut want = edges.clone();
        want.sort_unstable();
        let keys = by_id(&edges, 2 * n as usize);
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            for ranges in [1, 2] {
                for _ in 0..3 {
                    let got = pool.install(|| visit_with(&keys, 3_000_000, Mode::Buckets { ranges }, true));
                    assert!(got == want, "{threads} threads, {ranges} ranges");
                }
            }
        }
    }

    fn scrambled(n: u32, max_key: u32, id_step: u32) -> Vec<(u32, u32)> {
        (0..n).map(|i| ((i.wrapping_mul(2_654_435_761) >> 7) % (max_key + 1), i * id_step)).collect()
    }

    #[test]
    fn visits_in_key_then_id_order() {
        // Small, medium and large buckets, several coarse buckets, repeated
        // keys, holes between the ids.
        for &(n, max_key) in
            &[(10u32, 5u32), (1000, 100), (5000, 3), (50_000, 5000), (20_000, (1 << 25) - 1), (60_000, 1 << 13)]
        {
            let edges = scrambled(n, max_key, 3);
            let mut want = edges.clone();
            want.sort_unstable();
            let got = visit(&by_id(&edges, 3 * n as usize + 2), want.iter().map(|e| e.0).max().unwrap());
            assert_eq!(got, want, "n={n} max_key={max_key}");
        }
    }

    #[test]
    fn wide_ids_shrink_the_low_key_bits() {
        // Ids of 24 bits leave 8 key bits in an item (32-bit ids would leave none).
        let slots = (1 << 23) + 5;
        let edges: Vec<(u32, u32)> = (0..3000u32).map(|i| ((i * 37) % 5000, (1 << 23) + (i % 5) - (i / 5) * 13)).collect();
        let mut edges = edges;
        edges.sort_by_key(|e| e.1);
        edges.dedup_by_key(|e| e.1);
        let keys = by_id(&edges, slots);
        let mut want = edges.clone();
        want.sort_unstable();
        assert_eq!(visit_as(&keys, 4999, Mode::Buckets { ranges: 1 }), want);
        let mut o = EdgeOrder::default();
        o.fill_as(&keys, edges.len(), 4999, Mode::Buckets { ranges: 1 }).unwrap();
        assert_eq!(o.sub_bits, 8);
    }

    #[test]
    fn same_order_whatever_the_number_of_ranges() {
        // Dense and sparse buckets, counted in 1 to 4 ranges by `visit`.
        let n = 300_000u32;
        let edges = scrambled(n, 90_000, 2);
        let mut want = edges.clone();
        want.sort_unstable();
        // Keys growing with ids: most buckets lie within one range.
        let monotone: Vec<(u32, u32)> = (0..n).map(|i| ((i / 300) * 1024 + i % 7, 2 * i)).collect();
        let mut monotone_sorted = monotone.clone();
        monotone_sorted.sort_unstable();
        let monotone_max = (n / 300) * 1024 + 6;
        let (keys, mono_keys) = (by_id(&edges, 2 * n as usize), by_id(&monotone, 2 * n as usize));
        for threads in [1, 2, 3, 4] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let got = pool.install(|| visit(&keys, 90_000));
            assert!(got == want, "{threads} threads");
            let got = pool.install(|| visit(&mono_keys, monotone_max));
            assert!(got == monotone_sorted, "{threads} threads, monotone keys");
        }
    }

    #[test]
    fn empty_input_and_only_holes() {
        assert!(visit(&[], 0).is_empty());
        assert!(visit(&[HOLE; 7], 0).is_empty());
    }

    #[test]
    #[should_panic(expected = "edge count")]
    fn wrong_count_panics() {
        let mut o = EdgeOrder::default();
        o.fill(&[1, 2, HOLE], 3, 2).unwrap();
    }
}
