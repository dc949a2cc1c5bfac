//! Lock-step simulation (simulation only): the arm's real primitive planner and trajectories,
//! the PSM joint model and the simulated world advanced as fast as the CPU allows, with no
//! clock, no IPC and no UDP. Tests, dataset generation and the evaluation use it; the world
//! process runs the same `sim::World` in real time against the UDP-served robot.
//!
//! It is its own crate because it joins the controller (arm_proc's planner) to the simulated
//! world: neither `world` nor `sim` may depend on the controller.

pub mod oracle_moves;

use arm_proc::primitives::{PlanError, PrimitivePlanner};
use arm_proc::trajectory::DualPose;
use bus::messages::ArmCommand;
use dvrk::kinematics::{KinematicsError, PsmMount, Workcell};
use dvrk::psm_model::PsmModel;
use sim::cable::CableError;
use sim::grasp::{JawEvent, ToolPose};
use sim::world::World;
use stack_config::StackConfig;
use world::tool_pose;

/// Why a lock-step simulation cannot be set up.
#[derive(Debug, Clone, PartialEq)]
pub enum LockStepError {
    /// The workcell of the configuration (a home pose unreachable).
    Workcell(KinematicsError),
    /// The box of the configuration as the cable's walls.
    Walls(CableError),
}

impl std::fmt::Display for LockStepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Workcell(e) => write!(f, "workcell: {e}"),
            Self::Walls(e) => write!(f, "the box: {e}"),
        }
    }
}
impl std::error::Error for LockStepError {}

/// What happened while a primitive ran.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outcome {
    /// Every jaw event but `None`, with the frame and arm side.
    pub events: Vec<(u64, usize, JawEvent)>,
    pub duration_s: f64,
    /// Whether a joint model faulted (a tracking error beyond the dVRK's tolerance).
    pub faulted: bool,
}

pub struct LockStep {
    pub world: World,
    planner: PrimitivePlanner,
    mounts: [PsmMount; 2],
    models: [PsmModel; 2],
    /// The last setpoint streamed: where the next primitive starts from.
    pose: DualPose,
    servo_dt: f64,
}

impl LockStep {
    /// Both arms at home with open jaws over `world`, whose cable is put in the configured box
    /// (as the world process does).
    pub fn new(config: &StackConfig, mut world: World) -> Result<Self, LockStepError> {
        world
            .set_walls(Some(world::box_walls(config)))
            .map_err(LockStepError::Walls)?;
        let planner = PrimitivePlanner::new(&config.arm, config.workspace.table)
            .map_err(LockStepError::Workcell)?;
        let cell: &Workcell = &planner.workcell;
        let mounts = cell.mounts;
        let home = planner.home();
        let lag = config.sim_robot.lag_ms / 1e3;
        let models = [0, 1].map(|i| PsmModel::new(home.joints[i], home.jaws[i], lag));
        Ok(Self {
            world,
            planner,
            mounts,
            models,
            pose: home,
            servo_dt: 1.0 / config.arm.rate_hz,
        })
    }

    pub fn tools(&self) -> [ToolPose; 2] {
        [0, 1].map(|i| {
            tool_pose(
                &self.mounts[i],
                &self.models[i].position,
                self.models[i].jaw,
            )
        })
    }

    /// Runs one primitive to its end (planned exactly as arm_proc plans it), then lets the
    /// world settle for `settle_s`.
    pub fn execute(&mut self, command: &ArmCommand, settle_s: f64) -> Result<Outcome, PlanError> {
        self.execute_observed(command, settle_s, |_, _, _, _| {})
    }

    /// [`Self::execute`], calling `observe` after every world frame with the time into the
    /// primitive (s), the world and the tools as they stand then, and the frame's jaw events.
    pub fn execute_observed(
        &mut self,
        command: &ArmCommand,
        settle_s: f64,
        mut observe: impl FnMut(f64, &World, &[ToolPose; 2], &[JawEvent; 2]),
    ) -> Result<Outcome, PlanError> {
        let plan = self.planner.plan(command, &self.pose)?;
        let mut outcome = Outcome {
            duration_s: plan.duration_s(),
            ..Default::default()
        };
        let total = plan.duration_s() + settle_s.max(0.0);
        let frame_s = self.world.frame_s();
        let mut t = 0.0;
        let mut next_frame = frame_s;
        while t < total {
            if let Some((pose, _)) = plan.at(t) {
                self.pose = pose;
            }
            for side in 0..2 {
                self.models[side].servo(&self.pose.joints[side]);
                self.models[side].servo_jaw(self.pose.jaws[side]);
                self.models[side].step(self.servo_dt);
                outcome.faulted |= self.models[side].fault.is_some();
            }
            t += self.servo_dt;
            if t >= next_frame {
                next_frame += frame_s;
                let tools = self.tools();
                let events = self.world.step(tools.map(Some));
                for (side, e) in events.into_iter().enumerate() {
                    if e != JawEvent::None {
                        outcome.events.push((self.world.frame(), side, e));
                    }
                }
                observe(t, &self.world, &tools, &events);
            }
        }
        Ok(outcome)
    }
}
