//! CPU placement of the calling thread, and what the CPU is.

/// Pins the calling thread to one CPU. Fails (with the OS's reason) when the CPU does not exist
/// or the process may not use it.
pub fn pin_current_thread(cpu: usize) -> Result<(), String> {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET write within it; sched_setaffinity reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        if cpu >= 8 * std::mem::size_of::<libc::cpu_set_t>() {
            return Err(format!("cpu {cpu} is beyond the CPU set size"));
        }
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(format!(
                "cannot pin to cpu {cpu}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    Ok(())
}

/// The CPU the calling thread runs on now.
pub fn current_cpu() -> Option<usize> {
    // SAFETY: sched_getcpu has no preconditions.
    let cpu = unsafe { libc::sched_getcpu() };
    (cpu >= 0).then_some(cpu as usize)
}

/// The CPU's model name as `/proc/cpuinfo` gives it ("AMD EPYC"), or None where it names none:
/// for the records of what ran where (tables, benchmark results, data manifests).
pub fn cpu_model() -> Option<String> {
    std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|t| {
        t.lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    })
}

/// Moves the calling thread, and every thread it starts afterwards, to `SCHED_IDLE`: it then
/// runs only on CPU time no other thread of the machine wants. For work that must never cost
/// the robot a decision (the recorder's encoding beside perception and the planner on a
/// 2-core PC). Fails with the OS's reason.
pub fn run_in_idle_time() -> Result<(), String> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler reads the param it is given; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } != 0 {
        return Err(format!(
            "cannot take SCHED_IDLE: {}",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// Whether the calling thread runs in idle time only (`run_in_idle_time`).
pub fn runs_in_idle_time() -> bool {
    // SAFETY: sched_getscheduler has no preconditions; pid 0 is the calling thread.
    unsafe { libc::sched_getscheduler(0) == libc::SCHED_IDLE }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_put_in_idle_time_stays_there_and_its_children_inherit_it() {
        // In a thread of its own: the test harness's other threads keep their policy.
        std::thread::spawn(|| {
            assert!(!runs_in_idle_time());
            run_in_idle_time().unwrap();
            assert!(runs_in_idle_time());
            let child = std::thread::spawn(runs_in_idle_time).join().unwrap();
            assert!(child, "a thread started afterwards inherits SCHED_IDLE");
        })
        .join()
        .unwrap();
    }

    #[test]
    fn pinning_moves_the_thread_and_bad_cpus_fail() {
        std::thread::spawn(|| {
            pin_current_thread(0).unwrap();
            assert_eq!(current_cpu(), Some(0));
            assert!(pin_current_thread(100_000).is_err());
        })
        .join()
        .unwrap();
    }
}
