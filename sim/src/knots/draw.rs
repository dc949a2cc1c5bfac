//! A knot diagram drawn loose in 3D: the 4-plat's strands, crossings lifted so that no two
//! spheres overlap, the tails fanned outward, resampled to the cable's spheres.

use super::catalogue::*;
use crate::Point;
use crate::cable::CableParams;
use crate::rng::Rng;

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
