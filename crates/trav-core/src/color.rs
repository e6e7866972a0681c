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
fn reciprocals() -> &'static [u64; 1531] {
    use std::sync::OnceLock;
    static LUT: OnceLock<[u64; 1531]> = OnceLock::new();
    LUT.get_or_init(|| {
        let mut t = [0u64; 1531];
        for (d, v) in t.iter_mut().enumerate().skip(1) {
            *v = (1u64 << 32).div_ceil(d as u64);
        }
        t
    })
}

/// `floor(n / d)` for `1 ≤ d ≤ 1530` and `n · d < 2³²`.
#[inline]
fn div_small(n: u32, d: u32) -> u32 {
    ((n as u64 * reciprocals()[d as usize]) >> 32) as u32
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

/// Cube root of `x ≥ 0` in vectorisable arithmetic: an exponent-halving
/// guess refined by three Newton steps (relative error below 1e-6).
#[inline(always)]
fn cbrt_fast(x: f32) -> f32 {
    let guess = f32::from_bits(x.to_bits() / 3 + 709_921_077);
    let mut y = guess;
    for _ in 0..3 {
        y = (2.0 * y + x / (y * y)) * (1.0 / 3.0);
    }
    if x > 0.0 {
        y
    } else {
        0.0
    }
}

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
        for t in fx.iter_mut() {
            let c = cbrt_fast(*t);
            *t = if *t > 0.008_856 { c } else { 7.787 * *t + 16.0 / 116.0 };
        }
        for t in fy.iter_mut() {
            let c = cbrt_fast(*t);
            *t = if *t > 0.008_856 { c } else { 7.787 * *t + 16.0 / 116.0 };
        }
        for i in 0..n {
            o[i] = if grey[i] { 0.0 } else { 500.0 * (fx[i] - fy[i]) };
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
}
