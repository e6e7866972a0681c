//! Reading NumPy arguments without copying them.
//!
//! A C-contiguous array is read in place. Any other layout (a slice with a
//! step, a transposed or Fortran-ordered array) is copied once into a
//! C-contiguous buffer before the GIL is released; results are the same.

use numpy::{PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use trav_core::ImageU8;

use crate::errors::IntoPyResult;

/// A borrowed (or, for non-contiguous input, copied) 8-bit image.
pub struct ImageArg<'py> {
    array: PyReadonlyArrayDyn<'py, u8>,
    owned: Option<Vec<u8>>,
    height: usize,
    width: usize,
    channels: usize,
}

impl ImageArg<'_> {
    /// The image as a core view; valid while `self` lives.
    pub fn view(&self) -> PyResult<ImageU8<'_>> {
        let data = match &self.owned {
            Some(v) => v.as_slice(),
            None => self
                .array
                .as_slice()
                .map_err(|_| PyValueError::new_err("image: internal error, lost contiguity"))?,
        };
        ImageU8::new(data, self.height, self.width, self.channels).py()
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn width(&self) -> usize {
        self.width
    }
}

/// Describes a Python object for an error message: `float64 array of shape
/// (2, 3)` or `list`.
pub fn describe(obj: &Bound<'_, PyAny>) -> String {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let dtype = a.dtype().str().map(|s| s.to_string()).unwrap_or_else(|_| "?".into());
        format!("{dtype} array of shape {:?}", a.shape())
    } else {
        obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "object".into())
    }
}

/// Extracts a uint8 image argument of shape (H, W, 3), or (H, W) when
/// `allow_grey` is true.
///
/// # Errors
/// `TypeError` for a non-array or a dtype other than uint8; `ValueError`
/// for a wrong number of dimensions or channels, or an empty image.
pub fn image_u8<'py>(obj: &Bound<'py, PyAny>, name: &'static str, allow_grey: bool) -> PyResult<ImageArg<'py>> {
    let expected = if allow_grey {
        "a uint8 array of shape (H, W, 3) (RGB) or (H, W) (grey)"
    } else {
        "a uint8 array of shape (H, W, 3) (RGB)"
    };
    let untyped = obj
        .cast::<PyUntypedArray>()
        .map_err(|_| PyTypeError::new_err(format!("{name}: expected {expected}, got {}", describe(obj))))?;
    let typed = untyped
        .cast::<PyArrayDyn<u8>>()
        .map_err(|_| PyTypeError::new_err(format!("{name}: expected {expected}, got {}", describe(obj))))?;
    let shape = typed.shape().to_vec();
    let (height, width, channels) = match shape.as_slice() {
        [h, w] if allow_grey => (*h, *w, 1),
        [h, w, 3] => (*h, *w, 3),
        [h, w, 1] if allow_grey => (*h, *w, 1),
        _ => {
            return Err(PyValueError::new_err(format!(
                "{name}: expected {expected}, got shape {shape:?}"
            )))
        }
    };
    if height == 0 || width == 0 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a non-empty image, got shape {shape:?}"
        )));
    }
    let array = typed.readonly();
    // is_c_contiguous, not as_slice().is_ok(): a Fortran-ordered array is
    // "contiguous" too, and its slice is not in row-major order.
    let owned = if typed.is_c_contiguous() {
        None
    } else {
        Some(array.as_array().iter().copied().collect())
    };
    Ok(ImageArg { array, owned, height, width, channels })
}

/// Moves an owned row-major buffer into a new 2-D NumPy array (no copy).
pub fn array2_from_vec<'py, T: numpy::Element>(
    py: Python<'py>,
    shape: (usize, usize),
    data: Vec<T>,
) -> PyResult<Bound<'py, numpy::PyArray2<T>>> {
    use numpy::IntoPyArray;
    let n = data.len();
    numpy::ndarray::Array2::from_shape_vec(shape, data)
        .map(|a| a.into_pyarray(py))
        .map_err(|_| PyValueError::new_err(format!("internal error: {n} values do not fill shape {shape:?}")))
}

/// A borrowed (or, for non-contiguous input, copied) numeric array argument.
pub struct ArrayArg<'py, T: numpy::Element> {
    array: PyReadonlyArrayDyn<'py, T>,
    owned: Option<Vec<T>>,
    /// The array's shape.
    pub shape: Vec<usize>,
}

impl<T: numpy::Element + Copy> ArrayArg<'_, T> {
    /// The values in C order.
    pub fn slice(&self) -> &[T] {
        match &self.owned {
            Some(v) => v.as_slice(),
            None => self.array.as_slice().unwrap_or(&[]),
        }
    }
}

/// Extracts an array argument of element type `T` with one of the numbers
/// of dimensions in `ndims`; `what` describes it for error messages
/// (`"a float32 array of shape (h, w, D)"`).
///
/// # Errors
/// `TypeError` for a non-array or another dtype; `ValueError` for another
/// number of dimensions.
pub fn array_arg<'py, T: numpy::Element + Copy>(
    obj: &Bound<'py, PyAny>,
    name: &'static str,
    ndims: &[usize],
    what: &str,
) -> PyResult<ArrayArg<'py, T>> {
    let err = || PyTypeError::new_err(format!("{name}: expected {what}, got {}", describe(obj)));
    let typed = obj.cast::<PyUntypedArray>().map_err(|_| err())?.cast::<PyArrayDyn<T>>().map_err(|_| err())?;
    let shape = typed.shape().to_vec();
    if !ndims.contains(&shape.len()) {
        return Err(PyValueError::new_err(format!("{name}: expected {what}, got shape {shape:?}")));
    }
    let array = typed.readonly();
    let owned = if typed.is_c_contiguous() { None } else { Some(array.as_array().iter().copied().collect()) };
    Ok(ArrayArg { array, owned, shape })
}
