//! Settling: a loose knot pulled tight with its ends held, then laid free until it rests;
//! every draw and slack of a seed tried until one holds at the shortest length.

use super::catalogue::*;
use super::draw::*;
use crate::Point;
use crate::cable::{Cable, CableParams, Pin};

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
                    if crate::topology::knot_determinant(cable.positions()) != layout.determinant()
                    {
                        last_error = KnotError::Unsettled;
                    } else if !keeps_its_tails(&cable) {
                        last_error = KnotError::ShortTail;
                    } else {
                        return Ok(KnottedCable {
                            layout,
                            cable,
                            attempts: attempt + 1,
                        });
                    }
                }
                Err(e) => last_error = e,
            }
        }
    }
    Err(last_error)
}

/// Shortest tail a settled knot keeps at each end, metres, from the end to the first crossing
/// along the cable: the paper's knots are tied with two ends to grasp (its Reidemeister move
/// grasps them). A knot drawn tight pulls cable from its tails, and some drew an end right into
/// the pile (the tier-5 seed-1 stevedore kept neither tail): the jaws closing on such an end
/// took strands of the knot with it. The first Reidemeister move alone untangled 4 of the 20
/// knots of the oracle's trials on seeds 101-104 (generator 2); both looked at (tier 1 seed
/// 102, tier 5 seed 102) had an end within a few millimetres of the knot. 1.5 cm: an end grasp
/// reaches 4-5 mm along the cable (the jaw's half width and a radius) and 5 mm across.
pub const MIN_SETTLED_TAIL_M: f64 = 0.015;

/// Whether both tails of a settled cable are at least [`MIN_SETTLED_TAIL_M`] long.
fn keeps_its_tails(cable: &Cable) -> bool {
    tails_m(cable.positions(), cable.params().radius)
        .is_none_or(|(left, right)| left.min(right) >= MIN_SETTLED_TAIL_M)
}

/// The cable's two tails, metres: from the first point to its first crossing and from its last
/// crossing to the last point, along the cable. None without a crossing.
pub fn tails_m(points: &[Point], radius: f64) -> Option<(f64, f64)> {
    let graph = crate::topology::CableGraph::from_cable(points, radius);
    let (visits, nodes) = (graph.visits(), graph.nodes());
    let (first, last) = (visits.first()?, visits.last()?);
    let s = |&(node, strand): &(usize, usize)| nodes[node].strands[strand].s;
    Some((s(first), graph.length() - s(last)))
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
}
