//! Lock-step evaluation (simulation only): the planner's episode driver, perception's pipeline
//! and the arm's primitive planner and trajectories run against the simulated world as fast as
//! the CPU allows. The same code as the live stack, minus the clock and the processes: the
//! perceiver renders the world through the stack's camera model and answers in-process; the
//! executor runs each command through `lockstep::LockStep`.

pub mod cli;

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::{Duration, Instant};

use arm_proc::primitives::PlanError;
use bus::messages::{
    ArmAction, ArmCommand, CommandRejection, FRAME_BYTES, Frame, FrameOrigin, PerceptionRequest,
    PerceptionResponse, PrimitiveKind,
};
use lockstep::LockStep;
use perception_proc::Perception;
use planner_proc::algorithm::EndReason;
use planner_proc::commander::Commander;
use planner_proc::episode::{
    ArmResult, EpisodeEnd, EpisodeSettings, EpisodeSummary, Executor, Perceiver, Refusal,
    run_episode, workspace_from,
};
use planner_proc::live::write_png;
use platform::clock::monotonic_ns;
use sim::cable::CableParams;
use sim::grasp::{JawEvent, JawParams};
use sim::knots::Tier;
use sim::topology::is_untangled;
use sim::world::World;
use sim::{Appearance, CameraModel, GripperView, Scene};
use stack_config::{Policy, StackConfig};

/// Wall-clock budget of one trial on this machine.
pub const TRIAL_WALL_BUDGET: Duration = Duration::from_secs(240);

/// Simulated seconds the world settles after each primitive before the camera looks.
pub const SETTLE_S: f64 = 0.75;

/// The paper's failure modes (Sec. VI-D), as they show in simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FailureMode {
    /// A: the arm faulted or could not execute a grasp (collision, unreachable target).
    ArmFailure,
    /// B: a jaw stayed wedged between cable segments.
    Wedged,
    /// C: premature termination: Eq. 4 said untangled, the cable is not.
    PrematureTermination,
    /// D: terminated for lack of progress (Eq. 4) or at the action cap.
    NoProgress,
    /// E: the cable left the reachable workspace.
    LeftWorkspace,
}

impl FailureMode {
    pub const ALL: [FailureMode; 5] = [
        FailureMode::ArmFailure,
        FailureMode::Wedged,
        FailureMode::PrematureTermination,
        FailureMode::NoProgress,
        FailureMode::LeftWorkspace,
    ];

    pub fn letter(&self) -> char {
        match self {
            FailureMode::ArmFailure => 'A',
            FailureMode::Wedged => 'B',
            FailureMode::PrematureTermination => 'C',
            FailureMode::NoProgress => 'D',
            FailureMode::LeftWorkspace => 'E',
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrialSpec {
    pub tier: Tier,
    pub seed: u64,
    pub policy: Policy,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TrialResult {
    pub spec: TrialSpec,
    /// The paper's success: at most one crossing and no knot, at the end.
    pub success: bool,
    pub end: String,
    pub actions: u32,
    pub node_deletions: u32,
    pub recoveries: u32,
    pub failure: Option<FailureMode>,
    pub wedge_events: u32,
    pub faults: u32,
    /// Simulated seconds of arm motion.
    pub arm_s: f64,
    pub wall_s: f64,
}

/// The world shared by the perceiver (which looks) and the executor (which moves).
struct SimWorld {
    lockstep: LockStep,
    camera: CameraModel,
    appearance: Appearance,
    radius: f64,
    frame: Box<Frame>,
    seq: u64,
    wedge_events: u32,
    faults: u32,
    arm_s: f64,
}

impl SimWorld {
    /// Renders the world as the camera sees it now.
    fn render(&mut self) -> Result<(), String> {
        let nodes = self.lockstep.world.positions().to_vec();
        let grippers = self.lockstep.tools().map(|t| {
            Some(GripperView {
                tip: t.tip,
                approach: t.approach(),
                closing: t.closing(),
                jaw_angle_rad: t.jaw_angle,
            })
        });
        let scene = Scene {
            nodes: &nodes,
            radius: self.radius,
            grippers,
        };
        self.seq += 1;
        sim::render(
            &scene,
            &self.appearance,
            &self.camera,
            self.seq,
            &mut self.frame.pixels[..FRAME_BYTES],
        )
        .map_err(|e| e.to_string())?;
        self.frame
            .set_header(self.seq, monotonic_ns(), FrameOrigin::Simulated);
        Ok(())
    }
}

struct SimPerceiver<'p> {
    world: Rc<RefCell<SimWorld>>,
    perception: &'p mut Perception,
}

impl Perceiver for SimPerceiver<'_> {
    fn perceive(&mut self, request: &PerceptionRequest) -> Result<PerceptionResponse, String> {
        let mut w = self.world.borrow_mut();
        // Every frame rendered now is after the last motion, as the request's selector asks.
        w.render()?;
        let mut response = PerceptionResponse::default();
        self.perception.answer(request, &w.frame, &mut response);
        Ok(response)
    }

    fn save_frame(&mut self, seq: u64, path: &Path) -> bool {
        let w = self.world.borrow();
        w.frame.seq == seq && write_png(&w.frame.pixels[..FRAME_BYTES], path).is_ok()
    }
}

struct SimExecutor {
    world: Rc<RefCell<SimWorld>>,
    /// Wall-clock budget of the trial: a simulation that crawls (a violent contact can need
    /// many substeps) ends the trial instead of the evaluation.
    deadline: Instant,
}

impl Executor for SimExecutor {
    fn execute(&mut self, command: &ArmCommand) -> Result<ArmResult, String> {
        if Instant::now() > self.deadline {
            return Ok(ArmResult::Timeout);
        }
        let mut w = self.world.borrow_mut();
        match w.lockstep.execute(command, SETTLE_S) {
            Ok(outcome) => {
                w.arm_s += outcome.duration_s;
                w.wedge_events += outcome
                    .events
                    .iter()
                    .filter(|(_, _, e)| *e == JawEvent::Wedged)
                    .count() as u32;
                if outcome.faulted {
                    w.faults += 1;
                    Ok(ArmResult::Fault(
                        "joint tracking error beyond tolerance".into(),
                    ))
                } else {
                    Ok(ArmResult::Done)
                }
            }
            Err(e) => Ok(ArmResult::Rejected(refusal(&e))),
        }
    }

    fn await_sent(&mut self, _command_id: u64) -> Result<ArmResult, String> {
        Err("a lock-step episode is never resumed".into())
    }

    fn recover(&mut self, next_id: u64) -> Result<u64, String> {
        let home = ArmCommand {
            command_id: next_id,
            primitive: PrimitiveKind::Home.code(),
            actions: [ArmAction::default(); 2],
            ..Default::default()
        };
        let mut w = self.world.borrow_mut();
        w.lockstep
            .execute(&home, SETTLE_S)
            .map(|_| 1)
            .map_err(|e| e.to_string())
    }

    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

/// The arm's refusal as the planner reads it: a target off the table is the cable out of reach.
fn refusal(e: &PlanError) -> Refusal {
    match e {
        PlanError::Rejected(CommandRejection::OutsideWorkspace { .. }) => {
            Refusal::OutsideWorkspace(e.to_string())
        }
        _ => Refusal::Arm(e.to_string()),
    }
}

/// Runs one trial: the seeded knot of `spec.tier`, Algorithm 1 with `spec.policy`, to the end.
/// With `run_dir`, the journal and frames go there (as the live planner writes them).
pub fn run_trial(
    config: &StackConfig,
    perception: &mut Perception,
    spec: TrialSpec,
    run_dir: Option<PathBuf>,
    verbose: bool,
) -> Result<TrialResult, String> {
    let started = Instant::now();
    let params = CableParams::default();
    let (world, _layout) = World::with_knot(spec.tier, spec.seed, &params, JawParams::default())
        .map_err(|e| format!("tier {} seed {}: {e}", spec.tier.number(), spec.seed))?;
    let lockstep = LockStep::new(config, world).map_err(|e| e.to_string())?;
    let camera = calibration::sim_camera::camera_from_calibration(&config.calibration)
        .map_err(|e| e.to_string())?;
    // SAFETY: Frame is plain data; zero is a valid value.
    let frame: Box<Frame> = unsafe { Box::new_zeroed().assume_init() };
    let shared_world = Rc::new(RefCell::new(SimWorld {
        lockstep,
        camera,
        appearance: Appearance::from_seed(spec.seed),
        radius: params.radius,
        frame,
        seq: 0,
        wedge_events: 0,
        faults: 0,
        arm_s: 0.0,
    }));
    let mut config = config.clone();
    config.planner.policy = spec.policy;
    let settings = EpisodeSettings {
        // Unique per trial: perception keeps keyframes per episode.
        episode_id: spec.tier.number() as u64 * 1_000_000 + spec.seed * 10 + spec.policy as u64,
        policy: spec.policy,
        workspace: workspace_from(&config),
        run_dir,
        scenario: format!("tier {} seed {}", spec.tier.number(), spec.seed),
        verbose,
        frame_wait: Duration::from_millis(100),
        max_perception_failures: 3,
    };
    let commander = Commander::new(&config);
    let mut perceiver = SimPerceiver {
        world: shared_world.clone(),
        perception,
    };
    let mut executor = SimExecutor {
        world: shared_world.clone(),
        deadline: started + TRIAL_WALL_BUDGET,
    };
    let summary = run_episode(&settings, &commander, &mut perceiver, &mut executor)
        .map_err(|e| e.to_string())?;
    let w = shared_world.borrow();
    let points = w.lockstep.world.positions();
    let success = is_untangled(points, w.radius);
    let bounds = config.workspace.table;
    let outside = points.iter().any(|p| !bounds.contains(p[0], p[1]));
    let failure = classify(&summary, success, outside, w.wedge_events, w.faults);
    Ok(TrialResult {
        spec,
        success,
        end: summary.end.describe(),
        actions: summary.actions,
        node_deletions: summary.node_deletions,
        recoveries: summary.recoveries,
        failure,
        wedge_events: w.wedge_events,
        faults: w.faults,
        arm_s: w.arm_s,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// Which of the paper's failure modes ended an unsuccessful trial, in order of what a person
/// watching would name first.
pub fn classify(
    summary: &EpisodeSummary,
    success: bool,
    cable_outside: bool,
    wedge_events: u32,
    faults: u32,
) -> Option<FailureMode> {
    if success {
        return None;
    }
    let refused_outside = summary
        .steps
        .iter()
        .any(|s| s.result.refused_outside_workspace());
    Some(if cable_outside || refused_outside {
        FailureMode::LeftWorkspace
    } else if wedge_events > 0 {
        FailureMode::Wedged
    } else if faults > 0
        || matches!(summary.end, EpisodeEnd::ArmFailed(_))
        || summary.failed_actions > 0
    {
        FailureMode::ArmFailure
    } else if summary.end == EpisodeEnd::Algorithm(EndReason::Untangled) {
        FailureMode::PrematureTermination
    } else {
        FailureMode::NoProgress
    })
}
