//! Per-stage latency samples and their percentiles.

use serde::Serialize;
use std::collections::BTreeMap;

/// p50 / p95 / p99 of a latency series, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// 99th percentile.
    pub p99: f64,
}

/// Nearest-rank percentile of sorted values (`q` in [0, 1]).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// Percentiles of unsorted samples.
pub fn percentiles(samples: &[f64]) -> Percentiles {
    let mut v = samples.to_vec();
    v.sort_by(f64::total_cmp);
    Percentiles {
        p50: percentile(&v, 0.50),
        p95: percentile(&v, 0.95),
        p99: percentile(&v, 0.99),
    }
}

/// Latency samples by stage name (ms), in name order.
#[derive(Debug, Clone, Default)]
pub struct LatencyLog {
    stages: BTreeMap<String, Vec<f64>>,
}

impl LatencyLog {
    /// Records one sample.
    pub fn record(&mut self, stage: &str, ms: f64) {
        self.stages.entry(stage.to_string()).or_default().push(ms);
    }

    /// Percentiles per stage.
    pub fn summary(&self) -> BTreeMap<String, Percentiles> {
        self.stages
            .iter()
            .map(|(k, v)| (k.clone(), percentiles(v)))
            .collect()
    }

    /// Samples of one stage.
    pub fn samples(&self, stage: &str) -> &[f64] {
        self.stages.get(stage).map_or(&[], |v| v.as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles_by_hand() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        let p = percentiles(&v);
        assert_eq!((p.p50, p.p95, p.p99), (50.0, 95.0, 99.0));
        assert_eq!(percentiles(&[3.0]).p99, 3.0);
        assert_eq!(percentiles(&[]).p50, 0.0);
    }
}
