//! The systemd units of deploy/systemd, generated from the process graph:
//! `launcher units --out deploy/systemd`. What differs between processes comes from
//! `process_graph`; what every unit has (the user, the sandbox, iceoryx2's shared folders) is
//! written here once.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

use process_graph::{Id, PROCESSES, Process, Readiness, TARGET, WriteExecute};

/// Where the robot PC has the binaries.
pub const BIN_DIR: &str = "/opt/untangle/bin";
/// The configuration every unit passes.
pub const CONFIG: &str = "/etc/untangle/stack.toml";
const DOCUMENTATION: &str = "file:///opt/untangle/deploy/systemd/README.md";
const DESCRIPTION: &str = "Cable untangling stack: ";
/// The width the comments are wrapped to, "# " included.
const WIDTH: usize = 96;

/// Every unit as (file name, contents): the services in start order, then the target.
pub fn all() -> Vec<(&'static str, String)> {
    PROCESSES
        .iter()
        .map(|p| (p.unit, service(p)))
        .chain([(TARGET.unit, target())])
        .collect()
}

#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {source}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    pub source: std::io::Error,
}

/// Writes [`all`] into `dir` (created if missing); returns the files written.
pub fn write_all(dir: &Path) -> Result<Vec<PathBuf>, WriteError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteError {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut written = vec![];
    for (name, text) in all() {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|source| WriteError {
            path: path.clone(),
            source,
        })?;
        written.push(path);
    }
    Ok(written)
}

/// `text` as `#` comment lines, each paragraph (a line of `text`) wrapped.
fn comment(out: &mut String, text: &str) {
    let options = textwrap::Options::new(WIDTH)
        .initial_indent("# ")
        .subsequent_indent("# ")
        .break_words(false);
    for paragraph in text.lines() {
        for line in textwrap::wrap(paragraph, &options) {
            out.push_str(&line);
            out.push('\n');
        }
    }
}

fn line(out: &mut String, key: &str, value: impl std::fmt::Display) {
    let _ = writeln!(out, "{key}={value}");
}

/// A systemd time span: whole seconds as a plain number, like the units always had.
fn span(d: Duration) -> String {
    if d.subsec_nanos() == 0 {
        d.as_secs().to_string()
    } else {
        format!("{}ms", d.as_millis())
    }
}

fn units(ids: &[Id]) -> String {
    ids.iter()
        .map(|id| id.process().unit)
        .collect::<Vec<_>>()
        .join(" ")
}

/// What every service has after its own settings: the user, its state folder, and a sandbox
/// that still shares iceoryx2's folders between the processes.
const COMMON: &str = "\
User=untangle
Group=untangle
WorkingDirectory=/opt/untangle
# /var/lib/untangle, writable, owned by the user (journals, runs).
StateDirectory=untangle
# iceoryx2 keeps its shared memory in /dev/shm and its node and service files (and event
# sockets) under /tmp/iceoryx2: every process of the stack must see the same ones, so no
# PrivateTmp= and no PrivateDevices=. The directory comes from untangle.tmpfiles; the \"+\"
# command recreates it (as root, outside the sandbox) should it have been removed.
ExecStartPre=+/usr/bin/systemd-tmpfiles --create /usr/lib/tmpfiles.d/untangle.conf
PrivateTmp=no
ProtectSystem=strict
ReadWritePaths=/dev/shm /tmp/iceoryx2
ProtectHome=yes
NoNewPrivileges=yes
CapabilityBoundingSet=
ProtectKernelTunables=yes
ProtectKernelModules=yes
ProtectKernelLogs=yes
ProtectControlGroups=yes
ProtectClock=yes
ProtectHostname=yes
RestrictNamespaces=yes
RestrictSUIDSGID=yes
LockPersonality=yes
SystemCallArchitectures=native
SystemCallFilter=@system-service
SystemCallErrorNumber=EPERM
";

/// The unit of `p`.
pub fn service(p: &Process) -> String {
    let mut out = String::new();
    comment(&mut out, p.about);
    out.push_str("[Unit]\n");
    line(
        &mut out,
        "Description",
        format!("{DESCRIPTION}{}", p.description),
    );
    line(&mut out, "Documentation", DOCUMENTATION);
    if let Some(why) = p.order.why {
        comment(&mut out, why);
    }
    for (key, ids) in [
        ("Wants", p.order.wants),
        ("After", p.order.after),
        ("Before", p.order.before),
    ] {
        if !ids.is_empty() {
            line(&mut out, key, units(ids));
        }
    }
    line(&mut out, "PartOf", TARGET.unit);
    line(
        &mut out,
        "StartLimitIntervalSec",
        span(p.restart.start_limit_interval),
    );
    line(&mut out, "StartLimitBurst", p.restart.start_limit_burst);

    out.push_str("\n[Service]\n");
    match p.readiness {
        Readiness::Notify { once } => {
            comment(&mut out, &format!("READY=1 once {once}."));
            line(&mut out, "Type", "notify");
            line(&mut out, "NotifyAccess", "main");
        }
    }
    let mut exec = format!("{BIN_DIR}/{} --config {CONFIG}", p.binary);
    for arg in p.unit_args {
        exec.push(' ');
        exec.push_str(arg);
    }
    line(&mut out, "ExecStart", exec);
    if let Some(post) = &p.after_stop {
        comment(&mut out, post.why);
        let mut exec = format!("{BIN_DIR}/{}", post.binary);
        for arg in post.args {
            exec.push(' ');
            exec.push_str(arg);
        }
        line(&mut out, "ExecStopPost", exec);
    }
    for (key, value) in p.unit_environment {
        line(&mut out, "Environment", format!("{key}={value}"));
    }
    comment(
        &mut out,
        &format!("Kept alive from {}.", p.watchdog.fed_from),
    );
    line(&mut out, "WatchdogSec", span(p.watchdog.interval));
    line(&mut out, "Restart", "on-failure");
    line(&mut out, "RestartSec", span(p.restart.restart_sec));
    line(&mut out, "TimeoutStopSec", span(p.stop_timeout));
    if let Some(rt) = &p.realtime {
        comment(&mut out, rt.why);
        line(&mut out, "CPUSchedulingPolicy", rt.policy);
        line(&mut out, "CPUSchedulingPriority", rt.process_priority);
        line(&mut out, "LimitRTPRIO", rt.limit_rtprio);
        line(&mut out, "LimitMEMLOCK", rt.limit_memlock);
    }
    out.push_str(COMMON);

    let sandbox = &p.sandbox;
    comment(
        &mut out,
        &format!("Address families: {}.", sandbox.address_families_why),
    );
    let families: Vec<&str> = sandbox.address_families.iter().map(|f| f.name()).collect();
    line(&mut out, "RestrictAddressFamilies", families.join(" "));
    if p.realtime.is_none() {
        line(&mut out, "RestrictRealtime", "yes");
    }
    match &sandbox.write_execute {
        WriteExecute::Denied { why } => {
            if let Some(why) = why {
                comment(&mut out, why);
            }
            line(&mut out, "MemoryDenyWriteExecute", "yes");
        }
        WriteExecute::Allowed { why } => comment(&mut out, why),
    }
    match &sandbox.devices {
        Some(devices) => {
            comment(&mut out, devices.why);
            line(&mut out, "SupplementaryGroups", devices.group);
            line(&mut out, "DevicePolicy", "closed");
            line(&mut out, "DeviceAllow", devices.allow);
        }
        None => line(&mut out, "DevicePolicy", "closed"),
    }
    if p.sim_only || p.on_demand || p.two_hosts_only {
        // Not wanted by the target: it joins only where it is enabled.
        out.push_str("\n[Install]\n");
        line(&mut out, "WantedBy", TARGET.unit);
    }
    out
}

/// untangle.target: wants every process but the simulation-only, on-demand and two-host ones.
pub fn target() -> String {
    let wanted: Vec<&str> = PROCESSES
        .iter()
        .filter(|p| !p.sim_only && !p.on_demand && !p.two_hosts_only)
        .map(|p| p.unit)
        .collect();
    let mut out = String::new();
    comment(&mut out, TARGET.about);
    out.push_str("[Unit]\n");
    line(&mut out, "Description", TARGET.description);
    line(&mut out, "Documentation", DOCUMENTATION);
    line(&mut out, "Wants", wanted.join(" "));
    line(&mut out, "After", wanted.join(" "));
    out.push_str("\n[Install]\n");
    line(&mut out, "WantedBy", "multi-user.target");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use process_graph::{ARM, CAMERA, PLANNER, WORLD};

    fn has(unit: &str, directive: &str) -> bool {
        unit.lines().any(|l| l == directive)
    }

    #[test]
    fn the_settings_that_differ_come_from_the_graph() {
        let arm = service(&ARM);
        assert!(has(&arm, "WatchdogSec=2"));
        assert!(has(&arm, "LimitRTPRIO=80"));
        assert!(has(
            &arm,
            "RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6"
        ));
        assert!(!arm.contains("RestrictRealtime"));
        let camera = service(&CAMERA);
        assert!(has(&camera, "DeviceAllow=char-video4linux rw"));
        assert!(!camera.contains("MemoryDenyWriteExecute=yes"));
        assert!(has(&camera, "RestrictRealtime=yes"));
        let planner = service(&PLANNER);
        assert!(has(
            &planner,
            "ExecStart=/opt/untangle/bin/planner_proc --config /etc/untangle/stack.toml \
             --run-dir /var/lib/untangle/episode"
        ));
        assert!(has(
            &planner,
            "ExecStopPost=/opt/untangle/bin/report /var/lib/untangle/episode"
        ));
        assert!(has(
            &planner,
            "After=untangle-arm.service untangle-perception.service"
        ));
        let world = service(&WORLD);
        assert!(world.ends_with("\n[Install]\nWantedBy=untangle.target\n"));
        let target = target();
        assert!(has(
            &target,
            "Wants=untangle-arm.service untangle-camera.service untangle-perception.service \
             untangle-planner.service"
        ));
        assert_eq!(all().len(), PROCESSES.len() + 1);
    }

    #[test]
    fn comments_are_wrapped_and_times_are_systemd_spans() {
        for (name, text) in all() {
            for l in text.lines() {
                if l.starts_with('#') {
                    assert!(l.len() <= WIDTH, "{name}: {l}");
                }
                assert!(!l.ends_with(' '), "{name}: {l:?}");
            }
        }
        assert_eq!(span(Duration::from_secs(15)), "15");
        assert_eq!(span(Duration::from_millis(2500)), "2500ms");
    }

    #[test]
    fn write_all_writes_every_unit() {
        let guard = test_support::temp_dir("launcher_units");
        let dir = guard.path().join("units");
        let written = write_all(&dir).unwrap();
        assert_eq!(written.len(), all().len());
        for (name, text) in all() {
            assert_eq!(std::fs::read_to_string(dir.join(name)).unwrap(), text);
        }
        let e = write_all(Path::new("/proc/launcher_units_nowhere")).unwrap_err();
        assert_eq!(e.path, Path::new("/proc/launcher_units_nowhere"));
    }
}
