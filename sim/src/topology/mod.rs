//! Topology of the projected cable: crossings, the graph of Sec. III with Eq. 1, the knot
//! invariant of the closed-up cable, the success predicate.
