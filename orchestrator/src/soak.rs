//! `orchestrator soak`: a seeded nemesis over many real runs, with invariant checks, in the
//! manner of Jepsen: a generator per fault kind draws one fault plan per run from a seed, the
//! run flies as real processes (`orchestrator run` as a child), and checkers read what the run
//! recorded.
//!
//! Every run of kind K numbered i uses the seed `mix(seed, K, i)`, printed with any failure;
//! `--exact-seed S --kinds K` replays that one run: the same mission file, the same victims, the
//! same fault ticks (process faults are carried out by the orchestrator at their tick, so they
//! land on the same tick every time). Freeze lengths and the plant/orchestrator kills are wall
//! clock (that is what they model), so those replays match to within scheduling noise.
//!
//! The base mission is fire6-safe (fire6 with collision avoidance, Algorithm 3 shielded by safety
//! barriers, bounded motors and the robust protocol) cut to `--duration` seconds (default 50), with the fault drawn in
//! [10, 15) s after the hexagon has formed (about 8 s). The two kills of `twokills` and
//! `midreassign` are ring neighbours, so the survivors stay connected. A run passes when
//! - agent faults (kill, freeze, two kills, a kill during a reassignment, a partition): the run
//!   completed, every membership change that was not superseded was agreed by all its members
//!   and is optimal, no two UAVs came closer than 1 m after the fault, and the survivors' error
//!   is below 0.5 m over the last 5 s (the blind component of a partition only has to agree);
//! - kill -9 of the plant: the orchestrator exits 1 naming the plant, no process of the run is
//!   left 5 s after the kill, and the run directory holds a summary marked `plant_died`;
//! - kill -9 of the orchestrator: no process of the run is left 5 s after the kill, and the next
//!   run removes the killed run's iceoryx2 files;
//! - kill -9 of an agent during start-up (`startkill`: 0-100 ms of wall time after the agents
//!   were started, before its `Ready`, between it and the first tick, or just after): the run
//!   completes within 120 s (the killed agent holds nobody up), the plant took the UAV down,
//!   and the survivors agree and re-form as after any kill.

use crate::error::user;
use anyhow::{Context, Result};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use uav_contract::ids::UavId;
use uav_contract::records::{
    parse_agent_line, parse_trajectory_line, read_agent_log, read_plant_log, read_trajectory, AgentEvent, Ending, Pids,
    PlantEvent, PlantLine, RunMeta,
};
use uav_contract::rng::SplitMix64;
use uav_contract::scenario::{Fault, Scenario};

/// The fault kinds of the soak.
pub const KINDS: [&str; 8] =
    ["kill", "freeze", "twokills", "midreassign", "partition", "plant-kill", "orchestrator-kill", "startkill"];

/// A process killed from outside the mission's schedule.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Outside {
    /// The plant or the orchestrator, this many wall seconds after the agents were ready.
    Late(f64),
    /// UAV `uav`'s agent, `after` wall seconds after the agents were started.
    Early { uav: UavId, after: f64 },
}

/// How to soak.
#[derive(Clone, Debug)]
pub struct SoakConfig {
    /// Base mission (fire6-like: a ring of N UAVs).
    pub base: PathBuf,
    /// Kinds to run.
    pub kinds: Vec<String>,
    /// Runs per kind.
    pub runs: usize,
    /// Master seed.
    pub seed: u64,
    /// Replay exactly this run seed (one run per kind given).
    pub exact_seed: Option<u64>,
    /// Mission length, s.
    pub duration: f64,
    /// Where the run directories go.
    pub out: PathBuf,
    /// The orchestrator binary to run.
    pub orchestrator: PathBuf,
}

/// One run's outcome.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SoakRun {
    /// Fault kind.
    pub kind: String,
    /// Its seed.
    pub seed: u64,
    /// What was injected.
    pub plan: String,
    /// Passed every check.
    pub passed: bool,
    /// Why not.
    pub problems: Vec<String>,
    /// Seconds from the fault until every survivor stayed below 0.5 m (None: not measured).
    pub reconverged_s: Option<f64>,
    /// Minimum UAV-UAV distance after the fault, m.
    pub min_separation: Option<f64>,
    /// What was not judged, and why.
    pub note: Option<String>,
}

fn mix(seed: u64, kind: &str, i: usize) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64 ^ seed;
    for b in kind.bytes().chain((i as u64).to_le_bytes()) {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    SplitMix64(h).next_u64()
}

struct Draw(SplitMix64);

impl Draw {
    fn unit(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
    fn pick(&mut self, n: usize) -> usize {
        (self.0.next_u64() % n as u64) as usize
    }
}

/// The mission of one run, a description of its fault plan, and the process to kill from
/// outside the schedule, if any.
fn plan(base: &Scenario, kind: &str, seed: u64, duration: f64) -> Result<(Scenario, String, Option<Outside>)> {
    let mut s = base.clone();
    let mut d = Draw(SplitMix64(seed));
    s.name = format!("{}-soak-{kind}", base.name);
    // A frozen agent is excluded at once and rejoins when it wakes; unpaced, a 3 s freeze is
    // about 18 s of simulated time here, so freeze missions get 20 s more to re-form after it.
    s.duration = if kind == "freeze" { duration + 20.0 } else { duration };
    s.faults.clear();
    s.random_kills = None;
    s.expect.clear();
    let n = s.n();
    let uav = |i: usize| UavId::from_index(i);
    let at = (d.range(10.0, 15.0) * 1000.0).round() / 1000.0;
    let timeout = s.fault_tolerance.silence_timeout;
    let mut external = None;
    let text = match kind {
        "kill" => {
            let v = uav(d.pick(n));
            s.faults.push(Fault::Kill { uav: v, at });
            format!("kill -9 UAV {v} at {at} s")
        }
        "freeze" => {
            let v = uav(d.pick(n));
            let secs = (d.range(0.2, 3.0) * 100.0).round() / 100.0;
            s.faults.push(Fault::Freeze { uav: v, at, seconds: secs });
            format!("SIGSTOP UAV {v} at {at} s for {secs} s (wall), then SIGCONT")
        }
        "twokills" | "midreassign" => {
            // Neighbours on the ring, so the survivors stay connected (two UAVs apart would cut
            // the one between them off: that is the partition kind's business).
            let a = d.pick(n);
            let b = if d.pick(2) == 0 { (a + 1) % n } else { (a + n - 1) % n };
            let gap = if kind == "twokills" {
                d.range(0.001, 0.1)
            } else {
                timeout + d.range(0.001, 0.004) // detection, then a kill while rows flood
            };
            let at2 = ((at + gap) * 1000.0).round() / 1000.0;
            s.faults.push(Fault::Kill { uav: uav(a), at });
            s.faults.push(Fault::Kill { uav: uav(b), at: at2 });
            format!("kill -9 UAV {} at {at} s and UAV {} at {at2} s", uav(a), uav(b))
        }
        "partition" => {
            // Two cuts of the ring, at least two UAVs apart: two components.
            let a = d.pick(n);
            let b = (a + 2 + d.pick(n - 3)) % n;
            let edge = |i: usize| [uav(i), uav((i + 1) % n)];
            for e in [edge(a), edge(b)] {
                s.faults.push(Fault::LinkCut { edge: e, at, until: duration });
            }
            format!("cut links {}-{} and {}-{} at {at} s", edge(a)[0], edge(a)[1], edge(b)[0], edge(b)[1])
        }
        "plant-kill" | "orchestrator-kill" => {
            let w = (d.range(0.5, 2.5) * 100.0).round() / 100.0;
            external = Some(Outside::Late(w));
            format!("kill -9 of the {} {w} s (wall) after the start", kind.trim_end_matches("-kill"))
        }
        "startkill" => {
            let v = uav(d.pick(n));
            // pids.json appears once the last agent was started, when the first ones may be
            // ready already; tick 0 follows within some 70 ms here. A quarter of the kills come
            // at once (the last UAVs started are then mostly not ready yet), the rest within
            // 100 ms: each phase of the start-up is hit (the plan line says which).
            let w = if d.pick(4) == 0 { 0.0 } else { (d.range(0.0, 0.1) * 1000.0).round() / 1000.0 };
            external = Some(Outside::Early { uav: v, after: w });
            format!("kill -9 UAV {v} {w} s (wall) after the agents were started")
        }
        other => return Err(user(format!("--kinds: unknown fault kind {other:?} (kinds: {})", KINDS.join(", ")))),
    };
    s.faults.sort_by(|a, b| a.at().total_cmp(&b.at()));
    Ok((s, text, external))
}

fn alive(pid: i64) -> bool {
    i32::try_from(pid).is_ok_and(crate::control::process_alive)
}

fn json(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))
}

fn pids_of(run: &Path) -> Vec<i64> {
    Pids::read(run).map(|p| p.all().into_iter().map(i64::from).collect()).unwrap_or_default()
}

/// Reads errors.csv: (t, uav, err).
fn errors(run: &Path) -> Result<Vec<(f64, u16, f64)>> {
    let path = run.join("errors.csv");
    let rows = uav_contract::records::read_errors(&path)?.with_context(|| format!("no {}", path.display()))?;
    Ok(rows.iter().map(|r| (r.t, r.uav, r.pos_err)).collect())
}

/// Minimum UAV-UAV distance at or after `from`, from trajectory.csv (the orchestrator's one
/// separation rule, [`crate::measure::min_separation`]).
fn min_separation(run: &Path, from: f64) -> Result<Option<f64>> {
    let path = run.join("trajectory.csv");
    let rows = read_trajectory(&path)?.with_context(|| format!("no {}", path.display()))?;
    let closest = crate::measure::closest_pairs(&rows);
    Ok(crate::measure::min_separation(&closest, crate::measure::Span::since(from)).map(|c| c.d))
}

/// Nothing lost: every JSONL line of the run parses whole, every trajectory row has its six
/// fields (also after a SIGKILL of the writer).
fn check_files(run: &Path, r: &mut SoakRun) {
    let Ok(entries) = std::fs::read_dir(run) else { return };
    for e in entries.flatten() {
        let path = e.path();
        let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        let Ok(text) = std::fs::read_to_string(&path) else { continue };
        if name.ends_with(".jsonl") {
            // Each line must be whole and be its writer's typed record.
            let parse = |l: &str| -> Result<(), String> {
                if name == "plant.jsonl" {
                    serde_json::from_str::<PlantLine>(l).map(|_| ()).map_err(|e| e.to_string())
                } else {
                    parse_agent_line(l).map(|_| ())
                }
            };
            if let Some((i, l, e)) = text.lines().enumerate().find_map(|(i, l)| parse(l).err().map(|e| (i, l, e))) {
                r.problems.push(format!("{name}:{}: torn or invalid line {l:?} ({e})", i + 1));
            }
            if !text.is_empty() && !text.ends_with('\n') {
                r.problems.push(format!("{name}: the last line is not complete"));
            }
        } else if name == "trajectory.csv" {
            if let Some((i, e)) =
                text.lines().enumerate().skip(1).find_map(|(i, l)| parse_trajectory_line(l).err().map(|e| (i, e)))
            {
                r.problems.push(format!("{name}:{}: a torn row ({e})", i + 1));
            }
            if !text.is_empty() && !text.ends_with('\n') {
                r.problems.push(format!("{name}: the last row is not complete"));
            }
        }
    }
}

/// The frozen UAV logged its own exclusion (declared departed while alive, it reincarnated)
/// when the freeze outlasted the silence timeout in simulated time.
fn check_frozen(run: &Path, s: &Scenario, r: &mut SoakRun) {
    let Some(Fault::Freeze { uav, .. }) = s.faults.first() else { return };
    let plant = match read_plant_log(&run.join("plant.jsonl")) {
        Ok(p) => p.unwrap_or_default(),
        Err(e) => {
            r.problems.push(e.to_string());
            return;
        }
    };
    let mut missed = None;
    let mut back = None;
    for l in &plant {
        match l.event {
            PlantEvent::DeadlineMissed { uav: u } if u == *uav => missed = missed.or(Some(l.t)),
            PlantEvent::AgentResponsive { uav: u } if u == *uav => back = back.or(Some(l.t)),
            _ => {}
        }
    }
    let (Some(from), Some(to)) = (missed, back) else {
        // Paced runs may carry on within the deadline; then the freeze is only a delay.
        return;
    };
    if to - from <= s.fault_tolerance.silence_timeout {
        return;
    }
    let log = read_agent_log(&run.join(format!("agent-{uav}.jsonl"))).ok().flatten().unwrap_or_default();
    if !log.iter().any(|l| matches!(l.event, AgentEvent::Reincarnated { .. })) {
        r.problems
            .push(format!("UAV {uav} was frozen {:.2} s (simulated) but never logged its own exclusion", to - from));
    }
}

/// The kinds whose survivors must be back within 0.5 m of their slots this soon (s) after the
/// fault: the kills of a formed hexagon (a frozen UAV may wake up late; a kill at take-off
/// re-forms from the start line).
const KILLS_REFORM_WITHIN: (&[&str], f64) = (&["kill", "twokills", "midreassign"], 10.0);

fn judge_agent_fault(kind: &str, run: &Path, fault_at: f64, duration: f64, dt: f64, r: &mut SoakRun) -> Result<()> {
    let summary = json(&run.join("summary.json"))?;
    if summary["ended"] != "completed" {
        r.problems.push(format!("run ended: {}", summary["ended"]));
    }
    let changes = summary["membership_changes"].as_array().cloned().unwrap_or_default();
    let judged: Vec<&Value> = changes.iter().filter(|c| c["superseded"] != true).collect();
    if kind != "freeze" && judged.is_empty() {
        r.problems.push("no membership change was decided".into());
    }
    for c in &judged {
        if c["agreed"] != true || c["optimal"] != true {
            r.problems.push(format!("membership change {} not agreed/optimal: {c}", c["members"]));
        }
    }
    r.min_separation = min_separation(run, fault_at)?;
    if r.min_separation.is_some_and(|d| d < 1.0) {
        r.problems.push(format!("two UAVs came within {:.3} m after the fault", r.min_separation.unwrap_or(0.0)));
    }
    if kind == "partition" {
        return Ok(()); // the blind component holds station: its error is not judged
    }
    // Re-forming takes 3-5 s after a kill (docs/RELIABILITY.md; it took 7-24 s before the robust
    // protocol's re-formation pin, docs/CONTROL.md): a membership decision later than 20 s before
    // the end (a frozen agent that woke up late) leaves no window to judge the error in.
    let last_decision = judged.iter().filter_map(|c| c["decision_tick"].as_f64()).fold(0.0, f64::max) * dt;
    if last_decision > duration - 20.0 {
        r.note = Some(format!("error not judged: last decision at {last_decision:.2} s"));
        return Ok(());
    }
    let errs = errors(run)?;
    let survivors: Vec<u16> = summary["uavs"]
        .as_array()
        .map(|a| {
            a.iter().filter(|u| u["survived"] == true).filter_map(|u| u["uav"].as_u64()).map(|u| u as u16).collect()
        })
        .unwrap_or_default();
    let last_bad = errs
        .iter()
        .filter(|(t, u, e)| *t >= fault_at && survivors.contains(u) && *e >= 0.5)
        .map(|x| x.0)
        .fold(None, |a: Option<f64>, t| Some(a.map_or(t, |a| a.max(t))));
    r.reconverged_s = Some(last_bad.map_or(0.0, |t| t - fault_at));
    if KILLS_REFORM_WITHIN.0.contains(&kind) {
        let within = KILLS_REFORM_WITHIN.1;
        if let Some(s) = r.reconverged_s.filter(|s| *s > within) {
            r.problems.push(format!("the survivors re-formed {s:.2} s after the fault (more than {within} s)"));
        }
    }
    let tail =
        errs.iter().filter(|(t, u, _)| *t >= duration - 5.0 && survivors.contains(u)).map(|x| x.2).fold(0.0, f64::max);
    if tail >= 0.5 {
        r.problems.push(format!("survivors' max error over the last 5 s is {tail:.3} m"));
    }
    Ok(())
}

/// Polls every `poll` until `reached` holds of the run; false (the run noted with `problem`
/// and its orchestrator killed) when 60 s from `since` passed or the orchestrator ended first.
fn await_run(
    child: &mut std::process::Child,
    since: Instant,
    poll: Duration,
    mut reached: impl FnMut() -> bool,
    problem: &str,
    r: &mut SoakRun,
) -> Result<bool> {
    while !reached() {
        if since.elapsed() > Duration::from_secs(60) || child.try_wait()?.is_some() {
            r.problems.push(problem.into());
            let _ = child.kill();
            let _ = child.wait();
            return Ok(false);
        }
        std::thread::sleep(poll);
    }
    Ok(true)
}

fn one_run(cfg: &SoakConfig, base: &Scenario, kind: &str, seed: u64, dir: &Path) -> Result<SoakRun> {
    std::fs::create_dir_all(dir)?;
    let (s, text, external) = plan(base, kind, seed, cfg.duration)?;
    let mission = dir.join("mission.toml");
    std::fs::write(&mission, toml::to_string(&s).context("mission does not serialize")?)?;
    let out = dir.join("run");
    let mut r = SoakRun {
        kind: kind.into(),
        seed,
        plan: text,
        passed: false,
        problems: Vec::new(),
        reconverged_s: None,
        min_separation: None,
        note: None,
    };
    let mut cmd = Command::new(&cfg.orchestrator);
    cmd.arg("run").arg(&mission).arg("--out").arg(&out).arg("--no-plot").stdin(Stdio::null());
    cmd.stdout(std::fs::File::create(dir.join("stdout.log"))?).stderr(std::fs::File::create(dir.join("stderr.log"))?);
    if kind == "freeze" {
        if seed.is_multiple_of(2) {
            cmd.args(["--speed", "4"]); // half the freezes paced, half where the plant waits out its deadline
        }
    } else {
        // Nothing else should miss a deadline: a generous one keeps a loaded machine from
        // changing the run, so a seed replays byte for byte.
        cmd.args(["--tick-deadline-ms", "20000"]);
    }
    let mut child = cmd.spawn().with_context(|| format!("cannot start {}", cfg.orchestrator.display()))?;
    let watchdog = Instant::now();
    if let Some(Outside::Early { uav, after }) = external {
        let started = || out.join("pids.json").exists();
        if !await_run(&mut child, watchdog, Duration::from_millis(1), started, "the agents were not started", &mut r)? {
            return Ok(r);
        }
        std::thread::sleep(Duration::from_secs_f64(after));
        let pid = Pids::read(&out)?.agents.get(&uav).copied().with_context(|| format!("no pid of UAV {uav}"))?;
        // SAFETY: plain kill(2) of a process of this run.
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    }
    if let Some(Outside::Late(after)) = external {
        // Wait for the mission to fly, then kill the plant or the orchestrator from outside.
        let flying = || {
            out.join("pids.json").exists()
                && std::fs::read_to_string(out.join("plant.jsonl")).unwrap_or_default().contains("agent_ready")
        };
        if !await_run(&mut child, watchdog, Duration::from_millis(10), flying, "the mission did not start", &mut r)? {
            return Ok(r);
        }
        std::thread::sleep(Duration::from_secs_f64(after));
        let pids = pids_of(&out);
        let victim = if kind == "plant-kill" { Pids::read(&out)?.plant as i32 } else { child.id() as i32 };
        // SAFETY: plain kill(2) of a process of this run.
        unsafe { libc::kill(victim, libc::SIGKILL) };
        let killed = Instant::now();
        let status = child.wait()?;
        while pids.iter().any(|p| alive(*p)) && killed.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let left: Vec<i64> = pids.iter().copied().filter(|p| alive(*p)).collect();
        if !left.is_empty() {
            r.problems.push(format!("processes {left:?} of the run survived 5 s after the kill"));
            for p in left {
                // SAFETY: cleaning up what the run left behind.
                unsafe { libc::kill(p as i32, libc::SIGKILL) };
            }
        }
        if kind == "plant-kill" {
            let stderr = std::fs::read_to_string(dir.join("stderr.log")).unwrap_or_default();
            if status.code() != Some(1) || !stderr.contains("the plant") {
                r.problems.push(format!("orchestrator exit {status} with {stderr:?}, expected 1 naming the plant"));
            }
            match RunMeta::read(&out) {
                Ok(RunMeta { ended: Some(Ending::PlantDied { .. }), .. }) => {}
                other => r.problems.push(format!("run.json does not record the plant's death: {other:?}")),
            }
            if !out.join("summary.json").exists() {
                r.problems.push("no summary.json of what ran".into());
            }
            // Each agent found out by itself that the plant is gone.
            for u in UavId::all(s.n()) {
                let log = read_agent_log(&out.join(format!("agent-{u}.jsonl"))).ok().flatten().unwrap_or_default();
                if !log.iter().any(|l| matches!(l.event, AgentEvent::PlantGone { .. })) {
                    r.problems.push(format!("agent {u} did not log plant_gone"));
                }
            }
            check_files(&out, &mut r);
        } else {
            // The next run must remove the killed run's iceoryx2 files.
            let prefix = RunMeta::read(&out).map_err(anyhow::Error::msg)?.prefix.unwrap_or_default();
            let mut tiny = base.clone();
            tiny.duration = 0.05;
            tiny.faults.clear();
            tiny.expect.clear();
            let tiny_path = dir.join("next.toml");
            std::fs::write(&tiny_path, toml::to_string(&tiny)?)?;
            let st = Command::new(&cfg.orchestrator)
                .arg("run")
                .arg(&tiny_path)
                .arg("--out")
                .arg(dir.join("next"))
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()?;
            if !st.success() {
                r.problems.push(format!("the next run failed: {st}"));
            }
            check_files(&out, &mut r);
            if let Ok(p) = uav_transport::RunPrefix::new(&prefix) {
                let files = uav_transport::iceoryx::run_files(&p);
                if !files.is_empty() {
                    r.problems.push(format!("the next run left {} iceoryx2 files of the killed run", files.len()));
                }
            }
        }
    } else {
        // A start-up kill must hold nobody up: the mission, unpaced, flies in seconds.
        let limit = Duration::from_secs(if kind == "startkill" { 120 } else { 600 });
        loop {
            if child.try_wait()?.is_some() {
                break;
            }
            if watchdog.elapsed() > limit {
                let _ = child.kill();
                r.problems.push(format!("watchdog: the run did not end within {} s", limit.as_secs()));
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let status = child.wait()?;
        if !status.success() {
            r.problems.push(format!("orchestrator exited {status}"));
        }
        let fault_at = s.faults.first().map(|f| f.at()).unwrap_or(0.0);
        check_files(&out, &mut r);
        if kind == "freeze" {
            check_frozen(&out, &s, &mut r);
        }
        if let Some(Outside::Early { uav, .. }) = external {
            let plant = read_plant_log(&out.join("plant.jsonl")).ok().flatten().unwrap_or_default();
            let ready = plant.iter().position(|l| matches!(l.event, PlantEvent::AgentReady { uav: u, .. } if u == uav));
            let down = plant.iter().position(|l| matches!(l.event, PlantEvent::AgentDown { uav: u, .. } if u == uav));
            match down {
                None => r.problems.push(format!("the plant never took UAV {uav} down")),
                Some(i) => {
                    let when = match ready {
                        Some(j) if j < i && plant[i].tick > 0 => format!("in flight, at tick {}", plant[i].tick),
                        Some(j) if j < i => "after its Ready, before tick 1".to_string(),
                        _ => "before its Ready".to_string(),
                    };
                    let _ = write!(r.plan, " (landed {when})");
                }
            }
        }
        if let Err(e) = judge_agent_fault(kind, &out, fault_at, s.duration, s.control_period(), &mut r) {
            r.problems.push(format!("{e:#}"));
        }
    }
    r.passed = r.problems.is_empty();
    Ok(r)
}

/// Runs the soak; returns every run's outcome (also written to `out/soak.json`).
pub fn soak(cfg: &SoakConfig) -> Result<Vec<SoakRun>> {
    let base = Scenario::load(&cfg.base)?;
    if base.n() < 4 {
        return Err(user(format!("{}: the soak needs a mission of at least 4 UAVs", cfg.base.display())));
    }
    for k in &cfg.kinds {
        if !KINDS.contains(&k.as_str()) {
            return Err(user(format!("--kinds: unknown fault kind {k:?} (kinds: {})", KINDS.join(", "))));
        }
    }
    crate::run::prepare_run_dir(&cfg.out)?;
    let mut all = Vec::new();
    for kind in &cfg.kinds {
        let runs = if cfg.exact_seed.is_some() { 1 } else { cfg.runs };
        for i in 0..runs {
            let seed = cfg.exact_seed.unwrap_or_else(|| mix(cfg.seed, kind, i));
            let dir = cfg.out.join(format!("{kind}-{i:03}"));
            let r = one_run(cfg, &base, kind, seed, &dir)?;
            println!(
                "{:<18} seed {:>20}  {}  {}{}{}",
                kind,
                seed,
                if r.passed { "pass" } else { "FAIL" },
                r.plan,
                if r.passed { String::new() } else { format!(": {}", r.problems.join("; ")) },
                r.note.as_ref().map(|n| format!(" ({n})")).unwrap_or_default()
            );
            all.push(r);
        }
    }
    std::fs::write(cfg.out.join("soak.json"), serde_json::to_string_pretty(&all)?)?;
    Ok(all)
}

/// The table: kind, runs, passed, worst re-convergence, worst separation, failed seeds.
pub fn render(runs: &[SoakRun]) -> String {
    let mut o = String::new();
    let _ =
        writeln!(o, "| fault kind | runs | passed | worst re-convergence (s) | worst separation (m) | failed seeds |");
    let _ = writeln!(o, "| --- | --- | --- | --- | --- | --- |");
    for kind in KINDS {
        let rs: Vec<&SoakRun> = runs.iter().filter(|r| r.kind == kind).collect();
        if rs.is_empty() {
            continue;
        }
        let passed = rs.iter().filter(|r| r.passed).count();
        let reconv =
            rs.iter().filter_map(|r| r.reconverged_s).fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))));
        let sep =
            rs.iter().filter_map(|r| r.min_separation).fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.min(x))));
        let failed: Vec<String> = rs.iter().filter(|r| !r.passed).map(|r| r.seed.to_string()).collect();
        let f = |v: Option<f64>| v.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into());
        let _ = writeln!(
            o,
            "| {kind} | {} | {passed} | {} | {} | {} |",
            rs.len(),
            f(reconv),
            f(sep),
            if failed.is_empty() { "-".into() } else { failed.join(" ") }
        );
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fire6() -> Scenario {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/fire6.toml");
        Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn a_seed_draws_the_same_plan_and_seeds_differ_by_kind_and_run() {
        let s = fire6();
        let a = plan(&s, "kill", 42, 30.0).expect("plan");
        let b = plan(&s, "kill", 42, 30.0).expect("plan");
        assert_eq!((a.0.faults, a.1), (b.0.faults, b.1));
        assert_ne!(mix(1, "kill", 0), mix(1, "kill", 1));
        assert_ne!(mix(1, "kill", 0), mix(1, "freeze", 0));
        assert!(plan(&s, "meteor", 1, 30.0).is_err());
    }

    #[test]
    fn every_generator_keeps_to_its_kind() {
        let s = fire6();
        let n = s.n();
        for seed in 0..200u64 {
            let (m, _, _) = plan(&s, "twokills", seed, 30.0).expect("plan");
            let (Fault::Kill { uav: a, at: t1 }, Fault::Kill { uav: b, at: t2 }) = (&m.faults[0], &m.faults[1]) else {
                panic!("two kills: {:?}", m.faults)
            };
            let gap = (a.index() as i64 - b.index() as i64).rem_euclid(n as i64);
            assert!(gap == 1 || gap == n as i64 - 1, "ring neighbours: {a} {b}");
            assert!((10.0..15.0).contains(t1) && *t2 - *t1 <= 0.1 + 1e-9 && t2 > t1);
            let (m, _, _) = plan(&s, "freeze", seed, 30.0).expect("plan");
            let Fault::Freeze { seconds, .. } = m.faults[0] else { panic!("a freeze") };
            assert!((0.2..=3.0).contains(&seconds));
            assert_eq!(m.duration, 50.0, "freeze missions get time to re-form");
            let (m, _, _) = plan(&s, "partition", seed, 30.0).expect("plan");
            let cuts: Vec<[UavId; 2]> = m
                .faults
                .iter()
                .map(|f| match f {
                    Fault::LinkCut { edge, .. } => *edge,
                    other => panic!("a cut: {other:?}"),
                })
                .collect();
            assert!(
                !uav_contract::radio::RadioGraph::new(n, m.links_at(20.0), &cuts)
                    .unreachable(&m.links_at(20.0).pinned)
                    .is_empty(),
                "two cuts split the ring: {cuts:?}"
            );
            let (m, _, external) = plan(&s, "plant-kill", seed, 30.0).expect("plan");
            assert!(m.faults.is_empty() && matches!(external, Some(Outside::Late(w)) if (0.5..=2.5).contains(&w)));
            let (m, _, external) = plan(&s, "startkill", seed, 30.0).expect("plan");
            let Some(Outside::Early { uav, after }) = external else { panic!("a start-up kill: {external:?}") };
            assert!(m.faults.is_empty() && uav.in_mission(n) && (0.0..=0.1).contains(&after));
        }
    }
}
