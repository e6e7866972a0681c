//! Scalar arguments whose conversion errors name the argument on every
//! Python version.
//!
//! When pyo3 cannot convert an argument (`n_segments=40.0`, `k=None`,
//! `n_segments=2**63`), the error is Python's own (`TypeError: 'float' object
//! cannot be interpreted as an integer`). pyo3 names the argument only by
//! adding a note to the exception, which needs Python 3.11; on 3.9 and 3.10
//! (Ubuntu 22.04, ROS 2 Humble, JetPack 6) the message alone would not say
//! which argument was wrong. Each function here converts one argument,
//! `#[pyo3(from_py_with = args::n_segments)]`, and on failure raises the same
//! exception type with the message `"n_segments: <Python's message>"`.
//!
//! The public functions of `travrs` use these, and so do the kernels and
//! classes of `_core` that the Python package calls after checking the
//! arguments itself (`travrs.prototype`'s TARTS kernels, the generative
//! pipeline behind `travrs.GenerativeSegmenter`): they are importable, so
//! they name their arguments too.

use pyo3::prelude::*;

/// `obj` converted to `T`; a failed conversion keeps its exception type and
/// gets `"{name}: "` before its message.
pub fn named<'a, 'py, T>(obj: &'a Bound<'py, PyAny>, name: &str) -> PyResult<T>
where
    T: FromPyObject<'a, 'py>,
{
    obj.extract::<T>().map_err(|e| {
        let e: PyErr = e.into();
        let py = obj.py();
        let message = e.value(py).str().map(|s| s.to_string()).unwrap_or_default();
        PyErr::from_type(e.get_type(py), format!("{name}: {message}"))
    })
}

/// `obj` as an integer; like [`named`], except that a bool (an `int`
/// subclass that pyo3 would take as 0 or 1) is a `TypeError`, as in
/// `travrs._args`, and an integer out of the type's range (negative for a
/// count, beyond 64 bits) is a `ValueError`, as the docstrings say, not
/// Python's `OverflowError`.
pub fn named_int<'a, 'py, T>(obj: &'a Bound<'py, PyAny>, name: &str) -> PyResult<T>
where
    T: FromPyObject<'a, 'py>,
{
    if obj.is_instance_of::<pyo3::types::PyBool>() {
        return Err(pyo3::exceptions::PyTypeError::new_err(format!("{name}: expected an integer, got {}", obj.repr()?)));
    }
    named(obj, name).map_err(|e: PyErr| {
        let py = obj.py();
        if e.is_instance_of::<pyo3::exceptions::PyOverflowError>(py) {
            let got = obj.repr().map(|r| r.to_string()).unwrap_or_default();
            pyo3::exceptions::PyValueError::new_err(format!("{name}: expected an integer in the argument's range, got {got}"))
        } else {
            e
        }
    })
}

/// [`named_int`] for an optional integer (None stays None).
pub fn named_int_opt<'a, 'py, T>(obj: &'a Bound<'py, PyAny>, name: &str) -> PyResult<Option<T>>
where
    T: FromPyObject<'a, 'py>,
{
    if obj.is_none() {
        Ok(None)
    } else {
        named_int(obj, name).map(Some)
    }
}

/// One converter per argument name and type: `fn_name(Type)` converts
/// the argument `fn_name`; `fn_name(Type) = "name"` one that Python calls
/// `name` (for a name that appears with two types). `fn_name(str)` gives a
/// `String` (a signature's default is then `"value".to_owned()`, and the
/// function needs a `text_signature` to show the plain literal); an
/// integer type (`i64`, `u64`, `usize`) refuses a bool ([`named_int`]).
macro_rules! converters {
    ($($f:ident($($t:tt)+) $(= $name:literal)?;)*) => {
        $( converters!(@one $f ($($t)+) converters!(@name $f $($name)?)); )*
    };
    (@one $f:ident (str) $name:expr) => {
        pub fn $f(obj: &Bound<'_, PyAny>) -> PyResult<String> {
            named(obj, $name)
        }
    };
    (@one $f:ident (i64) $name:expr) => { converters!(@int $f i64 $name); };
    (@one $f:ident (u64) $name:expr) => { converters!(@int $f u64 $name); };
    (@one $f:ident (usize) $name:expr) => { converters!(@int $f usize $name); };
    (@one $f:ident (Option<usize>) $name:expr) => {
        pub fn $f(obj: &Bound<'_, PyAny>) -> PyResult<Option<usize>> {
            named_int_opt(obj, $name)
        }
    };
    (@int $f:ident $t:ident $name:expr) => {
        pub fn $f(obj: &Bound<'_, PyAny>) -> PyResult<$t> {
            named_int(obj, $name)
        }
    };
    (@one $f:ident ($t:ty) $name:expr) => {
        pub fn $f(obj: &Bound<'_, PyAny>) -> PyResult<$t> {
            named(obj, $name)
        }
    };
    (@name $f:ident $name:literal) => { $name };
    (@name $f:ident) => { stringify!($f) };
}

converters! {
    // superpixels
    n_segments(i64);
    compactness(f64);
    max_iter(i64);
    enforce_connectivity(bool);
    min_size_factor(f64);
    distance(str);
    subsample(i64);
    merge(str);
    sigma(f64);
    k(f64);
    grey(bool);
    // descriptors, cues and the generative model
    safe_window(Option<(i64, i64, i64, i64)>);
    floor(f64);
    lam(f64);
    lam_opt(Option<f64>) = "lam";
    rows_of_image(usize) = "height";
    rows_of_image_opt(Option<usize>) = "height";
    use_cues(Option<Vec<bool>>);
    init(str);
    seed(u64);
    em_iterations(usize) = "max_iter";
    tol(f64);
    truncation(str);
    obstacle_rate(str);
    cue_names(Option<Vec<String>>) = "cues";
    temporal(bool);
    temporal_steps(usize);
    superpixels(str);
    min_size(usize);
    fill(f64);
    // cameras and footprints
    image_width(i64) = "width";
    image_height(i64) = "height";
    model(str);
    width(f64);
    length(f64);
    sample_spacing(Option<f64>);
    indices(Vec<i64>);
    older_than(i64);
    rho(f64);
    min_distance(f64);
    grid_shape((i64, i64));
    threshold(f64);
    name(str);
    // TARTS kernels (called by travrs.prototype, which checks first)
    alignment(str);
    eta(f64);
    threshold_mode(str) = "threshold";
    weighting(str);
    n_prototypes(usize);
    kmeans_iterations(usize) = "max_iter";
    grid_rows(usize) = "rows";
    grid_cols(usize) = "cols";
    standardise(bool);
    // threads
    n(usize);
}
