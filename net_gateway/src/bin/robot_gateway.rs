//! robot_gateway: the robot PC's gateway of a stack on two PCs (see the crate's documentation).

fn main() -> std::process::ExitCode {
    net_gateway::main_of("robot_gateway", net_gateway::robot::run)
}
