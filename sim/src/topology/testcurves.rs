//! Hand-made cable configurations with known topology, at the real scale (r = 2.5 mm, point
//! spacing 0.9 r), shared by the topology and oracle tests.

use std::f64::consts::{PI, TAU};
use std::ops::Range;

use super::crossings::{cumulative_lengths, find_crossings};
use crate::Point;

pub const R: f64 = 0.0025;
pub const STEP: f64 = 0.9 * R;

/// Straight cable along x at z = r.
pub fn straight(n: usize) -> Vec<Point> {
    (0..n).map(|i| [i as f64 * STEP - 0.08, 0.0, R]).collect()
}

/// Resamples a dense polyline at (nearly) uniform arc spacing `step`, keeping both ends.
pub fn resample(dense: &[Point], step: f64) -> Vec<Point> {
    let cum = cumulative_lengths(dense);
    let total = *cum.last().unwrap();
    let n = (total / step).round().max(1.0) as usize;
    let mut out = Vec::with_capacity(n + 1);
    let mut j = 0;
    for i in 0..=n {
        let s = total * i as f64 / n as f64;
        while j + 2 < dense.len() && cum[j + 1] < s {
            j += 1;
        }
        let len = cum[j + 1] - cum[j];
        let t = if len > 0.0 {
            ((s - cum[j]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (a, b) = (dense[j], dense[j + 1]);
        out.push([
            a[0] + t * (b[0] - a[0]),
            a[1] + t * (b[1] - a[1]),
            a[2] + t * (b[2] - a[2]),
        ]);
    }
    out
}

/// A single loop (prolate cycloid, one self-crossing), about 16 cm long. Height falls linearly
/// along the cable, so the left strand is over; `flip` makes it rise (right strand over).
pub fn single_loop(flip: bool) -> Vec<Point> {
    let a = 0.01;
    let dense: Vec<Point> = (0..=4000)
        .map(|i| {
            let t = -4.0 + 8.0 * i as f64 / 4000.0;
            [a * (t - 2.0 * t.sin()), a * (1.0 - 2.0 * t.cos()), 0.0]
        })
        .collect();
    let mut p = resample(&dense, STEP);
    let n = p.len() as f64 - 1.0;
    for (i, q) in p.iter_mut().enumerate() {
        let u = i as f64 / n;
        q[2] = R + 2.0 * R * if flip { u } else { 1.0 - u };
    }
    p
}

fn line(out: &mut Vec<Point>, a: Point, b: Point) {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let n = (len / STEP).ceil().max(1.0) as usize;
    for i in 0..n {
        let t = i as f64 / n as f64;
        out.push([
            a[0] + t * (b[0] - a[0]),
            a[1] + t * (b[1] - a[1]),
            a[2] + t * (b[2] - a[2]),
        ]);
    }
}

fn arc(out: &mut Vec<Point>, rad: f64, a0: f64, a1: f64, z0: f64, z1: f64) {
    let n = (rad * (a1 - a0).abs() / STEP).ceil().max(1.0) as usize;
    for i in 0..n {
        let t = i as f64 / n as f64;
        let a = a0 + t * (a1 - a0);
        out.push([rad * a.cos(), rad * a.sin(), z0 + t * (z1 - z0)]);
    }
}

fn polar(rad: f64, deg: f64, z: f64) -> Point {
    let a = deg.to_radians();
    [rad * a.cos(), rad * a.sin(), z]
}

/// Three straight strands over (almost) the same spot at the origin, at heights 5r (A, the
/// first pass from the left), 3r (B) and r (C), joined by loops on a 2 cm circle:
/// left tail -> A (180 deg to 0 deg) -> loop -> B (60 to 244) -> loop -> C (300 to 116) ->
/// right tail. The chords miss the centre by ~0.7 mm, so the three pairwise crossings form a
/// small triangle. Returns the points and the segment ranges of A, B and C.
pub fn three_strands() -> (Vec<Point>, [Range<usize>; 3]) {
    let r0 = 0.02;
    let (za, zb, zc) = (5.0 * R, 3.0 * R, R);
    let mut p = Vec::new();
    line(&mut p, polar(0.04, 180.0, R), polar(r0, 180.0, za));
    let a0 = p.len();
    line(&mut p, polar(r0, 180.0, za), polar(r0, 0.0, za));
    let a1 = p.len();
    arc(&mut p, r0, 0.0, PI / 3.0, za, zb);
    let b0 = p.len();
    line(&mut p, polar(r0, 60.0, zb), polar(r0, 244.0, zb));
    let b1 = p.len();
    arc(&mut p, r0, 244f64.to_radians(), 300f64.to_radians(), zb, zc);
    let c0 = p.len();
    line(&mut p, polar(r0, 300.0, zc), polar(r0, 116.0, zc));
    let c1 = p.len();
    line(&mut p, polar(r0, 116.0, zc), polar(0.04, 116.0, zc));
    p.push(polar(0.04, 116.0, zc));
    (p, [a0..a1, b0..b1, c0..c1])
}

/// Appends radial tails (from the origin outward, `len` long) to both ends of `p`.
fn with_tails(p: Vec<Point>, len: f64) -> Vec<Point> {
    let tail = |q: Point| -> Vec<Point> {
        let r = q[0].hypot(q[1]);
        let n = (len / STEP).ceil() as usize;
        (1..=n)
            .map(|i| {
                let f = (r + len * i as f64 / n as f64) / r;
                [q[0] * f, q[1] * f, q[2]]
            })
            .collect()
    };
    let mut out: Vec<Point> = tail(p[0]).into_iter().rev().collect();
    let end = tail(*p.last().unwrap());
    out.extend(p);
    out.extend(end);
    out
}

/// A closed parametric curve `f` on t in [0, 2 pi), cut open at t = 0 (which must be an
/// outermost point of the projection), scaled by `scale` (metres per unit), lifted so that
/// z >= r, resampled at the cable spacing times `scale / 0.01`, with radial tails.
pub fn cut_knot(f: impl Fn(f64) -> Point, scale: f64) -> Vec<Point> {
    let dense: Vec<Point> = (1..8000)
        .map(|i| {
            let q = f(TAU * i as f64 / 8000.0);
            [q[0] * scale, q[1] * scale, q[2] * scale]
        })
        .collect();
    let step = STEP * scale / 0.01;
    let mut p = resample(&dense, step);
    let zmin = p.iter().map(|q| q[2]).fold(f64::INFINITY, f64::min);
    let lift = R * scale / 0.01 - zmin;
    p.iter_mut().for_each(|q| q[2] += lift);
    with_tails(p, 2.0 * scale)
}

/// Torus knot T(2, q): q = 3 trefoil, q = 5 cinquefoil; 1 cm per unit by default.
pub fn torus(q: f64, scale: f64) -> Vec<Point> {
    cut_knot(
        |t| {
            let r = 2.0 + (q * t).cos();
            [r * (2.0 * t).cos(), r * (2.0 * t).sin(), (q * t).sin()]
        },
        scale,
    )
}

/// Figure-eight knot, (2 + cos 2t)(cos 3t, sin 3t), z = sin 4t.
pub fn figure_eight(scale: f64) -> Vec<Point> {
    cut_knot(
        |t| {
            let r = 2.0 + (2.0 * t).cos();
            [r * (3.0 * t).cos(), r * (3.0 * t).sin(), (4.0 * t).sin()]
        },
        scale,
    )
}

/// A planar overhand (the trefoil projection sin t + 2 sin 2t, cos t - 2 cos 2t, cut at the
/// outer lobe tip t = pi/3, 5 mm per unit, radial tails), lying at z = r, with a bump of 2r on
/// the over strand at each of its 3 crossings, alternating over/under along the cable (the
/// first pass from the left is over). `flip = Some(k)` swaps over and under at crossing k
/// (in [`find_crossings`] order), which makes it an unknot. Also returns, per crossing, the
/// arc lengths of its (over, under) passes.
pub fn overhand(flip: Option<usize>) -> (Vec<Point>, Vec<[f64; 2]>) {
    let scale = 0.005;
    let dense: Vec<Point> = (0..=6000)
        .map(|i| {
            let t = PI / 3.0 + 1e-3 + (TAU - 2e-3) * i as f64 / 6000.0;
            [
                scale * (t.sin() + 2.0 * (2.0 * t).sin()),
                scale * (t.cos() - 2.0 * (2.0 * t).cos()),
                R,
            ]
        })
        .collect();
    let mut p = with_tails(resample(&dense, STEP), 0.01);
    let cs = find_crossings(&p);
    assert_eq!(cs.len(), 3, "the planar trefoil projection has 3 crossings");
    let mut passes: Vec<f64> = cs.iter().flat_map(|c| c.s).collect();
    passes.sort_by(f64::total_cmp);
    let mut pairs: Vec<[f64; 2]> = cs
        .iter()
        .map(|c| {
            let first_over = passes.iter().position(|&s| s == c.s[0]).unwrap() % 2 == 0;
            if first_over { c.s } else { [c.s[1], c.s[0]] }
        })
        .collect();
    if let Some(k) = flip {
        pairs[k].swap(0, 1);
    }
    let cum = cumulative_lengths(&p);
    for (q, s) in p.iter_mut().zip(&cum) {
        for pair in &pairs {
            q[2] += 2.0 * R * (-((s - pair[0]) / (2.0 * R)).powi(2)).exp();
        }
    }
    (p, pairs)
}

/// An open trefoil (the T(2, 3) torus knot, 1 cm per unit, optionally mirrored) whose tails
/// leave downwards and then run 4 cm horizontally, the left end to -x and the right end to +x,
/// shifted by `dx`: two of them in a row tie a granny (same) or a square knot (mirrored).
pub fn open_trefoil(mirror: bool, dx: f64) -> Vec<Point> {
    let mut p = torus(3.0, 0.01);
    if mirror {
        let zmax = p.iter().map(|q| q[2]).fold(f64::NEG_INFINITY, f64::max);
        let zmin = p.iter().map(|q| q[2]).fold(f64::INFINITY, f64::min);
        p.iter_mut().for_each(|q| q[2] = zmax + zmin - q[2]);
    }
    for q in &mut p {
        let (x, y) = (q[0], q[1]);
        q[0] = y + dx;
        q[1] = -x;
    }
    if p[0][0] > p[p.len() - 1][0] {
        p.reverse();
    }
    let (first, last) = (p[0], p[p.len() - 1]);
    let w = 0.04;
    let n = (w / STEP).ceil() as usize;
    let run = |e: Point, sign: f64, i: usize| [e[0] + sign * w * i as f64 / n as f64, e[1], e[2]];
    let mut out: Vec<Point> = (1..=n).rev().map(|i| run(first, -1.0, i)).collect();
    out.extend(p);
    out.extend((1..=n).map(|i| run(last, 1.0, i)));
    out
}
