//! Helpers of the end-to-end tests: locate the built binaries, make isolated run directories,
//! run the orchestrator under a watchdog, and read what a run wrote.
//!
//! Every test gets its own run directory and the orchestrator gives every run its own
//! iceoryx2 prefix, so tests run in parallel without seeing each other.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use uav_contract::records::{read_trajectory, Pids, RunMeta, TrajectoryRow};

/// The directory of the release binaries (the one holding this test executable's `deps/`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>").to_path_buf();
    for b in ["orchestrator", "plant", "agent"] {
        assert!(
            dir.join(b).exists(),
            "{} is missing: build the binaries first (cargo build --release --workspace --bins)",
            dir.join(b).display()
        );
    }
    dir
}

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A shipped scenario file.
pub fn scenario(name: &str) -> PathBuf {
    root().join("scenarios").join(format!("{name}.toml"))
}

/// A fresh, unique, empty directory for one test.
pub fn test_dir(name: &str) -> PathBuf {
    let base = root().join("target").join("e2e");
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let d = base.join(format!("{name}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&d).expect("create test dir");
    d
}

/// Writes a variant of a shipped scenario with some `key = value` lines replaced.
pub fn variant(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(scenario(name)).expect("scenario");
    for (from, to) in edits {
        assert!(text.contains(from), "{name}: no {from:?} to replace");
        text = text.replacen(from, to, 1);
    }
    let p = dir.join(format!("{name}-variant.toml"));
    std::fs::write(&p, text).expect("write variant");
    p
}

/// A shipped scenario cut to `seconds`, without its expectations (whose windows may lie past
/// the new end), with some further `key = value` edits.
pub fn shortened(dir: &Path, name: &str, seconds: f64, edits: &[(&str, &str)]) -> PathBuf {
    let full = std::fs::read_to_string(scenario(name)).expect("scenario");
    let mut text = full.split("[[expect]]").next().expect("text").to_string();
    let dur = text.lines().find(|l| l.starts_with("duration = ")).expect("duration line").to_string();
    text = text.replacen(&dur, &format!("duration = {seconds:?}"), 1);
    for (from, to) in edits {
        assert!(text.contains(from), "{name}: no {from:?} to replace");
        text = text.replacen(from, to, 1);
    }
    let p = dir.join(format!("{name}-{seconds}s.toml"));
    std::fs::write(&p, text).expect("write shortened scenario");
    p
}

/// Starts `orchestrator run SCENARIO --out OUT --speed SPEED` in the background and waits until
/// the plant reports its agents ready.
pub fn start_paced(scenario: &Path, out: &Path, speed: &str) -> Child {
    let child = Command::new(bin_dir().join("orchestrator"))
        .args(["run", scenario.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8"), "--speed", speed])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start orchestrator");
    eventually_in("pids.json", out, Duration::from_secs(60), || out.join("pids.json").exists());
    eventually_in("mission under way", out, Duration::from_secs(60), || {
        std::fs::read_to_string(out.join("plant.jsonl")).map(|s| s.contains("agent_ready")).unwrap_or(false)
    });
    child
}

/// Runs `orchestrator ARGS` to completion, killing it when the watchdog expires (with a
/// `--out` among the arguments, the watchdog's message reports on that run: [`run_report`]).
pub fn orchestrator(args: &[&str], watchdog: Duration) -> Output {
    let child = Command::new(bin_dir().join("orchestrator"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start orchestrator");
    let out = args.iter().position(|a| *a == "--out").and_then(|i| args.get(i + 1)).map(Path::new);
    watch(child, out, watchdog)
}

/// Waits for an `orchestrator run` child writing run directory `out`, killing it (and failing,
/// with a [`run_report`] of the run) after `watchdog`.
pub fn wait_run(child: Child, out: &Path, watchdog: Duration) -> Output {
    watch(child, Some(out), watchdog)
}

fn watch(mut child: Child, run: Option<&Path>, watchdog: Duration) -> Output {
    let start = Instant::now();
    loop {
        if child.try_wait().expect("try_wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if start.elapsed() > watchdog {
            // The report is taken while the run's processes still are where they hang.
            let report = run.map(|r| run_report(r, true)).unwrap_or_default();
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "watchdog: orchestrator still running after {watchdog:?}\nstdout:\n{}\nstderr:\n{}\n{report}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// What a run is doing, for a watchdog's message: the last lines of the plant's and each
/// agent's log and of every stderr log, and for each of its processes still alive (the
/// orchestrator's too) its state, its threads' kernel wait channels and, with `stacks` where
/// gdb is installed, their stacks.
pub fn run_report(out: &Path, stacks: bool) -> String {
    use std::fmt::Write as _;
    let mut r = format!("--- report of run {} ---\n", out.display());
    let tail = |path: &Path, n: usize| -> String {
        match std::fs::read_to_string(path) {
            Ok(t) => {
                let lines: Vec<&str> = t.lines().collect();
                lines[lines.len().saturating_sub(n)..].join("\n")
            }
            Err(e) => format!("({e})"),
        }
    };
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(out).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
    files.sort();
    for f in &files {
        let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let n = match name.as_str() {
            "plant.jsonl" => 25,
            _ if name.ends_with(".stderr.log") => 15,
            _ if name.ends_with(".jsonl") => 4,
            _ => continue,
        };
        let _ = writeln!(r, "== {name} (last {n} lines):\n{}", tail(f, n));
    }
    let mut named: Vec<(String, u32)> = Vec::new();
    if let Some(pid) = RunMeta::read(out).ok().and_then(|m| m.orchestrator_pid) {
        named.push(("orchestrator".into(), pid));
    }
    match Pids::read(out) {
        Ok(p) => {
            named.push(("plant".into(), p.plant));
            named.extend(p.agents.iter().map(|(u, pid)| (format!("agent {u}"), *pid)));
        }
        Err(e) => {
            let _ = writeln!(r, "no pids: {e}");
        }
    }
    let gdb = stacks && Command::new("gdb").arg("--version").output().is_ok_and(|o| o.status.success());
    for (who, pid) in named {
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            let _ = writeln!(r, "== {who} (pid {pid}): gone");
            continue;
        };
        let state = stat.rsplit(')').next().unwrap_or("").split_whitespace().next().unwrap_or("?").to_string();
        let _ = writeln!(r, "== {who} (pid {pid}): state {state}");
        if let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) {
            for t in tasks.flatten() {
                let wchan = std::fs::read_to_string(t.path().join("wchan")).unwrap_or_default();
                let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
                let _ = writeln!(r, "   thread {} {}: wchan {wchan}", t.file_name().to_string_lossy(), comm.trim());
            }
        }
        if gdb && state != "Z" {
            let bt = Command::new("timeout")
                .args(["30", "gdb", "-p", &pid.to_string(), "-batch", "-nx", "-ex", "thread apply all bt 20"])
                .stdin(Stdio::null())
                .output();
            if let Ok(bt) = bt {
                let text = String::from_utf8_lossy(&bt.stdout);
                // Frames only, each cut short (iceoryx2's generic names run to kilobytes).
                let frames: Vec<String> = text
                    .lines()
                    .filter(|l| l.starts_with('#') || l.starts_with("Thread"))
                    .map(|l| l.chars().take(200).collect())
                    .collect();
                let _ = writeln!(r, "{}", frames.join("\n"));
            }
        }
    }
    r
}

/// Runs a mission and asserts it exited 0; returns its stdout.
pub fn run_mission(scenario: &Path, out: &Path, extra: &[&str], watchdog: Duration) -> String {
    let mut args = vec!["run", scenario.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8")];
    args.extend_from_slice(extra);
    let o = orchestrator(&args, watchdog);
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "run failed ({})\nstdout:\n{stdout}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    stdout
}

/// Max of `pos_err` per UAV over [from, until), read from `errors.csv`.
pub fn max_errors(run: &Path, from: f64, until: f64) -> BTreeMap<u16, f64> {
    let rows =
        uav_contract::records::read_errors(&run.join("errors.csv")).expect("errors.csv").expect("errors.csv exists");
    let mut m = BTreeMap::new();
    for r in rows.iter().filter(|r| r.t >= from && r.t < until) {
        let cur = m.entry(r.uav).or_insert(0.0f64);
        *cur = cur.max(r.pos_err);
    }
    m
}

/// All JSON lines of one log, every line parsed (a torn line fails the test).
pub fn log_lines(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l)
                .unwrap_or_else(|e| panic!("{}:{}: torn or invalid line {l:?}: {e}", path.display(), i + 1))
        })
        .collect()
}

/// Events of one kind in an agent's log.
pub fn events(run: &Path, uav: u16, kind: &str) -> Vec<Value> {
    log_lines(&run.join(format!("agent-{uav}.jsonl"))).into_iter().filter(|v| v["event"] == kind).collect()
}

/// The pids of a run.
pub fn pids(run: &Path) -> Vec<i32> {
    Pids::read(run).unwrap_or_else(|e| panic!("{e}")).all().into_iter().map(|p| p as i32).collect()
}

/// Whether a process exists (and is not a zombie).
pub fn alive(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => !s.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'),
        Err(_) => false,
    }
}

/// The run's iceoryx2 prefix (from run.json).
pub fn prefix(run: &Path) -> String {
    RunMeta::read(run).unwrap_or_else(|e| panic!("{e}")).prefix.expect("prefix")
}

/// Files of an iceoryx2 prefix still on the machine.
pub fn prefix_files(prefix: &str) -> Vec<PathBuf> {
    let p = uav_transport::RunPrefix::new(prefix).expect("prefix");
    uav_transport::iceoryx::run_files(&p)
}

/// Waits (bounded) until `cond` holds.
pub fn eventually(what: &str, watchdog: Duration, cond: impl FnMut() -> bool) {
    await_cond(what, None, watchdog, cond)
}

/// Waits (bounded) until `cond` holds, of a run writing run directory `run`: the watchdog's
/// message carries a [`run_report`] of it.
pub fn eventually_in(what: &str, run: &Path, watchdog: Duration, cond: impl FnMut() -> bool) {
    await_cond(what, Some(run), watchdog, cond)
}

fn await_cond(what: &str, run: Option<&Path>, watchdog: Duration, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        if start.elapsed() >= watchdog {
            let report = run.map(|r| run_report(r, true)).unwrap_or_default();
            panic!("watchdog: {what} not reached within {watchdog:?}\n{report}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `trajectory.csv`, through the contract's typed reader (which must accept it).
pub fn trajectory(run: &Path) -> Vec<TrajectoryRow> {
    read_trajectory(&run.join("trajectory.csv")).unwrap_or_else(|e| panic!("{e}")).expect("trajectory.csv")
}

/// One sample time of trajectory.csv: (t, [(uav, px, py)]); uav 0 is the target.
pub type Sample = (f64, Vec<(u16, f64, f64)>);

/// Rows per sample time, from trajectory.csv.
pub fn positions(run: &Path) -> Vec<Sample> {
    trajectory(run)
        .chunk_by(|a, b| a.t == b.t)
        .map(|g| (g[0].t, g.iter().map(|r| (r.uav, r.px, r.py)).collect()))
        .collect()
}

/// The smallest distance between two UAVs at any sample time at or after `from`.
pub fn min_uav_distance(run: &Path, from: f64) -> f64 {
    let mut best = f64::INFINITY;
    for (t, rows) in positions(run) {
        if t < from {
            continue;
        }
        let uavs: Vec<_> = rows.iter().filter(|r| r.0 != 0).collect();
        for (i, a) in uavs.iter().enumerate() {
            for b in &uavs[i + 1..] {
                best = best.min(((a.1 - b.1).powi(2) + (a.2 - b.2).powi(2)).sqrt());
            }
        }
    }
    best
}

/// `orchestrator simulate SCENARIO --out OUT --no-plot`, which must succeed.
pub fn simulate(scenario: &Path, out: &Path, watchdog: Duration) {
    let o = orchestrator(
        &["simulate", scenario.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8"), "--no-plot"],
        watchdog,
    );
    assert!(o.status.success(), "simulate failed\n{}", String::from_utf8_lossy(&o.stderr));
}

/// Asserts that `files` of run directories `a` and `b` hold the same bytes.
pub fn assert_same_bytes(a: &Path, b: &Path, files: &[&str]) {
    for f in files {
        let ra = std::fs::read(a.join(f)).unwrap_or_else(|e| panic!("{}: {e}", a.join(f).display()));
        let rb = std::fs::read(b.join(f)).unwrap_or_else(|e| panic!("{}: {e}", b.join(f).display()));
        assert!(ra == rb, "{f} of {} differs from {}", a.display(), b.display());
    }
}

/// The largest speed change per second of any UAV between two consecutive rows of its
/// trajectory.csv, with the UAV and the time: what its motors and the wind delivered.
pub fn max_acceleration(run: &Path) -> (f64, String, f64) {
    let mut last: BTreeMap<u16, (f64, f64, f64)> = BTreeMap::new();
    let mut worst = (0.0, String::new(), 0.0);
    for r in trajectory(run).iter().filter(|r| r.uav != 0) {
        if let Some((t0, vx0, vy0)) = last.insert(r.uav, (r.t, r.vx, r.vy)) {
            let acc = (r.vx - vx0).hypot(r.vy - vy0) / (r.t - t0);
            if acc > worst.0 {
                worst = (acc, r.uav.to_string(), r.t);
            }
        }
    }
    worst
}
