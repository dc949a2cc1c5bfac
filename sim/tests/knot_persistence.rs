//! Knot persistence: pulling both ends of every tier's knot apart tightens the knot and keeps
//! it (the knot determinant of the closed-up cable is unchanged), and no strand ever tunnels
//! through another (the penetration stays under 2 r minus the longest segment, the bound below
//! which a pass-through is geometrically impossible).

use sim::cable::Cable;
use sim::knots::Tier;
use sim::pull::EndPull;
use sim::topology::knot_determinant;

const PULL_SPEED: f64 = 0.02;
const PULL_S: f64 = 3.0;
/// An end stops advancing while the cable pulls on it harder than this (the grip's limit).
const TENSION_CAP_N: f64 = 2.0;

/// Pulls both ends apart; returns the worst tunnelling margin seen (2 r minus the longest
/// segment minus the deepest penetration, in radii; a pass-through needs it negative).
fn pull_apart(cable: &mut Cable) -> f64 {
    let mut pull = EndPull::new(cable, PULL_SPEED, TENSION_CAP_N);
    let mut worst_margin = f64::MAX;
    for _ in 0..(PULL_S * cable.params().frame_rate_hz) as usize {
        cable.reset_stats();
        pull.step(cable);
        let s = cable.stats();
        worst_margin = worst_margin.min(2.0 - s.max_segment_radii - s.max_penetration_radii);
    }
    assert!(
        pull.travel().iter().all(|t| *t > 0.005),
        "both ends were drawn out: {:?}",
        pull.travel()
    );
    worst_margin
}

fn check_tier(tier: Tier, seed: u64) {
    // The generated knot, kept as a file (`sim/tests/knot_fixtures.rs` holds it to the generator).
    let mut knot = test_support::knots::knot(tier, seed);
    let expected = knot.layout.determinant();
    assert_eq!(
        knot_determinant(knot.cable.positions()),
        expected,
        "{tier:?} seed {seed} as generated"
    );
    let margin = pull_apart(&mut knot.cable);
    let after = knot_determinant(knot.cable.positions());
    assert!(
        margin > 0.0,
        "{tier:?} seed {seed}: a strand could have tunnelled (margin {margin:.3} r)"
    );
    assert_eq!(
        after,
        expected,
        "{tier:?} seed {seed} ({}): the knot changed while pulled",
        knot.layout.name()
    );
}

#[test]
fn tier_1_knots_persist_when_pulled() {
    for seed in [1, 2] {
        check_tier(Tier::T1, seed);
    }
}

#[test]
fn tier_2_knots_persist_when_pulled() {
    check_tier(Tier::T2, 2);
}

#[test]
fn tier_3_knots_persist_when_pulled() {
    check_tier(Tier::T3, 1);
}

#[test]
fn tier_4_knots_persist_when_pulled() {
    check_tier(Tier::T4, 1);
}

#[test]
fn tier_5_knots_persist_when_pulled() {
    for seed in [1, 2] {
        check_tier(Tier::T5, seed);
    }
}

/// A knot pulled tight at both ends and let go stays tied: the knot holds its own tightness
/// with friction at its crossings while its tails relax. Pulled to 3 N (half the grip's hold)
/// and left 10 s, a granny and a double overhand sprang open by themselves when pairs parted
/// by nanometres within a substep slid without friction (`CONTACT_SLOP_RADII` in the cable).
#[test]
fn a_knot_pulled_tight_and_let_go_stays_tied() {
    for (tier, seed) in [(Tier::T4, 2), (Tier::T5, 2)] {
        let mut knot = test_support::knots::knot(tier, seed);
        let expected = knot.layout.determinant();
        let cable = &mut knot.cable;
        let mut pull = EndPull::new(cable, 0.03, 3.0);
        for _ in 0..120 {
            pull.step(cable);
        }
        cable.allow_sleep(true);
        for _ in 0..(10.0 * cable.params().frame_rate_hz) as usize {
            cable.step_frame(&[]);
        }
        assert_eq!(
            knot_determinant(cable.positions()),
            expected,
            "{tier:?} seed {seed} ({}) came undone after it was let go",
            knot.layout.name()
        );
    }
}
