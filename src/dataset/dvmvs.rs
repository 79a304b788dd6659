//! DeepVideoMVS / HoloLens sample layout: `images/*.png`, `depth/*.png` (uint16 mm, same names),
//! `K.txt` (3×3), `poses.txt` (one row-major 4×4 camera-to-world per line, in sorted image order).

use super::indexed::{Entry, Indexed};
use super::io::{self, DepthEncoding};
use super::{
    DatasetError, FrameMeta, Layout, NOMINAL_FRAME_PERIOD_NS, SkippedFrame, apply_override,
};
use crate::geometry::{Intrinsics, Pose};
use std::path::Path;

/// Opens a DeepVideoMVS sequence.
pub fn open(dir: &Path, intrinsics: Option<[f64; 4]>) -> Result<Indexed, DatasetError> {
    let images_dir = dir.join("images");
    let depth_dir = dir.join("depth");
    let images: Vec<String> = io::list_dir(&images_dir)?
        .into_iter()
        .filter(|n| n.ends_with(".png") || n.ends_with(".jpg"))
        .collect();
    if images.is_empty() {
        return Err(DatasetError::Missing {
            path: images_dir,
            what: "colour images".into(),
        });
    }
    let k_path = dir.join("K.txt");
    let kv = io::parse_number_file(&k_path, "K", 9)?;
    let (w, h) = io::image_size(&images_dir.join(&images[0]))?;
    let k = Intrinsics::new(kv[0], kv[4], kv[2], kv[5], w, h).map_err(|e| DatasetError::Parse {
        path: k_path.clone(),
        line: 0,
        field: "K".into(),
        message: e.to_string(),
    })?;
    let k = apply_override(k, intrinsics, &k_path)?;

    let poses_path = dir.join("poses.txt");
    let poses_text = io::read_text(&poses_path)?;
    let pose_lines: Vec<&str> = poses_text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .collect();
    let mut entries = Vec::new();
    let mut skipped = Vec::new();
    if pose_lines.len() != images.len() {
        skipped.push(SkippedFrame {
            what: poses_path.display().to_string(),
            reason: format!(
                "{} pose lines for {} images; frames without a pose are skipped",
                pose_lines.len(),
                images.len()
            ),
        });
    }
    for (i, name) in images.iter().enumerate() {
        let Some(line) = pose_lines.get(i) else {
            skipped.push(SkippedFrame {
                what: format!("images/{name}"),
                reason: "no pose line".into(),
            });
            continue;
        };
        let pose = io::parse_numbers(&poses_path, i + 1, "pose", line, 16).and_then(|v| {
            let mut m = [0.0; 16];
            m.copy_from_slice(&v);
            Pose::from_row_major_4x4(&m).map_err(|e| DatasetError::Parse {
                path: poses_path.clone(),
                line: i + 1,
                field: "pose".into(),
                message: e.to_string(),
            })
        });
        let world_from_cam = match pose {
            Ok(p) => p,
            Err(e) => {
                skipped.push(SkippedFrame {
                    what: format!("images/{name}"),
                    reason: e.to_string(),
                });
                continue;
            }
        };
        let depth = depth_dir.join(name.replace(".jpg", ".png"));
        let id = io::numeric_stem(name, "").unwrap_or(i as u64);
        entries.push(Entry {
            meta: FrameMeta {
                id,
                timestamp_ns: i as i64 * NOMINAL_FRAME_PERIOD_NS,
                world_from_cam,
                has_depth: depth.is_file(),
            },
            rgb: images_dir.join(name),
            depth: depth.is_file().then_some(depth),
        });
    }
    Ok(Indexed {
        layout: Layout::Dvmvs,
        root: dir.to_path_buf(),
        intrinsics: k,
        depth_encoding: DepthEncoding {
            units_per_metre: 1000.0,
            invalid: None,
        },
        entries,
        skipped,
    })
}
