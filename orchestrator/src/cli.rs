//! The `orchestrator` command line: raw clap arguments, validated, then dispatched.

use crate::analysis::{analyse, render};
use crate::error::user;
use crate::run::{default_bin_dir, prepare_run_dir, run, RunConfig};
use anyhow::Result;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use uav_brain::hungarian;
use uav_contract::ids::UavId;
use uav_contract::records::{Ending, RunMeta};
use uav_contract::scenario::Scenario;

/// Launch and inspect fault-tolerant UAV swarm missions.
#[derive(Parser, Debug)]
#[command(version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Fly a mission as real processes (plant + one agent per UAV) over iceoryx2.
    Run {
        /// Mission file (TOML).
        scenario: PathBuf,
        /// Run directory (default: runs/<name>-<unix time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Pace simulated time at X times wall time (watch it, kill agents by hand).
        #[arg(long)]
        speed: Option<f64>,
        /// Longest wait for one agent's command in one tick, ms.
        #[arg(long, default_value_t = 1000)]
        tick_deadline_ms: u64,
        /// Exit with status 2 when an expectation of the scenario fails.
        #[arg(long)]
        strict: bool,
        /// Do not draw the figures and run.mcap at the end.
        #[arg(long)]
        no_plot: bool,
        /// Serve the run live to Foxglove (WebSocket, ws://127.0.0.1:PORT) while it flies.
        #[arg(long, value_name = "PORT")]
        live: Option<u16>,
        /// What carries the agents' messages: iceoryx2 shared memory (one host) or Zenoh over
        /// a network (the plant is the router; agents connect to it over TLS).
        #[arg(long, value_enum, default_value_t)]
        transport: uav_transport::TransportKind,
        /// With `--transport zenoh`: the router's endpoint, `tls/ADDR:PORT` (`tcp/` with
        /// `--zenoh-insecure`; default: a free port on 127.0.0.1).
        #[arg(long)]
        zenoh_endpoint: Option<String>,
        /// With `--transport zenoh`: the credentials to use, a directory as `orchestrator certs`
        /// writes it (default: the run generates its own CA and certificates in RUN_DIR/tls).
        #[arg(long, value_name = "DIR")]
        zenoh_certs: Option<PathBuf>,
        /// With `--transport zenoh`: plain TCP, no certificates and no access control (anyone
        /// who reaches the endpoint can read the run and publish as any UAV).
        #[arg(long, conflicts_with = "zenoh_certs")]
        zenoh_insecure: bool,
        /// Start each agent in this network namespace (`{id}`: the UAV's id), e.g. `uav{id}`;
        /// needs root and `--transport zenoh` (see scripts/netns-run.sh).
        #[arg(long, value_name = "TEMPLATE")]
        agent_netns: Option<String>,
        /// Who drives time: `lockstep` (the plant waits for every agent each tick; reproducible)
        /// or `wall` (the plant integrates in real time with each agent's newest command; agents
        /// use whatever their neighbours last sent; as on real hardware, not reproducible).
        /// (`--vehicles mavlink`: wall.)
        #[arg(long, value_enum)]
        clock: Option<uav_transport::Clock>,
        /// What the agents fly: `plant` (the plant's bodies, over the run's transport) or
        /// `mavlink` (each body served as a simulated PX4-rule MAVLink vehicle, each agent its
        /// offboard program, on the wall clock: docs/VEHICLES.md).
        #[arg(long, value_enum, default_value_t)]
        vehicles: VehicleKind,
        /// With `--vehicles mavlink`: agent K listens on UDP port BASE+K-1 (PX4's convention:
        /// 14540); default: a free port each.
        #[arg(long, value_name = "BASE")]
        mavlink_port: Option<u16>,
        /// With `--vehicles mavlink`: the address the agents listen on.
        #[arg(long, value_name = "HOST", default_value = "127.0.0.1")]
        vehicle_listen: String,
        /// With `--vehicles mavlink`: vehicle K sends to HOST:PORT instead of its agent's port
        /// (a relay, an agent in another namespace); repeatable.
        #[arg(long, value_name = "K=HOST:PORT", value_parser = parse_peer)]
        vehicle_peer: Vec<(UavId, String)>,
        /// With `--vehicles mavlink`: how the agents take control (`arm` or `attach`).
        #[arg(long, default_value = "arm", value_parser = ["arm", "attach"])]
        vehicle_policy: String,
        /// How the plant waits for the agents' answers of a lockstep tick over iceoryx2: `poll`
        /// (read their queues, yield the core in between; fastest) or `block` (sleep until an
        /// agent's ack wakes it; leaves the plant's core idle while the agents compute).
        #[arg(long, value_enum, default_value_t)]
        plant_wait: uav_transport::Wait,
    },
    /// Fly a mission in one process (same brains and world, no IPC).
    Simulate {
        /// Mission file (TOML).
        scenario: PathBuf,
        /// Run directory (default: runs/<name>-<unix time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Exit with status 2 when an expectation of the scenario fails.
        #[arg(long)]
        strict: bool,
        /// Do not draw the figures and run.mcap at the end.
        #[arg(long)]
        no_plot: bool,
    },
    /// Recompute errors.csv, summary.json and the table of a run directory.
    Analyse {
        /// Run directory.
        run: PathBuf,
        /// Also run the independent checker (check.json); exit 2 when a check fails.
        #[arg(long)]
        strict: bool,
    },
    /// Draw the figures of a run (SVG + PNG) and write its Foxglove recording (run.mcap); with a
    /// second run, overlay the worst tracking error of both.
    Plot {
        /// Run directory.
        run: PathBuf,
        /// A second run directory to compare with.
        other: Option<PathBuf>,
        /// Where the figures go (default: the run directory; for a comparison, the first run's).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Show what a mission is doing now (or did last), from its run directory: simulated
    /// time, live UAVs, membership epoch, each UAV's distance to its slot, the last events.
    Status {
        /// Run directory (of `run`, running or not, or of `simulate`).
        run: PathBuf,
    },
    /// Check a mission file and print what it holds (`check` is its old name, kept for now).
    ///
    /// Refuses a mission file that does not load (exit 2, naming the file, the field and the
    /// problem) and warns about what is allowed but deserves a word. `orchestrator check
    /// MISSION` is the old name of this command, kept as an alias for now; the run checker is
    /// `orchestrator analyse --strict`.
    #[command(visible_alias = "check")]
    Validate {
        /// Mission file (TOML).
        scenario: PathBuf,
    },
    /// Solve an assignment problem (CSV cost matrix, one row a line; `inf` forbids a pair).
    ///
    /// Prints one JSON object: `pairs`, each `{row, col, cost}` with rows and columns numbered
    /// from 1 as in the file (row 1 = first line, col 1 = first value), the total `cost`, and
    /// `solve_ms`. A square matrix gives every row a column. A rectangular one is refused unless
    /// `--partial`, which pairs min(rows, cols) of them and lists the rows or columns left over.
    Assign {
        /// The CSV file.
        file: PathBuf,
        /// Accept a rectangular matrix: pair min(rows, cols) rows and columns at minimal cost.
        #[arg(long)]
        partial: bool,
    },
    /// Write the credentials of a deployment over Zenoh: a CA certificate and one certificate
    /// and private key for the plant and for each UAV (docs/TRANSPORT.md says which host needs
    /// which). The CA's private key is not kept: to add a UAV, write a new set.
    Certs {
        /// Directory to write (created owner-only; must not hold the files already).
        #[arg(long)]
        out: PathBuf,
        /// How many UAVs (certificates uav-1 .. uav-N).
        #[arg(long)]
        uavs: usize,
        /// A name or address the agents dial the plant's router by (repeat for several).
        #[arg(long = "host", required = true)]
        hosts: Vec<String>,
        /// How long the certificates are valid, in days.
        #[arg(long, default_value_t = 365)]
        days: u32,
    },
    /// Start a UAV of a running mission again (it rejoins; the swarm reassigns to n + 1).
    Spawn {
        /// Run directory of the running mission.
        #[arg(long)]
        run: PathBuf,
        /// The UAV.
        #[arg(long)]
        uav: UavId,
    },
    /// Fly a mission in-process over a grid of parameters on every core; one CSV row per run.
    ///
    /// Example: `sweep scenarios/fire6.toml --set faults[0].at=45:55:5 --set faults[0].uav=1:6:1
    /// --out runs/kills` (18 runs). Any value of the mission file can be an axis, named by its
    /// TOML path; values are a list (`0.001,0.01`, `robust,adaptive`) or FROM:TO:STEP. Started
    /// again on the same --out with the same arguments, a sweep flies only the rows it lacks.
    /// On a cluster, each task flies one --shard; `sweep merge` joins them (docs/SWEEPS.md).
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Sweep {
        #[command(subcommand)]
        action: Option<SweepAction>,
        /// Base mission (TOML).
        #[arg(required = true)]
        base: Option<PathBuf>,
        /// An axis of the grid, KEY=VALUES (repeat for more axes; the grid is their product).
        #[arg(long = "set", required = true)]
        set: Vec<crate::sweep::Axis>,
        /// Directory for the runs, the rows and sweep.csv (new, empty, or this same sweep's).
        #[arg(long, required = true)]
        out: Option<PathBuf>,
        /// Runs at once (default: the machine's cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Which run directories to keep whole (a fire6 run is about 13 MB); the others keep
        /// only their mission.toml.
        #[arg(long, value_enum, default_value_t = crate::sweep::Keep::All)]
        keep: crate::sweep::Keep,
        /// Fly each grid point K times, with seeds drawn from the point's values (the noise's
        /// and the random kills').
        #[arg(long, value_name = "K")]
        seeds: Option<u64>,
        /// Fly only shard I of N (rows numbered I modulo N) into DIR/shard-I-of-N.csv; `auto`
        /// reads Slurm's SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT, `auto/N` Kubernetes'
        /// JOB_COMPLETION_INDEX.
        #[arg(long, value_name = "I/N")]
        shard: Option<crate::sweep::ShardSpec>,
    },
    /// Seeded fault soak: many real runs per fault kind, each checked; prints a table.
    Soak {
        /// Base mission (a ring of at least 4 UAVs). fire6-safe: fire6 with collision avoidance
        /// (Algorithm 3 shielded by safety barriers), which the separation check after a fault
        /// needs (the paper's fire6 has none).
        #[arg(long, default_value = "scenarios/fire6-safe.toml")]
        base: PathBuf,
        /// Fault kinds, comma-separated (default: all): kill, freeze, twokills, midreassign,
        /// partition, plant-kill, orchestrator-kill, startkill.
        #[arg(long, value_delimiter = ',')]
        kinds: Vec<String>,
        /// Runs per kind.
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// Master seed (each run's own seed is derived from it and printed).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Replay exactly the run with this seed (once per kind given).
        #[arg(long)]
        exact_seed: Option<u64>,
        /// Mission length of each run, s (the fault lands in [10, 15) s; the survivors' error is
        /// judged over the last 5 s, so 50 s leaves at least 30 s to re-form).
        #[arg(long, default_value_t = 50.0)]
        duration: f64,
        /// Directory for the runs (must not exist or be empty).
        #[arg(long)]
        out: PathBuf,
    },
    /// Kill one agent of a running mission (SIGKILL), as a fire would.
    Kill {
        /// Run directory of the running mission.
        #[arg(long)]
        run: PathBuf,
        /// The UAV.
        #[arg(long)]
        uav: UavId,
    },
}

#[derive(Subcommand, Debug)]
enum SweepAction {
    /// Join the shards of a sweep into one sweep.csv and draw its figures.
    ///
    /// Refuses directories of different sweeps (grid, seeds or base mission), a run missing
    /// and a run written twice.
    Merge {
        /// Directories holding the shards (each with its sweep.toml).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where to write sweep.csv and the figures (default: the first directory).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// What the agents of a run fly.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum VehicleKind {
    /// The plant's bodies.
    #[default]
    Plant,
    /// Simulated MAVLink vehicles, flown offboard.
    Mavlink,
}

/// `K=HOST:PORT` of `--vehicle-peer`.
fn parse_peer(s: &str) -> Result<(UavId, String), String> {
    let (k, addr) = s.split_once('=').ok_or_else(|| format!("`{s}` is not K=HOST:PORT"))?;
    let k: UavId = k.trim().parse().map_err(|e| format!("`{s}`: UAV `{k}`: {e}"))?;
    let a: std::net::SocketAddr = addr.trim().parse().map_err(|e| format!("`{s}`: `{addr}` is not HOST:PORT ({e})"))?;
    Ok((k, a.to_string()))
}

fn run_dir_default(s: &Scenario) -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    PathBuf::from("runs").join(format!("{}-{secs}", s.name))
}

fn scenario_of(run: &std::path::Path) -> Result<Scenario> {
    let meta = RunMeta::read(run).map_err(user)?;
    Ok(Scenario::load(&meta.scenario)?)
}

/// Draws the figures and run.mcap of a finished run; a failure is reported, not fatal (the run
/// and its summary stand).
fn figures(dir: &std::path::Path) {
    match crate::viz::after_run(dir) {
        Ok(()) => println!("figures (SVG, PNG) and run.mcap in {}", dir.display()),
        Err(e) => eprintln!("warning: no figures: {e:#}"),
    }
}

/// The exit code of a run: 0 when it completed (2 with `--strict` when an expectation failed),
/// 130 when interrupted, 1 when a process of it failed.
fn run_exit_code(ending: &Ending, pass: bool, strict: bool) -> i32 {
    match ending {
        Ending::Completed if strict && !pass => 2,
        Ending::Completed => 0,
        Ending::Interrupted { .. } => 130,
        _ => 1,
    }
}

/// Runs the command line; returns the process exit code.
pub fn main_with(cli: Cli) -> Result<i32> {
    match cli.command {
        Cmd::Run {
            scenario,
            out,
            speed,
            tick_deadline_ms,
            strict,
            no_plot,
            live,
            transport,
            zenoh_endpoint,
            zenoh_certs,
            zenoh_insecure,
            agent_netns,
            clock,
            plant_wait,
            vehicles,
            mavlink_port,
            vehicle_listen,
            vehicle_peer,
            vehicle_policy,
        } => {
            let mavlink = vehicles == VehicleKind::Mavlink;
            let clock = match (mavlink, clock) {
                (true, Some(uav_transport::Clock::Lockstep)) => {
                    return Err(user(
                        "--vehicles mavlink flies on the wall clock (an autopilot's timeouts are real seconds): \
                         drop --clock lockstep",
                    ))
                }
                (true, _) => uav_transport::Clock::Wall,
                (false, c) => c.unwrap_or_default(),
            };
            if !mavlink && (mavlink_port.is_some() || !vehicle_peer.is_empty()) {
                return Err(user("the --mavlink-port and --vehicle-peer options need --vehicles mavlink"));
            }
            let vehicles = mavlink.then(|| crate::run::MavlinkVehicles {
                base_port: mavlink_port,
                listen: vehicle_listen,
                peers: vehicle_peer.into_iter().collect(),
                policy: vehicle_policy,
                ports: Vec::new(),
            });
            let zenoh_security = match (zenoh_certs, zenoh_insecure) {
                (Some(d), _) => crate::run::ZenohSecurity::Given(d),
                (None, true) => crate::run::ZenohSecurity::Insecure,
                (None, false) => crate::run::ZenohSecurity::Generate,
            };
            if transport != uav_transport::TransportKind::Zenoh
                && (zenoh_security != crate::run::ZenohSecurity::Generate || zenoh_endpoint.is_some())
            {
                return Err(user("the --zenoh-* options need --transport zenoh"));
            }
            if zenoh_security == crate::run::ZenohSecurity::Insecure {
                eprintln!(
                    "warning: --zenoh-insecure: the run's messages cross plain TCP; anyone who reaches the endpoint \
                     can read them and publish as any UAV"
                );
            }
            if let Some(x) = speed {
                if !(x.is_finite() && x > 0.0) {
                    return Err(user(format!("--speed must be a positive number, got {x}")));
                }
            }
            if agent_netns.is_some() && transport != uav_transport::TransportKind::Zenoh {
                return Err(user("--agent-netns needs --transport zenoh (iceoryx2 is one host's shared memory)"));
            }
            if tick_deadline_ms == 0 {
                return Err(user("--tick-deadline-ms must be positive"));
            }
            let s = Scenario::load(&scenario)?;
            let out = out.unwrap_or_else(|| run_dir_default(&s));
            static LIVE_STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
            let server = live.map(|port| {
                let dir = out.clone();
                std::thread::spawn(move || {
                    if let Err(e) = crate::viz::serve_live(&dir, port, &LIVE_STOP) {
                        eprintln!("warning: live view: {e:#}");
                    }
                })
            });
            let o = run(RunConfig {
                scenario,
                out: out.clone(),
                speed,
                tick_deadline_ms,
                bin_dir: default_bin_dir(),
                print: true,
                transport,
                zenoh_endpoint,
                zenoh_security,
                agent_netns,
                clock,
                plant_wait,
                vehicles,
            });
            LIVE_STOP.store(true, std::sync::atomic::Ordering::SeqCst);
            if let Some(h) = server {
                let _ = h.join();
            }
            let o = o?;
            if !no_plot && o.summary.is_some() {
                figures(&out);
            }
            let pass = o.summary.as_ref().is_some_and(|s| s.pass);
            Ok(run_exit_code(&o.ending, pass, strict))
        }
        Cmd::Simulate { scenario, out, strict, no_plot } => {
            let s = Scenario::load(&scenario)?;
            if let Some(why) = s.needs_vehicles() {
                return Err(user(format!("{why}; simulate flies the plant's bodies only")));
            }
            let out = out.unwrap_or_else(|| run_dir_default(&s));
            prepare_run_dir(&out)?;
            let mut meta = RunMeta::simulation(scenario.canonicalize()?);
            meta.write(&out)?;
            let t0 = std::time::Instant::now();
            crate::sim::simulate(&s, &out)?;
            meta.ended = Some(Ending::Completed);
            meta.write(&out)?;
            let wall = t0.elapsed().as_secs_f64();
            let summary = analyse(&s, &out)?;
            print!("{}", render(&summary));
            println!("wall time {wall:.2} s (in-process), run directory {}", out.display());
            if !no_plot {
                figures(&out);
            }
            Ok(if strict && !summary.pass { 2 } else { 0 })
        }
        Cmd::Analyse { run, strict } => {
            let s = scenario_of(&run)?;
            let summary = analyse(&s, &run)?;
            print!("{}", render(&summary));
            if strict {
                let r = crate::check::check_run(&s, &run)?;
                print!("{}", crate::check::render_check(&r));
                std::fs::write(run.join("check.json"), serde_json::to_string_pretty(&r)?)?;
                if !r.failures.is_empty() {
                    return Ok(2);
                }
            }
            Ok(if summary.pass { 0 } else { 2 })
        }
        Cmd::Plot { run, other, out } => {
            let files = match &other {
                Some(b) => crate::viz::plot_compare(&run, b, out.as_deref().unwrap_or(&run))?,
                None => crate::viz::plot_into(&run, out.as_deref().unwrap_or(&run))?,
            };
            for f in files {
                println!("{}", f.display());
            }
            Ok(0)
        }
        Cmd::Status { run } => {
            let meta = RunMeta::read(&run).map_err(user)?;
            let s = Scenario::load(&meta.scenario)?;
            let mut w = crate::status::RunWatch::new(&run, &s);
            w.poll()?;
            let state = match (&meta.ended, meta.orchestrator_pid) {
                (Some(e), _) => format!("ended: {e}"),
                (None, Some(pid)) if crate::control::process_alive(pid as i32) => {
                    format!("running, orchestrator pid {pid}")
                }
                (None, Some(pid)) => format!("not running: its orchestrator, pid {pid}, is gone"),
                (None, None) => format!("{} run", meta.mode),
            };
            print!("{}", crate::status::render(&run, &state, &w.snapshot()));
            Ok(0)
        }
        Cmd::Validate { scenario } => {
            let s = Scenario::load(&scenario)?;
            for w in s.warnings() {
                eprintln!("warning: {}: {w}", scenario.display());
            }
            println!(
                "{}: {} UAVs, dt {} s, {} s ({} ticks), {} link intervals, {} faults, {} obstacles, {} expectations",
                s.name,
                s.n(),
                s.dt,
                s.duration,
                s.ticks(),
                s.links.len(),
                s.all_faults().len(),
                s.obstacles.len(),
                s.expect.len()
            );
            Ok(0)
        }
        Cmd::Assign { file, partial } => {
            let text =
                std::fs::read_to_string(&file).map_err(|e| user(format!("{}: cannot read: {e}", file.display())))?;
            let m = hungarian::parse_csv(&text).map_err(|e| user(format!("{}: {e}", file.display())))?;
            if m.rows == 0 {
                return Err(user(format!(
                    "{}: no cost matrix: the file has no rows (it is empty or only blank lines)",
                    file.display()
                )));
            }
            if m.rows != m.cols && !partial {
                return Err(user(format!(
                    "{}: {} rows x {} columns is not square, so not every row can get a column; \
                     pass --partial to pair {} of them at minimal cost",
                    file.display(),
                    m.rows,
                    m.cols,
                    m.rows.min(m.cols)
                )));
            }
            let mut solver = hungarian::Solver::new();
            let t0 = std::time::Instant::now();
            let a = solver.solve(&m).map_err(|e| user(format!("{}: {e}", file.display())))?;
            let solve_ms = t0.elapsed().as_secs_f64() * 1e3;
            println!("{}", assignment_json(&m, &a, solve_ms));
            Ok(0)
        }
        Cmd::Soak { base, kinds, runs, seed, exact_seed, duration, out } => {
            if !(duration.is_finite() && duration >= 20.0) {
                return Err(user(format!(
                    "--duration must be at least 20 s (faults land in [10, 15) s), got {duration}"
                )));
            }
            let kinds =
                if kinds.is_empty() { crate::soak::KINDS.iter().map(|k| k.to_string()).collect() } else { kinds };
            let orchestrator = default_bin_dir().join("orchestrator");
            let cfg = crate::soak::SoakConfig { base, kinds, runs, seed, exact_seed, duration, out, orchestrator };
            let all = crate::soak::soak(&cfg)?;
            print!("{}", crate::soak::render(&all));
            Ok(if all.iter().all(|r| r.passed) { 0 } else { 1 })
        }
        Cmd::Sweep { action: Some(SweepAction::Merge { dirs, out }), .. } => {
            let out = out.unwrap_or_else(|| dirs[0].clone());
            let (rows, figures) = crate::sweep::merge(&dirs, &out)?;
            println!(
                "{rows} runs from {} director{} in {}; {} figures",
                dirs.len(),
                if dirs.len() == 1 { "y" } else { "ies" },
                out.join("sweep.csv").display(),
                figures.len() / 2
            );
            Ok(0)
        }
        Cmd::Sweep { action: None, base, set, out, jobs, keep, seeds, shard } => {
            let (Some(base), Some(out)) = (base, out) else {
                return Err(user("sweep: give the base mission and --out"));
            };
            let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
            if jobs == 0 {
                return Err(user("--jobs must be at least 1"));
            }
            let shard = match shard {
                None => crate::sweep::Shard::ALL,
                Some(spec) => spec.resolve(|k| std::env::var(k).ok()).map_err(user)?,
            };
            let cfg = crate::sweep::SweepConfig { base, axes: set, out: out.clone(), jobs, keep, seeds, shard };
            let start = std::time::Instant::now();
            let o = crate::sweep::sweep(&cfg)?;
            let resumed = if o.resumed > 0 { format!(" ({} found written)", o.resumed) } else { String::new() };
            if shard.count == 1 {
                println!(
                    "{} runs, {} passed, {} flown in {:.1} s on {jobs} threads{resumed}; one row per run in {}",
                    o.rows,
                    o.passed,
                    o.flown,
                    start.elapsed().as_secs_f64(),
                    out.join("sweep.csv").display()
                );
            } else {
                println!(
                    "shard {}/{}: {} of {} runs, {} passed, {} flown in {:.1} s on {jobs} threads{resumed}; rows in {} \
                     (join the shards with `orchestrator sweep merge {}`)",
                    shard.index,
                    shard.count,
                    o.rows,
                    o.total,
                    o.passed,
                    o.flown,
                    start.elapsed().as_secs_f64(),
                    o.rows_file.display(),
                    out.display()
                );
            }
            Ok(0)
        }
        Cmd::Certs { out, uavs, hosts, days } => {
            if uavs == 0 || days == 0 {
                return Err(user("--uavs and --days must be positive"));
            }
            uav_transport::zenoh::tls::generate(&out, uavs, &hosts, days).map_err(|e| user(e.to_string()))?;
            println!(
                "wrote {}: ca.pem (every host), plant.pem + plant.key (the plant's host), uav-K.pem + uav-K.key \
                 (UAV K's host), for K = 1..={uavs}; router names {}",
                out.display(),
                hosts.join(", ")
            );
            Ok(0)
        }
        Cmd::Spawn { run, uav } => {
            crate::control::spawn(&run, uav)?;
            println!("UAV {uav} started again; it rejoins the swarm");
            Ok(0)
        }
        Cmd::Kill { run, uav } => {
            let pid = crate::control::kill(&run, uav)?;
            println!("killed UAV {uav} (pid {pid})");
            Ok(0)
        }
    }
}

/// The `assign` answer: 1-based pairs as in the file, what was left over, the total cost.
fn assignment_json(m: &hungarian::CostMatrix, a: &hungarian::Assignment, solve_ms: f64) -> serde_json::Value {
    let pairs: Vec<serde_json::Value> = a
        .row_to_col
        .iter()
        .enumerate()
        .filter_map(|(r, c)| c.map(|c| serde_json::json!({ "row": r + 1, "col": c + 1, "cost": m.get(r, c) })))
        .collect();
    let mut used = vec![false; m.cols];
    a.row_to_col.iter().flatten().for_each(|&c| used[c] = true);
    let rows_left: Vec<usize> =
        a.row_to_col.iter().enumerate().filter(|(_, c)| c.is_none()).map(|(r, _)| r + 1).collect();
    let cols_left: Vec<usize> = (0..m.cols).filter(|&c| !used[c]).map(|c| c + 1).collect();
    serde_json::json!({
        "rows": m.rows,
        "cols": m.cols,
        "pairs": pairs,
        "rows_unassigned": rows_left,
        "cols_unassigned": cols_left,
        "cost": a.cost,
        "solve_ms": (solve_ms * 1e3).round() / 1e3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;
    use std::path::Path;

    /// Runs the command line in-process: its exit code and the error's one line.
    fn orchestrator(args: &[&str]) -> (i32, String) {
        let cli = match Cli::try_parse_from(std::iter::once("orchestrator").chain(args.iter().copied())) {
            Ok(cli) => cli,
            Err(e) => return (2, e.to_string()),
        };
        match main_with(cli) {
            Ok(code) => (code, String::new()),
            Err(e) => (crate::error::exit_code(&e), format!("{e:#}")),
        }
    }

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("uav-cli-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir
    }

    fn mission(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"))
    }

    fn refused(args: &[&str], names: &Path) -> String {
        let (code, err) = orchestrator(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(&names.display().to_string()), "{args:?}: {err:?} does not name {}", names.display());
        assert!(!err.contains('\n'), "{args:?}: more than one line: {err:?}");
        err
    }

    #[test]
    fn plotting_what_is_not_a_run_directory_is_bad_input_that_names_it() {
        let dir = temp("plot");
        let nosuch = dir.join("nosuch");
        refused(&["plot", nosuch.to_str().expect("utf-8")], &nosuch);
        // A run directory whose run flew nothing: no trajectory to draw.
        let empty = dir.join("empty");
        std::fs::create_dir_all(&empty).expect("dir");
        let meta = RunMeta {
            ended: Some(Ending::Completed),
            ..RunMeta::simulation(mission("fire6").canonicalize().expect("fire6"))
        };
        meta.write(&empty).expect("run.json");
        let e = refused(&["plot", empty.to_str().expect("utf-8")], &empty.join("trajectory.csv"));
        assert!(e.contains("no such file"), "{e}");
        // As `analyse` and `status` refuse the same directory.
        refused(&["analyse", nosuch.to_str().expect("utf-8")], &nosuch);
        refused(&["status", nosuch.to_str().expect("utf-8")], &nosuch);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_cost_file_that_is_empty_blank_or_ragged_is_refused_naming_it() {
        let dir = temp("assign");
        for (name, text, says) in
            [("empty.csv", "", "no rows"), ("blank.csv", "\n  \n\n", "no rows"), ("ragged.csv", "1,2\n3\n", "line 2")]
        {
            let file = dir.join(name);
            std::fs::write(&file, text).expect("write");
            let e = refused(&["assign", file.to_str().expect("utf-8")], &file);
            assert!(e.contains(says), "{name}: {e}");
        }
        let file = dir.join("square.csv");
        std::fs::write(&file, "1,2\n2,1\n").expect("write");
        assert_eq!(orchestrator(&["assign", file.to_str().expect("utf-8")]).0, 0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn validate_checks_a_mission_file_and_check_is_its_old_name() {
        let fire6 = mission("fire6");
        for name in ["validate", "check"] {
            let cli = Cli::try_parse_from(["orchestrator", name, fire6.to_str().expect("utf-8")]).expect(name);
            assert!(matches!(cli.command, Cmd::Validate { .. }), "{name}: {cli:?}");
            assert_eq!(orchestrator(&[name, fire6.to_str().expect("utf-8")]).0, 0);
        }
        let bad = temp("validate").join("nope.toml");
        refused(&["validate", bad.to_str().expect("utf-8")], &bad);
        let cmd = Cli::command();
        let validate = cmd.find_subcommand("validate").expect("validate");
        assert!(validate.get_visible_aliases().any(|a| a == "check"));
        let help = validate.get_about().map(|a| a.to_string()).unwrap_or_default();
        assert!(help.contains("`check` is its old name"), "{help}");
        let _ = std::fs::remove_dir_all(bad.parent().expect("dir"));
    }
}
