//! world binary (simulation only): the simulated dVRK (over UDP, or ROS 2 CRTK over DDS where
//! `arm.backend = "crtk"`) and the simulated cable, stepped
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
    let seed = config.world.seed;
    let saved = std::env::var_os("UNTANGLE_WORLD_STATE").map(std::path::PathBuf::from);
    let (mut world, how) = match resume_or_generate(tier, seed, saved.as_deref()) {
        Ok(w) => w,
        Err(e) => {
            tracing::error!(
                "cannot generate the tier-{} knot of seed {seed}: {e}",
                tier.number()
            );
            return ExitCode::from(2);
        }
    };
    if let Err(e) = world.set_walls(Some(world::box_walls(&config))) {
        tracing::error!("the box: {e}");
        return ExitCode::from(2);
    }
    tracing::info!(
        "tier {} seed {seed}: {how} ({} spheres, {:.1} cm)",
        tier.number(),
        world.positions().len(),
        world.cable().params().length() * 100.0
    );
    note_this_start(tier.number(), seed, &how);
    let jaw_open = config.arm.jaw_open_deg.to_radians();
    let options = RobotOptions {
        period: Duration::from_secs_f64(config.sim_robot.period_ms / 1e3),
        lag: Duration::from_secs_f64(config.sim_robot.lag_ms / 1e3),
        record_goals: false,
        monitor_file: std::env::var_os("UNTANGLE_SAFETY_MONITOR_DIR").map(|d| {
            std::path::PathBuf::from(d).join(format!("safety_monitor.{}.json", std::process::id()))
        }),
    };
    let start = (cell.home_joints, [jaw_open; 2]);
    // The front end arm_proc's backend speaks: the streamer's UDP, or ROS 2 CRTK over DDS.
    let crtk = config.arm.backend == stack_config::ArmBackend::Crtk;
    let started = if crtk {
        SimRobot::start_crtk(config.crtk.domain, config.crtk.arms.clone(), start, options)
    } else {
        SimRobot::start(
            config.sim_robot.bind,
            config.sim_robot.stream_to,
            start,
            options,
        )
    };
    let robot = match started {
        Ok(r) => r,
        Err(e) => {
            tracing::error!("cannot start the simulated robot: {e}");
            return ExitCode::FAILURE;
        }
    };
    if crtk {
        tracing::info!(
            "simulated dVRK on ROS 2 CRTK, DDS domain {}: /{}/measured_js and /{}/measured_js at 100 Hz, disabled until enabled and homed",
            config.crtk.domain,
            config.crtk.arms[0],
            config.crtk.arms[1]
        );
    } else {
        tracing::info!(
            "simulated dVRK streaming to {} and {} every {} ms",
            config.sim_robot.stream_to[0],
            config.sim_robot.stream_to[1],
            config.sim_robot.period_ms
        );
    }
    platform::shutdown::install();
    let stats = match run_world(
        &config,
        &mut world,
        &robot,
        &cell.mounts,
        config.world.seed,
        &platform::shutdown::requested,
        &mut |w| keep_state(w, tier.number(), seed, saved.as_deref()),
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
        "stopping; {} frames ({} late, physics {:.2} ms mean, {:.2} ms worst); {} servo_jp goals, {} datagrams refused, {:?} goals ignored before enable and home, faults {:?}",
        stats.frames,
        stats.overruns,
        stats.mean_step_ms,
        stats.worst_step_ms,
        s.commands,
        s.refused_datagrams,
        s.ignored_goals,
        s.faulted
    );
    ExitCode::SUCCESS
}

/// The world to start from: the cable saved by the world before this one (a restart), else the
/// seeded knot generated afresh; with how it came, for the log.
fn resume_or_generate(
    tier: Tier,
    seed: u64,
    saved: Option<&std::path::Path>,
) -> Result<(World, String), sim::knots::KnotError> {
    let params = CableParams::default();
    if let Some(path) = saved {
        match world::saved_state::restore(path, tier.number(), seed, &params, JawParams::default())
        {
            Ok(w) => {
                let age = std::fs::metadata(path)
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| t.elapsed().ok())
                    .map_or(String::new(), |a| {
                        format!(", saved {:.1} s before", a.as_secs_f64())
                    });
                return Ok((
                    w,
                    format!("resumed the cable of the world before this one{age}"),
                ));
            }
            Err(world::saved_state::RestoreError::Absent) => {}
            Err(e) => tracing::warn!(
                "saved world state {}: {e}; generating the knot",
                path.display()
            ),
        }
    }
    let (w, layout) = World::with_knot(tier, seed, &params, JawParams::default())?;
    Ok((w, format!("{} generated", layout.name())))
}

/// Keeps the cable's state where a restarted world finds it.
fn keep_state(world: &World, tier: u32, seed: u64, path: Option<&std::path::Path>) {
    if let Some(path) = path
        && let Err(e) = world::saved_state::save(world, tier, seed, path)
    {
        tracing::warn!("cannot keep the world state in {}: {e}", path.display());
    }
}

/// Appends this start to the run folder's start log (`UNTANGLE_WORLD_STARTS`, when set) and
/// says when it is not the first: a restarted world resumed the cable saved before it (tools
/// let go), or, with none saved, generated its knot afresh while the planner goes on with state
/// from the cable before.
fn note_this_start(tier: u32, seed: u64, how: &str) {
    let Some(path) = std::env::var_os("UNTANGLE_WORLD_STARTS").map(std::path::PathBuf::from) else {
        return;
    };
    let before = std::fs::read_to_string(&path)
        .map(|t| t.lines().filter(|l| !l.trim().is_empty()).count())
        .unwrap_or(0);
    if before > 0 {
        tracing::warn!(
            "the simulated world restarted (start {} of this run): {how}; the tools let go of the cable",
            before + 1
        );
    }
    let line = format!(
        "start {}: tier {tier} seed {seed} pid {}: {how}\n",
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
