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
    // Pushed aside (to -y, away from the jaw), not tunnelled: no sphere near the jaw ended on
    // its far side, and the spheres under it moved by most of the 1.5 mm overlap (the jaw's
    // face at y = 1 mm, the cable's side at 2.5 mm).
    let near: Vec<Point> = world
        .positions()
        .iter()
        .copied()
        .filter(|x| x[0].abs() < 0.003)
        .collect();
    assert!(!near.is_empty());
    for x in &near {
        assert!(x[1] < 0.0, "sphere at y {:.2} mm: tunnelled", x[1] * 1e3);
        assert!(x[2] < 2.0 * p.radius, "the cable stays on the table");
    }
    let shift = near.iter().map(|x| x[1]).sum::<f64>() / near.len() as f64;
    assert!(
        shift < -0.0014,
        "the cable under the jaw pushed aside by {:.2} mm",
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
    for f in 0..=30 {
        world.step([Some(pose(0.02 - 0.018 * f as f64 / 30.0, 60.0)), None]);
    }
    let mut grasped = false;
    for f in 1..=9 {
        let e = world.step([Some(pose(0.002, 60.0 - 80.0 * f as f64 / 9.0)), None]);
        grasped |= matches!(e[0], JawEvent::Grasped { strands: 1 });
    }
    assert!(
        grasped,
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
