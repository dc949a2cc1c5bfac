//! The dVRK's ROS 2 CRTK interface over DDS (`arm.backend = "crtk"`), with no ROS
//! installation: per arm, `measured_js` and `jaw/measured_js` heard, `servo_jp` and
//! `jaw/servo_jp` sent at the stream period, `operating_state` heard and `state_command` sent
//! (the `crtk` crate). One DDS thread serves both arms; the control loop reads and writes the
//! same lock-free cells as with the streamer's UDP (`channel`), so it never waits on DDS.
//!
//! What the socket backend guards carries over: measurements no robot could produce are
//! refused and counted, three in a row fault the arm; no goal goes out on a refused or stale
//! measurement; a ResetFault forgets the plausibility reference. DDS has no sender to pin:
//! what this protects and what it does not is in deploy/dvrk/README.md.
//!
//! A dry run ([`CrtkBackend::start`] with `listen_only`) sends nothing at all, no state command
//! either (`enable` powers the arm, `home` moves it): the arm is heard as it is, enabled or not.
//!
//! Bring-up ([`Bringup`]): nothing is sent before the arm's command subscriptions have matched
//! ours (samples written before a match are lost) and its measurements are heard. Then
//! `enable`, and `home` once the arm says ENABLED; goals go only once it says ENABLED and homed,
//! and the loop hears the arm only from then on. An arm that leaves that state while it streams
//! (disabled, faulted) gets no goal and is heard no more, so the loop faults on the silence and
//! holds; it is enabled again only after a silence and a ResetFault (a robot that restarted),
//! never on its own.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crtk::{ControllerArm, CrtkError, JointState, OperatingState, StringStamped};
use dvrk::link::Plausibility;
use dvrk::protocol::Measured;
use platform::clock::monotonic_ns;

use super::channel::{self, ArmChannel, Arms};
use super::{ArmBackend, BackendHealth, Measurement};
use crate::trajectory::DualPose;

/// An `enable` the arm did not act on within this long is sent again.
const ENABLE_TIMEOUT_NS: u64 = 5_000_000_000;
/// Homing moves the arm: it may take a while.
const HOME_TIMEOUT_NS: u64 = 30_000_000_000;
/// The DDS thread's pause between its rounds (the socket threads wait as long for a datagram).
const ROUND: Duration = Duration::from_micros(500);

/// Where one arm stands in its bring-up; pure, the clock passed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bringup {
    /// Waiting for the arm's command subscriptions to match and its measurements to arrive.
    Discovering,
    /// `enable` sent at this time.
    Enabling { since_ns: u64 },
    /// `home` sent at this time.
    Homing { since_ns: u64 },
    /// Enabled and homed: goals go, measurements reach the loop.
    Ready,
    /// It was ready and left that state while streaming (disabled, faulted, unhomed): no goal,
    /// not heard, until a silence and a ResetFault bring it up again.
    Lost,
}

/// What one bring-up step asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Step {
    pub next: Bringup,
    /// A state command to send now.
    pub send: Option<&'static str>,
    /// A line for the log.
    pub say: Option<String>,
}

impl Bringup {
    /// One step: `matched`, the arm's command subscriptions match ours; `heard`, a measurement
    /// came; `state`, the arm's operating state as last heard.
    pub fn step(
        self,
        arm: &str,
        now_ns: u64,
        matched: bool,
        heard: bool,
        state: Option<&OperatingState>,
    ) -> Step {
        let ready = state.is_some_and(OperatingState::ready);
        let enabled = state.is_some_and(|s| s.state == "ENABLED");
        let told = |s: Option<&OperatingState>| {
            s.map_or_else(
                || "no operating_state heard".to_string(),
                |s| format!("operating_state {} (homed: {})", s.state, s.is_homed),
            )
        };
        let stay = Step {
            next: self,
            send: None,
            say: None,
        };
        match self {
            Bringup::Discovering if matched && heard && ready => Step {
                next: Bringup::Ready,
                send: None,
                say: Some(format!(
                    "{arm}: matched, enabled and homed: streaming goals"
                )),
            },
            Bringup::Discovering if matched && heard => Step {
                next: Bringup::Enabling { since_ns: now_ns },
                send: Some("enable"),
                say: Some(format!(
                    "{arm}: matched and heard ({}): enable",
                    told(state)
                )),
            },
            Bringup::Discovering => stay,
            Bringup::Enabling { .. } if enabled && ready => Step {
                next: Bringup::Ready,
                send: None,
                say: Some(format!("{arm}: enabled and homed: streaming goals")),
            },
            Bringup::Enabling { .. } if enabled => Step {
                next: Bringup::Homing { since_ns: now_ns },
                send: Some("home"),
                say: Some(format!("{arm}: enabled: home")),
            },
            Bringup::Enabling { since_ns }
                if now_ns.saturating_sub(since_ns) > ENABLE_TIMEOUT_NS =>
            {
                Step {
                    next: Bringup::Enabling { since_ns: now_ns },
                    send: Some("enable"),
                    say: Some(format!(
                        "{arm}: not enabled 5 s after enable ({}): sent again; is the dVRK console powered and its arm not in fault?",
                        told(state)
                    )),
                }
            }
            Bringup::Homing { .. } if ready => Step {
                next: Bringup::Ready,
                send: None,
                say: Some(format!("{arm}: homed: streaming goals")),
            },
            Bringup::Homing { since_ns } if now_ns.saturating_sub(since_ns) > HOME_TIMEOUT_NS => {
                Step {
                    next: Bringup::Homing { since_ns: now_ns },
                    send: Some("home"),
                    say: Some(format!(
                        "{arm}: not homed 30 s after home ({}): sent again",
                        told(state)
                    )),
                }
            }
            Bringup::Ready if state.is_some() && !ready => Step {
                next: Bringup::Lost,
                send: None,
                say: Some(format!(
                    "{arm}: left ENABLED and homed ({}): no goal goes to it; it is enabled again only after a silence and a ResetFault, or a restart of arm_proc",
                    told(state)
                )),
            },
            _ => stay,
        }
    }
}

pub struct CrtkBackend {
    arms: Arms,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl CrtkBackend {
    /// Joins the DDS domain and opens both arms' topics (`names`: left, right); the DDS
    /// thread then brings each arm up and streams its goals every `stream_period`. With
    /// `listen_only` (a dry run) it only hears the arms: no state command, no goal.
    pub fn start(
        domain: u16,
        names: [String; 2],
        stream_period: Duration,
        listen_only: bool,
    ) -> Result<Self, CrtkError> {
        let dp = crtk::participant(domain)?;
        let ends = [
            ControllerArm::open(&dp, &names[0])?,
            ControllerArm::open(&dp, &names[1])?,
        ];
        let arms = channel::arms(stream_period.as_nanos() as u64);
        let stop = Arc::new(AtomicBool::new(false));
        let (channels, stopping) = (arms.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("crtk".into())
            .spawn(move || {
                // The participant lives as long as the thread that uses its endpoints.
                let _dp = dp;
                serve(
                    ends,
                    names,
                    &channels,
                    &stopping,
                    stream_period,
                    listen_only,
                )
            })
            .map_err(|e| CrtkError::Write {
                topic: "(the DDS thread)".into(),
                reason: e.to_string(),
            })?;
        Ok(Self {
            arms,
            stop,
            thread: Some(thread),
        })
    }
}

impl Drop for CrtkBackend {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl ArmBackend for CrtkBackend {
    fn measured(&mut self, now_ns: u64) -> Measurement {
        channel::measurement(&self.arms, now_ns)
    }

    fn command(&mut self, setpoint: &DualPose, restarted_from_ns: [u64; 2], _now_ns: u64) {
        channel::command(&self.arms, setpoint, restarted_from_ns);
    }

    fn withhold(&mut self) {
        channel::withhold(&self.arms);
    }

    fn health(&self) -> BackendHealth {
        channel::health(&self.arms)
    }

    fn resync(&mut self, release_peers: bool) {
        channel::resync(&self.arms, release_peers);
    }
}

/// One arm on the DDS thread.
struct Arm {
    name: String,
    end: ControllerArm,
    bringup: Bringup,
    plausibility: Plausibility,
    state: Option<OperatingState>,
    heard: bool,
    next_send_ns: u64,
}

impl Arm {
    /// After a silence and a ResetFault: the robot may have restarted, disabled. What was
    /// heard of the one before is forgotten, its operating state above all: a restarted dVRK's
    /// measurements can arrive before its state, and the old "ENABLED, homed" would send goals
    /// to an arm that is not enabled.
    fn restart_bringup(&mut self) {
        self.bringup = Bringup::Discovering;
        self.heard = false;
        self.state = None;
    }
}

fn serve(
    ends: [ControllerArm; 2],
    names: [String; 2],
    channels: &Arms,
    stop: &AtomicBool,
    period: Duration,
    listen_only: bool,
) {
    let period_ns = period.as_nanos() as u64;
    let arm = |name, end| Arm {
        name,
        end,
        bringup: Bringup::Discovering,
        plausibility: Plausibility::default(),
        state: None,
        heard: false,
        next_send_ns: 0,
    };
    let ([left, right], [left_name, right_name]) = (ends, names);
    let mut arms = [arm(left_name, left), arm(right_name, right)];
    while !stop.load(Ordering::Relaxed) {
        for (arm, channel) in arms.iter_mut().zip(channels) {
            if listen_only {
                listen_to_arm(arm, channel);
            } else {
                serve_arm(arm, channel, period_ns);
            }
        }
        std::thread::sleep(ROUND);
    }
}

/// One round for one arm: its resync, its measurements and state, its bring-up, its goal.
fn serve_arm(arm: &mut Arm, channel: &ArmChannel, period_ns: u64) {
    if channel.release_peer.swap(false, Ordering::Relaxed) {
        arm.restart_bringup();
    }
    channel::apply_forget(channel, &mut arm.plausibility);
    let ready = arm.bringup == Bringup::Ready;
    take_measurements(arm, channel, ready);
    while let Some(s) = arm.end.operating_state.take() {
        arm.state = Some(s);
    }
    let now = monotonic_ns();
    let matched = arm.end.commands_matched();
    let step = arm
        .bringup
        .step(&arm.name, now, matched, arm.heard, arm.state.as_ref());
    if let Some(line) = &step.say {
        tracing::info!("{line}");
    }
    if let Some(command) = step.send {
        let sent = arm.end.state_command.write(StringStamped {
            header: crtk::Header {
                stamp: crtk::Time::from_secs_f64(now as f64 * 1e-9),
                frame_id: String::new(),
            },
            string: command.into(),
        });
        if let Err(e) = sent {
            tracing::warn!("{e}");
        }
    }
    arm.bringup = step.next;
    if arm.bringup == Bringup::Ready && now >= arm.next_send_ns {
        arm.next_send_ns = now + period_ns;
        send_goal(arm, channel, now);
    }
}

/// A dry run's round for one arm: its measurements reach the loop as they come, whatever
/// state the arm is in; nothing is sent.
fn listen_to_arm(arm: &mut Arm, channel: &ArmChannel) {
    if channel.release_peer.swap(false, Ordering::Relaxed) {
        arm.restart_bringup();
    }
    channel::apply_forget(channel, &mut arm.plausibility);
    take_measurements(arm, channel, true);
    while let Some(s) = arm.end.operating_state.take() {
        arm.state = Some(s);
    }
}

/// Samples taken per topic and round at most: a flood cannot keep the thread from its goals.
const MAX_SAMPLES: usize = 256;

/// The arm's new measurements: counted, checked, and handed to the loop once the arm is ready.
fn take_measurements(arm: &mut Arm, channel: &ArmChannel, ready: bool) {
    let c = &channel.counters;
    for jaw in [false, true] {
        for _ in 0..MAX_SAMPLES {
            let topic = if jaw {
                &mut arm.end.jaw_measured_js
            } else {
                &mut arm.end.measured_js
            };
            let sample = match topic.take_checked() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(_) => {
                    c.malformed.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
            };
            c.received.fetch_add(1, Ordering::Relaxed);
            let Some(measured) = decode(&sample, jaw) else {
                c.malformed.fetch_add(1, Ordering::Relaxed);
                continue;
            };
            arm.heard = true;
            if ready {
                channel::take(channel, &mut arm.plausibility, measured, monotonic_ns());
            }
        }
    }
}

/// A JointState as a measurement: six finite joints, or one finite jaw; None otherwise.
pub fn decode(js: &JointState, jaw: bool) -> Option<Measured> {
    let timestamp_s = js.header.stamp.as_secs_f64();
    if !js.position.iter().all(|p| p.is_finite()) {
        return None;
    }
    match (jaw, js.position.as_slice()) {
        (false, p) if p.len() == 6 => {
            let mut position = [0.0; 6];
            position.copy_from_slice(p);
            Some(Measured::Joints {
                position,
                velocity: [0.0; 6],
                timestamp_s,
            })
        }
        (true, &[position]) => Some(Measured::Jaw {
            position,
            timestamp_s,
        }),
        _ => None,
    }
}

/// The loop's setpoint to the arm, when a goal may go (`ArmChannel::may_send`).
fn send_goal(arm: &mut Arm, channel: &ArmChannel, now: u64) {
    let setpoint = channel.setpoint.load();
    if !channel.may_send(&setpoint, &channel.measured.load(), now) {
        return;
    }
    let c = &channel.counters;
    let stamp = now as f64 * 1e-9;
    let mut delivered = false;
    for sent in [
        arm.end
            .servo_jp
            .write(JointState::goal(&setpoint.joints, stamp)),
        arm.end
            .jaw_servo_jp
            .write(JointState::goal(&[setpoint.jaw], stamp)),
    ] {
        delivered |= sent.is_ok();
        match sent {
            Ok(()) => c.sent.fetch_add(1, Ordering::Relaxed),
            Err(_) => c.send_errors.fetch_add(1, Ordering::Relaxed),
        };
    }
    if delivered {
        channel.goal_sent(now);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    fn state(s: &str, homed: bool) -> OperatingState {
        OperatingState {
            state: s.into(),
            is_homed: homed,
            ..Default::default()
        }
    }

    #[test]
    fn nothing_is_sent_before_the_match_and_the_first_measurement() {
        let b = Bringup::Discovering;
        assert_eq!(b.step("PSM1", S, false, true, None).send, None);
        assert_eq!(b.step("PSM1", S, true, false, None).send, None);
        let s = b.step("PSM1", S, true, true, Some(&state("DISABLED", false)));
        assert_eq!(
            (s.next, s.send),
            (Bringup::Enabling { since_ns: S }, Some("enable"))
        );
    }

    #[test]
    fn enable_then_home_then_goals() {
        let b = Bringup::Enabling { since_ns: S };
        let s = b.step("PSM1", 2 * S, true, true, Some(&state("DISABLED", false)));
        assert_eq!(s.send, None, "waits for the arm");
        let s = b.step("PSM1", 2 * S, true, true, Some(&state("ENABLED", false)));
        assert_eq!(
            (s.next, s.send),
            (Bringup::Homing { since_ns: 2 * S }, Some("home"))
        );
        let s = s
            .next
            .step("PSM1", 3 * S, true, true, Some(&state("ENABLED", true)));
        assert_eq!((s.next, s.send), (Bringup::Ready, None));
        // Already enabled and homed when first heard: no command at all.
        let s = Bringup::Discovering.step("PSM1", S, true, true, Some(&state("ENABLED", true)));
        assert_eq!((s.next, s.send), (Bringup::Ready, None));
    }

    #[test]
    fn an_arm_that_does_not_enable_is_asked_again_and_told_why() {
        let b = Bringup::Enabling { since_ns: S };
        assert_eq!(b.step("PSM2", 5 * S, true, true, None).send, None);
        let s = b.step("PSM2", 7 * S, true, true, Some(&state("FAULT", false)));
        assert_eq!(s.send, Some("enable"));
        assert!(s.say.unwrap().contains("operating_state FAULT"));
    }

    #[test]
    fn an_arm_that_leaves_the_ready_state_is_lost_and_never_enabled_again_by_itself() {
        let s = Bringup::Ready.step("PSM1", S, true, true, Some(&state("FAULT", true)));
        assert_eq!((s.next, s.send), (Bringup::Lost, None));
        let s = Bringup::Lost.step("PSM1", 99 * S, true, true, Some(&state("DISABLED", false)));
        assert_eq!((s.next, s.send), (Bringup::Lost, None));
    }

    #[test]
    fn a_measurement_is_six_finite_joints_or_one_finite_jaw() {
        let js = |p: &[f64]| JointState::goal(p, 2.5);
        assert!(matches!(
            decode(&js(&[0.0, 0.1, 0.12, 0.0, 0.0, 0.0]), false),
            Some(Measured::Joints { timestamp_s, .. }) if timestamp_s == 2.5
        ));
        assert_eq!(decode(&js(&[0.0; 5]), false), None);
        assert_eq!(
            decode(&js(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]), false),
            None
        );
        assert!(matches!(
            decode(&js(&[0.3]), true),
            Some(Measured::Jaw { .. })
        ));
        assert_eq!(decode(&js(&[0.3, 0.2]), true), None);
        assert_eq!(decode(&js(&[f64::INFINITY]), true), None);
    }
}
