//! The evaluation's knot cache hands every trial of a seed the knot the generator makes.
use evaluation::KnotCache;
use sim::cable::CableParams;
use sim::grasp::JawParams;
use sim::knots::Tier;
use sim::world::World;

#[test]
fn every_trial_of_a_seed_meets_the_generated_knot() {
    let (generated, _) =
        World::with_knot(Tier::T1, 1, &CableParams::default(), JawParams::default()).unwrap();
    let knots = KnotCache::default();
    let first = knots.world(Tier::T1, 1).unwrap();
    let second = knots.world(Tier::T1, 1).unwrap();
    assert_eq!(first.positions(), generated.positions());
    assert_eq!(second.positions(), generated.positions());
    let other = knots.world(Tier::T1, 2).unwrap();
    assert_ne!(
        other.positions(),
        generated.positions(),
        "a seed has its own knot"
    );
}
