//! All integration tests, built into one binary so the crate is linked once.

/// Shared fixtures: temporary directories and small images.
mod util;

/// The `planemvs` command line, run as a real process.
mod cli;
/// Every external layout on small fixture directories the tests write, malformed files included.
mod datasets;
/// The fused global plane map of a long synthetic sequence.
mod map;
/// Plane MVS on synthetic views with exact ground truth.
mod mvs;
/// The streaming pipeline in-process, and its Rerun output.
mod pipeline;
/// Reconstruction over a stream: floor contact and wall directions against single frames.
mod reconstruct;
/// The project's recording layout: writer → reader round trip.
mod recording;
/// Shared memory across processes: lossless delivery, real-time drops, malformed input, restarts.
mod shm;
/// Synthetic scenes: exact geometry, determinism, layout round trip.
mod synth;
