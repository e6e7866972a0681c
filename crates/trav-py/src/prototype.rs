//! Bindings of `trav_core::prototype` (TARTS matching) and
//! `trav_core::patch_features` (the handcrafted backbone).

use numpy::ndarray::{Array2, Array3};
use numpy::IntoPyArray;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use crate::detach::DetachKernel;
use pyo3::types::{PyDict, PySequence};
use trav_core::prototype::alignment::{aggregate, align, count_regions, Alignment};
use trav_core::prototype::reference::kmeans_prototypes;
use trav_core::prototype::{
    match_frame, segment_frame as segment_frame_core, FeatureGrid, MatchParams, PatchGrid, Prototypes, ThresholdMethod, Weighting,
};
use trav_core::superpixels::slic::{slic, SlicParams};

use crate::arrays::{self, array_arg, ArrayArg};
use crate::errors::{count_arg, IntoPyResult};
use crate::args;
use crate::pool;

const FEATURES: &str = "a float32 array of shape (h, w, D)";
const LABELS: &str = "an int32 array of shape (H, W)";
const PROTOS: &str = "a float32 array of shape (D,) or (k, D)";

pub fn parse_alignment(name: &str, eta: f64) -> PyResult<Alignment> {
    match name {
        "coverage" => Ok(Alignment::Coverage { eta }),
        "code" => Ok(Alignment::CodeCoverage),
        "bilinear" => Ok(Alignment::Bilinear),
        _ => Err(PyValueError::new_err(format!(
            "alignment: expected 'coverage', 'code' or 'bilinear', got {name:?}"
        ))),
    }
}

pub fn parse_threshold(name: &str) -> PyResult<ThresholdMethod> {
    match name {
        "median" => Ok(ThresholdMethod::Median),
        "mean" => Ok(ThresholdMethod::Mean),
        "otsu" => Ok(ThresholdMethod::Otsu),
        "valley" => Ok(ThresholdMethod::Valley),
        "valley-code" => Ok(ThresholdMethod::ValleyCode),
        _ => Err(PyValueError::new_err(format!(
            "threshold: expected 'median', 'mean', 'otsu', 'valley' or 'valley-code', got {name:?}"
        ))),
    }
}

pub fn parse_weighting(name: &str) -> PyResult<Weighting> {
    match name {
        "superpixel" => Ok(Weighting::Superpixel),
        "pixel" => Ok(Weighting::Pixel),
        _ => Err(PyValueError::new_err(format!("weighting: expected 'superpixel' or 'pixel', got {name:?}"))),
    }
}

fn grid_of<'a>(f: &'a ArrayArg<'_, f32>) -> PyResult<FeatureGrid<'a>> {
    FeatureGrid::new(f.slice(), f.shape[0], f.shape[1], f.shape[2]).py()
}

fn protos_of<'a>(p: &'a ArrayArg<'_, f32>) -> PyResult<Prototypes<'a>> {
    let (k, d) = if p.shape.len() == 1 { (1, p.shape[0]) } else { (p.shape[0], p.shape[1]) };
    Prototypes::new(p.slice(), k, d).py()
}

/// The result dictionary shared by `match_superpixels` and `segment_frame`.
pub fn frame_dict<'py>(
    py: Python<'py>,
    r: trav_core::prototype::FrameMatch,
    height: usize,
    width: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mask", arrays::array2_from_vec(py, (height, width), r.mask)?)?;
    d.set_item("similarity", arrays::array2_from_vec(py, (height, width), r.similarity)?)?;
    d.set_item("threshold", r.threshold)?;
    d.set_item("contrast", r.contrast)?;
    d.set_item("scores", r.scores.into_pyarray(py))?;
    d.set_item("cosine", r.cosine.into_pyarray(py))?;
    let t = PyDict::new(py);
    t.set_item("slic", r.times.slic)?;
    t.set_item("alignment", r.times.alignment)?;
    t.set_item("similarity", r.times.similarity)?;
    t.set_item("threshold", r.times.threshold)?;
    t.set_item("paint", r.times.paint)?;
    d.set_item("times", t)?;
    Ok(d)
}

/// Matches one frame's superpixels against the prototype(s): TARTS §3.4 after
/// the backbone, in one call (alignment → cosine → min–max → threshold →
/// painting).
///
/// Args:
///     labels: ``H×W`` int32 superpixel map, values in ``[0, H·W)``.
///     features: ``h×w×D`` float32 patch grid of the same frame; cell
///         ``(i, j)`` covers rows ``[i·H/h, (i+1)·H/h)`` and columns
///         ``[j·W/w, (j+1)·W/w)``; ``1 ≤ h ≤ H``, ``1 ≤ w ≤ W``.
///     prototypes: ``(D,)`` or ``(k, D)`` float32; with several, a superpixel
///         scores its best cosine.
///     alignment: ``"coverage"`` (the paper, patches covered by more than
///         ``eta`` averaged, else the largest overlap), ``"code"`` (the
///         authors' code: covered at ≥ 0.999, else all maximal-overlap
///         patches averaged) or ``"bilinear"`` (Table 4's baseline).
///     eta: coverage threshold of ``"coverage"`` (paper: 0.85).
///     threshold: ``"valley"`` (Ng's valley-emphasis Otsu, the paper's),
///         ``"otsu"``, ``"mean"``, ``"median"`` or ``"valley-code"`` (the
///         authors' code form on 100 bins). Table 3.
///     weighting: ``"superpixel"`` (each superpixel counts once) or
///         ``"pixel"`` (by area) in the threshold's statistics.
///
/// Returns:
///     dict with ``mask`` (H×W bool), ``similarity`` (H×W float32 in [0, 1]),
///     ``threshold`` (τ), ``contrast`` (False when all superpixels scored the
///     same: then nothing is traversable, similarity is 0 and τ = 1),
///     ``scores`` (float32 per label), ``cosine`` (float64 per label) and
///     ``times`` (seconds per stage).
///
/// Raises:
///     TypeError: wrong dtypes. ValueError: wrong shapes, bad labels, NaN or
///     infinite features or prototypes, a zero prototype. MemoryError: a
///     label map or grid too large for the memory available (the message
///     names the buffer and its size).
#[pyfunction]
#[pyo3(
    signature = (labels, features, prototypes, alignment="coverage".to_owned(), eta=0.85,
                 threshold="valley".to_owned(), weighting="superpixel".to_owned()),
    text_signature = "(labels, features, prototypes, alignment='coverage', eta=0.85, threshold='valley', weighting='superpixel')"
)]
#[allow(clippy::too_many_arguments)]
fn match_superpixels<'py>(
    py: Python<'py>,
    labels: &Bound<'py, PyAny>,
    features: &Bound<'py, PyAny>,
    prototypes: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::alignment)] alignment: String,
    #[pyo3(from_py_with = args::eta)] eta: f64,
    #[pyo3(from_py_with = args::threshold_mode)] threshold: String,
    #[pyo3(from_py_with = args::weighting)] weighting: String,
) -> PyResult<Bound<'py, PyDict>> {
    let params = match_params(&alignment, eta, &threshold, &weighting)?;
    let l = array_arg::<i32>(labels, "labels", &[2], LABELS)?;
    let f = array_arg::<f32>(features, "features", &[3], FEATURES)?;
    let p = array_arg::<f32>(prototypes, "prototypes", &[1, 2], PROTOS)?;
    let (h, w) = (l.shape[0], l.shape[1]);
    let (grid, protos) = (grid_of(&f)?, protos_of(&p)?);
    let ls = l.slice();
    let r = py.run_detached(|| pool::install(|| match_frame(ls, h, w, &grid, &protos, &params))).py()?;
    frame_dict(py, r, h, w)
}

/// The matching options shared by the bindings, parsed.
fn match_params(alignment: &str, eta: f64, threshold: &str, weighting: &str) -> PyResult<MatchParams> {
    Ok(MatchParams {
        alignment: parse_alignment(alignment, eta)?,
        threshold: parse_threshold(threshold)?,
        weighting: parse_weighting(weighting)?,
    })
}

/// TARTS segmentation inference after the backbone (§3.4), one call: SLIC
/// superpixels of ``image`` (as :func:`travrs.slic` with ``n_segments``,
/// ``compactness``; paper: 400, 30), then :func:`match_superpixels`.
///
/// Args:
///     image: ``H×W×3`` uint8 RGB frame.
///     features: ``h×w×D`` float32 patch grid of this frame.
///     prototypes, alignment, eta, threshold, weighting: as in
///         :func:`match_superpixels`.
///
/// Returns:
///     the dict of :func:`match_superpixels` plus ``labels`` (``H×W`` int32);
///     ``times["slic"]`` is the SLIC time.
///
/// Raises:
///     TypeError / ValueError / MemoryError: as :func:`travrs.slic` and
///     :func:`match_superpixels`; features and prototypes are checked first.
#[pyfunction]
#[pyo3(
    signature = (image, features, prototypes, n_segments=400, compactness=30.0, alignment="coverage".to_owned(),
                 eta=0.85, threshold="valley".to_owned(), weighting="superpixel".to_owned()),
    text_signature = "(image, features, prototypes, n_segments=400, compactness=30.0, alignment='coverage', eta=0.85, \
                      threshold='valley', weighting='superpixel')"
)]
#[allow(clippy::too_many_arguments)]
fn segment_frame<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    features: &Bound<'py, PyAny>,
    prototypes: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::n_segments)] n_segments: i64,
    #[pyo3(from_py_with = args::compactness)] compactness: f64,
    #[pyo3(from_py_with = args::alignment)] alignment: String,
    #[pyo3(from_py_with = args::eta)] eta: f64,
    #[pyo3(from_py_with = args::threshold_mode)] threshold: String,
    #[pyo3(from_py_with = args::weighting)] weighting: String,
) -> PyResult<Bound<'py, PyDict>> {
    let params = match_params(&alignment, eta, &threshold, &weighting)?;
    let img = arrays::image_u8(image, "image", false)?;
    let view = img.view()?;
    let (h, w) = (img.height(), img.width());
    let f = array_arg::<f32>(features, "features", &[3], FEATURES)?;
    let p = array_arg::<f32>(prototypes, "prototypes", &[1, 2], PROTOS)?;
    let (grid, protos) = (grid_of(&f)?, protos_of(&p)?);
    let n_segments = count_arg("n_segments", n_segments, format!("an integer in [1, {}] (the number of pixels)", h * w))?;
    let sp = SlicParams { n_segments, compactness, ..Default::default() };
    let (labels, r) = py
        .run_detached(|| pool::install(|| segment_frame_core(view, &grid, &protos, &params, |im| slic(im, None, &sp))))
        .py()?;
    let d = frame_dict(py, r, h, w)?;
    d.set_item("labels", arrays::array2_from_vec(py, (h, w), labels)?)?;
    Ok(d)
}

/// The aligned feature ``v_k`` of every superpixel (TARTS §3.4.1
/// ``AlignAndAggregate``), as a ``K×D`` float32 array, ``K = labels.max() + 1``
/// (labels without pixels get zeros). Arguments as in
/// :func:`match_superpixels`.
#[pyfunction]
#[pyo3(
    signature = (labels, features, alignment="coverage".to_owned(), eta=0.85),
    text_signature = "(labels, features, alignment='coverage', eta=0.85)"
)]
fn superpixel_features<'py>(
    py: Python<'py>,
    labels: &Bound<'py, PyAny>,
    features: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::alignment)] alignment: String,
    #[pyo3(from_py_with = args::eta)] eta: f64,
) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
    let a = parse_alignment(&alignment, eta)?;
    let l = array_arg::<i32>(labels, "labels", &[2], LABELS)?;
    let f = array_arg::<f32>(features, "features", &[3], FEATURES)?;
    let (h, w) = (l.shape[0], l.shape[1]);
    let g = grid_of(&f)?;
    let ls = l.slice();
    let (n, v) = py
        .run_detached(|| {
            pool::install(|| -> trav_core::Result<(usize, Vec<f32>)> {
                let n = count_regions(ls, h, w)?;
                let grid = PatchGrid::new(g.rows(), g.cols(), h, w)?;
                let wts = align(ls, n, &grid, a)?;
                Ok((n, aggregate(&wts, &g)?))
            })
        })
        .py()?;
    arrays::array2_from_vec(py, (n, g.dim()), v)
}

/// Reference prototypes from one or more reference feature grids (TARTS §3.3).
///
/// With ``n_prototypes = 1`` the result is the paper's ``p₀`` (eq. 2), the mean
/// of every patch feature of every grid; with more, deterministic spherical
/// k-means (farthest-point seeding, cosine assignment, each centre the mean of
/// its patches' features) gives up to ``n_prototypes`` rows (fewer when the
/// features have fewer distinct directions).
///
/// Returns:
///     ``(k, D)`` float32 array.
///
/// Raises:
///     ValueError: no grid, grids of different ``D``, NaN or infinite
///     features, a zero mean, ``n_prototypes < 1``, ``max_iter`` outside
///     ``[1, 10000]``.
#[pyfunction]
#[pyo3(signature = (grids, n_prototypes=1, max_iter=100))]
fn reference_prototypes<'py>(
    py: Python<'py>,
    grids: &Bound<'py, PySequence>,
    #[pyo3(from_py_with = args::n_prototypes)] n_prototypes: usize,
    #[pyo3(from_py_with = args::kmeans_iterations)] max_iter: usize,
) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
    let args: Vec<ArrayArg<f32>> = (0..grids.len()?)
        .map(|i| array_arg::<f32>(&grids.get_item(i)?, "reference", &[3], FEATURES))
        .collect::<PyResult<_>>()?;
    let views: Vec<FeatureGrid> = args.iter().map(grid_of).collect::<PyResult<_>>()?;
    let p = py.run_detached(|| pool::install(|| kmeans_prototypes(&views, n_prototypes, max_iter))).py()?;
    let d = views.first().map_or(1, |g| g.dim());
    let k = p.len() / d;
    Array2::from_shape_vec((k, d), p)
        .map(|a| a.into_pyarray(py))
        .map_err(|_| PyValueError::new_err("internal error: prototype shape"))
}

/// Weights-free patch descriptors of an RGB image on a ``rows×cols`` grid:
/// CIELAB mean and spread, a gradient-orientation histogram, gradient
/// magnitude and a rotation-invariant LBP histogram, D = 25 (the features of
/// ``travrs.HandcraftedBackbone``; the table is in docs/tarts.md). With
/// ``standardise`` (default) each dimension ``v`` is replaced by
/// ``(v - HANDCRAFTED_CENTRE) / HANDCRAFTED_SCALE``, the mean and standard
/// deviation of each value under a data-free model of its range (a uniform
/// sRGB colour, uniform histograms on the simplex; docs/tarts.md).
///
/// Returns:
///     ``rows×cols×25`` float32 array.
///
/// Raises:
///     TypeError / ValueError: not an ``H×W×3`` uint8 image, or a grid finer
///     than the image.
///     MemoryError: an image too large for the memory available (about 16
///         bytes a pixel), naming the buffer and its size.
#[pyfunction]
#[pyo3(signature = (image, rows, cols, standardise=true))]
fn handcrafted_features<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::grid_rows)] rows: usize,
    #[pyo3(from_py_with = args::grid_cols)] cols: usize,
    #[pyo3(from_py_with = args::standardise)] standardise: bool,
) -> PyResult<Bound<'py, numpy::PyArray3<f32>>> {
    let img = arrays::image_u8(image, "image", false)?;
    let view = img.view()?;
    let f = py
        .run_detached(|| pool::install(|| trav_core::patch_features::patch_features(view, rows, cols, standardise)))
        .py()?;
    Array3::from_shape_vec((rows, cols, trav_core::patch_features::DIM), f)
        .map(|a| a.into_pyarray(py))
        .map_err(|_| PyValueError::new_err("internal error: feature shape"))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(match_superpixels, m)?)?;
    m.add_function(wrap_pyfunction!(segment_frame, m)?)?;
    m.add_function(wrap_pyfunction!(superpixel_features, m)?)?;
    m.add_function(wrap_pyfunction!(reference_prototypes, m)?)?;
    m.add_function(wrap_pyfunction!(handcrafted_features, m)?)?;
    m.add("HANDCRAFTED_DIM", trav_core::patch_features::DIM)?;
    m.add("HANDCRAFTED_CENTRE", trav_core::patch_features::MODEL_CENTRE.to_vec())?;
    m.add("HANDCRAFTED_SCALE", trav_core::patch_features::MODEL_SCALE.to_vec())?;
    Ok(())
}
