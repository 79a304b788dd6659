//! Camera geometry: intrinsics (and their scaling between resolutions), camera-to-world poses, and
//! planes in both the camera form `p = n / e` used by the plane sweep and the world form (unit normal
//! and offset) used by the global map.
//!
//! Every convention of `DESIGN.md` lives here once: pixel centres at integer coordinates, OpenCV camera
//! axes (x right, y down, z forward), poses as `world_from_cam`, the homography
//! `H = K_s (R − t pᵀ) K_t⁻¹` with `(R, t) = src_from_tgt`, and `D = −1 / (pᵀ K⁻¹ x̃)`.
//! Pose composition is `f64` (long trajectories accumulate error); per-pixel work is `f32`.

pub mod floor;
pub mod gravity;
mod intrinsics;
pub mod manhattan;
pub mod plane;
pub mod pose;

pub use floor::FloorEstimator;
pub use gravity::UpEstimator;
pub use intrinsics::{Intrinsics, IntrinsicsError};
pub use manhattan::ManhattanEstimator;
pub use plane::{CamPlane, PlaneFit, WorldPlane, fit_plane};
pub use pose::{Pose, PoseError};

/// A 3×3 matrix as nine numbers in **row-major** order (`m[3 * row + col]`), the layout used by
/// files and wire formats. glam matrices are column-major; convert only through [`mat3_from_row_major`]
/// and [`row_major_from_mat3`].
pub type RowMajor3 = [f64; 9];

/// glam matrix from a row-major 3×3 array.
pub fn mat3_from_row_major(m: &RowMajor3) -> glam::DMat3 {
    glam::DMat3::from_cols_array(m).transpose()
}

/// Row-major 3×3 array from a glam matrix.
pub fn row_major_from_mat3(m: &glam::DMat3) -> RowMajor3 {
    m.transpose().to_cols_array()
}
