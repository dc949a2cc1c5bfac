//! Helpers shared by the launcher's integration tests (each test file uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub mod stack;

/// The workspace root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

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

/// Builds the binaries of `packages` (one binary each, named like the package): see
/// [`build`].
pub fn built_binaries(packages: &[&str]) -> PathBuf {
    build(packages, packages)
}

/// Builds `binaries`, each in whichever workspace package has it (`cargo metadata` tells; a
/// binary may move between packages): see [`build`].
pub fn built_executables(binaries: &[&str]) -> PathBuf {
    let packages = packages_of(binaries);
    let packages: Vec<&str> = packages.iter().map(String::as_str).collect();
    build(&packages, binaries)
}

/// The workspace packages holding `binaries`, each once. Without cargo, or for a binary no
/// package has, the binary's own name: [`build`] then says what is missing.
fn packages_of(binaries: &[&str]) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let metadata = Command::new(&cargo)
        .current_dir(repo_root())
        .args([
            "metadata",
            "--no-deps",
            "--offline",
            "--format-version",
            "1",
        ])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| serde_json::from_slice::<serde_json::Value>(&o.stdout).ok());
    let owner = |binary: &str| -> Option<String> {
        metadata.as_ref()?["packages"]
            .as_array()?
            .iter()
            .find(|package| {
                package["targets"].as_array().is_some_and(|targets| {
                    targets.iter().any(|t| {
                        t["name"] == binary
                            && t["kind"]
                                .as_array()
                                .is_some_and(|k| k.iter().any(|k| k == "bin"))
                    })
                })
            })?["name"]
            .as_str()
            .map(str::to_string)
    };
    let mut packages: Vec<String> = vec![];
    for binary in binaries {
        let package = owner(binary).unwrap_or_else(|| binary.to_string());
        if !packages.contains(&package) {
            packages.push(package);
        }
    }
    packages
}

/// Builds every binary of `packages` with `cargo build --bins` in the profile this test was
/// built with, a no-op when they are fresh, and returns their directory, where `binaries` must
/// then be. Without cargo at hand (the test executable run by hand) existing binaries are used
/// as they are; missing ones fail the test with the command to run.
fn build(packages: &[&str], binaries: &[&str]) -> PathBuf {
    let dir = profile_dir();
    let profile = match dir.file_name().and_then(|n| n.to_str()) {
        Some("debug") => "dev".to_string(),
        Some(other) => other.to_string(),
        None => panic!("cannot tell the profile from {}", dir.display()),
    };
    let command = format!(
        "cargo build --bins --profile {profile} {}",
        packages
            .iter()
            .map(|p| format!("-p {p}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = Command::new(&cargo);
    build
        .current_dir(repo_root())
        .args(["build", "--quiet", "--bins", "--profile", &profile]);
    for p in packages {
        build.args(["-p", p]);
    }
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
