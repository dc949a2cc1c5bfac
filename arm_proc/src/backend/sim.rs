//! In-process backend: two PSM joint models (first-order lag, tracking-error faults), advanced
//! on every command by the time since the last one. For unit tests and benchmarks.

use dvrk::psm_model::PsmModel;

use super::{ArmBackend, BackendHealth, Measurement};
use crate::trajectory::DualPose;

pub struct SimBackend {
    pub models: [PsmModel; 2],
    last_ns: Option<u64>,
    commands: u64,
}

impl SimBackend {
    pub fn new(start: &DualPose, lag_s: f64) -> Self {
        Self {
            models: [0, 1].map(|i| PsmModel::new(start.joints[i], start.jaws[i], lag_s)),
            last_ns: None,
            commands: 0,
        }
    }
}

impl ArmBackend for SimBackend {
    fn measured(&mut self, now_ns: u64) -> Measurement {
        let mut m = Measurement {
            received_ns: [now_ns; 2],
            ..Default::default()
        };
        for (i, model) in self.models.iter().enumerate() {
            m.pose.joints[i] = model.position;
            m.pose.jaws[i] = model.jaw;
        }
        m
    }

    /// In process, every setpoint reaches the models at once: nothing goes unheard.
    fn command(&mut self, setpoint: &DualPose, _restarted_from_ns: [u64; 2], now_ns: u64) {
        let dt = self
            .last_ns
            .map_or(0.0, |last| now_ns.saturating_sub(last) as f64 * 1e-9);
        self.last_ns = Some(now_ns);
        for (i, model) in self.models.iter_mut().enumerate() {
            model.servo(&setpoint.joints[i]);
            model.servo_jaw(setpoint.jaws[i]);
            if dt > 0.0 {
                model.step(dt);
            }
        }
        self.commands += 1;
    }

    /// The models hold their setpoints by themselves.
    fn withhold(&mut self) {}

    fn health(&self) -> BackendHealth {
        BackendHealth {
            commands_sent: self.commands,
            ..Default::default()
        }
    }

    /// The models are in process: there is no link to re-pin and nothing to refuse.
    fn resync(&mut self, _release_peers: bool) {}
}
