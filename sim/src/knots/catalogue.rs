//! The paper's five tiers, the knots each may draw, their diagrams (twist knots and their
//! composites as 4-plat braid words) and target lengths.

use crate::cable::CableError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Tier {
    T1,
    T2,
    T3,
    T4,
    T5,
}

impl Tier {
    pub const ALL: [Tier; 5] = [Tier::T1, Tier::T2, Tier::T3, Tier::T4, Tier::T5];

    pub fn number(self) -> u32 {
        self as u32 + 1
    }

    pub fn from_number(n: u32) -> Option<Tier> {
        Tier::ALL.get(n.checked_sub(1)? as usize).copied()
    }

    /// The knots a configuration of this tier is made of (one choice per seed).
    pub fn choices(self) -> &'static [&'static [KnotKind]] {
        use KnotKind::*;
        match self {
            Tier::T1 => &[&[Overhand], &[FigureEight]],
            Tier::T2 | Tier::T3 => &[
                &[Overhand, Overhand],
                &[Overhand, FigureEight],
                &[FigureEight, Overhand],
                &[FigureEight, FigureEight],
            ],
            Tier::T4 => &[&[DoubleOverhand], &[Square]],
            Tier::T5 => &[
                &[Stevedore],
                &[Bowline],
                &[AshleyStopper],
                &[Granny],
                &[HeavingLine],
            ],
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KnotKind {
    Overhand,
    FigureEight,
    DoubleOverhand,
    Square,
    Granny,
    Stevedore,
    Bowline,
    AshleyStopper,
    HeavingLine,
}

/// One crossing of the braid word: strands at positions `pair` and `pair + 1`; `sign` +1 when
/// the strand entering (from the left) at the lower position passes over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Twist {
    pub pair: u8,
    pub sign: i8,
}

const fn t(pair: u8, sign: i8) -> Twist {
    Twist { pair, sign }
}

/// C(n, 1, 1) as a 4-plat word: n half-twists of strands 1-2, then the clasp.
fn twist_knot(n: usize) -> Vec<Twist> {
    let mut w = vec![t(1, 1); n];
    w.push(t(0, -1));
    w.push(t(1, 1));
    w
}

impl KnotKind {
    pub fn name(self) -> &'static str {
        match self {
            KnotKind::Overhand => "overhand",
            KnotKind::FigureEight => "figure-eight",
            KnotKind::DoubleOverhand => "double overhand",
            KnotKind::Square => "square",
            KnotKind::Granny => "granny",
            KnotKind::Stevedore => "stevedore",
            KnotKind::Bowline => "bowline",
            KnotKind::AshleyStopper => "ashley stopper",
            KnotKind::HeavingLine => "heaving line",
        }
    }

    /// The 4-plat diagrams of this knot, in series along the cable, with whether each is
    /// mirrored relative to the first (handedness).
    pub fn diagrams(self) -> Vec<(Vec<Twist>, bool)> {
        match self {
            KnotKind::Overhand => vec![(twist_knot(1), false)],
            KnotKind::FigureEight => vec![(twist_knot(2), false)],
            KnotKind::DoubleOverhand => vec![(twist_knot(3), false)],
            KnotKind::Stevedore => vec![(twist_knot(4), false)],
            KnotKind::Granny => vec![(twist_knot(1), false), (twist_knot(1), false)],
            KnotKind::Square => vec![(twist_knot(1), false), (twist_knot(1), true)],
            // 6_2 = C(3,1,2).
            KnotKind::Bowline => vec![(
                vec![t(1, 1), t(1, 1), t(1, 1), t(0, -1), t(1, 1), t(1, 1)],
                false,
            )],
            // 5_1 = C(5), the (2,5) torus knot.
            KnotKind::AshleyStopper => vec![(vec![t(1, 1); 5], false)],
            // 7_2 = C(5,1,1).
            KnotKind::HeavingLine => vec![(twist_knot(5), false)],
        }
    }

    /// The ideal ropelength of this knot tied tight, in cable diameters (length per
    /// diameter): a tight knot needs about this much cable. The approximated knots take their
    /// stand-in's figure (5_2, 5_1, 6_2, 7_2); the square and granny take two trefoils'.
    pub fn ropelength(self) -> f64 {
        match self {
            KnotKind::Overhand => 16.4,
            KnotKind::FigureEight => 21.0,
            KnotKind::DoubleOverhand => 24.7,
            KnotKind::Square | KnotKind::Granny => 33.0,
            KnotKind::Stevedore => 28.9,
            KnotKind::Bowline => 29.4,
            KnotKind::AshleyStopper => 23.6,
            KnotKind::HeavingLine => 30.6,
        }
    }

    /// The knot determinant of the closed-up cable (|Alexander polynomial at -1|).
    pub fn determinant(self) -> u64 {
        match self {
            KnotKind::Overhand => 3,
            KnotKind::FigureEight => 5,
            KnotKind::DoubleOverhand => 7,
            KnotKind::Square | KnotKind::Granny | KnotKind::Stevedore => 9,
            KnotKind::Bowline => 11,
            KnotKind::AshleyStopper => 5,
            KnotKind::HeavingLine => 11,
        }
    }

    /// How this simulator's knot differs from the knot a person ties, if it does.
    pub fn approximation(self) -> Option<&'static str> {
        match self {
            KnotKind::Bowline => Some(
                "the bowline closes up into a non-2-bridge tangle around its fixed loop; \
                 approximated by 6_2 = C(3,1,2), a six-crossing knot of the same size",
            ),
            KnotKind::AshleyStopper => Some(
                "the ashley stopper's three-lobed crown is approximated by the (2,5) torus \
                 knot 5_1, five crossings of two strands wound round each other",
            ),
            KnotKind::HeavingLine => Some(
                "the heaving line knot's wraps round a bight are approximated by the twist \
                 knot 7_2 = C(5,1,1): five half-twists closed by a clasp",
            ),
            KnotKind::Square | KnotKind::Granny => Some(
                "tied in one cable, as two overhands in series of opposite (square) or equal \
                 (granny) handedness: the same knot type as the reef or granny bend closed up",
            ),
            _ => None,
        }
    }
}

/// The shortest cable the generator makes, metres: the paper's hair tie is 15 cm.
pub const MIN_CABLE_M: f64 = 0.15;
/// Cable beyond the knots' ropelength, metres: some slack and two tails to grasp.
pub const TAIL_ALLOWANCE_M: f64 = 0.06;

/// The longest cable that ties `kinds` in series densely, metres: max(15 cm, ropelength x
/// diameter + 6 cm). A longer cable spreads its knots over the table, unlike the paper's.
pub fn target_length_m(kinds: &[KnotKind], diameter_m: f64) -> f64 {
    let ropelength: f64 = kinds.iter().map(|k| k.ropelength()).sum();
    (ropelength * diameter_m + TAIL_ALLOWANCE_M).max(MIN_CABLE_M)
}

/// The determinant of several knots in series (the determinant is multiplicative).
pub fn composite_determinant(kinds: &[KnotKind]) -> u64 {
    kinds.iter().map(|k| k.determinant()).product()
}

#[derive(Debug, Clone, PartialEq)]
pub enum KnotError {
    /// The word's plat closure is a link, not a knot.
    NotAKnot,
    /// The diagram needs more cable than there is.
    DoesNotFit {
        needed_m: f64,
        available_m: f64,
    },
    Cable(CableError),
    /// No draw of the seed kept its knot while settling.
    Unsettled,
    /// The settled cable did not come to rest lying free.
    Restless,
    /// The cores could not shrink to the cable's spacing without pulling harder than the cap:
    /// the cable is too short for the knot.
    TooTight,
    /// Settled, the knot had drawn a tail into itself: an end lay closer to the knot's first
    /// crossing than [`super::settle::MIN_SETTLED_TAIL_M`] along the cable.
    ShortTail,
}

impl std::fmt::Display for KnotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            KnotError::ShortTail => {
                write!(
                    f,
                    "the settled knot drew a tail in, leaving no end to grasp"
                )
            }
            KnotError::NotAKnot => write!(f, "the braid word closes into a link, not a knot"),
            KnotError::DoesNotFit {
                needed_m,
                available_m,
            } => write!(
                f,
                "the knot needs {:.1} cm of loose cable, the cable gives {:.1} cm",
                needed_m * 100.0,
                available_m * 100.0
            ),
            KnotError::Cable(e) => write!(f, "{e}"),
            KnotError::Unsettled => write!(f, "no draw of this seed kept its knot while settling"),
            KnotError::Restless => write!(f, "the knot did not come to rest"),
            KnotError::TooTight => {
                write!(f, "the cable is too short to tie this knot loosely enough")
            }
        }
    }
}
impl std::error::Error for KnotError {}

#[cfg(test)]
mod tests {
    use super::*;

    /// The figures at 5 mm: a tight overhand takes about 8 cm, a stevedore 14.5 cm;
    /// with 6 cm for slack and tails T1 is 15-16.5 cm, T4 and T5 18-22.5 cm, T2/T3 22.4-27 cm.
    #[test]
    fn target_lengths_follow_the_ideal_ropelengths() {
        let d = 0.005;
        let cm = |kinds: &[KnotKind]| (target_length_m(kinds, d) * 1000.0).round() / 10.0;
        use KnotKind::*;
        assert_eq!(cm(&[Overhand]), 15.0, "a 15 cm cable at least");
        assert_eq!(cm(&[FigureEight]), 16.5);
        assert_eq!(cm(&[DoubleOverhand]), 18.4);
        assert_eq!(cm(&[Stevedore]), 20.5);
        assert_eq!(cm(&[Square]), 22.5);
        assert_eq!(cm(&[Overhand, Overhand]), 22.4);
        assert_eq!(cm(&[FigureEight, FigureEight]), 27.0);
        for tier in Tier::ALL {
            for kinds in tier.choices() {
                let m = target_length_m(kinds, d);
                assert!((0.15..=0.27).contains(&m), "{tier:?} {kinds:?}: {m}");
            }
        }
    }
}
