//! camera_proc's sim and replay sources through the real camera loop (`run_camera`, frames
//! written in place into loaned iceoryx2 samples) at 30 Hz for about two seconds each; prints
//! the achieved frame rate and the time per frame spent in the source (render or decode) and in
//! the publishing around it.
//!
//! Run: `cargo bench -p benches --bench camera_rate` (release). Under `cargo test` (debug) it
//! runs fewer frames, so it stays short; its figures then mean nothing.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use bus::fixed::FixedVec;
use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{CableNode, CableState};
use bus::services;
use camera_proc::{CameraStats, FrameSource, ReplaySource, SimSource, run_camera};
use opencv::core::{Mat, Vec3b, Vector};
use opencv::imgcodecs;
use sim::{Appearance, Scene};
use stack_config::StackConfig;

const NAMESPACE: &str = "b_camrate";
const R: f64 = 0.0025;

fn cable() -> Vec<[f64; 3]> {
    (0..80)
        .map(|i| {
            let t = i as f64 / 79.0;
            [-0.085 + 0.17 * t, 0.035 * (t * 7.0).sin(), R]
        })
        .collect()
}

/// The world's side: publishes the cable state at 30 Hz until told to stop.
fn world(config: StackConfig, stop: Arc<AtomicBool>) {
    let node = IpcNode::new("camrate_world", StreamSettings::from_config(&config.ipc)).unwrap();
    let mut publisher = node.publisher::<CableState>(services::WORLD_CABLE).unwrap();
    let wire: Vec<CableNode> = cable()
        .iter()
        .map(|p| CableNode {
            position: p.map(|v| v as f32),
        })
        .collect();
    let wire = FixedVec::from_slice(&wire).unwrap();
    let mut seq = 0;
    while !stop.load(Ordering::Relaxed) {
        publisher
            .publish_in_place(|s: &mut CableState| {
                *s = CableState {
                    seq,
                    seed: 11,
                    radius_m: R as f32,
                    held_by: [-1, -1],
                    nodes: wire,
                    ..Default::default()
                };
            })
            .unwrap();
        seq += 1;
        std::thread::sleep(Duration::from_millis(33));
    }
}

/// A folder of rendered PNGs for the replay source, removed with the returned guard.
fn replay_folder(
    config: &StackConfig,
    files: usize,
) -> (test_support::TempDir, std::path::PathBuf) {
    let guard = test_support::temp_dir(&format!("{NAMESPACE}_replay"));
    let dir = guard.path().to_path_buf();
    let camera = calibration::sim_camera::camera_from_calibration(&config.calibration).unwrap();
    let nodes = cable();
    let scene = Scene {
        nodes: &nodes,
        radius: R,
        grippers: [None, None],
    };
    let mut rgb = vec![0u8; 640 * 480 * 3];
    for i in 0..files {
        sim::render(
            &scene,
            &Appearance::from_seed(i as u64),
            &camera,
            0,
            &mut rgb,
        )
        .unwrap();
        let bgr: Vec<Vec3b> = rgb
            .chunks_exact(3)
            .map(|p| Vec3b::from([p[2], p[1], p[0]]))
            .collect();
        let mat = Mat::new_rows_cols_with_data(480, 640, &bgr).unwrap();
        let path = dir.join(format!("frame_{i:03}.png"));
        assert!(imgcodecs::imwrite(&path, &mat, &Vector::new()).unwrap());
    }
    (guard, dir)
}

fn measure(config: &StackConfig, source: &mut dyn FrameSource, frames: u64) -> (CameraStats, f64) {
    let start = Instant::now();
    let stats = run_camera(config, source, Some(frames)).unwrap();
    (stats, start.elapsed().as_secs_f64())
}

fn row(name: &str, stats: &CameraStats, seconds: f64) {
    let n = stats.published.max(1) as f64;
    println!(
        "| {name} | {} | {:.2} | {:.1} | {:.2} | {:.1} | {} | {} |",
        stats.published,
        seconds,
        stats.published as f64 / seconds,
        stats.fill_ns as f64 / n / 1e6,
        stats.publish_ns as f64 / n / 1e3,
        stats.waiting,
        stats.skipped,
    );
}

fn main() {
    let frames: u64 = if cfg!(debug_assertions) { 8 } else { 60 };
    let mut config = StackConfig::defaults().unwrap();
    config.ipc.namespace = NAMESPACE.to_string();
    config.camera.rate_hz = 30.0;

    let stop = Arc::new(AtomicBool::new(false));
    let world_thread = {
        let (config, stop) = (config.clone(), stop.clone());
        std::thread::spawn(move || world(config, stop))
    };
    let mut sim_source = SimSource::new(&config).unwrap();
    let (sim_stats, sim_s) = measure(&config, &mut sim_source, frames);
    stop.store(true, Ordering::Relaxed);
    world_thread.join().unwrap();
    drop(sim_source);

    let (_replay_dir, dir) = replay_folder(&config, 10);
    let mut replay = ReplaySource::open(&dir, true).unwrap();
    // OpenCV's first decode loads its codecs (a few hundred ms): keep that out of the rate.
    let mut scratch = vec![0u8; bus::messages::FRAME_BYTES].into_boxed_slice();
    replay.fill((&mut scratch[..]).try_into().unwrap()).unwrap();
    let (replay_stats, replay_s) = measure(&config, &mut replay, frames);

    println!(
        "camera_proc sources at {} Hz, {frames} frames each",
        config.camera.rate_hz
    );
    println!(
        "| source | frames | seconds | frames/s | source ms/frame | publish us/frame | waiting | skipped |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    row("sim (render)", &sim_stats, sim_s);
    row("replay (PNG decode)", &replay_stats, replay_s);
}
