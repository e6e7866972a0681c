//! The reference prototype (TARTS §3.3, eq. 2) and, beyond the paper,
//! several prototypes by spherical k-means of the reference features.

use rayon::prelude::*;

use crate::error::{require_iterations, Result, TravError};
use crate::fallible::{try_collect, try_par_collect, try_reserve, try_vec};
use crate::prototype::grid::FeatureGrid;

fn check_grids(grids: &[FeatureGrid]) -> Result<usize> {
    let first = grids
        .first()
        .ok_or_else(|| TravError::shape("reference", "at least one reference feature grid", "none"))?;
    let d = first.dim();
    for g in grids {
        if g.dim() != d {
            return Err(TravError::shape(
                "reference",
                format!("feature grids of one dimension ({d})"),
                format!("a grid of dimension {}", g.dim()),
            ));
        }
        g.require_finite("reference")?;
    }
    Ok(d)
}

/// `p₀ = (1 / hw) Σᵢⱼ f_ij` over every patch of every grid (TARTS eq. 2;
/// with several reference images all their patches are pooled, each patch
/// counting once).
///
/// # Errors
/// [`TravError::InvalidShape`] for no grid or grids of different `D`;
/// [`TravError::InvalidData`] for non-finite features or a zero mean (no
/// direction to compare with).
pub fn mean_prototype(grids: &[FeatureGrid]) -> Result<Vec<f32>> {
    let d = check_grids(grids)?;
    let mut acc = vec![0f64; d];
    let mut n = 0usize;
    for g in grids {
        for c in 0..g.cells() {
            for (a, &f) in acc.iter_mut().zip(g.cell(c)) {
                *a += f as f64;
            }
        }
        n += g.cells();
    }
    let p: Vec<f32> = acc.iter().map(|a| (a / n as f64) as f32).collect();
    if p.iter().all(|&v| v == 0.0) {
        return Err(TravError::data("reference", "the mean reference feature is the zero vector"));
    }
    Ok(p)
}

fn cosine(a: &[f32], b: &[f32], bn: f64) -> f64 {
    let an: f64 = a.iter().map(|&x| x as f64 * x as f64).sum::<f64>().sqrt();
    if an == 0.0 || bn == 0.0 {
        return -1.0;
    }
    a.iter().zip(b).map(|(&x, &y)| x as f64 * y as f64).sum::<f64>() / (an * bn)
}

fn norm(a: &[f32]) -> f64 {
    a.iter().map(|&x| x as f64 * x as f64).sum::<f64>().sqrt()
}

/// Up to `k` prototypes: spherical k-means of all reference patch features,
/// as a `k' × D` row-major array (`k' ≤ k`, see below).
///
/// Points are compared by cosine similarity, the score used for matching.
/// Seeding is deterministic (farthest-point): the first centre is the patch
/// most similar to the mean prototype, each next one the patch least similar
/// to its nearest centre (ties: the lowest index). Lloyd iterations assign
/// each patch to its most similar centre (ties: the lower centre) and replace
/// each centre by the **mean of its patches' raw features**, so that `k = 1`
/// gives exactly [`mean_prototype`]; they stop when no assignment changes or
/// after `max_iter`. A centre left without patches keeps its value. When
/// fewer than `k` distinct directions exist, seeding stops early and fewer
/// prototypes are returned. Zero feature vectors are ignored.
///
/// # Errors
/// As [`mean_prototype`]; [`TravError::InvalidParameter`] for `k = 0` or
/// `max_iter` outside `[1, MAX_ITERATIONS]` ([`crate::error::MAX_ITERATIONS`]);
/// [`TravError::OutOfMemory`] when the per-patch buffers cannot be
/// allocated.
pub fn kmeans_prototypes(grids: &[FeatureGrid], k: usize, max_iter: usize) -> Result<Vec<f32>> {
    if k == 0 {
        return Err(TravError::param("n_prototypes", "an integer >= 1", k));
    }
    require_iterations("max_iter", max_iter, 1)?;
    let mean = mean_prototype(grids)?;
    if k == 1 {
        return Ok(mean);
    }
    let d = mean.len();
    const WHAT: &str = "reference prototypes: the reference patches";
    let mut points: Vec<&[f32]> = Vec::new();
    try_reserve(WHAT, &mut points, grids.iter().map(|g| g.cells()).sum())?;
    points.extend(grids.iter().flat_map(|g| (0..g.cells()).map(move |c| g.cell(c))).filter(|p| p.iter().any(|&v| v != 0.0)));
    let mn = norm(&mean);
    let first = argmax(try_par_collect(WHAT, points.par_iter().map(|p| cosine(p, &mean, mn)))?);
    let mut centres: Vec<Vec<f32>> = vec![points[first].to_vec()];
    // best similarity of each point to the centres chosen so far
    let mut best: Vec<f64> = try_par_collect(WHAT, points.par_iter().map(|p| cosine(p, &centres[0], norm(&centres[0]))))?;
    while centres.len() < k {
        let far = argmax(try_collect(WHAT, best.iter().map(|&b| -b))?);
        if best[far] >= 1.0 - 1e-9 {
            break; // every point already matches a centre
        }
        let c = points[far].to_vec();
        let cn = norm(&c);
        best.par_iter_mut().zip(points.par_iter()).for_each(|(b, p)| *b = b.max(cosine(p, &c, cn)));
        centres.push(c);
    }
    let mut assign: Vec<usize> = try_vec(WHAT, points.len(), usize::MAX)?;
    for _ in 0..max_iter {
        let norms: Vec<f64> = centres.iter().map(|c| norm(c)).collect();
        let next: Vec<usize> =
            try_par_collect(WHAT, points.par_iter().map(|p| argmax(centres.iter().zip(&norms).map(|(c, &n)| cosine(p, c, n)).collect())))?;
        if next == assign {
            break;
        }
        assign = next;
        let mut sums = vec![vec![0f64; d]; centres.len()];
        let mut counts = vec![0usize; centres.len()];
        for (p, &j) in points.iter().zip(&assign) {
            counts[j] += 1;
            for (s, &v) in sums[j].iter_mut().zip(p.iter()) {
                *s += v as f64;
            }
        }
        for (j, c) in centres.iter_mut().enumerate() {
            if counts[j] > 0 {
                let m: Vec<f32> = sums[j].iter().map(|s| (s / counts[j] as f64) as f32).collect();
                if m.iter().any(|&v| v != 0.0) {
                    *c = m;
                }
            }
        }
    }
    Ok(centres.concat())
}

/// Index of the first maximum.
fn argmax(v: Vec<f64>) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_of_all_patches() {
        let a = [1.0f32, 0.0, 3.0, 2.0];
        let b = [2.0f32, 2.0];
        let ga = FeatureGrid::new(&a, 1, 2, 2).unwrap();
        let gb = FeatureGrid::new(&b, 1, 1, 2).unwrap();
        assert_eq!(mean_prototype(&[ga]).unwrap(), vec![2.0, 1.0]);
        assert_eq!(mean_prototype(&[ga, gb]).unwrap(), vec![2.0, 4.0 / 3.0]);
        assert!(mean_prototype(&[]).is_err());
        let z = [1.0f32, 0.0, -1.0, 0.0];
        assert!(mean_prototype(&[FeatureGrid::new(&z, 1, 2, 2).unwrap()]).is_err());
    }

    #[test]
    fn kmeans_is_deterministic_on_any_thread_count() {
        let f: Vec<f32> = (0..12 * 10 * 8).map(|i| ((i * 7919) % 101) as f32 / 50.0 - 1.0).collect();
        let g = FeatureGrid::new(&f, 12, 10, 8).unwrap();
        let run = |t: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
            pool.install(|| kmeans_prototypes(&[g], 4, 100).unwrap())
        };
        assert_eq!(run(1), run(5));
    }

    #[test]
    fn kmeans_separates_two_directions() {
        // three patches along x, two along y
        let f = [1.0f32, 0.1, 2.0, 0.0, 1.0, -0.1, 0.0, 1.0, 0.1, 3.0];
        let g = FeatureGrid::new(&f, 1, 5, 2).unwrap();
        let p = kmeans_prototypes(&[g], 2, 50).unwrap();
        assert_eq!(p.len(), 4);
        let (x, y) = (&p[0..2], &p[2..4]);
        // seeded at the patch most similar to the mean, (1, 0.1), then the farthest, (0, 1)
        assert!((x[0] - 4.0 / 3.0).abs() < 1e-6 && x[1].abs() < 1e-6, "{p:?}");
        assert!((y[0] - 0.05).abs() < 1e-6 && (y[1] - 2.0).abs() < 1e-6, "{p:?}");
        // k = 1 is the mean prototype
        assert_eq!(kmeans_prototypes(&[g], 1, 50).unwrap(), mean_prototype(&[g]).unwrap());
        // more centres than directions: fewer prototypes
        let same = [1.0f32, 1.0, 2.0, 2.0];
        let g2 = FeatureGrid::new(&same, 1, 2, 2).unwrap();
        assert_eq!(kmeans_prototypes(&[g2], 3, 50).unwrap().len(), 2);
        assert!(kmeans_prototypes(&[g2], 0, 50).is_err());
    }
}
