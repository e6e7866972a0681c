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
//! bits, in which case `s` shrinks and buckets get finer; the order is the
//! same either way.

/// Most low key bits kept in an item.
const MAX_SUB_BITS: u32 = 6;

/// Buckets up to this size are finished by a comparison sort; larger ones
/// by a counting sort on the low key bits.
const SMALL_BUCKET: usize = 64;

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
    items: Vec<u32>,
    scratch: Vec<u32>,
    sub_bits: u32,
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
        self.id_bits = u32::BITS - id_limit.saturating_sub(1).leading_zeros();
        self.sub_bits = MAX_SUB_BITS.min(u32::BITS - self.id_bits);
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
        self.items.resize(count, 0);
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
        self.items.len()
    }

    /// True when no edge is held.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Calls `f(key, id)` for every edge in (key, id) order. Buckets are
    /// sorted in place as they are visited, so the items are consumed
    /// (call [`fill`](EdgeOrder::fill) again before another visit).
    pub fn for_each(&mut self, mut f: impl FnMut(u32, u32)) {
        let (s, id_bits) = (self.sub_bits, self.id_bits);
        let id_mask = if id_bits == 32 { u32::MAX } else { (1u32 << id_bits) - 1 };
        let mut counts = [0u32; 1 << MAX_SUB_BITS];
        for c in 0..self.starts.len().saturating_sub(1) {
            let (lo, hi) = (self.starts[c] as usize, self.starts[c + 1] as usize);
            let base = (c as u32) << s;
            let bucket = &mut self.items[lo..hi];
            let sorted: &[u32] = if bucket.len() <= SMALL_BUCKET || s == 0 {
                bucket.sort_unstable(); // items are unique: same order as stable
                bucket
            } else {
                // Counting sort on the low key bits, stable (ids ascending).
                let counts = &mut counts[..1 << s];
                counts.fill(0);
                for &v in bucket.iter() {
                    counts[(v >> id_bits) as usize] += 1;
                }
                let mut total = 0;
                for c in counts.iter_mut() {
                    let n = *c;
                    *c = total;
                    total += n;
                }
                self.scratch.resize(bucket.len(), 0);
                for &v in bucket.iter() {
                    let sub = (v >> id_bits) as usize;
                    self.scratch[counts[sub] as usize] = v;
                    counts[sub] += 1;
                }
                &self.scratch[..bucket.len()]
            };
            for &v in sorted {
                let sub = if s == 0 { 0 } else { v >> id_bits };
                f(base | sub, v & id_mask);
            }
        }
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
