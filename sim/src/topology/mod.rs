//! Topology of the projected cable: crossings, the graph of Sec. III with Eq. 1, the knot
//! invariant of the closed-up cable, the success predicate.

pub mod crossings;
pub mod graph;
pub mod invariant;
#[cfg(test)]
pub(crate) mod testcurves;

pub use crossings::{Crossing, find_crossings};
pub use graph::{CableGraph, Edge, EdgeEnd, Node, Strand, Vertex, convex_hull_area};
pub use invariant::{alexander_polynomial, knot_determinant};

use crate::Point;

/// The paper's success predicate (Sec. VI-D): the cable ends with at most one crossing and no
/// knot. Crossings are counted as graph nodes, so a three-strand pile in one place counts as one
/// crossing place; "no knot" is determinant 1 of the closed-up cable (see [`invariant`] for why
/// that is unreliable while an end lies under the cable). Empty and degenerate cables are
/// untangled.
pub fn is_untangled(points: &[Point], radius: f64) -> bool {
    CableGraph::from_cable(points, radius).crossing_count() <= 1 && knot_determinant(points) == 1
}

#[cfg(test)]
mod tests {
    use super::testcurves::*;
    use super::*;

    #[test]
    fn success_predicate() {
        assert!(is_untangled(&straight(70), R));
        assert!(is_untangled(&single_loop(false), R));
        assert!(is_untangled(&single_loop(true), R));
        assert!(is_untangled(&[], R));
        // Three crossing places of an overhand: neither few crossings nor unknotted.
        assert!(!is_untangled(&overhand(None).0, R));
        // Flipped crossing: no knot, but still three crossings.
        assert!(!is_untangled(&overhand(Some(1)).0, R));
        assert!(!is_untangled(&torus(3.0, 0.01), R));
    }
}
