//! A bounded store of reusable objects (scratch buffers, segmenters) kept
//! between calls, so that frame after frame of one size reuses memory that
//! is already faulted in, while memory sized for frames no longer seen is
//! let go.
//!
//! Each kept object has a *size*: the work it is sized for (values of a
//! buffer, pixels of a segmenter). [`Kept::take`] hands out the smallest one
//! of at least the size asked for, but only if it is at most [`FIT`] times
//! that size: a buffer sized for a 4000×3000 frame is not used for 640×480
//! ones (whose pages it would keep resident). Objects not taken for
//! `idle` takes are dropped, so after one huge frame and a few small ones
//! the memory of the huge one is returned. At most `max_items` objects, and
//! `max_total` of size in all, are kept; a put beyond that drops the least
//! recently used.
//!
//! Steady state (frames of one size, or of a few sizes in turn) takes and
//! puts the same objects back and allocates nothing.

/// How much larger than asked for a kept object may be and still be used.
pub const FIT: usize = 2;

/// What a [`Kept`] store holds.
pub trait Keep {
    /// The work the object is sized for, in the store's unit.
    fn size(&self) -> usize;
}

impl<T> Keep for Vec<T> {
    fn size(&self) -> usize {
        self.capacity()
    }
}

/// The store; see the [module documentation](self).
#[derive(Debug)]
pub struct Kept<T> {
    /// Objects and the take count at which each was put back.
    items: Vec<(T, u64)>,
    takes: u64,
    max_items: usize,
    max_total: usize,
    idle: u64,
}

impl<T: Keep> Kept<T> {
    /// An empty store keeping at most `max_items` objects of `max_total`
    /// size in all, each for at most `idle` takes without use.
    pub const fn new(max_items: usize, max_total: usize, idle: u64) -> Self {
        Self { items: Vec::new(), takes: 0, max_items, max_total, idle }
    }

    /// The smallest kept object of size in `[size, FIT·size]`, if any;
    /// objects unused for `idle` takes are dropped first.
    pub fn take(&mut self, size: usize) -> Option<T> {
        self.takes += 1;
        self.drop_idle();
        let fits = |s: usize| s >= size && s / FIT <= size;
        let best = self.items.iter().enumerate().filter(|(_, (t, _))| fits(t.size())).min_by_key(|(_, (t, _))| t.size());
        let i = best.map(|(i, _)| i)?;
        Some(self.items.swap_remove(i).0)
    }

    /// Keeps `t` for later takes, dropping the least recently used objects
    /// while the limits would be exceeded (`t` itself when it alone exceeds
    /// them).
    pub fn put(&mut self, t: T) {
        self.drop_idle();
        let size = t.size();
        if size == 0 || size > self.max_total || self.max_items == 0 {
            return;
        }
        while self.items.len() >= self.max_items || self.total() + size > self.max_total {
            let oldest = self.items.iter().enumerate().min_by_key(|(_, (_, at))| *at).map(|(i, _)| i);
            match oldest {
                Some(i) => drop(self.items.swap_remove(i)),
                None => return,
            }
        }
        self.items.push((t, self.takes));
    }

    /// The sizes of the kept objects, in all.
    pub fn total(&self) -> usize {
        self.items.iter().map(|(t, _)| t.size()).sum()
    }

    /// The number of kept objects.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether nothing is kept.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Drops everything kept.
    pub fn clear(&mut self) {
        self.items.clear();
    }

    fn drop_idle(&mut self) {
        let (now, idle) = (self.takes, self.idle);
        self.items.retain(|(_, at)| now - at <= idle);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store() -> Kept<Vec<u8>> {
        Kept::new(4, 1000, 8)
    }

    #[test]
    fn same_size_comes_back() {
        let mut k = store();
        let v = Vec::with_capacity(100);
        let p = v.as_ptr();
        k.put(v);
        let w = k.take(100).unwrap();
        assert_eq!(w.as_ptr(), p);
        assert!(k.take(100).is_none());
    }

    #[test]
    fn much_larger_is_not_used_and_goes_when_idle() {
        let mut k = store();
        k.put(Vec::with_capacity(900));
        for _ in 0..8 {
            let v = k.take(100).unwrap_or_else(|| Vec::with_capacity(100));
            assert_eq!(v.capacity(), 100, "nine times the size asked for is not used");
            k.put(v);
        }
        assert_eq!(k.total(), 900 + 100);
        assert!(k.take(100).is_some());
        assert_eq!(k.total(), 0, "the large one was idle for 9 takes");
        // At most FIT times larger is used.
        k.put(Vec::with_capacity(200));
        assert_eq!(k.take(100).map(|v| v.capacity()), Some(200));
    }

    #[test]
    fn limits_drop_the_least_recently_used() {
        let mut k = store();
        for s in [10, 20, 30, 40] {
            k.put(Vec::with_capacity(s));
        }
        assert_eq!(k.take(20).map(|v| v.capacity()), Some(20));
        k.put(Vec::with_capacity(20)); // now the most recent
        k.put(Vec::with_capacity(50)); // five items: the oldest (10) goes
        assert_eq!(k.len(), 4);
        assert_eq!(k.total(), 20 + 30 + 40 + 50);
        k.put(Vec::with_capacity(950)); // over 1000 in all: the oldest go until it fits
        assert!(k.total() <= 1000 && k.take(950).is_some());
        k.put(Vec::with_capacity(2000)); // alone over the limit: not kept
        k.put(Vec::new()); // nothing to keep
        assert!(k.len() == 1 && k.total() <= 50, "one of the two put last stays");
        k.clear();
        assert!(k.is_empty());
    }

    #[test]
    fn a_few_sizes_in_turn_keep_their_objects() {
        let mut k = store();
        for round in 0..50 {
            for s in [100, 400] {
                let v = k.take(s).unwrap_or_else(|| Vec::with_capacity(s));
                assert!(round == 0 || v.capacity() == s, "round {round}: a fresh one for {s}");
                k.put(v);
            }
        }
    }
}
