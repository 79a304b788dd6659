//! Rerun logging of pipeline results, in the entity layout of `docs/DESIGN.md`:
//! timelines `frame` (sequence) and `capture_time` (seconds); `world/camera` (Transform3D +
//! Pinhole), `world/camera/rgb`, `world/camera/depth` (pixel-planar depth), `world/sources/<k>`
//! (the chosen source views as frustums), `stats/latency/<stage>` (Scalars, ms).
//! Images are throttled (every `image_every`-th frame) so long sessions fit in the viewer.
//! The rest of the crate knows nothing of Rerun: this module converts at the edge.

use crate::frame::PosedFrame;
use crate::pipeline::{FrameResult, Sink};
use crate::raster::DepthMap;
use std::path::{Path, PathBuf};

/// Entity paths.
pub mod paths {
    /// The current camera.
    pub const CAMERA: &str = "world/camera";
    /// Its colour image.
    pub const RGB: &str = "world/camera/rgb";
    /// Its pixel-planar depth.
    pub const DEPTH: &str = "world/camera/depth";
    /// Prefix of the source-view frustums.
    pub const SOURCES: &str = "world/sources";
    /// Prefix of the latency plots.
    pub const LATENCY: &str = "stats/latency";
}

/// Where the log goes.
#[derive(Debug, Clone)]
pub enum RerunTarget {
    /// An `.rrd` file written by the SDK's file sink.
    File(PathBuf),
    /// A running viewer or server (`rerun+http://127.0.0.1:9876/proxy`).
    Connect(String),
}

/// A pipeline sink that logs to Rerun.
pub struct RerunSink {
    rec: rerun::RecordingStream,
    image_every: u64,
    logged: u64,
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

impl RerunSink {
    /// Opens the recording (application id `planemvs`).
    pub fn new(target: &RerunTarget, image_every: u64) -> Result<Self, String> {
        let builder = rerun::RecordingStreamBuilder::new("planemvs");
        let rec = match target {
            RerunTarget::File(path) => builder.save(path).map_err(err)?,
            RerunTarget::Connect(url) => builder.connect_grpc_opts(url.clone()).map_err(err)?,
        };
        Ok(Self {
            rec,
            image_every: image_every.max(1),
            logged: 0,
        })
    }

    fn log_camera(
        &self,
        entity: &str,
        frame: &PosedFrame,
        image_plane_m: f32,
    ) -> Result<(), String> {
        let p = frame.world_from_cam;
        let rotation = p.rotation.as_mat3();
        let t = p.translation.as_vec3();
        self.rec
            .log(
                entity,
                &rerun::Transform3D::from_translation_mat3x3(t, rotation),
            )
            .map_err(err)?;
        let k = frame.intrinsics;
        let pinhole = rerun::Pinhole::from_focal_length_and_resolution(
            [k.fx as f32, k.fy as f32],
            [k.width as f32, k.height as f32],
        )
        .with_principal_point([k.cx as f32, k.cy as f32])
        .with_image_plane_distance(image_plane_m);
        self.rec.log(entity, &pinhole).map_err(err)
    }

    fn log_depth(&self, entity: &str, depth: &DepthMap) -> Result<(), String> {
        let bytes: Vec<u8> = depth
            .as_slice()
            .iter()
            .flat_map(|d| d.to_le_bytes())
            .collect();
        let format =
            rerun::ImageFormat::depth([depth.width(), depth.height()], rerun::ChannelDatatype::F32);
        self.rec
            .log(
                entity,
                &rerun::DepthImage::new(bytes, format).with_meter(1.0),
            )
            .map_err(err)
    }
}

impl Sink for RerunSink {
    fn name(&self) -> &'static str {
        "rerun"
    }

    fn consume(&mut self, result: &FrameResult) -> Result<(), String> {
        let frame = &result.frame;
        self.rec.set_time_sequence("frame", frame.id as i64);
        self.rec
            .set_duration_secs("capture_time", frame.timestamp_ns as f64 * 1e-9);
        self.log_camera(paths::CAMERA, frame, 0.3)?;
        let with_images = self.logged.is_multiple_of(self.image_every);
        self.logged += 1;
        if with_images {
            let (w, h) = frame.size();
            self.rec
                .log(
                    paths::RGB,
                    &rerun::Image::from_rgb24(frame.rgb.as_raw().clone(), [w, h]),
                )
                .map_err(err)?;
            if let Some(mvs) = &result.mvs {
                self.log_depth(paths::DEPTH, &mvs.depth)?;
            }
        }
        // Source frustums: clear stale ones by logging every slot the selector can use.
        for k in 0..2usize.max(result.sources.len()) {
            let entity = format!("{}/{k}", paths::SOURCES);
            match result.sources.get(k) {
                Some(s) => self.log_camera(&entity, s, 0.15)?,
                None => self
                    .rec
                    .log(entity.as_str(), &rerun::Clear::flat())
                    .map_err(err)?,
            }
        }
        let t = &result.trace;
        if let (Some(a), Some(b)) = (t.mvs_start, t.mvs_end) {
            let ms = |x: std::time::Instant, y: std::time::Instant| {
                y.saturating_duration_since(x).as_secs_f64() * 1e3
            };
            self.rec
                .log(
                    format!("{}/mvs", paths::LATENCY),
                    &rerun::Scalars::single(ms(a, b)),
                )
                .map_err(err)?;
            self.rec
                .log(
                    format!("{}/end_to_end", paths::LATENCY),
                    &rerun::Scalars::single(ms(t.ingest, b)),
                )
                .map_err(err)?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        self.rec.flush_blocking().map_err(err)
    }
}

/// Summary of an `.rrd` file read back with the SDK's decoder: message count and the entity paths
/// that received data, sorted.
pub fn rrd_entities(path: &Path) -> Result<(usize, Vec<String>), String> {
    use rerun::external::re_log_encoding::Decoder;
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let decoder = Decoder::<rerun::log::LogMsg>::decode_eager(std::io::BufReader::new(file))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut messages = 0;
    let mut entities = std::collections::BTreeSet::new();
    for msg in decoder {
        let msg = msg.map_err(|e| format!("{}: {e}", path.display()))?;
        messages += 1;
        if let rerun::log::LogMsg::ArrowMsg(_, arrow) = &msg
            && let Ok(chunk) = rerun::log::Chunk::from_arrow_msg(arrow)
        {
            entities.insert(chunk.entity_path().to_string());
        }
    }
    Ok((messages, entities.into_iter().collect()))
}
