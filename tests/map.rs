use planemvs::eval::runner::{EvalOptions, Stage, evaluate};
use planemvs::synth::{SynthConfig, SynthSequence};

/// The fused map of a 300-frame synthetic room (seed 5, 640×480, rendered in memory) against its
/// world planes. Bounds are set from measurement (2026-12-12: precision 0.6 with 5 fused planes,
/// recall 4/18, normal 1.09°, offset 1.8 cm, F-score 0.45; with the gravity-held fit and the
/// mean-filled MVS volume: precision 0.75 with 4 planes, recall 5/18, normal 0.67°, offset 3.1 cm,
/// F-score 0.58; 2026-12-16, with the per-observation normal standard error and the parallax
/// confirmation: precision 1.0 with 4 planes, recall 7/18, normal 0.61°, offset 2.2 cm, F-score
/// 0.67; 2026-12-17, with the area-calibrated plane score: precision 1.0 with 4 planes, recall
/// 7/18, normal 0.67°, offset 2.5 cm, F-score 0.66; with walls held to the stream's wall
/// directions: precision 1.0 with 4 planes, recall 7/18, normal 0.01°, offset 2.5 cm, F-score
/// 0.69; with certain-only confirmation of unusual orientations, the normal-uncertainty floor,
/// depth³ weights and observations out to 7 m: precision 1.0 with 6 planes, recall 9/18, normal
/// 0.07°, offset 2.6 cm, F-score 0.79; with the stream floor from near points and turned upright
/// planes taking their contact line: precision 1.0 with 6 planes, recall 9/18, normal 0.07°,
/// offset 1.6 cm, F-score 0.84; 2026-12-18, with dormant tentative planes: precision 1.0, recall
/// 9/18, normal 0.07°, offset 1.7 cm, F-score 0.84), with margin for run-to-run float
/// differences: the map is sparse, but what it holds is right.
#[test]
fn a_300_frame_room_fuses_into_accurate_planes() {
    let seq = SynthSequence::new(SynthConfig::new(5, 300));
    let options = EvalOptions {
        stage: Stage::Map,
        max_frames: None,
        select: Default::default(),
        live_select: false,
        mvs: Default::default(),
        reconstruct: Default::default(),
        fusion: Default::default(),
        dump_dir: None,
    };
    let report = evaluate(&seq, &options, |_, _| {}).unwrap();
    let m = report.map.expect("synthetic rooms have world planes");
    eprintln!("{m:?}");
    assert!(m.gt_planes >= 12, "{m:?}");
    assert!(m.gt_matched >= 3, "{m:?}");
    assert!(m.precision >= 0.4, "{m:?}");
    assert!(m.normal_err_deg < 2.0, "{m:?}");
    assert!(m.offset_err_m < 0.035, "{m:?}");
    assert!(m.fscore > 0.35, "{m:?}");
    // The per-plane outcomes add up to the totals, and a miss says why.
    let in_recall: Vec<_> = m.planes.iter().filter(|g| g.in_recall).collect();
    assert_eq!(in_recall.len(), m.gt_planes);
    assert_eq!(
        in_recall.iter().filter(|g| g.matched.is_some()).count(),
        m.gt_matched
    );
    for g in &m.planes {
        if let Some(b) = &g.matched {
            assert!(b.confirmed && b.angle_deg < 10.0 && b.offset_m < 0.05 && b.iou > 0.0);
            assert!(g.nearest.is_none());
        }
        // A confirmed plane over a missed GT plane within the angle gate is too far off.
        if let Some(n) = g.nearest.filter(|n| n.confirmed) {
            assert!(g.matched.is_none() && n.offset_m >= 0.05, "{g:?}");
        }
        // Sightings: within the gates that define them.
        let s = &g.sightings;
        assert!(s.frames_in_gate <= s.frames, "{g:?}");
        assert_eq!(s.median_offset_m.is_some(), s.frames > 0, "{g:?}");
        assert!(s.median_offset_m.is_none_or(|d| d < 0.25), "{g:?}");
        assert!(s.median_angle_deg.is_none_or(|a| a < 10.0), "{g:?}");
    }
    // The floor is the best-seen plane: most frames' planes sight it within 5 cm (measured 201 of
    // the 300 frames, 2026-12-18).
    let floor = m
        .planes
        .iter()
        .find(|g| g.class == planemvs::classes::PlaneClass::Floor)
        .expect("a floor");
    assert!(floor.sightings.frames_in_gate >= 150, "{floor:?}");
}
