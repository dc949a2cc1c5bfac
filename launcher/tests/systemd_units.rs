//! deploy/systemd: the committed units are the ones the process graph generates, byte for
//! byte; `systemd-analyze verify` accepts every unit without a warning, and the units keep what
//! the stack relies on (readiness, watchdogs, restart limits, a shared /tmp and /dev/shm for
//! iceoryx2, the arm's real-time limits).
//!
//! verify checks that each ExecStart= (and ExecStopPost=) executable exists, so the units are
//! copied to a temporary folder with /opt/untangle/bin/ rewritten to the freshly built binaries.
//! It does not check that User=untangle exists (the robot PC creates it from untangle.sysusers;
//! see the README).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use process_graph::PROCESSES;

use crate::common;
use common::{built_binaries, repo_root};

const SYSTEMD_ANALYZE: &str = "/usr/bin/systemd-analyze";

/// Every binary the units run that the suite builds: the processes and what runs after them,
/// but the two-host gateways (their crate is scripts/test_two_hosts.sh's, see scripts/test.sh).
fn unit_binaries() -> Vec<&'static str> {
    PROCESSES
        .iter()
        .filter(|p| !p.two_hosts_only)
        .map(|p| p.binary)
        .chain(
            PROCESSES
                .iter()
                .filter_map(|p| Some(p.after_stop.as_ref()?.binary)),
        )
        .collect()
}

fn units_dir() -> PathBuf {
    repo_root().join("deploy/systemd")
}

fn read_unit(name: &str) -> String {
    std::fs::read_to_string(units_dir().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Every `Key=value` of a unit (comments skipped), values of repeated keys joined by spaces.
fn keys(text: &str) -> BTreeMap<String, String> {
    let mut map: BTreeMap<String, String> = BTreeMap::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with('#') || line.starts_with('[') || line.is_empty() {
            continue;
        }
        let (k, v) = line.split_once('=').expect("Key=value");
        map.entry(k.to_string())
            .and_modify(|old| {
                old.push(' ');
                old.push_str(v);
            })
            .or_insert_with(|| v.to_string());
    }
    map
}

#[test]
fn the_committed_units_are_the_generated_ones() {
    let regenerate = "run `cargo run -p launcher -- units --out deploy/systemd`";
    let generated = launcher::units::all();
    for (name, text) in &generated {
        let committed = std::fs::read(units_dir().join(name)).unwrap_or_default();
        assert!(
            committed == text.as_bytes(),
            "deploy/systemd/{name} is not what the process graph generates: {regenerate}"
        );
    }
    // No unit the graph no longer has.
    for entry in std::fs::read_dir(units_dir()).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if name.ends_with(".service") || name.ends_with(".target") {
            assert!(
                generated.iter().any(|(g, _)| *g == name),
                "deploy/systemd/{name} is not in the process graph: remove it"
            );
        }
    }
}

#[test]
fn systemd_analyze_verify_accepts_the_units() {
    assert!(
        Path::new(SYSTEMD_ANALYZE).exists(),
        "{SYSTEMD_ANALYZE} is missing: install the `systemd` package (scripts/setup.sh does)"
    );
    let built = built_binaries(&unit_binaries());
    let scratch = test_support::temp_dir("untangle_units");
    let dir = scratch.path();
    // The units' binaries: the built ones, and a stand-in executable for each gateway this
    // build left out (what is verified is the unit, and its ExecStart must name an executable).
    let bin_dir = dir.join("bin");
    std::fs::create_dir_all(&bin_dir).unwrap();
    for p in PROCESSES {
        let binaries = std::iter::once(p.binary).chain(p.after_stop.as_ref().map(|s| s.binary));
        for b in binaries {
            let target = bin_dir.join(b);
            if built.join(b).exists() {
                std::os::unix::fs::symlink(built.join(b), &target).unwrap();
            } else {
                assert!(p.two_hosts_only, "{b} was not built");
                std::fs::write(&target, "#!/bin/sh\n").unwrap();
                use std::os::unix::fs::PermissionsExt;
                std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o755)).unwrap();
            }
        }
    }
    let mut files = vec![];
    for name in PROCESSES
        .iter()
        .map(|p| p.unit)
        .chain([process_graph::TARGET.unit])
    {
        let text = read_unit(name).replace(
            "/opt/untangle/bin/",
            &format!("{}/", bin_dir.to_string_lossy()),
        );
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        files.push(path);
    }
    let out = Command::new(SYSTEMD_ANALYZE)
        .args(["verify", "--man=no"])
        .args(&files)
        .output()
        .expect("run systemd-analyze");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "systemd-analyze verify: {}\nstderr:\n{stderr}\nstdout:\n{stdout}",
        out.status
    );
    // verify warns (unknown keys, bad values) on stderr and still exits 0.
    let about_units: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("untangle") || l.contains(&*dir.to_string_lossy()))
        .collect();
    assert!(
        about_units.is_empty(),
        "systemd-analyze verify warns about the units:\n{stderr}"
    );
}

#[test]
fn the_units_keep_what_the_stack_relies_on() {
    for p in PROCESSES {
        let (unit, binary) = (p.unit, p.binary);
        let k = keys(&read_unit(unit));
        let get = |key: &str| k.get(key).map(String::as_str).unwrap_or("");
        let exec = format!("/opt/untangle/bin/{binary} --config /etc/untangle/stack.toml");
        // Where each writes what it keeps: the planner its episode, the recorder its files.
        let exec = match binary {
            "planner_proc" => format!("{exec} --run-dir /var/lib/untangle/episode"),
            "record_proc" => format!("{exec} --dir /var/lib/untangle/recordings"),
            _ => exec,
        };
        if matches!(binary, "planner_proc" | "record_proc") {
            assert_eq!(
                get("StateDirectory"),
                "untangle",
                "{unit}: /var/lib/untangle"
            );
        }
        assert_eq!(get("ExecStart"), exec, "{unit}");
        for (key, want) in [
            ("Restart", "on-failure"),
            ("RestartSec", "1"),
            ("StartLimitIntervalSec", "60"),
            ("StartLimitBurst", "5"),
            ("PartOf", "untangle.target"),
            ("User", "untangle"),
            ("WorkingDirectory", "/opt/untangle"),
            ("NoNewPrivileges", "yes"),
            ("ProtectSystem", "strict"),
            ("ProtectHome", "yes"),
            ("PrivateTmp", "no"),
        ] {
            assert_eq!(get(key), want, "{unit}: {key}");
        }
        // iceoryx2 must be shared between the processes, and writable.
        let rw = get("ReadWritePaths");
        assert!(
            rw.split_whitespace().any(|p| p == "/dev/shm")
                && rw.split_whitespace().any(|p| p == "/tmp/iceoryx2"),
            "{unit}: ReadWritePaths={rw}"
        );
        for forbidden in ["PrivateDevices", "DynamicUser", "RemoveIPC", "Requires"] {
            assert!(
                !k.contains_key(forbidden),
                "{unit}: {forbidden}= breaks the shared memory or restarts (see the README)"
            );
        }
        {
            assert_eq!(get("Type"), "notify", "{unit}");
            assert_eq!(get("NotifyAccess"), "main", "{unit}");
            let want = match binary {
                "arm_proc" => "2",
                // The gateways: one query can hold their loop as it holds perception's.
                "perception_proc" | "robot_gateway" | "perception_gateway" => "15",
                "planner_proc" => "10",
                _ => "5",
            };
            assert_eq!(get("WatchdogSec"), want, "{unit}: WatchdogSec");
            // The launcher gives the same watchdog.
            assert_eq!(
                p.watchdog.interval.as_secs().to_string(),
                want,
                "{unit}: the launcher's watchdog differs"
            );
        }
        let families = get("RestrictAddressFamilies");
        if matches!(binary, "world" | "arm_proc") {
            assert!(families.contains("AF_INET"), "{unit}: UDP to the dVRK");
        }
        if binary == "record_proc" {
            assert!(
                families.contains("AF_INET"),
                "{unit}: TCP for the live view"
            );
        }
        assert!(families.contains("AF_UNIX"), "{unit}: iceoryx2 events");
    }

    let arm = keys(&read_unit("untangle-arm.service"));
    assert_eq!(arm["LimitMEMLOCK"], "infinity");
    assert_eq!(arm["CPUSchedulingPolicy"], "fifo");
    let default_priority = stack_config::StackConfig::defaults()
        .unwrap()
        .arm
        .realtime_priority;
    let rtprio: u32 = arm["LimitRTPRIO"].parse().unwrap();
    assert!(
        rtprio >= default_priority,
        "LimitRTPRIO={rtprio} below arm.realtime_priority = {default_priority}"
    );
    let process_priority: u32 = arm["CPUSchedulingPriority"].parse().unwrap();
    assert!(
        process_priority < default_priority,
        "the loop must outrank the arm's other threads"
    );
    assert!(!arm.contains_key("RestrictRealtime"));

    let perception = keys(&read_unit("untangle-perception.service"));
    assert_eq!(
        perception["Environment"],
        "ORT_DYLIB_PATH=/opt/untangle/lib/libonnxruntime.so"
    );
    assert!(perception["After"].contains("untangle-camera.service"));
    let planner = keys(&read_unit("untangle-planner.service"));
    assert!(planner["After"].contains("untangle-perception.service"));
    assert!(planner["After"].contains("untangle-arm.service"));
    // The report is drawn from the episode's run folder once the planner stops.
    assert_eq!(
        planner["ExecStopPost"],
        "/opt/untangle/bin/report /var/lib/untangle/episode"
    );

    let target = keys(&read_unit("untangle.target"));
    for p in PROCESSES
        .iter()
        .filter(|p| !p.sim_only && !p.on_demand && !p.two_hosts_only)
    {
        assert!(
            target["Wants"].contains(p.unit),
            "untangle.target wants {}",
            p.unit
        );
    }
    // The simulated world joins the target only where it is enabled.
    assert!(!target["Wants"].contains("untangle-world.service"));
    assert_eq!(
        keys(&read_unit("untangle-world.service"))["WantedBy"],
        "untangle.target"
    );
    // So do the gateways of a stack on two PCs, each on its own PC.
    for unit in [
        "untangle-robot-gateway.service",
        "untangle-perception-gateway.service",
    ] {
        assert!(!target["Wants"].contains(unit));
        assert_eq!(keys(&read_unit(unit))["WantedBy"], "untangle.target");
    }
    // So does the recorder, which writes into the state folder.
    assert!(!target["Wants"].contains("untangle-record.service"));
    let record = keys(&read_unit("untangle-record.service"));
    assert_eq!(record["WantedBy"], "untangle.target");
    assert!(record["ExecStart"].ends_with("--dir /var/lib/untangle/recordings"));
}

#[test]
fn the_tmpfiles_entry_is_iceoryx2s_root() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let root = iceoryx2::config::Config::global_config()
        .global
        .root_path()
        .to_string();
    let root = root.trim_end_matches('/');
    assert_eq!(root, "/tmp/iceoryx2", "iceoryx2's default root moved");
    let tmpfiles = read_unit("untangle.tmpfiles");
    assert!(
        tmpfiles
            .lines()
            .any(|l| l.starts_with(&format!("d {root} ")) && l.contains("untangle untangle")),
        "untangle.tmpfiles must create {root} for the stack's user:\n{tmpfiles}"
    );
}
