//! Disjoint sets over pixel indices: union by size, path compression, and
//! a `u32` value per set.
//!
//! The structure behind graph-based segmentation: each set is a region, its
//! value the region's merge threshold. The data a lookup touches is kept
//! small, because random accesses to it dominate the segmentation of large
//! images:
//!
//! * one `u32` *word* per element: a parent index, or for a root the flag
//!   `ROOT` and the index of the set's record — 4 bytes a pixel, 1.2 MB at
//!   640×480, which stays in a 2 MB L2 cache;
//! * a dense array of records (size and value), one per set that has ever
//!   grown, allocated at its first union. Every singleton shares record 0
//!   (size 1, the initial value), which is never written, so singletons
//!   need no record of their own and the records in use are few and hot.
//!   Record 1 is the spare.
//!
//! [`Forest::union_if`] merges without a branch on the decision: when the
//! caller declines, its stores go to a spare word and a spare record. On
//! segmentation's unpredictable decisions this beats a mispredicted branch
//! per edge.
//!
//! Roots are an implementation detail: the labels handed out by
//! [`DisjointSets::write_labels`] depend only on the partition.

use crate::error::Result;
use crate::fallible::try_resize;

/// Flag of a root's word; the low bits are its record index.
const ROOT: u32 = 1 << 31;

/// Flag of a root's word once [`DisjointSets::write_labels`] has numbered
/// its set; the low bits are then the label.
const LABELLED: u32 = 1 << 30;

/// Record indices (and labels) are the low 30 bits of a root's word.
const INDEX_MASK: u32 = LABELLED - 1;

/// The spare record, which takes declined stores.
const SPARE_RECORD: u32 = 1;

/// The first record allocated to a set.
const FIRST_RECORD: u32 = 2;

/// Largest number of elements: every index, and one spare, must fit
/// 30 bits.
pub const MAX_ELEMENTS: usize = INDEX_MASK as usize - 1;

/// A set's size and value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(C, align(8))]
pub struct Record {
    /// Number of elements.
    pub size: u32,
    /// The set's value.
    pub value: u32,
}

/// A partition of `0..n` into disjoint sets, each with a `u32` value.
#[derive(Debug, Clone, Default)]
pub struct DisjointSets {
    /// Parent index, or `ROOT | record index` for a root; one spare word
    /// at index `n` takes declined stores.
    word: Vec<u32>,
    /// Record 0 is every singleton's; record 1 takes declined stores.
    record: Vec<Record>,
    /// Records in use (the next one to allocate).
    used: u32,
    /// Elements (`word.len() - 1`).
    n: usize,
}

/// A root found by [`Forest::find`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Root {
    /// Index of the root element.
    pub index: u32,
    /// Its record's index (0 for a singleton).
    record: u32,
}

impl DisjointSets {
    /// Resets to `n` singletons of value `value`, reusing the buffers.
    ///
    /// # Errors
    /// [`crate::TravError::OutOfMemory`] when the buffers (8 bytes an
    /// element) cannot be allocated; the sets are then empty.
    ///
    /// # Panics
    /// When `n` exceeds [`MAX_ELEMENTS`] (callers check image sizes first).
    pub fn reset(&mut self, n: usize, value: u32) -> Result<()> {
        assert!(n <= MAX_ELEMENTS, "DisjointSets: {n} elements do not fit 30-bit indices");
        const WHAT: &str = "felzenszwalb: the regions (disjoint sets of pixels)";
        // Empty (one spare word) until the buffers are there.
        self.n = 0;
        self.word.clear();
        self.word.push(ROOT);
        try_resize(WHAT, &mut self.word, n + 1, ROOT)?;
        // Each union of two singletons allocates a record: at most n / 2,
        // after the singletons' and the spare one. Their contents are
        // written when allocated.
        let records = n / 2 + FIRST_RECORD as usize;
        if self.record.len() < records {
            try_resize(WHAT, &mut self.record, records, Record { size: 0, value: 0 })?;
        }
        self.n = n;
        self.record[0] = Record { size: 1, value };
        self.used = FIRST_RECORD;
        Ok(())
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when there are no elements.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The sets as a [`Forest`] over plain slices, for hot loops (the
    /// compiler keeps the slices in registers across stores to them).
    #[inline]
    pub fn forest(&mut self) -> Forest<'_> {
        Forest {
            word: &mut self.word,
            record: &mut self.record[..self.n / 2 + FIRST_RECORD as usize],
            used: self.used,
            used_out: &mut self.used,
            spare_word: self.n as u32,
        }
    }

    /// Writes the label of every element to `out` (same length): sets are
    /// numbered 0, 1, … in order of their first element. Returns the number
    /// of sets. The partition is consumed (roots' words become labels):
    /// [`reset`](DisjointSets::reset) before reuse.
    pub fn write_labels(&mut self, out: &mut [i32]) -> usize {
        assert_eq!(out.len(), self.n, "label buffer length");
        let mut next = 0u32;
        let mut f = self.forest();
        for (x, o) in out.iter_mut().enumerate() {
            let r = f.find(x as u32);
            // `find` stops at any word with the ROOT flag, labelled or not.
            let slot = f.linked_mut(r.index);
            if *slot & LABELLED == 0 {
                *slot = ROOT | LABELLED | next;
                next += 1;
            }
            *o = (*slot & INDEX_MASK) as i32;
        }
        next as usize
    }
}

/// A mutable view of [`DisjointSets`] as plain slices.
#[derive(Debug)]
pub struct Forest<'a> {
    word: &'a mut [u32],
    record: &'a mut [Record],
    /// Records in use, kept here (in a register, in hot loops) and written
    /// back when the view is dropped.
    used: u32,
    used_out: &'a mut u32,
    spare_word: u32,
}

impl Drop for Forest<'_> {
    fn drop(&mut self) {
        *self.used_out = self.used;
    }
}

// Invariants of `Forest` (and `DisjointSets`): every parent index stored in
// a word is an element's index (`< n < word.len()`), and every record index
// in a root's word is below `record.len()`. Parents are
// written only by `find` (an index reached by following parents) and
// `union_if` (indices of roots found from checked indices, or the spare),
// and records are allocated at most once per union of two singletons
// (at most n / 2 of them, after the first two). Following parents and record
// indices therefore needs no bounds check; indices that come from callers
// are always checked.
impl Forest<'_> {
    /// The word at `i`, which must be an index reached by following
    /// parents (see the invariants above).
    #[inline(always)]
    fn linked(&self, i: u32) -> u32 {
        debug_assert!((i as usize) < self.word.len());
        // SAFETY: `i` was read from a parent link, and links are valid indices.
        unsafe { *self.word.get_unchecked(i as usize) }
    }

    #[inline(always)]
    fn linked_mut(&mut self, i: u32) -> &mut u32 {
        debug_assert!((i as usize) < self.word.len());
        // SAFETY: as in `linked`.
        unsafe { self.word.get_unchecked_mut(i as usize) }
    }

    /// A shorter-lived view of the same sets. A hot loop that works on a
    /// local view keeps its fields in registers (through a `&mut Forest`
    /// the compiler reloads them after every store).
    #[inline(always)]
    pub fn reborrow(&mut self) -> Forest<'_> {
        Forest {
            word: &mut *self.word,
            record: &mut *self.record,
            used: self.used,
            used_out: &mut self.used,
            spare_word: self.spare_word,
        }
    }

    /// The root of the set holding `x`.
    ///
    /// An element at depth 0 or 1 — nearly all of them — is resolved with
    /// a bit mask instead of a branch (branch mispredictions, as much as
    /// memory, limit segmentation); deeper ones take a separate path that
    /// points every element on the way at the root.
    ///
    /// # Panics
    /// When `x` is not an element.
    #[inline(always)]
    pub fn find(&mut self, x: u32) -> Root {
        assert!(x < self.spare_word, "find: not an element");
        // SAFETY: checked just above.
        unsafe { self.find_unchecked(x) }
    }

    /// [`find`](Forest::find) without checking `x`, for hot loops whose
    /// elements are valid by construction.
    ///
    /// # Safety
    /// `x` must be an element (below the number of elements).
    #[inline(always)]
    pub unsafe fn find_unchecked(&mut self, x: u32) -> Root {
        debug_assert!(x < self.spare_word, "find: not an element");
        let w = self.linked(x);
        // Its parent, or x itself for a root: a conditional move.
        let up = if w & ROOT != 0 { x } else { w };
        // For a root this reads its own word again, from L1.
        let w2 = self.linked(up);
        if w2 & ROOT != 0 {
            Root { index: up, record: w2 & INDEX_MASK }
        } else {
            find_deep(self.word, x, w2)
        }
    }

    /// True when `x` and `y` are certainly in one set: when they share a
    /// parent, or one is the other's parent (without following links any
    /// further). False says nothing. Sets only grow, so once true it stays
    /// true.
    ///
    /// # Panics
    /// When `x` or `y` is not an element.
    #[inline(always)]
    pub fn surely_joined(&self, x: u32, y: u32) -> bool {
        assert!(x < self.spare_word && y < self.spare_word, "surely_joined: not an element");
        // SAFETY: checked just above.
        unsafe { self.surely_joined_unchecked(x, y) }
    }

    /// [`surely_joined`](Forest::surely_joined) without checking `x` and
    /// `y`.
    ///
    /// # Safety
    /// `x` and `y` must be elements.
    #[inline(always)]
    pub unsafe fn surely_joined_unchecked(&self, x: u32, y: u32) -> bool {
        debug_assert!(x < self.spare_word && y < self.spare_word, "surely_joined: not an element");
        let up = |x: u32| {
            let w = self.linked(x);
            if w & ROOT != 0 {
                x
            } else {
                w
            }
        };
        up(up(x)) == up(up(y))
    }

    /// The size and value of the set whose root is `root`.
    #[inline(always)]
    pub fn record(&self, root: Root) -> Record {
        debug_assert!((root.record as usize) < self.record.len());
        // SAFETY: record indices in roots' words are in bounds (see the
        // invariants).
        unsafe { *self.record.get_unchecked(root.record as usize) }
    }

    /// Merges the sets of the distinct roots `a` and `b` (from
    /// [`find`](Forest::find), with no union since) when `merge` is true,
    /// giving the union `value`; `ra` and `rb` are their records. The
    /// larger set's root, or `a`'s on equal sizes, stays root. Does nothing
    /// when `merge` is false, without branching on it. Returns the size of
    /// the union (whether merged or not).
    #[inline(always)]
    pub fn union_if(&mut self, merge: bool, a: Root, b: Root, ra: Record, rb: Record, value: u32) -> u32 {
        debug_assert!(!merge || a.index != b.index);
        let size = ra.size + rb.size;
        let a_root = ra.size >= rb.size;
        let (root, child) = if a_root { (a, b) } else { (b, a) };
        // A singleton growing gets a record of its own.
        let fresh = root.record == 0;
        let record = if fresh { self.used } else { root.record };
        self.used += (merge & fresh) as u32;
        // Declined: the stores go to the spares, so that later lookups of
        // these roots do not wait for them.
        let (root_at, child_at, record_at) = if merge {
            (root.index, child.index, record)
        } else {
            (self.spare_word, self.spare_word, SPARE_RECORD)
        };
        debug_assert!((record_at as usize) < self.record.len() && (root_at as usize) < self.word.len());
        // SAFETY: indices of roots and the spares are in bounds; the
        // record index is the spare, a root's, or `used`, which stays in
        // bounds (at most n / 2 unions of singletons).
        unsafe {
            *self.record.get_unchecked_mut(record_at as usize) = Record { size, value };
            *self.word.get_unchecked_mut(root_at as usize) = ROOT | record;
            *self.word.get_unchecked_mut(child_at as usize) = root.index;
        }
        size
    }
}

/// [`Forest::find`] for `x` at depth 2 or more; `up2` is its grandparent.
/// A function of the words alone, so that the hot loops calling `find`
/// keep the rest of the forest in registers.
#[cold]
#[inline(never)]
fn find_deep(word: &mut [u32], x: u32, up2: u32) -> Root {
    // SAFETY (all accesses): indices are parent links, valid by the
    // invariants of `Forest`.
    let at = |word: &[u32], i: u32| unsafe { *word.get_unchecked(i as usize) };
    let mut r = up2;
    let mut w = at(word, r);
    while w & ROOT == 0 {
        r = w;
        w = at(word, r);
    }
    // Point the path at the root.
    let mut y = x;
    while y != r {
        let next = at(word, y);
        unsafe { *word.get_unchecked_mut(y as usize) = r };
        y = next;
    }
    Root { index: r, record: w & INDEX_MASK }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Merges the sets of `x` and `y` if distinct, with `value`; returns
    /// whether it did.
    fn join(f: &mut Forest<'_>, x: u32, y: u32, value: u32) -> bool {
        let (a, b) = (f.find(x), f.find(y));
        let merge = a != b;
        f.union_if(merge, a, b, f.record(a), f.record(b), value);
        merge
    }

    fn size_and_value(f: &mut Forest<'_>, x: u32) -> (u32, u32) {
        let r = f.find(x);
        let rec = f.record(r);
        (rec.size, rec.value)
    }

    #[test]
    fn unions_values_and_labels() {
        let mut ds = DisjointSets::default();
        ds.reset(6, 5).unwrap();
        let mut f = ds.forest();
        assert!(join(&mut f, 4, 1, 7));
        assert_eq!(size_and_value(&mut f, 1), (2, 7));
        assert!(join(&mut f, 5, 1, 9));
        assert!(!join(&mut f, 4, 5, 0));
        assert_eq!(size_and_value(&mut f, 4), (3, 9));
        assert_eq!(f.find(4), f.find(5));
        // Untouched sets keep the initial value.
        assert_eq!(size_and_value(&mut f, 0), (1, 5));
        assert_eq!(size_and_value(&mut f, 3), (1, 5));
        drop(f);
        let mut out = vec![0; 6];
        assert_eq!(ds.write_labels(&mut out), 4);
        // Sets {0}, {1,4,5}, {2}, {3} numbered by first element.
        assert_eq!(out, vec![0, 1, 2, 3, 1, 1]);
    }

    #[test]
    fn declined_unions_change_nothing() {
        let mut ds = DisjointSets::default();
        ds.reset(4, 3).unwrap();
        let mut f = ds.forest();
        join(&mut f, 0, 1, 8);
        for (x, y) in [(0, 2), (2, 3), (1, 3)] {
            let (a, b) = (f.find(x), f.find(y));
            assert_eq!(f.union_if(false, a, b, f.record(a), f.record(b), 99), f.record(a).size + 1);
        }
        assert_eq!(size_and_value(&mut f, 1), (2, 8));
        assert_eq!(size_and_value(&mut f, 2), (1, 3));
        assert_eq!(size_and_value(&mut f, 3), (1, 3));
        drop(f);
        let mut out = vec![0; 4];
        assert_eq!(ds.write_labels(&mut out), 3);
        assert_eq!(out, vec![0, 0, 1, 2]);
    }

    #[test]
    fn larger_set_keeps_its_root() {
        let mut ds = DisjointSets::default();
        ds.reset(5, 0).unwrap();
        let mut f = ds.forest();
        join(&mut f, 0, 1, 0);
        join(&mut f, 0, 2, 0);
        let big = f.find(0).index;
        // The singleton 4 joins the 3-set, given first or second.
        join(&mut f, 4, 2, 1);
        assert_eq!(f.find(4).index, big);
        join(&mut f, 3, 4, 2);
        assert_eq!(f.find(3).index, big);
        assert_eq!(size_and_value(&mut f, 3), (5, 2));
    }

    #[test]
    fn labels_do_not_depend_on_union_order() {
        let pairs = [(0u32, 3u32), (3, 7), (2, 5), (8, 9), (9, 2)];
        let mut want = None;
        for rot in 0..pairs.len() {
            let mut ds = DisjointSets::default();
            ds.reset(10, 0).unwrap();
            let mut f = ds.forest();
            for i in 0..pairs.len() {
                let (x, y) = pairs[(i + rot) % pairs.len()];
                join(&mut f, y, x, 0);
            }
            drop(f);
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
    fn deep_paths_are_found_and_compressed() {
        // Merging equal-size trees by their roots, without finds that
        // compress: depth grows to log2 n.
        let n = 1024u32;
        let mut ds = DisjointSets::default();
        ds.reset(n as usize, 3).unwrap();
        let mut f = ds.forest();
        let mut step = 1;
        while step < n {
            for i in (0..n).step_by(2 * step as usize) {
                let root = |f: &Forest<'_>, j: u32| Root { index: j, record: f.word[j as usize] & INDEX_MASK };
                let (a, b) = (root(&f, i), root(&f, i + step));
                assert!(f.word[i as usize] & ROOT != 0 && f.word[(i + step) as usize] & ROOT != 0);
                f.union_if(true, a, b, f.record(a), f.record(b), step);
            }
            step *= 2;
        }
        let r = f.find(n - 1);
        assert_eq!((r.index, f.record(r)), (0, Record { size: n, value: n / 2 }));
        // After the find, n - 1 points straight at the root.
        assert_eq!(f.word[(n - 1) as usize], 0);
        assert!((0..n).all(|i| f.find(i) == r));
        drop(f);
        let mut out = vec![0; n as usize];
        assert_eq!(ds.write_labels(&mut out), 1);
        assert!(out.iter().all(|&l| l == 0));
    }

    #[test]
    fn every_pairing_fits_the_records() {
        // n / 2 unions of singletons: the most records a partition needs.
        for n in [1usize, 2, 3, 7, 8] {
            let mut ds = DisjointSets::default();
            ds.reset(n, 0).unwrap();
            let mut f = ds.forest();
            for i in (0..n as u32).step_by(2).filter(|&i| i + 1 < n as u32) {
                assert!(join(&mut f, i, i + 1, i));
            }
            assert_eq!(f.used as usize, n / 2 + FIRST_RECORD as usize);
            for i in (0..n as u32).step_by(2).filter(|&i| i + 1 < n as u32) {
                assert_eq!(size_and_value(&mut f, i + 1), (2, i));
            }
            drop(f);
            let mut out = vec![0; n];
            assert_eq!(ds.write_labels(&mut out), n.div_ceil(2));
        }
    }
}
