//! Rigid transforms (rotation + translation) checked on the way in.
//!
//! `T_world_camera` takes camera coordinates to world coordinates:
//! `p_world = R · p_camera + t`. Matrices coming from users are checked to
//! be rigid within [`RIGID_TOLERANCE`]: finite, last row `0 0 0 1`,
//! `RᵀR = I` and `det R = +1`. The rotation is used as given (not
//! re-orthonormalised), so a matrix that passes behaves like a rotation to
//! within that tolerance.

use nalgebra::{Matrix3, Vector3};

use crate::error::{Result, TravError};

/// Largest accepted deviation, entry by entry, of `RᵀR` from the identity,
/// of `det R` from 1 and of the last row from `0 0 0 1`. Loose enough for
/// rotations stored in float32 (errors of a few 1e-7), tight enough to
/// reject scaled, sheared or reflected matrices.
pub const RIGID_TOLERANCE: f64 = 1e-6;

/// A proper rigid transform `p ↦ R p + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl RigidTransform {
    /// The identity transform.
    pub fn identity() -> Self {
        RigidTransform {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// Reads a 4×4 homogeneous matrix given row-major (16 values) and
    /// checks that it is rigid.
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] when `m` does not hold 16 values;
    /// [`TravError::InvalidData`] naming `name` when a value is not finite,
    /// the last row is not `0 0 0 1`, the rotation block is not orthonormal
    /// or is a reflection (`det = −1`). Tolerance: [`RIGID_TOLERANCE`].
    pub fn from_row_major(name: &'static str, m: &[f64]) -> Result<Self> {
        if m.len() != 16 {
            return Err(TravError::shape(name, "a 4×4 matrix (16 values)", format!("{} values", m.len())));
        }
        if let Some(i) = m.iter().position(|v| !v.is_finite()) {
            return Err(TravError::data(
                name,
                format!("entry ({}, {}) is {}, expected a finite number", i / 4, i % 4, m[i]),
            ));
        }
        let last = [m[12], m[13], m[14], m[15]];
        let want = [0.0, 0.0, 0.0, 1.0];
        if last.iter().zip(want).any(|(a, b)| (a - b).abs() > RIGID_TOLERANCE) {
            return Err(TravError::data(
                name,
                format!("last row is {last:?}, expected [0, 0, 0, 1] (tolerance {RIGID_TOLERANCE:e})"),
            ));
        }
        let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
        let gram = r.transpose() * r - Matrix3::identity();
        let err = gram.amax();
        if err > RIGID_TOLERANCE {
            return Err(TravError::data(
                name,
                format!(
                    "the rotation block is not orthonormal: max |RᵀR − I| = {err:.3e} > {RIGID_TOLERANCE:e} \
                     (a scaled or sheared matrix is not a rigid transform)"
                ),
            ));
        }
        let det = r.determinant();
        if (det - 1.0).abs() > RIGID_TOLERANCE {
            return Err(TravError::data(
                name,
                format!("the rotation block has determinant {det:.6}, expected +1 (a reflection is not a rigid transform)"),
            ));
        }
        Ok(RigidTransform {
            rotation: r,
            translation: Vector3::new(m[3], m[7], m[11]),
        })
    }

    /// The transform of a robot base pose `(x, y, yaw)` on the ground:
    /// `T_world_base`, base x forward, y left, z up, origin on the ground.
    pub fn from_ground_pose(x: f64, y: f64, yaw: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        RigidTransform {
            rotation: Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
            translation: Vector3::new(x, y, 0.0),
        }
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &RigidTransform) -> RigidTransform {
        RigidTransform {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// `R p + t`.
    #[inline]
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// `Rᵀ (p − t)`, the inverse transform.
    #[inline]
    pub fn apply_inverse(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.tr_mul(&(p - self.translation))
    }

    /// The 4×4 matrix, row-major.
    #[rustfmt::skip]
    pub fn to_row_major(&self) -> [f64; 16] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            r[(0, 0)], r[(0, 1)], r[(0, 2)], t[0],
            r[(1, 0)], r[(1, 1)], r[(1, 2)], t[1],
            r[(2, 0)], r[(2, 1)], r[(2, 2)], t[2],
            0.0, 0.0, 0.0, 1.0,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot_z(a: f64) -> [f64; 16] {
        let (s, c) = a.sin_cos();
        [c, -s, 0.0, 1.0, s, c, 0.0, 2.0, 0.0, 0.0, 1.0, 3.0, 0.0, 0.0, 0.0, 1.0]
    }

    #[test]
    fn accepts_rotation_and_inverts() {
        let t = RigidTransform::from_row_major("T", &rot_z(0.7)).unwrap();
        let p = Vector3::new(0.3, -1.0, 2.0);
        let q = t.apply(&p);
        assert!((t.apply_inverse(&q) - p).norm() < 1e-12);
        assert_eq!(t.to_row_major(), rot_z(0.7));
    }

    #[test]
    fn rejects_non_rigid() {
        let mut m = rot_z(0.2);
        m[0] *= 1.01; // scaled
        assert!(RigidTransform::from_row_major("T", &m).unwrap_err().to_string().contains("orthonormal"));
        let mut m = rot_z(0.2);
        m[14] = 0.5; // last row
        assert!(RigidTransform::from_row_major("T", &m).unwrap_err().to_string().contains("last row"));
        let mut m = rot_z(0.2);
        for v in &mut m[8..11] {
            *v = -*v; // reflection: third row negated
        }
        assert!(RigidTransform::from_row_major("T", &m).unwrap_err().to_string().contains("determinant"));
        let mut m = rot_z(0.2);
        m[5] = f64::NAN;
        assert!(RigidTransform::from_row_major("T", &m).unwrap_err().to_string().contains("finite"));
        assert!(RigidTransform::from_row_major("T", &m[..12]).is_err());
    }

    #[test]
    fn tolerance_admits_float32_rotations() {
        let m: Vec<f64> = rot_z(1.234).iter().map(|&v| v as f32 as f64).collect();
        assert!(RigidTransform::from_row_major("T", &m).is_ok());
    }

    #[test]
    fn ground_pose_faces_plus_x_at_zero_yaw() {
        let t = RigidTransform::from_ground_pose(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        let ahead = t.apply(&Vector3::new(1.0, 0.0, 0.0));
        assert!((ahead - Vector3::new(1.0, 3.0, 0.0)).norm() < 1e-12);
    }
}
