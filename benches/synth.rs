//! Synthetic renderer throughput: one 640×480 frame (colour, depth, instances, semantics).
//! Run with `cargo bench --bench synth`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use planemvs::synth::render::RenderOptions;
use planemvs::synth::{SynthConfig, SynthSequence};
use std::hint::black_box;

fn render(c: &mut Criterion) {
    let mut group = c.benchmark_group("synth_render");
    for (w, h) in [(320u32, 240u32), (640, 480)] {
        let config = SynthConfig::new(1, 30).with_size(w, h);
        let seq = SynthSequence::new(config);
        let k = config.intrinsics();
        let pose = planemvs::dataset::FrameSource::meta(&seq, 15)
            .expect("frame 15")
            .world_from_cam;
        let renderer = planemvs::synth::render::Renderer::new(seq.scene().clone());
        group.throughput(Throughput::Elements(u64::from(w * h)));
        group.bench_function(format!("{w}x{h}"), |b| {
            b.iter(|| black_box(renderer.render(&k, &pose, 15, &RenderOptions::default())))
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = render
}
criterion_main!(benches);
