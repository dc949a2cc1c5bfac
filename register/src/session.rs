//! The registration on a running stack: PSM1 moved through [`crate::TARGETS`] by arm_proc
//! (`PrimitiveKind::ShowMarker`, with arm_proc's checks and step limits), a camera frame taken
//! at each pose once the arm has settled, the marker found in it, the tool's pose from the
//! arm's forward kinematics (`ArmState`), then the fit. Nothing is written unless the fit is
//! within `calibration.max_rms_error_px`. arm_proc and camera_proc must be up; the planner
//! must not be (it would command the arm too).

use std::path::Path;
use std::time::{Duration, Instant};

use bus::ipc::{IpcError, IpcNode, StreamSettings, Subscriber};
use bus::messages::{ArmAction, ArmState, Frame, PrimitiveKind};
use bus::services;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use planner_proc::ArmLink;
use planner_proc::arm_link::{ArmWait, Outcome};
use stack_config::{Registration, StackConfig};

use crate::{Intrinsics, Observation, RegisterError, TARGETS};

/// The printed marker's side across its black border, metres (`sim::marker` prints this).
pub const MARKER_SIDE_M: f64 = 0.024;
/// Fewer poses with the marker seen than this, and no fit is tried.
pub const MIN_POSES: usize = 8;
/// The first poses all without the marker: the session stops there rather than move the arm
/// through the rest for nothing (no marker on the tool, or the camera looks elsewhere).
pub const GIVE_UP_AFTER: usize = 3;
/// How long the arm is given to settle at a pose before the frame is taken.
const SETTLE: Duration = Duration::from_millis(400);

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("the bus: {0}")]
    Ipc(#[from] IpcError),
    #[error("the arm is not ready after 30 s: {0}")]
    ArmNotReady(String),
    #[error("pose {index} ({target:?}): the arm answered {outcome:?}; stopped (the arm holds)")]
    NotShown {
        index: usize,
        target: [f64; 4],
        outcome: Outcome,
    },
    #[error(
        "no camera frame newer than the arm's pose on {} within 5 s: is camera_proc running?",
        services::CAMERA_FRAMES
    )]
    NoFrame,
    #[error(
        "the marker was found at {seen} of {of} poses, at least {MIN_POSES} are needed: is the \
         DICT_4X4_50 marker {id} on PSM1's tool, and the tool in the camera's view? (last: {last})",
        id = crate::MARKER_ID
    )]
    TooFewSightings {
        seen: usize,
        of: usize,
        last: RegisterError,
    },
    #[error("the fit: {0}")]
    Fit(RegisterError),
    #[error(
        "the fit's reprojection error {rms_px:.3} px exceeds calibration.max_rms_error_px {max} \
         px: nothing written"
    )]
    PoorFit { rms_px: f64, max: f64 },
    #[error("cannot write {path}: {reason}")]
    Write { path: String, reason: String },
}

/// What a registration found, and what it wrote.
#[derive(Debug, Clone)]
pub struct Registered {
    pub registration: Registration,
    /// Poses whose frame showed no marker (index, why).
    pub missed: Vec<(usize, String)>,
}

/// A fit whose reprojection error exceeds `max_px` (`calibration.max_rms_error_px`) is not
/// written: the stack would refuse the file at start anyway. A NaN error is refused too.
fn refuse_a_poor_fit(rms_px: f64, max_px: f64) -> Result<(), SessionError> {
    if rms_px <= max_px {
        Ok(())
    } else {
        Err(SessionError::PoorFit {
            rms_px,
            max: max_px,
        })
    }
}

/// The tool's pose in the table frame, as arm_proc reports it for PSM1.
fn tool_in_table(state: &ArmState) -> Isometry3<f64> {
    let psm = &state.arms[0];
    let r = psm.tip_rotation;
    let m = Matrix3::from_fn(|i, j| r[3 * i + j]);
    Isometry3::from_parts(
        Translation3::from(Vector3::from(psm.tip_position_m)),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)),
    )
}

/// The newest frame captured after `after_ns`, within 5 s.
fn frame_after(frames: &Subscriber<Frame>, after_ns: u64) -> Result<Vec<u8>, SessionError> {
    let end = Instant::now() + Duration::from_secs(5);
    while Instant::now() < end {
        if let Some(f) = frames.receive_latest()?
            && f.capture_time_ns > after_ns
        {
            let len = (f.data_len as usize).min(f.pixels.len());
            return Ok(f.pixels[..len].to_vec());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Err(SessionError::NoFrame)
}

/// The ShowMarker command of one target, PSM1 only.
fn show(target: &[f64; 4]) -> [ArmAction; 2] {
    let [x_m, y_m, z_m, theta_rad] = *target;
    [
        ArmAction {
            active: 1,
            x_m,
            y_m,
            z_m,
            theta_rad,
            ..Default::default()
        },
        ArmAction::default(),
    ]
}

/// Runs the registration on the stack `config` names; writes the file at `out` when the fit
/// is within the limit. `say` hears a line per pose.
pub fn run(
    config: &StackConfig,
    out: &Path,
    say: &mut dyn FnMut(String),
) -> Result<Registered, SessionError> {
    let c = &config.calibration_points;
    let intrinsics = Intrinsics {
        focal_px: c.focal_px,
        principal: c.principal_px,
        width: bus::messages::FRAME_WIDTH,
        height: bus::messages::FRAME_HEIGHT,
    };
    let node = IpcNode::new("register", StreamSettings::from_config(&config.ipc))?;
    let frames = node.subscriber::<Frame>(services::CAMERA_FRAMES)?;
    // An episode of its own: arm_proc executes each id of an episode once.
    let mut arm = ArmLink::open(&node, platform::clock::monotonic_ns())?;
    match arm.wait_for_arm_ready(Duration::from_secs(30))? {
        ArmWait::Ready { dry_run: false } => {}
        ArmWait::Ready { dry_run: true } => {
            return Err(SessionError::ArmNotReady(
                "arm_proc runs a dry run: the arm would not move".into(),
            ));
        }
        other => {
            return Err(SessionError::ArmNotReady(
                other.describe().unwrap_or_default(),
            ));
        }
    }
    let (mut observations, mut missed) = (vec![], vec![]);
    let mut last_miss = None;
    for (index, target) in TARGETS.iter().enumerate() {
        let id = arm.send(PrimitiveKind::ShowMarker, show(target), 0)?;
        let outcome = arm.await_outcome(id, Duration::from_secs(60))?;
        if outcome != Outcome::Done {
            return Err(SessionError::NotShown {
                index,
                target: *target,
                outcome,
            });
        }
        std::thread::sleep(SETTLE);
        let Some(state) = arm.latest_state()? else {
            return Err(SessionError::ArmNotReady(
                "no arm state after a pose".into(),
            ));
        };
        let rgb = frame_after(&frames, state.time_ns)?;
        match crate::detect_marker(&rgb, &intrinsics) {
            Ok(corners) => {
                say(format!("pose {index}: marker found"));
                observations.push(Observation {
                    gripper_in_base: tool_in_table(&state),
                    corners,
                });
            }
            Err(e) => {
                say(format!("pose {index}: {e}"));
                missed.push((index, e.to_string()));
                last_miss = Some(e);
            }
        }
        if observations.is_empty() && missed.len() == GIVE_UP_AFTER {
            break;
        }
    }
    let home = arm.send(PrimitiveKind::Home, [ArmAction::default(); 2], 0)?;
    let _ = arm.await_outcome(home, Duration::from_secs(60))?;
    if observations.len() < MIN_POSES {
        return Err(SessionError::TooFewSightings {
            seen: observations.len(),
            of: observations.len() + missed.len(),
            last: last_miss.unwrap_or(RegisterError::TooFewPoses {
                need: MIN_POSES,
                got: observations.len(),
            }),
        });
    }
    let fit =
        crate::register(&observations, MARKER_SIDE_M, &intrinsics).map_err(SessionError::Fit)?;
    refuse_a_poor_fit(fit.rms_px, c.max_rms_error_px)?;
    let x = fit.camera_in_base;
    let t = x.translation.vector;
    let w = x.rotation.scaled_axis();
    let registration = Registration {
        poses: fit.poses as u32,
        rms_px: fit.rms_px,
        camera: calibration::Pinhole {
            focal_px: c.focal_px,
            principal: c.principal_px,
            centre: [t.x, t.y, t.z],
            rotation: [w.x, w.y, w.z],
        },
    };
    let comment = format!(
        "Camera registration written by `register`: the ArUco marker (DICT_4X4_50 id {}, {} mm)\n\
         on PSM1's tool at {} poses ({} without the marker seen), the camera's pose in the table\n\
         frame fitted to every corner; reprojection error {:.3} px RMS. Include it with\n\
         [calibration] file = \"<this file>\".",
        crate::MARKER_ID,
        MARKER_SIDE_M * 1e3,
        TARGETS.len(),
        missed.len(),
        fit.rms_px
    );
    let text = stack_config::registration::to_toml(&registration, &comment);
    std::fs::write(out, text).map_err(|e| SessionError::Write {
        path: out.display().to_string(),
        reason: e.to_string(),
    })?;
    Ok(Registered {
        registration,
        missed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fit_over_the_limit_or_nan_is_not_written() {
        assert!(refuse_a_poor_fit(0.2, 2.0).is_ok());
        assert!(refuse_a_poor_fit(2.0, 2.0).is_ok());
        let e = refuse_a_poor_fit(2.5, 2.0).unwrap_err();
        assert!(matches!(e, SessionError::PoorFit { .. }));
        assert!(e.to_string().contains("nothing written"), "{e}");
        assert!(refuse_a_poor_fit(f64::NAN, 2.0).is_err());
    }
}
