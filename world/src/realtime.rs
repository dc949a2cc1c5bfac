//! The world process's real-time loop: every camera frame (1/60 s) it reads the simulated
//! robot's joints, turns them into tool poses through the PSM kinematics, steps the cable and
//! the jaws, and publishes the ground truth `CableState`.

use bus::ipc::{IpcError, IpcNode, StreamSettings};
use bus::messages::CableState;
use bus::services::WORLD_CABLE;
use dvrk::kinematics::PsmMount;
use platform::clock::monotonic_ns;
use platform::periodic::{LatePolicy, Periodic, Wake};
use platform::sd_notify::{self, Watchdog};
use sim::world::World;
use stack_config::StackConfig;

use crate::cable_state::write_cable_state;
use crate::sim_robot::SimRobot;
use crate::tool_pose::tool_pose;

/// What the loop did, for the log.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WorldStats {
    pub frames: u64,
    /// Frames whose physics finished after the next frame was due.
    pub overruns: u64,
    pub worst_step_ms: f64,
    pub mean_step_ms: f64,
}

/// Runs `world` against `robot` in real time until `stop()` says so; `each_second` sees the
/// world once a second of frames (the caller keeps its state).
pub fn run_world(
    config: &StackConfig,
    world: &mut World,
    robot: &SimRobot,
    mounts: &[PsmMount; 2],
    episode_id: u64,
    stop: &dyn Fn() -> bool,
    each_second: &mut dyn FnMut(&World),
) -> Result<WorldStats, IpcError> {
    lower_this_threads_priority();
    let node = IpcNode::new("world", StreamSettings::from_config(&config.ipc))?;
    let mut publisher = node.publisher::<CableState>(WORLD_CABLE)?;
    // The simulated robot is serving (the caller started it) and the cable stream is open.
    sd_notify::ready_or_log();
    let mut watchdog = Watchdog::from_env();
    let period_ns = (world.frame_s() * 1e9) as u64;
    let frames_per_second = (1.0 / world.frame_s()).round().max(1.0) as u64;
    let mut stats = WorldStats::default();
    let mut total_ms = 0.0;
    // Late frames: `Restart`. A whole period or more behind, the frames owed are dropped and
    // the schedule restarts from the late one rather than racing to catch up: frames run back
    // to back would starve the simulated robot's thread (see `lower_this_threads_priority`) on
    // a machine already too slow for the physics, and nothing is phase-locked to the world (the
    // camera renders the newest state). The simulated cable falls behind the clock by the
    // frames dropped.
    let mut schedule = Periodic::new(period_ns, LatePolicy::Restart);
    while !stop() && !node.termination_requested() {
        watchdog.tick();
        let Wake::Tick(_) = schedule.wait() else {
            continue; // a signal: the loop condition decides
        };
        let started = monotonic_ns();
        let robot_now = robot.snapshot();
        let tools = [0, 1].map(|i| {
            Some(tool_pose(
                &mounts[i],
                &robot_now.position[i],
                robot_now.jaw[i],
            ))
        });
        world.step(tools);
        let seq = stats.frames;
        publisher.publish_in_place(|out| {
            write_cable_state(world, seq, episode_id, monotonic_ns(), out)
        })?;
        let step_ms = (monotonic_ns() - started) as f64 / 1e6;
        stats.frames += 1;
        if stats.frames.is_multiple_of(frames_per_second) {
            each_second(world);
        }
        total_ms += step_ms;
        stats.worst_step_ms = stats.worst_step_ms.max(step_ms);
        stats.mean_step_ms = total_ms / stats.frames as f64;
        if monotonic_ns() > schedule.next_deadline_ns() {
            stats.overruns += 1;
        }
    }
    Ok(stats)
}

/// The physics thread yields to the simulated robot's thread (started before it, at normal
/// priority): on a busy machine a starved robot falls silent and the arm faults, which a real
/// dVRK never does because the physics is not in its loop.
fn lower_this_threads_priority() {
    // SAFETY: plain syscalls on the calling thread; failure only leaves the priority as it is.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        let _ = libc::setpriority(libc::PRIO_PROCESS, tid, 5);
    }
}
