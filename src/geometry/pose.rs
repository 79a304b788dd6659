//! Rigid camera poses, stored as `world_from_cam` (camera-to-world: `X_w = R X_c + t`).

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

/// Tolerance on `‖RᵀR − I‖` (max abs entry) and `|det R − 1|` for a rotation to count as orthonormal.
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// What is wrong with a pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// Some entry is NaN or infinite.
    #[error("pose entry {index} (row-major) is not finite ({value})")]
    NotFinite {
        /// Row-major index into the 4×4 (or 3×4) matrix.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The rotation block is not orthonormal within [`ROTATION_TOLERANCE`].
    #[error(
        "rotation is not orthonormal: max |RᵀR − I| = {orthogonality_error:.2e}, det = {determinant:.6} (tolerance {ROTATION_TOLERANCE})"
    )]
    NotOrthonormal {
        /// Largest absolute entry of `RᵀR − I`.
        orthogonality_error: f64,
        /// Determinant of R.
        determinant: f64,
    },
    /// The bottom row of a 4×4 matrix is not `0 0 0 1`.
    #[error("bottom row of the 4×4 pose is {row:?}, expected [0, 0, 0, 1]")]
    BadBottomRow {
        /// The row as read.
        row: [f64; 4],
    },
    /// A quaternion of zero (or non-finite) length.
    #[error("quaternion has length {length}, cannot be normalised")]
    DegenerateQuaternion {
        /// Its length.
        length: f64,
    },
}

/// A rigid transform. As a camera pose it is `world_from_cam`: `X_w = rotation · X_c + translation`.
/// The same type expresses any `a_from_b`; composition reads right to left
/// (`a_from_c = a_from_b.compose(&b_from_c)`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Rotation R (orthonormal, det +1).
    pub rotation: DMat3,
    /// Translation t, metres.
    pub translation: DVec3,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        rotation: DMat3::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// A pose from R and t, checking finiteness and orthonormality.
    pub fn new(rotation: DMat3, translation: DVec3) -> Result<Self, PoseError> {
        let pose = Self {
            rotation,
            translation,
        };
        pose.validate()?;
        Ok(pose)
    }

    /// A pose from a row-major 4×4 matrix `[R | t; 0 0 0 1]` (the layout of 7-Scenes, ScanNet and
    /// DeepVideoMVS pose files).
    pub fn from_row_major_4x4(m: &[f64; 16]) -> Result<Self, PoseError> {
        if let Some((index, &value)) = m.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PoseError::NotFinite { index, value });
        }
        let row = [m[12], m[13], m[14], m[15]];
        if row[0].abs() > 1e-6
            || row[1].abs() > 1e-6
            || row[2].abs() > 1e-6
            || (row[3] - 1.0).abs() > 1e-6
        {
            return Err(PoseError::BadBottomRow { row });
        }
        let rotation =
            super::mat3_from_row_major(&[m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]]);
        Self::new(rotation, DVec3::new(m[3], m[7], m[11]))
    }

    /// The row-major 4×4 matrix of this pose.
    pub fn to_row_major_4x4(&self) -> [f64; 16] {
        let r = super::row_major_from_mat3(&self.rotation);
        let t = self.translation;
        [
            r[0], r[1], r[2], t.x, r[3], r[4], r[5], t.y, r[6], r[7], r[8], t.z, 0.0, 0.0, 0.0, 1.0,
        ]
    }

    /// A pose from a translation and a quaternion `(qx, qy, qz, qw)` (TUM order), normalised first.
    pub fn from_translation_quaternion(t: DVec3, q: [f64; 4]) -> Result<Self, PoseError> {
        let quat = DQuat::from_xyzw(q[0], q[1], q[2], q[3]);
        let length = quat.length();
        if !length.is_finite() || length < 1e-9 {
            return Err(PoseError::DegenerateQuaternion { length });
        }
        if !t.is_finite() {
            let (index, value) = [t.x, t.y, t.z]
                .into_iter()
                .enumerate()
                .find(|(_, v)| !v.is_finite())
                .map_or((0, f64::NAN), |(i, v)| (4 * i + 3, v));
            return Err(PoseError::NotFinite { index, value });
        }
        Self::new(DMat3::from_quat(quat / length), t)
    }

    /// Checks finiteness and orthonormality of the rotation.
    pub fn validate(&self) -> Result<(), PoseError> {
        let cols = self.rotation.to_cols_array();
        for (i, v) in cols.iter().enumerate() {
            if !v.is_finite() {
                // Report the row-major 4×4 index.
                let (col, row) = (i / 3, i % 3);
                return Err(PoseError::NotFinite {
                    index: 4 * row + col,
                    value: *v,
                });
            }
        }
        for (row, v) in [self.translation.x, self.translation.y, self.translation.z]
            .into_iter()
            .enumerate()
        {
            if !v.is_finite() {
                return Err(PoseError::NotFinite {
                    index: 4 * row + 3,
                    value: v,
                });
            }
        }
        let gram = self.rotation.transpose() * self.rotation - DMat3::IDENTITY;
        let orthogonality_error = gram
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let determinant = self.rotation.determinant();
        if orthogonality_error > ROTATION_TOLERANCE
            || (determinant - 1.0).abs() > ROTATION_TOLERANCE
        {
            return Err(PoseError::NotOrthonormal {
                orthogonality_error,
                determinant,
            });
        }
        Ok(())
    }

    /// `self ∘ other`: with `self = a_from_b` and `other = b_from_c`, returns `a_from_c`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The inverse transform (`b_from_a` for `a_from_b`).
    pub fn inverse(&self) -> Pose {
        let rt = self.rotation.transpose();
        Pose {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }

    /// `src_from_tgt = world_from_src⁻¹ · world_from_tgt`: maps target-camera points into the source
    /// camera.
    pub fn src_from_tgt(world_from_src: &Pose, world_from_tgt: &Pose) -> Pose {
        world_from_src.inverse().compose(world_from_tgt)
    }

    /// Applies the transform to a point.
    pub fn transform_point(&self, x: DVec3) -> DVec3 {
        self.rotation * x + self.translation
    }

    /// Applies only the rotation (for directions and normals).
    pub fn transform_vector(&self, v: DVec3) -> DVec3 {
        self.rotation * v
    }

    /// Rotation angle of this transform, radians.
    pub fn rotation_angle(&self) -> f64 {
        let trace = self.rotation.x_axis.x + self.rotation.y_axis.y + self.rotation.z_axis.z;
        ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
    }

    /// The rotation as a unit quaternion.
    pub fn quaternion(&self) -> DQuat {
        DQuat::from_mat3(&self.rotation).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Pose {
        let r = DMat3::from_quat(DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.5, 1.1));
        Pose::new(r, DVec3::new(1.0, -2.0, 0.5)).unwrap()
    }

    #[test]
    fn compose_with_inverse_is_identity() {
        let p = sample();
        let id = p.compose(&p.inverse());
        assert!(id.rotation.abs_diff_eq(DMat3::IDENTITY, 1e-12));
        assert!(id.translation.length() < 1e-12);
    }

    #[test]
    fn relative_pose_by_hand() {
        // Target at the origin, source 1 m along world +x, both unrotated: a target-camera point at
        // (1, 0, 2) sits at (0, 0, 2) in the source camera.
        let tgt = Pose::IDENTITY;
        let src = Pose::new(DMat3::IDENTITY, DVec3::new(1.0, 0.0, 0.0)).unwrap();
        let rel = Pose::src_from_tgt(&src, &tgt);
        assert_eq!(
            rel.transform_point(DVec3::new(1.0, 0.0, 2.0)),
            DVec3::new(0.0, 0.0, 2.0)
        );
    }

    #[test]
    fn relative_pose_matches_reference_formula() {
        // Reference: R_rel = R_sᵀ R_t, t_rel = R_sᵀ (t_t − t_s).
        let t = sample();
        let s = Pose::new(DMat3::from_rotation_y(0.2), DVec3::new(0.1, 0.05, -0.02)).unwrap();
        let rel = Pose::src_from_tgt(&s, &t);
        let r_ref = s.rotation.transpose() * t.rotation;
        let t_ref = s.rotation.transpose() * (t.translation - s.translation);
        assert!(rel.rotation.abs_diff_eq(r_ref, 1e-12));
        assert!((rel.translation - t_ref).length() < 1e-12);
    }

    #[test]
    fn row_major_round_trip() {
        let p = sample();
        let q = Pose::from_row_major_4x4(&p.to_row_major_4x4()).unwrap();
        assert!(q.rotation.abs_diff_eq(p.rotation, 1e-12) && q.translation == p.translation);
        let m = p.to_row_major_4x4();
        assert_eq!(m[3], 1.0);
        assert_eq!(m[7], -2.0);
        assert_eq!(m[11], 0.5);
    }

    #[test]
    fn nan_and_skew_poses_are_rejected() {
        let mut m = Pose::IDENTITY.to_row_major_4x4();
        m[7] = f64::NAN;
        assert!(matches!(
            Pose::from_row_major_4x4(&m),
            Err(PoseError::NotFinite { index: 7, .. })
        ));
        let mut m = Pose::IDENTITY.to_row_major_4x4();
        m[1] = 0.01;
        assert!(matches!(
            Pose::from_row_major_4x4(&m),
            Err(PoseError::NotOrthonormal { .. })
        ));
        let mut m = Pose::IDENTITY.to_row_major_4x4();
        m[15] = 2.0;
        assert!(matches!(
            Pose::from_row_major_4x4(&m),
            Err(PoseError::BadBottomRow { .. })
        ));
    }

    #[test]
    fn quaternion_of_90_degrees_about_z() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let p = Pose::from_translation_quaternion(DVec3::ZERO, [0.0, 0.0, s, s]).unwrap();
        let x = p.transform_vector(DVec3::X);
        assert!((x - DVec3::Y).length() < 1e-12);
        assert!((p.rotation_angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
