//! SLIC's update step: each centre moves to the mean (L, a, b, x, y) of its
//! pixels.
//!
//! An assigned row is cut into runs of equal labels; each run's colour sums
//! come from running sums along the row ([`RowPrefix`], computed once per
//! image), so a run costs three subtractions whatever its length. The run
//! sums of all rows are then added row by row in one fixed order, which makes
//! the means independent of how rows were shared among threads.

use std::mem::MaybeUninit;

use rayon::prelude::*;

use super::super::runs::for_each_run;
use super::Center;
use crate::color::LabPlanes;
use crate::error::Result;
use crate::fallible::{try_push, try_zeroed};

/// Columns over which one f32 running sum runs before it restarts: a
/// sum of L over a whole row grows with the width, and at a million columns
/// (7.5·10⁷, an f32 step of 8) run means were off by ±2 L units.
/// Within 4096 columns the sums stay below 4.1·10⁵ (steps of 0.03).
pub(super) const SUM_BLOCK: usize = 4096;

/// Running sums of L, a and b along each row, restarted every
/// [`SUM_BLOCK`] columns: entry `y·(w+1) + x` holds the f32 sum of the row's
/// values from column `⌊x/B⌋·B` to `x − 1`, and the row's block bases hold
/// the f64 sum of all values before column `k·B`. A row narrower than a
/// block has one base, 0: its entries are plain running sums.
///
/// Rows are scanned four values at a time: within a group, the in-register
/// scan `[v0, v0+v1, (v1+v2)+v0, (v2+v3)+(v0+v1)]`, plus the running total
/// carried from the previous group. The SSE2 and portable versions use that
/// same order, so they give the same bits.
pub(super) struct RowPrefix {
    l: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
    stride: usize,
    base: Vec<[f64; 3]>,
    blocks: usize,
}

/// One row's running sums of L, a and b and its block bases (see [`RowPrefix`]).
#[derive(Clone, Copy)]
pub(super) struct RowSums<'a> {
    pub l: &'a [f32],
    pub a: &'a [f32],
    pub b: &'a [f32],
    pub base: &'a [[f64; 3]],
}

impl RowPrefix {
    /// The running sums of every row of `lab`, rows in parallel.
    ///
    /// # Errors
    /// [`crate::TravError::OutOfMemory`] when the sums (12 bytes a pixel)
    /// cannot be allocated.
    pub fn new(lab: &LabPlanes) -> Result<Self> {
        let (w, h) = (lab.width, lab.height);
        let stride = w + 1;
        let blocks = w / SUM_BLOCK + 1; // block indices ⌊x/B⌋ of x = 0..=w
        // Every entry is written by `scan_blocks`, so the planes are not zeroed.
        let n = stride * h;
        const WHAT: &str = "slic: running sums of the Lab rows";
        let take = |n| crate::buffers::take(WHAT, n);
        let (mut l, mut a, mut b) = (take(n)?, take(n)?, take(n)?);
        let mut base = try_zeroed::<[f64; 3]>(WHAT, blocks * h)?;
        l.spare_capacity_mut()[..n]
            .par_chunks_mut(stride)
            .zip(a.spare_capacity_mut()[..n].par_chunks_mut(stride))
            .zip(b.spare_capacity_mut()[..n].par_chunks_mut(stride))
            .zip(base.par_chunks_mut(blocks))
            .enumerate()
            .for_each(|(y, (((pl, pa), pb), base))| {
                let (vl, va, vb) = lab.row(y);
                for (c, (v, out)) in [(vl, pl), (va, pa), (vb, pb)].into_iter().enumerate() {
                    scan_blocks(v, out, |k, total| base[k][c] = total);
                }
            });
        // SAFETY: `scan_blocks` wrote all `stride` entries of every row.
        unsafe {
            l.set_len(n);
            a.set_len(n);
            b.set_len(n);
        }
        Ok(Self { l, a, b, stride, base, blocks })
    }

    /// Hands the sums' memory back to [`crate::buffers`].
    pub fn recycle(self) {
        crate::buffers::give(self.l);
        crate::buffers::give(self.a);
        crate::buffers::give(self.b);
    }

    /// Row `y`'s running sums of L, a and b (`w + 1` entries each) and its
    /// block bases.
    pub fn row(&self, y: usize) -> RowSums<'_> {
        let r = y * self.stride..(y + 1) * self.stride;
        let base = &self.base[y * self.blocks..(y + 1) * self.blocks];
        RowSums { l: &self.l[r.clone()], a: &self.a[r.clone()], b: &self.b[r], base }
    }
}

/// [`scan`] over each [`SUM_BLOCK`] of `v` in turn, restarting from 0: the
/// entry at a block's first column is 0. `base(k, s)` receives, for each
/// block `k` after the first, the f64 sum `s` of all values before it.
fn scan_blocks(v: &[f32], out: &mut [MaybeUninit<f32>], mut base: impl FnMut(usize, f64)) {
    let mut total = 0f64;
    for (k, chunk) in v.chunks(SUM_BLOCK).enumerate() {
        let start = k * SUM_BLOCK;
        let end = start + chunk.len();
        scan(chunk, &mut out[start..=end]);
        if end % SUM_BLOCK == 0 {
            // The block is whole: the next one starts at `end`, where its 0
            // replaces this block's total (kept in the base instead).
            // SAFETY: `scan` wrote out[start..=end].
            total += unsafe { out[end].assume_init() } as f64;
            base(k + 1, total);
            out[end].write(0.0);
        }
    }
    if v.is_empty() {
        out[0].write(0.0);
    }
}

/// `out[0] = 0`, `out[x + 1] = v[0] + … + v[x]` in the block order described
/// at [`RowPrefix`]; `out` has one more entry than `v`.
fn scan(v: &[f32], out: &mut [MaybeUninit<f32>]) {
    assert_eq!(out.len(), v.len() + 1, "scan: output must have one more entry than the input");
    let n = v.len();
    let blocks = n - n % 4;
    out[0].write(0.0);
    let mut carry: f32;
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::*;
        // SAFETY: SSE2 is part of x86-64; loads read v[x..x + 4] and stores
        // write out[x + 1..x + 5] with x + 4 <= blocks <= n < out.len().
        unsafe {
            let mut c = _mm_setzero_ps();
            let mut x = 0;
            while x < blocks {
                let mut s = _mm_loadu_ps(v.as_ptr().add(x));
                s = _mm_add_ps(s, _mm_castsi128_ps(_mm_slli_si128::<4>(_mm_castps_si128(s))));
                s = _mm_add_ps(s, _mm_castsi128_ps(_mm_slli_si128::<8>(_mm_castps_si128(s))));
                s = _mm_add_ps(c, s);
                _mm_storeu_ps(out.as_mut_ptr().add(x + 1) as *mut f32, s);
                c = _mm_shuffle_ps::<0xFF>(s, s);
                x += 4;
            }
            carry = _mm_cvtss_f32(c);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        carry = 0.0;
        for x in (0..blocks).step_by(4) {
            let (v0, v1, v2, v3) = (v[x], v[x + 1], v[x + 2], v[x + 3]);
            let (s1, s3) = (v0 + v1, v2 + v3);
            let s2 = v1 + v2;
            out[x + 1].write(carry + v0);
            out[x + 2].write(carry + s1);
            out[x + 3].write(carry + (s2 + v0));
            carry += s3 + s1;
            out[x + 4].write(carry);
        }
    }
    for x in blocks..n {
        carry += v[x];
        out[x + 1].write(carry);
    }
}

/// Sums of one run `[x0, x1)` of equal labels in one row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RunSum {
    pub label: i32,
    pub x0: u32,
    pub x1: u32,
    pub l: f32,
    pub a: f32,
    pub b: f32,
}

/// Appends the runs of one assigned row with their colour sums to `out`
/// (runs of label −1, outside a mask, skipped); `prefix` is the row's
/// running sums. A run within one [`SUM_BLOCK`] costs three f32
/// subtractions; one across blocks adds the bases' difference, in f64.
///
/// # Errors
/// [`crate::TravError::OutOfMemory`] when `out` cannot grow; it then holds
/// the runs appended before.
pub(super) fn row_sums(labels: &[i32], prefix: RowSums<'_>, out: &mut Vec<RunSum>) -> Result<()> {
    let RowSums { l: pl, a: pa, b: pb, base } = prefix;
    let mut grown = Ok(());
    for_each_run(labels, |x0, x1| {
        let k = labels[x0];
        if k >= 0 && grown.is_ok() {
            let (k0, k1) = (x0 / SUM_BLOCK, x1 / SUM_BLOCK);
            let (l, a, b) = if k0 == k1 {
                (pl[x1] - pl[x0], pa[x1] - pa[x0], pb[x1] - pb[x0])
            } else {
                let across = |c: usize, p: &[f32]| ((base[k1][c] - base[k0][c]) + (p[x1] as f64 - p[x0] as f64)) as f32;
                (across(0, pl), across(1, pa), across(2, pb))
            };
            grown = try_push("slic: runs of the assigned rows", out, RunSum { label: k, x0: x0 as u32, x1: x1 as u32, l, a, b });
        }
    });
    grown
}

/// Moves each centre to the mean of its pixels, adding the row sums in row
/// order (one fixed order: deterministic).
///
/// # Errors
/// [`crate::TravError::OutOfMemory`] when the sums (48 bytes a centre)
/// cannot be allocated.
pub(super) fn update_centers(centers: &mut [Center], row_runs: &[Vec<RunSum>]) -> Result<()> {
    // n, Σx, Σy, ΣL, Σa, Σb
    let mut acc = try_zeroed::<[f64; 6]>("slic: sums of the centres' pixels", centers.len())?;
    for (y, runs) in row_runs.iter().enumerate() {
        for r in runs {
            let e = &mut acc[r.label as usize];
            let n = (r.x1 - r.x0) as f64;
            e[0] += n;
            e[1] += (r.x0 + r.x1 - 1) as f64 * n * 0.5; // Σ x over the run, exact
            e[2] += y as f64 * n;
            e[3] += r.l as f64;
            e[4] += r.a as f64;
            e[5] += r.b as f64;
        }
    }
    for (c, e) in centers.iter_mut().zip(&acc) {
        if e[0] > 0.0 {
            let inv = 1.0 / e[0];
            *c = Center {
                l: (e[3] * inv) as f32,
                a: (e[4] * inv) as f32,
                b: (e[5] * inv) as f32,
                x: (e[1] * inv) as f32,
                y: (e[2] * inv) as f32,
            };
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scan against a plain one, and the portable block order against
    /// the SSE2 one.
    #[test]
    fn scan_matches_block_order_and_plain_sums() {
        let v: Vec<f32> = (0..23).map(|i| (i as f32 * 0.37).sin() * 50.0).collect();
        let mut raw = vec![MaybeUninit::new(f32::NAN); 24];
        scan(&v, &mut raw);
        // SAFETY: `scan` wrote all 24 entries (and they were initialised).
        let out: Vec<f32> = raw.iter().map(|u| unsafe { u.assume_init() }).collect();
        let mut plain = 0f64;
        assert_eq!(out[0], 0.0);
        for (x, &val) in v.iter().enumerate() {
            plain += val as f64;
            assert!((out[x + 1] as f64 - plain).abs() < 1e-3, "{x}");
        }
        // The documented order, written out for the first block.
        let (v0, v1, v2, v3) = (v[0], v[1], v[2], v[3]);
        assert_eq!(out[1..5], [v0, v0 + v1, (v1 + v2) + v0, (v2 + v3) + (v0 + v1)]);
        let c = out[4];
        let (u0, u1, u2, u3) = (v[4], v[5], v[6], v[7]);
        assert_eq!(out[5..9], [c + u0, c + (u0 + u1), c + ((u1 + u2) + u0), c + ((u2 + u3) + (u0 + u1))]);
    }

    #[test]
    fn run_sums_hand_worked() {
        let (w, h) = (8, 2);
        let lab = LabPlanes {
            l: (0..16).map(|i| (i % 8) as f32).collect(),
            a: vec![1.0; 16],
            b: vec![-2.0; 16],
            width: w,
            height: h,
        };
        let prefix = RowPrefix::new(&lab).unwrap();
        let labels = [3, 3, 3, -1, -1, 5, 3, 3];
        let mut out = Vec::new();
        row_sums(&labels, prefix.row(1), &mut out).unwrap();
        let want = vec![
            RunSum { label: 3, x0: 0, x1: 3, l: 3.0, a: 3.0, b: -6.0 },
            RunSum { label: 5, x0: 5, x1: 6, l: 5.0, a: 1.0, b: -2.0 },
            RunSum { label: 3, x0: 6, x1: 8, l: 13.0, a: 2.0, b: -4.0 },
        ];
        assert_eq!(out, want);
    }

    /// Long rows of Lab-like values: run sums from the running sums agree
    /// with direct f64 sums to well below a Lab unit per pixel, on rows of
    /// one block and of several (runs across their boundaries included).
    #[test]
    fn run_sums_are_accurate() {
        for (w, run) in [(1500, 37), (3 * SUM_BLOCK + 123, 37), (3 * SUM_BLOCK + 123, 5000), (2 * SUM_BLOCK, 4096)] {
            run_sums_within(w, run, if w < SUM_BLOCK { 0.05 } else { 0.1 });
        }
    }

    /// A million columns of one colour: every run's mean is that colour (to
    /// the f32 rounding of a 4096-column sum, 2e-3). With
    /// one f32 running sum over the row, 20-pixel runs came out between 72.0
    /// and 76.0 for L = 74.603.
    #[test]
    fn a_very_wide_constant_row_has_exact_run_means() {
        let w = 1_000_000;
        let lab = LabPlanes { l: vec![74.603; w], a: vec![-20.5; w], b: vec![33.25; w], width: w, height: 1 };
        let prefix = RowPrefix::new(&lab).unwrap();
        let labels: Vec<i32> = (0..w).map(|x| (x / 20) as i32).collect();
        let mut out = Vec::new();
        row_sums(&labels, prefix.row(0), &mut out).unwrap();
        assert_eq!(out.len(), w / 20);
        for r in &out {
            let n = (r.x1 - r.x0) as f32;
            assert!((r.l / n - 74.603).abs() < 5e-3 && (r.a / n + 20.5).abs() < 5e-3 && (r.b / n - 33.25).abs() < 5e-3,
                "{r:?}");
        }
    }

    fn run_sums_within(w: usize, run: usize, tolerance: f64) {
        let h = 3;
        let mut s = 11u32;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s
        };
        let mut plane = |lo: f32, hi: f32| -> Vec<f32> {
            (0..w * h).map(|_| lo + (hi - lo) * ((rnd() >> 8) as f32 / (1 << 24) as f32)).collect()
        };
        let lab =
            LabPlanes { l: plane(0.0, 100.0), a: plane(-90.0, 100.0), b: plane(-110.0, 95.0), width: w, height: h };
        let prefix = RowPrefix::new(&lab).unwrap();
        let labels: Vec<i32> = (0..w).map(|x| ((x / run) % 5) as i32).collect();
        let mut out = Vec::new();
        row_sums(&labels, prefix.row(2), &mut out).unwrap();
        assert_eq!(out.len(), w.div_ceil(run));
        for r in &out {
            let direct =
                |p: &[f32]| p[2 * w + r.x0 as usize..2 * w + r.x1 as usize].iter().map(|&v| v as f64).sum::<f64>();
            for (got, want) in [(r.l, direct(&lab.l)), (r.a, direct(&lab.a)), (r.b, direct(&lab.b))] {
                let scale = (r.x1 - r.x0) as f64 / 37.0; // the error grows with the run's sum
                assert!((got as f64 - want).abs() < tolerance * scale.max(1.0), "w {w}, run {r:?}: {got} vs {want}");
            }
        }
    }
}
