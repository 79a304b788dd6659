//! Source-view selection: for a target frame, the frames whose camera centres lie a useful stereo
//! baseline away (the paper's rule: relative translation in [0.05, 0.15] m, preferring 0.1 m), that
//! see what the target sees, and that are close in the sequence.
//!
//! A camera that stops and looks around has no such frame within the paper's ±20 frames: the
//! seed-3 synthetic room stands still from frame 205 to its end, 83 of its 300 frames. For those
//! targets only, older frames that left the window are searched too ([`Keyframes`]: frames spread
//! along the path, at least `keyframe_spacing_m` apart), under the same baseline and overlap rule.
//!
//! The streaming form ([`KeyframeBuffer`]) holds each target back until `lookahead_frames` more
//! have come, so that later frames can be its sources as under the paper's offline rule.

use crate::dataset::FrameMeta;
use crate::frame::PosedFrame;
use crate::geometry::{Intrinsics, Pose};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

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
    /// Older frames kept as [`Keyframes`] once they leave the `max_frame_gap` window, searched
    /// only for a target that has no source within it. 0 turns the fallback off (the paper's
    /// rule alone). By default 16.
    pub keyframes: usize,
    /// A frame leaving the window becomes a keyframe only this far from every keyframe kept,
    /// metres, so that a camera standing still does not fill the set with one spot. By default
    /// 0.025 (half the smallest baseline).
    pub keyframe_spacing_m: f64,
    /// Frames after a target that the streaming select stage waits for, so that they may be its
    /// sources too; the target's output comes that many frame intervals later. The paper's offline
    /// rule (and `eval` unless `--live-select`) looks `max_frame_gap` frames ahead. By default 8
    /// (267 ms at 30 Hz): on the four 300-frame synthetic rooms (`eval --stage map --live-select`)
    /// the map's F-score is 0.624 with earlier frames only (0), 0.771 with 4 and 0.816 with 8, as
    /// with the offline rule (0.816).
    pub lookahead_frames: usize,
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
            keyframes: 16,
            keyframe_spacing_m: 0.025,
            lookahead_frames: 8,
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

/// Frames kept for source selection after they leave the frame window: each one offered (oldest
/// first) is kept where its camera centre lies at least `keyframe_spacing_m` from every one kept,
/// and the oldest are dropped beyond `keyframes`. `T` is what the caller keeps of a frame (its index, or
/// the frame itself).
#[derive(Debug, Clone)]
pub struct Keyframes<T> {
    kept: std::collections::VecDeque<(DVec3, T)>,
}

impl<T> Default for Keyframes<T> {
    fn default() -> Self {
        Self {
            kept: std::collections::VecDeque::new(),
        }
    }
}

impl<T> Keyframes<T> {
    /// Offers a frame with camera centre `centre` that leaves the window.
    pub fn offer(&mut self, config: &SelectConfig, centre: DVec3, frame: T) {
        if config.keyframes == 0
            || !centre.is_finite()
            || self
                .kept
                .iter()
                .any(|(c, _)| (*c - centre).length() < config.keyframe_spacing_m)
        {
            return;
        }
        self.kept.push_back((centre, frame));
        while self.kept.len() > config.keyframes {
            self.kept.pop_front();
        }
    }

    /// The kept frames, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        self.kept.iter().map(|(_, f)| f)
    }

    /// Number kept.
    pub fn len(&self) -> usize {
        self.kept.len()
    }

    /// True when none is kept.
    pub fn is_empty(&self) -> bool {
        self.kept.is_empty()
    }
}

/// [`select_sources`], and where that finds none, the same rule among the `keyframes` (indices of
/// `candidates`, any distance in frames from the target).
pub fn select_sources_or_keyframes(
    config: &SelectConfig,
    k: &Intrinsics,
    candidates: &[FrameMeta],
    target_pos: usize,
    keyframes: &[usize],
) -> Vec<usize> {
    let in_window = select_sources(config, k, candidates, target_pos);
    let Some(target) = candidates.get(target_pos) else {
        return in_window;
    };
    if !in_window.is_empty() || keyframes.is_empty() {
        return in_window;
    }
    let valid: Vec<usize> = keyframes
        .iter()
        .copied()
        .filter(|&i| i < candidates.len() && i != target_pos)
        .collect();
    let mut metas: Vec<FrameMeta> = valid.iter().map(|&i| candidates[i]).collect();
    let pos = metas.len();
    metas.push(*target);
    let any_gap = SelectConfig {
        max_frame_gap: metas.len(),
        ..*config
    };
    select_sources(&any_gap, k, &metas, pos)
        .into_iter()
        .map(|j| valid[j])
        .collect()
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

    #[test]
    fn keyframes_are_spread_along_the_path_and_bounded() {
        let config = SelectConfig {
            keyframes: 2,
            ..SelectConfig::default()
        };
        let mut kept = Keyframes::default();
        for (i, x) in [0.0, 0.01, 0.03, f64::NAN, 0.06].into_iter().enumerate() {
            kept.offer(&config, DVec3::new(x, 0.0, 0.0), i);
        }
        // 0.01 lies within 0.025 m of 0; the NaN centre is refused; 0 went beyond 2.
        assert_eq!(kept.iter().copied().collect::<Vec<_>>(), vec![2, 4]);
        let off = SelectConfig {
            keyframes: 0,
            ..SelectConfig::default()
        };
        let mut none = Keyframes::default();
        none.offer(&off, DVec3::ZERO, 0);
        assert!(none.is_empty());
    }

    #[test]
    fn keyframes_give_sources_only_where_the_window_has_none() {
        // The camera moves 1 cm per frame for 10 frames (x = 0 to 0.09), then stands at x = 0.2.
        let metas: Vec<FrameMeta> = (0..60)
            .map(|i| meta(i, if i < 10 { 0.01 * i as f64 } else { 0.2 }))
            .collect();
        let config = SelectConfig::default();
        // Frames 2, 6 and 9 as keyframes: baselines 0.18, 0.14 and 0.11 m from frame 50.
        let keyframes = [2, 6, 9];
        assert!(select_sources(&config, &k(), &metas, 50).is_empty());
        assert_eq!(
            select_sources_or_keyframes(&config, &k(), &metas, 50, &keyframes),
            vec![9, 6]
        );
        // Frame 20 has frames 5-9 within its window and baseline: the keyframes are not searched.
        let in_window = select_sources(&config, &k(), &metas, 20);
        assert!(!in_window.is_empty());
        assert_eq!(
            select_sources_or_keyframes(&config, &k(), &metas, 20, &keyframes),
            in_window
        );
    }

    /// A 64 × 48 frame of a camera at `x` on the x axis.
    fn frame_at(id: u64, x: f64) -> Arc<PosedFrame> {
        Arc::new(
            PosedFrame::new(
                id,
                id as i64,
                image::RgbImage::new(64, 48),
                None,
                Intrinsics::new(50.0, 50.0, 31.5, 23.5, 64, 48).unwrap(),
                Pose {
                    rotation: glam::DMat3::IDENTITY,
                    translation: DVec3::new(x, 0.0, 0.0),
                },
            )
            .unwrap(),
        )
    }

    #[test]
    fn a_stream_that_stops_takes_its_sources_from_the_keyframes() {
        let last_sources = |config: SelectConfig| {
            let mut buffer = KeyframeBuffer::new(config);
            let mut sources = Vec::new();
            // 2 cm per frame for 10 frames, then 40 frames standing at x = 0.2.
            for id in 0..50u64 {
                let x = if id < 10 { 0.02 * id as f64 } else { 0.2 };
                let (target, chosen) = buffer.push(frame_at(id, x)).unwrap();
                assert_eq!(target.id, id);
                sources = chosen;
            }
            sources.iter().map(|f| f.id).collect::<Vec<_>>()
        };
        let causal = SelectConfig {
            lookahead_frames: 0,
            ..SelectConfig::default()
        };
        let mut ids = last_sources(causal);
        // The frames that left the window were kept 2.5 cm apart or more: 0, 2, 4, 6, 8 and 10
        // (x = 0 to 0.2 in steps of 0.04). Of these, 4 and 6 lie 0.12 and 0.08 m back.
        ids.sort_unstable();
        assert_eq!(ids, vec![4, 6]);
        let paper_rule = SelectConfig {
            keyframes: 0,
            ..causal
        };
        assert!(last_sources(paper_rule).is_empty());
    }

    /// A camera moving 2 cm per frame: with a lookahead of 6, target 10 comes out when frame 16
    /// arrives and takes the frames 0.10 m behind and ahead (5 and 15) first; without lookahead
    /// it has only earlier frames. The last six targets come out at the end of the stream with
    /// what came after them: the last one has only earlier frames, 14 (0.10 m back) first.
    #[test]
    fn a_lookahead_lets_a_target_take_later_frames_as_sources() {
        let config = SelectConfig {
            lookahead_frames: 6,
            ..SelectConfig::default()
        };
        let mut buffer = KeyframeBuffer::new(config);
        let mut out = Vec::new();
        for id in 0..20u64 {
            let selected = buffer.push(frame_at(id, 0.02 * id as f64));
            assert_eq!(selected.is_some(), id >= 6, "frame {id}");
            out.extend(selected);
        }
        out.extend(buffer.finish());
        let ids: Vec<u64> = out.iter().map(|(t, _)| t.id).collect();
        assert_eq!(ids, (0..20).collect::<Vec<_>>());
        let sources_of =
            |selection: &Selection| -> Vec<u64> { selection.1.iter().map(|f| f.id).collect() };
        let of_10 = sources_of(&out[10]);
        assert_eq!(of_10.len(), 3);
        assert!(of_10.contains(&5) && of_10.contains(&15), "{of_10:?}");
        let of_19 = sources_of(&out[19]);
        assert!(
            of_19.contains(&14) && of_19.iter().all(|&i| i < 19),
            "{of_19:?}"
        );
        let mut causal = KeyframeBuffer::new(SelectConfig {
            lookahead_frames: 0,
            ..SelectConfig::default()
        });
        let mut last = Vec::new();
        for id in 0..=10u64 {
            last = causal.push(frame_at(id, 0.02 * id as f64)).unwrap().1;
        }
        let ids: Vec<u64> = last.iter().map(|f| f.id).collect();
        assert!(ids.contains(&5) && ids.iter().all(|&i| i < 10), "{ids:?}");
    }
}

/// The streaming form of source selection: a bounded buffer of recent frames from which each
/// target picks its sources (earlier frames, and the `lookahead_frames` after it once they have
/// come), and the [`Keyframes`] kept of the frames that left it, for a target with no source among
/// the recent ones.
#[derive(Debug)]
pub struct KeyframeBuffer {
    config: SelectConfig,
    /// Up to `max_frame_gap` frames before the oldest target still waiting, then the waiting ones.
    frames: std::collections::VecDeque<Arc<PosedFrame>>,
    /// How many of the newest `frames` still wait for their lookahead.
    waiting: usize,
    keyframes: Keyframes<Arc<PosedFrame>>,
}

/// A target and its sources (empty = "no source").
pub type Selection = (Arc<PosedFrame>, Vec<Arc<PosedFrame>>);

impl KeyframeBuffer {
    /// A buffer holding the last `config.max_frame_gap` frames, the targets waiting for their
    /// `config.lookahead_frames`, and up to `config.keyframes` older frames.
    pub fn new(config: SelectConfig) -> Self {
        Self {
            config,
            frames: std::collections::VecDeque::with_capacity(
                config.max_frame_gap + config.lookahead_frames + 1,
            ),
            waiting: 0,
            keyframes: Keyframes::default(),
        }
    }

    /// Adds the next frame of the stream; returns the target whose lookahead it completes (this
    /// frame itself without lookahead) with its sources (up to `max_sources`).
    pub fn push(&mut self, frame: Arc<PosedFrame>) -> Option<Selection> {
        self.frames.push_back(frame);
        self.waiting += 1;
        (self.waiting > self.config.lookahead_frames).then(|| self.select_oldest_waiting())
    }

    /// At the end of the stream: the targets still waiting, oldest first, each with its sources
    /// among the frames that came.
    pub fn finish(&mut self) -> Vec<Selection> {
        std::iter::from_fn(|| (self.waiting > 0).then(|| self.select_oldest_waiting())).collect()
    }

    fn select_oldest_waiting(&mut self) -> Selection {
        let meta = |f: &PosedFrame| FrameMeta {
            id: f.id,
            timestamp_ns: f.timestamp_ns,
            world_from_cam: f.world_from_cam,
            has_depth: f.depth.is_some(),
        };
        let target_pos = self.frames.len() - self.waiting;
        let target = Arc::clone(&self.frames[target_pos]);
        // Keyframes first, then the window (the target and its lookahead included): positions in
        // one list.
        let buffered: Vec<&Arc<PosedFrame>> =
            self.keyframes.iter().chain(self.frames.iter()).collect();
        let metas: Vec<FrameMeta> = buffered.iter().map(|f| meta(f)).collect();
        let n_key = self.keyframes.len();
        let window = SelectConfig {
            max_frame_gap: self.frames.len(),
            ..self.config
        };
        let keyframe_pos: Vec<usize> = (0..n_key).collect();
        let chosen = select_sources_or_keyframes(
            &window,
            &target.intrinsics,
            &metas,
            n_key + target_pos,
            &keyframe_pos,
        );
        let sources = chosen
            .into_iter()
            .filter_map(|i| buffered.get(i).map(|f| Arc::clone(f)))
            .filter(|f| f.size() == target.size())
            .collect();
        self.waiting -= 1;
        while self.frames.len() - self.waiting > self.config.max_frame_gap {
            if let Some(left) = self.frames.pop_front() {
                let centre = left.world_from_cam.translation;
                self.keyframes.offer(&self.config, centre, left);
            }
        }
        (target, sources)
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
