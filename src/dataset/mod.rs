//! Readers for every on-disk layout, behind one [`FrameSource`] trait, plus the project's own
//! recording layout (reader and writer).
//!
//! Readers index a sequence when opened (file lists, poses, timestamps: small text) and decode images
//! only when a frame is asked for, so opening a long sequence is cheap and a corrupt image costs one
//! frame, not the sequence. Frames that cannot be indexed (a NaN pose, a pose line that is too short,
//! no pose within the association window) are left out and reported by [`FrameSource::skipped`];
//! frames whose files fail to decode return an error naming the file and the reader goes on.

mod dvmvs;
mod indexed;
mod io;
pub mod recording;
mod scannet;
mod seven_scenes;
mod summary;
mod tum;

use crate::frame::{FrameError, PosedFrame};
use crate::geometry::{Intrinsics, Pose};
use crate::raster::{DepthMap, Raster};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

pub use recording::{FrameGroundTruth, GtPlane, RecordingReader, RecordingWriter, WriterOptions};
pub use summary::Summary;

/// Errors of the dataset readers and writer. Every variant names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A text file has a malformed field.
    #[error("{}:{line}: field `{field}`: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when not line-based).
        line: usize,
        /// The field being read.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// An image does not decode.
    #[error("{}: cannot decode image: {source}", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's error.
        source: image::ImageError,
    },
    /// A depth, instance or semantic map has the wrong pixel format.
    #[error("{}: {what} must be a single-channel {expected} PNG, found {found}", path.display())]
    PixelFormat {
        /// The file.
        path: PathBuf,
        /// Which map ("depth", "instance map", "semantic map").
        what: &'static str,
        /// The format required ("16-bit", "8-bit").
        expected: &'static str,
        /// What was found.
        found: String,
    },
    /// An image does not have the expected size.
    #[error("{}: image is {}×{} but {}×{} was expected", path.display(), got.0, got.1, expected.0, expected.1)]
    ImageSize {
        /// The image file.
        path: PathBuf,
        /// Expected (width, height).
        expected: (u32, u32),
        /// Found (width, height).
        got: (u32, u32),
    },
    /// A file the layout needs is missing.
    #[error("{}: missing {what}", path.display())]
    Missing {
        /// Where it was looked for.
        path: PathBuf,
        /// What it is.
        what: String,
    },
    /// The frame read is inconsistent.
    #[error("{}: frame {frame_id}: {source}", path.display())]
    Frame {
        /// The frame's colour file.
        path: PathBuf,
        /// Frame id.
        frame_id: u64,
        /// What is wrong.
        source: FrameError,
    },
    /// No known layout was recognised.
    #[error(
        "{}: no known layout (looked for a planemvs manifest.json, DeepVideoMVS K.txt+poses.txt+images/, TUM rgb.txt+groundtruth.txt, ScanNet color/+pose/+intrinsic/, 7-Scenes frame-*.pose.txt)",
        path.display()
    )]
    UnknownLayout {
        /// The directory.
        path: PathBuf,
    },
    /// The layout has no intrinsics that can be inferred.
    #[error("{}: {message}", path.display())]
    NeedIntrinsics {
        /// The directory.
        path: PathBuf,
        /// What to do.
        message: String,
    },
    /// The sequence has no usable frame.
    #[error("{}: no usable frame ({skipped} skipped)", path.display())]
    Empty {
        /// The directory.
        path: PathBuf,
        /// Frames skipped while indexing.
        skipped: usize,
    },
    /// JSON that does not parse.
    #[error("{}: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// A frame index past the end.
    #[error("frame index {index} out of range (sequence has {len} frames)")]
    OutOfRange {
        /// The index asked for.
        index: usize,
        /// Number of frames.
        len: usize,
    },
}

/// The on-disk layouts planemvs reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// The project's own recording layout (`manifest.json`).
    Recording,
    /// Microsoft 7-Scenes sequence folder.
    SevenScenes,
    /// TUM RGB-D sequence folder.
    Tum,
    /// ScanNet `.sens` export (SensReader layout).
    Scannet,
    /// DeepVideoMVS / HoloLens sample layout.
    Dvmvs,
    /// Generated in-process by `planemvs::synth` (never detected from a directory).
    Synthetic,
}

impl Layout {
    /// Every layout, in detection order.
    pub const ALL: [Layout; 5] = [
        Layout::Recording,
        Layout::Dvmvs,
        Layout::Tum,
        Layout::Scannet,
        Layout::SevenScenes,
    ];

    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Layout::Recording => "recording",
            Layout::SevenScenes => "7scenes",
            Layout::Tum => "tum",
            Layout::Scannet => "scannet",
            Layout::Dvmvs => "dvmvs",
            Layout::Synthetic => "synthetic",
        }
    }

    /// Whether `dir` looks like this layout.
    fn matches(self, dir: &Path) -> bool {
        match self {
            Layout::Recording => dir.join(recording::MANIFEST).is_file(),
            Layout::Dvmvs => {
                dir.join("K.txt").is_file()
                    && dir.join("poses.txt").is_file()
                    && dir.join("images").is_dir()
            }
            Layout::Tum => dir.join("rgb.txt").is_file() && dir.join("groundtruth.txt").is_file(),
            Layout::Scannet => {
                dir.join("color").is_dir()
                    && dir.join("pose").is_dir()
                    && dir.join("intrinsic").is_dir()
            }
            Layout::SevenScenes => io::list_dir(dir)
                .map(|files| files.iter().any(|f| seven_scenes::is_pose_file(f)))
                .unwrap_or(false),
            Layout::Synthetic => false,
        }
    }

    /// Detects the layout of a directory.
    pub fn detect(dir: &Path) -> Result<Layout, DatasetError> {
        Layout::ALL
            .into_iter()
            .find(|l| l.matches(dir))
            .ok_or_else(|| DatasetError::UnknownLayout {
                path: dir.to_path_buf(),
            })
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Layout {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "recording" | "planemvs" => Ok(Layout::Recording),
            "7scenes" | "7-scenes" | "seven-scenes" => Ok(Layout::SevenScenes),
            "tum" | "tum-rgbd" => Ok(Layout::Tum),
            "scannet" => Ok(Layout::Scannet),
            "dvmvs" | "hololens" | "deepvideomvs" => Ok(Layout::Dvmvs),
            other => Err(format!(
                "unknown format `{other}` (expected recording, 7scenes, tum, scannet or dvmvs)"
            )),
        }
    }
}

/// Cheap per-frame facts known without decoding any image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMeta {
    /// Frame id.
    pub id: u64,
    /// Capture time, nanoseconds.
    pub timestamp_ns: i64,
    /// Camera pose, camera-to-world.
    pub world_from_cam: Pose,
    /// Whether the frame has a depth file.
    pub has_depth: bool,
}

/// A frame left out while indexing, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct SkippedFrame {
    /// The file or line that was skipped (e.g. `pose/12.txt`, `poses.txt:7`).
    pub what: String,
    /// Why.
    pub reason: String,
}

/// A posed frame sequence that decodes frames on demand.
pub trait FrameSource: Send + Sync {
    /// Which layout this is.
    fn layout(&self) -> Layout;
    /// Number of usable frames.
    fn len(&self) -> usize;
    /// True when there is no usable frame.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Intrinsics of the frames (all frames of a sequence share one camera).
    fn intrinsics(&self) -> Intrinsics;
    /// Id, timestamp and pose of frame `index`, without decoding.
    fn meta(&self, index: usize) -> Result<FrameMeta, DatasetError>;
    /// Decodes frame `index`.
    fn read(&self, index: usize) -> Result<PosedFrame, DatasetError>;
    /// Decodes only the depth of frame `index` (`None` when the frame has none).
    fn read_depth(&self, index: usize) -> Result<Option<DepthMap>, DatasetError>;
    /// Plane ground truth of frame `index`, where the layout has it (synthetic recordings).
    fn ground_truth(&self, _index: usize) -> Result<Option<FrameGroundTruth>, DatasetError> {
        Ok(None)
    }
    /// The world planes of the scene, where the layout has them.
    fn world_planes(&self) -> Option<&[GtPlane]> {
        None
    }
    /// Frames left out while indexing.
    fn skipped(&self) -> &[SkippedFrame];
    /// Where the sequence lives.
    fn root(&self) -> &Path;
}

/// Options for [`open`].
#[derive(Debug, Clone, Copy, Default)]
pub struct OpenOptions {
    /// Force a layout instead of detecting it.
    pub layout: Option<Layout>,
    /// Replace the layout's intrinsics by `[fx, fy, cx, cy]` (pixels, for the colour size).
    pub intrinsics: Option<[f64; 4]>,
}

/// Opens a sequence directory, detecting its layout unless one is forced.
pub fn open(dir: &Path, options: OpenOptions) -> Result<Box<dyn FrameSource>, DatasetError> {
    if !dir.is_dir() {
        return Err(DatasetError::Missing {
            path: dir.to_path_buf(),
            what: "sequence directory".into(),
        });
    }
    let layout = match options.layout {
        Some(l) => l,
        None => Layout::detect(dir)?,
    };
    let source: Box<dyn FrameSource> = match layout {
        Layout::Recording => Box::new(RecordingReader::open(dir, options.intrinsics)?),
        Layout::SevenScenes => Box::new(seven_scenes::open(dir, options.intrinsics)?),
        Layout::Tum => Box::new(tum::open(dir, options.intrinsics)?),
        Layout::Scannet => Box::new(scannet::open(dir, options.intrinsics)?),
        Layout::Dvmvs => Box::new(dvmvs::open(dir, options.intrinsics)?),
        Layout::Synthetic => {
            return Err(DatasetError::UnknownLayout {
                path: dir.to_path_buf(),
            });
        }
    };
    if source.is_empty() {
        return Err(DatasetError::Empty {
            path: dir.to_path_buf(),
            skipped: source.skipped().len(),
        });
    }
    Ok(source)
}

/// Replaces fx, fy, cx, cy of `k` by an override, keeping its size.
fn apply_override(
    k: Intrinsics,
    over: Option<[f64; 4]>,
    path: &Path,
) -> Result<Intrinsics, DatasetError> {
    let Some([fx, fy, cx, cy]) = over else {
        return Ok(k);
    };
    Intrinsics::new(fx, fy, cx, cy, k.width, k.height).map_err(|e| DatasetError::Parse {
        path: path.to_path_buf(),
        line: 0,
        field: "--intrinsics".into(),
        message: e.to_string(),
    })
}

/// Assembles and validates a frame, wrapping a validation error with the frame's file.
fn assemble(
    path: &Path,
    meta: &FrameMeta,
    rgb: image::RgbImage,
    depth: Option<Raster<f32>>,
    intrinsics: Intrinsics,
) -> Result<PosedFrame, DatasetError> {
    PosedFrame::new(
        meta.id,
        meta.timestamp_ns,
        rgb,
        depth,
        intrinsics,
        meta.world_from_cam,
    )
    .map_err(|source| DatasetError::Frame {
        path: path.to_path_buf(),
        frame_id: meta.id,
        source,
    })
}

/// Nominal frame period used for layouts without timestamps (30 Hz), nanoseconds.
pub const NOMINAL_FRAME_PERIOD_NS: i64 = 33_333_333;

pub(crate) fn check_index(index: usize, len: usize) -> Result<(), DatasetError> {
    if index >= len {
        return Err(DatasetError::OutOfRange { index, len });
    }
    Ok(())
}
