//! Clipping polygons in 3-D against half-spaces (Sutherland–Hodgman).
//!
//! Footprint polygons are clipped in the camera frame, before any division
//! by depth, so that a polygon passing under or behind the camera keeps
//! exactly its part in front of it: the cut edges are new vertices on the
//! clipping planes, not dropped vertices.

use nalgebra::Vector3;

/// The half-space `n·p ≤ d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfSpace {
    pub normal: Vector3<f64>,
    pub offset: f64,
}

impl HalfSpace {
    /// `n·p ≤ d`.
    pub fn new(normal: [f64; 3], offset: f64) -> Self {
        HalfSpace { normal: Vector3::from(normal), offset }
    }

    /// `n·p ≤ 0`: a half-space bounded by a plane through the origin.
    pub fn through_origin(normal: [f64; 3]) -> Self {
        HalfSpace::new(normal, 0.0)
    }

    /// `d − n·p`: positive inside, zero on the plane.
    #[inline]
    pub fn margin(&self, p: &Vector3<f64>) -> f64 {
        self.offset - self.normal.dot(p)
    }

    /// Whether `p` is inside or on the boundary.
    #[inline]
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        self.margin(p) >= 0.0
    }
}

/// Clips the closed polygon `poly` (vertices in order) against every
/// half-space in turn; returns the part inside all of them (possibly
/// empty). Works for any simple polygon; a concave one may come out with
/// zero-width bridges along a clipping plane, which fill nothing.
pub fn clip_polygon(poly: &[Vector3<f64>], planes: &[HalfSpace]) -> Vec<Vector3<f64>> {
    let mut cur: Vec<Vector3<f64>> = poly.to_vec();
    let mut next: Vec<Vector3<f64>> = Vec::with_capacity(poly.len() + 4);
    for plane in planes {
        if cur.len() < 3 {
            return Vec::new();
        }
        next.clear();
        let n = cur.len();
        for i in 0..n {
            let a = cur[i];
            let b = cur[(i + 1) % n];
            let (ma, mb) = (plane.margin(&a), plane.margin(&b));
            let (ina, inb) = (ma >= 0.0, mb >= 0.0);
            if ina {
                next.push(a);
            }
            if ina != inb {
                // The crossing point on the plane, interpolated in 3-D.
                let t = ma / (ma - mb);
                next.push(a + (b - a) * t);
            }
        }
        std::mem::swap(&mut cur, &mut next);
    }
    if cur.len() < 3 {
        Vec::new()
    } else {
        cur
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area_xy(p: &[Vector3<f64>]) -> f64 {
        let n = p.len();
        (0..n).map(|i| p[i].x * p[(i + 1) % n].y - p[(i + 1) % n].x * p[i].y).sum::<f64>() / 2.0
    }

    #[test]
    fn unit_square_cut_in_half() {
        let sq: Vec<_> = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]
            .into_iter()
            .map(Vector3::from)
            .collect();
        let half = clip_polygon(&sq, &[HalfSpace::new([1.0, 0.0, 0.0], 0.5)]);
        assert!((area_xy(&half) - 0.5).abs() < 1e-12);
        let diag = clip_polygon(&sq, &[HalfSpace::new([1.0, 1.0, 0.0], 1.0)]);
        assert!((area_xy(&diag) - 0.5).abs() < 1e-12);
        assert!(clip_polygon(&sq, &[HalfSpace::new([1.0, 0.0, 0.0], -1.0)]).is_empty());
        assert_eq!(clip_polygon(&sq, &[HalfSpace::new([1.0, 0.0, 0.0], 2.0)]).len(), 4);
    }

    #[test]
    fn polygon_crossing_the_plane_z_zero_keeps_its_front_part() {
        // A ground strip from 1 m behind to 3 m in front of z = 0.
        let strip: Vec<_> = [[-1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 3.0], [-1.0, 0.0, 3.0]]
            .into_iter()
            .map(Vector3::from)
            .collect();
        let front = clip_polygon(&strip, &[HalfSpace::new([0.0, 0.0, -1.0], -0.0)]);
        let zmin = front.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        assert_eq!(front.len(), 4);
        assert!(zmin.abs() < 1e-12);
    }
}
