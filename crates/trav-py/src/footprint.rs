//! Footprint kernels (TARTS §3.5): projection into a view, visible
//! fraction, viewpoint selection, mask → patch grid, masked mean.

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray3, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use crate::detach::DetachKernel;
use trav_core::fallible::{try_collect, try_with_capacity};
use trav_core::footprint::{patch_grid, projection, shape, viewpoint, Camera, RigidTransform};

use crate::arrays::{self, bool_mask, describe, f64_values, MaskArg};
use crate::camera::PyCamera;
use crate::errors::{renamed_message, IntoPyResult};
use crate::pool;
use crate::args;

/// Reads a 4×4 rigid transform; errors are prefixed with `name`.
fn rigid(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<RigidTransform> {
    let expected = "a 4×4 rigid transform";
    let (shape, v) = f64_values(obj, name, expected)?;
    if shape != [4, 4] {
        return Err(PyValueError::new_err(format!("{name}: expected {expected}, got shape {shape:?}")));
    }
    rigid_values(&v, name)
}

fn rigid_values(v: &[f64], name: &str) -> PyResult<RigidTransform> {
    RigidTransform::from_row_major("T", v).map_err(|e| PyValueError::new_err(renamed_message(&e.to_string(), "T", name)))
}

/// Reads a path: N×3 rows of (x, y, yaw).
fn read_path(obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 3]>> {
    let expected = "an N×3 array of poses (x, y, yaw)";
    let (shape, v) = f64_values(obj, "path", expected)?;
    match shape.as_slice() {
        [_, 3] => {}
        [3] => {}
        _ => return Err(PyValueError::new_err(format!("path: expected {expected}, got shape {shape:?}"))),
    }
    let path: Vec<[f64; 3]> = try_collect("path: the poses", v.chunks_exact(3).map(|c| [c[0], c[1], c[2]])).py()?;
    shape::check_path(&path).py()?;
    Ok(path)
}

fn spacing(width: f64, sample_spacing: Option<f64>) -> f64 {
    sample_spacing.unwrap_or(width / shape::DEFAULT_SAMPLES_ACROSS)
}

/// The footprint's polygons and sample points, checked.
fn footprint(path: &Bound<'_, PyAny>, width: f64, length: f64, sample_spacing: Option<f64>) -> PyResult<(Vec<shape::GroundQuad>, Vec<[f64; 2]>)> {
    let path = read_path(path)?;
    let polys = shape::footprint_polygons(&path, width, length).py()?;
    let pts = shape::sample_points(&polys, spacing(width, sample_spacing)).py()?;
    Ok((polys, pts))
}

/// Projects the robot's footprint along ``path`` into a camera view: the
/// supervision mask of TARTS §3.5.1 ("the 3D footprint volume is projected
/// onto the selected historical image ... a dense, binary supervision mask").
///
/// The footprint is the ground area (z = 0) swept by the body: for each
/// pair of consecutive poses the quadrilateral joining their side points
/// (± width/2 across the heading), and, when ``length > 0``, the
/// ``length × width`` body rectangle at each pose. Each polygon is clipped
/// in 3-D against the camera's frustum (near plane, the image's rays plus
/// a margin, the lens's valid field of view), so paths passing under or
/// behind the camera keep their visible part; edges are densified (≤ 2 px
/// pieces) under distortion, then filled at pixel centres (nonzero winding).
///
/// Args:
///     camera: the view's ``Camera``.
///     T_world_camera: 4×4 rigid transform, camera (optical frame) → world.
///     path: N×3 base poses ``(x, y, yaw)`` in the world frame.
///     width: body width, metres (> 0).
///     length: body length, metres (≥ 0).
///     sample_spacing: lattice spacing of the sample points, metres
///         (default ``width / 8``).
///
/// Returns:
///     ``(mask, visible_fraction)``: H×W bool mask, and the share of the
///     footprint's sample points — the centres ``((i+½)s, (j+½)s)`` of a
///     world-anchored square lattice inside the footprint (or, for a
///     footprint narrower than the spacing that holds none, each polygon's
///     vertex mean) — that project onto the image in front of the camera. A
///     footprint out of view gives an empty mask and 0; so does a footprint
///     without area (one pose and ``length = 0``).
///
/// Raises:
///     ValueError: T not rigid (tolerance 1e-6: orthonormal, det +1, last
///         row 0 0 0 1), a non-finite pose, an empty path, width ≤ 0,
///         length < 0, sample_spacing ≤ 0.
///     MemoryError: a camera image (one byte a pixel) or a path too large
///         for the memory available, naming the buffer and its size.
#[pyfunction]
#[pyo3(signature = (camera, T_world_camera, path, width, length=0.0, *, sample_spacing=None))]
#[allow(non_snake_case)]
fn project_footprint<'py>(
    py: Python<'py>,
    camera: &Bound<'py, PyCamera>,
    T_world_camera: &Bound<'py, PyAny>,
    path: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::width)] width: f64,
    #[pyo3(from_py_with = args::length)] length: f64,
    #[pyo3(from_py_with = args::sample_spacing)] sample_spacing: Option<f64>,
) -> PyResult<(Bound<'py, PyArray2<bool>>, f64)> {
    let t = rigid(T_world_camera, "T_world_camera")?;
    let (polys, pts) = footprint(path, width, length, sample_spacing)?;
    let cam: &Camera = &camera.get().inner;
    let (mask, frac) = py.run_detached(|| {
        pool::install(|| (projection::footprint_mask(cam, &t, &polys), projection::visible_fraction(cam, &t, &pts)))
    });
    Ok((arrays::array2_from_vec(py, (cam.height(), cam.width()), mask.py()?)?, frac))
}

/// The share of the footprint's sample points that ``camera`` at
/// ``T_world_camera`` sees (TARTS §3.5.1, the ρ_proj test): in front of the
/// camera, inside its valid field of view, on the image. Same arguments and
/// definitions as ``project_footprint``, without drawing the mask.
#[pyfunction]
#[pyo3(signature = (camera, T_world_camera, path, width, length=0.0, *, sample_spacing=None))]
#[allow(non_snake_case)]
fn visible_fraction(
    py: Python<'_>,
    camera: &Bound<'_, PyCamera>,
    T_world_camera: &Bound<'_, PyAny>,
    path: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = args::width)] width: f64,
    #[pyo3(from_py_with = args::length)] length: f64,
    #[pyo3(from_py_with = args::sample_spacing)] sample_spacing: Option<f64>,
) -> PyResult<f64> {
    let t = rigid(T_world_camera, "T_world_camera")?;
    let (_, pts) = footprint(path, width, length, sample_spacing)?;
    let cam: &Camera = &camera.get().inner;
    Ok(py.run_detached(|| projection::visible_fraction(cam, &t, &pts)))
}

/// The footprint's ground polygons (see ``project_footprint``).
///
/// Returns:
///     P×4×2 float64: P quadrilaterals of ``(x, y)`` vertices on z = 0,
///     first the N−1 swept quads ``[L_i, L_{i+1}, R_{i+1}, R_i]`` (L, R the
///     left and right side points), then, when ``length > 0``, the N body
///     rectangles. Inside is by the nonzero winding rule.
#[pyfunction]
#[pyo3(signature = (path, width, length=0.0))]
fn footprint_polygons<'py>(py: Python<'py>, path: &Bound<'py, PyAny>, #[pyo3(from_py_with = args::width)] width: f64, #[pyo3(from_py_with = args::length)] length: f64) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let path = read_path(path)?;
    let polys = shape::footprint_polygons(&path, width, length).py()?;
    let mut flat = try_with_capacity("footprint_polygons: the vertices", polys.len() * 8).py()?;
    flat.extend(polys.iter().flatten().flatten());
    Array3::from_shape_vec((polys.len(), 4, 2), flat)
        .map(|a| a.into_pyarray(py))
        .map_err(|_| PyValueError::new_err("internal error: polygon shape"))
}

/// The footprint's sample points: the centres ``((i+½)s, (j+½)s)`` of the
/// square lattice of spacing ``s`` anchored at the world origin that lie
/// inside the footprint, each once, ordered by row then column.
///
/// Returns:
///     M×2 float64 ``(x, y)`` on the ground (possibly 0×2).
#[pyfunction]
#[pyo3(signature = (path, width, length=0.0, *, sample_spacing=None))]
fn footprint_sample_points<'py>(
    py: Python<'py>,
    path: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::width)] width: f64,
    #[pyo3(from_py_with = args::length)] length: f64,
    #[pyo3(from_py_with = args::sample_spacing)] sample_spacing: Option<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (_, pts) = footprint(path, width, length, sample_spacing)?;
    let n = pts.len();
    let mut flat = try_with_capacity("footprint_sample_points: the points", n * 2).py()?;
    flat.extend(pts.into_iter().flatten());
    arrays::array2_from_vec(py, (n, 2), flat)
}

/// Chooses the past view to project a footprint into (TARTS §3.5.1: the
/// view is acceptable when the share of the footprint's points projecting
/// into its image exceeds ρ_proj; a share equal to it is accepted too).
///
/// Candidates are the nodes whose index is smaller than ``older_than`` (the
/// index of the node where the footprint's path begins) and whose camera
/// centre is at least ``min_distance`` from the footprint's centre (the mean
/// of its sample points), on the ground plane. They are tried nearest first
/// (ties: newer first); the first whose view sees at least ``rho`` of the
/// sample points is returned. The authors' code uses ``min_distance=1.0``.
///
/// Args:
///     cameras: L cameras, one per node.
///     T_world_cameras: L×4×4 rigid transforms, camera → world.
///     indices: L node indices (int).
///     path, width, length, sample_spacing: the footprint, as in ``project_footprint``.
///     older_than: see above.
///     rho: visibility threshold in [0, 1] (paper: 0.95).
///     min_distance: metres, ≥ 0.
///
/// Returns:
///     ``(position, visible_fraction, distance)``: the chosen node's position
///     in the lists, the share of points it sees, its distance to the
///     footprint's centre; or ``None`` when no node qualifies (or the
///     footprint has no sample points).
#[pyfunction]
#[pyo3(signature = (cameras, T_world_cameras, indices, path, width, length=0.0, *, older_than, rho=0.95, min_distance=0.0, sample_spacing=None))]
#[allow(non_snake_case, clippy::too_many_arguments)]
fn select_viewpoint<'py>(
    py: Python<'py>,
    cameras: Vec<Bound<'py, PyCamera>>,
    T_world_cameras: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::indices)] indices: Vec<i64>,
    path: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = args::width)] width: f64,
    #[pyo3(from_py_with = args::length)] length: f64,
    #[pyo3(from_py_with = args::older_than)] older_than: i64,
    #[pyo3(from_py_with = args::rho)] rho: f64,
    #[pyo3(from_py_with = args::min_distance)] min_distance: f64,
    #[pyo3(from_py_with = args::sample_spacing)] sample_spacing: Option<f64>,
) -> PyResult<Option<(usize, f64, f64)>> {
    let l = cameras.len();
    let expected = "an L×4×4 array of rigid transforms, one per camera";
    let (shape, v) = f64_values(T_world_cameras, "T_world_cameras", expected)?;
    if shape != [l, 4, 4] {
        return Err(PyValueError::new_err(format!(
            "T_world_cameras: expected {expected} (L = {l}), got shape {shape:?}"
        )));
    }
    if indices.len() != l {
        return Err(PyValueError::new_err(format!("indices: expected {l} node indices, one per camera, got {}", indices.len())));
    }
    let mut transforms = Vec::with_capacity(l);
    for (i, m) in v.chunks(16).enumerate() {
        transforms.push(rigid_values(m, &format!("T_world_cameras[{i}]"))?);
    }
    let (_, pts) = footprint(path, width, length, sample_spacing)?;
    let cands: Vec<viewpoint::ViewCandidate> = cameras
        .iter()
        .zip(&transforms)
        .zip(&indices)
        .map(|((c, t), &index)| viewpoint::ViewCandidate { camera: &c.get().inner, t_world_camera: *t, index })
        .collect();
    debug_assert_eq!(viewpoint::DEFAULT_RHO, 0.95); // the signature's default
    let sel = py.run_detached(|| viewpoint::select_viewpoint(&cands, &pts, older_than, rho, min_distance)).py()?;
    Ok(sel.map(|s| (s.position, s.visible_fraction, s.distance)))
}

/// Cells a patch grid may have per mask pixel along each axis: the grid is
/// a downsampling (TARTS §3.5.2), and a much finer one would only allocate
/// (an unchecked `grid_shape` could ask for terabytes).
const MAX_CELLS_PER_PIXEL: i64 = 16;

fn read_grid(grid_shape: (i64, i64), mask: &MaskArg<'_>) -> PyResult<(usize, usize)> {
    if grid_shape.0 < 1 || grid_shape.1 < 1 {
        return Err(PyValueError::new_err(format!("grid_shape: expected two positive sizes (h, w), got {grid_shape:?}")));
    }
    let (mh, mw) = (mask.height as i64, mask.width as i64);
    let (max_h, max_w) = (mh.saturating_mul(MAX_CELLS_PER_PIXEL), mw.saturating_mul(MAX_CELLS_PER_PIXEL));
    // (An empty mask is left for the kernel to report.)
    if mh > 0 && mw > 0 && (grid_shape.0 > max_h || grid_shape.1 > max_w) {
        return Err(PyValueError::new_err(format!(
            "grid_shape: expected at most {MAX_CELLS_PER_PIXEL} cells per mask pixel along each axis \
             (h <= {max_h}, w <= {max_w} for a {mh}x{mw} mask), got {grid_shape:?}"
        )));
    }
    Ok((grid_shape.0 as usize, grid_shape.1 as usize))
}

/// Coverage of each cell of a patch grid by a pixel mask: the area of the
/// masked pixels inside the cell over the cell's area (TARTS §3.5.2, the
/// downsampling of M_footprint to M_patch).
///
/// Cell ``(i, j)`` of an ``h × w`` grid over an ``H × W`` mask covers rows
/// ``[i·H/h, (i+1)·H/h)`` and columns ``[j·W/w, (j+1)·W/w)``, real-valued
/// (the patch-grid geometry of the TARTS segmenter); pixel ``(r, c)`` is the
/// unit square ``[r, r+1) × [c, c+1)``.
///
/// Args:
///     mask: H×W bool (or uint8, nonzero = True).
///     grid_shape: ``(h, w)``.
///
/// Returns:
///     h×w float64 in [0, 1].
#[pyfunction]
fn patch_coverage<'py>(py: Python<'py>, mask: &Bound<'py, PyAny>, #[pyo3(from_py_with = args::grid_shape)] grid_shape: (i64, i64)) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let m = bool_mask(mask, "mask")?;
    let grid = read_grid(grid_shape, &m)?;
    let (h, w, v) = (m.height, m.width, m.values());
    let cov = py.run_detached(|| pool::install(|| patch_grid::patch_coverage(v, h, w, grid))).py()?;
    arrays::array2_from_vec(py, grid, cov)
}

/// The patch-level mask M_patch of TARTS §3.5.2: a cell is positive when the
/// majority of its area is masked, i.e. ``patch_coverage > threshold``
/// (strictly; threshold 0.5 = strict majority).
///
/// Returns:
///     h×w bool.
#[pyfunction]
#[pyo3(signature = (mask, grid_shape, threshold=0.5))]
fn patch_mask<'py>(py: Python<'py>, mask: &Bound<'py, PyAny>, #[pyo3(from_py_with = args::grid_shape)] grid_shape: (i64, i64), #[pyo3(from_py_with = args::threshold)] threshold: f64) -> PyResult<Bound<'py, PyArray2<bool>>> {
    let m = bool_mask(mask, "mask")?;
    let grid = read_grid(grid_shape, &m)?;
    let (h, w, v) = (m.height, m.width, m.values());
    let out = py.run_detached(|| pool::install(|| patch_grid::patch_mask(v, h, w, grid, threshold))).py()?;
    arrays::array2_from_vec(py, grid, out)
}

fn mean_of<T: Copy + Into<f64> + numpy::Element + Sync>(
    py: Python<'_>,
    a: PyReadonlyArray3<'_, T>,
    mask: &[bool],
) -> PyResult<Option<Vec<f64>>> {
    let (h, w, d) = a.as_array().dim();
    let data = a.as_slice().map_err(|_| PyValueError::new_err("features: internal error, lost contiguity"))?;
    py.run_detached(|| patch_grid::masked_mean(data, h, w, d, mask)).py()
}

/// Mean feature over the positive cells of a patch mask: f_new of TARTS
/// §3.5.2, ``f_new = (1/|M⁺|) Σ_{(i,j) ∈ M⁺} F(i, j)`` (accumulated in float64).
///
/// Args:
///     features: h×w×D float16, float32 or float64 feature grid.
///     mask: h×w bool (or uint8) patch mask, e.g. from ``patch_mask``.
///
/// Returns:
///     (D,) float32, or ``None`` when the mask has no positive cell.
///
/// Raises:
///     ValueError: mask shape not h×w; a non-finite feature under the mask,
///         or a mean beyond float32's range.
///     TypeError: features not a 3-D float array.
#[pyfunction]
fn masked_mean<'py>(py: Python<'py>, features: &Bound<'py, PyAny>, mask: &Bound<'py, PyAny>) -> PyResult<Option<Bound<'py, PyArray1<f32>>>> {
    let expected = "an h×w×D float16, float32 or float64 feature grid";
    let arr = features
        .cast::<PyUntypedArray>()
        .map_err(|_| PyTypeError::new_err(format!("features: expected {expected}, got {}", describe(features))))?;
    if arr.ndim() != 3 {
        return Err(PyValueError::new_err(format!("features: expected {expected}, got shape {:?}", arr.shape())));
    }
    let (h, w) = (arr.shape()[0], arr.shape()[1]);
    let mask = bool_mask(mask, "mask")?;
    let (mh, mw) = (mask.height, mask.width);
    let m = mask.values();
    if (mh, mw) != (h, w) {
        return Err(PyValueError::new_err(format!(
            "mask: expected the feature grid's shape ({h}, {w}), got ({mh}, {mw}); downsample a pixel mask with patch_mask first"
        )));
    }
    let aligned = arrays::c_aligned(arr)?;
    let out = if let Ok(a) = aligned.extract::<PyReadonlyArray3<f32>>() {
        mean_of(py, a, m)?
    } else if let Ok(a) = aligned.extract::<PyReadonlyArray3<half::f16>>() {
        mean_of(py, a, m)?
    } else if let Ok(a) = aligned.extract::<PyReadonlyArray3<f64>>() {
        mean_of(py, a, m)?
    } else {
        return Err(PyTypeError::new_err(format!("features: expected {expected}, got {}", describe(features))));
    };
    let Some(mean) = out else { return Ok(None) };
    if mean.iter().any(|&x| !(x as f32).is_finite()) {
        return Err(PyValueError::new_err("features: the mean under the mask exceeds float32's range"));
    }
    Ok(Some(Array1::from_iter(mean.into_iter().map(|x| x as f32)).into_pyarray(py)))
}

/// Checks that ``T`` is a 4×4 rigid transform and returns it as a float64
/// array (a copy): finite, last row ``0 0 0 1``, rotation block orthonormal
/// with determinant +1, all within 1e-6.
///
/// Raises:
///     ValueError: naming ``name`` and what is wrong.
#[pyfunction]
#[pyo3(signature = (T, name="T".to_owned()), text_signature = "(T, name='T')")]
#[allow(non_snake_case)]
fn check_rigid_transform<'py>(py: Python<'py>, T: &Bound<'py, PyAny>, #[pyo3(from_py_with = args::name)] name: String) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let t = rigid(T, &name)?;
    let m = t.to_row_major();
    Ok(Array2::from_shape_fn((4, 4), |(i, j)| m[i * 4 + j]).into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(project_footprint, m)?)?;
    m.add_function(wrap_pyfunction!(visible_fraction, m)?)?;
    m.add_function(wrap_pyfunction!(footprint_polygons, m)?)?;
    m.add_function(wrap_pyfunction!(footprint_sample_points, m)?)?;
    m.add_function(wrap_pyfunction!(select_viewpoint, m)?)?;
    m.add_function(wrap_pyfunction!(patch_coverage, m)?)?;
    m.add_function(wrap_pyfunction!(patch_mask, m)?)?;
    m.add_function(wrap_pyfunction!(masked_mean, m)?)?;
    m.add_function(wrap_pyfunction!(check_rigid_transform, m)?)?;
    // The largest |x|, |y| of a pose the footprint accepts, metres.
    m.add("MAX_POSE_COORDINATE", shape::MAX_COORDINATE)?;
    Ok(())
}
