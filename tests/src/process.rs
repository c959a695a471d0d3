//! Missions as real processes: the built binaries, `orchestrator` commands under a watchdog,
//! a paced run to act on while it flies, and the processes and iceoryx2 files of a run.

use crate::watchdog::{eventually_in, watch};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;
use uav_contract::records::{Pids, RunMeta};

/// The directory of the release binaries (the one holding this test executable's `deps/`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>").to_path_buf();
    for b in ["orchestrator", "plant", "agent"] {
        assert!(
            dir.join(b).exists(),
            "{} is missing: build the binaries first (cargo build --release --workspace --bins --tests)",
            dir.join(b).display()
        );
    }
    dir
}

/// Starts `orchestrator run SCENARIO --out OUT --speed SPEED` in the background and waits until
/// the plant reports its agents ready.
pub fn start_paced(scenario: &Path, out: &Path, speed: &str) -> Child {
    start_paced_with(scenario, out, speed, &[])
}

/// [`start_paced`] with further `orchestrator run` arguments (`--transport zenoh`, ...).
pub fn start_paced_with(scenario: &Path, out: &Path, speed: &str, extra: &[&str]) -> Child {
    let child = Command::new(bin_dir().join("orchestrator"))
        .args(["run", scenario.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8"), "--speed", speed])
        .args(extra)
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
/// `--out` among the arguments, the watchdog's message reports on that run:
/// [`crate::run_report`]).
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
/// with a [`crate::run_report`] of the run) after `watchdog`.
pub fn wait_run(child: Child, out: &Path, watchdog: Duration) -> Output {
    watch(child, Some(out), watchdog)
}

/// Interrupts an `orchestrator run` child (SIGINT, as Ctrl-C does) and waits for it under
/// `watchdog`: it must end as interrupted (exit 130), its plant stopping cleanly.
pub fn interrupt_run(child: Child, out: &Path, watchdog: Duration) -> Output {
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = wait_run(child, out, watchdog);
    assert_eq!(o.status.code(), Some(130), "an interrupted run exits 130\n{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// Runs a mission as processes (`orchestrator run`) and asserts it exited 0; returns its stdout.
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

/// `orchestrator simulate SCENARIO --out OUT --no-plot` (the binary), which must succeed: the
/// reference the processes are held to.
pub fn simulate(scenario: &Path, out: &Path, watchdog: Duration) {
    let o = orchestrator(
        &["simulate", scenario.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8"), "--no-plot"],
        watchdog,
    );
    assert!(o.status.success(), "simulate failed\n{}", String::from_utf8_lossy(&o.stderr));
}

/// The pids of a run, the plant's first.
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

/// The Python of the project's test environment (`scripts/py-env.sh`: the independent
/// implementations of tests/python/requirements.txt, from PyPI), created on first use.
pub fn python_env() -> PathBuf {
    static ENV: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    ENV.get_or_init(|| {
        let o = Command::new(crate::mission::root().join("scripts/py-env.sh"))
            .stderr(Stdio::inherit())
            .output()
            .expect("run scripts/py-env.sh");
        assert!(o.status.success(), "scripts/py-env.sh failed: cannot install the Python test environment");
        PathBuf::from(String::from_utf8_lossy(&o.stdout).trim())
    })
    .clone()
}
