//! Synthetic piecewise-planar indoor scenes with exact ground truth.
//!
//! A seed gives a furnished room ([`scene`]), a hand-held camera path through it ([`trajectory`])
//! and a CPU ray caster ([`render`]) that produces colour, depth, plane-instance and semantic maps.
//! [`SynthSequence`] serves the frames in-process as a [`FrameSource`] (for tests and benchmarks)
//! and [`write_recording`] stores them in the project's recording layout with the ground truth.
//! Everything is a pure function of the configuration: the same seed gives the same bytes.

pub mod render;
pub mod rng;
pub mod scene;
pub mod texture;
pub mod trajectory;

use crate::dataset::recording::ColourFormat;
use crate::dataset::{
    DatasetError, FrameGroundTruth, FrameMeta, FrameSource, GtPlane, Layout, RecordingWriter,
    SkippedFrame, WriterOptions,
};
use crate::frame::PosedFrame;
use crate::geometry::{CamPlane, Intrinsics, Pose};
use crate::raster::DepthMap;
use render::{RenderOptions, Rendered, Renderer};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Settings of a synthetic sequence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SynthConfig {
    /// Scene and trajectory seed.
    pub seed: u64,
    /// Number of frames.
    pub frames: usize,
    /// Image width, pixels. By default 640.
    pub width: u32,
    /// Image height, pixels. By default 480.
    pub height: u32,
    /// Focal length (fx = fy), pixels, for the given size. By default 577 (ScanNet-like at 640×480).
    pub focal: f64,
    /// Frame rate, Hz. By default 30.
    pub rate_hz: f64,
    /// Sensor noise standard deviation, 8-bit levels. By default 2.
    pub noise_sigma: f32,
    /// JPEG-compress colour in-process at this quality (None = no compression). By default None.
    pub jpeg_quality: Option<u8>,
}

impl SynthConfig {
    /// Defaults for `seed` and `frames`: 640×480, f = 577, 30 Hz, σ = 2.
    pub fn new(seed: u64, frames: usize) -> Self {
        Self {
            seed,
            frames,
            width: 640,
            height: 480,
            focal: 577.0,
            rate_hz: 30.0,
            noise_sigma: 2.0,
            jpeg_quality: None,
        }
    }

    /// Changes the image size, scaling the focal length with the width.
    pub fn with_size(mut self, width: u32, height: u32) -> Self {
        self.focal *= f64::from(width) / f64::from(self.width);
        self.width = width;
        self.height = height;
        self
    }

    /// The camera, centred principal point.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.focal,
            fy: self.focal,
            cx: (f64::from(self.width) - 1.0) / 2.0,
            cy: (f64::from(self.height) - 1.0) / 2.0,
            width: self.width.max(1),
            height: self.height.max(1),
        }
    }
}

/// A synthetic sequence rendered on demand.
pub struct SynthSequence {
    config: SynthConfig,
    renderer: Renderer,
    poses: Vec<Pose>,
    planes: Vec<GtPlane>,
    root: PathBuf,
    /// The last rendered frame, so `read` and `ground_truth` of one index render once.
    cache: Mutex<Option<(usize, Arc<Rendered>)>>,
}

impl SynthSequence {
    /// Generates the scene and camera path of a configuration.
    pub fn new(config: SynthConfig) -> Self {
        let scene = scene::generate(config.seed);
        let poses = trajectory::trajectory(&scene, config.seed, config.frames, config.rate_hz);
        let planes = scene.gt_planes();
        Self {
            config,
            renderer: Renderer::new(scene),
            poses,
            planes,
            root: PathBuf::from(format!("synthetic:seed={}", config.seed)),
            cache: Mutex::new(None),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SynthConfig {
        &self.config
    }

    /// The scene.
    pub fn scene(&self) -> &scene::Scene {
        self.renderer.scene()
    }

    /// Renders (or returns the cached render of) frame `index`.
    pub fn render(&self, index: usize) -> Result<Arc<Rendered>, DatasetError> {
        crate::dataset::check_index(index, self.poses.len())?;
        if let Ok(cache) = self.cache.lock()
            && let Some((i, r)) = cache.as_ref()
            && *i == index
        {
            return Ok(Arc::clone(r));
        }
        let options = RenderOptions {
            noise_sigma: self.config.noise_sigma,
            noise_seed: self.config.seed,
        };
        let mut r = self.renderer.render(
            &self.config.intrinsics(),
            &self.poses[index],
            index as u64,
            &options,
        );
        if let Some(q) = self.config.jpeg_quality {
            r.rgb = jpeg_round_trip(&r.rgb, q);
        }
        let r = Arc::new(r);
        if let Ok(mut cache) = self.cache.lock() {
            *cache = Some((index, Arc::clone(&r)));
        }
        Ok(r)
    }

    /// The GT planes visible in frame `index`, in that camera's frame (`p = n/e`), by plane id.
    pub fn visible_planes(&self, index: usize) -> Result<Vec<(u16, CamPlane)>, DatasetError> {
        let r = self.render(index)?;
        let mut ids: Vec<u16> = r
            .instances
            .as_slice()
            .iter()
            .copied()
            .filter(|i| *i != 0)
            .collect();
        ids.sort_unstable();
        ids.dedup();
        let pose = self.poses[index];
        Ok(ids
            .into_iter()
            .filter_map(|id| {
                let plane = self.planes.iter().find(|p| p.id == id)?;
                Some((id, plane.in_camera(&pose)?))
            })
            .collect())
    }
}

/// JPEG-encodes and decodes an image (compression artefacts on purpose).
fn jpeg_round_trip(img: &image::RgbImage, quality: u8) -> image::RgbImage {
    let mut buf = Vec::new();
    let mut enc =
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, quality.clamp(1, 100));
    if enc.encode_image(img).is_err() {
        return img.clone();
    }
    image::load_from_memory_with_format(&buf, image::ImageFormat::Jpeg)
        .map(|d| d.into_rgb8())
        .unwrap_or_else(|_| img.clone())
}

impl FrameSource for SynthSequence {
    fn layout(&self) -> Layout {
        Layout::Synthetic
    }

    fn len(&self) -> usize {
        self.poses.len()
    }

    fn intrinsics(&self) -> Intrinsics {
        self.config.intrinsics()
    }

    fn meta(&self, index: usize) -> Result<FrameMeta, DatasetError> {
        crate::dataset::check_index(index, self.poses.len())?;
        Ok(FrameMeta {
            id: index as u64,
            timestamp_ns: (index as f64 * 1e9 / self.config.rate_hz).round() as i64,
            world_from_cam: self.poses[index],
            has_depth: true,
        })
    }

    fn read(&self, index: usize) -> Result<PosedFrame, DatasetError> {
        let meta = self.meta(index)?;
        let r = self.render(index)?;
        PosedFrame::new(
            meta.id,
            meta.timestamp_ns,
            r.rgb.clone(),
            Some(r.depth.clone()),
            self.config.intrinsics(),
            meta.world_from_cam,
        )
        .map_err(|source| DatasetError::Frame {
            path: self.root.clone(),
            frame_id: meta.id,
            source,
        })
    }

    fn read_depth(&self, index: usize) -> Result<Option<DepthMap>, DatasetError> {
        Ok(Some(self.render(index)?.depth.clone()))
    }

    fn ground_truth(&self, index: usize) -> Result<Option<FrameGroundTruth>, DatasetError> {
        let r = self.render(index)?;
        Ok(Some(FrameGroundTruth {
            instances: r.instances.clone(),
            semantics: r.semantics.clone(),
        }))
    }

    fn world_planes(&self) -> Option<&[GtPlane]> {
        Some(&self.planes)
    }

    fn skipped(&self) -> &[SkippedFrame] {
        &[]
    }

    fn root(&self) -> &Path {
        &self.root
    }
}

/// Renders a configuration into the project's recording layout with its ground truth (depth stored
/// at 5000 units per metre; colour as given). Returns the manifest path.
pub fn write_recording(
    config: SynthConfig,
    out: &Path,
    colour: ColourFormat,
) -> Result<PathBuf, DatasetError> {
    let seq = SynthSequence::new(config);
    let name = format!(
        "planemvs synthetic room, seed {}, {} frames at {} Hz, {}x{}",
        config.seed, config.frames, config.rate_hz, config.width, config.height
    );
    let mut writer = RecordingWriter::create(
        out,
        &name,
        config.intrinsics(),
        WriterOptions {
            colour,
            depth_units_per_metre: 5000.0,
        },
    )?;
    for i in 0..seq.len() {
        let frame = seq.read(i)?;
        let gt = seq.ground_truth(i)?;
        writer.write(&frame, gt.as_ref())?;
    }
    writer.set_world_planes(seq.planes.clone());
    writer.finish()
}
