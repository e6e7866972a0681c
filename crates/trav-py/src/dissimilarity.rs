//! The generative model's dissimilarity (§2.3): the G-statistic and the
//! cue matrix of an image.

use numpy::{IntoPyArray, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use trav_core::dissimilarity;

use crate::arrays::{self, f64_values};
use crate::descriptors::histograms;
use crate::errors::IntoPyResult;
use crate::args;

/// The G-statistic ``G(s‖m) = 2 Σᵢ sᵢ ln(sᵢ / max(mᵢ, floor))`` over the
/// last axis (Sapienza & Camilleri §2.3), the dissimilarity of a
/// superpixel's histogram ``s`` from the safe window's ``m``.
///
/// Terms with ``sᵢ = 0`` are 0; ``floor`` (the authors' 1e-6) keeps G
/// finite where ``m`` is empty; the result is clamped at 0 (the floored
/// ``m`` sums to slightly more than 1). At most ``2 ln(1/floor)``.
///
/// Args:
///     s: histograms, shape ``(..., B)``, non-negative (normally L1-normalised).
///     m: one histogram of shape ``(B,)`` (broadcast) or the shape of ``s``.
///     floor: in (0, 1).
///
/// Returns:
///     float for 1-D ``s``, else a float64 array of shape ``s.shape[:-1]``.
///
/// Raises:
///     TypeError: non-numeric input.
///     ValueError: shapes that do not match, negative or non-finite bins, a
///         bad floor.
#[pyfunction]
#[pyo3(signature = (s, m, floor=1e-6))]
fn g_statistic<'py>(py: Python<'py>, s: &Bound<'py, PyAny>, m: &Bound<'py, PyAny>, #[pyo3(from_py_with = args::floor)] floor: f64) -> PyResult<Bound<'py, PyAny>> {
    let expected = "an array of histograms (..., B)";
    let (sshape, sv) = f64_values(s, "s", expected)?;
    let (mshape, mv) = f64_values(m, "m", "a histogram (B,) or an array shaped like s")?;
    let Some(&b) = sshape.last() else {
        return Err(PyValueError::new_err("s: expected an array of histograms (..., B), got a scalar"));
    };
    if b == 0 {
        return Err(PyValueError::new_err("s: expected at least one bin"));
    }
    let broadcast = mshape == [b];
    if !broadcast && mshape != sshape {
        return Err(PyValueError::new_err(format!("m: expected shape ({b},) or {sshape:?}, got {mshape:?}")));
    }
    let rows = sv.len() / b;
    let mut out = trav_core::fallible::try_with_capacity("g_statistic: the statistics", rows).py()?;
    for r in 0..rows {
        let mm = if broadcast { &mv[..] } else { &mv[r * b..(r + 1) * b] };
        out.push(dissimilarity::g_statistic(&sv[r * b..(r + 1) * b], mm, floor).py()?);
    }
    if sshape.len() == 1 {
        return Ok(out[0].into_pyobject(py)?.into_any());
    }
    let shape = &sshape[..sshape.len() - 1];
    let arr = numpy::ndarray::ArrayD::from_shape_vec(shape.to_vec(), out)
        .map_err(|_| PyValueError::new_err("internal error: G-statistic shape"))?;
    Ok(arr.into_pyarray(py).into_any())
}

/// The traversability cues ``X`` of the generative model (§2.3): for every
/// superpixel, the G-statistic of each of its six histograms (Table 1)
/// against the safe window's, columns in the order ``hue, saturation,
/// illumination, gradient_magnitude, gradient_orientation, lbp``.
///
/// Same arguments as ``superpixel_histograms``, plus ``floor`` of the
/// G-statistic (default 1e-6).
///
/// Returns:
///     ``n×6`` float64 array, ``n = labels.max() + 1``.
#[pyfunction]
#[pyo3(signature = (image, labels, safe_window=None, floor=1e-6))]
fn traversability_cues<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::safe_window)] safe_window: Option<(i64, i64, i64, i64)>,
    #[pyo3(from_py_with = args::floor)] floor: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    dissimilarity::check_floor(floor).py()?;
    let (hs, _) = histograms(py, image, labels, safe_window)?;
    let mut x = Vec::new();
    dissimilarity::cue_matrix(&hs, floor, &mut x).py()?;
    arrays::array2_from_vec(py, (hs.n_regions(), 6), x)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(g_statistic, m)?)?;
    m.add_function(wrap_pyfunction!(traversability_cues, m)?)?;
    Ok(())
}
