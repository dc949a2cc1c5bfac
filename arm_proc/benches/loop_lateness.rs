//! Lateness of the real fixed-rate loop (wait for the absolute deadline, then tick) at 1 kHz on
//! the in-process backend, with the configured sleep-then-spin wait (`arm.spin_us`), over 60 s
//! idle and 60 s with the other core loaded by a spinning thread; then 20 s each with a plain
//! sleep (no spin), for reference. Prints p50, p99, p99.9, max and missed periods.
//! Run: `cargo bench -p arm_proc --bench loop_lateness` (LOOP_SECONDS=N to change the length).
//! Under `cargo test` it runs for half a second as a smoke test.

#![allow(clippy::needless_range_loop)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use arm_proc::backend::sim::SimBackend;
use arm_proc::controller::Controller;
use arm_proc::primitives::PrimitivePlanner;
use arm_proc::rt::{self, Lateness, LoopCore, LoopShared};
use stack_config::StackConfig;

/// The nearest-rank quantile `q` of sorted lateness samples (ns), in microseconds.
fn quantile(sorted: &[u32], q: f64) -> f64 {
    stats::nearest_rank(sorted, q).map_or(f64::NAN, |ns| ns as f64 / 1e3)
}

fn run(
    seconds: f64,
    load_other_core: bool,
    loop_cpu: usize,
    spin_ns: u64,
) -> (Vec<u32>, u64, String) {
    let config = StackConfig::defaults().unwrap();
    let planner = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
    let ticks = (seconds * 1000.0) as usize;
    let controller = Controller::new(1e-3, 0.03);
    let shared = Arc::new(LoopShared::new(*controller.report()));
    let hog_stop = Arc::new(AtomicBool::new(false));
    let hog = load_other_core.then(|| {
        let stop = hog_stop.clone();
        std::thread::spawn(move || {
            let _ = platform::sched::pin_current_thread(1 - loop_cpu.min(1));
            let mut x = 0u64;
            while !stop.load(Ordering::Relaxed) {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                std::hint::black_box(x);
            }
        })
    });
    let loop_thread = {
        let shared = shared.clone();
        let home = planner.home();
        std::thread::spawn(move || {
            let report = rt::prepare_realtime(80, loop_cpu);
            let mut core = LoopCore {
                controller,
                backend: SimBackend::new(&home, 0.005),
                lateness: Lateness::with_samples(ticks),
            };
            let stopper = {
                let shared = shared.clone();
                std::thread::spawn(move || {
                    std::thread::sleep(Duration::from_secs_f64(seconds));
                    shared.stop.store(true, Ordering::Relaxed);
                })
            };
            rt::run(&mut core, &shared, 1_000_000, spin_ns);
            let _ = stopper.join();
            (core.lateness, report.describe())
        })
    };
    let (lateness, setup) = loop_thread.join().unwrap();
    hog_stop.store(true, Ordering::Relaxed);
    if let Some(h) = hog {
        let _ = h.join();
    }
    (lateness.samples, lateness.timing.missed_deadlines, setup)
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let seconds: f64 = std::env::var("LOOP_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if full { 60.0 } else { 0.5 });
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let loop_cpu = if cpus > 1 { 1 } else { 0 };
    println!("arm loop lateness at 1 kHz, loop on CPU {loop_cpu}");
    println!(
        "| case | ticks | p50 (us) | p99 (us) | p99.9 (us) | max (us) | missed periods |\n|---|---:|---:|---:|---:|---:|---:|"
    );
    let mut setup_line = String::new();
    let spin_ns = (StackConfig::defaults().unwrap().arm.spin_us * 1e3) as u64;
    let reference = (seconds / 3.0).max(0.2);
    let cases = [
        ("idle, sleep then spin", false, spin_ns, seconds),
        ("other core loaded, sleep then spin", true, spin_ns, seconds),
        ("idle, plain sleep", false, 0, reference),
        ("other core loaded, plain sleep", true, 0, reference),
    ];
    for (name, load, spin, secs) in cases {
        if load && cpus < 2 {
            continue;
        }
        let (mut samples, missed, setup) = run(secs, load, loop_cpu, spin);
        setup_line = setup;
        samples.sort_unstable();
        if samples.is_empty() {
            println!("| {name} | 0 | - | - | - | - | - |");
            continue;
        }
        println!(
            "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {missed} |",
            samples.len(),
            quantile(&samples, 0.5),
            quantile(&samples, 0.99),
            quantile(&samples, 0.999),
            quantile(&samples, 1.0),
        );
    }
    println!("{setup_line}");
}
