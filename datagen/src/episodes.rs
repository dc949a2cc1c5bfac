//! Cable states along untangling sequences: a seeded knot as generated, then the state after
//! each of the BRUCE oracle's Node Deletions executed by the real primitives on the simulated
//! grippers (lock-step, no clock). Failed moves (two-strand grasps, slips) are kept: their
//! states are as real as the successful ones.

use lockstep::LockStep;
use lockstep::oracle_moves::node_deletion_command;
use sim::Point;
use sim::cable::CableParams;
use sim::grasp::JawParams;
use sim::knots::Tier;
use sim::topology::CableGraph;
use sim::world::World;
use stack_config::StackConfig;

/// Seconds the world settles after each primitive before the state is taken.
const SETTLE_S: f64 = 0.75;

/// One cable configuration and where it came from.
#[derive(Debug, Clone)]
pub struct CableSample {
    pub tier: u32,
    pub seed: u64,
    /// Oracle Node Deletions executed before this state.
    pub step: u32,
    pub points: Vec<Point>,
    pub radius: f64,
    /// Crossings of the projection onto the table: the density measure.
    pub crossings: usize,
}

/// The states of one episode: the generated knot and up to `moves` oracle Node Deletions after
/// it (fewer when the cable is untangled first or a primitive cannot be planned).
pub fn episode(
    config: &StackConfig,
    tier: Tier,
    seed: u64,
    moves: u32,
) -> Result<Vec<CableSample>, String> {
    let params = CableParams::default();
    let (world, _) = World::with_knot(tier, seed, &params, JawParams::default())
        .map_err(|e| format!("tier {} seed {seed}: {e}", tier.number()))?;
    let mut sim = LockStep::new(config, world).map_err(|e| e.to_string())?;
    let sample = |sim: &LockStep, step: u32| {
        let points = sim.world.positions().to_vec();
        CableSample {
            tier: tier.number(),
            seed,
            step,
            crossings: CableGraph::from_cable(&points, params.radius).crossing_count(),
            points,
            radius: params.radius,
        }
    };
    let mut states = vec![sample(&sim, 0)];
    for step in 1..=moves {
        let Some(command) =
            node_deletion_command(sim.world.positions(), params.radius, step as u64)
        else {
            break;
        };
        if sim.execute(&command, SETTLE_S).is_err() {
            break;
        }
        states.push(sample(&sim, step));
    }
    Ok(states)
}
