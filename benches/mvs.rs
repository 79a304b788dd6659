//! Plane MVS speed: one 640×480 target with 2 sources (the real-time budget is 25 ms), the whole
//! stage and the step breakdown. Run with `cargo bench --bench mvs`.

use criterion::{Criterion, criterion_group, criterion_main};
use planemvs::dataset::FrameSource;
use planemvs::mvs::{Matcher, MvsConfig, SweepMatcher};
use planemvs::synth::{SynthConfig, SynthSequence};
use std::hint::black_box;

fn mvs(c: &mut Criterion) {
    let seq = SynthSequence::new(SynthConfig::new(3, 40));
    let frames: Vec<_> = [20usize, 13, 27]
        .iter()
        .map(|&i| seq.read(i).expect("synthetic frame"))
        .collect();
    let matcher = SweepMatcher::new(MvsConfig::default()).expect("default config");
    let sources = [&frames[1], &frames[2]];
    // Warm the feature cache as in a stream, where sources were targets before.
    let out = matcher.estimate(&frames[0], &sources).expect("mvs");
    eprintln!("one run: {:?}", out.timings);
    let mut group = c.benchmark_group("mvs");
    group.bench_function("640x480_2src", |b| {
        b.iter(|| black_box(matcher.estimate(&frames[0], &sources).expect("mvs")))
    });
    group.finish();
    // Step breakdown: mean over repeated runs.
    let runs = 20;
    let mut sum = planemvs::mvs::MvsTimings::default();
    for _ in 0..runs {
        sum.accumulate(&matcher.estimate(&frames[0], &sources).expect("mvs").timings);
    }
    let m = sum.mean_of(runs);
    eprintln!(
        "mean of {runs}: total {:.1} ms = features {:.1} + cost volume {:.1} + aggregation {:.1} + refinement {:.1} + upsampling {:.1}",
        m.total_ms,
        m.features_ms,
        m.cost_volume_ms,
        m.aggregation_ms,
        m.refinement_ms,
        m.upsampling_ms
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = mvs
}
criterion_main!(benches);
