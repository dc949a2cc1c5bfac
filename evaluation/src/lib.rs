//! Lock-step evaluation (simulation only): the planner's episode driver, perception's pipeline
//! and the arm's primitive planner and trajectories run against the simulated world as fast as
//! the CPU allows. The same code as the live stack, minus the clock and the processes: the
//! perceiver renders the world through the stack's camera model and answers in-process; the
//! executor runs each command through `lockstep::LockStep`.

pub mod cli;
pub mod oracle;

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use arm_proc::primitives::PlanError;
use bus::messages::{
    ArmCommand, CommandRejection, FRAME_BYTES, Frame, FrameOrigin, PerceptionRequest,
    PerceptionResponse, PrimitiveKind,
};
use lockstep::LockStep;
use oracle::{KeyframeCounts, OracleParams, add_grasp_noise, oracle_answer};
use perception_proc::Perception;
use planner_proc::algorithm::EndReason;
use planner_proc::commander::Commander;
use planner_proc::episode::{
    ArmResult, EpisodeEnd, EpisodeSettings, Executor, Perceiver, Refusal, run_episode,
    workspace_from,
};
use planner_proc::live::write_png;
use platform::clock::monotonic_ns;
use sim::Point;
use sim::cable::Cable;
use sim::cable::CableParams;
use sim::grasp::{JawEvent, JawParams, ToolPose};
use sim::knots::{KnotError, Tier, generate};
use sim::topology::is_untangled;
use sim::world::World;
use sim::{Appearance, CameraModel, GripperView, Scene};
use stack_config::{Policy, StackConfig};

/// Simulated work one trial may take, in cable substeps: 600 simulated seconds at twice the
/// configured 12,000 substeps per second (the most a frame takes, under tension). The longest
/// trial of the shipped table took 65 s of arm motion. A trial's result depends on its seed
/// alone: a wall-clock budget once cut trials short on a loaded machine ("no outcome from the
/// arm in time") that ran through alone.
pub const TRIAL_SUBSTEP_BUDGET: u64 = 600 * 2 * 12_000;

/// Simulated seconds the world settles after each primitive before the camera looks.
pub const SETTLE_S: f64 = 0.75;

/// The paper's failure modes (Sec. VI-D), as they show in simulation, and one the paper does
/// not have: perception gave no usable answer.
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
    /// P (not the paper's): perception failed, the episode ended without its answer.
    PerceptionFailure,
}

impl FailureMode {
    /// The paper's five, in its order.
    pub const PAPER: [FailureMode; 5] = [
        FailureMode::ArmFailure,
        FailureMode::Wedged,
        FailureMode::PrematureTermination,
        FailureMode::NoProgress,
        FailureMode::LeftWorkspace,
    ];

    pub const ALL: [FailureMode; 6] = [
        FailureMode::ArmFailure,
        FailureMode::Wedged,
        FailureMode::PrematureTermination,
        FailureMode::NoProgress,
        FailureMode::LeftWorkspace,
        FailureMode::PerceptionFailure,
    ];

    pub fn letter(&self) -> char {
        match self {
            FailureMode::ArmFailure => 'A',
            FailureMode::Wedged => 'B',
            FailureMode::PrematureTermination => 'C',
            FailureMode::NoProgress => 'D',
            FailureMode::LeftWorkspace => 'E',
            FailureMode::PerceptionFailure => 'P',
        }
    }
}

/// What ended an episode, by kind (the episode's typed end, without its words).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Ending {
    /// Eq. 4: I_ref is denser than I_t' (for O: the ground-truth success predicate).
    Untangled,
    /// Eq. 4: I_t' is as dense as I_t'-5.
    NoProgress,
    /// `planner.max_actions` reached.
    ActionCap,
    /// A grasp outside the workspace that Re-Posing could not bring back.
    OutOfReach,
    /// The arm failed in a way the planner cannot act on (a timeout).
    ArmFailed,
    /// Perception gave no usable answer, several times in a row.
    PerceptionFailed,
    /// Perception saw no cable to act on, several frames in a row.
    NoCableInView,
    /// Nothing was driven: the journal said the episode was over.
    AlreadyEnded,
}

impl Ending {
    pub const ALL: [Ending; 8] = [
        Ending::Untangled,
        Ending::NoProgress,
        Ending::ActionCap,
        Ending::OutOfReach,
        Ending::ArmFailed,
        Ending::PerceptionFailed,
        Ending::NoCableInView,
        Ending::AlreadyEnded,
    ];

    pub fn of(end: &EpisodeEnd) -> Self {
        match end {
            EpisodeEnd::Algorithm(EndReason::Untangled) => Ending::Untangled,
            EpisodeEnd::Algorithm(EndReason::NoProgress) => Ending::NoProgress,
            EpisodeEnd::Algorithm(EndReason::ActionCap) => Ending::ActionCap,
            EpisodeEnd::Algorithm(EndReason::OutOfReach) => Ending::OutOfReach,
            EpisodeEnd::ArmFailed(_) | EpisodeEnd::NeedsOperator(_) => Ending::ArmFailed,
            EpisodeEnd::PerceptionFailed(_) => Ending::PerceptionFailed,
            EpisodeEnd::NoCableInView(_) => Ending::NoCableInView,
            EpisodeEnd::AlreadyEnded => Ending::AlreadyEnded,
        }
    }

    /// The name in trials.csv and the table's columns.
    pub fn name(&self) -> &'static str {
        match self {
            Ending::Untangled => "untangled",
            Ending::NoProgress => "no_progress",
            Ending::ActionCap => "action_cap",
            Ending::OutOfReach => "out_of_reach",
            Ending::ArmFailed => "arm_failed",
            Ending::PerceptionFailed => "perception_failed",
            Ending::NoCableInView => "no_cable",
            Ending::AlreadyEnded => "already_ended",
        }
    }
}

/// Who perceives in a trial: the learned models with one of the paper's policies, or the
/// simulator's ground truth (O) with the full planner (H+L+S).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrialPolicy {
    Learned(Policy),
    Oracle,
    /// O with Gaussian noise on every grasp point it answers, after refinement: what
    /// perception precision the physics demands.
    NoisyOracle(GraspNoise),
}

/// The noise of a [`TrialPolicy::NoisyOracle`]: a standard deviation per image axis, pixels.
/// 10 px is 3.75 mm on the table, less than the cable's 5 mm width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraspNoise {
    Px3,
    Px10,
}

impl GraspNoise {
    pub const ALL: [GraspNoise; 2] = [GraspNoise::Px3, GraspNoise::Px10];

    pub fn sigma_px(self) -> f32 {
        match self {
            GraspNoise::Px3 => 3.0,
            GraspNoise::Px10 => 10.0,
        }
    }

    fn policy_name(self) -> &'static str {
        match self {
            GraspNoise::Px3 => "O+3px",
            GraspNoise::Px10 => "O+10px",
        }
    }
}

impl TrialPolicy {
    pub fn name(&self) -> &'static str {
        match self {
            TrialPolicy::Learned(p) => p.name(),
            TrialPolicy::Oracle => "O",
            TrialPolicy::NoisyOracle(n) => n.policy_name(),
        }
    }

    /// The planner's policy: O runs Algorithm 1 with every flag, as H+L+S does, so the two
    /// differ only in perception.
    pub fn planner_policy(&self) -> Policy {
        match self {
            TrialPolicy::Learned(p) => *p,
            TrialPolicy::Oracle | TrialPolicy::NoisyOracle(_) => Policy::HLS,
        }
    }

    /// A digit for the episode id (unique per policy).
    fn code(&self) -> u64 {
        match self {
            TrialPolicy::Learned(p) => *p as u64,
            TrialPolicy::Oracle => 9,
            TrialPolicy::NoisyOracle(GraspNoise::Px3) => 7,
            TrialPolicy::NoisyOracle(GraspNoise::Px10) => 8,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrialSpec {
    pub tier: Tier,
    pub seed: u64,
    pub policy: TrialPolicy,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TrialResult {
    pub spec: TrialSpec,
    /// The paper's success: at most one crossing and no knot, at the end (the simulator).
    pub success: bool,
    /// Ended by Eq. 4 "untangled" and the simulator agrees (see [`clean_success`]).
    pub clean_success: bool,
    pub ending: Ending,
    /// The ending in words, with its details.
    pub end: String,
    pub actions: u32,
    pub node_deletions: u32,
    pub recoveries: u32,
    /// What ended an unsuccessful trial (see [`classify`]).
    pub failure: Option<FailureMode>,
    /// Jaws that opened and stayed caught in the cable, over the episode.
    pub wedge_events: u32,
    /// A jaw still wedged when the episode ended.
    pub wedged_at_end: bool,
    /// What the jaws closed on, over the episode.
    pub grasps: GraspTally,
    /// World frames in which the cable hung from a tool that held none of it (see
    /// [`CARRIED_HEIGHT_M`]).
    pub carried_frames: u32,
    /// Grasps refused as outside the workspace (by the planner or the arm).
    pub refusals: u32,
    pub faults: u32,
    /// Simulated seconds of arm motion.
    pub arm_s: f64,
    /// Stopped at [`TRIAL_SUBSTEP_BUDGET`]: no failure mode, reported apart.
    pub cut_short: bool,
    /// Simulated seconds of the world (the primitives and the settling after each), and the
    /// frames of them the resting cable slept through.
    pub world_s: f64,
    pub slept_frames: u64,
    /// Wall-clock seconds of the trial, its knot's generation not included.
    pub wall_s: f64,
}

/// What every closing of a jaw caught, over an episode: the physics' answer to how precise a
/// grasp must be (a jaw a few millimetres off its strand presses it into the foam and closes
/// on nothing, or takes its neighbour as well).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GraspTally {
    /// Closed on one strand.
    pub one_strand: u32,
    /// Closed on two strands or more.
    pub several_strands: u32,
    /// Closed on nothing.
    pub missed: u32,
    /// A grip that the cable then pulled out of the jaws.
    pub slipped: u32,
}

impl GraspTally {
    /// Counts one jaw event (events other than closings and slips count nowhere).
    pub fn count(&mut self, event: JawEvent) {
        match event {
            JawEvent::Grasped { strands: 1 } => self.one_strand += 1,
            JawEvent::Grasped { .. } => self.several_strands += 1,
            JawEvent::Missed => self.missed += 1,
            JawEvent::Slipped => self.slipped += 1,
            JawEvent::None | JawEvent::Released | JawEvent::Wedged => {}
        }
    }

    /// Every closing of a jaw.
    pub fn closings(&self) -> u32 {
        self.one_strand + self.several_strands + self.missed
    }

    pub fn add(&mut self, other: &GraspTally) {
        self.one_strand += other.one_strand;
        self.several_strands += other.several_strands;
        self.missed += other.missed;
        self.slipped += other.slipped;
    }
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
    grasps: GraspTally,
    /// World frames in which the cable hung from a tool holding none of it.
    carried_frames: u32,
    faults: u32,
    arm_s: f64,
    /// The trial ran out of [`TRIAL_SUBSTEP_BUDGET`].
    cut_short: bool,
    /// The cable as the learned policy looked at it, query by query (DAgger's on-policy states).
    looked_at: Vec<Vec<Point>>,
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
        let seen = w.lockstep.world.positions().to_vec();
        w.looked_at.push(seen);
        let mut response = PerceptionResponse::default();
        self.perception.answer(request, &w.frame, &mut response);
        Ok(response)
    }

    fn save_frame(&mut self, seq: u64, path: &Path) -> bool {
        let w = self.world.borrow();
        w.frame.seq == seq && write_png(&w.frame.pixels[..FRAME_BYTES], path).is_ok()
    }
}

/// Policy O's perception: the frame is rendered as for the models (for the journal's frames),
/// the answer comes from the simulated cable itself.
struct OraclePerceiver {
    world: Rc<RefCell<SimWorld>>,
    params: OracleParams,
    /// This episode's keyframes (one perceiver per trial).
    keyframes: KeyframeCounts,
    /// O+3px and O+10px: the noise on each grasp point, seeded by the trial.
    noise: Option<(GraspNoise, sim::rng::Rng)>,
}

impl Perceiver for OraclePerceiver {
    fn perceive(&mut self, request: &PerceptionRequest) -> Result<PerceptionResponse, String> {
        let mut w = self.world.borrow_mut();
        w.render()?;
        let mut answer = oracle_answer(
            request,
            &mut self.keyframes,
            w.lockstep.world.positions(),
            w.radius,
            &w.camera,
            &self.params,
            w.frame.seq,
            monotonic_ns(),
        );
        if let Some((noise, rng)) = &mut self.noise {
            add_grasp_noise(&mut answer, noise.sigma_px(), rng);
        }
        Ok(answer)
    }

    fn save_frame(&mut self, seq: u64, path: &Path) -> bool {
        let w = self.world.borrow();
        w.frame.seq == seq && write_png(&w.frame.pixels[..FRAME_BYTES], path).is_ok()
    }
}

struct SimExecutor {
    world: Rc<RefCell<SimWorld>>,
    /// Cable substeps the trial may take in all (see [`TRIAL_SUBSTEP_BUDGET`]).
    budget_substeps: u64,
}

impl Executor for SimExecutor {
    fn execute(&mut self, command: &ArmCommand) -> Result<ArmResult, String> {
        let mut w = self.world.borrow_mut();
        if out_of_budget(&mut w, self.budget_substeps) {
            return Ok(ArmResult::Timeout);
        }
        let mut carried = 0u32;
        let result = w
            .lockstep
            .execute_observed(command, SETTLE_S, |_, world, tools, _| {
                carried += u32::from(carried_by_an_empty_jaw(world, tools));
            });
        w.carried_frames += carried;
        match result {
            Ok(outcome) => {
                w.arm_s += outcome.duration_s;
                w.wedge_events += outcome
                    .events
                    .iter()
                    .filter(|(_, _, e)| *e == JawEvent::Wedged)
                    .count() as u32;
                for &(_, _, e) in &outcome.events {
                    w.grasps.count(e);
                }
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

    fn await_sent(&mut self, _command_id: u64, _issued_ns: u64) -> Result<ArmResult, String> {
        Err("a lock-step episode is never resumed".into())
    }

    /// The lock-step arm latches no fault to reset: Home is the recovery.
    fn recovery_primitives(&self) -> &'static [PrimitiveKind] {
        &[PrimitiveKind::Home]
    }

    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

/// Height above the table from which a strand touching a tool hangs from it rather than lies
/// on the knot under it, metres: four cable widths, above the grasp height and the strands a
/// closing jaw presses (a resting dense knot stands up to 3 cm, so height alone says nothing).
pub const CARRIED_HEIGHT_M: f64 = 0.02;

/// The cable hangs from a tool that holds none of it: a sphere above [`CARRIED_HEIGHT_M`]
/// touches a blade or the shaft of a jaw that grips nothing (a strand caught between the open
/// blades or draped over them), which the grip model counts as neither a grip nor a wedge. The
/// paper's failure B, the cable carried off with the tool.
fn carried_by_an_empty_jaw(world: &World, tools: &[ToolPose; 2]) -> bool {
    let r = world.cable().params().radius;
    let touch = r + 0.5e-3;
    (0..2).any(|side| {
        let jaw = world.jaw(side);
        if jaw.held_node().is_some() {
            return false;
        }
        let bodies = jaw.collision_plates(&tools[side]);
        world
            .positions()
            .iter()
            .filter(|p| p[2] > CARRIED_HEIGHT_M)
            .any(|p| bodies.iter().any(|b| b.distance(*p) < touch))
    })
}

/// A trial whose world has stepped `budget` substeps is cut short: its next command gets no
/// outcome (the planner ends the episode as for an arm that does not answer).
fn out_of_budget(w: &mut SimWorld, budget: u64) -> bool {
    w.cut_short |= w.lockstep.world.cable().stats().substeps >= budget;
    w.cut_short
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

/// The settled knots of an evaluation by tier and seed, each generated once and shared by the
/// trials that meet it: every policy meets the same knot, and a dense knot takes seconds to
/// pull tight and settle (up to a minute for a seed that needs redraws).
#[derive(Default)]
pub struct KnotCache {
    knots: Mutex<HashMap<(Tier, u64), Arc<KnotSlot>>>,
}

/// One knot of the cache: empty until its first trial has generated it (or failed to).
type KnotSlot = OnceLock<Result<SettledKnot, KnotError>>;

/// Why the cache has no world for a knot.
#[derive(Debug, Clone, PartialEq)]
pub enum KnotCacheError {
    /// The generator could not tie this seed's knot (every draw and slack tried).
    Untieable {
        tier: u32,
        seed: u64,
        why: KnotError,
    },
    /// The settled cable could not be made again (its parameters refused).
    Cable(String),
    /// A thread died holding the cache.
    Poisoned,
}

impl std::fmt::Display for KnotCacheError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            KnotCacheError::Untieable { tier, seed, why } => {
                write!(f, "tier {tier} seed {seed}: {why}")
            }
            KnotCacheError::Cable(e) => write!(f, "the settled cable: {e}"),
            KnotCacheError::Poisoned => write!(f, "the knot cache was poisoned"),
        }
    }
}

/// A generated cable at rest: its parameters and sphere centres.
struct SettledKnot {
    params: CableParams,
    positions: Vec<Point>,
}

impl KnotCache {
    /// The world of `tier`'s knot for `seed`, generating it on first use. A second thread that
    /// asks for a knot being generated waits for it instead of generating it again.
    pub fn world(&self, tier: Tier, seed: u64) -> Result<World, KnotCacheError> {
        let cell = {
            let mut knots = self.knots.lock().map_err(|_| KnotCacheError::Poisoned)?;
            knots.entry((tier, seed)).or_default().clone()
        };
        let knot = cell.get_or_init(|| {
            generate(tier, seed, &CableParams::default()).map(|k| SettledKnot {
                params: k.cable.params().clone(),
                positions: k.cable.positions().to_vec(),
            })
        });
        let knot = knot.as_ref().map_err(|why| KnotCacheError::Untieable {
            tier: tier.number(),
            seed,
            why: why.clone(),
        })?;
        // A fresh cable from the settled centres is the generated cable: it too starts at rest.
        let cable = Cable::new(knot.params.clone(), &knot.positions)
            .map_err(|e| KnotCacheError::Cable(e.to_string()))?;
        Ok(World::new(cable, JawParams::default(), seed))
    }
}

/// Runs one trial: the seeded knot of `spec.tier` (from `knots`), Algorithm 1 with
/// `spec.policy`, to the end. With `run_dir`, the journal and frames go there (as the live
/// planner writes them). A learned policy needs `perception` (the models); O needs none.
pub fn run_trial(
    config: &StackConfig,
    perception: Option<&mut Perception>,
    knots: &KnotCache,
    spec: TrialSpec,
    run_dir: Option<PathBuf>,
    verbose: bool,
) -> Result<TrialResult, String> {
    run_trial_looking(config, perception, knots, spec, run_dir, verbose).map(|(r, _)| r)
}

/// [`run_trial`], with the cable's sphere centres at every query a learned policy made: the
/// states it visits, for a DAgger round (empty for O).
pub fn run_trial_looking(
    config: &StackConfig,
    perception: Option<&mut Perception>,
    knots: &KnotCache,
    spec: TrialSpec,
    run_dir: Option<PathBuf>,
    verbose: bool,
) -> Result<(TrialResult, Vec<Vec<Point>>), String> {
    let trial = Trial {
        spec,
        run_dir,
        verbose,
        budget_substeps: TRIAL_SUBSTEP_BUDGET,
    };
    run_trial_within(config, perception, knots, trial)
}

/// One trial and its limit of simulated work.
struct Trial {
    spec: TrialSpec,
    run_dir: Option<PathBuf>,
    verbose: bool,
    budget_substeps: u64,
}

fn run_trial_within(
    config: &StackConfig,
    perception: Option<&mut Perception>,
    knots: &KnotCache,
    trial: Trial,
) -> Result<(TrialResult, Vec<Vec<Point>>), String> {
    let Trial {
        spec,
        run_dir,
        verbose,
        budget_substeps,
    } = trial;
    let params = CableParams::default();
    let world = knots
        .world(spec.tier, spec.seed)
        .map_err(|e| e.to_string())?;
    // The trial's own time: the knot is generated once for every policy (`KnotCache`).
    let started = Instant::now();
    let lockstep = LockStep::new(config, world).map_err(|e| e.to_string())?;
    let camera = calibration::sim_camera::camera_from_calibration(&config.calibration)
        .map_err(|e| e.to_string())?;
    let frame = Frame::boxed_blank();
    let shared_world = Rc::new(RefCell::new(SimWorld {
        lockstep,
        camera,
        appearance: Appearance::from_seed(spec.seed),
        radius: params.radius,
        frame,
        seq: 0,
        wedge_events: 0,
        grasps: GraspTally::default(),
        carried_frames: 0,
        faults: 0,
        arm_s: 0.0,
        cut_short: false,
        looked_at: Vec::new(),
    }));
    let mut config = config.clone();
    let policy = spec.policy.planner_policy();
    config.planner.policy = policy;
    let settings = EpisodeSettings {
        // Unique per trial: perception keeps keyframes per episode.
        episode_id: spec.tier.number() as u64 * 1_000_000 + spec.seed * 10 + spec.policy.code(),
        policy,
        workspace: workspace_from(&config),
        run_dir,
        scenario: format!("tier {} seed {}", spec.tier.number(), spec.seed),
        verbose,
        frame_wait: Duration::from_millis(100),
        max_perception_failures: 3,
        // Lock-step: without motion the next frame shows the same cable, so one look again
        // is enough to be sure.
        no_cable_frames: 2,
    };
    let commander = Commander::new(&config);
    let mut executor = SimExecutor {
        world: shared_world.clone(),
        budget_substeps,
    };
    let summary = match (spec.policy, perception) {
        (TrialPolicy::Oracle | TrialPolicy::NoisyOracle(_), _) => {
            let noise = match spec.policy {
                TrialPolicy::NoisyOracle(n) => Some((n, sim::rng::Rng::new(settings.episode_id))),
                _ => None,
            };
            let mut perceiver = OraclePerceiver {
                world: shared_world.clone(),
                params: OracleParams::from_config(&config),
                keyframes: KeyframeCounts::default(),
                noise,
            };
            run_episode(&settings, &commander, &mut perceiver, &mut executor)
        }
        (TrialPolicy::Learned(_), Some(perception)) => {
            let mut perceiver = SimPerceiver {
                world: shared_world.clone(),
                perception,
            };
            run_episode(&settings, &commander, &mut perceiver, &mut executor)
        }
        (TrialPolicy::Learned(p), None) => {
            return Err(format!("policy {} needs the perception models", p.name()));
        }
    }
    .map_err(|e| e.to_string())?;
    let mut w = shared_world.borrow_mut();
    let looked_at = std::mem::take(&mut w.looked_at);
    let points = w.lockstep.world.positions();
    let success = is_untangled(points, w.radius);
    let bounds = config.workspace.table;
    let outside = points.iter().any(|p| !bounds.contains(p[0], p[1]));
    let wedged_at_end = (0..2).any(|side| w.lockstep.world.jaw(side).is_wedged());
    let ending = Ending::of(&summary.end);
    let refusals = summary
        .steps
        .iter()
        .filter(|s| s.result.refused_outside_workspace())
        .count() as u32;
    let result = TrialResult {
        spec,
        success,
        clean_success: clean_success(ending, success),
        ending,
        end: summary.end.describe(),
        actions: summary.actions,
        node_deletions: summary.node_deletions,
        recoveries: summary.recoveries,
        failure: (!w.cut_short)
            .then(|| classify(ending, success, outside, wedged_at_end))
            .flatten(),
        wedge_events: w.wedge_events,
        wedged_at_end,
        grasps: w.grasps,
        carried_frames: w.carried_frames,
        refusals,
        faults: w.faults,
        arm_s: w.arm_s,
        cut_short: w.cut_short,
        world_s: w.lockstep.world.time_s(),
        slept_frames: w.lockstep.world.cable().stats().sleeping_frames,
        wall_s: started.elapsed().as_secs_f64(),
    };
    Ok((result, looked_at))
}

/// A clean success: the episode ended itself by Eq. 4 "untangled" (for O, its ground-truth
/// check) and the simulator agrees. Success alone also counts episodes that stopped for another
/// reason (out of reach, say) with the cable happening to be untangled.
pub fn clean_success(ending: Ending, success: bool) -> bool {
    ending == Ending::Untangled && success
}

/// The failure mode of an unsuccessful trial: what ended it. Eq. 4 "untangled" on a tangled
/// cable is C; a grasp out of reach is E; an arm failure A; perception failing P. A stall (no
/// progress, the action cap) is D unless the world at the end says why it stalled: a jaw still
/// wedged in the cable (B) or the cable off the table (E). Wedges, refusals and faults that did
/// not end the trial are counted in columns of their own, not here.
pub fn classify(
    ending: Ending,
    success: bool,
    cable_outside: bool,
    wedged_at_end: bool,
) -> Option<FailureMode> {
    if success {
        return None;
    }
    Some(match ending {
        Ending::Untangled => FailureMode::PrematureTermination,
        Ending::OutOfReach => FailureMode::LeftWorkspace,
        Ending::ArmFailed => FailureMode::ArmFailure,
        Ending::NoProgress | Ending::ActionCap => stall_mode(cable_outside, wedged_at_end),
        Ending::PerceptionFailed | Ending::AlreadyEnded => FailureMode::PerceptionFailure,
        // Perception was right when the cable had left the table, and missed it otherwise.
        Ending::NoCableInView if cable_outside => FailureMode::LeftWorkspace,
        Ending::NoCableInView => FailureMode::PerceptionFailure,
    })
}

/// Why a trial that ended for lack of progress stalled.
fn stall_mode(cable_outside: bool, wedged_at_end: bool) -> FailureMode {
    if wedged_at_end {
        FailureMode::Wedged
    } else if cable_outside {
        FailureMode::LeftWorkspace
    } else {
        FailureMode::NoProgress
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight cable along x at height `z`, 3.7 mm beside a closed jaw pointing down with
    /// its tip at `tip`: touching the blade (1 mm thick) by 0.3 mm when the tip is level with it.
    fn cable_beside_a_jaw(z: f64, tip: Point) -> (World, [ToolPose; 2]) {
        let params = CableParams::default();
        let pts: Vec<Point> = (0..30)
            .map(|i| [-0.03 + i as f64 * params.spacing(), 0.0037, z])
            .collect();
        let world = World::new(Cable::new(params, &pts).unwrap(), JawParams::default(), 1);
        let down = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        let pose = |tip| ToolPose {
            tip,
            rot: down,
            jaw_angle: (-20f64).to_radians(),
        };
        (world, [pose(tip), pose([0.13, 0.0, 0.04])])
    }

    #[test]
    fn a_cable_touching_an_empty_jaw_high_above_the_table_is_carried_and_nowhere_else() {
        // Hanging on the blade, 2.7 cm up: carried.
        let (world, tools) = cable_beside_a_jaw(0.027, [0.0, 0.0, 0.025]);
        assert!(carried_by_an_empty_jaw(&world, &tools));
        // The same touch on a strand of the knot below the height: a jaw pressing the knot.
        let (world, tools) = cable_beside_a_jaw(0.012, [0.0, 0.0, 0.010]);
        assert!(!carried_by_an_empty_jaw(&world, &tools));
        // High up, but the tool 5 cm away: a standing loop of the knot, not carried.
        let (world, tools) = cable_beside_a_jaw(0.027, [0.0, 0.05, 0.025]);
        assert!(!carried_by_an_empty_jaw(&world, &tools));
    }

    #[test]
    fn the_grasp_tally_counts_closings_by_what_they_caught_and_slips_apart() {
        let mut tally = GraspTally::default();
        for e in [
            JawEvent::Grasped { strands: 1 },
            JawEvent::Grasped { strands: 2 },
            JawEvent::Grasped { strands: 3 },
            JawEvent::Missed,
            JawEvent::Slipped,
            JawEvent::Released,
            JawEvent::Wedged,
            JawEvent::None,
        ] {
            tally.count(e);
        }
        assert_eq!(
            tally,
            GraspTally {
                one_strand: 1,
                several_strands: 2,
                missed: 1,
                slipped: 1,
            }
        );
        assert_eq!(tally.closings(), 4);
    }

    /// A trial that uses up its simulated work is cut short, whatever the machine: counted
    /// apart, with no failure mode.
    #[test]
    fn a_trial_out_of_simulated_work_is_cut_short_and_has_no_failure_mode() {
        let config = StackConfig::defaults().unwrap();
        let trial = Trial {
            // A knot the first primitive does not untie (generator 4's tier-1 seed 2 comes
            // undone in the Reidemeister move).
            spec: TrialSpec {
                tier: Tier::T1,
                seed: 1,
                policy: TrialPolicy::Oracle,
            },
            run_dir: None,
            verbose: false,
            // The first primitive runs; the next command finds the budget spent.
            budget_substeps: 1,
        };
        let (r, _) = run_trial_within(&config, None, &KnotCache::default(), trial).unwrap();
        assert!(r.cut_short, "{r:?}");
        assert_eq!(r.ending, Ending::ArmFailed, "{r:?}");
        assert_eq!(r.failure, None, "{r:?}");
        // The first primitive ran; the second was sent and got no outcome.
        assert_eq!(r.actions, 2, "{r:?}");
    }

    #[test]
    fn a_success_has_no_failure_mode_whatever_ended_it() {
        for ending in Ending::ALL {
            assert_eq!(classify(ending, true, true, true), None, "{ending:?}");
        }
    }

    #[test]
    fn untangled_by_eq_4_on_a_tangled_cable_is_c() {
        assert_eq!(
            classify(Ending::Untangled, false, false, false),
            Some(FailureMode::PrematureTermination)
        );
        // C even after refusals, a wedge or the cable off the table: Eq. 4 ended it.
        assert_eq!(
            classify(Ending::Untangled, false, true, true),
            Some(FailureMode::PrematureTermination)
        );
    }

    #[test]
    fn a_stall_is_d_unless_a_jaw_is_wedged_or_the_cable_is_off_the_table() {
        for ending in [Ending::NoProgress, Ending::ActionCap] {
            assert_eq!(
                classify(ending, false, false, false),
                Some(FailureMode::NoProgress)
            );
            assert_eq!(
                classify(ending, false, false, true),
                Some(FailureMode::Wedged)
            );
            assert_eq!(
                classify(ending, false, true, false),
                Some(FailureMode::LeftWorkspace)
            );
            assert_eq!(
                classify(ending, false, true, true),
                Some(FailureMode::Wedged)
            );
        }
    }

    #[test]
    fn out_of_reach_is_e_arm_failure_a_perception_p() {
        assert_eq!(
            classify(Ending::OutOfReach, false, false, true),
            Some(FailureMode::LeftWorkspace)
        );
        assert_eq!(
            classify(Ending::ArmFailed, false, false, false),
            Some(FailureMode::ArmFailure)
        );
        assert_eq!(
            classify(Ending::PerceptionFailed, false, false, false),
            Some(FailureMode::PerceptionFailure)
        );
    }

    #[test]
    fn no_cable_in_view_is_e_when_the_cable_left_the_table_and_p_when_it_did_not() {
        assert_eq!(
            classify(Ending::NoCableInView, false, true, false),
            Some(FailureMode::LeftWorkspace)
        );
        assert_eq!(
            classify(Ending::NoCableInView, false, false, false),
            Some(FailureMode::PerceptionFailure)
        );
    }

    #[test]
    fn only_an_eq_4_untangled_the_simulator_agrees_with_is_clean() {
        assert!(clean_success(Ending::Untangled, true));
        assert!(!clean_success(Ending::Untangled, false));
        for ending in Ending::ALL.into_iter().filter(|e| *e != Ending::Untangled) {
            assert!(!clean_success(ending, true), "{ending:?}");
        }
    }

    #[test]
    fn endings_follow_the_episode_end() {
        assert_eq!(
            Ending::of(&EpisodeEnd::Algorithm(EndReason::OutOfReach)),
            Ending::OutOfReach
        );
        assert_eq!(
            Ending::of(&EpisodeEnd::ArmFailed("timeout".into())),
            Ending::ArmFailed
        );
        let names: std::collections::BTreeSet<_> = Ending::ALL.iter().map(|e| e.name()).collect();
        assert_eq!(names.len(), Ending::ALL.len());
    }
}
