//! Determinism: the same seed gives bit-identical worlds and frames; another seed does not.
//! The knots come from their files: that the generator gives the same knot every time is held
//! by `knot_fixtures.rs`, which regenerates knots against files written on another day.

use sim::cable::CableParams;
use sim::knots::Tier;
use sim::{Appearance, CameraModel, Scene, render};

/// FNV-1a over the bytes: a stable hash that needs no dependency.
fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

fn frame_hash(tier: Tier, seed: u64) -> (u64, u64) {
    let params = CableParams::default();
    let mut knot = test_support::knots::knot(tier, seed);
    // A second of physics with the ends dragged, so the hash covers the dynamics too.
    for f in 0..60 {
        let x0 = knot.cable.positions()[0];
        let d = 0.0001 * f as f64;
        let pin = sim::cable::Pin {
            index: 0,
            from: x0,
            to: [x0[0] - d, x0[1], x0[2]],
        };
        knot.cable.step_frame(&[pin]);
    }
    let positions = knot.cable.positions();
    let state_hash = fnv(&positions
        .iter()
        .flat_map(|p| p.iter().flat_map(|c| c.to_le_bytes()))
        .collect::<Vec<u8>>());
    let camera = CameraModel::top_down(2666.7, [320.0, 240.0], 0.6);
    let scene = Scene {
        nodes: positions,
        radius: params.radius,
        grippers: [None, None],
    };
    let mut rgb = vec![0u8; 640 * 480 * 3];
    render(&scene, &Appearance::from_seed(seed), &camera, 7, &mut rgb).expect("rendered");
    (state_hash, fnv(&rgb))
}

#[test]
fn the_same_seed_gives_bit_identical_frames() {
    let a = frame_hash(Tier::T1, 11);
    let b = frame_hash(Tier::T1, 11);
    assert_eq!(a, b);
    let c = frame_hash(Tier::T1, 12);
    assert_ne!(a.0, c.0, "another seed gives another cable");
    assert_ne!(a.1, c.1, "another seed gives another frame");
}

/// The tools' collision bodies keep the world deterministic: a jaw descending into a knot and
/// sweeping through it gives bit-identical cables twice.
#[test]
fn a_tool_pushing_a_knot_is_deterministic() {
    use sim::grasp::{JawParams, ToolPose};
    use sim::world::World;
    let run = || {
        let knot = test_support::knots::knot(Tier::T1, 11);
        let mut world = World::new(knot.cable, JawParams::default(), 11);
        let centre = world.positions()[world.positions().len() / 2];
        for f in 0..60 {
            let s = f as f64 / 60.0;
            let tool = ToolPose {
                tip: [
                    centre[0] - 0.02 + 0.04 * s,
                    centre[1],
                    0.02 - 0.018 * s.min(0.5) * 2.0,
                ],
                rot: [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
                jaw_angle: 1.0,
            };
            world.step([Some(tool), None]);
        }
        fnv(&world
            .positions()
            .iter()
            .flat_map(|p| p.iter().flat_map(|c| c.to_le_bytes()))
            .collect::<Vec<u8>>())
    };
    assert_eq!(run(), run());
}
