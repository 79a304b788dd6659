//! The project's own recording layout: one directory with a JSON manifest and one file per image.
//!
//! ```text
//! <dir>/manifest.json          format, version, intrinsics, depth encoding, frame rows
//! <dir>/rgb/<id>.jpg|png       colour, 8-bit RGB
//! <dir>/depth/<id>.png         optional depth, uint16, value / depth_units_per_metre = metres, 0 invalid
//! <dir>/gt/planes.json         optional world planes {id, class, normal, offset, polygon}
//! <dir>/gt/instances/<id>.png  optional plane-instance map, uint16, plane id (0 = no plane)
//! <dir>/gt/semantics/<id>.png  optional semantic map, uint8, class id 1..=11 (0 = none)
//! ```
//! Each frame row is `{id, timestamp_ns, rgb, depth?, instances?, semantics?, world_from_cam}`, with
//! `world_from_cam` a row-major 4×4 camera-to-world matrix and paths relative to the directory.

use super::io::{self, DepthEncoding};
use super::{
    DatasetError, FrameMeta, FrameSource, Layout, SkippedFrame, apply_override, assemble,
    check_index,
};
use crate::classes::PlaneClass;
use crate::frame::PosedFrame;
use crate::geometry::{CamPlane, Intrinsics, Pose, WorldPlane};
use crate::raster::{DepthMap, Raster};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File name of the manifest.
pub const MANIFEST: &str = "manifest.json";
/// Value of the manifest's `format` field.
pub const FORMAT: &str = "planemvs-recording";
/// Current manifest version.
pub const VERSION: u32 = 1;

/// One frame row of the manifest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FrameRow {
    /// Frame id.
    pub id: u64,
    /// Capture time, nanoseconds.
    pub timestamp_ns: i64,
    /// Colour file, relative to the recording.
    pub rgb: String,
    /// Depth file, relative.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<String>,
    /// Ground-truth plane-instance map, relative.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instances: Option<String>,
    /// Ground-truth semantic map, relative.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub semantics: Option<String>,
    /// Row-major 4×4 camera-to-world pose.
    pub world_from_cam: [f64; 16],
}

/// The manifest file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// Manifest version ([`VERSION`]).
    pub version: u32,
    /// Free-form name / provenance line.
    #[serde(default)]
    pub name: String,
    /// Intrinsics of the colour images.
    pub intrinsics: Intrinsics,
    /// Depth PNG units per metre (1000 = millimetres).
    pub depth_units_per_metre: f64,
    /// World planes file, relative (when the recording has plane ground truth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planes: Option<String>,
    /// Frames in playback order.
    pub frames: Vec<FrameRow>,
}

/// A ground-truth world plane with its polygon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtPlane {
    /// Plane id as it appears in the instance maps (≥ 1).
    pub id: u16,
    /// Semantic class.
    pub class: PlaneClass,
    /// Unit normal, world frame.
    pub normal: [f64; 3],
    /// Offset d of `n·X + d = 0`, metres.
    pub offset: f64,
    /// Polygon vertices on the plane, world frame, metres (counter-clockwise seen along −normal).
    pub polygon: Vec<[f64; 3]>,
}

impl GtPlane {
    /// The plane as a [`WorldPlane`].
    pub fn world_plane(&self) -> Option<WorldPlane> {
        WorldPlane::new(DVec3::from_array(self.normal), self.offset)
    }

    /// The plane in a camera's frame.
    pub fn in_camera(&self, world_from_cam: &Pose) -> Option<CamPlane> {
        self.world_plane()?.to_cam(world_from_cam)
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct PlanesFile {
    planes: Vec<GtPlane>,
}

/// Per-frame plane ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameGroundTruth {
    /// Plane id per pixel (0 = no plane).
    pub instances: Raster<u16>,
    /// Semantic class id per pixel (0 = none / non-planar).
    pub semantics: Raster<u8>,
}

/// Reader of the project's recording layout.
#[derive(Debug, Clone)]
pub struct RecordingReader {
    root: PathBuf,
    manifest: Manifest,
    metas: Vec<FrameMeta>,
    rows: Vec<FrameRow>,
    planes: Option<Vec<GtPlane>>,
    skipped: Vec<SkippedFrame>,
}

impl RecordingReader {
    /// Opens a recording directory.
    pub fn open(dir: &Path, intrinsics: Option<[f64; 4]>) -> Result<Self, DatasetError> {
        let path = dir.join(MANIFEST);
        let text = io::read_text(&path)?;
        let mut manifest: Manifest =
            serde_json::from_str(&text).map_err(|source| DatasetError::Json {
                path: path.clone(),
                source,
            })?;
        if manifest.format != FORMAT {
            return Err(DatasetError::Parse {
                path,
                line: 0,
                field: "format".into(),
                message: format!("expected `{FORMAT}`, found `{}`", manifest.format),
            });
        }
        if manifest.version > VERSION {
            return Err(DatasetError::Parse {
                path,
                line: 0,
                field: "version".into(),
                message: format!(
                    "version {} is newer than this reader ({VERSION})",
                    manifest.version
                ),
            });
        }
        if !(manifest.depth_units_per_metre.is_finite() && manifest.depth_units_per_metre > 0.0) {
            return Err(DatasetError::Parse {
                path,
                line: 0,
                field: "depth_units_per_metre".into(),
                message: format!("must be positive, found {}", manifest.depth_units_per_metre),
            });
        }
        manifest
            .intrinsics
            .validate()
            .map_err(|e| DatasetError::Parse {
                path: path.clone(),
                line: 0,
                field: "intrinsics".into(),
                message: e.to_string(),
            })?;
        manifest.intrinsics = apply_override(manifest.intrinsics, intrinsics, &path)?;
        let mut metas = Vec::new();
        let mut rows = Vec::new();
        let mut skipped = Vec::new();
        for row in &manifest.frames {
            match Pose::from_row_major_4x4(&row.world_from_cam) {
                Ok(world_from_cam) => {
                    metas.push(FrameMeta {
                        id: row.id,
                        timestamp_ns: row.timestamp_ns,
                        world_from_cam,
                        has_depth: row.depth.is_some(),
                    });
                    rows.push(row.clone());
                }
                Err(e) => skipped.push(SkippedFrame {
                    what: format!("{}: frame {}", path.display(), row.id),
                    reason: e.to_string(),
                }),
            }
        }
        let planes = match &manifest.planes {
            Some(rel) => {
                let p = dir.join(rel);
                let text = io::read_text(&p)?;
                let file: PlanesFile = serde_json::from_str(&text)
                    .map_err(|source| DatasetError::Json { path: p, source })?;
                Some(file.planes)
            }
            None => None,
        };
        Ok(Self {
            root: dir.to_path_buf(),
            manifest,
            metas,
            rows,
            planes,
            skipped,
        })
    }

    /// The manifest as read.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    fn encoding(&self) -> DepthEncoding {
        DepthEncoding {
            units_per_metre: self.manifest.depth_units_per_metre,
            invalid: None,
        }
    }
}

impl FrameSource for RecordingReader {
    fn layout(&self) -> Layout {
        Layout::Recording
    }

    fn len(&self) -> usize {
        self.rows.len()
    }

    fn intrinsics(&self) -> Intrinsics {
        self.manifest.intrinsics
    }

    fn meta(&self, index: usize) -> Result<FrameMeta, DatasetError> {
        check_index(index, self.rows.len())?;
        Ok(self.metas[index])
    }

    fn read(&self, index: usize) -> Result<PosedFrame, DatasetError> {
        check_index(index, self.rows.len())?;
        let path = self.root.join(&self.rows[index].rgb);
        let rgb = io::read_rgb(&path)?;
        let depth = self.read_depth(index)?;
        assemble(
            &path,
            &self.metas[index],
            rgb,
            depth,
            self.manifest.intrinsics,
        )
    }

    fn read_depth(&self, index: usize) -> Result<Option<DepthMap>, DatasetError> {
        check_index(index, self.rows.len())?;
        let k = self.manifest.intrinsics;
        self.rows[index]
            .depth
            .as_ref()
            .map(|rel| {
                io::read_depth(
                    &self.root.join(rel),
                    self.encoding(),
                    Some((k.width, k.height)),
                )
            })
            .transpose()
    }

    fn ground_truth(&self, index: usize) -> Result<Option<FrameGroundTruth>, DatasetError> {
        check_index(index, self.rows.len())?;
        let row = &self.rows[index];
        let (Some(inst), Some(sem)) = (&row.instances, &row.semantics) else {
            return Ok(None);
        };
        let k = self.manifest.intrinsics;
        let size = (k.width, k.height);
        let instances = read_u16_map(&self.root.join(inst), size)?;
        let semantics = read_u8_map(&self.root.join(sem), size)?;
        Ok(Some(FrameGroundTruth {
            instances,
            semantics,
        }))
    }

    fn world_planes(&self) -> Option<&[GtPlane]> {
        self.planes.as_deref()
    }

    fn skipped(&self) -> &[SkippedFrame] {
        &self.skipped
    }

    fn root(&self) -> &Path {
        &self.root
    }
}

fn check_size(path: &Path, expected: (u32, u32), got: (u32, u32)) -> Result<(), DatasetError> {
    if expected != got {
        return Err(DatasetError::ImageSize {
            path: path.to_path_buf(),
            expected,
            got,
        });
    }
    Ok(())
}

fn read_u16_map(path: &Path, size: (u32, u32)) -> Result<Raster<u16>, DatasetError> {
    let img = image::open(path).map_err(|source| DatasetError::Image {
        path: path.to_path_buf(),
        source,
    })?;
    let image::DynamicImage::ImageLuma16(buf) = img else {
        return Err(DatasetError::PixelFormat {
            path: path.to_path_buf(),
            what: "instance map",
            expected: "16-bit",
            found: format!("{:?}", img.color()),
        });
    };
    check_size(path, size, buf.dimensions())?;
    raster_from(path, size, buf.into_raw())
}

fn read_u8_map(path: &Path, size: (u32, u32)) -> Result<Raster<u8>, DatasetError> {
    let img = image::open(path).map_err(|source| DatasetError::Image {
        path: path.to_path_buf(),
        source,
    })?;
    let image::DynamicImage::ImageLuma8(buf) = img else {
        return Err(DatasetError::PixelFormat {
            path: path.to_path_buf(),
            what: "semantic map",
            expected: "8-bit",
            found: format!("{:?}", img.color()),
        });
    };
    check_size(path, size, buf.dimensions())?;
    raster_from(path, size, buf.into_raw())
}

fn raster_from<T>(path: &Path, size: (u32, u32), data: Vec<T>) -> Result<Raster<T>, DatasetError> {
    Raster::from_vec(size.0, size.1, data).map_err(|e| DatasetError::Parse {
        path: path.to_path_buf(),
        line: 0,
        field: "pixels".into(),
        message: e.to_string(),
    })
}

/// How colour is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ColourFormat {
    /// Lossless PNG.
    Png,
    /// JPEG at the given quality (1–100).
    Jpeg(u8),
}

/// Options of [`RecordingWriter`].
#[derive(Debug, Clone, Copy)]
pub struct WriterOptions {
    /// Colour encoding. By default JPEG quality 92.
    pub colour: ColourFormat,
    /// Depth PNG units per metre. By default 1000 (millimetres; max 65.5 m). Synthetic recordings
    /// use 5000 (0.2 mm steps, max 13.1 m).
    pub depth_units_per_metre: f64,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            colour: ColourFormat::Jpeg(92),
            depth_units_per_metre: 1000.0,
        }
    }
}

/// Writer of the project's recording layout. Frames are written as they come; the manifest is
/// written by [`RecordingWriter::finish`] (atomically, through a temporary file).
#[derive(Debug)]
pub struct RecordingWriter {
    root: PathBuf,
    options: WriterOptions,
    manifest: Manifest,
    planes: Option<Vec<GtPlane>>,
    /// Depth values that did not fit the encoding and were stored as invalid.
    pub depth_overflows: u64,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn save_err(path: &Path) -> impl FnOnce(image::ImageError) -> DatasetError + '_ {
    move |source| DatasetError::Image {
        path: path.to_path_buf(),
        source,
    }
}

impl RecordingWriter {
    /// Creates the directory (and its sub-folders) for a new recording.
    pub fn create(
        dir: &Path,
        name: &str,
        intrinsics: Intrinsics,
        options: WriterOptions,
    ) -> Result<Self, DatasetError> {
        for sub in ["rgb", "depth"] {
            let p = dir.join(sub);
            std::fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        Ok(Self {
            root: dir.to_path_buf(),
            options,
            manifest: Manifest {
                format: FORMAT.into(),
                version: VERSION,
                name: name.into(),
                intrinsics,
                depth_units_per_metre: options.depth_units_per_metre,
                planes: None,
                frames: Vec::new(),
            },
            planes: None,
            depth_overflows: 0,
        })
    }

    /// Writes one frame (and its plane ground truth, if given).
    pub fn write(
        &mut self,
        frame: &PosedFrame,
        gt: Option<&FrameGroundTruth>,
    ) -> Result<(), DatasetError> {
        let stem = format!("{:06}", frame.id);
        let rgb_rel = match self.options.colour {
            ColourFormat::Png => format!("rgb/{stem}.png"),
            ColourFormat::Jpeg(_) => format!("rgb/{stem}.jpg"),
        };
        let rgb_path = self.root.join(&rgb_rel);
        match self.options.colour {
            ColourFormat::Png => frame.rgb.save(&rgb_path).map_err(save_err(&rgb_path))?,
            ColourFormat::Jpeg(q) => {
                let file = std::fs::File::create(&rgb_path).map_err(io_err(&rgb_path))?;
                let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(
                    std::io::BufWriter::new(file),
                    q,
                );
                enc.encode_image(&frame.rgb).map_err(save_err(&rgb_path))?;
            }
        }
        let depth_rel = match &frame.depth {
            Some(depth) => {
                let rel = format!("depth/{stem}.png");
                let path = self.root.join(&rel);
                let scale = self.options.depth_units_per_metre;
                let mut overflows = 0;
                let raw: Vec<u16> = depth
                    .as_slice()
                    .iter()
                    .map(|&d| {
                        let v = (f64::from(d) * scale).round();
                        if v.is_nan() || v < 1.0 {
                            0
                        } else if v > 65535.0 {
                            overflows += 1;
                            0
                        } else {
                            v as u16
                        }
                    })
                    .collect();
                self.depth_overflows += overflows;
                let buf = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(
                    depth.width(),
                    depth.height(),
                    raw,
                )
                .ok_or_else(|| DatasetError::ImageSize {
                    path: path.clone(),
                    expected: depth.size(),
                    got: depth.size(),
                })?;
                save_png(&path, &buf)?;
                Some(rel)
            }
            None => None,
        };
        let (instances, semantics) = match gt {
            Some(gt) => {
                let dir = self.root.join("gt");
                for sub in ["instances", "semantics"] {
                    let p = dir.join(sub);
                    std::fs::create_dir_all(&p).map_err(io_err(&p))?;
                }
                let inst_rel = format!("gt/instances/{stem}.png");
                let sem_rel = format!("gt/semantics/{stem}.png");
                let p = self.root.join(&inst_rel);
                let inst = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(
                    gt.instances.width(),
                    gt.instances.height(),
                    gt.instances.as_slice().to_vec(),
                )
                .ok_or_else(|| DatasetError::Missing {
                    path: p.clone(),
                    what: "instance map data".into(),
                })?;
                save_png(&p, &inst)?;
                let p = self.root.join(&sem_rel);
                let sem = image::GrayImage::from_raw(
                    gt.semantics.width(),
                    gt.semantics.height(),
                    gt.semantics.as_slice().to_vec(),
                )
                .ok_or_else(|| DatasetError::Missing {
                    path: p.clone(),
                    what: "semantic map data".into(),
                })?;
                save_png(&p, &sem)?;
                (Some(inst_rel), Some(sem_rel))
            }
            None => (None, None),
        };
        self.manifest.frames.push(FrameRow {
            id: frame.id,
            timestamp_ns: frame.timestamp_ns,
            rgb: rgb_rel,
            depth: depth_rel,
            instances,
            semantics,
            world_from_cam: frame.world_from_cam.to_row_major_4x4(),
        });
        Ok(())
    }

    /// Sets the world planes of the scene (written to `gt/planes.json` at finish).
    pub fn set_world_planes(&mut self, planes: Vec<GtPlane>) {
        self.planes = Some(planes);
    }

    /// Number of frames written so far.
    pub fn frames_written(&self) -> usize {
        self.manifest.frames.len()
    }

    /// Writes the planes file and the manifest; returns the manifest path.
    pub fn finish(mut self) -> Result<PathBuf, DatasetError> {
        if let Some(planes) = self.planes.take() {
            let dir = self.root.join("gt");
            std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
            let path = dir.join("planes.json");
            write_json_atomic(&path, &PlanesFile { planes })?;
            self.manifest.planes = Some("gt/planes.json".into());
        }
        let path = self.root.join(MANIFEST);
        write_json_atomic(&path, &self.manifest)?;
        Ok(path)
    }
}

/// Writes a PNG with the best compression (depth and label maps are written once, read often).
fn save_png<P>(
    path: &Path,
    img: &image::ImageBuffer<P, Vec<P::Subpixel>>,
) -> Result<(), DatasetError>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
{
    use image::ImageEncoder;
    let file = std::fs::File::create(path).map_err(io_err(path))?;
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        std::io::BufWriter::new(file),
        image::codecs::png::CompressionType::Best,
        image::codecs::png::FilterType::Adaptive,
    );
    enc.write_image(
        image::EncodableLayout::as_bytes(img.as_raw().as_slice()),
        img.width(),
        img.height(),
        P::COLOR_TYPE,
    )
    .map_err(save_err(path))
}

/// Writes pretty JSON through a temporary file and a rename, so readers never see half a file.
pub fn write_json_atomic<T: Serialize>(path: &Path, value: &T) -> Result<(), DatasetError> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(value).map_err(|source| DatasetError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    std::fs::write(&tmp, text).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}
