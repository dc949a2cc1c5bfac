//! Cable states as text, one JSON object per line ([`CableSample`]): the held-out states that
//! travel with the models (`models/heldout_states.jsonl`, which their test renders again). The
//! training states are kept in the store (`crate::store`).

use std::fs;
use std::io::Write as _;
use std::path::Path;

use crate::episodes::CableSample;

/// Writes `states` to `path` whole or not at all: a temporary file renamed into place, so a
/// killed run never leaves half an episode that a later run would take as finished.
pub fn write_states(path: &Path, states: &[CableSample]) -> Result<(), String> {
    let tmp = path.with_extension("jsonl.part");
    let mut text = String::new();
    for s in states {
        text.push_str(&serde_json::to_string(s).map_err(|e| format!("{}: {e}", path.display()))?);
        text.push('\n');
    }
    let mut f = fs::File::create(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    f.write_all(text.as_bytes())
        .and_then(|_| f.sync_data())
        .map_err(|e| format!("{}: {e}", tmp.display()))?;
    fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

/// The states of one file written by [`write_states`].
pub fn read_states(path: &Path) -> Result<Vec<CableSample>, String> {
    let text = fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let s: CableSample = serde_json::from_str(l)
                .map_err(|e| format!("{} line {}: {e}", path.display(), i + 1))?;
            check(&s).map_err(|e| format!("{} line {}: {e}", path.display(), i + 1))?;
            Ok(s)
        })
        .collect()
}

/// A state the renderer and the labels can use: at least two finite sphere centres.
fn check(s: &CableSample) -> Result<(), String> {
    if s.points.len() < 2 {
        return Err(format!(
            "{} sphere centres, at least 2 needed",
            s.points.len()
        ));
    }
    if !s.points.iter().flatten().all(|v| v.is_finite()) || !s.radius.is_finite() {
        return Err("a sphere centre or the radius is not finite".into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episodes::{Phase, Source, ToolView};

    /// A folder of its own, removed with the returned guard.
    fn dir(name: &str) -> (test_support::TempDir, std::path::PathBuf) {
        let guard = test_support::temp_dir(&format!("datagen_states_{name}"));
        let d = guard.path().to_path_buf();
        (guard, d)
    }

    #[test]
    fn states_round_trip_and_bad_ones_are_refused_by_line() {
        let (_guard, d) = dir("round_trip");
        let mut a = CableSample::at_rest(
            2,
            7,
            1,
            Source::Policy,
            vec![[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]],
        );
        a.phase = Phase::Approach;
        a.tools[1] = Some(ToolView {
            tip: [0.0, 0.0, 0.01],
            approach: [0.0, 0.0, -1.0],
            closing: [1.0, 0.0, 0.0],
            jaw_angle_rad: 0.5,
        });
        let b = CableSample::at_rest(3, 8, 0, Source::Oracle, vec![[0.0; 3], [0.0, 0.02, 0.0]]);
        let path = d.join("t2_s7.jsonl");
        write_states(&path, &[a.clone(), b.clone()]).unwrap();
        assert_eq!(read_states(&path).unwrap(), vec![a, b]);

        let bad = d.join("bad.jsonl");
        let nan = r#"{"tier":1,"seed":1,"step":0,"source":"oracle","phase":"rest","points":[[0,0,0]],"radius":0.0025,"crossings":0,"tools":[null,null]}"#;
        fs::write(&bad, format!("{nan}\n")).unwrap();
        let e = read_states(&bad).unwrap_err();
        assert!(e.contains("line 1") && e.contains("at least 2"), "{e}");
        fs::write(&bad, "{not json\n").unwrap();
        assert!(read_states(&bad).unwrap_err().contains("line 1"));
    }
}
