//! Visiting edges in non-decreasing key order, ties by edge id.
//!
//! A stable sort of `(key, id)` pairs that moves only 4 bytes per edge: a
//! counting sort on the coarse key (`key >> s`) scatters each edge into its
//! bucket as one `u32` holding the key's low `s` bits above the id; each
//! bucket is then finished, while it is in cache, by sorting those `u32`s,
//! whose numeric order is (low key bits, id). The visit order is therefore
//! exactly (key, id) — a pure function of the input, whatever the threads.
//!
//! `s` is 6 (coarse buckets of 64 keys) unless the ids need more than 26
//! bits (images over 16.7 million pixels), in which case `s` is 0 and each
//! bucket is one key; the order is the same either way.

/// Most low key bits kept in an item.
const MAX_SUB_BITS: u32 = 6;

/// Buckets up to this size are finished by a comparison sort; larger ones
/// by a counting sort on the low key bits.
const SMALL_BUCKET: usize = 16;

/// A source of `(key, id)` pairs, visited in increasing id order.
pub trait EdgeSource {
    /// Calls `f(key, id)` for every edge, ids strictly increasing.
    fn for_each_edge(&self, f: impl FnMut(u32, u32));
}

/// Packed `(key << 32) | id` pairs in increasing id order.
impl EdgeSource for [u64] {
    fn for_each_edge(&self, mut f: impl FnMut(u32, u32)) {
        for &e in self {
            f((e >> 32) as u32, e as u32);
        }
    }
}

/// The bucketed order of a set of edges; buffers are reused.
#[derive(Debug, Clone, Default)]
pub struct EdgeOrder {
    /// `starts[c]..starts[c + 1]`: the items of coarse key `c`.
    starts: Vec<u32>,
    /// The items; only the first `len` are in use (the buffer never
    /// shrinks, so refilling it does not write it twice).
    items: Vec<u32>,
    len: usize,
    scratch: Vec<u32>,
    /// `s`: low key bits kept in an item (`MAX_SUB_BITS` or 0).
    sub_bits: u32,
    /// `32 - s`: bits of the id in an item.
    id_bits: u32,
}

impl EdgeOrder {
    /// Buckets the edges of `source`: `count` of them, keys `<= max_key`,
    /// ids `< id_limit`.
    ///
    /// # Panics
    /// When the source yields a different number of edges than `count`.
    #[inline(never)]
    pub fn fill<S: EdgeSource + ?Sized>(&mut self, source: &S, count: usize, max_key: u32, id_limit: u32) {
        let needed = u32::BITS - id_limit.saturating_sub(1).leading_zeros();
        self.sub_bits = if needed <= 32 - MAX_SUB_BITS { MAX_SUB_BITS } else { 0 };
        self.id_bits = 32 - self.sub_bits;
        let (s, id_bits) = (self.sub_bits, self.id_bits);
        let buckets = (max_key >> s) as usize + 1;
        let starts = &mut self.starts;
        starts.clear();
        starts.resize(buckets + 1, 0);
        source.for_each_edge(|key, _| starts[(key >> s) as usize + 1] += 1);
        for c in 1..=buckets {
            starts[c] += starts[c - 1];
        }
        assert_eq!(starts[buckets] as usize, count, "edge count");
        if self.items.len() < count {
            self.items.resize(count, 0);
        }
        self.len = count;
        // Scatter in id order: each bucket's items come out id-ordered,
        // which the counting sort in `for_each` relies on for stability.
        let mut next = std::mem::take(&mut self.scratch);
        next.clear();
        next.extend_from_slice(&starts[..buckets]);
        let items = &mut self.items;
        let sub_mask = (1u32 << s) - 1;
        // With 32-bit ids there are no key bits in an item (s = 0, mask 0),
        // and the shift must stay below 32.
        let shift = id_bits & 31;
        source.for_each_edge(|key, id| {
            let c = (key >> s) as usize;
            items[next[c] as usize] = ((key & sub_mask) << shift) | id;
            next[c] += 1;
        });
        self.scratch = next;
    }

    /// Number of edges held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no edge is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of coarse buckets; visit them in increasing order with
    /// [`sorted_bucket`](EdgeOrder::sorted_bucket).
    pub fn bucket_count(&self) -> usize {
        self.starts.len().saturating_sub(1)
    }

    /// The edges of coarse bucket `c` in (key, id) order. The bucket is
    /// sorted in place, so each bucket should be asked for once per
    /// [`fill`](EdgeOrder::fill). Visiting buckets `0, 1, …` in turn visits
    /// every edge in (key, id) order.
    #[inline]
    pub fn sorted_bucket(&mut self, c: usize) -> SortedBucket<'_> {
        let (lo, hi) = (self.starts[c] as usize, self.starts[c + 1] as usize);
        let s = self.sub_bits;
        let bucket = &mut self.items[lo..hi];
        let items: &[u32] = if s == 0 || bucket.len() <= SMALL_BUCKET {
            bucket.sort_unstable(); // items are unique: same order as stable
            bucket
        } else {
            counting_sort_sub(bucket, &mut self.scratch, 32 - s)
        };
        SortedBucket { items, base: (c as u32) << s, shift: (32 - s) & 31, sub_mask: (1u32 << s) - 1 }
    }

    /// Calls `f(key, id)` for every edge in (key, id) order (consumes the
    /// order like [`sorted_bucket`](EdgeOrder::sorted_bucket)).
    pub fn for_each(&mut self, mut f: impl FnMut(u32, u32)) {
        for c in 0..self.bucket_count() {
            for (key, id) in self.sorted_bucket(c).iter() {
                f(key, id);
            }
        }
    }
}

/// Stable counting sort of a bucket's items on their top `32 - id_bits`
/// bits (the low key bits) into `scratch`; returns the sorted items.
#[inline(never)] // one call per large bucket; keeps the visiting loop small
fn counting_sort_sub<'a>(bucket: &[u32], scratch: &'a mut Vec<u32>, id_bits: u32) -> &'a [u32] {
    let mut counts = [0u32; 1 << MAX_SUB_BITS];
    for &v in bucket {
        counts[(v >> id_bits) as usize] += 1;
    }
    let mut total = 0;
    for c in counts.iter_mut() {
        let n = *c;
        *c = total;
        total += n;
    }
    if scratch.len() < bucket.len() {
        scratch.resize(bucket.len(), 0);
    }
    let out = &mut scratch[..bucket.len()];
    for &v in bucket {
        let sub = (v >> id_bits) as usize;
        out[counts[sub] as usize] = v;
        counts[sub] += 1;
    }
    out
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
        let Self { items, base, shift, sub_mask } = self;
        // Item = sub << id_bits | id; with no sub bits the mask is 0.
        let id_mask = !(sub_mask << shift);
        items.iter().map(move |&v| (base | ((v >> shift) & sub_mask), v & id_mask))
    }

    /// Number of edges in the bucket.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Id of the `i`-th edge of the bucket.
    #[inline]
    pub fn id_at(&self, i: usize) -> u32 {
        self.items[i] & !(self.sub_mask << self.shift)
    }

    /// True for an empty bucket.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn visit(edges: &[u64], max_key: u32, id_limit: u32) -> Vec<u64> {
        let mut o = EdgeOrder::default();
        o.fill(edges, edges.len(), max_key, id_limit);
        let mut out = Vec::new();
        o.for_each(|k, id| out.push(((k as u64) << 32) | id as u64));
        out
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
        for &(n, max_key) in &[(10u32, 5u32), (1000, 100), (5000, 3), (20_000, (1 << 21) - 1)] {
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
        o.fill(&edges[..], edges.len(), 49, u32::MAX);
        assert_eq!(o.sub_bits, 0);
    }

    #[test]
    fn empty_source() {
        assert!(visit(&[], 0, 1).is_empty());
    }
}
