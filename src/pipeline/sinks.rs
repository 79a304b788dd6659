//! Sinks that are not Rerun: per-frame results over shared memory.

use super::{FrameResult, Sink};
use crate::transport::ResultPublisher;

/// Publishes one JSON document per frame on `planemvs/<name>/results`:
/// `{"frame_id", "timestamp_ns", "sources": [ids], "mvs": {"valid_fraction", "median_depth_m",
/// "total_ms"} | null, "error": string | null}`.
pub struct ResultSink {
    publisher: ResultPublisher,
}

impl ResultSink {
    /// Opens the results service of stream `name`.
    pub fn new(name: &str) -> Result<Self, String> {
        Ok(Self {
            publisher: ResultPublisher::create(name).map_err(|e| e.to_string())?,
        })
    }
}

/// The JSON document of one result.
pub fn result_json(result: &FrameResult) -> serde_json::Value {
    let mvs = result.mvs.as_ref().map(|m| {
        let mut valid: Vec<f32> = m
            .depth
            .as_slice()
            .iter()
            .copied()
            .filter(|d| *d > 0.0)
            .collect();
        valid.sort_by(f32::total_cmp);
        serde_json::json!({
            "valid_fraction": valid.len() as f64 / m.depth.len().max(1) as f64,
            "median_depth_m": valid.get(valid.len() / 2).copied().unwrap_or(0.0),
            "total_ms": m.timings.total_ms,
        })
    });
    serde_json::json!({
        "frame_id": result.frame.id,
        "timestamp_ns": result.frame.timestamp_ns,
        "sources": result.sources.iter().map(|s| s.id).collect::<Vec<_>>(),
        "mvs": mvs,
        "error": result.mvs_error,
    })
}

impl Sink for ResultSink {
    fn name(&self) -> &'static str {
        "results"
    }

    fn consume(&mut self, result: &FrameResult) -> Result<(), String> {
        self.publisher
            .publish(result.frame.id, &result_json(result).to_string())
            .map_err(|e| e.to_string())
    }

    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}
