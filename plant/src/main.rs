//! `plant`: the physical world of one run. Normally started by `orchestrator run`.

use clap::Parser;
use std::time::Duration;
use uav_plant::runtime::{install_signal_handlers, run, PlantConfig};
use uav_transport::cli::RunArgs;
use uav_transport::zenoh::Role;
use uav_transport::Wait;

/// The plant process of a swarm run (bodies, disturbances, target, obstacles, radio, clock).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    run: RunArgs,
    /// Pace simulated time at X times wall time.
    #[arg(long)]
    speed: Option<f64>,
    /// Longest wait for one agent's command in one tick, ms.
    #[arg(long, default_value_t = 1000)]
    tick_deadline_ms: u64,
    /// How a lockstep hop waits for the agents' answers over iceoryx2: `poll` reads their
    /// queues and yields the core in between (no wake-up per answer; the plant's core is busy
    /// while a hop is open), `block` sleeps until an agent's ack event wakes it.
    #[arg(long, value_enum, default_value_t)]
    wait: Wait,
    /// Longest wait for the agents to be ready, s.
    #[arg(long, default_value_t = 60)]
    startup_timeout_s: u64,
    /// Serve every body as a simulated PX4-rule MAVLink vehicle (wall clock only): UAV K's
    /// sends to the K-th of these HOST:PORT (PX4's convention: 127.0.0.1:14540+K-1), where its
    /// agent listens. Once per UAV, in order.
    #[arg(long = "vehicle-peer", value_name = "HOST:PORT")]
    vehicle_peers: Vec<String>,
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
    if let Some(s) = a.speed {
        anyhow::ensure!(s.is_finite() && s > 0.0, "--speed must be a positive number, got {s}");
    }
    let prefix = a.run.prefix()?;
    let zenoh = a.run.zenoh(Role::Plant)?;
    install_signal_handlers();
    run(PlantConfig {
        scenario: a.run.scenario,
        prefix,
        run_dir: a.run.run_dir,
        speed: a.speed,
        tick_deadline: Duration::from_millis(a.tick_deadline_ms),
        startup_timeout: Duration::from_secs(a.startup_timeout_s),
        transport: a.run.transport,
        zenoh,
        clock: a.run.clock,
        wait: a.wait,
        vehicles: (!a.vehicle_peers.is_empty()).then_some(a.vehicle_peers),
    })?;
    Ok(())
}
