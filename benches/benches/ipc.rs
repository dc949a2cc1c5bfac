//! IPC benchmark, two processes (this one sends, `ipc_peer` receives), side by side in one run:
//! - small message (72 B) one-way latency, peer woken by the event through a WaitSet, and busy-polling;
//! - frame hand-off camera -> perception, the frame written in place into the loaned sample,
//!   at 921,600 bytes and at 4 MiB;
//! - the same 921,600-byte frame over a Unix domain socket (what a copying stack pays).
//!
//! One-way latency = the peer's CLOCK_MONOTONIC time with the data in hand minus the sender's
//! time at the start of the hand-off (one clock for both processes). For the zero-copy frames the
//! hand-off starts before the loan and excludes only the time spent producing the pixels (in a
//! real camera that is the exposure/render itself, done into the sample); for the socket the
//! frame is produced first and the hand-off starts at the write.
//!
//! Run: `cargo bench -p benches --bench ipc`. Prints criterion's figures, then a percentile table
//! and the ratios the step-1 targets are stated in.

use std::cell::RefCell;
use std::io::{Read, Write};
use std::os::unix::net::{UnixDatagram, UnixStream};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use benches::{Ack, BigFrame, Ping, names};
use bus::ipc::{IpcNode, PlainData, Publisher, StreamSettings, Subscriber};
use bus::messages::{FRAME_BYTES, Frame, FrameOrigin};
use criterion::Criterion;
use platform::clock::monotonic_ns;

struct Peer(Child);

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Where the two processes run. Both placements are measured in one run: on this VM a wake-up
/// across vCPUs costs tens of microseconds (an inter-processor interrupt to a halted vCPU), which
/// the same-core placement leaves out and the cross-core placement shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Placement {
    name: &'static str,
    sender_cpu: usize,
    peer_cpu: usize,
}

const SAME_CORE: Placement = Placement {
    name: "same_core",
    sender_cpu: 1,
    peer_cpu: 1,
};
const CROSS_CORE: Placement = Placement {
    name: "cross_core",
    sender_cpu: 0,
    peer_cpu: 1,
};

fn spawn_peer(mode: &str, arg: &str, placement: Placement) -> Peer {
    platform::sched::pin_current_thread(placement.sender_cpu).expect("pin the benchmark");
    let child = Command::new(env!("CARGO_BIN_EXE_ipc_peer"))
        .args([mode, arg, "--cpu", &placement.peer_cpu.to_string()])
        .stdout(Stdio::null())
        .spawn()
        .expect("start ipc_peer");
    Peer(child)
}

/// A fixed namespace: a rerun reuses it (and cleans up after a killed run) instead of leaving
/// new files in /dev/shm.
fn namespace() -> String {
    "bench_ipc".to_string()
}

fn settings() -> StreamSettings {
    StreamSettings {
        namespace: namespace(),
        max_subscribers: 2,
        max_publishers: 2,
        subscriber_buffer: 2,
        max_loaned: 2,
    }
}

/// How the sender waits for the peer's answer.
#[derive(Clone, Copy, PartialEq, Eq)]
enum AckWait {
    /// Sleep on the ack stream's event, as a real producer sleeps after publishing (the camera
    /// until its next frame): the peer's wake-up then costs what it costs in the stack.
    Sleep,
    /// Spin: the busy-polling case, both sides spinning.
    Spin,
}

/// Waits for the ack of message `seq`.
fn await_ack(acks: &Subscriber<Ack>, seq: u64, wait: AckWait) -> Ack {
    let give_up = Instant::now() + Duration::from_secs(5);
    loop {
        while let Some(a) = acks.receive().expect("ack stream") {
            if a.seq == seq {
                return *a;
            }
        }
        assert!(
            Instant::now() < give_up,
            "ipc_peer did not acknowledge message {seq}"
        );
        match wait {
            AckWait::Sleep => {
                acks.wait_events(Duration::from_millis(100))
                    .expect("ack events");
            }
            AckWait::Spin => std::hint::spin_loop(),
        }
    }
}

/// Sends through `send` until the peer answers: the peer is up and connected.
fn handshake(acks: &Subscriber<Ack>, mut send: impl FnMut(u64)) -> u64 {
    let give_up = Instant::now() + Duration::from_secs(20);
    let mut seq = 0;
    loop {
        seq += 1;
        send(seq);
        let wait = Instant::now() + Duration::from_millis(50);
        while Instant::now() < wait {
            if let Some(a) = acks.receive().expect("ack stream")
                && a.seq == seq
            {
                return seq;
            }
        }
        assert!(Instant::now() < give_up, "ipc_peer never answered");
    }
}

#[derive(Default)]
struct Results {
    cases: Vec<(String, Vec<u64>)>,
}

impl Results {
    fn add(&mut self, name: String, samples: Vec<u64>) {
        self.cases.push((name, samples));
    }

    fn p50(&self, name: &str) -> f64 {
        self.cases
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, s)| stats::nearest_rank(s, 0.5).unwrap_or(0) as f64)
            .unwrap_or(f64::NAN)
    }
}

/// Most samples kept per case for the percentile table.
const CAP: usize = 2_000_000;

/// Runs one criterion benchmark whose iteration is `one_way()`: one message handed over,
/// returning its one-way latency in ns. Keeps every latency for the percentile table.
fn measure(
    c: &mut Criterion,
    results: &mut Results,
    name: String,
    mut one_way: impl FnMut() -> u64,
) {
    let samples = RefCell::new(Vec::new());
    c.bench_function(&name, |b| {
        b.iter_custom(|iters| {
            let mut total = 0;
            for _ in 0..iters {
                let ns = one_way();
                let mut kept = samples.borrow_mut();
                if kept.len() < CAP {
                    kept.push(ns);
                }
                total += ns;
            }
            Duration::from_nanos(total)
        })
    });
    results.add(name, samples.into_inner());
}

fn small_message(c: &mut Criterion, results: &mut Results, at: Placement, case: &str, event: bool) {
    let name = format!("{}/{case}", at.name);
    let node = IpcNode::new("ipc_bench", settings()).unwrap();
    let mut pings = node.publisher::<Ping>(names::PING).unwrap();
    let acks = node.subscriber::<Ack>(names::ACK).unwrap();
    let _peer = spawn_peer(
        if event { "small-event" } else { "small-poll" },
        &namespace(),
        at,
    );
    let send = |pings: &mut Publisher<Ping>, seq: u64| {
        let write = |p: &mut Ping| {
            *p = Ping {
                seq,
                sent_ns: monotonic_ns(),
                payload: [seq; 7],
            }
        };
        if event {
            pings.publish_in_place(write).unwrap();
        } else {
            pings.send_in_place(write).unwrap();
        }
    };
    let mut seq = handshake(&acks, |s| send(&mut pings, s));
    let wait = if event { AckWait::Sleep } else { AckWait::Spin };
    measure(c, results, name, || {
        seq += 1;
        let t0 = monotonic_ns();
        send(&mut pings, seq);
        await_ack(&acks, seq, wait).received_ns.saturating_sub(t0)
    });
}

/// How much of the frame the producer writes before each hand-off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Produce {
    /// Every pixel, as a camera does. A 4 MiB write leaves the caches full of the frame and its
    /// stores still draining, and part of that lands inside the measured hand-off.
    WholeFrame,
    /// The header and the first and last 4 KiB: isolates the hand-off mechanism itself.
    Edges,
}

fn write_pixels(pixels: &mut [u8], seq: u64, produce: Produce) {
    match produce {
        Produce::WholeFrame => pixels.fill(seq as u8),
        Produce::Edges => {
            let n = pixels.len();
            pixels[..4096].fill(seq as u8);
            pixels[n - 4096..].fill(seq as u8);
        }
    }
}

/// A frame type the hand-off benchmark can write in place: header plus pixels.
trait InPlaceFrame: PlainData {
    const STREAM: &'static str;
    const MODE: &'static str;
    fn produce(&mut self, seq: u64, produce: Produce);
}

impl InPlaceFrame for Frame {
    const STREAM: &'static str = names::FRAME;
    const MODE: &'static str = "frame";
    fn produce(&mut self, seq: u64, produce: Produce) {
        self.set_header(seq, monotonic_ns(), FrameOrigin::Pattern);
        write_pixels(&mut self.pixels, seq, produce);
    }
}

impl InPlaceFrame for BigFrame {
    const STREAM: &'static str = names::BIG_FRAME;
    const MODE: &'static str = "big-frame";
    fn produce(&mut self, seq: u64, produce: Produce) {
        self.seq = seq;
        self.capture_time_ns = monotonic_ns();
        self.data_len = self.pixels.len() as u64;
        write_pixels(&mut self.pixels, seq, produce);
    }
}

fn frame_handoff<F: InPlaceFrame>(
    c: &mut Criterion,
    results: &mut Results,
    at: Placement,
    case: &str,
    produce: Produce,
) {
    let name = format!("{}/{case}", at.name);
    let node = IpcNode::new("ipc_bench", settings()).unwrap();
    let mut frames = node.publisher::<F>(F::STREAM).unwrap();
    let acks = node.subscriber::<Ack>(names::ACK).unwrap();
    let _peer = spawn_peer(F::MODE, &namespace(), at);
    let mut seq = handshake(&acks, |s| {
        frames.publish_in_place(|f| f.produce(s, produce)).unwrap()
    });
    measure(c, results, name, || {
        seq += 1;
        let mut produce_ns = 0;
        let t0 = monotonic_ns();
        frames
            .publish_in_place(|f| {
                let p0 = monotonic_ns();
                f.produce(seq, produce);
                produce_ns = monotonic_ns() - p0;
            })
            .unwrap();
        let ack = await_ack(&acks, seq, AckWait::Sleep);
        ack.received_ns.saturating_sub(t0 + produce_ns)
    });
}

fn frame_over_socket(c: &mut Criterion, results: &mut Results, at: Placement, case: &str) {
    let name = format!("{}/{case}", at.name);
    let dir = test_support::temp_dir("untangle_bench_uds");
    let path = dir.path().join("frames.sock");
    let _peer = spawn_peer("uds", path.to_str().unwrap(), at);
    let give_up = Instant::now() + Duration::from_secs(20);
    let mut stream = loop {
        match UnixStream::connect(&path) {
            Ok(s) => break s,
            Err(_) if Instant::now() < give_up => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => panic!("cannot connect to ipc_peer: {e}"),
        }
    };
    let mut frame = vec![0u8; FRAME_BYTES];
    let mut seq = 0u64;
    measure(c, results, name, || {
        seq += 1;
        frame.fill(seq as u8);
        let mut header = [0u8; 16];
        header[..8].copy_from_slice(&seq.to_le_bytes());
        header[8..].copy_from_slice(&(FRAME_BYTES as u64).to_le_bytes());
        let t0 = monotonic_ns();
        stream.write_all(&header).unwrap();
        stream.write_all(&frame).unwrap();
        let mut ack = [0u8; 24];
        stream.read_exact(&mut ack).unwrap();
        let received_ns = u64::from_le_bytes(ack[8..16].try_into().unwrap());
        received_ns.saturating_sub(t0)
    });
}

/// The operating system's own cost of waking a sleeping process with a 1-byte datagram, no
/// iceoryx2 involved: the floor under every event-woken figure above.
fn os_wakeup(c: &mut Criterion, results: &mut Results, at: Placement, case: &str) {
    let name = format!("{}/{case}", at.name);
    let dir = test_support::temp_dir("untangle_bench_wakeup");
    let here = dir.path().join("a.sock");
    let there = dir.path().join("b.sock");
    let socket = UnixDatagram::bind(&here).expect("bind datagram socket");
    socket
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let _peer = spawn_peer("dgram", there.to_str().unwrap(), at);
    let give_up = Instant::now() + Duration::from_secs(20);
    while socket.connect(&there).is_err() {
        assert!(Instant::now() < give_up, "ipc_peer dgram never bound");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut reply = [0u8; 8];
    measure(c, results, name, || {
        let t0 = monotonic_ns();
        socket.send(&t0.to_le_bytes()).unwrap();
        socket.recv(&mut reply).expect("dgram reply");
        u64::from_le_bytes(reply).saturating_sub(t0)
    });
}

fn print_summary(results: &mut Results) {
    println!("\nIPC one-way latency, two processes (percentiles over every measured message)");
    println!(
        "| case | messages | p50 (us) | p90 (us) | p99 (us) | max (us) |\n|---|---:|---:|---:|---:|---:|"
    );
    for (name, samples) in &mut results.cases {
        samples.sort_unstable();
        let us = |q: f64| stats::nearest_rank(samples, q).unwrap_or(0) as f64 / 1e3;
        println!(
            "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
            samples.len(),
            us(0.5),
            us(0.9),
            us(0.99),
            us(1.0)
        );
    }
    for at in [SAME_CORE, CROSS_CORE] {
        let p = |case: &str| results.p50(&format!("{}/{case}", at.name));
        let zero_copy = p("frame_handoff_921600B_zero_copy");
        let big = p("frame_handoff_4MiB_zero_copy");
        let socket = p("frame_921600B_unix_socket");
        let event = p("small_72B_event_wakeup");
        let edges = p("frame_handoff_921600B_zero_copy_edges_written");
        let big_edges = p("frame_handoff_4MiB_zero_copy_edges_written");
        if zero_copy.is_nan() {
            continue;
        }
        println!("\nRatios (p50), {}:", at.name);
        println!(
            "- Unix-socket copy / zero-copy hand-off, 921,600 B: {:.1}x (target >= 20x)",
            socket / zero_copy
        );
        println!(
            "- zero-copy hand-off 4 MiB / 921,600 B: {:.2}x (target <= 2x)",
            big / zero_copy
        );
        if !edges.is_nan() {
            println!(
                "- zero-copy hand-off 4 MiB / 921,600 B, edges written: {:.2}x (target <= 2x)",
                big_edges / edges
            );
        }
        println!(
            "- small message with event wake-up: {:.1} us p50 (target < 10 us)",
            event / 1e3
        );
    }
}

fn main() {
    let mut c = Criterion::default()
        .sample_size(40)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .configure_from_args();
    let mut results = Results::default();
    let placements: &[Placement] = match std::thread::available_parallelism() {
        Ok(n) if n.get() >= 2 => &[SAME_CORE, CROSS_CORE],
        _ => {
            eprintln!("one CPU: cross-core placement skipped");
            &[Placement {
                name: "same_core",
                sender_cpu: 0,
                peer_cpu: 0,
            }]
        }
    };
    for &at in placements {
        small_message(&mut c, &mut results, at, "small_72B_event_wakeup", true);
        // Two spinning processes on one core only take turns at the scheduler's pace.
        if at.sender_cpu != at.peer_cpu {
            small_message(&mut c, &mut results, at, "small_72B_busy_poll", false);
        }
        frame_handoff::<Frame>(
            &mut c,
            &mut results,
            at,
            "frame_handoff_921600B_zero_copy",
            Produce::WholeFrame,
        );
        frame_handoff::<BigFrame>(
            &mut c,
            &mut results,
            at,
            "frame_handoff_4MiB_zero_copy",
            Produce::WholeFrame,
        );
        frame_handoff::<Frame>(
            &mut c,
            &mut results,
            at,
            "frame_handoff_921600B_zero_copy_edges_written",
            Produce::Edges,
        );
        frame_handoff::<BigFrame>(
            &mut c,
            &mut results,
            at,
            "frame_handoff_4MiB_zero_copy_edges_written",
            Produce::Edges,
        );
        frame_over_socket(&mut c, &mut results, at, "frame_921600B_unix_socket");
        os_wakeup(&mut c, &mut results, at, "os_baseline_unix_datagram_wakeup");
    }
    c.final_summary();
    print_summary(&mut results);
}
