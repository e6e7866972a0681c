//! Binding of `trav_core::superpixels::slic`.

use numpy::PyArray2;
use pyo3::prelude::*;
use crate::detach::DetachKernel;
use trav_core::superpixels::slic::{slic as slic_core, Distance, FragmentMerge, SlicParams};
use trav_core::TravError;

use crate::arrays;
use crate::errors::{count_arg, IntoPyResult};
use crate::pool;
use crate::args;

/// SLIC superpixels (Achanta et al., "SLIC Superpixels Compared to
/// State-of-the-Art Superpixel Methods", TPAMI 2012) in CIELAB.
///
/// Pixels are clustered by k-means in (L, a, b, x, y) with the paper's
/// distance (eq. 1) ``D = sqrt(d_lab² + (d_xy / S)² · m²)``, ``S =
/// sqrt(N / K)`` for ``N`` pixels, ``K = n_segments``, ``m = compactness``,
/// each centre searching a 2S × 2S window around itself. Seeds start on a
/// regular grid and are moved to the lowest Lab gradient of their 3×3
/// neighbourhood, as in the paper. TARTS (Shi & Zeng) uses K = 400 and
/// compactness 30, the defaults here. See ``docs/slic.md``.
///
/// Args:
///     image: ``H×W×3`` uint8 RGB, or ``H×W`` (or ``H×W×1``) uint8 grey,
///         treated as L with a = b = 0, so that it gives the labels of its
///         3-channel copy. A C-contiguous array is read in place; any other
///         layout (a strided view, Fortran order) is copied once.
///     n_segments: number of seeds ``K``, in ``[1, H·W]``; the number of
///         superpixels returned is close to it.
///     compactness: ``m`` > 0, the weight of spatial against colour
///         distance, on scikit-image's scale (Lab units per ``S`` pixels).
///     max_iter: k-means iterations (1 to 10 000), the paper's 10 by default.
///     enforce_connectivity: make every superpixel one 4-connected region:
///         the largest piece of each label is its superpixel, other pieces
///         of at least ``min_size_factor · N / K`` pixels become superpixels
///         of their own, and smaller ones join a neighbour (see ``merge``).
///         When False, the raw k-means labels are returned, renumbered from
///         0, and a label may consist of several disconnected pieces.
///     mask: optional ``H×W`` bool array (or uint8, non-zero is True); only pixels where it is True are
///         segmented (``N`` and the seed grid are those of the mask) and the
///         others get label -1. An all-True mask gives the labels of no
///         mask; an all-False mask gives all -1; ``n_segments`` above the
///         mask's pixel count is lowered to it.
///     min_size_factor: in [0, 1], see ``enforce_connectivity``
///         (scikit-image's default 0.5; fast-slic uses 0.25).
///     distance: ``"euclidean"`` (the paper's eq. 1, scikit-image's scale) or
///         ``"manhattan"``: ``|ΔL| + |Δa| + |Δb| + (m / S)(|Δx| + |Δy|)``,
///         the metric of fast-slic (used by the TARTS authors), with the
///         meaning of its ``compactness``.
///     subsample: the iterations before the last assign and average one row
///         in ``subsample`` (as fast-slic's ``subsample_stride``, 3 there);
///         the last assigns every row. 1 is the paper's full k-means, which
///         also stops early at a fixed point (no label changed); boundary
///         quality is the same from 1 to 5 on the labelled images.
///     merge: where small fragments go: ``"earlier"`` (the superpixel of the
///         pixel left of, else above, the fragment's first pixel: the
///         authors' code, fast-slic) or ``"largest"`` (the largest adjacent
///         kept piece, as the paper's text says; a fragment touching only
///         fragments joins the largest of the pieces they joined, so no
///         fragment keeps a label of its own outside an enclosed part of
///         the mask).
///
/// Returns:
///     ``H×W`` int32 labels, contiguous from 0 in raster order of first
///     appearance (-1 outside the mask).
///
/// Raises:
///     TypeError: ``image`` is not a uint8 array, or ``mask`` not a bool array.
///     ValueError: wrong shape or channel count, an empty image, or a
///         parameter out of range (the message names it).
///     MemoryError: an image (or ``n_segments``) too large for the memory
///         available (about 70 bytes a pixel); the message names the buffer
///         and its size. The process is not harmed.
///
/// The GIL is released for the whole computation, which runs on the thread
/// pool set by ``travrs.set_num_threads``; results do not depend on the
/// number of threads. The output array is allocated once and handed to
/// NumPy without a copy.
#[pyfunction]
#[pyo3(
    signature = (
        image,
        n_segments=400,
        compactness=30.0,
        max_iter=10,
        enforce_connectivity=true,
        *,
        mask=None,
        min_size_factor=0.5,
        distance="euclidean".to_owned(),
        subsample=4,
        merge="earlier".to_owned(),
    ),
    text_signature = "(image, n_segments=400, compactness=30.0, max_iter=10, enforce_connectivity=True, *, \
                      mask=None, min_size_factor=0.5, distance='euclidean', subsample=4, merge='earlier')"
)]
#[allow(clippy::too_many_arguments)]
fn slic<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::n_segments)] n_segments: i64,
    #[pyo3(from_py_with = args::compactness)] compactness: f64,
    #[pyo3(from_py_with = args::max_iter)] max_iter: i64,
    #[pyo3(from_py_with = args::enforce_connectivity)] enforce_connectivity: bool,
    mask: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = args::min_size_factor)] min_size_factor: f64,
    #[pyo3(from_py_with = args::distance)] distance: String,
    #[pyo3(from_py_with = args::subsample)] subsample: i64,
    #[pyo3(from_py_with = args::merge)] merge: String,
) -> PyResult<Bound<'py, PyArray2<i32>>> {
    let img = arrays::image_u8(image, "image", true)?;
    let view = img.view()?;
    let (h, w) = (img.height(), img.width());
    let pixels = h * w;
    let n_segments = count_arg("n_segments", n_segments, format!("an integer in [1, {pixels}] (the number of pixels)"))?;
    let max_iter = count_arg("max_iter", max_iter, "an integer in [1, 10000]")?;
    let mask = match mask {
        Some(m) if !m.is_none() => {
            let m = arrays::bool_mask(m, "mask")?;
            if (m.height, m.width) != (h, w) {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "mask: expected shape ({h}, {w}) (the image's height and width), got ({}, {})",
                    m.height, m.width
                )));
            }
            Some(m)
        }
        _ => None,
    };
    let mask_slice = mask.as_ref().map(|m| m.values());
    let subsample = count_arg("subsample", subsample, "an integer >= 1")?;
    let distance = match distance.as_str() {
        "euclidean" => Distance::Euclidean,
        "manhattan" => Distance::Manhattan,
        other => return Err(TravError::param("distance", "'euclidean' or 'manhattan'", format!("{other:?}"))).py(),
    };
    let merge = match merge.as_str() {
        "largest" => FragmentMerge::Largest,
        "earlier" => FragmentMerge::Earlier,
        other => return Err(TravError::param("merge", "'largest' or 'earlier'", format!("{other:?}"))).py(),
    };
    let params = SlicParams {
        n_segments,
        compactness,
        max_iter,
        enforce_connectivity,
        min_size_factor,
        merge,
        distance,
        subsample,
    };
    let labels = py.run_detached(|| pool::install(|| slic_core(view, mask_slice, &params))).py()?;
    arrays::array2_from_vec(py, (h, w), labels)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(slic, m)?)?;
    Ok(())
}
