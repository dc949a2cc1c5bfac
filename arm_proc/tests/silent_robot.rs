//! arm_proc started with no robot streaming to it: two seconds in it says it is up and hears
//! nothing from PSM1 or PSM2, naming the address each is expected from, and the planner's link
//! tells that apart from no arm_proc at all (it waited a minute, then blamed arm_proc).

use std::time::Duration;

use bus::ipc::{IpcNode, StreamSettings};
use planner_proc::ArmLink;
use planner_proc::arm_link::ArmWait;
use stack_config::StackConfig;
use test_support::config::TestConfig;

use crate::common::{first_line_with, start_arm_reading_its_log};

#[test]
fn with_no_robot_streaming_arm_proc_says_it_is_up_and_hears_nothing() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_silent".into());
    let path = TestConfig::new("t_arm_silent")
        .ports([48391, 48392])
        .written();
    let config = StackConfig::load(&path).unwrap();
    let (_arm_proc, lines) = start_arm_reading_its_log(path.path());

    let node = IpcNode::new("arm_silent_probe", StreamSettings::from_config(&config.ipc)).unwrap();
    let arm = ArmLink::open(&node, 0).unwrap();
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(3)).unwrap(),
        ArmWait::Up {
            silent: [true, true]
        },
        "arm_proc is up, and hears neither PSM"
    );

    let notice = first_line_with(&lines, "hearing nothing from", Duration::from_secs(20));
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

/// The CRTK backend with no dVRK on its DDS domain (nothing matches): the same notice, naming
/// the topics and the domain, and nothing is commanded.
#[test]
fn with_no_dvrk_on_the_dds_domain_arm_proc_says_it_is_up_and_hears_nothing() {
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_silent_crtk".into());
    // A domain of its own, where nobody publishes.
    let domain = 86;
    let path = TestConfig::new("t_arm_silent_crtk")
        .set("arm.backend", "crtk")
        .set("crtk.domain", domain)
        .written();
    let config = StackConfig::load(&path).unwrap();
    let (_arm_proc, lines) = start_arm_reading_its_log(path.path());
    let node = IpcNode::new(
        "arm_silent_crtk_probe",
        StreamSettings::from_config(&config.ipc),
    )
    .unwrap();
    let arm = ArmLink::open(&node, 0).unwrap();
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(3)).unwrap(),
        ArmWait::Up {
            silent: [true, true]
        }
    );
    let notice = first_line_with(&lines, "hearing nothing from", Duration::from_secs(20));
    for psm in ["PSM1", "PSM2"] {
        assert!(
            notice.contains(&format!(
                "{psm} (its CRTK topics /{psm}/measured_js and /{psm}/jaw/measured_js on DDS domain {domain}"
            )),
            "{notice}"
        );
    }
    let state = crate::common::next_state(&arm);
    assert_eq!(state.link.commands_sent, 0, "{:?}", state.link);
}
