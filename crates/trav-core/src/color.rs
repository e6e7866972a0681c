//! Colour-space conversions of 8-bit sRGB pixels.
//!
//! Conventions follow scikit-image (`skimage.color`) so that results can be
//! compared with it directly: sRGB with the IEC 61966-2-1 transfer curve,
//! CIE XYZ with the D65 white point and the 2° observer.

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

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f32; 3], b: [f32; 3], tol: f32) -> bool {
        a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() < tol)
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
