//! Bounded waits: a child process or a condition gets a watchdog, never a timing assertion.
//! A watchdog that fires on a run reports on it ([`run_report`]) while its processes still are
//! where they hang.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use uav_contract::records::{Pids, RunMeta};

/// Waits for `child`; after `watchdog` kills it and fails, with a [`run_report`] of run
/// directory `run` when there is one.
pub fn watch(mut child: Child, run: Option<&Path>, watchdog: Duration) -> Output {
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
