//! The six descriptive features of the generative traversability model
//! (Sapienza & Camilleri, Table 1): histograms of hue, saturation, an
//! illumination-invariant colour channel, gradient magnitude, gradient
//! orientation and local binary patterns, for every superpixel and for the
//! safe window, computed in one sweep over the image.
//!
//! # Definitions
//!
//! Every channel is first quantised per pixel ([`PixelBins`]); a histogram
//! counts the bins of its pixels and is L1-normalised by its user
//! ([`Histograms::normalized_into`]). Scales are OpenCV's 8-bit ones (0–255).
//!
//! | cue | bins | per-pixel bin |
//! |---|---|---|
//! | hue | 32 | `floor(32 H / 360°)`, counted only where `S ≥ 5` and `V ≥ 10` (hue is undefined on grey pixels; the authors' rule) |
//! | saturation | 32 | `S >> 3`, `S = round(255 (max − min) / max)` |
//! | illumination | 32 | `I = (Cb + Cr + 2 (a* + 128)) / 4` (BT.601 full-range Cb, Cr; CIELAB a* as 8-bit OpenCV stores it), min–max scaled over the image: `min(floor(32 (I − I_min) / (I_max − I_min)), 31)`, 0 for a constant image |
//! | gradient magnitude | 32 | `M = |Gx| + |Gy|` of the 3×3 Scharr filter on `S` (edge pixels replicated), min–max scaled over the image like `I` (in exact integers) |
//! | gradient orientation | 9 | `floor(θ / 40°)`, `θ = atan2(Gy, Gx)` in [0°, 360°) (x to the right, y down the rows); a pixel with `M = 0` has no direction and adds 1/9 to every bin |
//! | LBP | 32 | `code >> 3`: 8 neighbours of the luma (edge pixels replicated), bit `k` set when centre ≥ neighbour `k` (the authors' convention), `k` = 0…7 from the top-left neighbour clockwise (top-left, top, top-right, right, bottom-right, bottom, bottom-left, left); the 256 codes folded into 32 bins of 8 consecutive codes |
//!
//! The authors normalise and invert the magnitude; inverting only reverses
//! the order of the bins, which leaves every histogram comparison unchanged,
//! so it is left out. A histogram with no counted pixel (a grey superpixel's
//! hue, a flat superpixel's orientation) is defined as the uniform
//! distribution: it carries no information about the surface.
//!
//! Pixels whose label is negative belong to no superpixel: they are counted
//! in no superpixel histogram (but in the safe window's, if inside it).

use rayon::prelude::*;

use crate::color::{lab_a, lab_a_row};
#[cfg(test)]
use crate::color::{hsv_saturation_u8, hsv_value, hue_bin, luma_u8};
use crate::error::{Result, TravError};
use crate::fallible::{try_resize, try_zeroed};
use crate::image::ImageU8;
use crate::safe_window::Rect;

/// Number of descriptive features (Table 1).
pub const N_CUES: usize = 6;
/// Bins of all six histograms together.
pub const TOTAL_BINS: usize = 169;
/// Per-pixel bin value of a pixel that a histogram does not count.
pub const NOT_COUNTED: u8 = u8::MAX;
/// Hue is counted only where the 8-bit saturation is at least this…
pub const HUE_MIN_SATURATION: u8 = 5;
/// …and the 8-bit value at least this.
pub const HUE_MIN_VALUE: u8 = 10;

/// The descriptive features of Table 1, in the paper's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Cue {
    /// Hue of HSV (32 bins).
    Hue = 0,
    /// Saturation of HSV (32 bins).
    Saturation = 1,
    /// The illumination-invariant channel (Cb + Cr + 2a)/4 (32 bins).
    Illumination = 2,
    /// Scharr gradient magnitude of the saturation (32 bins).
    GradientMagnitude = 3,
    /// Scharr gradient orientation over the full circle (9 bins).
    GradientOrientation = 4,
    /// Local binary patterns of the luma (32 bins).
    Lbp = 5,
}

impl Cue {
    /// All six, in the paper's order (the columns of the cue matrix).
    pub const ALL: [Cue; N_CUES] =
        [Cue::Hue, Cue::Saturation, Cue::Illumination, Cue::GradientMagnitude, Cue::GradientOrientation, Cue::Lbp];

    /// Position in [`Cue::ALL`].
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Number of histogram bins.
    #[inline]
    pub const fn bins(self) -> usize {
        match self {
            Cue::GradientOrientation => 9,
            _ => 32,
        }
    }

    /// First bin of this cue in the concatenated [`TOTAL_BINS`] layout.
    #[inline]
    pub const fn offset(self) -> usize {
        [0, 32, 64, 96, 128, 137][self as usize]
    }

    /// The name used by the Python API.
    pub const fn name(self) -> &'static str {
        match self {
            Cue::Hue => "hue",
            Cue::Saturation => "saturation",
            Cue::Illumination => "illumination",
            Cue::GradientMagnitude => "gradient_magnitude",
            Cue::GradientOrientation => "gradient_orientation",
            Cue::Lbp => "lbp",
        }
    }

    /// The cue called `name` (see [`Cue::name`]).
    pub fn from_name(name: &str) -> Option<Cue> {
        Cue::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// Rows per block of the per-pixel passes.
const ROW_BLOCK: usize = 16;

/// Blocks of [`ROW_BLOCK`] rows of width `w` that one parallel task takes
/// at least ([`crate::MIN_TASK_PIXELS`] pixels).
fn blocks_per_task(w: usize) -> usize {
    crate::MIN_TASK_PIXELS.div_ceil(ROW_BLOCK * w.max(1))
}

/// Per-pixel bins of the six channels of an image, with the working planes
/// they are computed from. Keep one per video stream: after the first frame
/// of a size, [`PixelBins::compute`] allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct PixelBins {
    width: usize,
    height: usize,
    bins: [Vec<u8>; N_CUES],
    saturation: Vec<u8>,
    luma: Vec<u8>,
    illumination: Vec<f32>,
    magnitude: Vec<u16>,
    illumination_range: (f32, f32),
    magnitude_range: (u16, u16),
    /// Bin of each gradient magnitude up to the frame's maximum.
    magnitude_bins: Vec<u8>,
}

impl PixelBins {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// Image width of the last [`PixelBins::compute`].
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height of the last [`PixelBins::compute`].
    pub fn height(&self) -> usize {
        self.height
    }

    /// The row-major per-pixel bins of `cue` ([`NOT_COUNTED`] where the
    /// histogram skips the pixel).
    pub fn plane(&self, cue: Cue) -> &[u8] {
        &self.bins[cue.index()]
    }

    /// `(I_min, I_max)` of the illumination-invariant channel.
    pub fn illumination_range(&self) -> (f32, f32) {
        self.illumination_range
    }

    /// `(M_min, M_max)` of the gradient magnitude `|Gx| + |Gy|`.
    pub fn magnitude_range(&self) -> (u16, u16) {
        self.magnitude_range
    }

    /// Quantises every channel of `image` (RGB, or grey read as R = G = B).
    ///
    /// # Errors
    /// [`TravError::OutOfMemory`] when the planes (14 bytes a pixel) cannot
    /// be allocated; the workspace then holds no frame (size 0 × 0) until
    /// the next `compute`.
    pub fn compute(&mut self, image: ImageU8<'_>) -> Result<()> {
        let (w, h) = (image.width(), image.height());
        let n = w * h;
        (self.width, self.height) = (0, 0);
        const WHAT: &str = "descriptors: the per-pixel bins";
        for b in self.bins.iter_mut() {
            try_resize(WHAT, b, n, 0)?;
        }
        try_resize(WHAT, &mut self.saturation, n, 0)?;
        try_resize(WHAT, &mut self.luma, n, 0)?;
        try_resize(WHAT, &mut self.illumination, n, 0.0)?;
        try_resize(WHAT, &mut self.magnitude, n, 0)?;
        (self.width, self.height) = (w, h);
        self.colour_pass(image);
        self.illumination_range = min_max_f32(&self.illumination);
        if let Err(e) = self.texture_pass() {
            (self.width, self.height) = (0, 0);
            return Err(e);
        }
        self.magnitude_range = min_max_u16(&self.magnitude);
        self.scale_pass();
        Ok(())
    }

    /// Hue, saturation, luma and the raw illumination channel.
    #[inline(never)]
    fn colour_pass(&mut self, image: ImageU8<'_>) {
        let w = self.width;
        let data = image.data();
        let ch = image.channels();
        let [hue, sat_bins, ..] = &mut self.bins;
        hue.par_chunks_mut(ROW_BLOCK * w)
            .zip(sat_bins.par_chunks_mut(ROW_BLOCK * w))
            .zip(self.saturation.par_chunks_mut(ROW_BLOCK * w))
            .zip(self.luma.par_chunks_mut(ROW_BLOCK * w))
            .zip(self.illumination.par_chunks_mut(ROW_BLOCK * w))
            .enumerate()
            .with_min_len(blocks_per_task(w))
            .for_each(|(blk, ((((hue, sb), sat), luma), ill))| {
                let start = blk * ROW_BLOCK * w;
                let px = &data[start * ch..(start + hue.len()) * ch];
                // a* first, then everything else; both vectorised.
                lab_a_row(px, ch, ill);
                colour_row(px, ch, hue, sb, sat, luma, ill);
            });
    }

    /// Scharr gradient of the saturation (magnitude, orientation bin) and
    /// LBP of the luma, edge pixels replicated.
    #[inline(never)]
    fn texture_pass(&mut self) -> Result<()> {
        let (w, h) = (self.width, self.height);
        let sat = &self.saturation;
        let luma = &self.luma;
        let [_, _, _, _, ori, lbp] = &mut self.bins;
        self.magnitude
            .par_chunks_mut(ROW_BLOCK * w)
            .zip(ori.par_chunks_mut(ROW_BLOCK * w))
            .zip(lbp.par_chunks_mut(ROW_BLOCK * w))
            .enumerate()
            .with_min_len(blocks_per_task(w))
            .try_for_each(|(blk, ((mag, ori), lbp))| {
                // Rows padded by one replicated pixel on each side.
                const WHAT: &str = "descriptors: the rows of the gradient";
                let mut pad = try_zeroed::<u8>(WHAT, 6 * (w + 2))?;
                let mut gx = try_zeroed::<i16>(WHAT, w)?;
                let mut gy = try_zeroed::<i16>(WHAT, w)?;
                for (r, ((mag, ori), lbp)) in mag.chunks_mut(w).zip(ori.chunks_mut(w)).zip(lbp.chunks_mut(w)).enumerate() {
                    let y = blk * ROW_BLOCK + r;
                    let rows = [y.saturating_sub(1), y, (y + 1).min(h - 1)];
                    let (sp, lp) = pad.split_at_mut(3 * (w + 2));
                    for (k, &yy) in rows.iter().enumerate() {
                        pad_row(&sat[yy * w..][..w], &mut sp[k * (w + 2)..][..w + 2]);
                        pad_row(&luma[yy * w..][..w], &mut lp[k * (w + 2)..][..w + 2]);
                    }
                    let (s0, s1, s2) = (&sp[..w + 2], &sp[w + 2..2 * (w + 2)], &sp[2 * (w + 2)..]);
                    scharr_row(s0, s1, s2, &mut gx, &mut gy);
                    for ((m, &x), &y) in mag.iter_mut().zip(&gx).zip(&gy) {
                        *m = x.unsigned_abs() + y.unsigned_abs();
                    }
                    orientation_row(&gx, &gy, ori);
                    let (l0, l1, l2) = (&lp[..w + 2], &lp[w + 2..2 * (w + 2)], &lp[2 * (w + 2)..]);
                    lbp_row(l0, l1, l2, lbp);
                }
                Ok(())
            })
    }

    /// Min–max scaling of the illumination channel and the magnitude.
    #[inline(never)]
    fn scale_pass(&mut self) {
        let w = self.width;
        let (ilo, ihi) = self.illumination_range;
        let iscale = if ihi > ilo { 32.0 / (ihi - ilo) as f64 } else { 0.0 };
        let (mlo, mhi) = (self.magnitude_range.0 as u64, self.magnitude_range.1 as u64);
        // floor(32 (M − lo) / (hi − lo)) by an exact reciprocal:
        // numerator · divisor ≤ 32 · 8160² < 2³².
        let recip = if mhi > mlo { (1u64 << 32).div_ceil(mhi - mlo) } else { 0 };
        // The magnitude's bin of every possible value, |G| <= 8160.
        let mag_bin = &mut self.magnitude_bins;
        mag_bin.clear();
        mag_bin.extend((0..=self.magnitude_range.1 as u64).map(|m| ((((32 * m.saturating_sub(mlo)) * recip) >> 32).min(31)) as u8));
        let mag_bin = &self.magnitude_bins[..];
        let [_, _, ill_bins, mag_bins, ..] = &mut self.bins;
        ill_bins
            .par_chunks_mut(ROW_BLOCK * w)
            .zip(mag_bins.par_chunks_mut(ROW_BLOCK * w))
            .zip(self.illumination.par_chunks(ROW_BLOCK * w))
            .zip(self.magnitude.par_chunks(ROW_BLOCK * w))
            .with_min_len(blocks_per_task(w))
            .for_each(|(((ib, mb), ill), mag)| {
                for (o, &v) in ib.iter_mut().zip(ill) {
                    *o = (((v - ilo) as f64 * iscale) as u32).min(31) as u8;
                }
                for (o, &m) in mb.iter_mut().zip(mag) {
                    // m <= the range's maximum, the table's last index.
                    *o = mag_bin[m as usize];
                }
            });
    }
}

/// The colour channels of one pixel: `(hue bin, saturation bin,
/// saturation, luma, illumination)`, the last from the pixel's a*. The
/// reference for [`colour_row`], which computes the same values for rows.
#[cfg(test)]
fn colour_pixel(r: u8, g: u8, b: u8, a: f32) -> (u8, u8, u8, u8, f32) {
    let s = hsv_saturation_u8(r, g, b);
    let hue = if s >= HUE_MIN_SATURATION && hsv_value(r, g, b) >= HUE_MIN_VALUE {
        hue_bin(r, g, b, 32).map_or(NOT_COUNTED, |v| v as u8)
    } else {
        NOT_COUNTED
    };
    (hue, s >> 3, s, luma_u8(r, g, b), illumination_from_a(r as i32, g as i32, b as i32, a))
}

/// Pixels per chunk of [`colour_row`].
const COLOUR_CHUNK: usize = 64;

crate::simd::multiversion! {
/// The colour channels of a row of pixels (`channels` 3, or 1 for grey read
/// as R = G = B), as [`colour_pixel`] gives them for each: hue bin,
/// saturation bin, saturation, luma, and the illumination channel from the
/// a* that `ill` holds on entry.
///
/// Written without branches or tables so that it vectorises. The integer
/// divisions are done in `f32`, which is exact here: each numerator is an
/// integer below 2²⁴ (so exact in `f32`), the correctly rounded quotient is
/// off by at most 2⁻²⁴ of a value below 256, and a quotient that is not an
/// integer lies at least 1/1530 (the largest divisor's reciprocal) below the
/// next one, so the floor never changes. Tested against [`colour_pixel`] on
/// all 2²⁴ RGB values and on grey rows, with both instruction sets.
fn colour_row(px: &[u8], channels: usize, hue: &mut [u8], sb: &mut [u8], sat: &mut [u8], luma: &mut [u8], ill: &mut [f32]) {
    const N: usize = COLOUR_CHUNK;
    let n_px = hue.len();
    let mut start = 0;
    while start < n_px {
        let n = N.min(n_px - start);
        let (mut r, mut g, mut b) = ([0i32; N], [0i32; N], [0i32; N]);
        if channels == 3 {
            for (i, p) in px[3 * start..3 * (start + n)].chunks_exact(3).enumerate() {
                (r[i], g[i], b[i]) = (p[0] as i32, p[1] as i32, p[2] as i32);
            }
        } else {
            for (i, &v) in px[start..start + n].iter().enumerate() {
                (r[i], g[i], b[i]) = (v as i32, v as i32, v as i32);
            }
        }
        let mut a = [0f32; N];
        a[..n].copy_from_slice(&ill[start..start + n]);
        let (mut h_out, mut s_out, mut l_out, mut i_out) = ([0u8; N], [0u8; N], [0u8; N], [0f32; N]);
        for i in 0..N {
            let (ri, gi, bi) = (r[i], g[i], b[i]);
            let v = ri.max(gi).max(bi);
            let d = v - ri.min(gi).min(bi);
            // Saturation round(255 d / v), halves up; 0 for black.
            let s = ((255 * d + v / 2) as f32 / v.max(1) as f32) as i32;
            let s = if v == 0 { 0 } else { s };
            // Hue in units of 60°, times d, in [0, 6d): the channel that is
            // the maximum decides (red first, then green).
            let t = gi - bi;
            let num_r = if t < 0 { t + 6 * d } else { t };
            let num = if v == ri { num_r } else if v == gi { 2 * d + (bi - ri) } else { 4 * d + (ri - gi) };
            let h = ((32 * num) as f32 / (6 * d).max(1) as f32) as i32;
            let counted = d > 0 && s >= HUE_MIN_SATURATION as i32 && v >= HUE_MIN_VALUE as i32;
            h_out[i] = if counted { h as u8 } else { NOT_COUNTED };
            s_out[i] = s as u8;
            l_out[i] = ((299 * ri + 587 * gi + 114 * bi + 500) as f32 / 1000.0) as i32 as u8;
            i_out[i] = illumination_from_a(ri, gi, bi, a[i]);
        }
        hue[start..start + n].copy_from_slice(&h_out[..n]);
        for (o, &s) in sb[start..start + n].iter_mut().zip(&s_out[..n]) {
            *o = s >> 3;
        }
        sat[start..start + n].copy_from_slice(&s_out[..n]);
        luma[start..start + n].copy_from_slice(&l_out[..n]);
        ill[start..start + n].copy_from_slice(&i_out[..n]);
        start += n;
    }
}
}

/// Copies `src` into `dst` (`src.len() + 2` long) with the edge pixels
/// replicated once on each side.
#[inline]
fn pad_row(src: &[u8], dst: &mut [u8]) {
    let w = src.len();
    dst[1..=w].copy_from_slice(src);
    dst[0] = src[0];
    dst[w + 1] = src[w - 1];
}

/// The 3×3 Scharr derivatives of one row from its padded neighbourhood
/// (`Gx`: right minus left, `Gy`: below minus above; |G| ≤ 4080 fits i16).
#[inline]
fn scharr_row(s0: &[u8], s1: &[u8], s2: &[u8], gx: &mut [i16], gy: &mut [i16]) {
    let w = gx.len();
    for x in 0..w {
        let (a0, b0, c0) = (s0[x] as i16, s0[x + 1] as i16, s0[x + 2] as i16);
        let (a1, c1) = (s1[x] as i16, s1[x + 2] as i16);
        let (a2, b2, c2) = (s2[x] as i16, s2[x + 1] as i16, s2[x + 2] as i16);
        gx[x] = 3 * (c0 - a0) + 10 * (c1 - a1) + 3 * (c2 - a2);
        gy[x] = 3 * (a2 - a0) + 10 * (b2 - b0) + 3 * (c2 - c0);
    }
}

/// LBP bins (`code >> 3`) of one row from its padded neighbourhood: bit `k`
/// set when the centre is ≥ neighbour `k`, neighbours from the top-left
/// clockwise.
#[inline]
fn lbp_row(l0: &[u8], l1: &[u8], l2: &[u8], out: &mut [u8]) {
    let w = out.len();
    for x in 0..w {
        let c = l1[x + 1];
        let nb = [l0[x], l0[x + 1], l0[x + 2], l1[x + 2], l2[x + 2], l2[x + 1], l2[x], l1[x]];
        let mut code = 0u8;
        for (k, &v) in nb.iter().enumerate() {
            code |= ((c >= v) as u8) << k;
        }
        out[x] = code >> 3;
    }
}

/// The illumination-invariant channel `(Cb + Cr + 2 (a* + 128)) / 4`
/// (Katramados et al.'s weighting, as the authors combine it): BT.601
/// full-range Cb and Cr on the 0–255 scale and CIELAB a* offset by 128 as in
/// OpenCV's 8-bit Lab. Exactly 128 for grey pixels.
#[inline]
pub fn illumination_invariant(r: u8, g: u8, b: u8) -> f32 {
    illumination_from_a(r as i32, g as i32, b as i32, lab_a(r, g, b))
}

/// [`illumination_invariant`] given the pixel's a* (channels as `i32`, so
/// that [`colour_row`] vectorises it).
#[inline(always)]
fn illumination_from_a(r: i32, g: i32, b: i32, a: f32) -> f32 {
    // Cb + Cr = 256 + 0.331264 R − 0.749952 G + 0.418688 B; the integer
    // numerator keeps grey pixels (whose coefficients cancel) exact.
    let chroma = (331_264 * r - 749_952 * g + 418_688 * b) as f32 * 1e-6;
    128.0 + 0.25 * chroma + 0.5 * a
}

/// Unit vectors of the sector boundaries 40°, 80°, 120°, 160° (cos, sin).
const UPPER: [(f64, f64); 4] = [
    (0.766_044_443_118_978_1, 0.642_787_609_686_539_3),
    (0.173_648_177_666_930_4, 0.984_807_753_012_208),
    (-0.5, 0.866_025_403_784_438_7),
    (-0.939_692_620_785_908_4, 0.342_020_143_325_668_7),
];

/// Bin `floor(θ / 40°)` of the direction `θ = atan2(gy, gx)` in [0°, 360°),
/// or [`NOT_COUNTED`] for a zero gradient.
///
/// Decided by the signs of cross products with the sector boundaries, which
/// is exact for integer gradients: no lattice point lies on a boundary
/// other than 0° and 180°, which are inside bins 0 and 4.
#[inline]
pub fn orientation_bin(gx: i32, gy: i32) -> u8 {
    if gx == 0 && gy == 0 {
        return NOT_COUNTED;
    }
    // θ in [0°, 180°] (gy ≥ 0): count the boundaries 40…160° below θ. For
    // gy < 0 rotate by 180° (θ − 180° in (0°, 180°)) and count 200…320°,
    // i.e. 20…140° after the rotation, from bin 4 (160°–200°).
    let lower = gy < 0;
    let (x, y) = if lower { (-gx as f64, -gy as f64) } else { (gx as f64, gy as f64) };
    let b = if lower { &LOWER_ROTATED } else { &UPPER };
    let mut k = 4 * lower as u8;
    for &(c, s) in b.iter() {
        k += (c * y - s * x >= 0.0) as u8;
    }
    k
}

/// Pixels per chunk of [`orientation_row`].
const ORIENTATION_CHUNK: usize = 32;

crate::simd::multiversion! {
/// [`orientation_bin`] of each `(gx, gy)` of a row, into `out`: the same
/// `f64` cross products and comparisons, with selects in place of its
/// branches so that they vectorise (tested equal on every gradient up to
/// ±300 and on random ones).
fn orientation_row(gx: &[i16], gy: &[i16], out: &mut [u8]) {
    const N: usize = ORIENTATION_CHUNK;
    for ((gx, gy), out) in gx.chunks(N).zip(gy.chunks(N)).zip(out.chunks_mut(N)) {
        let n = out.len();
        let (mut x, mut y) = ([0i32; N], [0i32; N]);
        for i in 0..n {
            (x[i], y[i]) = (gx[i] as i32, gy[i] as i32);
        }
        let mut bins = [0u8; N];
        for i in 0..N {
            let lower = y[i] < 0;
            let (xf, yf) = if lower { (-x[i] as f64, -y[i] as f64) } else { (x[i] as f64, y[i] as f64) };
            let mut k = 4 * lower as u8;
            for j in 0..4 {
                let (c, s) = if lower { LOWER_ROTATED[j] } else { UPPER[j] };
                k += (c * yf - s * xf >= 0.0) as u8;
            }
            bins[i] = if x[i] == 0 && y[i] == 0 { NOT_COUNTED } else { k };
        }
        out.copy_from_slice(&bins[..n]);
    }
}
}

/// Boundaries 200°, 240°, 280°, 320° rotated by −180°: 20°, 60°, 100°, 140°.
const LOWER_ROTATED: [(f64, f64); 4] = [
    (0.939_692_620_785_908_4, 0.342_020_143_325_668_7),
    (0.5, 0.866_025_403_784_438_7),
    (-0.173_648_177_666_930_4, 0.984_807_753_012_208),
    (-0.766_044_443_118_978_1, 0.642_787_609_686_539_3),
];

/// Values per chunk of the min–max reductions. A task takes at least
/// [`crate::MIN_TASK_PIXELS`] values (four chunks), so that small frames
/// stay on the calling thread: a split wakes the pool, which costs more
/// than the work.
const MIN_MAX_CHUNK: usize = 1 << 14;

fn min_max_f32(v: &[f32]) -> (f32, f32) {
    v.par_chunks(MIN_MAX_CHUNK)
        .with_min_len(crate::MIN_TASK_PIXELS.div_ceil(MIN_MAX_CHUNK))
        .map(|c| c.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &x| (lo.min(x), hi.max(x))))
        .reduce(|| (f32::INFINITY, f32::NEG_INFINITY), |a, b| (a.0.min(b.0), a.1.max(b.1)))
}

fn min_max_u16(v: &[u16]) -> (u16, u16) {
    v.par_chunks(MIN_MAX_CHUNK)
        .with_min_len(crate::MIN_TASK_PIXELS.div_ceil(MIN_MAX_CHUNK))
        .map(|c| c.iter().fold((u16::MAX, 0), |(lo, hi), &x| (lo.min(x), hi.max(x))))
        .reduce(|| (u16::MAX, 0), |a, b| (a.0.min(b.0), a.1.max(b.1)))
}

/// The six histograms (as counts) of every superpixel and of the safe
/// window, with each superpixel's size and row statistics. Reusable.
#[derive(Debug, Clone, Default)]
pub struct Histograms {
    n_regions: usize,
    height: usize,
    window: Vec<u32>,
    window_area: u64,
    window_inside: Vec<u32>,
    total: Partial,
    partial: Vec<Partial>,
}

/// Bins per region in [`Partial`]: the [`TOTAL_BINS`] plus one slot that
/// collects the pixels a histogram does not count (so counting needs no
/// branch).
const STRIDE: usize = TOTAL_BINS + 1;

/// For each cue, the slot of each per-pixel bin value within a region's
/// block of [`STRIDE`] counts.
fn slots() -> &'static [[u16; 256]; N_CUES] {
    const _: () = assert!(TOTAL_BINS < STRIDE);
    static SLOTS: std::sync::OnceLock<[[u16; 256]; N_CUES]> = std::sync::OnceLock::new();
    SLOTS.get_or_init(|| {
        let mut t = [[TOTAL_BINS as u16; 256]; N_CUES];
        for cue in Cue::ALL {
            for (b, slot) in t[cue.index()].iter_mut().enumerate().take(cue.bins()) {
                *slot = (cue.offset() + b) as u16;
            }
        }
        t
    })
}

/// Counts of a band of rows.
#[derive(Debug, Clone, Default)]
struct Partial {
    /// `n · STRIDE` bin counts.
    bins: Vec<u32>,
    /// Pixels per region.
    sizes: Vec<u32>,
    /// Sum over each region's pixels of the row measured from the bottom.
    row_sums: Vec<u64>,
}

impl Partial {
    fn reset(&mut self, n: usize) -> Result<()> {
        const WHAT: &str = "histograms: the counts of the superpixels";
        self.bins.clear();
        try_resize(WHAT, &mut self.bins, n.saturating_mul(STRIDE), 0)?;
        self.sizes.clear();
        try_resize(WHAT, &mut self.sizes, n, 0)?;
        self.row_sums.clear();
        try_resize(WHAT, &mut self.row_sums, n, 0)?;
        Ok(())
    }

    /// Counts rows `rows`; returns the first label `>= n`, if any.
    fn count_rows(&mut self, planes: &[&[u8]; N_CUES], labels: &[i32], w: usize, h: usize, rows: std::ops::Range<usize>) -> Option<i32> {
        let n = self.sizes.len();
        let t = slots();
        for y in rows {
            let from_bottom = (h - 1 - y) as u64;
            let r = y * w..(y + 1) * w;
            let p: [&[u8]; N_CUES] = std::array::from_fn(|j| &planes[j][r.clone()]);
            for (x, &l) in labels[r.clone()].iter().enumerate() {
                if l < 0 {
                    continue;
                }
                let k = l as usize;
                if k >= n {
                    return Some(l);
                }
                let block = &mut self.bins[k * STRIDE..(k + 1) * STRIDE];
                for (j, plane) in p.iter().enumerate() {
                    let slot = t[j][plane[x] as usize] as usize;
                    // SAFETY: every slot of `slots()` is at most TOTAL_BINS
                    // < STRIDE = block.len().
                    unsafe { *block.get_unchecked_mut(slot) += 1 };
                }
                self.sizes[k] += 1;
                self.row_sums[k] += from_bottom;
            }
        }
        None
    }

    fn add(&mut self, other: &Partial) {
        for (a, b) in self.bins.iter_mut().zip(&other.bins) {
            *a += b;
        }
        for (a, b) in self.sizes.iter_mut().zip(&other.sizes) {
            *a += b;
        }
        for (a, b) in self.row_sums.iter_mut().zip(&other.row_sums) {
            *a += b;
        }
    }
}


impl Histograms {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts the bins of `bins` per superpixel of `labels` (row-major, one
    /// label per pixel: a negative label means "no superpixel", any other
    /// must be `< n_regions`) and inside `window`.
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] when `labels` does not match the image;
    /// [`TravError::InvalidData`] for a label `>= n_regions` or more regions
    /// than pixels;
    /// [`TravError::InvalidParameter`] for a window outside the image;
    /// [`TravError::OutOfMemory`] when the counts (about 700 bytes a region,
    /// per thread) cannot be allocated.
    pub fn accumulate(&mut self, bins: &PixelBins, labels: &[i32], n_regions: usize, window: &Rect) -> Result<()> {
        let (w, h) = (bins.width(), bins.height());
        if labels.len() != w * h || w * h == 0 {
            return Err(TravError::shape("labels", format!("{h}x{w} labels, one per pixel"), format!("{} values", labels.len())));
        }
        window.validate(h, w)?;
        if n_regions > w * h {
            return Err(TravError::data("labels", format!("expected labels below the number of pixels ({}), got {} regions", w * h, n_regions)));
        }
        self.n_regions = n_regions;
        self.height = h;
        let planes: [&[u8]; N_CUES] = std::array::from_fn(|j| bins.plane(Cue::ALL[j]));

        let bands = if w * h >= crate::MIN_TASK_PIXELS { rayon::current_num_threads().clamp(1, h) } else { 1 };
        let rows_per = h.div_ceil(bands);
        let bad = if bands == 1 {
            self.total.reset(n_regions)?;
            self.total.count_rows(&planes, labels, w, h, 0..h)
        } else {
            self.partial.resize_with(bands, Partial::default);
            let bad = self
                .partial
                .par_iter_mut()
                .enumerate()
                .map(|(t, acc)| {
                    acc.reset(n_regions)?;
                    Ok(acc.count_rows(&planes, labels, w, h, (t * rows_per).min(h)..((t + 1) * rows_per).min(h)))
                })
                .try_reduce(|| None, |a, b| Ok(a.or(b)))?;
            // Integer sums in band order: exact whatever the thread count.
            self.total.reset(n_regions)?;
            for p in &self.partial {
                self.total.add(p);
            }
            bad
        };
        if let Some(l) = bad {
            return Err(TravError::data("labels", format!("label {l} is not below the number of regions {n_regions}")));
        }
        self.window.clear();
        self.window.resize(TOTAL_BINS, 0);
        self.window_area = window.area() as u64;
        self.window_inside.clear();
        try_resize("histograms: the superpixels' overlap with the safe window", &mut self.window_inside, n_regions, 0)?;
        for y in window.y..window.y + window.height {
            for i in y * w + window.x..y * w + window.x + window.width {
                for (j, cue) in Cue::ALL.iter().enumerate() {
                    let b = planes[j][i];
                    if b != NOT_COUNTED {
                        self.window[cue.offset() + b as usize] += 1;
                    }
                }
                if labels[i] >= 0 {
                    self.window_inside[labels[i] as usize] += 1;
                }
            }
        }
        Ok(())
    }

    /// Number of regions of the last accumulation.
    pub fn n_regions(&self) -> usize {
        self.n_regions
    }

    /// The histogram of `cue` in region `k` (or the safe window for
    /// `None`) as integer weights whose L1-normalisation is the histogram of
    /// the module documentation: the counts, except for orientation, where
    /// each directed pixel weighs 9 and each direction-less one adds 1 to
    /// every bin. Written into `out[..cue.bins()]`; returns the total.
    pub fn weights_into(&self, k: Option<usize>, cue: Cue, out: &mut [u64]) -> u64 {
        let (counts, pixels) = match k {
            Some(k) => (self.region(k, cue), self.total.sizes[k] as u64),
            None => (self.window(cue), self.window_area),
        };
        let out = &mut out[..cue.bins()];
        if cue == Cue::GradientOrientation {
            let directed: u64 = counts.iter().map(|&c| c as u64).sum();
            let flat = pixels - directed;
            for (o, &c) in out.iter_mut().zip(counts) {
                *o = 9 * c as u64 + flat;
            }
            9 * pixels
        } else {
            for (o, &c) in out.iter_mut().zip(counts) {
                *o = c as u64;
            }
            counts.iter().map(|&c| c as u64).sum()
        }
    }

    /// The L1-normalised histogram of `cue` in region `k` (or the safe
    /// window for `None`) into `out[..cue.bins()]`; uniform when empty.
    pub fn normalized_into(&self, k: Option<usize>, cue: Cue, out: &mut [f64]) {
        let mut w = [0u64; 32];
        let total = self.weights_into(k, cue, &mut w);
        let out = &mut out[..cue.bins()];
        if total == 0 {
            out.fill(1.0 / cue.bins() as f64);
        } else {
            let inv = 1.0 / total as f64;
            for (o, &c) in out.iter_mut().zip(&w) {
                *o = c as f64 * inv;
            }
        }
    }

    /// The counts of `cue` in region `k` (pixels it counts; see
    /// [`Histograms::weights_into`] for the histogram).
    pub fn region(&self, k: usize, cue: Cue) -> &[u32] {
        &self.total.bins[k * STRIDE + cue.offset()..][..cue.bins()]
    }

    /// The counts of `cue` in the safe window.
    pub fn window(&self, cue: Cue) -> &[u32] {
        &self.window[cue.offset()..][..cue.bins()]
    }

    /// Pixels of each region.
    pub fn sizes(&self) -> &[u32] {
        &self.total.sizes
    }

    /// Pixels of each region inside the safe window.
    pub fn window_overlap(&self) -> &[u32] {
        &self.window_inside
    }

    /// Mean row of region `k` measured from the bottom of the image (`C` of
    /// eq. 3–4: 0 for the bottom row); 0 for an empty region.
    pub fn mean_row_from_bottom(&self, k: usize) -> f64 {
        match self.total.sizes[k] {
            0 => 0.0,
            s => self.total.row_sums[k] as f64 / s as f64,
        }
    }

    /// Image height of the last accumulation.
    pub fn height(&self) -> usize {
        self.height
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_row_is_orientation_bin() {
        let mut rng = 99u64;
        let mut pairs: Vec<(i16, i16)> = (-300..=300).flat_map(|x| (-300..=300).map(move |y| (x, y))).collect();
        for _ in 0..200_000 {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            pairs.push((((rng >> 33) % 8161) as i16 - 4080, ((rng >> 13) % 8161) as i16 - 4080));
        }
        for portable in [false, true] {
            crate::simd::force_portable(portable);
            for row in pairs.chunks(1000) {
                let (gx, gy): (Vec<i16>, Vec<i16>) = row.iter().copied().unzip();
                let mut out = vec![0u8; row.len()];
                orientation_row(&gx, &gy, &mut out);
                for ((&x, &y), &o) in gx.iter().zip(&gy).zip(&out) {
                    assert_eq!(o, orientation_bin(x as i32, y as i32), "({x}, {y})");
                }
            }
        }
        crate::simd::force_portable(false);
    }

    /// `colour_row` against the per-pixel reference on every 8-bit RGB
    /// value (each row a run of blue levels, with a* values of both signs),
    /// in colour and grey, with both instruction sets.
    #[test]
    fn colour_row_is_colour_pixel_on_every_rgb_value() {
        for portable in [false, true] {
            crate::simd::force_portable(portable);
            let mut px = vec![0u8; 3 * 256];
            let (mut hue, mut sb, mut sat, mut luma, mut ill) = (vec![0u8; 256], vec![0u8; 256], vec![0u8; 256], vec![0u8; 256], vec![0f32; 256]);
            for r in 0..=255u8 {
                for g in 0..=255u8 {
                    for (b, p) in px.chunks_exact_mut(3).enumerate() {
                        p.copy_from_slice(&[r, g, b as u8]);
                    }
                    let a: Vec<f32> = (0..256).map(|b| (b as f32 - 128.0) * 0.77 + r as f32 * 0.01).collect();
                    ill.copy_from_slice(&a);
                    colour_row(&px, 3, &mut hue, &mut sb, &mut sat, &mut luma, &mut ill);
                    for b in 0..256 {
                        let want = colour_pixel(r, g, b as u8, a[b]);
                        let got = (hue[b], sb[b], sat[b], luma[b], ill[b]);
                        assert!(got.0 == want.0 && got.1 == want.1 && got.2 == want.2 && got.3 == want.3 && got.4.to_bits() == want.4.to_bits(), "({r}, {g}, {b}): {got:?} != {want:?}");
                    }
                }
            }
            // Grey rows of every length up to two chunks and a bit.
            let levels: Vec<u8> = (0..=255u8).collect();
            for len in [1, 63, 64, 65, 129, 256] {
                let mut ill = vec![0f32; len];
                let (mut hue, mut sb, mut sat, mut luma) = (vec![1u8; len], vec![1u8; len], vec![1u8; len], vec![1u8; len]);
                colour_row(&levels[..len], 1, &mut hue, &mut sb, &mut sat, &mut luma, &mut ill);
                for (i, &v) in levels[..len].iter().enumerate() {
                    let want = colour_pixel(v, v, v, 0.0);
                    assert_eq!((hue[i], sb[i], sat[i], luma[i], ill[i].to_bits()), (want.0, want.1, want.2, want.3, want.4.to_bits()), "grey {v}");
                }
            }
        }
        crate::simd::force_portable(false);
    }

    fn atan2_bin(gx: i32, gy: i32) -> u8 {
        if gx == 0 && gy == 0 {
            return NOT_COUNTED;
        }
        let d = (gy as f64).atan2(gx as f64).to_degrees().rem_euclid(360.0);
        ((d / 40.0).floor() as u8).min(8)
    }

    #[test]
    fn orientation_bins_match_atan2() {
        for gx in -300..=300 {
            for gy in -300..=300 {
                assert_eq!(orientation_bin(gx, gy), atan2_bin(gx, gy), "({gx}, {gy})");
            }
        }
        for &(gx, gy) in &[(4080, 1), (-4080, 0), (4080, 0), (0, -4080), (-4080, -3423), (4080, 3423)] {
            assert_eq!(orientation_bin(gx, gy), atan2_bin(gx, gy), "({gx}, {gy})");
        }
    }

    #[test]
    fn cue_layout() {
        let mut off = 0;
        for c in Cue::ALL {
            assert_eq!(c.offset(), off);
            assert_eq!(Cue::from_name(c.name()), Some(c));
            off += c.bins();
        }
        assert_eq!(off, TOTAL_BINS);
    }

    fn image(w: usize, h: usize, seed: u64) -> Vec<u8> {
        let mut s = seed;
        (0..w * h * 3)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (s >> 56) as u8
            })
            .collect()
    }

    #[test]
    fn uniform_image_bins() {
        let data = vec![90u8; 12 * 10 * 3];
        let img = ImageU8::new(&data, 10, 12, 3).unwrap();
        let mut pb = PixelBins::new();
        pb.compute(img).unwrap();
        assert!(pb.plane(Cue::Hue).iter().all(|&b| b == NOT_COUNTED));
        assert!(pb.plane(Cue::GradientOrientation).iter().all(|&b| b == NOT_COUNTED));
        assert!(pb.plane(Cue::Lbp).iter().all(|&b| b == 31));
        assert!(pb.plane(Cue::Illumination).iter().all(|&b| b == 0));
        assert_eq!(pb.illumination_range(), (128.0, 128.0));
    }

    #[test]
    fn histograms_count_every_labelled_pixel() {
        let (w, h) = (37, 29);
        let data = image(w, h, 7);
        let img = ImageU8::new(&data, h, w, 3).unwrap();
        let mut pb = PixelBins::new();
        pb.compute(img).unwrap();
        let labels: Vec<i32> = (0..w * h).map(|i| ((i % w) / 10 + 4 * ((i / w) / 10)) as i32 - ((i % 17 == 0) as i32) * 100).collect();
        let n = 12;
        let labels: Vec<i32> = labels.into_iter().map(|l| if l < 0 { -1 } else { l }).collect();
        let win = Rect { x: 5, y: 20, width: 10, height: 6 };
        let mut hs = Histograms::new();
        hs.accumulate(&pb, &labels, n, &win).unwrap();
        for k in 0..n {
            let size = labels.iter().filter(|&&l| l == k as i32).count() as u32;
            assert_eq!(hs.sizes()[k], size);
            assert_eq!(hs.region(k, Cue::Saturation).iter().sum::<u32>(), size);
            assert_eq!(hs.region(k, Cue::Lbp).iter().sum::<u32>(), size);
        }
        assert_eq!(hs.window(Cue::Lbp).iter().sum::<u32>(), 60);
        assert!(hs.accumulate(&pb, &labels, 3, &win).is_err());
        assert!(hs.accumulate(&pb, &labels[1..], n, &win).is_err());
    }

    #[test]
    fn accumulation_is_thread_independent() {
        let (w, h) = (320, 240);
        let data = image(w, h, 11);
        let img = ImageU8::new(&data, h, w, 3).unwrap();
        let labels: Vec<i32> = (0..w * h).map(|i| (((i % w) / 32) + 10 * ((i / w) / 24)) as i32).collect();
        let win = Rect::paper_default(h, w).unwrap();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut pb = PixelBins::new();
                pb.compute(img).unwrap();
                let mut hs = Histograms::new();
                hs.accumulate(&pb, &labels, 100, &win).unwrap();
                (pb.plane(Cue::Illumination).to_vec(), hs.total.bins.clone(), hs.total.row_sums.clone(), hs.window.clone(), hs.total.sizes.clone())
            })
        };
        assert_eq!(run(1), run(3));
    }
}
