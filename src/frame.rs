//! The unit of work of the pipeline: one posed RGB frame with optional sensor depth.

use crate::geometry::{Intrinsics, IntrinsicsError, Pose, PoseError};
use crate::raster::DepthMap;
use image::RgbImage;

/// Why a frame is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// The colour image does not have the size the intrinsics were given for.
    #[error("colour image is {got_width}×{got_height} but the intrinsics are for {width}×{height}")]
    ColourSize {
        /// Intrinsics width.
        width: u32,
        /// Intrinsics height.
        height: u32,
        /// Image width.
        got_width: u32,
        /// Image height.
        got_height: u32,
    },
    /// The depth map does not have the colour image's size.
    #[error("depth map is {got_width}×{got_height} but the colour image is {width}×{height}")]
    DepthSize {
        /// Colour width.
        width: u32,
        /// Colour height.
        height: u32,
        /// Depth width.
        got_width: u32,
        /// Depth height.
        got_height: u32,
    },
    /// A depth value is NaN, infinite or negative.
    #[error("depth at pixel ({x}, {y}) is {value}; depth must be finite and ≥ 0 (0 = invalid)")]
    BadDepth {
        /// Column.
        x: u32,
        /// Row.
        y: u32,
        /// The value.
        value: f32,
    },
    /// Bad intrinsics.
    #[error("intrinsics: {0}")]
    Intrinsics(#[from] IntrinsicsError),
    /// Bad pose.
    #[error("pose: {0}")]
    Pose(#[from] PoseError),
}

/// One posed frame. Shared between stages as `Arc<PosedFrame>`, never copied.
#[derive(Debug, Clone)]
pub struct PosedFrame {
    /// Frame id, unique and increasing within a stream.
    pub id: u64,
    /// Capture time, nanoseconds (any fixed epoch; non-decreasing within a stream).
    pub timestamp_ns: i64,
    /// Colour image, 8-bit RGB.
    pub rgb: RgbImage,
    /// Optional sensor / ground-truth depth, metres, 0 = invalid, same size as `rgb`.
    pub depth: Option<DepthMap>,
    /// Intrinsics for the size of `rgb`.
    pub intrinsics: Intrinsics,
    /// Camera pose, camera-to-world.
    pub world_from_cam: Pose,
}

impl PosedFrame {
    /// Builds a frame and validates it.
    pub fn new(
        id: u64,
        timestamp_ns: i64,
        rgb: RgbImage,
        depth: Option<DepthMap>,
        intrinsics: Intrinsics,
        world_from_cam: Pose,
    ) -> Result<Self, FrameError> {
        let frame = Self {
            id,
            timestamp_ns,
            rgb,
            depth,
            intrinsics,
            world_from_cam,
        };
        frame.validate()?;
        Ok(frame)
    }

    /// Checks that sizes agree, intrinsics are finite with positive focal lengths, the rotation is
    /// orthonormal within [`crate::geometry::pose::ROTATION_TOLERANCE`] and depths are finite and ≥ 0.
    pub fn validate(&self) -> Result<(), FrameError> {
        self.intrinsics.validate()?;
        let (w, h) = self.rgb.dimensions();
        if (w, h) != (self.intrinsics.width, self.intrinsics.height) {
            return Err(FrameError::ColourSize {
                width: self.intrinsics.width,
                height: self.intrinsics.height,
                got_width: w,
                got_height: h,
            });
        }
        self.world_from_cam.validate()?;
        if let Some(depth) = &self.depth {
            if depth.size() != (w, h) {
                return Err(FrameError::DepthSize {
                    width: w,
                    height: h,
                    got_width: depth.width(),
                    got_height: depth.height(),
                });
            }
            if let Some(i) = depth
                .as_slice()
                .iter()
                .position(|d| !(d.is_finite() && *d >= 0.0))
            {
                return Err(FrameError::BadDepth {
                    x: (i % w as usize) as u32,
                    y: (i / w as usize) as u32,
                    value: depth.as_slice()[i],
                });
            }
        }
        Ok(())
    }

    /// `(width, height)` of the frame.
    pub fn size(&self) -> (u32, u32) {
        self.rgb.dimensions()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raster::Raster;

    fn k(w: u32, h: u32) -> Intrinsics {
        Intrinsics::new(100.0, 100.0, w as f64 / 2.0, h as f64 / 2.0, w, h).unwrap()
    }

    #[test]
    fn a_consistent_frame_validates() {
        let f = PosedFrame::new(
            1,
            0,
            RgbImage::new(8, 6),
            Some(Raster::filled(8, 6, 1.5)),
            k(8, 6),
            Pose::IDENTITY,
        );
        assert!(f.is_ok());
    }

    #[test]
    fn size_mismatches_are_named() {
        let e =
            PosedFrame::new(1, 0, RgbImage::new(8, 6), None, k(9, 6), Pose::IDENTITY).unwrap_err();
        assert!(matches!(
            e,
            FrameError::ColourSize {
                got_width: 8,
                width: 9,
                ..
            }
        ));
        let e = PosedFrame::new(
            1,
            0,
            RgbImage::new(8, 6),
            Some(Raster::filled(4, 3, 1.0)),
            k(8, 6),
            Pose::IDENTITY,
        )
        .unwrap_err();
        assert!(matches!(e, FrameError::DepthSize { got_width: 4, .. }));
    }

    #[test]
    fn nan_depth_and_bad_rotation_are_rejected() {
        let mut depth = Raster::filled(8, 6, 1.0f32);
        *depth.get_mut(3, 2) = f32::NAN;
        let e = PosedFrame::new(
            1,
            0,
            RgbImage::new(8, 6),
            Some(depth),
            k(8, 6),
            Pose::IDENTITY,
        )
        .unwrap_err();
        assert!(matches!(e, FrameError::BadDepth { x: 3, y: 2, .. }));
        let mut pose = Pose::IDENTITY;
        pose.rotation.x_axis.x = 1.1;
        let e = PosedFrame::new(1, 0, RgbImage::new(8, 6), None, k(8, 6), pose).unwrap_err();
        assert!(matches!(
            e,
            FrameError::Pose(PoseError::NotOrthonormal { .. })
        ));
    }
}
