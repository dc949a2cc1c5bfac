//! The tools are collision bodies: jaws and shafts push the cable instead of passing through
//! it, through `World::step` (the same path the world process and the lock-step take).

use sim::Point;
use sim::cable::{Cable, CableParams};
use sim::grasp::{JawEvent, JawParams, ToolPose};
use sim::v3::{Mat3, dist};
use sim::world::World;

fn straight_cable(x0: f64, n: usize) -> Cable {
    let p = CableParams::default();
    let pts: Vec<Point> = (0..n)
        .map(|i| [x0 + i as f64 * p.spacing(), 0.0, p.radius])
        .collect();
    Cable::new(p, &pts).unwrap()
}

/// Tool pointing straight down, jaws closing along the table's y, blades 3 mm wide along x.
const DOWN: Mat3 = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
/// Tool lying along the table, tip towards -x (the shaft behind it along +x).
const LYING: Mat3 = [[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]];

/// The deepest a sphere sits inside any of the tool's bodies, metres (negative: all outside).
fn deepest(world: &World, tool: &ToolPose) -> f64 {
    let r = world.cable().params().radius;
    let plates = world.jaw(0).collision_plates(tool);
    world
        .positions()
        .iter()
        .map(|x| {
            plates
                .iter()
                .map(|p| r - p.distance(*x))
                .fold(f64::MIN, f64::max)
        })
        .fold(f64::MIN, f64::max)
}

#[test]
fn a_descending_jaw_displaces_the_cable_instead_of_passing_through_it() {
    let p = CableParams::default();
    let mut world = World::new(straight_cable(-0.05, 45), colliding(), 1);
    // A closed jaw (2 mm thick along y) centred 2 mm to the side of the cable's axis, so its
    // thickness covers y 1..3 mm of the cable's -2.5..2.5 mm; lowered at 2 cm/s from 2 cm to
    // its tip 0.5 mm above the table.
    let at = |z: f64| ToolPose {
        tip: [0.0, 0.002, z],
        rot: DOWN,
        jaw_angle: (-20f64).to_radians(),
    };
    let (top, bottom, frames) = (0.02, 0.0005, 60);
    for f in 0..=frames {
        let z = top + (bottom - top) * f as f64 / frames as f64;
        let events = world.step([Some(at(z)), None]);
        assert_eq!(events[0], JawEvent::None, "a closed jaw grasps nothing");
    }
    for _ in 0..30 {
        world.step([Some(at(bottom)), None]);
    }
    let tool = at(bottom);
    let inside = deepest(&world, &tool);
    assert!(
        inside < 0.02 * p.radius,
        "every sphere ends outside the jaw (deepest {:.3} mm in)",
        inside * 1e3
    );
    // Pressed into the foam pad below the jaw (measured: 3.4-4.1 mm down, not aside; the pad
    // holds it by friction), not tunnelled: no sphere near the jaw ended past the jaw's near
    // face at y = 1 mm.
    let near: Vec<Point> = world
        .positions()
        .iter()
        .copied()
        .filter(|x| x[0].abs() < 0.003)
        .collect();
    assert!(!near.is_empty());
    for x in &near {
        assert!(x[1] < 0.001, "sphere at y {:.2} mm: tunnelled", x[1] * 1e3);
        assert!(x[2] < 2.0 * p.radius, "the cable stays on the table");
    }
    // Displaced by most of the 1.5 mm overlap (the jaw's face at y = 1 mm, the cable's side at
    // 2.5 mm), aside or down.
    let shift = near
        .iter()
        .map(|x| x[1].hypot(x[2] - p.radius))
        .fold(f64::MAX, f64::min);
    assert!(
        shift > 0.0014,
        "the cable under the jaw displaced by {:.2} mm at least",
        shift * 1e3
    );
}

#[test]
fn a_sweeping_shaft_pushes_a_free_cable_along() {
    let p = CableParams::default();
    // The cable's left end at x = -7 cm; the tool lies along x, tip at -8.5 cm, so the blades
    // stay off the cable and only the shaft (x from -7.6 cm on, axis 4 mm above the table)
    // lies along the cable's first 5 cm.
    let mut world = World::new(straight_cable(-0.07, 71), colliding(), 1);
    let at = |y: f64| ToolPose {
        tip: [-0.085, y, 0.004],
        rot: LYING,
        jaw_angle: (-20f64).to_radians(),
    };
    // Swept from 1 cm on the +y side to 2 cm on the -y side at 2 cm/s.
    let (from, to, frames) = (0.01, -0.02, 90);
    for f in 0..=frames {
        let y = from + (to - from) * f as f64 / frames as f64;
        world.step([Some(at(y)), None]);
    }
    let start = straight_cable(-0.07, 71);
    let tool = at(to);
    assert!(
        deepest(&world, &tool) < 0.02 * p.radius,
        "no sphere left inside the shaft"
    );
    // The spheres the shaft lay over (the first 4 cm of cable) are carried to its far side:
    // the shaft's -y surface (at -2.4 cm) plus a cable radius.
    for x in &world.positions()[..18] {
        assert!(
            x[1] < -0.02,
            "sphere at x {:.1} mm left at y {:.1} mm, not pushed along",
            x[0] * 1e3,
            x[1] * 1e3
        );
    }
    // The far end, which the shaft never reached, was dragged after by the chain less than the
    // swept part moved: the cable was pushed, not teleported.
    let far = world.positions()[70];
    assert!(dist(far, start.positions()[70]) < 0.02);
}

#[test]
fn a_jaw_lowered_open_around_the_cable_grasps_and_lifts_it() {
    let mut world = World::new(straight_cable(-0.05, 45), colliding(), 1);
    let pose = |z: f64, jaw_deg: f64| ToolPose {
        tip: [0.0, 0.0, z],
        rot: DOWN,
        jaw_angle: jaw_deg.to_radians(),
    };
    // Lowered open (60 degrees) to 2 mm, closed over 0.15 s, lifted by 1 cm.
    let held = lower_and_close(&mut world, 0.0);
    assert!(
        held.is_some() && world.jaw(0).held_strands() == 1,
        "the jaws closed on the strand they were lowered around"
    );
    for f in 1..=30 {
        world.step([Some(pose(0.002 + 0.01 * f as f64 / 30.0, -20.0)), None]);
    }
    let held = world.jaw(0).held_node().expect("still held");
    assert!(
        world.positions()[held][2] > 0.01,
        "the held strand was lifted with the jaw"
    );
}

/// The jaws as collision bodies (the default, see `JawParams::collides`).
fn colliding() -> JawParams {
    JawParams::default()
}

#[test]
fn the_default_jaws_are_collision_bodies() {
    assert!(JawParams::default().collides);
}

/// Two parallel strands touching side by side (centres one cable width apart, at y = 0 and
/// y = 2 r, over x = 0 +- 3 cm), the densest neighbourhood a knot has: strand A runs along
/// y = 0, turns in a loop 12 mm across well behind the tool and comes back as strand B, eased
/// in. The cable is made limp (no bending stiffness) so that it rests as laid: on its own a
/// loop this tight springs open, where in a knot its crossings hold it.
fn side_by_side() -> (Cable, std::ops::Range<usize>, std::ops::Range<usize>) {
    let p = CableParams {
        bending_ei: 0.0,
        ..CableParams::default()
    };
    let (r, loop_r) = (p.radius, 0.006);
    let mut path: Vec<[f64; 2]> = vec![[0.03, 0.0], [-0.03, 0.0]];
    path.extend((1..16).map(|k| {
        let a = std::f64::consts::PI * k as f64 / 16.0;
        [-0.03 - loop_r * a.sin(), loop_r * (1.0 - a.cos())]
    }));
    path.extend([[-0.03, 2.0 * loop_r], [-0.005, 2.0 * r], [0.03, 2.0 * r]]);
    let pts = resample(&path, p.spacing(), r);
    let a_end = pts.iter().position(|q| q[0] < -0.03 + 1e-9).unwrap();
    let b_start = pts.iter().rposition(|q| q[0] < -0.005).unwrap() + 1;
    let n = pts.len();
    (Cable::new(p, &pts).unwrap(), 0..a_end, b_start..n)
}

/// Points every `step` along the polyline `path`, on the table.
fn resample(path: &[[f64; 2]], step: f64, r: f64) -> Vec<Point> {
    let mut out = vec![[path[0][0], path[0][1], r]];
    let mut carry = 0.0;
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let mut s = step - carry;
        while s <= len {
            let t = s / len;
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), r]);
            s += step;
        }
        carry = len - (s - step);
    }
    out
}

/// Lowers the open jaws (60 degrees, as the stack opens them) over `y` to 2 mm, closes them and
/// returns the spheres they hold (None: they grasped nothing).
fn lower_and_close(world: &mut World, y: f64) -> Option<Vec<usize>> {
    let pose = |z: f64, jaw_deg: f64| ToolPose {
        tip: [0.0, y, z],
        rot: DOWN,
        jaw_angle: jaw_deg.to_radians(),
    };
    for f in 0..=30 {
        world.step([Some(pose(0.02 - 0.018 * f as f64 / 30.0, 60.0)), None]);
    }
    let mut grasped = false;
    for f in 1..=9 {
        let e = world.step([Some(pose(0.002, 60.0 - 80.0 * f as f64 / 9.0)), None]);
        grasped |= matches!(e[0], JawEvent::Grasped { .. });
    }
    grasped.then(|| world.jaw(0).held_spheres())
}

#[test]
fn a_grasp_one_cable_width_off_its_strand_takes_the_neighbour_or_nothing() {
    let r = CableParams::default().radius;
    // Aimed at strand A (y = 0), landed one width towards B: B is grasped, A is not.
    let (cable, a, b) = side_by_side();
    let mut world = World::new(cable, colliding(), 1);
    let held = lower_and_close(&mut world, 2.0 * r).expect("the neighbour B is grasped");
    assert!(
        held.iter().all(|i| b.contains(i)),
        "only B is held: {held:?}"
    );
    // Landed one width to the other side, where no strand lies: nothing, A slips out.
    let (cable, a2, _) = side_by_side();
    let mut world = World::new(cable, colliding(), 1);
    let held = lower_and_close(&mut world, -2.0 * r);
    assert!(
        held.as_ref()
            .is_none_or(|h| h.iter().all(|i| !a2.contains(i))),
        "A is not grasped from one width away: {held:?}"
    );
    // On the strand itself: A.
    let (cable, _, _) = side_by_side();
    let mut world = World::new(cable, colliding(), 1);
    let held = lower_and_close(&mut world, 0.0).expect("A is grasped");
    assert!(held.iter().any(|i| a.contains(i)), "A is held: {held:?}");
}

/// Lowers a closed jaw across a straight cable (the blades' plane across the cable's axis) to
/// the stack's grasp height of 2 mm, where its tip is 3 mm into the strand below it; returns
/// the longest segment seen, in radii, and the lowest a sphere went, metres.
fn press_a_blade_across(params: CableParams) -> (f64, f64) {
    let pts: Vec<Point> = (0..45)
        .map(|i| [-0.05 + i as f64 * params.spacing(), 0.0, params.radius])
        .collect();
    let r = params.radius;
    let mut world = World::new(Cable::new(params, &pts).unwrap(), colliding(), 1);
    // DOWN turned a quarter: jaws closing along x, blades across the cable.
    let across: Mat3 = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];
    let at = |z: f64| ToolPose {
        tip: [0.0, 0.0, z],
        rot: across,
        jaw_angle: (-20f64).to_radians(),
    };
    let (mut longest, mut lowest) = (0.0f64, f64::MAX);
    for f in 0..=60 {
        world.step([Some(at(0.02 - 0.018 * f as f64 / 60.0)), None]);
        let x = world.positions();
        longest = longest.max(x.windows(2).map(|w| dist(w[0], w[1])).fold(0.0, f64::max) / r);
        lowest = lowest.min(x.iter().map(|p| p[2]).fold(f64::MAX, f64::min));
    }
    (longest, lowest)
}

#[test]
fn a_blade_pressed_onto_a_strand_sinks_it_into_the_foam_and_never_slices_the_chain() {
    let params = CableParams::default();
    let r = params.radius;
    let (longest, lowest) = press_a_blade_across(params.clone());
    assert!(
        longest < 1.2,
        "the chain stays closed under the blade: longest segment {longest:.2} r (rest 0.9 r)"
    );
    assert!(
        lowest < r - 0.001,
        "the strand under the blade went into the foam: lowest centre {:.2} mm",
        lowest * 1e3
    );
    // The foam is what lets it: on a rigid table the strand has nowhere to go, and the blade
    // splits it open to the sleeve's lock-out (measured 1.8 r; 1.0 r on the foam).
    let rigid = CableParams {
        table_foam_modulus_pa: f64::INFINITY,
        ..params
    };
    let (longest_rigid, _) = press_a_blade_across(rigid);
    assert!(
        longest_rigid > 1.5,
        "a rigid table stretches the chain under the blade ({longest_rigid:.2} r)"
    );
    // Never past the sleeve's lock-out, under which no strand can pass between two spheres.
    let lock_out = sim::cable::MAX_STRETCH * CableParams::default().spacing_radii;
    assert!(
        longest_rigid <= lock_out + 1e-6,
        "{longest_rigid:.3} r past the lock-out"
    );
}

/// The numbers of a fixture line after its tag, brackets and commas dropped.
fn numbers(line: &str) -> Vec<f64> {
    line.replace(['[', ']', ','], " ")
        .split_whitespace()
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect()
}

/// A knot lifted on one open blade (the state of a lock-step trial, `frozen_stretch.txt`), its
/// segment 20-21 stretched to 1.67 r across the blade with 12.7 N, nothing else pulling but the
/// cable's weight: the stretch relaxes. It stayed for seconds at 400 substeps a frame (the step
/// a taut cable gets) while the friction budget counted the depth the stretch itself pulled its
/// two ends into the blade, and sprang open when the cable came off, throwing the knot apart.
#[test]
fn a_stretched_segment_on_a_blade_does_not_hold_itself_by_friction() {
    let text = include_str!("frozen_stretch.txt");
    let tools: Vec<ToolPose> = text
        .lines()
        .filter(|l| l.starts_with("T "))
        .map(|l| {
            let v = numbers(l);
            ToolPose {
                tip: [v[0], v[1], v[2]],
                rot: [[v[3], v[4], v[5]], [v[6], v[7], v[8]], [v[9], v[10], v[11]]],
                jaw_angle: v[12],
            }
        })
        .collect();
    let points: Vec<Point> = text
        .lines()
        .filter(|l| l.starts_with("P "))
        .map(|l| {
            let v = numbers(l);
            [v[0], v[1], v[2]]
        })
        .collect();
    let params = CableParams {
        substeps: 400,
        ..CableParams::default()
    };
    let r = params.radius;
    let stretched = dist(points[20], points[21]) / r;
    assert!(
        stretched > 1.6,
        "the fixture's segment is stretched ({stretched:.2} r)"
    );
    let mut world = World::new(Cable::new(params, &points).unwrap(), colliding(), 1);
    for _ in 0..20 {
        world.step([Some(tools[0]), Some(tools[1])]);
    }
    let x = world.positions();
    let len = dist(x[20], x[21]) / r;
    let tension = world.cable().tension(20);
    assert!(
        len < 1.0 && tension < 0.5,
        "segment 20-21 still {len:.2} r at {tension:.2} N after 20 frames"
    );
}
