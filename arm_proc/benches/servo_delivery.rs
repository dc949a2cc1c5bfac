//! servo_jp delivery latency on loopback, by the two ways arm_proc reaches a dVRK, in one run:
//! - `udp`: the sawSocketStreamer protocol (`arm.backend = "socket"`): the goal encoded by
//!   `dvrk::protocol`, sent from one UDP socket, received on another and decoded;
//! - `dds`: ROS 2 CRTK (`arm.backend = "crtk"`): a `sensor_msgs/JointState` written by the
//!   `crtk` crate's controller end, taken and checked by its robot end, each end with a DDS
//!   participant of its own (two processes' worth of rustdds threads).
//!
//! One-way latency = from before the encoding (or the write) to the goal decoded in hand, on
//! one thread with one clock: it sends, then polls the receiving end until that goal is there.
//! The goals carry their sequence number, so a late one is not taken for the next.
//!
//! Run: `cargo bench -p arm_proc --bench servo_delivery`. Prints p50 / p99 / p99.9 / max of
//! GOALS goals per transport (default 5000), one every 2 ms: five times the rate arm_proc streams
//! at (`arm.stream_period_ms` = 10). Under `cargo test` it sends 20 goals each, as a smoke test.
//!
//! Not through criterion: its iterations go back to back (each goal sent the moment the last
//! arrived, some 13,000 a second over DDS), and under that rustdds's reliable keep-last-1 link
//! stopped delivering within the warm-up, every goal after it lost; a controller streaming at
//! 100 Hz never writes so. The distribution at the stream's spacing is the figure that matters.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use crtk::{ControllerArm, JointState, RobotArm};
use dvrk::protocol::{self, Command, Datagram};

/// One way to hand a goal to the robot's end.
trait Delivery {
    fn send(&mut self, seq: u32);
    /// The sequence number of a goal that arrived, if one did.
    fn received(&mut self) -> Option<u32>;
}

/// A goal that carries its sequence number in a joint (µrad: well inside the joint's range).
fn goal(seq: u32) -> [f64; 6] {
    [seq as f64 * 1e-6, 0.0, 0.12, 0.0, 0.0, 0.0]
}

fn seq_of(joints: &[f64]) -> Option<u32> {
    joints.first().map(|q| (q * 1e6).round() as u32)
}

struct Udp {
    from: UdpSocket,
    to: UdpSocket,
    out: Datagram,
    buf: [u8; 2048],
}

impl Udp {
    fn new() -> Self {
        let from = UdpSocket::bind("127.0.0.1:0").expect("bind the sender");
        let to = UdpSocket::bind("127.0.0.1:0").expect("bind the receiver");
        to.set_nonblocking(true).unwrap();
        from.connect(to.local_addr().unwrap()).unwrap();
        Self {
            from,
            to,
            out: Datagram::new(),
            buf: [0; 2048],
        }
    }
}

impl Delivery for Udp {
    fn send(&mut self, seq: u32) {
        protocol::encode_servo_jp(&goal(seq), &mut self.out).unwrap();
        self.from.send(self.out.as_bytes()).expect("send");
    }

    fn received(&mut self) -> Option<u32> {
        let n = self.to.recv(&mut self.buf).ok()?;
        match protocol::decode_command(&self.buf[..n]) {
            Ok(Command::ServoJp(q)) => seq_of(&q),
            _ => None,
        }
    }
}

struct Dds {
    // The participants live as long as their endpoints.
    _controller_dp: crtk::Participant,
    _robot_dp: crtk::Participant,
    controller: ControllerArm,
    robot: RobotArm,
}

impl Dds {
    fn new(domain: u16) -> Self {
        let controller_dp = crtk::participant(domain).expect("a DDS participant");
        let robot_dp = crtk::participant(domain).expect("a DDS participant");
        let mut controller = ControllerArm::open(&controller_dp, "PSMB").unwrap();
        let robot = RobotArm::open(&robot_dp, "PSMB").unwrap();
        let end = Instant::now() + Duration::from_secs(30);
        while !controller.commands_matched() {
            assert!(Instant::now() < end, "the DDS endpoints never matched");
            std::thread::sleep(Duration::from_millis(10));
        }
        Self {
            _controller_dp: controller_dp,
            _robot_dp: robot_dp,
            controller,
            robot,
        }
    }
}

impl Delivery for Dds {
    fn send(&mut self, seq: u32) {
        self.controller
            .servo_jp
            .write(JointState::goal(&goal(seq), 0.0))
            .expect("write");
    }

    fn received(&mut self) -> Option<u32> {
        let js = self.robot.servo_jp.take()?;
        (js.position.len() == 6 && js.position.iter().all(|p| p.is_finite()))
            .then(|| seq_of(&js.position))
            .flatten()
    }
}

/// A goal not delivered within this is counted lost.
const LOST_AFTER: Duration = Duration::from_millis(500);

/// Sends goal `seq` and polls until it is in hand: its one-way latency, or None if lost.
fn one_way(link: &mut dyn Delivery, seq: u32) -> Option<Duration> {
    let start = Instant::now();
    link.send(seq);
    loop {
        match link.received() {
            Some(s) if s == seq => return Some(start.elapsed()),
            Some(_) => {} // a late goal before it: skipped
            None => {
                if start.elapsed() > LOST_AFTER {
                    return None;
                }
                std::hint::spin_loop();
            }
        }
    }
}

/// `n` goals, one every `spacing`: their latencies (ns, sorted) and how many were lost.
fn distribution(link: &mut dyn Delivery, n: u32, spacing: Duration, first: u32) -> (Vec<u64>, u32) {
    let mut latencies = Vec::with_capacity(n as usize);
    let mut lost = 0;
    for i in 0..n {
        let next = Instant::now() + spacing;
        match one_way(link, first + i) {
            Some(d) => latencies.push(d.as_nanos() as u64),
            None => lost += 1,
        }
        while Instant::now() < next {
            std::thread::sleep(Duration::from_micros(100));
        }
    }
    latencies.sort_unstable();
    (latencies, lost)
}

fn micros(sorted: &[u64], q: f64) -> f64 {
    stats::nearest_rank(sorted, q).map_or(f64::NAN, |ns| ns as f64 / 1e3)
}

fn main() {
    // `cargo bench` passes --bench; `cargo test` runs the binary without it: a smoke test.
    let benching = std::env::args().any(|a| a == "--bench");
    let goals: u32 = std::env::var("GOALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if benching { 5000 } else { 20 });
    let mut udp = Udp::new();
    // A domain of its own: nothing else on this host is discovered.
    let mut dds = Dds::new(97);
    let mut seq = 1u32;
    println!("\nservo_jp one-way delivery on loopback, {goals} goals each, one every 2 ms (us):");
    println!("| transport | p50 | p99 | p99.9 | max | lost |");
    println!("|---|---|---|---|---|---|");
    for (name, link) in [
        ("UDP (sawSocketStreamer)", &mut udp as &mut dyn Delivery),
        ("DDS (ROS 2 CRTK, rustdds)", &mut dds as &mut dyn Delivery),
    ] {
        let (sorted, lost) = distribution(link, goals, Duration::from_millis(2), seq + 1);
        seq += goals + 1;
        println!(
            "| {name} | {:.1} | {:.1} | {:.1} | {:.1} | {lost} |",
            micros(&sorted, 0.5),
            micros(&sorted, 0.99),
            micros(&sorted, 0.999),
            micros(&sorted, 1.0),
        );
        assert!(lost < goals, "{name}: every goal lost");
    }
}
