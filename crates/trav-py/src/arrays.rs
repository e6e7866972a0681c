//! Reading NumPy arguments without copying them.
//!
//! A C-contiguous, aligned array is read in place. Any other layout (a slice
//! with a step, a transposed or Fortran-ordered array, or one whose elements
//! sit at unaligned addresses, as `numpy.frombuffer(buf, offset=1)` gives) is
//! copied once, by NumPy, into a C-contiguous aligned array before the GIL is
//! released ([`c_aligned`]); results are the same.

use numpy::{PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use trav_core::fallible::{try_collect, try_with_capacity};
use trav_core::ImageU8;

use crate::errors::IntoPyResult;

/// A borrowed (or, for another layout, copied) 8-bit image.
pub struct ImageArg<'py> {
    array: PyReadonlyArrayDyn<'py, u8>,
    height: usize,
    width: usize,
    channels: usize,
}

impl ImageArg<'_> {
    /// The image as a core view; valid while `self` lives.
    pub fn view(&self) -> PyResult<ImageU8<'_>> {
        let data = self
            .array
            .as_slice()
            .map_err(|_| PyValueError::new_err("image: internal error, lost contiguity"))?;
        ImageU8::new(data, self.height, self.width, self.channels).py()
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn width(&self) -> usize {
        self.width
    }
}

/// `a` itself when it is C-contiguous and aligned, which Rust reads in
/// place; otherwise one C-contiguous, aligned copy (`numpy.require(a,
/// requirements="CA")`). `as_slice` would also accept a Fortran-ordered
/// array (its memory is contiguous too, in column-major order), and refuses
/// an unaligned one.
pub fn c_aligned<'py>(a: &Bound<'py, PyUntypedArray>) -> PyResult<Bound<'py, PyUntypedArray>> {
    if a.is_c_contiguous() && a.is_aligned() {
        return Ok(a.clone());
    }
    let np = a.py().import("numpy")?;
    let copy = np.call_method1("require", (a, a.py().None(), "CA"))?;
    Ok(copy.cast_into::<PyUntypedArray>()?)
}

/// Describes a Python object for an error message: `float64 array of shape
/// (2, 3)` or `list`.
pub fn describe(obj: &Bound<'_, PyAny>) -> String {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let dtype = a.dtype().str().map(|s| s.to_string()).unwrap_or_else(|_| "?".into());
        // `>f4` reads like float32: say why it is not accepted.
        let foreign = if cfg!(target_endian = "little") { '>' } else { '<' };
        let swapped = if dtype.starts_with(foreign) {
            " in non-native byte order (convert it with .astype(a.dtype.newbyteorder('=')))"
        } else {
            ""
        };
        format!("{dtype} array of shape {:?}{swapped}", a.shape())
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
    untyped
        .cast::<PyArrayDyn<u8>>()
        .map_err(|_| PyTypeError::new_err(format!("{name}: expected {expected}, got {}", describe(obj))))?;
    let shape = untyped.shape().to_vec();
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
    let array = c_aligned(untyped)?.cast_into::<PyArrayDyn<u8>>()?.readonly();
    Ok(ImageArg { array, height, width, channels })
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

/// A label-map argument: an integer array of shape `(height, width)`, read
/// in place when it is C-contiguous, aligned int32, otherwise copied once
/// (values must fit int32).
pub struct LabelsArg<'py> {
    array: Option<numpy::PyReadonlyArray2<'py, i32>>,
    owned: Option<Vec<i32>>,
}

impl LabelsArg<'_> {
    /// The labels, row-major.
    pub fn values(&self) -> &[i32] {
        match (&self.owned, &self.array) {
            (Some(v), _) => v,
            (None, Some(a)) => a.as_slice().expect("labels are C-contiguous and aligned (c_aligned)"),
            (None, None) => &[],
        }
    }
}

/// Reads a label map of shape `shape` (any integer dtype).
///
/// # Errors
/// `TypeError` for a non-array or a non-integer dtype; `ValueError` for
/// another shape or a value outside int32.
pub fn labels_i32<'py>(obj: &Bound<'py, PyAny>, name: &str, shape: (usize, usize)) -> PyResult<LabelsArg<'py>> {
    let expected = format!("an integer array of shape ({}, {})", shape.0, shape.1);
    let untyped = obj
        .cast::<PyUntypedArray>()
        .map_err(|_| PyTypeError::new_err(format!("{name}: expected {expected}, got {}", describe(obj))))?;
    if untyped.shape() != [shape.0, shape.1] {
        return Err(PyValueError::new_err(format!("{name}: expected {expected}, got shape {:?}", untyped.shape())));
    }
    if untyped.cast::<numpy::PyArray2<i32>>().is_ok() {
        let ro = c_aligned(untyped)?.cast_into::<numpy::PyArray2<i32>>()?.readonly();
        return Ok(LabelsArg { array: Some(ro), owned: None });
    }
    if !matches!(untyped.dtype().kind(), b'i' | b'u') {
        return Err(PyTypeError::new_err(format!("{name}: expected {expected}, got {}", describe(obj))));
    }
    let np = obj.py().import("numpy")?;
    let wide = np.call_method1("require", (obj, "int64", "CA"))?;
    let wide = wide.cast::<numpy::PyArray2<i64>>().map_err(|_| PyTypeError::new_err(format!("{name}: expected {expected}")))?;
    let ro = wide.readonly();
    let mut owned = try_with_capacity("labels: a copy as int32", shape.0 * shape.1).py()?;
    for &v in ro.as_array().iter() {
        let v32 = i32::try_from(v).map_err(|_| PyValueError::new_err(format!("{name}: expected labels that fit int32, got {v}")))?;
        owned.push(v32);
    }
    Ok(LabelsArg { array: None, owned: Some(owned) })
}

/// Reads a real-valued array argument (an array of any real dtype, a list
/// or a tuple; converted by `numpy.asarray(obj, dtype=float64)`) as its
/// shape and its values in row-major order.
///
/// # Errors
/// `TypeError` naming `name` and `expected` when `obj` is not numeric.
pub fn f64_values(obj: &Bound<'_, PyAny>, name: &str, expected: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let py = obj.py();
    let type_error = || PyTypeError::new_err(format!("{name}: expected {expected}, got {}", describe(obj)));
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let kind = a.dtype().kind();
        if !matches!(kind, b'f' | b'i' | b'u') {
            return Err(type_error());
        }
    }
    let np = py.import("numpy")?;
    let arr = np
        .call_method1("require", (obj, "float64", "CA"))
        .map_err(|_| type_error())?;
    let arr = arr.cast::<PyArrayDyn<f64>>().map_err(|_| type_error())?;
    let ro = arr.readonly();
    let view = ro.as_array();
    let values = try_collect("array argument: a copy as float64", view.iter().copied()).py()?;
    Ok((view.shape().to_vec(), values))
}

/// A 2-D mask argument: a bool array read in place when C-contiguous,
/// otherwise copied once; uint8 input is read as `!= 0`.
pub struct MaskArg<'py> {
    array: Option<numpy::PyReadonlyArray2<'py, bool>>,
    owned: Option<Vec<bool>>,
    pub height: usize,
    pub width: usize,
}

impl MaskArg<'_> {
    /// The values, row-major.
    pub fn values(&self) -> &[bool] {
        match (&self.owned, &self.array) {
            (Some(v), _) => v,
            (None, Some(a)) => a.as_slice().expect("masks are C-contiguous (c_aligned)"),
            (None, None) => &[],
        }
    }
}

/// Reads a 2-D mask argument: a bool array, or a uint8 array read as `!= 0`.
///
/// # Errors
/// `TypeError` for anything else; `ValueError` for a wrong number of dimensions.
pub fn bool_mask<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<MaskArg<'py>> {
    let expected = "a 2-D bool (or uint8 0/1) array";
    let err = || PyTypeError::new_err(format!("{name}: expected {expected}, got {}", describe(obj)));
    let untyped = obj.cast::<PyUntypedArray>().map_err(|_| err())?;
    let shape = untyped.shape().to_vec();
    if shape.len() != 2 {
        return Err(PyValueError::new_err(format!("{name}: expected {expected}, got shape {shape:?}")));
    }
    let (height, width) = (shape[0], shape[1]);
    if untyped.cast::<numpy::PyArray2<bool>>().is_ok() {
        let ro = c_aligned(untyped)?.cast_into::<numpy::PyArray2<bool>>()?.readonly();
        Ok(MaskArg { array: Some(ro), owned: None, height, width })
    } else if let Ok(u) = untyped.cast::<numpy::PyArray2<u8>>() {
        let owned = try_collect("mask: a copy as bool", u.readonly().as_array().iter().map(|&v| v != 0)).py()?;
        Ok(MaskArg { array: None, owned: Some(owned), height, width })
    } else {
        Err(err())
    }
}

/// A borrowed (or, for another layout, copied) numeric array argument.
pub struct ArrayArg<'py, T: numpy::Element> {
    array: PyReadonlyArrayDyn<'py, T>,
    /// The array's shape.
    pub shape: Vec<usize>,
}

impl<T: numpy::Element + Copy> ArrayArg<'_, T> {
    /// The values in C order.
    pub fn slice(&self) -> &[T] {
        self.array.as_slice().expect("arrays are C-contiguous and aligned (c_aligned)")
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
    let untyped = obj.cast::<PyUntypedArray>().map_err(|_| err())?;
    untyped.cast::<PyArrayDyn<T>>().map_err(|_| err())?;
    let shape = untyped.shape().to_vec();
    if !ndims.contains(&shape.len()) {
        return Err(PyValueError::new_err(format!("{name}: expected {what}, got shape {shape:?}")));
    }
    let array = c_aligned(untyped)?.cast_into::<PyArrayDyn<T>>()?.readonly();
    Ok(ArrayArg { array, shape })
}
