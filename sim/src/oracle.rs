//! The BRUCE oracle (Sec. IV-A) on the ground-truth cable: the endpoints for a Reidemeister
//! move and the next Node Deletion move (pull and hold points), planned from the graph of
//! Sec. III. This is the supervisor whose keypoints HULK learns to predict.

use crate::Point;
use crate::topology::CableGraph;
use crate::topology::graph::seg_at;

/// Pull point distance past the crossing along the under strand, in cable radii.
pub const PULL_RADII: f64 = 3.0;
/// Hold point distance from the crossing along the top strand, in cable radii.
pub const HOLD_RADII: f64 = 1.75;

/// A Node Deletion move: hold the top strand at `hold`, pull the under strand at `pull` away
/// from the hold point, drawing the right part of the cable out from under the node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeDeletion {
    /// Graph node being deleted (index into [`CableGraph::nodes`]).
    pub node: usize,
    /// Pull point on the under strand, on the cable (interpolated, with the cable's z).
    pub pull: Point,
    /// Hold point on the top strand, on the cable.
    pub hold: Point,
    /// Cable point nearest `pull` along the cable (by arc length; NaN points never chosen).
    pub pull_index: usize,
    /// Cable point nearest `hold` along the cable.
    pub hold_index: usize,
    /// X(v, e) of the pulled strand: -1 or -2.
    pub annotation: i8,
}

/// What BRUCE would do next on this configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bruce {
    /// First finite cable point (index 0 unless it is NaN).
    pub left_end: Point,
    /// Last finite cable point.
    pub right_end: Point,
    /// None when there is no under-crossing (no crossing at all): only Reidemeister moves left.
    pub node_deletion: Option<NodeDeletion>,
}

/// Why no plan could be made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OracleError {
    /// Fewer than two finite points: no cable to plan on.
    TooFewPoints,
}

impl std::fmt::Display for OracleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OracleError::TooFewPoints => write!(f, "cable has fewer than two finite points"),
        }
    }
}

impl std::error::Error for OracleError {}

/// BRUCE on a cable of sphere radius `radius` (metres). Builds the graph; see
/// [`bruce_with_graph`].
pub fn bruce(points: &[Point], radius: f64) -> Result<Bruce, OracleError> {
    bruce_with_graph(points, &CableGraph::from_cable(points, radius))
}

/// BRUCE with a graph already built from `points`.
///
/// Traces the cable from the right end towards the left; the first node where the traced strand
/// is an under-strand (X = -1 or -2) is deleted. Pull: on that strand, on the far side of the
/// crossing as traced from the right (smaller arc length), [`PULL_RADII`] radii past it but at
/// most halfway to the next vertex along the cable, so the grasp stays on this edge. Hold: on
/// the node's top strand, [`HOLD_RADII`] radii from the crossing, on whichever side is farther
/// (in xy) from the pull point, so the pull does not drag the held strand along.
pub fn bruce_with_graph(points: &[Point], graph: &CableGraph) -> Result<Bruce, OracleError> {
    let finite = |p: &Point| p.iter().all(|c| c.is_finite());
    let mut ends = points.iter().filter(|p| finite(p));
    let (Some(&left_end), Some(&right_end)) = (ends.next(), points.iter().rfind(|p| finite(p)))
    else {
        return Err(OracleError::TooFewPoints);
    };
    if ends.next().is_none() {
        return Err(OracleError::TooFewPoints);
    }
    let cum = graph.cumulative_lengths();
    let r = graph.radius();
    let visits = graph.visits();
    let nodes = graph.nodes();
    let Some(k) = (0..visits.len())
        .rev()
        .find(|&k| nodes[visits[k].0].strands[visits[k].1].x < 0)
    else {
        return Ok(Bruce {
            left_end,
            right_end,
            node_deletion: None,
        });
    };
    let (node, st) = visits[k];
    let under = &nodes[node].strands[st];
    let s_prev = if k > 0 {
        let (n, s) = visits[k - 1];
        nodes[n].strands[s].s
    } else {
        0.0
    };
    let s_pull = under.s - (PULL_RADII * r).min(0.5 * (under.s - s_prev));
    let pull = point_at(points, cum, s_pull);
    let top = &nodes[node].strands[0];
    let length = graph.length();
    let d2 = |a: &Point| (a[0] - pull[0]).powi(2) + (a[1] - pull[1]).powi(2);
    let (s_hold, hold) = [top.s - HOLD_RADII * r, top.s + HOLD_RADII * r]
        .into_iter()
        .map(|s| {
            let s = s.clamp(0.0, length);
            (s, point_at(points, cum, s))
        })
        .reduce(|a, b| if d2(&b.1) > d2(&a.1) { b } else { a })
        .expect("two candidates");
    Ok(Bruce {
        left_end,
        right_end,
        node_deletion: Some(NodeDeletion {
            node,
            pull,
            hold,
            pull_index: nearest_index(points, cum, s_pull),
            hold_index: nearest_index(points, cum, s_hold),
            annotation: under.x,
        }),
    })
}

/// The cable point at arc length s (interpolated along the polyline).
fn point_at(points: &[Point], cum: &[f64], s: f64) -> Point {
    if points.len() >= 2 {
        let k = seg_at(cum, s);
        let len = cum[k + 1] - cum[k];
        if len > 0.0 {
            let t = ((s - cum[k]) / len).clamp(0.0, 1.0);
            let (a, b) = (points[k], points[k + 1]);
            return [
                a[0] + t * (b[0] - a[0]),
                a[1] + t * (b[1] - a[1]),
                a[2] + t * (b[2] - a[2]),
            ];
        }
    }
    points[nearest_index(points, cum, s)]
}

/// Index of the finite cable point whose arc length is nearest s (lowest index on ties).
fn nearest_index(points: &[Point], cum: &[f64], s: f64) -> usize {
    (0..points.len())
        .filter(|&i| points[i].iter().all(|c| c.is_finite()))
        .min_by(|&a, &b| (cum[a] - s).abs().total_cmp(&(cum[b] - s).abs()))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::testcurves::*;

    fn nd(p: &[Point]) -> (NodeDeletion, CableGraph) {
        let g = CableGraph::from_cable(p, R);
        let b = bruce(p, R).unwrap();
        assert_eq!(b.left_end, p[0]);
        assert_eq!(b.right_end, *p.last().unwrap());
        (b.node_deletion.expect("an under-crossing"), g)
    }

    #[test]
    fn straight_cable_needs_no_node_deletion() {
        let p = straight(70);
        let b = bruce(&p, R).unwrap();
        assert_eq!(b.node_deletion, None);
        assert_eq!(b.left_end, p[0]);
        assert_eq!(b.right_end, p[69]);
    }

    #[test]
    fn degenerate_inputs() {
        assert_eq!(bruce(&[], R), Err(OracleError::TooFewPoints));
        assert_eq!(bruce(&[[0.0; 3]], R), Err(OracleError::TooFewPoints));
        let nan = [f64::NAN; 3];
        assert_eq!(
            bruce(&[nan, [0.0; 3], nan], R),
            Err(OracleError::TooFewPoints)
        );
        let mut p = single_loop(false);
        let last = p.len() - 1;
        p[last] = nan;
        p[0] = nan;
        let b = bruce(&p, R).unwrap();
        assert_eq!(b.left_end, p[1]);
        assert_eq!(b.right_end, p[last - 1]);
        let d = b.node_deletion.unwrap();
        assert!(d.pull.iter().chain(&d.hold).all(|c| c.is_finite()));
    }

    #[test]
    fn single_loop_pulls_the_right_strand_into_the_loop() {
        let p = single_loop(false);
        let (d, g) = nd(&p);
        let cum = g.cumulative_lengths();
        let node = &g.nodes()[0];
        let (over, under) = (&node.strands[0], &node.strands[1]);
        assert_eq!((d.node, d.annotation), (0, -1));
        // Pull 3 r before the under pass (inside the loop), on the cable.
        assert!((cum[d.pull_index] - (under.s - 3.0 * R)).abs() <= STEP / 2.0 + 1e-12);
        assert!((d.pull[2] - p[d.pull_index][2]).abs() < 0.1 * R);
        // Hold on the top strand, 1.75 r from the crossing.
        assert!((cum[d.hold_index] - over.s).abs() <= HOLD_RADII * R + STEP);
        let dx = (d.hold[0] - node.xy[0]).hypot(d.hold[1] - node.xy[1]);
        assert!((dx - HOLD_RADII * R).abs() < 0.2 * R, "{dx}");
    }

    #[test]
    fn single_loop_with_right_strand_over_pulls_the_left_strand() {
        let p = single_loop(true);
        let (d, g) = nd(&p);
        let cum = g.cumulative_lengths();
        let node = &g.nodes()[0];
        let under = &node.strands[1];
        assert!(under.s < node.strands[0].s);
        assert_eq!((d.node, d.annotation), (0, -1));
        // Traced from the right, the far side of the left strand's pass is towards the left end.
        assert!((cum[d.pull_index] - (under.s - 3.0 * R)).abs() <= STEP / 2.0 + 1e-12);
        assert!((cum[d.hold_index] - node.strands[0].s).abs() <= HOLD_RADII * R + STEP);
    }

    #[test]
    fn overhand_deletes_the_last_under_pass() {
        let (p, _) = overhand(None);
        let (d, g) = nd(&p);
        let cum = g.cumulative_lengths();
        // The last pass along the cable is an under pass (alternating, first one over).
        let &(n, k) = g.visits().last().unwrap();
        assert_eq!((d.node, d.annotation), (n, -1));
        let node = &g.nodes()[n];
        assert_eq!(k, 1);
        let s_under = node.strands[1].s;
        let s_pull = cum[d.pull_index];
        assert!(
            s_pull < s_under && s_pull > s_under - 3.0 * R - STEP,
            "{s_pull}"
        );
        assert!((cum[d.hold_index] - node.strands[0].s).abs() <= HOLD_RADII * R + STEP);
        // The pulled strand is the last pass, the held one an earlier pass of the same node.
        assert!(node.strands[0].s < s_under);
        assert!((d.hold[2] - 3.0 * R).abs() < R && (d.pull[2] - R).abs() < R);
    }

    #[test]
    fn three_strand_node_pulls_the_bottom_strand() {
        let (p, [a, _, c]) = three_strands();
        let (d, g) = nd(&p);
        assert_eq!((d.node, d.annotation), (0, -2));
        let node = &g.nodes()[0];
        assert!(c.contains(&d.pull_index) && d.pull_index < node.strands[2].seg);
        assert!(a.contains(&d.hold_index));
        // Pull towards 300 deg, so hold on the far (x < 0) side of A.
        assert!(d.pull[0] > 0.0 && d.pull[1] < 0.0, "{:?}", d.pull);
        assert!(d.hold[0] < -R && d.hold[1].abs() < 0.5 * R, "{:?}", d.hold);
        assert!((d.pull[2] - R).abs() < 1e-9 && (d.hold[2] - 5.0 * R).abs() < 1e-9);
    }
}
