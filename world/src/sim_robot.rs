//! The simulated dVRK: every period it processes the commands that arrived (servo_jp,
//! jaw/servo_jp, hold), advances both joint models, and tells its controller measured_js and
//! jaw/measured_js, through one of two front ends: the sawSocketStreamer's UDP, as the shipped
//! streamer configuration does, or the dVRK's ROS 2 CRTK topics over DDS (`front_end`).

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use std::path::PathBuf;

use dvrk::kinematics::Joints;
use dvrk::protocol::{Command, ProtocolError};
use dvrk::psm_model::PsmModel;
use platform::clock::monotonic_ns;
use platform::periodic::{LatePolicy, Periodic, Wake};

use crate::front_end::{Arrived, CrtkFrontEnd, FrontEnd, UdpFrontEnd};
use crate::safety_monitor::{Finding, MonitorCounts, SafetyMonitor};

/// How often the monitor's counts are written to its file, when it has one (a world killed
/// outright leaves counts at most this old).
const MONITOR_WRITE_NS: u64 = 500_000_000;

/// What the robot did, for logs and tests.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RobotSnapshot {
    pub position: [Joints; 2],
    pub setpoint: [Joints; 2],
    pub jaw: [f64; 2],
    pub faulted: [bool; 2],
    pub commands: u64,
    pub refused_datagrams: u64,
    /// Every servo_jp goal received, with its arrival time, when recording is on.
    pub goals: Vec<(u64, usize, Joints)>,
    /// The safety monitor's judgement of every goal so far.
    pub monitor: MonitorCounts,
    /// Goals ignored because the arm was not enabled and homed (CRTK), per arm.
    pub ignored_goals: [u64; 2],
}

/// How the simulated robot runs, beyond its addresses and start pose.
#[derive(Debug, Clone, Default)]
pub struct RobotOptions {
    pub period: Duration,
    /// The joints' first-order lag.
    pub lag: Duration,
    /// Keep every servo_jp goal in the snapshot (tests).
    pub record_goals: bool,
    /// Where the safety monitor's summary line is kept up to date (twice a second and at
    /// stop), so a world that is killed still leaves its counts.
    pub monitor_file: Option<PathBuf>,
}

pub struct SimRobot {
    stop: Arc<AtomicBool>,
    state: Arc<Mutex<RobotSnapshot>>,
    thread: Option<JoinHandle<()>>,
    /// Keeps the monitor's file, off the robot's 2 ms thread (file system calls may block).
    monitor_writer: Option<JoinHandle<()>>,
}

impl SimRobot {
    /// Starts the robot with both arms at `start` (joints and jaws), sending its measurements
    /// from `from` (each PSM's streamer address) every `options.period` to `clients` (the
    /// arm's listen addresses): the sawSocketStreamer's UDP.
    pub fn start(
        from: [SocketAddr; 2],
        clients: [SocketAddr; 2],
        start: ([Joints; 2], [f64; 2]),
        options: RobotOptions,
    ) -> std::io::Result<Self> {
        Self::start_with(Box::new(UdpFrontEnd::bind(from, clients)?), start, options)
    }

    /// Starts the robot on the dVRK's ROS 2 CRTK topics in DDS domain `domain`, its arms named
    /// `names` (left, right): disabled until its controller enables and homes it.
    pub fn start_crtk(
        domain: u16,
        names: [String; 2],
        start: ([Joints; 2], [f64; 2]),
        options: RobotOptions,
    ) -> std::io::Result<Self> {
        let front_end = CrtkFrontEnd::open(domain, names).map_err(std::io::Error::other)?;
        Self::start_with(Box::new(front_end), start, options)
    }

    /// Starts the robot behind `front_end`.
    pub fn start_with(
        front_end: Box<dyn FrontEnd>,
        start: ([Joints; 2], [f64; 2]),
        options: RobotOptions,
    ) -> std::io::Result<Self> {
        let models =
            [0, 1].map(|i| PsmModel::new(start.0[i], start.1[i], options.lag.as_secs_f64()));
        let stop = Arc::new(AtomicBool::new(false));
        let state = Arc::new(Mutex::new(RobotSnapshot::default()));
        let monitor_writer = match options.monitor_file.clone() {
            Some(path) => {
                let (stop, state) = (stop.clone(), state.clone());
                Some(
                    std::thread::Builder::new()
                        .name("sim-robot-monitor".into())
                        .spawn(move || keep_monitor_file(&path, &stop, &state))?,
                )
            }
            None => None,
        };
        let spawned = {
            let (stop, state) = (stop.clone(), state.clone());
            std::thread::Builder::new()
                .name("sim-robot".into())
                .spawn(move || serve(front_end, models, &options, &stop, &state))
        };
        // No robot thread: the monitor's writer, already running, stops too.
        let thread = spawned.inspect_err(|_| stop.store(true, Ordering::Relaxed))?;
        Ok(Self {
            stop,
            state,
            thread: Some(thread),
            monitor_writer,
        })
    }

    pub fn snapshot(&self) -> RobotSnapshot {
        self.state.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Takes the recorded goals out of the snapshot.
    pub fn take_goals(&self) -> Vec<(u64, usize, Joints)> {
        self.state
            .lock()
            .map(|mut s| std::mem::take(&mut s.goals))
            .unwrap_or_default()
    }
}

impl Drop for SimRobot {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        // After the robot's thread: the writer's last write has the final counts.
        if let Some(t) = self.monitor_writer.take() {
            let _ = t.join();
        }
    }
}

/// Writes the monitor's counts to `path` every [`MONITOR_WRITE_NS`] and once more at stop, so
/// that a world killed outright leaves counts at most that old.
fn keep_monitor_file(path: &std::path::Path, stop: &AtomicBool, state: &Mutex<RobotSnapshot>) {
    let counts = || state.lock().map(|s| s.monitor).unwrap_or_default();
    let step = Duration::from_millis(20);
    let mut waited = Duration::ZERO;
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(step);
        waited += step;
        if waited.as_nanos() >= MONITOR_WRITE_NS as u128 {
            waited = Duration::ZERO;
            write_monitor(path, &counts());
        }
    }
    write_monitor(path, &counts());
}

fn serve(
    mut front_end: Box<dyn FrontEnd>,
    mut models: [PsmModel; 2],
    options: &RobotOptions,
    stop: &AtomicBool,
    state: &Mutex<RobotSnapshot>,
) {
    let (period, record_goals) = (options.period, options.record_goals);
    let period_ns = period.as_nanos() as u64;
    let start = monotonic_ns();
    // Late ticks: `CatchUp`. Each tick advances the joint models by one period, so ticks run
    // back to back after a stall keep the simulated arm's time with the clock that stamps its
    // measurements, as a real dVRK's stays; dropping them would slow the simulated arm down
    // against arm_proc's setpoints (more tracking error than the robot shows).
    let mut schedule =
        Periodic::new(period_ns, LatePolicy::CatchUp).first_deadline_at(start + period_ns);
    let (mut commands, mut refused) = (0u64, 0u64);
    let mut goals = Vec::new();
    let mut monitor = SafetyMonitor::default();
    let mut last_read_ns = start;
    while !stop.load(Ordering::Relaxed) {
        let Wake::Tick(_) = schedule.wait() else {
            continue; // a signal: look at the stop flag, then wait for the same deadline
        };
        // One read time for all that this tick reads: the monitor judges a batch against the
        // one before it.
        let arrived_ns = monotonic_ns();
        let gap = arrived_ns.saturating_sub(last_read_ns);
        if gap > 2 * period_ns {
            monitor.robot_stalled(gap - period_ns);
        }
        last_read_ns = arrived_ns;
        for (side, model) in models.iter_mut().enumerate() {
            front_end.receive(side, arrived_ns, &mut |arrived| match arrived {
                Arrived::Command(Command::ServoJp(goal)) => {
                    if let Some(f) = monitor.check_goal(side, &goal, arrived_ns, &model.position) {
                        report_violation(side, &f, &monitor.counts());
                    }
                    model.servo(&goal);
                    if record_goals {
                        goals.push((monotonic_ns(), side, goal));
                    }
                    commands += 1;
                }
                Arrived::Command(Command::JawServoJp(jaw)) => {
                    if let Some(f) = monitor.check_jaw(side, jaw, arrived_ns, model.jaw) {
                        report_violation(side, &f, &monitor.counts());
                    }
                    model.servo_jaw(jaw)
                }
                Arrived::Command(Command::Hold) => {
                    let here = model.position;
                    model.servo(&here);
                }
                Arrived::Refused(e) => {
                    if e == ProtocolError::NotFinite
                        && let Some(f) = monitor.not_finite()
                    {
                        report_violation(side, &f, &monitor.counts());
                    }
                    refused += 1
                }
            });
        }
        let now = monotonic_ns();
        let timestamp = (now - start) as f64 * 1e-9;
        for (side, model) in models.iter_mut().enumerate() {
            model.step(period.as_secs_f64());
            // A client that is not running makes these sends fail: the robot does not care.
            front_end.publish(side, model, now, timestamp);
        }
        if let Ok(mut s) = state.lock() {
            s.position = [models[0].position, models[1].position];
            s.setpoint = [models[0].setpoint, models[1].setpoint];
            s.jaw = [models[0].jaw, models[1].jaw];
            s.faulted = [models[0].fault.is_some(), models[1].fault.is_some()];
            s.commands = commands;
            s.refused_datagrams = refused;
            s.goals.append(&mut goals);
            s.monitor = monitor.counts();
            s.ignored_goals = front_end.ignored_goals();
        }
    }
}

/// Logs a violation: each of the first few of a kind, then every thousandth (a controller that
/// breaks a rule usually breaks it every tick).
fn report_violation(side: usize, f: &Finding, counts: &MonitorCounts) {
    let n = counts.of(f.kind);
    if n <= 10 || n.is_multiple_of(1000) {
        tracing::warn!(
            "safety violation: PSM{} {} joint {}: {:.6} against {:.6} allowed, {:.2} ms after the goal before (number {n} of its kind)",
            side + 1,
            f.kind.name(),
            f.joint + 1,
            f.value,
            f.allowed,
            f.dt_s * 1e3
        );
    }
}

/// Replaces `path` with the monitor's summary line (written aside, then renamed: a reader
/// never sees half a line).
fn write_monitor(path: &std::path::Path, counts: &MonitorCounts) {
    let aside = path.with_extension("tmp");
    let written = std::fs::write(&aside, counts.summary_line() + "\n")
        .and_then(|()| std::fs::rename(&aside, path));
    if let Err(e) = written {
        tracing::warn!("safety monitor file {}: {e}", path.display());
    }
}
