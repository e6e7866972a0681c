//! Allocation that reports failure instead of aborting the process.
//!
//! When the allocator refuses memory, Rust's collections call
//! `handle_alloc_error`, which aborts: for a library loaded into Python
//! that kills the interpreter ("memory allocation of N bytes failed",
//! SIGABRT) with no exception to catch. Buffers whose size the caller
//! decides — planes of an image, a number of superpixels times bins, a
//! grid, a trajectory's rows — are allocated here instead, and a refusal,
//! or a size beyond the address space, is [`TravError::OutOfMemory`]
//! naming the buffer and its size (Python: `MemoryError`).
//!
//! The functions do what their infallible counterparts do, with the same
//! growth policy (so no kernel changes speed or result): [`try_vec`] is
//! `vec![value; len]`, [`try_zeroed`] is `vec![0; len]` (memory from
//! `calloc`, as `vec!` gets for zeros), [`try_with_capacity`] is
//! `Vec::with_capacity`, [`try_resize`] is `Vec::resize` (amortised
//! growth), [`try_reserve`] is `Vec::reserve`, [`try_push`] is `Vec::push`,
//! [`try_collect`] and [`try_par_collect`] are `collect` of an iterator of
//! known length, and [`try_to_vec`] is `<[T]>::to_vec`. Fixed-size and
//! small allocations keep the ordinary collections.

use std::alloc::Layout;
use std::mem::size_of;

use rayon::prelude::*;

use crate::error::{Result, TravError};

/// The error for a buffer `what` of `len` values of `T` (the size saturates
/// at `usize::MAX` when it does not even fit a `usize`).
fn out_of_memory<T>(what: &'static str, len: usize) -> TravError {
    TravError::OutOfMemory { what, bytes: len.saturating_mul(size_of::<T>()) }
}

/// An empty vector with room for exactly `capacity` values.
///
/// # Errors
/// [`TravError::OutOfMemory`] naming `what` when the memory is refused.
pub fn try_with_capacity<T>(what: &'static str, capacity: usize) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(capacity).map_err(|_| out_of_memory::<T>(what, capacity))?;
    Ok(v)
}

/// `len` copies of `value` (`vec![value; len]`).
///
/// # Errors
/// [`TravError::OutOfMemory`] naming `what` when the memory is refused.
pub fn try_vec<T: Clone>(what: &'static str, len: usize, value: T) -> Result<Vec<T>> {
    let mut v = try_with_capacity(what, len)?;
    v.resize(len, value);
    Ok(v)
}

/// Types whose value with every byte zero is a valid value (their zero),
/// so that [`try_zeroed`] can hand out zeroed memory as such values.
///
/// # Safety
/// Implementors must have no padding, no invariant, and a valid all-zero
/// bit pattern.
pub unsafe trait Zeroable: Copy {}

macro_rules! zeroable {
    ($($t:ty),*) => { $(unsafe impl Zeroable for $t {})* };
}
// SAFETY: integers, floats (0.0) and bool (false) are valid all-zero.
zeroable!(u8, u16, u32, u64, usize, i8, i16, i32, i64, isize, f32, f64, bool);
// SAFETY: an array of zeroable values has no padding and is zero when
// every element is.
unsafe impl<T: Zeroable, const N: usize> Zeroable for [T; N] {}

/// `len` zeros (`vec![0; len]`, memory zeroed by the allocator, which for
/// a large buffer means fresh pages that are never written twice).
///
/// # Errors
/// [`TravError::OutOfMemory`] naming `what` when the memory is refused.
pub fn try_zeroed<T: Zeroable>(what: &'static str, len: usize) -> Result<Vec<T>> {
    let layout = Layout::array::<T>(len).map_err(|_| out_of_memory::<T>(what, len))?;
    if layout.size() == 0 {
        // Nothing to allocate (len 0, or a zero-sized T): a dangling vector.
        let mut v = Vec::new();
        // SAFETY: a zero-sized layout needs no memory and the values are
        // valid zeros (`Zeroable`); a zero-sized T has capacity usize::MAX.
        unsafe {
            if len > 0 {
                v.set_len(len);
            }
        }
        return Ok(v);
    }
    // SAFETY: the layout has a non-zero size.
    let ptr = unsafe { std::alloc::alloc_zeroed(layout) } as *mut T;
    if ptr.is_null() {
        return Err(out_of_memory::<T>(what, len));
    }
    // SAFETY: `ptr` comes from the global allocator with the layout of
    // `len` values of `T` (what `Vec` itself uses for that capacity), and
    // every value is initialised: all-zero bytes are a valid `T`
    // (`Zeroable`).
    Ok(unsafe { Vec::from_raw_parts(ptr, len, len) })
}

/// Room for at least `additional` more values in `v` (`Vec::reserve`,
/// amortised: nothing is allocated when there is room already).
///
/// # Errors
/// [`TravError::OutOfMemory`] naming `what` (with the size of `v` and the
/// values to come) when the memory is refused.
pub fn try_reserve<T>(what: &'static str, v: &mut Vec<T>, additional: usize) -> Result<()> {
    v.try_reserve(additional).map_err(|_| out_of_memory::<T>(what, v.len().saturating_add(additional)))
}

/// Resizes `v` to `len` values, new ones `value` (`Vec::resize`: the
/// capacity grows as it would there, and nothing is allocated when `len`
/// fits).
///
/// # Errors
/// [`TravError::OutOfMemory`] naming `what` when the memory is refused;
/// `v` is unchanged then.
pub fn try_resize<T: Clone>(what: &'static str, v: &mut Vec<T>, len: usize, value: T) -> Result<()> {
    try_reserve(what, v, len.saturating_sub(v.len()))?;
    v.resize(len, value);
    Ok(())
}

/// Resizes `v` to `len` values, new ones made by `f` (`Vec::resize_with`).
///
/// # Errors
/// As [`try_resize`].
pub fn try_resize_with<T>(what: &'static str, v: &mut Vec<T>, len: usize, f: impl FnMut() -> T) -> Result<()> {
    try_reserve(what, v, len.saturating_sub(v.len()))?;
    v.resize_with(len, f);
    Ok(())
}

/// Appends `value` to `v` (`Vec::push`).
///
/// # Errors
/// As [`try_reserve`]; `v` is unchanged then.
#[inline]
pub fn try_push<T>(what: &'static str, v: &mut Vec<T>, value: T) -> Result<()> {
    try_reserve(what, v, 1)?;
    v.push(value);
    Ok(())
}

/// The values of `iter` (`iter.collect()`), allocated once for its length.
///
/// # Errors
/// As [`try_with_capacity`].
pub fn try_collect<T>(what: &'static str, iter: impl ExactSizeIterator<Item = T>) -> Result<Vec<T>> {
    let mut v = try_with_capacity(what, iter.len())?;
    v.extend(iter);
    Ok(v)
}

/// The values of the parallel `iter` (`iter.collect()`), allocated once
/// for its length and written in place by the pool.
///
/// # Errors
/// As [`try_with_capacity`].
pub fn try_par_collect<T: Send>(what: &'static str, iter: impl IndexedParallelIterator<Item = T>) -> Result<Vec<T>> {
    let mut v = try_with_capacity(what, iter.len())?;
    v.par_extend(iter);
    Ok(v)
}

/// A copy of `values` (`<[T]>::to_vec`).
///
/// # Errors
/// As [`try_with_capacity`].
pub fn try_to_vec<T: Clone>(what: &'static str, values: &[T]) -> Result<Vec<T>> {
    let mut v = try_with_capacity(what, values.len())?;
    v.extend_from_slice(values);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A request the allocator must refuse: half the address space.
    const HUGE: usize = usize::MAX / 2 / 8;

    fn assert_oom(e: TravError, what: &str, bytes: usize) {
        assert_eq!(e, TravError::OutOfMemory { what: "test buffer", bytes });
        let msg = e.to_string();
        assert!(msg.starts_with(what) && msg.contains("out of memory"), "{msg}");
    }

    #[test]
    fn refused_requests_are_errors_not_aborts() {
        // usize::MAX / 2 bytes of u64: more than any machine has (and
        // beyond isize::MAX with any rounding up).
        assert_oom(try_with_capacity::<u64>("test buffer", HUGE).unwrap_err(), "test buffer", HUGE * 8);
        assert_oom(try_vec("test buffer", HUGE, 7u64).unwrap_err(), "test buffer", HUGE * 8);
        assert_oom(try_zeroed::<u64>("test buffer", HUGE).unwrap_err(), "test buffer", HUGE * 8);
        let mut v = vec![1u64; 3];
        assert_oom(try_resize("test buffer", &mut v, HUGE, 0).unwrap_err(), "test buffer", HUGE * 8);
        assert_eq!(v, [1, 1, 1], "unchanged after a refusal");
        assert_oom(try_resize_with("test buffer", &mut v, HUGE, || 0).unwrap_err(), "test buffer", HUGE * 8);
        assert_oom(try_reserve("test buffer", &mut v, HUGE - 3).unwrap_err(), "test buffer", HUGE * 8);
        assert_eq!(v, [1, 1, 1]);
    }

    #[test]
    fn capacity_overflow_is_an_error_too() {
        // More bytes than a usize holds: the size saturates.
        assert_oom(try_zeroed::<u64>("test buffer", usize::MAX).unwrap_err(), "test buffer", usize::MAX);
        assert_oom(try_with_capacity::<[f64; 6]>("test buffer", usize::MAX / 8).unwrap_err(), "test buffer", usize::MAX);
        let mut v = vec![0u8; 2];
        assert_oom(try_reserve("test buffer", &mut v, usize::MAX).unwrap_err(), "test buffer", usize::MAX);
        assert!(e_message(usize::MAX).contains("more than"), "{}", e_message(usize::MAX));
    }

    fn e_message(bytes: usize) -> String {
        TravError::OutOfMemory { what: "test buffer", bytes }.to_string()
    }

    #[test]
    fn the_message_says_what_and_how_big() {
        let msg = e_message(3 << 30);
        assert_eq!(msg, "test buffer: out of memory: could not allocate 3221225472 bytes (3.0 GiB)");
        assert_eq!(e_message(1536), "test buffer: out of memory: could not allocate 1536 bytes (1.5 KiB)");
    }

    #[test]
    fn successful_requests_match_the_infallible_ones() {
        assert_eq!(try_vec("v", 5, 3i32).unwrap(), vec![3; 5]);
        assert_eq!(try_zeroed::<f32>("v", 1000).unwrap(), vec![0.0; 1000]);
        assert_eq!(try_zeroed::<[f64; 3]>("v", 4).unwrap(), vec![[0.0; 3]; 4]);
        assert_eq!(try_zeroed::<bool>("v", 0).unwrap(), Vec::<bool>::new());
        assert_eq!(try_zeroed::<[u8; 0]>("v", 9).unwrap().len(), 9);
        let c = try_with_capacity::<u16>("v", 77).unwrap();
        assert!(c.is_empty() && c.capacity() == 77);
        let mut v = vec![1u8, 2];
        try_resize("v", &mut v, 4, 9).unwrap();
        assert_eq!(v, [1, 2, 9, 9]);
        try_resize("v", &mut v, 1, 0).unwrap();
        assert_eq!(v, [1]);
        let cap = v.capacity();
        try_resize_with("v", &mut v, 3, || 5).unwrap();
        assert_eq!((v.as_slice(), v.capacity()), (&[1, 5, 5][..], cap), "no allocation when it fits");
        try_push("v", &mut v, 6).unwrap();
        assert_eq!(v, [1, 5, 5, 6]);
        assert_eq!(try_to_vec("v", &v[1..]).unwrap(), [5, 5, 6]);
        assert_eq!(try_collect("v", (0..4).map(|i| i * 2)).unwrap(), [0, 2, 4, 6]);
        let par = try_par_collect("v", (0..10_000u32).into_par_iter().map(|i| i ^ 5)).unwrap();
        assert_eq!(par, (0..10_000u32).map(|i| i ^ 5).collect::<Vec<_>>());
        assert_eq!(par.capacity(), 10_000);
    }
}
