//! Shared pieces of the benchmarks: the message types the IPC benchmark sends, and its peer
//! protocol. The peer is a second process (`ipc_peer`), so every figure crosses a process
//! boundary as it does in the stack.

use bus::ipc::PlainData;
use iceoryx2::prelude::*;

/// Bytes of the large frame used to show that hand-off cost does not grow with size.
pub const BIG_FRAME_BYTES: usize = 4 << 20;

/// A 72-byte control-sized message (the size of a small command).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
pub struct Ping {
    pub seq: u64,
    pub sent_ns: u64,
    pub payload: [u64; 7],
}

/// The peer's answer: when (CLOCK_MONOTONIC) it had message `seq` in hand.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
pub struct Ack {
    pub seq: u64,
    pub received_ns: u64,
    /// A value computed from the received data, so the peer cannot skip reading it.
    pub check: u64,
}

/// A 4 MiB frame, laid out like [`bus::messages::Frame`].
#[derive(ZeroCopySend)]
#[repr(C)]
pub struct BigFrame {
    pub seq: u64,
    pub capture_time_ns: u64,
    pub data_len: u64,
    pub pixels: [u8; BIG_FRAME_BYTES],
}

impl std::fmt::Debug for BigFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "BigFrame {{ seq: {}, data_len: {} }}",
            self.seq, self.data_len
        )
    }
}

// SAFETY: integers and byte arrays only.
unsafe impl PlainData for Ping {}
unsafe impl PlainData for Ack {}
unsafe impl PlainData for BigFrame {}

pub mod names {
    pub const PING: &str = "bench/ping";
    pub const FRAME: &str = "bench/frame";
    pub const BIG_FRAME: &str = "bench/big_frame";
    pub const ACK: &str = "bench/ack";
}

/// What the peer checks of a frame it received in place: header fields and the first and last
/// pixel bytes (a consumer reads a frame where it lies; it does not copy it).
pub fn frame_check(seq: u64, pixels: &[u8]) -> u64 {
    seq ^ ((pixels[0] as u64) << 8) ^ ((pixels[pixels.len() - 1] as u64) << 16)
}
