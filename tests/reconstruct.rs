//! Reconstruction over a stream: the state a `Reconstructor` carries from frame to frame (the
//! floor's height, the wall directions learnt from floor-contact lines) and what it does to walls,
//! against the same frames reconstructed one by one with no stream state.

use glam::DVec3;
use planemvs::dataset::{FrameSource, GtPlane};
use planemvs::detect::{Detector, RegionDetector};
use planemvs::mvs::{Matcher, MvsConfig, SweepMatcher};
use planemvs::reconstruct::{
    ReconstructConfig, Reconstruction, Reconstructor, full_res_mask, reconstruct,
};
use planemvs::select::{KeyframeBuffer, SelectConfig};
use planemvs::synth::{SynthConfig, SynthSequence};
use planemvs::{PlaneClass, PosedFrame};
use std::sync::Arc;

/// Per reconstructed wall (its mask mostly on one GT wall, `labels` the frame's GT instance map):
/// normal angle error, degrees, and the relative error of its distance from the camera.
fn wall_errors(
    planes: &[GtPlane],
    labels: &[u16],
    frame: &PosedFrame,
    rec: &Reconstruction,
) -> Vec<(f64, f64)> {
    let (w, h) = frame.size();
    let mut out = Vec::new();
    for p in &rec.planes {
        let Some(world) = p.world else { continue };
        let mask = full_res_mask(&p.mask, rec.scale, w, h);
        let mut counts = std::collections::HashMap::<u16, usize>::new();
        let mut area = 0usize;
        for (m, l) in mask.iter().zip(labels) {
            if *m {
                area += 1;
                *counts.entry(*l).or_default() += 1;
            }
        }
        let Some((&id, &n)) = counts.iter().max_by_key(|(_, n)| **n) else {
            continue;
        };
        let Some(g) = planes.iter().find(|g| g.id == id) else {
            continue;
        };
        if g.class != PlaneClass::Wall || n * 2 < area {
            continue;
        }
        let gt_world = g.world_plane().unwrap();
        let angle = gt_world
            .normal
            .dot(world.normal)
            .abs()
            .clamp(0.0, 1.0)
            .acos()
            .to_degrees();
        let camera = frame.world_from_cam.translation;
        let (d_rec, d_gt) = (
            world.signed_distance(camera).abs(),
            gt_world.signed_distance(camera).abs(),
        );
        out.push((angle, (d_rec - d_gt).abs() / d_gt));
    }
    out
}

/// Degrees between a horizontal direction and the nearest of the world's x/y axes (the synthetic
/// rooms' walls are axis-aligned).
fn degrees_off_room_axes(axis: DVec3) -> f64 {
    let a = axis.y.atan2(axis.x).to_degrees().rem_euclid(90.0);
    a.min(90.0 - a)
}

#[test]
fn over_a_stream_walls_are_held_to_the_learnt_room_axes_and_their_floor_contact() {
    // Seed 5, 300 frames with sources picked as the pipeline picks them; walls scored on every
    // 3rd frame once the stream knows its wall directions (from frame 50). Measured 2026-12-17:
    // axis 0.11° off the room's; 160 walls; median angle to their GT normal 0.38° streamed
    // against 23.1° alone, under 2° 51 % against 8 %; median distance error 4.1 % against 10.4 %.
    // (Before slanted regions standing on the floor took the plane of their contact line: axis
    // 0.46°, median angle 22.4°, under 2° 31 %, distance 7.9 %.)
    let seq = SynthSequence::new(SynthConfig::new(5, 300));
    let planes = seq.world_planes().unwrap();
    let config = ReconstructConfig::default();
    let matcher = SweepMatcher::new(MvsConfig::default()).unwrap();
    let detector = RegionDetector::default();
    // Earlier frames only, so that every frame comes out as it is pushed.
    let mut buffer = KeyframeBuffer::new(SelectConfig {
        lookahead_frames: 0,
        ..SelectConfig::default()
    });
    let mut stream = Reconstructor::new(config);
    let (mut streamed, mut alone) = (Vec::new(), Vec::new());
    let mut last_axis = None;
    for i in 0..seq.len() {
        let Some((frame, sources)) = buffer.push(Arc::new(seq.read(i).unwrap())) else {
            continue;
        };
        if sources.is_empty() {
            continue;
        }
        let refs: Vec<&PosedFrame> = sources.iter().map(|s| s.as_ref()).collect();
        let mvs = matcher.estimate(&frame, &refs).unwrap();
        let det = detector.detect(&frame);
        let rec = stream.reconstruct(&frame, &det, &mvs);
        // Every 3rd frame once the stream knows its wall directions.
        if rec.wall_axis.is_some() && i % 3 == 0 {
            let gt = seq.ground_truth(i).unwrap().unwrap();
            let labels = gt.instances.as_slice();
            streamed.extend(wall_errors(planes, labels, &frame, &rec));
            let single = reconstruct(&frame, &det, &mvs, &config);
            alone.extend(wall_errors(planes, labels, &frame, &single));
        }
        last_axis = rec.wall_axis.or(last_axis);
    }
    let axis = last_axis.expect("the stream learns its wall directions");
    let off = degrees_off_room_axes(axis);
    let angle = |v: &[(f64, f64)]| crate::util::median(v.iter().map(|e| e.0).collect());
    let distance = |v: &[(f64, f64)]| crate::util::median(v.iter().map(|e| e.1).collect());
    let within_2deg =
        |v: &[(f64, f64)]| v.iter().filter(|e| e.0 < 2.0).count() as f64 / v.len() as f64;
    eprintln!(
        "wall axis {off:.2}° off; walls {} streamed / {} alone: median angle {:.2}° / {:.2}°, \
         under 2° {:.2} / {:.2}, median distance error {:.3} / {:.3}",
        streamed.len(),
        alone.len(),
        angle(&streamed),
        angle(&alone),
        within_2deg(&streamed),
        within_2deg(&alone),
        distance(&streamed),
        distance(&alone),
    );
    assert!(off < 2.0, "wall axis {off}° off the room's");
    assert!(streamed.len() >= 50 && alone.len() >= 50);
    assert!(
        angle(&streamed) < 2.0,
        "median wall angle {}°",
        angle(&streamed)
    );
    assert!(
        within_2deg(&streamed) > 0.4 && within_2deg(&streamed) > 3.0 * within_2deg(&alone),
        "walls within 2°: {} streamed, {} alone",
        within_2deg(&streamed),
        within_2deg(&alone)
    );
    assert!(distance(&streamed) < 0.6 * distance(&alone));
}
