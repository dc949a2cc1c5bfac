//! The grasp model: what a simulated jaw does to the cable, from geometry and physical
//! parameters only (the jaw's pose and opening, the cable's spheres), never from which policy
//! runs.
//!
//! Geometry: the two jaws hinge at the pivot, `length` behind the tip along the tool's z axis
//! (the approach); they open symmetrically by the jaw angle along the tool's y axis (the
//! closing axis) and are `width` wide along the tool's x axis. At distance `a` from the pivot
//! the gap between them is 2 a tan(angle / 2).
//!
//! - **Closing** (the opening falls through the grip angle, where the jaw tips are one cable
//!   diameter apart): every sphere inside the wedge just before is enclosed. Each run of
//!   consecutive enclosed spheres is a strand; a strand whose axis runs along the closing axis
//!   (steeper than `atan(1 / friction)` out of the jaw faces' plane) is squeezed out, not
//!   pinched. No strand left: a miss. Two strands in a dense place: both are caught.
//! - **Holding**: the enclosed spheres are clamped in the tool frame (a clamped segment, so a
//!   loop cannot slide off a single point). A grip holds until the cable pulls on it harder
//!   than `hold_force`; then it slips (stops following the tool, and the cable creeps out of the
//!   jaws by the stretch of the excess pull), and it lets go once it has slipped `slip_release`.
//! - **Opening**: a strand deep in the jaws stays touching both jaw faces while the gap at its
//!   depth is under the width of the strands side by side there (its diameter alone, two for
//!   two strands); the V of the jaws then locks it by friction when tan(angle / 2) < friction
//!   (a self-locking wedge). Such strands stay caught between the jaws (the paper's wedged
//!   failure) with `wedge_hold_force` each: the cable pulled harder than that (held down
//!   elsewhere, dragged) slides out.
//!
//! Collision: each tool is also three bodies the cable cannot pass through (`collision_plates`):
//! the two blades (plates `length` long, `width` wide, `blade_thickness` thick, opening by the jaw
//! angle about the pivot) and the instrument shaft behind them (a capsule along the approach,
//! `shaft_radius` thick, `shaft_length` long, its end cap reaching the pivot). The spheres a grip
//! holds are pinned, so the bodies leave them alone.

use crate::Point;
use crate::cable::{Cable, Pin, Plate};
use crate::v3::{Mat3, add, dot, normalize_or, rotate, scale, sub, unrotate};

/// A tool tip: position, orientation (columns: tool x, y = closing axis, z = approach, from
/// the wrist towards the tip) and the opening angle between the jaws (radians; <= 0 closed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolPose {
    pub tip: Point,
    pub rot: Mat3,
    pub jaw_angle: f64,
}

impl ToolPose {
    pub fn approach(&self) -> Point {
        self.rot[2]
    }
    pub fn closing(&self) -> Point {
        self.rot[1]
    }
    fn pivot(&self, length: f64) -> Point {
        sub(self.tip, scale(self.rot[2], length))
    }
    fn is_finite(&self) -> bool {
        crate::v3::is_finite(self.tip)
            && self.rot.iter().all(|c| crate::v3::is_finite(*c))
            && self.jaw_angle.is_finite()
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct JawParams {
    /// Pivot to tip, metres (the dVRK large needle driver's jaws are about 9 mm).
    pub length: f64,
    /// Jaw width along the tool x axis, metres.
    pub width: f64,
    /// Jaw-cable friction coefficient.
    pub friction: f64,
    /// Pull the cable can exert on a grip before it slips, N.
    pub hold_force: f64,
    /// Pull a wedged strand withstands, N (each strand wedged adds as much).
    pub wedge_hold_force: f64,
    /// Slip after which a slipping grip has lost the cable, metres.
    pub slip_release: f64,
    /// Thickness of one blade, metres (the closed jaw is twice as thick).
    pub blade_thickness: f64,
    /// Instrument shaft radius, metres (the dVRK's is 8 mm across).
    pub shaft_radius: f64,
    /// How much of the shaft collides, metres: only its last centimetres come near the table.
    pub shaft_length: f64,
    /// Whether the tools are collision bodies for the cable: shafts and blades push it when
    /// they move down, close or sweep, in every pass of the contact solver (the paper's
    /// failure modes A and B come from this). Off only for tests of the grasp rule alone.
    pub collides: bool,
}

impl Default for JawParams {
    /// The dVRK's large needle driver on the paper's hair tie. Where each value comes from:
    ///
    /// | parameter | value | source, reason |
    /// |---|---|---|
    /// | `length`, `width` | 9 mm, 3 mm | estimate of the large needle driver's jaws, about 9 mm long and 3 mm wide (DVRK.md gives no jaw dimensions) |
    /// | `friction` | 0.6 | estimate: the driver's jaws carry serrated carbide inserts that bite into a knitted sleeve; smooth steel on polyester is 0.13 (Shackelford, CRC Materials Handbook), the serration is what holds a needle |
    /// | `hold_force` | 6 N | da Vinci instruments grip with 2.3 N (double fenestrated grasper) to 39.9 N (clip applier), load cell at the tip (J. Endourol. 25(3):523, 2011); 5 N of grip on a soft cord through two faces at 0.6 holds 2 x 0.6 x 5 = 6 N |
    /// | `wedge_hold_force` | 0.3 N per strand | estimate: the jaws opened leave the strand squeezed only by its own rubber core springing back, a fraction of a millimetre over the jaw's 3 mm (E = 1-5 MPa, KNOT_PHYSICS.md sec. 1: about 0.25 N of normal force), through two faces at 0.6 |
    /// | `slip_release` | 3 mm | a grip that has slipped more than the jaw's width has let go |
    /// | `blade_thickness`, `shaft_radius`, `shaft_length` | 1 mm, 4 mm, 5 cm | the instrument: an 8 mm shaft, of which the last centimetres come near the table |
    fn default() -> Self {
        Self {
            length: 0.009,
            width: 0.003,
            friction: 0.6,
            hold_force: 6.0,
            wedge_hold_force: 0.3,
            slip_release: 0.003,
            blade_thickness: 0.001,
            shaft_radius: 0.004,
            shaft_length: 0.05,
            collides: true,
        }
    }
}

/// What happened to a jaw in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JawEvent {
    None,
    /// Closed on `strands` strands of cable.
    Grasped {
        strands: usize,
    },
    /// Closed on nothing (off the cable, or along it).
    Missed,
    /// Opened and let go.
    Released,
    /// Opened, but a strand stayed caught between the jaws.
    Wedged,
    /// The cable slipped out of a closed or wedged grip.
    Slipped,
}

#[derive(Debug, Clone, PartialEq)]
struct Grip {
    /// Clamped spheres and their positions in the tool frame, relative to the tip.
    members: Vec<(usize, Point)>,
    strands: usize,
    wedged: bool,
    /// How far the grip has slipped behind the tool, table frame.
    slip: Point,
    /// How far the cable has crept out of the jaws under a pull past the grip's limit, metres.
    crept: f64,
}

/// One simulated jaw and what it holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Jaw {
    params: JawParams,
    grip: Option<Grip>,
    last_angle: Option<f64>,
}

impl Jaw {
    pub fn new(params: JawParams) -> Self {
        Self {
            params,
            grip: None,
            last_angle: None,
        }
    }

    pub fn params(&self) -> &JawParams {
        &self.params
    }

    /// The sphere the jaw holds nearest its centre line, if it holds any.
    pub fn held_node(&self) -> Option<usize> {
        self.grip.as_ref().map(|g| g.members[g.members.len() / 2].0)
    }

    /// Every sphere the jaw holds, in the cable's order.
    pub fn held_spheres(&self) -> Vec<usize> {
        let mut held: Vec<usize> = self
            .grip
            .as_ref()
            .map_or(Vec::new(), |g| g.members.iter().map(|m| m.0).collect());
        held.sort_unstable();
        held
    }

    pub fn held_strands(&self) -> usize {
        self.grip.as_ref().map_or(0, |g| g.strands)
    }

    pub fn is_wedged(&self) -> bool {
        self.grip.as_ref().is_some_and(|g| g.wedged)
    }

    /// The tool at `pose` as collision bodies: the two blades, then the shaft. A blade's inner
    /// face runs from the pivot along the jaw opened by half the jaw angle (closed past zero is
    /// still closed: the faces meet on the axis); the shaft's end cap reaches the pivot.
    pub fn collision_plates(&self, pose: &ToolPose) -> [Plate; 3] {
        let p = &self.params;
        let rho = 0.5 * p.blade_thickness;
        let half = 0.5 * pose.jaw_angle.clamp(0.0, std::f64::consts::PI);
        let (sin, cos) = half.sin_cos();
        let (x, y, z) = (pose.rot[0], pose.rot[1], pose.rot[2]);
        let pivot = pose.pivot(p.length);
        let blade = |k: f64| {
            let along = add(scale(z, cos), scale(y, k * sin));
            let outward = sub(scale(y, k * cos), scale(z, sin));
            let a = add(pivot, scale(outward, rho));
            Plate {
                a,
                b: add(a, scale(along, (p.length - rho).max(0.0))),
                side: x,
                half_width: (0.5 * p.width - rho).max(0.0),
                radius: rho,
            }
        };
        let shaft_end = sub(pivot, scale(z, p.shaft_radius));
        [
            blade(1.0),
            blade(-1.0),
            Plate {
                a: shaft_end,
                b: sub(shaft_end, scale(z, p.shaft_length)),
                side: x,
                half_width: 0.0,
                radius: p.shaft_radius,
            },
        ]
    }

    /// Spheres that may be missing inside one strand: only colliding jaws push a sphere or two
    /// of an enclosed strand out of the wedge.
    fn strand_gap(&self) -> usize {
        if self.params.collides { STRAND_GAP } else { 0 }
    }

    /// The opening at which the jaw tips are one cable diameter apart.
    fn grip_angle(&self, radius: f64) -> f64 {
        2.0 * (radius / self.params.length).atan()
    }

    /// Updates the jaw for a frame in which the tool moves from `before` to `after`, and adds
    /// the pins of whatever it holds to `pins`. A non-finite pose is ignored (the jaw keeps
    /// what it holds where it is).
    pub fn update(
        &mut self,
        before: &ToolPose,
        after: &ToolPose,
        cable: &Cable,
        pins: &mut Vec<Pin>,
    ) -> JawEvent {
        if !before.is_finite() || !after.is_finite() {
            self.pin_in_place(cable, pins);
            return JawEvent::None;
        }
        let r = cable.params().radius;
        let grip_angle = self.grip_angle(r);
        let was_open = self.last_angle.unwrap_or(before.jaw_angle) > grip_angle;
        let now_open = after.jaw_angle > grip_angle;
        self.last_angle = Some(after.jaw_angle);
        let mut event = JawEvent::None;
        if was_open && !now_open && self.grip.as_ref().is_none_or(|g| g.wedged) {
            // Closing again on a wedged strand grasps afresh.
            self.grip = None;
            event = self.close(before, cable);
        } else if !was_open && now_open && self.grip.as_ref().is_some_and(|g| !g.wedged) {
            event = self.open(after, cable);
        }
        if self.slipped_out(before, after, cable) {
            self.grip = None;
            event = JawEvent::Slipped;
        }
        if let Some(grip) = &self.grip {
            for &(i, local) in &grip.members {
                let from = add(add(before.tip, rotate(&before.rot, local)), grip.slip);
                let to = add(add(after.tip, rotate(&after.rot, local)), grip.slip);
                pins.push(Pin {
                    index: i,
                    from: lift(from, r),
                    to: lift(to, r),
                });
            }
        }
        event
    }

    /// Lets go of everything (a reset of the world).
    pub fn release(&mut self) {
        self.grip = None;
    }

    fn pin_in_place(&self, cable: &Cable, pins: &mut Vec<Pin>) {
        if let Some(grip) = &self.grip {
            for &(i, _) in &grip.members {
                let p = cable.positions()[i];
                pins.push(Pin {
                    index: i,
                    from: p,
                    to: p,
                });
            }
        }
    }

    /// The jaws close: enclose what lies in the wedge they had open.
    fn close(&mut self, pose: &ToolPose, cable: &Cable) -> JawEvent {
        let x = cable.positions();
        let r = cable.params().radius;
        let p = &self.params;
        let pivot = pose.pivot(p.length);
        let half_open = (pose.jaw_angle.max(self.grip_angle(r)) / 2.0).tan();
        let inside: Vec<usize> = (0..x.len())
            .filter(|&i| {
                let l = unrotate(&pose.rot, sub(x[i], pivot));
                let a = l[2];
                a >= 0.0
                    && a <= p.length + 0.5 * r
                    && l[1].abs() <= a * half_open
                    && l[0].abs() <= 0.5 * p.width + r
            })
            .collect();
        // Runs of consecutive spheres are strands; squeezed-out strands do not count.
        let max_out_of_plane = (1.0 / p.friction).atan();
        let mut members = Vec::new();
        let mut strands = 0;
        for run in runs(&inside, self.strand_gap()) {
            let (first, last) = (run[0], run[run.len() - 1]);
            let lo = first.saturating_sub(1);
            let hi = (last + 1).min(x.len() - 1);
            let axis = normalize_or(sub(x[hi], x[lo]), [1.0, 0.0, 0.0]);
            let out_of_plane = dot(axis, pose.closing()).abs().clamp(0.0, 1.0).asin();
            if out_of_plane > max_out_of_plane {
                continue;
            }
            strands += 1;
            for &i in run {
                members.push((i, unrotate(&pose.rot, sub(x[i], pose.tip))));
            }
        }
        if strands == 0 {
            return JawEvent::Missed;
        }
        self.grip = Some(Grip {
            members,
            strands,
            wedged: false,
            slip: [0.0; 3],
            crept: 0.0,
        });
        JawEvent::Grasped { strands }
    }

    /// The jaws open: strands deep enough stay wedged if the V locks them. A strand needs the
    /// gap at its depth to reach the width of everything lying beside it across the gap: one
    /// diameter alone, two for two strands side by side (the jaws closed across two strands of
    /// a dense knot squeeze them together), so two strands stay caught twice as deep.
    fn open(&mut self, pose: &ToolPose, cable: &Cable) -> JawEvent {
        let r = cable.params().radius;
        let p = &self.params;
        let half = (pose.jaw_angle / 2.0).max(0.0).tan();
        let locking = half < p.friction;
        let Some(grip) = self.grip.take() else {
            return JawEvent::None;
        };
        let x = cable.positions();
        let pivot = pose.pivot(p.length);
        let local = |i: usize| unrotate(&pose.rot, sub(x[i], pivot));
        let strands = runs(
            &grip.members.iter().map(|m| m.0).collect::<Vec<_>>(),
            self.strand_gap(),
        )
        .into_iter()
        .map(|run| run.to_vec())
        .collect::<Vec<_>>();
        let stuck: Vec<(usize, Point)> = grip
            .members
            .iter()
            .copied()
            .filter(|&(i, _)| {
                locking && local(i)[2] * half < side_by_side(i, &strands, &local, r) * r
            })
            .collect();
        if stuck.is_empty() {
            return JawEvent::Released;
        }
        self.grip = Some(Grip {
            strands: runs(
                &stuck.iter().map(|m| m.0).collect::<Vec<_>>(),
                self.strand_gap(),
            )
            .len(),
            members: stuck,
            wedged: true,
            slip: grip.slip,
            crept: grip.crept,
        });
        JawEvent::Wedged
    }

    /// Accumulates slip while the cable pulls harder than the grip withstands; true once the
    /// grip has lost the cable. The grip stays where it was while the tool moves on, and the
    /// cable also creeps out of the jaws by the stretch that the excess pull puts into the
    /// segment leaving them (the jaws hold `hold_force`, the cable beyond pulls harder): a
    /// tool standing still is pulled out of as surely as one that moves away.
    fn slipped_out(&mut self, before: &ToolPose, after: &ToolPose, cable: &Cable) -> bool {
        let Some(grip) = self.grip.as_mut() else {
            return false;
        };
        let limit = if grip.wedged {
            self.params.wedge_hold_force * grip.strands as f64
        } else {
            self.params.hold_force
        };
        let (pull, segment) = boundary_tension(&grip.members, cable);
        if pull <= limit {
            return false;
        }
        if grip.wedged {
            return true;
        }
        grip.slip = sub(grip.slip, sub(after.tip, before.tip));
        grip.crept += cable.rest_length(segment) * (pull - limit) / cable.params().stretch_ea;
        crate::v3::norm(grip.slip) + grip.crept > self.params.slip_release
    }
}

/// The largest tension in the segments joining clamped spheres to free ones, and that segment.
fn boundary_tension(members: &[(usize, Point)], cable: &Cable) -> (f64, usize) {
    let held = |i: usize| members.iter().any(|m| m.0 == i);
    let mut worst = (0.0, 0);
    for &(i, _) in members {
        if i > 0 && !held(i - 1) && cable.tension(i - 1) > worst.0 {
            worst = (cable.tension(i - 1), i - 1);
        }
        if i + 1 < cable.len() && !held(i + 1) && cable.tension(i) > worst.0 {
            worst = (cable.tension(i), i);
        }
    }
    worst
}

/// How many strands lie across the gap at sphere `i`'s depth: its own, and every other strand
/// with a sphere within a diameter of that depth (tool frame from the pivot, `local`).
fn side_by_side(i: usize, strands: &[Vec<usize>], local: &dyn Fn(usize) -> Point, r: f64) -> f64 {
    let depth = local(i)[2];
    strands
        .iter()
        .filter(|s| s.contains(&i) || s.iter().any(|&j| (local(j)[2] - depth).abs() < 2.0 * r))
        .count() as f64
}

/// Most spheres missing between two enclosed ones of the same strand: a strand bulging out of
/// the wedge by a sphere or two (pushed by the jaws) is still one strand, while another strand
/// looping back through the jaws needs far more cable than that.
const STRAND_GAP: usize = 2;

/// Splits sorted indices into strands: runs of consecutive values, up to `gap` missing.
fn runs(indices: &[usize], gap: usize) -> Vec<&[usize]> {
    let mut out = Vec::new();
    let mut start = 0;
    for k in 1..=indices.len() {
        if k == indices.len() || indices[k] > indices[k - 1] + 1 + gap {
            if k > start {
                out.push(&indices[start..k]);
            }
            start = k;
        }
    }
    out
}

/// A held sphere never goes below the table.
fn lift(p: Point, r: f64) -> Point {
    [p[0], p[1], p[2].max(r)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cable::CableParams;
    use crate::v3::cross;

    /// The stack's grasp orientation: tool z tilted `tilt` from straight down, leaning towards
    /// azimuth `lean`, jaws closing along the table direction `theta`.
    fn pose(tip: Point, theta: f64, jaw_deg: f64) -> ToolPose {
        let (tilt, lean) = (30f64.to_radians(), 0.0f64);
        let z = [
            tilt.sin() * lean.cos(),
            tilt.sin() * lean.sin(),
            -tilt.cos(),
        ];
        let c = [theta.cos(), theta.sin(), 0.0];
        let y = normalize_or(
            sub(c, scale([0.0, 0.0, 1.0], dot(c, z) / z[2])),
            [0.0, 1.0, 0.0],
        );
        let x = cross(y, z);
        ToolPose {
            tip,
            rot: [x, y, z],
            jaw_angle: jaw_deg.to_radians(),
        }
    }

    /// The tool a frame later, dragged sideways and up (0.5 mm along y, 0.2 mm up).
    fn dragged(tool: &ToolPose) -> ToolPose {
        ToolPose {
            tip: add(tool.tip, [0.0, 0.0005, 0.0002]),
            ..*tool
        }
    }

    fn straight_cable() -> Cable {
        let p = CableParams::default();
        let n = 41;
        let pts: Vec<Point> = (0..n)
            .map(|i| [(i as f64 - 20.0) * p.spacing(), 0.0, p.radius])
            .collect();
        Cable::new(p, &pts).unwrap()
    }

    /// Closes the jaw from 60 degrees to -20 at `tip`, then returns the last event.
    fn close_at(jaw: &mut Jaw, cable: &Cable, tip: Point, theta: f64) -> JawEvent {
        let mut pins = Vec::new();
        let open = pose(tip, theta, 60.0);
        jaw.update(&open, &open, cable, &mut pins);
        let shut = pose(tip, theta, -20.0);
        jaw.update(&open, &shut, cable, &mut pins)
    }

    const ACROSS: f64 = std::f64::consts::FRAC_PI_2;

    #[test]
    fn closing_across_the_cable_holds_it() {
        let cable = straight_cable();
        let mut jaw = Jaw::new(JawParams::default());
        // Jaws close along y, across the cable that runs along x; tip 2 mm above the table.
        assert_eq!(
            close_at(&mut jaw, &cable, [0.0, 0.0, 0.002], ACROSS),
            JawEvent::Grasped { strands: 1 }
        );
        let held = jaw.held_node().unwrap();
        assert!((18..=22).contains(&held), "held {held}");
        // Lifting carries the held spheres with the tool.
        let mut pins = Vec::new();
        let a = pose([0.0, 0.0, 0.002], ACROSS, -20.0);
        let b = pose([0.0, 0.0, 0.012], ACROSS, -20.0);
        jaw.update(&a, &b, &cable, &mut pins);
        assert!(
            !pins.is_empty()
                && pins
                    .iter()
                    .all(|p| (p.to[2] - p.from[2] - 0.01).abs() < 1e-9)
        );
    }

    #[test]
    fn closing_off_the_cable_or_along_it_misses() {
        let cable = straight_cable();
        let mut jaw = Jaw::new(JawParams::default());
        assert_eq!(
            close_at(&mut jaw, &cable, [0.0, 0.008, 0.002], ACROSS),
            JawEvent::Missed
        );
        let mut jaw = Jaw::new(JawParams::default());
        assert_eq!(
            close_at(&mut jaw, &cable, [0.0, 0.0, 0.002], 0.0),
            JawEvent::Missed,
            "jaws closing along the cable squeeze it out"
        );
        assert_eq!(jaw.held_node(), None);
    }

    #[test]
    fn two_strands_close_together_are_both_caught() {
        let p = CableParams::default();
        // A hairpin: two parallel strands 5.2 mm apart (y = +-2.6 mm), joined far away.
        let mut pts: Vec<Point> = (0..30)
            .map(|i| [0.03 - i as f64 * p.spacing(), 0.0026, p.radius])
            .collect();
        let turn: Vec<Point> = (1..8)
            .map(|k| {
                let a = std::f64::consts::PI * k as f64 / 8.0;
                [
                    0.03 - 29.0 * p.spacing() - 0.0026 * a.sin(),
                    0.0026 * a.cos(),
                    p.radius,
                ]
            })
            .collect();
        pts.extend(turn);
        pts.extend(
            (0..30)
                .rev()
                .map(|i| [0.03 - i as f64 * p.spacing(), -0.0026, p.radius]),
        );
        let cable = Cable::new(p, &pts).unwrap();
        let mut jaw = Jaw::new(JawParams::default());
        assert_eq!(
            close_at(&mut jaw, &cable, [0.0, 0.0, 0.002], ACROSS),
            JawEvent::Grasped { strands: 2 }
        );
    }

    #[test]
    fn a_strand_deep_in_the_jaws_stays_wedged_until_pulled_out() {
        let mut cable = straight_cable();
        let mut jaw = Jaw::new(JawParams::default());
        // The tool pushed down so the cable sits 3 mm from the pivot (tip below the table is
        // geometry only: this test steps the cable without the tool's collision bodies).
        let tip = [0.0, 0.0, 0.0025 - 0.006 * 30f64.to_radians().cos()];
        assert!(matches!(
            close_at(&mut jaw, &cable, tip, ACROSS),
            JawEvent::Grasped { .. }
        ));
        let mut pins = Vec::new();
        let shut = pose(tip, ACROSS, -20.0);
        let open = pose(tip, ACROSS, 60.0);
        assert_eq!(
            jaw.update(&shut, &open, &cable, &mut pins),
            JawEvent::Wedged
        );
        assert!(jaw.is_wedged());
        // A strand near the tips is released instead.
        let mut jaw2 = Jaw::new(JawParams::default());
        assert!(matches!(
            close_at(&mut jaw2, &cable, [0.0, 0.0, 0.002], ACROSS),
            JawEvent::Grasped { .. }
        ));
        let (s2, o2) = (
            pose([0.0, 0.0, 0.002], ACROSS, -20.0),
            pose([0.0, 0.0, 0.002], ACROSS, 60.0),
        );
        assert_eq!(
            jaw2.update(&s2, &o2, &cable, &mut Vec::new()),
            JawEvent::Released
        );
        // The wedged strand comes out once the cable pulls harder than the wedge holds: pin the
        // cable's end and drag the tool away.
        let mut event = JawEvent::None;
        let mut tool = open;
        for _ in 0..120 {
            let next = dragged(&tool);
            pins.clear();
            event = jaw.update(&tool, &next, &cable, &mut pins);
            let end = cable.positions()[0];
            pins.push(Pin {
                index: 0,
                from: end,
                to: end,
            });
            cable.step_frame(&pins);
            tool = next;
            if event == JawEvent::Slipped {
                break;
            }
        }
        assert_eq!(event, JawEvent::Slipped);
        assert!(!jaw.is_wedged());
    }

    /// A limp cable (no bending stiffness, so it rests as laid) doubled back on itself: two
    /// straight strands touching side by side at y = +-r over x = -3.5..3 cm, joined by a half
    /// turn far from the tool, as strands lie in a dense knot.
    fn two_strands_side_by_side() -> Cable {
        let p = CableParams {
            bending_ei: 0.0,
            ..CableParams::default()
        };
        let (r, legs) = (p.radius, 30);
        let leg = |y: f64| -> Vec<Point> {
            (0..legs)
                .map(|i| [0.03 - i as f64 * p.spacing(), y, r])
                .collect()
        };
        let mut pts = leg(-r);
        let x_turn = 0.03 - (legs - 1) as f64 * p.spacing();
        // A half turn of radius r round the legs' far ends: 3 points, about one spacing apart.
        pts.extend((1..4).map(|k| {
            let a = std::f64::consts::PI * k as f64 / 4.0;
            [x_turn - r * a.sin(), -r * a.cos(), r]
        }));
        pts.extend(leg(r).into_iter().rev());
        Cable::new(p, &pts).unwrap()
    }

    /// The pull on a grip: the tension of the segments from its spheres to free ones.
    fn pull_on(jaw: &Jaw, cable: &Cable) -> f64 {
        let held = jaw.held_spheres();
        let members: Vec<(usize, Point)> = held.iter().map(|&i| (i, [0.0; 3])).collect();
        boundary_tension(&members, cable).0
    }

    #[test]
    fn closed_jaws_across_two_strands_wedge_and_hold_below_the_wedge_force() {
        let mut cable = two_strands_side_by_side();
        let mut jaw = Jaw::new(JawParams::default());
        // Closed between the two strands, at the stack's grasp height (tip 2 mm up).
        let tip = [0.0, 0.0, 0.002];
        assert_eq!(
            close_at(&mut jaw, &cable, tip, ACROSS),
            JawEvent::Grasped { strands: 2 }
        );
        // Opened as the stack opens (60 degrees): a strand alone would come free at this
        // depth (the gap exceeds one diameter); side by side they need two, and stay caught.
        let (shut, open) = (pose(tip, ACROSS, -20.0), pose(tip, ACROSS, 60.0));
        let mut pins = Vec::new();
        assert_eq!(
            jaw.update(&shut, &open, &cable, &mut pins),
            JawEvent::Wedged
        );
        assert_eq!(jaw.held_strands(), 2, "both strands are wedged");
        let wedge_force = 2.0 * JawParams::default().wedge_hold_force;
        // Lifted by a centimetre, the tool carries the cable: it pulls on the wedge with less
        // than the wedge force, and the wedge holds.
        let mut tool = open;
        let mut worst_pull: f64 = 0.0;
        for _ in 0..30 {
            let next = ToolPose {
                tip: add(tool.tip, [0.0, 0.0, 0.01 / 30.0]),
                ..tool
            };
            pins.clear();
            let event = jaw.update(&tool, &next, &cable, &mut pins);
            assert_ne!(
                event,
                JawEvent::Slipped,
                "a light pull does not free the wedge"
            );
            cable.step_frame(&pins);
            worst_pull = worst_pull.max(pull_on(&jaw, &cable));
            tool = next;
        }
        assert!(jaw.is_wedged(), "still wedged after the lift");
        assert!(
            worst_pull < wedge_force,
            "the lift pulled with less than the wedge force ({worst_pull:.3} N)"
        );
        let held = jaw.held_spheres();
        assert!(
            cable.positions()[held[0]][2] > 0.008,
            "the wedged strands went up with the tool"
        );
        // Dragged away with the cable's ends held down: the pull passes the wedge force and the
        // strands come out.
        let n = cable.len();
        let ends = [cable.positions()[0], cable.positions()[n - 1]];
        let mut freed = false;
        for _ in 0..240 {
            let next = dragged(&tool);
            pins.clear();
            let pull = pull_on(&jaw, &cable);
            let event = jaw.update(&tool, &next, &cable, &mut pins);
            if event == JawEvent::Slipped {
                assert!(
                    pull > wedge_force,
                    "freed only by a pull past the wedge force ({pull:.3} N)"
                );
                freed = true;
                break;
            }
            for (index, end) in [(0, ends[0]), (n - 1, ends[1])] {
                pins.push(Pin {
                    index,
                    from: end,
                    to: end,
                });
            }
            cable.step_frame(&pins);
            tool = next;
        }
        assert!(freed && !jaw.is_wedged(), "a hard pull frees the wedge");
    }

    /// Holds the middle of a straight cable with a tool standing still while one end is drawn
    /// away at 2 cm/s until the cable pulls `target_n`, then held there; says whether the grip
    /// let go within two seconds.
    fn pulled_out_of_a_still_tool(target_n: f64) -> bool {
        let mut cable = straight_cable();
        let mut jaw = Jaw::new(JawParams::default());
        let tip = [0.0, 0.0, 0.002];
        assert!(matches!(
            close_at(&mut jaw, &cable, tip, ACROSS),
            JawEvent::Grasped { .. }
        ));
        let still = pose(tip, ACROSS, -20.0);
        let n = cable.len();
        let mut end = cable.positions()[n - 1];
        let mut pins = Vec::new();
        for _ in 0..120 {
            pins.clear();
            if jaw.update(&still, &still, &cable, &mut pins) == JawEvent::Slipped {
                return true;
            }
            let from = end;
            if cable.tension(n - 2) < target_n {
                end[0] += 0.02 / 60.0;
            }
            pins.push(Pin {
                index: n - 1,
                from,
                to: end,
            });
            cable.step_frame(&pins);
        }
        false
    }

    #[test]
    fn a_still_grip_pulled_past_its_hold_force_lets_go_and_below_it_holds() {
        let hold = JawParams::default().hold_force;
        assert!(
            pulled_out_of_a_still_tool(1.5 * hold),
            "pulled out at 1.5x the hold force"
        );
        assert!(
            !pulled_out_of_a_still_tool(0.5 * hold),
            "held at half the hold force"
        );
    }

    #[test]
    fn a_strand_bulging_out_of_the_wedge_by_a_sphere_or_two_is_one_strand() {
        // Spheres 3-4 and 6-7 (5 pushed out by the jaws) are one strand; 20-21 another.
        assert_eq!(runs(&[3, 4, 6, 7, 20, 21], STRAND_GAP).len(), 2);
        assert_eq!(
            runs(&[3, 4, 6, 7], 0).len(),
            2,
            "without collisions a gap splits"
        );
        assert_eq!(
            runs(&[3, 4, 7, 8], STRAND_GAP).len(),
            1,
            "two missing still one strand"
        );
        assert_eq!(
            runs(&[3, 4, 8, 9], STRAND_GAP).len(),
            2,
            "three missing: another strand"
        );
    }

    #[test]
    fn a_non_finite_pose_changes_nothing() {
        let cable = straight_cable();
        let mut jaw = Jaw::new(JawParams::default());
        close_at(&mut jaw, &cable, [0.0, 0.0, 0.002], ACROSS);
        let mut bad = pose([0.0, 0.0, 0.002], ACROSS, -20.0);
        bad.tip[0] = f64::NAN;
        let mut pins = Vec::new();
        assert_eq!(jaw.update(&bad, &bad, &cable, &mut pins), JawEvent::None);
        assert!(jaw.held_node().is_some());
        assert!(pins.iter().all(|p| p.from == p.to));
    }
}
