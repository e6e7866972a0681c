//! Camera models: pinhole with OpenCV distortion, and the equidistant
//! fisheye of `cv2.fisheye`.
//!
//! Frames and pixels follow OpenCV: the camera optical frame has x right,
//! y down, z forward; pixel `(u, v)` = (column, row) with pixel centres at
//! integer coordinates, so the image covers `[−0.5, W − 0.5) × [−0.5, H − 0.5)`.
//!
//! A point `(X, Y, Z)` with `Z > 0` has normalised coordinates
//! `x = X/Z, y = Y/Z`, `r² = x² + y²`; the lens maps them to distorted
//! normalised coordinates `(x_d, y_d)` and `K` to pixels:
//! `u = fx·x_d + s·y_d + cx`, `v = fy·y_d + cy` (`s` = `K[0,1]`, the skew).
//!
//! * **Pinhole** (`cv2.projectPoints`; coefficients `k1 k2 p1 p2 [k3 [k4 k5 k6]]`):
//!   `x_d = x·R + 2p1·xy + p2(r² + 2x²)`, `y_d = y·R + p1(r² + 2y²) + 2p2·xy`,
//!   `R = (1 + k1r² + k2r⁴ + k3r⁶) / (1 + k4r² + k5r⁴ + k6r⁶)` (plumb bob:
//!   `k4 = k5 = k6 = 0`; ROS `rational_polynomial`: all eight).
//! * **Fisheye** (`cv2.fisheye.projectPoints`; `k1..k4`): `θ = atan r`,
//!   `θ_d = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸)`, `(x_d, y_d) = (θ_d / r)·(x, y)`.
//!
//! **Valid field of view.** A distortion polynomial is only a lens model
//! up to the angle where it stops being one-to-one: beyond it, points far
//! outside the view fold back into the image (with `k1 = −0.4` a point 56°
//! off-axis lands near the image centre). Each camera computes the largest
//! undistorted radius [`Camera::max_radius`] (as an angle from the optical
//! axis, [`Camera::max_angle`]) below which the map is one-to-one: for the
//! pinhole model the first radius, over 32 directions, where the Jacobian
//! determinant or the radial derivative of the distortion map stops being
//! positive; for the fisheye the first angle where `dθ_d/dθ ≤ 0`. Both are
//! capped at [`MAX_ANGLE_DEG`] = 89° (the fisheye model of OpenCV, built on
//! `x/z`, cannot represent 90° or more). [`Camera::project`] returns `None`
//! outside it, and [`Camera::unproject`] only returns rays inside it.
//!
//! **Unprojection** inverts the lens by a safeguarded Newton iteration: on
//! the radius (fisheye: on θ) bracketed inside the valid field of view,
//! then, for the pinhole model with tangential terms, a 2-D Newton polish
//! with backtracking. It stops at a residual below 1e-13 (normalised
//! units, ~1e-10 px); a pixel whose preimage lies outside the valid field
//! of view, or that does not reach a residual of 1e-9 in 60 iterations,
//! has no ray (`None`). Inside the valid field of view the maps are
//! monotone, and Newton converges in a handful of iterations.

// `!(a > b)` is used on purpose below: it is also true when a value is NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::error::{Result, TravError};
use crate::footprint::clip::HalfSpace;

/// Cap on the valid field of view, in degrees from the optical axis.
pub const MAX_ANGLE_DEG: f64 = 89.0;

/// Extra width of the clipping frustum beyond the image on each side, as
/// a fraction of the image's extent in normalised coordinates, plus
/// [`FRUSTUM_MARGIN_PX`] pixels.
pub const FRUSTUM_MARGIN: f64 = 0.02;
/// See [`FRUSTUM_MARGIN`].
pub const FRUSTUM_MARGIN_PX: f64 = 4.0;

/// The lens model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LensModel {
    /// Pinhole with OpenCV's radial-tangential (plumb bob) or rational distortion.
    Pinhole,
    /// Equidistant fisheye, as `cv2.fisheye`.
    Fisheye,
}

impl LensModel {
    /// Parses `"pinhole"` or `"fisheye"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "pinhole" => Ok(LensModel::Pinhole),
            "fisheye" => Ok(LensModel::Fisheye),
            _ => Err(TravError::param("model", "\"pinhole\" or \"fisheye\"", format!("{s:?}"))),
        }
    }

    /// The name [`LensModel::parse`] accepts.
    pub fn name(&self) -> &'static str {
        match self {
            LensModel::Pinhole => "pinhole",
            LensModel::Fisheye => "fisheye",
        }
    }
}

/// A calibrated camera: intrinsics `K`, image size, lens distortion, and
/// what follows from them (valid field of view, clipping frustum).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    skew: f64,
    width: usize,
    height: usize,
    model: LensModel,
    /// The coefficients as given (0, 4, 5 or 8 values; fisheye 0 or 4).
    coeffs: Vec<f64>,
    /// Padded: pinhole `[k1 k2 p1 p2 k3 k4 k5 k6]`, fisheye `[k1 k2 k3 k4 0 0 0 0]`.
    d: [f64; 8],
    distorted: bool,
    tangential: bool,
    max_radius: f64,
    frustum: Vec<HalfSpace>,
}

/// Largest accepted `|K[1,0]|, |K[2,0]|, |K[2,1]|, |K[2,2] − 1|`.
const K_TOLERANCE: f64 = 1e-9;
/// Largest accepted image side.
const MAX_SIDE: usize = 1 << 16;

impl Camera {
    /// Builds a camera from `K` (row-major 3×3), the image size and the
    /// distortion coefficients in OpenCV order.
    ///
    /// # Errors
    /// `InvalidParameter`/`InvalidShape`/`InvalidData` naming the argument:
    /// a side outside `1..=65536`; a non-finite `K`; `fx` or `fy` not
    /// positive; `K` whose last row is not `0 0 1` or `K[1,0] ≠ 0`;
    /// distortion of a length the model does not take (pinhole: 0, 4, 5 or
    /// 8; fisheye: 0 or 4; the 12- and 14-coefficient thin-prism and tilted
    /// models are not supported) or with a non-finite value.
    pub fn new(k: [[f64; 3]; 3], width: usize, height: usize, distortion: &[f64], model: LensModel) -> Result<Self> {
        if width == 0 || width > MAX_SIDE {
            return Err(TravError::param("width", format!("an integer in [1, {MAX_SIDE}]"), width));
        }
        if height == 0 || height > MAX_SIDE {
            return Err(TravError::param("height", format!("an integer in [1, {MAX_SIDE}]"), height));
        }
        for (i, row) in k.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                if !v.is_finite() {
                    return Err(TravError::data("K", format!("entry ({i}, {j}) is {v}, expected a finite number")));
                }
            }
        }
        let (fx, fy) = (k[0][0], k[1][1]);
        if fx <= 0.0 || fy <= 0.0 {
            return Err(TravError::param("K", "positive focal lengths K[0,0] = fx > 0 and K[1,1] = fy > 0", format!("fx = {fx}, fy = {fy}")));
        }
        if k[1][0].abs() > K_TOLERANCE || k[2][0].abs() > K_TOLERANCE || k[2][1].abs() > K_TOLERANCE || (k[2][2] - 1.0).abs() > K_TOLERANCE {
            return Err(TravError::param(
                "K",
                "an upper-triangular intrinsic matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]]",
                format!("{k:?}"),
            ));
        }
        let n = distortion.len();
        let ok_len = match model {
            LensModel::Pinhole => matches!(n, 0 | 4 | 5 | 8),
            LensModel::Fisheye => matches!(n, 0 | 4),
        };
        if !ok_len {
            let expected = match model {
                LensModel::Pinhole if n == 12 || n == 14 => {
                    "4, 5 or 8 pinhole coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6]]); the thin-prism (12) and tilted (14) models are not supported"
                }
                LensModel::Pinhole => "4, 5 or 8 pinhole coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6]]), or none",
                LensModel::Fisheye => "4 fisheye coefficients (k1 k2 k3 k4), or none",
            };
            return Err(TravError::shape("distortion", expected, format!("{n} values")));
        }
        if let Some(i) = distortion.iter().position(|v| !v.is_finite()) {
            return Err(TravError::data("distortion", format!("coefficient {i} is {}, expected a finite number", distortion[i])));
        }
        let mut d = [0.0; 8];
        d[..n].copy_from_slice(distortion);
        let mut cam = Camera {
            fx,
            fy,
            cx: k[0][2],
            cy: k[1][2],
            skew: k[0][1],
            width,
            height,
            model,
            coeffs: distortion.to_vec(),
            distorted: d.iter().any(|&c| c != 0.0),
            tangential: model == LensModel::Pinhole && (d[2] != 0.0 || d[3] != 0.0),
            d,
            max_radius: MAX_ANGLE_DEG.to_radians().tan(),
            frustum: Vec::new(),
        };
        cam.max_radius = cam.fold_radius();
        // Coefficients so large that the lens folds within a pixel of the
        // principal point leave no field of view: every projection would be
        // outside it (NaN).
        if !(cam.max_radius * fx.max(fy) >= 1.0) {
            return Err(TravError::data(
                "distortion",
                format!(
                    "the lens model is one-to-one only within {:.3e} px of the principal point, so no pixel \
                     has a valid ray; coefficients {distortion:?}",
                    cam.max_radius * fx.max(fy)
                ),
            ));
        }
        cam.frustum = cam.build_frustum();
        Ok(cam)
    }

    /// The same lens on an image resized to `width × height`: focal lengths
    /// and skew scale with the side, and the principal point maps pixel
    /// centres, `c' = (c + 0.5)·s − 0.5` with `s = new side / old side`.
    /// Distortion coefficients are unchanged (they act on normalised coordinates).
    pub fn rescaled(&self, width: usize, height: usize) -> Result<Camera> {
        if width == 0 || width > MAX_SIDE {
            return Err(TravError::param("width", format!("an integer in [1, {MAX_SIDE}]"), width));
        }
        if height == 0 || height > MAX_SIDE {
            return Err(TravError::param("height", format!("an integer in [1, {MAX_SIDE}]"), height));
        }
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        let k = [
            [self.fx * sx, self.skew * sx, (self.cx + 0.5) * sx - 0.5],
            [0.0, self.fy * sy, (self.cy + 0.5) * sy - 0.5],
            [0.0, 0.0, 1.0],
        ];
        Camera::new(k, width, height, &self.coeffs, self.model)
    }

    /// `K`, row-major.
    pub fn k(&self) -> [[f64; 3]; 3] {
        [[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]
    }
    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn model(&self) -> LensModel {
        self.model
    }
    /// The distortion coefficients as given.
    pub fn distortion(&self) -> &[f64] {
        &self.coeffs
    }
    /// Largest undistorted normalised radius `r = tan θ` of the valid field of view.
    pub fn max_radius(&self) -> f64 {
        self.max_radius
    }
    /// Half-angle of the valid field of view, radians from the optical axis.
    pub fn max_angle(&self) -> f64 {
        self.max_radius.atan()
    }
    /// The clipping frustum: half-spaces through the optical centre that
    /// contain everything the image sees, slightly wider than the image,
    /// and lie inside the valid field of view.
    pub fn frustum(&self) -> &[HalfSpace] {
        &self.frustum
    }

    /// Whether pixel coordinates fall on the image: `[−0.5, W − 0.5) × [−0.5, H − 0.5)`.
    #[inline]
    pub fn in_image(&self, u: f64, v: f64) -> bool {
        u >= -0.5 && u < self.width as f64 - 0.5 && v >= -0.5 && v < self.height as f64 - 0.5
    }

    /// Whether the normalised point `(x, y)` lies inside the valid field of view.
    #[inline]
    pub fn in_valid_fov(&self, x: f64, y: f64) -> bool {
        x * x + y * y < self.max_radius * self.max_radius
    }

    /// Projects a point in the camera frame to pixel coordinates; `None`
    /// when it is not in front of the camera (`z ≤ 0`), not finite, or
    /// outside the valid field of view.
    #[inline]
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let z = p[2];
        if !(z > 0.0) || !p[0].is_finite() || !p[1].is_finite() || !z.is_finite() {
            return None;
        }
        let (x, y) = (p[0] / z, p[1] / z);
        if !self.in_valid_fov(x, y) {
            return None;
        }
        Some(self.project_normalized(x, y))
    }

    /// Whether a camera-frame point projects onto the image, in front of
    /// the camera and inside the valid field of view.
    #[inline]
    pub fn sees(&self, p: [f64; 3]) -> bool {
        self.project(p).is_some_and(|[u, v]| self.in_image(u, v))
    }

    /// Distortion and `K` applied to normalised coordinates, unchecked.
    #[inline]
    pub fn project_normalized(&self, x: f64, y: f64) -> [f64; 2] {
        let (xd, yd) = self.distort(x, y);
        [self.fx * xd + self.skew * yd + self.cx, self.fy * yd + self.cy]
    }

    /// The ray of a pixel: normalised coordinates `(x, y)` (the point
    /// `(x, y, 1)` in the camera frame); `None` when the pixel has no
    /// preimage inside the valid field of view.
    pub fn unproject(&self, u: f64, v: f64) -> Option<[f64; 2]> {
        if !u.is_finite() || !v.is_finite() {
            return None;
        }
        let yd = (v - self.cy) / self.fy;
        let xd = (u - self.cx - self.skew * yd) / self.fx;
        let (x, y) = self.undistort(xd, yd)?;
        if self.in_valid_fov(x, y) {
            Some([x, y])
        } else {
            None
        }
    }

    // ----------------------------------------------------------------- lens

    /// The lens map, normalised → distorted normalised coordinates.
    #[inline]
    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        if !self.distorted {
            return (x, y);
        }
        let d = &self.d;
        match self.model {
            LensModel::Pinhole => {
                let r2 = x * x + y * y;
                let radial = self.radial_factor(r2);
                let xy = x * y;
                (
                    x * radial + 2.0 * d[2] * xy + d[3] * (r2 + 2.0 * x * x),
                    y * radial + d[2] * (r2 + 2.0 * y * y) + 2.0 * d[3] * xy,
                )
            }
            LensModel::Fisheye => {
                let r = (x * x + y * y).sqrt();
                let theta = r.atan();
                let scale = if r > 1e-8 { self.theta_d(theta) / r } else { 1.0 };
                (x * scale, y * scale)
            }
        }
    }

    /// Pinhole radial factor `R(r²)`.
    #[inline]
    fn radial_factor(&self, r2: f64) -> f64 {
        let d = &self.d;
        let num = 1.0 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]));
        let den = 1.0 + r2 * (d[5] + r2 * (d[6] + r2 * d[7]));
        num / den
    }

    /// Pinhole `(R, dR/d(r²), denominator)`.
    fn radial_and_derivative(&self, r2: f64) -> (f64, f64, f64) {
        let d = &self.d;
        let num = 1.0 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]));
        let den = 1.0 + r2 * (d[5] + r2 * (d[6] + r2 * d[7]));
        let dnum = d[0] + r2 * (2.0 * d[1] + 3.0 * r2 * d[4]);
        let dden = d[5] + r2 * (2.0 * d[6] + 3.0 * r2 * d[7]);
        (num / den, (dnum * den - num * dden) / (den * den), den)
    }

    /// Pinhole Jacobian of the lens map at `(x, y)`: `[[a, b], [c, e]]`.
    fn pinhole_jacobian(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let d = &self.d;
        let (p1, p2) = (d[2], d[3]);
        let (r, dr, _) = self.radial_and_derivative(x * x + y * y);
        let off = 2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y;
        [
            [r + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x, off],
            [off, r + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x],
        ]
    }

    /// Fisheye `θ_d(θ)`.
    #[inline]
    fn theta_d(&self, t: f64) -> f64 {
        let d = &self.d;
        let t2 = t * t;
        t * (1.0 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))
    }

    /// Fisheye `dθ_d/dθ`.
    #[inline]
    fn theta_d_prime(&self, t: f64) -> f64 {
        let d = &self.d;
        let t2 = t * t;
        1.0 + t2 * (3.0 * d[0] + t2 * (5.0 * d[1] + t2 * (7.0 * d[2] + t2 * 9.0 * d[3])))
    }

    /// Pinhole radial map along a ray, `g(r) = r·R(r²)`, and whether it is
    /// still a valid (increasing, positive-denominator) lens at `r`.
    fn pinhole_ok_at(&self, r: f64, dir: (f64, f64)) -> bool {
        let (x, y) = (r * dir.0, r * dir.1);
        let (_, _, den) = self.radial_and_derivative(r * r);
        if !(den > 0.0) {
            return false;
        }
        let j = self.pinhole_jacobian(x, y);
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        // Radial component of the derivative along the ray: dirᵀ J dir.
        let radial = dir.0 * (j[0][0] * dir.0 + j[0][1] * dir.1) + dir.1 * (j[1][0] * dir.0 + j[1][1] * dir.1);
        det > 0.0 && radial > 0.0 && det.is_finite()
    }

    /// The valid field of view (see the module docs), as a normalised radius.
    fn fold_radius(&self) -> f64 {
        let cap = MAX_ANGLE_DEG.to_radians();
        if !self.distorted {
            return cap.tan();
        }
        // 0.25° steps up to 89°, then bisection to machine precision. The lens
        // maps are low-order polynomials in r: a sign change of their
        // derivative narrower than 0.25° does not occur for real lenses.
        const STEPS: usize = 356;
        let first_bad = |ok: &dyn Fn(f64) -> bool| -> f64 {
            let mut prev = 0.0;
            for s in 1..=STEPS {
                let t = cap * s as f64 / STEPS as f64;
                if !ok(t) {
                    let (mut lo, mut hi) = (prev, t);
                    for _ in 0..50 {
                        let mid = 0.5 * (lo + hi);
                        if ok(mid) {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                    }
                    return lo;
                }
                prev = t;
            }
            cap
        };
        let theta = match self.model {
            LensModel::Fisheye => first_bad(&|t| self.theta_d_prime(t) > 0.0),
            LensModel::Pinhole => {
                let dirs = if self.tangential { 32 } else { 1 };
                (0..dirs)
                    .map(|i| {
                        let phi = std::f64::consts::TAU * i as f64 / dirs as f64;
                        let dir = (phi.cos(), phi.sin());
                        first_bad(&|t| self.pinhole_ok_at(t.tan(), dir))
                    })
                    .fold(cap, f64::min)
            }
        };
        theta.tan()
    }

    /// Inverts the lens map (see the module docs); `None` without a
    /// preimage inside the valid field of view.
    fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        if !self.distorted {
            return Some((xd, yd));
        }
        let rd = (xd * xd + yd * yd).sqrt();
        if rd < 1e-15 {
            return Some((xd, yd));
        }
        match self.model {
            LensModel::Fisheye => {
                let t_max = self.max_radius.atan();
                let t = solve_monotone(|t| self.theta_d(t), |t| self.theta_d_prime(t), rd, t_max)?;
                let s = t.tan() / rd;
                Some((xd * s, yd * s))
            }
            LensModel::Pinhole => {
                // Radial inverse along the ray (exact without tangential terms).
                let g = |r: f64| r * self.radial_factor(r * r);
                let gp = |r: f64| {
                    let (rf, drf, _) = self.radial_and_derivative(r * r);
                    rf + 2.0 * r * r * drf
                };
                let r_max = self.max_radius;
                let r0 = match solve_monotone(g, gp, rd, r_max) {
                    Some(r) => r,
                    None if self.tangential => 0.9 * r_max.min(rd),
                    None => return None,
                };
                let (mut x, mut y) = (xd * r0 / rd, yd * r0 / rd);
                if !self.tangential {
                    return Some((x, y));
                }
                self.newton_polish(&mut x, &mut y, xd, yd).then_some((x, y))
            }
        }
    }

    /// 2-D Newton on the pinhole lens map with backtracking, staying inside
    /// the valid field of view. Returns whether it converged.
    fn newton_polish(&self, x: &mut f64, y: &mut f64, xd: f64, yd: f64) -> bool {
        let r_max2 = self.max_radius * self.max_radius;
        let resid = |x: f64, y: f64| {
            let (a, b) = self.distort(x, y);
            (a - xd, b - yd)
        };
        let (mut ex, mut ey) = resid(*x, *y);
        let mut err = ex.hypot(ey);
        for _ in 0..60 {
            if err < 1e-13 {
                return true;
            }
            let j = self.pinhole_jacobian(*x, *y);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if !(det.abs() > 1e-300) {
                break;
            }
            let dx = (j[1][1] * ex - j[0][1] * ey) / det;
            let dy = (-j[1][0] * ex + j[0][0] * ey) / det;
            let mut step = 1.0;
            let mut improved = false;
            while step > 1e-8 {
                let (nx, ny) = (*x - step * dx, *y - step * dy);
                if nx * nx + ny * ny < r_max2 {
                    let (nex, ney) = resid(nx, ny);
                    let nerr = nex.hypot(ney);
                    if nerr < err {
                        *x = nx;
                        *y = ny;
                        ex = nex;
                        ey = ney;
                        err = nerr;
                        improved = true;
                        break;
                    }
                }
                step *= 0.5;
            }
            if !improved {
                break;
            }
        }
        err < 1e-9
    }

    // -------------------------------------------------------------- frustum

    /// Half-spaces `n·p ≤ 0` bounding what the image sees (see
    /// [`Camera::frustum`]): the box of the unprojected image border,
    /// widened by the margin, and, where that box reaches past the valid
    /// field of view, a 32-gon inscribed in it.
    fn build_frustum(&self) -> Vec<HalfSpace> {
        let (w, h) = (self.width as f64, self.height as f64);
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        let (mut open_lo_x, mut open_hi_x, mut open_lo_y, mut open_hi_y) = (false, false, false, false);
        let samples = |len: f64| ((len / 8.0).ceil() as usize).max(16);
        let mut visit = |u: f64, v: f64| match self.unproject(u, v) {
            Some([x, y]) => {
                xmin = xmin.min(x);
                xmax = xmax.max(x);
                ymin = ymin.min(y);
                ymax = ymax.max(y);
            }
            None => {
                // The border leaves the valid field of view on that side:
                // leave the box open there, the valid-FOV polygon bounds it.
                let yd = (v - self.cy) / self.fy;
                let xd = (u - self.cx - self.skew * yd) / self.fx;
                open_lo_x |= xd < 0.0;
                open_hi_x |= xd > 0.0;
                open_lo_y |= yd < 0.0;
                open_hi_y |= yd > 0.0;
            }
        };
        let (u0, u1, v0, v1) = (-0.5, w - 0.5, -0.5, h - 0.5);
        let nu = samples(w);
        let nv = samples(h);
        for i in 0..=nu {
            let u = u0 + (u1 - u0) * i as f64 / nu as f64;
            visit(u, v0);
            visit(u, v1);
        }
        for i in 1..nv {
            let v = v0 + (v1 - v0) * i as f64 / nv as f64;
            visit(u0, v);
            visit(u1, v);
        }
        let r_max = self.max_radius;
        if !(xmin <= xmax) {
            // No border pixel has a ray: fall back on the valid field of view.
            open_lo_x = true;
            open_hi_x = true;
            open_lo_y = true;
            open_hi_y = true;
        }
        let mx = FRUSTUM_MARGIN * (xmax - xmin).max(0.0) + FRUSTUM_MARGIN_PX / self.fx;
        let my = FRUSTUM_MARGIN * (ymax - ymin).max(0.0) + FRUSTUM_MARGIN_PX / self.fy;
        let bound = |v: f64, open: bool| if open || !v.is_finite() { None } else { Some(v) };
        let xlo = bound(xmin - mx, open_lo_x);
        let xhi = bound(xmax + mx, open_hi_x);
        let ylo = bound(ymin - my, open_lo_y);
        let yhi = bound(ymax + my, open_hi_y);
        let mut planes = Vec::with_capacity(37);
        // x ≤ xhi·z  ⇔  (1, 0, −xhi)·p ≤ 0, and so on.
        if let Some(b) = xhi {
            planes.push(HalfSpace::through_origin([1.0, 0.0, -b]));
        }
        if let Some(b) = xlo {
            planes.push(HalfSpace::through_origin([-1.0, 0.0, b]));
        }
        if let Some(b) = yhi {
            planes.push(HalfSpace::through_origin([0.0, 1.0, -b]));
        }
        if let Some(b) = ylo {
            planes.push(HalfSpace::through_origin([0.0, -1.0, b]));
        }
        // The inscribed 32-gon keeps every clipped point strictly inside the
        // valid field of view; skip it when the box already is.
        const SIDES: usize = 32;
        let apothem = 0.999 * r_max * (std::f64::consts::PI / SIDES as f64).cos();
        let corner_r = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => a.hypot(b),
            _ => f64::INFINITY,
        };
        let box_r = corner_r(xlo, ylo).max(corner_r(xlo, yhi)).max(corner_r(xhi, ylo)).max(corner_r(xhi, yhi));
        if box_r >= apothem {
            for i in 0..SIDES {
                let phi = std::f64::consts::TAU * i as f64 / SIDES as f64;
                planes.push(HalfSpace::through_origin([phi.cos(), phi.sin(), -apothem]));
            }
        }
        // Near plane: z ≥ NEAR_PLANE.
        planes.push(HalfSpace::new([0.0, 0.0, -1.0], -NEAR_PLANE));
        planes
    }
}

/// The near clipping plane, metres in front of the optical centre.
pub const NEAR_PLANE: f64 = 1e-6;

/// Solves `f(t) = target` for `t ∈ [0, t_max)` with `f` increasing there
/// and `f(0) = 0`: Newton steps kept inside a shrinking bracket, bisection
/// where Newton leaves it. `None` when `target ≥ f(t_max)`.
fn solve_monotone(f: impl Fn(f64) -> f64, fp: impl Fn(f64) -> f64, target: f64, t_max: f64) -> Option<f64> {
    if !(target < f(t_max)) {
        return None;
    }
    let (mut lo, mut hi) = (0.0, t_max);
    let mut t = target.min(0.5 * t_max);
    for _ in 0..100 {
        let e = f(t) - target;
        if e.abs() < 1e-15 * (1.0 + target) {
            return Some(t);
        }
        if e > 0.0 {
            hi = t;
        } else {
            lo = t;
        }
        let d = fp(t);
        let mut next = if d > 0.0 { t - e / d } else { f64::NAN };
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - t).abs() <= 1e-16 * t.max(1e-300) {
            return Some(next);
        }
        t = next;
    }
    let e = f(t) - target;
    (e.abs() < 1e-9).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(f: f64, cx: f64, cy: f64) -> [[f64; 3]; 3] {
        [[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]]
    }

    #[test]
    fn pinhole_without_distortion_is_k_times_x_over_z() {
        let c = Camera::new(k(500.0, 320.0, 240.0), 640, 480, &[], LensModel::Pinhole).unwrap();
        let [u, v] = c.project([0.2, -0.1, 2.0]).unwrap();
        assert!((u - 370.0).abs() < 1e-12 && (v - 215.0).abs() < 1e-12);
        assert!(c.project([0.0, 0.0, -1.0]).is_none());
        assert!(c.project([0.0, 0.0, 0.0]).is_none());
        let [x, y] = c.unproject(u, v).unwrap();
        assert!((x - 0.1).abs() < 1e-12 && (y + 0.05).abs() < 1e-12);
    }

    /// The analytic Jacobian of the pinhole lens map (used by the undistortion
    /// Newton and the valid field of view) against central differences of
    /// the map itself, with every coefficient non-zero and strong tangential
    /// terms: a wrong tangential entry still let Newton converge slowly, so
    /// no round trip showed it.
    #[test]
    fn pinhole_jacobian_is_the_derivative_of_the_lens_map() {
        let d = [-0.28, 0.09, 0.03, -0.04, -0.015, 0.02, -0.01, 0.005];
        let cam = Camera::new(k(400.0, 320.0, 240.0), 640, 480, &d, LensModel::Pinhole).unwrap();
        let h = 1e-6;
        for &(x, y) in &[(0.1, 0.05), (-0.3, 0.2), (0.45, -0.35), (-0.05, -0.5), (0.6, 0.0)] {
            let j = cam.pinhole_jacobian(x, y);
            let (ax, ay) = cam.distort(x + h, y);
            let (bx, by) = cam.distort(x - h, y);
            let (cx, cy) = cam.distort(x, y + h);
            let (dx, dy) = cam.distort(x, y - h);
            let fd = [[(ax - bx) / (2.0 * h), (cx - dx) / (2.0 * h)], [(ay - by) / (2.0 * h), (cy - dy) / (2.0 * h)]];
            for r in 0..2 {
                for c in 0..2 {
                    assert!((j[r][c] - fd[r][c]).abs() < 1e-7, "({x}, {y}) J[{r}][{c}] = {} against {}", j[r][c], fd[r][c]);
                }
            }
        }
    }

    /// The image is the half-open box of pixel edges `[−0.5, W − 0.5) × [−0.5,
    /// H − 0.5)`: a point projecting exactly onto the right or bottom edge of
    /// the last pixel is off the image, one on the left or top edge is on it.
    #[test]
    fn image_box_is_half_open() {
        // f = 256, centre (319.5, 239.5): x = ±1.25 -> u = 639.5 / −0.5 exactly.
        let c = Camera::new(k(256.0, 319.5, 239.5), 640, 480, &[], LensModel::Pinhole).unwrap();
        assert_eq!(c.project([1.25, 0.0, 1.0]), Some([639.5, 239.5]));
        assert!(!c.sees([1.25, 0.0, 1.0]) && !c.sees([0.0, 0.9375, 1.0])); // u = 639.5, v = 479.5
        assert!(c.sees([-1.25, 0.0, 1.0]) && c.sees([0.0, -0.9375, 1.0])); // u = −0.5, v = −0.5
        assert!(!c.in_image(-0.5 - 1e-9, 0.0) && c.in_image(639.5 - 1e-9, 479.5 - 1e-9));
    }

    #[test]
    fn round_trips_with_distortion() {
        let pin = Camera::new(k(400.0, 330.0, 235.0), 640, 480, &[-0.3, 0.1, 0.001, -0.002, -0.02], LensModel::Pinhole).unwrap();
        let fish = Camera::new(k(250.0, 320.0, 240.0), 640, 480, &[0.05, -0.01, 0.003, -0.001], LensModel::Fisheye).unwrap();
        for cam in [&pin, &fish] {
            for i in 0..20 {
                for j in 0..15 {
                    let (u, v) = (i as f64 * 33.0, j as f64 * 33.0);
                    if let Some([x, y]) = cam.unproject(u, v) {
                        let [u2, v2] = cam.project([x, y, 1.0]).unwrap();
                        assert!((u - u2).abs() < 1e-7 && (v - v2).abs() < 1e-7, "{u} {v} -> {u2} {v2}");
                    }
                }
            }
            // The image centre always has a ray.
            assert!(cam.unproject(320.0, 240.0).is_some());
        }
    }

    #[test]
    fn strong_barrel_folds_and_is_cut_at_the_fold() {
        // g(r) = r(1 − 0.4r²) peaks at r = 1/sqrt(1.2).
        let c = Camera::new(k(500.0, 320.0, 240.0), 640, 480, &[-0.4, 0.0, 0.0, 0.0], LensModel::Pinhole).unwrap();
        let fold = 1.0 / 1.2f64.sqrt();
        assert!((c.max_radius() - fold).abs() < 1e-6, "{}", c.max_radius());
        // A point at r = 1.5 would fold back near the centre: rejected.
        assert!(c.project([1.5, 0.0, 1.0]).is_none());
        // An image corner lies beyond the largest distorted radius: no ray.
        assert!(c.unproject(0.0, 0.0).is_none());
    }

    #[test]
    fn fisheye_fold() {
        // θ_d' = 1 − 0.9θ² vanishes at θ = 1/sqrt(0.9) rad.
        let c = Camera::new(k(300.0, 320.0, 240.0), 640, 480, &[-0.3, 0.0, 0.0, 0.0], LensModel::Fisheye).unwrap();
        assert!((c.max_angle() - 1.0 / 0.9f64.sqrt()).abs() < 1e-6);
        // Each higher coefficient alone: θ_d′ = 1 + (2n+1)·k_n·θ^{2n} vanishes
        // at θ = (−1 / ((2n+1) k_n))^{1/(2n)} (k2: 81°, k3: 80°, k4: 77°).
        for (n, kn) in [(2, -0.05), (3, -0.02), (4, -0.01)] {
            let mut d = [0.0; 4];
            d[n - 1] = kn;
            let c = Camera::new(k(300.0, 320.0, 240.0), 640, 480, &d, LensModel::Fisheye).unwrap();
            let want = (-1.0 / ((2 * n + 1) as f64 * kn)).powf(1.0 / (2 * n) as f64);
            assert!(want < MAX_ANGLE_DEG.to_radians());
            assert!((c.max_angle() - want).abs() < 1e-6, "k{n}: {} against {want}", c.max_angle());
        }
        let plain = Camera::new(k(300.0, 320.0, 240.0), 640, 480, &[], LensModel::Fisheye).unwrap();
        assert!((plain.max_angle() - MAX_ANGLE_DEG.to_radians()).abs() < 1e-9);
    }

    #[test]
    fn rescale_maps_pixel_centres() {
        let c = Camera::new(k(500.0, 319.5, 239.5), 640, 480, &[0.1, 0.0, 0.0, 0.0], LensModel::Pinhole).unwrap();
        let h = c.rescaled(320, 240).unwrap();
        // The image centre stays the image centre.
        assert_eq!(h.k(), [[250.0, 0.0, 159.5], [0.0, 250.0, 119.5], [0.0, 0.0, 1.0]]);
        let p = [0.3, 0.2, 1.5];
        let [u, v] = c.project(p).unwrap();
        let [u2, v2] = h.project(p).unwrap();
        assert!(((u + 0.5) / 2.0 - 0.5 - u2).abs() < 1e-12 && ((v + 0.5) / 2.0 - 0.5 - v2).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_intrinsics() {
        let e = |k, d: &[f64], m| Camera::new(k, 640, 480, d, m).unwrap_err().to_string();
        assert!(e(k(0.0, 1.0, 1.0), &[], LensModel::Pinhole).contains("focal"));
        assert!(e(k(-5.0, 1.0, 1.0), &[], LensModel::Pinhole).contains("focal"));
        assert!(e(k(f64::NAN, 1.0, 1.0), &[], LensModel::Pinhole).contains("finite"));
        let mut bad = k(500.0, 1.0, 1.0);
        bad[2][2] = 2.0;
        assert!(e(bad, &[], LensModel::Pinhole).contains("upper-triangular"));
        assert!(e(k(500.0, 1.0, 1.0), &[0.1, 0.2, 0.3], LensModel::Pinhole).starts_with("distortion"));
        assert!(e(k(500.0, 1.0, 1.0), &[0.0; 12], LensModel::Pinhole).contains("thin-prism"));
        assert!(e(k(500.0, 1.0, 1.0), &[0.0; 5], LensModel::Fisheye).contains("fisheye"));
        assert!(e(k(500.0, 1.0, 1.0), &[0.0, f64::INFINITY, 0.0, 0.0], LensModel::Pinhole).contains("finite"));
        assert!(Camera::new(k(500.0, 1.0, 1.0), 0, 480, &[], LensModel::Pinhole).is_err());
        assert!(LensModel::parse("kannala").is_err());
    }

    #[test]
    fn frustum_contains_image_rays_and_excludes_far_outside() {
        let c = Camera::new(k(400.0, 320.0, 240.0), 640, 480, &[-0.25, 0.05, 0.0, 0.0, 0.0], LensModel::Pinhole).unwrap();
        let inside = |p: [f64; 3]| c.frustum().iter().all(|h| h.contains(&nalgebra::Vector3::from(p)));
        for (u, v) in [(-0.5, -0.5), (639.4, 479.4), (320.0, 240.0), (0.0, 479.0)] {
            let [x, y] = c.unproject(u, v).unwrap();
            assert!(inside([x, y, 1.0]));
        }
        assert!(!inside([3.0, 0.0, 1.0]));
        assert!(!inside([0.0, 0.0, -1.0]));
    }
}
