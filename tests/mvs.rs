use glam::DVec3;
use planemvs::geometry::{CamPlane, Intrinsics, Pose};
use planemvs::mvs::{Matcher, MvsConfig, SweepMatcher};
use planemvs::synth::render::{RenderOptions, Renderer};
use planemvs::synth::scene::{Face, Rect, Scene};
use planemvs::synth::texture::Texture;
use planemvs::synth::trajectory::look_pose;
use planemvs::{PlaneClass, PosedFrame};

/// A scene of one textured rectangle `rect` (and nothing else).
fn single_face_scene(rect: Rect, texture: Texture) -> Scene {
    Scene {
        size: DVec3::new(10.0, 10.0, 10.0),
        faces: vec![Face {
            rect,
            plane_id: 1,
            class: Some(PlaneClass::Wall),
            texture,
        }],
        primitives: vec![],
        lights: vec![],
        ambient: 1.0,
        footprints: vec![],
        points_of_interest: vec![],
    }
}

fn frame(renderer: &Renderer, k: &Intrinsics, pose: Pose, id: u64) -> PosedFrame {
    let r = renderer.render(k, &pose, id, &RenderOptions::default());
    PosedFrame::new(id, id as i64, r.rgb, Some(r.depth), *k, pose).unwrap()
}

fn k() -> Intrinsics {
    Intrinsics::new(577.0, 577.0, 319.5, 239.5, 640, 480).unwrap()
}

/// A grain-textured poster wall, the plane x = 2.5 (8 × 6 m about the x axis).
fn poster_wall() -> Renderer {
    let rect = Rect {
        corner: DVec3::new(2.5, -4.0, -3.0),
        u: DVec3::Y,
        v: DVec3::Z,
        width: 8.0,
        height: 6.0,
    };
    let texture = Texture::Grain {
        colour: [0.5, 0.45, 0.4],
        amplitude: 0.35,
        scale: 0.03,
        seed: 7,
    };
    Renderer::new(single_face_scene(rect, texture))
}

/// The relative depth errors of `out` over the interior pixels of `frame`, ascending (the border
/// columns see the scene in the source only partly; no depth counts as an error of 1).
fn interior_errors(out: &planemvs::mvs::MvsOutput, frame: &PosedFrame) -> Vec<f32> {
    let gt = frame.depth.as_ref().unwrap();
    let mut errs: Vec<f32> = Vec::new();
    for y in 40..440 {
        for x in 60..580 {
            let (d, g) = (*out.depth.get(x, y), *gt.get(x, y));
            errs.push(if d > 0.0 { (d - g).abs() / g } else { 1.0 });
        }
    }
    errs.sort_by(f32::total_cmp);
    errs
}

/// The median of [`interior_errors`].
fn median_of(out: &planemvs::mvs::MvsOutput, frame: &PosedFrame) -> f32 {
    let errs = interior_errors(out, frame);
    errs[errs.len() / 2]
}

#[test]
fn textured_fronto_parallel_plane_is_recovered_within_one_percent() {
    // A poster wall 2.5 m in front of a camera looking along world +x; the source is 0.1 m to the side.
    let renderer = poster_wall();
    let tgt = look_pose(DVec3::ZERO, DVec3::X, 0.0);
    let src = look_pose(DVec3::new(0.0, 0.1, 0.0), DVec3::X, 0.0);
    let (ft, fs) = (
        frame(&renderer, &k(), tgt, 0),
        frame(&renderer, &k(), src, 1),
    );
    let matcher = SweepMatcher::new(MvsConfig::default()).unwrap();
    let out = matcher.estimate(&ft, &[&fs]).unwrap();
    let errs = interior_errors(&out, &ft);
    let median = errs[errs.len() / 2];
    let p90 = errs[errs.len() * 9 / 10];
    eprintln!("fronto: median rel err {median:.4}, p90 {p90:.4}");
    assert!(median < 0.01, "median relative error {median}");
    // The plane parameters themselves: p = (0, 0, −1/2.5). Measured: the local orientation fit
    // leaves ~10° of tilt noise per pixel ((−0.05, 0.04, −0.40) at the centre), so allow 15°.
    let p = CamPlane {
        p: glam::Vec3::from_array(*out.planes_work.get(80, 60)).as_dvec3(),
    };
    let truth = CamPlane::fronto_parallel(2.5);
    assert!(
        p.normal_angle(&truth).to_degrees() < 15.0,
        "{p:?} vs {truth:?}"
    );
    assert!((p.distance() - 2.5).abs() < 0.05 * 2.5);
}

#[test]
fn the_dense_sweep_agrees_with_the_direct_homography_warp_at_every_level() {
    use planemvs::mvs::cost::{InverseDepthLevels, SourceWarp, cost_curves, reference_plane_cost};
    use planemvs::mvs::features::compute;
    let seq = planemvs::synth::SynthSequence::new(planemvs::synth::SynthConfig::new(3, 30));
    use planemvs::dataset::FrameSource;
    let (t, s) = (seq.read(20).unwrap(), seq.read(13).unwrap());
    let (ft, fs) = (compute(&t, 4, 3.0), compute(&s, 4, 3.0));
    let rel = Pose::src_from_tgt(&s.world_from_cam, &t.world_from_cam);
    let levels = InverseDepthLevels::new(0.3, 12.0, 48);
    let curves = cost_curves(&ft, &[SourceWarp::new(&ft, &fs, &rel)], levels, Vec::new());
    let mut compared = 0;
    for (u, v) in [(10u32, 10u32), (80, 60), (150, 100), (40, 90)] {
        for level in [0usize, 7, 20, 47] {
            // A fronto-parallel plane through level ℓ at this pixel: p = (0, 0, −s_ℓ).
            let p = glam::DVec3::new(0.0, 0.0, -f64::from(levels.at(level)));
            let direct = reference_plane_cost(&ft, &[(&fs, rel)], p, u, v);
            let i = (v * ft.grey.width() + u) as usize;
            let swept = curves.data[i * levels.count + level];
            if direct.is_finite() && direct < 1e5 {
                // f64 homography vs f32 incremental warp: positions agree to ~1e-4 px.
                assert!(
                    (direct - swept).abs() < 2e-3,
                    "({u},{v}) level {level}: {direct} vs {swept}"
                );
                compared += 1;
            } else {
                assert!(
                    swept >= planemvs::mvs::cost::INVALID_THRESHOLD,
                    "out of view in both"
                );
            }
        }
    }
    assert!(compared >= 10);
}

#[test]
fn the_warp_of_a_known_plane_moves_a_known_pixel_to_the_right_place() {
    use planemvs::mvs::hypotheses::{Hypotheses, HypothesisConfig};
    // Source 0.1 m to the camera's right (world −y for a camera looking along +x), plane at 2 m:
    // disparity f·b/Z = 577·0.1/2 = 28.85 px to the left.
    let tgt = look_pose(DVec3::ZERO, DVec3::X, 0.0);
    let src = look_pose(DVec3::new(0.0, -0.1, 0.0), DVec3::X, 0.0);
    let rel = Pose::src_from_tgt(&src, &tgt);
    let h = CamPlane::fronto_parallel(2.0).homography(&k(), &k(), &rel);
    let y = h * DVec3::new(400.0, 100.0, 1.0);
    assert!((y.x / y.z - (400.0 - 28.85)).abs() < 1e-9 && (y.y / y.z - 100.0).abs() < 1e-9);
    // Every hypothesis' homography equals H(p) from geometry.
    let hyps = Hypotheses::new(&HypothesisConfig::default());
    let hs = hyps.homographies(&k(), &k(), &rel);
    assert_eq!(hs.len(), 512);
    let direct = planemvs::geometry::plane::homography(hyps.planes[100], &k(), &k(), &rel);
    assert!(hs[100].abs_diff_eq(direct, 1e-12));
}

#[test]
fn a_frame_reused_as_a_source_costs_no_new_features() {
    let seq = planemvs::synth::SynthSequence::new(
        planemvs::synth::SynthConfig::new(3, 30).with_size(320, 240),
    );
    use planemvs::dataset::FrameSource;
    let frames: Vec<_> = [10usize, 3, 17]
        .iter()
        .map(|&i| seq.read(i).unwrap())
        .collect();
    let m = SweepMatcher::new(MvsConfig::default()).unwrap();
    assert!(m.features(&frames[1]).1, "first use computes");
    assert!(!m.features(&frames[1]).1, "second use is cached");
    m.estimate(&frames[0], &[&frames[1], &frames[2]]).unwrap();
    assert!(!m.features(&frames[0]).1 && !m.features(&frames[2]).1);
}

/// Per GT plane with ≥ `min_px` working-resolution pixels: (plane id, class, normal angle error in
/// degrees, relative depth error at the plane's middle pixel) of the median predicted plane.
fn plane_errors(
    seed: u64,
    target: usize,
    sources: &[usize],
    min_px: usize,
) -> Vec<(u16, PlaneClass, f64, f64)> {
    use planemvs::dataset::FrameSource;
    let seq = planemvs::synth::SynthSequence::new(planemvs::synth::SynthConfig::new(seed, 40));
    let t = seq.read(target).unwrap();
    let s: Vec<_> = sources.iter().map(|&i| seq.read(i).unwrap()).collect();
    let refs: Vec<&PosedFrame> = s.iter().collect();
    let out = SweepMatcher::new(MvsConfig::default())
        .unwrap()
        .estimate(&t, &refs)
        .unwrap();
    let gt = seq.ground_truth(target).unwrap().unwrap();
    let visible = seq.visible_planes(target).unwrap();
    let planes = seq.world_planes().unwrap().to_vec();
    let k = t.intrinsics;
    let mut result = Vec::new();
    for (id, truth) in visible {
        // Pixels of this plane, one per working-resolution pixel.
        let scale = k.width / out.planes_work.width();
        let mut ps: Vec<(u32, u32, glam::Vec3)> = Vec::new();
        for y in (0..k.height).step_by(scale as usize) {
            for x in (0..k.width).step_by(scale as usize) {
                let work = out.planes_work.get(x / scale, y / scale);
                if *gt.instances.get(x, y) == id {
                    ps.push((x, y, glam::Vec3::from_array(*work)));
                }
            }
        }
        if ps.len() < min_px {
            continue;
        }
        // Component-wise median plane over the instance (robust pooling).
        let med = |c: usize| {
            let mut v: Vec<f32> = ps.iter().map(|p| p.2[c]).collect();
            v.sort_by(f32::total_cmp);
            f64::from(v[v.len() / 2])
        };
        let pred = CamPlane {
            p: glam::DVec3::new(med(0), med(1), med(2)),
        };
        let angle = pred.normal_angle(&truth).to_degrees();
        let (x, y, _) = ps[ps.len() / 2];
        let (dp, dt) = (
            pred.depth_at(&k, f64::from(x), f64::from(y)),
            truth.depth_at(&k, f64::from(x), f64::from(y)),
        );
        let rel = match (dp, dt) {
            (Some(a), Some(b)) => (a - b).abs() / b,
            _ => 1.0,
        };
        let class = planes.iter().find(|q| q.id == id).map(|q| q.class).unwrap();
        result.push((id, class, angle, rel));
    }
    result
}

#[test]
fn synthetic_pairs_recover_the_gt_planes_textureless_walls_included() {
    let mut errors = Vec::new();
    for (seed, target, sources) in [
        (3u64, 20usize, [13usize, 27usize]),
        (0, 25, [18, 32]),
        (6, 20, [12, 28]),
    ] {
        errors.extend(plane_errors(seed, target, &sources, 400));
    }
    for e in &errors {
        eprintln!(
            "plane {:>3} {:<18} normal {:5.1}°  depth {:5.1}%",
            e.0,
            e.1.name(),
            e.2,
            100.0 * e.3
        );
    }
    assert!(errors.len() >= 8, "{} planes", errors.len());
    // Bounds from measurement (3 synthetic pairs, 20 planes ≥ 400 px, default settings, 2026-12-12):
    // median depth error 3.2–3.5 %, median normal error 15–20°; textureless walls are the weak spot.
    let depth_med = crate::util::median(errors.iter().map(|e| e.3).collect());
    let normal_med = crate::util::median(errors.iter().map(|e| e.2).collect());
    eprintln!(
        "median depth error {:.1} %, median normal error {normal_med:.1}°",
        100.0 * depth_med
    );
    assert!(depth_med < 0.07, "median depth error {depth_med}");
    assert!(normal_med < 25.0, "median normal error {normal_med}");
    let walls: Vec<f64> = errors
        .iter()
        .filter(|e| e.1 == PlaneClass::Wall)
        .map(|e| e.3)
        .collect();
    assert!(walls.len() >= 3);
    let wall_med = crate::util::median(walls);
    assert!(wall_med < 0.25, "median wall depth error {wall_med}");
}

/// Detection + reconstruction on a synthetic frame: (IoU of each GT plane ≥ 1 % of the image with
/// its best reconstructed plane, whether clutter pixels were claimed by a plane).
fn reconstruct_synthetic(
    seed: u64,
    target: usize,
    sources: [usize; 2],
) -> (Vec<f64>, f64, f32, f32, usize) {
    use planemvs::dataset::FrameSource;
    use planemvs::detect::{Detector, RegionDetector};
    let seq = planemvs::synth::SynthSequence::new(planemvs::synth::SynthConfig::new(seed, 40));
    let t = seq.read(target).unwrap();
    let s: Vec<_> = sources.iter().map(|&i| seq.read(i).unwrap()).collect();
    let out = SweepMatcher::new(MvsConfig::default())
        .unwrap()
        .estimate(&t, &[&s[0], &s[1]])
        .unwrap();
    let det = RegionDetector::default().detect(&t);
    let rec = planemvs::reconstruct::reconstruct(
        &t,
        &det,
        &out,
        &planemvs::reconstruct::ReconstructConfig::default(),
    );
    let gt = seq.ground_truth(target).unwrap().unwrap();
    let (w, h) = t.size();
    let masks: Vec<Vec<bool>> = rec
        .planes
        .iter()
        .map(|p| planemvs::reconstruct::full_res_mask(&p.mask, rec.scale, w, h))
        .collect();
    let labels = gt.instances.as_slice();
    let mut ids: Vec<u16> = labels.iter().copied().filter(|l| *l != 0).collect();
    ids.sort_unstable();
    ids.dedup();
    let mut ious = Vec::new();
    for id in ids {
        let area = labels.iter().filter(|l| **l == id).count();
        if area < (w * h) as usize / 100 {
            continue;
        }
        let best = masks
            .iter()
            .map(|m| {
                let inter = labels
                    .iter()
                    .zip(m)
                    .filter(|(l, m)| **l == id && **m)
                    .count();
                let union = labels
                    .iter()
                    .zip(m)
                    .filter(|(l, m)| **l == id || **m)
                    .count();
                inter as f64 / union.max(1) as f64
            })
            .fold(0.0, f64::max);
        ious.push(best);
    }
    // Clutter: rendered pixels on no GT plane that are not on the ceiling (z below the room height).
    let depth = t.depth.as_ref().unwrap();
    let room_height = seq.scene().size.z;
    let k = t.intrinsics;
    let clutter: Vec<usize> = (0..labels.len())
        .filter(|&i| {
            let d = depth.as_slice()[i];
            if labels[i] != 0 || d <= 0.0 {
                return false;
            }
            let (x, y) = ((i as u32 % w) as f64, (i as u32 / w) as f64);
            t.world_from_cam
                .transform_point(k.ray(x, y) * f64::from(d))
                .z
                < room_height - 1e-3
        })
        .collect();
    let claimed = clutter
        .iter()
        .filter(|&&i| masks.iter().any(|m| m[i]))
        .count();
    let gt_depth = depth.as_slice();
    let pixel = planemvs::eval::depth_metrics(out.depth.as_slice(), gt_depth, None)
        .unwrap()
        .abs_rel as f32;
    let fin = planemvs::eval::depth_metrics(rec.depth.as_slice(), gt_depth, None)
        .unwrap()
        .abs_rel as f32;
    (
        ious,
        claimed as f64 / clutter.len().max(1) as f64,
        pixel,
        fin,
        clutter.len(),
    )
}

#[test]
fn reconstruction_finds_the_large_gt_planes_and_stitched_depth_beats_pixel_depth() {
    // seed 5 (wood floor, painted walls): measured 2026-12-12 — IoUs of GT planes ≥ 1 % of the image.
    let (ious, _, pixel, fin, _) = reconstruct_synthetic(5, 20, [12, 28]);
    eprintln!("IoUs {ious:.2?}, AbsRel pixel {pixel:.3} → stitched {fin:.3}");
    assert!(ious.len() >= 3);
    let matched = ious.iter().filter(|i| **i > 0.5).count();
    assert!(matched + 1 >= ious.len(), "{ious:?}");
    assert!(fin <= pixel * 1.02, "stitched {fin} vs pixel {pixel}");
}

#[test]
fn clutter_claimed_by_planes_stays_within_its_measured_share() {
    // A known weakness of the training-free detector and reconstruction: non-planar clutter is
    // mostly claimed by planes. Measured 2026-12-24 (frame 20 of each seed's 40-frame walk, the
    // walk keeping its clearance between waypoints): seed 1 95.5 % of 25569 px (two balls on the
    // carpet, whose plane-MVS depth is flat to 1 %, and a lamp pole), seed 5 98.9 % of 4586 px,
    // seed 4 100 % of 265 px, seeds 0 and 2 none in view: 96 % in all. (Before that walk fix,
    // seed 1's camera stood beside a lamp globe, which was 87 % unclaimed, and the share was
    // 31 %.) The bound guards against the rest of the clutter being claimed too.
    let (mut claimed_px, mut total) = (0.0, 0usize);
    for seed in [1u64, 5, 0, 2, 4] {
        let (_, claimed, _, _, n) = reconstruct_synthetic(seed, 20, [12, 28]);
        eprintln!(
            "seed {seed}: {n} clutter px, {:.1} % inside a reported plane",
            100.0 * claimed
        );
        claimed_px += claimed * n as f64;
        total += n;
    }
    let fraction = claimed_px / total.max(1) as f64;
    assert!(
        total > 25_000 && fraction < 0.985,
        "{:.1} % of clutter claimed",
        100.0 * fraction
    );
}

/// A plane prior is swept at its exact plane in the target's camera: with a fixed hypothesis set
/// of one useless plane, a textured wall seen 30° off its normal (camera turned and moved off the
/// world origin) is recovered only from its world plane given as a prior.
#[test]
fn a_plane_prior_is_swept_at_its_plane_in_the_target_camera() {
    let renderer = poster_wall();
    let forward = DVec3::new(30f64.to_radians().cos(), 30f64.to_radians().sin(), 0.0);
    let tgt = look_pose(DVec3::new(0.0, -1.0, 0.2), forward, 0.0);
    let src = look_pose(DVec3::new(0.0, -0.9, 0.2), forward, 0.0);
    let (ft, fs) = (
        frame(&renderer, &k(), tgt, 0),
        frame(&renderer, &k(), src, 1),
    );
    // One hypothesis, p = (−2, −2, −2), no fronto-parallel ones, and priors swept at every pixel
    // (the wall is textured, so the default gate would keep them from it).
    let config = MvsConfig {
        plane_priors: 8,
        prior_max_matchability: 0.0,
        hypotheses: planemvs::mvs::hypotheses::HypothesisConfig {
            per_axis: 1,
            ..Default::default()
        },
        fronto_hypotheses: 0,
        ..MvsConfig::default()
    };
    let matcher = SweepMatcher::new(config).unwrap();
    // The wall x = 2.5: n·X + offset = 0.
    let wall = planemvs::geometry::WorldPlane::new(DVec3::X, -2.5).unwrap();
    let without = median_of(&matcher.estimate(&ft, &[&fs]).unwrap(), &ft);
    let with = median_of(
        &matcher.estimate_with_priors(&ft, &[&fs], &[wall]).unwrap(),
        &ft,
    );
    eprintln!("median relative depth error without the prior {without:.4}, with it {with:.4}");
    assert!(with < 0.01, "with the prior: {with}");
    assert!(without > 0.1, "without the prior: {without}");
    // Priors are ignored when the setting is 0 (the default).
    let off = SweepMatcher::new(MvsConfig {
        plane_priors: 0,
        ..config
    })
    .unwrap();
    let ignored = median_of(
        &off.estimate_with_priors(&ft, &[&fs], &[wall]).unwrap(),
        &ft,
    );
    assert!(ignored > 0.1, "priors off: {ignored}");
}
