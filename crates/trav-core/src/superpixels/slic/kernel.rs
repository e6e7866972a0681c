//! The inner loop of SLIC's assignment step: the distance of the pixels of
//! one row to each centre whose search window meets the row.
//!
//! For each pixel `i` of the row, the distance to the centre is
//!
//! * Euclidean (the paper's eq. 1, squared): `D²ᵢ = (ΔL² + Δa² + Δb²) +
//!   (w·Δx² + w·Δy²)` with `w = (m / S)²`;
//! * Manhattan (fast-slic's metric): `Dᵢ = (|ΔL| + |Δa| + |Δb|) + (w·|Δx| +
//!   w·|Δy|)` with `w = m / S`;
//!
//! the `Δy` term being constant along the row. Where the distance beats the
//! best so far, the pixel takes the centre's label. A kernel call handles one
//! row and all its centres (probes), in the order given. For each probe, the
//! window `[x0, x0 + n)` is covered by whole blocks of [`LANES`] pixels from
//! `x0` as long as they fit in the row, the lanes at or past the window's
//! end masked; a window that reaches the row's end finishes one pixel at a
//! time.
//!
//! Three implementations with one arithmetic, evaluated in the same order
//! without fused multiply-add, so they return identical bits: AVX2 (8 lanes,
//! chosen at run time), SSE2 (the x86-64 baseline) and a portable loop
//! (other architectures; the compiler vectorises it for NEON).

#[cfg(target_arch = "x86_64")]
use crate::simd::use_avx2;

/// Pixels per block of the vector loops (one AVX2 register, two SSE2 ones).
pub const LANES: usize = 8;

/// One centre, as the kernel needs it.
#[derive(Debug, Clone, Copy)]
pub struct Probe {
    pub l: f32,
    pub a: f32,
    pub b: f32,
    pub x: f32,
    /// Label written where the centre wins.
    pub label: i32,
    /// `w`: `(m / S)²` (Euclidean) or `m / S` (Manhattan).
    pub weight: f32,
    /// The row's term: `w · Δy²` (Euclidean) or `w · |Δy|` (Manhattan).
    pub wy: f32,
    /// First column of the window.
    pub x0: usize,
    /// End of the window (exclusive column), as a float.
    pub x1: f32,
    /// Window length in pixels.
    pub n: usize,
}

/// One image row: the Lab planes and the column coordinates.
#[derive(Clone, Copy)]
pub struct Row<'a> {
    pub l: &'a [f32],
    pub a: &'a [f32],
    pub b: &'a [f32],
    /// Column coordinate of each pixel.
    pub x: &'a [f32],
}

impl<'a> Row<'a> {
    /// The row from column `x0` on (empty past the end).
    #[inline(always)]
    fn from(&self, x0: usize) -> Row<'a> {
        let cut = |s: &'a [f32]| s.get(x0..).unwrap_or(&[]);
        Row { l: cut(self.l), a: cut(self.a), b: cut(self.b), x: cut(self.x) }
    }
}

/// The tails of the row's best distances and labels from column `x0`.
#[inline(always)]
fn tails<'d>(dist: &'d mut [f32], labels: &'d mut [i32], x0: usize) -> (&'d mut [f32], &'d mut [i32]) {
    let d = dist.get_mut(x0..).unwrap_or(&mut []);
    let l = labels.get_mut(x0..).unwrap_or(&mut []);
    (d, l)
}

/// A kernel: updates the row's best distances and labels for each probe
/// (centre) in turn.
pub type Kernel = fn(&Row<'_>, &mut [f32], &mut [i32], &[Probe]);

/// The fastest kernel this CPU runs for the squared Euclidean distance
/// (`manhattan = false`) or the Manhattan distance.
pub fn best(manhattan: bool) -> Kernel {
    #[cfg(target_arch = "x86_64")]
    {
        match (use_avx2(), manhattan) {
            (true, false) => avx2::<false>,
            (true, true) => avx2::<true>,
            (false, false) => sse2::<false>,
            (false, true) => sse2::<true>,
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        if manhattan {
            portable::<true>
        } else {
            portable::<false>
        }
    }
}

/// `(blocks, n)`: the pixels `[0, blocks)` that whole blocks cover within
/// every slice and the window, and the window length (bounded by the
/// slices), so that `[blocks, n)` is left for [`scalar_tail`].
#[inline(always)]
fn extent(row: &Row<'_>, dist: &[f32], labels: &[i32], p: &Probe) -> (usize, usize) {
    let len = row.l.len().min(row.a.len()).min(row.b.len()).min(row.x.len()).min(dist.len()).min(labels.len());
    let n = p.n.min(len);
    const _: () = assert!(LANES.is_power_of_two());
    let blocks = ((n + LANES - 1) & !(LANES - 1)).min(len & !(LANES - 1));
    (blocks, n)
}

/// The per-pixel update, shared by the portable loop and the tails.
#[inline(always)]
fn update<const L1: bool>(row: &Row<'_>, dist: &mut [f32], labels: &mut [i32], p: &Probe, i: usize) {
    let dl = row.l[i] - p.l;
    let da = row.a[i] - p.a;
    let db = row.b[i] - p.b;
    let dx = row.x[i] - p.x;
    let d = if L1 {
        ((dl.abs() + da.abs()) + db.abs()) + (p.weight * dx.abs() + p.wy)
    } else {
        ((dl * dl + da * da) + db * db) + (p.weight * (dx * dx) + p.wy)
    };
    if d < dist[i] && row.x[i] < p.x1 {
        dist[i] = d;
        labels[i] = p.label;
    }
}

#[inline(always)]
fn scalar_tail<const L1: bool>(row: &Row<'_>, dist: &mut [f32], labels: &mut [i32], p: &Probe, from: usize, to: usize) {
    for i in from..to {
        update::<L1>(row, dist, labels, p, i);
    }
}

/// The reference loop; vectorised by the compiler where it can.
#[cfg_attr(target_arch = "x86_64", allow(dead_code))] // x86-64 runs sse2/avx2
pub fn portable<const L1: bool>(row: &Row<'_>, dist: &mut [f32], labels: &mut [i32], probes: &[Probe]) {
    for p in probes {
        let r = row.from(p.x0);
        let (d, l) = tails(dist, labels, p.x0);
        let (_, n) = extent(&r, d, l, p);
        scalar_tail::<L1>(&r, d, l, p, 0, n);
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::{avx2, sse2};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{extent, scalar_tail, tails, Probe, Row, LANES};
    use core::arch::x86_64::*;

    /// SSE2 kernel (x86-64 baseline): two 4-lane halves per block.
    pub fn sse2<const L1: bool>(row: &Row<'_>, dist: &mut [f32], labels: &mut [i32], probes: &[Probe]) {
        for p in probes {
            let r = row.from(p.x0);
            let (d, l) = tails(dist, labels, p.x0);
            sse2_one::<L1>(&r, d, l, p);
        }
    }

    #[inline(always)]
    fn sse2_one<const L1: bool>(row: &Row<'_>, dist: &mut [f32], labels: &mut [i32], p: &Probe) {
        let (blocks, n) = extent(row, dist, labels, p);
        // SAFETY: SSE2 is part of x86-64; every access is below `blocks`,
        // which bounds all six slices.
        unsafe {
            let (cl, ca, cb, cx) = (_mm_set1_ps(p.l), _mm_set1_ps(p.a), _mm_set1_ps(p.b), _mm_set1_ps(p.x));
            let (w, wy, x1) = (_mm_set1_ps(p.weight), _mm_set1_ps(p.wy), _mm_set1_ps(p.x1));
            let k = _mm_castsi128_ps(_mm_set1_epi32(p.label));
            let abs = _mm_castsi128_ps(_mm_set1_epi32(i32::MAX));
            let (lp, ap, bp, xp) = (row.l.as_ptr(), row.a.as_ptr(), row.b.as_ptr(), row.x.as_ptr());
            let (dp, kp) = (dist.as_mut_ptr(), labels.as_mut_ptr() as *mut f32);
            let mut i = 0;
            while i < blocks {
                let dl = _mm_sub_ps(_mm_loadu_ps(lp.add(i)), cl);
                let da = _mm_sub_ps(_mm_loadu_ps(ap.add(i)), ca);
                let db = _mm_sub_ps(_mm_loadu_ps(bp.add(i)), cb);
                let x = _mm_loadu_ps(xp.add(i));
                let dx = _mm_sub_ps(x, cx);
                let d = if L1 {
                    let (dl, da, db, dx) =
                        (_mm_and_ps(dl, abs), _mm_and_ps(da, abs), _mm_and_ps(db, abs), _mm_and_ps(dx, abs));
                    let col = _mm_add_ps(_mm_add_ps(dl, da), db);
                    _mm_add_ps(col, _mm_add_ps(_mm_mul_ps(w, dx), wy))
                } else {
                    let col = _mm_add_ps(_mm_add_ps(_mm_mul_ps(dl, dl), _mm_mul_ps(da, da)), _mm_mul_ps(db, db));
                    _mm_add_ps(col, _mm_add_ps(_mm_mul_ps(w, _mm_mul_ps(dx, dx)), wy))
                };
                let old = _mm_loadu_ps(dp.add(i));
                let m = _mm_and_ps(_mm_cmplt_ps(d, old), _mm_cmplt_ps(x, x1));
                _mm_storeu_ps(dp.add(i), _mm_or_ps(_mm_and_ps(m, d), _mm_andnot_ps(m, old)));
                let ol = _mm_loadu_ps(kp.add(i));
                _mm_storeu_ps(kp.add(i), _mm_or_ps(_mm_and_ps(m, k), _mm_andnot_ps(m, ol)));
                i += LANES / 2;
            }
        }
        scalar_tail::<L1>(row, dist, labels, p, blocks.min(n), n);
    }

    /// AVX2 kernel, 8 lanes. Callers check AVX2 support ([`super::best`]).
    pub fn avx2<const L1: bool>(row: &Row<'_>, dist: &mut [f32], labels: &mut [i32], probes: &[Probe]) {
        assert!(std::is_x86_feature_detected!("avx2"), "avx2 kernel called on a CPU without AVX2");
        // SAFETY: AVX2 support was checked just above.
        unsafe { avx2_all::<L1>(row, dist, labels, probes) }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn avx2_all<const L1: bool>(row: &Row<'_>, dist: &mut [f32], labels: &mut [i32], probes: &[Probe]) {
        for p in probes {
            let r = row.from(p.x0);
            let (d, l) = tails(dist, labels, p.x0);
            // SAFETY: this function runs only with AVX2 (see `avx2`).
            unsafe { avx2_one::<L1>(&r, d, l, p) }
        }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn avx2_one<const L1: bool>(row: &Row<'_>, dist: &mut [f32], labels: &mut [i32], p: &Probe) {
        let (blocks, n) = extent(row, dist, labels, p);
        let (cl, ca, cb, cx) = (_mm256_set1_ps(p.l), _mm256_set1_ps(p.a), _mm256_set1_ps(p.b), _mm256_set1_ps(p.x));
        let (w, wy, x1) = (_mm256_set1_ps(p.weight), _mm256_set1_ps(p.wy), _mm256_set1_ps(p.x1));
        let k = _mm256_castsi256_ps(_mm256_set1_epi32(p.label));
        let abs = _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX));
        let (lp, ap, bp, xp) = (row.l.as_ptr(), row.a.as_ptr(), row.b.as_ptr(), row.x.as_ptr());
        let (dp, kp) = (dist.as_mut_ptr(), labels.as_mut_ptr() as *mut f32);
        // Blocks wholly inside the window need no column test; only a last
        // block running past the window's end does.
        let unmasked = if blocks > n { blocks - LANES } else { blocks };
        let mut i = 0;
        while i < blocks {
            // SAFETY: i + 8 <= blocks, which bounds all six slices.
            unsafe {
                let dl = _mm256_sub_ps(_mm256_loadu_ps(lp.add(i)), cl);
                let da = _mm256_sub_ps(_mm256_loadu_ps(ap.add(i)), ca);
                let db = _mm256_sub_ps(_mm256_loadu_ps(bp.add(i)), cb);
                let x = _mm256_loadu_ps(xp.add(i));
                let dx = _mm256_sub_ps(x, cx);
                let d = if L1 {
                    let (dl, da) = (_mm256_and_ps(dl, abs), _mm256_and_ps(da, abs));
                    let (db, dx) = (_mm256_and_ps(db, abs), _mm256_and_ps(dx, abs));
                    let col = _mm256_add_ps(_mm256_add_ps(dl, da), db);
                    _mm256_add_ps(col, _mm256_add_ps(_mm256_mul_ps(w, dx), wy))
                } else {
                    let col = _mm256_add_ps(
                        _mm256_add_ps(_mm256_mul_ps(dl, dl), _mm256_mul_ps(da, da)),
                        _mm256_mul_ps(db, db),
                    );
                    _mm256_add_ps(col, _mm256_add_ps(_mm256_mul_ps(w, _mm256_mul_ps(dx, dx)), wy))
                };
                let old = _mm256_loadu_ps(dp.add(i));
                let mut m = _mm256_cmp_ps::<_CMP_LT_OQ>(d, old);
                if i >= unmasked {
                    m = _mm256_and_ps(m, _mm256_cmp_ps::<_CMP_LT_OQ>(x, x1));
                }
                _mm256_storeu_ps(dp.add(i), _mm256_blendv_ps(old, d, m));
                let ol = _mm256_loadu_ps(kp.add(i));
                _mm256_storeu_ps(kp.add(i), _mm256_blendv_ps(ol, k, m));
            }
            i += LANES;
        }
        scalar_tail::<L1>(row, dist, labels, p, blocks.min(n), n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-worked Manhattan case: D = |ΔL| + w·|Δx| + w·|Δy|, w = 1, wy = 2.
    #[test]
    fn manhattan_kernel_hand_worked() {
        let n = 8;
        let l = vec![0.0, 1.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0];
        let zeros = vec![0f32; n];
        let x: Vec<f32> = (0..n).map(|i| i as f32).collect();
        let row = Row { l: &l, a: &zeros, b: &zeros, x: &x };
        let mut dist = vec![4.0; n];
        let mut labels = vec![-1; n];
        let p = Probe { l: 0.0, a: 0.0, b: 0.0, x: 2.0, label: 3, weight: 1.0, wy: 2.0, x0: 0, x1: 8.0, n: 8 };
        portable::<true>(&row, &mut dist, &mut labels, &[p]);
        // D: 4 4 2 7 4 5 6 7 -> only pixel 2 beats 4.
        assert_eq!(labels, vec![-1, -1, 3, -1, -1, -1, -1, -1]);
        assert_eq!(dist[2], 2.0);
    }

    /// Hand-worked: colours equal to the centre's, so D² is the spatial term
    /// w·(Δx² + Δy²) = 0.5·Δx² + 1.
    #[test]
    fn portable_kernel_hand_worked() {
        let n = 8;
        let zeros = vec![0f32; n];
        let x: Vec<f32> = (0..n).map(|i| i as f32).collect();
        let row = Row { l: &zeros, a: &zeros, b: &zeros, x: &x };
        // Existing best distances; pixel 7 is outside the window [1, 7).
        let mut dist = vec![3.0, 3.0, 3.0, 1.0, 0.5, 10.0, 1.0, 0.0];
        let mut labels = vec![-5; n];
        // The window is [1, 7).
        let p = Probe { l: 0.0, a: 0.0, b: 0.0, x: 3.0, label: 9, weight: 0.5, wy: 1.0, x0: 1, x1: 7.0, n: 6 };
        portable::<false>(&row, &mut dist, &mut labels, &[p]);
        // D² by pixel: 5.5 3 1.5 1 1.5 3 5.5 (9): pixel 0 is outside, 1 ties
        // (3 = 3, kept), 2 wins, 3 ties (kept), 4 loses, 5 wins, 6 loses,
        // 7 is outside.
        assert_eq!(labels, vec![-5, -5, 9, -5, -5, 9, -5, -5]);
        assert_eq!(dist, vec![3.0, 3.0, 1.5, 1.0, 0.5, 3.0, 1.0, 0.0]);
    }

    /// Pseudo-random rows with ties and infinities: every kernel agrees
    /// with the portable loop bit for bit.
    #[test]
    fn kernels_agree_bit_for_bit() {
        let n = 61;
        let mut s = 7u32;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1 << 24) as f32
        };
        for trial in 0..400 {
            let l1 = trial % 2 == 1;
            #[cfg_attr(not(target_arch = "x86_64"), allow(unused_mut))] // only x86-64 adds kernels
            let mut kernels: Vec<(&str, Kernel)> =
                vec![("portable", if l1 { portable::<true> } else { portable::<false> })];
            #[cfg(target_arch = "x86_64")]
            {
                kernels.push(("sse2", if l1 { sse2::<true> } else { sse2::<false> }));
                if std::is_x86_feature_detected!("avx2") {
                    kernels.push(("avx2", if l1 { avx2::<true> } else { avx2::<false> }));
                }
            }
            // Coarse values make exact ties frequent.
            let q = |v: f32| (v * 8.0).floor();
            let l: Vec<f32> = (0..n).map(|_| q(rnd()) * 10.0).collect();
            let a: Vec<f32> = (0..n).map(|_| q(rnd()) * 5.0 - 20.0).collect();
            let b: Vec<f32> = (0..n).map(|_| q(rnd()) * 5.0 - 20.0).collect();
            let x: Vec<f32> = (0..n).map(|i| i as f32).collect();
            let dist0: Vec<f32> = (0..n)
                .map(|i| match i % 7 {
                    0 => f32::INFINITY,
                    1 => f32::NEG_INFINITY,
                    _ => q(rnd()) * 400.0,
                })
                .collect();
            let labels0: Vec<i32> = (0..n as i32).collect();
            let p = Probe {
                l: q(rnd()) * 10.0,
                a: q(rnd()) * 5.0 - 20.0,
                b: q(rnd()) * 5.0 - 20.0,
                x: rnd() * n as f32,
                label: 1000 + trial,
                weight: rnd(),
                wy: q(rnd()) * 10.0,
                x0: 0,
                x1: 0.0,
                n: 0,
            };
            // Windows of every length, some reaching the row's end.
            let x0 = (rnd() * 30.0) as usize;
            let x1 = (x0 + 1 + (rnd() * 40.0) as usize).min(n);
            let p = Probe { x0, x1: x1 as f32, n: x1 - x0, ..p };
            // A second probe overlapping the first: probes apply in order.
            let q = Probe { x: p.x + 3.0, label: p.label + 1, x0: x0 / 2, n: (x1 - x0 / 2).min(20), ..p };
            let q = Probe { x1: (q.x0 + q.n) as f32, ..q };
            let row = Row { l: &l, a: &a, b: &b, x: &x };
            let mut results = Vec::new();
            for (name, k) in &kernels {
                let (mut d, mut lb) = (dist0.clone(), labels0.clone());
                k(&row, &mut d, &mut lb, &[p]);
                k(&row, &mut d, &mut lb, &[q]);
                let (mut d2, mut lb2) = (dist0.clone(), labels0.clone());
                k(&row, &mut d2, &mut lb2, &[p, q]);
                assert_eq!(lb, lb2, "{name}: one call with two probes differs from two calls");
                results.push((name, d, lb));
            }
            let (_, d_ref, l_ref) = &results[0];
            // The reference itself: pixels outside both windows are untouched.
            let (lo, hi) = (x0.min(q.x0), x1.max(q.x0 + q.n));
            for i in (0..lo).chain(hi..n) {
                assert_eq!(l_ref[i], labels0[i]);
            }
            for (name, d, lb) in &results[1..] {
                let same = d.iter().zip(d_ref).all(|(u, v)| u.to_bits() == v.to_bits());
                assert!(same, "{name}: distances differ in trial {trial}");
                assert_eq!(lb, l_ref, "{name}: labels differ in trial {trial}");
            }
        }
    }
}
