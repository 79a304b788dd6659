use planemvs::dataset::FrameSource;
use planemvs::pipeline::{FrameResult, Pipeline, PipelineConfig, Sink};
use planemvs::synth::{SynthConfig, SynthSequence};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// What the collecting sink saw of one frame.
#[derive(Debug, Clone, Copy)]
struct Seen {
    id: u64,
    mvs: bool,
    sources: usize,
    /// Of its sources, how many come after it in the stream, and how far ahead the farthest is.
    later_sources: usize,
    farthest_ahead: u64,
    reconstructed: bool,
    map_update: bool,
}

/// Collects what reaches the sinks.
struct Collect(Arc<Mutex<Vec<Seen>>>);

impl Sink for Collect {
    fn name(&self) -> &'static str {
        "collect"
    }
    fn consume(&mut self, r: &FrameResult) -> Result<(), String> {
        self.0.lock().unwrap().push(Seen {
            id: r.frame.id,
            mvs: r.mvs.is_some(),
            sources: r.sources.len(),
            later_sources: r.sources.iter().filter(|s| s.id > r.frame.id).count(),
            farthest_ahead: r
                .sources
                .iter()
                .map(|s| s.id.saturating_sub(r.frame.id))
                .max()
                .unwrap_or(0),
            reconstructed: r.reconstruction.is_some() && r.detections.is_some(),
            map_update: r.map.is_some(),
        });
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
    let (stats, map) = p.finish_with_map().unwrap();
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
    assert!(seen.windows(2).all(|w| w[1].id > w[0].id) || stats.frames_no_source > 0);
    // The first frame's sources can only be later frames (the select stage waits for the
    // lookahead), and no source is farther ahead than that.
    assert_eq!(seen[0].later_sources, seen[0].sources);
    let lookahead = PipelineConfig::lossless().select.lookahead_frames as u64;
    assert!(seen.iter().any(|s| s.later_sources > 0));
    assert!(seen.iter().all(|s| s.farthest_ahead <= lookahead));
    assert!(seen.iter().filter(|s| s.mvs).all(|s| s.sources >= 1));
    // Every frame MVS ran on was also detected, reconstructed and fused; the others were not.
    assert!(
        seen.iter()
            .all(|s| s.mvs == s.reconstructed && s.mvs == s.map_update)
    );
    for stage in ["end_to_end", "mvs", "detect", "reconstruct", "fuse"] {
        assert!(stats.latency_ms.contains_key(stage), "{stage}: {stats:?}");
    }
    assert!(stats.map.observations > 0, "{stats:?}");
    assert_eq!(map.frames(), stats.frames_processed);
    assert_eq!(map.confirmed().count(), stats.map.confirmed);
    assert_eq!(map.confirmed_len(), stats.map.confirmed);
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
    let map_json = tmp.path().join("map.json");
    let map_ply = tmp.path().join("map.ply");
    // The real sample: its camera moves far enough for planes to be confirmed.
    let rec = crate::util::repo().join("recordings/hololens_000");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_planemvs"))
        .args([
            "run",
            rec.to_str().unwrap(),
            "--lossless",
            "--rate",
            "max",
            "--json",
            "--rrd",
            rrd.to_str().unwrap(),
            "--export",
            map_json.to_str().unwrap(),
            "--export",
            map_ply.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames_in"], 40);
    assert!(v["frames_processed"].as_u64().unwrap() >= 30, "{v}");
    let confirmed = v["map"]["confirmed"].as_u64().unwrap();
    assert!(confirmed > 0, "{v}");
    // The exports hold exactly the confirmed planes.
    let doc: planemvs::export::MapDocument =
        serde_json::from_str(&std::fs::read_to_string(&map_json).unwrap()).unwrap();
    assert_eq!(doc.planes.len() as u64, confirmed);
    assert!(
        doc.planes
            .iter()
            .all(|p| !p.polygons.is_empty() && p.area_m2 > 0.0)
    );
    let ply = std::fs::read(&map_ply).unwrap();
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    let (messages, entities) = planemvs::viz::rrd_entities(&rrd).unwrap();
    // The SDK batches rows into chunks on a timer, so the message count depends on load: only
    // its presence is checked; the entity layout is the real assertion.
    assert!(messages > 0);
    for e in [
        "/world/camera",
        "/world/camera/rgb",
        "/world/camera/depth",
        "/world/camera/planes",
        "/world/sources/0",
        "/map/events",
        "/stats/map/planes",
        "/stats/latency/mvs",
        "/stats/latency/detect",
        "/stats/latency/fuse",
    ] {
        assert!(
            entities.iter().any(|x| x == e),
            "{e} missing from {entities:?}"
        );
    }
    // Every exported plane has its mesh and boundary in the recording.
    for p in &doc.planes {
        for e in [
            format!("/world/planes/{}", p.id),
            format!("/world/planes/{}/boundary", p.id),
        ] {
            assert!(entities.contains(&e), "{e} missing from {entities:?}");
        }
    }
}

#[cfg(feature = "rerun")]
#[test]
fn ctrl_c_stops_run_cleanly_and_the_rrd_is_complete() {
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("interrupted.rrd");
    let map_json = tmp.path().join("interrupted_map.json");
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
            "--export",
            map_json.to_str().unwrap(),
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
    // The map is exported on Ctrl-C too (possibly with no confirmed plane yet).
    let doc: planemvs::export::MapDocument =
        serde_json::from_str(&std::fs::read_to_string(&map_json).expect("map written on Ctrl-C"))
            .unwrap();
    assert_eq!(doc.format, planemvs::export::MAP_FORMAT);
}
