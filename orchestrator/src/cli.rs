//! The `orchestrator` command line: raw clap arguments, validated, then dispatched.

use crate::analysis::{analyse, render};
use crate::run::{default_bin_dir, prepare_run_dir, run, RunConfig};
use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use uav_agent::hungarian;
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
    },
    /// Fly a mission in one process (same brains and world, no IPC).
    Simulate {
        /// Mission file (TOML).
        scenario: PathBuf,
        /// Run directory.
        #[arg(long)]
        out: PathBuf,
        /// Exit with status 2 when an expectation of the scenario fails.
        #[arg(long)]
        strict: bool,
    },
    /// Recompute errors.csv, summary.json and the table of a run directory.
    Analyse {
        /// Run directory.
        run: PathBuf,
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
    /// Check a mission file and print what it holds.
    Check {
        /// Mission file (TOML).
        scenario: PathBuf,
    },
    /// Solve an assignment problem (CSV cost matrix, one row a line; `inf` forbids a pair).
    Assign {
        /// The CSV file.
        file: PathBuf,
    },
    /// Start a UAV of a running mission again (it rejoins; the swarm reassigns to n + 1).
    Spawn {
        /// Run directory of the running mission.
        #[arg(long)]
        run: PathBuf,
        /// The UAV.
        #[arg(long)]
        uav: u16,
    },
    /// Kill one agent of a running mission (SIGKILL), as a fire would.
    Kill {
        /// Run directory of the running mission.
        #[arg(long)]
        run: PathBuf,
        /// The UAV.
        #[arg(long)]
        uav: u16,
    },
}

fn run_dir_default(s: &Scenario) -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    PathBuf::from("runs").join(format!("{}-{secs}", s.name))
}

fn scenario_of(run: &std::path::Path) -> Result<Scenario> {
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run.join("run.json"))
            .with_context(|| format!("{} is not a run directory (no run.json)", run.display()))?,
    )?;
    let path = meta["scenario"].as_str().context("run.json has no scenario")?;
    Ok(Scenario::load(std::path::Path::new(path))?)
}

/// Runs the command line; returns the process exit code.
pub fn main_with(cli: Cli) -> Result<i32> {
    match cli.command {
        Cmd::Run { scenario, out, speed, tick_deadline_ms, strict } => {
            if let Some(x) = speed {
                if !(x.is_finite() && x > 0.0) {
                    bail!("--speed must be a positive number, got {x}");
                }
            }
            if tick_deadline_ms == 0 {
                bail!("--tick-deadline-ms must be positive");
            }
            let s = Scenario::load(&scenario)?;
            let out = out.unwrap_or_else(|| run_dir_default(&s));
            let summary =
                run(RunConfig { scenario, out, speed, tick_deadline_ms, bin_dir: default_bin_dir(), print: true })?;
            Ok(if strict && !summary.pass { 2 } else { 0 })
        }
        Cmd::Simulate { scenario, out, strict } => {
            let s = Scenario::load(&scenario)?;
            prepare_run_dir(&out)?;
            std::fs::write(
                out.join("run.json"),
                serde_json::to_string_pretty(
                    &serde_json::json!({ "scenario": scenario.canonicalize()?, "mode": "simulate" }),
                )?,
            )?;
            let t0 = std::time::Instant::now();
            crate::sim::simulate(&s, &out)?;
            let wall = t0.elapsed().as_secs_f64();
            let summary = analyse(&s, &out)?;
            print!("{}", render(&summary));
            println!("wall time {wall:.2} s (in-process), run directory {}", out.display());
            Ok(if strict && !summary.pass { 2 } else { 0 })
        }
        Cmd::Analyse { run } => {
            let s = scenario_of(&run)?;
            let summary = analyse(&s, &run)?;
            print!("{}", render(&summary));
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
        Cmd::Check { scenario } => {
            let s = Scenario::load(&scenario)?;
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
        Cmd::Assign { file } => {
            let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
            let m = hungarian::parse_csv(&text).with_context(|| format!("{}", file.display()))?;
            let mut solver = hungarian::Solver::new();
            let t0 = std::time::Instant::now();
            let a = solver.solve(&m).with_context(|| format!("{}", file.display()))?;
            let solve_ms = t0.elapsed().as_secs_f64() * 1e3;
            let cols: Vec<Option<usize>> = a.row_to_col.clone();
            println!("{}", serde_json::json!({ "assignment": cols, "cost": a.cost, "solve_ms": solve_ms }));
            Ok(0)
        }
        Cmd::Spawn { run, uav } => {
            let dir = crate::run::requests_dir(&run);
            if !dir.is_dir() {
                bail!("{} is not a running mission (no requests/ directory)", run.display());
            }
            let req = dir.join(format!("spawn-{uav}"));
            std::fs::write(&req, "").with_context(|| format!("cannot write {}", req.display()))?;
            let t0 = std::time::Instant::now();
            while req.exists() {
                if t0.elapsed() > std::time::Duration::from_secs(10) {
                    let _ = std::fs::remove_file(&req);
                    bail!(
                        "the orchestrator of {} did not take the request (is the mission still running?)",
                        run.display()
                    );
                }
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            let refused = req.with_extension("refused");
            if let Ok(why) = std::fs::read_to_string(&refused) {
                let _ = std::fs::remove_file(&refused);
                bail!("spawn refused: {why}");
            }
            println!("UAV {uav} started again; it rejoins the swarm");
            Ok(0)
        }
        Cmd::Kill { run, uav } => {
            let pids: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(run.join("pids.json"))
                    .with_context(|| format!("{} has no pids.json", run.display()))?,
            )?;
            let pid = pids["agents"][uav.to_string()]
                .as_i64()
                .with_context(|| format!("UAV {uav} is not in {}/pids.json", run.display()))?;
            // SAFETY: plain kill(2).
            if unsafe { libc::kill(pid as i32, libc::SIGKILL) } != 0 {
                bail!("cannot kill UAV {uav} (pid {pid}): {}", std::io::Error::last_os_error());
            }
            println!("killed UAV {uav} (pid {pid})");
            Ok(0)
        }
    }
}
