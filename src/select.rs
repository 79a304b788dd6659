//! Source-view selection: for a target frame, the frames whose camera centres lie a useful stereo
//! baseline away (the paper's rule: relative translation in [0.05, 0.15] m, preferring 0.1 m), that
//! see what the target sees, and that are close in the sequence.

use crate::dataset::FrameMeta;
use crate::geometry::{Intrinsics, Pose};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Source-selection settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelectConfig {
    /// Smallest accepted baseline, metres. Paper: 0.05.
    pub min_baseline_m: f64,
    /// Largest accepted baseline, metres. Paper: 0.15.
    pub max_baseline_m: f64,
    /// Preferred baseline, metres. Paper: 0.10.
    pub best_baseline_m: f64,
    /// Largest distance in frames between target and source. Paper: 20.
    pub max_frame_gap: usize,
    /// Most sources per target. By default 3: against 2, pixel AbsRel 0.116 → 0.101 on the HoloLens
    /// sample and 0.515 → 0.076 on the 300-frame seed-1 room (whose views near a textureless lamp
    /// fail with 2), at 22–25 ms instead of 19–22 ms per 640×480 frame (`docs/MVS.md`).
    pub max_sources: usize,
    /// Fraction of the target's view (sampled at [`SelectConfig::overlap_depth_m`]) that must project
    /// inside a source. By default 0.5.
    pub min_overlap: f64,
    /// Depth at which the view overlap is tested, metres. By default 2.
    pub overlap_depth_m: f64,
}

impl Default for SelectConfig {
    fn default() -> Self {
        Self {
            min_baseline_m: 0.05,
            max_baseline_m: 0.15,
            best_baseline_m: 0.10,
            max_frame_gap: 20,
            max_sources: 3,
            min_overlap: 0.5,
            overlap_depth_m: 2.0,
        }
    }
}

/// Fraction of a 5×5 grid of target pixels, back-projected to `depth` metres, that lands inside the
/// source image.
pub fn view_overlap(
    k: &Intrinsics,
    world_from_tgt: &Pose,
    world_from_src: &Pose,
    depth: f64,
) -> f64 {
    let src_from_tgt = Pose::src_from_tgt(world_from_src, world_from_tgt);
    let mut inside = 0;
    let n = 5;
    for i in 0..n {
        for j in 0..n {
            let u = (f64::from(k.width) - 1.0) * (i as f64 + 0.5) / n as f64;
            let v = (f64::from(k.height) - 1.0) * (j as f64 + 0.5) / n as f64;
            let x: DVec3 = src_from_tgt.transform_point(k.ray(u, v) * depth);
            if let Some((us, vs)) = k.project(x)
                && us >= 0.0
                && vs >= 0.0
                && us <= f64::from(k.width) - 1.0
                && vs <= f64::from(k.height) - 1.0
            {
                inside += 1;
            }
        }
    }
    f64::from(inside) / f64::from(n * n)
}

/// Picks up to `max_sources` indices of `candidates` for `target`: baseline within
/// [min, max], frame gap ≤ `max_frame_gap` (by position in `candidates`, where `target_pos` is the
/// target's own position), view overlap ≥ `min_overlap`, closest to the preferred baseline first.
/// Returns an empty list ("no source") rather than guessing.
pub fn select_sources(
    config: &SelectConfig,
    k: &Intrinsics,
    candidates: &[FrameMeta],
    target_pos: usize,
) -> Vec<usize> {
    let Some(target) = candidates.get(target_pos) else {
        return Vec::new();
    };
    let lo = target_pos.saturating_sub(config.max_frame_gap);
    let hi = (target_pos + config.max_frame_gap).min(candidates.len().saturating_sub(1));
    let mut scored: Vec<(f64, usize)> = (lo..=hi)
        .filter(|&i| i != target_pos)
        .filter_map(|i| {
            let c = &candidates[i];
            let baseline =
                (c.world_from_cam.translation - target.world_from_cam.translation).length();
            if !(config.min_baseline_m..=config.max_baseline_m).contains(&baseline) {
                return None;
            }
            let overlap = view_overlap(
                k,
                &target.world_from_cam,
                &c.world_from_cam,
                config.overlap_depth_m,
            );
            (overlap >= config.min_overlap)
                .then_some(((baseline - config.best_baseline_m).abs(), i))
        })
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    // Prefer sources that are not near-duplicates of each other (spread the baselines).
    let mut chosen: Vec<usize> = Vec::new();
    for &(_, i) in &scored {
        if chosen.len() >= config.max_sources {
            break;
        }
        let distinct = chosen.iter().all(|&j| {
            (candidates[i].world_from_cam.translation - candidates[j].world_from_cam.translation)
                .length()
                >= config.min_baseline_m / 2.0
        });
        if distinct {
            chosen.push(i);
        }
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(id: u64, x: f64) -> FrameMeta {
        FrameMeta {
            id,
            timestamp_ns: id as i64,
            world_from_cam: Pose {
                rotation: glam::DMat3::IDENTITY,
                translation: DVec3::new(x, 0.0, 0.0),
            },
            has_depth: true,
        }
    }

    fn k() -> Intrinsics {
        Intrinsics::new(500.0, 500.0, 319.5, 239.5, 640, 480).unwrap()
    }

    #[test]
    fn picks_the_baseline_nearest_to_ten_centimetres() {
        // Frames every 2 cm: the target at index 10 (x = 0.2); best sources at x = 0.1 and 0.3.
        let metas: Vec<FrameMeta> = (0..30).map(|i| meta(i, 0.02 * i as f64)).collect();
        let two = SelectConfig {
            max_sources: 2,
            ..SelectConfig::default()
        };
        let s = select_sources(&two, &k(), &metas, 10);
        assert_eq!(s.len(), 2);
        let mut s = s;
        s.sort();
        assert_eq!(s, vec![5, 15]);
    }

    #[test]
    fn no_source_when_the_camera_does_not_move_enough() {
        let metas: Vec<FrameMeta> = (0..30).map(|i| meta(i, 0.001 * i as f64)).collect();
        assert!(select_sources(&SelectConfig::default(), &k(), &metas, 10).is_empty());
    }

    #[test]
    fn frame_gap_and_overlap_are_enforced() {
        // Only frame 0 is 0.1 m away but 25 frames from the target.
        let mut metas: Vec<FrameMeta> = (0..30).map(|i| meta(i, 0.5)).collect();
        metas[0] = meta(0, 0.4);
        assert!(select_sources(&SelectConfig::default(), &k(), &metas, 25).is_empty());
        assert_eq!(
            select_sources(&SelectConfig::default(), &k(), &metas, 15),
            vec![0]
        );
        // A source looking the other way has no overlap.
        metas[0].world_from_cam.rotation = glam::DMat3::from_rotation_y(std::f64::consts::PI);
        assert!(select_sources(&SelectConfig::default(), &k(), &metas, 15).is_empty());
    }
}

/// The streaming form of source selection: a bounded buffer of recent frames from which each new
/// target picks its sources (past frames only).
#[derive(Debug)]
pub struct KeyframeBuffer {
    config: SelectConfig,
    frames: std::collections::VecDeque<std::sync::Arc<crate::frame::PosedFrame>>,
}

impl KeyframeBuffer {
    /// A buffer holding the last `config.max_frame_gap` frames.
    pub fn new(config: SelectConfig) -> Self {
        Self {
            config,
            frames: std::collections::VecDeque::with_capacity(config.max_frame_gap + 1),
        }
    }

    /// Sources for `target` among the buffered frames (up to `max_sources`, empty = "no source"),
    /// then adds `target` to the buffer.
    pub fn select_and_push(
        &mut self,
        target: std::sync::Arc<crate::frame::PosedFrame>,
    ) -> Vec<std::sync::Arc<crate::frame::PosedFrame>> {
        let mut metas: Vec<FrameMeta> = self
            .frames
            .iter()
            .map(|f| FrameMeta {
                id: f.id,
                timestamp_ns: f.timestamp_ns,
                world_from_cam: f.world_from_cam,
                has_depth: f.depth.is_some(),
            })
            .collect();
        metas.push(FrameMeta {
            id: target.id,
            timestamp_ns: target.timestamp_ns,
            world_from_cam: target.world_from_cam,
            has_depth: target.depth.is_some(),
        });
        let same_size = |f: &crate::frame::PosedFrame| f.size() == target.size();
        let chosen = select_sources(&self.config, &target.intrinsics, &metas, metas.len() - 1);
        let sources = chosen
            .into_iter()
            .filter_map(|i| self.frames.get(i).cloned())
            .filter(|f| same_size(f))
            .collect();
        self.frames.push_back(target);
        while self.frames.len() > self.config.max_frame_gap {
            self.frames.pop_front();
        }
        sources
    }

    /// Frames buffered.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}
