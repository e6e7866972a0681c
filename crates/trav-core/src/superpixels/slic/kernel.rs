//! The inner loops of SLIC: the assignment step's distance loop (one centre
//! against one row of its search window) and the update step's run sums.
//!
//! # Distance loop
//!
//! For each pixel `i` of the row, the distance to the centre is
//!
//! * Euclidean (the paper's eq. 1, squared): `D²ᵢ = (ΔL² + Δa² + Δb²) +
//!   (w·Δx² + w·Δy²)` with `w = (m / S)²`;
//! * Manhattan (fast-slic's metric): `Dᵢ = (|ΔL| + |Δa| + |Δb|) + (w·|Δx| +
//!   w·|Δy|)` with `w = m / S`;
//!
//! the `Δy` term being constant along the row. Where the distance beats the
//! best so far, the pixel takes the centre's label. The slices start at the
//! window's first column and may run past its end (to the end of the image
//! row): the loop runs over whole blocks of [`LANES`] pixels as long as they
//! fit in the slices, masking the lanes at or past the window's end `x1`,
//! and finishes the last few pixels of a window that reaches the row's end
//! one by one.
//!
//! Three implementations with one arithmetic, evaluated in the same order
//! without fused multiply-add, so they return identical bits: AVX2 (8 lanes,
//! chosen at run time), SSE2 (the x86-64 baseline) and a portable loop
//! (other architectures; the compiler vectorises it for NEON).
//!
//! # Run sums
//!
//! [`row_sums`] cuts an assigned row into runs of equal labels and sums L,
//! a and b over each run in a fixed order (eight lanes, then a fixed tree),
//! so that the SSE2 and portable versions agree bit for bit.

use super::super::runs::for_each_run;
use crate::simd::use_avx2;

/// Block length: every slice passed to a kernel is a multiple of it.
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

    /// Three fixed-order sums (see `sum_fixed`) in one pass, SSE2.
    #[inline(always)]
    pub fn sums3(l: &[f32], a: &[f32], b: &[f32]) -> (f32, f32, f32) {
        let n = l.len().min(a.len()).min(b.len());
        let full = n - n % 8;
        // SAFETY: every load reads [i, i + 8) with i + 8 <= full <= n.
        let (vl, va, vb) = unsafe {
            let z = _mm_setzero_ps();
            let (mut l0, mut l1, mut a0, mut a1, mut b0, mut b1) = (z, z, z, z, z, z);
            let mut i = 0;
            while i < full {
                l0 = _mm_add_ps(l0, _mm_loadu_ps(l.as_ptr().add(i)));
                l1 = _mm_add_ps(l1, _mm_loadu_ps(l.as_ptr().add(i + 4)));
                a0 = _mm_add_ps(a0, _mm_loadu_ps(a.as_ptr().add(i)));
                a1 = _mm_add_ps(a1, _mm_loadu_ps(a.as_ptr().add(i + 4)));
                b0 = _mm_add_ps(b0, _mm_loadu_ps(b.as_ptr().add(i)));
                b1 = _mm_add_ps(b1, _mm_loadu_ps(b.as_ptr().add(i + 4)));
                i += 8;
            }
            // Lane j + lane j+4: the inner pairs of the fixed tree.
            let (mut ol, mut oa, mut ob) = ([0f32; 4], [0f32; 4], [0f32; 4]);
            _mm_storeu_ps(ol.as_mut_ptr(), _mm_add_ps(l0, l1));
            _mm_storeu_ps(oa.as_mut_ptr(), _mm_add_ps(a0, a1));
            _mm_storeu_ps(ob.as_mut_ptr(), _mm_add_ps(b0, b1));
            (ol, oa, ob)
        };
        let tree = |v: [f32; 4]| (v[0] + v[1]) + (v[2] + v[3]);
        let (mut sl, mut sa, mut sb) = (tree(vl), tree(va), tree(vb));
        for i in full..n {
            sl += l[i];
            sa += a[i];
            sb += b[i];
        }
        (sl, sa, sb)
    }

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
                let m = _mm256_and_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(d, old), _mm256_cmp_ps::<_CMP_LT_OQ>(x, x1));
                _mm256_storeu_ps(dp.add(i), _mm256_blendv_ps(old, d, m));
                let ol = _mm256_loadu_ps(kp.add(i));
                _mm256_storeu_ps(kp.add(i), _mm256_blendv_ps(ol, k, m));
            }
            i += LANES;
        }
        scalar_tail::<L1>(row, dist, labels, p, blocks.min(n), n);
    }
}

/// Sums of one run `[x0, x1)` of equal labels in one row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSum {
    pub label: i32,
    pub x0: u32,
    pub x1: u32,
    pub l: f32,
    pub a: f32,
    pub b: f32,
}

/// Appends the runs of one assigned row with their colour sums to `out`
/// (runs of label −1, outside a mask, skipped).
pub fn row_sums(labels: &[i32], (l, a, b): (&[f32], &[f32], &[f32]), out: &mut Vec<RunSum>) {
    for_each_run(labels, |x0, x1| {
        let k = labels[x0];
        if k >= 0 {
            #[cfg(target_arch = "x86_64")]
            let (sl, sa, sb) = x86::sums3(&l[x0..x1], &a[x0..x1], &b[x0..x1]);
            #[cfg(not(target_arch = "x86_64"))]
            let (sl, sa, sb) = (sum_fixed(&l[x0..x1]), sum_fixed(&a[x0..x1]), sum_fixed(&b[x0..x1]));
            out.push(RunSum { label: k, x0: x0 as u32, x1: x1 as u32, l: sl, a: sa, b: sb });
        }
    });
}

/// `Σ v` in the fixed order: eight lane sums, then
/// `((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7))`, then the remainder.
#[inline(always)]
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
fn sum_fixed(v: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (s, &x) in acc.iter_mut().zip(c) {
            *s += x;
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for &x in rest {
        s += x;
    }
    s
}

/// The reference [`row_sums`]: a plain scan and [`sum_fixed`].
#[cfg(test)]
fn row_sums_portable(labels: &[i32], (l, a, b): (&[f32], &[f32], &[f32]), out: &mut Vec<RunSum>) {
    let w = labels.len();
    let mut x0 = 0;
    for x in 1..=w {
        if x == w || labels[x] != labels[x0] {
            if labels[x0] >= 0 {
                out.push(RunSum {
                    label: labels[x0],
                    x0: x0 as u32,
                    x1: x as u32,
                    l: sum_fixed(&l[x0..x]),
                    a: sum_fixed(&a[x0..x]),
                    b: sum_fixed(&b[x0..x]),
                });
            }
            x0 = x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_sums_hand_worked_and_sse2_identical() {
        let labels = [3, 3, 3, -1, -1, 5, 3, 3];
        let l: Vec<f32> = (0..8).map(|i| i as f32).collect();
        let a = vec![1.0f32; 8];
        let b = vec![-2.0f32; 8];
        let mut out = Vec::new();
        row_sums_portable(&labels, (&l, &a, &b), &mut out);
        let want = vec![
            RunSum { label: 3, x0: 0, x1: 3, l: 3.0, a: 3.0, b: -6.0 },
            RunSum { label: 5, x0: 5, x1: 6, l: 5.0, a: 1.0, b: -2.0 },
            RunSum { label: 3, x0: 6, x1: 8, l: 13.0, a: 2.0, b: -4.0 },
        ];
        assert_eq!(out, want);
        let mut fast = Vec::new();
        row_sums(&labels, (&l, &a, &b), &mut fast);
        assert_eq!(fast, want);
    }

    /// Long random rows (runs of every length, values that round
    /// differently in other orders): the dispatched version equals the
    /// portable one bit for bit.
    #[test]
    fn run_sums_agree_bit_for_bit() {
        let mut s = 11u32;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s
        };
        for _ in 0..100 {
            let w = 1 + (rnd() % 300) as usize;
            let mut labels = Vec::with_capacity(w);
            let mut cur = 0i32;
            while labels.len() < w {
                let len = 1 + (rnd() % 40) as usize;
                cur = (rnd() % 5) as i32 - 1;
                labels.extend(std::iter::repeat(cur).take(len.min(w - labels.len())));
            }
            let _ = cur;
            let plane = |r: &mut dyn FnMut() -> u32| -> Vec<f32> {
                (0..w).map(|_| (r() >> 8) as f32 / 7777.7 - 500.0).collect()
            };
            let (l, a, b) = (plane(&mut rnd), plane(&mut rnd), plane(&mut rnd));
            let (mut p, mut f) = (Vec::new(), Vec::new());
            row_sums_portable(&labels, (&l, &a, &b), &mut p);
            row_sums(&labels, (&l, &a, &b), &mut f);
            assert_eq!(p.len(), f.len());
            for (u, v) in p.iter().zip(&f) {
                assert_eq!((u.label, u.x0, u.x1), (v.label, v.x0, v.x1));
                assert_eq!(
                    (u.l.to_bits(), u.a.to_bits(), u.b.to_bits()),
                    (v.l.to_bits(), v.a.to_bits(), v.b.to_bits())
                );
            }
        }
    }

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
