//! Semantic mAP (§8.3): per class, greedy IoU ≥ 0.5 matching in score order, images lacking either
//! predictions or GT planes of the class ignored for that class (the reference's quirk, kept for
//! parity), AP accumulated over images and averaged over classes that had an included image.

use super::{EvalGroundTruth, EvalPrediction, PairStats, interpolated_ap};
use crate::classes::{NUM_CLASSES, PlaneClass};
use serde::Serialize;

#[derive(Debug, Clone, Default)]
struct ClassRecord {
    /// (score, is true positive) over all included images.
    detections: Vec<(f32, bool)>,
    /// GT planes of this class over included images.
    num_gt: usize,
    /// Images included for this class.
    images: usize,
}

/// Accumulates per-class detections over images.
#[derive(Debug, Clone)]
pub struct SemanticMapAccumulator {
    classes: Vec<ClassRecord>,
}

impl Default for SemanticMapAccumulator {
    fn default() -> Self {
        Self {
            classes: vec![ClassRecord::default(); NUM_CLASSES],
        }
    }
}

/// Semantic mAP and the AP of each class that had an included image.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SemanticMap {
    /// Mean AP over classes with at least one included image.
    pub map: f64,
    /// `(class name, AP, included images)` per evaluated class, in class-id order.
    pub per_class: Vec<(String, f64, usize)>,
}

impl SemanticMapAccumulator {
    /// Adds one image.
    pub fn add(&mut self, gt: &EvalGroundTruth, preds: &[EvalPrediction]) {
        for class in PlaneClass::ALL {
            let gt_ids: Vec<u16> = gt
                .classes
                .iter()
                .filter(|(_, c)| *c == class)
                .map(|(id, _)| *id)
                .collect();
            let class_preds: Vec<EvalPrediction> = preds
                .iter()
                .filter(|p| p.class == Some(class))
                .copied()
                .collect();
            if class_preds.is_empty() {
                continue;
            }
            let labels: Vec<u16> = gt
                .labels
                .iter()
                .map(|l| if *l != 0 && gt_ids.contains(l) { *l } else { 0 })
                .collect();
            let class_gt = EvalGroundTruth {
                labels: &labels,
                classes: gt.classes,
                depth: gt.depth,
            };
            let stats = PairStats::new(&class_gt, &class_preds, None);
            let n_gt = stats.gt_ids.len();
            if n_gt == 0 {
                continue;
            }
            let rec = &mut self.classes[usize::from(class.id()) - 1];
            rec.images += 1;
            rec.num_gt += n_gt;
            let mut matched = vec![false; n_gt];
            for j in 0..stats.n_pred() {
                let mut hit = None;
                for (i, m) in matched.iter().enumerate() {
                    if !*m && stats.iou(i, j) >= 0.5 {
                        hit = Some(i); // the last qualifying GT wins
                    }
                }
                if let Some(i) = hit {
                    matched[i] = true;
                }
                rec.detections
                    .push((class_preds[stats.order[j]].score, hit.is_some()));
            }
        }
    }

    /// mAP over the images added.
    pub fn result(&self) -> SemanticMap {
        let mut per_class = Vec::new();
        for (c, rec) in self.classes.iter().enumerate() {
            if rec.images == 0 {
                continue;
            }
            let mut dets = rec.detections.clone();
            dets.sort_by(|a, b| b.0.total_cmp(&a.0)); // stable: ties keep image order
            let (mut tp, mut fp) = (0.0, 0.0);
            let mut precision = Vec::with_capacity(dets.len());
            let mut recall = Vec::with_capacity(dets.len());
            for (_, is_tp) in &dets {
                if *is_tp {
                    tp += 1.0;
                } else {
                    fp += 1.0;
                }
                recall.push(tp / rec.num_gt as f64);
                precision.push(tp / (tp + fp + 1e-4));
            }
            for i in (1..precision.len()).rev() {
                precision[i - 1] = precision[i - 1].max(precision[i]);
            }
            let name = PlaneClass::ALL[c].name().to_string();
            per_class.push((name, interpolated_ap(&precision, &recall), rec.images));
        }
        let map = if per_class.is_empty() {
            0.0
        } else {
            per_class.iter().map(|(_, ap, _)| ap).sum::<f64>() / per_class.len() as f64
        };
        SemanticMap { map, per_class }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn half(left: bool) -> Vec<bool> {
        (0..16).map(|i| (i % 4 < 2) == left).collect()
    }

    #[test]
    fn wall_map_by_hand_with_ignored_images() {
        // Image 1: GT wall = left half, wall prediction exact (0.9) → TP.
        // Image 2: GT wall = left half, wall prediction on the right (0.95) → FP.
        // Image 3: GT floor, no floor prediction, a wall prediction but no wall GT → ignored for both.
        // Wall: sorted [FP .95, TP .9], npig 2: R = [0, .5], P = [0, 1/(2+1e-4)] → envelope makes
        // P[0] = P[1]; AP = 0.5 · 1/(2 + 1e-4).
        let labels: Vec<u16> = (0..16).map(|i| if i % 4 < 2 { 1 } else { 0 }).collect();
        let depth = vec![1.0f32; 16];
        let wall = [(1u16, PlaneClass::Wall)];
        let floor = [(1u16, PlaneClass::Floor)];
        let (l, r) = (half(true), half(false));
        let mut acc = SemanticMapAccumulator::default();
        let gt = |classes| EvalGroundTruth {
            labels: &labels,
            classes,
            depth: &depth,
        };
        let wall_pred = |score, mask| EvalPrediction {
            score,
            class: Some(PlaneClass::Wall),
            mask,
        };
        acc.add(&gt(&wall), &[wall_pred(0.9, &l)]);
        acc.add(&gt(&wall), &[wall_pred(0.95, &r)]);
        acc.add(&gt(&floor), &[wall_pred(0.99, &r)]);
        let res = acc.result();
        assert_eq!(res.per_class.len(), 1, "{res:?}");
        let expected = 0.5 / (2.0 + 1e-4);
        assert!((res.map - expected).abs() < 1e-12, "{res:?}");
        assert_eq!(res.per_class[0].2, 2);
    }

    #[test]
    fn perfect_semantics_give_map_one() {
        let labels: Vec<u16> = (0..16).map(|i| if i % 4 < 2 { 1 } else { 2 }).collect();
        let depth = vec![1.0f32; 16];
        let classes = [(1u16, PlaneClass::Wall), (2u16, PlaneClass::Floor)];
        let (l, r) = (half(true), half(false));
        let mut acc = SemanticMapAccumulator::default();
        acc.add(
            &EvalGroundTruth {
                labels: &labels,
                classes: &classes,
                depth: &depth,
            },
            &[
                EvalPrediction {
                    score: 0.9,
                    class: Some(PlaneClass::Wall),
                    mask: &l,
                },
                EvalPrediction {
                    score: 0.8,
                    class: Some(PlaneClass::Floor),
                    mask: &r,
                },
            ],
        );
        let res = acc.result();
        assert_eq!(res.per_class.len(), 2);
        // P = 1/(1 + 1e-4) at R = 1.
        assert!((res.map - 1.0 / (1.0 + 1e-4)).abs() < 1e-12);
    }
}
