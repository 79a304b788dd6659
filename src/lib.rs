//! planemvs: streaming, real-time 3D plane reconstruction from posed video.
//!
//! An implementation of "PlaneMVS: 3D Plane Reconstruction from Multi-View Stereo" (CVPR 2022) inside
//! a live pipeline. See `README.md` for the commands and `docs/DESIGN.md` for the architecture.

// Public modules:
pub mod classes;
pub mod dataset;
pub mod detect;
pub mod eval;
pub mod export;
pub mod frame;
pub mod fusion;
pub mod geometry;
pub mod mvs;
pub mod pipeline;
pub mod raster;
pub mod reconstruct;
pub mod select;
mod stats;
pub mod synth;
pub mod transport;
#[cfg(feature = "rerun")]
pub mod viz;

// Public items:
pub use classes::PlaneClass;
pub use frame::{FrameError, PosedFrame};
pub use geometry::{CamPlane, Intrinsics, Pose, WorldPlane};
pub use raster::{DepthMap, Raster};
