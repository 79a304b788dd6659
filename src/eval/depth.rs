//! Depth metrics (§8.1): prediction clipped to [1e-4, 10] m, GT unclipped, valid = GT > 1e-4,
//! computed per image and averaged over images.

use super::VALID_DEPTH_MIN;
use serde::Serialize;

/// Predictions are clipped to this range before scoring, metres.
pub const PRED_CLIP_M: (f32, f32) = (1e-4, 10.0);

/// The nine depth metrics, in the reference's printed order
/// `[SILog, log10, AbsRel, SqRel, RMSE, RMSE_log, δ1, δ2, δ3]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct DepthMetrics {
    /// Scale-invariant log error `sqrt(mean e² − (mean e)²)`, e = ln pred − ln gt.
    pub silog: f64,
    /// Mean |log10 pred − log10 gt|.
    pub log10: f64,
    /// Mean |gt − pred| / gt.
    pub abs_rel: f64,
    /// Mean (gt − pred)² / gt.
    pub sq_rel: f64,
    /// sqrt(mean (gt − pred)²), metres.
    pub rmse: f64,
    /// sqrt(mean (ln gt − ln pred)²).
    pub rmse_log: f64,
    /// Fraction with max(gt/pred, pred/gt) < 1.25.
    pub delta1: f64,
    /// … < 1.25².
    pub delta2: f64,
    /// … < 1.25³.
    pub delta3: f64,
}

/// One pixel as scored: `None` where its GT is invalid (NaN or at most [`VALID_DEPTH_MIN`]), else
/// (prediction clipped to [`PRED_CLIP_M`], GT). A NaN prediction counts as the lower clip (it is
/// invalid output, not skipped).
fn scored_pair(p: f32, g: f32) -> Option<(f64, f64)> {
    if g.is_nan() || g <= VALID_DEPTH_MIN {
        return None;
    }
    let p = if p.is_nan() {
        PRED_CLIP_M.0
    } else {
        p.clamp(PRED_CLIP_M.0, PRED_CLIP_M.1)
    };
    Some((f64::from(p), f64::from(g)))
}

/// Metrics of one image over pixels with valid GT (and inside `region` when given); `None` when no
/// pixel is valid (such images are skipped, §8.1).
pub fn depth_metrics(pred: &[f32], gt: &[f32], region: Option<&[bool]>) -> Option<DepthMetrics> {
    let mut n = 0usize;
    let (mut abs_rel, mut sq_rel, mut sq, mut sq_log, mut log10) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut e_sum, mut e_sq) = (0.0, 0.0);
    let (mut d1, mut d2, mut d3) = (0usize, 0usize, 0usize);
    for (i, (&p, &g)) in pred.iter().zip(gt).enumerate() {
        if region.is_some_and(|r| !r[i]) {
            continue;
        }
        let Some((p, g)) = scored_pair(p, g) else {
            continue;
        };
        n += 1;
        let diff = g - p;
        abs_rel += diff.abs() / g;
        sq_rel += diff * diff / g;
        sq += diff * diff;
        let e = p.ln() - g.ln();
        sq_log += e * e;
        e_sum += e;
        e_sq += e * e;
        log10 += (p.log10() - g.log10()).abs();
        let ratio = (g / p).max(p / g);
        d1 += usize::from(ratio < 1.25);
        d2 += usize::from(ratio < 1.25 * 1.25);
        d3 += usize::from(ratio < 1.25 * 1.25 * 1.25);
    }
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let mean_e = e_sum / nf;
    Some(DepthMetrics {
        silog: (e_sq / nf - mean_e * mean_e).max(0.0).sqrt(),
        log10: log10 / nf,
        abs_rel: abs_rel / nf,
        sq_rel: sq_rel / nf,
        rmse: (sq / nf).sqrt(),
        rmse_log: (sq_log / nf).sqrt(),
        delta1: d1 as f64 / nf,
        delta2: d2 as f64 / nf,
        delta3: d3 as f64 / nf,
    })
}

/// Averages per-image depth metrics over images.
#[derive(Debug, Clone, Default)]
pub struct DepthAccumulator {
    sum: DepthMetrics,
    images: usize,
}

impl DepthAccumulator {
    /// Adds one image (no-op for `None`, i.e. an image without valid GT).
    pub fn add(&mut self, m: Option<DepthMetrics>) {
        let Some(m) = m else { return };
        let s = &mut self.sum;
        s.silog += m.silog;
        s.log10 += m.log10;
        s.abs_rel += m.abs_rel;
        s.sq_rel += m.sq_rel;
        s.rmse += m.rmse;
        s.rmse_log += m.rmse_log;
        s.delta1 += m.delta1;
        s.delta2 += m.delta2;
        s.delta3 += m.delta3;
        self.images += 1;
    }

    /// Number of images added.
    pub fn images(&self) -> usize {
        self.images
    }

    /// The mean over images (all zero when none was added).
    pub fn mean(&self) -> DepthMetrics {
        let n = self.images.max(1) as f64;
        let s = self.sum;
        DepthMetrics {
            silog: s.silog / n,
            log10: s.log10 / n,
            abs_rel: s.abs_rel / n,
            sq_rel: s.sq_rel / n,
            rmse: s.rmse / n,
            rmse_log: s.rmse_log / n,
            delta1: s.delta1 / n,
            delta2: s.delta2 / n,
            delta3: s.delta3 / n,
        }
    }
}

/// Where one image's AbsRel comes from, per label of a labelling of its pixels (GT class, depth
/// band, …): entry `l` holds the valid pixels labelled `l` as a fraction of all valid pixels, and
/// their `|gt − pred| / gt` summed and divided by all valid pixels, so that the shares add up to the
/// image's AbsRel. Labels at or beyond `labels_count` are ignored (their pixels still count in the
/// denominators). `None` when no pixel is valid.
pub fn abs_rel_shares(
    pred: &[f32],
    gt: &[f32],
    labels: &[u8],
    labels_count: usize,
) -> Option<Vec<AbsRelShare>> {
    let mut shares = vec![AbsRelShare::default(); labels_count];
    let mut n = 0usize;
    for ((&p, &g), &l) in pred.iter().zip(gt).zip(labels) {
        let Some((p, g)) = scored_pair(p, g) else {
            continue;
        };
        n += 1;
        if let Some(s) = shares.get_mut(usize::from(l)) {
            s.pixels += 1.0;
            s.abs_rel += (g - p).abs() / g;
        }
    }
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    for s in &mut shares {
        s.pixels /= nf;
        s.abs_rel /= nf;
    }
    Some(shares)
}

/// One label's part of an image's AbsRel (see [`abs_rel_shares`]); averaged over images by
/// [`ShareAccumulator`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct AbsRelShare {
    /// Fraction of the valid pixels that carry the label.
    pub pixels: f64,
    /// The label's pixels' relative errors summed over all valid pixels: its part of AbsRel.
    pub abs_rel: f64,
}

/// Averages [`abs_rel_shares`] over images.
#[derive(Debug, Clone, Default)]
pub struct ShareAccumulator {
    sum: Vec<AbsRelShare>,
    images: usize,
}

impl ShareAccumulator {
    /// Adds one image (no-op for `None`).
    pub fn add(&mut self, shares: Option<Vec<AbsRelShare>>) {
        let Some(shares) = shares else { return };
        if self.sum.len() < shares.len() {
            self.sum.resize(shares.len(), AbsRelShare::default());
        }
        for (s, a) in self.sum.iter_mut().zip(&shares) {
            s.pixels += a.pixels;
            s.abs_rel += a.abs_rel;
        }
        self.images += 1;
    }

    /// The mean share per label over the images added (empty when none was).
    pub fn mean(&self) -> Vec<AbsRelShare> {
        let n = self.images.max(1) as f64;
        self.sum
            .iter()
            .map(|s| AbsRelShare {
                pixels: s.pixels / n,
                abs_rel: s.abs_rel / n,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_prediction_scores_zero_error() {
        let gt = [1.0, 2.0, 3.0];
        let m = depth_metrics(&gt, &gt, None).unwrap();
        assert_eq!((m.abs_rel, m.rmse, m.silog), (0.0, 0.0, 0.0));
        assert_eq!((m.delta1, m.delta2, m.delta3), (1.0, 1.0, 1.0));
    }

    #[test]
    fn metrics_by_hand() {
        // gt = [1, 2], pred = [1.1, 2]: AbsRel = (0.1/1 + 0)/2 = 0.05; SqRel = 0.01/2 = 0.005;
        // RMSE = sqrt(0.01/2); δ1 = 1 (1.1 < 1.25).
        let m = depth_metrics(&[1.1, 2.0], &[1.0, 2.0], None).unwrap();
        assert!((m.abs_rel - 0.05).abs() < 1e-6);
        assert!((m.sq_rel - 0.005).abs() < 1e-6);
        assert!((m.rmse - 0.005f64.sqrt()).abs() < 1e-6);
        let e = 1.1f64.ln();
        assert!((m.rmse_log - (e * e / 2.0).sqrt()).abs() < 1e-6);
        assert!((m.silog - (e * e / 2.0 - (e / 2.0) * (e / 2.0)).sqrt()).abs() < 1e-6);
        assert!((m.log10 - 1.1f64.log10() / 2.0).abs() < 1e-6);
        assert_eq!(m.delta1, 1.0);
    }

    #[test]
    fn prediction_is_clipped_and_invalid_gt_ignored() {
        // pred 20 → 10 against gt 5: AbsRel = 1, δ1 = 0, δ3 = 0 (2 > 1.953). GT 0 pixel ignored.
        let m = depth_metrics(&[20.0, 3.0], &[5.0, 0.0], None).unwrap();
        assert!((m.abs_rel - 1.0).abs() < 1e-9);
        assert_eq!((m.delta1, m.delta3), (0.0, 0.0));
        assert!(depth_metrics(&[1.0], &[0.0], None).is_none());
    }

    #[test]
    fn region_restricts_pixels() {
        let m = depth_metrics(&[2.0, 1.0], &[1.0, 1.0], Some(&[false, true])).unwrap();
        assert_eq!(m.abs_rel, 0.0);
    }

    #[test]
    fn accumulator_averages_per_image() {
        let mut acc = DepthAccumulator::default();
        acc.add(depth_metrics(&[1.1, 2.0], &[1.0, 2.0], None)); // 0.05
        acc.add(depth_metrics(&[1.0], &[1.0], None)); // 0
        acc.add(None);
        assert_eq!(acc.images(), 2);
        assert!((acc.mean().abs_rel - 0.025).abs() < 1e-6);
    }

    #[test]
    fn shares_add_up_to_abs_rel() {
        // gt = [1, 2, 4, 0], pred = [1.1, 2, 3, 9], labels [0, 1, 1, 0]: 3 valid pixels;
        // label 0 holds pixel 0 (error 0.1), label 1 pixels 1 and 2 (errors 0 and 0.25).
        let (pred, gt) = ([1.1, 2.0, 3.0, 9.0], [1.0, 2.0, 4.0, 0.0]);
        let s = abs_rel_shares(&pred, &gt, &[0, 1, 1, 0], 2).unwrap();
        assert!((s[0].pixels - 1.0 / 3.0).abs() < 1e-9);
        assert!((s[1].pixels - 2.0 / 3.0).abs() < 1e-9);
        assert!((s[0].abs_rel - 0.1 / 3.0).abs() < 1e-7);
        assert!((s[1].abs_rel - 0.25 / 3.0).abs() < 1e-7);
        let total = depth_metrics(&pred, &gt, None).unwrap().abs_rel;
        assert!((s[0].abs_rel + s[1].abs_rel - total).abs() < 1e-7);
        // A label out of range keeps its pixel in the denominators only.
        let s = abs_rel_shares(&pred, &gt, &[0, 5, 5, 0], 1).unwrap();
        assert!((s[0].pixels - 1.0 / 3.0).abs() < 1e-9);
        assert!(abs_rel_shares(&[1.0], &[0.0], &[0], 1).is_none());
        let mut acc = ShareAccumulator::default();
        acc.add(Some(vec![AbsRelShare {
            pixels: 1.0,
            abs_rel: 0.2,
        }]));
        acc.add(Some(vec![AbsRelShare {
            pixels: 0.5,
            abs_rel: 0.0,
        }]));
        acc.add(None);
        assert_eq!(
            acc.mean(),
            vec![AbsRelShare {
                pixels: 0.75,
                abs_rel: 0.1
            }]
        );
    }
}
