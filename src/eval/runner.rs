//! Evaluation of a whole sequence: for each target frame with a source (the paper's rule), run the
//! stages and score them against the ground truth the sequence has.

use super::{DepthAccumulator, DepthMetrics, ShareAccumulator, abs_rel_shares, depth_metrics};
use crate::dataset::{DatasetError, FrameSource};
use crate::frame::PosedFrame;
use crate::mvs::{Matcher, MvsConfig, MvsError, MvsTimings, SweepMatcher};
use crate::select::{Keyframes, SelectConfig, select_sources_or_keyframes};
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Which stages to run and score.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Plane MVS: pixel-planar depth.
    Mvs,
    /// MVS, detection and reconstruction: pixel-planar and stitched depth, and where the sequence
    /// has plane ground truth, plane AP, semantic mAP and VOI / RI / SC.
    Final,
    /// Everything of `final`, and the fused global map scored against the world planes.
    Map,
}

impl std::str::FromStr for Stage {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "mvs" => Ok(Stage::Mvs),
            "final" => Ok(Stage::Final),
            "map" => Ok(Stage::Map),
            other => Err(format!(
                "unknown stage `{other}` (available: mvs, final, map)"
            )),
        }
    }
}

/// Evaluation settings.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Stage to evaluate.
    pub stage: Stage,
    /// Evaluate at most this many target frames (evenly spread), all by default.
    pub max_frames: Option<usize>,
    /// Source selection (the paper's rule by default; sources may come after the target).
    pub select: SelectConfig,
    /// Sources as the streaming pipeline selects them: at most `select.lookahead_frames` after the
    /// target. Otherwise the paper's offline rule, up to `select.max_frame_gap` frames either side.
    pub live_select: bool,
    /// MVS settings.
    pub mvs: MvsConfig,
    /// Reconstruction settings (stages `final` and `map`).
    pub reconstruct: crate::reconstruct::ReconstructConfig,
    /// Fusion settings (stage `map`).
    pub fusion: crate::fusion::FusionConfig,
    /// Write per-frame PNGs (colour, depth, GT, error) here.
    pub dump_dir: Option<PathBuf>,
}

/// Errors of an evaluation run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Reading the sequence failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// MVS could not be set up.
    #[error(transparent)]
    Mvs(#[from] MvsError),
    /// The sequence has no depth to score against.
    #[error("the sequence has no ground-truth depth to evaluate against")]
    NoGroundTruth,
}

/// The depth metrics under the JSON names of the eval object.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct DepthReport {
    /// AbsRel.
    pub abs_rel: f64,
    /// SqRel.
    pub sq_rel: f64,
    /// RMSE, m.
    pub rmse: f64,
    /// RMSE of log depth.
    pub rmse_log: f64,
    /// δ < 1.25.
    pub delta1: f64,
    /// δ < 1.25².
    pub delta2: f64,
    /// δ < 1.25³.
    pub delta3: f64,
}

impl From<DepthMetrics> for DepthReport {
    fn from(m: DepthMetrics) -> Self {
        Self {
            abs_rel: m.abs_rel,
            sq_rel: m.sq_rel,
            rmse: m.rmse,
            rmse_log: m.rmse_log,
            delta1: m.delta1,
            delta2: m.delta2,
            delta3: m.delta3,
        }
    }
}

/// Result of an evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Target frames scored.
    pub frames: usize,
    /// Pixel-planar depth metrics (whole image, valid GT).
    pub depth_pixel: DepthReport,
    /// Mean MVS time per frame, ms (decoding excluded).
    pub ms_per_frame: f64,
    /// Mean time per MVS step, ms.
    pub mvs_timings_ms: MvsTimings,
    /// Frames without a source under the selection rule.
    pub no_source: usize,
    /// Frames that failed (decode or MVS errors), each reported on stderr.
    pub failed: usize,
    /// Stitched planar depth metrics (stage `final`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub depth_final: Option<DepthReport>,
    /// Plane AP at 0.2 / 0.4 / 0.6 / 0.9 / ∞ m (stage `final`, sequences with plane GT).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane_ap: Option<super::planes::PlaneAp>,
    /// How often each GT plane was detected (stage `final`, plane GT), in id order.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane_gt: Option<Vec<super::GtPlaneDetection>>,
    /// Semantic mAP (stage `final`, plane GT).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub semantic_map: Option<f64>,
    /// Semantic AP per evaluated class: (class, AP, images).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub semantic_per_class: Option<Vec<(String, f64, usize)>>,
    /// Segmentation VOI / RI / SC (stage `final`, plane GT).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seg: Option<super::SegMetrics>,
    /// Mean detection + reconstruction time per frame, ms (stage `final`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detect_reconstruct_ms: Option<f64>,
    /// The fused map against the world planes (stage `map`, sequences with world planes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map: Option<super::map::MapReport>,
    /// The fused map against the GT depth alone (stage `map`, sequences with GT depth): how much
    /// of each confirmed plane lies on a surface the GT depth saw.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_depth: Option<super::map_depth::MapDepthReport>,
    /// Mean fusion time per frame (observations + integration), ms (stage `map`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fuse_ms: Option<f64>,
    /// Where AbsRel comes from: its shares per GT depth band and, with plane GT, per GT class.
    pub abs_rel_breakdown: AbsRelBreakdown,
}

/// AbsRel split over labellings of the valid GT pixels; within each labelling the shares add up to
/// the image-averaged AbsRel of `depth_pixel` (and of `depth_final` at stages `final` and `map`).
#[derive(Debug, Clone, Serialize)]
pub struct AbsRelBreakdown {
    /// By GT depth, in the bands of [`DEPTH_BANDS_M`].
    pub by_depth: Vec<LabelledShare>,
    /// By GT semantic class (`unlabelled`: no GT plane, e.g. non-planar clutter or a synthetic
    /// room's ceiling); only for sequences with plane GT.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub by_class: Option<Vec<LabelledShare>>,
}

/// One label's part of AbsRel, mean over images.
#[derive(Debug, Clone, Serialize)]
pub struct LabelledShare {
    /// The label: a depth band such as `2-3 m`, or a class name.
    pub label: String,
    /// Fraction of the valid GT pixels that carry it.
    pub pixels: f64,
    /// Its share of the pixel-planar AbsRel.
    pub pixel: f64,
    /// Its share of the stitched AbsRel (stages `final` and `map`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stitched: Option<f64>,
}

/// Upper ends of the GT depth bands of [`AbsRelBreakdown::by_depth`], metres; a last band holds
/// everything beyond.
pub const DEPTH_BANDS_M: [f32; 6] = [1.0, 2.0, 3.0, 4.0, 6.0, 8.0];

/// The depth band of each pixel of `gt` (index into [`DEPTH_BANDS_M`], or its length beyond).
fn depth_band_labels(gt: &[f32]) -> Vec<u8> {
    gt.iter()
        .map(|&d| DEPTH_BANDS_M.iter().take_while(|&&b| d >= b).count() as u8)
        .collect()
}

/// The names of the depth bands.
fn depth_band_names() -> Vec<String> {
    let mut lower = 0.0;
    let mut names = Vec::new();
    for b in DEPTH_BANDS_M {
        names.push(format!("{lower}-{b} m"));
        lower = b;
    }
    names.push(format!(">{lower} m"));
    names
}

/// The names of the GT semantic labels, by id.
fn class_names() -> Vec<String> {
    std::iter::once("unlabelled")
        .chain(crate::classes::PlaneClass::ALL.iter().map(|c| c.name()))
        .map(String::from)
        .collect()
}

/// Pixel-planar and stitched shares over one labelling, accumulated over images.
#[derive(Debug, Default)]
struct LabelledShares {
    pixel: ShareAccumulator,
    stitched: ShareAccumulator,
}

impl LabelledShares {
    fn add(
        &mut self,
        labels: &[u8],
        count: usize,
        gt: &[f32],
        pixel: &[f32],
        stitched: Option<&[f32]>,
    ) {
        self.pixel.add(abs_rel_shares(pixel, gt, labels, count));
        if let Some(d) = stitched {
            self.stitched.add(abs_rel_shares(d, gt, labels, count));
        }
    }

    fn report(&self, names: &[String], with_stitched: bool) -> Vec<LabelledShare> {
        let (pixel, stitched) = (self.pixel.mean(), self.stitched.mean());
        names
            .iter()
            .enumerate()
            .filter_map(|(i, name)| {
                let p = pixel.get(i)?;
                Some(LabelledShare {
                    label: name.clone(),
                    pixels: p.pixels,
                    pixel: p.abs_rel,
                    stitched: with_stitched.then(|| stitched.get(i).map_or(0.0, |s| s.abs_rel)),
                })
            })
            .filter(|s| s.pixels > 0.0)
            .collect()
    }
}

/// Keeps recently decoded frames: sources are shared between neighbouring targets.
struct FrameStore<'a> {
    source: &'a dyn FrameSource,
    frames: HashMap<usize, Arc<PosedFrame>>,
}

impl<'a> FrameStore<'a> {
    fn get(&mut self, index: usize) -> Result<Arc<PosedFrame>, DatasetError> {
        if let Some(f) = self.frames.get(&index) {
            return Ok(Arc::clone(f));
        }
        let f = Arc::new(self.source.read(index)?);
        self.frames.insert(index, Arc::clone(&f));
        Ok(f)
    }

    fn evict_before(&mut self, index: usize) {
        self.frames.retain(|&i, _| i + 64 >= index);
    }
}

/// Evaluates a sequence; `progress` is called after each target with (done, total).
pub fn evaluate(
    source: &dyn FrameSource,
    options: &EvalOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<EvalReport, EvalError> {
    let matcher = SweepMatcher::new(options.mvs)?;
    let metas = (0..source.len())
        .map(|i| source.meta(i))
        .collect::<Result<Vec<_>, _>>()?;
    if !metas.iter().any(|m| m.has_depth) {
        return Err(EvalError::NoGroundTruth);
    }
    let k = source.intrinsics();
    let mut targets: Vec<(usize, Vec<usize>)> = Vec::new();
    let mut no_source = 0;
    // The frames that left the window behind each target, as the stream keeps them.
    let mut keyframes: Keyframes<usize> = Keyframes::default();
    let mut offered = 0;
    for i in 0..metas.len() {
        while offered + options.select.max_frame_gap < i {
            let centre = metas[offered].world_from_cam.translation;
            keyframes.offer(&options.select, centre, offered);
            offered += 1;
        }
        let kept: Vec<usize> = keyframes.iter().copied().collect();
        let candidates = if options.live_select {
            &metas[..=(i + options.select.lookahead_frames).min(metas.len() - 1)]
        } else {
            &metas[..]
        };
        let s = select_sources_or_keyframes(&options.select, &k, candidates, i, &kept);
        if s.is_empty() || !metas[i].has_depth {
            no_source += usize::from(s.is_empty());
            continue;
        }
        targets.push((i, s));
    }
    if let Some(n) = options.max_frames
        && n < targets.len()
    {
        let step = targets.len() as f64 / n as f64;
        targets = (0..n)
            .map(|j| targets[(j as f64 * step) as usize].clone())
            .collect();
    }
    let mut store = FrameStore {
        source,
        frames: HashMap::new(),
    };
    let mut acc = DepthAccumulator::default();
    let mut acc_final = DepthAccumulator::default();
    let mut ap = super::PlaneApAccumulator::default();
    let mut gt_detections = super::GtDetectionAccumulator::default();
    let mut sem = super::SemanticMapAccumulator::default();
    let mut seg = super::SegmentationAccumulator::default();
    let mut has_plane_gt = false;
    let mut detect_ms = 0.0;
    let detector = crate::detect::RegionDetector::default();
    let mut reconstructor = crate::reconstruct::Reconstructor::new(options.reconstruct);
    let class_of: Vec<(u16, crate::classes::PlaneClass)> = source
        .world_planes()
        .map(|p| p.iter().map(|g| (g.id, g.class)).collect())
        .unwrap_or_default();
    let world_plane_of: HashMap<u16, crate::geometry::WorldPlane> = source
        .world_planes()
        .map(|p| {
            p.iter()
                .filter_map(|g| Some((g.id, g.world_plane()?)))
                .collect()
        })
        .unwrap_or_default();
    let mut timing_sum = MvsTimings::default();
    let with_planes = options.stage != Stage::Mvs;
    let with_map = options.stage == Stage::Map;
    let mut map = crate::fusion::PlaneMap::new(options.fusion);
    let observe_config = crate::fusion::ObserveConfig::default();
    let mut map_gt = source.world_planes().map(super::map::MapGroundTruth::new);
    let mut surface = super::map_depth::SurfaceSamples::new();
    let mut fuse_ms = 0.0;
    let mut failed = 0;
    let mut by_depth = LabelledShares::default();
    let mut by_class = LabelledShares::default();
    let mut has_class_gt = false;
    let total = targets.len();
    // The world planes of the last reconstructed frame: the plane MVS priors of the next, as in
    // the pipeline (`MvsConfig::plane_priors`).
    let mut priors: Vec<crate::geometry::WorldPlane> = Vec::new();
    for (done, (ti, si)) in targets.iter().enumerate() {
        store.evict_before(*ti);
        let mut run = || -> Result<(Arc<PosedFrame>, crate::mvs::MvsOutput), String> {
            let target = store.get(*ti).map_err(|e| e.to_string())?;
            let sources = si
                .iter()
                .map(|&j| store.get(j))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| e.to_string())?;
            let refs: Vec<&PosedFrame> = sources.iter().map(|s| s.as_ref()).collect();
            let out = matcher
                .estimate_with_priors(&target, &refs, &priors)
                .map_err(|e| e.to_string())?;
            Ok((target, out))
        };
        match run() {
            Ok((target, out)) => {
                let frame_gt = source.ground_truth(*ti).ok().flatten();
                let planes = with_planes.then(|| {
                    use crate::detect::Detector;
                    let t0 = std::time::Instant::now();
                    let det = detector.detect(&target);
                    let rec = reconstructor.reconstruct(&target, &det, &out);
                    detect_ms += t0.elapsed().as_secs_f64() * 1e3;
                    (det, rec)
                });
                if let Some((det, rec)) = &planes {
                    if options.mvs.plane_priors > 0 {
                        priors = rec.world_planes();
                    }
                    if with_map {
                        let t1 = std::time::Instant::now();
                        let observations =
                            crate::fusion::observe(&target, rec, &out.depth, &observe_config);
                        map.fuse_observed(&target, &observations, &out.depth);
                        fuse_ms += t1.elapsed().as_secs_f64() * 1e3;
                        if let Some(m) = map_gt.as_mut() {
                            m.observe_sightings(&observations);
                        }
                    }
                    if let Some(dir) = &options.dump_dir
                        && target.depth.is_some()
                        && let Err(e) =
                            super::dump::write_depth_panel(dir, "stitched", &target, &rec.depth)
                    {
                        eprintln!("frame {}: could not write dump: {e}", target.id);
                    }
                    if let Some(gt_depth) = &target.depth {
                        if with_map {
                            surface.observe(&target, gt_depth);
                        }
                        acc_final.add(depth_metrics(
                            rec.depth.as_slice(),
                            gt_depth.as_slice(),
                            None,
                        ));
                        if let Some(gt) = &frame_gt {
                            has_plane_gt = true;
                            if with_map && let Some(m) = map_gt.as_mut() {
                                m.observe_frame(&target, &gt.instances, gt_depth);
                            }
                            let labels = super::clean::clean_gt_labels(
                                &target,
                                &gt.instances,
                                gt_depth,
                                &world_plane_of,
                            );
                            let (w, h) = target.size();
                            let masks: Vec<Vec<bool>> = rec
                                .planes
                                .iter()
                                .map(|p| {
                                    crate::reconstruct::full_res_mask(&p.mask, rec.scale, w, h)
                                })
                                .collect();
                            let preds: Vec<super::EvalPrediction> = rec
                                .planes
                                .iter()
                                .zip(&masks)
                                .map(|(p, m)| super::EvalPrediction {
                                    score: p.score,
                                    class: Some(p.class),
                                    mask: m,
                                })
                                .collect();
                            let egt = super::EvalGroundTruth {
                                labels: labels.as_slice(),
                                classes: &class_of,
                                depth: gt_depth.as_slice(),
                            };
                            if let Some(dir) = &options.dump_dir
                                && let Err(e) = super::dump::write_instance_panel(
                                    dir,
                                    &target,
                                    det,
                                    rec,
                                    labels.as_slice(),
                                )
                            {
                                eprintln!("frame {}: could not write dump: {e}", target.id);
                            }
                            let (image_ap, detections) =
                                super::plane_ap_and_detections(&egt, &preds, rec.depth.as_slice());
                            ap.add(image_ap);
                            gt_detections.add(&detections);
                            sem.add(&egt, &preds);
                            seg.add(super::segmentation_metrics(&egt, &preds));
                        }
                    }
                }
                if let Some(gt) = &target.depth {
                    acc.add(depth_metrics(out.depth.as_slice(), gt.as_slice(), None));
                    let (gt, pixel) = (gt.as_slice(), out.depth.as_slice());
                    let stitched = planes.as_ref().map(|(_, rec)| rec.depth.as_slice());
                    let bands = depth_band_labels(gt);
                    by_depth.add(&bands, DEPTH_BANDS_M.len() + 1, gt, pixel, stitched);
                    if let Some(g) = &frame_gt {
                        has_class_gt = true;
                        let classes = g.semantics.as_slice();
                        by_class.add(
                            classes,
                            crate::classes::NUM_CLASSES + 1,
                            gt,
                            pixel,
                            stitched,
                        );
                    }
                    if let Some(dir) = &options.dump_dir
                        && let Err(e) =
                            super::dump::write_depth_panel(dir, "frame", &target, &out.depth)
                    {
                        eprintln!("frame {}: could not write dump: {e}", target.id);
                    }
                }
                let t = out.timings;
                timing_sum.accumulate(&t);
            }
            Err(e) => {
                eprintln!("frame index {ti}: {e}");
                failed += 1;
            }
        }
        progress(done + 1, total);
    }
    let n = acc.images().max(1) as f64;
    let mean = |v: f64| v / n;
    Ok(EvalReport {
        frames: acc.images(),
        depth_pixel: acc.mean().into(),
        ms_per_frame: mean(timing_sum.total_ms),
        mvs_timings_ms: timing_sum.mean_of(acc.images()),
        no_source,
        failed,
        depth_final: with_planes.then(|| acc_final.mean().into()),
        plane_ap: has_plane_gt.then(|| ap.mean()),
        plane_gt: has_plane_gt.then(|| gt_detections.result(&class_of)),
        semantic_map: has_plane_gt.then(|| sem.result().map),
        semantic_per_class: has_plane_gt.then(|| sem.result().per_class),
        seg: has_plane_gt.then(|| seg.mean()),
        detect_reconstruct_ms: with_planes.then(|| detect_ms / n),
        map: map_gt
            .as_ref()
            .filter(|_| with_map)
            .map(|gt| super::map::evaluate_map(gt, &map)),
        map_depth: (with_map && !surface.is_empty())
            .then(|| super::map_depth::evaluate_map_depth(&surface, &map)),
        fuse_ms: with_map.then(|| fuse_ms / n),
        abs_rel_breakdown: AbsRelBreakdown {
            by_depth: by_depth.report(&depth_band_names(), with_planes),
            by_class: has_class_gt.then(|| by_class.report(&class_names(), with_planes)),
        },
    })
}
