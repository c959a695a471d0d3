//! `agent --id K`: one UAV. Normally started by `orchestrator run`.

use clap::Parser;
use std::path::PathBuf;
use uav_agent::runtime::{run, AgentConfig};
use uav_contract::ipc::RunPrefix;

/// One UAV agent of a swarm run.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// This UAV's id (1-based).
    #[arg(long)]
    id: u16,
    /// Mission file (TOML); the agent reads only its briefing (no disturbance matrices).
    #[arg(long)]
    scenario: PathBuf,
    /// The run's iceoryx2 prefix.
    #[arg(long)]
    prefix: String,
    /// Run directory (the agent appends to agent-K.jsonl).
    #[arg(long)]
    run_dir: PathBuf,
    /// Started again after leaving: learn the swarm first, then ask to be admitted.
    #[arg(long)]
    rejoin: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let prefix = RunPrefix::new(&a.prefix)?;
    run(AgentConfig { id: a.id, scenario: a.scenario, prefix, run_dir: a.run_dir, rejoin: a.rejoin })
}
