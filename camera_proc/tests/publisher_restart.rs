//! Acceptance (step 1): a subscriber keeps receiving after its publisher process is killed with
//! SIGKILL and restarted, with no manual cleanup of shared memory, and it observes the
//! publisher's death. The publisher is the real camera_proc binary; this test is the subscriber.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use bus::ipc::{Flow, IpcNode, StreamSettings, Wake};
use bus::messages::Frame;
use bus::services;
use camera_proc::PatternSource;
use platform::clock::monotonic_ns;
use stack_config::StackConfig;
use test_support::config::{ConfigFile, TestConfig};
use test_support::process::ChildGuard;

/// The default configuration with its own namespace and a faster camera.
fn write_config(namespace: &str) -> ConfigFile {
    TestConfig::new(namespace)
        .set("camera.backend", "pattern")
        .set("camera.rate_hz", 100.0)
        .set("ipc.frame_deadline_ms", 60.0)
        .written()
}

/// camera_proc, killed when the test ends however it ends.
fn start_camera(config: &Path) -> ChildGuard {
    ChildGuard::killed(
        Command::new(env!("CARGO_BIN_EXE_camera_proc"))
            .arg("--config")
            .arg(config)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start camera_proc"),
    )
}

fn sigkill(camera: &mut ChildGuard) {
    camera.signal(libc::SIGKILL);
    camera.child().wait().unwrap();
}

#[derive(Debug, PartialEq, Eq, Clone, Copy)]
enum Phase {
    FirstRun,
    AwaitDeath,
    SecondRun,
}

#[test]
fn subscriber_survives_sigkill_and_restart_of_its_publisher() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_restart".into());
    let namespace = "t_restart".to_string();
    let config_path = write_config(&namespace);
    let config = StackConfig::load(&config_path).unwrap();
    let node = IpcNode::new("restart_probe", StreamSettings::from_config(&config.ipc)).unwrap();
    let frames = node.subscriber::<Frame>(services::CAMERA_FRAMES).unwrap();

    let mut camera = start_camera(&config_path);
    let mut phase = Phase::FirstRun;
    let mut received = [0u32; 2];
    let mut saw_death_event = false;
    let mut camera_gone_from_node_list = false;
    let mut last_seq = None;
    let start = Instant::now();

    let watches = [frames.watch(Some(Duration::from_millis(60)))];
    node.run_reactor(&watches, Some(Duration::from_millis(20)), |wake| {
        if let Wake::Ready { events, .. } = wake {
            if events.publisher_died {
                saw_death_event = true;
            }
            while let Some(frame) = frames.receive().unwrap() {
                frame.validate(monotonic_ns(), 1_000_000_000).unwrap();
                // The pattern's counter is the frame's seq: the frame is the one that was sent.
                assert_eq!(PatternSource::counter_of(&frame.pixels), frame.seq);
                match phase {
                    Phase::FirstRun => received[0] += 1,
                    Phase::SecondRun => {
                        // A new camera run starts its sequence again from 0.
                        if received[1] == 0 {
                            assert!(frame.seq < 5, "first seq of the new run: {}", frame.seq);
                            assert!(last_seq.is_some_and(|s| s > frame.seq));
                        }
                        received[1] += 1;
                    }
                    Phase::AwaitDeath => {} // frames already in flight at the kill
                }
                last_seq = Some(frame.seq);
            }
        }
        match phase {
            Phase::FirstRun if received[0] >= 20 => {
                sigkill(&mut camera);
                phase = Phase::AwaitDeath;
            }
            Phase::AwaitDeath if saw_death_event => {
                camera_gone_from_node_list = !node.node_alive("camera_proc").unwrap();
                camera = start_camera(&config_path);
                phase = Phase::SecondRun;
            }
            Phase::SecondRun if received[1] >= 20 => return Flow::Stop,
            _ => {}
        }
        if start.elapsed() > Duration::from_secs(30) {
            return Flow::Stop;
        }
        Flow::Continue
    })
    .unwrap();
    drop(camera);

    assert_eq!(
        phase,
        Phase::SecondRun,
        "stuck in {phase:?} (received {received:?})"
    );
    assert!(saw_death_event, "the publisher's death was not reported");
    assert!(camera_gone_from_node_list);
    assert!(
        received[0] >= 20 && received[1] >= 20,
        "received {received:?}"
    );
}
