//! Detection + reconstruction speed on one 640×480 synthetic frame (budget 10 ms).
//! Run with `cargo bench --bench detect`.

use criterion::{Criterion, criterion_group, criterion_main};
use planemvs::dataset::FrameSource;
use planemvs::detect::{Detector, RegionDetector};
use planemvs::mvs::{Matcher, MvsConfig, SweepMatcher};
use planemvs::reconstruct::{ReconstructConfig, reconstruct};
use planemvs::synth::{SynthConfig, SynthSequence};
use std::hint::black_box;

fn detect(c: &mut Criterion) {
    let seq = SynthSequence::new(SynthConfig::new(5, 40));
    let frames: Vec<_> = [20usize, 12, 28]
        .iter()
        .map(|&i| seq.read(i).expect("synthetic frame"))
        .collect();
    let mvs = SweepMatcher::new(MvsConfig::default())
        .expect("config")
        .estimate(&frames[0], &[&frames[1], &frames[2]])
        .expect("mvs");
    let detector = RegionDetector::default();
    let config = ReconstructConfig::default();
    let mut group = c.benchmark_group("detect");
    group.bench_function("detect_640x480", |b| {
        b.iter(|| black_box(detector.detect(&frames[0])))
    });
    let det = detector.detect(&frames[0]);
    group.bench_function("reconstruct_640x480", |b| {
        b.iter(|| black_box(reconstruct(&frames[0], &det, &mvs, &config)))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = detect
}
criterion_main!(benches);
