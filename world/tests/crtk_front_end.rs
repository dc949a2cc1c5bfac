//! The simulated dVRK's CRTK front end, met by a controller's end of the topics (the `crtk`
//! crate's, as arm_proc opens them): it tells its state and measurements, ignores goals until
//! it is enabled and homed, then follows them, and refuses a goal with a NaN.

use std::time::{Duration, Instant};

use crtk::{ControllerArm, JointState, StringStamped};
use world::{RobotOptions, SimRobot};

const HOME: [f64; 6] = [0.0, 0.0, 0.12, 0.0, 0.0, 0.0];

fn until(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let end = Instant::now() + timeout;
    while !done() {
        assert!(Instant::now() < end, "{what}: not within {timeout:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn command(arm: &ControllerArm, text: &str) {
    arm.state_command
        .write(StringStamped {
            string: text.into(),
            ..Default::default()
        })
        .unwrap();
}

#[test]
fn the_crtk_front_end_follows_goals_only_once_enabled_and_homed() {
    // A DDS domain of its own: no other test's participants are discovered.
    let domain = 89;
    let robot = SimRobot::start_crtk(
        domain,
        ["PSM1".into(), "PSM2".into()],
        ([HOME; 2], [0.5; 2]),
        RobotOptions {
            period: Duration::from_millis(2),
            lag: Duration::from_millis(5),
            record_goals: true,
            monitor_file: None,
        },
    )
    .unwrap();
    let dp = crtk::participant(domain).unwrap();
    let mut arms = [
        ControllerArm::open(&dp, "PSM1").unwrap(),
        ControllerArm::open(&dp, "PSM2").unwrap(),
    ];
    let mut heard = [0usize; 2];
    let mut state = [None, None];
    until(
        "matched, measured and told its state",
        Duration::from_secs(20),
        || {
            for (i, a) in arms.iter_mut().enumerate() {
                while a.measured_js.take().is_some() {
                    heard[i] += 1;
                }
                while let Some(s) = a.operating_state.take() {
                    state[i] = Some(s);
                }
            }
            arms.iter_mut().all(|a| a.commands_matched())
                && heard.iter().all(|&n| n > 0)
                && state.iter().all(Option::is_some)
        },
    );
    for s in &state {
        let s = s.as_ref().unwrap();
        assert_eq!((s.state.as_str(), s.is_homed), ("DISABLED", false));
    }

    // Disabled: a goal is ignored, and counted.
    let goal = |dq: f64| {
        let mut q = HOME;
        q[0] += dq;
        JointState::goal(&q, 1.0)
    };
    arms[0].servo_jp.write(goal(0.001)).unwrap();
    until(
        "the goal before enable counted",
        Duration::from_secs(5),
        || robot.snapshot().ignored_goals[0] == 1,
    );
    assert_eq!(
        robot.snapshot().commands,
        0,
        "a disabled arm follows nothing"
    );

    // Enabled, then homed (busy for a second meanwhile).
    for a in &arms {
        command(a, "enable");
    }
    let ready = |arms: &mut [ControllerArm; 2], state: &mut [Option<crtk::OperatingState>; 2]| {
        for (i, a) in arms.iter_mut().enumerate() {
            while let Some(s) = a.operating_state.take() {
                state[i] = Some(s);
            }
        }
        state.iter().all(|s| s.as_ref().is_some_and(|s| s.ready()))
    };
    until("enabled", Duration::from_secs(5), || {
        ready(&mut arms, &mut state);
        state
            .iter()
            .all(|s| s.as_ref().is_some_and(|s| s.state == "ENABLED"))
    });
    assert!(!ready(&mut arms, &mut state), "not homed before home");
    for a in &arms {
        command(a, "home");
    }
    until("homed", Duration::from_secs(10), || {
        ready(&mut arms, &mut state)
    });

    // Ready: goals are followed, a NaN is refused.
    arms[0].servo_jp.write(goal(0.002)).unwrap();
    until("the goal followed", Duration::from_secs(5), || {
        robot.snapshot().commands == 1
    });
    assert_eq!(robot.snapshot().setpoint[0][0], 0.002);
    let mut nan = goal(0.0);
    nan.position[1] = f64::NAN;
    arms[1].servo_jp.write(nan).unwrap();
    until("the NaN goal refused", Duration::from_secs(5), || {
        robot.snapshot().refused_datagrams == 1
    });
    let s = robot.snapshot();
    assert_eq!(s.commands, 1, "the NaN goal is not followed");
    assert_eq!(s.setpoint[1], HOME);
    assert_eq!(s.monitor.of(world::Violation::NotFinite), 1);
    assert_eq!(s.ignored_goals, [1, 0]);

    // Measurements come at the dVRK bridge's 100 Hz: over a second, far more than a few and
    // far fewer than the robot's 500 periods.
    let start = Instant::now();
    let mut n = 0;
    while start.elapsed() < Duration::from_secs(1) {
        while arms[1].measured_js.take().is_some() {
            n += 1;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    eprintln!("measured_js in one second: {n}");
    assert!((20..300).contains(&n), "{n} measurements in a second");
}
