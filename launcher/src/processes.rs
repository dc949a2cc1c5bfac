//! The process set: which binaries, in which order, with which arguments and watchdogs.

use std::path::{Path, PathBuf};
use std::time::Duration;

use stack_config::{CameraBackend, StackConfig};

use crate::cli::Options;

/// Every process the launcher knows, in start order (producers before their consumers; the
/// planner, which drives an episode, last).
pub const PROCESSES: [&str; 5] = [
    "world",
    "arm_proc",
    "camera_proc",
    "perception_proc",
    "planner_proc",
];

/// The process that ends an episode: its exit with status 0 stops the stack.
pub const PLANNER: &str = "planner_proc";

/// The watchdog interval each process is given (`WATCHDOG_USEC`), the same as `WatchdogSec=` in
/// deploy/systemd. perception_proc's covers a query that waits up to 5 s for its frame and then
/// runs the models; planner_proc's feeds it from a thread while its main loop's heartbeat is
/// younger than its longest primitive wait (planner_proc/src/notify.rs).
pub fn watchdog_of(name: &str) -> Option<Duration> {
    match name {
        "world" | "camera_proc" => Some(Duration::from_secs(5)),
        "arm_proc" => Some(Duration::from_secs(2)),
        "perception_proc" => Some(Duration::from_secs(15)),
        "planner_proc" => Some(Duration::from_secs(10)),
        _ => None,
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ChildSpec {
    pub name: &'static str,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub watchdog: Option<Duration>,
}

/// The processes to start, in start order. The world (the simulated robot and cable) is in the
/// default set only when the camera renders it (`camera.backend = "sim"`); `--only` picks from
/// all five, in start order whatever order it lists them.
pub fn process_set(
    options: &Options,
    config: &StackConfig,
    bin_dir: &Path,
) -> Result<Vec<ChildSpec>, String> {
    let wanted: Vec<&'static str> = match &options.only {
        Some(only) => PROCESSES
            .iter()
            .copied()
            .filter(|p| only.iter().any(|o| o == p))
            .collect(),
        None => PROCESSES
            .iter()
            .copied()
            .filter(|p| *p != "world" || config.camera.backend == CameraBackend::Sim)
            .collect(),
    };
    let mut set = Vec::with_capacity(wanted.len());
    for name in wanted {
        let program = bin_dir.join(name);
        if !is_executable(&program) {
            return Err(format!(
                "no executable {} (build it with `cargo build --bins`, or point --bin-dir at it)",
                program.display()
            ));
        }
        let mut args = vec![];
        if let Some(config) = &options.config {
            args.push("--config".to_string());
            args.push(config.to_string_lossy().into_owned());
        }
        if name == PLANNER {
            args.extend(options.planner_args.iter().cloned());
        }
        set.push(ChildSpec {
            name,
            program,
            args,
            watchdog: if options.watchdog {
                watchdog_of(name)
            } else {
                None
            },
        });
    }
    Ok(set)
}

fn is_executable(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use stack_config::DEFAULT_TOML;

    fn bin_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("launcher_set_{tag}_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for p in PROCESSES {
            let path = dir.join(p);
            std::fs::write(&path, "#!/bin/sh\n").unwrap();
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        dir
    }

    fn names(set: &[ChildSpec]) -> Vec<&str> {
        set.iter().map(|c| c.name).collect()
    }

    #[test]
    fn the_world_only_with_the_sim_camera() {
        let dir = bin_dir("world");
        let sim = StackConfig::defaults().unwrap();
        let set = process_set(&Options::default(), &sim, &dir).unwrap();
        assert_eq!(names(&set), PROCESSES);
        let camera = StackConfig::from_toml_str(
            &DEFAULT_TOML.replace("backend = \"sim\"", "backend = \"opencv\""),
        )
        .unwrap();
        let set = process_set(&Options::default(), &camera, &dir).unwrap();
        assert_eq!(
            names(&set),
            ["arm_proc", "camera_proc", "perception_proc", "planner_proc"]
        );
        // Asked for by name, it starts whatever the camera.
        let only = Options {
            only: Some(vec!["camera_proc".into(), "world".into()]),
            ..Options::default()
        };
        assert_eq!(
            names(&process_set(&only, &camera, &dir).unwrap()),
            ["world", "camera_proc"]
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn arguments_and_watchdogs() {
        let dir = bin_dir("args");
        let config = StackConfig::defaults().unwrap();
        let options = Options {
            config: Some(PathBuf::from("/etc/untangle/stack.toml")),
            planner_args: vec!["--episodes".into(), "3".into()],
            ..Options::default()
        };
        let set = process_set(&options, &config, &dir).unwrap();
        assert_eq!(set[1].args, ["--config", "/etc/untangle/stack.toml"]);
        assert_eq!(
            set[4].args,
            ["--config", "/etc/untangle/stack.toml", "--episodes", "3"]
        );
        assert_eq!(set[0].program, dir.join("world"));
        assert_eq!(set[1].watchdog, Some(Duration::from_secs(2)));
        assert_eq!(set[4].watchdog, Some(Duration::from_secs(10)));
        let quiet = Options {
            watchdog: false,
            ..Options::default()
        };
        assert!(
            process_set(&quiet, &config, &dir)
                .unwrap()
                .iter()
                .all(|c| c.watchdog.is_none())
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_missing_binary_is_named() {
        let config = StackConfig::defaults().unwrap();
        let e =
            process_set(&Options::default(), &config, Path::new("/nonexistent/bin")).unwrap_err();
        assert!(e.contains("/nonexistent/bin/world"), "{e}");
    }
}
