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
use world::{SimRobot, run_world};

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
    let jaw_open = config.arm.jaw_open_deg.to_radians();
    let robot = match SimRobot::start(
        config.arm.streamers.map(|s| s.bind_address()),
        [config.arm.left_listen, config.arm.right_listen],
        (cell.home_joints, [jaw_open; 2]),
        Duration::from_secs_f64(config.sim_robot.period_ms / 1e3),
        Duration::from_secs_f64(config.sim_robot.lag_ms / 1e3),
        false,
    ) {
        Ok(r) => r,
        Err(e) => {
            tracing::error!("cannot start the simulated robot: {e}");
            return ExitCode::FAILURE;
        }
    };
    tracing::info!(
        "simulated dVRK streaming to {} and {} every {} ms",
        config.arm.left_listen,
        config.arm.right_listen,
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
