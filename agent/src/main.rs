//! `agent --id K`: one UAV. Normally started by `orchestrator run`.

use clap::Parser;
use uav_agent::runtime::{run, AgentConfig};
use uav_contract::ipc::RunArgs;

/// One UAV agent of a swarm run.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// This UAV's id (1-based).
    #[arg(long)]
    id: u16,
    /// The mission (the agent reads only its briefing: no disturbance matrices), prefix and
    /// run directory (it appends to agent-K.jsonl).
    #[command(flatten)]
    run: RunArgs,
    /// Started again after leaving: learn the swarm first, then ask to be admitted.
    #[arg(long)]
    rejoin: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let prefix = a.run.prefix()?;
    run(AgentConfig { id: a.id, scenario: a.run.scenario, prefix, run_dir: a.run.run_dir, rejoin: a.rejoin })
}
