//! The camera loop: on absolute deadlines at `camera.rate_hz`, loan a sample, let the source
//! write the frame into it, stamp it, send it and wake the subscribers.

use bus::ipc::{IpcError, IpcNode, StreamSettings};
use bus::messages::Frame;
use bus::services;
use platform::clock::monotonic_ns;
use platform::periodic::{LatePolicy, Periodic, Wake};
use platform::sd_notify::{self, Watchdog};
use stack_config::StackConfig;

use crate::source::{FrameSource, SourceError};

#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CameraStats {
    pub published: u64,
    pub skipped: u64,
    /// Periods dropped because the loop woke a whole period or more late (frames not produced).
    pub overruns: u64,
    /// Periods in which the source had no input yet (nothing published).
    pub waiting: u64,
    /// Time spent in the source writing published frames, ns (summed).
    pub fill_ns: u64,
    /// Time spent loaning, stamping, sending and notifying published frames, ns (summed).
    pub publish_ns: u64,
}

/// Publishes frames from `source` until SIGINT/SIGTERM, the source ends, or `max_frames`.
pub fn run_camera(
    config: &StackConfig,
    source: &mut dyn FrameSource,
    max_frames: Option<u64>,
) -> Result<CameraStats, CameraError> {
    let node = IpcNode::new("camera_proc", StreamSettings::from_config(&config.ipc))?;
    if node.cleaned_at_start > 0 {
        tracing::info!(
            "removed the resources of {} dead node(s)",
            node.cleaned_at_start
        );
    }
    let mut publisher = node.publisher::<Frame>(services::CAMERA_FRAMES)?;
    sd_notify::ready_or_log();
    let mut watchdog = Watchdog::from_env();
    let period_ns = (1e9 / config.camera.rate_hz) as u64;
    // Late frames: `Restart`. A frame is captured (or rendered) for the moment it is published,
    // so frames owed for a stall (suspended, overloaded) are worth nothing, and a burst of them
    // would only load perception; after a stall the frames are evenly spaced again from the
    // late one. Nothing downstream depends on the camera's phase.
    let mut schedule = Periodic::new(period_ns, LatePolicy::Restart);
    let origin = source.origin();
    let mut stats = CameraStats::default();
    let mut seq = 0u64;
    // Said once per wait: a camera waiting for the world would otherwise log every period.
    let mut waiting_said = false;

    while !node.termination_requested() && max_frames.is_none_or(|m| stats.published < m) {
        watchdog.tick();
        let Wake::Tick(_) = schedule.wait() else {
            continue; // a signal: the loop condition decides
        };
        let start = monotonic_ns();
        let mut fill_ns = 0;
        let outcome = publisher.try_publish_in_place(|frame: &mut Frame| {
            let fill_start = monotonic_ns();
            let capture_ns = source.fill(&mut frame.pixels);
            fill_ns = monotonic_ns() - fill_start;
            frame.set_header(seq, capture_ns?, origin);
            Ok::<(), SourceError>(())
        })?;
        match outcome {
            Ok(()) => {
                stats.published += 1;
                stats.fill_ns += fill_ns;
                stats.publish_ns += (monotonic_ns() - start).saturating_sub(fill_ns);
                seq += 1;
                waiting_said = false;
            }
            Err(SourceError::Ended) => break,
            Err(SourceError::NotYet) => {}
            Err(SourceError::Waiting(why)) => {
                stats.waiting += 1;
                if !waiting_said {
                    // Expected until the source has input (the world's first state): said as
                    // progress, not as a fault.
                    tracing::info!("{why}");
                    waiting_said = true;
                }
            }
            Err(e) => {
                stats.skipped += 1;
                tracing::warn!("{e}");
            }
        }
    }
    stats.overruns = schedule.stats().missed_deadlines;
    Ok(stats)
}
