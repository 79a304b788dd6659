use crate::util::repo;
use planemvs::transport::{Delivery, FrameHeader, FramePublisher, FrameSubscriber, Received};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn service(name: &str) -> String {
    format!("test_{}_{name}", std::process::id())
}

fn planemvs(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_planemvs"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn planemvs")
}

/// Receives until an end-of-stream marker or the deadline; returns (frame ids, malformed count).
fn drain(
    sub: &FrameSubscriber,
    deadline: Duration,
    mut each: impl FnMut(),
) -> (Vec<u64>, u64, bool) {
    let start = Instant::now();
    let (mut ids, mut malformed) = (Vec::new(), 0);
    while start.elapsed() < deadline {
        for item in sub.wait(Duration::from_millis(100)).expect("wait") {
            match item {
                Received::Frame { frame, .. } => {
                    ids.push(frame.id);
                    each();
                }
                Received::Malformed(_) => malformed += 1,
                Received::EndOfStream { .. } => {
                    sub.acknowledge_end().expect("ack");
                    return (ids, malformed, true);
                }
            }
        }
    }
    (ids, malformed, false)
}

#[test]
fn lossless_mode_loses_no_frame_between_two_processes() {
    let name = service("lossless");
    let sub = FrameSubscriber::create(&name, Delivery::Lossless).unwrap();
    let rec = repo().join("recordings/hololens_000");
    // 40 frames × 75 = 3,000 frames back to back, as in the run that once lost 61.
    let mut child = planemvs(&[
        "publish",
        rec.to_str().unwrap(),
        "--service",
        &name,
        "--lossless",
        "--rate",
        "max",
        "--repeat",
        "75",
    ]);
    let (ids, malformed, ended) = drain(&sub, Duration::from_secs(240), || {});
    let status = child.wait().unwrap();
    assert!(status.success(), "publisher failed");
    assert!(ended, "no end-of-stream marker");
    assert_eq!(malformed, 0);
    assert_eq!(ids.len(), 3000, "lost {} frames", 3000 - ids.len());
    assert!(
        ids.iter().enumerate().all(|(i, id)| *id == i as u64),
        "ids out of order"
    );
}

#[test]
fn realtime_mode_overwrites_and_the_gaps_are_counted() {
    let name = service("realtime");
    let sub = FrameSubscriber::create(&name, Delivery::Realtime).unwrap();
    let rec = repo().join("recordings/hololens_000");
    let mut child = planemvs(&[
        "publish",
        rec.to_str().unwrap(),
        "--service",
        &name,
        "--rate",
        "max",
        "--repeat",
        "5",
    ]);
    // A slow consumer: 20 ms per frame against a publisher at full speed.
    let (ids, _, ended) = drain(&sub, Duration::from_secs(60), || {
        std::thread::sleep(Duration::from_millis(20))
    });
    assert!(child.wait().unwrap().success());
    assert!(ended);
    assert!(
        ids.len() < 200,
        "a slow subscriber cannot have taken all 200 frames"
    );
    assert!(ids.windows(2).all(|w| w[1] > w[0]), "ids increase");
    let gaps: u64 = ids.windows(2).map(|w| w[1] - w[0] - 1).sum();
    assert!(gaps > 0);
}

#[test]
fn malformed_samples_are_rejected_and_counted_while_the_subscriber_keeps_running() {
    let name = service("malformed");
    let sub = FrameSubscriber::create(&name, Delivery::Lossless).unwrap();
    let name2 = name.clone();
    let publisher = std::thread::spawn(move || {
        let seq = planemvs::synth::SynthSequence::new(
            planemvs::synth::SynthConfig::new(1, 2).with_size(64, 48),
        );
        use planemvs::dataset::FrameSource;
        let frame = seq.read(0).unwrap();
        let mut p = FramePublisher::create(&name2, Delivery::Lossless).unwrap();
        p.wait_for_subscriber(Duration::from_secs(10)).unwrap();
        p.publish(&frame).unwrap();
        let (h, len) = FrameHeader::for_frame(&frame);
        let mut payload = vec![0u8; len];
        planemvs::transport::wire::write_payload(&frame, &mut payload);
        let mut bad_magic = h;
        bad_magic.magic = 0xDEAD_BEEF;
        p.publish_raw(bad_magic, &payload).unwrap();
        let mut nan_pose = h;
        nan_pose.world_from_cam[7] = f64::NAN;
        p.publish_raw(nan_pose, &payload).unwrap();
        let mut wrong_size = h;
        wrong_size.width = 65;
        p.publish_raw(wrong_size, &payload).unwrap();
        p.publish_raw(h, &payload[..100]).unwrap();
        let mut next = frame.clone();
        next.id = 1;
        p.publish(&next).unwrap();
        p.finish(Duration::from_secs(10)).unwrap();
    });
    let (ids, malformed, ended) = drain(&sub, Duration::from_secs(30), || {});
    publisher.join().unwrap();
    assert!(ended);
    assert_eq!(malformed, 4);
    assert_eq!(ids, vec![0, 1]);
}

#[test]
fn serve_survives_a_killed_publisher_and_takes_a_new_one() {
    let name = service("serve");
    let mut serve = planemvs(&["serve", "--service", &name, "--json", "--streams", "1"]);
    let rec = repo().join("recordings/hololens_000");
    std::thread::sleep(Duration::from_millis(500));
    let mut first = planemvs(&[
        "publish",
        rec.to_str().unwrap(),
        "--service",
        &name,
        "--rate",
        "1.0",
    ]);
    std::thread::sleep(Duration::from_millis(800));
    first.kill().unwrap(); // SIGKILL mid-stream: no end-of-stream marker, stale shared memory
    first.wait().unwrap();
    let mut second = planemvs(&[
        "publish",
        rec.to_str().unwrap(),
        "--service",
        &name,
        "--rate",
        "max",
    ]);
    assert!(
        second.wait().unwrap().success(),
        "a new publisher can take over"
    );
    // serve stops after the second publisher's end of stream.
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if let Some(status) = serve.try_wait().unwrap() {
            assert!(status.success());
            break;
        }
        assert!(Instant::now() < deadline, "serve did not finish");
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = serve.wait_with_output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("serve prints JSON");
    assert_eq!(v["streams_ended"], 1, "{v}");
    let received = v["received"].as_u64().unwrap();
    assert!(received >= 20, "frames from both publishers: {v}");
    assert!(v["frames_in"].as_u64().unwrap() == received);
}
