//! Small 3-vector helpers on `[f64; 3]` (the crate stays dependency-free and the hot loops stay
//! plain arrays).

use crate::Point;

#[inline]
pub fn add(a: Point, b: Point) -> Point {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn scale(a: Point, s: f64) -> Point {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: Point, b: Point) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: Point, b: Point) -> Point {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub fn norm(a: Point) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn dist(a: Point, b: Point) -> f64 {
    norm(sub(a, b))
}
#[inline]
pub fn lerp(a: Point, b: Point, t: f64) -> Point {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}
/// Unit vector along `a`, or `fallback` when `a` is (nearly) zero.
#[inline]
pub fn normalize_or(a: Point, fallback: Point) -> Point {
    let n = norm(a);
    if n > 1e-300 {
        scale(a, 1.0 / n)
    } else {
        fallback
    }
}
pub fn is_finite(a: Point) -> bool {
    a.iter().all(|c| c.is_finite())
}

/// A rotation as a 3x3 matrix with columns = the rotated frame's x, y, z axes.
pub type Mat3 = [[f64; 3]; 3];

/// `m * v` for a matrix stored by columns.
#[inline]
pub fn rotate(m: &Mat3, v: Point) -> Point {
    add(add(scale(m[0], v[0]), scale(m[1], v[1])), scale(m[2], v[2]))
}
/// `m^T * v`: the frame's coordinates of a vector given in the world.
#[inline]
pub fn unrotate(m: &Mat3, v: Point) -> Point {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}
