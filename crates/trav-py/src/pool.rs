//! The thread pool every kernel runs on.
//!
//! By default kernels use rayon's global pool (one thread per core, or
//! `RAYON_NUM_THREADS`). `travrs.set_num_threads(n)` swaps in a dedicated
//! pool so that a robot can leave cores to the rest of its stack.

use std::sync::{Arc, RwLock};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use crate::args;

static POOL: RwLock<Option<Arc<rayon::ThreadPool>>> = RwLock::new(None);

/// Runs `f` on the configured pool, or else on rayon's global pool. Call it
/// inside `py.detach`.
///
/// Either way `f` runs on one of the pool's threads: every parallel step
/// inside it then splits among the pool's threads directly. Run on the
/// calling thread, each parallel step (SLIC has about forty per call) would
/// be handed to the pool and back on its own, which cost 3 ms of a
/// 640×480 SLIC call on a two-core VM (8.4 ms against 5.4 ms, measured).
pub fn install<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    let pool = POOL.read().ok().and_then(|p| p.clone());
    match pool {
        Some(p) => p.install(f),
        // One hand-over to the global pool, for the whole call.
        None if rayon::current_thread_index().is_none() => rayon::scope(|_| f()),
        None => f(),
    }
}

/// [`install`], except that work on an image of fewer than
/// [`trav_core::SEQUENTIAL_PIXELS`] pixels runs on the calling thread: the
/// kernels keep such images on one thread anyway, and handing the call to
/// a pool thread and back costs about 0.2 ms on a two-core VM (measured) —
/// a tenth of a 160×120 frame of the generative model.
pub fn install_for<R: Send>(pixels: usize, f: impl FnOnce() -> R + Send) -> R {
    if pixels < trav_core::SEQUENTIAL_PIXELS {
        f()
    } else {
        install(f)
    }
}

/// Sets the number of worker threads used by every travrs kernel.
///
/// ``n = 0`` restores the default (rayon's global pool: one thread per core,
/// or the ``RAYON_NUM_THREADS`` environment variable). Results do not depend
/// on the number of threads. Asking for the setting already in force keeps
/// the pool as it is (a loop may call this every frame).
#[pyfunction]
fn set_num_threads(#[pyo3(from_py_with = args::n)] n: usize) -> PyResult<()> {
    let unchanged = POOL.read().is_ok_and(|p| match &*p {
        None => n == 0,
        Some(p) => n == p.current_num_threads(),
    });
    if unchanged {
        return Ok(());
    }
    let new = if n == 0 {
        None
    } else {
        if n > 1024 {
            return Err(PyValueError::new_err(format!("n: expected 0..=1024 threads, got {n}")));
        }
        let p = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(|i| format!("travrs-{i}"))
            .build()
            .map_err(|e| PyRuntimeError::new_err(format!("could not start {n} threads: {e}")))?;
        Some(Arc::new(p))
    };
    *POOL.write().map_err(|_| PyRuntimeError::new_err("thread pool lock poisoned"))? = new;
    Ok(())
}

/// Number of worker threads travrs kernels currently use.
#[pyfunction]
fn get_num_threads() -> usize {
    install(rayon::current_num_threads)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(get_num_threads, m)?)?;
    Ok(())
}
