//! `orchestrator`: launch, fault and inspect swarm missions (see `orchestrator --help`).

use clap::Parser;

fn main() {
    match uav_orchestrator::cli::main_with(uav_orchestrator::cli::Cli::parse()) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(uav_orchestrator::error::exit_code(&e));
        }
    }
}
