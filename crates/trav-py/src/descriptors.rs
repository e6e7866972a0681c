//! The generative model's descriptors (Table 1): per-pixel bins and the
//! per-superpixel and safe-window histograms.

use numpy::ndarray::Array1;
use numpy::IntoPyArray;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use crate::detach::DetachKernel;
use pyo3::types::PyDict;
use trav_core::descriptors::{Cue, Histograms, PixelBins};
use trav_core::fallible::{try_collect, try_to_vec, try_zeroed};
use trav_core::labels::count_labels;
use trav_core::safe_window::Rect;

use crate::arrays::{self, labels_i32};
use crate::errors::IntoPyResult;
use crate::pool;
use crate::args;

/// Reads ``safe_window``: ``None`` for the paper's window of a
/// ``height × width`` image, else ``(x, y, width, height)`` in pixels.
pub fn window_arg(window: Option<(i64, i64, i64, i64)>, height: usize, width: usize) -> PyResult<Rect> {
    let r = match window {
        None => Rect::paper_default(height, width).py()?,
        Some((x, y, w, h)) => {
            if x < 0 || y < 0 || w < 0 || h < 0 {
                return Err(PyValueError::new_err(format!(
                    "safe_window: expected (x, y, width, height) of non-negative integers, got ({x}, {y}, {w}, {h})"
                )));
            }
            Rect { x: x as usize, y: y as usize, width: w as usize, height: h as usize }
        }
    };
    r.validate(height, width).py()?;
    Ok(r)
}

/// Per-pixel bins of the six descriptive features of the generative model
/// (Sapienza & Camilleri, Table 1), the quantities the histograms count.
///
/// Definitions (8-bit scales, OpenCV conventions; see ``docs/generative.md``):
///
/// * ``hue``: ``floor(32·H/360°)`` where ``S ≥ 5`` and ``V ≥ 10``, else 255;
/// * ``saturation``: ``S >> 3`` with ``S = round(255·(max−min)/max)``;
/// * ``illumination``: ``I = (Cb + Cr + 2(a* + 128))/4`` (BT.601 full-range
///   Cb, Cr; CIELAB a*), ``min(floor(32·(I − I_min)/(I_max − I_min)), 31)``
///   over the image, 0 for a constant image;
/// * ``gradient_magnitude``: ``M = |Gx| + |Gy|`` of the 3×3 Scharr filter
///   on ``S`` (edge pixels replicated), min–max scaled to 32 bins the same
///   way (integer arithmetic);
/// * ``gradient_orientation``: ``floor(θ/40°)``, ``θ = atan2(Gy, Gx)`` in
///   [0°, 360°) (y down the rows), 255 where ``M = 0``;
/// * ``lbp``: ``code >> 3``, bit ``k`` of the code set when the centre's luma
///   is ≥ neighbour ``k``'s, neighbours from the top-left clockwise, edge
///   pixels replicated.
///
/// Args:
///     image: ``H×W×3`` uint8 RGB (or ``H×W`` grey, read as R = G = B).
///
/// Returns:
///     dict from cue name to an ``H×W`` uint8 array of bins (255: the pixel
///     is not counted by that histogram).
#[pyfunction]
#[pyo3(signature = (image))]
fn descriptor_bins<'py>(py: Python<'py>, image: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
    let img = arrays::image_u8(image, "image", true)?;
    let view = img.view()?;
    let (h, w) = (img.height(), img.width());
    let bins = py
        .run_detached(|| {
            pool::install_for(h * w, || {
                let mut b = PixelBins::new();
                b.compute(view).map(|_| b)
            })
        })
        .py()?;
    let d = PyDict::new(py);
    for cue in Cue::ALL {
        let plane = try_to_vec("descriptor_bins: the bins", bins.plane(cue)).py()?;
        d.set_item(cue.name(), arrays::array2_from_vec(py, (h, w), plane)?)?;
    }
    Ok(d)
}

/// Counts the histograms of an image for a label map (one pass).
pub(crate) fn histograms(py: Python<'_>, image: &Bound<'_, PyAny>, labels: &Bound<'_, PyAny>, window: Option<(i64, i64, i64, i64)>) -> PyResult<(Histograms, Rect)> {
    let img = arrays::image_u8(image, "image", true)?;
    let view = img.view()?;
    let (h, w) = (img.height(), img.width());
    let lab = labels_i32(labels, "labels", (h, w))?;
    let rect = window_arg(window, h, w)?;
    let values = lab.values();
    let n = count_labels(values);
    let hists = py
        .run_detached(|| {
            pool::install_for(h * w, || {
                let mut b = PixelBins::new();
                b.compute(view)?;
                let mut hs = Histograms::new();
                hs.accumulate(&b, values, n, &rect).map(|_| hs)
            })
        })
        .py()?;
    Ok((hists, rect))
}

/// The six L1-normalised histograms of Table 1 for every superpixel and for
/// the safe window (Sapienza & Camilleri §2.1), computed in one sweep.
///
/// Bins are those of ``descriptor_bins``. A hue histogram without a counted
/// pixel (a grey superpixel) is uniform; a pixel without gradient (bin 255
/// of ``gradient_orientation``) adds 1/9 to every orientation bin.
///
/// Args:
///     image: ``H×W×3`` uint8 RGB (or ``H×W`` grey).
///     labels: ``H×W`` integer superpixel labels; superpixel ``k`` is the
///         pixels labelled ``k`` (``0 ≤ k < H·W``), negative labels belong
///         to none. Superpixels ``0 … max`` are reported, empty ones too.
///     safe_window: ``(x, y, width, height)`` in pixels; default the paper's
///         ``(W//3, H − H//7, W//3, H//8)``.
///
/// Returns:
///     dict with ``superpixels`` (cue name → ``n×bins`` float64),
///     ``window`` (cue name → ``bins`` float64), ``sizes`` (pixels per
///     superpixel, int64), ``rows`` (mean row from the bottom, ``C`` of
///     eq. 3–4, float64), ``window_overlap`` (pixels inside the safe window,
///     int64) and ``safe_window`` (the rectangle used).
///
/// Raises:
///     TypeError: image not uint8, labels not integer.
///     ValueError: shapes differ, the safe window is empty or leaves the
///         image (or the image cannot hold the paper's), a label ≥ H·W.
///     MemoryError: an image or a number of superpixels too large for the
///         memory available (about 700 bytes a superpixel), naming the
///         buffer and its size.
#[pyfunction]
#[pyo3(signature = (image, labels, safe_window=None))]
fn superpixel_histograms<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::safe_window)] safe_window: Option<(i64, i64, i64, i64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let (hs, rect) = histograms(py, image, labels, safe_window)?;
    let n = hs.n_regions();
    let sp = PyDict::new(py);
    let win = PyDict::new(py);
    const WHAT: &str = "superpixel_histograms: the histograms";
    for cue in Cue::ALL {
        let b = cue.bins();
        let mut m = try_zeroed::<f64>(WHAT, n.saturating_mul(b)).py()?;
        for (k, row) in m.chunks_mut(b).enumerate() {
            hs.normalized_into(Some(k), cue, row);
        }
        sp.set_item(cue.name(), arrays::array2_from_vec(py, (n, b), m)?)?;
        let mut wv = vec![0.0; b];
        hs.normalized_into(None, cue, &mut wv);
        win.set_item(cue.name(), Array1::from(wv).into_pyarray(py))?;
    }
    let d = PyDict::new(py);
    d.set_item("superpixels", sp)?;
    d.set_item("window", win)?;
    let sizes = try_collect(WHAT, hs.sizes().iter().map(|&s| s as i64)).py()?;
    let rows = try_collect(WHAT, (0..n).map(|k| hs.mean_row_from_bottom(k))).py()?;
    let overlap = try_collect(WHAT, hs.window_overlap().iter().map(|&s| s as i64)).py()?;
    d.set_item("sizes", Array1::from(sizes).into_pyarray(py))?;
    d.set_item("rows", Array1::from(rows).into_pyarray(py))?;
    d.set_item("window_overlap", Array1::from(overlap).into_pyarray(py))?;
    d.set_item("safe_window", (rect.x, rect.y, rect.width, rect.height))?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(descriptor_bins, m)?)?;
    m.add_function(wrap_pyfunction!(superpixel_histograms, m)?)?;
    Ok(())
}
