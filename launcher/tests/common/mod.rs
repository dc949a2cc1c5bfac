//! Helpers shared by the launcher's integration tests (each test file uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub mod launcher;

pub use test_support::config::repo_root;

/// The directory holding this test's sibling binaries: target/<profile>, the parent of the
/// deps/ folder this test executable runs from. Binaries of other packages are not available
/// through CARGO_BIN_EXE_*, so they are looked up (and built) here.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent()
        .and_then(Path::parent)
        .expect("the test executable lies in target/<profile>/deps")
        .to_path_buf()
}

/// The workspace's binaries `binaries`, built: see [`build`].
pub fn built_binaries(binaries: &[&str]) -> PathBuf {
    build(binaries)
}

/// Builds the workspace as the test command does (`cargo build --workspace --exclude
/// net_gateway --all-targets`, in
/// the profile this test was built with), a no-op when it is fresh, and returns the directory
/// where `binaries` must then be. A narrower build (`--bins -p ...`) would
/// resolve other features than the suite's build and compile a dozen crates again, replacing
/// the binaries the suite built. Without cargo at hand (the test executable run by hand) existing binaries are used
/// as they are; missing ones fail the test with the command to run.
fn build(binaries: &[&str]) -> PathBuf {
    let dir = profile_dir();
    let profile = match dir.file_name().and_then(|n| n.to_str()) {
        Some("debug") => "dev".to_string(),
        Some(other) => other.to_string(),
        None => panic!("cannot tell the profile from {}", dir.display()),
    };
    let command =
        format!("cargo build --workspace --exclude net_gateway --all-targets --profile {profile}");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = Command::new(&cargo);
    build.current_dir(repo_root()).args([
        "build",
        "--quiet",
        "--workspace",
        // As scripts/test.sh: the two-host gateways are their own command's.
        "--exclude",
        "net_gateway",
        "--all-targets",
        "--profile",
        &profile,
    ]);
    // Into the target folder this test was built in.
    if let Some(target) = dir.parent() {
        build.env("CARGO_TARGET_DIR", target);
    }
    let missing = || {
        binaries
            .iter()
            .filter(|b| !dir.join(b).is_file())
            .copied()
            .collect::<Vec<_>>()
    };
    match build.status() {
        Ok(s) if s.success() => {}
        Ok(s) => panic!("`{command}` failed ({s}): this test needs those binaries"),
        Err(e) if missing().is_empty() => {
            eprintln!(
                "cannot run {cargo} ({e}): using the binaries in {}",
                dir.display()
            );
        }
        Err(e) => panic!(
            "cannot run {cargo} ({e}) and {:?} are missing from {}: run `{command}`",
            missing(),
            dir.display()
        ),
    }
    assert!(
        missing().is_empty(),
        "`{command}` succeeded yet {:?} are missing from {}",
        missing(),
        dir.display()
    );
    dir
}
