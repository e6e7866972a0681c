//! `travrs.Camera`: the lens models of `trav_core::footprint::camera`.
//!
//! The pyclass is subclassable: `python/travrs/camera.py` derives the
//! public `travrs.Camera` from it and adds the file and ROS constructors
//! (parsing belongs in Python).

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use crate::detach::DetachKernel;
use pyo3::types::PyTuple;
use rayon::prelude::*;
use trav_core::fallible::try_zeroed;
use trav_core::footprint::{Camera, LensModel};

use crate::arrays::f64_values;
use crate::errors::IntoPyResult;
use crate::pool;
use crate::args;

/// A calibrated camera: pinhole with OpenCV distortion, or the equidistant
/// fisheye of ``cv2.fisheye``.
///
/// ``Camera(K, width, height, distortion=None, model="pinhole")``
///
/// Frames and pixels follow OpenCV: optical frame x right, y down, z
/// forward; pixel ``(u, v)`` = (column, row), centres at integer
/// coordinates. ``u = fx·x_d + s·y_d + cx``, ``v = fy·y_d + cy`` with
/// ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` and ``(x_d, y_d)`` the
/// distorted normalised coordinates of ``(X/Z, Y/Z)``.
///
/// Args:
///     K: 3×3 intrinsic matrix; ``fx, fy > 0``, last row ``0 0 1``, ``K[1,0] = 0``.
///     width, height: image size in pixels (1 to 65536).
///     distortion: OpenCV order. ``"pinhole"``: 4, 5 or 8 coefficients
///         ``k1 k2 p1 p2 [k3 [k4 k5 k6]]`` (plumb bob, or rational with 8), as
///         ``cv2.projectPoints``; ``"fisheye"``: 4 coefficients ``k1 k2 k3 k4``
///         (``θ_d = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸)``), as
///         ``cv2.fisheye.projectPoints``. ``None`` or empty: no distortion.
///     model: ``"pinhole"`` or ``"fisheye"``.
///
/// Valid field of view: a distortion polynomial folds back beyond some
/// angle (points far outside the view would land in the image). The
/// camera finds the largest angle from the optical axis up to which its
/// lens map is one-to-one (``max_angle``, capped at 89°); ``project``
/// returns NaN outside it and ``unproject`` never returns a ray outside it.
///
/// Raises:
///     ValueError: naming the argument: non-positive focal length, K not
///         upper-triangular with ``K[2,2] = 1``, non-finite values, a
///         distortion length the model does not take, unknown model.
///     TypeError: K or distortion not numeric.
#[pyclass(module = "travrs._core", name = "Camera", subclass, frozen)]
pub struct PyCamera {
    pub inner: Camera,
}

fn read_k(k: &Bound<'_, PyAny>) -> PyResult<[[f64; 3]; 3]> {
    let expected = "a 3×3 intrinsic matrix";
    let (shape, v) = f64_values(k, "K", expected)?;
    if shape != [3, 3] {
        return Err(PyValueError::new_err(format!("K: expected {expected}, got shape {shape:?}")));
    }
    Ok([[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]])
}

fn read_distortion(d: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<f64>> {
    match d {
        None => Ok(Vec::new()),
        Some(d) if d.is_none() => Ok(Vec::new()),
        Some(d) => {
            let expected = "a 1-D sequence of distortion coefficients";
            let (shape, v) = f64_values(d, "distortion", expected)?;
            // Accept (n,), (1, n) and (n, 1), as OpenCV returns them.
            let ok = matches!(shape.as_slice(), [_] | [1, _] | [_, 1]);
            if !ok {
                return Err(PyValueError::new_err(format!("distortion: expected {expected}, got shape {shape:?}")));
            }
            Ok(v)
        }
    }
}

fn side(name: &str, v: i64) -> PyResult<usize> {
    if v < 1 {
        return Err(PyValueError::new_err(format!("{name}: expected an integer in [1, 65536], got {v}")));
    }
    Ok(v as usize)
}

/// Reads `(N, k)` or `(k,)` points; returns the rows and whether the input was 1-D.
fn read_points(obj: &Bound<'_, PyAny>, name: &str, k: usize) -> PyResult<(Vec<f64>, usize, bool)> {
    let expected = format!("an N×{k} array (or a single point of shape ({k},))");
    let (shape, v) = f64_values(obj, name, &expected)?;
    match shape.as_slice() {
        [n] if *n == k => Ok((v, 1, true)),
        [n, c] if *c == k => Ok((v, *n, false)),
        _ => Err(PyValueError::new_err(format!("{name}: expected {expected}, got shape {shape:?}"))),
    }
}

fn points_out<'py>(py: Python<'py>, v: Vec<f64>, n: usize, k: usize, single: bool) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let shape: Vec<usize> = if single { vec![k] } else { vec![n, k] };
    let a = numpy::ndarray::ArrayD::from_shape_vec(shape, v).map_err(|e| PyValueError::new_err(format!("internal error: {e}")))?;
    Ok(a.into_pyarray(py))
}

impl PyCamera {
    pub fn from_inner(inner: Camera) -> Self {
        PyCamera { inner }
    }

    fn k_array<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let k = self.inner.k();
        Array2::from_shape_fn((3, 3), |(i, j)| k[i][j]).into_pyarray(py)
    }

    fn ctor_args<'py>(&self, py: Python<'py>, width: usize, height: usize, k: Bound<'py, PyArray2<f64>>) -> PyResult<Bound<'py, PyTuple>> {
        let d = self.inner.distortion();
        let dist: Bound<'py, PyAny> = if d.is_empty() {
            py.None().into_bound(py)
        } else {
            Array1::from_vec(d.to_vec()).into_pyarray(py).into_any()
        };
        PyTuple::new(py, [k.into_any(), width.into_pyobject(py)?.into_any(), height.into_pyobject(py)?.into_any(), dist, self.inner.model().name().into_pyobject(py)?.into_any()])
    }
}

#[pymethods]
impl PyCamera {
    #[new]
    #[pyo3(
        signature = (K, width, height, distortion=None, model="pinhole".to_owned()),
        text_signature = "(K, width, height, distortion=None, model='pinhole')"
    )]
    #[allow(non_snake_case)]
    fn new(K: &Bound<'_, PyAny>, #[pyo3(from_py_with = args::image_width)] width: i64, #[pyo3(from_py_with = args::image_height)] height: i64, distortion: Option<&Bound<'_, PyAny>>, #[pyo3(from_py_with = args::model)] model: String) -> PyResult<Self> {
        let k = read_k(K)?;
        let d = read_distortion(distortion)?;
        let model = LensModel::parse(&model).py()?;
        let cam = Camera::new(k, side("width", width)?, side("height", height)?, &d, model).py()?;
        Ok(PyCamera { inner: cam })
    }

    /// The 3×3 intrinsic matrix (a copy).
    #[getter(K)]
    fn get_k<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.k_array(py)
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self) -> usize {
        self.inner.width()
    }

    /// Image height in pixels.
    #[getter]
    fn height(&self) -> usize {
        self.inner.height()
    }

    /// The distortion coefficients as given (a copy; empty without distortion).
    #[getter]
    fn distortion<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        Array1::from_vec(self.inner.distortion().to_vec()).into_pyarray(py)
    }

    /// ``"pinhole"`` or ``"fisheye"``.
    #[getter]
    fn model(&self) -> &'static str {
        self.inner.model().name()
    }

    /// Half-angle of the valid field of view, radians from the optical axis
    /// (where the lens map stops being one-to-one; at most 89°).
    #[getter]
    fn max_angle(&self) -> f64 {
        self.inner.max_angle()
    }

    /// Projects camera-frame points to pixels.
    ///
    /// Args:
    ///     points_camera: N×3 (or a single 3-vector) in the optical frame.
    ///
    /// Returns:
    ///     N×2 float64 pixel coordinates ``(u, v)`` (shape (2,) for one point).
    ///     Rows are NaN for points not in front of the camera (``z ≤ 0``),
    ///     not finite, or outside the valid field of view.
    fn project<'py>(&self, py: Python<'py>, points_camera: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (v, n, single) = read_points(points_camera, "points_camera", 3)?;
        let cam = &self.inner;
        let mut out = try_zeroed::<f64>("project: the pixels", v.len() / 3 * 2).py()?;
        py.run_detached(|| {
            pool::install(|| {
                out.par_chunks_mut(2).zip(v.par_chunks(3)).for_each(|(o, p)| {
                    o.copy_from_slice(&cam.project([p[0], p[1], p[2]]).unwrap_or([f64::NAN; 2]));
                })
            })
        });
        points_out(py, out, n, 2, single)
    }

    /// The rays of pixels: the points ``(x, y, 1)`` in the optical frame
    /// whose projection is each pixel (iterative undistortion, converged
    /// to ~1e-10 px inside the valid field of view).
    ///
    /// Args:
    ///     pixels: N×2 ``(u, v)`` (or a single 2-vector).
    ///
    /// Returns:
    ///     N×3 float64 (shape (3,) for one pixel). Rows are NaN for pixels
    ///     with no preimage inside the valid field of view (e.g. the black
    ///     corners of a strongly distorted image) or non-finite input.
    fn unproject<'py>(&self, py: Python<'py>, pixels: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (v, n, single) = read_points(pixels, "pixels", 2)?;
        let cam = &self.inner;
        let mut out = try_zeroed::<f64>("unproject: the rays", v.len() / 2 * 3).py()?;
        py.run_detached(|| {
            pool::install(|| {
                out.par_chunks_mut(3).zip(v.par_chunks(2)).for_each(|(o, p)| {
                    o.copy_from_slice(&match cam.unproject(p[0], p[1]) {
                        Some([x, y]) => [x, y, 1.0],
                        None => [f64::NAN; 3],
                    });
                })
            })
        });
        points_out(py, out, n, 3, single)
    }

    /// The same camera for the image resized to ``width × height``.
    ///
    /// Focal lengths and skew scale with the side; the principal point maps
    /// pixel centres, ``c' = (c + 0.5)·s − 0.5``; distortion is unchanged.
    /// Returns an instance of the same class.
    fn rescaled<'py>(slf: &Bound<'py, Self>, #[pyo3(from_py_with = args::image_width)] width: i64, #[pyo3(from_py_with = args::image_height)] height: i64) -> PyResult<Bound<'py, PyAny>> {
        let py = slf.py();
        let me = slf.get();
        let cam = me.inner.rescaled(side("width", width)?, side("height", height)?).py()?;
        let new = PyCamera { inner: cam };
        let args = new.ctor_args(py, new.inner.width(), new.inner.height(), new.k_array(py))?;
        slf.get_type().call1(args)
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let me = slf.get();
        let args = me.ctor_args(py, me.inner.width(), me.inner.height(), me.k_array(py))?;
        Ok((slf.get_type().into_any(), args))
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        match other.cast::<PyCamera>() {
            Ok(o) => o.get().inner == self.inner,
            Err(_) => false,
        }
    }

    fn __repr__(slf: &Bound<'_, Self>) -> PyResult<String> {
        let c = &slf.get().inner;
        let k = c.k();
        let cls = slf.get_type().name()?;
        Ok(format!(
            "{cls}(model={:?}, width={}, height={}, fx={}, fy={}, cx={}, cy={}, skew={}, distortion={:?})",
            c.model().name(),
            c.width(),
            c.height(),
            k[0][0],
            k[1][1],
            k[0][2],
            k[1][2],
            k[0][1],
            c.distortion()
        ))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCamera>()?;
    Ok(())
}
