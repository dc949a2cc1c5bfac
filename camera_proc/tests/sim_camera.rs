//! The sim backend end to end: the real camera_proc binary on a private namespace publishes
//! nothing until a cable state arrives (and says so once), then frames that show the cable
//! where the calibration puts it.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use bus::fixed::FixedVec;
use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{CableNode, CableState, Frame, FrameOrigin};
use bus::services;
use calibration::sim_camera::camera_from_calibration;
use stack_config::{CameraBackend, StackConfig};
use test_support::config::{ConfigFile, TestConfig};
use test_support::process::ChildGuard;

const NAMESPACE: &str = "t_camsim";
const RADIUS: f64 = 0.0025;

fn write_config() -> ConfigFile {
    let config = TestConfig::new(NAMESPACE).set("camera.rate_hz", 100.0);
    assert_eq!(
        config.config().camera.backend,
        CameraBackend::Sim,
        "sim is the default backend"
    );
    config.written()
}

/// A straight cable across the view, 67 nodes 2.25 mm apart, at y = 1 cm.
fn cable() -> Vec<[f64; 3]> {
    (0..67)
        .map(|i| [-0.074 + 0.00225 * i as f64, 0.01, RADIUS])
        .collect()
}

fn luma(p: [u8; 3]) -> f64 {
    0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64
}

#[test]
fn sim_camera_waits_for_the_world_then_shows_the_cable() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup(NAMESPACE.into());
    let config_path = write_config();
    let config = StackConfig::load(&config_path).unwrap();
    let node = IpcNode::new("camsim_world", StreamSettings::from_config(&config.ipc)).unwrap();
    let mut world = node.publisher::<CableState>(services::WORLD_CABLE).unwrap();
    let frames = node.subscriber::<Frame>(services::CAMERA_FRAMES).unwrap();
    let log_dir = test_support::temp_dir(NAMESPACE);
    let log_path = log_dir.path().join("camera.log");
    let log = std::fs::File::create(&log_path).unwrap();
    // Killed when the test ends, pass or fail.
    let camera = ChildGuard::killed(
        Command::new(env!("CARGO_BIN_EXE_camera_proc"))
            .arg("--config")
            .arg(&config_path)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("start camera_proc"),
    );
    let read_log = || std::fs::read_to_string(&log_path).unwrap_or_default();

    // Phase 1: no world yet. The camera says it waits, and publishes nothing.
    let start = Instant::now();
    while !read_log().contains("no cable state") {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "camera never said it waits: {}",
            read_log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        frames.receive().unwrap().is_none(),
        "a frame before any cable state"
    );

    // Phase 2: the world publishes; frames come and show the cable.
    let nodes = cable();
    let wire: Vec<CableNode> = nodes
        .iter()
        .map(|p| CableNode {
            position: p.map(|v| v as f32),
        })
        .collect();
    let wire = FixedVec::from_slice(&wire).unwrap();
    let mut received = 0;
    let mut checked = false;
    let start = Instant::now();
    let mut seq = 0;
    while received < 5 && start.elapsed() < Duration::from_secs(20) {
        world
            .publish_in_place(|s: &mut CableState| {
                s.seq = seq;
                s.sim_time_ns = seq * 10_000_000;
                s.published_ns = platform::clock::monotonic_ns();
                s.episode_id = 1;
                s.seed = 7;
                s.radius_m = RADIUS as f32;
                s.held_by = [-1, -1];
                s.wedged = [0, 0];
                s.grippers = Default::default();
                s.nodes = wire;
            })
            .unwrap();
        seq += 1;
        std::thread::sleep(Duration::from_millis(10));
        while let Some(frame) = frames.receive().unwrap() {
            frame.validate_layout().unwrap();
            assert_eq!(frame.origin, FrameOrigin::Simulated.code());
            received += 1;
            checked |= shows_cable(&frame, &config, &nodes);
        }
    }
    drop(camera);
    let log = read_log();
    let _ = std::fs::remove_file(&log_path);
    assert!(received >= 5, "{received} frames; camera log:\n{log}");
    assert!(checked, "no frame showed the cable");
    assert_eq!(log.matches("no cable state").count(), 1, "{log}");
    // Bug 6 of step 4: the waiting message says which namespace it waits on.
    assert!(
        log.contains(&format!(
            "no cable state on untangle/world/cable (namespace {NAMESPACE}) yet"
        )),
        "{log}"
    );
}

/// Along the cable the image is brighter than 2 cm beside it (the appearance keeps the cable's
/// grey level well above the table's).
fn shows_cable(frame: &Frame, config: &StackConfig, nodes: &[[f64; 3]]) -> bool {
    let cam = camera_from_calibration(&config.calibration).unwrap();
    let brighter = nodes
        .iter()
        .filter(|p| {
            let [u, v] = cam.project(**p);
            let [u2, v2] = cam.project([p[0], p[1] - 0.02, 0.0]);
            let on = frame.rgb(u as u32, v as u32).unwrap();
            let off = frame.rgb(u2 as u32, v2 as u32).unwrap();
            luma(on) > luma(off) + 25.0
        })
        .count();
    brighter >= nodes.len() * 9 / 10
}
