//! The generative traversability model's stage kernels (eq. 1–8) and the
//! fused per-frame pipeline (`GenerativePipeline`).

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use crate::detach::DetachKernel;
use pyo3::types::PyDict;
use std::sync::{Mutex, PoisonError};
use trav_core::descriptors::{Cue, N_CUES};
use trav_core::fallible::{try_collect, try_to_vec, try_vec, try_zeroed};
use trav_core::generative::em::{self, EmOptions, EmWorkspace, FitReport, Init, ObstacleRate, SplitMix64, Truncation};
use trav_core::generative::pipeline::{GenerativePipeline, Outcome, PipelineParams, Superpixels, Timings, WindowSpec};
use trav_core::superpixels::felzenszwalb::FelzenszwalbParams;
use trav_core::generative::posterior::{self, CueData, Prior};
use trav_core::generative::prior::RowPrior;
use trav_core::generative::Model;
use trav_core::safe_window::Rect;

use crate::arrays::{self, f64_values, labels_i32};
use crate::errors::{renamed_message, IntoPyResult};
use crate::pool;
use crate::args;

pub fn truncation_arg(s: &str) -> PyResult<Truncation> {
    match s {
        "mle" => Ok(Truncation::Mle),
        "paper" => Ok(Truncation::Paper),
        _ => Err(PyValueError::new_err(format!("truncation: expected 'mle' or 'paper', got {s:?}"))),
    }
}

pub fn obstacle_rate_arg(s: &str) -> PyResult<ObstacleRate> {
    match s {
        "free" => Ok(ObstacleRate::Free),
        "increasing" => Ok(ObstacleRate::Increasing),
        _ => Err(PyValueError::new_err(format!("obstacle_rate: expected 'free' or 'increasing', got {s:?}"))),
    }
}

pub fn init_arg(s: &str, seed: u64) -> PyResult<Init> {
    match s {
        "fixed" => Ok(Init::Fixed),
        "uniform" => Ok(Init::Uniform),
        "random" => Ok(Init::Random { seed }),
        _ => Err(PyValueError::new_err(format!("init: expected 'fixed', 'uniform' or 'random', got {s:?}"))),
    }
}

/// Reads a 1-D float vector of length `n` (any `n` when `None`).
fn vector(obj: &Bound<'_, PyAny>, name: &str, n: Option<usize>) -> PyResult<Vec<f64>> {
    let expected = match n {
        Some(n) => format!("a 1-D array of {n} numbers"),
        None => "a 1-D array of numbers".to_string(),
    };
    let (shape, v) = f64_values(obj, name, &expected)?;
    if shape.len() != 1 || n.is_some_and(|n| shape[0] != n) {
        return Err(PyValueError::new_err(format!("{name}: expected {expected}, got shape {shape:?}")));
    }
    Ok(v)
}

/// Reads the cue matrix: `(n, J)` numbers.
fn cue_matrix_arg(obj: &Bound<'_, PyAny>) -> PyResult<(usize, usize, Vec<f64>)> {
    let expected = "an n×J array of cue values";
    let (shape, v) = f64_values(obj, "cues", expected)?;
    match shape.as_slice() {
        [n, j] if *j > 0 => Ok((*n, *j, v)),
        _ => Err(PyValueError::new_err(format!("cues: expected {expected}, got shape {shape:?}"))),
    }
}

/// The prior: the row prior from `rows` and `height`, or fixed `prior`.
fn prior_args(n: usize, rows: Option<&Bound<'_, PyAny>>, height: Option<usize>, prior: Option<&Bound<'_, PyAny>>) -> PyResult<(Vec<f64>, Option<usize>)> {
    match (rows, height, prior) {
        (Some(r), Some(h), None) => Ok((vector(r, "rows", Some(n))?, Some(h))),
        (None, None, Some(p)) => Ok((vector(p, "prior", Some(n))?, None)),
        _ => Err(PyValueError::new_err(
            "rows, height, prior: expected either rows and height (the row prior, eq. 3-4) or prior (P(traversable) per superpixel)",
        )),
    }
}

fn use_cues_arg(use_cues: Option<Vec<bool>>, j: usize) -> PyResult<Vec<bool>> {
    match use_cues {
        None => Ok(vec![true; j]),
        Some(v) if v.len() == j => Ok(v),
        Some(v) => Err(PyValueError::new_err(format!("use_cues: expected {j} flags, got {}", v.len()))),
    }
}

/// Reads `rates` (J×2) and `g_max` (J) into a model with `lam`.
fn model_args(rates: &Bound<'_, PyAny>, g_max: &Bound<'_, PyAny>, lam: f64, j: usize) -> PyResult<Model> {
    let (shape, r) = f64_values(rates, "rates", "a J×2 array [alpha_1, alpha_2] per cue")?;
    if shape != [j, 2] {
        return Err(PyValueError::new_err(format!("rates: expected shape ({j}, 2), got {shape:?}")));
    }
    let g = vector(g_max, "g_max", Some(j))?;
    let m = Model { rates: r.chunks(2).map(|c| [c[0], c[1]]).collect(), g, lambda: lam };
    m.validate(j).py()?;
    Ok(m)
}

/// The row prior of the generative model (eq. 3–4): ``P(θ₁|C) = 1 / (1 +
/// (Y₁/Y₂)(e^{λC} − 1))``, ``Y₁ = Σ_c e^{−λc}``, ``Y₂ = Σ_c (1 − e^{−λc})``
/// over the rows ``c = 0 … height−1``.
///
/// Computed from log odds clamped at ±700, so the probabilities lie in
/// ``[e^{−700}, 1 − e^{−700}]`` in exact arithmetic (``C = 0`` gives 1 in
/// float64).
///
/// Args:
///     rows: mean row of each superpixel measured from the bottom (``C``,
///         0 at the bottom row), ≥ 0.
///     lam: rate λ > 0 (clamped to [1e-6, 1e3]).
///     height: image rows (≥ 1).
///
/// Returns:
///     float64 array, the shape of ``rows``.
#[pyfunction]
#[pyo3(signature = (rows, lam, height))]
fn row_prior<'py>(py: Python<'py>, rows: &Bound<'py, PyAny>, #[pyo3(from_py_with = args::lam)] lam: f64, #[pyo3(from_py_with = args::rows_of_image)] height: usize) -> PyResult<Bound<'py, PyAny>> {
    trav_core::error::require_positive("lam", lam).py()?;
    if height == 0 {
        return Err(PyValueError::new_err("height: expected at least 1 row, got 0"));
    }
    let (shape, c) = f64_values(rows, "rows", "an array of mean rows >= 0")?;
    if c.iter().any(|v| !v.is_finite() || *v < 0.0) {
        return Err(PyValueError::new_err("rows: expected finite mean rows >= 0"));
    }
    let p = RowPrior::new(lam, height);
    let out = try_collect("row_prior: the probabilities", c.iter().map(|&v| p.traversable(v))).py()?;
    let arr = numpy::ndarray::ArrayD::from_shape_vec(shape, out).map_err(|_| PyValueError::new_err("internal error: shape"))?;
    Ok(arr.into_pyarray(py).into_any())
}

fn report_dict<'py>(py: Python<'py>, model: &Model, report: &FitReport, names: &[String], fixed_prior: bool) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let j = model.n_cues();
    let rates = Array2::from_shape_fn((j, 2), |(a, b)| model.rates[a][b]);
    d.set_item("rates", rates.into_pyarray(py))?;
    d.set_item("g_max", Array1::from(model.g.clone()).into_pyarray(py))?;
    if fixed_prior {
        d.set_item("lambda", py.None())?;
    } else {
        d.set_item("lambda", model.lambda)?;
    }
    d.set_item("iterations", report.iterations)?;
    d.set_item("converged", report.converged)?;
    d.set_item("active", report.active.clone())?;
    let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let notes: Vec<String> = report.notes.iter().map(|n| n.describe(&refs)).collect();
    d.set_item("reasons", notes)?;
    Ok(d)
}

/// Fits the generative model (§2.5–2.6) to a cue matrix by EM: per cue a
/// mixture of two truncated exponentials on ``[0, g_max]`` (eq. 5–6), naive
/// Bayes over the cues with the row prior (eq. 1–4), rates from the
/// responsibility- and size-weighted means (eq. 7).
///
/// Args:
///     cues: ``n×J`` cue values ≥ 0 (``traversability_cues``).
///     sizes: ``n`` superpixel sizes, the M-step weights ``|S_k|`` (≥ 0).
///     rows, height: the row prior (eq. 3–4): mean row from the bottom of
///         each superpixel and the image height; λ is re-estimated each
///         M-step as ``1/C̄`` of the traversable superpixels.
///     prior: instead of ``rows``/``height``, fixed ``P(traversable)`` per
///         superpixel (not re-estimated).
///     use_cues: ``J`` flags, the cues entering the likelihood (default all).
///     init: ``"fixed"``, ``"uniform"`` or ``"random"``. Fixed with
///         ``window_overlap``: the safe-window start, a first M-step with
///         each superpixel's share of pixels inside the safe window as its
///         traversable responsibility; without it, the uniform start: uniform
///         likelihoods (the first E-step is the prior's, λ₀ = 1/C̄ over all
///         superpixels). Random: the rates drawn uniformly in [0.01, 10.01]
///         on each cue's scale (the cue's maximum = 1), from ``seed`` (the
///         paper's §3.1.2); g_max is the data's maximum (its MLE for any
///         rates).
///     window_overlap: ``n`` pixels of each superpixel inside the safe window
///         (``superpixel_histograms(...)["window_overlap"]``), each in
///         ``[0, sizes[k]]``.
///     rates, g_max, lam: an explicit starting model instead (all three;
///         ``lam`` ignored with a fixed prior). ``g_max`` below the data is
///         raised to the data's maximum.
///     max_iter: most M-steps (the paper: 10). 0 evaluates the start.
///     tol: stop when no rate changes by more than ``tol`` relative to
///         ``max(|α|, 1/g_max)``.
///     truncation: ``"mle"`` (exact maximum likelihood under truncation,
///         default) or ``"paper"`` (the printed eq. 8 step).
///     obstacle_rate: ``"free"`` (non-traversable rate of either sign, the
///         unconstrained MLE; default) or ``"increasing"`` (α₂ ≥ 0 as printed).
///
/// Returns:
///     dict: ``rates`` (J×2, ``[α₁, α₂]`` with eq. 5–6's signs), ``g_max``
///     (J), ``lambda`` (None with a fixed prior), ``iterations``,
///     ``converged``, ``active`` (cues used: constant cues are left out),
///     ``reasons`` (list of str, decisions on degenerate data),
///     ``log_ratio`` (n, ``ln P(θ₁|x)/P(θ₂|x)`` with the final model) and
///     ``probability`` (n).
///
/// Raises:
///     ValueError: shapes, negative or non-finite values, bad options.
#[pyfunction]
#[pyo3(signature = (cues, sizes, rows=None, height=None, *, prior=None, use_cues=None, init="fixed".to_owned(), seed=0,
                    window_overlap=None, rates=None, g_max=None, lam=None, max_iter=10, tol=1e-3, truncation="mle".to_owned(),
                    obstacle_rate="free".to_owned()),
        text_signature = "(cues, sizes, rows=None, height=None, *, prior=None, use_cues=None, init='fixed', seed=0, window_overlap=None, rates=None, g_max=None, lam=None, max_iter=10, tol=0.001, truncation='mle', obstacle_rate='free')")]
#[allow(clippy::too_many_arguments)]
fn fit_generative_model<'py>(
    py: Python<'py>,
    cues: &Bound<'py, PyAny>,
    sizes: &Bound<'py, PyAny>,
    rows: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = args::rows_of_image_opt)] height: Option<usize>,
    prior: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = args::use_cues)] use_cues: Option<Vec<bool>>,
    #[pyo3(from_py_with = args::init)] init: String,
    #[pyo3(from_py_with = args::seed)] seed: u64,
    window_overlap: Option<&Bound<'py, PyAny>>,
    rates: Option<&Bound<'py, PyAny>>,
    g_max: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = args::lam_opt)] lam: Option<f64>,
    #[pyo3(from_py_with = args::em_iterations)] max_iter: usize,
    #[pyo3(from_py_with = args::tol)] tol: f64,
    #[pyo3(from_py_with = args::truncation)] truncation: String,
    #[pyo3(from_py_with = args::obstacle_rate)] obstacle_rate: String,
) -> PyResult<Bound<'py, PyDict>> {
    let (n, j, x) = cue_matrix_arg(cues)?;
    let w = vector(sizes, "sizes", Some(n))?;
    let (pv, h) = prior_args(n, rows, height, prior)?;
    let use_cue = use_cues_arg(use_cues, j)?;
    let opts = EmOptions { max_iter, tol, truncation: truncation_arg(&truncation)?, obstacle_rate: obstacle_rate_arg(&obstacle_rate)? };
    let init_mode = init_arg(&init, seed)?;
    let data = CueData { x: &x, n_cues: j, weights: &w };
    data.validate().py()?;
    let pr = match h {
        Some(height) => Prior::Rows { rows: &pv, height },
        None => Prior::Fixed { traversable: &pv },
    };
    pr.validate(n).py()?;
    let start = match (rates, g_max) {
        (Some(r), Some(g)) => {
            let l = match (lam, h) {
                (Some(l), _) => l,
                (None, None) => 1.0,
                (None, Some(_)) => return Err(PyValueError::new_err("lam: expected the row prior's rate with rates and g_max")),
            };
            model_args(r, g, l, j)?
        }
        (None, None) => {
            let share = match window_overlap {
                Some(o) => {
                    let o = vector(o, "window_overlap", Some(n))?;
                    if let Some(k) = o.iter().zip(&w).position(|(&a, &b)| !(a >= 0.0 && a <= b)) {
                        return Err(PyValueError::new_err(format!(
                            "window_overlap: expected pixel counts in [0, sizes], got {} for superpixel {k} of size {}",
                            o[k], w[k]
                        )));
                    }
                    Some(o.iter().zip(&w).map(|(&a, &b)| if b > 0.0 { a / b } else { 0.0 }).collect::<Vec<f64>>())
                }
                None => None,
            };
            em::initial_model(&data, &pr, init_mode, share.as_deref(), &use_cue, &opts, &mut SplitMix64::new(seed)).py()?
        }
        _ => return Err(PyValueError::new_err("rates, g_max: expected both or neither")),
    };
    let mut ws = EmWorkspace::new();
    let (model, report) = py.run_detached(|| em::fit(&data, &pr, &start, &use_cue, &opts, &mut ws)).py()?;
    let names: Vec<String> = (0..j).map(|c| format!("cue {c}")).collect();
    let d = report_dict(py, &model, &report, &names, h.is_none())?;
    const WHAT: &str = "fit_generative_model: the superpixels' posteriors";
    d.set_item("log_ratio", Array1::from(try_to_vec(WHAT, ws.log_ratios()).py()?).into_pyarray(py))?;
    let p = try_collect(WHAT, ws.log_ratios().iter().map(|&l| posterior::probability(l))).py()?;
    d.set_item("probability", Array1::from(p).into_pyarray(py))?;
    Ok(d)
}

/// Log posterior ratios ``ln P(θ₁|x) − ln P(θ₂|x)`` of the generative model
/// (eq. 1–2) for given parameters: the row prior (or a fixed prior) plus,
/// for each used cue, ``ln P(x|θ₁) − ln P(x|θ₂)`` with eq. 5–6.
///
/// Args:
///     cues: ``n×J`` cue values in ``[0, g_max]``.
///     rates: ``J×2`` ``[α₁, α₂]`` (eq. 5–6's signs; 0 is uniform). A
///         decay ``α·g_max`` beyond ±1000, the bound the EM keeps, is read
///         as ±1000 (the same law to within ``g_max/1000``).
///     g_max: ``J`` truncation points (> 0 for a used cue).
///     rows, height, lam: the row prior (eq. 3–4); or ``prior``: fixed
///         ``P(traversable)`` per superpixel.
///     use_cues: ``J`` flags (default all).
///
/// Returns:
///     float64 array of ``n`` finite log ratios (MAP: traversable iff ≥ 0).
///
/// Raises:
///     ValueError: a cue outside ``[0, g_max]``, bad shapes or values.
#[pyfunction]
#[pyo3(signature = (cues, rates, g_max, rows=None, height=None, lam=None, *, prior=None, use_cues=None))]
#[allow(clippy::too_many_arguments)]
fn generative_log_ratio<'py>(
    py: Python<'py>,
    cues: &Bound<'py, PyAny>,
    rates: &Bound<'py, PyAny>,
    g_max: &Bound<'py, PyAny>,
    rows: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = args::rows_of_image_opt)] height: Option<usize>,
    #[pyo3(from_py_with = args::lam_opt)] lam: Option<f64>,
    prior: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = args::use_cues)] use_cues: Option<Vec<bool>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (n, j, x) = cue_matrix_arg(cues)?;
    let (pv, h) = prior_args(n, rows, height, prior)?;
    let use_cue = use_cues_arg(use_cues, j)?;
    let lam = match (h, lam) {
        (Some(_), Some(l)) => l,
        (Some(_), None) => return Err(PyValueError::new_err("lam: expected the row prior's rate with rows and height")),
        (None, _) => 1.0,
    };
    let model = model_args(rates, g_max, lam, j)?;
    const WHAT: &str = "generative_log_ratio: the superpixels' log ratios";
    let w = try_vec(WHAT, n, 1.0).py()?;
    let data = CueData { x: &x, n_cues: j, weights: &w };
    data.validate().py()?;
    for c in (0..j).filter(|&c| use_cue[c]) {
        let g = model.g[c];
        if g <= 0.0 {
            return Err(PyValueError::new_err(format!("g_max: expected > 0 for used cue {c}, got {g}")));
        }
        if let Some(k) = (0..n).find(|&k| data.at(k, c) > g) {
            return Err(PyValueError::new_err(format!(
                "cues: expected values in [0, g_max]; cue {c} of superpixel {k} is {} > g_max = {g}",
                data.at(k, c)
            )));
        }
    }
    let pr = match h {
        Some(height) => Prior::Rows { rows: &pv, height },
        None => Prior::Fixed { traversable: &pv },
    };
    pr.validate(n).py()?;
    let mut out = try_zeroed::<f64>(WHAT, n).py()?;
    posterior::log_ratios(&data, &pr, &model, &use_cue, &mut out);
    Ok(Array1::from(out).into_pyarray(py))
}

/// Paints per-superpixel values back to pixels: ``out[i, j] =
/// values[labels[i, j]]``, ``fill`` where the label is negative.
///
/// Args:
///     labels: ``H×W`` integer labels.
///     values: one number per superpixel (``len > labels.max()``).
///     fill: value of unlabelled pixels.
///
/// Returns:
///     ``H×W`` float64 array.
#[pyfunction]
#[pyo3(signature = (labels, values, fill=0.0))]
fn paint_superpixels<'py>(py: Python<'py>, labels: &Bound<'py, PyAny>, values: &Bound<'py, PyAny>, #[pyo3(from_py_with = args::fill)] fill: f64) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let shape = labels
        .cast::<numpy::PyUntypedArray>()
        .map(|a| numpy::PyUntypedArrayMethods::shape(a).to_vec())
        .map_err(|_| PyTypeError::new_err(format!("labels: expected a 2-D integer array, got {}", arrays::describe(labels))))?;
    if shape.len() != 2 {
        return Err(PyValueError::new_err(format!("labels: expected a 2-D integer array, got shape {shape:?}")));
    }
    let lab = labels_i32(labels, "labels", (shape[0], shape[1]))?;
    let v = vector(values, "values", None)?;
    let mut out = try_zeroed::<f64>("paint_superpixels: the painted map", shape[0] * shape[1]).py()?;
    trav_core::labels::paint(lab.values(), &v, fill, shape[1], &mut out).py()?;
    arrays::array2_from_vec(py, (shape[0], shape[1]), out)
}

/// Reads a list of cue names into six flags.
pub fn cue_names_arg(cues: Option<Vec<String>>) -> PyResult<[bool; N_CUES]> {
    let Some(names) = cues else { return Ok([true; N_CUES]) };
    let mut flags = [false; N_CUES];
    for name in &names {
        match Cue::from_name(name) {
            Some(c) => flags[c.index()] = true,
            None => {
                let all: Vec<&str> = Cue::ALL.iter().map(|c| c.name()).collect();
                return Err(PyValueError::new_err(format!("cues: expected names among {all:?}, got {name:?}")));
            }
        }
    }
    if !flags.iter().any(|&f| f) {
        return Err(PyValueError::new_err("cues: expected at least one cue, got none"));
    }
    Ok(flags)
}

/// `(rates, g_max, lambda)` as returned to Python.
type StateTuple<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, f64);

/// The generative model's fused per-frame pipeline (one call per frame):
/// descriptors (Table 1) → G-statistic cues → EM → posterior → painted maps,
/// buffers kept between frames. The public interface is
/// ``travrs.GenerativeSegmenter``; this class is its engine.
///
/// ``GenerativePipeline(*, cues=None, safe_window=None, floor=1e-6,
/// max_iter=10, tol=1e-3, truncation="mle", obstacle_rate="free",
/// init="fixed", seed=0, temporal=False, temporal_steps=1,
/// superpixels="felzenszwalb", sigma=0.5, k=100.0, min_size=100, grey=False)``
///
/// Safe to share between threads: each call runs whole, and a call made
/// while another thread's runs on the same pipeline waits for it (with the
/// GIL released). Calls are therefore serialised; for frames in parallel,
/// use one pipeline per thread or ``run_batch``.
#[pyclass(module = "travrs._core", name = "GenerativePipeline", frozen)]
pub struct PyGenerativePipeline {
    /// Locked for each call (pyo3's borrow flag would refuse a second call
    /// with a bare "Already borrowed" while the first runs without the GIL).
    inner: Mutex<GenerativePipeline>,
}

impl PyGenerativePipeline {
    /// Runs `f` on the pipeline with the GIL released, once no other call
    /// on it is running. The lock is taken and given back inside
    /// `py.detach`: a thread holding the GIL never waits for it, so a
    /// thread holding it can always get the GIL back.
    fn locked<R: Send>(&self, py: Python<'_>, f: impl FnOnce(&mut GenerativePipeline) -> R + Send) -> R {
        py.run_detached(|| {
            // A panic inside a call (a bug) leaves a pipeline that the next
            // frame overwrites, as before the lock: go on with it.
            let mut inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
            f(&mut inner)
        })
    }
}

#[pymethods]
impl PyGenerativePipeline {
    #[new]
    #[pyo3(signature = (*, cues=None, safe_window=None, floor=1e-6, max_iter=10, tol=1e-3, truncation="mle".to_owned(),
                        obstacle_rate="free".to_owned(), init="fixed".to_owned(), seed=0, temporal=false, temporal_steps=1,
                        superpixels="felzenszwalb".to_owned(), sigma=0.5, k=100.0, min_size=100, grey=false),
           text_signature = "(*, cues=None, safe_window=None, floor=1e-6, max_iter=10, tol=1e-3, truncation='mle', \
obstacle_rate='free', init='fixed', seed=0, temporal=False, temporal_steps=1, superpixels='felzenszwalb', sigma=0.5, \
k=100.0, min_size=100, grey=False)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = args::cue_names)] cues: Option<Vec<String>>,
        #[pyo3(from_py_with = args::safe_window)] safe_window: Option<(i64, i64, i64, i64)>,
        #[pyo3(from_py_with = args::floor)] floor: f64,
        #[pyo3(from_py_with = args::em_iterations)] max_iter: usize,
        #[pyo3(from_py_with = args::tol)] tol: f64,
        #[pyo3(from_py_with = args::truncation)] truncation: String,
        #[pyo3(from_py_with = args::obstacle_rate)] obstacle_rate: String,
        #[pyo3(from_py_with = args::init)] init: String,
        #[pyo3(from_py_with = args::seed)] seed: u64,
        #[pyo3(from_py_with = args::temporal)] temporal: bool,
        #[pyo3(from_py_with = args::temporal_steps)] temporal_steps: usize,
        #[pyo3(from_py_with = args::superpixels)] superpixels: String,
        #[pyo3(from_py_with = args::sigma)] sigma: f64,
        #[pyo3(from_py_with = args::k)] k: f64,
        #[pyo3(from_py_with = args::min_size)] min_size: usize,
        #[pyo3(from_py_with = args::grey)] grey: bool,
    ) -> PyResult<Self> {
        let window = match safe_window {
            None => WindowSpec::Paper,
            Some((x, y, w, h)) => {
                if x < 0 || y < 0 || w <= 0 || h <= 0 {
                    return Err(PyValueError::new_err(format!(
                        "safe_window: expected (x, y, width, height) with x, y >= 0 and width, height >= 1, got ({x}, {y}, {w}, {h})"
                    )));
                }
                WindowSpec::Fixed(Rect { x: x as usize, y: y as usize, width: w as usize, height: h as usize })
            }
        };
        let params = PipelineParams {
            cues: cue_names_arg(cues)?,
            window,
            floor,
            em: EmOptions { max_iter, tol, truncation: truncation_arg(&truncation)?, obstacle_rate: obstacle_rate_arg(&obstacle_rate)? },
            init: init_arg(&init, seed)?,
            temporal,
            temporal_steps,
        };
        let method = match superpixels.as_str() {
            "felzenszwalb" => Superpixels::Felzenszwalb(FelzenszwalbParams { sigma, k, min_size, grey }),
            _ => return Err(PyValueError::new_err(format!("superpixels: expected 'felzenszwalb', got {superpixels:?}"))),
        };
        Ok(Self { inner: Mutex::new(GenerativePipeline::with_superpixels(params, method).py()?) })
    }

    /// Runs one frame: the pipeline's superpixels, or the given ``labels``;
    /// returns a dict of the painted maps, the per-superpixel arrays, the
    /// fitted parameters and the stage timings (see
    /// ``travrs.GenerativeResult``; ``labels`` is in it only when computed).
    #[pyo3(signature = (image, labels=None, superpixel_seconds=0.0))]
    fn run<'py>(&self, py: Python<'py>, image: &Bound<'py, PyAny>, labels: Option<&Bound<'py, PyAny>>, superpixel_seconds: f64) -> PyResult<Bound<'py, PyDict>> {
        let img = arrays::image_u8(image, "image", true)?;
        let view = img.view()?;
        let (h, w) = (img.height(), img.width());
        let lab = labels.map(|l| labels_i32(l, "labels", (h, w))).transpose()?;
        let values = lab.as_ref().map(|l| l.values());
        // The outputs are copied out before the lock is given back.
        let out = self.locked(py, |p| {
            pool::install_for(h * w, || {
                match values {
                    Some(values) => p.run_with_labels(view, values, superpixel_seconds),
                    None => p.run(view),
                }
                .and_then(|()| FrameOut::capture(p, values.is_none()))
            })
        });
        out.py()?.into_dict(py)
    }

    /// Runs a sequence of frames in order, their superpixels, descriptors
    /// and cues computed in parallel (one frame per thread at a time) and
    /// EM frame after frame: the results are those of ``run`` on each
    /// frame in turn. Returns one dict per frame, as ``run`` (with
    /// ``labels``). On an error the frames before the bad one have been run
    /// (the carried state is theirs) but none is returned.
    fn run_batch<'py>(&self, py: Python<'py>, images: Vec<Bound<'py, PyAny>>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let args = images
            .iter()
            .enumerate()
            .map(|(i, im)| arrays::image_u8(im, "image", true).map_err(|e| renamed(py, e, &format!("images[{i}]"))))
            .collect::<PyResult<Vec<_>>>()?;
        let views = args.iter().map(|a| a.view()).collect::<PyResult<Vec<_>>>()?;
        let (outs, status) = self.locked(py, |inner| {
            pool::install(|| {
                let mut outs = Vec::with_capacity(views.len());
                let status = inner.run_batch(&views, |p| -> trav_core::Result<()> {
                    outs.push(FrameOut::capture(p, true)?);
                    Ok(())
                });
                (outs, status)
            })
        });
        // The frames before the bad one were run: it is the next.
        status.py().map_err(|e| renamed(py, e, &format!("images[{}]", outs.len())))?;
        outs.into_iter().map(|o| o.into_dict(py)).collect()
    }

    /// Forgets the carried parameters (temporal mode) and restarts the
    /// random initialisation from its seed.
    fn reset(&self, py: Python<'_>) {
        self.locked(py, |p| p.reset());
    }

    /// The parameters carried to the next frame (temporal mode), as
    /// ``(rates, g_max, lambda)``, or None.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Option<StateTuple<'py>>> {
        match self.locked(py, |p| p.state().cloned()) {
            None => Ok(None),
            Some(m) => {
                let rates = Array2::from_shape_fn((m.n_cues(), 2), |(a, b)| m.rates[a][b]).into_pyarray(py);
                Ok(Some((rates, Array1::from(m.g.clone()).into_pyarray(py), m.lambda)))
            }
        }
    }

    /// Sets the carried parameters (temporal mode): ``rates`` 6×2,
    /// ``g_max`` 6, ``lam`` > 0; or all None to forget them.
    #[pyo3(signature = (rates=None, g_max=None, lam=None))]
    fn set_state(&self, py: Python<'_>, rates: Option<&Bound<'_, PyAny>>, g_max: Option<&Bound<'_, PyAny>>, lam: Option<f64>) -> PyResult<()> {
        let state = match (rates, g_max, lam) {
            (None, None, None) => None,
            (Some(r), Some(g), Some(l)) => Some(model_args(r, g, l, N_CUES)?),
            _ => return Err(PyValueError::new_err("rates, g_max, lam: expected all three or none")),
        };
        self.locked(py, |p| p.set_state(state)).py()
    }
}

/// `err`, of the same type, about `name` instead of an argument called
/// "image" (see [`renamed_message`]).
fn renamed(py: Python<'_>, err: PyErr, name: &str) -> PyErr {
    PyErr::from_type(err.get_type(py), renamed_message(&err.value(py).to_string(), "image", name))
}

/// One frame's outputs, copied out of the pipeline (possibly while the GIL
/// is released) and turned into the dict `run` returns.
struct FrameOut {
    shape: (usize, usize),
    n_regions: usize,
    model: Model,
    report: FitReport,
    reasons: Vec<String>,
    mask: Vec<bool>,
    probability: Vec<f32>,
    log_ratio: Vec<f32>,
    cues: Vec<f64>,
    sizes: Vec<f64>,
    rows: Vec<f64>,
    superpixel_log_ratio: Vec<f64>,
    window: Rect,
    outcome: Outcome,
    timings: Timings,
    labels: Option<Vec<i32>>,
}

impl FrameOut {
    /// # Errors
    /// [`trav_core::TravError::OutOfMemory`] when the copies cannot be
    /// allocated.
    fn capture(p: &GenerativePipeline, with_labels: bool) -> trav_core::Result<Self> {
        const MAPS: &str = "GenerativePipeline: the frame's maps";
        const REGIONS: &str = "GenerativePipeline: the frame's superpixel arrays";
        Ok(Self {
            shape: p.shape(),
            n_regions: p.n_regions(),
            model: p.model().clone(),
            report: p.report().clone(),
            reasons: p.reasons(),
            mask: try_to_vec(MAPS, p.mask())?,
            probability: try_to_vec(MAPS, p.probability())?,
            log_ratio: try_to_vec(MAPS, p.log_ratio_map())?,
            cues: try_to_vec(REGIONS, p.cues())?,
            sizes: try_to_vec(REGIONS, p.sizes())?,
            rows: try_to_vec(REGIONS, p.rows())?,
            superpixel_log_ratio: try_to_vec(REGIONS, p.log_ratios())?,
            window: p.window(),
            outcome: p.outcome(),
            timings: p.timings(),
            labels: if with_labels { Some(try_to_vec(MAPS, p.labels())?) } else { None },
        })
    }

    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let (h, w) = self.shape;
        let names: Vec<String> = Cue::ALL.iter().map(|c| c.name().to_string()).collect();
        let d = report_dict(py, &self.model, &self.report, &names, false)?;
        d.set_item("reasons", self.reasons)?;
        d.set_item("mask", arrays::array2_from_vec(py, (h, w), self.mask)?)?;
        d.set_item("probability", arrays::array2_from_vec(py, (h, w), self.probability)?)?;
        d.set_item("log_ratio", arrays::array2_from_vec(py, (h, w), self.log_ratio)?)?;
        d.set_item("cues", arrays::array2_from_vec(py, (self.n_regions, N_CUES), self.cues)?)?;
        d.set_item("sizes", Array1::from(self.sizes).into_pyarray(py))?;
        d.set_item("rows", Array1::from(self.rows).into_pyarray(py))?;
        d.set_item("superpixel_log_ratio", Array1::from(self.superpixel_log_ratio).into_pyarray(py))?;
        let win = self.window;
        d.set_item("safe_window", (win.x, win.y, win.width, win.height))?;
        d.set_item(
            "outcome",
            match self.outcome {
                Outcome::Fitted => "fitted",
                Outcome::AllTraversable => "all_traversable",
                Outcome::NoSuperpixels => "no_superpixels",
            },
        )?;
        let t = self.timings;
        let td = PyDict::new(py);
        td.set_item("superpixels", t.superpixels)?;
        td.set_item("descriptors", t.descriptors)?;
        td.set_item("cues", t.cues)?;
        td.set_item("em", t.em)?;
        td.set_item("paint", t.paint)?;
        td.set_item("total", t.total)?;
        d.set_item("timings", td)?;
        if let Some(labels) = self.labels {
            d.set_item("labels", arrays::array2_from_vec(py, (h, w), labels)?)?;
        }
        Ok(d)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(row_prior, m)?)?;
    m.add_function(wrap_pyfunction!(fit_generative_model, m)?)?;
    m.add_function(wrap_pyfunction!(generative_log_ratio, m)?)?;
    m.add_function(wrap_pyfunction!(paint_superpixels, m)?)?;
    m.add_class::<PyGenerativePipeline>()?;
    Ok(())
}
