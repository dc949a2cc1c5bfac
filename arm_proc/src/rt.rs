//! The fixed-rate loop: absolute deadlines on CLOCK_MONOTONIC, lateness measured every tick,
//! memory locked and SCHED_FIFO on a pinned CPU when the process is allowed to.

use std::sync::atomic::{AtomicBool, Ordering};

use bus::messages::LoopTiming;
use crossbeam::atomic::AtomicCell;
use crossbeam::queue::ArrayQueue;
use platform::clock::{monotonic_ns, sleep_until};

use crate::backend::{ArmBackend, BackendHealth};
use crate::controller::{Controller, Input, Report};
use crate::primitives::Plan;

/// What could and could not be set up for real-time operation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RealtimeReport {
    pub memory_locked: Result<(), String>,
    pub fifo: Result<(), String>,
    pub pinned: Result<(), String>,
}

impl RealtimeReport {
    /// One line, said once at start.
    pub fn describe(&self) -> String {
        let part = |name: &str, r: &Result<(), String>| match r {
            Ok(()) => format!("{name}: yes"),
            Err(e) => format!("{name}: NO ({e})"),
        };
        format!(
            "real-time setup: {}; {}; {}",
            part("memory locked", &self.memory_locked),
            part("SCHED_FIFO", &self.fifo),
            part("pinned", &self.pinned)
        )
    }
}

/// Locks memory, takes SCHED_FIFO at `priority` and pins the calling thread to `cpu`, each when
/// permitted. Call on the loop thread.
pub fn prepare_realtime(priority: u32, cpu: usize) -> RealtimeReport {
    let last_error = || std::io::Error::last_os_error().to_string();
    // SAFETY: plain syscalls with valid arguments.
    let memory_locked = if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(last_error())
    };
    let param = libc::sched_param {
        sched_priority: priority as i32,
    };
    // SAFETY: as above.
    let fifo = if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(last_error())
    };
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let pinned = if cpu < cpus {
        platform::sched::pin_current_thread(cpu)
    } else {
        Err(format!("cpu {cpu} not available ({cpus} CPUs)"))
    };
    RealtimeReport {
        memory_locked,
        fifo,
        pinned,
    }
}

/// Lateness statistics of the loop (wake-up minus deadline).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Lateness {
    pub timing: LoopTiming,
    /// Raw lateness of each tick in ns, while the preallocated capacity lasts (benchmarks);
    /// empty and never grown in production, so recording allocates nothing.
    pub samples: Vec<u32>,
}

impl Lateness {
    /// Keeps the raw lateness of up to `ticks` ticks.
    pub fn with_samples(ticks: usize) -> Self {
        Self {
            timing: LoopTiming::default(),
            samples: Vec::with_capacity(ticks),
        }
    }

    pub fn record(&mut self, lateness_ns: u64, period_ns: u64) {
        if self.samples.len() < self.samples.capacity() {
            self.samples.push(lateness_ns.min(u32::MAX as u64) as u32);
        }
        let t = &mut self.timing;
        t.ticks += 1;
        t.max_lateness_ns = t.max_lateness_ns.max(lateness_ns);
        if lateness_ns >= period_ns {
            t.missed_deadlines += 1;
        }
        let us = lateness_ns / 1_000;
        let bucket = if us == 0 {
            0
        } else {
            (63 - us.leading_zeros() as usize).min(15)
        };
        t.lateness_histogram_us[bucket] += 1;
    }
}

/// Everything the loop shares with the rest of the process: lock-free queues and cells only.
pub struct LoopShared {
    pub inputs: ArrayQueue<Input>,
    pub retired: ArrayQueue<Box<Plan>>,
    pub report: AtomicCell<Report>,
    pub timing: AtomicCell<LoopTiming>,
    pub health: AtomicCell<BackendHealth>,
    pub stop: AtomicBool,
}

impl LoopShared {
    pub fn new(first_report: Report) -> Self {
        Self {
            inputs: ArrayQueue::new(16),
            retired: ArrayQueue::new(16),
            report: AtomicCell::new(first_report),
            timing: AtomicCell::new(LoopTiming::default()),
            health: AtomicCell::new(BackendHealth::default()),
            stop: AtomicBool::new(false),
        }
    }
}

/// One tick's work, without the sleep: what the allocation test drives directly.
pub struct LoopCore<B: ArmBackend> {
    pub controller: Controller,
    pub backend: B,
    pub lateness: Lateness,
}

impl<B: ArmBackend> LoopCore<B> {
    pub fn tick(&mut self, shared: &LoopShared, now_ns: u64) {
        let measured = self.backend.measured(now_ns);
        while let Some(input) = shared.inputs.pop() {
            self.controller.apply(input, now_ns, &measured);
        }
        if let Some(setpoint) = self.controller.tick(now_ns, &measured) {
            self.backend.command(&setpoint, now_ns);
        }
        if let Some(plan) = self.controller.take_retired() {
            // A full queue would mean dropping (freeing) here; it holds 16 and is drained at
            // 100 Hz, so keep the plan in the controller for the next tick instead.
            if let Err(plan) = shared.retired.push(plan) {
                self.controller.give_back_retired(plan);
            }
        }
        shared.report.store(*self.controller.report());
        shared.timing.store(self.lateness.timing);
        shared.health.store(self.backend.health());
    }
}

/// Runs the loop at `period_ns` until `shared.stop`: wait for the absolute deadline, measure the
/// lateness, tick. The wait sleeps until `spin_ns` before the deadline and spins the rest:
/// waking a halted CPU from a timer costs tens of microseconds on some machines (VMs, deep
/// C-states), more than the loop can afford. A tick a whole period late counts as missed and
/// the schedule moves on rather than bursting to catch up.
pub fn run<B: ArmBackend>(
    core: &mut LoopCore<B>,
    shared: &LoopShared,
    period_ns: u64,
    spin_ns: u64,
) {
    let mut deadline = monotonic_ns() + period_ns;
    while !shared.stop.load(Ordering::Relaxed) {
        sleep_until(deadline.saturating_sub(spin_ns));
        while monotonic_ns() < deadline {
            std::hint::spin_loop();
        }
        let now = monotonic_ns();
        let lateness = now.saturating_sub(deadline);
        core.lateness.record(lateness, period_ns);
        core.tick(shared, now);
        deadline += period_ns;
        if now > deadline {
            deadline = now + period_ns - (now - deadline) % period_ns;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lateness_buckets_and_misses() {
        let mut l = Lateness::default();
        for ns in [0, 999, 1_000, 3_000, 70_000, 1_000_000, 5_000_000_000] {
            l.record(ns, 1_000_000);
        }
        let h = l.timing.lateness_histogram_us;
        assert_eq!(h[0], 3); // 0, 999 ns, 1 us
        assert_eq!(h[1], 1); // 3 us
        assert_eq!(h[6], 1); // 70 us
        assert_eq!(h[9], 1); // 1 ms
        assert_eq!(h[15], 1); // 5 s, clamped to the last bucket
        assert_eq!(l.timing.missed_deadlines, 2);
        assert_eq!(l.timing.max_lateness_ns, 5_000_000_000);
    }
}
