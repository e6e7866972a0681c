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
//!
//! What is kept follows the frames being processed (see [`crate::kept`]): a
//! buffer more than twice as large as asked for is not handed out, and one
//! not taken for [`IDLE_TAKES`] takes is freed. After one 4000×3000 SLIC
//! call (five 48 MB planes kept), a few 640×480 calls free those planes and
//! keep six of 1.2 MB instead. [`release`] frees everything at once.

use std::sync::Mutex;

use crate::error::Result;
use crate::fallible::try_with_capacity;
use crate::kept::Kept;

/// Most buffers kept.
pub const MAX_BUFFERS: usize = 12;
/// Most bytes kept in all.
pub const MAX_BYTES: usize = 256 << 20;

/// Takes after which a buffer not taken is freed: about eight SLIC calls
/// (six takes each).
pub const IDLE_TAKES: u64 = 4 * MAX_BUFFERS as u64;

static POOL: Mutex<Kept<Vec<f32>>> = Mutex::new(Kept::new(MAX_BUFFERS, MAX_BYTES / 4, IDLE_TAKES));

/// An empty vector with capacity for at least `len` values: the smallest
/// pooled one that fits (at most twice as large), or a new one.
///
/// # Errors
/// [`crate::TravError::OutOfMemory`] naming `what` when a new one cannot
/// be allocated.
pub fn take(what: &'static str, len: usize) -> Result<Vec<f32>> {
    if let Some(mut v) = POOL.lock().ok().and_then(|mut pool| pool.take(len)) {
        v.clear();
        return Ok(v);
    }
    try_with_capacity(what, len)
}

/// Hands a buffer back for later [`take`]s (the least recently used are
/// dropped when the pool is full).
pub fn give(v: Vec<f32>) {
    if let Ok(mut pool) = POOL.lock() {
        pool.put(v);
    }
}

/// Bytes of the buffers kept now.
pub fn held_bytes() -> usize {
    POOL.lock().map(|p| p.total() * std::mem::size_of::<f32>()).unwrap_or(0)
}

/// Frees every kept buffer (the next calls allocate theirs afresh).
pub fn release() {
    if let Ok(mut pool) = POOL.lock() {
        pool.clear();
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
