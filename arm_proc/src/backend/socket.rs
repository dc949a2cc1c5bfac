//! The dVRK's sawSocketStreamer over UDP, one socket per PSM. The streamer sends its read
//! commands (measured_js, jaw/measured_js, ...) to our listen address every period; we answer
//! the sender with servo_jp and jaw/servo_jp goals at `stream_period`. The socket work runs on
//! its own thread per arm; the control loop only reads and writes lock-free cells.
//! Malformed, oversized or unexpected datagrams are counted and ignored.

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam::atomic::AtomicCell;
use dvrk::kinematics::Joints;
use dvrk::protocol::{self, Datagram, Measured, ProtocolError};
use platform::clock::monotonic_ns;

use super::{ArmBackend, BackendHealth, Measurement};
use crate::trajectory::DualPose;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct ArmMeasured {
    joints: Joints,
    jaw: f64,
    joints_ns: u64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct ArmSetpoint {
    joints: Joints,
    jaw: f64,
    valid: bool,
}

#[derive(Default)]
struct Counters {
    received: AtomicU64,
    malformed: AtomicU64,
    oversized: AtomicU64,
    unexpected: AtomicU64,
    sent: AtomicU64,
    send_errors: AtomicU64,
}

#[derive(Default)]
struct ArmChannel {
    measured: AtomicCell<ArmMeasured>,
    setpoint: AtomicCell<ArmSetpoint>,
    counters: Counters,
}

pub struct SocketBackend {
    arms: [Arc<ArmChannel>; 2],
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl SocketBackend {
    /// Binds both listen addresses and starts the socket threads.
    pub fn start(listen: [SocketAddr; 2], stream_period: Duration) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let arms = [
            Arc::new(ArmChannel::default()),
            Arc::new(ArmChannel::default()),
        ];
        let mut threads = Vec::new();
        for (side, addr) in listen.into_iter().enumerate() {
            let socket = UdpSocket::bind(addr).map_err(|e| {
                std::io::Error::new(
                    e.kind(),
                    format!("cannot bind {addr} for PSM{}: {e}", side + 1),
                )
            })?;
            socket.set_read_timeout(Some(Duration::from_micros(500)))?;
            let channel = arms[side].clone();
            let stop = stop.clone();
            threads.push(
                std::thread::Builder::new()
                    .name(format!("psm{}-udp", side + 1))
                    // Locked memory (mlockall) holds every stack whole: keep them small.
                    .stack_size(256 * 1024)
                    .spawn(move || serve(socket, &channel, &stop, stream_period))?,
            );
        }
        Ok(Self {
            arms,
            stop,
            threads,
        })
    }
}

impl Drop for SocketBackend {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl ArmBackend for SocketBackend {
    fn measured(&mut self, _now_ns: u64) -> Measurement {
        let mut m = Measurement::default();
        for (i, arm) in self.arms.iter().enumerate() {
            let a = arm.measured.load();
            m.pose.joints[i] = a.joints;
            m.pose.jaws[i] = a.jaw;
            m.received_ns[i] = a.joints_ns;
        }
        m
    }

    fn command(&mut self, setpoint: &DualPose, _now_ns: u64) {
        for (i, arm) in self.arms.iter().enumerate() {
            arm.setpoint.store(ArmSetpoint {
                joints: setpoint.joints[i],
                jaw: setpoint.jaws[i],
                valid: true,
            });
        }
    }

    fn health(&self) -> BackendHealth {
        let mut h = BackendHealth::default();
        for arm in &self.arms {
            let c = &arm.counters;
            h.datagrams_received += c.received.load(Ordering::Relaxed);
            h.malformed += c.malformed.load(Ordering::Relaxed);
            h.oversized += c.oversized.load(Ordering::Relaxed);
            h.unexpected += c.unexpected.load(Ordering::Relaxed);
            h.commands_sent += c.sent.load(Ordering::Relaxed);
            h.send_errors += c.send_errors.load(Ordering::Relaxed);
        }
        h
    }
}

/// The socket thread of one arm: receive whatever comes, send the goals every period.
fn serve(socket: UdpSocket, channel: &ArmChannel, stop: &AtomicBool, period: Duration) {
    let period_ns = period.as_nanos() as u64;
    let mut buf = [0u8; 4096];
    let mut out = Datagram::new();
    let mut peer: Option<SocketAddr> = None;
    let mut next_send = monotonic_ns();
    let c = &channel.counters;
    while !stop.load(Ordering::Relaxed) {
        if let Ok((n, from)) = socket.recv_from(&mut buf) {
            c.received.fetch_add(1, Ordering::Relaxed);
            match protocol::decode_measured(&buf[..n]) {
                Ok(Measured::Joints { position, .. }) => {
                    let mut m = channel.measured.load();
                    m.joints = position;
                    m.joints_ns = monotonic_ns();
                    channel.measured.store(m);
                    peer = Some(from);
                }
                Ok(Measured::Jaw { position, .. }) => {
                    let mut m = channel.measured.load();
                    m.jaw = position;
                    channel.measured.store(m);
                }
                Err(ProtocolError::Oversized(_)) => {
                    c.oversized.fetch_add(1, Ordering::Relaxed);
                }
                Err(ProtocolError::Unexpected(_)) => {
                    c.unexpected.fetch_add(1, Ordering::Relaxed);
                }
                Err(_) => {
                    c.malformed.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        let now = monotonic_ns();
        if now < next_send {
            continue;
        }
        next_send = if now > next_send + period_ns {
            now + period_ns
        } else {
            next_send + period_ns
        };
        let setpoint = channel.setpoint.load();
        let Some(peer) = peer.filter(|_| setpoint.valid) else {
            continue;
        };
        for encoded in [
            protocol::encode_servo_jp(&setpoint.joints, &mut out).map(|_| out.clone()),
            protocol::encode_jaw_servo_jp(setpoint.jaw, &mut out).map(|_| out.clone()),
        ] {
            let sent = encoded
                .ok()
                .and_then(|d| socket.send_to(d.as_bytes(), peer).ok());
            match sent {
                Some(_) => c.sent.fetch_add(1, Ordering::Relaxed),
                None => c.send_errors.fetch_add(1, Ordering::Relaxed),
            };
        }
    }
}
