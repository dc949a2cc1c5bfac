//! Reproducible knot generators for the paper's five tiers (Sec. VI-A), dense and placed at the
//! workspace centre.
//!
//! How a knot is made:
//! 1. A knot diagram as a 4-plat (a 2-bridge knot): four horizontal strands, a braid word of
//!    crossings between neighbouring strands, caps joining strands (0,1) and (2,3) at both
//!    ends; the left cap (2,3) is cut open to give the cable's two tails. Twist knots are
//!    C(n,1,1) = s2^n s1^-1 s2 (n half-twists and a clasp): n = 1 overhand (3_1), 2 figure-eight
//!    (4_1), 3 double overhand (5_2), 4 stevedore (6_1). Two diagrams in series along the cable
//!    give the composite knots: two overhands of the same handedness are the granny
//!    (3_1 # 3_1), of opposite handedness the square knot (3_1 # 3_1*).
//! 2. The cable is cut to its knots' target length ([`target_length_m`]: at most
//!    max(15 cm, ideal ropelength x 5 mm + 6 cm), as the paper's knots tied nearly tight on a
//!    15 cm hair tie). The diagram is drawn loose in 3D with as few spheres as the target leaves
//!    after two tails (core spacing up to 1.6 r): the over strand of each crossing is lifted
//!    2.4 r, so no two spheres overlap and the crossing types are the diagram's. Two diagrams
//!    in series are joined by a connector: a few centimetres with a turn for knots apart
//!    (tier 2 and the composite knots), a hairpin that lays the second knot beside the first
//!    for the dense tier 3.
//! 3. Settling: with gravity on and the ends held and drawn apart, the cores' rest length
//!    shrinks to the cable's spacing (segment by segment, while its tension stays under a
//!    cap) and the bending stiffness ramps up to its value; the knots pull tight into dense,
//!    settled knots. Tier 3 is pulled harder and longer, until its two knots jam into one pile.
//!    Then the cable lies free with its own damping until it is at rest.
//! 4. The shortest cable that holds: a knot pulled tight at its target length can spring open
//!    once released (its short tails pull out of it) or keep moving; every draw of the seed is
//!    tried at the target first, then at 1.1 to 2 times it ([`SLACKS`]).
//!
//! Knots that are not 2-bridge or whose tying does not map onto one strand are approximated
//! by a 2-bridge knot of similar crossing number (see [`KnotKind::approximation`]).

use crate::Point;
use crate::cable::{Cable, CableError, CableParams, Pin};
use crate::rng::Rng;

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
}

impl std::fmt::Display for KnotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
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

/// Layout of a tier's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct KnotLayout {
    pub kinds: Vec<KnotKind>,
    /// Spacing of the strands of a diagram, radii.
    pub strand_gap: f64,
    /// Width of one crossing box, radii.
    pub box_width: f64,
    /// Gap between two diagrams in series, radii.
    pub series_gap: f64,
    /// Turn of the cable between two diagrams, radians (left): knots apart lie side by side,
    /// not in a line.
    pub series_turn: f64,
    /// The cable between two diagrams is pulled tight with them (the paper's dense tier 3);
    /// otherwise it keeps its drawn length and the knots lie apart.
    pub dense: bool,
    pub mirrored: bool,
    /// Rotation of the whole configuration about the table normal, radians.
    pub rotation: f64,
    /// Centre of the configuration on the table, metres.
    pub centre: [f64; 2],
    /// Share of the spare cable that goes to the left tail.
    pub left_tail_share: f64,
    /// The cable's length over its knots' target length (1 = the target; more when the knot
    /// could not be pulled tight at the target without crushing it).
    pub slack: f64,
}

impl KnotLayout {
    /// The seeded layout for a tier: which knots, handedness, scale, orientation, placement.
    pub fn for_tier(tier: Tier, seed: u64) -> Self {
        let mut rng = Rng::new(seed).fork(0x4b4e_4f54);
        let choices = tier.choices();
        let kinds = choices[rng.below(choices.len() as u64) as usize].to_vec();
        let dense = tier == Tier::T3;
        Self {
            kinds,
            strand_gap: rng.uniform(2.3, 2.5),
            box_width: rng.uniform(2.5, 2.8),
            series_gap: if dense {
                rng.uniform(0.5, 1.5)
            } else {
                rng.uniform(14.0, 18.0)
            },
            // Dense: a hairpin lays the second knot beside the first, and the two are pulled
            // into one pile. Apart: the knots lie side by side a few centimetres apart.
            series_turn: if dense {
                std::f64::consts::PI
            } else {
                rng.uniform(1.2, 1.9)
            },
            dense,
            mirrored: rng.unit() < 0.5,
            rotation: rng.uniform(0.0, std::f64::consts::TAU),
            centre: [rng.uniform(-0.004, 0.004), rng.uniform(-0.004, 0.004)],
            left_tail_share: rng.uniform(0.4, 0.6),
            slack: 1.0,
        }
    }

    pub fn determinant(&self) -> u64 {
        composite_determinant(&self.kinds)
    }

    pub fn name(&self) -> String {
        self.kinds
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(" + ")
    }
}

/// A dense path being drawn, in units of the cable radius (x, y, height above the table).
struct Path {
    pts: Vec<Point>,
}

const SAMPLE: f64 = 0.1;
const LIFT: f64 = 2.4;
/// U-turns bulge this many times their half-width: generous loops, so a cap does not choke
/// when the rest length shrinks.
const CAP_BULGE: f64 = 1.1;

impl Path {
    fn last(&self) -> Point {
        *self.pts.last().expect("a path starts with a point")
    }
    fn line_to(&mut self, x: f64, y: f64) {
        let a = self.last();
        let len = (x - a[0]).hypot(y - a[1]);
        let n = (len / SAMPLE).ceil().max(1.0) as usize;
        for k in 1..=n {
            let u = k as f64 / n as f64;
            self.pts
                .push([a[0] + (x - a[0]) * u, a[1] + (y - a[1]) * u, 1.0]);
        }
    }
    /// A pass through a crossing box from the current point to (x, y) with a smooth S, lifted
    /// when this strand is the over strand.
    fn cross_to(&mut self, x: f64, y: f64, over: bool) {
        let a = self.last();
        let n = (((x - a[0]).abs() + (y - a[1]).abs()) / SAMPLE)
            .ceil()
            .max(4.0) as usize;
        for k in 1..=n {
            let u = k as f64 / n as f64;
            let s = u * u * (3.0 - 2.0 * u);
            // Lifted over most of the box (a plateau), so the strands never touch near the crossing.
            let z = if over {
                1.0 + LIFT * (1.0 - (2.0 * u - 1.0).powi(6))
            } else {
                1.0
            };
            self.pts
                .push([a[0] + (x - a[0]) * u, a[1] + (y - a[1]) * s, z]);
        }
    }
    /// A circular arc of `length` from the current point heading `heading`, turning `turn`
    /// (radians, positive to the left); a straight line when `turn` is 0. Returns the heading
    /// at its end.
    fn arc(&mut self, length: f64, turn: f64, heading: f64) -> f64 {
        let a = self.last();
        let n = (length / SAMPLE).ceil().max(1.0) as usize;
        for k in 1..=n {
            let u = k as f64 / n as f64;
            let (dx, dy) = if turn.abs() < 1e-9 {
                (length * u, 0.0)
            } else {
                let r = length / turn;
                let phi = turn * u;
                (r * phi.sin(), r * (1.0 - phi.cos()))
            };
            let (s, c) = heading.sin_cos();
            self.pts
                .push([a[0] + c * dx - s * dy, a[1] + s * dx + c * dy, 1.0]);
        }
        heading + turn
    }
    /// A half circle from the current point to the point `dy` above or below it, bulging
    /// towards `side` (+1 right, -1 left).
    fn u_turn(&mut self, dy: f64, side: f64) {
        let a = self.last();
        let rad = dy.abs() / 2.0;
        let cy = a[1] + dy / 2.0;
        let n = ((std::f64::consts::PI * rad) / SAMPLE).ceil().max(6.0) as usize;
        for k in 1..=n {
            let ang = std::f64::consts::PI * k as f64 / n as f64;
            self.pts.push([
                a[0] + side * CAP_BULGE * rad * ang.sin(),
                cy - dy / 2.0 * ang.cos(),
                1.0,
            ]);
        }
    }
}

/// Draws one 4-plat diagram with its lower-left corner at (x0, y0), entering at position 2
/// from the left and leaving at position 2 to the right. The plat's cap (2,3) and strand 3
/// carry no crossing, so the cable is cut there: three strands remain and the tails leave on
/// opposite sides.
fn draw_plat(
    path: &mut Path,
    word: &[Twist],
    mirrored: bool,
    x0: f64,
    y0: f64,
    gap: f64,
    bw: f64,
) -> Result<(), KnotError> {
    let boxes = word.len();
    let y_of = |p: usize| y0 + gap * p as f64;
    let (mut pos, mut dir) = (2usize, 1i32);
    let mut passes = 0;
    loop {
        let order: Vec<usize> = if dir > 0 {
            (0..boxes).collect()
        } else {
            (0..boxes).rev().collect()
        };
        for b in order {
            let tw = word[b];
            let (lo, hi) = (tw.pair as usize, tw.pair as usize + 1);
            let x_exit = if dir > 0 {
                x0 + bw * (b + 1) as f64
            } else {
                x0 + bw * b as f64
            };
            if pos == lo || pos == hi {
                let other = if pos == lo { hi } else { lo };
                // The position this strand holds on the box's left side decides over/under.
                let left_pos = if dir > 0 { pos } else { other };
                let sign = if mirrored { -tw.sign } else { tw.sign };
                path.cross_to(x_exit, y_of(other), (left_pos == lo) == (sign > 0));
                pos = other;
            } else {
                path.line_to(x_exit, y_of(pos));
            }
            passes += 1;
        }
        match (dir > 0, pos) {
            (true, 2) => break,
            (_, 0 | 1) => {
                let partner = pos ^ 1;
                path.u_turn(y_of(partner) - y_of(pos), dir as f64);
                pos = partner;
                dir = -dir;
            }
            _ => return Err(KnotError::NotAKnot),
        }
        if passes > 4 * boxes {
            return Err(KnotError::NotAKnot);
        }
    }
    if passes != 3 * boxes {
        return Err(KnotError::NotAKnot);
    }
    Ok(())
}

/// A drawn configuration before settling: sphere centres (metres) and each segment's loose
/// rest length (the knot cores are drawn loose, the tails at the cable's spacing).
pub struct LooseConfiguration {
    pub points: Vec<Point>,
    pub rest: Vec<f64>,
    /// Loose spacing of the knot cores, metres.
    pub core_spacing: f64,
}

/// The knot cores in radii, the left tail entering at (0, 2 gap) at position 2, with the
/// point ranges of the connectors that keep their drawn length while the rest shrinks.
fn draw_core(
    layout: &KnotLayout,
    series_gap: f64,
) -> Result<(Path, Vec<(usize, usize)>), KnotError> {
    let gap = layout.strand_gap;
    let bw = layout.box_width;
    let mut core = Path {
        pts: vec![[0.0, 2.0 * gap, 1.0]],
    };
    let mut diagrams = Vec::new();
    for kind in &layout.kinds {
        for (word, mirror) in kind.diagrams() {
            diagrams.push((word, mirror ^ layout.mirrored));
        }
    }
    let mut kept: Vec<(usize, usize)> = Vec::new();
    // Each diagram is drawn in its own frame (entry at (0, 2 gap), heading +x) and placed at
    // the core's end, turned by the connector's turn.
    let mut heading = 0.0f64;
    for (k, (word, mirrored)) in diagrams.iter().enumerate() {
        if k > 0 {
            // On into the next diagram, clear of both diagrams' caps, turning away from the
            // diagrams' bodies (they lie to the right of the heading).
            let from = core.pts.len() - 1;
            heading = core.arc(CAP_BULGE * gap + series_gap, layout.series_turn, heading);
            if !layout.dense {
                kept.push((from, core.pts.len() - 1));
            }
        }
        let mut local = Path {
            pts: vec![[0.0, 2.0 * gap, 1.0]],
        };
        draw_plat(&mut local, word, *mirrored, 0.0, 0.0, gap, bw)?;
        let origin = core.last();
        let (s, c) = heading.sin_cos();
        core.pts.extend(local.pts.iter().skip(1).map(|q| {
            let (x, y) = (q[0], q[1] - 2.0 * gap);
            [origin[0] + c * x - s * y, origin[1] + s * x + c * y, q[2]]
        }));
    }
    Ok((core, kept))
}

/// The loose 3D configuration of a layout.
pub fn loose_configuration(
    layout: &KnotLayout,
    params: &CableParams,
) -> Result<LooseConfiguration, KnotError> {
    let d = params.spacing_radii;
    // The cable is cut to its knots' target length. The cores are drawn loose (they need room
    // for the lifted crossings) with as few spheres as the target leaves after two tails of
    // MIN_TAIL_SEGMENTS and the connectors; settling shrinks their rest length to the cable's
    // spacing, which pulls the knots tight. A connector that leaves the knots too little cable
    // is shortened; a diagram that still needs spheres further apart than MAX_LOOSE_SPACING
    // lengthens the cable instead (`KnottedCable::length_m` against the target shows it).
    let target_segments = (layout.slack * target_length_m(&layout.kinds, 2.0 * params.radius)
        / params.spacing())
    .floor() as usize;
    let mut series_gap = layout.series_gap;
    let (core, pieces, kept_segments, loose_len) = loop {
        let (core, kept) = draw_core(layout, series_gap)?;
        let pieces = core_pieces(&core.pts, &kept);
        let kept_segments: usize = pieces
            .iter()
            .filter(|p| !p.shrinks)
            .map(|p| (p.length / d).ceil() as usize)
            .sum();
        let loose_len: f64 = pieces.iter().filter(|p| p.shrinks).map(|p| p.length).sum();
        let budget = target_segments.saturating_sub(2 * MIN_TAIL_SEGMENTS + kept_segments);
        if kept_segments == 0 || budget as f64 * MAX_LOOSE_SPACING >= loose_len || series_gap <= 0.0
        {
            break (core, pieces, kept_segments, loose_len);
        }
        series_gap = (series_gap - 1.0).max(0.0);
    };
    let loose_segments = target_segments
        .saturating_sub(2 * MIN_TAIL_SEGMENTS + kept_segments)
        .clamp(
            (loose_len / MAX_LOOSE_SPACING).ceil() as usize,
            (loose_len / d).ceil() as usize,
        );
    let loose_spacing = loose_len / loose_segments as f64;
    // Each piece in whole segments: the kept ones at d, the loose ones share `loose_segments`
    // by length (cumulative rounding, so they add up exactly).
    let mut piece_segments = Vec::with_capacity(pieces.len());
    let (mut loose_done, mut loose_given) = (0.0, 0usize);
    for p in &pieces {
        if p.shrinks {
            loose_done += p.length;
            let upto = ((loose_done / loose_len) * loose_segments as f64).round() as usize;
            piece_segments.push(upto.saturating_sub(loose_given).max(1));
            loose_given = upto.max(loose_given + 1);
        } else {
            piece_segments.push(((p.length / d).ceil() as usize).max(1));
        }
    }
    let core_segments: usize = piece_segments.iter().sum();
    let n_seg = target_segments.max(core_segments + 2 * MIN_TAIL_SEGMENTS);
    let spare = n_seg - core_segments;
    let left_segments = ((spare as f64 * layout.left_tail_share).round() as usize)
        .clamp(MIN_TAIL_SEGMENTS, spare - MIN_TAIL_SEGMENTS);
    let right_segments = spare - left_segments;
    if n_seg + 1 > crate::MAX_NODES {
        return Err(KnotError::DoesNotFit {
            needed_m: n_seg as f64 * d * params.radius,
            available_m: (crate::MAX_NODES - 1) as f64 * d * params.radius,
        });
    }
    // Points: left tail (straight, leftwards), the core resampled piece by piece, right tail.
    let start = core.pts[0];
    let mut pts: Vec<Point> = (0..left_segments)
        .map(|k| [start[0] - d * (left_segments - k) as f64, start[1], 1.0])
        .collect();
    let mut rest = vec![d; left_segments];
    pts.push(start);
    for (piece, n) in pieces.iter().zip(piece_segments.iter()) {
        let spacing = piece.length / *n as f64;
        let run = &core.pts[piece.from..=piece.to];
        pts.extend(resample(run, spacing, *n + 1).into_iter().skip(1));
        rest.extend(std::iter::repeat_n(spacing, *n));
    }
    let end = core.last();
    pts.extend((1..=right_segments).map(|k| [end[0] + d * k as f64, end[1], 1.0]));
    rest.extend(std::iter::repeat_n(d, right_segments));
    // Centre the cores' bounding box, rotate, place; metres, heights slightly above z = r.
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in &core.pts {
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let (s, co) = layout.rotation.sin_cos();
    let r = params.radius;
    let points = pts
        .iter()
        .map(|p| {
            let (x, y) = (p[0] - c[0], p[1] - c[1]);
            [
                layout.centre[0] + r * (co * x - s * y),
                layout.centre[1] + r * (s * x + co * y),
                r * p[2] * 1.02,
            ]
        })
        .collect();
    Ok(LooseConfiguration {
        points,
        rest: rest.iter().map(|v| v * r).collect(),
        core_spacing: loose_spacing * r,
    })
}

/// A run of the drawn core: its point range and whether it shrinks while settling.
struct CorePiece {
    from: usize,
    to: usize,
    length: f64,
    shrinks: bool,
}

/// Splits the core's points into runs that shrink and the `kept` runs that do not.
fn core_pieces(pts: &[Point], kept: &[(usize, usize)]) -> Vec<CorePiece> {
    let length = |a: usize, b: usize| -> f64 {
        pts[a..=b]
            .windows(2)
            .map(|w| crate::v3::dist(w[0], w[1]))
            .sum()
    };
    let mut pieces = Vec::new();
    let mut at = 0;
    for &(a, b) in kept {
        if a > at {
            pieces.push(CorePiece {
                from: at,
                to: a,
                length: length(at, a),
                shrinks: true,
            });
        }
        pieces.push(CorePiece {
            from: a,
            to: b,
            length: length(a, b),
            shrinks: false,
        });
        at = b;
    }
    let last = pts.len() - 1;
    if last > at {
        pieces.push(CorePiece {
            from: at,
            to: last,
            length: length(at, last),
            shrinks: true,
        });
    }
    pieces
}

/// Shortest tail, in segments (2.25 cm): long enough that a knot pulled tight stays on the
/// cable.
const MIN_TAIL_SEGMENTS: usize = 10;
/// Loosest drawn spacing of a knot core, radii: below 2 r by a margin, so no strand passes
/// between two spheres while the core shrinks (SIM_NOTES: 1.4-1.8 r kept knots).
const MAX_LOOSE_SPACING: f64 = 1.6;

/// `n` points at equal arc-length `spacing` along a dense polyline.
fn resample(dense: &[Point], spacing: f64, n: usize) -> Vec<Point> {
    let mut out = Vec::with_capacity(n);
    out.push(dense[0]);
    let mut target = spacing;
    let mut acc = 0.0;
    for w in dense.windows(2) {
        let seg = crate::v3::dist(w[0], w[1]);
        while acc + seg >= target && out.len() < n {
            let u = if seg > 0.0 { (target - acc) / seg } else { 0.0 };
            out.push(crate::v3::lerp(w[0], w[1], u));
            target += spacing;
        }
        acc += seg;
    }
    while out.len() < n {
        out.push(*dense.last().expect("non-empty"));
    }
    out
}

/// Settling schedule of a freshly drawn knot.
#[derive(Debug, Clone, PartialEq)]
pub struct SettleSchedule {
    /// The bending stiffness ramps up while the ends are drawn apart, seconds.
    pub tighten_s: f64,
    /// The ends are then held still, seconds.
    pub hold_s: f64,
    /// Then the cable lies free until it is at rest, seconds.
    pub rest_s: f64,
    /// Then it lies free with its own damping (not the settling damping) until it is at rest,
    /// at most this long, seconds.
    pub free_s: f64,
    /// Bending starts this many times softer and ramps to the configured stiffness.
    pub initial_bend_softness: f64,
    pub damping: f64,
    /// Speed at which the held ends are drawn apart, m/s.
    pub pull_speed: f64,
    /// The ends stop drawing at this tension, N.
    pub tension_cap_n: f64,
    /// A loose core segment stops shrinking while it pulls harder than this, N: the knot is
    /// drawn tight, not crushed.
    pub shrink_tension_cap_n: f64,
}

impl Default for SettleSchedule {
    fn default() -> Self {
        Self {
            tighten_s: 1.5,
            hold_s: 0.25,
            rest_s: 1.5,
            free_s: 16.0,
            initial_bend_softness: 30.0,
            damping: 15.0,
            pull_speed: 0.02,
            tension_cap_n: 0.15,
            shrink_tension_cap_n: 0.15,
        }
    }
}

impl SettleSchedule {
    /// The schedule of a layout: a dense configuration (tier 3) is pulled harder and longer,
    /// until its two knots jam into one pile.
    pub fn for_layout(layout: &KnotLayout) -> Self {
        let base = Self::default();
        if layout.dense {
            Self {
                tighten_s: 3.0,
                tension_cap_n: 0.8,
                shrink_tension_cap_n: 0.3,
                ..base
            }
        } else {
            base
        }
    }
}

/// A generated configuration: the settled cable and what it is.
pub struct KnottedCable {
    pub layout: KnotLayout,
    pub cable: Cable,
    /// Draws it took at its length (1 when the seed's first draw held its knot there).
    pub attempts: u64,
}

impl KnottedCable {
    /// The cable's length, metres.
    pub fn length_m(&self) -> f64 {
        self.cable.params().length()
    }
    /// The length its knots should take at most ([`target_length_m`]), metres.
    pub fn target_length_m(&self) -> f64 {
        target_length_m(&self.layout.kinds, 2.0 * self.cable.params().radius)
    }
    /// Area of the convex hull of its crossings, m²: how dense the knots lie.
    pub fn crossing_hull_area_m2(&self) -> f64 {
        crate::topology::CableGraph::from_cable(self.cable.positions(), self.cable.params().radius)
            .crossing_hull_area()
    }
}

/// Builds and settles the seeded configuration of `tier`. A settled cable is checked against
/// its knot's determinant (with the ends outside the knot it is reliable); a draw whose knot
/// sprang open while settling is replaced by the next draw of the same seed, so a seed always
/// gives the same knot.
pub fn generate(tier: Tier, seed: u64, params: &CableParams) -> Result<KnottedCable, KnotError> {
    let mut last_error = KnotError::NotAKnot;
    // The shortest cable that holds a knot: every draw at the target first, then longer. At
    // the target a knot pulled tight can spring open once released, its short tails pulling
    // out of it; a longer cable gives it longer tails.
    for slack in SLACKS {
        for attempt in 0..DRAWS_PER_LENGTH {
            let mut layout = KnotLayout::for_tier(tier, draw_of(seed, attempt));
            layout.slack = slack;
            match build(&layout, params, &SettleSchedule::for_layout(&layout)) {
                Ok(cable) => {
                    if crate::topology::knot_determinant(cable.positions()) == layout.determinant()
                    {
                        return Ok(KnottedCable {
                            layout,
                            cable,
                            attempts: attempt + 1,
                        });
                    }
                    last_error = KnotError::Unsettled;
                }
                Err(e) => last_error = e,
            }
        }
    }
    Err(last_error)
}

/// The layout seed of `seed`'s draw number `attempt` (from 0): a seed's draws are fixed, so
/// a seed always gives the same knot.
pub fn draw_of(seed: u64, attempt: u64) -> u64 {
    seed.wrapping_add(attempt.wrapping_mul(0x9E37_79B9))
}

/// Cable lengths tried, over the knots' target length: the shortest that holds the knot is used.
pub const SLACKS: [f64; 7] = [1.0, 1.1, 1.2, 1.35, 1.5, 1.75, 2.0];

/// Draws of one seed tried at each length.
const DRAWS_PER_LENGTH: u64 = 4;

/// Draws `layout` loose and settles it into a dense knot.
pub fn build(
    layout: &KnotLayout,
    params: &CableParams,
    schedule: &SettleSchedule,
) -> Result<Cable, KnotError> {
    build_observed(layout, params, schedule, &mut |_, _| {})
}

/// [`build`], calling `observe(frame, cable)` after every settling frame.
pub fn build_observed(
    layout: &KnotLayout,
    params: &CableParams,
    schedule: &SettleSchedule,
    observe: &mut dyn FnMut(usize, &Cable),
) -> Result<Cable, KnotError> {
    let loose = loose_configuration(layout, params)?;
    let mut params = params.clone();
    params.nodes = loose.points.len();
    let params = &params;
    let mut settle_params = params.clone();
    settle_params.damping = schedule.damping;
    let mut cable = Cable::new(settle_params, &loose.points).map_err(KnotError::Cable)?;
    cable.set_rest_lengths(&loose.rest);
    let mut rest = loose.rest.clone();
    let tight = params.spacing();
    let tighten_frames = (schedule.tighten_s * params.frame_rate_hz).round().max(1.0) as usize;
    let hold_frames = (schedule.hold_s * params.frame_rate_hz).round() as usize;
    let rest_frames = (schedule.rest_s * params.frame_rate_hz).round() as usize;
    // The ends are held and drawn apart gently, as a person pulls a knot tight: a loose knot
    // in an elastic cable springs open and slides off its tails, a pulled one jams and holds.
    let last = loose.points.len() - 1;
    let mut ends = [loose.points[0], loose.points[last]];
    let pull_step = schedule.pull_speed / params.frame_rate_hz;
    let cap = schedule.tension_cap_n;
    // The loose cores shrink to the cable's spacing over most of the tightening where nothing
    // resists, and take longer where the knot jams (shrinking in half the time lost knots).
    let shrink_step = (loose.core_spacing - tight).max(0.0) / (0.9 * tighten_frames as f64);
    for f in 0..tighten_frames + hold_frames + rest_frames {
        let u = ((f + 1) as f64 / tighten_frames as f64).min(1.0);
        cable.set_bend_softness(schedule.initial_bend_softness.powf(1.0 - u));
        shrink_rest_lengths(
            &mut cable,
            &mut rest,
            tight,
            shrink_step,
            schedule.shrink_tension_cap_n,
        );
        let held = f < tighten_frames + hold_frames;
        let drawing = f < tighten_frames;
        let mut pins = Vec::with_capacity(2);
        if held {
            for (k, (end, next, seg)) in [(0, 1, 0), (last, last - 1, last - 1)]
                .into_iter()
                .enumerate()
            {
                let x = cable.positions();
                let outward =
                    crate::v3::normalize_or(crate::v3::sub(x[end], x[next]), [1.0, 0.0, 0.0]);
                let tension = cable.tension(seg);
                // Draw out below the cap, hold above it.
                let step = if drawing && tension < cap {
                    pull_step
                } else {
                    0.0
                };
                let mut to = crate::v3::add(
                    ends[k],
                    crate::v3::scale([outward[0], outward[1], 0.0], step),
                );
                to[2] = params.radius;
                pins.push(Pin {
                    index: end,
                    from: ends[k],
                    to,
                });
                ends[k] = to;
            }
        }
        cable.step_frame(&pins);
        observe(f, &cable);
    }
    cable.damp_velocities(0.0);
    // A core that could not shrink to the cable's spacing would spring when the episode's
    // cable takes its true rest length: that draw is not a settled knot.
    if rest.iter().any(|r| *r > tight * 1.001) {
        return Err(KnotError::TooTight);
    }
    // The cable then lies free with its own damping until it stops: a knot pulled tight
    // under heavy damping still creeps once that damping is gone, and an episode must start
    // from a cable at rest.
    let mut free = Cable::new(params.clone(), cable.positions()).map_err(KnotError::Cable)?;
    // Until no sphere has moved REST_DRIFT_M in REST_HOLD_S (or free_s at most):
    // a tight knot relaxes slowly against the table's friction, its tails pivoting.
    let free_frames = (schedule.free_s * params.frame_rate_hz).round() as usize;
    let hold_frames_at_rest = (REST_HOLD_S * params.frame_rate_hz).round() as usize;
    let mut at_rest = false;
    let mut anchor = free.positions().to_vec();
    let mut since_anchor = 0;
    for f in 0..free_frames {
        free.step_frame(&[]);
        observe(tighten_frames + hold_frames + rest_frames + f, &free);
        since_anchor += 1;
        if since_anchor == hold_frames_at_rest {
            if moved_less_than(&anchor, free.positions(), REST_DRIFT_M) {
                at_rest = true;
                break;
            }
            anchor.copy_from_slice(free.positions());
            since_anchor = 0;
        }
    }
    if !at_rest {
        return Err(KnotError::Restless);
    }
    free.damp_velocities(0.0);
    let placed = centred_on(free.positions(), layout.centre);
    Cable::new(params.clone(), &placed).map_err(KnotError::Cable)
}

/// `points` moved in the table plane so that the middle of their extent lies at `centre`. A
/// knot drawn tight slides while its ends are drawn apart and its tails spring (measured: up to
/// 10 cm on tier 4 seed 1); it is laid back where the seed placed it, as a person puts a tied
/// cable down in the middle of the box. On a flat table the move leaves it at rest.
fn centred_on(points: &[Point], centre: [f64; 2]) -> Vec<Point> {
    let (lo, hi) = points.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    );
    let shift = [
        centre[0] - 0.5 * (lo[0] + hi[0]),
        centre[1] - 0.5 * (lo[1] + hi[1]),
    ];
    points
        .iter()
        .map(|p| [p[0] + shift[0], p[1] + shift[1], p[2]])
        .collect()
}

/// Whether no sphere ended farther than `limit` from where it was in `before`. Rest is judged
/// by the net displacement over a while, not by velocity: a tail standing up out of a tight
/// knot keeps a jitter of a few mm/s and a few tenths of a millimetre that goes nowhere.
fn moved_less_than(before: &[Point], after: &[Point], limit: f64) -> bool {
    before
        .iter()
        .zip(after)
        .all(|(a, b)| crate::v3::dist(*a, *b) < limit)
}

/// A settled cable is at rest when no sphere ends farther than this from where it was ...
const REST_DRIFT_M: f64 = 0.000_25;
/// ... this long before, seconds.
const REST_HOLD_S: f64 = 0.5;

/// Shortens every segment still longer than `tight` by `step`, except where it already pulls
/// harder than `cap`: the knot is pulled tight by its own cable.
fn shrink_rest_lengths(cable: &mut Cable, rest: &mut [f64], tight: f64, step: f64, cap: f64) {
    let mut changed = false;
    for (j, r) in rest.iter_mut().enumerate() {
        if *r > tight && cable.tension(j) < cap {
            *r = (*r - step).max(tight);
            changed = true;
        }
    }
    if changed {
        cable.set_rest_lengths(rest);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_settled_knot_is_laid_back_at_its_centre() {
        let points = [
            [0.05, 0.08, 0.0025],
            [0.09, 0.10, 0.0025],
            [0.07, 0.12, 0.005],
        ];
        let placed = centred_on(&points, [0.001, -0.002]);
        let xs: Vec<f64> = placed.iter().map(|p| p[0]).collect();
        let ys: Vec<f64> = placed.iter().map(|p| p[1]).collect();
        assert!((0.5 * (xs[0] + xs[1]) - 0.001).abs() < 1e-12, "{xs:?}");
        assert!((0.5 * (ys[0] + ys[2]) + 0.002).abs() < 1e-12, "{ys:?}");
        assert_eq!(placed[2][2], 0.005, "heights are kept");
        assert!(
            (placed[1][0] - placed[0][0] - 0.04).abs() < 1e-12,
            "the shape is kept"
        );
    }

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
