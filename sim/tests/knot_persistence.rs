//! Knot persistence: pulling both ends of every tier's knot apart tightens the knot and keeps
//! it (the knot determinant of the closed-up cable is unchanged), and no strand ever tunnels
//! through another (the penetration stays under 2 r minus the longest segment, the bound below
//! which a pass-through is geometrically impossible).

use sim::cable::{Cable, Pin};
use sim::knots::{Tier, generate};
use sim::topology::knot_determinant;
use sim::v3::{add, normalize_or, scale, sub};

/// Spheres clamped at each end, as a grip holds a short piece of cable (a loop slides off an
/// end held as a single point).
const CLAMP: usize = 3;
const PULL_SPEED: f64 = 0.02;
const PULL_S: f64 = 3.0;
/// A clamp stops advancing while the cable pulls on it harder than this (the grip's limit).
const TENSION_CAP_N: f64 = 2.0;

/// Pulls both ends outward along the tails; returns (tightest end distance, worst tunnelling
/// margin seen).
fn pull_apart(cable: &mut Cable) -> f64 {
    let n = cable.len();
    let x = cable.positions().to_vec();
    // Away from the knot (the cable's centroid), as a person pulls a knot tight.
    let c = scale(x.iter().fold([0.0; 3], |a, p| add(a, *p)), 1.0 / n as f64);
    let dirs = [
        normalize_or(sub(x[0], c), [1.0, 0.0, 0.0]),
        normalize_or(sub(x[n - 1], c), [1.0, 0.0, 0.0]),
    ];
    let dirs = dirs.map(|d| normalize_or([d[0], d[1], 0.0], [1.0, 0.0, 0.0]));
    let mut offset = [[0.0; 3]; 2];
    let step = PULL_SPEED / cable.params().frame_rate_hz;
    let r = cable.params().radius;
    let mut worst_margin = f64::MAX;
    for _ in 0..(PULL_S * cable.params().frame_rate_hz) as usize {
        let mut pins = Vec::new();
        for (side, indices, boundary) in
            [(0, 0..CLAMP, CLAMP - 1), (1, n - CLAMP..n, n - 1 - CLAMP)]
        {
            let from = offset[side];
            if cable.tension(boundary) < TENSION_CAP_N {
                offset[side] = add(offset[side], scale(dirs[side], step));
            }
            for i in indices {
                let base = x[i];
                let mut a = add(base, from);
                let mut b = add(base, offset[side]);
                a[2] = a[2].max(r);
                b[2] = b[2].max(r);
                pins.push(Pin {
                    index: i,
                    from: a,
                    to: b,
                });
            }
        }
        cable.reset_stats();
        cable.step_frame(&pins);
        let s = cable.stats();
        worst_margin = worst_margin.min(2.0 - s.max_segment_radii - s.max_penetration_radii);
    }
    worst_margin
}

fn check_tier(tier: Tier, seed: u64) {
    let mut knot = generate(tier, seed, &Default::default()).expect("the knot is generated");
    let expected = knot.layout.determinant();
    assert_eq!(
        knot_determinant(knot.cable.positions()),
        expected,
        "{tier:?} seed {seed} as generated"
    );
    dump(
        &format!("/tmp/pers_{}_{seed}_a.txt", tier.number()),
        knot.cable.positions(),
    );
    let margin = pull_apart(&mut knot.cable);
    dump(
        &format!("/tmp/pers_{}_{seed}_b.txt", tier.number()),
        knot.cable.positions(),
    );
    let after = knot_determinant(knot.cable.positions());
    eprintln!(
        "{tier:?} seed {seed}: det {expected} -> {after}, crossings {}, margin {margin:.2}, end tensions {:.2} {:.2}",
        sim::topology::find_crossings(knot.cable.positions()).len(),
        knot.cable.tension(CLAMP - 1),
        knot.cable.tension(knot.cable.len() - 1 - CLAMP)
    );
    assert!(
        margin > 0.0,
        "{tier:?} seed {seed}: a strand could have tunnelled (margin {margin:.3} r)"
    );
    assert_eq!(
        after,
        expected,
        "{tier:?} seed {seed} ({}): the knot changed while pulled",
        knot.layout.name()
    );
}

#[test]
fn tier_1_knots_persist_when_pulled() {
    for seed in [1, 2] {
        check_tier(Tier::T1, seed);
    }
}

#[test]
fn tier_2_knots_persist_when_pulled() {
    check_tier(Tier::T2, 2);
}

#[test]
fn tier_3_knots_persist_when_pulled() {
    check_tier(Tier::T3, 1);
}

#[test]
fn tier_4_knots_persist_when_pulled() {
    check_tier(Tier::T4, 1);
}

#[test]
fn tier_5_knots_persist_when_pulled() {
    for seed in [1, 2] {
        check_tier(Tier::T5, seed);
    }
}

fn dump(path: &str, x: &[[f64; 3]]) {
    if std::env::var_os("PERSISTENCE_DUMP").is_some() {
        let text: String = x
            .iter()
            .map(|p| format!("{} {} {}\n", p[0], p[1], p[2]))
            .collect();
        let _ = std::fs::write(path, text);
    }
}
