//! A datagram proxy between arm_proc and the simulated dVRK that loses, repeats, reorders and
//! corrupts their UDP datagrams (corrupts only those to arm_proc: see [`TO_ROBOT`]), or stops
//! them all for a while (a silent robot). arm_proc is
//! configured to take the proxy's arm-facing socket as its PSM's streamer; the simulated
//! streamers send to the proxy's robot-facing socket. Each PSM has its own pair and thread.

use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::plan::LinkFaults;

/// The goals' direction, arm_proc to the dVRK. Its datagrams are lost, repeated and reordered
/// but never corrupted: the dVRK checks nothing on `servo_jp` (DVRK.md), so a goal whose flipped
/// bit still parses is followed, whatever arm_proc does; on a real link the UDP checksum and
/// the Ethernet CRC are what stop those. What the campaign tests is the stack's own decoding.
const TO_ROBOT: usize = 0;
/// The measurements' direction, the dVRK to arm_proc: every fault, bit flips included, which
/// arm_proc's decoder and plausibility check must refuse or survive.
const TO_ARM: usize = 1;

/// What the proxy did, over both PSMs and directions.
#[derive(Debug, Default)]
pub struct ProxyCounters {
    pub forwarded: AtomicU64,
    pub dropped: AtomicU64,
    pub duplicated: AtomicU64,
    pub reordered: AtomicU64,
    pub corrupted: AtomicU64,
    /// Dropped because the robot was silent.
    pub silenced: AtomicU64,
}

impl ProxyCounters {
    pub fn describe(&self) -> String {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        format!(
            "{} forwarded, {} dropped, {} duplicated, {} reordered, {} bit-flipped, {} silenced",
            g(&self.forwarded),
            g(&self.dropped),
            g(&self.duplicated),
            g(&self.reordered),
            g(&self.corrupted),
            g(&self.silenced)
        )
    }
}

pub struct DatagramProxy {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    pub counters: Arc<ProxyCounters>,
    /// When the silence starts, counted from `set_origin` (None: no silence).
    origin: Arc<AtomicU64>,
}

/// One PSM's addresses.
#[derive(Debug, Clone, Copy)]
pub struct ProxySide {
    /// Bound; what arm_proc takes for its streamer.
    pub arm_facing: SocketAddr,
    /// Bound; where the simulated streamer sends.
    pub robot_facing: SocketAddr,
    /// arm_proc's listen address (where measurements go).
    pub arm_listen: SocketAddr,
}

impl DatagramProxy {
    pub fn start(sides: [ProxySide; 2], faults: LinkFaults, seed: u64) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(ProxyCounters::default());
        let origin = Arc::new(AtomicU64::new(u64::MAX));
        let epoch = Instant::now();
        let mut threads = vec![];
        for (i, side) in sides.into_iter().enumerate() {
            let arm = UdpSocket::bind(side.arm_facing)?;
            let robot = UdpSocket::bind(side.robot_facing)?;
            let (stop, counters, origin) = (stop.clone(), counters.clone(), origin.clone());
            let rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(i as u64));
            threads.push(
                std::thread::Builder::new()
                    .name(format!("proxy-psm{}", i + 1))
                    .spawn(move || {
                        let mut pump = Pump {
                            faults,
                            rng,
                            counters: &counters,
                            held: [None, None],
                        };
                        pump.run(&arm, &robot, side.arm_listen, &stop, &origin, epoch)
                    })?,
            );
        }
        Ok(Self {
            stop,
            threads,
            counters,
            origin,
        })
    }

    /// The silence is timed from now (the stack is up).
    pub fn set_origin(&self, epoch_offset: Duration) {
        self.origin
            .store(epoch_offset.as_nanos() as u64, Ordering::Relaxed);
    }
}

impl Drop for DatagramProxy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

struct Pump<'a> {
    faults: LinkFaults,
    rng: ChaCha8Rng,
    counters: &'a ProxyCounters,
    /// A datagram held back to be sent after the next one, per direction (0: to the robot).
    held: [Option<Vec<u8>>; 2],
}

impl Pump<'_> {
    fn run(
        &mut self,
        arm: &UdpSocket,
        robot: &UdpSocket,
        arm_listen: SocketAddr,
        stop: &AtomicBool,
        origin: &AtomicU64,
        epoch: Instant,
    ) {
        let _ = arm.set_nonblocking(true);
        let _ = robot.set_nonblocking(true);
        let mut robot_addr: Option<SocketAddr> = None;
        let mut buf = [0u8; 2048];
        while !stop.load(Ordering::Relaxed) {
            wait_readable(&[arm, robot], 20);
            let silent = self.silent(origin, epoch);
            while let Ok((n, _)) = arm.recv_from(&mut buf) {
                if let Some(to) = robot_addr {
                    self.pass(TO_ROBOT, &buf[..n], silent, |d| robot.send_to(d, to));
                }
            }
            while let Ok((n, from)) = robot.recv_from(&mut buf) {
                // A restarted simulated streamer sends from a new port: follow it.
                robot_addr = Some(from);
                self.pass(TO_ARM, &buf[..n], silent, |d| arm.send_to(d, arm_listen));
            }
        }
    }

    fn silent(&self, origin: &AtomicU64, epoch: Instant) -> bool {
        let Some((at, len)) = self.faults.silence else {
            return false;
        };
        let start = origin.load(Ordering::Relaxed);
        if start == u64::MAX {
            return false;
        }
        let t = epoch.elapsed().as_nanos() as f64 * 1e-9 - start as f64 * 1e-9;
        t >= at && t < at + len
    }

    /// One datagram through the faults, in direction `dir`.
    fn pass(
        &mut self,
        dir: usize,
        datagram: &[u8],
        silent: bool,
        send: impl Fn(&[u8]) -> std::io::Result<usize>,
    ) {
        let c = self.counters;
        if silent {
            c.silenced.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let f = self.faults;
        if self.rng.random_bool(f.drop.clamp(0.0, 1.0)) {
            c.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let mut d = datagram.to_vec();
        if dir != TO_ROBOT && !d.is_empty() && self.rng.random_bool(f.bitflip.clamp(0.0, 1.0)) {
            let bit = self.rng.random_range(0..d.len() * 8);
            d[bit / 8] ^= 1 << (bit % 8);
            c.corrupted.fetch_add(1, Ordering::Relaxed);
        }
        if self.held[dir].is_none() && self.rng.random_bool(f.reorder.clamp(0.0, 1.0)) {
            self.held[dir] = Some(d);
            c.reordered.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let copies = if self.rng.random_bool(f.duplicate.clamp(0.0, 1.0)) {
            c.duplicated.fetch_add(1, Ordering::Relaxed);
            2
        } else {
            1
        };
        for _ in 0..copies {
            if send(&d).is_ok() {
                c.forwarded.fetch_add(1, Ordering::Relaxed);
            }
        }
        if let Some(late) = self.held[dir].take()
            && send(&late).is_ok()
        {
            c.forwarded.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// poll(2) on the sockets for up to `timeout_ms`.
fn wait_readable(sockets: &[&UdpSocket; 2], timeout_ms: i32) {
    let mut fds = sockets.map(|s| libc::pollfd {
        fd: s.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    });
    // SAFETY: poll(2) on two valid descriptors owned by the caller.
    unsafe {
        libc::poll(fds.as_mut_ptr(), fds.len() as libc::nfds_t, timeout_ms);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn side(base: u16) -> ProxySide {
        let a = |p: u16| SocketAddr::from(([127, 0, 0, 1], p));
        ProxySide {
            arm_facing: a(base),
            robot_facing: a(base + 1),
            arm_listen: a(base + 2),
        }
    }

    /// Sends 2000 datagrams robot -> arm through a proxy with `faults`; what arrives.
    fn through(faults: LinkFaults, base: u16) -> (Vec<Vec<u8>>, Arc<ProxyCounters>) {
        let sides = [side(base), side(base + 10)];
        let arm = UdpSocket::bind(sides[0].arm_listen).unwrap();
        arm.set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        let robot = UdpSocket::bind("127.0.0.1:0").unwrap();
        let proxy = DatagramProxy::start(sides, faults, 1).unwrap();
        let mut got = vec![];
        let mut buf = [0u8; 64];
        for i in 0..2000u32 {
            robot
                .send_to(&i.to_be_bytes(), sides[0].robot_facing)
                .unwrap();
            if i % 50 == 49 {
                std::thread::sleep(Duration::from_millis(2));
            }
            arm.set_nonblocking(true).unwrap();
            while let Ok(n) = arm.recv(&mut buf) {
                got.push(buf[..n].to_vec());
            }
        }
        arm.set_nonblocking(false).unwrap();
        while let Ok(n) = arm.recv(&mut buf) {
            got.push(buf[..n].to_vec());
        }
        let counters = proxy.counters.clone();
        drop(proxy);
        (got, counters)
    }

    #[test]
    fn a_clean_link_passes_everything_in_order() {
        let (got, _) = through(LinkFaults::default(), 47310);
        let seqs: Vec<u32> = got
            .iter()
            .map(|d| u32::from_be_bytes(d[..4].try_into().unwrap()))
            .collect();
        assert_eq!(seqs, (0..2000).collect::<Vec<_>>());
    }

    #[test]
    fn loss_duplication_and_corruption_happen_at_about_their_rates() {
        let faults = LinkFaults {
            drop: 0.1,
            duplicate: 0.1,
            bitflip: 0.1,
            ..Default::default()
        };
        let (got, c) = through(faults, 47330);
        let dropped = c.dropped.load(Ordering::Relaxed);
        assert!((120..=290).contains(&dropped), "{dropped} of 2000 dropped");
        assert!(c.duplicated.load(Ordering::Relaxed) > 100);
        let corrupted = got
            .iter()
            .filter(|d| u32::from_be_bytes(d[..4].try_into().unwrap()) >= 2000)
            .count();
        assert!(corrupted > 0, "bit flips reach the arm");
    }
}
