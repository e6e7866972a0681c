//! Colour-space conversions of 8-bit sRGB pixels.
//!
//! Conventions follow scikit-image (`skimage.color`) so that results can be
//! compared with it directly: sRGB with the IEC 61966-2-1 transfer curve,
//! CIE XYZ with the D65 white point and the 2° observer.
//!
//! The 8-bit HSV, luma and YCbCr helpers below serve the generative model's
//! descriptors (Table 1); they use OpenCV's 8-bit conventions (0–255 scales),
//! computed exactly in integers so that bins never depend on rounding.

/// Value of HSV on the 0–255 scale: `max(R, G, B)`.
#[inline]
pub fn hsv_value(r: u8, g: u8, b: u8) -> u8 {
    r.max(g).max(b)
}

/// `ceil(2³² / d)` for `d = 1 … 1530`: exact division by multiplication for
/// the numerators used here (`n · d < 2³²`, so `floor(n · m / 2³²) =
/// floor(n / d)`).
static RECIPROCALS: [u64; 1531] = {
    // Built at compile time: no initialisation check in the per-pixel loops.
    let mut t = [0u64; 1531];
    let mut d = 1;
    while d < t.len() {
        t[d] = (1u64 << 32).div_ceil(d as u64);
        d += 1;
    }
    t
};

/// `floor(n / d)` for `1 ≤ d ≤ 1530` and `n · d < 2³²`.
#[inline]
fn div_small(n: u32, d: u32) -> u32 {
    ((n as u64 * RECIPROCALS[d as usize]) >> 32) as u32
}

/// Saturation of HSV on the 0–255 scale: `round(255 · (max − min) / max)`
/// (halves rounded up), 0 for black. OpenCV's 8-bit `COLOR_RGB2HSV` gives
/// the same up to its fixed-point rounding (at most 1 apart).
#[inline]
pub fn hsv_saturation_u8(r: u8, g: u8, b: u8) -> u8 {
    let v = r.max(g).max(b) as u32;
    let d = v - r.min(g).min(b) as u32;
    if v == 0 {
        0
    } else {
        div_small(255 * d + v / 2, v) as u8
    }
}

/// Hue of HSV quantised to `bins` equal bins over [0°, 360°):
/// `floor(bins · H / 360°)`, computed exactly in integers (H from the usual
/// hexcone formula, red at 0°, green at 120°, blue at 240°). `None` for grey
/// pixels (`max == min`), whose hue is undefined.
///
/// `bins` must be in 1..=256.
#[inline]
pub fn hue_bin(r: u8, g: u8, b: u8, bins: u32) -> Option<u32> {
    let (ri, gi, bi) = (r as i32, g as i32, b as i32);
    let v = ri.max(gi).max(bi);
    let d = v - ri.min(gi).min(bi);
    if d == 0 {
        return None;
    }
    // Hue in units of 60°, times d, in [0, 6d).
    let num = if v == ri {
        let t = gi - bi;
        if t < 0 {
            t + 6 * d
        } else {
            t
        }
    } else if v == gi {
        2 * d + (bi - ri)
    } else {
        4 * d + (ri - gi)
    };
    Some(div_small(bins * num as u32, 6 * d as u32))
}

/// Hue of HSV in degrees, in [0, 360); `None` for grey pixels.
pub fn rgb_to_hue_degrees(r: u8, g: u8, b: u8) -> Option<f64> {
    let (ri, gi, bi) = (r as f64, g as f64, b as f64);
    let v = ri.max(gi).max(bi);
    let d = v - ri.min(gi).min(bi);
    if d == 0.0 {
        return None;
    }
    let sixths = if v == ri {
        ((gi - bi) / d).rem_euclid(6.0)
    } else if v == gi {
        2.0 + (bi - ri) / d
    } else {
        4.0 + (ri - gi) / d
    };
    Some(60.0 * sixths)
}

/// Luma `Y = 0.299 R + 0.587 G + 0.114 B` rounded to 8 bits (halves up),
/// exactly: `(299 R + 587 G + 114 B + 500) / 1000`. OpenCV's
/// `COLOR_RGB2GRAY` agrees to within 1 (it rounds fixed-point coefficients).
#[inline]
pub fn luma_u8(r: u8, g: u8, b: u8) -> u8 {
    ((299 * r as u32 + 587 * g as u32 + 114 * b as u32 + 500) / 1000) as u8
}

/// Full-range YCbCr of ITU-R BT.601 (the JPEG convention) on the 0–255
/// scale: `[Y, Cb, Cr]`, chroma centred on 128.
#[inline]
pub fn rgb_to_ycbcr(r: u8, g: u8, b: u8) -> [f32; 3] {
    let (r, g, b) = (r as f32, g as f32, b as f32);
    [
        0.299 * r + 0.587 * g + 0.114 * b,
        128.0 - 0.168_736 * r - 0.331_264 * g + 0.5 * b,
        128.0 + 0.5 * r - 0.418_688 * g - 0.081_312 * b,
    ]
}

/// sRGB 8-bit value → linear RGB in [0, 1], for every possible byte.
fn srgb_to_linear_lut() -> &'static [f32; 256] {
    use std::sync::OnceLock;
    static LUT: OnceLock<[f32; 256]> = OnceLock::new();
    LUT.get_or_init(|| {
        let mut t = [0f32; 256];
        for (i, v) in t.iter_mut().enumerate() {
            let c = i as f64 / 255.0;
            *v = if c > 0.04045 { ((c + 0.055) / 1.055).powf(2.4) } else { c / 12.92 } as f32;
        }
        t
    })
}

/// D65 reference white (X, Y, Z) of scikit-image's `rgb2lab`.
const WHITE_D65: [f32; 3] = [0.950_47, 1.0, 1.088_83];

/// sRGB (linear) → XYZ matrix, rows X, Y, Z.
const RGB_TO_XYZ: [[f32; 3]; 3] = [
    [0.412_453, 0.357_580, 0.180_423],
    [0.212_671, 0.715_160, 0.072_169],
    [0.019_334, 0.119_193, 0.950_227],
];

#[inline]
fn lab_f(t: f32) -> f32 {
    if t > 0.008_856 {
        t.cbrt()
    } else {
        7.787 * t + 16.0 / 116.0
    }
}

/// Converts one 8-bit sRGB pixel to CIELAB `(L, a, b)`, with L in [0, 100].
///
/// Same formula as `skimage.color.rgb2lab` (D65, 2°).
#[inline]
pub fn rgb_to_lab(r: u8, g: u8, b: u8) -> [f32; 3] {
    let lut = srgb_to_linear_lut();
    let (r, g, b) = (lut[r as usize], lut[g as usize], lut[b as usize]);
    let mut xyz = [0f32; 3];
    for (k, row) in RGB_TO_XYZ.iter().enumerate() {
        xyz[k] = (row[0] * r + row[1] * g + row[2] * b) / WHITE_D65[k];
    }
    let (fx, fy, fz) = (lab_f(xyz[0]), lab_f(xyz[1]), lab_f(xyz[2]));
    let l = if xyz[1] > 0.008_856 { 116.0 * fy - 16.0 } else { 903.3 * xyz[1] };
    [l, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// A CIELAB image stored as three planes (row-major `height × width` each).
///
/// Produced by [`lab_planes`]; planar storage lets per-pixel kernels (SLIC's
/// distance, histograms) read one channel as a contiguous `f32` slice.
#[derive(Debug, Clone, PartialEq)]
pub struct LabPlanes {
    /// Lightness L, in [0, 100].
    pub l: Vec<f32>,
    /// Green–red axis a.
    pub a: Vec<f32>,
    /// Blue–yellow axis b.
    pub b: Vec<f32>,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
}

impl LabPlanes {
    /// Hands the planes' memory back to [`crate::buffers`] for the next
    /// image.
    pub fn recycle(self) {
        crate::buffers::give(self.l);
        crate::buffers::give(self.a);
        crate::buffers::give(self.b);
    }

    /// Row `y` of the three planes.
    #[inline]
    pub fn row(&self, y: usize) -> (&[f32], &[f32], &[f32]) {
        let r = y * self.width..(y + 1) * self.width;
        (&self.l[r.clone()], &self.a[r.clone()], &self.b[r])
    }
}

/// Converts a whole 8-bit image to planar CIELAB, rows in parallel (rayon).
///
/// RGB pixels get the formula of [`rgb_to_lab`] (scikit-image's `rgb2lab`,
/// D65, 2°) evaluated with a vectorisable cube root (values agree with
/// [`rgb_to_lab`] to about 1e-3); a grey image is treated
/// as `R = G = B`. Pixels with `R = G = B` get `a = b = 0` exactly (the
/// formula leaves a residue of about 0.005 from the rounding of the sRGB
/// matrix), so a grey image and its three-channel copy convert to identical
/// planes.
///
/// # Errors
/// [`crate::TravError::OutOfMemory`] when the planes cannot be allocated.
pub fn lab_planes(image: &crate::ImageU8<'_>) -> crate::Result<LabPlanes> {
    use rayon::prelude::*;
    let (w, h) = (image.width(), image.height());
    let n = w * h;
    let channels = image.channels();
    let data = image.data();
    // The planes are written exactly once, so they are not zeroed first.
    const WHAT: &str = "Lab planes of the image";
    let take = |n| crate::buffers::take(WHAT, n);
    let (mut l, mut a, mut b) = (take(n)?, take(n)?, take(n)?);
    // Rows in blocks, so that each task amortises its scratch buffers.
    const ROWS: usize = 8;
    l.spare_capacity_mut()[..n]
        .par_chunks_mut(ROWS * w)
        .zip(a.spare_capacity_mut()[..n].par_chunks_mut(ROWS * w))
        .zip(b.spare_capacity_mut()[..n].par_chunks_mut(ROWS * w))
        .enumerate()
        .try_for_each(|(blk, ((lo, ao), bo))| {
            let mut lin = crate::fallible::try_zeroed::<f32>("linear RGB rows of the Lab conversion", 3 * w)?;
            let rows = lo.len() / w;
            for r in 0..rows {
                let y = blk * ROWS + r;
                let src = &data[y * w * channels..(y + 1) * w * channels];
                let o = r * w..(r + 1) * w;
                lab_row(src, channels, &mut lin, &mut lo[o.clone()], &mut ao[o.clone()], &mut bo[o]);
            }
            Ok(())
        })?;
    // SAFETY: the loop above wrote all n elements of each plane (every row
    // of every block, every column of every row).
    unsafe {
        l.set_len(n);
        a.set_len(n);
        b.set_len(n);
    }
    Ok(LabPlanes { l, a, b, width: w, height: h })
}

/// An output value not written yet.
type Uninit = std::mem::MaybeUninit<f32>;

/// One row: bytes → linear RGB planes (table look-up) → Lab (vector code),
/// written once into every output element.
fn lab_row(src: &[u8], channels: usize, lin: &mut [f32], l: &mut [Uninit], a: &mut [Uninit], b: &mut [Uninit]) {
    let lut = srgb_to_linear_lut();
    let w = l.len();
    let (lr, rest) = lin.split_at_mut(w);
    let (lg, lb) = rest.split_at_mut(w);
    if channels == 3 {
        for (((p, r), g), bb) in src.chunks_exact(3).zip(lr.iter_mut()).zip(lg.iter_mut()).zip(lb.iter_mut()) {
            *r = lut[p[0] as usize];
            *g = lut[p[1] as usize];
            *bb = lut[p[2] as usize];
        }
    } else {
        for (((&p, r), g), bb) in src.iter().zip(lr.iter_mut()).zip(lg.iter_mut()).zip(lb.iter_mut()) {
            let v = lut[p as usize];
            *r = v;
            *g = v;
            *bb = v;
        }
    }
    linear_to_lab_row(lr, lg, lb, l, a, b);
}

/// Cube root of `t` in about [0.008, 2] without a libm call or a division,
/// so that loops vectorise: an exponent-bit first guess of `t^(-1/3)` (3.5%
/// off at worst), three Newton steps `y ← y (4/3 − t y³ / 3)` (relative
/// error below 5e-7, the rounding of f32), then `t^(1/3) = t y²`.
#[inline(always)]
fn cbrt_fast(t: f32) -> f32 {
    // Integer arithmetic on the bits (a float-to-int `as` would saturate,
    // which compilers do not vectorise).
    const MAGIC: u32 = 0x54a2_3400;
    let mut y = f32::from_bits(MAGIC - t.to_bits() / 3);
    let t3 = t * (1.0 / 3.0);
    for _ in 0..3 {
        y *= 4.0 / 3.0 - t3 * (y * y * y);
    }
    t * (y * y)
}

#[inline(always)]
fn lab_f_fast(t: f32) -> f32 {
    // Both branches are computed, so that the loop has no branch; below the
    // threshold the cube root's value is unused.
    let c = cbrt_fast(t.max(0.008));
    if t > 0.008_856 {
        c
    } else {
        7.787 * t + 16.0 / 116.0
    }
}

crate::simd::multiversion! {
/// Linear RGB planes → Lab planes (baseline and AVX2 copies).
fn linear_to_lab_row(lr: &[f32], lg: &[f32], lb: &[f32], l: &mut [Uninit], a: &mut [Uninit], b: &mut [Uninit]) {
    // The matrix with the white point divided out, so the loop multiplies.
    let mut m = RGB_TO_XYZ;
    for (row, white) in m.iter_mut().zip(WHITE_D65) {
        for v in row.iter_mut() {
            *v /= white;
        }
    }
    let it = lr.iter().zip(lg).zip(lb).zip(l.iter_mut().zip(a.iter_mut()).zip(b.iter_mut()));
    for (((&r, &g), &bl), ((lo, ao), bo)) in it {
        let x = m[0][0] * r + m[0][1] * g + m[0][2] * bl;
        let y = m[1][0] * r + m[1][1] * g + m[1][2] * bl;
        let z = m[2][0] * r + m[2][1] * g + m[2][2] * bl;
        let (fx, fy, fz) = (lab_f_fast(x), lab_f_fast(y), lab_f_fast(z));
        lo.write(if y > 0.008_856 { 116.0 * fy - 16.0 } else { 903.3 * y });
        let grey = r == g && g == bl;
        ao.write(if grey { 0.0 } else { 500.0 * (fx - fy) });
        bo.write(if grey { 0.0 } else { 200.0 * (fy - fz) });
    }
}
}

/// The a* coordinate of CIELAB alone (the formula of [`rgb_to_lab`], two cube
/// roots instead of three); exactly 0 for grey pixels (`R = G = B`), where
/// the rounded sRGB matrix would leave a residue of about 0.005.
#[inline]
pub fn lab_a(r: u8, g: u8, b: u8) -> f32 {
    if r == g && g == b {
        return 0.0;
    }
    let lut = srgb_to_linear_lut();
    let (r, g, b) = (lut[r as usize], lut[g as usize], lut[b as usize]);
    let x = (RGB_TO_XYZ[0][0] * r + RGB_TO_XYZ[0][1] * g + RGB_TO_XYZ[0][2] * b) / WHITE_D65[0];
    let y = (RGB_TO_XYZ[1][0] * r + RGB_TO_XYZ[1][1] * g + RGB_TO_XYZ[1][2] * b) / WHITE_D65[1];
    500.0 * (lab_f(x) - lab_f(y))
}

crate::simd::multiversion! {
/// [`lab_a`] for a row of interleaved pixels (`channels` = 3, or 1 for grey,
/// whose a* is 0), written into `out` (one value per pixel). The cube roots
/// are computed in vectorisable arithmetic, so values agree with
/// [`lab_a`] to about 1e-4.
pub fn lab_a_row(pixels: &[u8], channels: usize, out: &mut [f32]) {
    if channels != 3 {
        out.fill(0.0);
        return;
    }
    const CHUNK: usize = 64;
    let lut = srgb_to_linear_lut();
    let kx = [RGB_TO_XYZ[0][0] / WHITE_D65[0], RGB_TO_XYZ[0][1] / WHITE_D65[0], RGB_TO_XYZ[0][2] / WHITE_D65[0]];
    let ky = RGB_TO_XYZ[1];
    for (px, o) in pixels.chunks(3 * CHUNK).zip(out.chunks_mut(CHUNK)) {
        let n = o.len();
        let mut fx = [0f32; CHUNK];
        let mut fy = [0f32; CHUNK];
        let mut grey = [false; CHUNK];
        for i in 0..n {
            let (r, g, b) = (px[3 * i], px[3 * i + 1], px[3 * i + 2]);
            grey[i] = r == g && g == b;
            let (r, g, b) = (lut[r as usize], lut[g as usize], lut[b as usize]);
            fx[i] = kx[0] * r + kx[1] * g + kx[2] * b;
            fy[i] = ky[0] * r + ky[1] * g + ky[2] * b;
        }
        // Two plain loops (not one chained iterator), so that each vectorises.
        for t in fx.iter_mut() {
            *t = lab_f_fast(*t);
        }
        for t in fy.iter_mut() {
            *t = lab_f_fast(*t);
        }
        for i in 0..n {
            o[i] = if grey[i] { 0.0 } else { 500.0 * (fx[i] - fy[i]) };
        }
    }
}
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f32; 3], b: [f32; 3], tol: f32) -> bool {
        a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn hsv_helpers_match_the_float_formulas() {
        for &(r, g, b) in &[(255u8, 0u8, 0u8), (0, 255, 0), (0, 0, 255), (10, 200, 30), (200, 200, 10), (7, 7, 7), (0, 0, 0), (255, 128, 129)] {
            let v = hsv_value(r, g, b) as f64;
            let m = r.min(g).min(b) as f64;
            let s = if v > 0.0 { 255.0 * (v - m) / v } else { 0.0 };
            assert_eq!(hsv_saturation_u8(r, g, b) as f64, (s + 0.5).floor());
            match rgb_to_hue_degrees(r, g, b) {
                None => assert_eq!(hue_bin(r, g, b, 32), None),
                Some(h) => assert_eq!(hue_bin(r, g, b, 32), Some((h * 32.0 / 360.0).floor() as u32)),
            }
        }
        assert_eq!(rgb_to_hue_degrees(0, 255, 0), Some(120.0));
        assert_eq!(rgb_to_hue_degrees(255, 0, 1).map(|h| h > 359.0), Some(true));
        assert_eq!(hue_bin(255, 0, 1, 32), Some(31));
    }

    #[test]
    fn division_by_reciprocal_is_exact() {
        for d in 1..=255u32 {
            for n in 0..256 * d {
                assert_eq!(div_small(n, d), n / d);
            }
        }
        for d in (6..=1530u32).step_by(6) {
            for n in 0..32 * d {
                assert_eq!(div_small(n, d), n / d);
            }
        }
    }

    #[test]
    fn luma_and_ycbcr() {
        assert_eq!(luma_u8(255, 255, 255), 255);
        assert_eq!(luma_u8(0, 0, 0), 0);
        // 0.299*100 + 0.587*150 + 0.114*200 = 140.75; 0.299*0 + 0.587*0 + 0.114*250 = 28.5
        assert_eq!(luma_u8(100, 150, 200), 141);
        assert_eq!(luma_u8(0, 0, 250), 29);
        let [y, cb, cr] = rgb_to_ycbcr(128, 128, 128);
        assert!((y - 128.0).abs() < 1e-3 && (cb - 128.0).abs() < 1e-3 && (cr - 128.0).abs() < 1e-3);
    }

    #[test]
    fn lab_a_is_rgb_to_lab_a() {
        for &(r, g, b) in &[(255u8, 0u8, 0u8), (0, 255, 0), (3, 99, 201), (250, 10, 128), (1, 2, 3)] {
            assert_eq!(lab_a(r, g, b), rgb_to_lab(r, g, b)[1]);
        }
        assert_eq!(lab_a(77, 77, 77), 0.0);
        let mut px = Vec::new();
        for v in 0..=255u32 {
            px.extend_from_slice(&[v as u8, (v * 7 % 256) as u8, (255 - v) as u8]);
            px.extend_from_slice(&[v as u8, v as u8, v as u8]);
        }
        let mut out = vec![0f32; px.len() / 3];
        lab_a_row(&px, 3, &mut out);
        for (p, &a) in px.chunks(3).zip(&out) {
            assert!((a - lab_a(p[0], p[1], p[2])).abs() < 1e-3, "{p:?}: {a}");
        }
        let mut grey = [1f32; 4];
        lab_a_row(&[1, 2, 3, 4], 1, &mut grey);
        assert_eq!(grey, [0.0; 4]);
    }

    #[test]
    fn known_lab_values() {
        // Reference values from skimage.color.rgb2lab.
        assert!(close(rgb_to_lab(0, 0, 0), [0.0, 0.0, 0.0], 1e-4));
        assert!(close(rgb_to_lab(255, 255, 255), [100.0, 0.0, 0.0], 1e-2));
        assert!(close(rgb_to_lab(255, 0, 0), [53.2406, 80.0923, 67.2028], 1e-2));
        assert!(close(rgb_to_lab(0, 255, 0), [87.7351, -86.1830, 83.1797], 1e-2));
        assert!(close(rgb_to_lab(0, 0, 255), [32.2957, 79.1856, -107.8573], 1e-2));
    }

    /// Every pixel of a pseudo-random image, and every grey level, against
    /// the scalar reference formula.
    #[test]
    fn bulk_conversion_matches_scalar_formula() {
        let (w, h) = (37, 29);
        let mut state = 0x1234_5678u32;
        let mut data: Vec<u8> = (0..w * h * 3)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (state >> 24) as u8
            })
            .collect();
        // The first 256 pixels: every grey level (a and b must be exactly 0).
        for g in 0..256 {
            data[3 * g..3 * g + 3].copy_from_slice(&[g as u8; 3]);
        }
        let img = crate::ImageU8::new(&data, h, w, 3).unwrap();
        let lab = lab_planes(&img).unwrap();
        for i in 0..w * h {
            let p = &data[3 * i..3 * i + 3];
            let want = rgb_to_lab(p[0], p[1], p[2]);
            let got = [lab.l[i], lab.a[i], lab.b[i]];
            assert!(close(got, want, 2e-3) || (p[0] == p[1] && p[1] == p[2]), "pixel {p:?}: {got:?} vs {want:?}");
            if p[0] == p[1] && p[1] == p[2] {
                assert_eq!((got[1], got[2]), (0.0, 0.0));
                assert!((got[0] - want[0]).abs() < 2e-3, "grey {p:?}: {got:?} vs {want:?}");
                assert!(want[1].abs() < 0.01 && want[2].abs() < 0.01, "grey residue {want:?}");
            }
        }
    }

    #[test]
    fn baseline_and_avx2_conversions_agree() {
        let data: Vec<u8> = (0..97 * 13 * 3).map(|i| ((i * 7919) % 256) as u8).collect();
        let img = crate::ImageU8::new(&data, 13, 97, 3).unwrap();
        crate::simd::force_portable(true);
        let portable = lab_planes(&img).unwrap();
        crate::simd::force_portable(false);
        assert_eq!(portable, lab_planes(&img).unwrap());
    }

    #[test]
    fn fast_cube_root_is_accurate() {
        let mut t = 0.008f32;
        while t < 2.0 {
            let e = (cbrt_fast(t) as f64 / (t as f64).cbrt() - 1.0).abs();
            assert!(e < 1e-6, "cbrt({t}): relative error {e}");
            t *= 1.0001;
        }
    }

    #[test]
    fn grey_image_converts_like_its_rgb_copy() {
        let grey: Vec<u8> = (0..=255u8).chain((0..=255u8).rev()).collect();
        let rgb: Vec<u8> = grey.iter().flat_map(|&g| [g, g, g]).collect();
        let a = lab_planes(&crate::ImageU8::new(&grey, 2, 256, 1).unwrap()).unwrap();
        let b = lab_planes(&crate::ImageU8::new(&rgb, 2, 256, 3).unwrap()).unwrap();
        assert_eq!(a, b);
        assert!(a.a.iter().chain(a.b.iter()).all(|&v| v == 0.0));
    }
}
