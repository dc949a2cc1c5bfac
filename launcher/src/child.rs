//! Starting, signalling and reaping one child process, and the notification socket it reports
//! READY=1 / WATCHDOG=1 to (the launcher's side of the sd_notify protocol).

use std::io;
use std::os::unix::fs::DirBuilderExt;
use std::os::unix::net::UnixDatagram;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

use nix::sys::signal::Signal;

use crate::processes::ChildSpec;

/// How a child ended (waitpid's status).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitKind {
    Code(i32),
    Signal { signal: i32, core_dumped: bool },
}

impl ExitKind {
    pub fn from_wait_status(status: libc::c_int) -> Self {
        if libc::WIFSIGNALED(status) {
            ExitKind::Signal {
                signal: libc::WTERMSIG(status),
                core_dumped: libc::WCOREDUMP(status),
            }
        } else {
            ExitKind::Code(libc::WEXITSTATUS(status))
        }
    }

    /// `Restart=on-failure`: anything but exit status 0 is a failure.
    pub fn is_success(self) -> bool {
        self == ExitKind::Code(0)
    }
}

impl std::fmt::Display for ExitKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            ExitKind::Code(c) => write!(f, "exited with status {c}"),
            ExitKind::Signal {
                signal,
                core_dumped,
            } => write!(
                f,
                "killed by signal {signal} ({}){}",
                signal_name(signal),
                if core_dumped { ", core dumped" } else { "" }
            ),
        }
    }
}

/// The signal's name ("SIGKILL"), "?" for a number that names none.
pub fn signal_name(signal: i32) -> &'static str {
    Signal::try_from(signal).map_or("?", Signal::as_str)
}

/// Sends `signal` to `pid`; a process already gone is not an error.
pub fn send_signal(pid: i32, signal: i32) {
    // SAFETY: plain kill(2). The pid is a child not yet reaped, so it cannot have been reused.
    unsafe {
        libc::kill(pid, signal);
    }
}

/// waitpid(pid, WNOHANG): Some(exit) once it has ended. `pid` -1: any child; the pid comes
/// with the result.
pub fn try_wait(pid: i32) -> Option<(i32, ExitKind)> {
    let mut status = 0;
    // SAFETY: plain waitpid(2) with a valid status pointer.
    let rc = unsafe { libc::waitpid(pid, &mut status, libc::WNOHANG) };
    (rc > 0).then(|| (rc, ExitKind::from_wait_status(status)))
}

/// The folder of the children's notification sockets: the launcher's own (mode 0700, so only
/// its user can notify), named after its pid, removed with everything in it when dropped.
/// A socket file rather than an abstract name because the processes' `sd-notify` crate reaches
/// only socket files, as systemd gives them.
pub struct NotifyDir {
    path: PathBuf,
}

impl NotifyDir {
    /// In `$XDG_RUNTIME_DIR` (private to the user) when set, else in the temporary folder.
    pub fn create() -> io::Result<Self> {
        // More than one in a process: the unit tests.
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let parent = std::env::var_os("XDG_RUNTIME_DIR")
            .filter(|d| !d.is_empty())
            .map_or_else(std::env::temp_dir, PathBuf::from);
        let path = parent.join(format!(
            "untangle-launcher-{}-{}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        // Left by a launcher that had this pid and was killed: not anyone's any more.
        match std::fs::remove_dir_all(&path) {
            Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(e),
            _ => {}
        }
        std::fs::DirBuilder::new().mode(0o700).create(&path)?;
        Ok(Self { path })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for NotifyDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// The launcher's end of a child's `$NOTIFY_SOCKET`: a datagram socket in the [`NotifyDir`],
/// named after the child.
pub struct NotifySocket {
    socket: UnixDatagram,
    /// The child's `$NOTIFY_SOCKET`.
    pub path: PathBuf,
}

/// What a child reported since the last look.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Notifications {
    pub ready: bool,
    pub watchdog: bool,
    /// WATCHDOG=trigger: the child asks to be treated as hung.
    pub watchdog_trigger: bool,
    pub stopping: bool,
    pub status: Option<String>,
}

impl NotifySocket {
    pub fn bind(dir: &NotifyDir, child: &str) -> io::Result<Self> {
        let path = dir.path().join(child);
        let socket = UnixDatagram::bind(&path)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, path })
    }

    /// Reads every pending datagram.
    pub fn take(&self) -> Notifications {
        let mut n = Notifications::default();
        let mut buf = [0u8; 4096];
        while let Ok(len) = self.socket.recv(&mut buf) {
            parse_into(&buf[..len], &mut n);
        }
        n
    }
}

/// Folds one datagram (newline-separated assignments) into `n`.
pub fn parse_into(datagram: &[u8], n: &mut Notifications) {
    for line in String::from_utf8_lossy(datagram).lines() {
        match line.split_once('=') {
            Some(("READY", "1")) => n.ready = true,
            Some(("WATCHDOG", "1")) => n.watchdog = true,
            Some(("WATCHDOG", "trigger")) => n.watchdog_trigger = true,
            Some(("STOPPING", "1")) => n.stopping = true,
            Some(("STATUS", s)) => n.status = Some(s.to_string()),
            _ => {}
        }
    }
}

/// Starts `spec`: its own process group (a Ctrl-C on the terminal reaches only the launcher,
/// which stops the children in order), SIGTERM when the launcher dies, stdin closed, stdout
/// and stderr inherited, `$NOTIFY_SOCKET` (and `$WATCHDOG_USEC` when it has a watchdog) set.
pub fn spawn(spec: &ChildSpec, notify: &NotifySocket) -> io::Result<i32> {
    let mut command = Command::new(&spec.program);
    command
        .args(&spec.args)
        .stdin(Stdio::null())
        .env("NOTIFY_SOCKET", &notify.path)
        .env_remove("WATCHDOG_PID")
        .process_group(0);
    match spec.watchdog {
        Some(w) => command.env("WATCHDOG_USEC", w.as_micros().to_string()),
        None => command.env_remove("WATCHDOG_USEC"),
    };
    // SAFETY: getpid() before the fork; between fork and exec only async-signal-safe calls
    // (prctl, getppid).
    let launcher = unsafe { libc::getpid() };
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong) != 0 {
                return Err(io::Error::last_os_error());
            }
            // The launcher died before the prctl took effect: do not run unsupervised.
            if libc::getppid() != launcher {
                return Err(io::Error::other("the launcher is gone"));
            }
            Ok(())
        });
    }
    let child = command.spawn()?;
    // Reaped through waitpid by pid; dropping the handle neither waits nor kills.
    Ok(child.id() as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_statuses() {
        // Built the way the kernel encodes them: code << 8; signal in the low 7 bits, 0x80 core.
        assert_eq!(ExitKind::from_wait_status(0), ExitKind::Code(0));
        assert_eq!(ExitKind::from_wait_status(3 << 8), ExitKind::Code(3));
        let killed = ExitKind::from_wait_status(libc::SIGKILL);
        assert_eq!(
            killed,
            ExitKind::Signal {
                signal: 9,
                core_dumped: false
            }
        );
        assert_eq!(killed.to_string(), "killed by signal 9 (SIGKILL)");
        assert_eq!(
            ExitKind::from_wait_status(libc::SIGABRT | 0x80).to_string(),
            "killed by signal 6 (SIGABRT), core dumped"
        );
        assert!(ExitKind::Code(0).is_success());
        assert!(!ExitKind::Code(1).is_success());
        assert!(!killed.is_success());
    }

    #[test]
    fn notifications_are_parsed() {
        let mut n = Notifications::default();
        parse_into(b"READY=1\nSTATUS=models loaded", &mut n);
        parse_into(b"WATCHDOG=1", &mut n);
        parse_into(b"X=1\nnonsense\n", &mut n);
        assert!(n.ready && n.watchdog && !n.stopping && !n.watchdog_trigger);
        assert_eq!(n.status.as_deref(), Some("models loaded"));
        let mut t = Notifications::default();
        parse_into(b"WATCHDOG=trigger\nSTOPPING=1\nREADY=0", &mut t);
        assert!(t.watchdog_trigger && t.stopping && !t.ready && !t.watchdog);
    }

    #[test]
    fn signal_names() {
        assert_eq!(signal_name(libc::SIGTERM), "SIGTERM");
        assert_eq!(signal_name(libc::SIGSEGV), "SIGSEGV");
        assert_eq!(signal_name(0), "?");
        assert_eq!(signal_name(-3), "?");
        assert_eq!(signal_name(1000), "?");
    }

    #[test]
    fn a_child_reports_through_its_socket() {
        let dir = NotifyDir::create().unwrap();
        let socket = NotifySocket::bind(&dir, "notify_test").unwrap();
        assert_eq!(socket.path, dir.path().join("notify_test"));
        // What sd_notify(3) sends: one datagram of newline-terminated assignments.
        let child = UnixDatagram::unbound().unwrap();
        child.send_to(b"READY=1\n", &socket.path).unwrap();
        child.send_to(b"WATCHDOG=1\n", &socket.path).unwrap();
        let n = socket.take();
        assert!(n.ready && n.watchdog);
        assert_eq!(socket.take(), Notifications::default());
        // Only the launcher's user may notify, and nothing is left behind.
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(dir.path()).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o700);
        let path = dir.path().to_path_buf();
        drop(dir);
        assert!(!path.exists());
    }
}
