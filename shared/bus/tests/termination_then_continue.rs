//! SIGTERM followed at once by SIGCONT (what systemd and the launcher send to stop a process)
//! ends the reactor. iceoryx2's signal handler keeps only the last signal it caught; with
//! SIGCONT in its hands the SIGTERM was overwritten, and the process ran on until SIGKILL.
//! Its own test binary: the signals go to the whole process.

use std::time::Duration;

use bus::ipc::{Exit, Flow, IpcNode, StreamSettings, Wake, remove_namespace};

#[test]
fn a_termination_followed_by_a_continue_still_ends_the_reactor() {
    let namespace = format!("t_bus_sigcont_{}", std::process::id());
    let settings = StreamSettings {
        namespace: namespace.clone(),
        max_subscribers: 2,
        max_publishers: 2,
        subscriber_buffer: 2,
        max_loaned: 2,
    };
    let node = IpcNode::new("sigcont_probe", settings).unwrap();
    // Both before the reactor's first wait, each given the time to be handled: nothing reads
    // the first before the second lands (the race a stopping process runs, made certain).
    // SAFETY: plain kill(2) to this process; SIGTERM is caught by iceoryx2's handler (installed
    // by IpcNode::new), SIGCONT to a running process does nothing of itself.
    unsafe { libc::kill(libc::getpid(), libc::SIGTERM) };
    std::thread::sleep(Duration::from_millis(20));
    unsafe { libc::kill(libc::getpid(), libc::SIGCONT) };
    std::thread::sleep(Duration::from_millis(20));
    let mut ticks = 0;
    let exit = node
        .run_reactor(&[], Some(Duration::from_millis(10)), |wake| {
            if matches!(wake, Wake::Tick) {
                ticks += 1;
            }
            // Two seconds without seeing the termination: it was lost.
            if ticks >= 200 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })
        .unwrap();
    drop(node);
    remove_namespace(&namespace).unwrap();
    assert_eq!(exit, Exit::Signal, "the SIGTERM was lost ({ticks} ticks)");
}
