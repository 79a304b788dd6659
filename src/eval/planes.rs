//! Plane detection AP with depth thresholds (§8.2, the PlaneMVS version): a prediction is correct
//! for a GT plane when their IoU over valid-depth pixels exceeds 0.5 **and** the mean absolute depth
//! error over their valid overlap is below τ; per-image interpolated AP, averaged over images.

use super::{EvalGroundTruth, EvalPrediction, PairStats, interpolated_ap};
use serde::Serialize;

/// Depth thresholds τ in metres; the last (100 m) stands for "no depth gate" (the plain AP).
pub const AP_DEPTH_THRESHOLDS_M: [f64; 5] = [0.2, 0.4, 0.6, 0.9, 100.0];

/// Per-image AP at each threshold of [`AP_DEPTH_THRESHOLDS_M`]. `None` when the image has no GT
/// plane (the image is skipped); all zeros when it has GT planes but no prediction.
pub fn plane_ap_image(
    gt: &EvalGroundTruth,
    preds: &[EvalPrediction],
    pred_depth: &[f32],
) -> Option<[f64; 5]> {
    plane_ap_and_detections(gt, preds, pred_depth).0
}

/// One GT plane in one image: whether some prediction covers it (IoU > 0.5, the AP's criterion)
/// and whether one of those also has its mean depth error below 0.2 m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GtDetection {
    /// GT plane id.
    pub id: u16,
    /// Its pixels in the image.
    pub pixels: f64,
    /// Covered by a prediction with IoU > 0.5.
    pub found: bool,
    /// … whose mean depth error is also below 0.2 m.
    pub found_0_2: bool,
}

/// [`plane_ap_image`] and, from the same pairing, each GT plane's [`GtDetection`].
pub fn plane_ap_and_detections(
    gt: &EvalGroundTruth,
    preds: &[EvalPrediction],
    pred_depth: &[f32],
) -> (Option<[f64; 5]>, Vec<GtDetection>) {
    let stats = PairStats::new(gt, preds, Some(pred_depth));
    let n_gt = stats.gt_ids.len();
    let n_pred = stats.n_pred();
    let detections = (0..n_gt)
        .map(|i| {
            let covering = || (0..n_pred).filter(|&j| stats.iou(i, j) > 0.5);
            GtDetection {
                id: stats.gt_ids[i],
                pixels: stats.gt_full[i],
                found: covering().next().is_some(),
                found_0_2: covering().any(|j| stats.depth_error(i, j) < AP_DEPTH_THRESHOLDS_M[0]),
            }
        })
        .collect();
    (plane_ap_of(&stats), detections)
}

fn plane_ap_of(stats: &PairStats) -> Option<[f64; 5]> {
    let n_gt = stats.gt_ids.len();
    if n_gt == 0 {
        return None;
    }
    let n_pred = stats.n_pred();
    if n_pred == 0 {
        return Some([0.0; 5]);
    }
    let num_targets = stats.gt_full.iter().filter(|a| **a > 0.0).count().max(1) as f64;
    let mut out = [0.0; 5];
    for (t, &tau) in AP_DEPTH_THRESHOLDS_M.iter().enumerate() {
        let mut matched = vec![false; n_gt];
        let mut n_matched = 0usize;
        let mut precision = Vec::with_capacity(n_pred);
        let mut recall = Vec::with_capacity(n_pred);
        for j in 0..n_pred {
            for (i, m) in matched.iter_mut().enumerate() {
                if !*m && stats.depth_error(i, j) < tau && stats.iou(i, j) > 0.5 {
                    *m = true;
                    n_matched += 1;
                }
            }
            precision.push(n_matched as f64 / (j + 1) as f64);
            recall.push(n_matched as f64 / num_targets);
        }
        out[t] = interpolated_ap(&precision, &recall);
    }
    Some(out)
}

/// Mean of per-image AP over images with GT planes.
#[derive(Debug, Clone, Default)]
pub struct PlaneApAccumulator {
    sum: [f64; 5],
    images: usize,
}

/// Dataset AP at each depth threshold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlaneAp {
    /// AP with τ = 0.2 m.
    #[serde(rename = "0.2")]
    pub ap_0_2: f64,
    /// AP with τ = 0.4 m.
    #[serde(rename = "0.4")]
    pub ap_0_4: f64,
    /// AP with τ = 0.6 m.
    #[serde(rename = "0.6")]
    pub ap_0_6: f64,
    /// AP with τ = 0.9 m.
    #[serde(rename = "0.9")]
    pub ap_0_9: f64,
    /// AP without a depth gate.
    #[serde(rename = "inf")]
    pub ap: f64,
}

impl PlaneApAccumulator {
    /// Adds one image's result.
    pub fn add(&mut self, ap: Option<[f64; 5]>) {
        let Some(ap) = ap else { return };
        for (s, a) in self.sum.iter_mut().zip(ap) {
            *s += a;
        }
        self.images += 1;
    }

    /// Images counted.
    pub fn images(&self) -> usize {
        self.images
    }

    /// Mean AP per threshold.
    pub fn mean(&self) -> PlaneAp {
        let n = self.images.max(1) as f64;
        let m = self.sum.map(|s| s / n);
        PlaneAp {
            ap_0_2: m[0],
            ap_0_4: m[1],
            ap_0_6: m[2],
            ap_0_9: m[3],
            ap: m[4],
        }
    }
}

/// How often each GT plane was detected over the evaluated images.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GtPlaneDetection {
    /// GT plane id.
    pub id: u16,
    /// Its class, where the sequence names one.
    pub class: Option<crate::classes::PlaneClass>,
    /// Images it appears in.
    pub images: usize,
    /// Its mean pixels per image.
    pub mean_pixels: f64,
    /// Share of those images where a prediction covered it (IoU > 0.5).
    pub found: f64,
    /// … with the mean depth error also below 0.2 m.
    pub found_0_2: f64,
}

/// Accumulates [`GtDetection`]s per GT plane.
#[derive(Debug, Clone, Default)]
pub struct GtDetectionAccumulator {
    /// By id: (images, pixels, found, found at 0.2 m).
    per_id: std::collections::BTreeMap<u16, (usize, f64, usize, usize)>,
}

impl GtDetectionAccumulator {
    /// Adds one image's detections.
    pub fn add(&mut self, detections: &[GtDetection]) {
        for d in detections {
            let e = self.per_id.entry(d.id).or_default();
            e.0 += 1;
            e.1 += d.pixels;
            e.2 += usize::from(d.found);
            e.3 += usize::from(d.found_0_2);
        }
    }

    /// One entry per GT plane seen, in id order; `class_of` names the classes.
    pub fn result(&self, class_of: &[(u16, crate::classes::PlaneClass)]) -> Vec<GtPlaneDetection> {
        self.per_id
            .iter()
            .map(|(&id, &(images, pixels, found, found_0_2))| {
                let n = images.max(1) as f64;
                GtPlaneDetection {
                    id,
                    class: class_of.iter().find(|(g, _)| *g == id).map(|(_, c)| *c),
                    images,
                    mean_pixels: pixels / n,
                    found: found as f64 / n,
                    found_0_2: found_0_2 as f64 / n,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4×4 image: plane 1 = left half, plane 2 = right half, GT depth 2 m everywhere.
    fn scene() -> (Vec<u16>, Vec<f32>, Vec<bool>, Vec<bool>) {
        let labels: Vec<u16> = (0..16).map(|i| if i % 4 < 2 { 1 } else { 2 }).collect();
        let depth = vec![2.0; 16];
        let left: Vec<bool> = labels.iter().map(|l| *l == 1).collect();
        let right: Vec<bool> = labels.iter().map(|l| *l == 2).collect();
        (labels, depth, left, right)
    }

    fn gt<'a>(labels: &'a [u16], depth: &'a [f32]) -> EvalGroundTruth<'a> {
        EvalGroundTruth {
            labels,
            classes: &[],
            depth,
        }
    }

    fn pred(score: f32, mask: &[bool]) -> EvalPrediction<'_> {
        EvalPrediction {
            score,
            class: None,
            mask,
        }
    }

    #[test]
    fn perfect_prediction_has_ap_one_everywhere() {
        let (labels, depth, left, right) = scene();
        let ap = plane_ap_image(
            &gt(&labels, &depth),
            &[pred(0.9, &left), pred(0.8, &right)],
            &depth,
        )
        .unwrap();
        assert_eq!(ap, [1.0; 5]);
    }

    #[test]
    fn each_gt_plane_is_reported_found_and_within_depth_and_accumulated() {
        // Left plane: exact mask but 0.5 m off; right plane: a mask of one column (IoU 0.5, not
        // above it).
        let (labels, depth, left, _) = scene();
        let pd: Vec<f32> = labels
            .iter()
            .map(|l| if *l == 1 { 2.5 } else { 2.0 })
            .collect();
        let one_column: Vec<bool> = (0..16).map(|i| i % 4 == 3).collect();
        let (ap, d) = plane_ap_and_detections(
            &gt(&labels, &depth),
            &[pred(0.9, &left), pred(0.8, &one_column)],
            &pd,
        );
        // The AP of the same pairing: nothing matches at τ = 0.2, 0.4; from 0.6 on, rank 0 matches
        // the left plane (P = 1, R = 1/2) and rank 1 nothing → AP = 0.5.
        assert_eq!(ap, Some([0.0, 0.0, 0.5, 0.5, 0.5]));
        assert_eq!(
            d,
            vec![
                GtDetection {
                    id: 1,
                    pixels: 8.0,
                    found: true,
                    found_0_2: false
                },
                GtDetection {
                    id: 2,
                    pixels: 8.0,
                    found: false,
                    found_0_2: false
                },
            ]
        );
        // Over two images, the second one finding the left plane within depth.
        let mut acc = GtDetectionAccumulator::default();
        acc.add(&d);
        acc.add(&[GtDetection {
            id: 1,
            pixels: 4.0,
            found: true,
            found_0_2: true,
        }]);
        let r = acc.result(&[(1, crate::classes::PlaneClass::Wall)]);
        assert_eq!(r.len(), 2);
        assert_eq!(
            (r[0].id, r[0].class, r[0].images),
            (1, Some(crate::classes::PlaneClass::Wall), 2)
        );
        assert_eq!(
            (r[0].mean_pixels, r[0].found, r[0].found_0_2),
            (6.0, 1.0, 0.5)
        );
        assert_eq!((r[1].id, r[1].class, r[1].found), (2, None, 0.0));
    }

    #[test]
    fn false_positive_ranked_first_halves_ap() {
        // One GT plane (left). Rank 0: a mask on the right (IoU 0) → P=0, R=0. Rank 1: the exact
        // mask → P=1/2, R=1. Envelope 0.5 over (0, 1] → AP = 0.5.
        let (mut labels, depth, left, right) = scene();
        for l in labels.iter_mut() {
            if *l == 2 {
                *l = 0;
            }
        }
        let ap = plane_ap_image(
            &gt(&labels, &depth),
            &[pred(0.9, &right), pred(0.8, &left)],
            &depth,
        )
        .unwrap();
        assert_eq!(ap, [0.5; 5]);
    }

    #[test]
    fn depth_gate_alone_can_fail_a_match() {
        // Exact masks, predicted depth 0.5 m off on the left plane (ranked first): at τ = 0.2, 0.4
        // rank 0 matches nothing (P=0, R=0), rank 1 matches the right plane (P=1/2, R=1/2), so the
        // envelope is 0.5 over (0, 0.5] → AP = 0.25; from τ = 0.6 on both match → AP = 1.
        let (labels, depth, left, right) = scene();
        let pd: Vec<f32> = labels
            .iter()
            .map(|l| if *l == 1 { 2.5 } else { 2.0 })
            .collect();
        let ap = plane_ap_image(
            &gt(&labels, &depth),
            &[pred(0.9, &left), pred(0.8, &right)],
            &pd,
        )
        .unwrap();
        assert_eq!(ap, [0.25, 0.25, 1.0, 1.0, 1.0]);
    }

    #[test]
    fn iou_is_measured_over_valid_depth_only() {
        // The left prediction also covers the right half where GT depth is invalid: IoU stays 1.
        let (labels, mut depth, _, _) = scene();
        for (d, l) in depth.iter_mut().zip(&labels) {
            if *l == 2 {
                *d = 0.0;
            }
        }
        let all = vec![true; 16];
        let ap = plane_ap_image(&gt(&labels, &depth), &[pred(0.9, &all)], &depth).unwrap();
        // Plane 2 has full area > 0, so it is a target that is never matched: recall 1/2.
        assert_eq!(ap, [0.5; 5]);
    }

    #[test]
    fn image_without_predictions_counts_zero_and_without_gt_is_skipped() {
        let (labels, depth, left, right) = scene();
        let mut acc = PlaneApAccumulator::default();
        acc.add(plane_ap_image(
            &gt(&labels, &depth),
            &[pred(0.9, &left), pred(0.8, &right)],
            &depth,
        ));
        acc.add(plane_ap_image(&gt(&labels, &depth), &[], &depth));
        let none = vec![0u16; 16];
        acc.add(plane_ap_image(
            &gt(&none, &depth),
            &[pred(0.9, &left)],
            &depth,
        ));
        assert_eq!(acc.images(), 2);
        assert_eq!(acc.mean().ap, 0.5);
        assert_eq!(acc.mean().ap_0_2, 0.5);
    }

    #[test]
    fn duplicate_prediction_acts_as_false_positive() {
        // Ranks: left (match 1/2), left again (no new match), right (match 2/2):
        // P = [1, 0.5, 0.667], R = [0.5, 0.5, 1] → AP = 0.5·1 + 0.5·0.667.
        let (labels, depth, left, right) = scene();
        let ap = plane_ap_image(
            &gt(&labels, &depth),
            &[pred(0.9, &left), pred(0.85, &left), pred(0.8, &right)],
            &depth,
        )
        .unwrap();
        assert!((ap[4] - (0.5 + 0.5 * 2.0 / 3.0)).abs() < 1e-12, "{ap:?}");
    }
}
