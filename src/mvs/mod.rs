//! The plane MVS stage: per-pixel plane parameters `p = n/e` of the target camera from a slanted
//! plane sweep against one or more source views (paper §3.2, `planemvs_reference.md` §2–§4), with
//! a training-free matching backend that runs in real time on a CPU.
//!
//! # Steps (timed separately, see [`MvsTimings`])
//! 1. **features** — per-frame descriptors at `1/work_scale` resolution (standardised intensity),
//!    cached by frame id ([`features`]).
//! 2. **cost volume** — per-pixel matching cost on a dense inverse-depth grid against every source,
//!    in-view samples only, occlusion-capped mean over sources ([`cost`]); then every slanted hypothesis' cost
//!    at every pixel of the half-working-resolution grid ([`volume::plane_soft_argmax_with_priors`],
//!    the plane priors only at textureless pixels).
//! 3. **aggregation** — edge-aware recursive filtering of each hypothesis' cost slice and the
//!    soft-argmax (softmin with temperature) to plane parameters and a confidence ([`volume`]).
//! 4. **refinement** — an exact-warp search of quarter-level offsets with edge-aware aggregation and
//!    a local least-squares orientation fit, so depth is not quantised by the 8-per-axis grid or the
//!    level spacing (optional residual-sweep stages, off by default) ([`refine`]).
//! 5. **upsampling** — image-guided joint bilateral upsampling of the planes to full resolution and
//!    the pixel-planar depth `D = −1/(pᵀK⁻¹x̃)`, in one pass ([`upsample`]).
//!
//! The [`Matcher`] trait is the seam for other backends (the paper's learned network later): it
//! takes a target and its sources and returns an [`MvsOutput`].

pub mod cost;
pub mod features;
pub mod hypotheses;
pub mod refine;
pub mod upsample;
pub mod volume;

use crate::frame::PosedFrame;
use crate::geometry::{Intrinsics, Pose, WorldPlane};
use crate::raster::{DepthMap, Raster};
use cost::{InverseDepthLevels, SourceWarp};
use features::{FeatureCache, FrameFeatures};
use glam::Vec3;
use hypotheses::{Hypotheses, HypothesisConfig};
use refine::RefineConfig;
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Why plane MVS could not run on a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MvsError {
    /// No source view was given.
    #[error("frame {frame_id}: no source view")]
    NoSource {
        /// Target frame id.
        frame_id: u64,
    },
    /// A source does not have the target's image size.
    #[error("frame {frame_id}: source {source_id} is {got:?} but the target is {expected:?}")]
    SizeMismatch {
        /// Target frame id.
        frame_id: u64,
        /// Source frame id.
        source_id: u64,
        /// Target size.
        expected: (u32, u32),
        /// Source size.
        got: (u32, u32),
    },
    /// The image is too small for the working resolution.
    #[error(
        "frame {frame_id}: {width}×{height} is too small for 1/{work_scale} working resolution"
    )]
    TooSmall {
        /// Frame id.
        frame_id: u64,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Working scale.
        work_scale: u32,
    },
    /// A setting is out of range.
    #[error("invalid MVS setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// Settings of the training-free sweep. Defaults were chosen by measurement (see the module docs of
/// `docs/MVS.md`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MvsConfig {
    /// Working resolution is `1 / work_scale` of the image. By default 4 (160×120 at 640×480).
    pub work_scale: u32,
    /// The coarse hypothesis volume runs at `1 / volume_pool` of the working resolution (by default
    /// 2: 1/8 of the image, as in the paper).
    pub volume_pool: u32,
    /// Noise floor of the standardised-intensity descriptor, grey levels. By default 3.
    pub descriptor_epsilon: f32,
    /// Inverse-depth levels of the cost curves. By default 48 (32 loses accuracy, 64 gains none:
    /// measured on synthetic rooms and the HoloLens sample).
    pub levels: usize,
    /// Nearest depth swept, metres. By default 0.3.
    pub near_m: f32,
    /// Farthest depth swept, metres. By default 12.
    pub far_m: f32,
    /// Slanted hypotheses. By default the paper's ranges with 3 per axis (27) instead of the
    /// paper's 8 (512): with the fronto-parallel set carrying depth and the local fit the
    /// orientation, 3, 4, 5 and 6 per axis gave the same accuracy (HoloLens AbsRel 0.128–0.129,
    /// 2 sources; 6 and 8 per axis had matched before) at 3.5× fewer volume slices than 6
    /// (`docs/MVS.md`). `HypothesisConfig::default()` is the paper's 512.
    pub hypotheses: HypothesisConfig,
    /// Extra fronto-parallel hypotheses `p = (0, 0, −s)` at this many inverse depths spread over
    /// the sweep range (0 = the paper's set only). By default 48: the 8-per-axis grid has only three
    /// p_z values in the usual indoor range (−0.57, −0.21, 0.14), so without them a wall at 2.5 m
    /// starts 30 % off, beyond what refinement can walk.
    pub fronto_hypotheses: usize,
    /// Softmin temperature of the soft-argmax, cost units. By default 0.002: the aggregated costs of
    /// neighbouring hypotheses differ by ~0.01, and warmer softmins blend distant hypotheses
    /// (0.04 → AbsRel 0.42 against 0.12 at 0.002 on a synthetic room).
    pub temperature: f32,
    /// Spatial scale of the edge-aware volume aggregation, coarse-grid pixels. By default 24.
    pub aggregation_sigma_s: f32,
    /// Range scale of the edge-aware aggregation, grey levels. By default 25.
    pub aggregation_sigma_r: f32,
    /// Times the aggregation's row-then-column pass pair runs. By default 2: against 1, pixel
    /// AbsRel (3 sources) 0.110 → 0.101 on the HoloLens sample and 0.081 → 0.072 on a 300-frame
    /// synthetic room (one pass pair leaves streaks on textureless walls); 3 gains little more.
    pub aggregation_iterations: usize,
    /// Spatial scale of a second, fine aggregation of every volume slice, coarse-grid pixels; 0
    /// (the default) turns it off. Each slice's cost becomes `(1 − w)·coarse + w·fine` (a
    /// cross-scale blend, `w` = `fine_aggregation_weight`): a near object's confident edge then no
    /// longer floods the textureless wall beside it over the coarse scale's reach. It trades plane
    /// detection for depth: at 4 (weight 0.5) pixel AbsRel on `synth_room1` 0.442 → 0.253 and on
    /// a 100-frame seed-1 subset 0.079 → 0.061, but plane AP on the seed-1 / seed-3 subsets
    /// 0.636 → 0.608 and 0.724 → 0.699, and the HoloLens sample 0.0924 → 0.0936 (`docs/MVS.md`).
    pub fine_aggregation_sigma_s: f32,
    /// Weight `w` of the fine aggregation in the blend (0..=1). By default 0.5.
    pub fine_aggregation_weight: f32,
    /// Continuous refinement.
    pub refine: RefineConfig,
    /// Range scale of the guided upsampling, grey levels. By default 10.
    pub upsample_sigma_r: f32,
    /// Frames whose features are cached. By default 32.
    pub feature_cache: usize,
    /// Most plane priors swept per frame ([`Matcher::estimate_with_priors`]: world planes the
    /// stream has reconstructed already, the previous frame's in `run`, `serve` and `eval`, each
    /// one more slanted hypothesis at its exact plane in this camera); 0 (the default) ignores
    /// them. A blank or receding wall gives every pixel a flat cost curve, and the coarse
    /// hypothesis grid has no plane that gathers the evidence along its edges (corner, floor line,
    /// pictures); its own plane from an earlier frame does. Only textureless pixels take them
    /// (`prior_max_matchability`). At 32, on four full 300-frame rooms (seeds 5 / 1 / 3 / 7)
    /// pixel AbsRel 0.0657 / 0.0994 / 0.0674 / 0.1538 → 0.0585 / 0.0872 / 0.0650 / 0.1214 and
    /// stitched 0.0209 / 0.0810 / 0.0301 / 0.0306 → 0.0201 / 0.0764 / 0.0268 / 0.0307 at the same
    /// map precision and recall; on the HoloLens sample (100 frames) pixel / stitched AbsRel
    /// 0.0924 / 0.0797 → 0.0895 / 0.0776, but its map takes two more planes off the GT surface
    /// and `synth_room1` is worse (pixel 0.161 → 0.172, plane AP 0.604 → 0.577), so it stays off
    /// (`docs/MVS.md`).
    pub plane_priors: usize,
    /// A pixel takes the plane priors into its soft-argmax only where its own pooled cost curve
    /// dips less than this below its mean (textureless: `volume::curve_confidence`, the measure
    /// of reconstruction's `min_matchability`); elsewhere it keeps what the fixed hypotheses
    /// give. 0 lets every pixel take them. Ungated, a plane seen wrong in one frame was matched
    /// again in the next wherever it fit, and the map confirmed false planes: on the four full
    /// rooms map precision 1.0 / 0.667 / 1.0 / 1.0 fell to 0.889 / 0.533 / 1.0 / 0.846 (pixel
    /// AbsRel 0.0517 / 0.0809 / 0.0581 / 0.1186); at 0.2 to 0.889 / 0.600 / 1.0 / 0.917 (0.0549 /
    /// 0.0828 / 0.0609 / 0.1196), at 0.15 to 0.900 / 0.600 / 1.0 / 0.909; by default 0.1: the
    /// same precision and recall as without priors.
    pub prior_max_matchability: f32,
}

impl Default for MvsConfig {
    fn default() -> Self {
        Self {
            work_scale: 4,
            volume_pool: 2,
            descriptor_epsilon: features::STD_EPSILON,
            levels: 48,
            near_m: 0.3,
            far_m: 12.0,
            hypotheses: HypothesisConfig {
                per_axis: 3,
                ..HypothesisConfig::default()
            },
            fronto_hypotheses: 48,
            temperature: 0.002,
            aggregation_sigma_s: 24.0,
            aggregation_sigma_r: 25.0,
            aggregation_iterations: 2,
            fine_aggregation_sigma_s: 0.0,
            fine_aggregation_weight: 0.5,
            refine: RefineConfig::default(),
            upsample_sigma_r: 10.0,
            feature_cache: 32,
            plane_priors: 0,
            prior_max_matchability: 0.1,
        }
    }
}

impl MvsConfig {
    /// Checks ranges, naming the offending setting.
    pub fn validate(&self) -> Result<(), MvsError> {
        let bad = |field, message: String| Err(MvsError::Config { field, message });
        if !(1..=16).contains(&self.work_scale) {
            return bad(
                "work_scale",
                format!("must be 1..=16, got {}", self.work_scale),
            );
        }
        if !(1..=8).contains(&self.volume_pool) {
            return bad(
                "volume_pool",
                format!("must be 1..=8, got {}", self.volume_pool),
            );
        }
        if self.levels < 4 {
            return bad("levels", format!("need at least 4, got {}", self.levels));
        }
        if !(self.near_m > 0.0 && self.far_m > self.near_m) {
            return bad(
                "near_m/far_m",
                format!(
                    "need 0 < near < far, got {} and {}",
                    self.near_m, self.far_m
                ),
            );
        }
        if self.hypotheses.per_axis == 0 {
            return bad("hypotheses.per_axis", "must be ≥ 1".into());
        }
        if self.temperature.is_nan() || self.temperature <= 0.0 {
            return bad(
                "temperature",
                format!("must be > 0, got {}", self.temperature),
            );
        }
        if !(self.fine_aggregation_sigma_s >= 0.0 && self.fine_aggregation_sigma_s.is_finite()) {
            return bad(
                "fine_aggregation_sigma_s",
                format!("must be ≥ 0, got {}", self.fine_aggregation_sigma_s),
            );
        }
        if self.plane_priors > MAX_PLANE_PRIORS {
            return bad(
                "plane_priors",
                format!(
                    "must be at most {MAX_PLANE_PRIORS}, got {}",
                    self.plane_priors
                ),
            );
        }
        if !(self.prior_max_matchability >= 0.0 && self.prior_max_matchability.is_finite()) {
            return bad(
                "prior_max_matchability",
                format!(
                    "must be finite and at least 0, got {}",
                    self.prior_max_matchability
                ),
            );
        }
        if !(0.0..=1.0).contains(&self.fine_aggregation_weight) {
            return bad(
                "fine_aggregation_weight",
                format!("must be in 0..=1, got {}", self.fine_aggregation_weight),
            );
        }
        Ok(())
    }
}

/// Wall time of each step, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct MvsTimings {
    /// Descriptors (only frames not cached yet).
    pub features_ms: f64,
    /// Matching-cost curves against the warped sources (the dense sweep).
    pub cost_volume_ms: f64,
    /// The slanted-hypothesis volume with edge-aware aggregation, and the soft-argmax.
    pub aggregation_ms: f64,
    /// Continuous refinement.
    pub refinement_ms: f64,
    /// Upsampling and depth.
    pub upsampling_ms: f64,
    /// Everything.
    pub total_ms: f64,
}

impl MvsTimings {
    /// Adds another run's timings (for means over frames).
    pub fn accumulate(&mut self, t: &MvsTimings) {
        self.features_ms += t.features_ms;
        self.cost_volume_ms += t.cost_volume_ms;
        self.aggregation_ms += t.aggregation_ms;
        self.refinement_ms += t.refinement_ms;
        self.upsampling_ms += t.upsampling_ms;
        self.total_ms += t.total_ms;
    }

    /// Every field divided by `n` (the mean of `n` accumulated runs; unchanged for n = 0).
    pub fn mean_of(&self, n: usize) -> MvsTimings {
        let d = n.max(1) as f64;
        MvsTimings {
            features_ms: self.features_ms / d,
            cost_volume_ms: self.cost_volume_ms / d,
            aggregation_ms: self.aggregation_ms / d,
            refinement_ms: self.refinement_ms / d,
            upsampling_ms: self.upsampling_ms / d,
            total_ms: self.total_ms / d,
        }
    }
}

/// What plane MVS produces for one target frame.
#[derive(Debug, Clone)]
pub struct MvsOutput {
    /// Target frame id.
    pub frame_id: u64,
    /// Working-resolution intrinsics.
    pub work_intrinsics: Intrinsics,
    /// Per-pixel planes `p = n/e` (target camera, 1/m) at working resolution.
    pub planes_work: Raster<[f32; 3]>,
    /// Per-pixel confidence in [0, 1] at working resolution.
    pub confidence_work: Raster<f32>,
    /// How informative each working pixel's own matching cost curve was, before aggregation: the
    /// gap between its mean and its minimum ([`volume::curve_confidence`]; ≈ 0 on textureless or
    /// unseen pixels, whose planes come from their neighbours and are to be trusted less).
    pub matchability_work: Raster<f32>,
    /// Pixel-planar depth at full resolution, metres, 0 = invalid.
    pub depth: DepthMap,
    /// Step timings.
    pub timings: MvsTimings,
}

/// A plane-MVS backend.
pub trait Matcher: Send + Sync {
    /// Short name for logs and reports.
    fn name(&self) -> &'static str;
    /// Per-pixel planes of `target` from `sources` (at least one, same image size).
    fn estimate(&self, target: &PosedFrame, sources: &[&PosedFrame])
    -> Result<MvsOutput, MvsError>;
    /// [`Matcher::estimate`] with plane priors: world planes the stream has already reconstructed
    /// (the previous frame's), which a backend may test as hypotheses. By default they are
    /// ignored.
    fn estimate_with_priors(
        &self,
        target: &PosedFrame,
        sources: &[&PosedFrame],
        priors: &[WorldPlane],
    ) -> Result<MvsOutput, MvsError> {
        let _ = priors;
        self.estimate(target, sources)
    }
}

/// Most plane priors a frame may sweep (each is one more aggregated volume slice).
const MAX_PLANE_PRIORS: usize = 256;

/// The training-free slanted plane sweep (the default backend).
pub struct SweepMatcher {
    config: MvsConfig,
    hypotheses: Vec<Vec3>,
    cache: FeatureCache,
    /// The cost-curve buffers of finished estimates, reused by the next ([`cost::cost_curves`]).
    spare_curves: Mutex<Vec<Vec<f32>>>,
}

/// Spare curve buffers kept: the working-resolution and the pooled curves of one estimate.
const SPARE_CURVES: usize = 2;

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl SweepMatcher {
    /// A matcher with the given settings.
    pub fn new(config: MvsConfig) -> Result<Self, MvsError> {
        config.validate()?;
        let mut hypotheses: Vec<Vec3> = Hypotheses::new(&config.hypotheses)
            .planes
            .iter()
            .map(|p| p.as_vec3())
            .collect();
        if config.fronto_hypotheses > 1 {
            let levels =
                InverseDepthLevels::new(config.near_m, config.far_m, config.fronto_hypotheses);
            hypotheses.extend((0..levels.count).map(|l| Vec3::new(0.0, 0.0, -levels.at(l))));
        }
        Ok(Self {
            config,
            hypotheses,
            cache: FeatureCache::new(config.feature_cache),
            spare_curves: Mutex::new(Vec::new()),
        })
    }

    /// The first `plane_priors` of `priors` in the target's camera (`p = −q`, `qᵀX = 1`) where
    /// they are finite.
    fn priors_in(&self, target: &PosedFrame, priors: &[WorldPlane]) -> Vec<Vec3> {
        priors
            .iter()
            .take(self.config.plane_priors)
            .filter_map(|w| w.to_cam(&target.world_from_cam))
            .map(|c| c.p.as_vec3())
            .filter(|p| p.is_finite())
            .collect()
    }

    /// A spare curve buffer, or a new empty one.
    fn take_spare(&self) -> Vec<f32> {
        self.spare_curves
            .lock()
            .ok()
            .and_then(|mut spare| spare.pop())
            .unwrap_or_default()
    }

    /// Keeps `buffer` for a later estimate (up to [`SPARE_CURVES`]).
    fn give_spare(&self, buffer: Vec<f32>) {
        if let Ok(mut spare) = self.spare_curves.lock()
            && spare.len() < SPARE_CURVES
        {
            spare.push(buffer);
        }
    }

    /// The settings.
    pub fn config(&self) -> &MvsConfig {
        &self.config
    }

    /// Cached features of a frame (computed if needed); the bool says whether they were computed.
    pub fn features(&self, frame: &PosedFrame) -> (Arc<FrameFeatures>, bool) {
        self.cache.get_or_compute(
            frame,
            self.config.work_scale,
            self.config.descriptor_epsilon,
        )
    }

    /// The inverse-depth levels in use.
    pub fn levels(&self) -> InverseDepthLevels {
        InverseDepthLevels::new(self.config.near_m, self.config.far_m, self.config.levels)
    }
}

impl Matcher for SweepMatcher {
    fn name(&self) -> &'static str {
        "sweep"
    }

    fn estimate(
        &self,
        target: &PosedFrame,
        sources: &[&PosedFrame],
    ) -> Result<MvsOutput, MvsError> {
        self.estimate_with_priors(target, sources, &[])
    }

    fn estimate_with_priors(
        &self,
        target: &PosedFrame,
        sources: &[&PosedFrame],
        priors: &[WorldPlane],
    ) -> Result<MvsOutput, MvsError> {
        let cfg = &self.config;
        let start = Instant::now();
        if sources.is_empty() {
            return Err(MvsError::NoSource {
                frame_id: target.id,
            });
        }
        let (w, h) = target.size();
        let minimum = cfg.work_scale * cfg.volume_pool * 4;
        if w < minimum || h < minimum {
            return Err(MvsError::TooSmall {
                frame_id: target.id,
                width: w,
                height: h,
                work_scale: cfg.work_scale,
            });
        }
        for s in sources {
            if s.size() != (w, h) {
                return Err(MvsError::SizeMismatch {
                    frame_id: target.id,
                    source_id: s.id,
                    expected: (w, h),
                    got: s.size(),
                });
            }
        }
        let mut timings = MvsTimings::default();

        // 1. Features (cached per frame).
        let t = Instant::now();
        let (tf, _) = self.features(target);
        let sf: Vec<Arc<FrameFeatures>> = sources.iter().map(|s| self.features(s).0).collect();
        timings.features_ms = ms_since(t);

        // 2. Cost curves at working resolution, then the hypothesis volume on the pooled grid.
        let t = Instant::now();
        let warps: Vec<SourceWarp> = sources
            .iter()
            .zip(&sf)
            .map(|(s, f)| {
                SourceWarp::new(
                    &tf,
                    f,
                    &Pose::src_from_tgt(&s.world_from_cam, &target.world_from_cam),
                )
            })
            .collect();
        let curves = cost::cost_curves(&tf, &warps, self.levels(), self.take_spare());
        let mut pooled = curves.pooled(cfg.volume_pool, self.take_spare());
        pooled.fill_unseen_with_mean();
        timings.cost_volume_ms = ms_since(t);

        // 3. Every slanted hypothesis on the pooled grid, edge-aware aggregation, soft-argmax.
        let t = Instant::now();
        let k_vol = tf.intrinsics.downscaled(cfg.volume_pool);
        let k_vol = Intrinsics {
            width: pooled.width,
            height: pooled.height,
            ..k_vol
        };
        let rays_vol = volume::pixel_rays(&k_vol);
        let guide_vol = features::box_downsample(&tf.grey, cfg.volume_pool);
        let weights =
            volume::EdgeWeights::new(&guide_vol, cfg.aggregation_sigma_s, cfg.aggregation_sigma_r)
                .repeated(cfg.aggregation_iterations);
        let fine =
            (cfg.fine_aggregation_sigma_s > 0.0 && cfg.fine_aggregation_weight > 0.0).then(|| {
                volume::EdgeWeights::new(
                    &guide_vol,
                    cfg.fine_aggregation_sigma_s,
                    cfg.aggregation_sigma_r,
                )
                .repeated(cfg.aggregation_iterations)
            });
        let aggregation = volume::Aggregation {
            coarse: &weights,
            fine: fine.as_ref().map(|f| (f, cfg.fine_aggregation_weight)),
        };
        let priors = self.priors_in(target, priors);
        let sa = volume::plane_soft_argmax_with_priors(
            &pooled,
            &rays_vol,
            &self.hypotheses,
            &priors,
            &aggregation,
            cfg.temperature,
            cfg.prior_max_matchability,
        );
        timings.aggregation_ms = ms_since(t);
        // Given back in the order they are taken again (largest last), so each keeps its size.
        self.give_spare(pooled.data);

        // 4. Refinement at working resolution, initialised by upsampling the coarse planes.
        let t = Instant::now();
        let (init, init_conf) = upsample::upsample_planes(
            &sa.planes,
            &sa.confidence,
            &guide_vol,
            &tf.grey,
            cfg.volume_pool,
            cfg.upsample_sigma_r,
        );
        let mut planes: Vec<Vec3> = init
            .as_slice()
            .iter()
            .map(|p| Vec3::from_array(*p))
            .collect();
        let rays_work = volume::pixel_rays(&tf.intrinsics);
        let exact =
            |i: usize, s: &[f32], out: &mut [f32]| cost::pixel_costs(&tf, &warps, i, s, out);
        let matchability = volume::curve_confidence(&curves);
        let _costs = refine::refine(
            &curves,
            &matchability,
            &rays_work,
            &tf.grey,
            &mut planes,
            &exact,
            &cfg.refine,
        );
        timings.refinement_ms = ms_since(t);
        self.give_spare(curves.data);

        // 5. Upsampling to full resolution and pixel-planar depth.
        let t = Instant::now();
        let depth = upsample::upsample_depth(
            &planes,
            init_conf.as_slice(),
            &tf.grey,
            &target.rgb,
            &target.intrinsics,
            cfg.work_scale,
            cfg.upsample_sigma_r,
        );
        timings.upsampling_ms = ms_since(t);
        timings.total_ms = ms_since(start);

        let (ww, wh) = tf.grey.size();
        Ok(MvsOutput {
            frame_id: target.id,
            work_intrinsics: tf.intrinsics,
            planes_work: Raster::from_vec(ww, wh, planes.iter().map(|p| p.to_array()).collect())
                .expect("planes sized like the working grid"),
            confidence_work: init_conf,
            matchability_work: Raster::from_vec(ww, wh, matchability)
                .expect("one matchability per working pixel"),
            depth,
            timings,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_fine_aggregation_setting_is_named() {
        assert!(MvsConfig::default().validate().is_ok());
        let on = MvsConfig {
            fine_aggregation_sigma_s: 4.0,
            ..MvsConfig::default()
        };
        assert!(on.validate().is_ok());
        for (config, field) in [
            (
                MvsConfig {
                    fine_aggregation_weight: 1.5,
                    ..on
                },
                "fine_aggregation_weight",
            ),
            (
                MvsConfig {
                    fine_aggregation_sigma_s: f32::NAN,
                    ..on
                },
                "fine_aggregation_sigma_s",
            ),
        ] {
            match config.validate() {
                Err(MvsError::Config { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }
}
