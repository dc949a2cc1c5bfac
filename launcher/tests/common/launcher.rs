//! The launcher under test: started with its output collected line by line, stopped with every
//! child it reported when the test ends, however it ends.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use test_support::TempDir;
use test_support::config::{ConfigFile, TestConfig};

use super::{built_binaries, repo_root};

/// The whole stack's binaries, in start order.
pub const STACK: [&str; 5] = [
    "world",
    "arm_proc",
    "camera_proc",
    "perception_proc",
    "planner_proc",
];

/// One episode of the whole stack under the launcher. Its fields drop in order: the launcher
/// (and every process it started) first, then the run folder and the configuration file.
pub struct Episode {
    pub launcher: Launcher,
    /// The planner's run folder (journal, frames).
    pub run_dir: PathBuf,
    _run: TempDir,
    _config: ConfigFile,
}

/// Builds the stack, writes `config` and starts the launcher on it for one episode, with a
/// run folder of its own.
pub fn start_episode(config: TestConfig) -> Episode {
    let bin_dir = built_binaries(&STACK);
    let run = test_support::temp_dir(config.namespace());
    let run_dir = run.path().join("run");
    let file = config.written();
    let run_arg = run_dir.to_string_lossy().into_owned();
    let launcher = Launcher::start(&bin_dir, &file, &["--", "--run-dir", &run_arg]);
    Episode {
        launcher,
        run_dir,
        _run: run,
        _config: file,
    }
}

pub fn ort_dylib() -> PathBuf {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        return PathBuf::from(p);
    }
    let p = repo_root().join(".deps/onnxruntime/libonnxruntime.so");
    assert!(
        p.exists(),
        "{} is missing: run scripts/setup.sh (perception_proc loads ONNX Runtime from it)",
        p.display()
    );
    p
}

pub fn alive(pid: i32) -> bool {
    // A zombie (ended, not yet reaped) is not alive.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().next().map(str::to_string))
        })
        .is_some_and(|state| state != "Z" && state != "X")
}

pub fn exe_name(pid: i32) -> Option<String> {
    std::fs::read_link(format!("/proc/{pid}/exe"))
        .ok()?
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
}

pub fn signal(pid: i32, sig: i32) {
    // SAFETY: plain kill(2).
    unsafe {
        libc::kill(pid, sig);
    }
}

/// The launcher process with its output collected line by line; on drop it and every child it
/// reported are killed, so a failing test leaves nothing running.
pub struct Launcher {
    pub child: Child,
    lines: Receiver<String>,
    log: Arc<Mutex<Vec<String>>>,
    /// The lines received so far (stdout and stderr, each in its order), and where `expect`
    /// goes on from.
    seen: Vec<String>,
    cursor: usize,
    /// (name, pid) of every child the launcher reported starting.
    pub started: Vec<(String, i32)>,
}

impl Launcher {
    pub fn start(bin_dir: &Path, config: &Path, extra: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_launcher"))
            .arg("--config")
            .arg(config)
            .arg("--bin-dir")
            .arg(bin_dir)
            .args(extra)
            .env("ORT_DYLIB_PATH", ort_dylib())
            .env_remove("NOTIFY_SOCKET")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the launcher");
        let log = Arc::new(Mutex::new(vec![]));
        let (tx, lines) = channel();
        let err_tx = tx.clone();
        let (out, err) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
        let out_log = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                out_log.lock().unwrap().push(line.clone());
                let _ = tx.send(line);
            }
        });
        // The launcher's own lines are its log, on stderr; the children's go to either.
        let err_log = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                err_log.lock().unwrap().push(line.clone());
                let _ = err_tx.send(line);
            }
        });
        Self {
            child,
            lines,
            log,
            seen: vec![],
            cursor: 0,
            started: vec![],
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    pub fn output(&self) -> String {
        self.log.lock().unwrap().join("\n")
    }

    fn record(&mut self, line: String) {
        if let Some(started) = started_child(&line) {
            self.started.push(started);
        }
        self.seen.push(line);
    }

    /// Takes the next output line into `seen`, waiting at most `timeout`; false on timeout.
    fn pump(&mut self, what: &str, timeout: Duration) -> bool {
        match self.lines.recv_timeout(timeout) {
            Ok(line) => {
                self.record(line);
                true
            }
            Err(RecvTimeoutError::Timeout) => false,
            Err(RecvTimeoutError::Disconnected) => panic!(
                "the launcher's output ended before {what}; output:\n{}",
                self.output()
            ),
        }
    }

    /// The next output line after the last one `expect` returned that satisfies `want`, within
    /// `timeout`; panics with the output so far otherwise.
    pub fn expect(&mut self, what: &str, timeout: Duration, want: impl Fn(&str) -> bool) -> String {
        self.find(what, timeout, want, false)
    }

    /// Like `expect`, but the line may be anywhere in the output so far (lines of several
    /// processes interleave); the position `expect` continues from is not moved.
    pub fn expect_anywhere(
        &mut self,
        what: &str,
        timeout: Duration,
        want: impl Fn(&str) -> bool,
    ) -> String {
        self.find(what, timeout, want, true)
    }

    fn find(
        &mut self,
        what: &str,
        timeout: Duration,
        want: impl Fn(&str) -> bool,
        anywhere: bool,
    ) -> String {
        let end = Instant::now() + timeout;
        let mut from = if anywhere { 0 } else { self.cursor };
        loop {
            if let Some(i) = (from..self.seen.len()).find(|i| want(&self.seen[*i])) {
                if !anywhere {
                    self.cursor = i + 1;
                }
                return self.seen[i].clone();
            }
            from = self.seen.len();
            let left = end.saturating_duration_since(Instant::now());
            if !self.pump(what, left) {
                panic!("no {what} within {timeout:?}; output:\n{}", self.output());
            }
        }
    }

    pub fn wait_exit(&mut self, timeout: Duration) -> ExitStatus {
        let end = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                // Let the reader threads drain what is left.
                std::thread::sleep(Duration::from_millis(100));
                while let Ok(line) = self.lines.try_recv() {
                    self.record(line);
                }
                return status;
            }
            if Instant::now() > end {
                panic!(
                    "the launcher did not exit within {timeout:?}; output:\n{}",
                    self.output()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        // An orderly stop first, so a failed test leaves no dead node behind either.
        if self.child.try_wait().ok().flatten().is_none() {
            signal(self.pid(), libc::SIGTERM);
            let end = Instant::now() + Duration::from_secs(30);
            while Instant::now() < end && self.child.try_wait().ok().flatten().is_none() {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        for (name, pid) in &self.started {
            // Only a process still running our binary (a pid is reused only after it ended).
            if alive(*pid) && exe_name(*pid).as_deref() == Some(name.as_str()) {
                signal(*pid, libc::SIGKILL);
            }
        }
    }
}

/// "launcher: started NAME (pid N)" or "launcher: restarted NAME (pid N)".
fn started_child(line: &str) -> Option<(String, i32)> {
    let rest = line
        .strip_prefix("launcher: started ")
        .or_else(|| line.strip_prefix("launcher: restarted "))?;
    let (name, rest) = rest.split_once(" (pid ")?;
    let pid = rest.strip_suffix(')')?.parse().ok()?;
    Some((name.to_string(), pid))
}

/// The pid in "... (pid N)...".
pub fn pid_in(line: &str) -> i32 {
    let rest = line.split_once("(pid ").expect("a pid").1;
    rest[..rest.find(')').unwrap()].parse().unwrap()
}
