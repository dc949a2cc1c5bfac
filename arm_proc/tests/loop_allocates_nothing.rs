//! The loop allocates nothing: a counting global allocator watches this thread while the real
//! tick (backend read, inputs, controller, backend write, shared cells) runs a whole primitive,
//! a hold, a fault and a reset, and while the loop's wait for its deadline and the lateness
//! recording run.

#![allow(clippy::needless_range_loop)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

mod common;

use arm_proc::backend::sim::SimBackend;
use arm_proc::controller::{Controller, Input, Reason};
use arm_proc::primitives::PrimitivePlanner;
use arm_proc::rt::{Lateness, LoopCore, LoopShared};
use bus::messages::ArmStatus;
use platform::periodic::{LatePolicy, Periodic, Wake};
use stack_config::StackConfig;

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if WATCHING.with(|w| w.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if WATCHING.with(|w| w.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if WATCHING.with(|w| w.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn watched<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    WATCHING.with(|w| w.set(true));
    let r = f();
    WATCHING.with(|w| w.set(false));
    (r, ALLOCATIONS.load(Ordering::Relaxed) - before)
}

#[test]
fn ticks_allocate_and_free_nothing() {
    let config = StackConfig::defaults().unwrap();
    let planner = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
    let mut core = LoopCore {
        controller: Controller::new(1e-3, config.arm.measurement_timeout_ms / 1e3),
        backend: SimBackend::new(&planner.home(), config.sim_robot.lag_ms / 1e3),
        lateness: Default::default(),
    };
    let shared = LoopShared::new(*core.controller.report());
    let mut now = 1_000_000_000u64;
    core.tick(&shared, now);

    let command = common::node_deletion(1, 0.01, 0.4, -0.03);
    // Planning allocates (it runs on the IPC thread); the loop's ticks must not.
    let plan = Box::new(
        planner
            .plan(&command, &core.controller.report().setpoint)
            .unwrap(),
    );
    let ticks = (plan.duration_s() * 1000.0) as u64 + 500;
    shared.inputs.push(Input::Execute(plan)).unwrap();

    let (statuses, allocations) = watched(|| {
        let mut done = false;
        for _ in 0..ticks {
            now += 1_000_000;
            core.tick(&shared, now);
            done |= core.controller.report().status == ArmStatus::Done;
        }
        // A hold, a fault from outside, ticks while faulted, and a reset.
        shared.inputs.push(Input::Hold(2)).ok();
        now += 1_000_000;
        core.tick(&shared, now);
        shared.inputs.push(Input::Fault(Reason::default())).ok();
        for _ in 0..100 {
            now += 1_000_000;
            core.tick(&shared, now);
        }
        let faulted = core.controller.report().status == ArmStatus::Fault;
        shared.inputs.push(Input::Reset(3)).ok();
        now += 1_000_000;
        core.tick(&shared, now);
        (done, faulted, core.controller.report().status)
    });
    assert_eq!(statuses, (true, true, ArmStatus::Done));
    assert!(ticks > 1000);
    assert_eq!(
        allocations, 0,
        "the loop allocated or freed {allocations} times"
    );
    // The finished plan went back through the retired queue, to be freed outside the loop.
    assert!(shared.retired.pop().is_some());
}

#[test]
fn waiting_for_the_deadline_allocates_nothing() {
    // The arm's wait (sleep, then spin) at a short period; nothing here depends on how late
    // the ticks come on a busy machine.
    let mut schedule = Periodic::new(50_000, LatePolicy::KeepPhase).spin_before_deadline(20_000);
    let mut lateness = Lateness::default();
    let (ticks, allocations) = watched(|| {
        let mut ticks = 0;
        while ticks < 200 {
            if let Wake::Tick(tick) = schedule.wait() {
                lateness.record(&tick, schedule.stats());
                ticks += 1;
            }
        }
        ticks
    });
    assert_eq!(ticks, 200);
    assert_eq!(lateness.timing.ticks, 200);
    assert_eq!(
        allocations, 0,
        "the wait allocated or freed {allocations} times"
    );
}

/// The same with the CRTK backend, against the simulated dVRK's CRTK front end on a DDS
/// domain of their own: the DDS thread brings the arms up and streams while the loop ticks in
/// real time through a whole Node Deletion, and the loop's thread allocates nothing (DDS's
/// threads do, off the loop).
#[test]
fn ticks_over_crtk_allocate_and_free_nothing() {
    use arm_proc::backend::crtk::CrtkBackend;
    use platform::clock::monotonic_ns;
    use std::time::{Duration, Instant};

    let domain = 83;
    let names = ["PSM1".to_string(), "PSM2".to_string()];
    let config = StackConfig::defaults().unwrap();
    let planner = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
    let home = planner.home();
    let _robot = world::SimRobot::start_crtk(
        domain,
        names.clone(),
        (home.joints, home.jaws),
        world::RobotOptions {
            period: Duration::from_millis(2),
            lag: Duration::from_millis(5),
            record_goals: false,
            monitor_file: None,
        },
    )
    .unwrap();
    let backend = CrtkBackend::start(domain, names, Duration::from_millis(10), false).unwrap();
    let mut core = LoopCore {
        controller: Controller::new(1e-3, config.arm.measurement_timeout_ms / 1e3),
        backend,
        lateness: Default::default(),
    };
    let shared = LoopShared::new(*core.controller.report());
    // Brought up (matched, enabled, homed) and heard: the controller is ready for primitives.
    let end = Instant::now() + Duration::from_secs(30);
    while !core.controller.report().commanding {
        assert!(
            Instant::now() < end,
            "the arms were never brought up over CRTK"
        );
        core.tick(&shared, monotonic_ns());
        std::thread::sleep(Duration::from_millis(1));
    }
    let command = common::node_deletion(1, 0.01, 0.4, -0.03);
    let plan = Box::new(
        planner
            .plan(&command, &core.controller.report().setpoint)
            .unwrap(),
    );
    // Until it is done: the plan waits out measurements older than a few periods (100 Hz
    // ones, on a machine the suite keeps busy), so it may take longer than it says.
    let limit = Duration::from_secs_f64(plan.duration_s() * 3.0 + 10.0);
    shared.inputs.push(Input::Execute(plan)).unwrap();
    let (status, allocations) = watched(|| {
        let start = Instant::now();
        while start.elapsed() < limit {
            core.tick(&shared, monotonic_ns());
            let status = core.controller.report().status;
            if status == ArmStatus::Done || status == ArmStatus::Fault {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        core.controller.report().status
    });
    assert_eq!(
        status,
        ArmStatus::Done,
        "{}",
        core.controller.report().fault.as_str()
    );
    assert_eq!(
        allocations, 0,
        "the loop allocated or freed {allocations} times over CRTK"
    );
}
