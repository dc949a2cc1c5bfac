//! The cable as it lies now, kept in the run folder once a second, so that a world process that
//! is killed and restarted resumes the cable where it was (as a real table would keep it)
//! instead of generating the knot afresh: the planner's state then still matches the cable,
//! and the restart takes no knot generation (seconds on a busy machine).
//!
//! The file: a header line (`untangle world state v1 tier T seed S`), the segments' rest
//! lengths on one line, then one sphere centre per line, metres. Anything else, or another
//! knot, is not resumed from.

use std::path::Path;

use sim::cable::{Cable, CableParams};
use sim::grasp::JawParams;
use sim::world::World;

const HEADER: &str = "untangle world state v1";

/// Writes `world`'s cable to `path` (aside, then renamed: a reader never sees half a file).
pub fn save(world: &World, tier: u32, seed: u64, path: &Path) -> std::io::Result<()> {
    let cable = world.cable();
    let mut text = format!("{HEADER} tier {tier} seed {seed}\n");
    let rest: Vec<String> = (0..cable.len().saturating_sub(1))
        .map(|j| format!("{:e}", cable.rest_length(j)))
        .collect();
    text.push_str(&rest.join(" "));
    text.push('\n');
    for p in cable.positions() {
        text.push_str(&format!("{:e} {:e} {:e}\n", p[0], p[1], p[2]));
    }
    let aside = path.with_extension("tmp");
    std::fs::write(&aside, text)?;
    std::fs::rename(&aside, path)
}

/// Why a saved state was not resumed from.
#[derive(Debug, thiserror::Error)]
pub enum RestoreError {
    #[error("no saved state")]
    Absent,
    #[error("unreadable: {0}")]
    Io(std::io::Error),
    #[error("not a world state of tier {tier} seed {seed} (header {header:?})")]
    OtherKnot {
        tier: u32,
        seed: u64,
        header: String,
    },
    #[error("malformed at line {0}")]
    Malformed(usize),
    #[error("the saved cable is refused: {0}")]
    Cable(String),
}

/// The world of the cable saved at `path` for the knot (`tier`, `seed`), no tool holding it.
pub fn restore(
    path: &Path,
    tier: u32,
    seed: u64,
    params: &CableParams,
    jaw: JawParams,
) -> Result<World, RestoreError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(RestoreError::Absent),
        Err(e) => return Err(RestoreError::Io(e)),
    };
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header != format!("{HEADER} tier {tier} seed {seed}") {
        return Err(RestoreError::OtherKnot {
            tier,
            seed,
            header: header.to_string(),
        });
    }
    let numbers = |line: &str, n: usize| -> Result<Vec<f64>, RestoreError> {
        line.split_whitespace()
            .map(|v| v.parse::<f64>().map_err(|_| RestoreError::Malformed(n)))
            .collect()
    };
    let rest = numbers(lines.next().unwrap_or_default(), 2)?;
    let mut points = vec![];
    for (i, line) in lines.enumerate() {
        match numbers(line, i + 3)?.as_slice() {
            [x, y, z] => points.push([*x, *y, *z]),
            _ => return Err(RestoreError::Malformed(i + 3)),
        }
    }
    if rest.len() + 1 != points.len() {
        return Err(RestoreError::Malformed(2));
    }
    let mut cable =
        Cable::new(params.clone(), &points).map_err(|e| RestoreError::Cable(e.to_string()))?;
    cable.set_rest_lengths(&rest);
    Ok(World::new(cable, jaw, seed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::knots::Tier;

    #[test]
    fn a_saved_cable_is_resumed_as_it_was_and_only_for_its_knot() {
        let params = CableParams::default();
        let world = World::new(
            test_support::knots::knot(Tier::T1, 3).cable,
            JawParams::default(),
            3,
        );
        let dir = test_support::temp_dir("world_state");
        let path = dir.path().join("world_state.txt");
        save(&world, 1, 3, &path).unwrap();
        let back = restore(&path, 1, 3, &params, JawParams::default()).unwrap();
        assert_eq!(back.positions(), world.positions());
        for j in 0..world.cable().len() - 1 {
            assert_eq!(back.cable().rest_length(j), world.cable().rest_length(j));
        }
        assert!(matches!(
            restore(&path, 1, 4, &params, JawParams::default()),
            Err(RestoreError::OtherKnot { .. })
        ));
        std::fs::write(&path, "untangle world state v1 tier 1 seed 3\n0.1 x\n").unwrap();
        assert!(matches!(
            restore(&path, 1, 3, &params, JawParams::default()),
            Err(RestoreError::Malformed(2))
        ));
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(
            restore(&path, 1, 3, &params, JawParams::default()),
            Err(RestoreError::Absent)
        ));
    }
}
