//! Rerun logging of pipeline results, in the entity layout of `docs/DESIGN.md`:
//! timelines `frame` (sequence) and `capture_time` (seconds); `world/camera` (Transform3D +
//! Pinhole), `world/camera/rgb`, `world/camera/depth` (the stitched piece-wise planar depth, or the
//! pixel-planar depth where reconstruction did not run), `world/camera/planes` (SegmentationImage of
//! the frame's plane classes, with the class AnnotationContext), `world/sources/<k>` (the chosen
//! source views as frustums), `world/planes/<id>` (Mesh3D of each confirmed map plane, coloured by
//! class) with `world/planes/<id>/boundary` (LineStrips3D), cleared when a plane is merged away or
//! removed; `map/events` (TextLog of the map's events), `stats/latency/<stage>` (Scalars, ms) and
//! `stats/map/planes` (confirmed planes).
//! Images are throttled (every `image_every`-th frame) so long sessions fit in the viewer.
//! The rest of the crate knows nothing of Rerun: this module converts at the edge.

use crate::frame::PosedFrame;
use crate::fusion::MapEvent;
use crate::pipeline::{FrameResult, MapUpdate, Sink};
use crate::raster::DepthMap;
use crate::reconstruct::Reconstruction;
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
    /// Its plane classes (segmentation).
    pub const PLANES_IMAGE: &str = "world/camera/planes";
    /// Prefix of the global map planes.
    pub const MAP_PLANES: &str = "world/planes";
    /// Map events.
    pub const MAP_EVENTS: &str = "map/events";
    /// Prefix of the latency plots.
    pub const LATENCY: &str = "stats/latency";
    /// Confirmed planes in the map.
    pub const MAP_SIZE: &str = "stats/map/planes";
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
        // Class ids of the segmentation image are the reference's labels (0 = none).
        let classes: Vec<(u16, &str, rerun::Rgba32)> = crate::classes::PlaneClass::ALL
            .iter()
            .map(|c| {
                let [r, g, b] = c.colour();
                (
                    u16::from(c.id()),
                    c.name(),
                    rerun::Rgba32::from_rgb(r, g, b),
                )
            })
            .collect();
        rec.log_static(paths::PLANES_IMAGE, &rerun::AnnotationContext::new(classes))
            .map_err(err)?;
        Ok(Self {
            rec,
            image_every: image_every.max(1),
            logged: 0,
        })
    }

    fn log_plane_classes(&self, frame: &PosedFrame, rec: &Reconstruction) -> Result<(), String> {
        let (w, h) = frame.size();
        // Class per detector-grid pixel, lowest score first so the best plane wins where masks
        // overlap; then one nearest-neighbour pass to full resolution (the mapping of
        // `reconstruct::full_res_mask`). No plane: an empty image, so the last one does not linger.
        let (gw, gh) = rec.planes.first().map_or((1, 1), |p| p.mask.size());
        let mut grid = vec![0u8; gw as usize * gh as usize];
        for plane in rec.planes.iter().rev() {
            for (g, m) in grid.iter_mut().zip(plane.mask.as_slice()) {
                if *m {
                    *g = plane.class.id();
                }
            }
        }
        let scale = rec.scale.max(1);
        let ids: Vec<u8> = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| {
                let (gx, gy) = ((x / scale).min(gw - 1), (y / scale).min(gh - 1));
                grid[(gy * gw + gx) as usize]
            })
            .collect();
        let format = rerun::ImageFormat::segmentation([w, h], rerun::ChannelDatatype::U8);
        self.rec
            .log(
                paths::PLANES_IMAGE,
                &rerun::SegmentationImage::new(ids, format),
            )
            .map_err(err)
    }

    fn log_map(&self, update: &MapUpdate) -> Result<(), String> {
        for plane in &update.planes {
            let entity = format!("{}/{}", paths::MAP_PLANES, plane.record.id);
            let [r, g, b] = plane.record.class.colour();
            let colour = rerun::Color::from_rgb(r, g, b);
            let mesh = rerun::Mesh3D::new(plane.mesh.vertices.iter().copied())
                .with_triangle_indices(plane.mesh.triangles.iter().copied())
                .with_vertex_colors(std::iter::repeat_n(colour, plane.mesh.vertices.len()));
            self.rec.log(entity.as_str(), &mesh).map_err(err)?;
            let rings: Vec<Vec<[f32; 3]>> = plane
                .record
                .polygons
                .iter()
                .flat_map(|p| std::iter::once(&p.outer).chain(&p.holes))
                .map(|ring| {
                    // Closed strips: back to the first vertex.
                    ring.iter()
                        .chain(ring.first())
                        .map(|v| v.map(|c| c as f32))
                        .collect()
                })
                .collect();
            self.rec
                .log(
                    format!("{entity}/boundary"),
                    &rerun::LineStrips3D::new(rings)
                        .with_colors([colour])
                        .with_radii([0.01]),
                )
                .map_err(err)?;
        }
        for event in &update.events {
            let (text, gone, level) = match *event {
                MapEvent::Added { id } => {
                    let what = update
                        .planes
                        .iter()
                        .find(|p| p.record.id == id)
                        .map_or_else(String::new, |p| {
                            format!(" ({}, {:.2} m²)", p.record.class.name(), p.record.area_m2)
                        });
                    (format!("added plane {id}{what}"), None, "INFO")
                }
                MapEvent::Updated { .. } => continue,
                MapEvent::Merged { from, into } => (
                    format!("merged plane {from} into {into}"),
                    Some(from),
                    "INFO",
                ),
                // Tentative planes were never shown: debug level, so the log can hide them.
                MapEvent::Removed { id, confirmed } => (
                    if confirmed {
                        format!("removed plane {id} (seen through)")
                    } else {
                        format!("removed plane {id} (never confirmed)")
                    },
                    Some(id),
                    if confirmed { "INFO" } else { "DEBUG" },
                ),
            };
            self.rec
                .log(
                    paths::MAP_EVENTS,
                    &rerun::TextLog::new(text).with_level(level),
                )
                .map_err(err)?;
            if let Some(id) = gone {
                self.rec
                    .log(
                        format!("{}/{id}", paths::MAP_PLANES),
                        &rerun::Clear::recursive(),
                    )
                    .map_err(err)?;
            }
        }
        self.rec
            .log(
                paths::MAP_SIZE,
                &rerun::Scalars::single(update.confirmed as f64),
            )
            .map_err(err)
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
            match (&result.reconstruction, &result.mvs) {
                (Some(rec), _) => {
                    self.log_depth(paths::DEPTH, &rec.depth)?;
                    self.log_plane_classes(frame, rec)?;
                }
                (None, Some(mvs)) => self.log_depth(paths::DEPTH, &mvs.depth)?,
                (None, None) => {}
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
        if let Some(update) = &result.map {
            self.log_map(update)?;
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
                    &rerun::Scalars::single(ms(
                        t.ingest,
                        t.fuse_end.or(t.reconstruct_end).unwrap_or(b),
                    )),
                )
                .map_err(err)?;
            if let Some((d0, d1)) = t.detect {
                self.rec
                    .log(
                        format!("{}/detect", paths::LATENCY),
                        &rerun::Scalars::single(ms(d0, d1)),
                    )
                    .map_err(err)?;
            }
            if let (Some(r), Some(f)) = (t.reconstruct_end, t.fuse_end) {
                self.rec
                    .log(
                        format!("{}/fuse", paths::LATENCY),
                        &rerun::Scalars::single(ms(r, f)),
                    )
                    .map_err(err)?;
            }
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
