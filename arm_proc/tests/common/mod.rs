//! Helpers of the tests that run the real arm_proc binary.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The arm_proc child, killed when the test ends however it ends (a panicking test must not
/// leave a process streaming to the robot).
pub struct ArmProc(pub Child);

impl Drop for ArmProc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub fn start_arm(config: &Path) -> ArmProc {
    ArmProc(
        Command::new(env!("CARGO_BIN_EXE_arm_proc"))
            .arg("--config")
            .arg(config)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start arm_proc"),
    )
}

/// The default configuration with `edits` (from, to) applied, written to a temporary file.
pub fn write_config(name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = shared::config::DEFAULT_TOML.to_string();
    for (from, to) in edits {
        assert!(
            text.contains(from),
            "the default configuration has no {from:?}"
        );
        text = text.replace(from, to);
    }
    let path = std::env::temp_dir().join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("write the test configuration");
    path
}
