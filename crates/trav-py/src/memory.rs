//! `travrs.memory_info` and `travrs.release_memory`: what the process-wide
//! caches keep between calls.

use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::felzenszwalb;

/// What travrs keeps between calls, process-wide, to make the next call of
/// the same size cheaper.
///
/// Returns:
///     A dict: ``buffer_bytes``, the bytes of the scratch planes kept for
///     ``slic`` and the Lab conversions (at most 256 MiB);
///     ``felzenszwalb_segmenters``, the segmenters kept for ``felzenszwalb``
///     (at most 4), and ``felzenszwalb_pixels``, the pixels they are sized
///     for in all (about 75 bytes each).
///
/// Both follow the frames processed: a kept buffer or segmenter more than
/// twice the size a call needs is not used, and one not used for a few
/// calls (about eight ``slic`` calls, 32 ``felzenszwalb`` calls) is freed.
/// Objects such as ``GenerativeSegmenter`` keep their own buffers, sized
/// for their frames, until they are dropped.
#[pyfunction]
fn memory_info(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let (segmenters, pixels) = felzenszwalb::kept();
    d.set_item("buffer_bytes", trav_core::buffers::held_bytes())?;
    d.set_item("felzenszwalb_segmenters", segmenters)?;
    d.set_item("felzenszwalb_pixels", pixels)?;
    Ok(d)
}

/// Frees what :func:`memory_info` reports (e.g. before a long pause, or
/// after a burst of large images); the next calls allocate afresh.
#[pyfunction]
fn release_memory() {
    trav_core::buffers::release();
    felzenszwalb::release();
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(memory_info, m)?)?;
    m.add_function(wrap_pyfunction!(release_memory, m)?)?;
    Ok(())
}
