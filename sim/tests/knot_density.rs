//! Dense knots, as the paper ties them nearly tight on a 5 mm x 15 cm hair tie: most cables are
//! at their knots' target length, and the dense tier 3 piles its two knots into a smaller
//! area than tier 2 spreads the same knot types over.

use std::collections::BTreeMap;

use sim::knots::{KnottedCable, SLACKS, Tier};
// The generated knots, kept as files (`sim/tests/knot_fixtures.rs` holds them to the generator).
use test_support::knots::knot;

/// The generator uses the shortest cable that holds the knot, the target length first. Some
/// tight knots spring open at the target once released (their short tails pull out), so not
/// every cable is at its target: most are, and none is longer than the longest length tried.
#[test]
fn most_cables_are_at_their_knots_target_length() {
    let longest = SLACKS[SLACKS.len() - 1];
    let (mut at_target, mut all) = (0, 0);
    let mut lengths = Vec::new();
    // The first four kept seeds of each tier (tier 2 has no seed 4: it cannot be tied).
    for &(tier, seeds) in test_support::knots::KNOTS {
        for &seed in seeds.iter().take(4) {
            let k = knot(tier, seed);
            let (length, target) = (k.length_m(), k.target_length_m());
            assert!(
                length <= longest * target + 1e-9,
                "{tier:?} seed {seed} ({}): {:.1} cm of cable, target {:.1} cm",
                k.layout.name(),
                length * 100.0,
                target * 100.0
            );
            assert!(
                length >= 0.14,
                "{tier:?} seed {seed}: a 15 cm cable at least"
            );
            all += 1;
            if length <= target + 1e-9 {
                at_target += 1;
            }
            lengths.push(format!(
                "T{} {:.1}/{:.1}",
                tier.number(),
                length * 100.0,
                target * 100.0
            ));
        }
    }
    assert!(
        2 * at_target >= all,
        "{at_target} of {all} cables at their target length (cm): {lengths:?}"
    );
}

/// The knot types of a two-knot configuration, order ignored.
fn types(k: &KnottedCable) -> String {
    let mut names: Vec<&str> = k.layout.kinds.iter().map(|k| k.name()).collect();
    names.sort();
    names.join(" + ")
}

/// Tier 3's crossing hull is at least 30% smaller than tier 2's for the same knot types: each
/// tier-3 seed is weighed against the mean of tier-2 seeds with its types (seeds 1-8 of each;
/// tier 2 seeds 6 and 4 cannot be tied on the elastic cable on foam with both tails kept,
/// generators 2 and 3, and seeds 9 and 10 stand in).
#[test]
fn tier_3_piles_its_knots_denser_than_tier_2() {
    const SEEDS: u64 = 8;
    const T2_SEEDS: [u64; 8] = [1, 2, 3, 5, 7, 8, 9, 10];
    let mut t2: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for seed in T2_SEEDS {
        let k = knot(Tier::T2, seed);
        t2.entry(types(&k))
            .or_default()
            .push(k.crossing_hull_area_m2());
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mut dense, mut apart) = (0.0, 0.0);
    for seed in 1..=SEEDS {
        let k = knot(Tier::T3, seed);
        let Some(same) = t2.get(&types(&k)) else {
            continue;
        };
        dense += k.crossing_hull_area_m2();
        apart += mean(same);
    }
    assert!(apart > 0.0, "tier 2 and tier 3 share knot types");
    eprintln!(
        "tier 3 crossing hulls {:.1} cm2, tier 2 for the same types {:.1} cm2: {:.0} %",
        dense * 1e4,
        apart * 1e4,
        100.0 * dense / apart
    );
    assert!(
        dense <= 0.7 * apart,
        "tier 3's crossing hulls add up to {:.1} cm2, tier 2's for the same types to {:.1} cm2 \
         (at most 70% wanted)",
        dense * 1e4,
        apart * 1e4
    );
}

/// Every kept knot leaves both ends free to grasp: each tail, from the end to the first
/// crossing, at least `MIN_SETTLED_TAIL_M` (1.5 cm) long. Generator 2 made the tier-5 seed-1
/// stevedore with both ends inside the pile.
#[test]
fn every_kept_knot_leaves_both_ends_to_grasp() {
    for &(tier, seeds) in test_support::knots::KNOTS {
        for &seed in seeds {
            let k = knot(tier, seed);
            let (left, right) = sim::knots::tails_m(k.cable.positions(), k.cable.params().radius)
                .expect("a knot has crossings");
            assert!(
                left.min(right) >= sim::knots::MIN_SETTLED_TAIL_M,
                "{tier:?} seed {seed}: tails {:.1} and {:.1} cm",
                left * 100.0,
                right * 100.0
            );
        }
    }
}
