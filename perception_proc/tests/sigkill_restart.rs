//! Acceptance (step 5): SIGKILL perception_proc in the middle of a query stream; after a
//! restart, the planner's next query is answered correctly, including density comparisons
//! against keyframes the killed process had stored (rebuilt from the planner's copy). This test
//! plays camera and planner; perception_proc is the real binary.

use crate::common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use bus::fixed::FixedVec;
use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{
    DensityComparison, DensityDescriptor, FRAME_BYTES, Frame, FrameOrigin, FrameSelector,
    FrameSelectorKind, ImageRef, PerceptionRequest, PerceptionResponse, PerceptionStatus,
};
use bus::services;
use planner_proc::episode::Perceiver;
use platform::clock::monotonic_ns;
use sim::knots::Tier;
use test_support::config::{ConfigFile, TestConfig};
use test_support::process::ChildGuard;

const NAMESPACE: &str = "t_perception_kill";

/// Bug 5 of step 4: a query sent while perception_proc restarts went to the dead server, and
/// the planner waited out its whole timeout. The planner's `LivePerceiver` now sends it again
/// once no server holds it (the replacement's node cleans the dead one away), and the
/// replacement answers it.
#[test]
fn a_query_sent_while_perception_restarts_is_answered_by_the_replacement() {
    const NS: &str = "t_perception_resend";
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup(NS.into());
    let config_path = write_config(NS);
    let config = stack_config::StackConfig::load(&config_path).unwrap();
    // The camera: a frame every 50 ms, from a thread (and node) of its own.
    let stop = Arc::new(AtomicBool::new(false));
    let camera = {
        let (stop, ipc) = (stop.clone(), config.ipc.clone());
        let frame = common::knot_frame(Tier::T1, 1002, &config);
        std::thread::spawn(move || {
            let node = IpcNode::new("resend_camera", StreamSettings::from_config(&ipc)).unwrap();
            let mut camera = node.publisher::<Frame>(services::CAMERA_FRAMES).unwrap();
            let mut seq = 0;
            while !stop.load(Ordering::Relaxed) {
                seq += 1;
                camera
                    .publish_in_place(|f| {
                        f.set_header(seq, monotonic_ns(), FrameOrigin::Simulated);
                        f.pixels[..FRAME_BYTES].copy_from_slice(&frame.pixels[..FRAME_BYTES]);
                    })
                    .unwrap();
                std::thread::sleep(Duration::from_millis(50));
            }
        })
    };
    let node = IpcNode::new("resend_planner", StreamSettings::from_config(&config.ipc)).unwrap();
    let mut perceiver = planner_proc::live::LivePerceiver::open(&node).unwrap();
    let query = |id: u64| {
        let mut r = request(id, 0, &[]);
        // The planner's wait: this plus its 3 s margin.
        r.frame_wait_ms = 5000;
        r
    };

    // A first perception_proc, answering, then killed.
    let mut first = start(&config_path);
    let begun = Instant::now();
    while perceiver.perceive(&query(1)).is_err() {
        assert!(begun.elapsed() < Duration::from_secs(60), "never answered");
    }
    first.signal(libc::SIGKILL);
    first.child().wait().unwrap();

    // Its replacement starts; the planner asks at once, while the dead server is still the one
    // registered: the request lands there.
    let _second = start(&config_path);
    let asked = Instant::now();
    let answer = perceiver.perceive(&query(2));
    stop.store(true, Ordering::Relaxed);
    camera.join().unwrap();
    let answer = answer.expect("the replacement answers the query sent during the restart");
    assert_eq!(answer.request_id, 2);
    eprintln!(
        "answered {:.2} s after it was asked, during the restart",
        asked.elapsed().as_secs_f64()
    );
}

/// perception_proc, killed when the test ends however it ends.
fn start(config: &Path) -> ChildGuard {
    ChildGuard::killed(
        Command::new(env!("CARGO_BIN_EXE_perception_proc"))
            .arg("--config")
            .arg(config)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start perception_proc"),
    )
}

/// VmRSS of process `pid`, MiB.
fn resident_mib(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    Some(line.split_whitespace().nth(1)?.parse::<f64>().ok()? / 1024.0)
}

fn write_config(namespace: &str) -> ConfigFile {
    TestConfig::new(namespace).shipped_models().written()
}

fn request(id: u64, t: u32, known: &[DensityDescriptor]) -> PerceptionRequest {
    let mut comparisons = FixedVec::<DensityComparison, 6>::new();
    if t > 0 {
        comparisons
            .push(DensityComparison {
                first: ImageRef::current(),
                second: ImageRef::keyframe(0),
            })
            .unwrap();
    }
    PerceptionRequest {
        request_id: id,
        sent_ns: monotonic_ns(),
        frame: FrameSelector {
            kind: FrameSelectorKind::NewestAfterTime.code(),
            value: monotonic_ns() - 50_000_000,
        },
        frame_wait_ms: 500,
        refine_mask: 0b1111,
        comparisons,
        store_keyframe: 1,
        store_as_keyframe: t,
        known_keyframes: FixedVec::from_slice(known).unwrap(),
        ..Default::default()
    }
}

#[test]
fn answers_correctly_after_sigkill_and_restart() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup(NAMESPACE.into());
    let config_path = write_config(NAMESPACE);
    let config = stack_config::StackConfig::load(&config_path).unwrap();
    let node = IpcNode::new(
        "perception_kill_probe",
        StreamSettings::from_config(&config.ipc),
    )
    .unwrap();
    let mut camera = node.publisher::<Frame>(services::CAMERA_FRAMES).unwrap();
    let planner = node
        .query_client::<PerceptionRequest, PerceptionResponse>(services::PERCEPTION_QUERY)
        .unwrap();
    let frames = [
        common::knot_frame(Tier::T2, 1001, &config),
        common::knot_frame(Tier::T1, 1002, &config),
    ];
    let mut seq = 0u64;
    let mut publish = |which: usize| {
        seq += 1;
        camera
            .publish_in_place(|f| {
                f.set_header(seq, monotonic_ns(), FrameOrigin::Simulated);
                f.pixels[..FRAME_BYTES].copy_from_slice(&frames[which].pixels[..FRAME_BYTES]);
            })
            .unwrap();
    };

    // One query: a fresh frame, then wait for the answer (None: no answer in time).
    let ask =
        |publish: &mut dyn FnMut(usize), which: usize, r: PerceptionRequest, wait: Duration| {
            publish(which);
            let pending = planner.send(r).unwrap();
            planner.await_response(&pending, wait).unwrap()
        };

    let mut process = start(&config_path);
    // Loading the models takes a moment: ask until the first answer comes.
    let begun = Instant::now();
    let mut known: Vec<DensityDescriptor> = Vec::new();
    let first = loop {
        assert!(
            begun.elapsed() < Duration::from_secs(60),
            "perception_proc never answered"
        );
        if let Some(r) = ask(
            &mut publish,
            0,
            request(1, 0, &known),
            Duration::from_millis(500),
        ) {
            break r;
        }
    };
    assert_eq!(
        first.status,
        PerceptionStatus::Ok.code(),
        "{}",
        first.error.as_str()
    );
    known.push(first.descriptor);

    // A stream of queries, each storing its keyframe and comparing with keyframe 0.
    let mut before_kill = None;
    for t in 1..4u32 {
        let r = ask(
            &mut publish,
            1,
            request(t as u64 + 1, t, &known),
            Duration::from_secs(10),
        )
        .expect("answer");
        assert_eq!(
            r.status,
            PerceptionStatus::Ok.code(),
            "{}",
            r.error.as_str()
        );
        assert_eq!(r.request_id, t as u64 + 1);
        known.push(r.descriptor);
        before_kill = Some(r);
    }
    let before_kill = before_kill.unwrap();
    let rss = resident_mib(process.id()).expect("/proc");
    eprintln!(
        "perception_proc resident after {} queries: {rss:.0} MiB",
        known.len()
    );
    assert!(
        rss <= 600.0,
        "perception_proc holds {rss:.0} MiB, the limit is 600"
    );

    // SIGKILL with a query in flight.
    publish(1);
    let _in_flight = planner.send(request(100, 4, &known)).unwrap();
    process.signal(libc::SIGKILL);
    process.child().wait().unwrap();
    drop(process);

    let _restarted = start(&config_path);
    let begun = Instant::now();
    let mut id = 200;
    let after = loop {
        assert!(
            begun.elapsed() < Duration::from_secs(60),
            "no answer after the restart"
        );
        id += 1;
        if let Some(r) = ask(
            &mut publish,
            1,
            request(id, 4, &known),
            Duration::from_millis(500),
        ) && r.request_id == id
        {
            break r;
        }
    };
    assert_eq!(
        after.status,
        PerceptionStatus::Ok.code(),
        "{}",
        after.error.as_str()
    );
    // The same frame as before the kill, compared with keyframe 0 that only the planner's copy
    // carried into the new process: the same answer.
    assert_eq!(after.keypoints, before_kill.keypoints);
    assert_eq!(
        after.density.as_slice()[0].probability_first_denser,
        before_kill.density.as_slice()[0].probability_first_denser
    );
    assert_eq!(after.descriptor.keyframe, 4);
}
