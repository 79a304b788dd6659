//! Pinhole intrinsics bound to one image size.

use glam::{DMat3, DVec3, Mat3};
use serde::{Deserialize, Serialize};

/// What is wrong with a set of intrinsics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntrinsicsError {
    /// A focal length or principal point is NaN or infinite.
    #[error("intrinsics field `{field}` is not finite ({value})")]
    NotFinite {
        /// Field name (`fx`, `fy`, `cx`, `cy`).
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A focal length is zero or negative.
    #[error("focal length `{field}` must be positive, got {value}")]
    NonPositiveFocal {
        /// `fx` or `fy`.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// Width or height is zero.
    #[error("image size must be positive, got {width}×{height}")]
    EmptyImage {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
}

/// Pinhole intrinsics for one image size. Pixel centres sit at integer coordinates:
/// pixel (u, v) = (column, row) projects from the ray `K⁻¹ (u, v, 1)ᵀ`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x (column), pixels.
    pub cx: f64,
    /// Principal point y (row), pixels.
    pub cy: f64,
    /// Image width these intrinsics belong to, pixels.
    pub width: u32,
    /// Image height these intrinsics belong to, pixels.
    pub height: u32,
}

impl Intrinsics {
    /// Intrinsics after checking that every value is finite, focal lengths are positive and the image
    /// is not empty.
    pub fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: u32,
        height: u32,
    ) -> Result<Self, IntrinsicsError> {
        let k = Self {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        };
        k.validate()?;
        Ok(k)
    }

    /// Checks the invariants of [`Intrinsics::new`] (for values built or deserialised directly).
    pub fn validate(&self) -> Result<(), IntrinsicsError> {
        for (field, value) in [
            ("fx", self.fx),
            ("fy", self.fy),
            ("cx", self.cx),
            ("cy", self.cy),
        ] {
            if !value.is_finite() {
                return Err(IntrinsicsError::NotFinite { field, value });
            }
        }
        for (field, value) in [("fx", self.fx), ("fy", self.fy)] {
            if value <= 0.0 {
                return Err(IntrinsicsError::NonPositiveFocal { field, value });
            }
        }
        if self.width == 0 || self.height == 0 {
            return Err(IntrinsicsError::EmptyImage {
                width: self.width,
                height: self.height,
            });
        }
        Ok(())
    }

    /// The 3×3 camera matrix K (f64).
    pub fn k(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::new(self.fx, 0.0, 0.0),
            DVec3::new(0.0, self.fy, 0.0),
            DVec3::new(self.cx, self.cy, 1.0),
        )
    }

    /// K⁻¹ (f64), in closed form.
    pub fn k_inv(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::new(1.0 / self.fx, 0.0, 0.0),
            DVec3::new(0.0, 1.0 / self.fy, 0.0),
            DVec3::new(-self.cx / self.fx, -self.cy / self.fy, 1.0),
        )
    }

    /// K as `f32` for per-pixel work.
    pub fn k_f32(&self) -> Mat3 {
        self.k().as_mat3()
    }

    /// K⁻¹ as `f32` for per-pixel work.
    pub fn k_inv_f32(&self) -> Mat3 {
        self.k_inv().as_mat3()
    }

    /// The viewing ray `K⁻¹ (u, v, 1)ᵀ` of pixel (u, v) (z component 1).
    pub fn ray(&self, u: f64, v: f64) -> DVec3 {
        DVec3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// Projects a camera-frame point to pixel coordinates; `None` when it is not in front of the
    /// camera (z ≤ 0).
    pub fn project(&self, x_in_cam: DVec3) -> Option<(f64, f64)> {
        if x_in_cam.z <= 0.0 {
            return None;
        }
        Some((
            self.fx * x_in_cam.x / x_in_cam.z + self.cx,
            self.fy * x_in_cam.y / x_in_cam.z + self.cy,
        ))
    }

    /// The same camera described for an image resampled to `width × height` (the one scaling
    /// function of the project).
    ///
    /// With pixel centres at integer coordinates, pixel u of the original covers `[u − ½, u + ½]`, so
    /// a resampling by `s = width / self.width` maps `u ↦ (u + ½)·s − ½`: `fx' = s·fx`,
    /// `cx' = (cx + ½)·s − ½` (and likewise in y). For an 8×8 average pool this puts output pixel i at
    /// the centre `8i + 3.5` of its cell. (The reference implementation instead forces
    /// `cx' = w/2, cy' = h/2`; we keep the exact form.)
    pub fn scaled_to(&self, width: u32, height: u32) -> Self {
        let sx = f64::from(width) / f64::from(self.width);
        let sy = f64::from(height) / f64::from(self.height);
        Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            width,
            height,
        }
    }

    /// Scales to `1 / factor` of the size (e.g. 4 or 8 for a pooled feature map), the size rounded
    /// down. The focal length and principal point use the exact ratio `1 / factor` (the pooling
    /// cell), which equals [`Intrinsics::scaled_to`] whenever the size divides.
    pub fn downscaled(&self, factor: u32) -> Self {
        let factor = factor.max(1);
        let s = 1.0 / f64::from(factor);
        Self {
            fx: self.fx * s,
            fy: self.fy * s,
            cx: (self.cx + 0.5) * s - 0.5,
            cy: (self.cy + 0.5) * s - 0.5,
            width: (self.width / factor).max(1),
            height: (self.height / factor).max(1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hololens() -> Intrinsics {
        Intrinsics::new(495.5678, 495.4820, 269.5029, 169.1941, 540, 360).unwrap()
    }

    #[test]
    fn k_times_k_inv_is_identity() {
        let k = hololens();
        let id = k.k() * k.k_inv();
        assert!(id.abs_diff_eq(DMat3::IDENTITY, 1e-12), "{id:?}");
    }

    #[test]
    fn projecting_a_ray_returns_the_pixel() {
        let k = hololens();
        let (u, v) = k.project(k.ray(123.0, 45.0) * 3.7).unwrap();
        assert!((u - 123.0).abs() < 1e-9 && (v - 45.0).abs() < 1e-9);
    }

    #[test]
    fn point_behind_camera_does_not_project() {
        assert!(hololens().project(DVec3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn scaling_by_half_uses_the_pixel_centre_convention() {
        // 640×480, fx = 577, cx = 319.5 (the exact centre) → 320×240: fx = 288.5, cx = 159.5.
        let k = Intrinsics::new(577.0, 578.0, 319.5, 239.5, 640, 480).unwrap();
        let h = k.scaled_to(320, 240);
        assert_eq!((h.fx, h.fy, h.cx, h.cy), (288.5, 289.0, 159.5, 119.5));
        assert_eq!((h.width, h.height), (320, 240));
    }

    #[test]
    fn eighth_resolution_puts_pixel_zero_at_the_centre_of_its_cell() {
        // Full-res pixel 3.5 (centre of the first 8×8 cell) must map to pooled pixel 0.
        let k = Intrinsics::new(577.0, 577.0, 320.0, 240.0, 640, 480).unwrap();
        let e = k.downscaled(8);
        assert_eq!((e.width, e.height), (80, 60));
        // Same ray: full-res u = 3.5 and pooled u = 0.
        let a = k.ray(3.5, 3.5);
        let b = e.ray(0.0, 0.0);
        assert!((a - b).length() < 1e-12, "{a:?} vs {b:?}");
        assert!((e.cx - 39.5625).abs() < 1e-12);
    }

    #[test]
    fn scaling_there_and_back_is_identity() {
        let k = hololens();
        let back = k.scaled_to(135, 90).scaled_to(540, 360);
        assert!((back.fx - k.fx).abs() < 1e-9 && (back.cx - k.cx).abs() < 1e-9);
        assert!((back.cy - k.cy).abs() < 1e-9 && (back.fy - k.fy).abs() < 1e-9);
    }

    #[test]
    fn invalid_intrinsics_are_rejected_with_the_field() {
        assert!(matches!(
            Intrinsics::new(f64::NAN, 1.0, 0.0, 0.0, 10, 10),
            Err(IntrinsicsError::NotFinite { field: "fx", .. })
        ));
        assert!(matches!(
            Intrinsics::new(1.0, -2.0, 0.0, 0.0, 10, 10),
            Err(IntrinsicsError::NonPositiveFocal { field: "fy", .. })
        ));
        assert!(matches!(
            Intrinsics::new(1.0, 2.0, 0.0, 0.0, 0, 10),
            Err(IntrinsicsError::EmptyImage { .. })
        ));
    }
}
