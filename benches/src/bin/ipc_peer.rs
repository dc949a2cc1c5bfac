//! The receiving process of the IPC benchmark. Modes:
//!   small-event | small-poll | frame | big-frame   (iceoryx2, namespace from argv[2])
//!   uds PATH                                        (Unix domain socket, copying)
//!   dgram PATH                                      (1-byte datagram wake-up, no iceoryx2)
//!   [--cpu N] pins the peer to CPU N.
//! For each message it notes the CLOCK_MONOTONIC time it had the data in hand and answers with
//! an [`Ack`] (iceoryx2, busy-polled by the benchmark) or, for the socket, on the socket.

use std::io::{Read, Write};
use std::os::unix::net::UnixListener;
use std::process::ExitCode;

use benches::{Ack, BigFrame, Ping, frame_check, names};
use bus::ipc::{Flow, IpcNode, StreamSettings, Subscriber};
use bus::messages::{FRAME_BYTES, Frame};
use clap::Parser;
use platform::clock::monotonic_ns;

fn settings(namespace: &str) -> StreamSettings {
    StreamSettings {
        namespace: namespace.to_string(),
        max_subscribers: 2,
        max_publishers: 2,
        subscriber_buffer: 2,
        max_loaned: 2,
    }
}

/// What the peer receives.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Mode {
    SmallEvent,
    SmallPoll,
    Frame,
    BigFrame,
    Uds,
    Dgram,
}

/// The receiving process of the IPC benchmark.
#[derive(Parser)]
#[command(name = "ipc_peer")]
struct Args {
    mode: Mode,
    /// The iceoryx2 namespace; for uds and dgram, the socket's path
    #[arg(value_name = "NAMESPACE|PATH")]
    target: String,
    /// Pin the peer to CPU N
    #[arg(long, value_name = "N")]
    cpu: Option<usize>,
}

fn main() -> ExitCode {
    platform::log::init("ipc_peer");
    let args: Args = match stack_config::cli::parse_or_exit("ipc_peer") {
        Ok(a) => a,
        Err(code) => return code,
    };
    if let Some(cpu) = args.cpu
        && let Err(e) = platform::sched::pin_current_thread(cpu)
    {
        tracing::error!("{e}");
        return ExitCode::FAILURE;
    }
    let arg = &args.target;
    let result = match args.mode {
        Mode::Uds => serve_uds(arg),
        Mode::Dgram => serve_datagram(arg),
        Mode::SmallEvent => serve(arg, names::PING, true, |p: &Ping| (p.seq, p.payload[6])),
        Mode::SmallPoll => serve(arg, names::PING, false, |p: &Ping| (p.seq, p.payload[6])),
        Mode::Frame => serve(arg, names::FRAME, true, |f: &Frame| {
            let ok = f.validate_layout().is_ok() as u64;
            (f.seq, frame_check(f.seq, &f.pixels) ^ ok)
        }),
        Mode::BigFrame => serve(arg, names::BIG_FRAME, true, |f: &BigFrame| {
            (f.seq, frame_check(f.seq, &f.pixels))
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}

/// Receives `T` on `stream` (sleeping on the event, or spinning when `wake_on_event` is false)
/// and acknowledges each message with its receive time.
fn serve<T: bus::ipc::PlainData>(
    namespace: &str,
    stream: &str,
    wake_on_event: bool,
    read: impl Fn(&T) -> (u64, u64),
) -> Result<(), String> {
    let node = IpcNode::new("ipc_peer", settings(namespace)).map_err(|e| e.to_string())?;
    let input: Subscriber<T> = node.subscriber(stream).map_err(|e| e.to_string())?;
    let mut acks = node
        .publisher::<Ack>(names::ACK)
        .map_err(|e| e.to_string())?;
    let mut answer = |input: &Subscriber<T>| -> Result<(), String> {
        while let Some(sample) = input.receive().map_err(|e| e.to_string())? {
            let (seq, check) = read(&sample);
            let received_ns = monotonic_ns();
            drop(sample);
            let ack = Ack {
                seq,
                received_ns,
                check,
            };
            // Event-woken peers wake the sender too; a busy-polling sender polls.
            if wake_on_event {
                acks.publish_copy(ack)
            } else {
                acks.send_in_place(|a| *a = ack)
            }
            .map_err(|e| e.to_string())?;
        }
        Ok(())
    };
    if wake_on_event {
        let watches = [input.watch(None)];
        let mut failure = None;
        node.run_reactor(&watches, None, |_| match answer(&input) {
            Ok(()) => Flow::Continue,
            Err(e) => {
                failure = Some(e);
                Flow::Stop
            }
        })
        .map_err(|e| e.to_string())?;
        failure.map_or(Ok(()), Err)
    } else {
        while !node.termination_requested() {
            answer(&input)?;
            std::hint::spin_loop();
        }
        Ok(())
    }
}

/// Reads 16-byte headers (seq, length) and then the whole frame into its own buffer, as a
/// copying stack must, then answers with (seq, received_ns, check).
fn serve_uds(path: &str) -> Result<(), String> {
    let _ = std::fs::remove_file(path);
    let listener = UnixListener::bind(path).map_err(|e| e.to_string())?;
    let (mut stream, _) = listener.accept().map_err(|e| e.to_string())?;
    let mut frame = vec![0u8; FRAME_BYTES];
    let mut header = [0u8; 16];
    loop {
        if stream.read_exact(&mut header).is_err() {
            return Ok(()); // the benchmark closed the socket
        }
        let seq = u64::from_le_bytes(header[..8].try_into().unwrap_or_default());
        let len = u64::from_le_bytes(header[8..].try_into().unwrap_or_default()) as usize;
        if len != FRAME_BYTES {
            return Err(format!("frame of {len} bytes, expected {FRAME_BYTES}"));
        }
        stream.read_exact(&mut frame).map_err(|e| e.to_string())?;
        let received_ns = monotonic_ns();
        let check = frame_check(seq, &frame);
        let mut ack = [0u8; 24];
        ack[..8].copy_from_slice(&seq.to_le_bytes());
        ack[8..16].copy_from_slice(&received_ns.to_le_bytes());
        ack[16..].copy_from_slice(&check.to_le_bytes());
        stream.write_all(&ack).map_err(|e| e.to_string())?;
    }
}

/// Answers each datagram with the time it woke up with it in hand: the OS's wake-up cost.
fn serve_datagram(path: &str) -> Result<(), String> {
    let _ = std::fs::remove_file(path);
    let socket = std::os::unix::net::UnixDatagram::bind(path).map_err(|e| e.to_string())?;
    let mut buf = [0u8; 8];
    loop {
        let (_, from) = socket.recv_from(&mut buf).map_err(|e| e.to_string())?;
        let received_ns = monotonic_ns();
        let Some(to) = from.as_pathname() else {
            return Err("datagram from an unnamed socket".into());
        };
        socket
            .send_to(&received_ns.to_le_bytes(), to)
            .map_err(|e| e.to_string())?;
    }
}
