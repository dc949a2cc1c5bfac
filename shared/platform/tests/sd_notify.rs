//! What the processes send their service manager arrives at `$NOTIFY_SOCKET` as sd_notify(3)
//! describes it, and the watchdog interval is read as systemd passes it. One test, because it
//! sets the process's environment.

use std::os::unix::net::UnixDatagram;
use std::time::Duration;

use platform::sd_notify::{self, Watchdog};

fn receive(socket: &UnixDatagram) -> String {
    let mut buf = [0u8; 256];
    let n = socket.recv(&mut buf).expect("a notification");
    String::from_utf8_lossy(&buf[..n]).into_owned()
}

fn set(key: &str, value: Option<&str>) {
    // SAFETY: the only test of this executable: no other thread reads the environment.
    unsafe {
        match value {
            Some(v) => std::env::set_var(key, v),
            None => std::env::remove_var(key),
        }
    }
}

#[test]
fn notifications_reach_the_socket_and_the_watchdog_follows_the_environment() {
    // Nobody listening: every call is a no-op.
    set("NOTIFY_SOCKET", None);
    set("WATCHDOG_USEC", Some("2000000"));
    sd_notify::ready().unwrap();
    assert!(!Watchdog::from_env().enabled());
    set("NOTIFY_SOCKET", Some(""));
    sd_notify::ready().unwrap();

    let scratch = test_support::temp_dir("sd_notify_test");
    let dir = scratch.path();
    let path = dir.join("notify");
    let socket = UnixDatagram::bind(&path).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    set("NOTIFY_SOCKET", Some(path.to_str().unwrap()));

    sd_notify::ready().unwrap();
    assert_eq!(receive(&socket), "READY=1\n");
    sd_notify::status("models loaded").unwrap();
    assert_eq!(receive(&socket), "STATUS=models loaded\n");
    sd_notify::watchdog().unwrap();
    assert_eq!(receive(&socket), "WATCHDOG=1\n");
    sd_notify::stopping().unwrap();
    assert_eq!(receive(&socket), "STOPPING=1\n");

    assert_eq!(sd_notify::watchdog_interval(), Some(Duration::from_secs(2)));
    let mut w = Watchdog::from_env();
    assert!(w.enabled());
    assert!(w.tick(), "the first tick sends");
    assert!(!w.tick(), "the next within a second does not");
    assert_eq!(receive(&socket), "WATCHDOG=1\n");

    // Another process's watchdog (inherited from a parent), or none.
    set("WATCHDOG_PID", Some(&(std::process::id() + 1).to_string()));
    assert_eq!(sd_notify::watchdog_interval(), None);
    assert!(!Watchdog::from_env().enabled());
    set("WATCHDOG_PID", Some(&std::process::id().to_string()));
    assert_eq!(sd_notify::watchdog_interval(), Some(Duration::from_secs(2)));
    for bad in ["0", "-1", "5s", ""] {
        set("WATCHDOG_USEC", Some(bad));
        assert_eq!(
            sd_notify::watchdog_interval(),
            None,
            "WATCHDOG_USEC={bad:?}"
        );
    }

    // The manager gone: an error to log, not a hang.
    drop(socket);
    std::fs::remove_file(&path).unwrap();
    assert!(sd_notify::ready().is_err());
}
