//! The streaming pipeline: one thread per stage, bounded crossbeam channels between them.
//!
//! ```text
//! push() ──► select ──► plane MVS ────────┬──► reconstruct ──► fuse ──► sinks
//!            (keyframe   (matcher, rayon)  │    (soft pooling,   (global   (Rerun, results,
//!             buffer)         │            │     stitched depth)  map)      export, stats)
//!                             └──► detect ─┘
//! ```
//! The MVS thread hands each frame it takes to the detection thread before it starts matching, so
//! detection and plane MVS of one frame run at the same time; reconstruction joins the two (both
//! arrive in frame order, one of each per frame). Frames without a source view go straight to the
//! sinks.
//!
//! # Real-time policy
//! In [`Mode::Realtime`] the expensive stage (plane MVS) drains its input and keeps the newest job
//! (latest wins); every skipped frame is counted, and a frame is never half-processed. In
//! [`Mode::Lossless`] every frame is processed and a full queue blocks the producer.
//!
//! # Shutdown
//! [`Pipeline::finish`] drops the input sender; each stage ends when its input disconnects, so
//! everything queued is processed and every sink is flushed before `finish` returns. A stage that
//! panics is reported as [`PipelineError::StagePanicked`] and the others still drain.

pub mod ingest;
pub mod sinks;
pub mod stats;

use crate::detect::{Detections, Detector, RegionConfig, RegionDetector};
use crate::frame::PosedFrame;
use crate::fusion::{FusionConfig, MapEvent, ObserveConfig, PlaneMap, PlaneSnapshot};
use crate::geometry::WorldPlane;
use crate::mvs::{Matcher, MvsConfig, MvsOutput, SweepMatcher};
use crate::reconstruct::{ReconstructConfig, Reconstruction, Reconstructor};
use crate::select::{KeyframeBuffer, SelectConfig};
use crossbeam_channel::{Sender, TrySendError, bounded};
use serde::Serialize;
use stats::{LatencyLog, Percentiles};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Instant;

/// Frame-drop policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Latest wins at the expensive stages; skips are counted.
    Realtime,
    /// Every frame is processed.
    Lossless,
}

/// Pipeline settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct PipelineConfig {
    /// Drop policy.
    pub mode: Mode,
    /// Source selection.
    pub select: SelectConfig,
    /// Plane MVS.
    pub mvs: MvsConfig,
    /// Plane detection.
    pub detect: RegionConfig,
    /// Reconstruction.
    pub reconstruct: ReconstructConfig,
    /// Observations for the map.
    pub observe: ObserveConfig,
    /// The global plane map.
    pub fusion: FusionConfig,
    /// Capacity of each inter-stage channel.
    pub queue: usize,
}

impl PipelineConfig {
    /// Live streams: latest wins, short queues.
    pub fn realtime() -> Self {
        Self {
            mode: Mode::Realtime,
            select: SelectConfig::default(),
            mvs: MvsConfig::default(),
            detect: RegionConfig::default(),
            reconstruct: ReconstructConfig::default(),
            observe: ObserveConfig::default(),
            fusion: FusionConfig::default(),
            queue: 4,
        }
    }

    /// Benchmarks and evaluation: every frame.
    pub fn lossless() -> Self {
        Self {
            mode: Mode::Lossless,
            queue: 8,
            ..Self::realtime()
        }
    }
}

/// Errors of the pipeline.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A stage thread could not be started.
    #[error("could not start stage `{stage}`: {source}")]
    Spawn {
        /// Stage name.
        stage: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// A stage thread panicked.
    #[error("stage `{stage}` panicked")]
    StagePanicked {
        /// Stage name.
        stage: &'static str,
    },
    /// The MVS settings are invalid.
    #[error(transparent)]
    Mvs(#[from] crate::mvs::MvsError),
    /// The pipeline has shut down.
    #[error("the pipeline has stopped accepting frames")]
    Closed,
}

/// When a frame passed each stage boundary.
#[derive(Debug, Clone, Copy)]
pub struct FrameTrace {
    /// Entered the pipeline (received from the source).
    pub ingest: Instant,
    /// Sources chosen.
    pub selected: Instant,
    /// MVS started (after any queue wait).
    pub mvs_start: Option<Instant>,
    /// MVS done.
    pub mvs_end: Option<Instant>,
    /// Detection started and ended (on its own thread, concurrently with MVS).
    pub detect: Option<(Instant, Instant)>,
    /// Reconstruction done.
    pub reconstruct_end: Option<Instant>,
    /// Fusion into the map done.
    pub fuse_end: Option<Instant>,
    /// Shared-memory hand-off, µs (send → receive), when the frame came over iceoryx2.
    pub transport_us: Option<f64>,
}

/// Everything the pipeline knows about one frame when it reaches the sinks.
#[derive(Debug, Clone)]
pub struct FrameResult {
    /// The frame.
    pub frame: Arc<PosedFrame>,
    /// Source frames chosen (empty = no source; no MVS ran).
    pub sources: Vec<Arc<PosedFrame>>,
    /// Plane MVS output.
    pub mvs: Option<MvsOutput>,
    /// Why MVS did not run or failed, if it did not.
    pub mvs_error: Option<String>,
    /// Plane instance candidates of the detector.
    pub detections: Option<Detections>,
    /// Planes, stitched depth (when MVS and detection both ran).
    pub reconstruction: Option<Reconstruction>,
    /// What this frame changed in the global map.
    pub map: Option<MapUpdate>,
    /// Stage timestamps.
    pub trace: FrameTrace,
}

/// What one frame changed in the global plane map.
#[derive(Debug, Clone, Default)]
pub struct MapUpdate {
    /// Events, in order.
    pub events: Vec<MapEvent>,
    /// Fresh snapshots of the confirmed planes this frame added or updated (polygon and mesh
    /// included), by id.
    pub planes: Vec<PlaneSnapshot>,
    /// Observations this frame contributed.
    pub observations: usize,
    /// Confirmed planes in the map after this frame.
    pub confirmed: usize,
    /// Tentative planes after this frame.
    pub tentative: usize,
}

/// Map statistics of a run.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct MapStats {
    /// Confirmed planes at the end.
    pub confirmed: usize,
    /// Tentative planes at the end.
    pub tentative: usize,
    /// `Added` events.
    pub added: u64,
    /// `Merged` events.
    pub merged: u64,
    /// `Removed` events.
    pub removed: u64,
    /// Observations fused.
    pub observations: u64,
}

/// Where results go (Rerun, shared memory, files, tests). Runs on the sink thread.
pub trait Sink: Send {
    /// Short name for logs.
    fn name(&self) -> &'static str;
    /// Consumes one result; an error is reported and counted, and the sink keeps receiving.
    fn consume(&mut self, result: &FrameResult) -> Result<(), String>;
    /// Flushes at the end of the run.
    fn finish(&mut self) -> Result<(), String>;
}

/// Counters shared by the stages.
#[derive(Debug, Default)]
struct Counters {
    frames_in: AtomicU64,
    no_source: AtomicU64,
    skipped: AtomicU64,
    mvs_failed: AtomicU64,
    processed: AtomicU64,
    sink_errors: AtomicU64,
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct RunStats {
    /// Stages that ran.
    pub stages: Vec<&'static str>,
    /// Frames pushed in.
    pub frames_in: u64,
    /// Frames that went through plane MVS.
    pub frames_processed: u64,
    /// Frames skipped by the real-time policy.
    pub frames_skipped: u64,
    /// Frames without a source view (no MVS possible).
    pub frames_no_source: u64,
    /// Frames whose MVS failed.
    pub frames_failed: u64,
    /// Sink errors.
    pub sink_errors: u64,
    /// The global map.
    pub map: MapStats,
    /// Processed frames per second of wall time.
    pub fps: f64,
    /// Latency percentiles per stage, ms (`end_to_end` = ingest → sinks done).
    pub latency_ms: BTreeMap<String, Percentiles>,
    /// Shared-memory hand-off percentiles, µs (only when frames came over iceoryx2).
    pub transport_us: Option<Percentiles>,
    /// Wall time of the run, s.
    pub wall_s: f64,
}

struct Input {
    frame: Arc<PosedFrame>,
    ingest: Instant,
    transport_us: Option<f64>,
}

struct Job {
    frame: Arc<PosedFrame>,
    sources: Vec<Arc<PosedFrame>>,
    trace: FrameTrace,
}

struct Reconstructed {
    frame: Arc<PosedFrame>,
    sources: Vec<Arc<PosedFrame>>,
    mvs: Option<MvsOutput>,
    mvs_error: Option<String>,
    /// The frame was handed to the detection thread (one detection result will follow).
    detecting: bool,
    detections: Option<Detections>,
    reconstruction: Option<Reconstruction>,
    trace: FrameTrace,
}

/// A running pipeline. Dropping it without [`Pipeline::finish`] still shuts it down (joins).
#[must_use = "the pipeline runs until finish() (or drop) drains and joins it"]
pub struct Pipeline {
    input: Option<Sender<Input>>,
    handles: Vec<(&'static str, JoinHandle<()>)>,
    counters: Arc<Counters>,
    map: Arc<std::sync::Mutex<Option<(PlaneMap, MapStats)>>>,
    latency: Arc<std::sync::Mutex<LatencyLog>>,
    started: Instant,
    mode: Mode,
}

fn spawn<F: FnOnce() + Send + 'static>(
    stage: &'static str,
    f: F,
) -> Result<(&'static str, JoinHandle<()>), PipelineError> {
    std::thread::Builder::new()
        .name(format!("planemvs-{stage}"))
        .spawn(f)
        .map(|h| (stage, h))
        .map_err(|source| PipelineError::Spawn { stage, source })
}

fn ms(a: Instant, b: Instant) -> f64 {
    b.saturating_duration_since(a).as_secs_f64() * 1e3
}

impl Pipeline {
    /// Starts the stage threads.
    pub fn start(config: PipelineConfig, sinks: Vec<Box<dyn Sink>>) -> Result<Self, PipelineError> {
        let matcher = SweepMatcher::new(config.mvs)?;
        let counters = Arc::new(Counters::default());
        let latency = Arc::new(std::sync::Mutex::new(LatencyLog::default()));
        let q = config.queue.max(1);
        let (input_tx, input_rx) = bounded::<Input>(q);
        let (job_tx, job_rx) = bounded::<Job>(q);
        let (result_tx, result_rx) = bounded::<FrameResult>(q);
        let mut handles = Vec::new();

        // --- select ---
        let c = Arc::clone(&counters);
        let results_for_select = result_tx.clone();
        let mode = config.mode;
        let select_config = config.select;
        handles.push(spawn("select", move || {
            let mut buffer = KeyframeBuffer::new(select_config);
            // The ingest times of the frames still waiting for their lookahead, oldest first.
            let mut waiting: std::collections::VecDeque<(Instant, Option<f64>)> =
                std::collections::VecDeque::new();
            // Hands one selected target on; false once the stages downstream are gone.
            let hand_on = |(frame, sources): (Arc<PosedFrame>, Vec<Arc<PosedFrame>>),
                           (ingest, transport_us): (Instant, Option<f64>)|
             -> bool {
                let trace = FrameTrace {
                    ingest,
                    selected: Instant::now(),
                    mvs_start: None,
                    mvs_end: None,
                    detect: None,
                    reconstruct_end: None,
                    fuse_end: None,
                    transport_us,
                };
                if sources.is_empty() {
                    c.no_source.fetch_add(1, Ordering::Relaxed);
                    let result = FrameResult {
                        frame,
                        sources,
                        mvs: None,
                        mvs_error: Some("no source view under the baseline rule".into()),
                        detections: None,
                        reconstruction: None,
                        map: None,
                        trace,
                    };
                    return results_for_select.send(result).is_ok();
                }
                let job = Job {
                    frame,
                    sources,
                    trace,
                };
                match mode {
                    Mode::Lossless => job_tx.send(job).is_ok(),
                    Mode::Realtime => match job_tx.try_send(job) {
                        Ok(()) => true,
                        // MVS is stalled with a full queue: this frame is skipped (the queue keeps
                        // newer-than-processed frames and MVS itself drains to the newest).
                        Err(TrySendError::Full(_)) => {
                            c.skipped.fetch_add(1, Ordering::Relaxed);
                            true
                        }
                        Err(TrySendError::Disconnected(_)) => false,
                    },
                }
            };
            for input in input_rx {
                waiting.push_back((input.ingest, input.transport_us));
                if let Some(selected) = buffer.push(input.frame)
                    && let Some(times) = waiting.pop_front()
                    && !hand_on(selected, times)
                {
                    return;
                }
            }
            // The end of the stream: the targets still waiting for their lookahead go on with
            // the frames that came.
            for (selected, times) in buffer.finish().into_iter().zip(waiting) {
                if !hand_on(selected, times) {
                    return;
                }
            }
        })?);

        // The world planes of the last reconstructed frame, which plane MVS sweeps as priors
        // (`MvsConfig::plane_priors`): written by reconstruction, read by plane MVS when it starts
        // a frame.
        let priors: Arc<std::sync::Mutex<Vec<WorldPlane>>> = Arc::default();
        let max_priors = config.mvs.plane_priors;

        // --- plane MVS (and the hand-off to detection) ---
        let c = Arc::clone(&counters);
        let priors_for_mvs = Arc::clone(&priors);
        let (detect_tx, detect_rx) = bounded::<Arc<PosedFrame>>(q);
        let (mvs_tx, mvs_rx) = bounded::<Reconstructed>(q);
        handles.push(spawn("mvs", move || {
            while let Ok(mut job) = job_rx.recv() {
                if mode == Mode::Realtime {
                    // Latest wins: drain the queue, keep the newest, count the rest.
                    while let Ok(newer) = job_rx.try_recv() {
                        c.skipped.fetch_add(1, Ordering::Relaxed);
                        job = newer;
                    }
                }
                // Detection of this frame starts now, on its own thread.
                let detecting = detect_tx.send(Arc::clone(&job.frame)).is_ok();
                let mut trace = job.trace;
                trace.mvs_start = Some(Instant::now());
                let refs: Vec<&PosedFrame> = job.sources.iter().map(|s| s.as_ref()).collect();
                let latest = if max_priors > 0 {
                    priors_for_mvs.lock().map(|p| p.clone()).unwrap_or_default()
                } else {
                    Vec::new()
                };
                let (mvs, mvs_error) =
                    match matcher.estimate_with_priors(&job.frame, &refs, &latest) {
                        Ok(out) => {
                            c.processed.fetch_add(1, Ordering::Relaxed);
                            (Some(out), None)
                        }
                        Err(e) => {
                            c.mvs_failed.fetch_add(1, Ordering::Relaxed);
                            (None, Some(e.to_string()))
                        }
                    };
                trace.mvs_end = Some(Instant::now());
                let out = Reconstructed {
                    frame: job.frame,
                    sources: job.sources,
                    mvs,
                    mvs_error,
                    detecting,
                    detections: None,
                    reconstruction: None,
                    trace,
                };
                if mvs_tx.send(out).is_err() {
                    break;
                }
            }
        })?);

        // --- plane detection ---
        let (detected_tx, detected_rx) = bounded::<(Detections, Instant, Instant)>(q);
        let detector = RegionDetector {
            config: config.detect,
        };
        handles.push(spawn("detect", move || {
            for frame in detect_rx {
                let t0 = Instant::now();
                let det = detector.detect(&frame);
                if detected_tx.send((det, t0, Instant::now())).is_err() {
                    break;
                }
            }
        })?);

        // --- reconstruction: joins MVS and detection of the same frame ---
        let (recon_tx, recon_rx) = bounded::<Reconstructed>(q);
        let mut reconstructor = Reconstructor::new(config.reconstruct);
        handles.push(spawn("reconstruct", move || {
            for mut item in mvs_rx {
                // One detection per frame handed to the detector, in the same order.
                let det = if item.detecting {
                    match detected_rx.recv() {
                        Ok((det, t0, t1)) if det.frame_id == item.frame.id => {
                            item.trace.detect = Some((t0, t1));
                            Some(det)
                        }
                        Ok((det, _, _)) => {
                            eprintln!(
                                "reconstruct: detection for frame {} arrived for frame {}",
                                det.frame_id, item.frame.id
                            );
                            None
                        }
                        Err(_) => None,
                    }
                } else {
                    None
                };
                if let (Some(mvs), Some(det)) = (&item.mvs, &det) {
                    let rec = reconstructor.reconstruct(&item.frame, det, mvs);
                    if max_priors > 0
                        && let Ok(mut p) = priors.lock()
                    {
                        *p = rec.world_planes();
                    }
                    item.reconstruction = Some(rec);
                    item.trace.reconstruct_end = Some(Instant::now());
                }
                item.detections = det;
                if recon_tx.send(item).is_err() {
                    break;
                }
            }
        })?);

        // --- fusion into the global map ---
        let map_slot = Arc::new(std::sync::Mutex::new(None));
        let map_out = Arc::clone(&map_slot);
        let (observe_config, fusion_config) = (config.observe, config.fusion);
        handles.push(spawn("fuse", move || {
            let mut map = PlaneMap::new(fusion_config);
            let mut stats = MapStats::default();
            for item in recon_rx {
                let mut trace = item.trace;
                let inputs = item.reconstruction.as_ref().zip(item.mvs.as_ref());
                let update = inputs.map(|(rec, mvs)| {
                    let outcome = map.fuse_frame(&item.frame, rec, &mvs.depth, &observe_config);
                    stats.observations += outcome.observations as u64;
                    for e in &outcome.events {
                        match e {
                            MapEvent::Added { .. } => stats.added += 1,
                            MapEvent::Merged { .. } => stats.merged += 1,
                            MapEvent::Removed { .. } => stats.removed += 1,
                            MapEvent::Updated { .. } => {}
                        }
                    }
                    let planes = outcome
                        .touched
                        .iter()
                        .filter_map(|id| map.get(*id))
                        .filter(|p| p.confirmed)
                        .map(|p| map.snapshot(p))
                        .collect();
                    let confirmed = map.confirmed_len();
                    trace.fuse_end = Some(Instant::now());
                    MapUpdate {
                        events: outcome.events,
                        planes,
                        observations: outcome.observations,
                        confirmed,
                        tentative: map.len() - confirmed,
                    }
                });
                let result = FrameResult {
                    frame: item.frame,
                    sources: item.sources,
                    mvs: item.mvs,
                    mvs_error: item.mvs_error,
                    detections: item.detections,
                    reconstruction: item.reconstruction,
                    map: update,
                    trace,
                };
                if result_tx.send(result).is_err() {
                    break;
                }
            }
            stats.confirmed = map.confirmed_len();
            stats.tentative = map.len() - stats.confirmed;
            if let Ok(mut slot) = map_out.lock() {
                *slot = Some((map, stats));
            }
        })?);

        // --- sinks ---
        let c = Arc::clone(&counters);
        let lat = Arc::clone(&latency);
        let mut sinks = sinks;
        handles.push(spawn("sinks", move || {
            for result in result_rx {
                for sink in sinks.iter_mut() {
                    if let Err(e) = sink.consume(&result) {
                        c.sink_errors.fetch_add(1, Ordering::Relaxed);
                        eprintln!("sink {}: frame {}: {e}", sink.name(), result.frame.id);
                    }
                }
                let done = Instant::now();
                if let Ok(mut log) = lat.lock() {
                    let t = &result.trace;
                    if let (Some(a), Some(b)) = (t.mvs_start, t.mvs_end) {
                        log.record("select", ms(t.ingest, t.selected));
                        log.record("mvs_queue", ms(t.selected, a));
                        log.record("mvs", ms(a, b));
                        if let Some((d0, d1)) = t.detect {
                            log.record("detect", ms(d0, d1));
                            if let Some(r) = t.reconstruct_end {
                                // Reconstruction starts when both MVS and detection are done.
                                log.record("reconstruct", ms(b.max(d1), r));
                                if let Some(f) = t.fuse_end {
                                    log.record("fuse", ms(r, f));
                                }
                            }
                        }
                        let last = t.fuse_end.or(t.reconstruct_end).unwrap_or(b);
                        log.record("sinks", ms(last, done));
                        log.record("end_to_end", ms(t.ingest, done));
                        if let Some(us) = t.transport_us {
                            log.record("transport_us", us);
                        }
                    }
                }
            }
            for sink in sinks.iter_mut() {
                if let Err(e) = sink.finish() {
                    c.sink_errors.fetch_add(1, Ordering::Relaxed);
                    eprintln!("sink {}: flush: {e}", sink.name());
                }
            }
        })?);

        Ok(Self {
            input: Some(input_tx),
            handles,
            counters,
            map: map_slot,
            latency,
            started: Instant::now(),
            mode: config.mode,
        })
    }

    /// Feeds one frame (received at `ingest`; `transport_us` when it came over shared memory).
    /// Lossless mode blocks while the pipeline is full; real-time mode never blocks: a frame that
    /// finds the entrance full is skipped and counted.
    pub fn push(
        &self,
        frame: Arc<PosedFrame>,
        ingest: Instant,
        transport_us: Option<f64>,
    ) -> Result<(), PipelineError> {
        let input = self.input.as_ref().ok_or(PipelineError::Closed)?;
        self.counters.frames_in.fetch_add(1, Ordering::Relaxed);
        let item = Input {
            frame,
            ingest,
            transport_us,
        };
        match self.mode {
            Mode::Lossless => input.send(item).map_err(|_| PipelineError::Closed),
            Mode::Realtime => match input.try_send(item) {
                Ok(()) => Ok(()),
                Err(TrySendError::Full(_)) => {
                    self.counters.skipped.fetch_add(1, Ordering::Relaxed);
                    Ok(())
                }
                Err(TrySendError::Disconnected(_)) => Err(PipelineError::Closed),
            },
        }
    }

    /// Frames pushed so far.
    pub fn frames_in(&self) -> u64 {
        self.counters.frames_in.load(Ordering::Relaxed)
    }

    /// Stops accepting frames, drains every stage, flushes the sinks and returns the statistics.
    pub fn finish(self) -> Result<RunStats, PipelineError> {
        self.finish_with_map().map(|(stats, _)| stats)
    }

    /// As [`Pipeline::finish`], and hands over the final global plane map.
    pub fn finish_with_map(mut self) -> Result<(RunStats, PlaneMap), PipelineError> {
        self.input = None;
        let mut panicked = None;
        for (stage, h) in self.handles.drain(..) {
            if h.join().is_err() {
                panicked = Some(stage);
            }
        }
        if let Some(stage) = panicked {
            return Err(PipelineError::StagePanicked { stage });
        }
        let wall_s = self.started.elapsed().as_secs_f64();
        let c = &self.counters;
        let log = self.latency.lock().map(|l| l.clone()).unwrap_or_default();
        let mut latency_ms = log.summary();
        let transport_us = latency_ms.remove("transport_us");
        let processed = c.processed.load(Ordering::Relaxed);
        let (map, map_stats) = self
            .map
            .lock()
            .ok()
            .and_then(|mut slot| slot.take())
            .ok_or(PipelineError::StagePanicked { stage: "fuse" })?;
        let stats = RunStats {
            stages: vec![
                "ingest",
                "select",
                "mvs",
                "detect",
                "reconstruct",
                "fuse",
                "sinks",
            ],
            frames_in: c.frames_in.load(Ordering::Relaxed),
            frames_processed: processed,
            frames_skipped: c.skipped.load(Ordering::Relaxed),
            frames_no_source: c.no_source.load(Ordering::Relaxed),
            frames_failed: c.mvs_failed.load(Ordering::Relaxed),
            sink_errors: c.sink_errors.load(Ordering::Relaxed),
            map: map_stats,
            fps: if wall_s > 0.0 {
                processed as f64 / wall_s
            } else {
                0.0
            },
            latency_ms,
            transport_us,
            wall_s,
        };
        Ok((stats, map))
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        self.input = None;
        for (_, h) in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}
