//! The process loop: wakes on any stream, reads every held sample, hands each to the
//! recorder, and flushes the file once a second. It never waits on a publisher: a recorder
//! that falls behind loses the oldest samples of a stream (the bus overwrites them, the
//! publisher goes on) and counts them.

use std::path::Path;
use std::time::Duration;

use bus::ipc::{Flow, IpcError, IpcNode, PlainData, StreamSettings, Subscriber};
use bus::messages::{ArmCommand, ArmState, CableState, Frame, PerceptionAnswer};
use bus::services;
use platform::clock::monotonic_ns;
use platform::sd_notify::{self, Watchdog};
use stack_config::StackConfig;

use crate::recorder::{RecordError, RecordStats, Recorder, UnixClock};

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// Longest the loop sleeps with nothing to read (the flush and the watchdog need it awake).
const TICK: Duration = Duration::from_millis(100);

/// Hands the samples `stream` holds to `record`, at most `most` of them: a recorder slower
/// than a stream must still come back to the others (and feed its watchdog); what it leaves
/// behind the bus overwrites, and the recorder counts it. A receive error is said, and the
/// stream read again at the next wake.
fn drain<T: PlainData>(stream: &Subscriber<T>, most: usize, mut record: impl FnMut(&T)) {
    for _ in 0..most {
        match stream.receive() {
            Ok(Some(sample)) => record(&sample),
            Ok(None) => return,
            Err(e) => {
                tracing::warn!("{e}");
                return;
            }
        }
    }
}

/// Records into `path` until SIGINT/SIGTERM, then closes the file.
pub fn run_recorder(config: &StackConfig, path: &Path) -> Result<RecordStats, ServiceError> {
    let node = IpcNode::new("record_proc", StreamSettings::from_config(&config.ipc))?;
    let frames = node.subscriber::<Frame>(services::CAMERA_FRAMES)?;
    let answers = node.subscriber::<PerceptionAnswer>(services::PERCEPTION_ANSWERS)?;
    let commands = node.subscriber::<ArmCommand>(services::ARM_COMMANDS)?;
    let states = node.subscriber::<ArmState>(services::ARM_STATE)?;
    let cable = node.subscriber::<CableState>(services::WORLD_CABLE)?;
    let mut recorder = Recorder::open(path, &config.record, &config.calibration, UnixClock::now())?;
    tracing::info!(
        "recording namespace {} into {}{}",
        config.ipc.namespace,
        recorder.path().display(),
        recorder
            .live_port()
            .map(|p| format!(
                "; live view on ws://{}:{p}",
                config.record.live_address.ip()
            ))
            .unwrap_or_default()
    );
    sd_notify::ready_or_log();
    let mut watchdog = Watchdog::from_env();
    let watches = [
        frames.watch(None),
        answers.watch(None),
        commands.watch(None),
        states.watch(None),
        cable.watch(None),
    ];
    // What a subscriber can hold: more than that was overwritten while the loop was away.
    let most = config.ipc.subscriber_buffer + 1;
    let mut failed = None;
    node.run_reactor(&watches, Some(TICK), |_| {
        watchdog.tick();
        drain(&frames, most, |f| recorder.frame(f));
        drain(&answers, most, |a| recorder.answer(a));
        drain(&commands, most, |c| recorder.command(c));
        drain(&states, most, |s| recorder.state(s));
        drain(&cable, most, |c| recorder.cable(c));
        if let Err(e) = recorder.flush_if_due(monotonic_ns()) {
            failed = Some(e);
            return Flow::Stop;
        }
        Flow::Continue
    })?;
    if let Some(e) = failed {
        return Err(e.into());
    }
    Ok(recorder.close()?)
}
