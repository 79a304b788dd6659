//! What reconstruction reads of one frame on the detector grid: each pixel's ray, its plane-MVS
//! plane and inverse depth, whether its own cost curve matched, and relative inverse-depth
//! residuals to a plane.

use super::MIN_RELIABLE;
use crate::geometry::Intrinsics;
use crate::mvs::MvsOutput;
use crate::raster::Raster;
use glam::{DVec3, Vec3};

/// The MVS output of one frame seen on the detector grid (nearest working pixel where the grids
/// differ).
pub struct FrameGrid<'a> {
    /// The grid camera (the image's intrinsics downscaled to the grid).
    pub k: Intrinsics,
    /// Grid width and height.
    pub size: (u32, u32),
    mvs: &'a MvsOutput,
    min_matchability: f32,
}

impl<'a> FrameGrid<'a> {
    /// The grid of `size` with camera `k` over `mvs`; a pixel is reliable where its matchability
    /// is at least `min_matchability`.
    pub fn new(k: Intrinsics, size: (u32, u32), mvs: &'a MvsOutput, min_matchability: f32) -> Self {
        Self {
            k,
            size,
            mvs,
            min_matchability,
        }
    }

    /// Number of grid pixels.
    pub fn len(&self) -> usize {
        self.size.0 as usize * self.size.1 as usize
    }

    /// The value of an MVS working-resolution raster at grid pixel (x, y).
    #[inline]
    fn at<T: Copy>(&self, work: &Raster<T>, x: u32, y: u32) -> T {
        let ((mw, mh), (gw, gh)) = (work.size(), self.size);
        *work.get((x * mw / gw).min(mw - 1), (y * mh / gh).min(mh - 1))
    }

    /// The ray `K⁻¹ (x, y, 1)` of a grid pixel.
    #[inline]
    pub fn ray(&self, x: u32, y: u32) -> DVec3 {
        self.k.ray(f64::from(x), f64::from(y))
    }

    /// The pixel's MVS plane as `q = −p` (`qᵀX = 1`).
    #[inline]
    pub fn q(&self, x: u32, y: u32) -> Vec3 {
        -Vec3::from_array(self.at(&self.mvs.planes_work, x, y))
    }

    /// The pixel's MVS inverse depth along its ray, `qᵀr` (may be non-finite or ≤ 0).
    #[inline]
    pub fn inverse_depth(&self, x: u32, y: u32) -> f64 {
        f64::from(self.q(x, y).dot(self.ray(x, y).as_vec3()))
    }

    /// Whether the pixel's own cost curve matched (it is not textureless).
    #[inline]
    pub fn reliable(&self, x: u32, y: u32) -> bool {
        self.at(&self.mvs.matchability_work, x, y) >= self.min_matchability
    }

    /// Relative inverse-depth residual of the pixel's MVS depth to the plane `q`, where the plane
    /// lies in front of the camera there.
    #[inline]
    pub fn residual(&self, q: DVec3, x: u32, y: u32) -> Option<f32> {
        relative_residual(q, self.ray(x, y), self.inverse_depth(x, y)).map(|r| r as f32)
    }
}

/// Relative inverse-depth residual `|s − qᵀr| / qᵀr` of a pixel with ray `r` and inverse depth
/// `s` to the plane `q`, where the plane lies in front of the camera there and `s` is finite.
#[inline]
pub fn relative_residual(q: DVec3, r: DVec3, s: f64) -> Option<f64> {
    let s_plane = q.dot(r);
    (s_plane > 0.0 && s.is_finite()).then(|| ((s - s_plane) / s_plane).abs())
}

/// Relative inverse-depth residuals of a region's pixels, the reliable ones (matched by texture of
/// their own) kept apart.
#[derive(Default)]
pub struct Residuals {
    /// Every pixel's.
    pub all: Vec<f32>,
    reliable: Vec<f32>,
}

impl Residuals {
    /// Adds one pixel's residual.
    pub fn push(&mut self, r: f32, reliable: bool) {
        self.all.push(r);
        if reliable {
            self.reliable.push(r);
        }
    }

    /// The median over the reliable pixels where there are at least [`MIN_RELIABLE`] and at least
    /// `min_fraction` of all ([`super::ReconstructConfig::min_reliable_fraction`]); else over all.
    /// `None` without any.
    pub fn median(mut self, min_fraction: f32) -> Option<f32> {
        let enough = (min_fraction * self.all.len() as f32).ceil() as usize;
        let r = if self.reliable.len() >= MIN_RELIABLE.max(enough) {
            &mut self.reliable
        } else {
            &mut self.all
        };
        if r.is_empty() {
            return None;
        }
        let mid = r.len() / 2;
        Some(*r.select_nth_unstable_by(mid, f32::total_cmp).1)
    }
}
