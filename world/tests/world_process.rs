//! The world binary end to end: on a private namespace it publishes the seeded knot as
//! `CableState` at the camera frame rate, with both tool tips, and stops cleanly on SIGTERM.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::CableState;
use bus::services::WORLD_CABLE;
use sim::knots::Tier;
use stack_config::StackConfig;
use test_support::config::TestConfig;
use test_support::process::ChildGuard;

const NAMESPACE: &str = "t_world";

#[test]
fn the_world_publishes_the_seeded_knot_at_the_frame_rate() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup(NAMESPACE.into());
    let path = TestConfig::new(NAMESPACE)
        .ports([48181, 48182])
        .set("world.tier", 4)
        .set("world.seed", 3)
        .written();
    let config = StackConfig::load(&path).unwrap();
    assert_eq!((config.world.tier, config.world.seed), (4, 3));
    let expected = test_support::knots::knot(Tier::T4, 3)
        .cable
        .positions()
        .to_vec();

    let node = IpcNode::new("t_world_reader", StreamSettings::from_config(&config.ipc)).unwrap();
    let subscriber = node.subscriber::<CableState>(WORLD_CABLE).unwrap();
    // Killed when the test ends, pass or fail.
    let mut world = ChildGuard::killed(
        Command::new(env!("CARGO_BIN_EXE_world"))
            .arg("--config")
            .arg(&path)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // Wait for the first state (generating the knot takes about a second), then count 2 s.
    let start = Instant::now();
    let mut first: Option<CableState> = None;
    while first.is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no CableState within 30 s"
        );
        first = subscriber.receive().unwrap().map(|s| *s);
        std::thread::sleep(Duration::from_millis(2));
    }
    let first = first.unwrap();
    assert_eq!(first.nodes.len(), expected.len());
    for (n, e) in first.nodes.as_slice().iter().zip(&expected) {
        for (got, want) in n.position.iter().zip(e) {
            assert!(
                (*got as f64 - want).abs() < 1e-3,
                "the published cable is the seeded knot"
            );
        }
    }
    assert_eq!(first.seed, 3);
    assert!((first.radius_m - 0.0025).abs() < 1e-6);
    for g in first.grippers {
        let len = g.approach.iter().map(|c| c * c).sum::<f32>().sqrt();
        assert!((len - 1.0).abs() < 1e-3, "both tool tips are published");
    }
    let mut count = 0;
    let mut last_seq = first.seq;
    let window = Instant::now();
    while window.elapsed() < Duration::from_secs(2) {
        while let Some(s) = subscriber.receive().unwrap() {
            assert!(s.seq > last_seq, "sequence numbers increase");
            last_seq = s.seq;
            count += 1;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // 60 Hz nominal; this VM stalls at times, so ask for well over half of it.
    assert!(count >= 80, "{count} states in 2 s");
    world.signal(libc::SIGTERM);
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        if let Some(status) = world.child().try_wait().unwrap() {
            assert!(
                status.success(),
                "the world exits cleanly on SIGTERM: {status}"
            );
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the world did not stop on SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
