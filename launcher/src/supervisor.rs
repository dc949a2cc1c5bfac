//! The launcher's loop: start the set in order, watch readiness, keep-alives and deaths,
//! restart failures, and stop everything in reverse order at the end.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, StreamSettings};
use stack_config::StackConfig;

use crate::child::{self, ExitKind, NotifyDir, NotifySocket};
use crate::cli::Options;
use crate::processes::{ChildSpec, process_set};
use crate::restart::{RestartPolicy, StartHistory, Verdict};

/// How often the loop looks at sockets, children and timers.
const POLL: Duration = Duration::from_millis(20);

/// Why the launcher stopped the stack.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// planner_proc exited with status 0.
    EpisodeOver,
    /// SIGINT or SIGTERM to the launcher.
    Signal,
    /// Every process ended on its own with status 0 (a set without the planner).
    AllExited,
    /// A process failed too often; the message says which.
    GaveUp(String),
}

impl Outcome {
    pub fn exit_code(&self) -> u8 {
        match self {
            Outcome::GaveUp(_) => 1,
            _ => 0,
        }
    }
}

#[derive(Debug)]
struct Running {
    pid: i32,
    started: Instant,
    ready: bool,
    /// The last READY=1 or WATCHDOG=1: the watchdog runs from the first of them.
    last_keepalive: Option<Instant>,
    /// A WATCHDOG=1 came from this instance.
    kept_alive: bool,
    /// When the watchdog's SIGABRT went out, and whether SIGKILL followed.
    aborted: Option<(Instant, bool)>,
}

#[derive(Debug)]
enum State {
    NotStarted,
    Running(Running),
    RestartAt(Instant),
    /// Ended with status 0 (not restarted), or stopped.
    Ended,
}

struct Child {
    spec: ChildSpec,
    notify: NotifySocket,
    policy: RestartPolicy,
    history: StartHistory,
    state: State,
    /// Some instance of it reported READY=1 (what the start sequence waits for).
    ever_ready: bool,
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// Runs the launcher with `options`; returns the process exit code.
pub fn run(options: &Options) -> u8 {
    let config = match &options.config {
        Some(path) => StackConfig::load(path),
        None => StackConfig::for_process(&[]),
    };
    let config = match config {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            return 2;
        }
    };
    let bin_dir = match options.bin_dir.clone().map(Ok).unwrap_or_else(own_dir) {
        Ok(d) => d,
        Err(e) => {
            tracing::error!("cannot find the binaries' directory: {e}");
            return 2;
        }
    };
    let set = match process_set(options, &config, &bin_dir) {
        Ok(s) => s,
        Err(e) => {
            tracing::error!("{e}");
            return 2;
        }
    };
    if set.is_empty() {
        tracing::error!("nothing to start");
        return 2;
    }
    // Dropped (the sockets removed) once the stack is stopped.
    let notify_dir = match NotifyDir::create() {
        Ok(d) => d,
        Err(e) => {
            tracing::error!("folder for the notification sockets: {e}");
            return 1;
        }
    };
    let mut children = Vec::with_capacity(set.len());
    for spec in set {
        match NotifySocket::bind(&notify_dir, spec.name()) {
            Ok(notify) => children.push(Child {
                policy: RestartPolicy::from(&spec.process.restart),
                spec,
                notify,
                history: StartHistory::default(),
                state: State::NotStarted,
                ever_ready: false,
            }),
            Err(e) => {
                tracing::error!("notification socket for {}: {e}", spec.name());
                return 1;
            }
        }
    }
    platform::shutdown::install();
    tracing::info!(
        "starting {} from {} (namespace {})",
        children
            .iter()
            .map(|c| c.spec.name())
            .collect::<Vec<_>>()
            .join(", "),
        bin_dir.display(),
        config.ipc.namespace
    );

    let outcome = supervise(&mut children, options);
    let _ = platform::sd_notify::stopping();
    match &outcome {
        Outcome::EpisodeOver => tracing::info!("the episode is over: stopping the stack"),
        Outcome::Signal => tracing::info!("termination requested: stopping the stack"),
        Outcome::AllExited => tracing::info!("every process has ended"),
        Outcome::GaveUp(why) => tracing::error!("{why}: stopping the stack"),
    }
    stop_all(&mut children);
    let clean = match clean_shared_memory(&config) {
        Ok(clean) => clean,
        Err(e) => {
            tracing::error!("cannot check the shared memory: {e}");
            false
        }
    };
    match (outcome.exit_code(), clean) {
        (0, false) => 1,
        (code, _) => code,
    }
}

fn own_dir() -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    exe.parent()
        .map(|p| p.to_path_buf())
        .ok_or_else(|| format!("{} has no parent directory", exe.display()))
}

fn supervise(children: &mut [Child], options: &Options) -> Outcome {
    let mut next = 0;
    // Start time of the child the start sequence waits on.
    let mut gate: Option<Instant> = None;
    let mut announced = false;
    loop {
        if platform::shutdown::requested() {
            return Outcome::Signal;
        }
        let now = Instant::now();
        for c in children.iter_mut() {
            take_notifications(c, now);
        }
        while let Some((pid, exit)) = child::try_wait(-1) {
            if let Some(c) = children
                .iter_mut()
                .find(|c| matches!(&c.state, State::Running(r) if r.pid == pid))
                && let Some(outcome) = on_exit(c, exit, Instant::now())
            {
                return outcome;
            }
        }
        for c in children.iter_mut() {
            enforce_watchdog(c, now);
        }
        for c in children.iter_mut() {
            if matches!(c.state, State::RestartAt(at) if at <= now)
                && let Some(outcome) = start(c, now)
            {
                return outcome;
            }
        }
        if next < children.len() {
            let may_start = match gate {
                None => true,
                Some(since) => {
                    let previous = &children[next - 1];
                    if previous.ever_ready || matches!(previous.state, State::Ended) {
                        true
                    } else if now.duration_since(since) >= options.ready_timeout {
                        tracing::warn!(
                            "{} did not report READY=1 within {:.1} s: starting the next anyway",
                            previous.spec.name(),
                            secs(options.ready_timeout)
                        );
                        true
                    } else {
                        false
                    }
                }
            };
            if may_start {
                if let Some(outcome) = start(&mut children[next], now) {
                    return outcome;
                }
                gate = Some(now);
                next += 1;
            }
        } else {
            if !announced {
                announced = true;
                // Under a service manager of its own, the launcher is ready once all started.
                let _ = platform::sd_notify::ready();
            }
            if children.iter().all(|c| matches!(c.state, State::Ended)) {
                return Outcome::AllExited;
            }
        }
        std::thread::sleep(POLL);
    }
}

fn take_notifications(c: &mut Child, now: Instant) {
    let n = c.notify.take();
    let State::Running(r) = &mut c.state else {
        return; // from an instance already reaped: stale
    };
    if n.ready && !r.ready {
        r.ready = true;
        r.last_keepalive = Some(now);
        c.ever_ready = true;
        tracing::info!(
            "{} ready (pid {}) {:.1} s after start",
            c.spec.name(),
            r.pid,
            secs(now.duration_since(r.started))
        );
    }
    if n.watchdog {
        if !r.kept_alive {
            r.kept_alive = true;
            if let Some(interval) = c.spec.watchdog {
                tracing::info!(
                    "{} (pid {}) keeps its watchdog alive (interval {:.1} s)",
                    c.spec.name(),
                    r.pid,
                    secs(interval)
                );
            }
        }
        r.last_keepalive = Some(now);
    }
    if let Some(status) = n.status {
        tracing::info!("{} (pid {}): {status}", c.spec.name(), r.pid);
    }
    if n.watchdog_trigger && r.aborted.is_none() {
        tracing::warn!(
            "{} (pid {}) asked for a watchdog trigger: SIGABRT",
            c.spec.name(),
            r.pid
        );
        child::send_signal(r.pid, libc::SIGABRT);
        r.aborted = Some((now, false));
    }
}

/// systemd's watchdog: no keep-alive for the whole interval (counted from READY=1 or the last
/// WATCHDOG=1) is a hung process: SIGABRT, SIGKILL if it is still there its stop timeout (5 s)
/// later. Its death is then a failure like any other.
fn enforce_watchdog(c: &mut Child, now: Instant) {
    let State::Running(r) = &mut c.state else {
        return;
    };
    match (c.spec.watchdog, r.last_keepalive, r.aborted) {
        (Some(interval), Some(last), None) if now.duration_since(last) > interval => {
            tracing::warn!(
                "{} (pid {}) watchdog timeout: no WATCHDOG=1 for {:.1} s (interval {:.1} s): SIGABRT",
                c.spec.name(),
                r.pid,
                secs(now.duration_since(last)),
                secs(interval)
            );
            child::send_signal(r.pid, libc::SIGABRT);
            r.aborted = Some((now, false));
        }
        (_, _, Some((at, false))) if now.duration_since(at) > c.spec.process.stop_timeout => {
            tracing::warn!(
                "{} (pid {}) still running {} s after SIGABRT: SIGKILL",
                c.spec.name(),
                r.pid,
                secs(c.spec.process.stop_timeout)
            );
            child::send_signal(r.pid, libc::SIGKILL);
            r.aborted = Some((at, true));
        }
        _ => {}
    }
}

/// Starts (or restarts) `c`; a failure to start counts as a failure of the process.
fn start(c: &mut Child, now: Instant) -> Option<Outcome> {
    let restart = !matches!(c.state, State::NotStarted);
    // Whatever an earlier instance sent and was not read is not this instance's.
    let _ = c.notify.take();
    c.history.record_start(now);
    match child::spawn(&c.spec, &c.notify) {
        Ok(pid) => {
            if restart {
                tracing::info!("restarted {} (pid {pid})", c.spec.name());
            } else {
                tracing::info!("started {} (pid {pid})", c.spec.name());
            }
            c.state = State::Running(Running {
                pid,
                started: now,
                ready: false,
                last_keepalive: None,
                kept_alive: false,
                aborted: None,
            });
            None
        }
        Err(e) => {
            tracing::error!(
                "cannot start {} ({}): {e}",
                c.spec.name(),
                c.spec.program.display()
            );
            after_failure(c, now)
        }
    }
}

fn on_exit(c: &mut Child, exit: ExitKind, now: Instant) -> Option<Outcome> {
    let State::Running(r) = &c.state else {
        return None;
    };
    let (pid, ran) = (r.pid, secs(now.duration_since(r.started)));
    let name = c.spec.name();
    // systemd's Restart=on-failure restarts a unit whose watchdog fired whatever its exit
    // status: a process that caught the SIGABRT and exited 0 was still hung.
    if r.aborted.is_some() {
        tracing::warn!("{name} (pid {pid}) ended after its watchdog fired, {ran:.1} s in: {exit}");
        return after_failure(c, now);
    }
    if exit.is_success() {
        c.state = State::Ended;
        if c.spec.process.ends_episode {
            tracing::info!("{name} (pid {pid}) exited with status 0 after {ran:.1} s");
            return Some(Outcome::EpisodeOver);
        }
        tracing::info!(
            "{name} (pid {pid}) exited with status 0 after {ran:.1} s; not restarted (only failures are)"
        );
        return None;
    }
    tracing::warn!("{name} (pid {pid}) died after {ran:.1} s: {exit}");
    after_failure(c, now)
}

fn after_failure(c: &mut Child, now: Instant) -> Option<Outcome> {
    let policy = &c.policy;
    match c.history.on_failure(now, policy) {
        Verdict::RestartAfter(delay) => {
            tracing::info!(
                "restarting {} in {:.1} s (failure {} in {} s; at most {} starts)",
                c.spec.name(),
                secs(delay),
                c.history.recent_failures(now, policy),
                policy.interval.as_secs(),
                policy.burst
            );
            c.state = State::RestartAt(now + delay);
            None
        }
        Verdict::GiveUp { failures } => {
            c.state = State::Ended;
            Some(Outcome::GaveUp(format!(
                "{} failed {failures} times in {} s (at most {} starts): giving up",
                c.spec.name(),
                policy.interval.as_secs(),
                policy.burst
            )))
        }
    }
}

/// waitpid on `pid` for at most `timeout`.
fn wait_for(pid: i32, timeout: Duration) -> Option<ExitKind> {
    let end = Instant::now() + timeout;
    loop {
        if let Some((_, exit)) = child::try_wait(pid) {
            return Some(exit);
        }
        if Instant::now() >= end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// SIGTERM to every running child in reverse start order, each given its stop timeout (5 s)
/// before SIGKILL.
fn stop_all(children: &mut [Child]) {
    for c in children.iter_mut().rev() {
        let State::Running(r) = &c.state else {
            c.state = State::Ended;
            continue;
        };
        let (pid, name, t0) = (r.pid, c.spec.name(), Instant::now());
        let timeout = c.spec.process.stop_timeout;
        child::send_signal(pid, libc::SIGTERM);
        // As systemd does: a stopped process could not act on the SIGTERM.
        child::send_signal(pid, libc::SIGCONT);
        let exit = wait_for(pid, timeout).or_else(|| {
            tracing::warn!(
                "{name} (pid {pid}) still running {} s after SIGTERM: SIGKILL",
                secs(timeout)
            );
            child::send_signal(pid, libc::SIGKILL);
            wait_for(pid, timeout)
        });
        match exit {
            Some(exit) => tracing::info!(
                "stopped {name} (pid {pid}) in {:.2} s: {exit}",
                secs(t0.elapsed())
            ),
            None => tracing::error!("{name} (pid {pid}) did not end even after SIGKILL"),
        }
        c.state = State::Ended;
    }
    while child::try_wait(-1).is_some() {}
}

/// Removes what dead iceoryx2 nodes of the stack's namespace left behind (a child killed by
/// SIGKILL cannot clean up after itself) and checks that none is left.
fn clean_shared_memory(config: &StackConfig) -> Result<bool, String> {
    let node = IpcNode::new("launcher", StreamSettings::from_config(&config.ipc))
        .map_err(|e| e.to_string())?;
    let removed = node.cleaned_at_start + node.reap_dead_nodes();
    if removed > 0 {
        tracing::info!("removed the resources of {removed} dead iceoryx2 node(s)");
    }
    let dead = node.dead_node_names().map_err(|e| e.to_string())?;
    if dead.is_empty() {
        tracing::info!("shared memory clean (namespace {})", config.ipc.namespace);
        Ok(true)
    } else {
        tracing::error!(
            "shared memory NOT clean (namespace {}): dead nodes left: {}",
            config.ipc.namespace,
            dead.join(", ")
        );
        Ok(false)
    }
}
