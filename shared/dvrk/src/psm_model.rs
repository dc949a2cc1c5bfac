//! A PSM joint model: each joint follows its setpoint with a first-order lag and the arm faults,
//! as the dVRK does, when the tracking error exceeds the dVRK's tolerances. Used in-process (the
//! arm's `sim` backend) and served over UDP as the simulated robot.

use crate::kinematics::{JAW_LIMITS, JOINT_LIMITS, Joints, TRACKING_TOLERANCE};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PsmModel {
    pub position: Joints,
    pub velocity: Joints,
    pub jaw: f64,
    pub setpoint: Joints,
    pub jaw_setpoint: f64,
    /// Time constant of the lag, seconds.
    pub lag_s: f64,
    /// Set when the tracking error exceeded a tolerance: the arm then holds where it is.
    pub fault: Option<TrackingFault>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingFault {
    pub joint: usize,
    pub error: f64,
}

impl PsmModel {
    pub fn new(position: Joints, jaw: f64, lag_s: f64) -> Self {
        Self {
            position,
            velocity: [0.0; 6],
            jaw,
            setpoint: position,
            jaw_setpoint: jaw,
            lag_s: lag_s.max(1e-4),
            fault: None,
        }
    }

    /// A new setpoint (servo_jp): applied as given, like the dVRK's PID, clamped to the limits.
    pub fn servo(&mut self, setpoint: &Joints) {
        if self.fault.is_some() {
            return;
        }
        for (j, s) in self.setpoint.iter_mut().enumerate() {
            *s = setpoint[j].clamp(JOINT_LIMITS[j].0, JOINT_LIMITS[j].1);
        }
    }

    pub fn servo_jaw(&mut self, jaw: f64) {
        if self.fault.is_none() {
            self.jaw_setpoint = jaw.clamp(JAW_LIMITS.0, JAW_LIMITS.1);
        }
    }

    /// Advances the model by `dt` seconds (exact discretisation of the lag).
    pub fn step(&mut self, dt: f64) {
        if self.fault.is_some() {
            self.velocity = [0.0; 6];
            return;
        }
        let k = 1.0 - (-dt / self.lag_s).exp();
        for j in 0..6 {
            let error = self.setpoint[j] - self.position[j];
            if error.abs() > TRACKING_TOLERANCE[j] {
                self.fault = Some(TrackingFault {
                    joint: j + 1,
                    error,
                });
                self.setpoint = self.position;
                self.velocity = [0.0; 6];
                return;
            }
            let moved = k * error;
            self.position[j] += moved;
            self.velocity[j] = moved / dt.max(1e-9);
        }
        self.jaw += k * (self.jaw_setpoint - self.jaw);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_with_a_lag_and_faults_on_a_jump() {
        let start = [0.0, 0.0, 0.1, 0.0, 0.0, 0.0];
        let mut m = PsmModel::new(start, 0.0, 0.01);
        let mut goal = start;
        goal[0] = 0.1;
        m.servo(&goal);
        m.step(0.01);
        // One time constant: 63% of the way.
        assert!((m.position[0] - 0.1 * (1.0 - (-1.0f64).exp())).abs() < 1e-12);
        for _ in 0..100 {
            m.step(0.001);
        }
        assert!((m.position[0] - 0.1).abs() < 1e-4);
        assert!(m.fault.is_none());
        goal[1] = 0.8; // a 0.8 rad jump in pitch: beyond the 0.5 rad tolerance
        m.servo(&goal);
        m.step(0.001);
        assert_eq!(m.fault.map(|f| f.joint), Some(2));
        let held = m.position;
        m.servo(&start);
        m.step(0.001);
        assert_eq!(m.position, held, "a faulted arm holds");
    }
}
