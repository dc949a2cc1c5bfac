//! The fixed-rate loop: absolute deadlines on CLOCK_MONOTONIC (`platform::periodic`), lateness
//! measured every tick, memory locked and SCHED_FIFO on a pinned CPU when the process is
//! allowed to.

use std::sync::atomic::{AtomicBool, Ordering};

use bus::messages::LoopTiming;
use crossbeam::atomic::AtomicCell;
use crossbeam::queue::ArrayQueue;
use platform::clock::monotonic_ns;
use platform::periodic::{LatePolicy, LoopStats, Periodic, Tick, Wake};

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
    /// Every part of the set-up succeeded (otherwise the loop runs, with worse timing).
    pub fn complete(&self) -> bool {
        self.memory_locked.is_ok() && self.fifo.is_ok() && self.pinned.is_ok()
    }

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

/// Lateness statistics of the loop (wake-up minus deadline), as `ArmState.timing` carries them.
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

    /// Takes `tick`'s raw lateness and the schedule's statistics after it.
    pub fn record(&mut self, tick: &Tick, stats: &LoopStats) {
        if self.samples.len() < self.samples.capacity() {
            self.samples
                .push(tick.lateness_ns.min(u32::MAX as u64) as u32);
        }
        self.timing = loop_timing(stats);
    }
}

/// The schedule's statistics in the message's layout.
pub fn loop_timing(stats: &LoopStats) -> LoopTiming {
    LoopTiming {
        ticks: stats.ticks,
        // The message counts ticks that woke a whole period or more late, which the schedule
        // calls late ticks (its missed deadlines are the periods those ticks dropped).
        missed_deadlines: stats.late_ticks,
        max_lateness_ns: stats.worst_lateness_ns,
        lateness_histogram_us: stats.lateness_histogram_us,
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
        match self.controller.tick(now_ns, &measured) {
            Some(setpoint) => {
                let restarted_from_ns = self.controller.restarted_from_ns();
                self.backend.command(&setpoint, restarted_from_ns, now_ns)
            }
            None => self.backend.withhold(),
        }
        if let Some(resync) = self.controller.take_resync() {
            self.backend.resync(resync.release_peers);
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
/// lateness, tick. The wait sleeps until `spin_ns` before the deadline and spins the rest (see
/// `Periodic::spin_before_deadline`).
///
/// Late ticks: `KeepPhase`. A tick a whole period late runs at once, counts as missed, and the
/// schedule moves on to its next deadline rather than bursting to catch up: the controller
/// clamps each setpoint step to one period of velocity and samples the trajectory at the time
/// the tick runs, so ticks run back to back would move the arm several periods' worth of steps
/// in no time. Keeping the phase keeps the long-run rate exactly `1 / period` and every
/// lateness measured against the one schedule.
pub fn run<B: ArmBackend>(
    core: &mut LoopCore<B>,
    shared: &LoopShared,
    period_ns: u64,
    spin_ns: u64,
) {
    let mut schedule = Periodic::new(period_ns, LatePolicy::KeepPhase)
        .spin_before_deadline(spin_ns)
        .first_deadline_at(monotonic_ns() + period_ns);
    while !shared.stop.load(Ordering::Relaxed) {
        // A signal cut the sleep short: look at the stop flag, then wait for the same deadline.
        let Wake::Tick(tick) = schedule.wait() else {
            continue;
        };
        core.lateness.record(&tick, schedule.stats());
        core.tick(shared, tick.now_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_carries_the_schedules_statistics() {
        let stats = LoopStats {
            ticks: 10,
            late_ticks: 2,
            missed_deadlines: 5,
            worst_lateness_ns: 3_000_000,
            last_lateness_ns: 1_000,
            lateness_histogram_us: [1; 16],
        };
        let tick = Tick {
            deadline_ns: 0,
            now_ns: 1_000,
            lateness_ns: 1_000,
            missed: 0,
        };
        let mut l = Lateness::with_samples(1);
        l.record(&tick, &stats);
        l.record(&tick, &stats);
        assert_eq!(l.samples, [1_000], "kept within the preallocated capacity");
        let t = l.timing;
        assert_eq!((t.ticks, t.missed_deadlines), (10, 2));
        assert_eq!(t.max_lateness_ns, 3_000_000);
        assert_eq!(t.lateness_histogram_us, [1; 16]);
    }
}
