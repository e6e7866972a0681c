//! The footprint: the ground area the robot's body swept along a path.
//!
//! A path is a sequence of base poses `(x, y, yaw)` in the world frame
//! (z up, ground z = 0, yaw about +z, 0 = facing +x). The footprint is the
//! union of
//!
//! * for each pair of consecutive poses, the quadrilateral
//!   `[L_i, L_{i+1}, R_{i+1}, R_i]` joining their side points
//!   `L = p + (w/2)·n`, `R = p − (w/2)·n`, `n = (−sin yaw, cos yaw)`;
//! * when `length > 0`, the body rectangle at each pose: `length` along
//!   the heading × `width` across, centred on the base origin.
//!
//! A path of one pose has only its body rectangle (nothing when
//! `length = 0`). Polygons lie on the ground plane z = 0 (TARTS §3.5.1:
//! "the space swept by the robot's chassis"; placing it at base height
//! instead is a known pitfall). Points are inside by the nonzero winding
//! rule, so a quadrilateral that self-intersects in a sharp turn covers
//! both of its triangles.
//!
//! **Sample points** (for the visible fraction): the centres
//! `((i + ½)s, (j + ½)s)` of a square lattice of spacing `s` anchored at
//! the world origin that fall inside the footprint; each counts once,
//! however many polygons cover it. `s` defaults to `width / 8`. A footprint
//! with area that no lattice point falls in (narrower than `s`) is sampled
//! at the vertex mean of each of its polygons instead.

use crate::error::{require_non_negative, require_positive, Result, TravError};
use crate::fallible::{try_collect, try_push, try_with_capacity};

/// One ground polygon, four vertices `(x, y)` on z = 0.
pub type GroundQuad = [[f64; 2]; 4];

/// Default lattice spacing of the sample points, as a fraction of the width.
pub const DEFAULT_SAMPLES_ACROSS: f64 = 8.0;

/// Upper bound on the number of lattice points examined, to keep a very
/// long path or a tiny spacing from exhausting memory.
pub const MAX_LATTICE_POINTS: usize = 4_000_000;

/// Largest accepted |x|, |y| of a pose, metres: beyond it, f64 can no
/// longer resolve a robot's width.
pub const MAX_COORDINATE: f64 = 1e9;

/// Checks a path given as `n` rows of `(x, y, yaw)`.
///
/// # Errors
/// `InvalidShape` for an empty path; `InvalidData` naming the first pose
/// with a non-finite value or a coordinate beyond [`MAX_COORDINATE`].
pub fn check_path(path: &[[f64; 3]]) -> Result<()> {
    if path.is_empty() {
        return Err(TravError::shape("path", "at least one pose (an N×3 array of x, y, yaw)", "0 poses"));
    }
    if let Some(i) = path.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(TravError::data("path", format!("pose {i} is {:?}, expected finite x, y, yaw", path[i])));
    }
    if let Some(i) = path.iter().position(|p| p[0].abs() > MAX_COORDINATE || p[1].abs() > MAX_COORDINATE) {
        return Err(TravError::data(
            "path",
            format!("pose {i} is {:?}, expected |x|, |y| ≤ {MAX_COORDINATE:e} m (odometry in metres)", path[i]),
        ));
    }
    Ok(())
}

/// The footprint's polygons (see the module docs).
///
/// # Errors
/// As [`check_path`]; `width` not finite and > 0; `length` not finite and ≥ 0;
/// `OutOfMemory` when the polygons (128 bytes a pose) cannot be allocated.
pub fn footprint_polygons(path: &[[f64; 3]], width: f64, length: f64) -> Result<Vec<GroundQuad>> {
    check_path(path)?;
    require_positive("width", width)?;
    require_non_negative("length", length)?;
    let hw = 0.5 * width;
    let side = |p: &[f64; 3]| {
        let (s, c) = p[2].sin_cos();
        ([p[0] - hw * s, p[1] + hw * c], [p[0] + hw * s, p[1] - hw * c])
    };
    let mut polys = try_with_capacity("footprint: the polygons", path.len().saturating_mul(2))?;
    for pair in path.windows(2) {
        let (l0, r0) = side(&pair[0]);
        let (l1, r1) = side(&pair[1]);
        polys.push([l0, l1, r1, r0]);
    }
    if length > 0.0 {
        let hl = 0.5 * length;
        for p in path {
            let (s, c) = p[2].sin_cos();
            let (fx, fy) = (hl * c, hl * s); // half-length along the heading
            let (lx, ly) = (-hw * s, hw * c); // half-width to the left
            polys.push([
                [p[0] + fx + lx, p[1] + fy + ly],
                [p[0] - fx + lx, p[1] - fy + ly],
                [p[0] - fx - lx, p[1] - fy - ly],
                [p[0] + fx - lx, p[1] + fy - ly],
            ]);
        }
    }
    Ok(polys)
}

/// Nonzero winding number test of the point `(x, y)` against `poly`, with
/// the half-open rule (an edge counts for `y0 ≤ y < y1`), as the rasteriser.
pub fn inside(poly: &[[f64; 2]], x: f64, y: f64) -> bool {
    let n = poly.len();
    let mut winding = 0i32;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let up = a[1] <= y && y < b[1];
        let down = b[1] <= y && y < a[1];
        if up || down {
            let xc = a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if xc > x {
                winding += if up { 1 } else { -1 };
            }
        }
    }
    winding != 0
}

/// The sample points of the footprint (see the module docs), in lattice
/// order (by row j, then column i).
///
/// # Errors
/// `spacing` not finite and > 0; `InvalidParameter` naming `sample_spacing`
/// when the lattice over the footprint would exceed [`MAX_LATTICE_POINTS`];
/// `OutOfMemory` when the points cannot be allocated.
pub fn sample_points(polys: &[GroundQuad], spacing: f64) -> Result<Vec<[f64; 2]>> {
    require_positive("sample_spacing", spacing)?;
    const WHAT: &str = "footprint: the sample points";
    let mut cells: Vec<(i64, i64)> = Vec::new();
    let mut examined = 0usize;
    for poly in polys {
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for v in poly {
            x0 = x0.min(v[0]);
            x1 = x1.max(v[0]);
            y0 = y0.min(v[1]);
            y1 = y1.max(v[1]);
        }
        // Lattice points (i + ½)s in [x0, x1]: i from ceil(x0/s − ½) to floor(x1/s − ½).
        let (i0, i1) = ((x0 / spacing - 0.5).ceil(), (x1 / spacing - 0.5).floor());
        let (j0, j1) = ((y0 / spacing - 0.5).ceil(), (y1 / spacing - 0.5).floor());
        if i1 < i0 || j1 < j0 {
            continue;
        }
        let count = (i1 - i0 + 1.0) * (j1 - j0 + 1.0);
        if !(count.is_finite()) || examined as f64 + count > MAX_LATTICE_POINTS as f64 || i0.abs() > 1e15 || j0.abs() > 1e15 {
            return Err(TravError::param(
                "sample_spacing",
                format!("a spacing that puts at most {MAX_LATTICE_POINTS} lattice points over the footprint (default: width / {DEFAULT_SAMPLES_ACROSS})"),
                spacing,
            ));
        }
        examined += count as usize;
        let (i0, i1, j0, j1) = (i0 as i64, i1 as i64, j0 as i64, j1 as i64);
        for j in j0..=j1 {
            let y = (j as f64 + 0.5) * spacing;
            for i in i0..=i1 {
                let x = (i as f64 + 0.5) * spacing;
                if inside(poly, x, y) {
                    try_push(WHAT, &mut cells, (j, i))?;
                }
            }
        }
    }
    cells.sort_unstable();
    cells.dedup();
    if cells.is_empty() {
        // A footprint that has area but falls between the lattice points
        // (narrower than the spacing): one sample per polygon, its vertex
        // mean, so that its visible share is not 0/0.
        return Ok(polys.iter().filter(|p| area(p) != 0.0).map(vertex_mean).collect());
    }
    try_collect(WHAT, cells.into_iter().map(|(j, i)| [(i as f64 + 0.5) * spacing, (j as f64 + 0.5) * spacing]))
}

/// The shoelace (signed) area of a polygon.
fn area(poly: &GroundQuad) -> f64 {
    (0..4).map(|k| poly[k][0] * poly[(k + 1) % 4][1] - poly[(k + 1) % 4][0] * poly[k][1]).sum::<f64>() / 2.0
}

/// The mean of a polygon's vertices (inside a convex one).
fn vertex_mean(poly: &GroundQuad) -> [f64; 2] {
    let (x, y) = poly.iter().fold((0.0, 0.0), |(x, y), v| (x + v[0], y + v[1]));
    [x / 4.0, y / 4.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_footprint_between_the_lattice_points_is_sampled_at_its_centres() {
        // 3 cm of path, 0.5 m wide, spacing 6.25 cm: the strip x in [2.00,
        // 2.03] holds no lattice column ((i + ½)·0.0625 = 1.96875, 2.03125).
        let path = [[2.0, 0.0, 0.0], [2.03, 0.0, 0.0]];
        let polys = footprint_polygons(&path, 0.5, 0.0).unwrap();
        let pts = sample_points(&polys, 0.0625).unwrap();
        assert_eq!(pts.len(), 1);
        assert!((pts[0][0] - 2.015).abs() < 1e-12 && pts[0][1].abs() < 1e-12, "{pts:?}");
        // Shifted by 1 cm it holds one column, 8 lattice points.
        let path = [[2.01, 0.0, 0.0], [2.04, 0.0, 0.0]];
        assert_eq!(sample_points(&footprint_polygons(&path, 0.5, 0.0).unwrap(), 0.0625).unwrap().len(), 8);
        // No area, no samples.
        assert!(sample_points(&footprint_polygons(&[[2.0, 0.0, 0.0]], 0.5, 0.0).unwrap(), 0.0625).unwrap().is_empty());
    }

    #[test]
    fn straight_path_is_one_rectangle() {
        let path = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        let p = footprint_polygons(&path, 1.0, 0.0).unwrap();
        assert_eq!(p, vec![[[0.0, 0.5], [2.0, 0.5], [2.0, -0.5], [0.0, -0.5]]]);
        // Lattice of spacing 0.25: x centres 0.125..1.875 (8), y −0.375..0.375 (4).
        let s = sample_points(&p, 0.25).unwrap();
        assert_eq!(s.len(), 32);
        assert_eq!(s[0], [0.125, -0.375]);
    }

    #[test]
    fn body_rectangle_and_single_pose() {
        let one = [[1.0, 1.0, std::f64::consts::FRAC_PI_2]];
        assert!(footprint_polygons(&one, 0.6, 0.0).unwrap().is_empty());
        let body = footprint_polygons(&one, 0.6, 1.0).unwrap();
        assert_eq!(body.len(), 1);
        // Facing +y: 1 m along y, 0.6 m along x.
        let xs: Vec<f64> = body[0].iter().map(|v| v[0]).collect();
        let ys: Vec<f64> = body[0].iter().map(|v| v[1]).collect();
        let span = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min);
        assert!((span(&xs) - 0.6).abs() < 1e-12 && (span(&ys) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn overlapping_polygons_count_points_once() {
        let path = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let once = sample_points(&footprint_polygons(&path, 1.0, 0.0).unwrap(), 0.1).unwrap();
        let twice = footprint_polygons(&path, 1.0, 0.0).unwrap().repeat(2);
        assert_eq!(sample_points(&twice, 0.1).unwrap(), once);
        assert_eq!(once.len(), 100);
    }

    #[test]
    fn bad_input() {
        assert!(footprint_polygons(&[], 1.0, 0.0).is_err());
        assert!(footprint_polygons(&[[0.0, f64::NAN, 0.0]], 1.0, 0.0).unwrap_err().to_string().contains("pose 0"));
        assert!(footprint_polygons(&[[0.0; 3], [2e9, 0.0, 0.0]], 1.0, 0.0).unwrap_err().to_string().contains("pose 1"));
        assert!(footprint_polygons(&[[0.0; 3]], 0.0, 0.0).unwrap_err().to_string().starts_with("width"));
        assert!(footprint_polygons(&[[0.0; 3]], -1.0, 0.0).is_err());
        assert!(footprint_polygons(&[[0.0; 3]], 1.0, -0.1).unwrap_err().to_string().starts_with("length"));
        let p = footprint_polygons(&[[0.0; 3], [1e3, 0.0, 0.0]], 10.0, 0.0).unwrap();
        assert!(sample_points(&p, 1e-4).unwrap_err().to_string().starts_with("sample_spacing"));
    }

    #[test]
    fn turning_in_place_covers_both_triangles() {
        // Same position, heading turned by 90°: a bow-tie through the centre.
        let path = [[0.0, 0.0, 0.0], [0.0, 0.0, std::f64::consts::FRAC_PI_2]];
        let p = footprint_polygons(&path, 2.0, 0.0).unwrap();
        // L0 = (0,1), L1 = (−1,0), R1 = (1,0), R0 = (0,−1).
        assert!(inside(&p[0], -0.3, 0.2));
        assert!(inside(&p[0], 0.3, -0.2));
        assert!(!inside(&p[0], 0.3, 0.3));
    }
}
