//! The settled knots the tests use, kept as files in `shared/test_support/knots/` (format:
//! `sim::knot_fixture`). A test asks for a knot by tier and seed and gets it in microseconds;
//! the generator would take 1-73 s a knot. `cargo run -p test_support --bin regenerate_knots`
//! writes them all again, and the suite regenerates one knot per tier against its file
//! (`sim/tests/knot_fixtures.rs`), so a generator that no longer gives its files fails there.

use std::path::PathBuf;

use sim::cable::CableParams;
use sim::knot_fixture::{self, FixtureError};
use sim::knots::{KnottedCable, Tier};

/// Every knot a test loads, by tier and seed.
pub const KNOTS: &[(Tier, &[u64])] = &[
    (
        Tier::T1,
        &[1, 2, 3, 4, 7, 11, 12, 901, 1001, 1002, 1004, 1005, 1007],
    ),
    (Tier::T2, &[1, 2, 3, 5, 7, 8, 9, 10, 901, 1001, 1006]),
    (Tier::T3, &[1, 2, 3, 4, 5, 6, 7, 8, 901, 1001, 1003]),
    (Tier::T4, &[1, 2, 3, 4, 901, 1001]),
    (Tier::T5, &[1, 2, 3, 4, 901, 1001]),
];

/// The command that writes the knot files again.
pub const REGENERATE: &str = "cargo run -p test_support --bin regenerate_knots";

/// Where the knot files are.
pub fn dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/knots"))
}

/// The file of (`tier`, `seed`).
pub fn path(tier: Tier, seed: u64) -> PathBuf {
    dir().join(format!("t{}-{seed}.knot", tier.number()))
}

/// Why a knot could not be loaded.
#[derive(Debug)]
pub enum LoadError {
    /// Not one of [`KNOTS`], or its file is missing.
    Missing(PathBuf, std::io::Error),
    Refused(PathBuf, FixtureError),
}

impl std::fmt::Display for LoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Missing(p, e) => write!(
                f,
                "no knot file {} ({e}): list the knot in test_support::knots::KNOTS and run `{REGENERATE}`",
                p.display()
            ),
            Self::Refused(p, e) => write!(
                f,
                "knot file {}: {e}; run `{REGENERATE}` to write the knots again",
                p.display()
            ),
        }
    }
}

impl std::error::Error for LoadError {}

/// The knot of (`tier`, `seed`) as `sim::knots::generate` with the default cable made it.
pub fn try_knot(tier: Tier, seed: u64) -> Result<KnottedCable, LoadError> {
    let path = path(tier, seed);
    let text = std::fs::read_to_string(&path).map_err(|e| LoadError::Missing(path.clone(), e))?;
    knot_fixture::from_text(&text, tier, seed, &CableParams::default())
        .map_err(|e| LoadError::Refused(path, e))
}

/// [`try_knot`] for a test: a missing or stale file fails the test, saying how to regenerate.
pub fn knot(tier: Tier, seed: u64) -> KnottedCable {
    try_knot(tier, seed).unwrap_or_else(|e| panic!("{e}"))
}

/// The largest distance between a sphere of `a` and the same sphere of `b`, metres; None if
/// they differ in their layout or their number of spheres.
pub fn max_deviation_m(a: &KnottedCable, b: &KnottedCable) -> Option<f64> {
    let (pa, pb) = (a.cable.positions(), b.cable.positions());
    if pa.len() != pb.len() || a.layout.name() != b.layout.name() || a.attempts != b.attempts {
        return None;
    }
    Some(
        pa.iter()
            .zip(pb)
            .map(|(p, q)| sim::v3::norm(sim::v3::sub(*p, *q)))
            .fold(0.0, f64::max),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_knot_has_its_file() {
        for (tier, seeds) in KNOTS {
            for &seed in *seeds {
                if let Err(e) = try_knot(*tier, seed) {
                    panic!("{e}");
                }
            }
        }
    }

    #[test]
    fn an_unlisted_knot_says_how_to_add_it() {
        let Err(e) = try_knot(Tier::T5, 999_999) else {
            panic!("no knot file for seed 999999 was written");
        };
        assert!(matches!(e, LoadError::Missing(..)));
        assert!(e.to_string().contains(REGENERATE), "{e}");
    }
}
