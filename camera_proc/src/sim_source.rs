//! The simulated camera (feature `sim`): renders the newest `CableState` of the world at the
//! camera's rate, through the camera model the stack's calibration describes
//! (`calibration::sim_camera`), so pixels and table points relate exactly as the rest of the
//! stack believes. Before the first state nothing is published.

use bus::ipc::{IpcNode, StreamSettings, Subscriber};
use bus::messages::{CableState, FRAME_BYTES, FrameOrigin, GripperPose};
use bus::services;
use calibration::sim_camera::camera_from_calibration;
use platform::clock::monotonic_ns;
use sim::camera::CameraPose;
use sim::marker::MarkerPose;
use sim::{Appearance, CameraModel, GripperView, Point, Scene};
use stack_config::StackConfig;

use crate::source::{FrameSource, SourceError};

/// The part of a cable state the renderer needs, copied out of the shared-memory sample so the
/// sample is released at once.
#[derive(Debug, Default)]
struct Latest {
    seq: u64,
    seed: u64,
    radius: f64,
    nodes: Vec<Point>,
    grippers: [Option<GripperView>; 2],
}

pub struct SimSource {
    // Kept alive: the subscriber's port belongs to this node.
    _node: IpcNode,
    cable: Subscriber<CableState>,
    camera: CameraModel,
    /// The registration marker drawn on PSM1's tool (`camera.sim_marker`).
    marker: bool,
    latest: Option<Latest>,
    appearance: Option<Appearance>,
    frame_index: u64,
    /// The iceoryx2 namespace the cable stream is opened in, for the messages.
    namespace: String,
}

impl SimSource {
    pub fn new(config: &StackConfig) -> Result<Self, String> {
        let mut camera = camera_from_calibration(&config.calibration).map_err(|e| e.to_string())?;
        // The truth a registration finds: the pairs' camera, moved.
        camera.pose = CameraPose {
            offset_m: config.camera.sim_offset_m,
            tilt_rad: config.camera.sim_tilt_deg.map(f64::to_radians),
        };
        let node = IpcNode::new("camera_proc_sim", StreamSettings::from_config(&config.ipc))
            .map_err(|e| e.to_string())?;
        let cable = node
            .subscriber::<CableState>(services::WORLD_CABLE)
            .map_err(|e| e.to_string())?;
        Ok(Self {
            _node: node,
            cable,
            camera,
            marker: config.camera.sim_marker,
            latest: None,
            appearance: None,
            frame_index: 0,
            namespace: config.ipc.namespace.clone(),
        })
    }

    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// Takes the newest state, if one came since the last frame.
    fn update(&mut self) -> Result<(), SourceError> {
        let sample = self
            .cable
            .receive_latest()
            .map_err(|e| SourceError::Skipped(e.to_string()))?;
        let Some(state) = sample else {
            return Ok(());
        };
        let latest = self.latest.get_or_insert_with(Latest::default);
        latest.seq = state.seq;
        latest.seed = state.seed;
        latest.radius = state.radius_m as f64;
        latest.nodes.clear();
        latest
            .nodes
            .extend(state.nodes.iter().map(|n| n.position.map(f64::from)));
        latest.grippers = state.grippers.map(|g| gripper_view(&g));
        if self
            .appearance
            .as_ref()
            .is_none_or(|a| a.seed != state.seed)
        {
            self.appearance = Some(Appearance::from_seed(state.seed));
        }
        Ok(())
    }
}

/// A tool pose with no approach axis (an all-zero pose: no tool reported) is not drawn.
fn gripper_view(g: &GripperPose) -> Option<GripperView> {
    let f = |v: [f32; 3]| v.map(f64::from);
    let approach = f(g.approach);
    if approach == [0.0; 3] {
        return None;
    }
    Some(GripperView {
        tip: f(g.tip),
        approach,
        closing: f(g.closing),
        jaw_angle_rad: g.jaw_angle_rad as f64,
    })
}

impl FrameSource for SimSource {
    fn origin(&self) -> FrameOrigin {
        FrameOrigin::Simulated
    }

    fn fill(&mut self, pixels: &mut [u8; FRAME_BYTES]) -> Result<u64, SourceError> {
        self.update()?;
        let (Some(state), Some(appearance)) = (&self.latest, &self.appearance) else {
            return Err(SourceError::Waiting(format!(
                "no cable state on {} (namespace {}) yet; publishing nothing until the world sends one",
                services::WORLD_CABLE,
                self.namespace
            )));
        };
        let capture = monotonic_ns();
        let scene = Scene {
            nodes: &state.nodes,
            radius: state.radius,
            grippers: state.grippers,
        };
        sim::render(&scene, appearance, &self.camera, self.frame_index, pixels).map_err(|e| {
            SourceError::Skipped(format!("cable state {} not rendered: {e}", state.seq))
        })?;
        if self.marker
            && let Some(marker) = state.grippers[0].as_ref().and_then(MarkerPose::on_tool)
        {
            sim::marker::draw(&marker, &self.camera, pixels);
        }
        self.frame_index += 1;
        Ok(capture)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_tool_poses_are_not_drawn() {
        assert!(gripper_view(&GripperPose::default()).is_none());
        let g = GripperPose {
            approach: [0.0, 0.0, -1.0],
            ..Default::default()
        };
        assert!(gripper_view(&g).is_some());
    }
}
