//! The knot files the tests load (`shared/test_support/knots/`) are still what the generator
//! gives: one knot per tier is generated afresh and compared with its file, sphere by sphere.
//! A generator or physics change that moves them fails here, saying how to write them again.
//! Each tier's knot is the one of its files that generates fastest (1-25 s on this project's
//! 2-core machines).

use sim::cable::CableParams;
use sim::knots::{Tier, generate};
use test_support::knots::{REGENERATE, knot, max_deviation_m};

/// What regenerating may differ by: nothing, but for the last bit of a coordinate (the files
/// hold shortest round-trip decimals, which read back exactly).
const SAME_M: f64 = 1e-12;

fn regenerates_its_file(tier: Tier, seed: u64) {
    let kept = knot(tier, seed);
    let fresh = generate(tier, seed, &CableParams::default()).unwrap_or_else(|e| {
        panic!(
            "tier {} seed {seed} no longer generates: {e}",
            tier.number()
        )
    });
    match max_deviation_m(&kept, &fresh) {
        Some(d) if d <= SAME_M => {}
        found => panic!(
            "tier {} seed {seed}: the generator no longer gives its knot file ({}). \
             If the change is meant, raise sim::knot_fixture::GENERATOR_VERSION and run `{REGENERATE}`",
            tier.number(),
            match found {
                Some(d) => format!("a sphere moved {:.3} mm", d * 1e3),
                None => format!(
                    "{} ({} spheres, draw {}) against {} ({} spheres, draw {})",
                    fresh.layout.name(),
                    fresh.cable.positions().len(),
                    fresh.attempts,
                    kept.layout.name(),
                    kept.cable.positions().len(),
                    kept.attempts
                ),
            }
        ),
    }
}

#[test]
fn tier_1_regenerates_its_file() {
    regenerates_its_file(Tier::T1, 3);
}

#[test]
fn tier_2_regenerates_its_file() {
    regenerates_its_file(Tier::T2, 1);
}

#[test]
fn tier_3_regenerates_its_file() {
    regenerates_its_file(Tier::T3, 3);
}

#[test]
fn tier_4_regenerates_its_file() {
    regenerates_its_file(Tier::T4, 2);
}

#[test]
fn tier_5_regenerates_its_file() {
    regenerates_its_file(Tier::T5, 1001);
}
