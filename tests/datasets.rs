use crate::util::{pose_line, rgb, tempdir, write_depth};
use planemvs::dataset::{self, DatasetError, Layout, OpenOptions};
use std::fs;
use std::path::Path;

fn open(dir: &Path) -> Box<dyn dataset::FrameSource> {
    dataset::open(dir, OpenOptions::default()).expect("open")
}

/// DeepVideoMVS layout with 4 frames: frame 2's pose line is short, frame 3's depth has the wrong
/// size, frame 1 has no depth.
fn write_dvmvs(dir: &Path) {
    fs::create_dir_all(dir.join("images")).unwrap();
    fs::create_dir_all(dir.join("depth")).unwrap();
    for i in 0..4u32 {
        rgb(8, 6, i as u8)
            .save(dir.join(format!("images/{:05}.png", i + 3)))
            .unwrap();
    }
    write_depth(&dir.join("depth/00003.png"), 8, 6, |x, _| 1000 + x as u16);
    write_depth(&dir.join("depth/00006.png"), 4, 3, |_, _| 1500);
    fs::write(dir.join("K.txt"), "10 0 4\n0 11 3\n0 0 1\n").unwrap();
    let lines = [
        pose_line(0.0, 0.0, 0.0),
        pose_line(0.1, 0.0, 0.0),
        "1 0 0 0.2 0 1 0 0".to_string(),
        pose_line(0.3, 0.0, 0.0),
    ];
    fs::write(dir.join("poses.txt"), lines.join("\n")).unwrap();
}

#[test]
fn dvmvs_reads_frames_skips_a_short_pose_line_and_names_a_wrong_depth_size() {
    let tmp = tempdir();
    write_dvmvs(tmp.path());
    let src = open(tmp.path());
    assert_eq!(src.layout(), Layout::Dvmvs);
    assert_eq!(
        src.len(),
        3,
        "the frame with the short pose line is left out"
    );
    assert_eq!(src.skipped().len(), 1);
    assert!(
        src.skipped()[0]
            .reason
            .contains("expected 16 numbers, found 8"),
        "{:?}",
        src.skipped()
    );
    let k = src.intrinsics();
    assert_eq!(
        (k.fx, k.fy, k.cx, k.cy, k.width, k.height),
        (10.0, 11.0, 4.0, 3.0, 8, 6)
    );

    let f0 = src.read(0).unwrap();
    assert_eq!(f0.id, 3);
    let d = f0.depth.as_ref().unwrap();
    assert_eq!(*d.get(5, 2), 1.005);
    assert!(src.read(1).unwrap().depth.is_none());
    assert_eq!(src.meta(1).unwrap().world_from_cam.translation.x, 0.1);

    // Frame index 2 is image 00006 with a 4×3 depth: a clear error, and the reader goes on.
    match src.read(2) {
        Err(DatasetError::ImageSize {
            path,
            expected,
            got,
        }) => {
            assert!(path.ends_with("depth/00006.png"));
            assert_eq!((expected, got), ((8, 6), (4, 3)));
        }
        other => panic!("expected ImageSize, got {other:?}"),
    }
    assert!(src.read(0).is_ok());
    assert!(matches!(
        src.read(9),
        Err(DatasetError::OutOfRange { index: 9, len: 3 })
    ));
}

#[test]
fn dvmvs_nan_pose_is_skipped_and_counted() {
    let tmp = tempdir();
    write_dvmvs(tmp.path());
    let mut lines: Vec<String> = fs::read_to_string(tmp.path().join("poses.txt"))
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    lines[0] = "1 0 0 nan 0 1 0 0 0 0 1 0 0 0 0 1".into();
    lines[2] = pose_line(0.2, 0.0, 0.0);
    fs::write(tmp.path().join("poses.txt"), lines.join("\n")).unwrap();
    let src = open(tmp.path());
    assert_eq!(src.len(), 3);
    assert!(
        src.skipped()[0].reason.contains("not finite"),
        "{:?}",
        src.skipped()
    );
}

#[test]
fn corrupt_colour_file_is_an_error_naming_the_file() {
    let tmp = tempdir();
    write_dvmvs(tmp.path());
    fs::write(tmp.path().join("images/00004.png"), b"not a png").unwrap();
    let src = open(tmp.path());
    let err = src.read(1).unwrap_err();
    assert!(err.to_string().contains("images/00004.png"), "{err}");
    assert!(src.read(0).is_ok());
}

#[test]
fn seven_scenes_defaults_invalid_depth_and_missing_colour() {
    let tmp = tempdir();
    let dir = tmp.path();
    for i in 0..3u32 {
        fs::write(
            dir.join(format!("frame-{i:06}.pose.txt")),
            pose_line(i as f64 * 0.05, 0.0, 0.0),
        )
        .unwrap();
        write_depth(
            &dir.join(format!("frame-{i:06}.depth.png")),
            640,
            480,
            |x, _| if x == 0 { 65535 } else { 2000 },
        );
    }
    rgb(640, 480, 1)
        .save(dir.join("frame-000000.color.png"))
        .unwrap();
    rgb(640, 480, 2)
        .save(dir.join("frame-000002.color.png"))
        .unwrap();
    let src = open(dir);
    assert_eq!(src.layout(), Layout::SevenScenes);
    assert_eq!(src.len(), 2);
    assert_eq!(src.skipped().len(), 1, "frame 1 has no colour image");
    let k = src.intrinsics();
    assert_eq!((k.fx, k.fy, k.cx, k.cy), (585.0, 585.0, 320.0, 240.0));
    let d = src.read(1).unwrap().depth.unwrap();
    assert_eq!(*d.get(0, 0), 0.0, "65535 is invalid");
    assert_eq!(*d.get(1, 0), 2.0);
    assert_eq!(src.meta(1).unwrap().id, 2);

    fs::write(
        dir.join("camera-intrinsics.txt"),
        "500 0 319.5\n0 501 239.5\n0 0 1\n",
    )
    .unwrap();
    let k = open(dir).intrinsics();
    assert_eq!((k.fx, k.fy, k.cx, k.cy), (500.0, 501.0, 319.5, 239.5));
}

fn write_tum(dir: &Path) {
    fs::create_dir_all(dir.join("rgb")).unwrap();
    fs::create_dir_all(dir.join("depth")).unwrap();
    let mut rgb_txt = String::from("# color images\n# file: 'x.bag'\n# timestamp filename\n");
    let mut depth_txt = String::from("# depth maps\n");
    for i in 0..3 {
        let t = 1305031102.0 + i as f64 * 0.1;
        rgb(16, 12, i as u8)
            .save(dir.join(format!("rgb/{t:.6}.png")))
            .unwrap();
        rgb_txt += &format!("{t:.6} rgb/{t:.6}.png\n");
        let td = t + 0.012;
        write_depth(&dir.join(format!("depth/{td:.6}.png")), 16, 12, |_, _| {
            10000
        });
        depth_txt += &format!("{td:.6} depth/{td:.6}.png\n");
    }
    fs::write(dir.join("rgb.txt"), rgb_txt).unwrap();
    fs::write(dir.join("depth.txt"), depth_txt).unwrap();
    // Poses near frames 0 and 1 only; frame 2 (t + 0.2) has none within 20 ms.
    let gt = "# ground truth trajectory\n1305031102.0050 1.0 2.0 3.0 0 0 0 1\n1305031102.0950 1.1 2.0 3.0 0 0 0.7071068 0.7071068\n";
    fs::write(dir.join("groundtruth.txt"), gt).unwrap();
}

#[test]
fn tum_associates_by_timestamp_and_uses_freiburg_intrinsics() {
    let tmp = tempdir();
    let dir = tmp.path().join("rgbd_dataset_freiburg1_desk");
    write_tum(&dir);
    let src = open(&dir);
    assert_eq!(src.layout(), Layout::Tum);
    assert_eq!(src.len(), 2);
    assert!(
        src.skipped()[0].reason.contains("within 20 ms"),
        "{:?}",
        src.skipped()
    );
    let k = src.intrinsics();
    // fr1 (517.3, 516.5, 318.6, 255.3) at 640×480 scaled to 16×12 (factor 1/40).
    assert!(
        (k.fx - 517.3 / 40.0).abs() < 1e-9 && (k.cx - ((318.6 + 0.5) / 40.0 - 0.5)).abs() < 1e-9
    );
    let f = src.read(1).unwrap();
    assert_eq!(*f.depth.unwrap().get(3, 3), 2.0, "depth factor 5000");
    let m = src.meta(1).unwrap();
    assert!((m.world_from_cam.translation.x - 1.1).abs() < 1e-12);
    assert!((m.world_from_cam.rotation_angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    assert_eq!(m.timestamp_ns, 1_305_031_102_100_000_000);
}

#[test]
fn tum_without_a_named_camera_asks_for_intrinsics() {
    let tmp = tempdir();
    let dir = tmp.path().join("my_sequence");
    write_tum(&dir);
    let err = dataset::open(&dir, OpenOptions::default())
        .err()
        .expect("must fail");
    assert!(matches!(err, DatasetError::NeedIntrinsics { .. }));
    assert!(err.to_string().contains("--intrinsics"), "{err}");
    let src = dataset::open(
        &dir,
        OpenOptions {
            intrinsics: Some([20.0, 20.0, 8.0, 6.0]),
            ..OpenOptions::default()
        },
    )
    .unwrap();
    assert_eq!(src.intrinsics().fx, 20.0);
}

#[test]
fn scannet_resizes_colour_to_depth_and_skips_infinite_poses() {
    let tmp = tempdir();
    let dir = tmp.path();
    for sub in ["color", "depth", "pose", "intrinsic"] {
        fs::create_dir_all(dir.join(sub)).unwrap();
    }
    for i in 0..3 {
        rgb(32, 24, i as u8)
            .save(dir.join(format!("color/{i}.jpg")))
            .unwrap();
        write_depth(&dir.join(format!("depth/{i}.png")), 16, 12, |_, _| 1234);
        let pose = if i == 1 {
            "-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n"
                .to_string()
        } else {
            pose_line(i as f64, 0.0, 0.0)
        };
        fs::write(dir.join(format!("pose/{i}.txt")), pose).unwrap();
    }
    fs::write(
        dir.join("intrinsic/intrinsic_color.txt"),
        "40 0 15.5 0\n0 40 11.5 0\n0 0 1 0\n0 0 0 1\n",
    )
    .unwrap();
    let src = open(dir);
    assert_eq!(src.layout(), Layout::Scannet);
    assert_eq!(src.len(), 2);
    assert_eq!(src.skipped().len(), 1);
    assert!(src.skipped()[0].what.contains("pose/1.txt"));
    let k = src.intrinsics();
    assert_eq!(
        (k.width, k.height, k.fx, k.cx, k.cy),
        (16, 12, 20.0, 7.5, 5.5)
    );
    let f = src.read(1).unwrap();
    assert_eq!(f.id, 2);
    assert_eq!(f.rgb.dimensions(), (16, 12));
    assert_eq!(*f.depth.unwrap().get(0, 0), 1.234);
}

#[test]
fn detection_and_forced_format() {
    let tmp = tempdir();
    write_dvmvs(tmp.path());
    assert_eq!(Layout::detect(tmp.path()).unwrap(), Layout::Dvmvs);
    let empty = tempdir();
    assert!(matches!(
        Layout::detect(empty.path()),
        Err(DatasetError::UnknownLayout { .. })
    ));
    let forced = dataset::open(
        tmp.path(),
        OpenOptions {
            layout: Some(Layout::Tum),
            ..OpenOptions::default()
        },
    );
    let err = forced.err().expect("not a TUM folder");
    assert!(err.to_string().contains("rgb.txt"), "{err}");
    assert_eq!("7scenes".parse::<Layout>().unwrap(), Layout::SevenScenes);
    assert!("nope".parse::<Layout>().is_err());
}

#[test]
fn intrinsics_override_applies_to_every_layout() {
    let tmp = tempdir();
    write_dvmvs(tmp.path());
    let src = dataset::open(
        tmp.path(),
        OpenOptions {
            intrinsics: Some([9.0, 9.5, 3.5, 2.5]),
            ..OpenOptions::default()
        },
    )
    .unwrap();
    let k = src.intrinsics();
    assert_eq!((k.fx, k.fy, k.cx, k.cy, k.width), (9.0, 9.5, 3.5, 2.5, 8));
}

#[test]
fn an_eight_bit_depth_png_is_a_clear_pixel_format_error() {
    let tmp = tempdir();
    write_dvmvs(tmp.path());
    image::GrayImage::new(8, 6)
        .save(tmp.path().join("depth/00003.png"))
        .unwrap();
    let err = open(tmp.path()).read(0).unwrap_err();
    assert!(
        matches!(err, DatasetError::PixelFormat { what: "depth", .. }),
        "{err}"
    );
    assert!(
        err.to_string().contains("depth/00003.png") && err.to_string().contains("16-bit"),
        "{err}"
    );
}
