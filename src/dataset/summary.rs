//! What `planemvs info` reports about a sequence.

use super::{DatasetError, FrameSource};
use rayon::prelude::*;
use serde::Serialize;

/// A summary of a sequence: layout, size, camera, trajectory and depth coverage.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Layout name.
    pub layout: String,
    /// Usable frames.
    pub frames: usize,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Length of the camera path, metres.
    pub trajectory_m: f64,
    /// Mean distance between consecutive camera centres, metres.
    pub mean_baseline_m: f64,
    /// Mean fraction of valid depth pixels over frames that have depth (0 when none has).
    pub depth_coverage: f64,
    /// Frames skipped while indexing.
    pub skipped: usize,
    /// Frames whose depth failed to decode.
    pub depth_errors: usize,
}

impl Summary {
    /// Computes the summary; decodes every depth map (in parallel) for the coverage.
    pub fn compute(source: &dyn FrameSource) -> Result<Self, DatasetError> {
        let k = source.intrinsics();
        let mut centres = Vec::with_capacity(source.len());
        for i in 0..source.len() {
            centres.push(source.meta(i)?.world_from_cam.translation);
        }
        let trajectory_m: f64 = centres.windows(2).map(|w| (w[1] - w[0]).length()).sum();
        let mean_baseline_m = if centres.len() > 1 {
            trajectory_m / (centres.len() - 1) as f64
        } else {
            0.0
        };
        let coverage: Vec<Option<Result<f64, ()>>> = (0..source.len())
            .into_par_iter()
            .map(|i| match source.read_depth(i) {
                Ok(Some(d)) => Some(Ok(d.valid_fraction())),
                Ok(None) => None,
                Err(_) => Some(Err(())),
            })
            .collect();
        let ok: Vec<f64> = coverage.iter().flatten().filter_map(|r| r.ok()).collect();
        let depth_errors = coverage.iter().flatten().filter(|r| r.is_err()).count();
        let depth_coverage = if ok.is_empty() {
            0.0
        } else {
            ok.iter().sum::<f64>() / ok.len() as f64
        };
        Ok(Self {
            layout: source.layout().name().to_string(),
            frames: source.len(),
            width: k.width,
            height: k.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            trajectory_m,
            mean_baseline_m,
            depth_coverage,
            skipped: source.skipped().len(),
            depth_errors,
        })
    }
}
