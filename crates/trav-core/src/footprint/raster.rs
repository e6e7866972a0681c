//! Filling polygons on the pixel grid (scanline, nonzero winding).
//!
//! A pixel belongs to a polygon when its centre `(u, v)` (integer
//! coordinates) is inside by the nonzero winding rule, with the half-open
//! convention: an edge crosses row `v` when `y0 ≤ v < y1`, and a span
//! between crossings `x_a` and `x_b` covers the columns `x_a ≤ u < x_b`.
//! Two polygons that share an edge thus cover each pixel centre on it
//! exactly once, and no pixel between them is lost.

use crate::error::Result;
use crate::fallible::{try_push, try_reserve};

/// What the fill's buffers are called in an out-of-memory error.
const WHAT: &str = "footprint: the rows of a polygon";

/// A run of filled pixels on one row: columns `start..end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    pub row: u32,
    pub start: u32,
    pub end: u32,
}

/// Appends to `out` the spans of the polygon `poly` (pixel coordinates,
/// closed implicitly) on a `width × height` grid. Vertices that are not
/// finite make the polygon fill nothing.
///
/// # Errors
/// [`crate::TravError::OutOfMemory`] when the crossings (one per edge and
/// row) or the spans cannot be allocated.
pub fn fill_polygon(poly: &[[f64; 2]], width: usize, height: usize, out: &mut Vec<Span>) -> Result<()> {
    if poly.len() < 3 || width == 0 || height == 0 || poly.iter().any(|p| !p[0].is_finite() || !p[1].is_finite()) {
        return Ok(());
    }
    let hmax = (height - 1) as f64;
    // (row, x, +1 upward / −1 downward)
    let mut crossings: Vec<(u32, f64, i32)> = Vec::new();
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        if a[1] == b[1] {
            continue;
        }
        let (lo, hi, dir) = if a[1] < b[1] { (a, b, 1) } else { (b, a, -1) };
        // Rows v with lo.y ≤ v < hi.y, clamped to the image.
        let v0 = lo[1].ceil().max(0.0);
        let v1 = (hi[1].ceil() - 1.0).min(hmax);
        if v1 < v0 {
            continue;
        }
        let slope = (hi[0] - lo[0]) / (hi[1] - lo[1]);
        let (v0, v1) = (v0 as u32, v1 as u32);
        try_reserve(WHAT, &mut crossings, (v1 - v0) as usize + 1)?;
        for v in v0..=v1 {
            crossings.push((v, lo[0] + (v as f64 - lo[1]) * slope, dir));
        }
    }
    crossings.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let wmax = width as f64;
    let mut k = 0;
    while k < crossings.len() {
        let row = crossings[k].0;
        let mut winding = 0;
        let mut start = 0.0;
        while k < crossings.len() && crossings[k].0 == row {
            let (_, x, d) = crossings[k];
            let before = winding;
            winding += d;
            if before == 0 && winding != 0 {
                start = x;
            } else if before != 0 && winding == 0 {
                // Columns u with start ≤ u < x.
                let c0 = start.ceil().clamp(0.0, wmax);
                let c1 = x.ceil().clamp(0.0, wmax);
                if c1 > c0 {
                    try_push(WHAT, out, Span { row, start: c0 as u32, end: c1 as u32 })?;
                }
            }
            k += 1;
        }
    }
    Ok(())
}

/// Sets the pixels of `spans` in a row-major `width`-wide mask.
pub fn paint(mask: &mut [bool], width: usize, spans: &[Span]) {
    for s in spans {
        let base = s.row as usize * width;
        mask[base + s.start as usize..base + s.end as usize].fill(true);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raster(poly: &[[f64; 2]], w: usize, h: usize) -> Vec<bool> {
        let mut spans = Vec::new();
        fill_polygon(poly, w, h, &mut spans).unwrap();
        let mut m = vec![false; w * h];
        paint(&mut m, w, &spans);
        m
    }

    #[test]
    fn square_covers_pixel_centres_half_open() {
        // [0.5, 3.5) × [0.5, 2.5): centres u = 1, 2, 3 and v = 1, 2.
        let m = raster(&[[0.5, 0.5], [3.5, 0.5], [3.5, 2.5], [0.5, 2.5]], 5, 4);
        let on: Vec<usize> = (0..20).filter(|&i| m[i]).collect();
        assert_eq!(on, vec![6, 7, 8, 11, 12, 13]);
        // Clockwise gives the same (nonzero winding).
        assert_eq!(m, raster(&[[0.5, 0.5], [0.5, 2.5], [3.5, 2.5], [3.5, 0.5]], 5, 4));
    }

    #[test]
    fn shared_edge_no_gap_no_overlap() {
        let a = [[0.0, 0.0], [2.0, 0.0], [2.0, 4.0], [0.0, 4.0]];
        let b = [[2.0, 0.0], [4.0, 0.0], [4.0, 4.0], [2.0, 4.0]];
        let (ma, mb) = (raster(&a, 5, 5), raster(&b, 5, 5));
        for i in 0..25 {
            assert!(!(ma[i] && mb[i]));
        }
        let both: usize = (0..25).filter(|&i| ma[i] || mb[i]).count();
        assert_eq!(both, 16); // columns 0..3, rows 0..3
    }

    #[test]
    fn triangle_area_matches() {
        let t = [[-10.0, -10.0], [300.0, 20.0], [50.0, 250.0]];
        let m = raster(&t, 200, 200);
        // Count against a direct point-in-triangle test at pixel centres.
        let inside = |x: f64, y: f64| crate::footprint::shape::inside(&t, x, y);
        for v in 0..200 {
            for u in 0..200 {
                assert_eq!(m[v * 200 + u], inside(u as f64, v as f64), "({u}, {v})");
            }
        }
    }

    #[test]
    fn off_image_and_non_finite() {
        assert!(raster(&[[-5.0, -5.0], [-1.0, -5.0], [-1.0, -1.0]], 4, 4).iter().all(|&b| !b));
        assert!(raster(&[[0.0, 0.0], [f64::NAN, 1.0], [2.0, 2.0]], 4, 4).iter().all(|&b| !b));
    }
}
