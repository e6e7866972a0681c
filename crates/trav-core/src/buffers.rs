//! A small process-wide pool of large `f32` buffers, so that kernels called
//! frame after frame reuse their scratch planes instead of asking the
//! allocator for fresh pages each time.
//!
//! Large allocations are served by fresh memory mappings whose every page
//! faults on first touch; for SLIC on a 640×480 image that was about 2,500
//! page faults (10 MB) per call, a sixth of its run time. Buffers handed back
//! with [`give`] are kept (at most [`MAX_BUFFERS`], [`MAX_BYTES`] in all)
//! and handed out again by [`take`]. Contents are never reused: a taken
//! buffer is empty and must be filled by its user.

use std::sync::Mutex;

use crate::error::Result;
use crate::fallible::try_with_capacity;

/// Most buffers kept.
pub const MAX_BUFFERS: usize = 12;
/// Most bytes kept in all.
pub const MAX_BYTES: usize = 256 << 20;

static POOL: Mutex<Vec<Vec<f32>>> = Mutex::new(Vec::new());

/// An empty vector with capacity for at least `len` values: the smallest
/// pooled one that fits, or a new one.
///
/// # Errors
/// [`crate::TravError::OutOfMemory`] naming `what` when a new one cannot
/// be allocated.
pub fn take(what: &'static str, len: usize) -> Result<Vec<f32>> {
    if let Ok(mut pool) = POOL.lock() {
        let best = pool.iter().enumerate().filter(|(_, v)| v.capacity() >= len).min_by_key(|(_, v)| v.capacity());
        if let Some((i, _)) = best {
            let mut v = pool.swap_remove(i);
            v.clear();
            return Ok(v);
        }
    }
    try_with_capacity(what, len)
}

/// Hands a buffer back for later [`take`]s (dropped when the pool is full).
pub fn give(v: Vec<f32>) {
    if v.capacity() == 0 {
        return;
    }
    if let Ok(mut pool) = POOL.lock() {
        let held: usize = pool.iter().map(|b| b.capacity() * 4).sum();
        if pool.len() < MAX_BUFFERS && held + v.capacity() * 4 <= MAX_BYTES {
            pool.push(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_come_back_empty_and_big_enough() {
        let mut v = take("test", 1000).unwrap();
        assert!(v.capacity() >= 1000 && v.is_empty());
        v.extend(std::iter::repeat(1.0).take(1000));
        let ptr = v.as_ptr();
        give(v);
        // Another test may take it first; if we get it, it is empty.
        let w = take("test", 500).unwrap();
        assert!(w.capacity() >= 500 && w.is_empty());
        if w.as_ptr() == ptr {
            assert!(w.capacity() >= 1000);
        }
        give(w);
        give(Vec::new()); // nothing to keep
    }

    #[test]
    fn a_buffer_too_large_is_an_error() {
        let e = take("test planes", usize::MAX / 8).unwrap_err();
        assert!(matches!(e, crate::TravError::OutOfMemory { what: "test planes", .. }), "{e:?}");
    }
}
