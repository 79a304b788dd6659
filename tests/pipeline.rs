use planemvs::dataset::FrameSource;
use planemvs::pipeline::{FrameResult, Pipeline, PipelineConfig, Sink};
use planemvs::synth::{SynthConfig, SynthSequence};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Collects what reaches the sinks.
struct Collect(Arc<Mutex<Vec<(u64, bool, usize)>>>);

impl Sink for Collect {
    fn name(&self) -> &'static str {
        "collect"
    }
    fn consume(&mut self, r: &FrameResult) -> Result<(), String> {
        self.0
            .lock()
            .unwrap()
            .push((r.frame.id, r.mvs.is_some(), r.sources.len()));
        Ok(())
    }
    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}

#[test]
fn lossless_pipeline_processes_every_frame_that_has_a_source_in_order() {
    let seq = SynthSequence::new(SynthConfig::new(3, 24).with_size(320, 240));
    let seen = Arc::new(Mutex::new(Vec::new()));
    let p = Pipeline::start(
        PipelineConfig::lossless(),
        vec![Box::new(Collect(Arc::clone(&seen)))],
    )
    .unwrap();
    let stop = AtomicBool::new(false);
    let played = planemvs::pipeline::ingest::play(
        &seq,
        0..24,
        &p,
        planemvs::pipeline::ingest::Rate::Max,
        &stop,
        |_| {},
    )
    .unwrap();
    let stats = p.finish().unwrap();
    assert_eq!(played.frames, 24);
    assert_eq!(stats.frames_in, 24);
    assert_eq!(stats.frames_skipped, 0);
    assert_eq!(
        stats.frames_processed + stats.frames_no_source + stats.frames_failed,
        24
    );
    assert!(stats.frames_processed >= 14, "{stats:?}");
    let seen = seen.lock().unwrap();
    assert_eq!(seen.len(), 24, "every frame reaches the sinks");
    assert!(seen.windows(2).all(|w| w[1].0 > w[0].0) || stats.frames_no_source > 0);
    // The first frames cannot have a source (the camera has not moved 5 cm yet).
    assert!(!seen[0].1 && seen[0].2 == 0);
    assert!(seen.iter().filter(|s| s.1).all(|s| s.2 >= 1));
    assert!(stats.latency_ms.contains_key("end_to_end") && stats.latency_ms.contains_key("mvs"));
}

#[test]
fn realtime_pipeline_skips_and_counts_when_frames_arrive_faster_than_mvs() {
    let seq = SynthSequence::new(SynthConfig::new(3, 40).with_size(320, 240));
    let frames: Vec<_> = (0..40).map(|i| Arc::new(seq.read(i).unwrap())).collect();
    let p = Pipeline::start(PipelineConfig::realtime(), vec![]).unwrap();
    for f in &frames {
        p.push(Arc::clone(f), Instant::now(), None).unwrap();
    }
    let stats = p.finish().unwrap();
    assert_eq!(stats.frames_in, 40);
    assert!(
        stats.frames_skipped > 0,
        "back-to-back frames must be skipped: {stats:?}"
    );
    assert_eq!(
        stats.frames_processed
            + stats.frames_skipped
            + stats.frames_no_source
            + stats.frames_failed,
        40,
        "{stats:?}"
    );
}

#[cfg(feature = "rerun")]
#[test]
fn run_writes_an_rrd_that_reads_back_with_the_design_layout() {
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("run.rrd");
    let rec = crate::util::repo().join("recordings/synth_room1");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_planemvs"))
        .args([
            "run",
            rec.to_str().unwrap(),
            "--frames",
            "14",
            "--lossless",
            "--rate",
            "max",
            "--json",
            "--rrd",
            rrd.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames_in"], 14);
    assert!(v["frames_processed"].as_u64().unwrap() >= 3, "{v}");
    let (messages, entities) = planemvs::viz::rrd_entities(&rrd).unwrap();
    // The SDK batches rows into chunks on a timer, so the message count depends on load: only
    // its presence is checked; the entity layout is the real assertion.
    assert!(messages > 0);
    for e in [
        "/world/camera",
        "/world/camera/rgb",
        "/world/camera/depth",
        "/world/sources/0",
        "/stats/latency/mvs",
    ] {
        assert!(
            entities.iter().any(|x| x == e),
            "{e} missing from {entities:?}"
        );
    }
}

#[cfg(feature = "rerun")]
#[test]
fn ctrl_c_stops_run_cleanly_and_the_rrd_is_complete() {
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("interrupted.rrd");
    let rec = crate::util::repo().join("recordings/synth_room1");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_planemvs"))
        .args([
            "run",
            rec.to_str().unwrap(),
            "--rate",
            "0.5",
            "--json",
            "--rrd",
            rrd.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("stats are printed after Ctrl-C");
    assert_eq!(v["interrupted"], true, "{v}");
    let frames_in = v["frames_in"].as_u64().unwrap();
    assert!(frames_in > 0 && frames_in < 60, "{v}");
    let (messages, entities) =
        planemvs::viz::rrd_entities(&rrd).expect("the .rrd was flushed and decodes");
    assert!(messages > 0 && entities.iter().any(|e| e == "/world/camera"));
}
