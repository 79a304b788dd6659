//! Sources feeding the pipeline: playback of a recorded sequence (at its recorded rate or as fast
//! as possible) and live frames from shared memory.

use super::{Pipeline, PipelineError};
use crate::dataset::FrameSource;
use crate::frame::PosedFrame;
use crate::transport::{Delivery, FrameSubscriber, Received, TransportError};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Playback speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rate {
    /// Recorded timestamps scaled by this factor (1.0 = real time).
    Factor(f64),
    /// As fast as the consumer takes frames.
    Max,
}

impl std::str::FromStr for Rate {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "max" {
            return Ok(Rate::Max);
        }
        match s.parse::<f64>() {
            Ok(f) if f > 0.0 && f.is_finite() => Ok(Rate::Factor(f)),
            _ => Err(format!(
                "rate must be a positive number or `max`, got `{s}`"
            )),
        }
    }
}

/// Paces frames by their timestamps.
#[derive(Debug)]
pub struct Pacer {
    rate: Rate,
    start: Option<(Instant, i64)>,
}

impl Pacer {
    /// A pacer for `rate`.
    pub fn new(rate: Rate) -> Self {
        Self { rate, start: None }
    }

    /// Sleeps until the frame stamped `timestamp_ns` is due.
    pub fn wait(&mut self, timestamp_ns: i64) {
        let Rate::Factor(f) = self.rate else { return };
        let (t0, ts0) = *self.start.get_or_insert((Instant::now(), timestamp_ns));
        let due = t0 + Duration::from_secs_f64(((timestamp_ns - ts0).max(0) as f64 * 1e-9) / f);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

/// What playback did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PlaybackStats {
    /// Frames pushed.
    pub frames: u64,
    /// Frames that failed to read (each reported on stderr).
    pub read_errors: u64,
    /// Whether playback was interrupted.
    pub interrupted: bool,
}

/// Plays `source[range]` into the pipeline; stops early when `stop` is set.
pub fn play(
    source: &dyn FrameSource,
    range: std::ops::Range<usize>,
    pipeline: &Pipeline,
    rate: Rate,
    stop: &AtomicBool,
    mut progress: impl FnMut(u64),
) -> Result<PlaybackStats, PipelineError> {
    let mut stats = PlaybackStats::default();
    let mut pacer = Pacer::new(rate);
    for i in range {
        if stop.load(Ordering::Relaxed) {
            stats.interrupted = true;
            break;
        }
        match source.read(i) {
            Ok(frame) => {
                pacer.wait(frame.timestamp_ns);
                pipeline.push(Arc::new(frame), Instant::now(), None)?;
                stats.frames += 1;
                progress(stats.frames);
            }
            Err(e) => {
                eprintln!("frame index {i}: {e}");
                stats.read_errors += 1;
            }
        }
    }
    Ok(stats)
}

/// What a shared-memory subscription saw.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ShmStats {
    /// Valid frames received.
    pub received: u64,
    /// Samples rejected by validation (bad header, sizes, NaN pose, …).
    pub malformed: u64,
    /// Frames missing from the id sequence (overwritten by the real-time overflow policy, or lost).
    pub gaps: u64,
    /// Out-of-order frames dropped (timestamps must not decrease).
    pub out_of_order: u64,
    /// End-of-stream markers seen (one per publisher run).
    pub streams_ended: u64,
}

/// Options of [`subscribe`].
#[derive(Debug, Clone, Copy)]
pub struct SubscribeOptions {
    /// Delivery policy (must match the publisher's).
    pub delivery: Delivery,
    /// Stop after this many end-of-stream markers (`None` = run until `stop`).
    pub streams: Option<u64>,
    /// Stop after this many frames.
    pub max_frames: Option<u64>,
    /// Report a silent publisher after this long (the loop keeps waiting).
    pub stall_report: Duration,
}

/// Receives frames from stream `name` into the pipeline until `stop`, `streams` end-of-stream
/// markers or `max_frames`. Malformed samples are reported, counted and skipped.
pub fn subscribe(
    name: &str,
    options: SubscribeOptions,
    pipeline: &Pipeline,
    stop: &AtomicBool,
    mut progress: impl FnMut(&ShmStats),
) -> Result<ShmStats, TransportError> {
    let subscriber = FrameSubscriber::create(name, options.delivery)?;
    let mut stats = ShmStats::default();
    let mut last: Option<(u64, i64)> = None;
    let mut last_activity = Instant::now();
    let mut reported_stall = false;
    'outer: while !stop.load(Ordering::Relaxed) {
        let batch = subscriber.wait(Duration::from_millis(100))?;
        if batch.is_empty() {
            if !reported_stall && last_activity.elapsed() > options.stall_report {
                eprintln!(
                    "no frame on `{name}` for {:?}; still waiting",
                    options.stall_report
                );
                reported_stall = true;
            }
            continue;
        }
        last_activity = Instant::now();
        reported_stall = false;
        for item in batch {
            match item {
                Received::Frame {
                    frame,
                    send_time_ns,
                    receive_time_ns,
                } => {
                    let frame: PosedFrame = *frame;
                    if let Some((id, ts)) = last {
                        if frame.timestamp_ns < ts {
                            stats.out_of_order += 1;
                            eprintln!("frame {}: timestamp goes backwards; dropped", frame.id);
                            continue;
                        }
                        if frame.id > id + 1 {
                            stats.gaps += frame.id - id - 1;
                        }
                    }
                    last = Some((frame.id, frame.timestamp_ns));
                    stats.received += 1;
                    let transport_us = (receive_time_ns - send_time_ns) as f64 * 1e-3;
                    if pipeline
                        .push(Arc::new(frame), Instant::now(), Some(transport_us))
                        .is_err()
                    {
                        break 'outer;
                    }
                    progress(&stats);
                    if options.max_frames.is_some_and(|m| stats.received >= m) {
                        break 'outer;
                    }
                }
                Received::Malformed(e) => {
                    stats.malformed += 1;
                    eprintln!("rejected sample: {e}");
                }
                Received::EndOfStream { last_id } => {
                    stats.streams_ended += 1;
                    // Frames overwritten at the very end show only here.
                    if let Some((id, _)) = last
                        && last_id > id
                    {
                        stats.gaps += last_id - id;
                    }
                    // A new publisher run restarts ids and timestamps.
                    last = None;
                    subscriber.acknowledge_end()?;
                    subscriber.announce()?;
                    if options.streams.is_some_and(|n| stats.streams_ended >= n) {
                        break 'outer;
                    }
                }
            }
        }
    }
    Ok(stats)
}
