//! TUM RGB-D sequence folder: `rgb.txt` and `depth.txt` (`timestamp path` lines), `groundtruth.txt`
//! (`timestamp tx ty tz qx qy qz qw`, camera-to-world). Each colour frame takes the nearest depth and
//! the nearest pose within [`MAX_ASSOCIATION_S`]; depth PNGs store 5000 units per metre. Intrinsics
//! are the published ones of the Freiburg camera named in the sequence's path.

use super::indexed::{Entry, Indexed};
use super::io::{self, DepthEncoding};
use super::{DatasetError, FrameMeta, Layout, SkippedFrame, apply_override};
use crate::geometry::{Intrinsics, Pose};
use glam::DVec3;
use std::path::{Path, PathBuf};

/// Largest time difference for associating colour, depth and pose, seconds.
pub const MAX_ASSOCIATION_S: f64 = 0.020;

/// Published intrinsics (fx, fy, cx, cy) of the Freiburg 1, 2 and 3 cameras at 640×480.
pub const FREIBURG_INTRINSICS: [(&str, [f64; 4]); 3] = [
    ("freiburg1", [517.3, 516.5, 318.6, 255.3]),
    ("freiburg2", [520.9, 521.0, 325.1, 249.7]),
    ("freiburg3", [535.4, 539.2, 320.1, 247.6]),
];

/// The Freiburg camera named in a path (`rgbd_dataset_freiburg1_desk`, `fr2_xyz`, …).
fn camera_of(path: &Path) -> Option<[f64; 4]> {
    let text = path
        .canonicalize()
        .unwrap_or_else(|_| path.to_path_buf())
        .to_string_lossy()
        .to_ascii_lowercase();
    FREIBURG_INTRINSICS.iter().find_map(|(name, k)| {
        let short = format!("fr{}", &name[name.len() - 1..]);
        (text.contains(name)
            || text.contains(&format!("{short}_"))
            || text.contains(&format!("{short}/")))
        .then_some(*k)
    })
}

/// `(timestamp s, value)` lines of a TUM list file; comments (`#`) and blank lines skipped.
fn read_list(path: &Path) -> Result<Vec<(f64, String)>, DatasetError> {
    let text = io::read_text(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (ts, rest) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
        let ts: f64 = ts.parse().map_err(|_| DatasetError::Parse {
            path: path.to_path_buf(),
            line: i + 1,
            field: "timestamp".into(),
            message: format!("`{ts}` is not a number"),
        })?;
        out.push((ts, rest.trim().to_string()));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

/// Index of the entry nearest to `t` in a time-sorted list, if within the association window.
fn nearest<T>(list: &[(f64, T)], t: f64) -> Option<usize> {
    let i = list.partition_point(|(s, _)| *s < t);
    [i.checked_sub(1), (i < list.len()).then_some(i)]
        .into_iter()
        .flatten()
        .min_by(|&a, &b| (list[a].0 - t).abs().total_cmp(&(list[b].0 - t).abs()))
        .filter(|&j| (list[j].0 - t).abs() <= MAX_ASSOCIATION_S)
}

/// Opens a TUM RGB-D sequence.
pub fn open(dir: &Path, intrinsics: Option<[f64; 4]>) -> Result<Indexed, DatasetError> {
    let rgb = read_list(&dir.join("rgb.txt"))?;
    let depth_path = dir.join("depth.txt");
    let depth = if depth_path.is_file() {
        read_list(&depth_path)?
    } else {
        Vec::new()
    };
    let gt_path = dir.join("groundtruth.txt");
    let mut poses: Vec<(f64, Result<Pose, String>)> = Vec::new();
    for (line_no, (ts, rest)) in read_list(&gt_path)?.into_iter().enumerate() {
        let pose = io::parse_numbers(&gt_path, line_no + 1, "pose", &rest, 7)
            .map_err(|e| e.to_string())
            .and_then(|v| {
                Pose::from_translation_quaternion(
                    DVec3::new(v[0], v[1], v[2]),
                    [v[3], v[4], v[5], v[6]],
                )
                .map_err(|e| format!("{}: pose at t={ts}: {e}", gt_path.display()))
            });
        poses.push((ts, pose));
    }
    let Some((_, first)) = rgb.first() else {
        return Err(DatasetError::Missing {
            path: dir.join("rgb.txt"),
            what: "colour frames".into(),
        });
    };
    let (w, h) = io::image_size(&dir.join(first))?;
    let k = match (intrinsics, camera_of(dir)) {
        (Some(over), _) => over,
        (None, Some(k)) => k,
        (None, None) => {
            return Err(DatasetError::NeedIntrinsics {
                path: dir.to_path_buf(),
                message: "TUM intrinsics depend on the camera (freiburg1/2/3) and none is named in the path; pass --intrinsics fx,fy,cx,cy".into(),
            });
        }
    };
    let k = Intrinsics::new(k[0], k[1], k[2], k[3], 640, 480)
        .map_err(|e| DatasetError::Parse {
            path: dir.to_path_buf(),
            line: 0,
            field: "intrinsics".into(),
            message: e.to_string(),
        })?
        .scaled_to(w, h);
    let k = apply_override(k, intrinsics, dir)?;

    let mut entries = Vec::new();
    let mut skipped = Vec::new();
    for (i, (ts, file)) in rgb.iter().enumerate() {
        let world_from_cam = match nearest(&poses, *ts).map(|j| &poses[j].1) {
            Some(Ok(p)) => *p,
            Some(Err(e)) => {
                skipped.push(SkippedFrame {
                    what: file.clone(),
                    reason: e.clone(),
                });
                continue;
            }
            None => {
                skipped.push(SkippedFrame {
                    what: file.clone(),
                    reason: format!("no ground-truth pose within {} ms", MAX_ASSOCIATION_S * 1e3),
                });
                continue;
            }
        };
        let depth_file: Option<PathBuf> = nearest(&depth, *ts).map(|j| dir.join(&depth[j].1));
        entries.push(Entry {
            meta: FrameMeta {
                id: i as u64,
                timestamp_ns: (ts * 1e9).round() as i64,
                world_from_cam,
                has_depth: depth_file.is_some(),
            },
            rgb: dir.join(file),
            depth: depth_file,
        });
    }
    Ok(Indexed {
        layout: Layout::Tum,
        root: dir.to_path_buf(),
        intrinsics: k,
        depth_encoding: DepthEncoding {
            units_per_metre: 5000.0,
            invalid: None,
        },
        entries,
        skipped,
    })
}
