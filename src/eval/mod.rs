//! The paper's evaluation metrics, exactly as `planemvs_reference.md` §8 states them: depth metrics
//! (§8.1), plane detection AP with depth thresholds (§8.2), semantic mAP with its per-class skipping
//! rule (§8.3) and segmentation VOI / RI / SC (§8.4). Every metric is computed per image and then
//! averaged over images.
//!
//! Inputs are plain slices over the full-resolution image (row-major): GT plane-instance labels
//! (`u16`, 0 = no plane), GT depth (0 = invalid), predicted binary masks with scores and classes,
//! and the predicted depth the masks are scored with.

pub mod clean;
mod depth;
pub mod dump;
pub mod map;
pub mod map_depth;
pub mod planes;
pub mod runner;
mod segmentation;
mod semantic;

pub use depth::{
    AbsRelShare, DepthAccumulator, DepthMetrics, ShareAccumulator, abs_rel_shares, depth_metrics,
};
pub use planes::{
    AP_DEPTH_THRESHOLDS_M, GtDetection, GtDetectionAccumulator, GtPlaneDetection, PlaneAp,
    PlaneApAccumulator, plane_ap_and_detections, plane_ap_image,
};
pub use segmentation::{SegMetrics, SegmentationAccumulator, segmentation_metrics};
pub use semantic::SemanticMapAccumulator;

use crate::classes::PlaneClass;

/// Depth above which a GT pixel is valid, metres (§8.1).
pub const VALID_DEPTH_MIN: f32 = 1e-4;

/// One predicted plane instance as the metrics see it.
#[derive(Debug, Clone, Copy)]
pub struct EvalPrediction<'a> {
    /// Detection score (higher first).
    pub score: f32,
    /// Semantic class, if the detector assigned one.
    pub class: Option<PlaneClass>,
    /// Binary mask over the full image, row-major.
    pub mask: &'a [bool],
}

/// Ground truth of one image.
#[derive(Debug, Clone, Copy)]
pub struct EvalGroundTruth<'a> {
    /// Plane id per pixel, 0 = no plane.
    pub labels: &'a [u16],
    /// Class of each plane id present (ids missing here have no class and count only for AP).
    pub classes: &'a [(u16, PlaneClass)],
    /// GT depth, metres, 0 = invalid.
    pub depth: &'a [f32],
}

/// Pairwise overlap statistics between the GT planes and the predictions of one image, over
/// valid-depth pixels (the quantities of §8.2 step 4).
#[derive(Debug, Clone)]
pub(crate) struct PairStats {
    /// GT plane ids, in ascending id order (index i).
    pub gt_ids: Vec<u16>,
    /// Predictions sorted by score, descending (stable): original indices.
    pub order: Vec<usize>,
    /// `|G_i ∩ M_j ∩ valid|`, row-major `[i * n_pred + j]` with j in score order.
    pub inter: Vec<f64>,
    /// Σ over `G_i ∩ M_j ∩ valid` of `|D_gt − D_pred|`.
    pub err: Vec<f64>,
    /// `|G_i ∩ valid|`.
    pub gt_valid: Vec<f64>,
    /// `|G_i|` (all pixels).
    pub gt_full: Vec<f64>,
    /// `|M_j ∩ valid|`, j in score order.
    pub pred_valid: Vec<f64>,
}

impl PairStats {
    pub fn new(gt: &EvalGroundTruth, preds: &[EvalPrediction], pred_depth: Option<&[f32]>) -> Self {
        let mut gt_ids: Vec<u16> = Vec::new();
        let mut dense = vec![u32::MAX; 1 << 16];
        let mut seen = vec![false; 1 << 16];
        for &l in gt.labels {
            if l != 0 && !seen[l as usize] {
                seen[l as usize] = true;
                gt_ids.push(l);
            }
        }
        gt_ids.sort_unstable();
        for (i, &id) in gt_ids.iter().enumerate() {
            dense[id as usize] = i as u32;
        }
        let n_gt = gt_ids.len();
        let mut gt_valid = vec![0.0; n_gt];
        let mut gt_full = vec![0.0; n_gt];
        for (x, &l) in gt.labels.iter().enumerate() {
            if l != 0 {
                let i = dense[l as usize] as usize;
                gt_full[i] += 1.0;
                if gt.depth[x] > VALID_DEPTH_MIN {
                    gt_valid[i] += 1.0;
                }
            }
        }
        let mut order: Vec<usize> = (0..preds.len()).collect();
        order.sort_by(|&a, &b| preds[b].score.total_cmp(&preds[a].score));
        let n_pred = preds.len();
        let mut inter = vec![0.0; n_gt * n_pred];
        let mut err = vec![0.0; n_gt * n_pred];
        let mut pred_valid = vec![0.0; n_pred];
        for (j, &p) in order.iter().enumerate() {
            for (x, _) in preds[p].mask.iter().enumerate().filter(|(_, m)| **m) {
                let d_gt = gt.depth[x];
                if d_gt <= VALID_DEPTH_MIN {
                    continue;
                }
                pred_valid[j] += 1.0;
                let l = gt.labels[x];
                if l != 0 {
                    let i = dense[l as usize] as usize;
                    inter[i * n_pred + j] += 1.0;
                    if let Some(d) = pred_depth {
                        err[i * n_pred + j] += f64::from((d_gt - d[x]).abs());
                    }
                }
            }
        }
        Self {
            gt_ids,
            order,
            inter,
            err,
            gt_valid,
            gt_full,
            pred_valid,
        }
    }

    pub fn n_pred(&self) -> usize {
        self.order.len()
    }

    /// IoU over valid pixels of GT i and the j-th prediction in score order.
    pub fn iou(&self, i: usize, j: usize) -> f64 {
        let n = self.n_pred();
        let inter = self.inter[i * n + j];
        let union = self.gt_valid[i] + self.pred_valid[j] - inter;
        inter / (union + 1e-10)
    }

    /// Mean absolute depth error over the valid overlap (1e10 without overlap).
    pub fn depth_error(&self, i: usize, j: usize) -> f64 {
        let n = self.n_pred();
        let inter = self.inter[i * n + j];
        if inter < 1e-4 {
            return 1e10;
        }
        self.err[i * n + j] / inter.max(1e-4)
    }
}

/// Area under the precision envelope by the reverse walk of §8.2 step 6 (also used by §8.3):
/// `AP += (prevR − R_r)·maxP; maxP = max(maxP, P_r); prevR = R_r` from the last rank to the first,
/// starting at prevR = 1, maxP = 0, then `AP += prevR·maxP`.
pub(crate) fn interpolated_ap(precision: &[f64], recall: &[f64]) -> f64 {
    let mut ap = 0.0;
    let mut max_p = 0.0f64;
    let mut prev_r = 1.0;
    for r in (0..precision.len()).rev() {
        ap += (prev_r - recall[r]) * max_p;
        max_p = max_p.max(precision[r]);
        prev_r = recall[r];
    }
    ap + prev_r * max_p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolated_ap_by_hand() {
        // Ranks: P = [0, 0.5], R = [0, 1] → AP = 0.5 (the envelope is 0.5 over (0, 1]).
        assert!((interpolated_ap(&[0.0, 0.5], &[0.0, 1.0]) - 0.5).abs() < 1e-12);
        // P = [1, 0.5, 0.667], R = [1/3, 1/3, 2/3]: envelope 1 on [0,1/3], 0.667 on (1/3, 2/3].
        let ap = interpolated_ap(&[1.0, 0.5, 2.0 / 3.0], &[1.0 / 3.0, 1.0 / 3.0, 2.0 / 3.0]);
        assert!(
            (ap - (1.0 / 3.0 + (1.0 / 3.0) * (2.0 / 3.0))).abs() < 1e-12,
            "{ap}"
        );
        assert_eq!(interpolated_ap(&[], &[]), 0.0);
    }
}
