//! `orchestrator kill` and `spawn`: acting on a running mission from outside, safely.
//!
//! A pid read from `pids.json` is only a number: the process may have ended and the number been
//! reused. Before anything is signalled, the process is pinned with a pidfd (`pidfd_open`), its
//! command line is checked to be this run's agent (`agent --id K ... --prefix P`, with `P` the
//! run's prefix from `run.json`), and the signal is sent through the pidfd, so the check and the
//! kill speak of the same process. A finished run, a dead UAV or a foreign process is refused
//! with a message saying which.

use crate::error::user;
use anyhow::{Context, Result};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::Path;
use uav_contract::ids::UavId;
use uav_contract::records::{Pids, RunMeta};

/// The run's metadata, refusing a run that is over.
fn running(run: &Path) -> Result<RunMeta> {
    let meta = RunMeta::read(run).map_err(user)?;
    if let Some(ended) = &meta.ended {
        return Err(user(format!("the mission in {} is not running (it ended: {ended})", run.display())));
    }
    match meta.orchestrator_pid {
        Some(pid) if process_alive(pid as i32) => Ok(meta),
        Some(pid) => {
            Err(user(format!("the mission in {} is not running (its orchestrator, pid {pid}, is gone)", run.display())))
        }
        None => Err(user(format!("{} is not a run of `orchestrator run` (mode {})", run.display(), meta.mode))),
    }
}

/// Whether process `pid` exists and is not a zombie.
pub(crate) fn process_alive(pid: i32) -> bool {
    pid > 0
        && std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|s| !s.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'))
            .unwrap_or(false)
}

fn pidfd_open(pid: i32) -> std::io::Result<OwnedFd> {
    // SAFETY: a plain syscall; the returned descriptor is owned below.
    let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid, 0) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: fd is a fresh descriptor this process owns.
    Ok(unsafe { OwnedFd::from_raw_fd(fd as i32) })
}

fn cmdline(pid: i32) -> Vec<String> {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|b| b.split(|c| *c == 0).filter(|a| !a.is_empty()).map(|a| String::from_utf8_lossy(a).into()).collect())
        .unwrap_or_default()
}

/// Whether `args` is the command line of UAV `uav`'s agent of the run with `prefix`.
pub fn is_agent_of(args: &[String], uav: UavId, prefix: &str) -> bool {
    let after = |flag: &str| args.windows(2).find(|w| w[0] == flag).map(|w| w[1].as_str());
    let exe = args.first().map(|a| Path::new(a).file_name().is_some_and(|n| n == "agent")).unwrap_or(false);
    exe && after("--id") == Some(&uav.to_string()) && after("--prefix") == Some(prefix)
}

/// Sends SIGKILL to UAV `uav` of the mission running in `run`; returns its pid.
pub fn kill(run: &Path, uav: UavId) -> Result<i32> {
    let meta = running(run)?;
    let prefix = meta.prefix.clone().unwrap_or_default();
    let path = run.join("pids.json");
    let pids = Pids::read(run).map_err(|e| user(e.to_string()))?;
    let pid = *pids.agents.get(&uav).ok_or_else(|| user(format!("UAV {uav} is not in {}", path.display())))?;
    if pid == 0 || pid > i32::MAX as u32 {
        return Err(user(format!("{}: pid {pid} of UAV {uav} is not a process id", path.display())));
    }
    let pid = pid as i32;
    let fd = match pidfd_open(pid) {
        Ok(fd) => fd,
        Err(e) if e.raw_os_error() == Some(libc::ESRCH) => {
            return Err(user(format!("UAV {uav} (pid {pid}) is already dead")));
        }
        Err(e) => return Err(e).with_context(|| format!("cannot open pid {pid}")),
    };
    if !process_alive(pid) {
        return Err(user(format!("UAV {uav} (pid {pid}) is already dead")));
    }
    if !is_agent_of(&cmdline(pid), uav, &prefix) {
        return Err(user(format!(
            "pid {pid} is not UAV {uav}'s agent of this run (its command line does not match): nothing was signalled"
        )));
    }
    // SAFETY: a plain syscall on a pidfd this process owns.
    let r =
        unsafe { libc::syscall(libc::SYS_pidfd_send_signal, fd.as_raw_fd(), libc::SIGKILL, std::ptr::null::<u8>(), 0) };
    if r != 0 {
        let e = std::io::Error::last_os_error();
        if e.raw_os_error() == Some(libc::ESRCH) {
            return Err(user(format!("UAV {uav} (pid {pid}) is already dead")));
        }
        return Err(e).with_context(|| format!("cannot kill UAV {uav} (pid {pid})"));
    }
    Ok(pid)
}

/// Asks the orchestrator running `run` to start UAV `uav` again; waits (bounded) for its answer.
pub fn spawn(run: &Path, uav: UavId) -> Result<()> {
    running(run)?;
    let dir = crate::run::requests_dir(run);
    if !dir.is_dir() {
        return Err(user(format!("{} is not a running mission (no requests/ directory)", run.display())));
    }
    let req = dir.join(format!("spawn-{uav}"));
    std::fs::write(&req, "").with_context(|| format!("cannot write {}", req.display()))?;
    let t0 = std::time::Instant::now();
    while req.exists() {
        if t0.elapsed() > std::time::Duration::from_secs(10) || running(run).is_err() {
            let _ = std::fs::remove_file(&req);
            return Err(user(format!(
                "the orchestrator of {} did not take the request (is the mission still running?)",
                run.display()
            )));
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let refused = req.with_extension("refused");
    if let Ok(why) = std::fs::read_to_string(&refused) {
        let _ = std::fs::remove_file(&refused);
        return Err(user(format!("spawn refused: {why}")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn only_the_runs_own_agent_matches() {
        let id = UavId::lit(3);
        let good =
            args(&["/x/target/release/agent", "--id", "3", "--scenario", "f", "--prefix", "uavab_", "--run-dir", "d"]);
        assert!(is_agent_of(&good, id, "uavab_"));
        assert!(!is_agent_of(&good, UavId::lit(4), "uavab_"), "another UAV");
        assert!(!is_agent_of(&good, id, "uavcd_"), "another run");
        assert!(
            !is_agent_of(&args(&["/usr/bin/sleep", "--id", "3", "--prefix", "uavab_"]), id, "uavab_"),
            "not an agent"
        );
        assert!(!is_agent_of(&[], id, "uavab_"));
    }
}
