//! The `planemvs` command line: a thin shell over the library.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use planemvs::dataset::{self, Layout, OpenOptions, RecordingWriter, Summary, WriterOptions};
use planemvs::pipeline::ingest::{self, Rate, SubscribeOptions};
use planemvs::pipeline::{Pipeline, PipelineConfig, RunStats, Sink};
use planemvs::transport::{Delivery, FramePublisher};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "planemvs",
    version,
    about = "Streaming, real-time 3D plane reconstruction from posed video (PlaneMVS)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Describe a sequence: layout, frames, resolution, intrinsics, trajectory, depth coverage.
    Info {
        #[command(flatten)]
        source: SourceArgs,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Convert any readable layout into the project's recording layout.
    Convert {
        #[command(flatten)]
        source: SourceArgs,
        /// Output directory (created).
        out: PathBuf,
        /// Store colour as PNG instead of JPEG.
        #[arg(long)]
        png: bool,
        /// JPEG quality (1–100).
        #[arg(long, default_value_t = 92)]
        jpeg_quality: u8,
        /// First frame index to convert.
        #[arg(long, default_value_t = 0)]
        start: usize,
        /// Number of frames to convert (all by default).
        #[arg(long)]
        frames: Option<usize>,
        /// Name / provenance line stored in the manifest.
        #[arg(long)]
        name: Option<String>,
    },
    /// Evaluate a stage against the sequence's ground truth (the paper's metrics).
    Eval {
        #[command(flatten)]
        source: SourceArgs,
        /// Stage to evaluate: `mvs` (pixel-planar depth), `final` (with detection and reconstruction) or
        /// `map` (also the fused global plane map against the scene's world planes).
        #[arg(long, default_value = "final")]
        stage: planemvs::eval::runner::Stage,
        /// Evaluate at most this many target frames (spread over the sequence).
        #[arg(long)]
        frames: Option<usize>,
        /// Most source views per target.
        #[arg(long, default_value_t = 3)]
        sources: usize,
        /// Write per-frame pictures (colour | depth | GT | error) into this directory: `frame_*` for
        /// the pixel-planar depth, and at stages `final` and `map` `stitched_*` for the stitched depth
        /// and `instances_*` (colour | regions | planes | GT planes).
        #[arg(long)]
        dump: Option<PathBuf>,
        /// MVS settings as JSON (any subset of the fields; the rest keep their defaults).
        #[arg(long)]
        mvs_config: Option<PathBuf>,
        /// Reconstruction settings as JSON for stages `final` and `map` (any subset of the fields).
        #[arg(long)]
        reconstruct_config: Option<PathBuf>,
        /// Fusion settings as JSON for stage `map` (any subset of the fields).
        #[arg(long)]
        fusion_config: Option<PathBuf>,
        /// Source-selection settings as JSON (any subset of the fields; `--sources` sets
        /// `max_sources`).
        #[arg(long)]
        select_config: Option<PathBuf>,
        /// Select sources as the streaming pipeline does, at most `lookahead_frames` (select
        /// settings) after the target; by default the paper's offline rule, which also takes
        /// frames up to `max_frame_gap` ahead.
        #[arg(long)]
        live_select: bool,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Play a recording through the streaming pipeline in-process (the main job).
    Run {
        /// Recording to play (any supported layout).
        #[arg(default_value = "recordings/synth_room1")]
        path: PathBuf,
        #[command(flatten)]
        rerun: RerunArgs,
        #[command(flatten)]
        pipe: PipeArgs,
        /// Playback speed: a factor of the recorded rate, or `max`.
        #[arg(long, default_value = "1.0")]
        rate: Rate,
        /// Play at most this many frames.
        #[arg(long)]
        frames: Option<usize>,
    },
    /// Publish a recording over shared memory (iceoryx2) for `serve` or any subscriber.
    Publish {
        /// Recording to publish.
        path: PathBuf,
        /// Stream name (services `planemvs/<name>/…`).
        #[arg(long, default_value = "default")]
        service: String,
        /// Playback speed: a factor of the recorded rate, or `max`.
        #[arg(long, default_value = "1.0")]
        rate: Rate,
        /// Lossless delivery (the subscriber must use it too).
        #[arg(long)]
        lossless: bool,
        /// Publish the recording this many times (ids and timestamps continue).
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// Seconds to wait for a subscriber before publishing (lossless mode always waits).
        #[arg(long, default_value_t = 10.0)]
        wait_subscriber: f64,
    },
    /// Subscribe to a shared-memory frame stream and process it live until Ctrl-C.
    Serve {
        /// Stream name.
        #[arg(long, default_value = "default")]
        service: String,
        #[command(flatten)]
        rerun: RerunArgs,
        #[command(flatten)]
        pipe: PipeArgs,
        /// Stop after this many publisher streams have ended.
        #[arg(long)]
        streams: Option<u64>,
        /// Stop after this many frames.
        #[arg(long)]
        max_frames: Option<u64>,
    },
    /// Measure the pipeline on a recording published over shared memory from a second thread.
    Bench {
        /// Recording to publish.
        #[arg(default_value = "recordings/synth_room1")]
        path: PathBuf,
        /// Playback speed: a factor of the recorded rate, or `max`.
        #[arg(long, default_value = "1.0")]
        rate: Rate,
        /// Lossless delivery and processing (default: real time, latest wins).
        #[arg(long)]
        lossless: bool,
        /// Publish the recording this many times.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// Measure only the shared-memory hand-off (no pipeline stages).
        #[arg(long)]
        transport_only: bool,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Render a synthetic piecewise-planar room with exact ground truth into a recording.
    Synth {
        /// Scene and trajectory seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Number of frames (30 Hz).
        #[arg(long, default_value_t = 90)]
        frames: usize,
        /// Image width.
        #[arg(long, default_value_t = 640)]
        width: u32,
        /// Image height.
        #[arg(long, default_value_t = 480)]
        height: u32,
        /// Sensor noise, 8-bit levels (standard deviation).
        #[arg(long, default_value_t = 2.0)]
        noise: f32,
        /// Store colour as PNG instead of JPEG.
        #[arg(long)]
        png: bool,
        /// JPEG quality (1–100).
        #[arg(long, default_value_t = 90)]
        jpeg_quality: u8,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
    },
}

/// Where frames come from: a sequence directory with an optional forced layout and intrinsics.
#[derive(Args)]
struct SourceArgs {
    /// Sequence directory (any supported layout).
    path: PathBuf,
    /// Force a layout: recording, 7scenes, tum, scannet, dvmvs (detected by default).
    #[arg(long)]
    format: Option<Layout>,
    /// Override intrinsics as `fx,fy,cx,cy` (pixels, for the colour image size).
    #[arg(long, value_parser = parse_intrinsics)]
    intrinsics: Option<[f64; 4]>,
}

impl SourceArgs {
    fn open(&self) -> Result<Box<dyn dataset::FrameSource>> {
        dataset::open(
            &self.path,
            OpenOptions {
                layout: self.format,
                intrinsics: self.intrinsics,
            },
        )
        .with_context(|| format!("opening {}", self.path.display()))
    }
}

/// Where Rerun output goes.
#[derive(Args)]
struct RerunArgs {
    /// Write the Rerun recording to this `.rrd` file.
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// Stream to a running Rerun viewer instead (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long)]
    connect: Option<String>,
    /// Log images (colour, depth) only every N-th frame.
    #[arg(long, default_value_t = 1)]
    image_every: u64,
}

/// Pipeline behaviour shared by `run` and `serve`.
#[derive(Args)]
struct PipeArgs {
    /// Process every frame (default: real time, latest wins at the expensive stages).
    #[arg(long)]
    lossless: bool,
    /// Also publish per-frame results on shared memory stream `<name>`.
    #[arg(long)]
    publish_results: Option<String>,
    /// Print the run statistics as one JSON object.
    #[arg(long)]
    json: bool,
    /// Write the global plane map at the end of the run (and on Ctrl-C): `map.json` (equations,
    /// polygons, classes, counts) or `map.ply` (triangulated planes). Repeatable.
    #[arg(long)]
    export: Vec<PathBuf>,
    /// Frames after each target that select waits for, to take sources from them too (adds that
    /// many frame intervals of latency; default: the select settings').
    #[arg(long)]
    lookahead: Option<usize>,
    /// MVS settings as JSON (any subset of the fields; the rest keep their defaults), as for
    /// `eval --mvs-config`.
    #[arg(long)]
    mvs_config: Option<PathBuf>,
}

impl PipeArgs {
    fn config(&self) -> Result<PipelineConfig> {
        let mut config = if self.lossless {
            PipelineConfig::lossless()
        } else {
            PipelineConfig::realtime()
        };
        if let Some(frames) = self.lookahead {
            config.select.lookahead_frames = frames;
        }
        if self.mvs_config.is_some() {
            config.mvs = read_config(self.mvs_config.as_deref())?;
        }
        Ok(config)
    }
}

fn sinks(rerun: &RerunArgs, pipe: &PipeArgs) -> Result<Vec<Box<dyn Sink>>> {
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    #[cfg(feature = "rerun")]
    {
        let target = match (&rerun.rrd, &rerun.connect) {
            (_, Some(url)) => Some(planemvs::viz::RerunTarget::Connect(url.clone())),
            (Some(path), None) => Some(planemvs::viz::RerunTarget::File(path.clone())),
            (None, None) => None,
        };
        if let Some(t) = target {
            if let planemvs::viz::RerunTarget::File(p) = &t
                && let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty())
            {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            sinks.push(Box::new(
                planemvs::viz::RerunSink::new(&t, rerun.image_every).map_err(anyhow::Error::msg)?,
            ));
        }
    }
    #[cfg(not(feature = "rerun"))]
    if rerun.rrd.is_some() || rerun.connect.is_some() {
        bail!("this build has no Rerun support (built without the `rerun` feature)");
    }
    if let Some(name) = &pipe.publish_results {
        sinks.push(Box::new(
            planemvs::pipeline::sinks::ResultSink::new(name).map_err(anyhow::Error::msg)?,
        ));
    }
    Ok(sinks)
}

/// A settings struct from a JSON file (any subset of its fields), or its defaults.
fn read_config<T: serde::de::DeserializeOwned + Default>(
    path: Option<&std::path::Path>,
) -> Result<T> {
    let Some(path) = path else {
        return Ok(T::default());
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Writes the map to every `--export` path; returns how many failed (each reported on stderr).
fn export_map(map: &planemvs::fusion::PlaneMap, pipe: &PipeArgs) -> usize {
    let mut failed = 0;
    for path in &pipe.export {
        match planemvs::export::write(path, map) {
            Ok(()) => {
                if !pipe.json {
                    eprintln!(
                        "exported {} planes to {}",
                        map.confirmed_len(),
                        path.display()
                    );
                }
            }
            Err(e) => {
                eprintln!("export: {e}");
                failed += 1;
            }
        }
    }
    failed
}

/// Set by Ctrl-C / SIGTERM: sources stop, the pipeline drains and sinks flush.
static STOP: AtomicBool = AtomicBool::new(false);

fn install_stop_handler() {
    if let Err(e) = ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed)) {
        eprintln!("warning: cannot install the Ctrl-C handler: {e}");
    }
}

fn progress_bar(len: Option<u64>, quiet: bool) -> indicatif::ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    match len {
        Some(n) => indicatif::ProgressBar::new(n),
        None => indicatif::ProgressBar::new_spinner(),
    }
}

/// One table line per label of an AbsRel breakdown: its pixels and its shares of AbsRel.
fn print_abs_rel_shares(title: &str, shares: &[planemvs::eval::runner::LabelledShare]) {
    for s in shares {
        let stitched = s
            .stitched
            .map_or(String::new(), |v| format!("  stitched {v:.4}"));
        println!(
            "{title:<17}{:<17} {:>5.1} % of pixels  pixel {:.4}{stitched}",
            s.label,
            100.0 * s.pixels,
            s.pixel
        );
    }
}

fn print_stats(stats: &RunStats, extra: serde_json::Value, json: bool) -> Result<()> {
    if json {
        let mut v = serde_json::to_value(stats)?;
        if let (Some(o), Some(e)) = (v.as_object_mut(), extra.as_object()) {
            for (k, x) in e {
                o.insert(k.clone(), x.clone());
            }
        }
        println!("{v}");
        return Ok(());
    }
    println!("stages           {}", stats.stages.join(" → "));
    println!(
        "frames           {} in, {} processed, {} skipped (real-time policy), {} without a source, {} failed",
        stats.frames_in,
        stats.frames_processed,
        stats.frames_skipped,
        stats.frames_no_source,
        stats.frames_failed
    );
    println!(
        "throughput       {:.1} processed frames/s over {:.1} s",
        stats.fps, stats.wall_s
    );
    let m = &stats.map;
    println!(
        "plane map        {} confirmed, {} tentative ({} observations; {} added, {} merged, {} removed)",
        m.confirmed, m.tentative, m.observations, m.added, m.merged, m.removed
    );
    for (stage, p) in &stats.latency_ms {
        println!(
            "latency {stage:<12} p50 {:7.1} ms   p95 {:7.1} ms   p99 {:7.1} ms",
            p.p50, p.p95, p.p99
        );
    }
    if let Some(t) = &stats.transport_us {
        println!(
            "transport        p50 {:7.1} µs   p99 {:7.1} µs",
            t.p50, t.p99
        );
    }
    if extra.as_object().is_some_and(|o| !o.is_empty()) {
        println!("ingest           {extra}");
    }
    Ok(())
}

fn parse_intrinsics(s: &str) -> Result<[f64; 4], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{t}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    <[f64; 4]>::try_from(v)
        .map_err(|v| format!("expected fx,fy,cx,cy (4 numbers), got {}", v.len()))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Info { source, json } => info(&source, json),
        Command::Convert {
            source,
            out,
            png,
            jpeg_quality,
            start,
            frames,
            name,
        } => {
            let colour = if png {
                dataset::recording::ColourFormat::Png
            } else {
                dataset::recording::ColourFormat::Jpeg(jpeg_quality.clamp(1, 100))
            };
            convert(
                &source,
                &out,
                colour,
                start..frames.map_or(usize::MAX, |n| start.saturating_add(n)),
                name,
            )
        }
        Command::Eval {
            source,
            stage,
            frames,
            sources,
            dump,
            mvs_config,
            reconstruct_config,
            fusion_config,
            select_config,
            live_select,
            json,
        } => {
            let seq = source.open()?;
            let mvs = read_config(mvs_config.as_deref())?;
            let reconstruct = read_config(reconstruct_config.as_deref())?;
            let fusion = read_config(fusion_config.as_deref())?;
            let select: planemvs::select::SelectConfig = read_config(select_config.as_deref())?;
            let options = planemvs::eval::runner::EvalOptions {
                stage,
                max_frames: frames,
                select: planemvs::select::SelectConfig {
                    max_sources: sources.max(1),
                    ..select
                },
                live_select,
                mvs,
                reconstruct,
                fusion,
                dump_dir: dump,
            };
            let report =
                planemvs::eval::runner::evaluate(seq.as_ref(), &options, |done, total| {
                    if !json {
                        eprint!("\revaluated {done}/{total}");
                    }
                })?;
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                eprintln!();
                let d = &report.depth_pixel;
                println!(
                    "frames           {} ({} without a source, {} failed)",
                    report.frames, report.no_source, report.failed
                );
                println!(
                    "depth (pixel)    AbsRel {:.3}  SqRel {:.3}  RMSE {:.3}  RMSE_log {:.3}  δ1 {:.3}  δ2 {:.3}  δ3 {:.3}",
                    d.abs_rel, d.sq_rel, d.rmse, d.rmse_log, d.delta1, d.delta2, d.delta3
                );
                if let Some(d) = &report.depth_final {
                    println!(
                        "depth (final)    AbsRel {:.3}  SqRel {:.3}  RMSE {:.3}  RMSE_log {:.3}  δ1 {:.3}  δ2 {:.3}  δ3 {:.3}",
                        d.abs_rel, d.sq_rel, d.rmse, d.rmse_log, d.delta1, d.delta2, d.delta3
                    );
                }
                let b = &report.abs_rel_breakdown;
                print_abs_rel_shares("AbsRel by depth", &b.by_depth);
                if let Some(by_class) = &b.by_class {
                    print_abs_rel_shares("AbsRel by class", by_class);
                }
                if let Some(ap) = &report.plane_ap {
                    println!(
                        "plane AP         0.2 m {:.3}  0.4 m {:.3}  0.6 m {:.3}  0.9 m {:.3}  AP {:.3}",
                        ap.ap_0_2, ap.ap_0_4, ap.ap_0_6, ap.ap_0_9, ap.ap
                    );
                }
                if let Some(per_gt) = &report.plane_gt {
                    // The GT planes that lose the most image detections at 0.2 m.
                    let mut worst: Vec<_> = per_gt.iter().collect();
                    let lost = |g: &planemvs::eval::GtPlaneDetection| {
                        g.images as f64 * (1.0 - g.found_0_2)
                    };
                    worst.sort_by(|a, b| lost(b).total_cmp(&lost(a)));
                    for g in worst.iter().take(5).filter(|g| lost(g) > 0.0) {
                        println!(
                            "most missed      GT {} {}: found in {:.0} % of {} images ({:.0} % within 0.2 m), {:.0} px",
                            g.id,
                            g.class.map_or("?", |c| c.name()),
                            100.0 * g.found,
                            g.images,
                            100.0 * g.found_0_2,
                            g.mean_pixels
                        );
                    }
                }
                if let (Some(m), Some(per)) = (report.semantic_map, &report.semantic_per_class) {
                    let classes: Vec<String> = per
                        .iter()
                        .map(|(c, a, n)| format!("{c} {a:.2} ({n})"))
                        .collect();
                    println!("semantic mAP     {m:.3}  [{}]", classes.join(", "));
                }
                if let Some(s) = &report.seg {
                    println!(
                        "segmentation     VOI {:.3}  RI {:.3}  SC {:.3}",
                        s.voi, s.ri, s.sc
                    );
                }
                if let Some(t) = report.detect_reconstruct_ms {
                    println!("detect+recon     {t:.1} ms per frame");
                }
                if let Some(m) = &report.map {
                    println!(
                        "map              precision {:.3}  recall {:.3} ({}/{} GT planes)  {} fused planes",
                        m.precision, m.recall, m.gt_matched, m.gt_planes, m.fused_planes
                    );
                    println!(
                        "map geometry     normal {:.2}°  offset {:.3} m  polygon IoU {:.3} (observed part {:.3})  class {:.3}",
                        m.normal_err_deg,
                        m.offset_err_m,
                        m.polygon_iou,
                        m.polygon_iou_observed,
                        m.class_accuracy
                    );
                    println!(
                        "map surface      chamfer {:.3} m (accuracy {:.3}, completeness {:.3})  F-score@5cm {:.3}",
                        m.chamfer_m, m.accuracy_m, m.completeness_m, m.fscore
                    );
                    for g in m
                        .planes
                        .iter()
                        .filter(|g| g.in_recall && g.matched.is_none())
                    {
                        let nearest = match &g.nearest {
                            Some(n) => format!(
                                "nearest map plane {} ({}, {} sightings, {} certain, cameras {:.2} m apart at {:.1} m) {:.2} m off, {:.1}° apart",
                                n.map_id,
                                if n.confirmed {
                                    "confirmed"
                                } else {
                                    "tentative"
                                },
                                n.observations,
                                n.certain_observations,
                                n.view_span_m,
                                n.mean_depth_m,
                                n.offset_m,
                                n.angle_deg
                            ),
                            None => "no map plane over it within the angle gate".to_string(),
                        };
                        let s = &g.sightings;
                        let sighted = match (s.median_offset_m, s.median_angle_deg) {
                            (Some(off), Some(angle)) => format!(
                                "sighted in {} frames, {} within {:.0} cm (median {:.3} m off, {:.1}°)",
                                s.frames,
                                s.frames_in_gate,
                                planemvs::eval::map::MATCH_OFFSET_M * 100.0,
                                off,
                                angle
                            ),
                            _ => "never sighted by a frame's planes".to_string(),
                        };
                        println!(
                            "map missed       GT {} {} {:.2} m² (seen {:.2} m² in {} frames; {sighted}): {nearest}",
                            g.id,
                            g.class.name(),
                            g.area_m2,
                            g.observed_m2,
                            g.frames_seen
                        );
                    }
                    for u in &m.unmatched {
                        let nearest = match &u.nearest_gt {
                            Some(n) => format!(
                                "nearest GT {} {} {:.2} m off, {:.1}° apart",
                                n.id,
                                n.class.name(),
                                n.offset_m,
                                n.angle_deg
                            ),
                            None => format!(
                                "no GT plane under it within the angle gate; {:.1}° from the nearest GT direction",
                                u.gt_direction_deg
                            ),
                        };
                        println!(
                            "map false        plane {} {} {:.2} m² at ({:.2}, {:.2}, {:.2}), {} sightings at {:.1} m from cameras {:.2} m apart, normal ±{:.1}°: {nearest}",
                            u.map_id,
                            u.class.name(),
                            u.area_m2,
                            u.centre[0],
                            u.centre[1],
                            u.centre[2],
                            u.observations,
                            u.mean_depth_m,
                            u.view_span_m,
                            u.normal_sigma_deg
                        );
                    }
                }
                if let Some(m) = &report.map_depth {
                    println!(
                        "map vs GT depth  {}/{} planes on the GT surface ({:.0} % of their area within {:.0} cm of it, mean {:.3} m off)",
                        m.supported_planes,
                        m.planes,
                        m.supported_share * 100.0,
                        planemvs::eval::map_depth::SUPPORT_M * 100.0,
                        m.distance_m
                    );
                    for p in m.per_plane.iter().filter(|p| {
                        p.supported_share < planemvs::eval::map_depth::SUPPORTED_PLANE_SHARE
                    }) {
                        println!(
                            "map unsupported  plane {} {} {:.2} m²: {:.0} % on the GT surface",
                            p.map_id,
                            p.class.name(),
                            p.area_m2,
                            p.supported_share * 100.0
                        );
                    }
                }
                if let Some(t) = report.fuse_ms {
                    println!("fusion           {t:.2} ms per frame");
                }
                let t = &report.mvs_timings_ms;
                println!(
                    "time per frame   {:.1} ms (features {:.1}, cost volume {:.1}, aggregation {:.1}, refinement {:.1}, upsampling {:.1})",
                    report.ms_per_frame,
                    t.features_ms,
                    t.cost_volume_ms,
                    t.aggregation_ms,
                    t.refinement_ms,
                    t.upsampling_ms
                );
            }
            Ok(if report.failed > 0 {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Run {
            path,
            rerun,
            pipe,
            rate,
            frames,
        } => {
            install_stop_handler();
            let source = dataset::open(&path, OpenOptions::default())
                .with_context(|| format!("opening {}", path.display()))?;
            let n = frames.map_or(source.len(), |f| f.min(source.len()));
            let pipeline = Pipeline::start(pipe.config()?, sinks(&rerun, &pipe)?)?;
            let bar = progress_bar(Some(n as u64), pipe.json);
            let playback = ingest::play(source.as_ref(), 0..n, &pipeline, rate, &STOP, |k| {
                bar.set_position(k)
            })?;
            bar.finish_and_clear();
            let (stats, map) = pipeline.finish_with_map()?;
            let export_errors = export_map(&map, &pipe);
            print_stats(
                &stats,
                serde_json::json!({"read_errors": playback.read_errors, "interrupted": playback.interrupted}),
                pipe.json,
            )?;
            if let Some(p) = &rerun.rrd
                && !pipe.json
            {
                println!("rerun            {}", p.display());
            }
            Ok(
                if playback.read_errors > 0 || stats.frames_failed > 0 || export_errors > 0 {
                    ExitCode::from(2)
                } else {
                    ExitCode::SUCCESS
                },
            )
        }
        Command::Publish {
            path,
            service,
            rate,
            lossless,
            repeat,
            wait_subscriber,
        } => {
            install_stop_handler();
            let source = dataset::open(&path, OpenOptions::default())
                .with_context(|| format!("opening {}", path.display()))?;
            let delivery = if lossless {
                Delivery::Lossless
            } else {
                Delivery::Realtime
            };
            let mut publisher = FramePublisher::create(&service, delivery)?;
            let wait = Duration::from_secs_f64(wait_subscriber.max(0.0));
            match publisher.wait_for_subscriber(wait) {
                Ok(()) => {}
                Err(e) if lossless => return Err(e.into()),
                Err(_) => {
                    eprintln!("no subscriber announced itself within {wait:?}; publishing anyway")
                }
            }
            let (sent, failed) = publish_frames(&mut publisher, source.as_ref(), rate, repeat)?;
            publisher.finish(Duration::from_secs(30))?;
            eprintln!("published {sent} frames on `{service}` ({failed} failed to read)");
            Ok(if failed > 0 {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Serve {
            service,
            rerun,
            pipe,
            streams,
            max_frames,
        } => {
            install_stop_handler();
            let delivery = if pipe.lossless {
                Delivery::Lossless
            } else {
                Delivery::Realtime
            };
            let pipeline = Pipeline::start(pipe.config()?, sinks(&rerun, &pipe)?)?;
            let bar = progress_bar(None, pipe.json);
            let options = SubscribeOptions {
                delivery,
                streams,
                max_frames,
                stall_report: Duration::from_secs(5),
            };
            let shm = ingest::subscribe(&service, options, &pipeline, &STOP, |s| {
                bar.set_position(s.received)
            });
            bar.finish_and_clear();
            let (stats, map) = pipeline.finish_with_map()?;
            let export_errors = export_map(&map, &pipe);
            let shm = shm?;
            print_stats(&stats, serde_json::to_value(&shm)?, pipe.json)?;
            Ok(if export_errors > 0 {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Bench {
            path,
            rate,
            lossless,
            repeat,
            transport_only,
            json,
        } => bench(&path, rate, lossless, repeat, transport_only, json),
        Command::Synth {
            seed,
            frames,
            width,
            height,
            noise,
            png,
            jpeg_quality,
            out,
        } => {
            if out.join(dataset::recording::MANIFEST).exists() {
                bail!(
                    "{} already holds a recording; choose a new directory",
                    out.display()
                );
            }
            let mut config =
                planemvs::synth::SynthConfig::new(seed, frames).with_size(width, height);
            config.noise_sigma = noise;
            let colour = if png {
                dataset::recording::ColourFormat::Png
            } else {
                dataset::recording::ColourFormat::Jpeg(jpeg_quality.clamp(1, 100))
            };
            let started = std::time::Instant::now();
            let manifest = planemvs::synth::write_recording(config, &out, colour)?;
            println!(
                "wrote {frames} synthetic frames (seed {seed}, {width}x{height}) to {} in {:.1} s",
                manifest.display(),
                started.elapsed().as_secs_f64()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Publishes every frame of `source` `repeat` times (ids and timestamps continue across repeats);
/// returns (sent, failed to read). Frames are decoded once and reused when repeating.
fn publish_frames(
    publisher: &mut FramePublisher,
    source: &dyn dataset::FrameSource,
    rate: Rate,
    repeat: usize,
) -> Result<(u64, u64)> {
    let mut cache: Vec<planemvs::PosedFrame> = Vec::new();
    let mut failed = 0;
    let mut sent = 0u64;
    let mut renumber = Renumber::default();
    let mut pacer = ingest::Pacer::new(rate);
    for rep in 0..repeat.max(1) {
        let count = if rep == 0 { source.len() } else { cache.len() };
        for i in 0..count {
            if STOP.load(Ordering::Relaxed) {
                return Ok((sent, failed));
            }
            let frame = if rep == 0 {
                match source.read(i) {
                    Ok(f) => {
                        if repeat > 1 {
                            cache.push(f.clone());
                        }
                        f
                    }
                    Err(e) => {
                        eprintln!("frame index {i}: {e}");
                        failed += 1;
                        continue;
                    }
                }
            } else {
                cache[i].clone()
            };
            let mut frame = frame;
            renumber.apply(&mut frame);
            pacer.wait(frame.timestamp_ns);
            publisher.publish(&frame)?;
            sent += 1;
        }
        renumber.end_pass();
    }
    Ok((sent, failed))
}

/// Renumbers the frames of a recording published several times: ids continue across passes and
/// each pass's timestamps follow the previous pass's last frame by one nominal frame period.
#[derive(Default)]
struct Renumber {
    next_id: u64,
    offset_ns: i64,
    last_ts: i64,
}

impl Renumber {
    fn apply(&mut self, frame: &mut planemvs::PosedFrame) {
        self.last_ts = frame.timestamp_ns;
        frame.id = self.next_id;
        frame.timestamp_ns += self.offset_ns;
        self.next_id += 1;
    }

    fn end_pass(&mut self) {
        self.offset_ns += self.last_ts + dataset::NOMINAL_FRAME_PERIOD_NS;
        self.last_ts = 0;
    }
}

fn bench(
    path: &Path,
    rate: Rate,
    lossless: bool,
    repeat: usize,
    transport_only: bool,
    json: bool,
) -> Result<ExitCode> {
    install_stop_handler();
    let service = format!("bench_{}", std::process::id());
    let delivery = if lossless {
        Delivery::Lossless
    } else {
        Delivery::Realtime
    };
    let config = if lossless {
        PipelineConfig::lossless()
    } else {
        PipelineConfig::realtime()
    };
    let pipeline = Pipeline::start(config, Vec::new())?;
    // The publisher decodes everything first, so the run measures transport and processing.
    let publisher_path = path.to_path_buf();
    let publisher_service = service.clone();
    let publisher = std::thread::Builder::new()
        .name("planemvs-publisher".into())
        .spawn(move || -> Result<(u64, u64)> {
            let source = dataset::open(&publisher_path, OpenOptions::default())?;
            let mut frames = Vec::with_capacity(source.len());
            for i in 0..source.len() {
                frames.push(source.read(i)?);
            }
            let mut publisher = FramePublisher::create(&publisher_service, delivery)?;
            publisher.wait_for_subscriber(Duration::from_secs(30))?;
            let mut pacer = ingest::Pacer::new(rate);
            let mut sent = 0u64;
            let mut renumber = Renumber::default();
            for _ in 0..repeat.max(1) {
                for f in &frames {
                    if STOP.load(Ordering::Relaxed) {
                        break;
                    }
                    let mut f = f.clone();
                    renumber.apply(&mut f);
                    pacer.wait(f.timestamp_ns);
                    publisher.publish(&f)?;
                    sent += 1;
                }
                renumber.end_pass();
            }
            publisher.finish(Duration::from_secs(60))?;
            Ok((sent, 0))
        })?;
    if transport_only {
        let sub = planemvs::transport::FrameSubscriber::create(&service, delivery)?;
        let mut us = Vec::new();
        let mut received = 0u64;
        'recv: while !STOP.load(Ordering::Relaxed) {
            for item in sub.wait(Duration::from_millis(100))? {
                match item {
                    planemvs::transport::Received::Frame {
                        send_time_ns,
                        receive_time_ns,
                        ..
                    } => {
                        received += 1;
                        us.push((receive_time_ns - send_time_ns) as f64 * 1e-3);
                    }
                    planemvs::transport::Received::EndOfStream { .. } => {
                        sub.acknowledge_end()?;
                        break 'recv;
                    }
                    planemvs::transport::Received::Malformed(e) => {
                        eprintln!("rejected sample: {e}")
                    }
                }
            }
        }
        drop(pipeline);
        let published = publisher
            .join()
            .map_err(|_| anyhow::anyhow!("publisher thread panicked"))??;
        let p = planemvs::pipeline::stats::percentiles(&us);
        let v = serde_json::json!({"frames_in": published.0, "frames_received": received, "transport_us": {"p50": p.p50, "p95": p.p95, "p99": p.p99}});
        if json {
            println!("{v}");
        } else {
            println!(
                "transport only   {} published, {received} received; send → receive p50 {:.1} µs, p95 {:.1} µs, p99 {:.1} µs",
                published.0, p.p50, p.p95, p.p99
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    let options = SubscribeOptions {
        delivery,
        streams: Some(1),
        max_frames: None,
        stall_report: Duration::from_secs(10),
    };
    let shm = ingest::subscribe(&service, options, &pipeline, &STOP, |_| {});
    let stats = pipeline.finish()?;
    let published = publisher
        .join()
        .map_err(|_| anyhow::anyhow!("publisher thread panicked"))??;
    let shm = shm?;
    if json {
        let v = serde_json::json!({
            "frames_in": published.0,
            "frames_received": shm.received,
            "frames_processed": stats.frames_processed,
            "frames_skipped": stats.frames_skipped + shm.gaps,
            "frames_no_source": stats.frames_no_source,
            "fps": stats.fps,
            "latency_ms": stats.latency_ms,
            "transport_us": stats.transport_us.map(|t| serde_json::json!({"p50": t.p50, "p99": t.p99})),
            "malformed": shm.malformed,
        });
        println!("{v}");
    } else {
        println!(
            "published        {} frames over shared memory ({} received, {} lost or overwritten)",
            published.0, shm.received, shm.gaps
        );
        print_stats(&stats, serde_json::json!({}), false)?;
    }
    Ok(ExitCode::SUCCESS)
}

fn info(args: &SourceArgs, json: bool) -> Result<ExitCode> {
    let source = args.open()?;
    let s = Summary::compute(source.as_ref())?;
    if json {
        let v = serde_json::json!({
            "layout": s.layout, "frames": s.frames, "width": s.width, "height": s.height,
            "fx": s.fx, "fy": s.fy, "cx": s.cx, "cy": s.cy,
            "trajectory_m": s.trajectory_m, "mean_baseline_m": s.mean_baseline_m,
            "depth_coverage": s.depth_coverage,
        });
        println!("{v}");
    } else {
        println!("path             {}", args.path.display());
        println!("layout           {}", s.layout);
        println!(
            "frames           {} ({} skipped while indexing)",
            s.frames, s.skipped
        );
        println!("resolution       {}×{}", s.width, s.height);
        println!(
            "intrinsics       fx {:.3}  fy {:.3}  cx {:.3}  cy {:.3}",
            s.fx, s.fy, s.cx, s.cy
        );
        println!("trajectory       {:.3} m", s.trajectory_m);
        println!(
            "mean baseline    {:.4} m between consecutive frames",
            s.mean_baseline_m
        );
        println!(
            "depth coverage   {:.1} % valid pixels",
            100.0 * s.depth_coverage
        );
        if s.depth_errors > 0 {
            println!(
                "depth errors     {} frames failed to decode",
                s.depth_errors
            );
        }
    }
    for skip in source.skipped() {
        eprintln!("skipped {}: {}", skip.what, skip.reason);
    }
    Ok(ExitCode::SUCCESS)
}

fn convert(
    args: &SourceArgs,
    out: &Path,
    colour: dataset::recording::ColourFormat,
    range: std::ops::Range<usize>,
    name: Option<String>,
) -> Result<ExitCode> {
    let source = args.open()?;
    if out.join(dataset::recording::MANIFEST).exists() {
        bail!(
            "{} already holds a recording; choose a new directory",
            out.display()
        );
    }
    let range = range.start..range.end.min(source.len());
    let name = name.unwrap_or_else(|| {
        format!(
            "converted from {} ({})",
            args.path.display(),
            source.layout()
        )
    });
    let mut writer = RecordingWriter::create(
        out,
        &name,
        source.intrinsics(),
        WriterOptions {
            colour,
            ..WriterOptions::default()
        },
    )?;
    let mut failed = 0usize;
    for i in range {
        let frame = match source.read(i) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("skipping frame index {i}: {e}");
                failed += 1;
                continue;
            }
        };
        let gt = source.ground_truth(i)?;
        writer.write(&frame, gt.as_ref())?;
    }
    if let Some(planes) = source.world_planes() {
        writer.set_world_planes(planes.to_vec());
    }
    let written = writer.frames_written();
    let manifest = writer.finish()?;
    println!(
        "wrote {written} frames to {} ({failed} failed, {} skipped while indexing)",
        manifest.display(),
        source.skipped().len()
    );
    Ok(if failed > 0 {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}
