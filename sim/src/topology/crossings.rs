//! Crossings of the projected cable: where the camera (looking straight down) sees the cable
//! pass over itself. Projection drops z; the z of each strand at the crossing says which is over.
//!
//! Tolerances are relative (to segment lengths and to the unit parameter range), never absolute
//! in metres: the same curve scaled by 1e-3 or 1e3 gives the same crossings.

use crate::Point;

/// One transverse intersection of two non-adjacent projected segments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// Segment indices (segment i runs from point i to point i+1), `seg[0] < seg[1]`.
    pub seg: [usize; 2],
    /// Parameter on each segment, in [0, 1).
    pub t: [f64; 2],
    /// Arc length (3D, along the polyline) from the left end (index 0) to the crossing, metres.
    pub s: [f64; 2],
    /// Projected crossing point.
    pub xy: [f64; 2],
    /// Height of each strand at the crossing (interpolated along its segment).
    pub z: [f64; 2],
    /// Which of the two strands is higher (0 or 1). Equal heights (impossible for a real cable)
    /// give 0, so the lower-index strand wins ties deterministically.
    pub over: usize,
}

impl Crossing {
    /// The strand that passes under (1 - over).
    pub fn under(&self) -> usize {
        1 - self.over
    }
}

/// Parallel test: |sin(angle)| below this counts as parallel (overlaps are skipped).
const PARALLEL_REL: f64 = 1e-10;
/// Parameters within this of 0 or 1 snap to the vertex, so that a crossing exactly at a shared
/// vertex falls in exactly one of the half-open ranges [0, 1) whatever the rounding.
const SNAP: f64 = 1e-9;

fn finite(p: &Point) -> bool {
    p.iter().all(|c| c.is_finite())
}

/// Cumulative 3D arc length at each point: `cum[i]` is the length from point 0 to point i.
/// Segments with a non-finite endpoint have length 0 (the point is treated as absent).
pub fn cumulative_lengths(points: &[Point]) -> Vec<f64> {
    let mut cum = Vec::with_capacity(points.len());
    let mut acc = 0.0;
    for i in 0..points.len() {
        if i > 0 {
            acc += segment_length(points, i - 1);
        }
        cum.push(acc);
    }
    cum
}

/// 3D length of segment i; 0 when an endpoint is not finite.
pub fn segment_length(points: &[Point], i: usize) -> f64 {
    let (a, b) = (&points[i], &points[i + 1]);
    if !finite(a) || !finite(b) {
        return 0.0;
    }
    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt()
}

fn snap(t: f64) -> f64 {
    if t.abs() < SNAP {
        0.0
    } else if (t - 1.0).abs() < SNAP {
        1.0
    } else {
        t
    }
}

/// Every crossing of the projected polyline's segments with non-adjacent segments (|i-j| >= 2).
///
/// * Parameters are half-open, t in [0, 1): a crossing exactly at a vertex shared by two
///   consecutive segments is counted once (on the later segment, at t = 0); the last point of
///   the cable is never a crossing.
/// * Parallel or collinear overlapping segments are skipped (no transverse crossing there);
///   zero-length projected segments (vertical steps, duplicate points) are skipped too.
/// * Segments with a NaN/inf endpoint are skipped: the point is treated as absent.
/// * Sorted by `(seg[0], t[0], seg[1], t[1])`, so the output is deterministic.
///
/// O(n^2) pairs with a bounding-box reject; fine for n <= a few hundred.
pub fn find_crossings(points: &[Point]) -> Vec<Crossing> {
    let n = points.len();
    if n < 4 {
        return Vec::new();
    }
    let nseg = n - 1;
    let cum = cumulative_lengths(points);
    // Per segment: projected bounding box, or None when unusable.
    let boxes: Vec<Option<[f64; 4]>> = (0..nseg)
        .map(|i| {
            let (a, b) = (&points[i], &points[i + 1]);
            if !finite(a) || !finite(b) || (a[0] == b[0] && a[1] == b[1]) {
                return None;
            }
            Some([
                a[0].min(b[0]),
                a[0].max(b[0]),
                a[1].min(b[1]),
                a[1].max(b[1]),
            ])
        })
        .collect();
    let mut out = Vec::new();
    for i in 0..nseg {
        let Some(bi) = boxes[i] else { continue };
        for j in i + 2..nseg {
            let Some(bj) = boxes[j] else { continue };
            if bi[1] < bj[0] || bj[1] < bi[0] || bi[3] < bj[2] || bj[3] < bi[2] {
                continue;
            }
            if let Some((t, u)) = intersect(points, i, j) {
                let (p, q) = (&points[i], &points[j]);
                let (p1, q1) = (&points[i + 1], &points[j + 1]);
                let zi = p[2] + t * (p1[2] - p[2]);
                let zj = q[2] + u * (q1[2] - q[2]);
                out.push(Crossing {
                    seg: [i, j],
                    t: [t, u],
                    s: [
                        cum[i] + t * segment_length(points, i),
                        cum[j] + u * segment_length(points, j),
                    ],
                    xy: [p[0] + t * (p1[0] - p[0]), p[1] + t * (p1[1] - p[1])],
                    z: [zi, zj],
                    over: if zj > zi { 1 } else { 0 },
                });
            }
        }
    }
    // Loops above already produce (seg[0], seg[1]) in order; sort fully for determinism.
    out.sort_by(|a, b| {
        (a.seg[0], a.seg[1])
            .cmp(&(b.seg[0], b.seg[1]))
            .then(a.t[0].total_cmp(&b.t[0]))
            .then(a.t[1].total_cmp(&b.t[1]))
    });
    out
}

/// Projected intersection parameters of segments i and j, both in [0, 1), or None.
fn intersect(points: &[Point], i: usize, j: usize) -> Option<(f64, f64)> {
    let (p0, p1) = (&points[i], &points[i + 1]);
    let (q0, q1) = (&points[j], &points[j + 1]);
    let d = [p1[0] - p0[0], p1[1] - p0[1]];
    let e = [q1[0] - q0[0], q1[1] - q0[1]];
    let w = [q0[0] - p0[0], q0[1] - p0[1]];
    let denom = d[0] * e[1] - d[1] * e[0];
    let scale = d[0].hypot(d[1]) * e[0].hypot(e[1]);
    // Written so that NaN (impossible here, endpoints are finite) also counts as parallel.
    if denom.abs() <= PARALLEL_REL * scale || denom.is_nan() {
        return None;
    }
    let t = snap((w[0] * e[1] - w[1] * e[0]) / denom);
    let u = snap((w[0] * d[1] - w[1] * d[0]) / denom);
    ((0.0..1.0).contains(&t) && (0.0..1.0).contains(&u)).then_some((t, u))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn xy(pts: &[[f64; 2]]) -> Vec<Point> {
        pts.iter().map(|p| [p[0], p[1], 0.0]).collect()
    }

    #[test]
    fn degenerate_inputs_give_nothing() {
        assert!(find_crossings(&[]).is_empty());
        assert!(find_crossings(&[[0.0; 3]]).is_empty());
        assert!(find_crossings(&[[0.0; 3], [1.0, 0.0, 0.0]]).is_empty());
        assert!(find_crossings(&[[0.0; 3]; 10]).is_empty());
        let nan = [f64::NAN; 3];
        assert!(find_crossings(&[nan, nan, nan, nan, nan]).is_empty());
    }

    #[test]
    fn simple_x_in_metres_with_heights() {
        // A Z-shaped path whose first and last segments cross at (1 mm, 1 mm).
        let mut p = xy(&[[0.0, 0.0], [0.002, 0.002], [0.0, 0.002], [0.002, 0.0]]);
        p[0][2] = 0.001;
        p[1][2] = 0.001;
        let c = find_crossings(&p);
        assert_eq!(c.len(), 1);
        let c = c[0];
        assert_eq!(c.seg, [0, 2]);
        assert!((c.t[0] - 0.5).abs() < 1e-12 && (c.t[1] - 0.5).abs() < 1e-12);
        assert!((c.xy[0] - 0.001).abs() < 1e-15 && (c.xy[1] - 0.001).abs() < 1e-15);
        assert_eq!(c.over, 0);
        assert_eq!(c.under(), 1);
        let l = 0.002 * 2f64.sqrt();
        assert!((c.s[0] - l / 2.0).abs() < 1e-15);
        // Segment 1 descends by 1 mm over 2 mm: arc length is 3D.
        let l1 = 0.002f64.hypot(0.001);
        assert!((c.s[1] - (l + l1 + l / 2.0)).abs() < 1e-12);
    }

    #[test]
    fn crossing_at_shared_vertex_counted_once() {
        // Vertical strand x = 0 crosses the horizontal pair of segments exactly at their shared
        // vertex (0, 0).
        let p = xy(&[
            [-1.0, 0.0],
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [0.0, -1.0],
        ]);
        let c = find_crossings(&p);
        assert_eq!(c.len(), 1, "{c:?}");
        assert_eq!(c[0].seg, [1, 4]);
        assert_eq!(c[0].t[0], 0.0);
        // Same at a tiny scale, where an absolute epsilon would break.
        let tiny: Vec<Point> = p.iter().map(|q| [q[0] * 1e-6, q[1] * 1e-6, 0.0]).collect();
        assert_eq!(find_crossings(&tiny).len(), 1);
    }

    #[test]
    fn collinear_overlap_does_not_panic_and_is_skipped() {
        let p = xy(&[
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 0.0],
            [3.0, 0.0],
        ]);
        let c = find_crossings(&p);
        // Segments 0 and 4 overlap on [1, 2] x {0}: skipped. Segment 1 starts on segment 4
        // (a touch, counted once by the half-open rule); segment 3 ends on segment 0 (not
        // counted: t = 1 is excluded).
        assert_eq!(c.len(), 1, "{c:?}");
        assert_eq!(c[0].seg, [1, 4]);
    }

    #[test]
    fn duplicate_points_and_nan_are_absent() {
        let mut p = xy(&[
            [0.0, 0.0],
            [0.002, 0.002],
            [0.002, 0.002],
            [0.0, 0.002],
            [0.002, 0.0],
        ]);
        assert_eq!(find_crossings(&p).len(), 1);
        p.push([f64::NAN, 0.0, 0.0]);
        p.push([0.001, -1.0, 0.0]);
        assert_eq!(find_crossings(&p).len(), 1);
        let cum = cumulative_lengths(&p);
        assert!(cum.iter().all(|c| c.is_finite()));
    }
}
