//! `orchestrator sweep`: one mission flown in-process over a grid of parameters, on every core,
//! one CSV row per run with its outcome; sharded over the tasks of a cluster's job array,
//! resumed where it stopped, merged and drawn.
//!
//! A parameter is any value of the mission file, named by its TOML path (`control_period`,
//! `gains.rho`, `hardware.noise_seed`, `faults[0].at`, `faults[0].uav`), given a list of values
//! (`0.001,0.01`, `robust,adaptive`) or a range `FROM:TO:STEP` (both ends included). The grid is
//! the product of all `--set` lists ([`grid`]). `--seeds K` flies each point K times, replica r
//! with the seed `grid::point_seed` draws from the point's own values and r (as
//! `hardware.noise_seed`, and a seed drawn from it as `random_kills.seed` when the mission has
//! random kills), so a point flies the same in whichever shard it lands. Every row's mission is
//! built and checked before the first run starts, so a bad value is refused at once, naming the
//! point and the field.
//!
//! Each run is `simulate` + `analyse` in its own directory (`DIR/run-NNNN`, NNNN the row, with
//! its `mission.toml`). A row holds the grid values, the seed, the result, every expectation's
//! status and worst figure, the membership and separation figures, and the re-formation time
//! (`reform_s`: from the first membership change until every survivor's error stays below
//! 0.5 m). `--shard I/N` flies the
//! rows [`shard`] gives shard I; rows are appended whole to `DIR/shard-I-of-N.csv` as runs end
//! and a sweep started again on `DIR` flies only the rows it lacks ([`store`]). An unsharded
//! sweep ends by merging itself: `DIR/sweep.csv` in row order, and its figures ([`figures`]).
//! Runs are independent and deterministic, so a row does not depend on how many ran at once,
//! nor on the shard that flew it.

pub mod figures;
pub mod grid;
pub mod shard;
pub mod store;

pub use grid::Axis;
pub use shard::{Shard, ShardSpec};

use crate::analysis::{self, Summary};
use crate::error::user;
use anyhow::{anyhow, bail, Context, Result};
use grid::{cell, label, quote};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use uav_contract::scenario::{Expectation, Scenario, ScenarioError};

/// What is wrong with a grid point's mission, without the name of a file that does not exist.
fn problem(e: &ScenarioError) -> String {
    match e {
        ScenarioError::Io { reason, .. } => format!("cannot read: {reason}"),
        ScenarioError::Parse { message, .. } => message.clone(),
        ScenarioError::Invalid { field, problem, .. } => format!("field `{field}`: {problem}"),
    }
}

/// A column name for an expectation.
fn column(e: &Expectation) -> String {
    let n = |x: f64| format!("{x}").replace('.', "_");
    match e {
        Expectation::MaxErrorBelow { from, until, .. } | Expectation::MaxErrorAbove { from, until, .. } => {
            format!("max_err_{}_{}", n(*from), n(*until))
        }
        Expectation::FarSideErrorBelow { from, until, .. } => format!("far_side_err_{}_{}", n(*from), n(*until)),
        Expectation::MinObstacleDistance { .. } => "min_obstacle_dist".into(),
        Expectation::MinUavDistance { from, .. } => format!("min_uav_dist_from_{}", n(*from)),
        Expectation::AssignmentAgreed { .. } => "agreement_rounds".into(),
    }
}

/// Whether a higher or a lower worst figure of an expectation is the worse one.
fn worse(e: &Expectation) -> &'static str {
    match e {
        Expectation::MaxErrorBelow { .. }
        | Expectation::FarSideErrorBelow { .. }
        | Expectation::AssignmentAgreed { .. } => "higher",
        Expectation::MaxErrorAbove { .. }
        | Expectation::MinObstacleDistance { .. }
        | Expectation::MinUavDistance { .. } => "lower",
    }
}

/// How to sweep.
#[derive(Clone, Debug)]
pub struct SweepConfig {
    /// Base mission.
    pub base: PathBuf,
    /// The grid's axes.
    pub axes: Vec<Axis>,
    /// Output directory (new, empty, or holding this same sweep to resume).
    pub out: PathBuf,
    /// Runs at once.
    pub jobs: usize,
    /// Which run directories to keep whole.
    pub keep: Keep,
    /// Runs per grid point with seeds drawn from the point (None: one, the mission's own seeds).
    pub seeds: Option<u64>,
    /// Which rows to fly.
    pub shard: Shard,
}

/// Which run directories a sweep keeps whole (a fire6 run writes about 13 MB: 1,000 of them
/// are 13 GB). A run not kept keeps its `mission.toml`, so its row can be flown again with
/// `orchestrator simulate run-NNNN/mission.toml`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Keep {
    /// Every run directory.
    #[default]
    All,
    /// Only the runs whose result is not PASS.
    Failed,
    /// None: sweep.csv and each run's mission.toml.
    None,
}

/// What a sweep (or a shard of one) did.
#[derive(Debug)]
pub struct Outcome {
    /// Rows of the whole sweep.
    pub total: usize,
    /// Rows of this shard.
    pub rows: usize,
    /// Of them, found already written (a resumed sweep).
    pub resumed: usize,
    /// Of them, flown now.
    pub flown: usize,
    /// Of this shard's rows, how many passed.
    pub passed: usize,
    /// The file of this shard's rows.
    pub rows_file: PathBuf,
    /// The figures drawn (an unsharded sweep merges itself and draws them).
    pub figures: Vec<PathBuf>,
}

/// One row to fly.
struct Job {
    row: usize,
    point: usize,
    seed: Option<u64>,
    mission: Scenario,
    text: String,
}

/// Runs the sweep, or its shard.
pub fn sweep(cfg: &SweepConfig) -> Result<Outcome> {
    let text =
        std::fs::read_to_string(&cfg.base).map_err(|e| user(format!("{}: cannot read: {e}", cfg.base.display())))?;
    let base_mission = Scenario::from_toml(&text, &cfg.base)?;
    let base: toml::Table =
        toml::from_str(&text).map_err(|e| user(format!("{} is not TOML: {e}", cfg.base.display())))?;
    if cfg.seeds == Some(0) {
        return Err(user("--seeds must be at least 1"));
    }
    let kills_seeded = base.contains_key("random_kills");
    if cfg.seeds.is_some() {
        for a in &cfg.axes {
            if a.key == "hardware.noise_seed" || (kills_seeded && a.key == "random_kills.seed") {
                return Err(user(format!(
                    "--set {}: --seeds draws that seed from each grid point; drop one of the two",
                    a.key
                )));
            }
        }
    }
    let points = grid::grid(&cfg.axes);
    let per_point = cfg.seeds.unwrap_or(1) as usize;
    let total = points.len() * per_point;
    // Every row's mission is built and checked before anything flies; nothing is written
    // before every one is valid, so an error names what the user has: the point's values and
    // the base mission.
    let mut jobs = Vec::new();
    for row in 0..total {
        let (point, replica) = (row / per_point, (row % per_point) as u64);
        let p = &points[point];
        let mut doc = base.clone();
        for (a, v) in cfg.axes.iter().zip(p) {
            grid::set(&mut doc, &a.key, v.clone()).map_err(|e| user(format!("--set {}: {e}", a.key)))?;
        }
        let seed = cfg.seeds.map(|_| grid::point_seed(&label(&cfg.axes, p), replica));
        if let Some(s) = seed {
            grid::set(&mut doc, "hardware.noise_seed", toml::Value::Integer(s as i64))?;
            if kills_seeded {
                grid::set(&mut doc, "random_kills.seed", toml::Value::Integer(grid::kill_seed(s) as i64))?;
            }
        }
        let text = toml::to_string(&doc)?;
        let file = cfg.out.join(format!("run-{row:04}")).join("mission.toml");
        let mission = Scenario::from_toml(&text, &file).map_err(|e| {
            user(format!("grid point {point} ({}) of {}: {}", label(&cfg.axes, p), cfg.base.display(), problem(&e)))
        })?;
        if cfg.shard.holds(row) {
            jobs.push(Job { row, point, seed, mission, text });
        }
    }
    let columns: Vec<(String, &'static str)> = base_mission.expect.iter().map(|e| (column(e), worse(e))).collect();
    let mut header: Vec<String> = vec!["run".into()];
    header.extend(cfg.axes.iter().map(|a| a.key.clone()));
    if cfg.seeds.is_some() {
        header.push("seed".into());
    }
    header.extend(["result".into(), "min_uav_distance".into(), "changes".into(), "agreed".into(), "optimal".into()]);
    header.extend(["max_rounds".into(), "reform_s".into(), "wall_s".into()]);
    for (c, _) in &columns {
        header.push(format!("{c}_status"));
        header.push(c.clone());
    }
    let manifest = store::Manifest {
        base: cfg.base.display().to_string(),
        base_fingerprint: format!("{:016x}", grid::fnv1a(text.as_bytes())),
        seeds: cfg.seeds.unwrap_or(0),
        rows: total,
        header: header.clone(),
        worse: columns.iter().map(|(c, w)| (c.clone(), w.to_string())).collect(),
        axes: cfg.axes.iter().map(|a| store::AxisRecord { key: a.key.clone(), values: a.values.clone() }).collect(),
    };
    store::claim(&cfg.out, &manifest)?;
    let (file, done) = store::RowFile::open(&cfg.out, cfg.shard, &header.join(","))?;
    let rows_file = cfg.out.join(cfg.shard.file_name());
    let rows = jobs.len();
    let done: std::collections::BTreeSet<usize> = done.into_iter().collect();
    let todo: Vec<&Job> = jobs.iter().filter(|j| !done.contains(&j.row)).collect();
    let file = Mutex::new(file);
    let passed = AtomicUsize::new(0);
    let next = AtomicUsize::new(0);
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..cfg.jobs.max(1).min(todo.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= todo.len() || failure.lock().map(|f| f.is_some()).unwrap_or(true) {
                    return;
                }
                let job = todo[i];
                let written = fly(&cfg.out, job, cfg.keep).and_then(|(sum, wall)| {
                    let line = row_line(job, &points[job.point], &sum, wall);
                    passed.fetch_add(usize::from(sum.result == "PASS"), Ordering::SeqCst);
                    file.lock().map_err(|_| anyhow!("a sweep worker panicked"))?.append(&line)
                });
                if let Err(e) = written {
                    if let Ok(mut f) = failure.lock() {
                        let dir = cfg.out.join(format!("run-{:04}", job.row));
                        let what =
                            format!("run {} ({}) in {}", job.row, label(&cfg.axes, &points[job.point]), dir.display());
                        f.get_or_insert(e.context(what));
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().map_err(|_| anyhow!("a sweep worker panicked"))? {
        return Err(e);
    }
    let flown = todo.len();
    // The rows found written count as passed from their own cells.
    let mut passed = passed.into_inner();
    if !done.is_empty() {
        let text =
            std::fs::read_to_string(&rows_file).with_context(|| format!("cannot read {}", rows_file.display()))?;
        let result_col = header.iter().position(|h| h == "result").unwrap_or(0);
        passed += text
            .lines()
            .skip(1)
            .filter(|l| l.split(',').next().and_then(|r| r.parse().ok()).is_some_and(|r: usize| done.contains(&r)))
            .filter(|l| store::cells(l).get(result_col).is_some_and(|c| c == "PASS"))
            .count();
    }
    let mut figures = Vec::new();
    if cfg.shard.count == 1 {
        let merged = store::merge(std::slice::from_ref(&cfg.out), &cfg.out)?;
        figures = figures::draw(&merged, &cfg.out)?;
    }
    Ok(Outcome { total, rows, resumed: done.len(), flown, passed, rows_file, figures })
}

/// A run's row.
fn row_line(job: &Job, point: &[toml::Value], sum: &Summary, wall: f64) -> String {
    let judged: Vec<_> = sum.membership_changes.iter().filter(|c| !c.superseded).collect();
    let mut row: Vec<String> = vec![job.row.to_string()];
    row.extend(point.iter().map(|v| quote(&cell(v))));
    if let Some(s) = job.seed {
        row.push(s.to_string());
    }
    row.push(sum.result.clone());
    row.push(sum.min_uav_distance.map(|d| format!("{d:.4}")).unwrap_or_default());
    row.push(judged.len().to_string());
    row.push(judged.iter().all(|c| c.agreed).to_string());
    row.push(judged.iter().all(|c| c.optimal).to_string());
    row.push(judged.iter().map(|c| c.rounds).max().map(|r| r.to_string()).unwrap_or_default());
    row.push(reform(sum).map(|t| format!("{t:.3}")).unwrap_or_default());
    row.push(format!("{wall:.3}"));
    for v in &sum.expectations {
        row.push(format!("{:?}", v.status).to_lowercase());
        row.push(v.worst.map(|w| format!("{w:.4}")).unwrap_or_default());
    }
    row.join(",")
}

/// The re-formation time after the first membership change: from when it began until the
/// last survivor's error stayed below 0.5 m for good (None: no change, or a survivor never
/// settled).
fn reform(sum: &Summary) -> Option<f64> {
    let began = sum.membership_changes.iter().find(|c| !c.superseded)?.fault_s?;
    let mut last = began;
    for u in sum.uavs.iter().filter(|u| u.survived) {
        last = last.max(u.converged_at?);
    }
    Some(last - began)
}

/// `orchestrator sweep merge DIR... --out OUT`: `OUT/sweep.csv` and its figures; returns the
/// rows and the files drawn.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(usize, Vec<PathBuf>)> {
    let merged = store::merge(dirs, out)?;
    let figures = figures::draw(&merged, out)?;
    Ok((merged.rows.len(), figures))
}

fn fly(out: &Path, job: &Job, keep: Keep) -> Result<(Summary, f64)> {
    let (i, s, text) = (job.row, &job.mission, &job.text);
    let dir = out.join(format!("run-{i:04}"));
    // A run a kill interrupted left a part of its directory: it flies again from nothing.
    if dir.exists() {
        std::fs::remove_dir_all(&dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::write(dir.join("mission.toml"), text)?;
    let start = std::time::Instant::now();
    crate::sim::simulate(s, &dir)?;
    let wall = start.elapsed().as_secs_f64();
    let summary = analysis::analyse(s, &dir)?;
    if summary.expectations.len() != s.expect.len() {
        bail!("run {i}: the analysis judged {} expectations of {}", summary.expectations.len(), s.expect.len());
    }
    if keep == Keep::None || (keep == Keep::Failed && summary.result == "PASS") {
        for e in std::fs::read_dir(&dir).with_context(|| format!("cannot list {}", dir.display()))? {
            let path = e?.path();
            if path.file_name().is_some_and(|n| n != "mission.toml") {
                std::fs::remove_file(&path).with_context(|| format!("cannot remove {}", path.display()))?;
            }
        }
    }
    Ok((summary, wall))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_grid_point_names_its_values_and_the_base_mission_not_a_file_never_written() {
        let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/fire6.toml");
        let out = std::env::temp_dir().join(format!("uav-sweep-refused-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let cfg = SweepConfig {
            base: base.clone(),
            axes: vec!["dt=0.001,-1".parse().expect("axis")],
            out: out.clone(),
            jobs: 1,
            keep: Keep::None,
            seeds: None,
            shard: Shard::ALL,
        };
        let e = sweep(&cfg).expect_err("dt = -1 is refused");
        let text = format!("{e:#}");
        assert_eq!(crate::error::exit_code(&e), 2, "{text}");
        assert!(text.starts_with(&format!("grid point 1 (dt=-1) of {}: field `dt`: ", base.display())), "{text}");
        assert!(!text.contains("run-0001") && !text.contains("mission.toml"), "{text}");
        // Nothing was created, so nothing the error could name is missing.
        assert!(!out.exists());
    }
}
