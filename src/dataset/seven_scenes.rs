//! Microsoft 7-Scenes sequence folder: `frame-XXXXXX.color.{png,jpg}`, `frame-XXXXXX.depth.png`
//! (uint16 mm; 0 and 65535 invalid), `frame-XXXXXX.pose.txt` (4×4 camera-to-world). Intrinsics
//! from `camera-intrinsics.txt` (3×3 K, in the folder or its parent) if present, else the published
//! fx = fy = 585, cx = 320, cy = 240 for 640×480.

use super::indexed::{Entry, Indexed};
use super::io::{self, DepthEncoding};
use super::{
    DatasetError, FrameMeta, Layout, NOMINAL_FRAME_PERIOD_NS, SkippedFrame, apply_override,
};
use crate::geometry::{Intrinsics, Pose};
use std::path::Path;

/// The published 7-Scenes intrinsics for 640×480 (fx, fy, cx, cy).
pub const DEFAULT_INTRINSICS: [f64; 4] = [585.0, 585.0, 320.0, 240.0];

/// Whether a file name is a 7-Scenes pose file.
pub fn is_pose_file(name: &str) -> bool {
    name.starts_with("frame-") && name.ends_with(".pose.txt")
}

/// Opens a 7-Scenes sequence folder (e.g. `chess/seq-01`).
pub fn open(dir: &Path, intrinsics: Option<[f64; 4]>) -> Result<Indexed, DatasetError> {
    let names = io::list_dir(dir)?;
    let mut entries = Vec::new();
    let mut skipped = Vec::new();
    let mut size = None;
    for name in names.iter().filter(|n| is_pose_file(n)) {
        let stem = name.trim_end_matches(".pose.txt");
        let Some(id) = io::numeric_stem(stem, "frame-") else {
            continue;
        };
        let pose_path = dir.join(name);
        let rgb = ["png", "jpg"]
            .iter()
            .map(|ext| dir.join(format!("{stem}.color.{ext}")))
            .find(|p| p.is_file());
        let Some(rgb) = rgb else {
            skipped.push(SkippedFrame {
                what: format!("{stem}.color.png"),
                reason: "missing colour image".into(),
            });
            continue;
        };
        let pose = io::parse_matrix4_file(&pose_path, "pose").and_then(|m| {
            Pose::from_row_major_4x4(&m).map_err(|e| DatasetError::Parse {
                path: pose_path.clone(),
                line: 0,
                field: "pose".into(),
                message: e.to_string(),
            })
        });
        let world_from_cam = match pose {
            Ok(p) => p,
            Err(e) => {
                skipped.push(SkippedFrame {
                    what: name.clone(),
                    reason: e.to_string(),
                });
                continue;
            }
        };
        if size.is_none() {
            size = Some(io::image_size(&rgb)?);
        }
        let depth = dir.join(format!("{stem}.depth.png"));
        entries.push(Entry {
            meta: FrameMeta {
                id,
                timestamp_ns: id as i64 * NOMINAL_FRAME_PERIOD_NS,
                world_from_cam,
                has_depth: depth.is_file(),
            },
            rgb,
            depth: depth.is_file().then_some(depth),
        });
    }
    let (w, h) = size.unwrap_or((640, 480));
    let k_path = [
        dir.join("camera-intrinsics.txt"),
        dir.join("../camera-intrinsics.txt"),
    ]
    .into_iter()
    .find(|p| p.is_file());
    let k = match &k_path {
        Some(path) => {
            let v = io::parse_number_file(path, "K", 9)?;
            Intrinsics::new(v[0], v[4], v[2], v[5], w, h).map_err(|e| DatasetError::Parse {
                path: path.clone(),
                line: 0,
                field: "K".into(),
                message: e.to_string(),
            })?
        }
        None => {
            let [fx, fy, cx, cy] = DEFAULT_INTRINSICS;
            // The published values are for 640×480; scale if the images differ.
            Intrinsics::new(fx, fy, cx, cy, 640, 480)
                .map_err(|e| DatasetError::Parse {
                    path: dir.to_path_buf(),
                    line: 0,
                    field: "default intrinsics".into(),
                    message: e.to_string(),
                })?
                .scaled_to(w, h)
        }
    };
    let k = apply_override(k, intrinsics, dir)?;
    Ok(Indexed {
        layout: Layout::SevenScenes,
        root: dir.to_path_buf(),
        intrinsics: k,
        depth_encoding: DepthEncoding {
            units_per_metre: 1000.0,
            invalid: Some(65535),
        },
        entries,
        skipped,
    })
}
