use crate::util::{repo, shared_data};
use std::process::Command;

fn planemvs(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_planemvs"))
        .args(args)
        .output()
        .expect("run planemvs")
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn info_json_on_the_bundled_recording() {
    let dir = repo().join("recordings/hololens_000");
    let v = json(&planemvs(&["info", dir.to_str().unwrap(), "--json"]));
    assert_eq!(v["layout"], "recording");
    assert_eq!(v["frames"], 40);
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(540), Some(360))
    );
    for key in [
        "fx",
        "fy",
        "cx",
        "cy",
        "trajectory_m",
        "mean_baseline_m",
        "depth_coverage",
    ] {
        assert!(v[key].is_number(), "{key} missing");
    }
    assert!((v["fx"].as_f64().unwrap() - 495.5678).abs() < 1e-3);
    let cov = v["depth_coverage"].as_f64().unwrap();
    assert!((0.35..=0.78).contains(&cov), "{cov}");
}

#[test]
fn info_on_the_shared_hololens_sequence() {
    let Some(dir) = shared_data("hololens_dvmvs/000") else {
        eprintln!("shared data not present; skipped");
        return;
    };
    let v = json(&planemvs(&["info", dir.to_str().unwrap(), "--json"]));
    assert_eq!(v["layout"], "dvmvs");
    assert_eq!(v["frames"], 100);
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(540), Some(360))
    );
    assert!((v["fx"].as_f64().unwrap() - 495.57).abs() < 0.01);
    // SOURCE.md: 8.3 m path, 8.4 cm per frame, 65 % valid depth.
    assert!((v["trajectory_m"].as_f64().unwrap() - 8.3).abs() < 0.05);
    assert!((v["mean_baseline_m"].as_f64().unwrap() - 0.084).abs() < 0.001);
    assert!((v["depth_coverage"].as_f64().unwrap() - 0.65).abs() < 0.01);
}

#[test]
fn convert_then_info_round_trips_and_bad_paths_fail_cleanly() {
    let tmp = crate::util::tempdir();
    let out = tmp.path().join("conv");
    let src = repo().join("recordings/hololens_000");
    let o = planemvs(&[
        "convert",
        src.to_str().unwrap(),
        out.to_str().unwrap(),
        "--frames",
        "3",
        "--png",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = json(&planemvs(&["info", out.to_str().unwrap(), "--json"]));
    assert_eq!(v["frames"], 3);
    let o = planemvs(&["info", tmp.path().join("nowhere").to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nowhere"));
    let o = planemvs(&["info", src.to_str().unwrap(), "--intrinsics", "1,2,3"]);
    assert!(!o.status.success());
}

#[test]
fn a_misspelt_setting_in_a_config_file_is_an_error_naming_it() {
    let tmp = crate::util::tempdir();
    let rec = repo().join("recordings/hololens_000");
    for (flag, key) in [
        ("--mvs-config", "aggregation_iteration"),
        ("--reconstruct-config", "planarity_gates"),
        ("--fusion-config", "cell_size_m"),
        ("--select-config", "max_baseline"),
    ] {
        let cfg = tmp.path().join(format!("{key}.json"));
        std::fs::write(&cfg, format!(r#"{{"{key}": 3}}"#)).unwrap();
        let o = planemvs(&[
            "eval",
            rec.to_str().unwrap(),
            "--frames",
            "1",
            flag,
            cfg.to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{flag}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(&format!("{key}.json")) && err.contains(key),
            "{flag}: {err}"
        );
    }
}

#[test]
fn run_takes_mvs_settings_and_names_a_bad_one() {
    let tmp = crate::util::tempdir();
    let rec = repo().join("recordings/hololens_000");
    // 12 frames: with 3, none has a source and MVS would not run.
    let run = |cfg: &std::path::Path| {
        planemvs(&[
            "run",
            rec.to_str().unwrap(),
            "--frames",
            "12",
            "--rate",
            "max",
            "--lossless",
            "--json",
            "--mvs-config",
            cfg.to_str().unwrap(),
        ])
    };
    let bad = tmp.path().join("bad.json");
    std::fs::write(&bad, r#"{"fine_aggregation_weight": 2}"#).unwrap();
    let o = run(&bad);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("fine_aggregation_weight"), "{err}");
    let misspelt = tmp.path().join("misspelt.json");
    std::fs::write(&misspelt, r#"{"fine_aggregation": 4}"#).unwrap();
    let o = run(&misspelt);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("misspelt.json"));
    let fine = tmp.path().join("fine.json");
    std::fs::write(&fine, r#"{"fine_aggregation_sigma_s": 4}"#).unwrap();
    let o = run(&fine);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stats = json(&o);
    assert_eq!(stats["frames_in"], 12);
    assert_eq!(stats["frames_failed"], 0);
    assert!(
        stats["frames_processed"].as_u64().is_some_and(|n| n > 0),
        "{stats}"
    );
}

#[test]
fn eval_stage_map_reports_the_map_object_on_the_bundled_synthetic_room() {
    let rec = repo().join("recordings/synth_room1");
    let v = json(&planemvs(&[
        "eval",
        rec.to_str().unwrap(),
        "--stage",
        "map",
        "--json",
    ]));
    assert!(v["frames"].as_u64().unwrap() >= 50, "{v}");
    let m = &v["map"];
    for key in [
        "precision",
        "recall",
        "normal_err_deg",
        "offset_err_m",
        "polygon_iou",
        "chamfer_m",
        "fscore",
    ] {
        let x = m[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} missing: {m}"));
        assert!(x.is_finite() && x >= 0.0, "{key} = {x}");
    }
    for key in ["precision", "recall", "polygon_iou", "fscore"] {
        assert!(m[key].as_f64().unwrap() <= 1.0, "{key}: {m}");
    }
    // The 60-frame sample moves the camera 0.62 m: too short for most planes to be confirmed (the
    // accuracy of a long run is tested in `map.rs`); the GT side is always there (9 planes large
    // and seen often enough).
    assert!(m["gt_planes"].as_u64().unwrap() >= 5, "{m}");
    let planes = m["planes"].as_array().expect("per-GT-plane outcomes");
    let in_recall = planes.iter().filter(|g| g["in_recall"] == true).count() as u64;
    assert_eq!(in_recall, m["gt_planes"].as_u64().unwrap(), "{m}");
    assert!(
        planes
            .iter()
            .all(|g| g["class"].is_string() && g["id"].is_u64()),
        "{m}"
    );
    assert!(v["plane_ap"].is_object() && v["depth_final"].is_object());
    // The map against GT depth alone covers the same confirmed planes; a plane that matches a GT
    // plane (here the floor, 1.4 mm off) lies on the GT surface, the false one (a 0.5 m² wall
    // 1.7 m before a wall) mostly does not.
    let md = &v["map_depth"];
    assert_eq!(md["planes"], m["fused_planes"], "{md}");
    let support: Vec<(u64, f64)> = md["per_plane"]
        .as_array()
        .expect("per-plane support")
        .iter()
        .map(|p| {
            (
                p["map_id"].as_u64().unwrap(),
                p["supported_share"].as_f64().unwrap(),
            )
        })
        .collect();
    assert!(support.iter().all(|(_, s)| (0.0..=1.0).contains(s)), "{md}");
    let share_of = |id: &serde_json::Value| {
        support
            .iter()
            .find(|(i, _)| Some(*i) == id.as_u64())
            .map(|(_, s)| *s)
    };
    let matched: Vec<f64> = planes
        .iter()
        .filter_map(|g| share_of(&g["matched"]["map_id"]))
        .collect();
    assert!(
        !matched.is_empty() && matched.iter().all(|s| *s > 0.8),
        "{md}"
    );
    let false_planes: Vec<f64> = m["unmatched"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|u| share_of(&u["map_id"]))
        .collect();
    assert!(false_planes.iter().all(|s| *s < 0.5), "{md}");
    // AbsRel's shares per GT depth band and per GT class add up to the image-averaged AbsRel.
    let breakdown = &v["abs_rel_breakdown"];
    for list in ["by_depth", "by_class"] {
        let shares = breakdown[list].as_array().expect("a list of shares");
        assert!(shares.len() >= 2, "{list}: {breakdown}");
        let sum = |key: &str| -> f64 { shares.iter().map(|s| s[key].as_f64().unwrap()).sum() };
        assert!((sum("pixels") - 1.0).abs() < 1e-6, "{list}: {breakdown}");
        for (key, depth) in [("pixel", "depth_pixel"), ("stitched", "depth_final")] {
            let abs_rel = v[depth]["abs_rel"].as_f64().unwrap();
            assert!(
                (sum(key) - abs_rel).abs() < 1e-4 * abs_rel.max(1.0),
                "{list} {key}: {v}"
            );
        }
    }
    // Per GT plane: how often it was found, as shares of the images it appears in.
    let per_gt = v["plane_gt"].as_array().expect("per-GT-plane detections");
    assert!(!per_gt.is_empty(), "{v}");
    for g in per_gt {
        let (found, within) = (
            g["found"].as_f64().unwrap(),
            g["found_0_2"].as_f64().unwrap(),
        );
        assert!((0.0..=1.0).contains(&found) && within <= found, "{g}");
        assert!(g["images"].as_u64().unwrap() >= 1, "{g}");
    }
}

#[test]
fn eval_dump_writes_the_pixel_stitched_and_instance_panels_per_frame() {
    let rec = repo().join("recordings/synth_room1");
    let dir = crate::util::tempdir();
    let out = planemvs(&[
        "eval",
        rec.to_str().unwrap(),
        "--frames",
        "2",
        "--json",
        "--dump",
        dir.path().to_str().unwrap(),
    ]);
    let v = json(&out);
    assert_eq!(v["frames"], 2, "{v}");
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    for prefix in ["frame_", "instances_", "stitched_"] {
        let of_kind: Vec<&String> = names.iter().filter(|n| n.starts_with(prefix)).collect();
        assert_eq!(of_kind.len(), 2, "{prefix}: {names:?}");
        for name in of_kind {
            let panel = image::open(dir.path().join(name)).unwrap();
            // Four 640 × 480 panels side by side.
            assert_eq!((panel.width(), panel.height()), (2560, 480), "{name}");
        }
    }
}
