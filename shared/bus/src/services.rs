//! Every iceoryx2 service name of the stack, in one place. Each data stream is a
//! publish-subscribe service paired with an event service of the same name plus `/event`,
//! through which publishers wake their subscribers.

/// camera_proc -> perception_proc (and the report writer): [`crate::messages::Frame`].
pub const CAMERA_FRAMES: &str = "untangle/camera/frames";
/// planner_proc <-> perception_proc, request/response:
/// [`crate::messages::PerceptionRequest`] -> [`crate::messages::PerceptionResponse`].
pub const PERCEPTION_QUERY: &str = "untangle/perception/query";
/// perception_proc -> record_proc: each answered query with its request,
/// [`crate::messages::PerceptionAnswer`] (request/response traffic is seen by its two ends only).
pub const PERCEPTION_ANSWERS: &str = "untangle/perception/answers";
/// planner_proc -> arm_proc: [`crate::messages::ArmCommand`].
pub const ARM_COMMANDS: &str = "untangle/arm/commands";
/// arm_proc -> planner_proc, camera (simulated gripper rendering), launcher: [`crate::messages::ArmState`].
pub const ARM_STATE: &str = "untangle/arm/state";
/// world -> sim camera, evaluation (simulation only): [`crate::messages::CableState`].
pub const WORLD_CABLE: &str = "untangle/world/cable";

/// Every service the stack opens, for diagnostics and cleanup tools.
pub const ALL: &[&str] = &[
    CAMERA_FRAMES,
    PERCEPTION_QUERY,
    PERCEPTION_ANSWERS,
    ARM_COMMANDS,
    ARM_STATE,
    WORLD_CABLE,
];

/// The event service that wakes the subscribers of `stream`.
pub fn event_name(stream: &str) -> String {
    format!("{stream}/event")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_valid_for_iceoryx2() {
        for (i, a) in ALL.iter().enumerate() {
            assert!(iceoryx2::prelude::ServiceName::new(a).is_ok(), "{a}");
            assert!(iceoryx2::prelude::ServiceName::new(&event_name(a)).is_ok());
            for b in &ALL[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }
}
