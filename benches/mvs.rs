//! Plane MVS speed: one 640×480 target with 2 sources (the real-time budget is 25 ms), the whole
//! stage and the step breakdown, then the same target with 3 and 4 sources (the accuracy/speed
//! curve: more sources are more accurate), and with 3 sources and 16 plane priors. Run with
//! `cargo bench --bench mvs`.

use criterion::{Criterion, criterion_group, criterion_main};
use planemvs::dataset::FrameSource;
use planemvs::mvs::{Matcher, MvsConfig, SweepMatcher};
use planemvs::select::{SelectConfig, select_sources};
use planemvs::synth::{SynthConfig, SynthSequence};
use std::hint::black_box;

fn mvs(c: &mut Criterion) {
    let seq = SynthSequence::new(SynthConfig::new(3, 40));
    let target = 20usize;
    // Sources as the evaluation picks them (the paper's baseline rule), best first.
    let metas: Vec<_> = (0..seq.len())
        .map(|i| seq.meta(i).expect("synthetic meta"))
        .collect();
    let select = SelectConfig {
        max_sources: 4,
        ..SelectConfig::default()
    };
    let chosen = select_sources(&select, &seq.intrinsics(), &metas, target);
    assert_eq!(chosen.len(), 4, "the bench scene has four sources");
    let frames: Vec<_> = std::iter::once(target)
        .chain(chosen)
        .map(|i| seq.read(i).expect("synthetic frame"))
        .collect();
    let matcher = SweepMatcher::new(MvsConfig::default()).expect("default config");
    let sources = [&frames[1], &frames[2]];
    // Warm the feature cache as in a stream, where sources were targets before.
    for n in 2..=4 {
        let all: Vec<_> = frames[1..=n].iter().collect();
        let out = matcher.estimate(&frames[0], &all).expect("mvs");
        eprintln!("one run, {n} sources: {:?}", out.timings);
    }
    let mut group = c.benchmark_group("mvs");
    for n in 2..=4 {
        let some: Vec<_> = frames[1..=n].iter().collect();
        group.bench_function(format!("640x480_{n}src"), |b| {
            b.iter(|| black_box(matcher.estimate(&frames[0], &some).expect("mvs")))
        });
    }
    // With plane priors, as a stream gives them (the previous frame's planes; here 16 of the
    // scene's own planes): each is one more aggregated hypothesis slice.
    let priors: Vec<_> = seq
        .world_planes()
        .map(|planes| {
            planes
                .iter()
                .filter_map(|g| g.world_plane())
                .take(16)
                .collect()
        })
        .unwrap_or_default();
    assert_eq!(priors.len(), 16, "the bench scene has 16 planes");
    let three: Vec<_> = frames[1..=3].iter().collect();
    // The default config sweeps no priors; this one sweeps them (with the default gate).
    let with_priors = SweepMatcher::new(MvsConfig {
        plane_priors: 16,
        ..MvsConfig::default()
    })
    .expect("prior config");
    let warm = with_priors
        .estimate_with_priors(&frames[0], &three, &priors)
        .expect("mvs");
    eprintln!("one run, 3 sources, 16 priors: {:?}", warm.timings);
    group.bench_function("640x480_3src_16priors", |b| {
        b.iter(|| {
            black_box(
                with_priors
                    .estimate_with_priors(&frames[0], &three, &priors)
                    .expect("mvs"),
            )
        })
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
