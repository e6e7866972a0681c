//! Disjoint sets over pixel indices: union by size, path halving.
//!
//! The structure behind graph-based segmentation: each set is a region, its
//! root stores the region's size. Roots are an implementation detail; the
//! labels handed out by [`DisjointSets::write_labels`] depend only on the
//! partition, never on which element became root.

/// A partition of `0..n` into disjoint sets.
#[derive(Debug, Clone, Default)]
pub struct DisjointSets {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl DisjointSets {
    /// Resets to `n` singletons, reusing the buffers.
    ///
    /// # Panics
    /// When `n` exceeds `u32::MAX` (callers check image sizes first).
    pub fn reset(&mut self, n: usize) {
        assert!(n <= u32::MAX as usize, "DisjointSets: {n} elements do not fit u32 indices");
        self.parent.clear();
        self.parent.extend(0..n as u32);
        self.size.clear();
        self.size.resize(n, 1);
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.parent.len()
    }

    /// True when there are no elements.
    pub fn is_empty(&self) -> bool {
        self.parent.is_empty()
    }

    /// Root of the set holding `x`, halving the path on the way.
    #[inline]
    pub fn find(&mut self, mut x: u32) -> u32 {
        loop {
            let p = self.parent[x as usize];
            if p == x {
                return x;
            }
            let gp = self.parent[p as usize];
            self.parent[x as usize] = gp;
            x = gp;
        }
    }

    /// Merges the sets of roots `a` and `b` (distinct roots); the larger set's
    /// root, or `a` on equal sizes, becomes the root. Returns the new root.
    #[inline]
    pub fn union_roots(&mut self, a: u32, b: u32) -> u32 {
        debug_assert!(a != b && self.parent[a as usize] == a && self.parent[b as usize] == b);
        let (sa, sb) = (self.size[a as usize], self.size[b as usize]);
        let (root, child) = if sa >= sb { (a, b) } else { (b, a) };
        self.parent[child as usize] = root;
        self.size[root as usize] = sa + sb;
        root
    }

    /// Size of the set whose root is `root`.
    #[inline]
    pub fn root_size(&self, root: u32) -> u32 {
        self.size[root as usize]
    }

    /// Points every element straight at its root, so that
    /// [`DisjointSets::flat_root`] is one load.
    pub fn flatten(&mut self) {
        for x in 0..self.parent.len() as u32 {
            let r = self.find(x);
            self.parent[x as usize] = r;
        }
    }

    /// Root of `x` after [`DisjointSets::flatten`] (and no union since).
    #[inline]
    pub fn flat_root(&self, x: u32) -> u32 {
        self.parent[x as usize]
    }

    /// Writes the label of every element to `out` (same length): sets are
    /// numbered 0, 1, … in order of their first element. Returns the number
    /// of sets. Set sizes are consumed (their buffer numbers the roots), so
    /// the structure must be [`reset`](DisjointSets::reset) before reuse.
    pub fn write_labels(&mut self, out: &mut [i32]) -> usize {
        assert_eq!(out.len(), self.parent.len(), "label buffer length");
        const UNSEEN: u32 = u32::MAX;
        self.size.fill(UNSEEN);
        let mut next = 0u32;
        for (x, o) in out.iter_mut().enumerate() {
            let r = self.find(x as u32) as usize;
            if self.size[r] == UNSEEN {
                self.size[r] = next;
                next += 1;
            }
            *o = self.size[r] as i32;
        }
        next as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unions_and_labels() {
        let mut ds = DisjointSets::default();
        ds.reset(6);
        let (a, b) = (ds.find(4), ds.find(1));
        let r = ds.union_roots(a, b);
        assert_eq!(ds.root_size(r), 2);
        let (a, b) = (ds.find(5), ds.find(1));
        let r = ds.union_roots(a, b);
        assert_eq!(ds.root_size(r), 3);
        assert_eq!(ds.find(5), ds.find(4));
        ds.flatten();
        assert_eq!(ds.flat_root(5), ds.flat_root(1));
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
            ds.reset(10);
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
}
