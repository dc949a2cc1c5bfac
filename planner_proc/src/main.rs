//! planner_proc binary: one episode of Algorithm 1 through the real processes, journaled in the
//! run folder (`--run-dir DIR`, default `planner.journal_dir`) and resumed from it after a
//! restart; the `report` binary draws its report from there. `--arm-check` instead runs the
//! arm check of step 2: a Hold (must be done), a command holding NaN (must be refused without
//! motion), a Node Deletion, a Reidemeister move and a return home.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{ArmAction, ArmCommand, FaultKind, PrimitiveKind};
use clap::Parser;
use planner_proc::{ArmLink, Outcome};
use platform::clock::monotonic_ns;
use stack_config::StackConfig;
use stack_config::cli::ConfigArgs;

/// One episode of Algorithm 1 through the running processes, journaled and resumable.
#[derive(Parser)]
#[command(name = "planner_proc")]
struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// The run folder: the journal, resumed after a restart, and the report
    /// [default: planner.journal_dir]
    #[arg(long, value_name = "DIR")]
    run_dir: Option<PathBuf>,
    /// Run the arm check (step 2) instead of an episode
    #[arg(long)]
    arm_check: bool,
}

fn main() -> ExitCode {
    platform::log::init("planner_proc");
    let args: Args = match stack_config::cli::parse_or_exit("planner_proc") {
        Ok(a) => a,
        Err(code) => return code,
    };
    let config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    if args.arm_check {
        return arm_check(&config);
    }
    let run_dir = args
        .run_dir
        .unwrap_or_else(|| PathBuf::from(&config.planner.journal_dir));
    match planner_proc::process::run(&config, &run_dir) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}

fn arm_check(config: &StackConfig) -> ExitCode {
    match check_arm(config) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}

fn grasp(x: f64, y: f64, theta_deg: f64, dx: f64, dy: f64) -> ArmAction {
    ArmAction {
        active: 1,
        x_m: x,
        y_m: y,
        theta_rad: theta_deg.to_radians(),
        dx_m: dx,
        dy_m: dy,
        dtheta_rad: 0.0,
        grasp: 1,
        z_m: 0.0,
    }
}

fn check_arm(config: &StackConfig) -> Result<bool, bus::ipc::IpcError> {
    let node = IpcNode::new("planner_proc", StreamSettings::from_config(&config.ipc))?;
    let mut arm = ArmLink::open(&node, monotonic_ns())?;
    let wait = arm.wait_for_arm_ready(Duration::from_secs(5))?;
    if let Some(line) = wait.describe() {
        tracing::error!("after 5 s: {line}");
        return Ok(false);
    }
    let mut ok = true;

    let hold = arm.send(PrimitiveKind::Hold, [ArmAction::default(); 2], 0)?;
    let outcome = arm.await_outcome(hold, Duration::from_secs(2))?;
    tracing::info!("Hold -> {outcome:?}");
    ok &= outcome == Outcome::Done;

    let bad_id = hold + 1;
    let mut bad = ArmCommand {
        command_id: bad_id,
        episode_id: arm.episode_id(),
        issued_ns: monotonic_ns(),
        primitive: PrimitiveKind::NodeDeletion.code(),
        ..Default::default()
    };
    bad.actions[0] = ArmAction {
        active: 1,
        x_m: f64::NAN,
        grasp: 1,
        ..Default::default()
    };
    arm.send_raw(bad)?;
    let outcome = arm.await_outcome(bad_id, Duration::from_secs(2))?;
    tracing::info!("Node Deletion with NaN -> {outcome:?}");
    ok &= matches!(outcome, Outcome::Rejected { .. });

    let moves = [
        // Left pulls 3 cm away from the point the right arm holds.
        (
            PrimitiveKind::NodeDeletion,
            [
                grasp(-0.005, 0.005, 60.0, -0.03, 0.0),
                grasp(0.01, 0.0, 150.0, 0.0, 0.0),
            ],
        ),
        // Both endpoints pulled towards w_l and w_r.
        (
            PrimitiveKind::Reidemeister,
            [
                grasp(-0.02, 0.0, 90.0, -0.05, 0.0),
                grasp(0.02, 0.0, 90.0, 0.05, 0.0),
            ],
        ),
        (PrimitiveKind::Home, [ArmAction::default(); 2]),
    ];
    for (kind, actions) in moves {
        let start = Instant::now();
        let mut outcome = Outcome::Timeout;
        for _attempt in 0..3 {
            let id = arm.send(kind, actions, 0)?;
            outcome = arm.await_outcome(id, Duration::from_secs(60))?;
            // A fault on a silent robot (on a VM, a stalled robot process) is reset and the
            // move sent again, as Algorithm 1's planner will; other outcomes stand.
            let Outcome::Fault {
                kind: Some(FaultKind::MeasurementGap),
                reason,
            } = &outcome
            else {
                break;
            };
            tracing::warn!("{kind:?} -> fault ({reason}); resetting and retrying");
            let reset = arm.send(PrimitiveKind::ResetFault, [ArmAction::default(); 2], 0)?;
            arm.await_outcome(reset, Duration::from_secs(5))?;
        }
        let tips = arm
            .last_state()
            .map(|s| s.arms.map(|a| a.tip_position_m))
            .unwrap_or_default();
        tracing::info!(
            "{kind:?} -> {outcome:?} in {:.2} s; tips now at left ({:.3}, {:.3}, {:.3}) m, right ({:.3}, {:.3}, {:.3}) m",
            start.elapsed().as_secs_f64(),
            tips[0][0],
            tips[0][1],
            tips[0][2],
            tips[1][0],
            tips[1][1],
            tips[1][2]
        );
        ok &= outcome == Outcome::Done;
    }
    if ok {
        tracing::info!("arm check passed");
    } else {
        tracing::error!("arm check FAILED");
    }
    Ok(ok)
}
