//! arm_proc started with no robot streaming to it: two seconds in it says it is up and hears
//! nothing from PSM1 or PSM2, naming the address each is expected from, and the planner's link
//! tells that apart from no arm_proc at all (it waited a minute, then blamed arm_proc).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, StreamSettings};
use planner_proc::ArmLink;
use planner_proc::arm_link::ArmWait;
use stack_config::StackConfig;
use test_support::config::TestConfig;
use test_support::process::ChildGuard;

#[test]
fn with_no_robot_streaming_arm_proc_says_it_is_up_and_hears_nothing() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_silent".into());
    let path = TestConfig::new("t_arm_silent")
        .ports([48391, 48392])
        .written();
    let config = StackConfig::load(&path).unwrap();
    let mut arm_proc = ChildGuard::terminated(
        Command::new(env!("CARGO_BIN_EXE_arm_proc"))
            .arg("--config")
            .arg(path.path())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start arm_proc"),
        Duration::from_secs(3),
    );
    let stderr = arm_proc.child().stderr.take().unwrap();
    let (tx, lines) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });

    let node = IpcNode::new("arm_silent_probe", StreamSettings::from_config(&config.ipc)).unwrap();
    let arm = ArmLink::open(&node, 0).unwrap();
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(3)).unwrap(),
        ArmWait::Up {
            silent: [true, true]
        },
        "arm_proc is up, and hears neither PSM"
    );

    let end = Instant::now() + Duration::from_secs(20);
    let mut seen = vec![];
    let notice = loop {
        let left = end.saturating_duration_since(Instant::now());
        match lines.recv_timeout(left) {
            Ok(line) if line.contains("hearing nothing from") => break line,
            Ok(line) => seen.push(line),
            Err(_) => panic!(
                "no notice of the silent robot; arm_proc said:\n{}",
                seen.join("\n")
            ),
        }
    };
    // Said once two seconds had passed (the time it gives is arm_proc's own clock).
    let up_for: f64 = notice
        .split("up for ")
        .nth(1)
        .and_then(|t| t.split(" s ").next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no uptime in {notice:?}"));
    assert!((2.0..4.0).contains(&up_for), "{notice}");
    for (psm, streamer, listen) in [
        ("PSM1", config.arm.streamers[0], config.arm.left_listen),
        ("PSM2", config.arm.streamers[1], config.arm.right_listen),
    ] {
        assert!(
            notice.contains(&format!(
                "{psm} (its sawSocketStreamer at {streamer}, listened for on {listen})"
            )),
            "{notice}"
        );
    }
}
