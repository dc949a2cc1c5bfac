//! The dVRK's sawSocketStreamer over UDP, one socket per PSM. The streamer sends its read
//! commands (measured_js, jaw/measured_js, ...) to our listen address every period; we answer
//! it with servo_jp and jaw/servo_jp goals at `stream_period`. The socket work runs on its own
//! thread per arm; the control loop only reads and writes lock-free cells.
//!
//! Only the configured streamer is heard: the first sender that matches its address is pinned
//! (`dvrk::link::Pin`), and goals go to that peer only. Datagrams from anyone else are counted
//! (`from_unknown`) and never read. Measurements no robot could produce (`dvrk::link::
//! Plausibility`) are counted and refused; the controller faults when they repeat. Malformed,
//! oversized or unexpected datagrams are counted and ignored.

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam::atomic::AtomicCell;
use dvrk::kinematics::Joints;
use dvrk::link::{Pin, Plausibility, StreamerAddr};
use dvrk::protocol::{self, Datagram, Measured, ProtocolError};
use platform::clock::monotonic_ns;

use super::{ArmBackend, BackendHealth, Measurement};
use crate::controller::PAUSE_AFTER_NS;
use crate::trajectory::DualPose;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct ArmMeasured {
    joints: Joints,
    jaw: f64,
    /// When the joints and the jaw were last taken (they come in datagrams of their own, and
    /// either may be lost or late).
    joints_ns: u64,
    jaw_ns: u64,
    /// Joint and jaw measurements refused in a row, each reset only by its own kind (the
    /// streamer sends both every period).
    joints_refused: u32,
    jaw_refused: u32,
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
    from_unknown: AtomicU64,
    implausible: AtomicU64,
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
    /// Set by the loop after a ResetFault: forget the plausibility reference.
    forget_reference: AtomicBool,
    /// Likewise, after a silence faulted the arm: release the pinned peer.
    release_peer: AtomicBool,
}

pub struct SocketBackend {
    arms: [Arc<ArmChannel>; 2],
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl SocketBackend {
    /// Binds both listen addresses and starts the socket threads; each hears only its
    /// streamer.
    pub fn start(
        listen: [SocketAddr; 2],
        streamers: [StreamerAddr; 2],
        stream_period: Duration,
    ) -> std::io::Result<Self> {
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
                    .spawn(move || {
                        serve(socket, streamers[side], &channel, &stop, stream_period)
                    })?,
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
            m.received_ns[i] = measured_when(&a);
            m.implausible_streak[i] = a.joints_refused.max(a.jaw_refused);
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

    /// The socket threads send nothing until the next `command`.
    fn withhold(&mut self) {
        for arm in &self.arms {
            let mut held = arm.setpoint.load();
            held.valid = false;
            arm.setpoint.store(held);
        }
    }

    fn health(&self) -> BackendHealth {
        let mut h = BackendHealth::default();
        for arm in &self.arms {
            let c = &arm.counters;
            h.datagrams_received += c.received.load(Ordering::Relaxed);
            h.from_unknown += c.from_unknown.load(Ordering::Relaxed);
            h.implausible += c.implausible.load(Ordering::Relaxed);
            h.malformed += c.malformed.load(Ordering::Relaxed);
            h.oversized += c.oversized.load(Ordering::Relaxed);
            h.unexpected += c.unexpected.load(Ordering::Relaxed);
            h.commands_sent += c.sent.load(Ordering::Relaxed);
            h.send_errors += c.send_errors.load(Ordering::Relaxed);
        }
        h
    }

    fn resync(&mut self, release_peers: bool) {
        for arm in &self.arms {
            arm.forget_reference.store(true, Ordering::Relaxed);
            if release_peers {
                arm.release_peer.store(true, Ordering::Relaxed);
            }
        }
    }
}

/// When an arm's measurement was last renewed whole: the older of its joints' and its jaw's
/// stamps (0 until both came). A measurement whose jaw is older than its joints is as old as
/// its jaw: a setpoint taken from it would carry a jaw the robot may no longer have (a jaw
/// never heard yet, or one from before a silence or a robot restart), and the first jaw goal
/// would snap the jaw there.
fn measured_when(a: &ArmMeasured) -> u64 {
    a.joints_ns.min(a.jaw_ns)
}

/// The socket thread of one arm: hear the pinned streamer, send it the goals every period.
fn serve(
    socket: UdpSocket,
    streamer: StreamerAddr,
    channel: &ArmChannel,
    stop: &AtomicBool,
    period: Duration,
) {
    let period_ns = period.as_nanos() as u64;
    let mut buf = [0u8; 4096];
    let mut out = Datagram::new();
    let mut pin = Pin::new(streamer);
    let mut plausibility = Plausibility::default();
    let mut next_send = monotonic_ns();
    let c = &channel.counters;
    while !stop.load(Ordering::Relaxed) {
        apply_resync(channel, &mut pin, &mut plausibility);
        if let Ok((n, from)) = socket.recv_from(&mut buf) {
            c.received.fetch_add(1, Ordering::Relaxed);
            if pin.admit(from) {
                take_datagram(&buf[..n], channel, &mut plausibility);
            } else {
                c.from_unknown.fetch_add(1, Ordering::Relaxed);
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
        let measured = channel.measured.load();
        let Some(peer) = pin
            .peer()
            .filter(|_| setpoint.valid && !refusing(&measured) && !stale(&measured, now))
        else {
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

/// The arm's newest measurement was refused: no goal goes out until one is taken again. A robot
/// that restarted at its home within the silence timeout (on the same address) reports a pose
/// the setpoint is far from; the held setpoint would be a jump for it, and the loop withholds
/// only once the refusals fault the arm, a few measurements later. Decided here, on the thread
/// that reads the measurements, so no goal slips out between a refusal and the loop's next tick.
fn refusing(m: &ArmMeasured) -> bool {
    m.joints_refused > 0 || m.jaw_refused > 0
}

/// The arm's newest measurement is older than [`PAUSE_AFTER_NS`]: no goal goes out until one
/// comes. The motion is paused by then; goals would reach only a robot that stopped answering
/// (it holds its last goal), or a new one bound in its place before it said where it is (a
/// world restarted within the silence timeout got the held setpoint as its first goal).
fn stale(m: &ArmMeasured, now_ns: u64) -> bool {
    now_ns.saturating_sub(measured_when(m)) > PAUSE_AFTER_NS
}

/// What the loop asked for after a ResetFault, done on this thread, which owns the pin.
fn apply_resync(channel: &ArmChannel, pin: &mut Pin, plausibility: &mut Plausibility) {
    if channel.release_peer.swap(false, Ordering::Relaxed) {
        pin.release();
    }
    if channel.forget_reference.swap(false, Ordering::Relaxed) {
        plausibility.forget();
        let mut m = channel.measured.load();
        (m.joints_refused, m.jaw_refused) = (0, 0);
        channel.measured.store(m);
    }
}

/// One datagram from the pinned streamer: a plausible measurement replaces the last one.
fn take_datagram(bytes: &[u8], channel: &ArmChannel, plausibility: &mut Plausibility) {
    let c = &channel.counters;
    let now = monotonic_ns();
    let mut m = channel.measured.load();
    let (verdict, refused) = match protocol::decode_measured(bytes) {
        Ok(Measured::Joints {
            position,
            timestamp_s,
            ..
        }) => (
            plausibility.joints(&position, timestamp_s, now).map(|()| {
                m.joints = position;
                m.joints_ns = now;
            }),
            &mut m.joints_refused,
        ),
        Ok(Measured::Jaw {
            position,
            timestamp_s,
        }) => (
            plausibility.jaw(position, timestamp_s, now).map(|()| {
                m.jaw = position;
                m.jaw_ns = now;
            }),
            &mut m.jaw_refused,
        ),
        Err(e) => {
            match e {
                ProtocolError::Oversized(_) => &c.oversized,
                ProtocolError::Unexpected(_) => &c.unexpected,
                _ => &c.malformed,
            }
            .fetch_add(1, Ordering::Relaxed);
            return;
        }
    };
    match verdict {
        Ok(()) => *refused = 0,
        Err(_) => {
            c.implausible.fetch_add(1, Ordering::Relaxed);
            *refused = refused.saturating_add(1);
        }
    }
    channel.measured.store(m);
}
