//! arm_proc's process wiring: the real-time loop on its own thread; this (IPC) thread takes
//! commands, plans them (the allocating work) and publishes `ArmState`.

use std::sync::Arc;
use std::time::Duration;

use bus::ipc::{Exit, Flow, IpcError, IpcNode, StreamSettings, Wake};
use bus::messages::{ArmCommand, ArmState, ArmStatus, PrimitiveKind, RejectionKind};
use bus::services;
use platform::clock::monotonic_ns;
use platform::sd_notify::{self, Watchdog};
use stack_config::{ArmBackend as BackendChoice, StackConfig};

use crate::backend::ArmBackend;
use crate::backend::crtk::CrtkBackend;
use crate::backend::sim::SimBackend;
use crate::backend::socket::SocketBackend;
use crate::controller::{Controller, Input, Reason, Report};
use crate::intake::{CommandIntake, Decision};
use crate::primitives::{PlanError, PrimitivePlanner};
use crate::rt::{self, LoopCore, LoopShared};
use crate::silence::{self, SilenceNotice};

#[derive(Debug, thiserror::Error)]
pub enum ArmError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("workcell: {0}")]
    Workcell(#[from] dvrk::kinematics::KinematicsError),
    #[error("backend: {0}")]
    Backend(#[from] std::io::Error),
}

/// Runs arm_proc until SIGINT/SIGTERM.
pub fn run_arm(config: &StackConfig) -> Result<Exit, ArmError> {
    let planner = PrimitivePlanner::new(&config.arm, config.workspace.table)?;
    let tick_s = 1.0 / config.arm.rate_hz;
    let mut controller = Controller::new(tick_s, config.arm.measurement_timeout_ms / 1e3);
    if config.dry_run {
        controller = controller.rehearsing();
        tracing::warn!(
            "dry run: each command is reviewed and planned, then answered done; no goal goes to the robot"
        );
    }
    let shared = Arc::new(LoopShared::new(*controller.report()));
    let node = IpcNode::new("arm_proc", StreamSettings::from_config(&config.ipc))?;
    let commands = node.subscriber::<ArmCommand>(services::ARM_COMMANDS)?;
    let mut states = node.publisher::<ArmState>(services::ARM_STATE)?;
    let boot_ns = monotonic_ns();

    // Where each PSM's measurements are expected, as said when one is silent.
    let (loop_thread, psm_sources) = match config.arm.backend {
        BackendChoice::Socket => {
            let backend = SocketBackend::start(
                [config.arm.left_listen, config.arm.right_listen],
                config.arm.streamers,
                Duration::from_secs_f64(config.arm.stream_period_ms / 1e3),
            )?;
            tracing::info!(
                "hearing PSM1's streamer at {} only (on {}), PSM2's at {} (on {})",
                config.arm.streamers[0],
                config.arm.left_listen,
                config.arm.streamers[1],
                config.arm.right_listen
            );
            (
                spawn_loop(config, controller, backend, shared.clone())?,
                [0, 1].map(|i| {
                    let listen = [config.arm.left_listen, config.arm.right_listen][i];
                    format!(
                        "its sawSocketStreamer at {}, listened for on {listen}",
                        config.arm.streamers[i]
                    )
                }),
            )
        }
        BackendChoice::Crtk => {
            let (domain, names) = (config.crtk.domain, config.crtk.arms.clone());
            let backend = CrtkBackend::start(
                domain,
                names.clone(),
                Duration::from_secs_f64(config.arm.stream_period_ms / 1e3),
                config.dry_run,
            )
            .map_err(|e| ArmError::Backend(std::io::Error::other(e.to_string())))?;
            if config.dry_run {
                tracing::info!(
                    "CRTK over DDS domain {domain}: {} (left) and {} (right), heard only: a dry run sends no state command (no enable, no home) and no goal",
                    names[0],
                    names[1]
                );
            } else {
                tracing::info!(
                    "CRTK over DDS domain {domain}: {} (left) and {} (right); nothing is sent before each arm's command topics match and it says ENABLED and homed",
                    names[0],
                    names[1]
                );
            }
            (
                spawn_loop(config, controller, backend, shared.clone())?,
                names.map(|n| {
                    let when = if config.dry_run {
                        "heard whatever its state (a dry run)"
                    } else {
                        "heard once it says ENABLED and homed"
                    };
                    format!(
                        "its CRTK topics /{n}/measured_js and /{n}/jaw/measured_js on DDS domain {domain}, {when}"
                    )
                }),
            )
        }
        BackendChoice::Sim => {
            let backend = SimBackend::new(&planner.home(), config.sim_robot.lag_ms / 1e3);
            (
                spawn_loop(config, controller, backend, shared.clone())?,
                [1, 2].map(|i| format!("the simulated PSM{i} inside arm_proc")),
            )
        }
    };
    let mut silence = SilenceNotice::new(boot_ns);

    let mut intake = CommandIntake::new(config.workspace.table);
    let stale_ns = (config.arm.command_timeout_ms * 1e6) as u64;
    let mut rejection: Option<(u64, RejectionKind, Reason)> = None;
    // The motion handed to the loop and not yet seen finished: the loop's report lags by up
    // to a tick, so "busy" is judged from this as well.
    let mut in_flight: Option<u64> = None;
    let mut seq = 0u64;
    let mut ipc_error = None;
    sd_notify::ready_or_log();
    // Kept alive from this (periodic, 100 Hz) thread, never from the loop, and only while the
    // loop's tick count moves: a stalled loop falls silent and the service manager restarts us.
    let mut watchdog = Watchdog::from_env();
    let mut loop_ticks = 0;
    // The deadline is not a demand on the planner (it is silent while a primitive runs): each
    // miss makes the reactor reap dead nodes, which is how a planner that died is noticed.
    let watches = [commands.watch(Some(Duration::from_millis(100)))];
    let exit = node.run_reactor(&watches, Some(Duration::from_millis(10)), |wake| {
        if let Wake::Ready { events, .. } = wake {
            let report = shared.report.load();
            if events.publisher_died && (report.status == ArmStatus::Busy || in_flight.is_some()) {
                let _ = shared.inputs.push(Input::Fault(Reason::truncated(
                    "the planner died during the primitive: holding",
                )));
            }
            loop {
                let command = match commands.receive() {
                    Ok(Some(sample)) => *sample,
                    Ok(None) => break,
                    Err(e) => {
                        ipc_error = Some(e);
                        return Flow::Stop;
                    }
                };
                let report = shared.report.load();
                if in_flight
                    .is_some_and(|id| report.command_id == id && report.status != ArmStatus::Busy)
                    || report.status == ArmStatus::Fault
                {
                    in_flight = None;
                }
                let outcome = handle(
                    &command,
                    &mut intake,
                    &planner,
                    &shared,
                    stale_ns,
                    &mut in_flight,
                );
                if let Err(refused) = outcome {
                    tracing::warn!("refused: {}", refused.reason);
                    rejection = Some((
                        command.command_id,
                        refused.kind,
                        Reason::truncated(&refused.reason),
                    ));
                }
            }
        }
        while shared.retired.pop().is_some() {}
        seq += 1;
        let mut state = arm_state(seq, boot_ns, &shared, &planner, rejection);
        state.dry_run = config.dry_run as u32;
        if state.timing.ticks != loop_ticks {
            loop_ticks = state.timing.ticks;
            watchdog.tick();
        }
        if let Err(e) = states.publish_copy(state) {
            ipc_error = Some(e);
            return Flow::Stop;
        }
        say_which_psms_are_silent(&mut silence, &state, &psm_sources);
        Flow::Continue
    });
    shared
        .stop
        .store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = loop_thread.join();
    say_how_the_loop_kept_time(&shared.timing.load());
    say_what_the_link_heard(&shared.health.load());
    match (exit, ipc_error) {
        (_, Some(e)) => Err(e.into()),
        (Ok(exit), None) => Ok(exit),
        (Err(e), None) => Err(e.into()),
    }
}

/// Two seconds after the start, then every ten while a PSM is silent: arm_proc is up and hears
/// nothing from it at its configured source (`silence`).
fn say_which_psms_are_silent(notice: &mut SilenceNotice, state: &ArmState, sources: &[String; 2]) {
    let measured_ns = state.arms.map(|a| a.measured_ns);
    if let Some(silent) = notice.due(state.time_ns, measured_ns) {
        let up_for = notice.up_for_s(state.time_ns);
        tracing::warn!("{}", silence::describe(up_for, silent, sources));
    }
}

/// How the loop kept time, one machine-readable line at exit, for the benchmarks (with and
/// without the recorder beside the loop) and for a lab judging its robot PC: said after the
/// loop has ended, never from inside it.
fn say_how_the_loop_kept_time(t: &bus::messages::LoopTiming) {
    let bound = |f| t.lateness_bound_us(f).unwrap_or(0);
    tracing::info!(
        "loop at exit: {{\"ticks\":{},\"missed_deadlines\":{},\"max_lateness_us\":{:.0},\"p99_lateness_under_us\":{},\"p999_lateness_under_us\":{}}}",
        t.ticks,
        t.missed_deadlines,
        t.max_lateness_ns as f64 / 1e3,
        bound(0.99),
        bound(0.999)
    );
}

/// The robot link's account at exit, one machine-readable line (JSON after a fixed prefix, as
/// the fault campaign reads it): what was heard, what was refused and why, what was sent.
fn say_what_the_link_heard(l: &bus::messages::LinkCounters) {
    tracing::info!(
        "robot link at exit: {{\"datagrams_received\":{},\"from_unknown\":{},\"implausible\":{},\"malformed\":{},\"oversized\":{},\"unexpected\":{},\"commands_sent\":{},\"send_errors\":{}}}",
        l.datagrams_received,
        l.from_unknown,
        l.implausible,
        l.malformed,
        l.oversized,
        l.unexpected,
        l.commands_sent,
        l.send_errors
    );
}

fn spawn_loop<B: ArmBackend + 'static>(
    config: &StackConfig,
    controller: Controller,
    backend: B,
    shared: Arc<LoopShared>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let period_ns = (1e9 / config.arm.rate_hz) as u64;
    let spin_ns = (config.arm.spin_us * 1e3) as u64;
    let (priority, cpu) = (config.arm.realtime_priority, config.arm.cpu as usize);
    std::thread::Builder::new()
        .name("arm-loop".into())
        .spawn(move || {
            let report = rt::prepare_realtime(priority, cpu);
            // Said here, before the loop starts: nothing is logged from inside it.
            if report.complete() {
                tracing::info!("{}", report.describe());
            } else {
                tracing::warn!("{}", report.describe());
            }
            let mut core = LoopCore {
                controller,
                backend,
                lateness: Default::default(),
            };
            rt::run(&mut core, &shared, period_ns, spin_ns);
        })
}

/// A command refused without motion: of which kind (what the planner acts on), and why (for
/// people).
#[derive(Debug)]
struct Refused {
    kind: RejectionKind,
    reason: String,
}

impl Refused {
    fn new(kind: RejectionKind, reason: String) -> Self {
        Self { kind, reason }
    }

    /// A motion the primitive planner would not plan: its validation's kind, or unplannable.
    fn unplanned(e: PlanError) -> Self {
        let kind = match &e {
            PlanError::Rejected(r) => r.kind(),
            PlanError::Unreachable { .. } | PlanError::NotAMotion { .. } => {
                RejectionKind::Unplannable
            }
        };
        Self::new(kind, e.to_string())
    }
}

/// Any command but ResetFault, refused untried when the arm cannot take it: a latched fault
/// first, then no measurement yet. A fault that keeps the loop from commanding (measurements it
/// refused, a gap in them) is cleared by a reset, not by waiting for a measurement, and the
/// planner recovers from a refusal that says the arm is faulted; "no measurement yet" it waits
/// out. A planner resumed after a power cut met an arm faulted before it ever commanded.
fn refuse_what_the_arm_cannot_take(report: &Report, id: u64) -> Option<Refused> {
    if report.status == ArmStatus::Fault {
        return Some(Refused::new(
            RejectionKind::Faulted,
            format!(
                "command {id}: the arm is faulted ({}); send ResetFault first",
                report.fault.as_str()
            ),
        ));
    }
    (!report.commanding).then(|| {
        Refused::new(
            RejectionKind::NoMeasurement,
            format!("command {id}: no measurement from the robot yet"),
        )
    })
}

/// Reviews one command and hands it to the loop; the error is why it was refused.
fn handle(
    command: &ArmCommand,
    intake: &mut CommandIntake,
    planner: &PrimitivePlanner,
    shared: &LoopShared,
    stale_ns: u64,
    in_flight: &mut Option<u64>,
) -> Result<(), Refused> {
    let id = command.command_id;
    let kind = match intake.review(command) {
        Decision::Duplicate => return Ok(()),
        Decision::Reject(reason) => return Err(Refused::new(reason.kind(), reason.to_string())),
        Decision::Accept(kind) => kind,
    };
    let age = monotonic_ns().saturating_sub(command.issued_ns);
    if age > stale_ns {
        return Err(Refused::new(
            RejectionKind::Stale,
            format!(
                "command {id}: issued {:.0} ms ago, stale (limit {:.0} ms)",
                age as f64 / 1e6,
                stale_ns as f64 / 1e6
            ),
        ));
    }
    let report = shared.report.load();
    if kind != PrimitiveKind::ResetFault
        && let Some(refused) = refuse_what_the_arm_cannot_take(&report, id)
    {
        return Err(refused);
    }
    let input = match kind {
        PrimitiveKind::ResetFault => {
            *in_flight = None;
            Input::Reset(id)
        }
        PrimitiveKind::Hold => {
            // A hold ends whatever motion is under way.
            *in_flight = None;
            Input::Hold(id)
        }
        _ if report.status == ArmStatus::Busy || in_flight.is_some() => {
            return Err(Refused::new(
                RejectionKind::Busy,
                format!(
                    "command {id}: busy with command {}",
                    in_flight.unwrap_or(report.command_id)
                ),
            ));
        }
        _ => {
            let plan = planner
                .plan(command, &report.setpoint)
                .map_err(Refused::unplanned)?;
            *in_flight = Some(id);
            Input::Execute(Box::new(plan))
        }
    };
    shared.inputs.push(input).map_err(|_| {
        Refused::new(
            RejectionKind::QueueFull,
            format!("command {id}: loop input queue full"),
        )
    })?;
    // One line per command handed to the loop: what a fault campaign counts executions by
    // (each id at most once, across restarts of this process too).
    tracing::info!("executing command {} ({kind:?})", command.command_id);
    Ok(())
}

/// The published state: the loop's report plus tip poses (forward kinematics) and refusals.
fn arm_state(
    seq: u64,
    boot_ns: u64,
    shared: &LoopShared,
    planner: &PrimitivePlanner,
    rejection: Option<(u64, RejectionKind, Reason)>,
) -> ArmState {
    let report = shared.report.load();
    let mut state = ArmState {
        seq,
        time_ns: monotonic_ns(),
        boot_ns,
        command_id: report.command_id,
        primitive: report.primitive,
        phase: report.phase,
        status: report.status.code(),
        fault_reason: report.fault,
        fault_kind: report.fault_kind.code(),
        timing: shared.timing.load(),
        link: shared.health.load(),
        ..Default::default()
    };
    if let Some((id, kind, reason)) = rejection {
        state.rejected_command_id = id;
        state.rejection_kind = kind.code();
        state.rejection_reason = reason;
    }
    for side in 0..2 {
        let arm = &mut state.arms[side];
        arm.valid = report.commanding as u32;
        arm.measured_ns = report.measured_ns[side];
        arm.joints = report.measured.joints[side];
        arm.jaw_rad = report.measured.jaws[side];
        arm.setpoint = report.setpoint.joints[side];
        arm.jaw_setpoint_rad = report.setpoint.jaws[side];
        let tip = planner.workcell.mounts[side].forward(&arm.joints);
        let t = tip.translation.vector;
        arm.tip_position_m = [t.x, t.y, t.z];
        let r = tip.rotation.to_rotation_matrix();
        for (i, v) in r.matrix().transpose().iter().enumerate() {
            arm.tip_rotation[i] = *v;
        }
    }
    state
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_faulted_arm_refuses_as_faulted_even_before_it_ever_commanded() {
        let mut report = *Controller::new(1e-3, 0.030).report();
        assert!(!report.commanding, "a loop that has not commanded yet");
        let refused = refuse_what_the_arm_cannot_take(&report, 7).expect("refused");
        assert_eq!(refused.kind, RejectionKind::NoMeasurement);
        // Refused measurements latched a fault before the loop ever commanded: a reset clears
        // it, and the refusal must say so (the planner recovers from "faulted" only).
        report.status = ArmStatus::Fault;
        let refused = refuse_what_the_arm_cannot_take(&report, 7).expect("refused");
        assert_eq!(refused.kind, RejectionKind::Faulted);
        assert!(
            refused.reason.contains("send ResetFault first"),
            "{}",
            refused.reason
        );
        report.status = ArmStatus::Idle;
        report.commanding = true;
        assert!(refuse_what_the_arm_cannot_take(&report, 7).is_none());
    }
}
