//! The streaming pipeline: one thread per stage, bounded crossbeam channels between them.
//!
//! ```text
//! push() ──► select ──► plane MVS ──► sinks (Rerun, results, stats)
//!            (keyframe   (matcher,
//!             buffer)     rayon inside)
//! ```
//! Plane detection and reconstruction are not wired into the stream yet and fusion has not landed;
//! the pipeline reports the stages it runs in [`RunStats::stages`] and the others in
//! [`RunStats::stages_not_run`].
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

use crate::frame::PosedFrame;
use crate::mvs::{Matcher, MvsConfig, MvsOutput, SweepMatcher};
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
    /// Stage timestamps.
    pub trace: FrameTrace,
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
    /// Stages of the design this pipeline does not run yet (detection and reconstruction exist as
    /// library stages and in `eval --stage final`, but are not wired into the stream; fusion has not
    /// landed).
    pub stages_not_run: Vec<&'static str>,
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

/// A running pipeline. Dropping it without [`Pipeline::finish`] still shuts it down (joins).
#[must_use = "the pipeline runs until finish() (or drop) drains and joins it"]
pub struct Pipeline {
    input: Option<Sender<Input>>,
    handles: Vec<(&'static str, JoinHandle<()>)>,
    counters: Arc<Counters>,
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
            for input in input_rx {
                let sources = buffer.select_and_push(Arc::clone(&input.frame));
                let trace = FrameTrace {
                    ingest: input.ingest,
                    selected: Instant::now(),
                    mvs_start: None,
                    mvs_end: None,
                    transport_us: input.transport_us,
                };
                if sources.is_empty() {
                    c.no_source.fetch_add(1, Ordering::Relaxed);
                    let result = FrameResult {
                        frame: input.frame,
                        sources,
                        mvs: None,
                        mvs_error: Some("no source view under the baseline rule".into()),
                        trace,
                    };
                    if results_for_select.send(result).is_err() {
                        break;
                    }
                    continue;
                }
                let job = Job {
                    frame: input.frame,
                    sources,
                    trace,
                };
                match mode {
                    Mode::Lossless => {
                        if job_tx.send(job).is_err() {
                            break;
                        }
                    }
                    Mode::Realtime => match job_tx.try_send(job) {
                        Ok(()) => {}
                        // MVS is stalled with a full queue: this frame is skipped (the queue keeps
                        // newer-than-processed frames and MVS itself drains to the newest).
                        Err(TrySendError::Full(_)) => {
                            c.skipped.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(TrySendError::Disconnected(_)) => break,
                    },
                }
            }
        })?);

        // --- plane MVS ---
        let c = Arc::clone(&counters);
        handles.push(spawn("mvs", move || {
            while let Ok(mut job) = job_rx.recv() {
                if mode == Mode::Realtime {
                    // Latest wins: drain the queue, keep the newest, count the rest.
                    while let Ok(newer) = job_rx.try_recv() {
                        c.skipped.fetch_add(1, Ordering::Relaxed);
                        job = newer;
                    }
                }
                let mut trace = job.trace;
                trace.mvs_start = Some(Instant::now());
                let refs: Vec<&PosedFrame> = job.sources.iter().map(|s| s.as_ref()).collect();
                let (mvs, mvs_error) = match matcher.estimate(&job.frame, &refs) {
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
                let result = FrameResult {
                    frame: job.frame,
                    sources: job.sources,
                    mvs,
                    mvs_error,
                    trace,
                };
                if result_tx.send(result).is_err() {
                    break;
                }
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
                        log.record("sinks", ms(b, done));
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
    pub fn finish(mut self) -> Result<RunStats, PipelineError> {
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
        Ok(RunStats {
            stages: vec!["ingest", "select", "mvs", "sinks"],
            stages_not_run: vec!["detect", "reconstruct", "fuse"],
            frames_in: c.frames_in.load(Ordering::Relaxed),
            frames_processed: processed,
            frames_skipped: c.skipped.load(Ordering::Relaxed),
            frames_no_source: c.no_source.load(Ordering::Relaxed),
            frames_failed: c.mvs_failed.load(Ordering::Relaxed),
            sink_errors: c.sink_errors.load(Ordering::Relaxed),
            fps: if wall_s > 0.0 {
                processed as f64 / wall_s
            } else {
                0.0
            },
            latency_ms,
            transport_us,
            wall_s,
        })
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
