//! Projecting a footprint into a camera: the supervision mask of TARTS
//! §3.5.1 ("the 3D footprint volume is projected onto the selected
//! historical image ... renders a dense, binary supervision mask").
//!
//! Each ground polygon goes through four steps:
//!
//! 1. **to the camera frame**: `p_cam = T_world_cameraᵀ·(p_world − t)`;
//! 2. **clip in 3-D** against the camera's frustum ([`Camera::frustum`]):
//!    the near plane, the box of the image's rays widened by a margin, and,
//!    when that box reaches past the lens's valid field of view, a polygon
//!    inside it. Clipping happens before the division by depth, so a path
//!    passing under or behind the camera keeps its visible part, and no
//!    point outside the valid field of view can fold back into the image;
//! 3. **densify and project**: each clipped edge is a straight segment in
//!    normalised coordinates; with distortion it is cut into pieces of at
//!    most [`DENSIFY_STEP_PX`] pixels before the lens map, so that its
//!    image bends as the lens bends it;
//! 4. **fill** by scanline at pixel centres, nonzero winding ([`raster`]).
//!
//! The mask is the union of the polygons' fills.

use nalgebra::Vector3;
use rayon::prelude::*;

use crate::error::Result;
use crate::fallible::{try_vec, try_zeroed};
use crate::footprint::camera::Camera;
use crate::footprint::clip::clip_polygon;
use crate::footprint::raster::{self, Span};
use crate::footprint::rigid::RigidTransform;
use crate::footprint::shape::GroundQuad;

/// Longest piece, in pixels, of a densified edge under distortion.
pub const DENSIFY_STEP_PX: f64 = 2.0;
/// Most pieces one edge is cut into.
pub const MAX_PIECES_PER_EDGE: usize = 4096;

/// The polygon `poly` (ground, world frame) as seen by the camera: clipped,
/// densified and projected to pixel coordinates. Empty when nothing of it
/// is in the frustum.
pub fn project_polygon(camera: &Camera, t_world_camera: &RigidTransform, poly: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let cam_pts: Vec<Vector3<f64>> = poly
        .iter()
        .map(|p| t_world_camera.apply_inverse(&Vector3::new(p[0], p[1], 0.0)))
        .collect();
    let clipped = clip_polygon(&cam_pts, camera.frustum());
    if clipped.is_empty() {
        return Vec::new();
    }
    let norm: Vec<[f64; 2]> = clipped.iter().map(|p| [p.x / p.z, p.y / p.z]).collect();
    let distorted = !camera.distortion().iter().all(|&c| c == 0.0);
    if !distorted {
        return norm.iter().map(|&[x, y]| camera.project_normalized(x, y)).collect();
    }
    let k = camera.k();
    let f = k[0][0].max(k[1][1]);
    let n = norm.len();
    let mut out = Vec::with_capacity(n * 4);
    for i in 0..n {
        let a = norm[i];
        let b = norm[(i + 1) % n];
        let pa = camera.project_normalized(a[0], a[1]);
        let pb = camera.project_normalized(b[0], b[1]);
        let chord = (pb[0] - pa[0]).hypot(pb[1] - pa[1]);
        let straight = f * (b[0] - a[0]).hypot(b[1] - a[1]);
        let pieces = ((chord.max(straight) / DENSIFY_STEP_PX).ceil() as usize).clamp(1, MAX_PIECES_PER_EDGE);
        out.push(pa);
        for s in 1..pieces {
            let t = s as f64 / pieces as f64;
            out.push(camera.project_normalized(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])));
        }
    }
    out
}

/// The H×W mask (row-major) of the footprint `polys` seen by `camera` at
/// `t_world_camera` (see the module docs). Polygons are processed in
/// parallel; the result does not depend on the number of threads.
///
/// # Errors
/// [`crate::TravError::OutOfMemory`] when the mask (one byte a pixel of the
/// camera's image) or the polygons' spans cannot be allocated.
pub fn footprint_mask(camera: &Camera, t_world_camera: &RigidTransform, polys: &[GroundQuad]) -> Result<Vec<bool>> {
    let (w, h) = (camera.width(), camera.height());
    let mut spans: Vec<Vec<Span>> = try_vec("footprint: the polygons' spans", polys.len(), Vec::new())?;
    spans.par_iter_mut().zip(polys.par_iter()).try_for_each(|(s, poly)| {
        let img = project_polygon(camera, t_world_camera, poly);
        raster::fill_polygon(&img, w, h, s)
    })?;
    let mut mask = try_zeroed("footprint: the mask", w * h)?;
    for s in &spans {
        raster::paint(&mut mask, w, s);
    }
    Ok(mask)
}

/// The share of `points` (ground, world frame) that the camera sees: in
/// front of it, inside the valid field of view and on the image
/// ([`Camera::sees`]). 0 for no points.
pub fn visible_fraction(camera: &Camera, t_world_camera: &RigidTransform, points: &[[f64; 2]]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let seen = points.iter().filter(|p| sees_ground_point(camera, t_world_camera, p)).count();
    seen as f64 / points.len() as f64
}

/// Whether the ground point `(x, y, 0)` projects onto the camera's image.
#[inline]
pub fn sees_ground_point(camera: &Camera, t_world_camera: &RigidTransform, p: &[f64; 2]) -> bool {
    let c = t_world_camera.apply_inverse(&Vector3::new(p[0], p[1], 0.0));
    camera.sees([c.x, c.y, c.z])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::footprint::camera::LensModel;
    use crate::footprint::shape::{footprint_polygons, inside};

    /// A camera `height` m above the origin looking along +x, pitched down by `pitch`.
    fn forward_camera(height: f64, pitch: f64) -> RigidTransform {
        // Base-frame columns of the optical axes for a level camera:
        // x_cam = −y_base, y_cam = −z_base, z_cam = +x_base; then pitch about y_base.
        let (s, c) = pitch.sin_cos();
        let z_cam = Vector3::new(c, 0.0, -s);
        let y_cam = Vector3::new(-s, 0.0, -c);
        let x_cam = Vector3::new(0.0, -1.0, 0.0);
        RigidTransform {
            rotation: nalgebra::Matrix3::from_columns(&[x_cam, y_cam, z_cam]),
            translation: Vector3::new(0.0, 0.0, height),
        }
    }

    fn pinhole(dist: &[f64]) -> Camera {
        Camera::new([[300.0, 0.0, 159.5], [0.0, 300.0, 119.5], [0.0, 0.0, 1.0]], 320, 240, dist, LensModel::Pinhole).unwrap()
    }

    /// Exact reference: cast each pixel's ray onto the ground.
    fn reference(camera: &Camera, t: &RigidTransform, polys: &[GroundQuad]) -> Vec<bool> {
        let (w, h) = (camera.width(), camera.height());
        let mut m = vec![false; w * h];
        for v in 0..h {
            for u in 0..w {
                if let Some([x, y]) = camera.unproject(u as f64, v as f64) {
                    let d = t.rotation * Vector3::new(x, y, 1.0);
                    let s = -t.translation.z / d.z;
                    if s > 0.0 {
                        let g = t.translation + d * s;
                        m[v * w + u] = polys.iter().any(|p| inside(p, g.x, g.y));
                    }
                }
            }
        }
        m
    }

    fn iou(a: &[bool], b: &[bool]) -> f64 {
        let i = a.iter().zip(b).filter(|(x, y)| **x && **y).count();
        let u = a.iter().zip(b).filter(|(x, y)| **x || **y).count();
        if u == 0 { 1.0 } else { i as f64 / u as f64 }
    }

    #[test]
    fn path_passing_under_and_behind_the_camera() {
        let t = forward_camera(0.8, 0.5);
        // From 3 m behind to 4 m ahead, wiggling.
        let path: Vec<[f64; 3]> = (0..15).map(|i| {
            let x = -3.0 + 0.5 * i as f64;
            [x, 0.3 * (x * 0.8).sin(), 0.24 * (x * 0.8).cos()]
        }).collect();
        let polys = footprint_polygons(&path, 0.6, 0.4).unwrap();
        for cam in [pinhole(&[]), pinhole(&[-0.3, 0.08, 0.001, 0.0005, 0.0])] {
            let m = footprint_mask(&cam, &t, &polys).unwrap();
            let r = reference(&cam, &t, &polys);
            let n = r.iter().filter(|&&b| b).count();
            assert!(n > 1000, "reference has {n} pixels");
            let q = iou(&m, &r);
            assert!(q > 0.98, "IoU {q}");
        }
    }

    #[test]
    fn looking_away_gives_nothing() {
        let t = forward_camera(0.8, -0.3); // looking up at the sky
        let polys = footprint_polygons(&[[0.5, 0.0, 0.0], [3.0, 0.0, 0.0]], 0.6, 0.0).unwrap();
        assert!(footprint_mask(&pinhole(&[]), &t, &polys).unwrap().iter().all(|&b| !b));
        let behind = footprint_polygons(&[[-0.5, 0.0, 0.0], [-3.0, 0.0, 0.0]], 0.6, 0.0).unwrap();
        assert!(footprint_mask(&pinhole(&[]), &forward_camera(0.8, 0.5), &behind).unwrap().iter().all(|&b| !b));
    }

    #[test]
    fn folded_region_is_not_painted() {
        // Strong barrel: the valid view ends at r = 0.913 (42°). A strip 60°
        // to the side would fold into the image centre under the raw polynomial.
        let cam = pinhole(&[-0.4, 0.0, 0.0, 0.0]);
        let t = forward_camera(0.5, 0.0);
        // Ground strip 1.5 m to the right at 1 m ahead... make it so its
        // normalised radius is ~1.7 (far outside the valid view).
        let path = [[1.0, -1.7, 0.0], [1.2, -1.7, 0.0]];
        let polys = footprint_polygons(&path, 0.2, 0.0).unwrap();
        let raw = cam.project_normalized(1.7, 0.5);
        assert!(cam.in_image(raw[0], raw[1]), "the raw polynomial folds it in: {raw:?}");
        assert!(footprint_mask(&cam, &t, &polys).unwrap().iter().all(|&b| !b));
    }

    #[test]
    fn same_mask_on_any_thread_count() {
        let t = forward_camera(0.8, 0.5);
        let path: Vec<[f64; 3]> = (0..40).map(|i| [-1.0 + 0.1 * i as f64, 0.0, 0.1]).collect();
        let polys = footprint_polygons(&path, 0.6, 0.5).unwrap();
        let cam = pinhole(&[-0.2, 0.03, 0.0, 0.0, 0.0]);
        let run = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap().install(|| footprint_mask(&cam, &t, &polys).unwrap());
        let one = run(1);
        assert_eq!(one, run(3));
        assert_eq!(one, run(8));
    }

    #[test]
    fn visible_fraction_counts_points_on_the_image() {
        let t = forward_camera(0.8, 0.5);
        let cam = pinhole(&[]);
        assert_eq!(visible_fraction(&cam, &t, &[]), 0.0);
        let pts = [[2.0, 0.0], [-2.0, 0.0], [2.0, 100.0], [1.5, 0.1]];
        assert_eq!(visible_fraction(&cam, &t, &pts), 0.5);
    }
}
