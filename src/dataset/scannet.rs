//! ScanNet `.sens` export (SensReader layout): `color/<n>.jpg`, `depth/<n>.png` (uint16 mm),
//! `pose/<n>.txt` (4×4 camera-to-world), `intrinsic/intrinsic_color.txt` (4×4).
//!
//! Colour (1296×968) is resized to the depth size (640×480) with the colour intrinsics scaled, as the
//! reference implementation does (`planemvs_reference.md` §1.2). ScanNet marks lost tracking with
//! `-inf` poses: those frames are skipped and counted.

use super::indexed::{Entry, Indexed};
use super::io::{self, DepthEncoding};
use super::{
    DatasetError, FrameMeta, Layout, NOMINAL_FRAME_PERIOD_NS, SkippedFrame, apply_override,
};
use crate::geometry::{Intrinsics, Pose};
use std::path::Path;

/// Opens a ScanNet export directory.
pub fn open(dir: &Path, intrinsics: Option<[f64; 4]>) -> Result<Indexed, DatasetError> {
    let color_dir = dir.join("color");
    let mut colour: Vec<(u64, String)> = io::list_dir(&color_dir)?
        .into_iter()
        .filter(|n| n.ends_with(".jpg") || n.ends_with(".png"))
        .filter_map(|n| io::numeric_stem(&n, "").map(|id| (id, n)))
        .collect();
    colour.sort();
    let Some((_, first)) = colour.first() else {
        return Err(DatasetError::Missing {
            path: color_dir,
            what: "colour images".into(),
        });
    };
    let colour_size = io::image_size(&color_dir.join(first))?;
    let first_depth = dir.join("depth").join(format!("{}.png", colour[0].0));
    let out_size = if first_depth.is_file() {
        io::image_size(&first_depth)?
    } else {
        colour_size
    };
    let k_path = dir.join("intrinsic").join("intrinsic_color.txt");
    let m = io::parse_matrix4_file(&k_path, "intrinsic_color")?;
    let k = Intrinsics::new(m[0], m[5], m[2], m[6], colour_size.0, colour_size.1)
        .map_err(|e| DatasetError::Parse {
            path: k_path.clone(),
            line: 0,
            field: "intrinsic_color".into(),
            message: e.to_string(),
        })?
        .scaled_to(out_size.0, out_size.1);
    let k = apply_override(k, intrinsics, &k_path)?;

    let mut entries = Vec::new();
    let mut skipped = Vec::new();
    for (id, name) in &colour {
        let pose_path = dir.join("pose").join(format!("{id}.txt"));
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
                    what: format!("pose/{id}.txt"),
                    reason: e.to_string(),
                });
                continue;
            }
        };
        let depth = dir.join("depth").join(format!("{id}.png"));
        entries.push(Entry {
            meta: FrameMeta {
                id: *id,
                timestamp_ns: *id as i64 * NOMINAL_FRAME_PERIOD_NS,
                world_from_cam,
                has_depth: depth.is_file(),
            },
            rgb: color_dir.join(name),
            depth: depth.is_file().then_some(depth),
        });
    }
    Ok(Indexed {
        layout: Layout::Scannet,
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
