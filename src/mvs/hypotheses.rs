//! The slanted plane hypotheses of the paper (`planemvs_reference.md` §2): a grid of plane
//! parameters p = n/e, linspace with both ends per axis, z fastest.

use crate::geometry::{Intrinsics, Pose};
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

/// Hypothesis grid settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HypothesisConfig {
    /// Values per axis. Paper: 8 (512 hypotheses).
    pub per_axis: usize,
    /// Range of p_x, 1/m. Paper: [−2, 2].
    pub x_range: [f64; 2],
    /// Range of p_y, 1/m. Paper: [−2, 2].
    pub y_range: [f64; 2],
    /// Range of p_z, 1/m. Paper (DENSER_Z): [−2, 0.5].
    pub z_range: [f64; 2],
}

impl Default for HypothesisConfig {
    fn default() -> Self {
        Self {
            per_axis: 8,
            x_range: [-2.0, 2.0],
            y_range: [-2.0, 2.0],
            z_range: [-2.0, 0.5],
        }
    }
}

/// `n` values from `lo` to `hi`, both included.
pub fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![lo],
        _ => (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect(),
    }
}

/// The hypothesis table: `p[64·i_x + 8·i_y + i_z]` for the default grid (z fastest).
#[derive(Debug, Clone, PartialEq)]
pub struct Hypotheses {
    /// Plane parameters p = n/e in the target camera, 1/m.
    pub planes: Vec<DVec3>,
}

impl Hypotheses {
    /// Builds the grid.
    pub fn new(config: &HypothesisConfig) -> Self {
        let xs = linspace(config.x_range[0], config.x_range[1], config.per_axis);
        let ys = linspace(config.y_range[0], config.y_range[1], config.per_axis);
        let zs = linspace(config.z_range[0], config.z_range[1], config.per_axis);
        let mut planes = Vec::with_capacity(xs.len() * ys.len() * zs.len());
        for &x in &xs {
            for &y in &ys {
                for &z in &zs {
                    planes.push(DVec3::new(x, y, z));
                }
            }
        }
        Self { planes }
    }

    /// Number of hypotheses.
    pub fn len(&self) -> usize {
        self.planes.len()
    }

    /// True for an empty table.
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty()
    }

    /// Per-hypothesis homographies target → source (`geometry::plane::homography`).
    pub fn homographies(
        &self,
        k_tgt: &Intrinsics,
        k_src: &Intrinsics,
        src_from_tgt: &Pose,
    ) -> Vec<DMat3> {
        self.planes
            .iter()
            .map(|p| crate::geometry::plane::homography(*p, k_tgt, k_src, src_from_tgt))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_grid_matches_the_reference_order_and_values() {
        let h = Hypotheses::new(&HypothesisConfig::default());
        assert_eq!(h.len(), 512);
        assert_eq!(h.planes[0], DVec3::new(-2.0, -2.0, -2.0));
        let z1 = -2.0 + 2.5 / 7.0;
        assert!((h.planes[1] - DVec3::new(-2.0, -2.0, z1)).length() < 1e-12);
        let y1 = -2.0 + 4.0 / 7.0;
        assert!((h.planes[8] - DVec3::new(-2.0, y1, -2.0)).length() < 1e-12);
        assert!((h.planes[64] - DVec3::new(y1, -2.0, -2.0)).length() < 1e-12);
        assert_eq!(h.planes[511], DVec3::new(2.0, 2.0, 0.5));
        // −0.2857 and 0.1429 appear as in the reference listing.
        assert!((linspace(-2.0, 2.0, 8)[3] + 0.285714).abs() < 1e-6);
        assert!((linspace(-2.0, 0.5, 8)[6] - 0.142857).abs() < 1e-6);
    }
}
