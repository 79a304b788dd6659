use glam::DVec3;
use planemvs::dataset::recording::ColourFormat;
use planemvs::dataset::{self, FrameSource, OpenOptions};
use planemvs::synth::{SynthConfig, SynthSequence, write_recording};

fn small(seed: u64, frames: usize) -> SynthConfig {
    SynthConfig::new(seed, frames).with_size(160, 120)
}

#[test]
fn depth_equals_the_plane_depth_formula_of_each_pixels_plane() {
    for seed in [0, 5] {
        let seq = SynthSequence::new(small(seed, 60));
        let k = seq.intrinsics();
        // Planes whose pixels were checked, over the frames (one may face a corner).
        let mut planes_checked = std::collections::BTreeSet::new();
        for index in [0, 30, 59] {
            let r = seq.render(index).unwrap();
            let planes = seq.visible_planes(index).unwrap();
            let mut checked = 0;
            for y in 0..k.height {
                for x in 0..k.width {
                    let id = *r.instances.get(x, y);
                    if id == 0 {
                        continue;
                    }
                    let plane = planes
                        .iter()
                        .find(|(i, _)| *i == id)
                        .map(|(_, p)| p)
                        .expect("visible plane");
                    let expected = plane
                        .depth_at(&k, x as f64, y as f64)
                        .expect("plane in front");
                    let got = f64::from(*r.depth.get(x, y));
                    assert!(
                        (got - expected).abs() <= 1e-6 * expected,
                        "({x},{y}) id {id}: {got} vs {expected}"
                    );
                    checked += 1;
                    planes_checked.insert(id);
                }
            }
            assert!(checked > 5000, "{checked}");
        }
        assert!(
            planes_checked.len() >= 3,
            "seed {seed}: only {} planes",
            planes_checked.len()
        );
    }
}

#[test]
fn instance_and_semantic_maps_agree_with_the_polygons() {
    let seq = SynthSequence::new(small(3, 8));
    let k = seq.intrinsics();
    let planes = seq.world_planes().unwrap().to_vec();
    for index in [0, 7] {
        let r = seq.render(index).unwrap();
        let pose = seq.meta(index).unwrap().world_from_cam;
        for y in (0..k.height).step_by(3) {
            for x in (0..k.width).step_by(3) {
                let id = *r.instances.get(x, y);
                if id == 0 {
                    continue;
                }
                let plane = planes.iter().find(|p| p.id == id).unwrap();
                assert_eq!(
                    *r.semantics.get(x, y),
                    plane.class.id(),
                    "class of plane {id}"
                );
                let d = f64::from(*r.depth.get(x, y));
                let p = pose.transform_point(k.ray(x as f64, y as f64) * d);
                let n = DVec3::from_array(plane.normal);
                assert!((n.dot(p) + plane.offset).abs() < 1e-4, "off plane {id}");
                // Inside the rectangle spanned by the polygon's first three corners.
                let c: Vec<DVec3> = plane
                    .polygon
                    .iter()
                    .map(|v| DVec3::from_array(*v))
                    .collect();
                let (e1, e2) = (c[1] - c[0], c[3] - c[0]);
                let rel = p - c[0];
                let (a, b) = (
                    rel.dot(e1) / e1.length_squared(),
                    rel.dot(e2) / e2.length_squared(),
                );
                assert!(
                    (-1e-4..=1.0 + 1e-4).contains(&a) && (-1e-4..=1.0 + 1e-4).contains(&b),
                    "outside polygon {id}: {a} {b}"
                );
            }
        }
    }
}

#[test]
fn scenes_have_all_the_expected_content() {
    let mut classes = std::collections::BTreeSet::new();
    let mut clutter = 0;
    for seed in 0..8 {
        let seq = SynthSequence::new(small(seed, 1));
        classes.extend(seq.world_planes().unwrap().iter().map(|p| p.class));
        clutter += seq.scene().primitives.len();
        // Walls, floor, a door at least.
        assert!(seq.world_planes().unwrap().len() >= 6);
    }
    assert!(classes.len() >= 9, "{classes:?}");
    assert!(clutter > 10);
}

#[test]
fn the_camera_walks_at_hand_held_speed_inside_the_room() {
    let seq = SynthSequence::new(small(2, 90));
    let size = seq.scene().size;
    let mut path = 0.0;
    for i in 0..90 {
        let p = seq.meta(i).unwrap().world_from_cam.translation;
        assert!(
            p.x > 0.2
                && p.y > 0.2
                && p.x < size.x - 0.2
                && p.y < size.y - 0.2
                && p.z > 1.0
                && p.z < size.z
        );
        if i > 0 {
            path += (p - seq.meta(i - 1).unwrap().world_from_cam.translation).length();
        }
    }
    let speed = path / 3.0;
    assert!((0.25..=0.7).contains(&speed), "{speed} m/s");
}

#[test]
fn same_seed_gives_same_bytes_and_poses_round_trip_through_the_layout() {
    let a = SynthSequence::new(small(4, 3));
    let b = SynthSequence::new(small(4, 3));
    assert_eq!(
        a.read(2).unwrap().rgb.as_raw(),
        b.read(2).unwrap().rgb.as_raw()
    );
    let c = SynthSequence::new(small(5, 3));
    assert_ne!(
        a.read(2).unwrap().rgb.as_raw(),
        c.read(2).unwrap().rgb.as_raw()
    );

    let tmp = tempfile::tempdir().unwrap();
    let (d1, d2) = (tmp.path().join("a"), tmp.path().join("b"));
    write_recording(small(4, 3), &d1, ColourFormat::Jpeg(90)).unwrap();
    write_recording(small(4, 3), &d2, ColourFormat::Jpeg(90)).unwrap();
    for rel in [
        "manifest.json",
        "rgb/000002.jpg",
        "depth/000002.png",
        "gt/instances/000001.png",
        "gt/planes.json",
    ] {
        assert_eq!(
            std::fs::read(d1.join(rel)).unwrap(),
            std::fs::read(d2.join(rel)).unwrap(),
            "{rel}"
        );
    }
    let rec = dataset::open(&d1, OpenOptions::default()).unwrap();
    assert_eq!(rec.intrinsics(), a.intrinsics());
    assert_eq!(rec.world_planes().unwrap(), a.world_planes().unwrap());
    for i in 0..3 {
        assert_eq!(
            rec.meta(i).unwrap().world_from_cam,
            a.meta(i).unwrap().world_from_cam
        );
        let (g1, g2) = (
            rec.ground_truth(i).unwrap().unwrap(),
            a.ground_truth(i).unwrap().unwrap(),
        );
        assert_eq!(g1, g2);
        let (d_rec, d_mem) = (
            rec.read_depth(i).unwrap().unwrap(),
            a.read_depth(i).unwrap().unwrap(),
        );
        for (p, q) in d_rec.as_slice().iter().zip(d_mem.as_slice()) {
            assert!((p - q).abs() <= 1e-4 + 1e-6, "{p} vs {q}");
        }
    }
}

#[test]
fn bundled_synthetic_recording_has_ground_truth() {
    let dir = crate::util::repo().join("recordings/synth_room1");
    let rec = dataset::open(&dir, OpenOptions::default()).unwrap();
    assert_eq!(rec.intrinsics().width, 640);
    assert!(rec.world_planes().unwrap().len() > 10);
    let gt = rec.ground_truth(0).unwrap().unwrap();
    assert!(gt.instances.as_slice().iter().any(|i| *i != 0));
}
