//! perception_gateway: the perception PC's gateway of a stack on two PCs (see the crate's documentation).

fn main() -> std::process::ExitCode {
    net_gateway::main_of("perception_gateway", net_gateway::perception::run)
}
