//! Command intake: each command is executed at most once and only after validation.

use bus::messages::{ArmCommand, CommandRejection, PrimitiveKind, TableBounds};

#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Safe to execute.
    Accept(PrimitiveKind),
    /// Refused; the arm does not move for it.
    Reject(CommandRejection),
    /// Already seen (same or older id in this episode): ignored, never executed twice.
    Duplicate,
}

#[derive(Debug)]
pub struct CommandIntake {
    bounds: TableBounds,
    /// (episode, highest command id seen).
    last: Option<(u64, u64)>,
}

impl CommandIntake {
    pub fn new(bounds: TableBounds) -> Self {
        Self { bounds, last: None }
    }

    pub fn review(&mut self, command: &ArmCommand) -> Decision {
        if let Some((episode, id)) = self.last
            && episode == command.episode_id
            && command.command_id <= id
        {
            return Decision::Duplicate;
        }
        self.last = Some((command.episode_id, command.command_id));
        match command.validate(&self.bounds) {
            Ok(kind) => Decision::Accept(kind),
            Err(reason) => Decision::Reject(reason),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::messages::ArmAction;
    use stack_config::StackConfig;

    fn intake() -> CommandIntake {
        CommandIntake::new(StackConfig::defaults().unwrap().workspace.table)
    }

    #[test]
    fn accepts_once_refuses_bad_and_ignores_replays() {
        let mut intake = intake();
        let hold = ArmCommand {
            command_id: 1,
            episode_id: 7,
            primitive: PrimitiveKind::Hold.code(),
            ..Default::default()
        };
        assert_eq!(intake.review(&hold), Decision::Accept(PrimitiveKind::Hold));
        assert_eq!(intake.review(&hold), Decision::Duplicate);
        let mut bad = ArmCommand {
            command_id: 2,
            ..hold
        };
        bad.primitive = PrimitiveKind::NodeDeletion.code();
        bad.actions[0] = ArmAction {
            active: 1,
            x_m: f64::NAN,
            grasp: 1,
            ..Default::default()
        };
        assert!(matches!(intake.review(&bad), Decision::Reject(_)));
        // A new episode starts its ids again.
        let next_episode = ArmCommand {
            episode_id: 8,
            ..hold
        };
        assert_eq!(
            intake.review(&next_episode),
            Decision::Accept(PrimitiveKind::Hold)
        );
    }
}
