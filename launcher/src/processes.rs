//! The process set: which of the graph's processes to start, with which binaries, arguments
//! and watchdogs.

use std::path::{Path, PathBuf};
use std::time::Duration;

use process_graph::{Host, Layout, PROCESSES, Process};
use stack_config::{CameraBackend, HostsMode, StackConfig};

use crate::cli::Options;

#[derive(Debug, Clone, PartialEq)]
pub struct ChildSpec {
    pub process: &'static Process,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub watchdog: Option<Duration>,
}

impl ChildSpec {
    pub fn name(&self) -> &'static str {
        self.process.binary
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SetError {
    #[error(
        "no executable {} (build it with `cargo build --bins`, or point --bin-dir at it)",
        program.display()
    )]
    NotExecutable { program: PathBuf },
    #[error(
        "--host perception starts the perception PC's share of a stack on two PCs, and \
         hosts.mode is \"one\" (everything runs on this PC)"
    )]
    NotTwoHosts,
}

/// The launcher's PC in the stack: all of it, or its share of two.
pub fn layout(options: &Options, config: &StackConfig) -> Result<Layout, SetError> {
    match (config.hosts.mode, options.host) {
        (HostsMode::One, Host::Robot) => Ok(Layout::OneHost),
        (HostsMode::One, Host::Perception) => Err(SetError::NotTwoHosts),
        (HostsMode::Two, host) => Ok(Layout::TwoHosts(host)),
    }
}

/// The processes to start, in start order: this PC's share (`layout`). A simulation-only
/// process (the world: the simulated robot and cable) is in the default set only when the
/// camera renders it (`camera.backend = "sim"`), and the recorder only when asked for
/// (`record.enabled` or `--record`); `--only` picks from all of them, in start order whatever
/// order it lists them.
pub fn process_set(
    options: &Options,
    config: &StackConfig,
    bin_dir: &Path,
) -> Result<Vec<ChildSpec>, SetError> {
    let layout = layout(options, config)?;
    let wanted = PROCESSES.iter().copied().filter(|p| match &options.only {
        Some(only) => only.contains(p),
        None => {
            p.runs_in(layout)
                && (!p.sim_only || config.camera.backend == CameraBackend::Sim)
                && (!p.on_demand || options.record || config.record.enabled)
        }
    });
    let mut set = Vec::with_capacity(PROCESSES.len());
    for process in wanted {
        let program = bin_dir.join(process.binary);
        if !is_executable(&program) {
            return Err(SetError::NotExecutable { program });
        }
        let mut args = vec![];
        if let Some(config) = &options.config {
            args.push("--config".to_string());
            args.push(config.to_string_lossy().into_owned());
        }
        // Every process takes it (`stack_config::cli::ConfigArgs`): arm_proc then streams no
        // goal, and the planner refuses to go on beside an arm_proc that would.
        if options.dry_run {
            args.push("--dry-run".to_string());
        }
        if process.ends_episode {
            args.extend(options.planner_args.iter().cloned());
        }
        set.push(ChildSpec {
            process,
            program,
            args,
            watchdog: options.watchdog.then_some(process.watchdog.interval),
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
    use crate::cli::ProcessList;
    use stack_config::DEFAULT_TOML;

    /// A folder of stand-in binaries, removed with the returned guard.
    fn bin_dir(tag: &str) -> (test_support::TempDir, PathBuf) {
        let guard = test_support::temp_dir(&format!("launcher_set_{tag}"));
        let dir = guard.path().to_path_buf();
        for p in process_graph::binaries() {
            let path = dir.join(p);
            std::fs::write(&path, "#!/bin/sh\n").unwrap();
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        (guard, dir)
    }

    fn names(set: &[ChildSpec]) -> Vec<&str> {
        set.iter().map(|c| c.name()).collect()
    }

    #[test]
    fn the_world_only_with_the_sim_camera() {
        let (_guard, dir) = bin_dir("world");
        let sim = StackConfig::defaults().unwrap();
        let set = process_set(&Options::default(), &sim, &dir).unwrap();
        assert_eq!(
            names(&set),
            [
                "world",
                "arm_proc",
                "camera_proc",
                "perception_proc",
                "planner_proc"
            ]
        );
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
            only: Some(ProcessList(vec![
                &process_graph::CAMERA,
                &process_graph::WORLD,
            ])),
            ..Options::default()
        };
        assert_eq!(
            names(&process_set(&only, &camera, &dir).unwrap()),
            ["world", "camera_proc"]
        );
    }

    #[test]
    fn the_recorder_only_when_asked_for() {
        let (_guard, dir) = bin_dir("record");
        let config = StackConfig::defaults().unwrap();
        assert!(!config.record.enabled);
        let flag = Options {
            record: true,
            ..Options::default()
        };
        let everything: Vec<_> = PROCESSES
            .iter()
            .filter(|p| p.runs_in(Layout::OneHost))
            .map(|p| p.binary)
            .collect();
        assert_eq!(
            names(&process_set(&flag, &config, &dir).unwrap()),
            everything
        );
        let enabled =
            StackConfig::from_toml_str(&DEFAULT_TOML.replace("enabled = false", "enabled = true"))
                .unwrap();
        let set = process_set(&Options::default(), &enabled, &dir).unwrap();
        assert_eq!(names(&set), everything);
        assert_eq!(set[1].name(), "record_proc", "up before what it records");
    }

    #[test]
    fn arguments_and_watchdogs() {
        let (_guard, dir) = bin_dir("args");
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
        let dry = Options {
            dry_run: true,
            ..options.clone()
        };
        let set = process_set(&dry, &config, &dir).unwrap();
        assert!(
            set.iter()
                .all(|c| c.args[..3] == ["--config", "/etc/untangle/stack.toml", "--dry-run"]),
            "every process is told"
        );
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
    }

    #[test]
    fn each_pc_of_two_starts_its_share_with_its_gateway() {
        let (_guard, dir) = bin_dir("hosts");
        let two =
            StackConfig::from_toml_str(&DEFAULT_TOML.replace("mode = \"one\"", "mode = \"two\""))
                .unwrap();
        let robot = process_set(&Options::default(), &two, &dir).unwrap();
        assert_eq!(
            names(&robot),
            [
                "world",
                "arm_proc",
                "camera_proc",
                "robot_gateway",
                "planner_proc"
            ]
        );
        let on_perception = Options {
            host: Host::Perception,
            ..Options::default()
        };
        let perception = process_set(&on_perception, &two, &dir).unwrap();
        assert_eq!(
            names(&perception),
            ["perception_proc", "perception_gateway"]
        );
        // One PC: no gateway, and no perception PC to start the share of.
        let one = StackConfig::defaults().unwrap();
        let all = process_set(&Options::default(), &one, &dir).unwrap();
        assert!(!names(&all).iter().any(|n| n.ends_with("_gateway")));
        assert_eq!(
            process_set(&on_perception, &one, &dir).unwrap_err(),
            SetError::NotTwoHosts
        );
    }

    #[test]
    fn a_missing_binary_is_named() {
        let config = StackConfig::defaults().unwrap();
        let e =
            process_set(&Options::default(), &config, Path::new("/nonexistent/bin")).unwrap_err();
        assert_eq!(
            e,
            SetError::NotExecutable {
                program: PathBuf::from("/nonexistent/bin/world")
            }
        );
    }
}
