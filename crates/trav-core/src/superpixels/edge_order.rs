//! Visiting edges in non-decreasing key order, ties by edge id.
//!
//! A stable sort of `(key, id)` pairs that moves only 4 bytes per edge: a
//! counting sort on the coarse key (`key >> s`) scatters each edge into its
//! bucket as one `u32` holding the key's low `s` bits above the id; each
//! bucket is then finished, while it is in cache, by sorting those `u32`s,
//! whose numeric order is (low key bits, id). The visit order is therefore
//! exactly (key, id) — a pure function of the input.
//!
//! For large inputs the edges are split into consecutive id ranges
//! ("parts") bucketed in parallel, each into its own buffer; a bucket is the
//! concatenation of its pieces in part order, which is id order. How many
//! parts there are (it follows the thread count) never changes the order.
//!
//! Small inputs (up to `PACKED_MAX` edges, which fit in cache) are instead
//! packed as `key << 32 | id` and sorted by a three-digit LSD radix sort:
//! no buckets, no per-bucket work, nothing unpredictable.
//!
//! `s` is `min(10, 32 − id bits)`: 10 (coarse buckets of 1024 keys) for
//! images up to a million pixels, fewer — finer buckets — for larger ones,
//! down to 0 (each bucket one key) when ids need all 32 bits. The order is
//! the same whatever `s`.

use std::ops::Range;

use rayon::prelude::*;

/// Most low key bits kept in an item.
const MAX_SUB_BITS: u32 = 10;

/// Bits per digit of the radix sort that finishes a large bucket.
const DIGIT_BITS: u32 = 5;

/// Buckets up to this size are finished by a comparison sort; larger ones
/// by a radix sort on the low key bits.
const SMALL_BUCKET: usize = 32;

/// Sources with fewer slots (about a megapixel's edges) are bucketed on the
/// calling thread: on the two shared cores this was measured on, threads
/// for less work cost more (moving the data between cores' caches) than
/// they saved.
const PAR_MIN_SLOTS: usize = 1 << 22;

/// Most parts a source is split into.
const MAX_PARTS: usize = 4;

/// Sources are split into parts only when buckets hold this many edges on
/// average.
const MIN_PER_BUCKET: usize = 96;

/// Inputs with at most this many edges are sorted packed (see the module
/// documentation): 2 × 8 bytes each stay within the L2 cache.
pub const PACKED_MAX: usize = 1 << 17;

/// Digits (shift, bits) of the packed radix sort: keys have at most 25 bits.
const PACKED_DIGITS: [(u32, u32); 2] = [(0, 13), (13, 12)];

/// A source of `(key, id)` pairs laid out in `slots()` positions, ids
/// strictly increasing with the position.
pub trait EdgeSource: Sync {
    /// Number of positions (edges, or edges and holes).
    fn slots(&self) -> usize;

    /// Calls `f(key, id)` for every edge at a position in `range`, in order.
    fn for_each_edge_in(&self, range: Range<usize>, f: impl FnMut(u32, u32));
}

/// Packed `(key << 32) | id` pairs in increasing id order.
impl EdgeSource for [u64] {
    fn slots(&self) -> usize {
        self.len()
    }

    fn for_each_edge_in(&self, range: Range<usize>, mut f: impl FnMut(u32, u32)) {
        for &e in &self[range] {
            f((e >> 32) as u32, e as u32);
        }
    }
}

/// How [`EdgeOrder::fill_as`] sorts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Packed pairs, LSD radix sort.
    Packed,
    /// Coarse buckets, in up to `max_parts` id ranges (used when the
    /// buckets are dense).
    Buckets { max_parts: usize },
}

/// The edges of one id range, bucketed.
#[derive(Debug, Clone, Default)]
struct Part {
    /// `starts[c]..starts[c + 1]`: this part's items of coarse key `c`.
    starts: Vec<u32>,
    /// The items; only the first `len` are in use (the buffer never
    /// shrinks, so refilling it does not write it twice).
    items: Vec<u32>,
    len: usize,
    /// Per-bucket write positions while filling.
    next: Vec<u32>,
}

impl Part {
    fn piece(&self, c: usize) -> &[u32] {
        &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
    }

    /// Counts and scatters the edges of `range`; returns how many.
    fn fill<S: EdgeSource + ?Sized>(&mut self, source: &S, range: Range<usize>, buckets: usize, s: u32) -> usize {
        let starts = &mut self.starts;
        starts.clear();
        starts.resize(buckets + 1, 0);
        source.for_each_edge_in(range.clone(), |key, _| starts[(key >> s) as usize + 1] += 1);
        for c in 1..=buckets {
            starts[c] += starts[c - 1];
        }
        let count = starts[buckets] as usize;
        if self.items.len() < count {
            self.items.resize(count, 0);
        }
        self.len = count;
        // Scatter in id order: each bucket's items come out id-ordered,
        // which the counting sort in `sorted_bucket` relies on.
        self.next.clear();
        self.next.extend_from_slice(&starts[..buckets]);
        let (items, next) = (&mut self.items, &mut self.next);
        let sub_mask = (1u32 << s) - 1;
        // With 32-bit ids there are no key bits in an item (s = 0, mask 0),
        // and the shift must stay below 32.
        let shift = (32 - s) & 31;
        source.for_each_edge_in(range, |key, id| {
            let c = (key >> s) as usize;
            items[next[c] as usize] = ((key & sub_mask) << shift) | id;
            next[c] += 1;
        });
        count
    }
}

/// The bucketed order of a set of edges; buffers are reused.
#[derive(Debug, Clone, Default)]
pub struct EdgeOrder {
    /// Packed mode: the sorted `key << 32 | id` (see `packed_mode`).
    packed: Vec<u64>,
    packed_tmp: Vec<u64>,
    packed_low: Vec<u32>,
    packed_high: Vec<u32>,
    packed_mode: bool,
    parts: Vec<Part>,
    /// How many of `parts` the current fill uses.
    used: usize,
    buckets: usize,
    /// Where a bucket is gathered and sorted.
    sorted: Vec<u32>,
    /// Radix-sort ping-pong buffer.
    spare: Vec<u32>,
    /// `s`: low key bits kept in an item (`0..=MAX_SUB_BITS`).
    sub_bits: u32,
}

impl EdgeOrder {
    /// Buckets the edges of `source`: `count` of them, keys `<= max_key`,
    /// ids `< id_limit`.
    ///
    /// # Panics
    /// When the source yields a different number of edges than `count`.
    #[inline(never)]
    pub fn fill<S: EdgeSource + ?Sized>(&mut self, source: &S, count: usize, max_key: u32, id_limit: u32) {
        let mode = if count <= PACKED_MAX {
            Mode::Packed
        } else if source.slots() >= PAR_MIN_SLOTS {
            Mode::Buckets { max_parts: rayon::current_num_threads().clamp(1, MAX_PARTS) }
        } else {
            Mode::Buckets { max_parts: 1 }
        };
        self.fill_as(source, count, max_key, id_limit, mode);
    }

    /// [`fill`](EdgeOrder::fill) in the mode asked for (tests use all).
    fn fill_as<S: EdgeSource + ?Sized>(&mut self, source: &S, count: usize, max_key: u32, id_limit: u32, mode: Mode) {
        assert!(max_key < 1 << 25, "keys have at most 25 bits");
        self.packed_mode = mode == Mode::Packed;
        if self.packed_mode {
            self.used = 0;
            self.fill_packed(source, count);
            return;
        }
        let needed = u32::BITS - id_limit.saturating_sub(1).leading_zeros();
        self.sub_bits = MAX_SUB_BITS.min(32 - needed);
        let s = self.sub_bits;
        self.buckets = (max_key >> s) as usize + 1;
        let slots = source.slots();
        // Parts pay off only when buckets are full enough to amortise
        // gathering their pieces; either way the order is the same.
        let dense = count >= MIN_PER_BUCKET * self.buckets;
        let parts = match mode {
            Mode::Buckets { max_parts } if dense => max_parts.clamp(1, MAX_PARTS),
            _ => 1,
        };
        if self.parts.len() < parts {
            self.parts.resize_with(parts, Part::default);
        }
        self.used = parts;
        let buckets = self.buckets;
        let filled: usize = if parts == 1 {
            self.parts[0].fill(source, 0..slots, buckets, s)
        } else {
            self.parts[..parts]
                .par_iter_mut()
                .enumerate()
                .map(|(i, part)| part.fill(source, slots * i / parts..slots * (i + 1) / parts, buckets, s))
                .sum()
        };
        assert_eq!(filled, count, "edge count");
    }

    /// Sorts the edges, packed, by (key, id) with a stable two-digit LSD
    /// radix sort on the key: the source is read once to count both digits
    /// and once more, in id order, to scatter by the low digit.
    fn fill_packed<S: EdgeSource + ?Sized>(&mut self, source: &S, count: usize) {
        let [(s0, b0), (s1, b1)] = PACKED_DIGITS;
        let (m0, m1) = ((1u32 << b0) - 1, (1u32 << b1) - 1);
        let (low, high) = (&mut self.packed_low, &mut self.packed_high);
        low.clear();
        low.resize(1 << b0, 0);
        high.clear();
        high.resize(1 << b1, 0);
        let mut n = 0usize;
        source.for_each_edge_in(0..source.slots(), |key, _| {
            low[((key >> s0) & m0) as usize] += 1;
            high[((key >> s1) & m1) as usize] += 1;
            n += 1;
        });
        assert_eq!(n, count, "edge count");
        let prefix = |c: &mut [u32]| {
            let mut at = 0;
            for v in c.iter_mut() {
                let here = *v;
                *v = at;
                at += here;
            }
        };
        prefix(low);
        prefix(high);
        self.packed.resize(count, 0);
        self.packed_tmp.resize(count, 0);
        let tmp = &mut self.packed_tmp;
        source.for_each_edge_in(0..source.slots(), |key, id| {
            let d = ((key >> s0) & m0) as usize;
            tmp[low[d] as usize] = ((key as u64) << 32) | id as u64;
            low[d] += 1;
        });
        for &e in tmp.iter() {
            let d = (((e >> 32) as u32 >> s1) & m1) as usize;
            self.packed[high[d] as usize] = e;
            high[d] += 1;
        }
    }

    /// Number of edges held.
    pub fn len(&self) -> usize {
        if self.packed_mode {
            return self.packed.len();
        }
        self.parts[..self.used].iter().map(|p| p.len).sum()
    }

    /// True when no edge is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of runs; visit them in increasing order with
    /// [`sorted_run`](EdgeOrder::sorted_run).
    pub fn run_count(&self) -> usize {
        if self.packed_mode {
            1
        } else if self.used == 0 {
            0
        } else {
            self.buckets
        }
    }

    /// True when run `c` holds no edge (cheap: skip it).
    #[inline]
    pub fn run_is_empty(&self, c: usize) -> bool {
        if self.packed_mode {
            return self.packed.is_empty();
        }
        self.parts[..self.used].iter().all(|p| p.starts[c] == p.starts[c + 1])
    }

    /// The edges of run `c` in (key, id) order: all of them in packed
    /// mode, else coarse bucket `c`. Visiting runs `0, 1, …` in turn visits
    /// every edge in (key, id) order.
    #[inline]
    pub fn sorted_run(&mut self, c: usize) -> Run<'_> {
        if self.packed_mode {
            Run::Packed(&self.packed)
        } else {
            Run::Bucket(self.sorted_bucket(c))
        }
    }

    #[inline]
    fn sorted_bucket(&mut self, c: usize) -> SortedBucket<'_> {
        let s = self.sub_bits;
        let parts = &mut self.parts[..self.used];
        // With several parts, a bucket often lies in only one of them.
        let mut only = None;
        if parts.len() > 1 {
            let mut holders = parts.iter().enumerate().filter(|(_, p)| p.starts[c] != p.starts[c + 1]);
            if let (Some((i, _)), None) = (holders.next(), holders.next()) {
                only = Some(i);
            }
        }
        let items: &[u32] = if parts.len() == 1 || only.is_some() {
            // One piece: sort the bucket where it lies.
            let part = &mut parts[only.unwrap_or(0)];
            let (lo, hi) = (part.starts[c] as usize, part.starts[c + 1] as usize);
            let bucket = &mut part.items[lo..hi];
            if s == 0 {
                bucket // one key per bucket: id order is the order
            } else if bucket.len() <= SMALL_BUCKET {
                bucket.sort_unstable(); // items are unique: same order as stable
                bucket
            } else {
                radix_sort_sub(&[&*bucket], &mut self.sorted, &mut self.spare, s)
            }
        } else {
            let mut pieces = [&[][..]; MAX_PARTS];
            for (piece, part) in pieces.iter_mut().zip(parts.iter()) {
                *piece = part.piece(c);
            }
            let pieces = &pieces[..parts.len()];
            let total: usize = pieces.iter().map(|p| p.len()).sum();
            if s == 0 || total <= SMALL_BUCKET {
                let out = &mut self.sorted;
                out.clear();
                for p in pieces {
                    out.extend(p.iter().copied());
                }
                if s != 0 {
                    out.sort_unstable();
                }
                out
            } else {
                radix_sort_sub(pieces, &mut self.sorted, &mut self.spare, s)
            }
        };
        SortedBucket { items, base: (c as u32) << s, shift: (32 - s) & 31, sub_mask: (1u32 << s) - 1 }
    }

    /// Calls `f(key, id)` for every edge in (key, id) order.
    pub fn for_each(&mut self, mut f: impl FnMut(u32, u32)) {
        for c in 0..self.run_count() {
            let run = self.sorted_run(c);
            for i in 0..run.len() {
                let (key, id) = run.edge(i);
                f(key, id);
            }
        }
    }
}

/// Stable LSD radix sort of a bucket — the concatenation of `pieces`,
/// each id-ordered, in id order — on the items' top `s` bits (the low key
/// bits), in digits of at most `DIGIT_BITS`; returns the sorted items (in
/// `out` or `spare`).
#[inline(never)] // one call per large bucket; keeps the visiting loop small
fn radix_sort_sub<'a>(pieces: &[&[u32]], out: &'a mut Vec<u32>, spare: &'a mut Vec<u32>, s: u32) -> &'a [u32] {
    let total: usize = pieces.iter().map(|p| p.len()).sum();
    for v in [&mut *out, &mut *spare] {
        if v.len() < total {
            v.resize(total, 0);
        }
    }
    let digits = s.div_ceil(DIGIT_BITS);
    let (mut src, mut dst): (&mut [u32], &mut [u32]) = (&mut out[..total], &mut spare[..total]);
    for digit in 0..digits {
        let shift = 32 - s + digit * DIGIT_BITS;
        let width = DIGIT_BITS.min(s - digit * DIGIT_BITS);
        let mask = (1u32 << width) - 1;
        let mut counts = [0u32; 1 << DIGIT_BITS];
        let place = |input: &[u32], counts: &mut [u32; 1 << DIGIT_BITS], dst: &mut [u32]| {
            for &v in input {
                let d = ((v >> shift) & mask) as usize;
                dst[counts[d] as usize] = v;
                counts[d] += 1;
            }
        };
        let count = |input: &[u32], counts: &mut [u32; 1 << DIGIT_BITS]| {
            for &v in input {
                counts[((v >> shift) & mask) as usize] += 1;
            }
        };
        if digit == 0 {
            pieces.iter().for_each(|p| count(p, &mut counts));
        } else {
            count(src, &mut counts);
        }
        let mut at = 0;
        for c in counts.iter_mut() {
            let n = *c;
            *c = at;
            at += n;
        }
        if digit == 0 {
            // The first digit reads the pieces and writes `src`'s buffer.
            for p in pieces {
                place(p, &mut counts, src);
            }
        } else {
            place(src, &mut counts, dst);
            std::mem::swap(&mut src, &mut dst);
        }
    }
    src
}

/// A sorted run of edges: in packed mode all of them, else one bucket.
#[derive(Debug, Clone, Copy)]
pub enum Run<'a> {
    /// `key << 32 | id`, sorted.
    Packed(&'a [u64]),
    /// One coarse bucket, sorted.
    Bucket(SortedBucket<'a>),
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

/// Random access to a sorted run, for loops that look ahead.
pub trait SortedRun: Copy {
    /// Number of edges.
    fn len(&self) -> usize;
    /// `(key, id)` of the `i`-th edge (`i < len`).
    fn edge(&self, i: usize) -> (u32, u32);
    /// Id of the `i`-th edge, if there is one.
    fn id_at(&self, i: usize) -> Option<u32>;
    /// True without edges.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl SortedRun for &[u64] {
    #[inline]
    fn len(&self) -> usize {
        <[u64]>::len(self)
    }

    #[inline]
    fn edge(&self, i: usize) -> (u32, u32) {
        let e = self[i];
        ((e >> 32) as u32, e as u32)
    }

    #[inline]
    fn id_at(&self, i: usize) -> Option<u32> {
        self.get(i).map(|&e| e as u32)
    }
}

impl SortedRun for SortedBucket<'_> {
    #[inline]
    fn len(&self) -> usize {
        self.items.len()
    }

    #[inline]
    fn edge(&self, i: usize) -> (u32, u32) {
        self.decode(self.items[i])
    }

    #[inline]
    fn id_at(&self, i: usize) -> Option<u32> {
        self.items.get(i).map(|&v| self.id_of(v))
    }
}

/// One coarse bucket of an [`EdgeOrder`], sorted.
#[derive(Debug, Clone, Copy)]
pub struct SortedBucket<'a> {
    items: &'a [u32],
    base: u32,
    shift: u32,
    sub_mask: u32,
}

impl<'a> SortedBucket<'a> {
    /// `(key, id)` of the bucket's edges, in order.
    #[inline]
    pub fn iter(self) -> impl Iterator<Item = (u32, u32)> + 'a {
        // Item = sub << id_bits | id; with no sub bits the mask is 0.
        self.items.iter().map(move |&v| self.decode(v))
    }

    /// Number of edges in the bucket.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True for an empty bucket.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The raw items, in order; decode them with
    /// [`decode`](SortedBucket::decode) or [`id_of`](SortedBucket::id_of).
    #[inline]
    pub fn items(&self) -> &'a [u32] {
        self.items
    }

    /// `(key, id)` of an item of this bucket.
    #[inline]
    pub fn decode(&self, v: u32) -> (u32, u32) {
        (self.base | ((v >> self.shift) & self.sub_mask), self.id_of(v))
    }

    /// The id of an item of this bucket.
    #[inline]
    pub fn id_of(&self, v: u32) -> u32 {
        v & !(self.sub_mask << self.shift)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn visit_as(edges: &[u64], max_key: u32, id_limit: u32, mode: Mode) -> Vec<u64> {
        let mut o = EdgeOrder::default();
        o.fill_as(edges, edges.len(), max_key, id_limit, mode);
        assert_eq!(o.len(), edges.len());
        let mut out = Vec::new();
        o.for_each(|k, id| out.push(((k as u64) << 32) | id as u64));
        out
    }

    /// Every mode, which must agree.
    fn visit(edges: &[u64], max_key: u32, id_limit: u32) -> Vec<u64> {
        let packed = visit_as(edges, max_key, id_limit, Mode::Packed);
        for max_parts in 1..=MAX_PARTS {
            let got = visit_as(edges, max_key, id_limit, Mode::Buckets { max_parts });
            assert!(packed == got, "packed and {max_parts}-part buckets disagree");
        }
        packed
    }

    fn scrambled(n: u32, max_key: u32, id_step: u32) -> Vec<u64> {
        (0..n)
            .map(|i| {
                let key = (i.wrapping_mul(2_654_435_761) >> 7) % (max_key + 1);
                ((key as u64) << 32) | (i * id_step) as u64
            })
            .collect()
    }

    #[test]
    fn visits_in_key_then_id_order() {
        // Small and large buckets, several coarse buckets, repeated keys.
        for &(n, max_key) in &[(10u32, 5u32), (1000, 100), (5000, 3), (50_000, 5000), (20_000, (1 << 25) - 1)] {
            let edges = scrambled(n, max_key, 3);
            let mut want = edges.clone();
            want.sort_unstable();
            assert_eq!(visit(&edges, max_key, n * 3), want, "n={n} max_key={max_key}");
        }
    }

    #[test]
    fn wide_ids_shrink_the_low_key_bits() {
        // 32-bit ids leave no key bits in an item: buckets are single keys.
        let edges: Vec<u64> = (0..300u64).map(|i| (((i * 37) % 50) << 32) | ((1 << 31) + i * 5)).collect();
        let mut want = edges.clone();
        want.sort_unstable();
        assert_eq!(visit(&edges, 49, u32::MAX), want);
        let mut o = EdgeOrder::default();
        o.fill_as(&edges[..], edges.len(), 49, u32::MAX, Mode::Buckets { max_parts: 1 });
        assert_eq!(o.sub_bits, 0);
    }

    #[test]
    fn same_order_whatever_the_number_of_parts() {
        // Dense buckets, so that `visit` splits them into 1 to 4 parts.
        let n = 300_000u32;
        let edges = scrambled(n, 90_000, 2);
        let mut want = edges.clone();
        want.sort_unstable();
        // Keys growing with ids: most buckets lie within one part.
        let monotone: Vec<u64> = (0..n as u64).map(|i| (((i / 300) * 1024 + i % 7) << 32) | (2 * i)).collect();
        let mut monotone_sorted = monotone.clone();
        monotone_sorted.sort_unstable();
        let monotone_max = (n / 300 + 1) * 1024;
        for threads in [1, 2, 3, 4] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let got = pool.install(|| visit(&edges, 90_000, 2 * n));
            assert!(got == want, "{threads} threads");
            let got = pool.install(|| visit(&monotone, monotone_max, 2 * n));
            assert!(got == monotone_sorted, "{threads} threads, monotone keys");
        }
    }

    #[test]
    fn empty_source() {
        assert!(visit(&[], 0, 1).is_empty());
    }
}
