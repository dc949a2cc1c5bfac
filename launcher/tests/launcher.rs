//! The launcher against real processes and against stand-ins.
//!
//! `real_stack_restart_watchdog_and_shutdown` runs the real world, arm_proc, camera_proc and
//! perception_proc binaries (built by this test through `cargo build --bins` when cargo is at
//! hand, so they are never stale) on their own iceoryx2 namespace and UDP ports. Each reports
//! READY=1 and keeps its watchdog alive through the launcher's notification socket; then
//! (a) perception_proc killed with SIGKILL is restarted and the new one serves;
//! (b) arm_proc stopped with SIGSTOP misses its watchdog, ends by its SIGABRT once continued,
//!     and is replaced;
//! (c) SIGTERM to the launcher stops every child within seconds, the launcher exits 0 and no
//!     dead iceoryx2 node is left.
//! The other tests use shell scripts as the processes: the end of an episode (planner exit 0),
//! giving up after repeated failures.

use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, StreamSettings};
use stack_config::StackConfig;
use test_support::config::{ConfigFile, TestConfig};

use crate::common;
use common::built_binaries;
use common::launcher::{Launcher, alive, exe_name, pid_in, signal};

const REAL_BINARIES: [&str; 4] = ["world", "arm_proc", "camera_proc", "perception_proc"];

/// The default configuration on its own namespace and UDP ports, with the shipped models.
fn write_config(namespace: &str) -> ConfigFile {
    TestConfig::new(namespace)
        .ports([48251, 48252])
        .shipped_models()
        .written()
}

#[test]
fn real_stack_restart_watchdog_and_shutdown() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_launcher_real".into());
    let bin_dir = built_binaries(&REAL_BINARIES);
    let namespace = "t_launcher_real";
    let config_path = write_config(namespace);
    let config = StackConfig::load(&config_path).unwrap();
    let mut launcher = Launcher::start(
        &bin_dir,
        &config_path,
        &["--only", "world,arm_proc,camera_proc,perception_proc"],
    );
    let long = Duration::from_secs(60);

    // Every process reports READY=1 through the launcher's notification socket.
    let mut pids = std::collections::HashMap::new();
    for name in REAL_BINARIES {
        let line = launcher.expect(&format!("{name} ready"), long, |l| {
            l.starts_with(&format!("launcher: {name} ready (pid "))
        });
        pids.insert(name, pid_in(&line));
    }
    // ... and keeps its watchdog alive (perception_proc's 15 s would outlast this test).
    for name in REAL_BINARIES {
        let pid = pids[name];
        launcher.expect_anywhere(&format!("{name}'s first keep-alive"), long, |l| {
            l.starts_with(&format!(
                "launcher: {name} (pid {pid}) keeps its watchdog alive"
            ))
        });
    }
    assert_eq!(
        launcher
            .started
            .iter()
            .map(|(n, _)| n.as_str())
            .collect::<Vec<_>>(),
        REAL_BINARIES,
        "start order"
    );
    for (name, pid) in &pids {
        assert!(alive(*pid), "{name} (pid {pid}) is not running");
        assert_eq!(exe_name(*pid).as_deref(), Some(*name));
    }

    // (a) SIGKILL perception_proc: it is restarted and the new one is up and serving.
    let old = pids["perception_proc"];
    signal(old, libc::SIGKILL);
    launcher.expect("perception_proc's death", long, |l| {
        l.starts_with(&format!(
            "launcher: warning: perception_proc (pid {old}) died after "
        )) && l.ends_with("killed by signal 9 (SIGKILL)")
    });
    let line = launcher.expect("perception_proc's restart", long, |l| {
        l.starts_with("launcher: restarted perception_proc (pid ")
    });
    let new = pid_in(&line);
    assert_ne!(new, old);
    launcher.expect("the new perception_proc ready", long, |l| {
        l.starts_with(&format!("launcher: perception_proc ready (pid {new})"))
    });
    assert!(
        alive(new),
        "the new perception_proc (pid {new}) is not running"
    );
    assert_eq!(exe_name(new).as_deref(), Some("perception_proc"));
    assert!(!alive(old));
    let probe = IpcNode::new("launcher_probe", StreamSettings::from_config(&config.ipc)).unwrap();
    assert!(probe.node_alive("perception_proc").unwrap());
    drop(probe);

    // (b) A hung arm_proc (SIGSTOP: no keep-alives) misses its 2 s watchdog and is replaced.
    let arm = pids["arm_proc"];
    signal(arm, libc::SIGSTOP);
    launcher.expect("arm_proc's watchdog timeout", long, |l| {
        l.starts_with(&format!(
            "launcher: warning: arm_proc (pid {arm}) watchdog timeout"
        ))
    });
    // Woken again (SIGCONT, as after a debugger), it does not carry on: the pending SIGABRT
    // ends it (not iceoryx2's handler, nor an interrupted wait taken for a stop request).
    signal(arm, libc::SIGCONT);
    launcher.expect("arm_proc's death by its SIGABRT", long, |l| {
        l.starts_with(&format!("launcher: warning: arm_proc (pid {arm}) ")) && l.contains("SIGABRT")
    });
    let line = launcher.expect("arm_proc's restart", long, |l| {
        l.starts_with("launcher: restarted arm_proc (pid ")
    });
    let new_arm = pid_in(&line);
    launcher.expect("the new arm_proc ready", long, |l| {
        l.starts_with(&format!("launcher: arm_proc ready (pid {new_arm})"))
    });

    // (c) SIGTERM to the launcher: everything stops, exit 0, no dead node left.
    let t0 = Instant::now();
    signal(launcher.pid(), libc::SIGTERM);
    let status = launcher.wait_exit(Duration::from_secs(30));
    let output = launcher.output();
    eprintln!("{output}");
    assert!(status.success(), "launcher: {status}; output:\n{output}");
    assert!(
        t0.elapsed() < Duration::from_secs(10),
        "stopping took {:?}; output:\n{output}",
        t0.elapsed()
    );
    for (name, pid) in &launcher.started {
        assert!(
            !alive(*pid),
            "{name} (pid {pid}) still running; output:\n{output}"
        );
    }
    assert!(
        output.contains(&format!(
            "launcher: shared memory clean (namespace {namespace})"
        )),
        "{output}"
    );
    assert_eq!(
        output.matches("watchdog timeout").count(),
        1,
        "only the stopped arm_proc misses its watchdog; output:\n{output}"
    );
    // Stopped in reverse start order.
    let stops: Vec<&str> = output
        .lines()
        .filter_map(|l| l.strip_prefix("launcher: stopped "))
        .map(|l| l.split(' ').next().unwrap())
        .collect();
    assert_eq!(
        stops,
        ["perception_proc", "camera_proc", "arm_proc", "world"],
        "{output}"
    );
    let probe = IpcNode::new("launcher_probe", StreamSettings::from_config(&config.ipc)).unwrap();
    assert_eq!(probe.dead_node_names().unwrap(), Vec::<String>::new());
}

/// A folder of shell scripts standing in for the process binaries, removed when dropped.
fn fake_bin_dir(tag: &str, scripts: &[(&str, &str)]) -> test_support::TempDir {
    let dir = test_support::temp_dir(&format!("launcher_fake_{tag}"));
    for (name, body) in scripts {
        let path = dir.path().join(name);
        std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    dir
}

#[test]
fn the_planners_exit_0_ends_the_episode() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_launcher_episode".into());
    let dir = fake_bin_dir(
        "episode",
        &[
            ("world", "exec sleep 600"),
            ("arm_proc", "exec sleep 600"),
            (
                "planner_proc",
                "echo \"$@\" > \"$(dirname \"$0\")/planner_args\"; sleep 0.5; exit 0",
            ),
        ],
    );
    let config = write_config("t_launcher_episode");
    let mut launcher = Launcher::start(
        dir.path(),
        &config,
        &[
            "--only",
            "planner_proc,world,arm_proc",
            "--ready-timeout",
            "0.1",
            "--",
            "--episode",
            "7",
        ],
    );
    let status = launcher.wait_exit(Duration::from_secs(30));
    let output = launcher.output();
    assert!(status.success(), "{status}; output:\n{output}");
    assert!(output.contains("launcher: the episode is over"), "{output}");
    // The stand-ins do not speak sd_notify: each start waited for the ready timeout.
    assert!(
        output.contains("world did not report READY=1 within 0.1 s"),
        "{output}"
    );
    let names: Vec<&str> = launcher.started.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["world", "arm_proc", "planner_proc"], "{output}");
    assert!(
        output.contains("stopped arm_proc") && output.contains("stopped world"),
        "{output}"
    );
    assert!(!output.contains("restart"), "{output}");
    let args = std::fs::read_to_string(dir.path().join("planner_args")).unwrap();
    assert_eq!(
        args.trim(),
        format!("--config {} --episode 7", config.display())
    );
}

#[test]
fn a_process_failing_5_times_in_60_s_stops_the_stack() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_launcher_give_up".into());
    let dir = fake_bin_dir(
        "give_up",
        &[
            ("camera_proc", "exec sleep 600"),
            ("perception_proc", "exit 3"),
        ],
    );
    let config = write_config("t_launcher_give_up");
    let t0 = Instant::now();
    let mut launcher = Launcher::start(
        dir.path(),
        &config,
        &[
            "--only",
            "camera_proc,perception_proc",
            "--ready-timeout",
            "0.1",
        ],
    );
    let status = launcher.wait_exit(Duration::from_secs(40));
    let output = launcher.output();
    assert_eq!(status.code(), Some(1), "{output}");
    assert!(
        output.contains("launcher: error: perception_proc failed 5 times in 60 s"),
        "{output}"
    );
    let delays: Vec<&str> = output
        .lines()
        .filter_map(|l| l.strip_prefix("launcher: restarting perception_proc in "))
        .map(|l| l.split(' ').next().unwrap())
        .collect();
    assert_eq!(delays, ["0.1", "0.2", "0.4", "0.8"], "{output}");
    assert_eq!(
        output.matches("died after").count(),
        5,
        "every death is reported; output:\n{output}"
    );
    assert!(output.contains("exited with status 3"), "{output}");
    // 0.1 + 0.2 + 0.4 + 0.8 s of backoff.
    assert!(t0.elapsed() >= Duration::from_millis(1400), "{output}");
    assert!(output.contains("stopped camera_proc"), "{output}");
}
