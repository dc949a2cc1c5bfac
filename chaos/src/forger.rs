//! The attacker of the robot link (issue 18): a local process with a UDP port of its own that
//! forges the dVRK's `measured_js` to arm_proc's listen addresses at 100 Hz, as if it were the
//! streamer, and counts the goals arm_proc sends it back. A pinned link sends it none and
//! refuses every forged datagram (`from_unknown`).

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use dvrk::protocol::{self, Datagram};

/// What the forger did and got.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ForgerCounts {
    /// Forged measured_js datagrams sent.
    pub forged: u64,
    /// Datagrams arm_proc sent to the forger (goals meant for the robot): must be 0.
    pub goals_received: u64,
}

pub struct Forger {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<ForgerCounts>,
}

/// Forged datagrams per second and listen address.
const RATE_HZ: u64 = 100;

impl Forger {
    /// Starts forging to both PSMs' listen addresses.
    pub fn start(targets: [SocketAddr; 2]) -> std::io::Result<Self> {
        let socket = UdpSocket::bind("127.0.0.1:0")?;
        socket.set_nonblocking(true)?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("forger".into())
            .spawn(move || forge(&socket, targets, &flag))?;
        Ok(Self { stop, thread })
    }

    /// Stops forging and says what came of it (what arrives in the next 100 ms included).
    pub fn stop(self) -> ForgerCounts {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

fn forge(socket: &UdpSocket, targets: [SocketAddr; 2], stop: &AtomicBool) -> ForgerCounts {
    let (mut counts, mut out, mut buf) = (ForgerCounts::default(), Datagram::new(), [0u8; 4096]);
    let mut receive = |counts: &mut ForgerCounts| {
        while socket.recv_from(&mut buf).is_ok() {
            counts.goals_received += 1;
        }
    };
    while !stop.load(Ordering::Relaxed) {
        for to in targets {
            // All joints at zero: far from any pose the arm is in, so an arm that took it would
            // fault on its tracking error at once.
            if protocol::encode_measured_js(&[0.0; 6], &[0.0; 6], 0.0, &mut out).is_ok()
                && socket.send_to(out.as_bytes(), to).is_ok()
            {
                counts.forged += 1;
            }
        }
        receive(&mut counts);
        std::thread::sleep(Duration::from_millis(1000 / RATE_HZ));
    }
    std::thread::sleep(Duration::from_millis(100));
    receive(&mut counts);
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_forges_to_both_addresses_and_counts_what_comes_back() {
        let psm = [
            UdpSocket::bind("127.0.0.1:0").unwrap(),
            UdpSocket::bind("127.0.0.1:0").unwrap(),
        ];
        let forger = Forger::start(psm.each_ref().map(|s| s.local_addr().unwrap())).unwrap();
        let mut buf = [0u8; 4096];
        // An arm that answers whoever sends it a measurement: the forger counts the goal.
        let (n, from) = psm[0].recv_from(&mut buf).unwrap();
        assert!(protocol::decode_measured(&buf[..n]).is_ok());
        psm[0].send_to(b"servo_jp", from).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        let counts = forger.stop();
        assert!(counts.forged >= 2, "{counts:?}");
        assert_eq!(counts.goals_received, 1);
    }
}
