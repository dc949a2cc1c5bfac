//! `register`: camera registration on the running stack (see `register::session`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use stack_config::cli::ConfigArgs;

/// Camera registration: PSM1 shows the ArUco marker on its tool at a set of poses, the camera's
/// pose is fitted, and written to a file `calibration.file` can include. arm_proc and
/// camera_proc must be running (the planner not): `launcher --only world,arm_proc,camera_proc`
/// in simulation.
#[derive(Parser)]
#[command(name = "register")]
struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Where to write the registration [default: calibration.file, else
    /// config/registration.toml]
    #[arg(long, value_name = "PATH")]
    out: Option<PathBuf>,
    /// Simulation: register nothing, say how far the registration in PATH lies from the
    /// simulated camera this configuration moves (`camera.sim_offset_m`, `sim_tilt_deg`)
    #[cfg(feature = "sim")]
    #[arg(long, value_name = "PATH")]
    compare_with_sim: Option<PathBuf>,
}

fn main() -> ExitCode {
    platform::log::init("register");
    let args: Args = match stack_config::cli::parse_or_exit("register") {
        Ok(a) => a,
        Err(code) => return code,
    };
    let config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    #[cfg(feature = "sim")]
    if let Some(path) = &args.compare_with_sim {
        return compare_with_sim(&config, path);
    }
    let out = args
        .out
        .unwrap_or_else(|| match config.calibration_points.file.as_str() {
            "" => PathBuf::from("config/registration.toml"),
            file => PathBuf::from(file),
        });
    match register::session::run(&config, &out, &mut |line| tracing::info!("{line}")) {
        Ok(r) => {
            let c = &r.registration.camera;
            tracing::info!(
                "registered over {} poses ({} without the marker): {:.3} px RMS; camera at ({:.4}, {:.4}, {:.4}) m; written to {}",
                r.registration.poses,
                r.missed.len(),
                r.registration.rms_px,
                c.centre[0],
                c.centre[1],
                c.centre[2],
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}

/// `--compare-with-sim`: the registration at `path` against the simulated camera's truth.
#[cfg(feature = "sim")]
fn compare_with_sim(config: &stack_config::StackConfig, path: &std::path::Path) -> ExitCode {
    let registration = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: {e}", path.display()))
        .and_then(|text| {
            stack_config::registration::parse(&text, config.calibration_points.max_rms_error_px)
                .map_err(|e| format!("{}: {e}", path.display()))
        })
        .and_then(|r| {
            register::off_the_simulated_camera(config, &r)
                .map(|off| (r, off))
                .map_err(|e| e.to_string())
        });
    match registration {
        Ok((r, (mm, deg))) => {
            println!(
                "registration {}: {} poses, {:.3} px RMS; {mm:.2} mm and {deg:.3} deg from the simulated camera (moved {:?} m, turned {:?} deg)",
                path.display(),
                r.poses,
                r.rms_px,
                config.camera.sim_offset_m,
                config.camera.sim_tilt_deg
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}
