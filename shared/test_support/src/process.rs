//! Child processes a test starts, stopped when the test ends however it ends: a panicking
//! test must not leave a process streaming to a robot or holding its iceoryx2 files.

use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

/// How a [`ChildGuard`] stops its process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// SIGKILL at once.
    Kill,
    /// SIGTERM, so the process removes its iceoryx2 files as a service stop would; SIGKILL if
    /// it has not exited within the grace.
    Terminate { grace: Duration },
}

/// A child process, stopped by its [`Stop`] when dropped (unless it exited already).
pub struct ChildGuard {
    child: Child,
    stop: Stop,
}

impl ChildGuard {
    pub fn new(child: Child, stop: Stop) -> Self {
        Self { child, stop }
    }

    /// Killed at the end.
    pub fn killed(child: Child) -> Self {
        Self::new(child, Stop::Kill)
    }

    /// SIGTERM at the end, SIGKILL after `grace`.
    pub fn terminated(child: Child, grace: Duration) -> Self {
        Self::new(child, Stop::Terminate { grace })
    }

    pub fn child(&mut self) -> &mut Child {
        &mut self.child
    }

    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// Sends `signal` to the process (a no-op once it has been reaped).
    pub fn signal(&mut self, signal: i32) {
        if let Ok(None) = self.child.try_wait() {
            send_signal(self.child.id(), signal);
        }
    }

    /// Stops it now as the guard would, and returns how it ended.
    pub fn stop(&mut self) -> Option<ExitStatus> {
        stop_child(&mut self.child, self.stop)
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = stop_child(&mut self.child, self.stop);
    }
}

/// kill(2) to `pid`.
pub fn send_signal(pid: u32, signal: i32) {
    // SAFETY: a plain syscall; the callers pass a pid of their own children.
    unsafe { libc::kill(pid as i32, signal) };
}

/// Stops `child` by `stop`; its exit status.
pub fn stop_child(child: &mut Child, stop: Stop) -> Option<ExitStatus> {
    if let Stop::Terminate { grace } = stop
        && let Ok(None) = child.try_wait()
    {
        send_signal(child.id(), libc::SIGTERM);
        let end = Instant::now() + grace;
        while Instant::now() < end {
            if let Ok(Some(status)) = child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let _ = child.kill();
    child.wait().ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::ExitStatusExt;
    use std::process::Command;

    #[test]
    fn a_terminated_child_gets_sigterm_and_a_stubborn_one_sigkill() {
        let mut polite = ChildGuard::terminated(
            Command::new("sleep").arg("30").spawn().unwrap(),
            Duration::from_secs(5),
        );
        assert_eq!(polite.stop().and_then(|s| s.signal()), Some(libc::SIGTERM));
        let mut stubborn = ChildGuard::terminated(
            Command::new("sh")
                .args(["-c", "trap '' TERM; sleep 30"])
                .spawn()
                .unwrap(),
            Duration::from_millis(200),
        );
        std::thread::sleep(Duration::from_millis(100)); // the trap is set
        assert_eq!(
            stubborn.stop().and_then(|s| s.signal()),
            Some(libc::SIGKILL)
        );
    }

    #[test]
    fn a_dropped_guard_leaves_no_process() {
        let child = Command::new("sleep").arg("30").spawn().unwrap();
        let pid = child.id();
        drop(ChildGuard::killed(child));
        // SAFETY: signal 0 only asks whether the pid exists.
        assert_ne!(
            unsafe { libc::kill(pid as i32, 0) },
            0,
            "pid {pid} still runs"
        );
    }
}
