//! Knot invariants of the closed-up cable: the determinant (Fox colouring matrix) and the
//! Alexander polynomial.
//!
//! The open cable is closed by rising from each end straight up far above the cable, running
//! outward (away from the cable's xy centroid) well beyond its bounding box, and joining the two
//! with a big arc there. Every crossing the closure makes is therefore "closure over", and the
//! closed curve's knot type is the one a person means by "the knot in this cable" as long as the
//! ends are free.
//!
//! Unreliable while an end lies under the cable: the closure starts at the end, so whether it
//! passes over or beside a strand lying on top of the end depends on millimetres, and the
//! reported knot may be a spurious one (or a real one missed). The success predicate only uses
//! it once the graph has at most one crossing, where this cannot change the answer's sense much.

use super::crossings::find_crossings;
use crate::Point;

/// Builds the closed curve: the finite cable points, then the closure, ending back at the first
/// point (the last segment is vertical, so it projects to nothing).
pub fn closed_curve(points: &[Point]) -> Vec<Point> {
    let p: Vec<Point> = points
        .iter()
        .copied()
        .filter(|q| q.iter().all(|c| c.is_finite()))
        .collect();
    if p.len() < 2 {
        return p;
    }
    let n = p.len() as f64;
    let c = [
        p.iter().map(|q| q[0]).sum::<f64>() / n,
        p.iter().map(|q| q[1]).sum::<f64>() / n,
    ];
    let reach = p
        .iter()
        .map(|q| (q[0] - c[0]).hypot(q[1] - c[1]))
        .fold(0.0, f64::max);
    let zmin = p.iter().map(|q| q[2]).fold(f64::INFINITY, f64::min);
    let zmax = p.iter().map(|q| q[2]).fold(f64::NEG_INFINITY, f64::max);
    // Scale-free sizes: everything relative to the cable's own extent.
    let size = reach.max(zmax - zmin).max(f64::MIN_POSITIVE);
    let far = 3.0 * reach + size;
    // The left closure runs at z_lo, the right at z_hi: should the two outward runs ever cross
    // (ends in the same direction from the centroid), that crossing is still well defined.
    let z_lo = zmax + size;
    let z_hi = zmax + 2.0 * size;
    let (l, r) = (p[0], p[p.len() - 1]);
    let dir = |e: Point, next: Point| -> [f64; 2] {
        let (dx, dy) = (e[0] - c[0], e[1] - c[1]);
        let len = dx.hypot(dy);
        if len > 1e-9 * size {
            return [dx / len, dy / len];
        }
        // End at the centroid: go on along the cable's own direction at that end.
        let (dx, dy) = (e[0] - next[0], e[1] - next[1]);
        let len = dx.hypot(dy);
        if len > 0.0 {
            [dx / len, dy / len]
        } else {
            [1.0, 0.0]
        }
    };
    let dl = dir(l, p[1]);
    let mut dr = dir(r, p[p.len() - 2]);
    // Collinear outward runs would overlap in projection: turn the right one a little.
    if dl[0] * dr[1] - dl[1] * dr[0] == 0.0 && dl[0] * dr[0] + dl[1] * dr[1] > 0.0 {
        let (s, co) = 0.05f64.sin_cos();
        dr = [co * dr[0] - s * dr[1], s * dr[0] + co * dr[1]];
    }
    let mut out = p.clone();
    out.push([r[0], r[1], z_hi]);
    let ar = dr[1].atan2(dr[0]);
    let mut al = dl[1].atan2(dl[0]);
    if al <= ar {
        al += std::f64::consts::TAU;
    }
    let steps = (((al - ar) / std::f64::consts::TAU) * 64.0).ceil().max(1.0) as usize;
    for k in 0..=steps {
        let u = k as f64 / steps as f64;
        let a = ar + u * (al - ar);
        out.push([
            c[0] + far * a.cos(),
            c[1] + far * a.sin(),
            z_hi + u * (z_lo - z_hi),
        ]);
    }
    out.push([l[0], l[1], z_lo]);
    out.push(l);
    out
}

/// One crossing of the closed diagram: arcs and sign.
struct DiagramCrossing {
    over: usize,
    under_in: usize,
    under_out: usize,
    positive: bool,
}

/// Crossings of the closed curve in arc terms: arcs are the pieces between consecutive
/// under-passes (arc k starts at the k-th under-pass along the curve).
fn diagram(points: &[Point]) -> Vec<DiagramCrossing> {
    let closed = closed_curve(points);
    let cs = find_crossings(&closed);
    let n = cs.len();
    if n == 0 {
        return Vec::new();
    }
    let pos = |seg: usize, t: f64| seg as f64 + t;
    let mut unders: Vec<(f64, usize)> = cs
        .iter()
        .enumerate()
        .map(|(i, c)| (pos(c.seg[c.under()], c.t[c.under()]), i))
        .collect();
    unders.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rank = vec![0; n];
    for (k, &(_, i)) in unders.iter().enumerate() {
        rank[i] = k;
    }
    let dir = |seg: usize| {
        let (a, b) = (closed[seg], closed[seg + 1]);
        [b[0] - a[0], b[1] - a[1]]
    };
    cs.iter()
        .enumerate()
        .map(|(i, c)| {
            let (o, u) = (c.over, c.under());
            let op = pos(c.seg[o], c.t[o]);
            let before = unders.partition_point(|&(p, _)| p < op);
            let over = (before + n - 1) % n;
            let (d_o, d_u) = (dir(c.seg[o]), dir(c.seg[u]));
            DiagramCrossing {
                over,
                under_in: (rank[i] + n - 1) % n,
                under_out: rank[i],
                positive: d_o[0] * d_u[1] - d_o[1] * d_u[0] > 0.0,
            }
        })
        .collect()
}

/// |det| of the knot of the closed-up cable: the Fox colouring matrix (+2 at the over arc, -1
/// at each under arc, per crossing) with one row and one column removed, computed exactly.
/// 1 for no crossings (unknot). Trefoil 3, figure-eight 5, 5_2 7, 6_1 9, granny and square 9.
/// NaN points are dropped; fewer than 2 points give 1. See the module doc for when an end lies
/// under the cable.
pub fn knot_determinant(points: &[Point]) -> u64 {
    let d = diagram(points);
    let n = d.len();
    if n <= 1 {
        return 1;
    }
    let mut m = vec![vec![0i128; n]; n];
    for (row, c) in m.iter_mut().zip(&d) {
        row[c.over] += 2;
        row[c.under_in] -= 1;
        row[c.under_out] -= 1;
    }
    let minor: Vec<Vec<i128>> = m[..n - 1].iter().map(|r| r[..n - 1].to_vec()).collect();
    match bareiss(minor.clone()) {
        Some(v) => v.unsigned_abs() as u64,
        None => det_mod_p(minor),
    }
}

/// Fraction-free Gaussian elimination (Bareiss) with row pivoting; None on i128 overflow.
fn bareiss(mut m: Vec<Vec<i128>>) -> Option<i128> {
    let n = m.len();
    if n == 0 {
        return Some(1);
    }
    let mut sign = 1i128;
    let mut prev = 1i128;
    for k in 0..n - 1 {
        let Some(p) = (k..n).find(|&i| m[i][k] != 0) else {
            return Some(0);
        };
        if p != k {
            m.swap(p, k);
            sign = -sign;
        }
        for i in k + 1..n {
            for j in k + 1..n {
                let a = m[k][k].checked_mul(m[i][j])?;
                let b = m[i][k].checked_mul(m[k][j])?;
                m[i][j] = a.checked_sub(b)? / prev;
            }
            m[i][k] = 0;
        }
        prev = m[k][k];
    }
    m[n - 1][n - 1].checked_mul(sign)
}

/// Fallback for huge diagrams: det modulo the Mersenne prime 2^61 - 1, read as the symmetric
/// residue (exact whenever |det| < 2^60, which any real knot determinant is).
fn det_mod_p(m: Vec<Vec<i128>>) -> u64 {
    const P: u128 = (1 << 61) - 1;
    let n = m.len();
    let mut a: Vec<Vec<u128>> = m
        .into_iter()
        .map(|r| {
            r.into_iter()
                .map(|v| v.rem_euclid(P as i128) as u128)
                .collect()
        })
        .collect();
    let pow = |mut b: u128, mut e: u128| {
        let mut r = 1u128;
        while e > 0 {
            if e & 1 == 1 {
                r = r * b % P;
            }
            b = b * b % P;
            e >>= 1;
        }
        r
    };
    let mut det = 1u128;
    for k in 0..n {
        let Some(p) = (k..n).find(|&i| a[i][k] != 0) else {
            return 0;
        };
        if p != k {
            a.swap(p, k);
            det = (P - det) % P;
        }
        det = det * a[k][k] % P;
        let inv = pow(a[k][k], P - 2);
        for i in k + 1..n {
            let f = a[i][k] * inv % P;
            for j in k..n {
                a[i][j] = (a[i][j] + P - f * a[k][j] % P) % P;
            }
        }
    }
    let d = if det > P / 2 { P - det } else { det };
    d as u64
}

/// Integer polynomial in t, coefficient k of t^k.
type Poly = Vec<i128>;

fn trim(mut p: Poly) -> Poly {
    while p.last() == Some(&0) {
        p.pop();
    }
    p
}

fn pmul(a: &Poly, b: &Poly) -> Option<Poly> {
    if a.is_empty() || b.is_empty() {
        return Some(Vec::new());
    }
    let mut r = vec![0i128; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            r[i + j] = r[i + j].checked_add(x.checked_mul(*y)?)?;
        }
    }
    Some(trim(r))
}

/// a + b for the small constant entries of the Alexander matrix.
fn padd(a: &Poly, b: &[i128]) -> Poly {
    let mut r = vec![0i128; a.len().max(b.len())];
    for (i, v) in r.iter_mut().enumerate() {
        *v = a.get(i).copied().unwrap_or(0) + b.get(i).copied().unwrap_or(0);
    }
    trim(r)
}

fn psub(a: &Poly, b: &Poly) -> Option<Poly> {
    let mut r = vec![0i128; a.len().max(b.len())];
    for (i, v) in r.iter_mut().enumerate() {
        *v = a
            .get(i)
            .copied()
            .unwrap_or(0)
            .checked_sub(b.get(i).copied().unwrap_or(0))?;
    }
    Some(trim(r))
}

/// Exact division a / b in Z[t] (Bareiss guarantees exactness); None if it is not exact.
fn pdiv(a: &Poly, b: &Poly) -> Option<Poly> {
    if b.is_empty() {
        return None;
    }
    if a.is_empty() {
        return Some(Vec::new());
    }
    if a.len() < b.len() {
        return None;
    }
    let mut rem = a.clone();
    let mut q = vec![0i128; a.len() - b.len() + 1];
    let lead = *b.last().unwrap();
    for k in (0..q.len()).rev() {
        let top = rem[k + b.len() - 1];
        if top % lead != 0 {
            return None;
        }
        let f = top / lead;
        q[k] = f;
        for (j, bj) in b.iter().enumerate() {
            rem[k + j] = rem[k + j].checked_sub(f.checked_mul(*bj)?)?;
        }
    }
    rem.iter().all(|&v| v == 0).then(|| trim(q))
}

/// The Alexander polynomial of the closed-up cable, as integer coefficients of t^0, t^1, ...,
/// normalised so that the t^0 coefficient is non-zero and the leading one positive (it is
/// defined up to +-t^k). Unknot: `[1]`; trefoil `[1, -1, 1]`; figure-eight `[1, -3, 1]`.
/// Computed from the Alexander matrix (rows 1-t at the over arc and t, -1 at the under arcs in
/// an order set by the crossing's sign) with Bareiss over `Z[t]`. None only if the coefficients
/// overflow i128 (not for cables of a few hundred points). Same caveat as
/// [`knot_determinant`] while an end lies under the cable.
pub fn alexander_polynomial(points: &[Point]) -> Option<Vec<i64>> {
    let d = diagram(points);
    let n = d.len();
    if n <= 1 {
        return Some(vec![1]);
    }
    let mut m: Vec<Vec<Poly>> = vec![vec![Vec::new(); n]; n];
    for (row, c) in m.iter_mut().zip(&d) {
        let (a, b) = if c.positive {
            (c.under_in, c.under_out)
        } else {
            (c.under_out, c.under_in)
        };
        row[c.over] = padd(&row[c.over], &[1, -1]);
        row[a] = padd(&row[a], &[0, 1]);
        row[b] = padd(&row[b], &[-1]);
    }
    let mut m: Vec<Vec<Poly>> = m[..n - 1].iter().map(|r| r[..n - 1].to_vec()).collect();
    let k = n - 1;
    let mut prev: Poly = vec![1];
    let mut det: Poly = Vec::new();
    for p in 0..k {
        let Some(piv) = (p..k).find(|&i| !m[i][p].is_empty()) else {
            return Some(vec![0]);
        };
        // Row swaps only flip the sign, which is normalised away below.
        m.swap(piv, p);
        if p == k - 1 {
            det = m[p][p].clone();
            break;
        }
        for i in p + 1..k {
            for j in p + 1..k {
                let num = psub(&pmul(&m[p][p], &m[i][j])?, &pmul(&m[i][p], &m[p][j])?)?;
                m[i][j] = pdiv(&num, &prev)?;
            }
            m[i][p] = Vec::new();
        }
        prev = m[p][p].clone();
    }
    let Some(start) = det.iter().position(|&v| v != 0) else {
        return Some(vec![0]);
    };
    let mut out: Vec<i64> = det[start..]
        .iter()
        .map(|&v| i64::try_from(v).ok())
        .collect::<Option<_>>()?;
    if out.last().is_some_and(|&v| v < 0) {
        out.iter_mut().for_each(|v| *v = -*v);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::testcurves::*;

    #[test]
    fn unknot_cases() {
        assert_eq!(knot_determinant(&[]), 1);
        assert_eq!(knot_determinant(&[[0.0; 3]]), 1);
        assert_eq!(knot_determinant(&straight(70)), 1);
        assert_eq!(knot_determinant(&single_loop(false)), 1);
        assert_eq!(knot_determinant(&single_loop(true)), 1);
        assert_eq!(alexander_polynomial(&straight(70)), Some(vec![1]));
        assert_eq!(alexander_polynomial(&single_loop(true)), Some(vec![1]));
        let (p, _) = three_strands();
        assert_eq!(knot_determinant(&p), 1);
        let mut nan = straight(10);
        nan[4] = [f64::NAN; 3];
        assert_eq!(knot_determinant(&nan), 1);
    }

    #[test]
    fn overhand_is_a_trefoil_and_flipping_one_crossing_unties_it() {
        let (p, _) = overhand(None);
        assert_eq!(knot_determinant(&p), 3);
        assert_eq!(alexander_polynomial(&p), Some(vec![1, -1, 1]));
        for k in 0..3 {
            let (p, _) = overhand(Some(k));
            assert_eq!(knot_determinant(&p), 1, "flip {k}");
            assert_eq!(alexander_polynomial(&p), Some(vec![1]), "flip {k}");
        }
    }

    #[test]
    fn parametric_knots() {
        let t = torus(3.0, 0.01);
        assert!(t.len() <= 256, "{}", t.len());
        assert_eq!(find_crossings(&t).len(), 3);
        assert_eq!(knot_determinant(&t), 3);
        assert_eq!(alexander_polynomial(&t), Some(vec![1, -1, 1]));
        let f = figure_eight(0.01);
        assert_eq!(knot_determinant(&f), 5);
        assert_eq!(alexander_polynomial(&f), Some(vec![1, -3, 1]));
        let c = torus(5.0, 0.01);
        assert_eq!(knot_determinant(&c), 5);
        assert_eq!(alexander_polynomial(&c), Some(vec![1, -1, 1, -1, 1]));
    }

    #[test]
    fn mirror_and_connected_sums() {
        let t = open_trefoil(false, 0.0);
        let m = open_trefoil(true, 0.0);
        assert_eq!(knot_determinant(&t), 3);
        assert_eq!(knot_determinant(&m), 3);
        assert_eq!(alexander_polynomial(&m), Some(vec![1, -1, 1]));
        for mirror in [false, true] {
            let mut p = open_trefoil(false, -0.05);
            p.extend(open_trefoil(mirror, 0.05));
            assert_eq!(find_crossings(&p).len(), 6, "mirror {mirror}");
            assert_eq!(knot_determinant(&p), 9, "mirror {mirror}");
            assert_eq!(
                alexander_polynomial(&p),
                Some(vec![1, -2, 3, -2, 1]),
                "mirror {mirror}"
            );
        }
    }

    #[test]
    fn scale_invariance() {
        let base = torus(3.0, 0.01);
        let n = find_crossings(&base).len();
        for k in [1e-3, 1e3] {
            let p: Vec<Point> = base.iter().map(|q| q.map(|c| c * k)).collect();
            assert_eq!(find_crossings(&p).len(), n, "scale {k}");
            assert_eq!(knot_determinant(&p), 3, "scale {k}");
            let g = crate::topology::CableGraph::from_cable(&p, R * k);
            let g0 = crate::topology::CableGraph::from_cable(&base, R);
            assert_eq!(g.crossing_count(), g0.crossing_count(), "scale {k}");
        }
    }

    #[test]
    fn bareiss_and_modular_agree() {
        let m = vec![vec![2i128, -1, 0], vec![-1, 2, -1], vec![0, -1, 2]];
        assert_eq!(bareiss(m.clone()), Some(4));
        assert_eq!(det_mod_p(m), 4);
        let m = vec![vec![0i128, 1], vec![1, 0]];
        assert_eq!(bareiss(m.clone()), Some(-1));
        assert_eq!(det_mod_p(m), 1);
    }
}
