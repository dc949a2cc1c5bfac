//! Drawing a cable's two ends apart, as a person pulls a knot tight: each end is a clamped
//! segment of a few spheres (a loop slides off an end held as a single point) that moves away
//! from the knot and stops advancing while the cable pulls on it harder than a cap (the
//! grip's limit). Used by the knot tests and benchmarks.

use crate::Point;
use crate::cable::{Cable, Pin};
use crate::v3::{add, normalize_or, scale, sub};

/// Spheres clamped at each end.
pub const CLAMP: usize = 3;

pub struct EndPull {
    base: Vec<Point>,
    dirs: [Point; 2],
    offsets: [Point; 2],
    step: f64,
    cap_n: f64,
    pins: Vec<Pin>,
}

impl EndPull {
    /// Pulls at `speed` (m/s) away from the cable's centroid, in the table plane.
    pub fn new(cable: &Cable, speed: f64, cap_n: f64) -> Self {
        let base = cable.positions().to_vec();
        let n = base.len();
        let centre = scale(
            base.iter().fold([0.0; 3], |a, p| add(a, *p)),
            1.0 / n as f64,
        );
        let flat = |d: Point| normalize_or([d[0], d[1], 0.0], [1.0, 0.0, 0.0]);
        Self {
            dirs: [flat(sub(base[0], centre)), flat(sub(base[n - 1], centre))],
            base,
            offsets: [[0.0; 3]; 2],
            step: speed / cable.params().frame_rate_hz,
            cap_n,
            pins: Vec::with_capacity(2 * CLAMP),
        }
    }

    /// Steps the cable one frame with both ends pulled.
    pub fn step(&mut self, cable: &mut Cable) {
        let n = self.base.len().min(cable.len());
        let r = cable.params().radius;
        self.pins.clear();
        for (side, range, boundary) in [(0, 0..CLAMP, CLAMP - 1), (1, n - CLAMP..n, n - 1 - CLAMP)]
        {
            let from = self.offsets[side];
            if cable.tension(boundary) < self.cap_n {
                self.offsets[side] = add(self.offsets[side], scale(self.dirs[side], self.step));
            }
            for i in range {
                let mut a = add(self.base[i], from);
                let mut b = add(self.base[i], self.offsets[side]);
                a[2] = a[2].max(r);
                b[2] = b[2].max(r);
                self.pins.push(Pin {
                    index: i,
                    from: a,
                    to: b,
                });
            }
        }
        cable.step_frame(&self.pins);
    }

    /// How far each end has moved, metres.
    pub fn travel(&self) -> [f64; 2] {
        self.offsets.map(crate::v3::norm)
    }
}
