//! What the evaluation's binaries read from their command lines: tiers and policies as the
//! paper names them.

use sim::knots::Tier;
use stack_config::Policy;

use crate::{GraspNoise, TrialPolicy};

/// The paper's four policies, in Table I's order.
pub const POLICIES: [Policy; 4] = [Policy::H, Policy::HL, Policy::HS, Policy::HLS];

/// A tier by its number, 1 to 5.
pub fn parse_tier(s: &str) -> Result<Tier, String> {
    s.trim()
        .parse()
        .ok()
        .and_then(Tier::from_number)
        .ok_or(format!("bad tier {s:?} (1 to 5)"))
}

/// A policy by its name in the paper (H, H+L, H+S or H+L+S), or O: the same planner with the
/// simulator's ground truth for perception, or O+3px / O+10px: O with Gaussian noise on its
/// grasp points.
pub fn parse_policy(s: &str) -> Result<TrialPolicy, String> {
    if s == TrialPolicy::Oracle.name() {
        return Ok(TrialPolicy::Oracle);
    }
    if let Some(noisy) = GraspNoise::ALL
        .into_iter()
        .map(TrialPolicy::NoisyOracle)
        .find(|p| p.name() == s)
    {
        return Ok(noisy);
    }
    POLICIES
        .into_iter()
        .find(|p| p.name() == s)
        .map(TrialPolicy::Learned)
        .ok_or(format!(
            "bad policy {s:?} (H, H+L, H+S, H+L+S, O, O+3px or O+10px)"
        ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiers_and_policies_by_their_names() {
        assert_eq!(parse_tier("3"), Ok(Tier::T3));
        assert_eq!(parse_tier(" 5"), Ok(Tier::T5));
        assert!(parse_tier("0").is_err());
        assert!(parse_tier("6").is_err());
        assert!(parse_tier("x").is_err());
        let learned = |p| Ok(TrialPolicy::Learned(p));
        assert_eq!(parse_policy("H"), learned(Policy::H));
        assert_eq!(parse_policy("H+L"), learned(Policy::HL));
        assert_eq!(parse_policy("H+S"), learned(Policy::HS));
        assert_eq!(parse_policy("H+L+S"), learned(Policy::HLS));
        assert_eq!(parse_policy("O"), Ok(TrialPolicy::Oracle));
        assert_eq!(
            parse_policy("O+3px"),
            Ok(TrialPolicy::NoisyOracle(GraspNoise::Px3))
        );
        assert_eq!(
            parse_policy("O+10px"),
            Ok(TrialPolicy::NoisyOracle(GraspNoise::Px10))
        );
        assert!(parse_policy("O+5px").is_err());
        assert!(parse_policy("HLS").is_err());
        assert!(parse_policy("o").is_err());
    }
}
