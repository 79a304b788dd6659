//! Segmentation metrics VOI / RI / SC (§8.4, as PlaneRCNN's `evaluateMasksTensor` and PlaneMVS's
//! `evaluate_seg.py`): GT and predicted masks each get an extra "non-planar" segment (the complement
//! of their union), and all counts are over valid-depth pixels.

use super::{EvalGroundTruth, EvalPrediction, VALID_DEPTH_MIN};
use serde::Serialize;

/// Variation of information, Rand index and segmentation covering of one image.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SegMetrics {
    /// Variation of information (bits; lower is better).
    pub voi: f64,
    /// Rand index (higher is better).
    pub ri: f64,
    /// Segmentation covering (higher is better).
    pub sc: f64,
}

/// VOI / RI / SC of one image; `None` when it has fewer than two valid pixels.
pub fn segmentation_metrics(gt: &EvalGroundTruth, preds: &[EvalPrediction]) -> Option<SegMetrics> {
    let mut gt_ids: Vec<u16> = gt.labels.iter().copied().filter(|l| *l != 0).collect();
    gt_ids.sort_unstable();
    gt_ids.dedup();
    let mut dense = vec![usize::MAX; 1 << 16];
    for (i, id) in gt_ids.iter().enumerate() {
        dense[*id as usize] = i;
    }
    let ng = gt_ids.len() + 1; // + non-planar
    let np = preds.len() + 1;
    let n_px = gt.labels.len();
    let gt_of = |x: usize| {
        let l = gt.labels[x];
        if l == 0 { ng - 1 } else { dense[l as usize] }
    };
    let valid: Vec<bool> = gt.depth.iter().map(|d| *d > VALID_DEPTH_MIN).collect();
    let mut covered = vec![false; n_px];
    let mut inter = vec![0.0f64; ng * np];
    let mut pred_area = vec![0.0f64; np];
    let mut gt_area = vec![0.0f64; ng];
    for (j, p) in preds.iter().enumerate() {
        for (x, _) in p.mask.iter().enumerate().filter(|(_, m)| **m) {
            covered[x] = true;
            if valid[x] {
                inter[gt_of(x) * np + j] += 1.0;
                pred_area[j] += 1.0;
            }
        }
    }
    for x in (0..n_px).filter(|&x| valid[x]) {
        gt_area[gt_of(x)] += 1.0;
        if !covered[x] {
            inter[gt_of(x) * np + np - 1] += 1.0;
            pred_area[np - 1] += 1.0;
        }
    }
    let n: f64 = inter.iter().sum();
    if n < 2.0 {
        return None;
    }
    let row = |i: usize| (0..np).map(|j| inter[i * np + j]).sum::<f64>();
    let col = |j: usize| (0..ng).map(|i| inter[i * np + j]).sum::<f64>();
    let sum_rows_sq: f64 = (0..ng).map(|i| row(i).powi(2)).sum();
    let sum_cols_sq: f64 = (0..np).map(|j| col(j).powi(2)).sum();
    let sum_sq: f64 = inter.iter().map(|v| v * v).sum();
    let ri = 1.0 - ((sum_cols_sq + sum_rows_sq) / 2.0 - sum_sq) / (n * (n - 1.0) / 2.0);

    let m1: Vec<f64> = (0..ng).map(|i| row(i) / n).collect();
    let m2: Vec<f64> = (0..np).map(|j| col(j) / n).collect();
    let entropy =
        |m: &[f64]| -> f64 { m.iter().filter(|p| **p > 0.0).map(|p| -p * p.log2()).sum() };
    let mut mi = 0.0;
    for i in 0..ng {
        for j in 0..np {
            let joint = inter[i * np + j] / n;
            let b = m1[i] * m2[j];
            if joint.min(b) > 1e-8 {
                mi += joint * (joint.max(1e-8) / b.max(1e-8)).log2();
            }
        }
    }
    let voi = entropy(&m1) + entropy(&m2) - 2.0 * mi;

    let iou = |i: usize, j: usize| {
        let v = inter[i * np + j];
        v / (gt_area[i] + pred_area[j] - v).max(1.0)
    };
    let sc_gt: f64 = (0..ng)
        .map(|i| (0..np).map(|j| iou(i, j)).fold(0.0, f64::max) * gt_area[i].max(1e-4))
        .sum::<f64>()
        / n;
    let sc_pred: f64 = (0..np)
        .map(|j| (0..ng).map(|i| iou(i, j)).fold(0.0, f64::max) * pred_area[j].max(1e-4))
        .sum::<f64>()
        / n;
    Some(SegMetrics {
        voi,
        ri,
        sc: (sc_gt + sc_pred) / 2.0,
    })
}

/// Averages VOI / RI / SC over images.
#[derive(Debug, Clone, Default)]
pub struct SegmentationAccumulator {
    sum: SegMetrics,
    images: usize,
}

impl SegmentationAccumulator {
    /// Adds one image.
    pub fn add(&mut self, m: Option<SegMetrics>) {
        let Some(m) = m else { return };
        self.sum.voi += m.voi;
        self.sum.ri += m.ri;
        self.sum.sc += m.sc;
        self.images += 1;
    }

    /// Images counted.
    pub fn images(&self) -> usize {
        self.images
    }

    /// Mean over images.
    pub fn mean(&self) -> SegMetrics {
        let n = self.images.max(1) as f64;
        SegMetrics {
            voi: self.sum.voi / n,
            ri: self.sum.ri / n,
            sc: self.sum.sc / n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_segmentation() {
        let labels = [1u16, 1, 2, 2, 0, 0];
        let depth = [1.0f32; 6];
        let a = [true, true, false, false, false, false];
        let b = [false, false, true, true, false, false];
        let gt = EvalGroundTruth {
            labels: &labels,
            classes: &[],
            depth: &depth,
        };
        let p = |mask| EvalPrediction {
            score: 1.0,
            class: None,
            mask,
        };
        let m = segmentation_metrics(&gt, &[p(&a), p(&b)]).unwrap();
        assert!(
            m.voi.abs() < 1e-12 && (m.ri - 1.0).abs() < 1e-12 && (m.sc - 1.0).abs() < 1e-12,
            "{m:?}"
        );
    }

    #[test]
    fn imperfect_segmentation_by_hand() {
        // 4 valid pixels; GT plane {0, 1} (+ non-planar {2, 3}); prediction {0} (+ {1, 2, 3}).
        // Intersections [[1, 1], [0, 2]], N = 4.
        // RI: pixel pairs agreeing = (0,2), (0,3), (2,3) → 3/6 = 0.5.
        // VOI = H(gt) + H(pred) − 2 MI = 1 + 0.811278 − 2·0.311278 = 1.188722.
        // SC = ((0.5·2 + 2/3·2)/4 + (0.5·1 + 2/3·3)/4) / 2 = 0.604167.
        let labels = [1u16, 1, 0, 0];
        let depth = [1.0f32; 4];
        let mask = [true, false, false, false];
        let gt = EvalGroundTruth {
            labels: &labels,
            classes: &[],
            depth: &depth,
        };
        let m = segmentation_metrics(
            &gt,
            &[EvalPrediction {
                score: 1.0,
                class: None,
                mask: &mask,
            }],
        )
        .unwrap();
        assert!((m.ri - 0.5).abs() < 1e-12, "{m:?}");
        assert!((m.voi - 1.188722).abs() < 1e-6, "{m:?}");
        assert!((m.sc - 0.6041667).abs() < 1e-6, "{m:?}");
    }

    #[test]
    fn invalid_depth_pixels_do_not_count() {
        // The mismatching pixel has no depth, so the segmentation is perfect where it counts.
        let labels = [1u16, 1, 0, 0];
        let depth = [1.0f32, 0.0, 1.0, 1.0];
        let mask = [true, false, false, false];
        let gt = EvalGroundTruth {
            labels: &labels,
            classes: &[],
            depth: &depth,
        };
        let m = segmentation_metrics(
            &gt,
            &[EvalPrediction {
                score: 1.0,
                class: None,
                mask: &mask,
            }],
        )
        .unwrap();
        assert!((m.ri - 1.0).abs() < 1e-12 && m.voi.abs() < 1e-12);
    }
}
