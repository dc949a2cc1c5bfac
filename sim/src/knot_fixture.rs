//! A generated knot kept as text. Settling a dense knot takes 1-73 s of physics on this
//! project's machines; reading one back takes microseconds. The test suite keeps the knots it
//! uses as files and loads them, and regenerating one must give its file back, so the
//! generator is still tested.
//!
//! The text, line by line:
//! - `untangle knot v1`
//! - `generator STAMP` ([`generator_stamp`]: [`GENERATOR_VERSION`] and a hash of the cable
//!   parameters the knot was settled with)
//! - `tier T seed S attempts A slack X`
//! - one sphere centre per line, `x y z` in metres (shortest round-trip decimals: exact).
//!
//! The layout is not stored: it is the seed's draw number `A` ([`crate::knots::draw_of`]) at
//! the cable length `X`, as [`crate::knots::generate`] made it.

use crate::Point;
use crate::cable::{Cable, CableError, CableParams};
use crate::knots::{KnotLayout, KnottedCable, Tier, draw_of};

/// What a knot file starts with.
pub const HEADER: &str = "untangle knot v1";

/// Raised by hand whenever the generator or the physics it settles with changes what a seed
/// gives; a parameter change is caught by the stamp's hash without it, and anything else by
/// the suite's regeneration of one knot per tier against its file.
pub const GENERATOR_VERSION: u32 = 4;

/// The generator's version and a hash of `params`: a file stamped otherwise was made by
/// another generator, and is refused.
pub fn generator_stamp(params: &CableParams) -> String {
    format!(
        "{GENERATOR_VERSION}-{:016x}",
        fnv1a(format!("{params:?}").as_bytes())
    )
}

/// FNV-1a: a stable hash without a dependency.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Why a knot file was not read.
#[derive(Debug, Clone, PartialEq)]
pub enum FixtureError {
    /// The first line is not [`HEADER`].
    NotAKnotFile(String),
    /// Made by another generator, or with other cable parameters.
    Stale {
        found: String,
        expected: String,
    },
    /// A file of another knot than the one asked for.
    OtherKnot {
        found: String,
        wanted: String,
    },
    /// Line (from 1) is not what the format has there.
    Malformed(usize),
    Cable(CableError),
}

impl std::fmt::Display for FixtureError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotAKnotFile(first) => write!(f, "not a knot file (first line {first:?})"),
            Self::Stale { found, expected } => write!(
                f,
                "made by generator {found}, this build's generator is {expected}"
            ),
            Self::OtherKnot { found, wanted } => write!(f, "holds {found}, not {wanted}"),
            Self::Malformed(line) => write!(f, "malformed at line {line}"),
            Self::Cable(e) => write!(f, "the cable is refused: {e}"),
        }
    }
}

impl std::error::Error for FixtureError {}

/// The third line, naming the knot.
fn knot_line(tier: Tier, seed: u64) -> String {
    format!("tier {} seed {seed}", tier.number())
}

/// `knot`, generated for (`tier`, `seed`) with `params`, as the text above.
pub fn to_text(knot: &KnottedCable, tier: Tier, seed: u64, params: &CableParams) -> String {
    let mut text = format!(
        "{HEADER}\ngenerator {}\n{} attempts {} slack {:?}\n",
        generator_stamp(params),
        knot_line(tier, seed),
        knot.attempts,
        knot.layout.slack
    );
    for p in knot.cable.positions() {
        text.push_str(&format!("{:?} {:?} {:?}\n", p[0], p[1], p[2]));
    }
    text
}

/// The knot of (`tier`, `seed`) read from `text`, as [`crate::knots::generate`] with `params`
/// returned it when the file was written.
pub fn from_text(
    text: &str,
    tier: Tier,
    seed: u64,
    params: &CableParams,
) -> Result<KnottedCable, FixtureError> {
    let mut lines = text.lines();
    let first = lines.next().unwrap_or_default();
    if first != HEADER {
        return Err(FixtureError::NotAKnotFile(first.to_string()));
    }
    let expected = generator_stamp(params);
    match lines.next().and_then(|l| l.strip_prefix("generator ")) {
        Some(found) if found == expected => {}
        Some(found) => {
            return Err(FixtureError::Stale {
                found: found.to_string(),
                expected,
            });
        }
        None => return Err(FixtureError::Malformed(2)),
    }
    let wanted = knot_line(tier, seed);
    let knot = lines.next().unwrap_or_default();
    // "tier 2 seed 5" is also how "tier 2 seed 50 ..." begins: the seed ends at a space.
    let Some(rest) = knot
        .strip_prefix(wanted.as_str())
        .filter(|r| r.starts_with(' '))
    else {
        return Err(FixtureError::OtherKnot {
            found: knot.to_string(),
            wanted,
        });
    };
    let (attempts, slack) = match rest.split_whitespace().collect::<Vec<_>>().as_slice() {
        ["attempts", a, "slack", s] => match (a.parse::<u64>(), s.parse::<f64>()) {
            (Ok(a), Ok(s)) if a >= 1 && s.is_finite() => (a, s),
            _ => return Err(FixtureError::Malformed(3)),
        },
        _ => return Err(FixtureError::Malformed(3)),
    };
    let mut points: Vec<Point> = Vec::new();
    for (i, line) in lines.enumerate() {
        let values: Result<Vec<f64>, _> = line.split_whitespace().map(str::parse).collect();
        match values.as_deref() {
            Ok([x, y, z]) => points.push([*x, *y, *z]),
            _ => return Err(FixtureError::Malformed(i + 4)),
        }
    }
    let mut layout = KnotLayout::for_tier(tier, draw_of(seed, attempts - 1));
    layout.slack = slack;
    let mut params = params.clone();
    params.nodes = points.len();
    let cable = Cable::new(params, &points).map_err(FixtureError::Cable)?;
    Ok(KnottedCable {
        layout,
        cable,
        attempts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small "knot": a straight cable, with the layout of seed 5's second draw.
    fn small() -> KnottedCable {
        let params = CableParams {
            nodes: 6,
            ..CableParams::default()
        };
        let points: Vec<Point> = (0..6)
            .map(|i| [0.1 + i as f64 * 0.00225, -0.0123456789, 0.0025])
            .collect();
        let mut layout = KnotLayout::for_tier(Tier::T2, draw_of(5, 1));
        layout.slack = 1.35;
        KnottedCable {
            layout,
            cable: Cable::new(params, &points).unwrap(),
            attempts: 2,
        }
    }

    #[test]
    fn a_knot_reads_back_exactly() {
        let params = CableParams::default();
        let knot = small();
        let text = to_text(&knot, Tier::T2, 5, &params);
        let back = from_text(&text, Tier::T2, 5, &params).unwrap();
        assert_eq!(back.cable.positions(), knot.cable.positions());
        assert_eq!(back.layout.name(), knot.layout.name());
        assert_eq!(back.layout.slack, 1.35);
        assert_eq!(back.attempts, 2);
        assert_eq!(back.cable.params().nodes, 6);
    }

    #[test]
    fn another_generator_another_knot_or_a_bad_line_is_refused() {
        let params = CableParams::default();
        let text = to_text(&small(), Tier::T2, 5, &params);
        let stiffer = CableParams {
            stretch_ea: 400.0,
            ..CableParams::default()
        };
        assert!(matches!(
            from_text(&text, Tier::T2, 5, &stiffer),
            Err(FixtureError::Stale { .. })
        ));
        assert!(matches!(
            from_text(&text, Tier::T2, 6, &params),
            Err(FixtureError::OtherKnot { .. })
        ));
        assert!(matches!(
            from_text(&text, Tier::T3, 5, &params),
            Err(FixtureError::OtherKnot { .. })
        ));
        let fifty = to_text(&small(), Tier::T2, 50, &params);
        assert!(matches!(
            from_text(&fifty, Tier::T2, 5, &params),
            Err(FixtureError::OtherKnot { .. })
        ));
        let broken = text.replacen("0.1 ", "0.1x ", 1);
        assert_eq!(
            from_text(&broken, Tier::T2, 5, &params).err(),
            Some(FixtureError::Malformed(4))
        );
        let nan = text.replacen("0.1 ", "NaN ", 1);
        assert!(matches!(
            from_text(&nan, Tier::T2, 5, &params),
            Err(FixtureError::Cable(CableError::NotFinite(0)))
        ));
        assert!(matches!(
            from_text("hello\n", Tier::T2, 5, &params),
            Err(FixtureError::NotAKnotFile(_))
        ));
    }
}
