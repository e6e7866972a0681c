//! Choosing the past view to project a footprint into (TARTS §3.5.1: "a
//! historical viewpoint is deemed acceptable if the ratio of footprint
//! points that successfully project into the image frame exceeds a
//! predefined threshold ρ_proj").
//!
//! Definitions used here:
//!
//! * **older than the footprint**: a node whose index is smaller than
//!   `older_than`, the index of the first node of the footprint's path (the
//!   robot had not yet driven over it when that image was taken);
//! * **distance**: between the node's camera centre and the footprint's
//!   centre (the mean of its sample points), on the ground plane (x, y);
//! * **nearest**: the smallest distance; ties go to the newer node (larger
//!   index), then to the earlier position in the list;
//! * **sees**: the share of sample points that project onto the node's
//!   image ([`crate::footprint::projection::visible_fraction`]) is ≥ ρ.
//!
//! The selected node is the nearest candidate that is older than the
//! footprint, at least `min_distance` from its centre, and sees it. The
//! default `min_distance = 0` takes the closest view (the largest, sharpest
//! image of the footprint); the authors' code uses `min_distance = 1 m`.

use crate::error::{require_non_negative, Result, TravError};
use crate::footprint::camera::Camera;
use crate::footprint::projection::sees_ground_point;
use crate::footprint::rigid::RigidTransform;

/// The paper's ρ_proj.
pub const DEFAULT_RHO: f64 = 0.95;
/// The authors' minimum distance between a candidate view and the footprint centre, metres.
pub const AUTHORS_MIN_DISTANCE: f64 = 1.0;

/// One node of the trajectory memory, as far as selection needs it.
#[derive(Debug, Clone, Copy)]
pub struct ViewCandidate<'a> {
    pub camera: &'a Camera,
    pub t_world_camera: RigidTransform,
    pub index: i64,
}

/// The chosen node: its position in the candidate list, the share of the
/// footprint's sample points it sees, and its distance to the footprint centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    pub position: usize,
    pub visible_fraction: f64,
    pub distance: f64,
}

/// Selects the view (see the module docs). `None` when no candidate
/// qualifies or the footprint has no sample points.
///
/// Candidates are tested nearest first and the search stops at the first
/// that sees the footprint; a candidate's test stops as soon as more than
/// `(1 − ρ)` of the points are out of its view.
///
/// # Errors
/// `rho` outside `[0, 1]`; `min_distance` not finite and ≥ 0.
pub fn select_viewpoint(
    candidates: &[ViewCandidate<'_>],
    points: &[[f64; 2]],
    older_than: i64,
    rho: f64,
    min_distance: f64,
) -> Result<Option<Selection>> {
    if !(0.0..=1.0).contains(&rho) {
        return Err(TravError::param("rho", "a number in [0, 1]", rho));
    }
    require_non_negative("min_distance", min_distance)?;
    if points.is_empty() {
        return Ok(None);
    }
    let m = points.len() as f64;
    let (sx, sy) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    let centre = (sx / m, sy / m);
    let mut order: Vec<(f64, i64, usize)> = candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| c.index < older_than)
        .map(|(i, c)| {
            let t = &c.t_world_camera.translation;
            ((t.x - centre.0).hypot(t.y - centre.1), c.index, i)
        })
        .filter(|(d, _, _)| *d >= min_distance)
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)).then(a.2.cmp(&b.2)));
    // A candidate fails once more than this many points are out of view.
    let allowed_misses = ((1.0 - rho) * m + 1e-9 * m).floor() as usize;
    for (distance, _, i) in order {
        let c = &candidates[i];
        let mut misses = 0usize;
        for p in points {
            if !sees_ground_point(c.camera, &c.t_world_camera, p) {
                misses += 1;
                if misses > allowed_misses {
                    break;
                }
            }
        }
        if misses <= allowed_misses {
            let frac = (points.len() - misses) as f64 / m;
            return Ok(Some(Selection { position: i, visible_fraction: frac, distance }));
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::footprint::camera::LensModel;
    use crate::footprint::projection::visible_fraction;
    use crate::footprint::shape::{footprint_polygons, sample_points};
    use nalgebra::{Matrix3, Vector3};

    fn camera() -> Camera {
        Camera::new([[300.0, 0.0, 159.5], [0.0, 300.0, 119.5], [0.0, 0.0, 1.0]], 320, 240, &[], LensModel::Pinhole).unwrap()
    }

    /// Forward camera 0.6 m up, pitched down 0.5 rad, on a robot at (x, 0) facing +x.
    fn view_at(x: f64) -> RigidTransform {
        let (s, c) = 0.5f64.sin_cos();
        RigidTransform {
            rotation: Matrix3::from_columns(&[Vector3::new(0.0, -1.0, 0.0), Vector3::new(-s, 0.0, -c), Vector3::new(c, 0.0, -s)]),
            translation: Vector3::new(x, 0.0, 0.6),
        }
    }

    #[test]
    fn picks_the_nearest_older_view_that_sees_the_footprint() {
        let cam = camera();
        // Nodes every 0.1 m from x = 0 to 3; the footprint is the path 2.5 → 3.0.
        let nodes: Vec<ViewCandidate> = (0..31).map(|i| ViewCandidate { camera: &cam, t_world_camera: view_at(0.1 * i as f64), index: i }).collect();
        let path: Vec<[f64; 3]> = (25..=30).map(|i| [0.1 * i as f64, 0.0, 0.0]).collect();
        let pts = sample_points(&footprint_polygons(&path, 0.5, 0.0).unwrap(), 0.05).unwrap();
        let sel = select_viewpoint(&nodes, &pts, 25, 0.95, 0.0).unwrap().unwrap();
        // Brute force: the largest index < 25 whose view sees ≥ 95 % (nearer means newer here).
        let best = (0..25).rev().find(|&i| visible_fraction(&cam, &nodes[i].t_world_camera, &pts) >= 0.95).unwrap();
        assert_eq!(sel.position, best);
        assert!(sel.visible_fraction >= 0.95);
        assert!(best < 24, "the nearest node must not see it all (blind spot), got {best}");
        // The authors' rule: at least 1 m from the centre (2.75): index ≤ 17.
        let a = select_viewpoint(&nodes, &pts, 25, 0.95, 1.0).unwrap().unwrap();
        assert!(a.distance >= 1.0 && a.position == best.min(17));
        // Nothing older than index 0.
        assert!(select_viewpoint(&nodes, &pts, 0, 0.95, 0.0).unwrap().is_none());
        assert!(select_viewpoint(&nodes, &[], 25, 0.95, 0.0).unwrap().is_none());
    }

    #[test]
    fn bad_parameters() {
        assert!(select_viewpoint(&[], &[[0.0, 0.0]], 0, 1.5, 0.0).unwrap_err().to_string().starts_with("rho"));
        assert!(select_viewpoint(&[], &[[0.0, 0.0]], 0, f64::NAN, 0.0).is_err());
        assert!(select_viewpoint(&[], &[[0.0, 0.0]], 0, 0.9, -1.0).unwrap_err().to_string().starts_with("min_distance"));
    }
}
