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
//!
//! One module per concern: [`catalogue`] (the tiers, their knots and target lengths),
//! [`draw`] (a knot diagram drawn loose in 3D) and [`settle`] (pulled tight and laid to rest,
//! the shortest cable that holds).

pub mod catalogue;
pub mod draw;
pub mod settle;

pub use catalogue::*;
pub use draw::*;
pub use settle::*;
