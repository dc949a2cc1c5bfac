//! The sawSocketStreamer backend against a UDP peer written here that speaks the streamer's
//! format (a PSM joint model answering servo_jp with measured_js): commands arrive in the format
//! at the configured rate; thousands of random and malformed datagrams change nothing; when the
//! peer falls silent the arm faults after 30 ms of loop-observed silence and holds.
//!
//! And the link lets no one else in: a forger sending measured_js from another port gets no
//! goal and changes no measurement; measurements that jump beyond the velocity limits are
//! refused, and repeated ones fault the arm without motion; a streamer that restarts on another
//! port is heard only after the silence faulted the arm and a ResetFault followed.

#![allow(clippy::needless_range_loop)]

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::common;

use arm_proc::backend::socket::SocketBackend;
use arm_proc::controller::{Controller, Input};
use arm_proc::primitives::PrimitivePlanner;
use arm_proc::rt::{self, LoopCore, LoopShared};
use bus::messages::{ArmStatus, FaultKind};
use dvrk::link::StreamerAddr;
use dvrk::protocol::{self, Command, Datagram};
use dvrk::psm_model::PsmModel;
use platform::clock::monotonic_ns;
use stack_config::StackConfig;
use test_support::config::TestConfig;
use world::SafetyMonitor;

/// One received datagram: arrival time, arm, decoded command.
type Log = Arc<Mutex<Vec<(u64, usize, Command)>>>;

struct Peer {
    silent: Arc<AtomicBool>,
    /// Sends joints but no jaw: the jaw's datagrams lost or late (each goes on its own).
    jaw_silent: Arc<AtomicBool>,
    /// A jaw angle (f64 bits) the robot's jaw is put at by hand, taken once; NaN = none.
    move_jaw: Arc<AtomicU64>,
    /// The jaw closes no further than this (f64 bits): a strand between the blades.
    jaw_stop: Arc<AtomicU64>,
    /// The simulated dVRK's safety monitor, judging every goal the peer reads.
    monitor: Arc<Mutex<SafetyMonitor>>,
    /// Added to PSM1's joint 2 in every measurement sent (f32 bits): a lying robot.
    offset: Arc<AtomicU32>,
    /// The peer's own sockets (clones), to send from its addresses.
    sockets: [UdpSocket; 2],
    /// The addresses it sends from.
    addrs: [SocketAddr; 2],
    /// When the last measurement went out.
    last_sent_ns: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    log: Log,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Peer {
    /// A streamer for both arms sending measured_js every 2 ms to `arm` addresses, from a port
    /// the kernel picks.
    fn start(arm: [SocketAddr; 2], start: [[f64; 6]; 2]) -> Self {
        Self::start_from(["127.0.0.1:0".parse().unwrap(); 2], arm, start)
    }

    /// Likewise, sending from `from`.
    fn start_from(from: [SocketAddr; 2], arm: [SocketAddr; 2], start: [[f64; 6]; 2]) -> Self {
        Self::start_with(from, arm, start, 1.0, false)
    }

    /// A streamer whose jaws start at `jaw`, sending no jaw measurement while `jaw_silent`.
    fn start_with(
        from: [SocketAddr; 2],
        arm: [SocketAddr; 2],
        start: [[f64; 6]; 2],
        jaw: f64,
        jaw_silent: bool,
    ) -> Self {
        let sockets = from.map(|a| UdpSocket::bind(a).unwrap());
        for s in &sockets {
            s.set_nonblocking(true).unwrap();
        }
        let addrs = [0, 1].map(|i| sockets[i].local_addr().unwrap());
        let clones = [0, 1].map(|i| sockets[i].try_clone().unwrap());
        let (silent, stop, log) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
            Log::default(),
        );
        let offset = Arc::new(AtomicU32::new(0f32.to_bits()));
        let last_sent_ns = Arc::new(AtomicU64::new(0));
        let jaw_silent = Arc::new(AtomicBool::new(jaw_silent));
        let move_jaw = Arc::new(AtomicU64::new(f64::NAN.to_bits()));
        let jaw_stop = Arc::new(AtomicU64::new(f64::NEG_INFINITY.to_bits()));
        let monitor = Arc::new(Mutex::new(SafetyMonitor::default()));
        let thread = {
            let (silent, stop, log, last_sent, offset) = (
                silent.clone(),
                stop.clone(),
                log.clone(),
                last_sent_ns.clone(),
                offset.clone(),
            );
            let (jaw_silent, move_jaw) = (jaw_silent.clone(), move_jaw.clone());
            let (jaw_stop, monitor) = (jaw_stop.clone(), monitor.clone());
            std::thread::spawn(move || {
                let mut models = start.map(|q| PsmModel::new(q, jaw, 0.005));
                // The streamer's clock, from its start (a restarted one starts again at 0).
                let started = Instant::now();
                let mut buf = [0u8; 4096];
                let mut out = Datagram::new();
                let mut last_read_ns = monotonic_ns();
                while !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(2));
                    // As the simulated dVRK judges: one read time for a batch, and the peer's
                    // own stalls are not the arm's silence.
                    let read_ns = monotonic_ns();
                    let gap = read_ns.saturating_sub(last_read_ns);
                    last_read_ns = read_ns;
                    let mut monitor = monitor.lock().unwrap();
                    if gap > 4_000_000 {
                        monitor.robot_stalled(gap - 2_000_000);
                    }
                    let moved =
                        f64::from_bits(move_jaw.swap(f64::NAN.to_bits(), Ordering::Relaxed));
                    if !moved.is_nan() {
                        models
                            .iter_mut()
                            .for_each(|m| (m.jaw, m.jaw_setpoint) = (moved, moved));
                    }
                    for (side, s) in sockets.iter().enumerate() {
                        while let Ok((n, _)) = s.recv_from(&mut buf) {
                            let c = protocol::decode_command(&buf[..n])
                                .expect("the arm sends well-formed commands");
                            let m = &mut models[side];
                            match c {
                                Command::ServoJp(goal) => {
                                    monitor.check_goal(side, &goal, read_ns, &m.position);
                                    m.servo(&goal);
                                }
                                Command::JawServoJp(jaw) => {
                                    monitor.check_jaw(side, jaw, read_ns, m.jaw);
                                    m.servo_jaw(jaw);
                                }
                                _ => {}
                            }
                            log.lock().unwrap().push((monotonic_ns(), side, c));
                        }
                        models[side].step(0.002);
                        let stop_at = f64::from_bits(jaw_stop.load(Ordering::Relaxed));
                        models[side].jaw = models[side].jaw.max(stop_at);
                        if !silent.load(Ordering::Relaxed) {
                            let m = &models[side];
                            let mut position = m.position;
                            if side == 0 {
                                position[1] +=
                                    f32::from_bits(offset.load(Ordering::Relaxed)) as f64;
                            }
                            let stamp = started.elapsed().as_secs_f64();
                            protocol::encode_measured_js(&position, &m.velocity, stamp, &mut out)
                                .unwrap();
                            let _ = s.send_to(out.as_bytes(), arm[side]);
                            if !jaw_silent.load(Ordering::Relaxed) {
                                protocol::encode_jaw_measured_js(m.jaw, stamp, &mut out).unwrap();
                                let _ = s.send_to(out.as_bytes(), arm[side]);
                            }
                            last_sent.store(monotonic_ns(), Ordering::Relaxed);
                        }
                    }
                }
            })
        };
        Self {
            silent,
            jaw_silent,
            move_jaw,
            jaw_stop,
            monitor,
            offset,
            sockets: clones,
            addrs,
            last_sent_ns,
            stop,
            log,
            thread: Some(thread),
        }
    }
}

impl Peer {
    /// Sends `bytes` to the arm from the peer's own address of `side`.
    fn send_raw(&self, side: usize, bytes: &[u8], to: SocketAddr) {
        let _ = self.sockets[side].send_to(bytes, to);
    }

    /// The jaw goals received so far for `side`, oldest first.
    fn jaw_goals_to(&self, side: usize) -> Vec<f64> {
        self.log
            .lock()
            .unwrap()
            .iter()
            .filter_map(|(_, s, c)| match c {
                Command::JawServoJp(jaw) if *s == side => Some(*jaw),
                _ => None,
            })
            .collect()
    }

    fn goals_to(&self, side: usize) -> usize {
        self.log
            .lock()
            .unwrap()
            .iter()
            .filter(|(_, s, c)| *s == side && matches!(c, Command::ServoJp(_)))
            .count()
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// This VM sometimes stops a thread for over 30 ms: when it stops the peer's, the arm rightly
/// faults on the silent robot before the test means it to. Such a fault is reset (as a planner
/// would) and the step retried; any other fault fails the test.
fn recover_from_stall(shared: &LoopShared) -> bool {
    let report = shared.report.load();
    if report.status != ArmStatus::Fault {
        return false;
    }
    let reason = report.fault.as_str();
    assert!(
        reason.starts_with("no measurement"),
        "unexpected fault: {reason}"
    );
    eprintln!("the peer was stalled ({reason}); resetting");
    shared.inputs.push(Input::Reset(0)).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    true
}

/// The default configuration's streamer: this host, any port.
fn any_port() -> StreamerAddr {
    "127.0.0.1".parse().unwrap()
}

fn wait_until(limit: Duration, mut f: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    false
}

#[test]
fn streams_goals_survives_garbage_and_faults_when_the_robot_falls_silent() {
    let config = StackConfig::defaults().unwrap();
    let planner = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
    let listen: [SocketAddr; 2] = [
        "127.0.0.1:48161".parse().unwrap(),
        "127.0.0.1:48162".parse().unwrap(),
    ];
    let stream_period = Duration::from_millis(10);
    let backend = SocketBackend::start(listen, [any_port(); 2], stream_period).unwrap();
    let controller = Controller::new(1e-3, 0.030);
    let shared = Arc::new(LoopShared::new(*controller.report()));
    let loop_thread = {
        let shared = shared.clone();
        std::thread::spawn(move || {
            let mut core = LoopCore {
                controller,
                backend,
                lateness: Default::default(),
            };
            rt::run(&mut core, &shared, 1_000_000, 0);
        })
    };
    let peer = Peer::start(listen, planner.workcell.home_joints);

    // 1. The loop starts from the measured joints and streams goals at the configured rate.
    wait_commanding(&shared);
    peer.log.lock().unwrap().clear();
    std::thread::sleep(Duration::from_millis(2000));
    let goals: Vec<_> = peer
        .log
        .lock()
        .unwrap()
        .iter()
        .filter(|(_, side, c)| *side == 0 && matches!(c, Command::ServoJp(_)))
        .cloned()
        .collect();
    let jaw_goals = peer
        .log
        .lock()
        .unwrap()
        .iter()
        .filter(|(_, side, c)| *side == 0 && matches!(c, Command::JawServoJp(_)))
        .count();
    // 100 per second at a 10 ms period, never more; this VM's stalls (it loses up to ~10% of
    // wall time) can cost some.
    assert!(
        (150..=204).contains(&goals.len()),
        "{} servo_jp in 2 s",
        goals.len()
    );
    assert!(
        (150..=204).contains(&jaw_goals),
        "{jaw_goals} jaw/servo_jp in 2 s"
    );
    let Command::ServoJp(first) = goals[0].2 else {
        unreachable!()
    };
    for j in 0..6 {
        assert!(
            (first[j] - planner.workcell.home_joints[0][j]).abs() < 1e-6,
            "starts from the measured joints"
        );
    }

    // 2. Thousands of random, malformed, oversized and unexpected datagrams, from the pinned
    // streamer's own address (from anyone else they would not even be read).
    let mut seed = 0x9e3779b97f4a7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let templates: [&[u8]; 6] = [
        b"{\"measured_js\":{\"Position\":[0,0,0]}}",
        b"{\"measured_js\":{\"Position\":[1e999,0,0,0,0,0]}}",
        b"{\"setpoint_cp\":{\"Position\":{}}}",
        b"{\"measured_js\":{\"Position\":[0.1,0.1,0.1,0.1,0.1,0.1],\"Valid\":false}}",
        b"{\"measured_js\":",
        b"null",
    ];
    let before = shared.health.load();
    let sent = 5000;
    for i in 0..sent {
        let len = (next() % 1500) as usize;
        let mut d: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        if i % 3 == 0 {
            d = templates[(next() % templates.len() as u64) as usize].to_vec();
        }
        if i % 17 == 0 {
            d = vec![b' '; 1500];
        }
        let side = (i % 2) as usize;
        peer.send_raw(side, &d, listen[side]);
        if i % 50 == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    recover_from_stall(&shared);
    let after = shared.health.load();
    let refused = (after.malformed + after.oversized + after.unexpected)
        - (before.malformed + before.oversized + before.unexpected);
    assert!(refused >= sent * 9 / 10, "refused {refused} of {sent}");
    assert!(after.oversized > before.oversized && after.unexpected > before.unexpected);
    let report = shared.report.load();
    assert!(
        report.commanding && report.status != ArmStatus::Fault,
        "{}",
        report.fault.as_str()
    );

    // 3. Start a slow primitive, then let the robot fall silent mid-motion.
    let command = common::node_deletion(1, 0.0, 0.0, -0.04);
    let mut running = false;
    for _ in 0..3 {
        let plan = planner
            .plan(&command, &shared.report.load().setpoint)
            .unwrap();
        shared.inputs.push(Input::Execute(Box::new(plan))).unwrap();
        std::thread::sleep(Duration::from_millis(500));
        if !recover_from_stall(&shared) {
            running = true;
            break;
        }
    }
    assert!(running);
    assert_eq!(shared.report.load().status, ArmStatus::Busy);
    peer.silent.store(true, Ordering::Relaxed);
    // Poll for the fault, noting this thread's own worst gap between polls: the VM stalls the
    // watching thread too, and that delays when the fault is seen.
    let mut poll_gap_ns = 0u64;
    let mut last_poll = monotonic_ns();
    let poll_start = last_poll;
    while shared.report.load().status != ArmStatus::Fault {
        assert!(
            monotonic_ns() - poll_start < 2_000_000_000,
            "no fault within 2 s of silence"
        );
        std::thread::sleep(Duration::from_millis(1));
        let now = monotonic_ns();
        poll_gap_ns = poll_gap_ns.max(now - last_poll);
        last_poll = now;
    }
    let fault_seen = monotonic_ns();
    let poll_gap_ms = poll_gap_ns as f64 / 1e6;
    let report = shared.report.load();
    let reason = report.fault.as_str().to_string();
    assert!(reason.starts_with("no measurement for"), "{reason}");
    assert_eq!(report.fault_kind, FaultKind::MeasurementGap);
    // The watchdog fired after 30 ms of silence seen by the loop: 30 or 31 ticks of 1 ms...
    assert!(
        reason.contains("(30 loop ticks") || reason.contains("(31 loop ticks"),
        "{reason}"
    );
    // ... so, in wall time, 30 ms after the last measurement went out, plus at most the loop's
    // own worst lateness (this VM stalls for tens of ms at times), the watcher's worst poll gap
    // and a few ms.
    let worst_late_ms = shared.timing.load().max_lateness_ns as f64 / 1e6;
    let took_ms = (fault_seen - peer.last_sent_ns.load(Ordering::Relaxed)) as f64 / 1e6;
    assert!(
        took_ms >= 30.0 && took_ms <= 30.0 + worst_late_ms + poll_gap_ms + 8.0,
        "fault {took_ms:.1} ms after the last measurement (loop worst lateness {worst_late_ms:.1} ms, watcher poll gap {poll_gap_ms:.1} ms)"
    );

    // 4. Holding: nothing is streamed after a silence (the robot holds its last goal; it may
    // come back restarted elsewhere, and the held setpoint would be a jump to it).
    std::thread::sleep(Duration::from_millis(50));
    peer.log.lock().unwrap().clear();
    std::thread::sleep(Duration::from_millis(500));
    let streamed = peer
        .log
        .lock()
        .unwrap()
        .iter()
        .filter(|(_, _, c)| matches!(c, Command::ServoJp(_)))
        .count();
    assert_eq!(
        streamed, 0,
        "goals streamed while faulted by the silence ({reason})"
    );
    assert_eq!(shared.report.load().status, ArmStatus::Fault);

    shared.stop.store(true, Ordering::Relaxed);
    loop_thread.join().unwrap();
    drop(peer);
}

/// Both PSMs' home joints in the default workcell.
fn home_joints() -> [[f64; 6]; 2] {
    let config = StackConfig::defaults().unwrap();
    PrimitivePlanner::new(&config.arm, config.workspace.table)
        .unwrap()
        .workcell
        .home_joints
}

/// Waits (up to 5 s) until the loop commands from a first measurement.
fn wait_commanding(shared: &LoopShared) {
    assert!(
        wait_until(Duration::from_secs(5), || shared.report.load().commanding),
        "no measurement taken in 5 s"
    );
}

/// The loop on a socket backend hearing `streamers`, with a measurement timeout of `timeout_s`.
fn start_loop(
    listen: [SocketAddr; 2],
    streamers: [StreamerAddr; 2],
    timeout_s: f64,
) -> (Arc<LoopShared>, std::thread::JoinHandle<()>) {
    let backend = SocketBackend::start(listen, streamers, Duration::from_millis(10)).unwrap();
    let controller = Controller::new(1e-3, timeout_s);
    let shared = Arc::new(LoopShared::new(*controller.report()));
    let thread = {
        let shared = shared.clone();
        std::thread::spawn(move || {
            let mut core = LoopCore {
                controller,
                backend,
                lateness: Default::default(),
            };
            rt::run(&mut core, &shared, 1_000_000, 0);
        })
    };
    (shared, thread)
}

fn stop_loop(shared: &LoopShared, thread: std::thread::JoinHandle<()>) {
    shared.stop.store(true, Ordering::Relaxed);
    thread.join().unwrap();
}

/// A local process that binds a port of its own and sends measured_js claiming `joints` to
/// both arms every 10 ms for `for_ms`; returns how many it sent and how many datagrams it got.
fn forge(to: [SocketAddr; 2], joints: [f64; 6], for_ms: u64) -> (u64, u64) {
    let forger = UdpSocket::bind("127.0.0.1:0").unwrap();
    forger.set_nonblocking(true).unwrap();
    let mut out = Datagram::new();
    let mut buf = [0u8; 4096];
    let (mut sent, mut received) = (0, 0);
    let end = Instant::now() + Duration::from_millis(for_ms);
    let drain = |received: &mut u64, buf: &mut [u8]| {
        while forger.recv_from(buf).is_ok() {
            *received += 1;
        }
    };
    while Instant::now() < end {
        for addr in to {
            protocol::encode_measured_js(&joints, &[0.0; 6], 0.0, &mut out).unwrap();
            if forger.send_to(out.as_bytes(), addr).is_ok() {
                sent += 1;
            }
        }
        drain(&mut received, &mut buf);
        std::thread::sleep(Duration::from_millis(10));
    }
    // Goals are streamed every 10 ms: any meant for the forger would have come by now.
    std::thread::sleep(Duration::from_millis(100));
    drain(&mut received, &mut buf);
    (sent, received)
}

fn assert_measured_is(shared: &LoopShared, want: [[f64; 6]; 2], what: &str) {
    let m = shared.report.load().measured;
    for side in 0..2 {
        for j in 0..6 {
            assert!(
                (m.joints[side][j] - want[side][j]).abs() < 1e-3,
                "{what}: PSM{} joint {} measured {} (the streamer's {})",
                side + 1,
                j + 1,
                m.joints[side][j],
                want[side][j]
            );
        }
    }
}

#[test]
fn a_forger_on_another_port_gets_no_goal_and_changes_no_measurement() {
    let home = home_joints();
    let listen: [SocketAddr; 2] = [
        "127.0.0.1:48163".parse().unwrap(),
        "127.0.0.1:48164".parse().unwrap(),
    ];
    let (shared, thread) = start_loop(listen, [any_port(); 2], 0.150);
    let peer = Peer::start(listen, home);
    wait_commanding(&shared);
    let before = shared.health.load();
    let goals_before = peer.goals_to(0);

    // In-limit joints, far from the robot's: taken, they would make the controller's tracking
    // and every later plan start from a false pose.
    let (forged, received) = forge(listen, [0.0; 6], 2000);
    assert!(forged >= 200, "{forged} forged");
    assert_eq!(received, 0, "goals delivered to the forger");
    let after = shared.health.load();
    assert_eq!(after.from_unknown - before.from_unknown, forged);
    assert_measured_is(&shared, home, "after the forgery");
    assert!(
        peer.goals_to(0) - goals_before >= 100,
        "the streamer kept its goals"
    );
    stop_loop(&shared, thread);
}

#[test]
fn a_fixed_streamer_port_is_heard_alone_even_before_the_streamer_starts() {
    let home = home_joints();
    let listen: [SocketAddr; 2] = [
        "127.0.0.1:48165".parse().unwrap(),
        "127.0.0.1:48166".parse().unwrap(),
    ];
    let streamers: [StreamerAddr; 2] = [
        "127.0.0.1:48175".parse().unwrap(),
        "127.0.0.1:48176".parse().unwrap(),
    ];
    let (shared, thread) = start_loop(listen, streamers, 0.150);
    // The forger is first: with a kernel-picked streamer port it would have been pinned.
    let (forged, received) = forge(listen, home[0], 300);
    assert_eq!(received, 0);
    assert_eq!(shared.health.load().from_unknown, forged);
    assert!(!shared.report.load().commanding, "moved on a forged pose");
    let _peer = Peer::start_from(streamers.map(|s| s.bind_address()), listen, home);
    wait_commanding(&shared);
    assert_measured_is(&shared, home, "from the streamer");
    stop_loop(&shared, thread);
}

#[test]
fn jumps_beyond_the_velocity_limits_are_refused_and_fault_without_motion() {
    let home = home_joints();
    let listen: [SocketAddr; 2] = [
        "127.0.0.1:48167".parse().unwrap(),
        "127.0.0.1:48168".parse().unwrap(),
    ];
    let (shared, thread) = start_loop(listen, [any_port(); 2], 0.150);
    let peer = Peer::start(listen, home);
    wait_commanding(&shared);
    let held_setpoint = shared.report.load().setpoint;

    // The streamer now says PSM1's pitch is 0.5 rad away, from one 2 ms datagram to the next.
    peer.offset.store(0.5f32.to_bits(), Ordering::Relaxed);
    assert!(wait_until(Duration::from_secs(2), || shared
        .report
        .load()
        .status
        == ArmStatus::Fault));
    let report = shared.report.load();
    assert_eq!(
        report.fault_kind,
        FaultKind::ImplausibleMeasurement,
        "{}",
        report.fault.as_str()
    );
    let reason = report.fault.as_str();
    assert!(
        reason.starts_with("PSM1 sent ") && reason.contains("implausible"),
        "{reason}"
    );
    assert!(shared.health.load().implausible >= 3);
    assert_measured_is(&shared, home, "after the jumps");
    // Holding: the goals streamed stay the setpoint of before. A goal the socket thread sent
    // just before the fault may still be on its way (a loaded machine delays the peer's
    // reads): let it land before the log is cleared.
    std::thread::sleep(Duration::from_millis(50));
    peer.log.lock().unwrap().clear();
    std::thread::sleep(Duration::from_millis(300));
    let goals: Vec<[f64; 6]> = peer
        .log
        .lock()
        .unwrap()
        .iter()
        .filter_map(|(_, side, c)| match c {
            Command::ServoJp(g) if *side == 0 => Some(*g),
            _ => None,
        })
        .collect();
    // Holding: nothing is streamed while the measurements are not to be trusted (the robot
    // holds its last goal, the setpoint of before).
    assert!(goals.is_empty(), "{} goals while holding", goals.len());
    assert_eq!(shared.report.load().setpoint, held_setpoint, "moved");

    // The robot tells the truth again; the fault stays latched until a reset, which completes
    // from a fresh measurement.
    peer.offset.store(0f32.to_bits(), Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(shared.report.load().status, ArmStatus::Fault);
    shared.inputs.push(Input::Reset(11)).unwrap();
    assert!(wait_until(Duration::from_secs(2), || {
        let r = shared.report.load();
        r.status == ArmStatus::Done && r.command_id == 11
    }));
    assert_measured_is(&shared, home, "after the reset");
    stop_loop(&shared, thread);
}

#[test]
fn a_restarted_streamer_is_heard_only_after_the_silence_faulted_and_a_reset() {
    let home = home_joints();
    let listen: [SocketAddr; 2] = [
        "127.0.0.1:48169".parse().unwrap(),
        "127.0.0.1:48170".parse().unwrap(),
    ];
    let (shared, thread) = start_loop(listen, [any_port(); 2], 0.030);
    let first = Peer::start(listen, home);
    wait_commanding(&shared);
    first.silent.store(true, Ordering::Relaxed);
    assert!(wait_until(Duration::from_secs(2), || shared
        .report
        .load()
        .fault_kind
        == FaultKind::MeasurementGap));
    // The streamer comes back on other ports: refused while the fault stands.
    let second = Peer::start(listen, home);
    assert_ne!(second.addrs, first.addrs);
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(second.goals_to(0), 0);
    assert!(shared.health.load().from_unknown > 0);
    assert_eq!(shared.report.load().status, ArmStatus::Fault);
    // A ResetFault re-pins: the new streamer is heard and gets the goals.
    let first_goals = first.goals_to(0);
    shared.inputs.push(Input::Reset(5)).unwrap();
    assert!(wait_until(Duration::from_secs(2), || {
        let r = shared.report.load();
        r.status == ArmStatus::Done && r.command_id == 5
    }));
    assert!(wait_until(Duration::from_secs(2), || second.goals_to(0) >= 10));
    // (A goal already on its way when the pin moved may still reach the old address.)
    assert!(first.goals_to(0) <= first_goals + 1);
    stop_loop(&shared, thread);
}

/// The jaw's step limit per loop tick (1 kHz): how far a first jaw goal may be from the jaw.
const JAW_STEP: f64 = dvrk::kinematics::JAW_VELOCITY_LIMIT * 1e-3;

/// Asserts that the first jaw goal of each arm after the log was cleared is the robot's jaw.
fn assert_first_jaw_goals_are(peer: &Peer, jaw: f64, what: &str) {
    for side in 0..2 {
        assert!(
            wait_until(Duration::from_secs(2), || !peer
                .jaw_goals_to(side)
                .is_empty()),
            "{what}: no jaw goal for PSM{}",
            side + 1
        );
        let first = peer.jaw_goals_to(side)[0];
        assert!(
            (first - jaw).abs() <= JAW_STEP,
            "{what}: PSM{}'s first jaw goal {first:.4} rad, the measured jaw {jaw:.4} rad (step limit {JAW_STEP:.4})",
            side + 1
        );
    }
}

/// Sends ResetFault `id` while `peer` holds its jaw datagrams back: no jaw goal may go out
/// before the jaw is measured again; then the jaw comes, the reset completes, and the first jaw
/// goal of each arm is the robot's jaw, `jaw`.
fn reset_then_expect_the_measured_jaw(
    shared: &LoopShared,
    peer: &Peer,
    id: u64,
    jaw: f64,
    what: &str,
) {
    shared.inputs.push(Input::Reset(id)).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    assert!(
        peer.jaw_goals_to(0).is_empty(),
        "{what}: jaw goals streamed before the jaw was measured again: first {:.4} rad against the robot's {jaw}",
        peer.jaw_goals_to(0)[0]
    );
    peer.jaw_silent.store(false, Ordering::Relaxed);
    wait_reset_done(shared, id);
    assert_first_jaw_goals_are(peer, jaw, what);
}

/// Waits (up to 2 s) until ResetFault `id` is done.
fn wait_reset_done(shared: &LoopShared, id: u64) {
    assert!(
        wait_until(Duration::from_secs(2), || {
            let r = shared.report.load();
            r.status == ArmStatus::Done && r.command_id == id
        }),
        "the reset {id} did not complete"
    );
}

/// Waits for the silence fault of a robot gone silent.
fn wait_silence_fault(shared: &LoopShared) {
    assert!(wait_until(Duration::from_secs(2), || shared
        .report
        .load()
        .fault_kind
        == FaultKind::MeasurementGap));
}

// The jaw's measurement comes in a datagram of its own, after the joints'. The three tests below
// hold the jaw's datagrams back while the joints already come, as a lossy or reordering link
// does, and check that the first jaw goal is the jaw the robot reports, not the jaw arm_proc
// knew before (none at all at a cold start).

#[test]
fn the_first_jaw_goal_at_a_cold_start_is_the_measured_jaw() {
    let home = home_joints();
    let listen: [SocketAddr; 2] = [
        "127.0.0.1:48177".parse().unwrap(),
        "127.0.0.1:48178".parse().unwrap(),
    ];
    let (shared, thread) = start_loop(listen, [any_port(); 2], 0.150);
    let any = ["127.0.0.1:0".parse().unwrap(); 2];
    let peer = Peer::start_with(any, listen, home, 0.6, true);
    std::thread::sleep(Duration::from_millis(100));
    assert!(
        peer.jaw_goals_to(0).is_empty() && peer.goals_to(0) == 0,
        "goals streamed before the jaw was ever measured (first jaw goal {:?})",
        peer.jaw_goals_to(0).first()
    );
    peer.jaw_silent.store(false, Ordering::Relaxed);
    wait_commanding(&shared);
    assert_first_jaw_goals_are(&peer, 0.6, "cold start");
    stop_loop(&shared, thread);
}

#[test]
fn the_first_jaw_goal_after_a_measurement_gap_is_the_measured_jaw() {
    let home = home_joints();
    let listen: [SocketAddr; 2] = [
        "127.0.0.1:48179".parse().unwrap(),
        "127.0.0.1:48180".parse().unwrap(),
    ];
    let (shared, thread) = start_loop(listen, [any_port(); 2], 0.030);
    let any = ["127.0.0.1:0".parse().unwrap(); 2];
    let peer = Peer::start_with(any, listen, home, 0.6, false);
    wait_commanding(&shared);
    peer.silent.store(true, Ordering::Relaxed);
    wait_silence_fault(&shared);
    // The jaw moved while the robot was silent (its own GUI, a hand); the robot comes back with
    // the joints first.
    peer.move_jaw.store(0.2f64.to_bits(), Ordering::Relaxed);
    peer.jaw_silent.store(true, Ordering::Relaxed);
    peer.silent.store(false, Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(20));
    peer.log.lock().unwrap().clear();
    reset_then_expect_the_measured_jaw(&shared, &peer, 3, 0.2, "after a measurement gap");
    stop_loop(&shared, thread);
}

#[test]
fn the_first_jaw_goal_after_a_robot_restart_is_the_measured_jaw() {
    let home = home_joints();
    let listen: [SocketAddr; 2] = [
        "127.0.0.1:48181".parse().unwrap(),
        "127.0.0.1:48182".parse().unwrap(),
    ];
    let (shared, thread) = start_loop(listen, [any_port(); 2], 0.030);
    let any: [SocketAddr; 2] = ["127.0.0.1:0".parse().unwrap(); 2];
    let first = Peer::start_with(any, listen, home, -0.3, false);
    wait_commanding(&shared);
    first.silent.store(true, Ordering::Relaxed);
    wait_silence_fault(&shared);
    // The robot restarted, on other ports, its jaws at their start; the jaw's datagrams lag.
    let second = Peer::start_with(any, listen, home, 0.5, true);
    std::thread::sleep(Duration::from_millis(20));
    reset_then_expect_the_measured_jaw(&shared, &second, 4, 0.5, "after a robot restart");
    stop_loop(&shared, thread);
    drop(first);
}

#[test]
fn a_robot_restarted_elsewhere_within_the_timeout_gets_no_goal_until_a_reset() {
    let home = home_joints();
    let listen: [SocketAddr; 2] = [
        "127.0.0.1:48183".parse().unwrap(),
        "127.0.0.1:48184".parse().unwrap(),
    ];
    let (shared, thread) = start_loop(listen, [any_port(); 2], 0.150);
    let mut peer = Peer::start(listen, home);
    wait_commanding(&shared);
    // Each time, the robot restarts on the same ports within the measurement timeout: with
    // PSM1's first joint elsewhere (its home after a restart), a jump the link refuses; or at
    // the same pose, which only the streamer's clock, from zero again, tells. A goal of the
    // held setpoint in the few ms before the refusals fault the arm would be a jump for the
    // new robot (without the rule, about one restart in two lets one out), and a motion under
    // way would go on from where the old robot was.
    for round in 0..6 {
        let mut at = home;
        at[0][0] += if (round / 2) % 2 == 0 { 0.5 } else { 0.0 };
        let from = peer.addrs;
        drop(peer);
        // A restart takes time (the launcher's first restart delay is 0.1 s, a dVRK console
        // takes seconds), here less than the measurement timeout: goals streamed meanwhile
        // would reach the new robot before it says where it is.
        std::thread::sleep(Duration::from_millis(50));
        peer = Peer::start_from(from, listen, at);
        assert!(
            wait_until(Duration::from_secs(2), || shared.report.load().fault_kind
                == FaultKind::ImplausibleMeasurement),
            "round {round}: {:?}",
            shared.report.load().fault.as_str()
        );
        std::thread::sleep(Duration::from_millis(30));
        let goals: Vec<[f64; 6]> = peer
            .log
            .lock()
            .unwrap()
            .iter()
            .filter_map(|(_, side, c)| match c {
                Command::ServoJp(g) if *side == 0 => Some(*g),
                _ => None,
            })
            .collect();
        assert!(
            goals.is_empty(),
            "round {round}: {} goals to the restarted robot before a reset (first: joint 1 {:.3} rad, the robot's {:.3})",
            goals.len(),
            goals[0][0],
            at[0][0]
        );
        let id = 20 + round as u64;
        shared.inputs.push(Input::Reset(id)).unwrap();
        wait_reset_done(&shared, id);
        assert!(wait_until(Duration::from_secs(2), || peer.goals_to(0) > 0));
        let first = peer
            .log
            .lock()
            .unwrap()
            .iter()
            .find_map(|(_, side, c)| match c {
                Command::ServoJp(g) if *side == 0 => Some(*g),
                _ => None,
            });
        let first = first.unwrap();
        assert!(
            (first[0] - at[0][0]).abs() < 1e-3,
            "round {round}: the first goal after the reset {:.4} rad, the robot's {:.4}",
            first[0],
            at[0][0]
        );
    }
    stop_loop(&shared, thread);
}

/// The host stops all of arm_proc (SIGSTOP: a starved 2-core machine did it for over 100 ms in
/// the suite's campaign) while both jaws are closed on a strand that stops them short of their
/// goal. The robot runs on and settles. When arm_proc runs again, whichever of its threads
/// wakes first, the robot's first goal is where it settled: the safety monitor counts no jump
/// after the silence (the link's thread had sent the held setpoint, a squeeze 0.45 rad past
/// the measured jaw). Then the jaws close onto the strand again, and the primitive ends.
#[test]
fn an_arm_proc_stopped_by_its_host_resumes_where_the_robot_settled() {
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_stopped".into());
    let path = TestConfig::new("t_arm_stopped")
        .ports([48193, 48194])
        .set("arm.node_deletion_s", 8.0)
        .written();
    let config = StackConfig::load(&path).unwrap();
    let listen = [config.arm.left_listen, config.arm.right_listen];
    let home = home_joints();
    let jaw_open = config.arm.jaw_open_deg.to_radians();
    let strand: f64 = 0.1; // where the strand stops the blades, rad: 0.45 short of jaw_closed_deg
    let peer = Peer::start_with(
        ["127.0.0.1:0".parse().unwrap(); 2],
        listen,
        home,
        jaw_open,
        false,
    );
    peer.jaw_stop.store(strand.to_bits(), Ordering::Relaxed);
    let node = bus::ipc::IpcNode::new(
        "arm_stopped_probe",
        bus::ipc::StreamSettings::from_config(&config.ipc),
    )
    .unwrap();
    let mut arm = planner_proc::ArmLink::open(&node, 11).unwrap();
    let mut arm_proc = common::start_arm(path.path());
    assert!(arm.wait_for_arm(Duration::from_secs(10)).unwrap());
    let actions = common::node_deletion_actions(0.01, 0.3, -0.04);
    let id = arm
        .send(bus::messages::PrimitiveKind::NodeDeletion, actions, 0)
        .unwrap();

    let squeezing = |side| {
        peer.jaw_goals_to(side)
            .last()
            .is_some_and(|&jaw| jaw < strand - 0.3)
    };
    let mut stops = 0;
    for _ in 0..4 {
        assert!(
            wait_until(Duration::from_secs(8), || squeezing(0) && squeezing(1)),
            "the jaws never closed on the strand again (last PSM2 jaw goal {:?})",
            peer.jaw_goals_to(1).last()
        );
        let gap_start = monotonic_ns();
        arm_proc.signal(libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(150));
        arm_proc.signal(libc::SIGCONT);
        stops += 1;
        // The robot heard nothing for 100 ms or more: what the monitor calls a silence.
        let heard_during = peer
            .log
            .lock()
            .unwrap()
            .iter()
            .filter(|(t, _, _)| *t > gap_start + 20_000_000 && *t < gap_start + 140_000_000)
            .count();
        assert_eq!(heard_during, 0, "a stopped arm_proc sent goals");
        std::thread::sleep(Duration::from_millis(250));
    }
    let outcome = arm.await_outcome(id, Duration::from_secs(15)).unwrap();
    let counts = peer.monitor.lock().unwrap().counts();
    assert_eq!(
        counts.total_violations(),
        0,
        "after {stops} stops: {}",
        counts.summary_line()
    );
    assert_eq!(outcome, planner_proc::Outcome::Done);
    drop(arm_proc);
}
