//! The systemd notification protocol (sd_notify(3)) without a crate: newline-separated
//! `KEY=VALUE` assignments in one datagram to the AF_UNIX socket named by `$NOTIFY_SOCKET`.
//!
//! - [`ready`] once startup has succeeded (`Type=notify` units wait for it), [`stopping`] when
//!   an orderly shutdown begins;
//! - [`Watchdog`] in a periodic loop: `tick()` every iteration sends `WATCHDOG=1` at most every
//!   half watchdog interval (`WatchdogSec=`, passed as `$WATCHDOG_USEC`), never blocks and
//!   allocates nothing after construction.
//!
//! Without `$NOTIFY_SOCKET` (not started by systemd, nor by the launcher) every call is a no-op.
//! A socket name starting with '@' is in the abstract namespace (a leading NUL byte).

use std::ffi::OsStr;
use std::io;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

use crate::clock::monotonic_ns;

/// The address `$NOTIFY_SOCKET` names: `@name` is abstract, `/path` a socket file. Anything else
/// (systemd's `vsock:` addresses, relative paths) is refused.
pub fn parse_socket_addr(raw: &OsStr) -> io::Result<SocketAddr> {
    let bytes = raw.as_bytes();
    match bytes.first() {
        Some(b'@') => SocketAddr::from_abstract_name(&bytes[1..]),
        Some(b'/') => SocketAddr::from_pathname(raw),
        _ => Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("NOTIFY_SOCKET={raw:?}: neither an absolute path nor an abstract name (@...)"),
        )),
    }
}

/// Sends one notification datagram to `addr` from an unbound socket.
pub fn send_to(addr: &SocketAddr, message: &[u8]) -> io::Result<()> {
    let socket = UnixDatagram::unbound()?;
    let sent = socket.send_to_addr(message, addr)?;
    if sent != message.len() {
        return Err(io::Error::new(
            io::ErrorKind::WriteZero,
            format!("notification truncated: {sent} of {} bytes", message.len()),
        ));
    }
    Ok(())
}

/// The notification socket of this process, None when `$NOTIFY_SOCKET` is unset or empty.
pub fn socket_from_env() -> io::Result<Option<SocketAddr>> {
    match std::env::var_os("NOTIFY_SOCKET") {
        Some(raw) if !raw.is_empty() => parse_socket_addr(&raw).map(Some),
        _ => Ok(None),
    }
}

/// Sends `state` (for example `"READY=1"` or `"STATUS=loading models"`) to the service manager.
/// Ok(false): `$NOTIFY_SOCKET` is unset, nobody listens (not under systemd or the launcher).
pub fn notify(state: &str) -> io::Result<bool> {
    match socket_from_env()? {
        Some(addr) => send_to(&addr, state.as_bytes()).map(|()| true),
        None => Ok(false),
    }
}

/// Startup is complete: a `Type=notify` unit counts as started from now on.
pub fn ready() -> io::Result<bool> {
    notify("READY=1")
}

/// An orderly shutdown has begun.
pub fn stopping() -> io::Result<bool> {
    notify("STOPPING=1")
}

/// One watchdog keep-alive.
pub fn watchdog() -> io::Result<bool> {
    notify("WATCHDOG=1")
}

/// [`ready`] for a process binary: a failure to notify is logged (prefixed with the process
/// name), never fatal: the service manager's start timeout is what deals with it.
pub fn ready_or_log(process: &str) {
    if let Err(e) = ready() {
        eprintln!("{process}: sd_notify READY=1: {e}");
    }
}

/// The watchdog interval asked of this process: `$WATCHDOG_USEC`, provided `$WATCHDOG_PID` is
/// unset or names this process (a variable inherited from a parent is not ours).
pub fn watchdog_interval() -> Option<Duration> {
    let usec = std::env::var("WATCHDOG_USEC").ok();
    let pid = std::env::var("WATCHDOG_PID").ok();
    parse_watchdog(usec.as_deref(), pid.as_deref(), std::process::id())
}

/// [`watchdog_interval`] on given values: None when `usec` is absent, not a positive integer, or
/// `pid` is set and differs from `own_pid`.
pub fn parse_watchdog(usec: Option<&str>, pid: Option<&str>, own_pid: u32) -> Option<Duration> {
    if let Some(pid) = pid
        && pid.trim().parse::<u32>().ok() != Some(own_pid)
    {
        return None;
    }
    match usec?.trim().parse::<u64>() {
        Ok(us) if us > 0 => Some(Duration::from_micros(us)),
        _ => None,
    }
}

/// Keep-alives for a periodic loop: [`Watchdog::tick`] on every iteration sends `WATCHDOG=1`
/// when half the interval has passed since the last one. The socket is opened once and
/// nonblocking, the address parsed once: a tick costs a clock read, and a `sendto` twice per
/// interval. A failed send is logged once and then ignored (the service manager notices the
/// silence if it persists).
pub struct Watchdog {
    target: Option<(UnixDatagram, SocketAddr)>,
    half_interval_ns: u64,
    last_sent_ns: Option<u64>,
    error_said: bool,
}

impl Watchdog {
    /// From the environment; disabled (ticks do nothing) unless both `$NOTIFY_SOCKET` and a
    /// watchdog interval for this process are set. A malformed `$NOTIFY_SOCKET` is said once
    /// here and disables it.
    pub fn from_env() -> Self {
        let Some(interval) = watchdog_interval() else {
            return Self::disabled();
        };
        match socket_from_env().and_then(|addr| match addr {
            Some(addr) => Self::new(addr, interval),
            None => Ok(Self::disabled()),
        }) {
            Ok(w) => w,
            Err(e) => {
                eprintln!("sd_notify: watchdog disabled: {e}");
                Self::disabled()
            }
        }
    }

    /// Keep-alives to `addr`, every `interval / 2` at most.
    pub fn new(addr: SocketAddr, interval: Duration) -> io::Result<Self> {
        let socket = UnixDatagram::unbound()?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            target: Some((socket, addr)),
            half_interval_ns: (interval.as_nanos() / 2).min(u64::MAX as u128) as u64,
            last_sent_ns: None,
            error_said: false,
        })
    }

    pub fn disabled() -> Self {
        Self {
            target: None,
            half_interval_ns: 0,
            last_sent_ns: None,
            error_said: false,
        }
    }

    pub fn enabled(&self) -> bool {
        self.target.is_some()
    }

    /// Call every iteration; returns true when a keep-alive went out.
    pub fn tick(&mut self) -> bool {
        if self.target.is_none() {
            return false;
        }
        self.tick_at(monotonic_ns())
    }

    /// [`Self::tick`] at a given CLOCK_MONOTONIC time (tests).
    pub fn tick_at(&mut self, now_ns: u64) -> bool {
        let Some((socket, addr)) = &self.target else {
            return false;
        };
        if self
            .last_sent_ns
            .is_some_and(|last| now_ns.saturating_sub(last) < self.half_interval_ns)
        {
            return false;
        }
        // Counted as sent either way: a failing socket is not retried on every iteration.
        self.last_sent_ns = Some(now_ns);
        match socket.send_to_addr(b"WATCHDOG=1", addr) {
            Ok(_) => true,
            Err(e) => {
                if !self.error_said {
                    self.error_said = true;
                    eprintln!("sd_notify: WATCHDOG=1 not sent: {e} (further errors not logged)");
                }
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_socket(tag: &str) -> (std::path::PathBuf, UnixDatagram) {
        let path = std::env::temp_dir().join(format!(
            "sd_notify_{tag}_{}_{}.sock",
            std::process::id(),
            monotonic_ns()
        ));
        let socket = UnixDatagram::bind(&path).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        (path, socket)
    }

    fn receive(socket: &UnixDatagram) -> Vec<u8> {
        let mut buf = [0u8; 256];
        let n = socket.recv(&mut buf).unwrap();
        buf[..n].to_vec()
    }

    #[test]
    fn sends_the_bytes_to_a_socket_file() {
        let (path, socket) = temp_socket("file");
        let addr = parse_socket_addr(path.as_os_str()).unwrap();
        send_to(&addr, b"READY=1\nSTATUS=up").unwrap();
        assert_eq!(receive(&socket), b"READY=1\nSTATUS=up");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn abstract_names_have_a_leading_nul() {
        let name = format!("sd_notify_test_{}_{}", std::process::id(), monotonic_ns());
        let addr = parse_socket_addr(OsStr::new(&format!("@{name}"))).unwrap();
        assert_eq!(addr.as_abstract_name(), Some(name.as_bytes()));
        assert!(addr.as_pathname().is_none());
        // A listener bound at that abstract name receives what is sent to "@name".
        let socket = UnixDatagram::bind_addr(&addr).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        send_to(&addr, b"WATCHDOG=1").unwrap();
        assert_eq!(receive(&socket), b"WATCHDOG=1");
    }

    #[test]
    fn path_and_malformed_addresses() {
        let addr = parse_socket_addr(OsStr::new("/run/systemd/notify")).unwrap();
        assert_eq!(
            addr.as_pathname(),
            Some(std::path::Path::new("/run/systemd/notify"))
        );
        assert!(parse_socket_addr(OsStr::new("relative/sock")).is_err());
        assert!(parse_socket_addr(OsStr::new("vsock:2:1234")).is_err());
        assert!(parse_socket_addr(OsStr::new("")).is_err());
    }

    #[test]
    fn nobody_listening_is_an_error_not_a_hang() {
        let addr = parse_socket_addr(OsStr::new("@sd_notify_test_nobody_here_at_all")).unwrap();
        assert!(send_to(&addr, b"READY=1").is_err());
    }

    #[test]
    fn watchdog_usec_and_pid() {
        let us = |s| parse_watchdog(Some(s), None, 42);
        assert_eq!(us("5000000"), Some(Duration::from_secs(5)));
        assert_eq!(us(" 2000000\n"), Some(Duration::from_secs(2)));
        assert_eq!(us("0"), None);
        assert_eq!(us("-1"), None);
        assert_eq!(us("5s"), None);
        assert_eq!(us(""), None);
        assert_eq!(parse_watchdog(None, None, 42), None);
        assert_eq!(
            parse_watchdog(Some("1000"), Some("42"), 42),
            Some(Duration::from_millis(1))
        );
        assert_eq!(parse_watchdog(Some("1000"), Some("43"), 42), None);
        assert_eq!(parse_watchdog(Some("1000"), Some("x"), 42), None);
    }

    #[test]
    fn watchdog_sends_at_most_every_half_interval() {
        let (path, socket) = temp_socket("watchdog");
        let addr = parse_socket_addr(path.as_os_str()).unwrap();
        let mut w = Watchdog::new(addr, Duration::from_millis(100)).unwrap();
        assert!(w.enabled());
        let t0 = 1_000_000_000;
        assert!(w.tick_at(t0), "the first tick sends");
        assert!(!w.tick_at(t0 + 10_000_000));
        assert!(!w.tick_at(t0 + 49_999_999));
        assert!(w.tick_at(t0 + 50_000_000));
        assert!(!w.tick_at(t0 + 60_000_000));
        assert!(w.tick_at(t0 + 500_000_000));
        for _ in 0..3 {
            assert_eq!(receive(&socket), b"WATCHDOG=1");
        }
        socket.set_nonblocking(true).unwrap();
        let mut buf = [0u8; 16];
        assert!(socket.recv(&mut buf).is_err(), "exactly three keep-alives");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_vanished_manager_neither_blocks_nor_panics() {
        let (path, socket) = temp_socket("gone");
        let addr = parse_socket_addr(path.as_os_str()).unwrap();
        let mut w = Watchdog::new(addr, Duration::from_millis(2)).unwrap();
        drop(socket);
        let _ = std::fs::remove_file(&path);
        for i in 0..5 {
            assert!(!w.tick_at(i * 1_000_000_000));
        }
        assert!(w.error_said);
    }

    #[test]
    fn a_disabled_watchdog_does_nothing() {
        let mut w = Watchdog::disabled();
        assert!(!w.enabled());
        assert!(!w.tick());
        assert!(!w.tick_at(0));
    }
}
