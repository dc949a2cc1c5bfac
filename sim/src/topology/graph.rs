//! The cable graph of Sec. III: vertices are the two endpoints and the crossing nodes, edges
//! are the cable pieces between consecutive vertex visits, and each node-edge incidence carries
//! the annotation X(v, e) of Eq. 1 (+1 endpoint or top strand, -1 below one, -2 below two).
//!
//! A physical place where three strands cross shows up as three pairwise crossings close
//! together; they are merged into one node with three strands, because that is what the paper's
//! non-planar nodes are (degree 6 at most). Nodes never hold more than three strands.

use std::fmt;

use super::crossings::{Crossing, cumulative_lengths, find_crossings};
use crate::Point;

/// A vertex of the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Vertex {
    /// v_l, the left end (index 0).
    Left,
    /// v_r, the right end (last index).
    Right,
    /// A crossing node, index into [`CableGraph::nodes`].
    Node(usize),
}

/// One strand (cable piece) through a crossing node.
#[derive(Debug, Clone, PartialEq)]
pub struct Strand {
    /// Arc length from the left end where the strand passes the node, metres (the mean over
    /// the pairwise crossings it takes part in).
    pub s: f64,
    /// Segment index at `s` (segment i runs from point i to point i+1).
    pub seg: usize,
    /// Height of the strand at the node (mean over its pairwise crossings).
    pub z: f64,
    /// 0 = top; strands of a node are stored in rank order.
    pub rank: usize,
    /// X(v, e) of Eq. 1 for both edges of this strand at the node: +1, -1 or -2.
    pub x: i8,
    /// The edge arriving at the node along this strand (smaller s) and the one leaving it.
    pub edges: [usize; 2],
}

/// A crossing node: 2 or 3 strands.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// Mean projected position of the pairwise crossings merged into it.
    pub xy: [f64; 2],
    /// Sorted by height, top first (`strands[k].rank == k`).
    pub strands: Vec<Strand>,
    /// Indices into [`CableGraph::crossings`] of the pairwise crossings it holds (1 or 3).
    pub crossings: Vec<usize>,
}

/// One end of an edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EdgeEnd {
    pub vertex: Vertex,
    /// Which strand of the node (None at an endpoint).
    pub strand: Option<usize>,
    /// X(v, e): +1 at an endpoint, else the strand's annotation.
    pub x: i8,
}

/// A cable piece between two consecutive vertex visits, walking from the left end.
/// `ends[0]` is the end nearer the left end of the cable. A small loop gives an edge from a
/// node to itself (the paper's u != v does not hold for a single loop).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    pub ends: [EdgeEnd; 2],
    /// Arc lengths of the two ends, `s[0] <= s[1]`.
    pub s: [f64; 2],
}

/// The annotated graph of one cable configuration.
#[derive(Debug, Clone)]
pub struct CableGraph {
    radius: f64,
    cum: Vec<f64>,
    crossings: Vec<Crossing>,
    nodes: Vec<Node>,
    edges: Vec<Edge>,
    /// (node, strand) in the order the cable visits them from the left end.
    visits: Vec<(usize, usize)>,
}

/// Pairwise crossings merge into a three-strand node when they lie within this many radii.
pub const MERGE_RADII: f64 = 2.0;

fn annotation(rank: usize) -> i8 {
    match rank {
        0 => 1,
        1 => -1,
        _ => -2,
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Segment index holding arc length s.
pub(crate) fn seg_at(cum: &[f64], s: f64) -> usize {
    if cum.len() < 2 {
        return 0;
    }
    let k = cum.partition_point(|&c| c <= s);
    k.saturating_sub(1).min(cum.len() - 2)
}

impl CableGraph {
    /// Builds the graph. `radius` (metres) sets the merge distance for three-strand nodes
    /// ([`MERGE_RADII`] radii); a non-positive or non-finite radius disables merging.
    /// Never panics: fewer than 4 points give no crossings; NaN points are absent (see
    /// [`find_crossings`]).
    pub fn from_cable(points: &[Point], radius: f64) -> CableGraph {
        let radius = if radius.is_finite() && radius > 0.0 {
            radius
        } else {
            0.0
        };
        let cum = cumulative_lengths(points);
        let crossings = find_crossings(points);
        // Each node as lists of members: strand k = [(crossing, side)].
        let groups = group(&crossings, MERGE_RADII * radius);
        let mut nodes: Vec<Node> = groups
            .into_iter()
            .map(|(cs, members)| make_node(&crossings, &cum, cs, members))
            .collect();
        nodes.sort_by(|a, b| {
            let sa = a.strands.iter().map(|s| s.s).fold(f64::INFINITY, f64::min);
            let sb = b.strands.iter().map(|s| s.s).fold(f64::INFINITY, f64::min);
            sa.total_cmp(&sb)
        });
        let mut visits: Vec<(usize, usize)> = nodes
            .iter()
            .enumerate()
            .flat_map(|(n, node)| (0..node.strands.len()).map(move |k| (n, k)))
            .collect();
        visits.sort_by(|a, b| {
            nodes[a.0].strands[a.1]
                .s
                .total_cmp(&nodes[b.0].strands[b.1].s)
                .then(a.cmp(b))
        });
        let length = cum.last().copied().unwrap_or(0.0);
        let mut ends = vec![(
            EdgeEnd {
                vertex: Vertex::Left,
                strand: None,
                x: 1,
            },
            0.0,
        )];
        for (k, &(n, st)) in visits.iter().enumerate() {
            let strand = &mut nodes[n].strands[st];
            strand.edges = [k, k + 1];
            ends.push((
                EdgeEnd {
                    vertex: Vertex::Node(n),
                    strand: Some(st),
                    x: strand.x,
                },
                strand.s,
            ));
        }
        ends.push((
            EdgeEnd {
                vertex: Vertex::Right,
                strand: None,
                x: 1,
            },
            length,
        ));
        let edges = ends
            .windows(2)
            .map(|w| Edge {
                ends: [w[0].0, w[1].0],
                s: [w[0].1, w[1].1],
            })
            .collect();
        CableGraph {
            radius,
            cum,
            crossings,
            nodes,
            edges,
            visits,
        }
    }

    /// Number of crossing nodes (|V| - 2).
    pub fn crossing_count(&self) -> usize {
        self.nodes.len()
    }

    /// Area of the convex hull of the crossing nodes, m² (0 with fewer than three): how
    /// dense a configuration is, the measure that tells the paper's tier 3 from tier 2.
    pub fn crossing_hull_area(&self) -> f64 {
        let xy: Vec<[f64; 2]> = self.nodes.iter().map(|n| n.xy).collect();
        convex_hull_area(&xy)
    }

    /// |V|: the two endpoints plus the crossing nodes.
    pub fn vertex_count(&self) -> usize {
        self.nodes.len() + 2
    }

    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// Edges in cable order from the left end; edge k ends at visit k (see [`Self::visits`]).
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// The pairwise crossings the nodes were built from.
    pub fn crossings(&self) -> &[Crossing] {
        &self.crossings
    }

    /// (node, strand) pairs in the order the cable passes them from the left end.
    pub fn visits(&self) -> &[(usize, usize)] {
        &self.visits
    }

    /// Radius the graph was built with (0 if the given one was unusable).
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Total 3D length of the cable, metres.
    pub fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// Cumulative arc length at each cable point.
    pub fn cumulative_lengths(&self) -> &[f64] {
        &self.cum
    }

    /// Every node-edge incidence with its X(v, e), endpoints included: (vertex, edge, X).
    pub fn annotations(&self) -> Vec<(Vertex, usize, i8)> {
        self.edges
            .iter()
            .enumerate()
            .flat_map(|(e, edge)| edge.ends.iter().map(move |end| (end.vertex, e, end.x)))
            .collect()
    }

    /// Under-crossing strands: (node, strand, X) with X = -1 or -2, by node then strand.
    pub fn under_crossings(&self) -> Vec<(usize, usize, i8)> {
        self.nodes
            .iter()
            .enumerate()
            .flat_map(|(n, node)| {
                node.strands
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.x < 0)
                    .map(move |(k, s)| (n, k, s.x))
            })
            .collect()
    }

    /// The node whose strands include the one passing at arc length nearest `s` (within the
    /// merge tolerance), with that strand: handy to find a node from a known cable position.
    pub fn strand_near(&self, s: f64, tol: f64) -> Option<(usize, usize)> {
        self.visits
            .iter()
            .copied()
            .filter(|&(n, k)| (self.nodes[n].strands[k].s - s).abs() <= tol)
            .min_by(|a, b| {
                let da = (self.nodes[a.0].strands[a.1].s - s).abs();
                let db = (self.nodes[b.0].strands[b.1].s - s).abs();
                da.total_cmp(&db)
            })
    }
}

type Members = Vec<Vec<(usize, usize)>>;

/// Groups pairwise crossings into nodes: greedy (by perimeter, then indices) choice of
/// consistent triangles (three crossings pairwise within `merge`, each pair sharing exactly one
/// strand, the three shared strands distinct), the rest one node per crossing. A cluster of four
/// or more strands thus splits into a triangle plus two-strand nodes, deterministically.
fn group(crossings: &[Crossing], merge: f64) -> Vec<(Vec<usize>, Members)> {
    let m = crossings.len();
    // Two positions on the cable are the same strand if their arc lengths differ by at most this
    // (pairwise crossings of one node lie within `merge` of each other along each strand).
    let tol = 2.0 * merge;
    let shared = |a: usize, b: usize| -> Option<(usize, usize)> {
        let mut found = None;
        let mut count = 0;
        for ia in 0..2 {
            for ib in 0..2 {
                if (crossings[a].s[ia] - crossings[b].s[ib]).abs() <= tol {
                    count += 1;
                    found = Some((ia, ib));
                }
            }
        }
        if count == 1 { found } else { None }
    };
    let mut tris: Vec<(f64, [usize; 3], Members)> = Vec::new();
    if merge > 0.0 {
        let near: Vec<Vec<usize>> = (0..m)
            .map(|a| {
                (a + 1..m)
                    .filter(|&b| dist(crossings[a].xy, crossings[b].xy) <= merge)
                    .collect()
            })
            .collect();
        for a in 0..m {
            for (bi, &b) in near[a].iter().enumerate() {
                let Some((ab_a, ab_b)) = shared(a, b) else {
                    continue;
                };
                for &c in &near[a][bi + 1..] {
                    if dist(crossings[b].xy, crossings[c].xy) > merge {
                        continue;
                    }
                    let (Some((ac_a, ac_c)), Some((bc_b, bc_c))) = (shared(a, c), shared(b, c))
                    else {
                        continue;
                    };
                    if ab_a == ac_a || ab_b == bc_b || ac_c == bc_c {
                        continue;
                    }
                    let per = dist(crossings[a].xy, crossings[b].xy)
                        + dist(crossings[a].xy, crossings[c].xy)
                        + dist(crossings[b].xy, crossings[c].xy);
                    let members = vec![
                        vec![(a, ab_a), (b, ab_b)],
                        vec![(a, ac_a), (c, ac_c)],
                        vec![(b, bc_b), (c, bc_c)],
                    ];
                    tris.push((per, [a, b, c], members));
                }
            }
        }
    }
    tris.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    let mut used = vec![false; m];
    let mut out = Vec::new();
    for (_, idx, members) in tris {
        if idx.iter().any(|&i| used[i]) {
            continue;
        }
        idx.iter().for_each(|&i| used[i] = true);
        out.push((idx.to_vec(), members));
    }
    for c in 0..m {
        if !used[c] {
            out.push((vec![c], vec![vec![(c, 0)], vec![(c, 1)]]));
        }
    }
    out
}

fn make_node(crossings: &[Crossing], cum: &[f64], cs: Vec<usize>, members: Members) -> Node {
    let k = cs.len() as f64;
    let xy = [
        cs.iter().map(|&c| crossings[c].xy[0]).sum::<f64>() / k,
        cs.iter().map(|&c| crossings[c].xy[1]).sum::<f64>() / k,
    ];
    // How many strands of the node each strand passes below.
    let below: Vec<usize> = members
        .iter()
        .map(|mem| {
            mem.iter()
                .filter(|&&(c, side)| crossings[c].under() == side)
                .count()
        })
        .collect();
    let mut strands: Vec<(usize, Strand)> = members
        .iter()
        .zip(&below)
        .map(|(mem, &b)| {
            let n = mem.len() as f64;
            let s = mem.iter().map(|&(c, i)| crossings[c].s[i]).sum::<f64>() / n;
            let z = mem.iter().map(|&(c, i)| crossings[c].z[i]).sum::<f64>() / n;
            let seg = if mem.len() == 1 {
                crossings[mem[0].0].seg[mem[0].1]
            } else {
                seg_at(cum, s)
            };
            (
                b,
                Strand {
                    s,
                    seg,
                    z,
                    rank: 0,
                    x: 1,
                    edges: [0, 0],
                },
            )
        })
        .collect();
    // Rank by how many strands lie above (Eq. 1); height breaks a cyclic (non-transitive) case.
    strands.sort_by(|a, b| {
        a.0.cmp(&b.0)
            .then(b.1.z.total_cmp(&a.1.z))
            .then(a.1.s.total_cmp(&b.1.s))
    });
    let strands = strands
        .into_iter()
        .enumerate()
        .map(|(rank, (_, mut st))| {
            st.rank = rank;
            st.x = annotation(rank);
            st
        })
        .collect();
    Node {
        xy,
        strands,
        crossings: cs,
    }
}

fn vname(v: Vertex) -> String {
    match v {
        Vertex::Left => "L".into(),
        Vertex::Right => "R".into(),
        Vertex::Node(n) => format!("N{n}"),
    }
}

/// A compact dump: one line per node (position in mm, strands top first with s in mm and X),
/// one line per edge (`L(+1)-N0(+1)`).
impl fmt::Display for CableGraph {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} node(s), {} edge(s), length {:.1} mm",
            self.nodes.len(),
            self.edges.len(),
            self.length() * 1e3
        )?;
        for (n, node) in self.nodes.iter().enumerate() {
            write!(
                f,
                "N{n} ({:.1}, {:.1}):",
                node.xy[0] * 1e3,
                node.xy[1] * 1e3
            )?;
            for st in &node.strands {
                write!(f, " [s={:.1} X={:+}]", st.s * 1e3, st.x)?;
            }
            writeln!(f)?;
        }
        for (e, edge) in self.edges.iter().enumerate() {
            let [a, b] = edge.ends;
            writeln!(
                f,
                "E{e} {}({:+})-{}({:+})",
                vname(a.vertex),
                a.x,
                vname(b.vertex),
                b.x
            )?;
        }
        Ok(())
    }
}

/// Area of the convex hull of `points` (Andrew's monotone chain; 0 for fewer than three
/// points or collinear ones).
pub fn convex_hull_area(points: &[[f64; 2]]) -> f64 {
    let mut p: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|q| q[0].is_finite() && q[1].is_finite())
        .collect();
    if p.len() < 3 {
        return 0.0;
    }
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let points: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in points {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    let n = hull.len();
    (0..n)
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        .abs()
        / 2.0
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::topology::testcurves::*;

    #[test]
    fn hull_area_of_a_square_ignores_inner_points() {
        let square = [
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 2.0],
            [0.0, 2.0],
            [1.0, 1.0],
            [0.5, 1.5],
        ];
        assert!((convex_hull_area(&square) - 4.0).abs() < 1e-12);
        assert_eq!(convex_hull_area(&square[..2]), 0.0);
        assert_eq!(convex_hull_area(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), 0.0);
    }

    #[test]
    fn straight_cable_has_one_edge() {
        let p = straight(70);
        let g = CableGraph::from_cable(&p, R);
        assert_eq!(g.crossing_count(), 0);
        assert_eq!(g.vertex_count(), 2);
        assert_eq!(g.edges().len(), 1);
        assert_eq!(g.edges()[0].ends[0].vertex, Vertex::Left);
        assert_eq!(g.edges()[0].ends[1].vertex, Vertex::Right);
        assert!(g.under_crossings().is_empty());
        assert!((g.length() - 69.0 * 0.9 * R).abs() < 1e-12);
        assert_eq!(
            g.to_string(),
            "0 node(s), 1 edge(s), length 155.3 mm\nE0 L(+1)-R(+1)\n"
        );
    }

    #[test]
    fn degenerate_inputs() {
        for p in [vec![], vec![[0.0; 3]], vec![[0.0; 3]; 5]] {
            let g = CableGraph::from_cable(&p, R);
            assert_eq!(g.crossing_count(), 0);
            assert_eq!(g.edges().len(), 1);
        }
        let g = CableGraph::from_cable(&single_loop(false), f64::NAN);
        assert_eq!(g.crossing_count(), 1);
    }

    #[test]
    fn single_loop_annotations() {
        // Left strand over: the right strand (larger s) is the under-strand.
        let p = single_loop(false);
        let g = CableGraph::from_cable(&p, R);
        assert_eq!(g.crossing_count(), 1, "{g}");
        let node = &g.nodes()[0];
        assert_eq!(node.strands.len(), 2);
        assert_eq!(node.strands[0].x, 1);
        assert_eq!(node.strands[1].x, -1);
        assert!(node.strands[1].s > node.strands[0].s);
        assert_eq!(g.under_crossings(), vec![(0, 1, -1)]);
        let xs: Vec<_> = g
            .edges()
            .iter()
            .map(|e| (e.ends[0].vertex, e.ends[0].x, e.ends[1].vertex, e.ends[1].x))
            .collect();
        let n = Vertex::Node(0);
        assert_eq!(
            xs,
            vec![
                (Vertex::Left, 1, n, 1),
                (n, 1, n, -1),
                (n, -1, Vertex::Right, 1)
            ]
        );
        assert_eq!(g.annotations().len(), 6);
        // Flipped heights: now the right strand is on top.
        let g = CableGraph::from_cable(&single_loop(true), R);
        let node = &g.nodes()[0];
        assert!(node.strands[0].s > node.strands[1].s);
        assert_eq!(g.edges()[2].ends[0].x, 1);
        assert_eq!(g.edges()[0].ends[1].x, -1);
    }

    #[test]
    fn three_segment_crossing_is_one_node() {
        let (p, [a, b, c]) = three_strands();
        let g = CableGraph::from_cable(&p, R);
        assert_eq!(g.crossings().len(), 3);
        assert_eq!(g.crossing_count(), 1, "{g}");
        let node = &g.nodes()[0];
        assert_eq!(node.strands.len(), 3);
        assert!(dist(node.xy, [0.0, 0.0]) < R);
        // Top strand is A (the first pass), then B, then C.
        let segs: Vec<_> = node.strands.iter().map(|s| s.seg).collect();
        assert!(a.contains(&segs[0]) && b.contains(&segs[1]) && c.contains(&segs[2]));
        let xs: Vec<_> = node.strands.iter().map(|s| s.x).collect();
        assert_eq!(xs, vec![1, -1, -2]);
        let n = Vertex::Node(0);
        let got: Vec<_> = g
            .edges()
            .iter()
            .map(|e| (e.ends[0].vertex, e.ends[0].x, e.ends[1].vertex, e.ends[1].x))
            .collect();
        assert_eq!(
            got,
            vec![
                (Vertex::Left, 1, n, 1),
                (n, 1, n, -1),
                (n, -1, n, -2),
                (n, -2, Vertex::Right, 1)
            ]
        );
        assert_eq!(g.under_crossings(), vec![(0, 1, -1), (0, 2, -2)]);
        let dump = g.to_string();
        assert!(dump.contains("E2 N0(-1)-N0(-2)"), "{dump}");
        // Without merging (radius 0) the same place is three two-strand nodes.
        assert_eq!(CableGraph::from_cable(&p, 0.0).crossing_count(), 3);
    }

    #[test]
    fn four_strand_pile_splits_into_at_most_three() {
        // Four strands (at s = 1, 5, 9, 13 cm) all crossing within 1 mm of the origin: six
        // pairwise crossings. One consistent triangle becomes a three-strand node, the other
        // three crossings stay two-strand nodes.
        let s = [0.01, 0.05, 0.09, 0.13];
        let mut cs = Vec::new();
        for a in 0..4 {
            for b in a + 1..4 {
                let k = cs.len() as f64;
                cs.push(Crossing {
                    seg: [a * 10, b * 10],
                    t: [0.5, 0.5],
                    s: [s[a], s[b]],
                    xy: [1e-4 * k, 0.0],
                    z: [(4 - a) as f64 * R, (4 - b) as f64 * R],
                    over: 0,
                });
            }
        }
        let groups = group(&cs, MERGE_RADII * R);
        let sizes: Vec<usize> = groups.iter().map(|g| g.1.len()).collect();
        assert_eq!(sizes, vec![3, 2, 2, 2]);
        // Smallest perimeter wins: B, C, D (crossings 3, 4, 5).
        assert_eq!(groups[0].0, vec![3, 4, 5]);
        assert_eq!(groups.iter().map(|g| g.0.len()).sum::<usize>(), 6);
        assert_eq!(group(&cs, MERGE_RADII * R), groups, "deterministic");
        let node = make_node(&cs, &[0.0, 1.0], groups[0].0.clone(), groups[0].1.clone());
        let xs: Vec<i8> = node.strands.iter().map(|st| st.x).collect();
        assert_eq!(xs, vec![1, -1, -2]);
    }

    #[test]
    fn overhand_has_three_alternating_nodes() {
        let (p, _) = overhand(None);
        let g = CableGraph::from_cable(&p, R);
        assert_eq!(g.crossing_count(), 3, "{g}");
        for node in g.nodes() {
            let xs: Vec<_> = node.strands.iter().map(|s| s.x).collect();
            assert_eq!(xs, vec![1, -1]);
        }
        // Alternating: along the cable the passes go over, under, over, ...
        let xs: Vec<i8> = g
            .visits()
            .iter()
            .map(|&(n, k)| g.nodes()[n].strands[k].x)
            .collect();
        assert_eq!(xs, vec![1, -1, 1, -1, 1, -1]);
        assert_eq!(g.edges().len(), 7);
    }
}
