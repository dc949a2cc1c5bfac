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
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use dvrk::link::{Pin, Plausibility, StreamerAddr};
use dvrk::protocol::{self, Datagram, ProtocolError};
use platform::clock::monotonic_ns;

use super::channel::{self, ArmChannel};
use super::{ArmBackend, BackendHealth, Measurement};
use crate::trajectory::DualPose;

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
        let arms = channel::arms(stream_period.as_nanos() as u64);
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
    fn measured(&mut self, now_ns: u64) -> Measurement {
        channel::measurement(&self.arms, now_ns)
    }

    fn command(&mut self, setpoint: &DualPose, restarted_from_ns: [u64; 2], _now_ns: u64) {
        channel::command(&self.arms, setpoint, restarted_from_ns);
    }

    /// The socket threads send nothing until the next `command`.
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
            .filter(|_| channel.may_send(&setpoint, &measured, now))
        else {
            continue;
        };
        let mut delivered = false;
        for encoded in [
            protocol::encode_servo_jp(&setpoint.joints, &mut out).map(|_| out.clone()),
            protocol::encode_jaw_servo_jp(setpoint.jaw, &mut out).map(|_| out.clone()),
        ] {
            let sent = encoded
                .ok()
                .and_then(|d| socket.send_to(d.as_bytes(), peer).ok());
            delivered |= sent.is_some();
            match sent {
                Some(_) => c.sent.fetch_add(1, Ordering::Relaxed),
                None => c.send_errors.fetch_add(1, Ordering::Relaxed),
            };
        }
        if delivered {
            channel.goal_sent(now);
        }
    }
}

/// What the loop asked for after a ResetFault, done on this thread, which owns the pin.
fn apply_resync(channel: &ArmChannel, pin: &mut Pin, plausibility: &mut Plausibility) {
    if channel.release_peer.swap(false, Ordering::Relaxed) {
        pin.release();
    }
    channel::apply_forget(channel, plausibility);
}

/// One datagram from the pinned streamer: a plausible measurement replaces the last one.
fn take_datagram(bytes: &[u8], channel: &ArmChannel, plausibility: &mut Plausibility) {
    let c = &channel.counters;
    match protocol::decode_measured(bytes) {
        Ok(measured) => channel::take(channel, plausibility, measured, monotonic_ns()),
        Err(e) => {
            match e {
                ProtocolError::Oversized(_) => &c.oversized,
                ProtocolError::Unexpected(_) => &c.unexpected,
                _ => &c.malformed,
            }
            .fetch_add(1, Ordering::Relaxed);
        }
    }
}
