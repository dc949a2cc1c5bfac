//! world binary (simulation only): the simulated dVRK until SIGINT/SIGTERM.

use std::process::ExitCode;
use std::time::Duration;

use shared::kinematics::Workcell;
use world::SimRobot;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let config = match shared::cli::config_or_exit("world", &args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let cell = match Workcell::from_config(&config.arm) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("world: workcell: {e}");
            return ExitCode::from(2);
        }
    };
    let jaw_open = config.arm.jaw_open_deg.to_radians();
    let robot = match SimRobot::start(
        [config.arm.left_listen, config.arm.right_listen],
        (cell.home_joints, [jaw_open; 2]),
        Duration::from_secs_f64(config.sim_robot.period_ms / 1e3),
        Duration::from_secs_f64(config.sim_robot.lag_ms / 1e3),
        false,
    ) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("world: cannot start the simulated robot: {e}");
            return ExitCode::FAILURE;
        }
    };
    eprintln!(
        "world: simulated dVRK streaming to {} and {} every {} ms",
        config.arm.left_listen, config.arm.right_listen, config.sim_robot.period_ms
    );
    shared::shutdown::install();
    while !shared::shutdown::requested() {
        std::thread::sleep(Duration::from_millis(50));
    }
    let s = robot.snapshot();
    eprintln!(
        "world: stopping; {} servo_jp goals executed, {} datagrams refused, faults {:?}",
        s.commands, s.refused_datagrams, s.faulted
    );
    ExitCode::SUCCESS
}
