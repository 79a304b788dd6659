//! Export of the global plane map: `map.json` (equation, boundary polygons, class, counts and times
//! per plane) and `map.ply` (the triangulated planes with per-vertex class colour and plane id).
//! Only confirmed planes are exported. Files are written through a temporary file and a rename, so a
//! reader (or a second Ctrl-C) never sees half a file.

use crate::fusion::{PlaneMap, PlaneRecord, PlaneSnapshot};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Errors of an export.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The file name does not say which format.
    #[error("{path}: unknown export format (use a .json or .ply file name)")]
    UnknownFormat {
        /// The path.
        path: PathBuf,
    },
    /// Writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Format tag of `map.json`.
pub const MAP_FORMAT: &str = "planemvs-map";

/// The JSON document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapDocument {
    /// Always [`MAP_FORMAT`].
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// Frames integrated into the map.
    pub frames: u64,
    /// Confirmed planes, by id.
    pub planes: Vec<PlaneRecord>,
}

/// Snapshots of the confirmed planes, by id.
pub fn confirmed_snapshots(map: &PlaneMap) -> Vec<PlaneSnapshot> {
    map.confirmed().map(|p| map.snapshot(p)).collect()
}

/// The JSON document of a map.
pub fn map_document(map: &PlaneMap, planes: &[PlaneSnapshot]) -> MapDocument {
    MapDocument {
        format: MAP_FORMAT.into(),
        version: 1,
        frames: map.frames(),
        planes: planes.iter().map(|p| p.record.clone()).collect(),
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ExportError + '_ {
    move |source| ExportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` through `path.tmp` and a rename.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// The binary little-endian PLY of the planes: per vertex `x y z` (float), `red green blue` (class
/// colour) and `plane` (id); faces as vertex-index lists.
pub fn ply_bytes(planes: &[PlaneSnapshot]) -> Vec<u8> {
    let vertices: usize = planes.iter().map(|p| p.mesh.vertices.len()).sum();
    let faces: usize = planes.iter().map(|p| p.mesh.triangles.len()).sum();
    let mut out = Vec::with_capacity(64 + vertices * 19 + faces * 13);
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment planemvs plane map: {} planes\n\
         element vertex {vertices}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uint plane\n\
         element face {faces}\nproperty list uchar uint vertex_indices\nend_header\n",
        planes.len()
    );
    out.extend_from_slice(header.as_bytes());
    for p in planes {
        let colour = p.record.class.colour();
        let id = u32::try_from(p.record.id).unwrap_or(u32::MAX);
        for v in &p.mesh.vertices {
            for c in v {
                out.extend_from_slice(&c.to_le_bytes());
            }
            out.extend_from_slice(&colour);
            out.extend_from_slice(&id.to_le_bytes());
        }
    }
    let mut base = 0u32;
    for p in planes {
        for t in &p.mesh.triangles {
            out.push(3);
            for i in t {
                out.extend_from_slice(&(base + i).to_le_bytes());
            }
        }
        base += p.mesh.vertices.len() as u32;
    }
    out
}

/// Writes the confirmed planes of `map` to `path`, in the format its extension names.
pub fn write(path: &Path, map: &PlaneMap) -> Result<(), ExportError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let planes = confirmed_snapshots(map);
    match ext.as_deref() {
        Some("json") => {
            let mut text = Vec::new();
            serde_json::to_writer_pretty(&mut text, &map_document(map, &planes))
                .map_err(|e| io_err(path)(e.into()))?;
            text.write_all(b"\n").map_err(io_err(path))?;
            write_atomic(path, &text)
        }
        Some("ply") => write_atomic(path, &ply_bytes(&planes)),
        _ => Err(ExportError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classes::PlaneClass;
    use crate::fusion::{FusionConfig, PlaneObservation};
    use crate::geometry::WorldPlane;
    use glam::DVec3;

    fn floor_map() -> PlaneMap {
        let mut map = PlaneMap::new(FusionConfig::default());
        let points: Vec<DVec3> = (0..=40)
            .flat_map(|j| {
                (0..=60).map(move |i| DVec3::new(i as f64 * 0.025, j as f64 * 0.025, 0.0))
            })
            .collect();
        for f in 0..6 {
            map.integrate(&[PlaneObservation {
                frame_id: f,
                timestamp_ns: f as i64 * 1000,
                plane: WorldPlane::new(DVec3::Z, 0.0).unwrap(),
                class: PlaneClass::Floor,
                score: 0.8,
                colour: [10.0, 20.0, 30.0],
                weights: vec![1.0; points.len()],
                points: points.clone(),
                median_depth_m: 1.5,
                normal_sigma_rad: 0.0,
                camera: DVec3::new(f as f64 * 0.2, 0.0, 1.5),
                up: None,
                wall_axis: None,
            }]);
        }
        map
    }

    #[test]
    fn json_round_trips_with_equation_polygon_and_counts() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out/map.json");
        let map = floor_map();
        write(&path, &map).unwrap();
        let doc: MapDocument =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(doc.format, MAP_FORMAT);
        assert_eq!(doc.frames, 6);
        assert_eq!(doc.planes.len(), 1);
        let p = &doc.planes[0];
        assert_eq!(p.class, PlaneClass::Floor);
        assert_eq!(p.observations, 6);
        assert_eq!((p.first_seen.frame_id, p.last_seen.frame_id), (0, 5));
        assert!((p.normal[2].abs() - 1.0).abs() < 1e-9 && p.offset.abs() < 1e-9);
        // 1.5 m × 1 m of points on 5 cm cells: the cells cover 1.55 × 1.05 m at most.
        assert!((p.area_m2 - 1.5).abs() < 0.2, "{}", p.area_m2);
        assert_eq!(p.polygons.len(), 1);
        assert!(!dir.path().join("out/map.json.tmp").exists());
    }

    #[test]
    fn ply_header_counts_match_the_payload() {
        let map = floor_map();
        let planes = confirmed_snapshots(&map);
        let bytes = ply_bytes(&planes);
        let text_end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let header = std::str::from_utf8(&bytes[..text_end]).unwrap();
        let count = |name: &str| -> usize {
            header
                .lines()
                .find_map(|l| l.strip_prefix(&format!("element {name} ")))
                .unwrap()
                .parse()
                .unwrap()
        };
        let (v, f) = (count("vertex"), count("face"));
        assert!(v > 0 && f > 0);
        assert_eq!(bytes.len() - text_end, v * (12 + 3 + 4) + f * (1 + 12));
        // First vertex carries the floor's class colour and plane id 1.
        let first = &bytes[text_end..text_end + 19];
        assert_eq!(&first[12..15], &PlaneClass::Floor.colour());
        assert_eq!(u32::from_le_bytes(first[15..19].try_into().unwrap()), 1);
    }

    #[test]
    fn unknown_extension_is_an_error_naming_the_file() {
        let map = floor_map();
        let e = write(Path::new("/tmp/map.obj"), &map).unwrap_err();
        assert!(e.to_string().contains("map.obj"));
    }
}
