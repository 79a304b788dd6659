use crate::util::{rgb, tempdir};
use glam::{DMat3, DQuat, DVec3};
use planemvs::dataset::recording::{ColourFormat, MANIFEST};
use planemvs::dataset::{
    self, FrameGroundTruth, GtPlane, OpenOptions, RecordingWriter, WriterOptions,
};
use planemvs::{Intrinsics, PlaneClass, Pose, PosedFrame, Raster};
use std::fs;

fn frame(i: u64) -> PosedFrame {
    let k = Intrinsics::new(30.0, 31.0, 11.5, 7.5, 24, 16).unwrap();
    let pose = Pose::new(
        DMat3::from_quat(DQuat::from_euler(
            glam::EulerRot::XYZ,
            0.1 * i as f64,
            -0.3,
            0.7,
        )),
        DVec3::new(0.123456789 * i as f64, -2.5, 1.0 / 3.0),
    )
    .unwrap();
    let depth = Raster::from_fn(24, 16, |x, y| {
        if x == 0 {
            0.0
        } else {
            0.5 + 0.01 * (x + y) as f32
        }
    });
    PosedFrame::new(
        i,
        1_000_000_000 + 33_333_333 * i as i64,
        rgb(24, 16, i as u8),
        Some(depth),
        k,
        pose,
    )
    .unwrap()
}

fn gt() -> FrameGroundTruth {
    FrameGroundTruth {
        instances: Raster::from_fn(24, 16, |x, _| if x < 12 { 1 } else { 300 }),
        semantics: Raster::from_fn(24, 16, |x, _| {
            if x < 12 {
                PlaneClass::Wall.id()
            } else {
                PlaneClass::Floor.id()
            }
        }),
    }
}

#[test]
fn writer_and_reader_round_trip_frames_poses_and_ground_truth() {
    let tmp = tempdir();
    let dir = tmp.path().join("rec");
    let options = WriterOptions {
        colour: ColourFormat::Png,
        depth_units_per_metre: 5000.0,
    };
    let mut w = RecordingWriter::create(&dir, "round trip", frame(0).intrinsics, options).unwrap();
    let planes = vec![GtPlane {
        id: 1,
        class: PlaneClass::Wall,
        normal: [0.0, 0.0, -1.0],
        offset: 3.0,
        polygon: vec![[0.0, 0.0, 3.0], [1.0, 0.0, 3.0], [1.0, 1.0, 3.0]],
    }];
    for i in 0..3 {
        w.write(&frame(i), (i != 1).then(gt).as_ref()).unwrap();
    }
    w.set_world_planes(planes.clone());
    w.finish().unwrap();

    let src = dataset::open(&dir, OpenOptions::default()).unwrap();
    assert_eq!(src.layout(), dataset::Layout::Recording);
    assert_eq!(src.len(), 3);
    assert_eq!(src.intrinsics(), frame(0).intrinsics);
    assert_eq!(src.world_planes().unwrap(), &planes[..]);
    for i in 0..3 {
        let a = frame(i);
        let b = src.read(i as usize).unwrap();
        assert_eq!((b.id, b.timestamp_ns), (a.id, a.timestamp_ns));
        assert_eq!(
            b.world_from_cam, a.world_from_cam,
            "poses are exact through JSON"
        );
        assert_eq!(b.rgb, a.rgb, "PNG colour is lossless");
        let (da, db) = (a.depth.unwrap(), b.depth.unwrap());
        for (x, y) in da.as_slice().iter().zip(db.as_slice()) {
            assert!((x - y).abs() <= 0.5 / 5000.0 + 1e-6, "{x} vs {y}");
        }
        let g = src.ground_truth(i as usize).unwrap();
        if i == 1 {
            assert!(g.is_none());
        } else {
            assert_eq!(g.unwrap(), gt());
        }
    }
}

#[test]
fn missing_colour_file_fails_that_frame_only_and_bad_manifest_is_named() {
    let tmp = tempdir();
    let dir = tmp.path().join("rec");
    let mut w =
        RecordingWriter::create(&dir, "x", frame(0).intrinsics, WriterOptions::default()).unwrap();
    for i in 0..2 {
        w.write(&frame(i), None).unwrap();
    }
    w.finish().unwrap();
    fs::remove_file(dir.join("rgb/000000.jpg")).unwrap();
    let src = dataset::open(&dir, OpenOptions::default()).unwrap();
    let err = src.read(0).unwrap_err();
    assert!(err.to_string().contains("rgb/000000.jpg"), "{err}");
    assert!(src.read(1).is_ok());

    let text = fs::read_to_string(dir.join(MANIFEST)).unwrap();
    fs::write(
        dir.join(MANIFEST),
        text.replace("\"fx\": 30.0", "\"fx\": -30.0"),
    )
    .unwrap();
    let err = dataset::open(&dir, OpenOptions::default()).err().unwrap();
    assert!(
        err.to_string().contains("intrinsics") && err.to_string().contains("manifest.json"),
        "{err}"
    );
    fs::write(dir.join(MANIFEST), "{ not json").unwrap();
    let err = dataset::open(&dir, OpenOptions::default()).err().unwrap();
    assert!(err.to_string().contains("manifest.json"), "{err}");
}

#[test]
fn bundled_sample_recording_reads() {
    let dir = crate::util::repo().join("recordings/hololens_000");
    let src = dataset::open(&dir, OpenOptions::default()).unwrap();
    assert_eq!(src.len(), 40);
    let f = src.read(0).unwrap();
    assert_eq!(f.rgb.dimensions(), (540, 360));
    assert!(f.depth.unwrap().valid_fraction() > 0.3);
}
