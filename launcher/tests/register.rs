//! Camera registration through its command, as a lab runs it: the world, arm_proc and
//! camera_proc under the launcher (no planner), then `register`, which moves PSM1 through its
//! poses and writes the registration. The simulated camera is moved 1 cm and turned 2 degrees
//! from where the calibration pairs put it; the registration must find it within 2 mm and half
//! a degree, reprojecting within a pixel. Without the marker on the tool it says so, and writes
//! nothing.

use std::process::Command;
use std::time::Duration;

use crate::common;

use common::built_binaries;
use common::launcher::Launcher;
use test_support::config::TestConfig;

const BINARIES: [&str; 5] = ["launcher", "world", "arm_proc", "camera_proc", "register"];

/// The stack without its planner, up; the configuration written.
fn stack_for_registration(
    namespace: &str,
    ports: [u16; 2],
    marker: bool,
) -> (Launcher, TestConfig, test_support::config::ConfigFile) {
    let config = TestConfig::new(namespace)
        .ports(ports)
        .set_numbers("camera.sim_offset_m", &[0.01, 0.0, 0.0])
        .set_numbers("camera.sim_tilt_deg", &[0.0, 2.0, 0.0])
        .set("camera.sim_marker", marker);
    let file = config.written();
    let bin_dir = built_binaries(&BINARIES);
    let mut launcher = Launcher::start(
        &bin_dir,
        file.path(),
        &["--only", "world,arm_proc,camera_proc"],
    );
    launcher.expect_anywhere("camera_proc ready", Duration::from_secs(180), |l| {
        l.contains("camera_proc ready")
    });
    (launcher, config, file)
}

/// `register` run on the stack of `config`, writing into a scratch folder: its exit status,
/// what it said, and where it was to write (the folder lives as long as the returned guard).
fn register(
    namespace: &str,
    config: &std::path::Path,
) -> (
    std::process::ExitStatus,
    String,
    std::path::PathBuf,
    test_support::TempDir,
) {
    let dir = test_support::temp_dir(namespace);
    let out = dir.path().join("registration.toml");
    let run = Command::new(built_binaries(&BINARIES).join("register"))
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run register");
    let said = String::from_utf8_lossy(&run.stderr).into_owned();
    (run.status, said, out, dir)
}

/// Its own command (`scripts/register_sim.sh` runs the same registration, and the main job on
/// it): 18 poses of arm motion take 85 s or more, and the suite has the library test of the same
/// poses through the same camera and kinematics (`register/tests/simulated_camera.rs`).
#[test]
#[ignore = "85 s or more of arm motion: `cargo test -p launcher --test integration register:: -- --ignored`"]
fn register_finds_the_moved_simulated_camera() {
    let namespace = "t_register";
    let _cleanup = bus::ipc::NamespaceCleanup(namespace.into());
    let (_stack, config, file) = stack_for_registration(namespace, [48281, 48282], true);
    let (status, said, out, _dir) = register(namespace, file.path());
    assert!(status.success(), "register: {status:?}\n{said}");
    assert!(
        said.contains("registered over 18 poses (0 without the marker)"),
        "{said}"
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let registration = stack_config::registration::parse(&text, 1.0).unwrap();
    let (mm, deg) = register::off_the_simulated_camera(&config.config(), &registration).unwrap();
    eprintln!(
        "{} poses, {:.3} px RMS, {mm:.2} mm and {deg:.3} deg from the moved camera",
        registration.poses, registration.rms_px
    );
    assert!(registration.rms_px <= 1.0, "{text}");
    assert!(mm <= 2.0 && deg <= 0.5, "{mm} mm, {deg} deg:\n{text}");
    // The stack takes it: its map is the registered camera's, the pairs' moved by 1 cm and
    // 2 degrees at 0.6 m (about 3 cm, 80 px, along the image's x).
    // The recovery points are pixels: the shipped ones' table points as the moved camera sees
    // them (the shipped w_r would lie outside the box).
    let included = config
        .set("calibration.file", out.to_string_lossy().into_owned())
        .set_numbers("workspace.w_l_px", &[36.0, 240.0])
        .set_numbers("workspace.w_c_px", &[236.0, 240.0])
        .set_numbers("workspace.w_r_px", &[436.0, 240.0])
        .config();
    let centre = included.table_map.pixel_to_table(320.0, 240.0).unwrap();
    let nominal = included.calibration.pixel_to_table(320.0, 240.0).unwrap();
    assert!(
        (centre.x - nominal.x - 0.031).abs() < 0.003,
        "{centre:?} vs {nominal:?}"
    );
}

#[test]
fn without_the_marker_register_says_so_and_writes_nothing() {
    let namespace = "t_register_no_marker";
    let _cleanup = bus::ipc::NamespaceCleanup(namespace.into());
    let (_stack, _config, file) = stack_for_registration(namespace, [48283, 48284], false);
    let (status, said, out, _dir) = register(namespace, file.path());
    assert_eq!(status.code(), Some(1), "{said}");
    assert!(
        said.contains("the marker was found at 0 of 3 poses"),
        "{said}"
    );
    assert!(said.contains("not found in the image"), "{said}");
    assert!(!out.exists(), "a registration was written");
}
