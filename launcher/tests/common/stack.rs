//! The whole stack under the launcher, for tests that drive an episode through it and read its
//! output.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use stack_config::DEFAULT_TOML;

use super::repo_root;

/// The default configuration for a whole-stack test: its own iceoryx2 `namespace`, the PSMs'
/// streamer ports `ports` (tests run side by side), the shipped models by absolute path, then
/// each of `edits` (text, replacement) applied; written to the temp folder. An edit whose text
/// is not in the configuration fails the test: the key it meant has moved.
pub fn write_config(namespace: &str, ports: [u16; 2], edits: &[(&str, &str)]) -> PathBuf {
    let models = repo_root().join("models");
    let mut text = DEFAULT_TOML
        .replace(
            "namespace = \"untangle\"",
            &format!("namespace = \"{namespace}\""),
        )
        .replace("127.0.0.1:48051", &format!("127.0.0.1:{}", ports[0]))
        .replace("127.0.0.1:48052", &format!("127.0.0.1:{}", ports[1]))
        .replace(
            "models_dir = \"models\"",
            &format!("models_dir = {:?}", models.to_string_lossy()),
        );
    for (from, to) in edits {
        assert!(text.contains(from), "the configuration has no {from:?}");
        text = text.replace(from, to);
    }
    let path = std::env::temp_dir().join(format!("{namespace}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The launcher, stopped (SIGTERM, then SIGKILL) when the test ends however it ends.
pub struct Stack {
    pub child: Child,
    lines: Arc<Mutex<Vec<String>>>,
}

impl Stack {
    pub fn lines(&self) -> Vec<String> {
        self.lines.lock().unwrap().clone()
    }

    /// Waits for an output line satisfying `want` (searching all output so far).
    pub fn wait_for(&self, what: &str, timeout: Duration, want: impl Fn(&str) -> bool) -> String {
        let end = Instant::now() + timeout;
        loop {
            if let Some(l) = self.lines().into_iter().find(|l| want(l)) {
                return l;
            }
            assert!(
                Instant::now() < end,
                "no {what} within {timeout:?}; output:\n{}",
                self.lines().join("\n")
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Stack {
    /// Waits up to `timeout` for the launcher to exit; fails the test with its output if not.
    pub fn exit_status(&mut self, timeout: Duration) -> ExitStatus {
        let end = Instant::now() + timeout;
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s;
            }
            assert!(
                Instant::now() < end,
                "the episode did not finish within {timeout:?}; output:\n{}",
                self.lines().join("\n")
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Stack {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
            let end = Instant::now() + Duration::from_secs(30);
            while Instant::now() < end && self.child.try_wait().ok().flatten().is_none() {
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

pub fn start(bin_dir: &Path, config: &Path, run_dir: &Path) -> Stack {
    let ort = std::env::var_os("ORT_DYLIB_PATH")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join(".deps/onnxruntime/libonnxruntime.so"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_launcher"))
        .arg("--config")
        .arg(config)
        .arg("--bin-dir")
        .arg(bin_dir)
        .arg("--")
        .arg("--run-dir")
        .arg(run_dir)
        .env("ORT_DYLIB_PATH", ort)
        .env_remove("NOTIFY_SOCKET")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the launcher");
    let lines = Arc::new(Mutex::new(Vec::new()));
    for stream in [
        Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
        Box::new(child.stderr.take().unwrap()),
    ] {
        let lines = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines().map_while(Result::ok) {
                lines.lock().unwrap().push(line);
            }
        });
    }
    Stack { child, lines }
}

pub fn pid_of(line: &str) -> i32 {
    let rest = line.split_once("(pid ").expect("a pid").1;
    rest[..rest.find(')').unwrap()].parse().unwrap()
}
