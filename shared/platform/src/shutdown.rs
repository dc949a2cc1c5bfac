//! SIGINT/SIGTERM as a flag, for processes without an iceoryx2 node to catch them.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Installs the handlers (idempotent).
pub fn install() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// Gives SIGABRT back its default action: the process ends (dumping core where that is on).
///
/// The watchdog (systemd's, or the launcher's) sends SIGABRT to a process that stopped keeping
/// it alive, and expects it to end. iceoryx2's signal handler catches SIGABRT among others, so
/// without this a hung process that wakes up again (a SIGSTOP, then SIGCONT) carries on as if
/// nothing happened, and is only killed after its stop timeout.
pub fn let_abort_end_the_process() {
    // SAFETY: restoring a default disposition has no preconditions.
    unsafe {
        libc::signal(libc::SIGABRT, libc::SIG_DFL);
    }
}

/// Gives SIGCONT back its default action: it wakes a stopped process and is otherwise ignored.
///
/// iceoryx2's signal handler keeps only the last signal it caught, and it catches SIGCONT.
/// systemd and the launcher both send SIGCONT right after SIGTERM (a stopped process could not
/// act on the SIGTERM otherwise), so with iceoryx2's handler on SIGCONT the termination could
/// be overwritten before the reactor read it: the process then ran on until its stop timeout's
/// SIGKILL (seen as arm_proc killed at the end of 5 of 24 episodes of the recorder's benchmark).
pub fn keep_continue_from_hiding_a_termination() {
    // SAFETY: restoring a default disposition has no preconditions.
    unsafe {
        libc::signal(libc::SIGCONT, libc::SIG_DFL);
    }
}

/// Gives SIGINT and SIGTERM back their default action: the process ends at once.
///
/// For a process whose state survives a kill at any moment (the planner's journal, resumed by
/// its next instance): waiting for a point to stop at would hold `systemctl stop` for up to the
/// stop timeout, and end in SIGKILL anyway.
pub fn let_termination_end_the_process() {
    // SAFETY: restoring default dispositions has no preconditions.
    unsafe {
        libc::signal(libc::SIGINT, libc::SIG_DFL);
        libc::signal(libc::SIGTERM, libc::SIG_DFL);
    }
}
