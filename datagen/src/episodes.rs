//! Cable states along untangling sequences: a seeded knot as generated, then the state after
//! each of the BRUCE oracle's Node Deletions executed by the real primitives on the simulated
//! grippers (lock-step, no clock). Failed moves (two-strand grasps, slips) are kept: their
//! states are as real as the successful ones.
//!
//! Each primitive also gives frames with the tools in view: while the jaws approach the cable
//! (before either closes) the cable lies as the decision saw it, and the tools stand where the
//! primitive puts them. Those states are taken from the world as it is at that frame (a tool may
//! have nudged the cable), so their labels are as exact as a resting state's.

use lockstep::LockStep;
use lockstep::oracle_moves::node_deletion_command;
use serde::{Deserialize, Serialize};
use std::path::Path;

use sim::GripperView;
use sim::Point;
use sim::cable::CableParams;
use sim::grasp::{JawEvent, JawParams, ToolPose};
use sim::knots::{KnotError, Tier};
use sim::topology::CableGraph;
use sim::world::World;
use stack_config::StackConfig;

/// Seconds the world settles after each primitive before the state is taken.
const SETTLE_S: f64 = 0.75;
/// Fractions of a primitive's approach (its start to the first jaw closing) at which a frame
/// with the tools in view is taken: late in the approach, where the jaws are near the cable.
const APPROACH_AT: [f64; 2] = [0.6, 0.9];

/// Who chose the motions that led to a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The BRUCE oracle's Node Deletions.
    Oracle,
    /// The learned policy in lock-step evaluation (a DAgger round): the states it looked at.
    Policy,
}

/// Where the arms were when the state was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Between primitives: the tools at home, out of view (as perception sees it for a decision).
    Rest,
    /// During a primitive's approach: the tools in view, the jaws open.
    Approach,
}

impl Source {
    pub fn name(&self) -> &'static str {
        match self {
            Source::Oracle => "oracle",
            Source::Policy => "policy",
        }
    }
}

impl Phase {
    pub fn name(&self) -> &'static str {
        match self {
            Phase::Rest => "rest",
            Phase::Approach => "approach",
        }
    }
}

/// A tool as the renderer draws it (table frame, metres; see [`GripperView`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ToolView {
    pub tip: Point,
    pub approach: Point,
    pub closing: Point,
    pub jaw_angle_rad: f64,
}

impl ToolView {
    pub fn of(t: &ToolPose) -> Self {
        Self {
            tip: t.tip,
            approach: t.approach(),
            closing: t.closing(),
            jaw_angle_rad: t.jaw_angle,
        }
    }

    pub fn gripper(&self) -> GripperView {
        GripperView {
            tip: self.tip,
            approach: self.approach,
            closing: self.closing,
            jaw_angle_rad: self.jaw_angle_rad,
        }
    }
}

/// One cable configuration and where it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CableSample {
    pub tier: u32,
    pub seed: u64,
    /// Oracle Node Deletions executed before this state (for the policy's states: its queries
    /// before this one).
    pub step: u32,
    pub source: Source,
    pub phase: Phase,
    pub points: Vec<Point>,
    pub radius: f64,
    /// Crossings of the projection onto the table: the density measure.
    pub crossings: usize,
    /// The tools in view (both None at rest).
    pub tools: [Option<ToolView>; 2],
}

impl CableSample {
    /// A state at rest, with its crossing count.
    pub fn at_rest(tier: u32, seed: u64, step: u32, source: Source, points: Vec<Point>) -> Self {
        let radius = CableParams::default().radius;
        Self {
            tier,
            seed,
            step,
            source,
            phase: Phase::Rest,
            crossings: CableGraph::from_cable(&points, radius).crossing_count(),
            points,
            radius,
            tools: [None, None],
        }
    }
}

/// The states of one episode: the generated knot and up to `moves` oracle Node Deletions after
/// it (fewer when the cable is untangled first or a primitive cannot be planned), each move
/// with `APPROACH_AT.len()` frames of its approach when `approach_frames` is set.
pub fn episode(
    config: &StackConfig,
    world: World,
    tier: Tier,
    seed: u64,
    moves: u32,
    approach_frames: bool,
) -> Result<Vec<CableSample>, String> {
    let params = CableParams::default();
    let mut sim = LockStep::new(config, world).map_err(|e| e.to_string())?;
    let t = tier.number();
    let mut states = vec![CableSample::at_rest(
        t,
        seed,
        0,
        Source::Oracle,
        sim.world.positions().to_vec(),
    )];
    for step in 1..=moves {
        let Some(command) =
            node_deletion_command(sim.world.positions(), params.radius, step as u64)
        else {
            break;
        };
        let mut approach = ApproachFrames::default();
        let outcome = sim.execute_observed(&command, SETTLE_S, |time, world, tools, events| {
            approach.observe(time, world, tools, events)
        });
        if outcome.is_err() {
            break;
        }
        if approach_frames {
            for (points, tools) in approach.picked() {
                let mut s = CableSample::at_rest(t, seed, step - 1, Source::Oracle, points);
                s.phase = Phase::Approach;
                s.tools = tools.map(|t| Some(ToolView::of(&t)));
                states.push(s);
            }
        }
        states.push(CableSample::at_rest(
            t,
            seed,
            step,
            Source::Oracle,
            sim.world.positions().to_vec(),
        ));
    }
    Ok(states)
}

/// Frames of a primitive's approach, every `EVERY` world frames until a jaw first closes.
#[derive(Default)]
struct ApproachFrames {
    seen: Vec<(f64, Vec<Point>, [ToolPose; 2])>,
    closed_at: Option<f64>,
    frames: u64,
}

impl ApproachFrames {
    /// A quarter of a second at 60 Hz: the candidates the picks come from.
    const EVERY: u64 = 15;

    fn observe(&mut self, time: f64, world: &World, tools: &[ToolPose; 2], events: &[JawEvent; 2]) {
        if self.closed_at.is_some() {
            return;
        }
        let closes = |e: &JawEvent| matches!(e, JawEvent::Grasped { .. } | JawEvent::Missed);
        if events.iter().any(closes) {
            self.closed_at = Some(time);
            return;
        }
        if self.frames.is_multiple_of(Self::EVERY) {
            self.seen.push((time, world.positions().to_vec(), *tools));
        }
        self.frames += 1;
    }

    /// The candidates nearest `APPROACH_AT` of the approach's duration, each once.
    fn picked(self) -> Vec<(Vec<Point>, [ToolPose; 2])> {
        let Some(end) = self.closed_at.or(self.seen.last().map(|s| s.0)) else {
            return Vec::new();
        };
        let mut chosen: Vec<usize> = Vec::new();
        for f in APPROACH_AT {
            let want = f * end;
            let nearest = (0..self.seen.len()).min_by(|&a, &b| {
                (self.seen[a].0 - want)
                    .abs()
                    .total_cmp(&(self.seen[b].0 - want).abs())
            });
            if let Some(i) = nearest
                && !chosen.contains(&i)
            {
                chosen.push(i);
            }
        }
        chosen
            .into_iter()
            .map(|i| (self.seen[i].1.clone(), self.seen[i].2))
            .collect()
    }
}

/// A seed whose knot cannot be tied: every draw and every slack of the generator tried (the
/// generator's words). Such a seed gives no states; a dataset goes on without it.
#[derive(Debug, Clone, PartialEq)]
pub struct Untieable {
    pub tier: u32,
    pub seed: u64,
    pub why: KnotError,
}

impl std::fmt::Display for Untieable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "tier {} seed {}: {}", self.tier, self.seed, self.why)
    }
}

/// The seeded knot of `tier` as a world: read from `kept` (a folder of knot files,
/// `t{tier}-{seed}.knot` in `sim::knot_fixture`'s format) when it holds this knot made by this
/// generator, generated otherwise (seconds to a minute a knot).
pub fn knot_world(tier: Tier, seed: u64, kept: Option<&Path>) -> Result<World, Untieable> {
    let params = CableParams::default();
    if let Some(dir) = kept {
        let path = dir.join(format!("t{}-{seed}.knot", tier.number()));
        if let Ok(text) = std::fs::read_to_string(&path) {
            match sim::knot_fixture::from_text(&text, tier, seed, &params) {
                Ok(knot) => return Ok(World::new(knot.cable, JawParams::default(), seed)),
                Err(e) => tracing::warn!("{}: {e}; generating the knot", path.display()),
            }
        }
    }
    World::with_knot(tier, seed, &params, JawParams::default())
        .map(|(w, _)| w)
        .map_err(|why| Untieable {
            tier: tier.number(),
            seed,
            why,
        })
}
