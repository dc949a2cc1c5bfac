//! world binary (simulation only): the simulated dVRK over UDP and the simulated cable, stepped
//! in real time against the robot's tool tips and published as `CableState`, until
//! SIGINT/SIGTERM.

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use dvrk::kinematics::{Workcell, WorkcellGeometry};
use sim::cable::CableParams;
use sim::grasp::JawParams;
use sim::knots::Tier;
use sim::world::World;
use stack_config::cli::ConfigArgs;
use world::{RobotOptions, SimRobot, run_world};

/// The simulated world: the simulated dVRK over UDP and the simulated cable, in real time.
#[derive(Parser)]
#[command(name = "world")]
struct Args {
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    platform::log::init("world");
    let args: Args = match stack_config::cli::parse_or_exit("world") {
        Ok(a) => a,
        Err(code) => return code,
    };
    let config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    let arm = &config.arm;
    let geometry = WorkcellGeometry {
        rcm_m: arm.rcm_m,
        base_yaw_deg: arm.base_yaw_deg,
        home_m: arm.home_m,
        approach_tilt_deg: arm.approach_tilt_deg,
    };
    let cell = match Workcell::new(&geometry) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("workcell: {e}");
            return ExitCode::from(2);
        }
    };
    // The config parser keeps the tier in 1..=5.
    let tier = Tier::from_number(config.world.tier).unwrap_or(Tier::T1);
    let (mut world, layout) = match World::with_knot(
        tier,
        config.world.seed,
        &CableParams::default(),
        JawParams::default(),
    ) {
        Ok(w) => w,
        Err(e) => {
            tracing::error!(
                "cannot generate the tier-{} knot of seed {}: {e}",
                tier.number(),
                config.world.seed
            );
            return ExitCode::from(2);
        }
    };
    if let Err(e) = world.set_walls(Some(world::box_walls(&config))) {
        tracing::error!("the box: {e}");
        return ExitCode::from(2);
    }
    tracing::info!(
        "tier {} seed {}: {} ({} spheres, {:.1} cm)",
        tier.number(),
        config.world.seed,
        layout.name(),
        world.positions().len(),
        world.cable().params().length() * 100.0
    );
    note_this_start(tier.number(), config.world.seed);
    let jaw_open = config.arm.jaw_open_deg.to_radians();
    let robot = match SimRobot::start(
        config.sim_robot.bind,
        config.sim_robot.stream_to,
        (cell.home_joints, [jaw_open; 2]),
        RobotOptions {
            period: Duration::from_secs_f64(config.sim_robot.period_ms / 1e3),
            lag: Duration::from_secs_f64(config.sim_robot.lag_ms / 1e3),
            record_goals: false,
            monitor_file: std::env::var_os("UNTANGLE_SAFETY_MONITOR_DIR").map(|d| {
                std::path::PathBuf::from(d)
                    .join(format!("safety_monitor.{}.json", std::process::id()))
            }),
        },
    ) {
        Ok(r) => r,
        Err(e) => {
            tracing::error!("cannot start the simulated robot: {e}");
            return ExitCode::FAILURE;
        }
    };
    tracing::info!(
        "simulated dVRK streaming to {} and {} every {} ms",
        config.sim_robot.stream_to[0],
        config.sim_robot.stream_to[1],
        config.sim_robot.period_ms
    );
    platform::shutdown::install();
    let stats = match run_world(
        &config,
        &mut world,
        &robot,
        &cell.mounts,
        config.world.seed,
        &platform::shutdown::requested,
    ) {
        Ok(s) => s,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::FAILURE;
        }
    };
    // The ground truth a person (and the main job's report) judges the episode by: the paper's
    // success predicate on the final cable.
    let points = world.positions();
    let radius = world.cable().params().radius;
    let crossings = sim::topology::graph::CableGraph::from_cable(points, radius).crossing_count();
    let verdict = format!(
        "final cable: {crossings} crossings, {} (the paper's success: at most one crossing and no knot)",
        if sim::topology::is_untangled(points, radius) {
            "untangled"
        } else {
            "not untangled"
        }
    );
    tracing::info!("{verdict}");
    if let Some(path) = std::env::var_os("UNTANGLE_GROUND_TRUTH")
        && let Err(e) = std::fs::write(&path, format!("{verdict}\n"))
    {
        tracing::error!(
            "cannot write {}: {e}",
            std::path::Path::new(&path).display()
        );
    }
    let s = robot.snapshot();
    // The monitor's verdict, machine-readable, on stdout (and in the log).
    let monitor = s.monitor.summary_line();
    println!("{monitor}");
    tracing::info!("{monitor}");
    tracing::info!(
        "stopping; {} frames ({} late, physics {:.2} ms mean, {:.2} ms worst); {} servo_jp goals, {} datagrams refused, faults {:?}",
        stats.frames,
        stats.overruns,
        stats.mean_step_ms,
        stats.worst_step_ms,
        s.commands,
        s.refused_datagrams,
        s.faulted
    );
    ExitCode::SUCCESS
}

/// Appends this start to the run folder's start log (`UNTANGLE_WORLD_STARTS`, when set) and
/// says when it is not the first: a restarted world generates its knot afresh, and the planner
/// goes on with state from the cable before.
fn note_this_start(tier: u32, seed: u64) {
    let Some(path) = std::env::var_os("UNTANGLE_WORLD_STARTS").map(std::path::PathBuf::from) else {
        return;
    };
    let before = std::fs::read_to_string(&path)
        .map(|t| t.lines().filter(|l| !l.trim().is_empty()).count())
        .unwrap_or(0);
    if before > 0 {
        tracing::warn!(
            "the simulated world restarted (start {} of this run): the tier-{tier} knot of seed {seed} was generated afresh, so the cable is not the one the planner last saw",
            before + 1
        );
    }
    let line = format!(
        "start {}: tier {tier} seed {seed} pid {}\n",
        before + 1,
        std::process::id()
    );
    let appended = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| std::io::Write::write_all(&mut f, line.as_bytes()));
    if let Err(e) = appended {
        tracing::error!("cannot append to {}: {e}", path.display());
    }
}
