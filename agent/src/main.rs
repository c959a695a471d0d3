//! `agent --id K`: one UAV. Normally started by `orchestrator run`.

use clap::Parser;
use uav_agent::runtime::{run, AgentConfig};
use uav_contract::ids::UavId;
use uav_transport::cli::RunArgs;
use uav_transport::zenoh::Role;

/// One UAV agent of a swarm run.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// This UAV's id (1-based).
    #[arg(long)]
    id: UavId,
    /// The mission (the agent reads only its briefing: no disturbance matrices), prefix and
    /// run directory (it appends to agent-K.jsonl).
    #[command(flatten)]
    run: RunArgs,
    /// Started again after leaving: learn the swarm first, then ask to be admitted.
    #[arg(long)]
    rejoin: bool,
}

/// Counts heap allocations for the report `UAV_ALLOC_REPORT` asks for
/// ([`uav_contract::alloc_count`]).
#[global_allocator]
static ALLOC: uav_contract::alloc_count::Counting = uav_contract::alloc_count::Counting;

fn main() {
    let a = Args::parse();
    if let Err(e) = main_with(a) {
        eprintln!("error: {e:#}");
        let bad_input = e
            .chain()
            .any(|c| c.is::<uav_contract::scenario::ScenarioError>() || c.is::<uav_transport::cli::ArgError>());
        std::process::exit(if bad_input { 2 } else { 1 });
    }
}

fn main_with(a: Args) -> anyhow::Result<()> {
    let prefix = a.run.prefix()?;
    let zenoh = a.run.zenoh(Role::Uav(a.id))?;
    run(AgentConfig {
        id: a.id,
        scenario: a.run.scenario,
        prefix,
        run_dir: a.run.run_dir,
        rejoin: a.rejoin,
        transport: a.run.transport,
        zenoh,
        clock: a.run.clock,
    })
}
