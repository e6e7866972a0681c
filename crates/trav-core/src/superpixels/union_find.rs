//! Disjoint sets over pixel indices: union by size, path compression, and
//! one `f32` value per set.
//!
//! The structure behind graph-based segmentation: each set is a region, its
//! value the region's merge threshold. Each element is one 8-byte record:
//! a link (a parent index, or for a root its size, negated) and the value
//! (meaningful at roots). Keeping a root's value beside its link means the
//! load that finds a root also brings its value: random accesses to this
//! array dominate the segmentation of large images.
//!
//! Roots are an implementation detail: the labels handed out by
//! [`DisjointSets::write_labels`] depend only on the partition.

/// One element: its link and, for a root, the set's value.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(8))]
pub struct Node {
    /// Parent index (`>= 0`), or the set's size negated (root).
    link: i32,
    /// The set's value; meaningful at roots only.
    value: f32,
}

/// A partition of `0..n` into disjoint sets, each with an `f32` value.
#[derive(Debug, Clone, Default)]
pub struct DisjointSets {
    node: Vec<Node>,
}

impl DisjointSets {
    /// Resets to `n` singletons of value `value`, reusing the buffer.
    ///
    /// # Panics
    /// When `n` exceeds `i32::MAX` (callers check image sizes first).
    pub fn reset(&mut self, n: usize, value: f32) {
        assert!(n <= i32::MAX as usize, "DisjointSets: {n} elements do not fit i32 indices");
        self.node.clear();
        self.node.resize(n, Node { link: -1, value });
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.node.len()
    }

    /// True when there are no elements.
    pub fn is_empty(&self) -> bool {
        self.node.is_empty()
    }

    /// The sets as a [`Forest`] over a plain slice, for hot loops (the
    /// compiler keeps the slice in registers across stores to it).
    #[inline]
    pub fn forest(&mut self) -> Forest<'_> {
        Forest { node: &mut self.node }
    }

    /// Root of the set holding `x` (see [`Forest::find`]).
    #[inline]
    pub fn find(&mut self, x: u32) -> u32 {
        self.forest().find(x)
    }

    /// Merges two distinct roots (see [`Forest::union_roots`]).
    #[inline]
    pub fn union_roots(&mut self, a: u32, b: u32) -> u32 {
        self.forest().union_roots(a, b)
    }

    /// Size of the set whose root is `root`.
    #[inline]
    pub fn root_size(&self, root: u32) -> u32 {
        debug_assert!(self.node[root as usize].link < 0);
        self.node[root as usize].link.unsigned_abs()
    }

    /// Writes the label of every element to `out` (same length): sets are
    /// numbered 0, 1, … in order of their first element. Returns the number
    /// of sets. The partition is consumed (its buffer numbers the roots):
    /// [`reset`](DisjointSets::reset) before reuse.
    pub fn write_labels(&mut self, out: &mut [i32]) -> usize {
        assert_eq!(out.len(), self.node.len(), "label buffer length");
        for (x, o) in out.iter_mut().enumerate() {
            *o = self.find(x as u32) as i32;
        }
        const UNSEEN: i32 = -1;
        for n in self.node.iter_mut() {
            n.link = UNSEEN;
        }
        let mut next = 0;
        for o in out.iter_mut() {
            let slot = &mut self.node[*o as usize].link;
            if *slot == UNSEEN {
                *slot = next;
                next += 1;
            }
            *o = *slot;
        }
        next as usize
    }
}

/// A mutable view of [`DisjointSets`] as a slice of records.
#[derive(Debug)]
pub struct Forest<'a> {
    node: &'a mut [Node],
}

/// A root's size and value, as handed to [`Forest::union_if`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RootInfo {
    /// Number of elements in the set.
    pub size: u32,
    /// The set's value.
    pub value: f32,
}

// Invariant of `Forest` (and `DisjointSets`): every link stored in a record
// is the index of an element (`< node.len()`). Links are written only by
// `reset` (negative sizes), `find` (an index reached by following links)
// and `union_roots`/`union_if` (indices of roots found from checked
// indices). Following links therefore needs no bounds check; indices that
// come from callers are always checked.
impl Forest<'_> {
    /// The record at `i`, which must be an index reached by following
    /// links (see the invariant above).
    #[inline(always)]
    fn linked(&self, i: u32) -> Node {
        debug_assert!((i as usize) < self.node.len());
        // SAFETY: `i` was read from a link, and links are valid indices.
        unsafe { *self.node.get_unchecked(i as usize) }
    }

    #[inline(always)]
    fn linked_mut(&mut self, i: u32) -> &mut Node {
        debug_assert!((i as usize) < self.node.len());
        // SAFETY: as in `linked`.
        unsafe { self.node.get_unchecked_mut(i as usize) }
    }

    /// Root of the set holding `x`, compressing the path on the way.
    ///
    /// Elements at depth 0, 1 or 2 — nearly all of them — are resolved with
    /// bit masks instead of branches, and `x` is pointed at the result:
    /// branch mispredictions, as much as memory, limit segmentation.
    ///
    /// # Panics
    /// When `x` is not an element.
    #[inline]
    pub fn find(&mut self, x: u32) -> u32 {
        let p = self.node[x as usize].link;
        // All ones when x is a root, else zero (arithmetic shift of the sign).
        let x_root = (p >> 31) as u32;
        let up1 = (x & x_root) | (p as u32 & !x_root);
        let q = self.linked(up1).link;
        let up1_root = (q >> 31) as u32;
        let up2 = (up1 & up1_root) | (q as u32 & !up1_root);
        // A root keeps its (negative) size; anything else points higher.
        self.linked_mut(x).link = ((p as u32 & x_root) | (up2 & !x_root)) as i32;
        if self.linked(up2).link < 0 {
            up2
        } else {
            self.find_deep(up2)
        }
    }

    #[cold]
    #[inline(never)]
    fn find_deep(&mut self, mut x: u32) -> u32 {
        loop {
            let p = self.linked(x).link;
            if p < 0 {
                return x;
            }
            let gp = self.linked(p as u32).link;
            if gp < 0 {
                return p as u32;
            }
            self.linked_mut(x).link = gp;
            x = gp as u32;
        }
    }

    /// Finds the roots of `a` and `b`; when they differ, asks `decide` with
    /// both roots' size and value, and if it returns a value merges the two
    /// sets (the larger set's root stays root, `a`'s on equal sizes) and
    /// gives the union that value. Returns the new root if merged.
    ///
    /// # Panics
    /// When `a` or `b` is not an element.
    #[inline(always)]
    pub fn union_if(&mut self, a: u32, b: u32, decide: impl FnOnce(RootInfo, RootInfo) -> Option<f32>) -> Option<u32> {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return None;
        }
        let (na, nb) = (self.linked(ra), self.linked(rb));
        let info = |n: Node| RootInfo { size: n.link.unsigned_abs(), value: n.value };
        let value = decide(info(na), info(nb))?;
        // Sizes are -link: the larger set has the smaller link.
        let (root, child) = if na.link <= nb.link { (ra, rb) } else { (rb, ra) };
        *self.linked_mut(root) = Node { link: na.link + nb.link, value };
        self.linked_mut(child).link = root as i32;
        Some(root)
    }

    /// Merges the sets of roots `a` and `b` (distinct roots); the larger set's
    /// root, or `a` on equal sizes, becomes the root. Returns the new root,
    /// whose value is left as it was (the caller sets it).
    ///
    /// # Panics
    /// When `a` or `b` is not an element.
    #[inline]
    pub fn union_roots(&mut self, a: u32, b: u32) -> u32 {
        let (na, nb) = (self.node[a as usize].link, self.node[b as usize].link);
        assert!(a != b && na < 0 && nb < 0, "union_roots: {a} and {b} must be distinct roots");
        let (root, child) = if na <= nb { (a, b) } else { (b, a) };
        self.node[root as usize].link = na + nb;
        self.node[child as usize].link = root as i32;
        root
    }

    /// Size of the set whose root is `root`.
    #[inline]
    pub fn root_size(&self, root: u32) -> u32 {
        debug_assert!(self.node[root as usize].link < 0);
        self.node[root as usize].link.unsigned_abs()
    }

    /// Value of the set whose root is `root`.
    #[inline]
    pub fn value(&self, root: u32) -> f32 {
        self.node[root as usize].value
    }

    /// Sets the value of the set whose root is `root`.
    #[inline]
    pub fn set_value(&mut self, root: u32, value: f32) {
        self.node[root as usize].value = value;
    }

    /// Asks the processor to start loading element `x`'s record.
    #[inline]
    pub fn prefetch(&self, x: u32) {
        prefetch(self.node, x as usize);
    }

    /// Asks the processor to start loading the record of `x`'s parent (or
    /// of `x` if it is a root). Reads `x`'s record: prefetch it first.
    #[inline]
    pub fn prefetch_parent(&self, x: u32) {
        let p = self.node.get(x as usize).map_or(-1, |n| n.link);
        let is_root = (p >> 31) as u32;
        prefetch(self.node, ((x & is_root) | (p as u32 & !is_root)) as usize);
    }
}

/// Hints the processor to load `slice[i]` into the cache; does nothing
/// for an index out of range or on other architectures.
#[inline]
fn prefetch<T>(slice: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(r) = slice.get(i) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: `_mm_prefetch` needs SSE, which every x86-64 processor
        // has; a prefetch is only a hint and never faults, and the address
        // is that of a live element anyway.
        unsafe { _mm_prefetch::<_MM_HINT_T0>((r as *const T).cast()) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (slice, i);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unions_values_and_labels() {
        let mut ds = DisjointSets::default();
        ds.reset(6, 0.5);
        let (a, b) = (ds.find(4), ds.find(1));
        let r = ds.union_roots(a, b);
        assert_eq!(ds.root_size(r), 2);
        ds.forest().set_value(r, 7.0);
        let (a, b) = (ds.find(5), ds.find(1));
        let r = ds.union_roots(a, b);
        assert_eq!(ds.root_size(r), 3);
        assert_eq!(ds.find(5), ds.find(4));
        // The larger set's root stays root, with its value.
        let (r5, r0) = (ds.find(5), ds.find(0));
        assert_eq!(ds.forest().value(r5), 7.0);
        assert_eq!(ds.forest().value(r0), 0.5);
        assert_eq!(ds.find(5), ds.find(1));
        let mut out = vec![0; 6];
        assert_eq!(ds.write_labels(&mut out), 4);
        // Sets {0}, {1,4,5}, {2}, {3} numbered by first element.
        assert_eq!(out, vec![0, 1, 2, 3, 1, 1]);
    }

    #[test]
    fn labels_do_not_depend_on_union_order() {
        let pairs = [(0u32, 3u32), (3, 7), (2, 5), (8, 9), (9, 2)];
        let mut want = None;
        for rot in 0..pairs.len() {
            let mut ds = DisjointSets::default();
            ds.reset(10, 0.0);
            for i in 0..pairs.len() {
                let (x, y) = pairs[(i + rot) % pairs.len()];
                let (a, b) = (ds.find(y), ds.find(x));
                if a != b {
                    ds.union_roots(a, b);
                }
            }
            let mut out = vec![0; 10];
            let n = ds.write_labels(&mut out);
            assert_eq!(n, 5);
            match &want {
                None => want = Some(out),
                Some(w) => assert_eq!(&out, w),
            }
        }
        assert_eq!(want.unwrap(), vec![0, 1, 2, 0, 3, 2, 4, 0, 2, 2]);
    }

    #[test]
    fn union_if_asks_with_sizes_and_values() {
        let mut ds = DisjointSets::default();
        ds.reset(4, 1.0);
        let mut f = ds.forest();
        assert_eq!(f.union_if(0, 0, |_, _| Some(9.0)), None); // same set
        assert_eq!(f.union_if(0, 1, |_, _| None), None); // declined
        let r = f.union_if(0, 1, |x, y| {
            assert_eq!((x, y), (RootInfo { size: 1, value: 1.0 }, RootInfo { size: 1, value: 1.0 }));
            Some(5.0)
        });
        assert_eq!(r, Some(0));
        let r = f.union_if(3, 1, |x, y| {
            assert_eq!((x.size, y.size, y.value), (1, 2, 5.0));
            Some(6.0)
        });
        assert_eq!(r, Some(0)); // the larger set's root stays root
        assert_eq!((f.root_size(0), f.value(0)), (3, 6.0));
        assert_eq!(f.find(3), 0);
    }

    #[test]
    fn long_chains_are_found_and_sized() {
        // A thousand unions: every element still finds the one root.
        let n = 1000;
        let mut ds = DisjointSets::default();
        ds.reset(n, 0.0);
        for i in 1..n as u32 {
            let (a, b) = (ds.find(i - 1), ds.find(i));
            ds.union_roots(b, a);
        }
        let r = ds.find(0);
        assert_eq!(ds.root_size(r), n as u32);
        assert!((0..n as u32).all(|i| ds.find(i) == r));
    }
}
