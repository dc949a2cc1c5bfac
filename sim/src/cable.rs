//! Cable physics: a position-based chain of spheres that keeps knots tied.
//!
//! What holds a knot (see ../shared/docs/SIM_NOTES.md, measured on a prototype):
//! - collision spheres closer than their radius (spacing 0.9 r), so no strand fits between two
//!   neighbours while segments stay under 2.83 r;
//! - a *direct* solve of the stretch constraints along the chain each iteration (tridiagonal,
//!   Thomas algorithm): Gauss-Seidel is far too stretchy under tension;
//! - small substeps (200 per 60 Hz frame): the direct solve is stable only while the tension
//!   stays under about rho d^2 / h^2;
//! - hard sphere-sphere contacts between spheres more than 3 indices apart, found through a
//!   spatial hash, with Coulomb friction; the table as a plane z >= r with friction;
//! - no sphere moving more than a fraction of its radius per substep.
//!
//! Spheres can be kinematic for a frame (held by a jaw): their inverse mass is zero and their
//! path is prescribed from the frame's start to its end.
//!
//! Kinematic bodies (the tools' jaws and shafts) are given per frame as rounded plates moving
//! from the frame's start to its end: the cable does not know what they are, only where.

use crate::Point;
use crate::v3::*;

/// Physical and numerical parameters of the cable.
#[derive(Debug, Clone, PartialEq)]
pub struct CableParams {
    /// Sphere radius r (half the cable thickness), metres.
    pub radius: f64,
    /// Sphere centre spacing at rest, in radii.
    pub spacing_radii: f64,
    pub nodes: usize,
    /// kg per metre.
    pub linear_density: f64,
    /// Stretch stiffness EA, N.
    pub stretch_ea: f64,
    /// Bending stiffness EI, N m^2.
    pub bending_ei: f64,
    pub frame_rate_hz: f64,
    pub substeps: usize,
    /// Solver iterations per substep (stretch, bending, contacts).
    pub iterations: usize,
    pub self_friction: f64,
    pub table_friction: f64,
    /// Compressive modulus of the foam pad the cable lies on, Pa (infinite: a rigid table).
    pub table_foam_modulus_pa: f64,
    /// Thickness of that pad, metres.
    pub table_foam_thickness_m: f64,
    pub gravity: f64,
    /// Linear velocity damping, 1/s (air drag and internal losses).
    pub damping: f64,
    /// Largest displacement of a sphere in one substep, in radii.
    pub max_step_radii: f64,
    /// Speed limit of a free sphere, m/s: a cable on a table moved by the robot never goes
    /// faster, and the limit keeps a deep contact correction from turning into a whip.
    pub max_speed: f64,
    /// Below this sliding speed a sphere resting on the table sticks (static friction), m/s.
    pub stiction_speed: f64,
}

/// Compressive modulus of the paper's "boxed, foam-padded surface", Pa: 0.3 MPa, a closed-cell
/// EVA craft foam. Source: Gibson & Ashby, Cellular Solids (2nd ed., 1997): a foam's modulus
/// scales as (relative density)^2 times its solid's; EVA is about 20-50 MPa solid (an estimate:
/// it varies with its vinyl acetate content), and craft foam of
/// about a tenth of its density gives 0.2-0.5 MPa. 5 mm thick under a sphere's 5 x 2.25 mm
/// footprint that is 675 N/m: a strand's weight sinks it 0.7 um, a jaw's tip pressed 3 mm
/// into a strand below it, 2 N. Measured on tier 1 seed 101 with the oracle's Node Deletions
/// (lock-step, tools colliding): on a rigid table the lowered jaws stretched a segment to 4 r
/// before any grasp, strands passed through each other (crossings 3 -> 9 -> 3) and one Node
/// Deletion undid the knot; on foams of 300-2000 N/m under a sphere the longest segment stayed
/// at 1.4-2.2 r (1.8 r at most with [`MAX_STRETCH`]), and at this stiffness the same knot took
/// four Node Deletions (crossings 3, 3, 3, 2, 1).
pub const FOAM_MODULUS_PA: f64 = 0.3e6;

/// Stretch stiffness EA of the paper's cable, a cut elastic hair tie, N: 15 N, tens of percent
/// of strain under a few newtons (13% at 2 N, 40% at 6 N, the grip's limit).
///
/// Source: no force-strain data for hair ties is published; ../shared/docs/KNOT_PHYSICS.md
/// sec. 1 estimates EA = 3-35 N from a 2-3 mm rubber core of E = 1-5 MPa, and quotes stretch to
/// about 2x length for such cords. 15 N is inside that range, near its geometric middle (10 N),
/// on the stiff side so that the chain's segments stay under 2.83 r (where a strand could pass
/// between two spheres) up to 1.4 times the grip's limit: 0.9 r x (1 + 8.4 N / 15 N) = 1.4 r.
/// Measured: at the former 200 N (1% at 2 N) a tier-1 overhand drawn apart at 3 cm/s up to the
/// grip's 6 N untied itself within 40 frames (knot determinant 3 -> 1); at 15 N it held (3).
pub const HAIR_TIE_EA_N: f64 = 15.0;

impl Default for CableParams {
    /// The paper's cable (about 15 cm long, 5 mm thick, elastic) with the settings that kept
    /// knots in the prototype. Every physical value, with where it comes from:
    ///
    /// | parameter | value | source, reason |
    /// |---|---|---|
    /// | `radius` | 2.5 mm | the paper: a 5 mm x 15 cm cut hair tie |
    /// | `nodes`, `spacing_radii` | 71, 0.9 r | 15.8 cm of cable; spheres closer than their radius so that no strand fits between neighbours (SIM_NOTES.md) |
    /// | `linear_density` | 21.6 g/m | a 5 mm elastic cord of about 1.1 g/cm³ (rubber core, polyester cover) |
    /// | `stretch_ea` | 15 N | [`HAIR_TIE_EA_N`] |
    /// | `bending_ei` | 5x10^-6 N m² | a sixth of Raymer & Smith's 3.2 mm string (3.1x10^-5, PNAS 2007): a hair tie's rubber core in a knitted sleeve is limper than a twisted string |
    /// | `self_friction` | 0.8 | the paper's group's own simulator uses 1.0 rope on rope (blender-rope-sim, KNOT_PHYSICS.md sec. 5); measured braided rope is 0.14-0.37, but a hair tie's frayed knitted sleeve over rubber grips itself like rubber on fabric, not like a smooth braid |
    /// | `table_friction` | 0.8 | that simulator's rope on table, for the paper's foam pad |
    /// | `table_foam_modulus_pa`, `table_foam_thickness_m` | 0.3 MPa, 5 mm | [`FOAM_MODULUS_PA`]; a craft foam sheet's thickness |
    /// | `damping` | 1 /s | air drag and internal losses; knots settle in well under a second |
    ///
    /// The rest (`frame_rate_hz`, `substeps`, `iterations`, `max_step_radii`, `max_speed`,
    /// `stiction_speed`) are numerical: what kept the prototype's knots tied (SIM_NOTES.md).
    fn default() -> Self {
        Self {
            radius: 0.0025,
            spacing_radii: 0.9,
            nodes: 71,
            linear_density: 0.0216,
            stretch_ea: HAIR_TIE_EA_N,
            bending_ei: 5e-6,
            frame_rate_hz: 60.0,
            substeps: 200,
            iterations: 2,
            self_friction: 0.8,
            table_friction: 0.8,
            table_foam_modulus_pa: FOAM_MODULUS_PA,
            table_foam_thickness_m: 0.005,
            gravity: 9.81,
            damping: 1.0,
            max_step_radii: 0.25,
            max_speed: 1.0,
            stiction_speed: 0.001,
        }
    }
}

impl CableParams {
    pub fn spacing(&self) -> f64 {
        self.radius * self.spacing_radii
    }
    pub fn length(&self) -> f64 {
        self.spacing() * (self.nodes.saturating_sub(1)) as f64
    }
    pub fn substep_s(&self) -> f64 {
        1.0 / (self.frame_rate_hz * self.substeps as f64)
    }
    pub fn frame_s(&self) -> f64 {
        1.0 / self.frame_rate_hz
    }
    /// Stiffness of the pad under one sphere, N/m: its modulus over its thickness, times the
    /// sphere's footprint (one diameter by one spacing). None for a rigid table.
    pub fn foam_stiffness(&self) -> Option<f64> {
        let k = self.table_foam_modulus_pa * 2.0 * self.radius * self.spacing()
            / self.table_foam_thickness_m;
        (k.is_finite() && k > 0.0).then_some(k)
    }
}

/// Longest a segment gets, in rest lengths: an elastic cord's rubber core stretches to about
/// twice its length inside a knitted sleeve that does not stretch, and the sleeve then locks
/// (../shared/docs/KNOT_PHYSICS.md sec. 1: "to about 2x length", 185% quoted for shock cord).
/// 1.8 r between sphere centres, under the 2.83 r at which a strand could pass between them.
pub const MAX_STRETCH: f64 = 2.0;

/// Tension above which a frame takes twice the configured substeps, N.
const TENSION_SUBSTEP_N: f64 = 1.0;

/// A cable whose every sphere ends a frame slower than this is at rest, m/s: a tenth of
/// Box2D's 1 cm/s sleep speed, for a body 5 mm across (../shared/docs/KNOT_PHYSICS.md, sec. 4).
const SLEEP_SPEED: f64 = 0.001;

/// At rest this many frames in a row (0.5 s at 60 Hz, Box2D's time to sleep), the cable sleeps.
const SLEEP_FRAMES: u32 = 30;

/// A body this near a sphere's surface wakes a sleeping cable, metres: a jaw or shaft moves
/// at most about a centimetre a frame, and contact needs it within the sphere's radius.
const WAKE_DISTANCE: f64 = 0.01;

/// The padded walls of the box the cable lies in (the paper's "boxed, foam-padded surface"):
/// four vertical planes bounding the sphere surfaces in x and y, as high as the cable can be
/// lifted, with Coulomb friction like the table. Table frame, metres: the walls' inner faces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxWalls {
    pub x_min: f64,
    pub x_max: f64,
    pub y_min: f64,
    pub y_max: f64,
    /// Coulomb friction of the padding (foam on rubber).
    pub friction: f64,
}

/// A kinematic sphere for one frame: it moves on a straight line from `from` to `to`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pin {
    pub index: usize,
    pub from: Point,
    pub to: Point,
}

/// A kinematic collision body at one instant: the points within `radius` of the rectangle
/// spanned by the segment `a`-`b` and +-`half_width` along `side` (a capsule when `half_width`
/// is 0). A jaw blade is a thin plate, a tool shaft a capsule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plate {
    pub a: Point,
    pub b: Point,
    /// Unit vector across the plate; made perpendicular to `b - a` before use.
    pub side: Point,
    pub half_width: f64,
    pub radius: f64,
}

impl Plate {
    /// The point of the core rectangle nearest `p`, and its coordinates (s along a-b in 0..1,
    /// u along `side`): the friction of a contact follows that material point as the body moves.
    pub fn closest(&self, p: Point) -> (Point, f64, f64) {
        self.squared().closest_squared(p)
    }

    /// The core point at coordinates (s, u).
    pub fn at(&self, s: f64, u: f64) -> Point {
        self.squared().at_squared(s, u)
    }

    /// `closest` for a body whose `side` is already unit and perpendicular (`squared`).
    fn closest_squared(&self, p: Point) -> (Point, f64, f64) {
        let e = sub(self.b, self.a);
        let len2 = dot(e, e);
        let d = sub(p, self.a);
        let s = if len2 > 1e-24 {
            (dot(d, e) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let u = dot(d, self.side).clamp(-self.half_width, self.half_width);
        (self.at_squared(s, u), s, u)
    }

    fn at_squared(&self, s: f64, u: f64) -> Point {
        add(
            add(self.a, scale(sub(self.b, self.a), s)),
            scale(self.side, u),
        )
    }

    /// Distance from `p` to the body's surface (negative inside).
    pub fn distance(&self, p: Point) -> f64 {
        dist(p, self.closest(p).0) - self.radius
    }

    fn unit_side(&self) -> Point {
        let e = sub(self.b, self.a);
        let len2 = dot(e, e);
        let along = if len2 > 1e-24 {
            dot(self.side, e) / len2
        } else {
            0.0
        };
        normalize_or(sub(self.side, scale(e, along)), [0.0; 3])
    }

    /// The same body with `side` unit and perpendicular to the axis.
    fn squared(self) -> Plate {
        Plate {
            side: self.unit_side(),
            ..self
        }
    }

    fn lerp(&self, to: &Plate, t: f64) -> Plate {
        Plate {
            a: lerp(self.a, to.a, t),
            b: lerp(self.b, to.b, t),
            side: lerp(self.side, to.side, t),
            half_width: self.half_width + (to.half_width - self.half_width) * t,
            radius: self.radius + (to.radius - self.radius) * t,
        }
    }

    fn is_valid(&self) -> bool {
        is_finite(self.a)
            && is_finite(self.b)
            && is_finite(self.side)
            && self.half_width.is_finite()
            && self.half_width >= 0.0
            && self.radius.is_finite()
            && self.radius >= 0.0
    }
}

/// A kinematic body for one frame: it moves from `from` to `to` (ends interpolated linearly
/// across the substeps), and pushes the free spheres out of its volume with Coulomb friction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    pub from: Plate,
    pub to: Plate,
    pub friction: f64,
}

/// Worst values seen since the last `reset_stats`; tests use them to tell a knot that slipped
/// from one that tunnelled (a pass-through needs penetration > 2 r - longest segment).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stats {
    /// Deepest sphere-sphere overlap, in radii.
    pub max_penetration_radii: f64,
    /// Longest segment, in radii.
    pub max_segment_radii: f64,
    pub substeps: u64,
    /// Frames the cable slept through (no substep taken).
    pub sleeping_frames: u64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum CableError {
    TooFewNodes(usize),
    NotFinite(usize),
    BadParameter(&'static str),
    /// Walls that are not finite, leave no room for a sphere, or have a negative friction.
    BadWalls(BoxWalls),
}

impl std::fmt::Display for CableError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooFewNodes(n) => write!(f, "a cable needs at least 4 nodes, got {n}"),
            Self::NotFinite(i) => write!(f, "node {i} is not a finite point"),
            Self::BadParameter(p) => write!(f, "cable parameter {p} out of range"),
            Self::BadWalls(b) => write!(
                f,
                "box walls x [{}, {}] y [{}, {}] friction {}: must be finite, wider than the cable and with friction >= 0",
                b.x_min, b.x_max, b.y_min, b.y_max, b.friction
            ),
        }
    }
}
impl std::error::Error for CableError {}

/// Spheres more than this many indices apart collide (closer ones are held by the chain).
const MIN_CONTACT_GAP: usize = 4;

/// A pair pushed apart earlier in a substep still touches, and its friction still acts, while
/// its gap is under this many radii (0.02 r: 50 um, the sleeve's fuzz). The passes after a push
/// (the chain's stretch solve above all) part pressed pairs by nanometres; at a tolerance of
/// 1e-6 of a diameter those pairs slid without friction, and tightened knots crept open by
/// themselves: of 14 kept knots pulled to 3 N, released and left 10 s, 3 sprang open (the
/// same at 6 N) against 1 at this slop, the same at 0.04 r and 0.1 r
/// (`a_knot_pulled_tight_and_let_go_stays_tied`).
const CONTACT_SLOP_RADII: f64 = 0.02;
const HASH_BITS: u32 = 10;

pub struct Cable {
    params: CableParams,
    x: Vec<Point>,
    /// Positions at the start of the substep (velocity and friction).
    x0: Vec<Point>,
    v: Vec<Point>,
    /// Inverse mass of a free sphere; `w[i]` is this or 0 while pinned.
    w_free: f64,
    w: Vec<f64>,
    pins: Vec<Option<(Point, Point)>>,
    /// Rest length of each segment, metres (the knot builder shrinks them from loose).
    rest: Vec<f64>,
    /// Bending compliance factor: 1 = the configured EI; >1 softer.
    bend_softness: f64,
    lambda: Vec<f64>,
    tension: Vec<f64>,
    // Tridiagonal solve scratch.
    dir: Vec<Point>,
    bend_corr: Vec<Point>,
    /// Table normal correction of each sphere in this substep (its friction budget).
    table_push: Vec<f64>,
    /// None: an open table.
    walls: Option<BoxWalls>,
    /// Normal correction of each sphere by each wall (x_min, x_max, y_min, y_max) in this
    /// substep (its friction budget).
    wall_push: Vec<[f64; 4]>,
    diag: Vec<f64>,
    off: Vec<f64>,
    rhs: Vec<f64>,
    cprime: Vec<f64>,
    // Spatial hash.
    cell_of: Vec<u32>,
    /// Each sphere's hash cell this substep (the pair search reads it 27 times).
    cell_xyz: Vec<[i64; 3]>,
    bucket_start: Vec<u32>,
    bucket_cursor: Vec<u32>,
    sorted: Vec<u32>,
    seen: Vec<u32>,
    pairs: Vec<(u32, u32)>,
    /// Normal push of each pair in this substep (its friction budget).
    pair_push: Vec<f64>,
    /// The kinematic bodies of this frame, and where they are at the substep's start and end.
    bodies: Vec<Body>,
    body_prev: Vec<Plate>,
    body_now: Vec<Plate>,
    /// Candidate (sphere, body) contacts of this substep and the normal push of each.
    body_pairs: Vec<(u32, u32)>,
    body_push: Vec<f64>,
    /// Per candidate: the depth a tool had pushed the sphere out by before any constraint of the
    /// substep moved it (see [`Cable::load_bodies`]); the friction budget of the contact.
    body_load: Vec<f64>,
    /// Set while `load_bodies` runs its pass.
    loading_bodies: bool,
    stats: Stats,
    /// Substeps of the frame being stepped (see `substeps_for_tension`).
    substeps_now: usize,
    time_s: f64,
    /// Whether a cable at rest may sleep (see [`Cable::allow_sleep`]).
    may_sleep: bool,
    /// Frames in a row the cable has been at rest.
    rest_frames: u32,
}

impl Cable {
    /// A cable whose sphere centres are `points` (left end first). The rest length is the
    /// configured spacing; `set_rest_lengths` changes it (knots are built loose, then shrunk).
    pub fn new(params: CableParams, points: &[Point]) -> Result<Self, CableError> {
        let n = points.len();
        if n < 4 {
            return Err(CableError::TooFewNodes(n));
        }
        if let Some(i) = points.iter().position(|p| !is_finite(*p)) {
            return Err(CableError::NotFinite(i));
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(params.radius) {
            return Err(CableError::BadParameter("radius"));
        }
        if !positive(params.spacing_radii) || params.spacing_radii >= 2.0 {
            return Err(CableError::BadParameter("spacing_radii"));
        }
        if !positive(params.linear_density) || !positive(params.stretch_ea) {
            return Err(CableError::BadParameter("linear_density/stretch_ea"));
        }
        if !(params.bending_ei.is_finite() && params.bending_ei >= 0.0) {
            return Err(CableError::BadParameter("bending_ei"));
        }
        if !positive(params.frame_rate_hz) || params.substeps == 0 || params.iterations == 0 {
            return Err(CableError::BadParameter(
                "frame_rate_hz/substeps/iterations",
            ));
        }
        let mass = params.linear_density * params.spacing();
        let rest = vec![params.spacing(); n - 1];
        Ok(Self {
            w_free: 1.0 / mass,
            w: vec![1.0 / mass; n],
            x: points.to_vec(),
            x0: points.to_vec(),
            v: vec![[0.0; 3]; n],
            pins: vec![None; n],
            rest,
            bend_softness: 1.0,
            lambda: vec![0.0; n - 1],
            tension: vec![0.0; n - 1],
            dir: vec![[0.0; 3]; n - 1],
            bend_corr: vec![[0.0; 3]; n],
            table_push: vec![0.0; n],
            walls: None,
            wall_push: vec![[0.0; 4]; n],
            diag: vec![0.0; n - 1],
            off: vec![0.0; n - 1],
            rhs: vec![0.0; n - 1],
            cprime: vec![0.0; n - 1],
            cell_of: vec![0; n],
            cell_xyz: vec![[0; 3]; n],
            bucket_start: vec![0; (1 << HASH_BITS) + 1],
            bucket_cursor: vec![0; (1 << HASH_BITS) + 1],
            sorted: vec![0; n],
            seen: vec![u32::MAX; n],
            pairs: Vec::with_capacity(8 * n),
            pair_push: Vec::with_capacity(8 * n),
            bodies: Vec::new(),
            body_prev: Vec::new(),
            body_now: Vec::new(),
            body_pairs: Vec::new(),
            body_push: Vec::new(),
            body_load: Vec::new(),
            loading_bodies: false,
            stats: Stats::default(),
            substeps_now: params.substeps,
            may_sleep: false,
            rest_frames: 0,
            params,
            time_s: 0.0,
        })
    }

    pub fn params(&self) -> &CableParams {
        &self.params
    }
    pub fn positions(&self) -> &[Point] {
        &self.x
    }
    pub fn velocities(&self) -> &[Point] {
        &self.v
    }
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    pub fn time_s(&self) -> f64 {
        self.time_s
    }
    pub fn stats(&self) -> Stats {
        self.stats
    }
    pub fn reset_stats(&mut self) {
        self.stats = Stats::default();
    }
    /// Rest length of segment `j`, metres.
    pub fn rest_length(&self, j: usize) -> f64 {
        self.rest.get(j).copied().unwrap_or(0.0)
    }
    /// Sets every segment's rest length (metres); ignored unless one finite positive value is
    /// given per segment.
    pub fn set_rest_lengths(&mut self, rest: &[f64]) {
        if rest.len() == self.rest.len() && rest.iter().all(|r| r.is_finite() && *r > 0.0) {
            self.rest.copy_from_slice(rest);
            self.rest_frames = 0;
        }
    }
    /// Bending compliance multiplier (1 = the configured EI, larger = softer).
    pub fn set_bend_softness(&mut self, softness: f64) {
        if softness.is_finite() && softness >= 1.0 {
            self.bend_softness = softness;
            self.rest_frames = 0;
        }
    }
    /// Puts the cable in a box (`None`: an open table). The walls act from the next substep;
    /// spheres already outside are pushed in by them.
    pub fn set_walls(&mut self, walls: Option<BoxWalls>) -> Result<(), CableError> {
        if let Some(b) = walls {
            let all = [b.x_min, b.x_max, b.y_min, b.y_max, b.friction];
            let room = 2.0 * self.params.radius;
            let ok = all.iter().all(|v| v.is_finite())
                && b.x_max - b.x_min > room
                && b.y_max - b.y_min > room
                && b.friction >= 0.0;
            if !ok {
                return Err(CableError::BadWalls(b));
            }
        }
        self.walls = walls;
        self.rest_frames = 0;
        Ok(())
    }
    pub fn walls(&self) -> Option<BoxWalls> {
        self.walls
    }

    /// Multiplies every velocity by `factor` (settling).
    pub fn damp_velocities(&mut self, factor: f64) {
        for v in &mut self.v {
            *v = scale(*v, factor);
        }
    }

    /// Tension of segment `j` (between spheres j and j+1) in the last substep, N (>0 pulls).
    pub fn tension(&self, segment: usize) -> f64 {
        self.tension.get(segment).copied().unwrap_or(0.0)
    }

    /// Kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 / self.w_free * self.v.iter().map(|v| dot(*v, *v)).sum::<f64>()
    }

    /// Advances one frame (1/frame_rate s) with `pins` kinematic for the frame. Pins with an
    /// index out of range or a non-finite point are ignored (the caller validated them).
    pub fn step_frame(&mut self, pins: &[Pin]) {
        self.step_frame_among(pins, &[]);
    }

    /// Lets the cable sleep once it has rested [`SLEEP_FRAMES`] frames in a row with nothing
    /// holding it, as rigid-body engines sleep a resting island: a sleeping frame takes no
    /// substep and moves nothing. A pin, or a body within [`WAKE_DISTANCE`], wakes it, as does
    /// any change of its walls, rest lengths or stiffness. Off by default: the knot generator
    /// settles its knots awake, so the kept knot files stay the generator's.
    pub fn allow_sleep(&mut self, may_sleep: bool) {
        self.may_sleep = may_sleep;
        self.rest_frames = 0;
    }

    /// Whether the cable sleeps: its next frame takes no substep unless a pin or a near body
    /// wakes it.
    pub fn is_asleep(&self) -> bool {
        self.may_sleep && self.rest_frames >= SLEEP_FRAMES
    }

    /// Advances one frame with `pins` kinematic and the kinematic `bodies` moving through the
    /// frame (the tools). Bodies with a non-finite or negative value are ignored.
    pub fn step_frame_among(&mut self, pins: &[Pin], bodies: &[Body]) {
        self.bodies.clear();
        self.bodies.extend(bodies.iter().copied().filter(|b| {
            b.from.is_valid() && b.to.is_valid() && b.friction.is_finite() && b.friction >= 0.0
        }));
        let held = pins.iter().any(|p| p.index < self.x.len());
        if held || self.body_within_wake_distance() {
            self.rest_frames = 0;
        }
        if self.is_asleep() {
            self.sleep_frame();
            return;
        }
        for p in self.pins.iter_mut() {
            *p = None;
        }
        for pin in pins {
            if pin.index < self.x.len() && is_finite(pin.from) && is_finite(pin.to) {
                self.pins[pin.index] = Some((pin.from, pin.to));
            }
        }
        for i in 0..self.x.len() {
            self.w[i] = if self.pins[i].is_some() {
                0.0
            } else {
                self.w_free
            };
        }
        self.substeps_now = self.substeps_for_tension();
        let n_sub = self.substeps_now;
        for k in 0..n_sub {
            let t = (k + 1) as f64 / n_sub as f64;
            self.place_bodies(k as f64 / n_sub as f64, t);
            self.substep(t);
        }
        // A pinned sphere's velocity is that of its path, so it carries on naturally when
        // released.
        let frame = self.params.frame_s();
        for i in 0..self.x.len() {
            if let Some((from, to)) = self.pins[i] {
                self.v[i] = scale(sub(to, from), 1.0 / frame);
            }
        }
        self.time_s += frame;
        self.count_rest_frame(held);
    }

    /// A frame asleep: time passes, nothing moves.
    fn sleep_frame(&mut self) {
        for v in &mut self.v {
            *v = [0.0; 3];
        }
        self.stats.sleeping_frames += 1;
        self.time_s += self.params.frame_s();
    }

    /// Counts a frame in which every sphere moved slower than [`SLEEP_SPEED`] and nothing held
    /// the cable; any other frame starts the count again.
    fn count_rest_frame(&mut self, held: bool) {
        let resting = !held
            && self
                .v
                .iter()
                .all(|v| dot(*v, *v) < SLEEP_SPEED * SLEEP_SPEED);
        self.rest_frames = if self.may_sleep && resting {
            self.rest_frames.saturating_add(1)
        } else {
            0
        };
    }

    /// A body of this frame, where it starts or ends, within [`WAKE_DISTANCE`] of a sphere.
    fn body_within_wake_distance(&self) -> bool {
        let r = self.params.radius;
        self.bodies.iter().any(|b| {
            [b.from, b.to].iter().any(|plate| {
                self.x
                    .iter()
                    .any(|&p| plate.distance(p) - r < WAKE_DISTANCE)
            })
        })
    }

    /// Substeps of the coming frame: the configured number, doubled while the cable pulled
    /// harder than TENSION_SUBSTEP_N in the last substep. A jammed knot pulled tight needs the
    /// shorter step (SIM_NOTES: substeps set by the tension, not the speed); at the configured
    /// step its hard contacts stretched a segment past 2 r, where a strand can pass through.
    fn substeps_for_tension(&self) -> usize {
        let pulled_hard = self.tension.iter().any(|t| t.abs() > TENSION_SUBSTEP_N);
        if pulled_hard {
            2 * self.params.substeps
        } else {
            self.params.substeps
        }
    }

    /// Length of one substep of the current frame, seconds.
    fn substep_h(&self) -> f64 {
        1.0 / (self.params.frame_rate_hz * self.substeps_now as f64)
    }

    fn substep(&mut self, t: f64) {
        let p = &self.params;
        let h = self.substep_h();
        let r = p.radius;
        let max_step = p.max_step_radii * r;
        let damping = (-p.damping * h).exp();
        let g = p.gravity;
        let n = self.x.len();
        self.x0.copy_from_slice(&self.x);
        for i in 0..n {
            if let Some((from, to)) = self.pins[i] {
                self.x[i] = lerp(from, to, t);
                continue;
            }
            let mut v = scale(self.v[i], damping);
            v[2] -= g * h;
            let mut dx = scale(v, h);
            let len = norm(dx);
            if len > max_step {
                dx = scale(dx, max_step / len);
            }
            self.x[i] = add(self.x[i], dx);
        }
        self.find_contact_pairs();
        self.find_body_contacts();
        self.table_push.fill(0.0);
        self.wall_push.fill([0.0; 4]);
        self.pair_push.clear();
        self.pair_push.resize(self.pairs.len(), 0.0);
        for l in self.lambda.iter_mut() {
            *l = 0.0;
        }
        self.load_bodies();
        let iterations = self.params.iterations;
        for _ in 0..iterations {
            self.solve_stretch();
            self.solve_bending();
            self.solve_contacts();
            self.solve_table();
            self.solve_walls();
            self.solve_bodies();
        }
        // Hard contacts in a jammed knot stretch segments locally (long segments are how a
        // strand tunnels): one more direct stretch pass, then contacts again, so friction also
        // sees the sliding the stretch pass causes.
        self.solve_stretch();
        self.solve_contacts();
        self.solve_table();
        self.solve_walls();
        self.solve_bodies();
        // The sleeve's lock-out last: hard contacts and the tools never leave a segment past it.
        self.limit_strain();
        let inv_h = 1.0 / h;
        let max_speed = self.params.max_speed;
        let inv_h2 = inv_h * inv_h;
        for j in 0..n - 1 {
            self.tension[j] = -self.lambda[j] * inv_h2;
        }
        self.update_velocities(inv_h, max_speed);
        self.update_stats();
    }

    /// Velocities from the substep's displacements, each free sphere limited to `max_speed`.
    /// The momentum the limit takes away is given back evenly to the free spheres: internal
    /// forces (stretch, bending, self-contact) conserve momentum, and a limit that clipped
    /// only the jittering spheres of a tight knot gave the cable a net push every substep,
    /// so a knot at rest crept across the table (28-153 mm in 4 s with gravity and friction
    /// off, 0 mm without the limit).
    fn update_velocities(&mut self, inv_h: f64, max_speed: f64) {
        let mut removed = [0.0; 3];
        let mut free = 0usize;
        for i in 0..self.x.len() {
            if self.pins[i].is_none() {
                let v = scale(sub(self.x[i], self.x0[i]), inv_h);
                let speed = norm(v);
                let limited = if speed > max_speed {
                    scale(v, max_speed / speed)
                } else {
                    v
                };
                removed = add(removed, sub(v, limited));
                self.v[i] = limited;
                free += 1;
            }
        }
        if free == 0 || norm(removed) == 0.0 {
            return;
        }
        let share = scale(removed, 1.0 / free as f64);
        for i in 0..self.x.len() {
            if self.pins[i].is_none() {
                self.v[i] = add(self.v[i], share);
            }
        }
    }

    /// Direct XPBD solve of all stretch constraints C_j = |x_{j+1} - x_j| - rest at once:
    /// (J W J^T + alpha~) dlambda = -C - alpha~ lambda is tridiagonal along the chain.
    fn solve_stretch(&mut self) {
        let n = self.x.len();
        let m = n - 1;
        let h = self.substep_h();
        let compliance = 1.0 / (self.params.stretch_ea * h * h);
        for j in 0..m {
            let d = sub(self.x[j + 1], self.x[j]);
            let len = norm(d);
            self.dir[j] = if len > 1e-12 {
                scale(d, 1.0 / len)
            } else {
                [1.0, 0.0, 0.0]
            };
            let c = len - self.rest[j];
            let alpha = self.rest[j] * compliance;
            self.diag[j] = self.w[j] + self.w[j + 1] + alpha;
            self.rhs[j] = -c - alpha * self.lambda[j];
        }
        for j in 0..m.saturating_sub(1) {
            self.off[j] = -self.w[j + 1] * dot(self.dir[j], self.dir[j + 1]);
        }
        // Thomas algorithm (the matrix is symmetric positive definite: alpha > 0).
        self.cprime[0] = self.off[0] / self.diag[0];
        self.rhs[0] /= self.diag[0];
        for j in 1..m {
            let denom = self.diag[j] - self.off[j - 1] * self.cprime[j - 1];
            if j < m - 1 {
                self.cprime[j] = self.off[j] / denom;
            }
            self.rhs[j] = (self.rhs[j] - self.off[j - 1] * self.rhs[j - 1]) / denom;
        }
        for j in (0..m - 1).rev() {
            self.rhs[j] -= self.cprime[j] * self.rhs[j + 1];
        }
        for j in 0..m {
            let dl = self.rhs[j];
            self.lambda[j] += dl;
            let corr = scale(self.dir[j], dl);
            self.x[j] = sub(self.x[j], scale(corr, self.w[j]));
            self.x[j + 1] = add(self.x[j + 1], scale(corr, self.w[j + 1]));
        }
        self.limit_strain();
    }

    /// The hair tie's knitted sleeve locks out at [`MAX_STRETCH`] times its rest length: no
    /// segment stays longer, whatever pulls or pushes it (a sweep each way along the chain).
    /// Without the lock-out a tool's blade lowered into a dense knot pushed two neighbouring
    /// spheres to its two sides until their segment reached 4 r (the blade passes between
    /// spheres at 2 r plus its thickness), and strands then passed through each other.
    fn limit_strain(&mut self) {
        let m = self.x.len() - 1;
        for sweep in 0..2 {
            for k in 0..m {
                let j = if sweep == 0 { k } else { m - 1 - k };
                let d = sub(self.x[j + 1], self.x[j]);
                let max = MAX_STRETCH * self.rest[j];
                let wsum = self.w[j] + self.w[j + 1];
                // Squared first: nearly every segment is inside the lock-out (no square root).
                if dot(d, d) <= max * max || wsum == 0.0 {
                    continue;
                }
                let len = norm(d);
                if len <= max {
                    continue;
                }
                let corr = scale(d, (len - max) / (len * wsum));
                self.x[j] = add(self.x[j], scale(corr, self.w[j]));
                self.x[j + 1] = sub(self.x[j + 1], scale(corr, self.w[j + 1]));
            }
        }
    }

    /// Bending as the vector constraint x_i - (x_{i-1} + x_{i+1}) / 2 = 0 with stiffness
    /// 4 EI / d^3 (the sag of a node over its neighbours' chord is d^2 kappa / 2), Gauss-Seidel:
    /// bending is soft, so the iterative solve is accurate enough.
    fn solve_bending(&mut self) {
        let ei = self.params.bending_ei;
        if ei <= 0.0 {
            return;
        }
        let h = self.substep_h();
        let scale_bend = self.bend_softness / (4.0 * ei * h * h);
        let n = self.x.len();
        // Jacobi: every correction from the same positions, then all applied. A Gauss-Seidel
        // sweep leaves a net push along the chain even where the forces balance (a uniform
        // arc), and that push, larger than what table friction allows per substep, made
        // resting cables creep.
        let corr = &mut self.bend_corr;
        corr.fill([0.0; 3]);
        for i in 1..n - 1 {
            let (wa, wb, wc) = (self.w[i - 1], self.w[i], self.w[i + 1]);
            if wb + wa + wc == 0.0 {
                continue;
            }
            let d = 0.5 * (self.rest[i - 1] + self.rest[i]);
            let alpha = d * d * d * scale_bend;
            let denom = wb + 0.25 * (wa + wc) + alpha;
            let mid = scale(add(self.x[i - 1], self.x[i + 1]), 0.5);
            let dl = scale(sub(self.x[i], mid), -1.0 / denom);
            corr[i] = add(corr[i], scale(dl, wb));
            corr[i - 1] = sub(corr[i - 1], scale(dl, 0.5 * wa));
            corr[i + 1] = sub(corr[i + 1], scale(dl, 0.5 * wc));
        }
        for i in 0..n {
            self.x[i] = add(self.x[i], corr[i]);
        }
    }

    fn cell_coords(&self, p: Point) -> [i64; 3] {
        let cell = 2.0 * self.params.radius * 1.25;
        [
            (p[0] / cell).floor() as i64,
            (p[1] / cell).floor() as i64,
            (p[2] / cell).floor() as i64,
        ]
    }

    fn hash(c: [i64; 3]) -> u32 {
        let h = (c[0].wrapping_mul(73_856_093))
            ^ (c[1].wrapping_mul(19_349_663))
            ^ (c[2].wrapping_mul(83_492_791));
        (h as u64 & ((1 << HASH_BITS) - 1)) as u32
    }

    /// Candidate contact pairs for this substep through a spatial hash (cells 2.5 r wide, so
    /// contacts within the substep's small motion are all found).
    fn find_contact_pairs(&mut self) {
        let n = self.x.len();
        self.bucket_start.fill(0);
        for i in 0..n {
            let xyz = self.cell_coords(self.x[i]);
            self.cell_xyz[i] = xyz;
            let c = Self::hash(xyz);
            self.cell_of[i] = c;
            self.bucket_start[c as usize + 1] += 1;
        }
        for b in 1..self.bucket_start.len() {
            self.bucket_start[b] += self.bucket_start[b - 1];
        }
        // Counting sort into buckets (stable: deterministic order).
        self.bucket_cursor.copy_from_slice(&self.bucket_start);
        for i in 0..n {
            let b = self.cell_of[i] as usize;
            let slot = self.bucket_cursor[b];
            self.bucket_cursor[b] += 1;
            self.sorted[slot as usize] = i as u32;
        }
        self.pairs.clear();
        self.seen.fill(u32::MAX);
        let reach = (2.0 * self.params.radius * 1.25).powi(2);
        for i in 0..n {
            let c = self.cell_xyz[i];
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let b = Self::hash([c[0] + dx, c[1] + dy, c[2] + dz]) as usize;
                        let (s, e) = (self.bucket_start[b], self.bucket_start[b + 1]);
                        for k in s..e {
                            let j = self.sorted[k as usize] as usize;
                            if j < i + MIN_CONTACT_GAP || self.seen[j] == i as u32 {
                                continue;
                            }
                            let d = sub(self.x[j], self.x[i]);
                            if dot(d, d) < reach {
                                self.seen[j] = i as u32;
                                self.pairs.push((i as u32, j as u32));
                            }
                        }
                    }
                }
            }
        }
    }

    /// Hard contacts between the candidate pairs: overlapping spheres are pushed apart along
    /// their centre line, then Coulomb friction removes relative sliding within the cone.
    fn solve_contacts(&mut self) {
        let r2 = 2.0 * self.params.radius;
        let mu = self.params.self_friction;
        let stiction = self.params.stiction_speed * self.substep_h();
        for k in 0..self.pairs.len() {
            let (i, j) = (self.pairs[k].0 as usize, self.pairs[k].1 as usize);
            let (wi, wj) = (self.w[i], self.w[j]);
            let wsum = wi + wj;
            if wsum == 0.0 {
                continue;
            }
            let d = sub(self.x[j], self.x[i]);
            let dist = norm(d);
            // In contact this substep: overlapping now, or pushed apart by an earlier pass and
            // still touching (friction then still acts, with this substep's push as budget).
            if dist >= r2 * (1.0 + 1e-9) && self.pair_push[k] == 0.0 {
                continue;
            }
            if dist >= r2 + CONTACT_SLOP_RADII * self.params.radius {
                continue;
            }
            let nrm = if dist > 1e-12 {
                scale(d, 1.0 / dist)
            } else {
                [0.0, 0.0, 1.0]
            };
            let pen = (r2 - dist).max(0.0);
            self.pair_push[k] += pen;
            self.x[i] = sub(self.x[i], scale(nrm, pen * wi / wsum));
            self.x[j] = add(self.x[j], scale(nrm, pen * wj / wsum));
            // Friction on the relative sliding of this substep.
            let rel = sub(sub(self.x[j], self.x0[j]), sub(self.x[i], self.x0[i]));
            let tangential = sub(rel, scale(nrm, dot(rel, nrm)));
            let tlen = norm(tangential);
            let allowed = mu * self.pair_push[k];
            if tlen > 1e-15 {
                let remove = if tlen <= allowed + stiction {
                    1.0
                } else {
                    allowed / tlen
                };
                let corr = scale(tangential, remove);
                self.x[i] = add(self.x[i], scale(corr, wi / wsum));
                self.x[j] = sub(self.x[j], scale(corr, wj / wsum));
            }
        }
    }

    /// The table: z >= r, pressed into by a sphere as into foam ([`CableParams::foam_stiffness`]:
    /// a blade lowered onto a strand presses it into the pad instead of slicing the chain open
    /// between two spheres), with Coulomb friction on the horizontal motion of this substep.
    /// Friction acts on the whole substep's sliding with the whole substep's normal correction,
    /// in every pass: corrections made after the first pass (once the sphere already sits at
    /// z = r) would otherwise slide frictionless, and resting cables crept.
    fn solve_table(&mut self) {
        let r = self.params.radius;
        let mu = self.params.table_friction;
        let h = self.substep_h();
        let stiction = self.params.stiction_speed * h;
        let foam_alpha = self
            .params
            .foam_stiffness()
            .map_or(0.0, |k| 1.0 / (k * h * h));
        for i in 0..self.x.len() {
            if self.w[i] == 0.0 {
                continue;
            }
            if foam_alpha > 0.0 {
                // XPBD with the foam's compliance, the push so far this substep as lambda.
                let w = self.w[i];
                let lambda = self.table_push[i] / w;
                let c = self.x[i][2] - r;
                if c < 0.0 || lambda > 0.0 {
                    let dl = ((-c - foam_alpha * lambda) / (w + foam_alpha)).max(-lambda);
                    self.table_push[i] += w * dl;
                    self.x[i][2] += w * dl;
                }
            } else if self.x[i][2] < r {
                self.table_push[i] += r - self.x[i][2];
                self.x[i][2] = r;
            }
            let push = self.table_push[i];
            if push == 0.0 || self.x[i][2] > r * (1.0 + 1e-9) {
                continue;
            }
            let dx = self.x[i][0] - self.x0[i][0];
            let dy = self.x[i][1] - self.x0[i][1];
            let slide = dx.hypot(dy);
            // Below the stiction speed a resting sphere sticks (static friction).
            let allowed = mu * push;
            let keep = if slide <= allowed + stiction {
                0.0
            } else {
                (slide - allowed) / slide
            };
            self.x[i][0] = self.x0[i][0] + dx * keep;
            self.x[i][1] = self.x0[i][1] + dy * keep;
        }
    }

    /// The box's walls: each sphere's surface stays inside them, with Coulomb friction on the
    /// substep's sliding in the wall's plane, budgeted by the substep's whole normal correction
    /// in every pass, as on the table. No static friction here: the table's stiction speed is
    /// above what gravity adds in a substep, so it would hang a sphere touching a wall in the
    /// air. Kinematic spheres (in a jaw) go where the jaw takes them.
    fn solve_walls(&mut self) {
        let Some(b) = self.walls else {
            return;
        };
        let r = self.params.radius;
        // (axis, the centre's limit, +1: x[axis] >= limit, -1: x[axis] <= limit)
        let faces = [
            (0, b.x_min + r, 1.0),
            (0, b.x_max - r, -1.0),
            (1, b.y_min + r, 1.0),
            (1, b.y_max - r, -1.0),
        ];
        for i in 0..self.x.len() {
            if self.w[i] == 0.0 {
                continue;
            }
            for (k, &(axis, limit, sign)) in faces.iter().enumerate() {
                let pen = sign * (limit - self.x[i][axis]);
                if pen > 0.0 {
                    self.wall_push[i][k] += pen;
                    self.x[i][axis] = limit;
                }
                let push = self.wall_push[i][k];
                if push == 0.0 || sign * (self.x[i][axis] - limit) > r * 1e-9 {
                    continue;
                }
                let along = 1 - axis;
                let d_along = self.x[i][along] - self.x0[i][along];
                let dz = self.x[i][2] - self.x0[i][2];
                let slide = d_along.hypot(dz);
                let allowed = b.friction * push;
                let keep = if slide <= allowed {
                    0.0
                } else {
                    (slide - allowed) / slide
                };
                self.x[i][along] = self.x0[i][along] + d_along * keep;
                self.x[i][2] = self.x0[i][2] + dz * keep;
            }
        }
    }

    /// Where each body is at the substep's start (`t0`) and end (`t1`), frame fractions.
    fn place_bodies(&mut self, t0: f64, t1: f64) {
        self.body_prev.clear();
        self.body_now.clear();
        // `side` made unit and perpendicular once here, not in every nearest-point query.
        for b in &self.bodies {
            self.body_prev.push(b.from.lerp(&b.to, t0).squared());
            self.body_now.push(b.from.lerp(&b.to, t1).squared());
        }
    }

    /// Candidate sphere-body contacts for this substep: spheres near a body, with a margin of r for the motion within the substep (at most 0.25 r predicted,
    /// plus the corrections). Pinned spheres are exempt: a jaw's grip holds them where they are.
    fn find_body_contacts(&mut self) {
        self.body_pairs.clear();
        let r = self.params.radius;
        for (k, plate) in self.body_now.iter().enumerate() {
            // Near the body's axis segment: its width, thickness and 2 r (a sphere's radius
            // plus the substep's motion).
            let reach = plate.half_width + plate.radius + 2.0 * r;
            let axis = Plate {
                half_width: 0.0,
                ..*plate
            };
            // The axis segment's box grown by the reach: most spheres lie far from a tool, and
            // the box rejects them without the nearest-point search.
            let lo = [0, 1, 2].map(|c| plate.a[c].min(plate.b[c]) - reach);
            let hi = [0, 1, 2].map(|c| plate.a[c].max(plate.b[c]) + reach);
            for i in 0..self.x.len() {
                let p = self.x[i];
                if (0..3).any(|c| p[c] < lo[c] || p[c] > hi[c]) {
                    continue;
                }
                let d = sub(p, axis.closest_squared(p).0);
                if self.w[i] != 0.0 && dot(d, d) < reach * reach {
                    self.body_pairs.push((i as u32, k as u32));
                }
            }
        }
        self.body_push.clear();
        self.body_push.resize(self.body_pairs.len(), 0.0);
        self.body_load.clear();
        self.body_load.resize(self.body_pairs.len(), 0.0);
    }

    /// The tools' pass before any constraint of the substep: what each tool pushes out now comes
    /// from the loads on the cable from outside it (gravity, its motion, the tool's own motion),
    /// and that depth alone is the contact's friction budget for the substep. Taken over every
    /// pass, the budget also counted the depth by which the cable's own stretch pulled a strand
    /// into a tool's edge, and a segment stretched between two spheres on one blade paid for its
    /// own friction: at 400 substeps a frame it stayed at 1.67 r and 12.7 N for seconds with
    /// nothing pulling on the cable but its weight (capstan friction over the edge holds at most
    /// e^(0.6 pi), 6.6 times the tension beyond), and sprang open when the cable came off the
    /// blade, throwing it at the speed limit.
    fn load_bodies(&mut self) {
        self.loading_bodies = true;
        self.solve_bodies();
        self.loading_bodies = false;
    }

    /// The tools: a free sphere inside a body's volume is projected out along the line from the
    /// body's nearest core point, then Coulomb friction removes its sliding relative to that
    /// point of the body (which moves with the tool) within the cone of this substep's push.
    /// Applied in every pass after the table, so a body that drives a sphere sideways is not
    /// undone by the table's static friction: the body is kinematic and always wins.
    fn solve_bodies(&mut self) {
        let r = self.params.radius;
        let stiction = self.params.stiction_speed * self.substep_h();
        for k in 0..self.body_pairs.len() {
            let (i, b) = (self.body_pairs[k].0 as usize, self.body_pairs[k].1 as usize);
            let plate = self.body_now[b];
            let (c, s, u) = plate.closest_squared(self.x[i]);
            let d = sub(self.x[i], c);
            let len = norm(d);
            let reach = plate.radius + r;
            if len >= reach * (1.0 + 1e-9) && self.body_push[k] == 0.0 {
                continue;
            }
            if len >= reach * (1.0 + 1e-6) {
                continue;
            }
            // A centre on the core itself (only after a jump): out the way the sphere came.
            let nrm = if len > 1e-12 {
                scale(d, 1.0 / len)
            } else {
                normalize_or(sub(self.x0[i], c), [0.0, 0.0, 1.0])
            };
            let pen = (reach - len).max(0.0);
            self.body_push[k] += pen;
            if self.loading_bodies {
                self.body_load[k] += pen;
            }
            self.x[i] = add(self.x[i], scale(nrm, pen));
            let moved = sub(plate.at_squared(s, u), self.body_prev[b].at_squared(s, u));
            let rel = sub(sub(self.x[i], self.x0[i]), moved);
            let tangential = sub(rel, scale(nrm, dot(rel, nrm)));
            let tlen = norm(tangential);
            let allowed = self.bodies[b].friction * self.body_load[k];
            if tlen > 1e-15 {
                let remove = if tlen <= allowed + stiction {
                    1.0
                } else {
                    allowed / tlen
                };
                self.x[i] = sub(self.x[i], scale(tangential, remove));
            }
        }
    }

    fn update_stats(&mut self) {
        let r = self.params.radius;
        let mut seg: f64 = 0.0;
        for j in 0..self.x.len() - 1 {
            seg = seg.max(dist(self.x[j], self.x[j + 1]));
        }
        let mut pen: f64 = 0.0;
        for &(i, j) in &self.pairs {
            pen = pen.max(2.0 * r - dist(self.x[i as usize], self.x[j as usize]));
        }
        self.stats.max_segment_radii = self.stats.max_segment_radii.max(seg / r);
        self.stats.max_penetration_radii = self.stats.max_penetration_radii.max(pen / r);
        self.stats.substeps += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(n: usize, z: f64) -> Vec<Point> {
        let p = CableParams::default();
        (0..n).map(|i| [i as f64 * p.spacing(), 0.0, z]).collect()
    }

    #[test]
    fn a_straight_cable_on_the_table_stays_put() {
        let p = CableParams::default();
        let start = straight(p.nodes, p.radius);
        let mut cable = Cable::new(p.clone(), &start).unwrap();
        for _ in 0..60 {
            cable.step_frame(&[]);
        }
        let moved = start
            .iter()
            .zip(cable.positions())
            .map(|(a, b)| dist(*a, *b))
            .fold(0.0, f64::max);
        assert!(moved < 1e-5, "moved {moved} m");
    }

    #[test]
    fn a_dropped_cable_lands_on_the_table() {
        let p = CableParams::default();
        let mut cable = Cable::new(p.clone(), &straight(p.nodes, 0.01)).unwrap();
        for _ in 0..60 {
            cable.step_frame(&[]);
        }
        for x in cable.positions() {
            assert!((x[2] - p.radius).abs() < 1e-4, "z {}", x[2]);
        }
    }

    #[test]
    fn a_bent_cable_straightens_and_keeps_its_length() {
        let p = CableParams::default();
        // A quarter circle of the cable's length.
        let n = p.nodes;
        let radius = p.length() / std::f64::consts::FRAC_PI_2;
        let pts: Vec<Point> = (0..n)
            .map(|i| {
                let a = i as f64 / (n - 1) as f64 * std::f64::consts::FRAC_PI_2;
                [radius * a.cos(), radius * a.sin(), p.radius]
            })
            .collect();
        let mut cable = Cable::new(p.clone(), &pts).unwrap();
        let chord = |c: &Cable| dist(c.positions()[0], c.positions()[n - 1]);
        let before = chord(&cable);
        for _ in 0..120 {
            cable.step_frame(&[]);
        }
        assert!(
            chord(&cable) > before,
            "the elastic cable opens up: {} -> {}",
            before,
            chord(&cable)
        );
        for j in 0..n - 1 {
            let seg = dist(cable.positions()[j], cable.positions()[j + 1]);
            assert!((seg / p.spacing() - 1.0).abs() < 0.02, "segment {j}: {seg}");
        }
    }

    /// A kinked cable floating free (no gravity, no table contact): bending is an internal
    /// force, so however fast the kink springs open under the speed limit, the centre of
    /// mass stays where it was.
    /// Both ends of a straight cable on the table drawn apart at 5 cm/s for half a second,
    /// stretching it by 5 cm, a third of its length; returns the tension at the end and the
    /// longest segment over the rest spacing.
    fn stretched(params: CableParams) -> (f64, f64) {
        let n = params.nodes;
        let pts = straight(n, params.radius);
        let mut cable = Cable::new(params.clone(), &pts).unwrap();
        let step = 0.05 / params.frame_rate_hz;
        let (mut a, mut b) = (pts[0], pts[n - 1]);
        for _ in 0..30 {
            let (a1, b1) = ([a[0] - step, a[1], a[2]], [b[0] + step, b[1], b[2]]);
            let pins = [
                Pin {
                    index: 0,
                    from: a,
                    to: a1,
                },
                Pin {
                    index: n - 1,
                    from: b,
                    to: b1,
                },
            ];
            cable.step_frame(&pins);
            (a, b) = (a1, b1);
        }
        let x = cable.positions();
        let longest = x.windows(2).map(|w| dist(w[0], w[1])).fold(0.0, f64::max);
        (cable.tension(n / 2), longest / params.spacing())
    }

    #[test]
    fn the_cable_stretches_like_a_hair_tie() {
        // 5 cm on 15.75 cm, 32% strain: the tension is EA times the strain (15 N x 0.317 =
        // 4.8 N, tens of percent under a few newtons), within a tenth.
        let p = CableParams::default();
        let strain = 0.05 / p.length();
        let (tension, longest) = stretched(p.clone());
        let expected = p.stretch_ea * strain;
        assert!(
            (tension - expected).abs() < 0.1 * expected,
            "tension {tension:.2} N at {:.0}% strain, {expected:.2} N expected",
            100.0 * strain
        );
        assert!(
            longest < 1.4,
            "segments share the stretch: longest {longest:.2}"
        );
    }

    #[test]
    fn the_speed_limit_keeps_the_centre_of_mass_still() {
        let p = CableParams {
            gravity: 0.0,
            damping: 0.0,
            // Low enough that the springing kink runs into it.
            max_speed: 0.02,
            ..CableParams::default()
        };
        let n = 21;
        let s = p.spacing();
        // A right-angled kink at node 6: the sides are unequal, so the limit clips the
        // spheres on one side more than the other.
        let pts: Vec<Point> = (0..n)
            .map(|i| {
                if i <= 6 {
                    [i as f64 * s, 0.0, 0.05]
                } else {
                    [6.0 * s, (i - 6) as f64 * s, 0.05]
                }
            })
            .collect();
        let centroid = |x: &[Point]| {
            let sum = x.iter().fold([0.0; 3], |a, q| add(a, *q));
            scale(sum, 1.0 / x.len() as f64)
        };
        let mut cable = Cable::new(p, &pts).unwrap();
        let before = centroid(cable.positions());
        for _ in 0..30 {
            cable.step_frame(&[]);
        }
        let moved = dist(before, centroid(cable.positions()));
        assert!(
            moved < 1e-6,
            "the centre of mass moved {:.3} mm",
            moved * 1000.0
        );
    }

    /// A capsule standing `gap` above the cable's first sphere surface, not moving.
    fn probe_above_first_sphere(cable: &Cable, gap: f64) -> Body {
        let r = cable.params().radius;
        let p = cable.positions()[0];
        let plate = Plate {
            a: [p[0], p[1], p[2] + r + gap + 0.001],
            b: [p[0], p[1], p[2] + r + gap + 0.03],
            side: [1.0, 0.0, 0.0],
            half_width: 0.0,
            radius: 0.001,
        };
        Body {
            from: plate,
            to: plate,
            friction: 0.5,
        }
    }

    #[test]
    fn a_resting_cable_sleeps_costs_no_substep_and_wakes_for_a_near_body_or_a_pin() {
        let p = CableParams::default();
        let mut cable = Cable::new(p.clone(), &straight(p.nodes, p.radius)).unwrap();
        cable.allow_sleep(true);
        for _ in 0..60 {
            cable.step_frame(&[]);
        }
        assert!(cable.is_asleep(), "at rest for a second on the table");
        let (before, at) = (cable.stats(), cable.positions().to_vec());
        for _ in 0..30 {
            cable.step_frame(&[]);
        }
        assert_eq!(
            cable.stats().substeps,
            before.substeps,
            "a sleeping frame takes no substep"
        );
        assert_eq!(cable.stats().sleeping_frames, before.sleeping_frames + 30);
        assert_eq!(cable.positions(), &at[..]);

        // A tool far away lets it sleep; one within reach of its surface wakes it.
        let far = probe_above_first_sphere(&cable, 0.05);
        cable.step_frame_among(&[], &[far]);
        assert!(cable.is_asleep());
        let near = probe_above_first_sphere(&cable, 0.002);
        let substeps = cable.stats().substeps;
        cable.step_frame_among(&[], &[near]);
        assert!(!cable.is_asleep());
        assert!(cable.stats().substeps > substeps, "awake, it steps");

        // Asleep again, a grasp (a pin) wakes it.
        for _ in 0..40 {
            cable.step_frame(&[]);
        }
        assert!(cable.is_asleep());
        let end = cable.positions()[0];
        let pin = Pin {
            index: 0,
            from: end,
            to: [end[0] - 0.001, end[1], end[2]],
        };
        cable.step_frame(&[pin]);
        assert!(!cable.is_asleep());
    }

    #[test]
    fn without_leave_to_sleep_a_resting_cable_keeps_stepping() {
        let p = CableParams::default();
        let mut cable = Cable::new(p.clone(), &straight(p.nodes, p.radius)).unwrap();
        for _ in 0..60 {
            cable.step_frame(&[]);
        }
        assert!(!cable.is_asleep());
        assert_eq!(cable.stats().sleeping_frames, 0);
        assert_eq!(cable.stats().substeps, 60 * p.substeps as u64);
    }

    /// The paper's box in small: 20 x 15 cm, foam on rubber.
    fn walls() -> BoxWalls {
        BoxWalls {
            x_min: -0.10,
            x_max: 0.10,
            y_min: -0.075,
            y_max: 0.075,
            friction: 0.8,
        }
    }

    /// A 6.75 cm cable lying along x with its right end 1 cm from the box's right wall, its
    /// left end held and pushed 4 cm right in 2/3 s: the farthest x any sphere centre reached.
    fn push_at_the_wall(walls: Option<BoxWalls>) -> (f64, Cable) {
        let p = CableParams::default();
        let n = 31;
        let start: Vec<Point> = (0..n)
            .map(|i| {
                [
                    0.0975 - 0.01 - (n - 1 - i) as f64 * p.spacing(),
                    0.0,
                    p.radius,
                ]
            })
            .collect();
        let mut cable = Cable::new(p.clone(), &start).unwrap();
        cable.set_walls(walls).unwrap();
        let frames = 40;
        let mut far: f64 = f64::MIN;
        for k in 0..frames + 30 {
            let at = |k: usize| {
                let s = (k.min(frames)) as f64 / frames as f64;
                add(start[0], [0.04 * s, 0.0, 0.0])
            };
            cable.step_frame(&[Pin {
                index: 0,
                from: at(k),
                to: at(k + 1),
            }]);
            far = cable.positions().iter().map(|x| x[0]).fold(far, f64::max);
        }
        (far, cable)
    }

    #[test]
    fn a_cable_pushed_at_a_wall_stays_in_the_box() {
        let b = walls();
        let r = CableParams::default().radius;
        let (far, cable) = push_at_the_wall(Some(b));
        assert!(far <= b.x_max - r + 1e-9, "a sphere reached x {far}");
        for (i, x) in cable.positions().iter().enumerate() {
            assert!(
                x[0] >= b.x_min + r - 1e-9
                    && x[0] <= b.x_max - r + 1e-9
                    && x[1] >= b.y_min + r - 1e-9
                    && x[1] <= b.y_max - r + 1e-9
                    && x[2] >= r - 1e-9,
                "sphere {i} at {x:?} left the box"
            );
        }
        // The push is real: without the walls the same push carries the cable out.
        let (open, _) = push_at_the_wall(None);
        assert!(open > b.x_max, "the open-table push only reached x {open}");
    }

    /// A short cable thrown obliquely at the right wall (held for a frame moving at 0.6 m/s
    /// towards it and 0.3 m/s along it, then let go 0.5 mm from it) on a slippery table: how
    /// far it travels along the wall.
    fn slide_along_the_wall(friction: f64) -> f64 {
        let p = CableParams {
            table_friction: 0.2,
            ..CableParams::default()
        };
        let b = BoxWalls {
            friction,
            ..walls()
        };
        let x = b.x_max - p.radius - 0.0105;
        let start: Vec<Point> = (0..11)
            .map(|i| [x, -0.02 + i as f64 * p.spacing(), p.radius])
            .collect();
        let mut cable = Cable::new(p.clone(), &start).unwrap();
        cable.set_walls(Some(b)).unwrap();
        let throw: Vec<Pin> = start
            .iter()
            .enumerate()
            .map(|(index, &from)| Pin {
                index,
                from,
                to: add(from, [0.01, 0.005, 0.0]),
            })
            .collect();
        cable.step_frame(&throw);
        let mean_y = |c: &Cable| c.positions().iter().map(|s| s[1]).sum::<f64>() / c.len() as f64;
        let released = mean_y(&cable);
        for _ in 0..30 {
            cable.step_frame(&[]);
        }
        mean_y(&cable) - released
    }

    #[test]
    fn the_padded_walls_resist_sliding_along_them() {
        let padded = slide_along_the_wall(0.8);
        let slick = slide_along_the_wall(0.0);
        assert!(
            padded < 0.2 * slick,
            "along the wall: padded {padded} m, frictionless {slick} m"
        );
    }

    #[test]
    fn walls_without_room_are_refused() {
        let p = CableParams::default();
        let mut cable = Cable::new(p.clone(), &straight(8, p.radius)).unwrap();
        for bad in [
            BoxWalls {
                x_max: -0.10,
                ..walls()
            },
            BoxWalls {
                y_min: f64::NAN,
                ..walls()
            },
            BoxWalls {
                friction: -0.1,
                ..walls()
            },
        ] {
            assert!(
                matches!(cable.set_walls(Some(bad)), Err(CableError::BadWalls(_))),
                "{bad:?} accepted"
            );
        }
        assert_eq!(cable.walls(), None);
    }
}
