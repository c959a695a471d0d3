//! `orchestrator sweep`: one mission flown in-process over a grid of parameters, on every core,
//! one CSV row per run with its outcome.
//!
//! A parameter is any value of the mission file, named by its TOML path (`control_period`,
//! `gains.rho`, `hardware.noise_seed`, `faults[0].at`, `faults[0].uav`), given a list of values
//! (`0.001,0.01`, `robust,adaptive`) or a range `FROM:TO:STEP` (both ends included). The grid is
//! the product of all `--set` lists. Every grid point is built and checked as a mission before
//! the first run starts, so a bad value is refused at once, naming the point and the field.
//!
//! Each run is `simulate` + `analyse` in its own directory (`DIR/run-NNNN`, with its
//! `mission.toml`); `DIR/sweep.csv` gets the grid values, the result, every expectation's
//! status and worst figure, and the membership and separation figures, in grid order.
//! Runs are independent and deterministic, so a row does not depend on how many ran at once.

use crate::analysis::{self, Summary};
use crate::error::user;
use anyhow::{anyhow, bail, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use uav_contract::scenario::{Expectation, Scenario, ScenarioError};

/// One `--set KEY=VALUES`.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// TOML path into the mission.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<toml::Value>,
}

impl std::str::FromStr for Axis {
    type Err = String;

    fn from_str(arg: &str) -> Result<Self, String> {
        let (key, list) = arg.split_once('=').ok_or_else(|| format!("--set {arg:?}: expected KEY=VALUES"))?;
        let key = key.trim();
        if key.is_empty() {
            return Err(format!("--set {arg:?}: the key is empty"));
        }
        parse_path(key).map_err(|e| format!("--set {arg:?}: {e}"))?;
        let values = parse_values(list.trim()).map_err(|e| format!("--set {arg:?}: {e}"))?;
        Ok(Axis { key: key.to_string(), values })
    }
}

/// Values: `FROM:TO:STEP` (numbers, both ends included) or a comma-separated list; each item is
/// read as TOML (a number, a boolean, a quoted string) or else taken as a bare string.
fn parse_values(list: &str) -> Result<Vec<toml::Value>, String> {
    if list.is_empty() {
        return Err("no values".into());
    }
    let parts: Vec<&str> = list.split(':').collect();
    if parts.len() == 3 {
        let num = |s: &str| s.trim().parse::<f64>().map_err(|_| format!("{s:?} in the range is not a number"));
        let (from, to, step) = (num(parts[0])?, num(parts[1])?, num(parts[2])?);
        if !(from.is_finite() && to.is_finite() && step.is_finite() && step > 0.0 && to >= from) {
            return Err(format!("range {list}: needs FROM <= TO and STEP > 0"));
        }
        let count = ((to - from) / step + 1e-9).floor() as usize + 1;
        if count > 100_000 {
            return Err(format!("range {list} has {count} values; at most 100000"));
        }
        let ints = [from, to, step].iter().all(|x| x.fract() == 0.0);
        return Ok((0..count)
            .map(|i| {
                let x = from + i as f64 * step;
                if ints {
                    toml::Value::Integer(x as i64)
                } else {
                    // Rounded to the step's precision: 0.1 + 2 * 0.1 prints as 0.3.
                    toml::Value::Float((x * 1e12).round() / 1e12)
                }
            })
            .collect());
    }
    if parts.len() != 1 {
        return Err(format!("{list:?}: a range is FROM:TO:STEP"));
    }
    list.split(',')
        .map(|item| {
            let item = item.trim();
            if item.is_empty() {
                return Err("an empty value in the list".to_string());
            }
            let parsed: Result<toml::Table, _> = toml::from_str(&format!("v = {item}"));
            Ok(parsed.ok().and_then(|mut t| t.remove("v")).unwrap_or_else(|| toml::Value::String(item.to_string())))
        })
        .collect()
}

/// One step of a path: a table key, optionally indexed (`faults[0]`).
#[derive(Debug, PartialEq)]
struct Step {
    key: String,
    index: Option<usize>,
}

fn parse_path(path: &str) -> Result<Vec<Step>, String> {
    path.split('.')
        .map(|part| {
            let (key, index) = match part.split_once('[') {
                Some((k, rest)) => {
                    let i = rest
                        .strip_suffix(']')
                        .and_then(|n| n.parse::<usize>().ok())
                        .ok_or_else(|| format!("{part:?}: an index is [N]"))?;
                    (k, Some(i))
                }
                None => (part, None),
            };
            if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(format!("{part:?} is not a key of the mission file"));
            }
            Ok(Step { key: key.to_string(), index })
        })
        .collect()
}

/// Sets `path` in `doc` to `value`: missing tables are created, arrays must hold the index.
fn set(doc: &mut toml::Table, path: &str, value: toml::Value) -> Result<()> {
    let steps = parse_path(path).map_err(|e| anyhow!(e))?;
    let mut table = doc;
    for (n, step) in steps.iter().enumerate() {
        let last = n + 1 == steps.len();
        match step.index {
            None if last => {
                table.insert(step.key.clone(), value);
                return Ok(());
            }
            None => {
                let entry = table.entry(step.key.clone()).or_insert_with(|| toml::Value::Table(Default::default()));
                table = entry.as_table_mut().ok_or_else(|| anyhow!("{path}: `{}` is not a table", step.key))?;
            }
            Some(i) => {
                let array = table
                    .get_mut(&step.key)
                    .and_then(|v| v.as_array_mut())
                    .ok_or_else(|| anyhow!("{path}: the mission has no list `{}`", step.key))?;
                let len = array.len();
                let item = array.get_mut(i).ok_or_else(|| anyhow!("{path}: `{}` has {len} entries", step.key))?;
                if last {
                    *item = value;
                    return Ok(());
                }
                table = item.as_table_mut().ok_or_else(|| anyhow!("{path}: `{}[{i}]` is not a table", step.key))?;
            }
        }
    }
    Ok(())
}

/// The grid points, in order (the last axis varies fastest).
fn grid(axes: &[Axis]) -> Vec<Vec<toml::Value>> {
    let mut points = vec![Vec::new()];
    for a in axes {
        points = points
            .into_iter()
            .flat_map(|p| {
                a.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(v.clone());
                    q
                })
            })
            .collect();
    }
    points
}

/// A grid point in words: `faults[0].at=45, faults[0].uav=2`.
fn label(axes: &[Axis], point: &[toml::Value]) -> String {
    axes.iter().zip(point).map(|(a, v)| format!("{}={}", a.key, cell(v))).collect::<Vec<_>>().join(", ")
}

/// What is wrong with a grid point's mission, without the name of a file that does not exist.
fn problem(e: &ScenarioError) -> String {
    match e {
        ScenarioError::Io { reason, .. } => format!("cannot read: {reason}"),
        ScenarioError::Parse { message, .. } => message.clone(),
        ScenarioError::Invalid { field, problem, .. } => format!("field `{field}`: {problem}"),
    }
}

fn cell(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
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

/// How to sweep.
#[derive(Clone, Debug)]
pub struct SweepConfig {
    /// Base mission.
    pub base: PathBuf,
    /// The grid's axes.
    pub axes: Vec<Axis>,
    /// Output directory (must not exist or be empty).
    pub out: PathBuf,
    /// Runs at once.
    pub jobs: usize,
    /// Which run directories to keep whole.
    pub keep: Keep,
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

/// Runs the sweep; returns the number of runs and how many passed.
pub fn sweep(cfg: &SweepConfig) -> Result<(usize, usize)> {
    let text =
        std::fs::read_to_string(&cfg.base).map_err(|e| user(format!("{}: cannot read: {e}", cfg.base.display())))?;
    Scenario::from_toml(&text, &cfg.base)?;
    let base: toml::Table =
        toml::from_str(&text).map_err(|e| user(format!("{} is not TOML: {e}", cfg.base.display())))?;
    let points = grid(&cfg.axes);
    // Every mission is built and checked before anything flies.
    let mut missions = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        let mut doc = base.clone();
        for (a, v) in cfg.axes.iter().zip(p) {
            set(&mut doc, &a.key, v.clone()).map_err(|e| user(format!("--set {}: {e}", a.key)))?;
        }
        let text = toml::to_string(&doc)?;
        // Nothing is written before every point is valid, so the error names what the user has:
        // the point's values and the base mission.
        let file = cfg.out.join(format!("run-{i:04}")).join("mission.toml");
        let s = Scenario::from_toml(&text, &file).map_err(|e| {
            user(format!("grid point {i} ({}) of {}: {}", label(&cfg.axes, p), cfg.base.display(), problem(&e)))
        })?;
        missions.push((s, text));
    }
    crate::run::prepare_run_dir(&cfg.out)?;
    let columns: Vec<String> = missions.first().map(|(s, _)| s.expect.iter().map(column).collect()).unwrap_or_default();
    let results: Mutex<Vec<Option<(Summary, f64)>>> = Mutex::new(vec![None; missions.len()]);
    let next = AtomicUsize::new(0);
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..cfg.jobs.max(1).min(missions.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= missions.len() || failure.lock().map(|f| f.is_some()).unwrap_or(true) {
                    return;
                }
                match fly(&cfg.out, i, &missions[i], cfg.keep) {
                    Ok(r) => {
                        if let Ok(mut res) = results.lock() {
                            res[i] = Some(r);
                        }
                    }
                    Err(e) => {
                        if let Ok(mut f) = failure.lock() {
                            let dir = cfg.out.join(format!("run-{i:04}"));
                            let what = format!("run {i} ({}) in {}", label(&cfg.axes, &points[i]), dir.display());
                            f.get_or_insert(e.context(what));
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().map_err(|_| anyhow!("a sweep worker panicked"))? {
        return Err(e);
    }
    let results = results.into_inner().map_err(|_| anyhow!("a sweep worker panicked"))?;
    let mut csv = Vec::new();
    let mut header: Vec<String> = vec!["run".into()];
    header.extend(cfg.axes.iter().map(|a| a.key.clone()));
    header.extend(["result".into(), "min_uav_distance".into(), "changes".into(), "agreed".into(), "optimal".into()]);
    header.extend(["max_rounds".into(), "wall_s".into()]);
    for c in &columns {
        header.push(format!("{c}_status"));
        header.push(c.clone());
    }
    writeln!(csv, "{}", header.join(","))?;
    let mut passed = 0;
    for (i, (p, r)) in points.iter().zip(&results).enumerate() {
        let (sum, wall) = r.as_ref().ok_or_else(|| anyhow!("run {i} left no result"))?;
        passed += usize::from(sum.result == "PASS");
        let judged: Vec<_> = sum.membership_changes.iter().filter(|c| !c.superseded).collect();
        let mut row: Vec<String> = vec![i.to_string()];
        row.extend(p.iter().map(|v| quote(&cell(v))));
        row.push(sum.result.clone());
        row.push(sum.min_uav_distance.map(|d| format!("{d:.4}")).unwrap_or_default());
        row.push(judged.len().to_string());
        row.push(judged.iter().all(|c| c.agreed).to_string());
        row.push(judged.iter().all(|c| c.optimal).to_string());
        row.push(judged.iter().map(|c| c.rounds).max().map(|r| r.to_string()).unwrap_or_default());
        row.push(format!("{wall:.3}"));
        for v in &sum.expectations {
            row.push(format!("{:?}", v.status).to_lowercase());
            row.push(v.worst.map(|w| format!("{w:.4}")).unwrap_or_default());
        }
        writeln!(csv, "{}", row.join(","))?;
    }
    let path = cfg.out.join("sweep.csv");
    std::fs::write(&path, csv).with_context(|| format!("cannot write {}", path.display()))?;
    Ok((points.len(), passed))
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn fly(out: &Path, i: usize, (s, text): &(Scenario, String), keep: Keep) -> Result<(Summary, f64)> {
    let dir = out.join(format!("run-{i:04}"));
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
    fn values_are_lists_or_inclusive_ranges() {
        let a: Axis = "gains.rho=0.1,0.2".parse().expect("list");
        assert_eq!(a.values, vec![toml::Value::Float(0.1), toml::Value::Float(0.2)]);
        let a: Axis = "faults[0].uav=1:6:1".parse().expect("range");
        assert_eq!(a.values, (1..=6).map(toml::Value::Integer).collect::<Vec<_>>());
        let a: Axis = "faults[0].at=45:55:2.5".parse().expect("range");
        assert_eq!(a.values.len(), 5);
        assert_eq!(a.values[4], toml::Value::Float(55.0));
        let a: Axis = "gains.protocol=robust,adaptive".parse().expect("words");
        assert_eq!(a.values[0], toml::Value::String("robust".into()));
        assert!("gains.rho".parse::<Axis>().unwrap_err().contains("KEY=VALUES"));
        assert!("x=1:0:1".parse::<Axis>().unwrap_err().contains("FROM <= TO"));
        assert!("faults[a].at=1".parse::<Axis>().unwrap_err().contains("[N]"));
        assert!("a..b=1".parse::<Axis>().unwrap_err().contains("not a key"));
    }

    #[test]
    fn a_path_sets_nested_values_and_names_what_is_missing() {
        let mut doc: toml::Table =
            toml::from_str("dt = 0.001\n[[faults]]\nkind = \"kill\"\nuav = 6\nat = 50.0\n").unwrap();
        set(&mut doc, "hardware.noise_seed", toml::Value::Integer(3)).unwrap();
        set(&mut doc, "faults[0].at", toml::Value::Float(45.0)).unwrap();
        assert_eq!(doc["hardware"]["noise_seed"].as_integer(), Some(3));
        assert_eq!(doc["faults"][0]["at"].as_float(), Some(45.0));
        let e = set(&mut doc, "faults[2].at", toml::Value::Float(1.0)).unwrap_err().to_string();
        assert!(e.contains("has 1 entries"), "{e}");
        let e = set(&mut doc, "links[0].from", toml::Value::Float(1.0)).unwrap_err().to_string();
        assert!(e.contains("no list `links`"), "{e}");
        let e = set(&mut doc, "dt.x", toml::Value::Float(1.0)).unwrap_err().to_string();
        assert!(e.contains("not a table"), "{e}");
    }

    #[test]
    fn the_grid_is_the_product_of_the_axes_last_fastest() {
        let axes: Vec<Axis> = vec!["a=1,2".parse().unwrap(), "b=x,y,z".parse().unwrap()];
        let g = grid(&axes);
        assert_eq!(g.len(), 6);
        assert_eq!(cell(&g[0][0]), "1");
        assert_eq!(cell(&g[1][1]), "y");
        assert_eq!(cell(&g[3][0]), "2");
    }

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
