//! `travrs.felzenszwalb`: graph-based superpixels.

use numpy::PyArray2;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use crate::detach::DetachKernel;
use std::sync::Mutex;

use trav_core::superpixels::felzenszwalb::{felzenszwalb_into, Felzenszwalb, FelzenszwalbParams};
use trav_core::kept::Kept;
use trav_core::{ImageU8, Result as CoreResult};

use crate::arrays;
use crate::errors::IntoPyResult;
use crate::pool;
use crate::args;

/// Felzenszwalb–Huttenlocher graph-based segmentation (IJCV 2004), the
/// superpixels of the generative traversability model (§2.2: sigma=0.5,
/// k=100, min_size=100).
///
/// Each channel is smoothed with a Gaussian of standard deviation ``sigma``
/// (radius ``floor(4*sigma + 0.5)``, ``reflect`` borders as in
/// ``scipy.ndimage``; ``sigma=0`` smooths nothing). On the 8-neighbour grid
/// graph an edge weighs the Euclidean distance of the smoothed RGB values
/// (0-255 scale, rounded to 1/65536), or with ``grey=True`` (or an ``(H, W)``
/// image) the absolute difference of the smoothed luma
/// ``Y = 0.299 R + 0.587 G + 0.114 B``. In non-decreasing weight order (ties
/// by edge index), components C1, C2 are merged when
/// ``w <= min(Int(C1) + k/|C1|, Int(C2) + k/|C2|)`` (the paper's Algorithm 1);
/// then, over the same order, any edge with a component smaller than
/// ``min_size`` on either side merges the two. The result is the same for
/// any thread count, and matches ``skimage.segmentation.felzenszwalb``
/// (``scale=k``) up to near-ties (docs/felzenszwalb.md).
///
/// Args:
///     image: ``(H, W, 3)`` RGB or ``(H, W)`` grey ``uint8`` array.
///         C-contiguous arrays are read in place; other layouts are copied
///         once.
///     sigma: pre-smoothing standard deviation in pixels, in ``[0, 100]``.
///     k: threshold scale (the paper's k; scikit-image's ``scale``), in grey
///         levels, > 0. Larger gives larger regions.
///     min_size: minimum region size in pixels, >= 0 (0 and 1 disable the
///         pass). An image smaller than ``min_size`` is one region.
///     grey: segment the luma instead of the colour (the generative model's
///         authors do).
///
/// Returns:
///     ``(H, W)`` ``int32`` labels, contiguous from 0 in raster order of
///     each region's first pixel; every region is 8-connected.
///
/// Raises:
///     TypeError: ``image`` is not a ``uint8`` NumPy array, or ``min_size``
///         is not an integer.
///     ValueError: a wrong shape, an empty image, or a parameter out of
///         range (the message names it).
///     MemoryError: an image too large for the memory available (the
///         segmentation takes about 75 bytes a pixel); the message names the
///         buffer and its size. The process is not harmed.
#[pyfunction]
#[pyo3(
    signature = (image, sigma=0.5, k=100.0, min_size=MinSize(100), grey=false),
    text_signature = "(image, sigma=0.5, k=100.0, min_size=100, grey=False)"
)]
fn felzenszwalb<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::sigma)] sigma: f64,
    #[pyo3(from_py_with = args::k)] k: f64,
    min_size: MinSize,
    #[pyo3(from_py_with = args::grey)] grey: bool,
) -> PyResult<Bound<'py, PyArray2<i32>>> {
    let min_size = min_size.0;
    let params = FelzenszwalbParams { sigma, k, min_size, grey };
    params.validate().py()?;
    let img = arrays::image_u8(image, "image", true)?;
    let view = img.view()?;
    let (h, w) = (img.height(), img.width());
    let labels = py
        .run_detached(|| {
            pool::install_for(h * w, || {
                let mut labels = trav_core::fallible::try_zeroed::<i32>("felzenszwalb: the labels", h * w)?;
                segment_cached(view, &params, &mut labels).map(|_| labels)
            })
        })
        .py()?;
    arrays::array2_from_vec(py, (h, w), labels)
}

/// Images up to this many pixels reuse a kept segmenter's buffers.
const CACHE_MAX_PIXELS: usize = 1 << 20;

/// Segmenters kept between calls (see `trav_core::kept`). A call takes the
/// smallest kept one sized for its image or at most twice as large (or
/// makes one) and puts it back: consecutive calls then reuse the same
/// buffers, already faulted in (video frames allocate nothing but their
/// output), and the same record of whether one thread or the pool has been
/// faster, whichever pool thread runs them; calls at the same time each
/// take their own. At most `KEEP_SEGMENTERS` are kept, and one not taken
/// for `IDLE_CALLS` calls is dropped: a segmenter sized for a 1024×1024
/// image (75 MB) does not stay after the camera switches to 640×480.
static SEGMENTERS: Mutex<Kept<Felzenszwalb>> =
    Mutex::new(Kept::new(KEEP_SEGMENTERS, KEEP_SEGMENTERS * CACHE_MAX_PIXELS, IDLE_CALLS));
const KEEP_SEGMENTERS: usize = 4;
const IDLE_CALLS: u64 = 32;

fn segment_cached(view: ImageU8<'_>, params: &FelzenszwalbParams, labels: &mut [i32]) -> CoreResult<usize> {
    if view.len() > CACHE_MAX_PIXELS {
        return felzenszwalb_into(view, params, labels);
    }
    let kept = SEGMENTERS.lock().ok().and_then(|mut kept| kept.take(view.len()));
    let mut seg = match kept {
        Some(mut seg) => {
            seg.set_params(*params)?;
            seg
        }
        None => Felzenszwalb::new(*params)?,
    };
    let regions = seg.segment_into(view, labels);
    if let Ok(mut kept) = SEGMENTERS.lock() {
        kept.put(seg);
    }
    regions
}

/// The kept segmenters: how many, and the pixels they are sized for in all.
pub fn kept() -> (usize, usize) {
    SEGMENTERS.lock().map(|k| (k.len(), k.total())).unwrap_or((0, 0))
}

/// Drops the kept segmenters.
pub fn release() {
    if let Ok(mut kept) = SEGMENTERS.lock() {
        kept.clear();
    }
}

/// `min_size` as a count: a Python int in `[0, 2**63)`. Anything else
/// integral but out of range is a `ValueError` naming the argument and the
/// range; a non-integer or a bool is a `TypeError` naming it.
struct MinSize(usize);

impl<'a, 'py> FromPyObject<'a, 'py> for MinSize {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let bad = || {
            let got = obj.repr().map(|r| r.to_string()).unwrap_or_else(|_| "?".into());
            PyValueError::new_err(format!("min_size: expected an integer in [0, 2**63), got {got}"))
        };
        match args::named_int::<i64>(&obj, "min_size") {
            Ok(v) => usize::try_from(v).map(MinSize).map_err(|_| bad()),
            Err(e) if e.is_instance_of::<PyValueError>(obj.py()) => Err(bad()), // beyond i64
            Err(e) => Err(e),
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(felzenszwalb, m)?)?;
    Ok(())
}
