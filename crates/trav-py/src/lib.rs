//! Python bindings of trav-core: NumPy in, NumPy out, the GIL released
//! around every kernel, every `TravError` mapped to a Python exception.
//!
//! The module is imported as `travrs._core`; the Python package `travrs`
//! re-exports it. Keep this crate thin: argument checks and conversions only.

use pyo3::prelude::*;

mod args;
#[allow(dead_code)] // helpers used by the kernel modules as they land
mod arrays;
#[allow(dead_code)]
mod camera;
mod descriptors;
mod detach;
mod dissimilarity;
mod errors;
mod felzenszwalb;
mod footprint;
mod generative;
mod memory;
mod pool;
mod prototype;
mod slic;

/// The compiled core of travrs.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    pool::register(m)?;
    memory::register(m)?;
    slic::register(m)?;
    prototype::register(m)?;
    felzenszwalb::register(m)?;
    camera::register(m)?;
    footprint::register(m)?;
    descriptors::register(m)?;
    dissimilarity::register(m)?;
    generative::register(m)?;
    Ok(())
}
