//! `agent --id K`: one UAV. Normally started by `orchestrator run`.

use clap::Parser;
use uav_agent::runtime::{run, AgentConfig, VehicleClock, VehicleOptions};
use uav_contract::ids::UavId;
use uav_transport::cli::ArgError;
use uav_transport::cli::RunArgs;
use uav_transport::zenoh::Role;
use uav_vehicle::client::{Config, Policy};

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
    /// Fly a MAVLink vehicle at this address instead of the plant's body (docs/VEHICLES.md):
    /// `udpin:HOST:PORT` (listen where the vehicle sends: PX4's simulated vehicle K sends to
    /// 14540+K-1), `udpout:HOST:PORT`, `tcpout:HOST:PORT`, `serial:DEVICE:BAUD`.
    #[arg(long, value_name = "ADDRESS")]
    vehicle: Option<String>,
    /// The vehicle's MAVLink system id (default: this UAV's id).
    #[arg(long, value_name = "ID", requires = "vehicle")]
    vehicle_system: Option<u8>,
    /// `arm`: stream, switch to OFFBOARD, arm; `attach`: stream and wait for the vehicle to be
    /// put in OFFBOARD armed by someone else (a ground station).
    #[arg(long, value_enum, default_value = "arm")]
    vehicle_policy: Policy,
    /// A vehicle without a heartbeat for this long is lost, ms (the UAV leaves).
    #[arg(long, default_value_t = 3000)]
    vehicle_timeout_ms: u64,
    /// Longest wait for the vehicle's first heartbeat (and with `attach`, for OFFBOARD), s.
    #[arg(long, default_value_t = 20.0)]
    vehicle_connect_s: f64,
    /// Setpoints sent per second, whatever the control period (PX4 wants more than 2).
    #[arg(long, default_value_t = 20.0)]
    setpoint_hz: f64,
    /// Whose clock the vehicle's positions are stamped with: `own` (a real autopilot) or
    /// `world` (the plant's simulated vehicles, which stamp them with the world's time).
    #[arg(long, value_enum, default_value = "own")]
    vehicle_clock: VehicleClock,
    /// The vehicle's local NED origin in mission coordinates, `EAST,NORTH` in m.
    #[arg(long, value_name = "EAST,NORTH", value_parser = parse_origin, default_value = "0,0")]
    vehicle_origin: [f64; 2],
}

fn parse_origin(s: &str) -> Result<[f64; 2], String> {
    let bad = || format!("`{s}` is not EAST,NORTH in metres (two numbers, e.g. 0,0)");
    let (e, n) = s.split_once(',').ok_or_else(bad)?;
    let (e, n): (f64, f64) = (e.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if e.is_finite() && n.is_finite() {
        Ok([e, n])
    } else {
        Err(bad())
    }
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
    let vehicle = match &a.vehicle {
        Some(address) => {
            let system = match a.vehicle_system {
                Some(s) => s,
                None => u8::try_from(a.id.get()).map_err(|_| {
                    ArgError(format!(
                        "--vehicle: UAV {} has no MAVLink system id of its own (1-255): give --vehicle-system",
                        a.id
                    ))
                })?,
            };
            if !(a.vehicle_connect_s.is_finite() && a.vehicle_connect_s > 0.0) {
                return Err(ArgError(format!(
                    "--vehicle-connect-s must be a positive number, got {}",
                    a.vehicle_connect_s
                ))
                .into());
            }
            if !(a.setpoint_hz.is_finite() && a.setpoint_hz > 2.0) {
                return Err(ArgError(format!("--setpoint-hz must be above PX4's 2 Hz, got {}", a.setpoint_hz)).into());
            }
            let mut client = Config::new(system);
            client.policy = a.vehicle_policy;
            client.heartbeat_timeout = a.vehicle_timeout_ms as f64 / 1000.0;
            client.connect_timeout = a.vehicle_connect_s;
            client.origin = a.vehicle_origin;
            Some(VehicleOptions { address: address.clone(), client, rate_hz: a.setpoint_hz, clock: a.vehicle_clock })
        }
        None => None,
    };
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
        vehicle,
    })
}
