//! Joint-space segments for both arms at once, time-synchronised: every joint of both arms (and
//! both jaws) follows one trapezoidal time-scaling s(t), so all arrive together, and each segment
//! lasts long enough that no joint exceeds its velocity or acceleration limit.

use dvrk::kinematics::{
    ACCELERATION_LIMITS, JAW_ACCELERATION_LIMIT, JAW_VELOCITY_LIMIT, Joints, VELOCITY_LIMITS,
};

/// Both arms' joints and jaws: the unit the loop streams.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DualPose {
    pub joints: [Joints; 2],
    pub jaws: [f64; 2],
}

impl DualPose {
    /// Every coordinate with its velocity and acceleration limit: (value, v_max, a_max).
    fn coordinates(&self) -> impl Iterator<Item = (f64, f64, f64)> + '_ {
        let arms = self.joints.iter().flat_map(|q| {
            q.iter()
                .enumerate()
                .map(|(j, v)| (*v, VELOCITY_LIMITS[j], ACCELERATION_LIMITS[j]))
        });
        let jaws = self
            .jaws
            .iter()
            .map(|v| (*v, JAW_VELOCITY_LIMIT, JAW_ACCELERATION_LIMIT));
        arms.chain(jaws)
    }

    pub fn lerp(&self, to: &DualPose, s: f64) -> DualPose {
        let mut out = *self;
        for a in 0..2 {
            for j in 0..6 {
                out.joints[a][j] = self.joints[a][j] + (to.joints[a][j] - self.joints[a][j]) * s;
            }
            out.jaws[a] = self.jaws[a] + (to.jaws[a] - self.jaws[a]) * s;
        }
        out
    }

    pub fn is_finite(&self) -> bool {
        self.joints
            .iter()
            .flatten()
            .chain(self.jaws.iter())
            .all(|v| v.is_finite())
    }
}

/// Fraction of a segment spent accelerating (and as much decelerating).
const ACCEL_FRACTION: f64 = 0.25;

/// The shortest duration over which a trapezoidal move from `from` to `to` respects every limit.
pub fn min_duration(from: &DualPose, to: &DualPose) -> f64 {
    // With accel time ta = f T: peak velocity = d / (T (1 - f)), acceleration = that / (f T).
    from.coordinates()
        .zip(to.coordinates())
        .map(|((a, v, acc), (b, _, _))| {
            let d = (b - a).abs();
            let by_velocity = d / (v * (1.0 - ACCEL_FRACTION));
            let by_acceleration = (d / (acc * ACCEL_FRACTION * (1.0 - ACCEL_FRACTION))).sqrt();
            by_velocity.max(by_acceleration)
        })
        .fold(0.0, f64::max)
}

/// Trapezoidal time-scaling: s(0) = 0, s(T) = 1, zero velocity at both ends.
pub fn scaling(t: f64, duration: f64) -> f64 {
    if duration <= 0.0 || t >= duration {
        return 1.0;
    }
    if t <= 0.0 {
        return 0.0;
    }
    let ta = ACCEL_FRACTION * duration;
    let peak = 1.0 / (duration - ta);
    let accel = peak / ta;
    if t < ta {
        0.5 * accel * t * t
    } else if t <= duration - ta {
        0.5 * accel * ta * ta + peak * (t - ta)
    } else {
        let left = duration - t;
        1.0 - 0.5 * accel * left * left
    }
}

/// One synchronised move of both arms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub from: DualPose,
    pub to: DualPose,
    pub duration_s: f64,
}

impl Segment {
    /// A segment lasting `wanted_s`, or longer if the limits require.
    pub fn new(from: DualPose, to: DualPose, wanted_s: f64) -> Self {
        Self {
            from,
            to,
            duration_s: wanted_s.max(min_duration(&from, &to)),
        }
    }

    /// The same move at `speed_scale` (0 < s <= 1) of its pace: it lasts 1/s as long, so its
    /// peak velocities are s times and its accelerations s^2 times what they were, never
    /// beyond the limits the segment was made within.
    pub fn slowed(self, speed_scale: f64) -> Self {
        Self {
            duration_s: self.duration_s / speed_scale.clamp(f64::MIN_POSITIVE, 1.0),
            ..self
        }
    }

    pub fn at(&self, t: f64) -> DualPose {
        self.from.lerp(&self.to, scaling(t, self.duration_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slowed to a quarter, the move's fastest step is a quarter of the limit's.
    #[test]
    fn a_slowed_segment_moves_at_that_fraction_of_the_limits() {
        let from = DualPose::default();
        let mut to = from;
        to.joints[0][0] = 1.0;
        let seg = Segment::new(from, to, 0.0);
        let slow = seg.slowed(0.25);
        assert!((slow.duration_s - 4.0 * seg.duration_s).abs() < 1e-12);
        let steps = 4000;
        let fastest = |s: &Segment| {
            (1..=steps)
                .map(|i| {
                    let (t0, t1) = (
                        (i - 1) as f64 * s.duration_s / steps as f64,
                        i as f64 * s.duration_s / steps as f64,
                    );
                    (s.at(t1).joints[0][0] - s.at(t0).joints[0][0]) / (t1 - t0)
                })
                .fold(0.0, f64::max)
        };
        assert!(fastest(&seg) <= VELOCITY_LIMITS[0] * (1.0 + 1e-6));
        assert!((fastest(&slow) - fastest(&seg) / 4.0).abs() < 1e-6);
        assert_eq!(seg.slowed(1.0), seg, "at the full pace, the same segment");
    }

    #[test]
    fn scaling_is_continuous_monotone_and_ends_at_one() {
        let t_end = 2.0;
        let mut last = 0.0;
        for i in 0..=2000 {
            let s = scaling(i as f64 * t_end / 2000.0, t_end);
            assert!(s >= last - 1e-15 && s <= 1.0 + 1e-15);
            assert!(s - last < 1.5 / 2000.0 * (4.0 / 3.0) + 1e-9, "jump at {i}");
            last = s;
        }
        assert_eq!(scaling(t_end, t_end), 1.0);
        assert!((scaling(1.0, t_end) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_segment_never_exceeds_the_velocity_limits() {
        let from = DualPose::default();
        let mut to = DualPose::default();
        to.joints[0][0] = 1.0; // 1 rad of yaw at 1.57 rad/s
        to.joints[1][2] = 0.1; // 10 cm of insertion at 0.2 m/s
        to.jaws[1] = 1.0;
        let seg = Segment::new(from, to, 0.01);
        assert!(seg.duration_s > 0.8);
        let dt = 0.001;
        let mut prev = seg.at(0.0);
        let mut t = dt;
        while t <= seg.duration_s + dt {
            let now = seg.at(t);
            for a in 0..2 {
                for j in 0..6 {
                    let v = (now.joints[a][j] - prev.joints[a][j]).abs() / dt;
                    assert!(
                        v <= VELOCITY_LIMITS[j] * (1.0 + 1e-9),
                        "arm {a} joint {j}: {v}"
                    );
                }
            }
            prev = now;
            t += dt;
        }
        assert_eq!(seg.at(seg.duration_s), to);
    }
}
