//! The simulated dVRK: every period it processes the datagrams that arrived (servo_jp,
//! jaw/servo_jp, hold), advances both joint models, and sends measured_js and jaw/measured_js
//! to the client's address, as the shipped sawSocketStreamer configuration does.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use dvrk::kinematics::Joints;
use dvrk::protocol::{self, Command, Datagram};
use dvrk::psm_model::PsmModel;
use platform::clock::monotonic_ns;
use platform::periodic::{LatePolicy, Periodic, Wake};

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
}

pub struct SimRobot {
    stop: Arc<AtomicBool>,
    state: Arc<Mutex<RobotSnapshot>>,
    thread: Option<JoinHandle<()>>,
}

impl SimRobot {
    /// Starts the robot with both arms at `start` (joints and jaws), sending its measurements
    /// from `from` (each PSM's streamer address) every `period` to `clients` (the arm's listen
    /// addresses).
    pub fn start(
        from: [SocketAddr; 2],
        clients: [SocketAddr; 2],
        start: ([Joints; 2], [f64; 2]),
        period: Duration,
        lag: Duration,
        record_goals: bool,
    ) -> std::io::Result<Self> {
        let bind = |a: SocketAddr| {
            UdpSocket::bind(a).map_err(|e| {
                std::io::Error::new(
                    e.kind(),
                    format!("cannot bind the streamer address {a}: {e}"),
                )
            })
        };
        let sockets = [bind(from[0])?, bind(from[1])?];
        for s in &sockets {
            s.set_nonblocking(true)?;
        }
        let models = [0, 1].map(|i| PsmModel::new(start.0[i], start.1[i], lag.as_secs_f64()));
        let stop = Arc::new(AtomicBool::new(false));
        let state = Arc::new(Mutex::new(RobotSnapshot::default()));
        let thread = {
            let (stop, state) = (stop.clone(), state.clone());
            std::thread::Builder::new()
                .name("sim-robot".into())
                .spawn(move || {
                    serve(
                        sockets,
                        clients,
                        models,
                        period,
                        record_goals,
                        &stop,
                        &state,
                    )
                })?
        };
        Ok(Self {
            stop,
            state,
            thread: Some(thread),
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
    }
}

fn serve(
    sockets: [UdpSocket; 2],
    clients: [SocketAddr; 2],
    mut models: [PsmModel; 2],
    period: Duration,
    record_goals: bool,
    stop: &AtomicBool,
    state: &Mutex<RobotSnapshot>,
) {
    let period_ns = period.as_nanos() as u64;
    let start = monotonic_ns();
    // Late ticks: `CatchUp`. Each tick advances the joint models by one period, so ticks run
    // back to back after a stall keep the simulated arm's time with the clock that stamps its
    // measurements, as a real dVRK's stays; dropping them would slow the simulated arm down
    // against arm_proc's setpoints (more tracking error than the robot shows).
    let mut schedule =
        Periodic::new(period_ns, LatePolicy::CatchUp).first_deadline_at(start + period_ns);
    let mut buf = [0u8; 4096];
    let mut out = Datagram::new();
    let (mut commands, mut refused) = (0u64, 0u64);
    let mut goals = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        let Wake::Tick(_) = schedule.wait() else {
            continue; // a signal: look at the stop flag, then wait for the same deadline
        };
        for (side, socket) in sockets.iter().enumerate() {
            while let Ok((n, _)) = socket.recv_from(&mut buf) {
                match protocol::decode_command(&buf[..n]) {
                    Ok(Command::ServoJp(goal)) => {
                        models[side].servo(&goal);
                        if record_goals {
                            goals.push((monotonic_ns(), side, goal));
                        }
                        commands += 1;
                    }
                    Ok(Command::JawServoJp(jaw)) => models[side].servo_jaw(jaw),
                    Ok(Command::Hold) => {
                        let here = models[side].position;
                        models[side].servo(&here);
                    }
                    Err(_) => refused += 1,
                }
            }
        }
        let now = monotonic_ns();
        let timestamp = (now - start) as f64 * 1e-9;
        for (side, model) in models.iter_mut().enumerate() {
            model.step(period.as_secs_f64());
            // A client that is not running makes these sends fail: the robot does not care.
            if protocol::encode_measured_js(&model.position, &model.velocity, timestamp, &mut out)
                .is_ok()
            {
                let _ = sockets[side].send_to(out.as_bytes(), clients[side]);
            }
            if protocol::encode_jaw_measured_js(model.jaw, timestamp, &mut out).is_ok() {
                let _ = sockets[side].send_to(out.as_bytes(), clients[side]);
            }
        }
        if let Ok(mut s) = state.lock() {
            s.position = [models[0].position, models[1].position];
            s.setpoint = [models[0].setpoint, models[1].setpoint];
            s.jaw = [models[0].jaw, models[1].jaw];
            s.faulted = [models[0].fault.is_some(), models[1].fault.is_some()];
            s.commands = commands;
            s.refused_datagrams = refused;
            s.goals.append(&mut goals);
        }
    }
}
