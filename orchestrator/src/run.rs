//! `orchestrator run`: one mission as real processes.
//!
//! A run gets a fresh iceoryx2 prefix and a run directory. The orchestrator spawns the plant
//! and one agent per UAV (each in its own process group, so a terminal's Ctrl-C reaches only
//! the orchestrator, and each with a parent-death signal, so killing the orchestrator takes
//! the children with it), writes `pids.json`, and then only supervises: it starts the mission
//! once the plant reports every agent ready, carries out the scheduled process faults when the
//! plant stops before their tick, tells the plant at once when an agent process dies (so the
//! lockstep does not wait a deadline for it), and at the end, on Ctrl-C or when the plant fails
//! it stops every child and removes every iceoryx2 file of the prefix. A killed agent is a
//! fault, not a failure; an agent that exits with an error, or a plant that dies, fails the run.
//!
//! Runs register their prefix under `/dev/shm/iceoryx2-uav/uav-runs/` (`iceoryx::ROOT`) with the
//! orchestrator's pid, the entry written whole (a run read half-registered would be taken for
//! dead); a later run removes the files of any registered run whose orchestrator is dead
//! (killed with SIGKILL before it could clean up).
//!
//! A `Gone` names the dead process's pid as well as its UAV: an agent repeats `Ready` until
//! its first sample, and the plant may read the last one after the `Gone`; by the pid it
//! knows the message for a dead process's and does not take it for a restart.

use crate::analysis::{analyse, render, Summary};
use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use std::collections::BTreeMap;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::time::{Duration, Instant};
use uav_contract::ids::UavId;
use uav_contract::records::{write_whole, Ending, Pids, RunMeta};
use uav_contract::scenario::{Fault, Scenario};
use uav_contract::wire::orchestrator_to_plant::Control;
use uav_contract::wire::plant_to_orchestrator::Status;
use uav_transport::iceoryx::{self, limits, names, Ipc, MsgPublisher, MsgSubscriber};
use uav_transport::RunPrefix;
use uav_transport::{Clock, TransportKind};

/// How to run a mission.
#[derive(Clone, Debug)]
pub struct RunConfig {
    /// Mission file.
    pub scenario: PathBuf,
    /// Run directory (created; must be empty if it exists).
    pub out: PathBuf,
    /// Pace at X times wall time.
    pub speed: Option<f64>,
    /// Tick deadline of the lockstep.
    pub tick_deadline_ms: u64,
    /// Directory holding the `plant` and `agent` binaries.
    pub bin_dir: PathBuf,
    /// Print the summary table.
    pub print: bool,
    /// What carries the agents' messages.
    pub transport: TransportKind,
    /// With Zenoh: the plant's router endpoint (None: a free port on 127.0.0.1).
    pub zenoh_endpoint: Option<String>,
    /// With Zenoh: whose certificates the processes present, or plain TCP.
    pub zenoh_security: ZenohSecurity,
    /// Start each agent in the network namespace this names (`{id}` is the UAV's id), by
    /// `ip netns exec` (one host per UAV, `scripts/netns-run.sh`).
    pub agent_netns: Option<String>,
    /// Who drives time.
    pub clock: Clock,
    /// How the plant waits for a lockstep hop's answers.
    pub plant_wait: uav_transport::Wait,
    /// Fly every body as a simulated MAVLink vehicle (`--vehicles mavlink`).
    pub vehicles: Option<MavlinkVehicles>,
}

/// Bodies served as simulated PX4-rule MAVLink vehicles, each agent its vehicle's offboard
/// program (docs/VEHICLES.md).
#[derive(Clone, Debug, Default)]
pub struct MavlinkVehicles {
    /// Agent K listens on port BASE + K - 1 (PX4's simulated vehicles: 14540); None: a free
    /// UDP port each.
    pub base_port: Option<u16>,
    /// The address agents listen on (`udpin:HOST:PORT`), 127.0.0.1 by default.
    pub listen: String,
    /// Where vehicle K sends instead of `listen:PORT_K` (a relay, an agent in another
    /// namespace).
    pub peers: BTreeMap<UavId, String>,
    /// The agents' `--vehicle-policy`.
    pub policy: String,
    /// The port of each agent (filled in when the run starts).
    pub ports: Vec<u16>,
}

impl MavlinkVehicles {
    /// Picks the agents' ports for `n` UAVs.
    fn resolve(&mut self, n: usize) -> Result<()> {
        self.ports = match self.base_port {
            Some(b) => (0..n)
                .map(|k| {
                    b.checked_add(k as u16).ok_or_else(|| {
                        crate::error::user(format!("--mavlink-port {b}: UAV {} would be past port 65535", k + 1))
                    })
                })
                .collect::<Result<_>>()?,
            None => {
                // Held together while picking, so no two agents get one port.
                let held: Vec<std::net::UdpSocket> = (0..n)
                    .map(|_| std::net::UdpSocket::bind("127.0.0.1:0"))
                    .collect::<std::io::Result<_>>()
                    .context("cannot find free UDP ports for the vehicle links")?;
                held.iter().map(|s| s.local_addr().map(|a| a.port())).collect::<std::io::Result<_>>()?
            }
        };
        Ok(())
    }

    /// Where the plant's vehicle of `uav` sends.
    fn peer(&self, uav: UavId) -> String {
        self.peers.get(&uav).cloned().unwrap_or_else(|| {
            let host = if self.listen == "0.0.0.0" { "127.0.0.1" } else { &self.listen };
            format!("{host}:{}", self.ports[uav.index()])
        })
    }
}

/// How a run over Zenoh is secured (docs/TRANSPORT.md, the security model).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum ZenohSecurity {
    /// TLS with a CA and certificates the run generates in `RUN_DIR/tls/` (the default).
    #[default]
    Generate,
    /// TLS with the credentials in this directory (`orchestrator certs` lays one out:
    /// `ca.pem`, `plant.pem` and `plant.key`, `uav-K.pem` and `uav-K.key`).
    Given(PathBuf),
    /// Plain TCP, no authentication and no access control (`--zenoh-insecure`).
    Insecure,
}

/// The run's credentials: generated into `RUN_DIR/tls/` when asked (then `Given` that
/// directory); a user's were checked before the run directory was made.
fn zenoh_credentials(cfg: &RunConfig, n: usize, endpoint: &str) -> Result<ZenohSecurity> {
    match &cfg.zenoh_security {
        ZenohSecurity::Generate => {
            let d = cfg.out.join("tls");
            let host = endpoint_host(endpoint)
                .ok_or_else(|| crate::error::user(format!("zenoh endpoint {endpoint}: expected tls/HOST:PORT")))?;
            uav_transport::zenoh::tls::generate(&d, n, &[host], 30)
                .with_context(|| "cannot generate the run's credentials")?;
            Ok(ZenohSecurity::Given(d))
        }
        other => Ok(other.clone()),
    }
}

/// Checks the files of the plant and of UAVs `1..=n` in credentials directory `dir`.
fn check_credentials(dir: &Path, n: usize) -> Result<()> {
    use uav_transport::zenoh::{Layout, Role};
    let roles = std::iter::once(Role::Plant).chain(UavId::all(n).map(Role::Uav));
    for role in roles {
        Layout::files(dir, role).check(role).map_err(|e| crate::error::user(e.to_string()))?;
    }
    Ok(())
}

/// The host of `tls/HOST:PORT` (or `tcp/`), brackets of an IPv6 address removed.
fn endpoint_host(endpoint: &str) -> Option<String> {
    let (_, addr) = endpoint.split_once('/')?;
    let (host, port) = addr.rsplit_once(':')?;
    port.parse::<u16>().ok()?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    (!host.is_empty()).then(|| host.to_string())
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    SIGNAL.store(sig, Ordering::SeqCst);
    INTERRUPTED.store(true, Ordering::SeqCst);
}

fn signal_name() -> String {
    match SIGNAL.load(Ordering::SeqCst) {
        libc::SIGINT => "SIGINT".into(),
        libc::SIGTERM => "SIGTERM".into(),
        libc::SIGHUP => "SIGHUP".into(),
        n => format!("signal {n}"),
    }
}

fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGHUP, on_signal as *const () as libc::sighandler_t);
    }
}

/// Where the binaries are: `UAV_BIN_DIR`, else beside this executable.
pub fn default_bin_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("UAV_BIN_DIR") {
        return PathBuf::from(d);
    }
    std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."))
}

/// Creates the run directory; refuses one that already holds files (nothing is overwritten).
pub fn prepare_run_dir(dir: &Path) -> Result<()> {
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))?;
        if entries.next().is_some() {
            return Err(crate::error::user(format!(
                "run directory {} is not empty: choose another --out or remove it",
                dir.display()
            )));
        }
    }
    create_private_dir(dir)
}

fn registry() -> PathBuf {
    Path::new(iceoryx::ROOT).join("uav-runs")
}

fn pid_alive(pid: i32) -> bool {
    // SAFETY: kill with signal 0 only checks for existence.
    unsafe { libc::kill(pid, 0) == 0 || *libc::__errno_location() == libc::EPERM }
}

/// Registers run `prefix` as this orchestrator's: `registry()/PREFIX` holding its pid. The
/// entry appears whole or not at all ([`write_whole`]): written in place, another run's
/// [`clean_stale_runs`] could read it empty in the instant between its creation and its write,
/// take the run for dead and delete its iceoryx2 files under it. Deleting a run's files just
/// after its start gives what an earlier CI flake looked like: a plant whose `Created` never
/// reached its orchestrator.
fn register(prefix: &RunPrefix) -> Result<PathBuf> {
    let dir = registry();
    create_private_dir(&dir)?;
    let reg = dir.join(prefix.as_str());
    write_whole(&reg, std::process::id().to_string().as_bytes())
        .with_context(|| format!("cannot register the run in {}", reg.display()))?;
    Ok(reg)
}

/// Removes the iceoryx2 files of registered runs whose orchestrator is gone.
pub fn clean_stale_runs() -> usize {
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir(registry()) else { return 0 };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with('.') {
            // A registration being written (`.PREFIX.tmp-PID`): its run's, unless that
            // orchestrator died between the write and the rename.
            let writer = name.rsplit("tmp-").next().and_then(|p| p.parse::<i32>().ok());
            if !writer.is_some_and(pid_alive) {
                let _ = std::fs::remove_file(e.path());
            }
            continue;
        }
        let pid: Option<i32> = std::fs::read_to_string(e.path()).ok().and_then(|s| s.trim().parse().ok());
        if pid.is_some_and(pid_alive) {
            continue;
        }
        if let Ok(prefix) = RunPrefix::new(&name) {
            removed += iceoryx::remove_run_files(&prefix);
        }
        let _ = std::fs::remove_file(e.path());
    }
    removed
}

/// Starts UAV `uav`'s agent (in its network namespace when the run has them).
fn spawn_agent(cfg: &RunConfig, prefix: &RunPrefix, uav: UavId, rejoin: bool, log: &Path) -> Result<Child> {
    let agent = cfg.bin_dir.join("agent");
    let args = agent_args(cfg, prefix, uav, rejoin);
    match &cfg.agent_netns {
        None => spawn(&agent, &args, log),
        Some(t) => {
            // `ip netns exec` enters the namespace and execs the agent: the same pid, so
            // pids.json, kill and spawn see the agent itself.
            let mut wrapped = vec!["netns".into(), "exec".into(), t.replace("{id}", &uav.to_string())];
            wrapped.push(agent.display().to_string());
            wrapped.extend(args);
            spawn(Path::new("ip"), &wrapped, log)
        }
    }
}

fn spawn(bin: &Path, args: &[String], log: &Path) -> Result<Child> {
    let err = std::fs::File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
    let mut cmd = Command::new(bin);
    cmd.args(args).stdin(Stdio::null()).stdout(err.try_clone()?).stderr(err);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::setpgid(0, 0);
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            Ok(())
        });
    }
    cmd.spawn().with_context(|| {
        format!("cannot start {} (build the workspace binaries first: cargo build --release)", bin.display())
    })
}

struct Children {
    plant: Child,
    agents: BTreeMap<UavId, Child>,
    exited: BTreeMap<UavId, String>,
    /// Agents stopped by a Freeze fault, with when to resume them.
    frozen: Vec<(UavId, Instant)>,
}

impl Children {
    /// Resumes the frozen agents whose time has come (all of them with `all`).
    fn thaw(&mut self, all: bool) {
        let now = Instant::now();
        let (due, keep): (Vec<_>, Vec<_>) = self.frozen.drain(..).partition(|(_, at)| all || *at <= now);
        self.frozen = keep;
        for (uav, _) in due {
            if let Some(c) = self.agents.get(&uav) {
                // SAFETY: plain kill(2) of our own child.
                unsafe { libc::kill(c.id() as i32, libc::SIGCONT) };
            }
        }
    }
}

impl Children {
    fn kill_all(&mut self) {
        self.thaw(true);
        for c in self.agents.values_mut().chain(std::iter::once(&mut self.plant)) {
            let _ = c.kill();
        }
        for c in self.agents.values_mut().chain(std::iter::once(&mut self.plant)) {
            let _ = c.wait();
        }
    }

    fn write_pids(&self, dir: &Path) -> Result<()> {
        let pids = Pids { plant: self.plant.id(), agents: self.agents.iter().map(|(k, c)| (*k, c.id())).collect() };
        pids.write(dir).with_context(|| format!("cannot write {}", dir.join("pids.json").display()))
    }
}

struct Ctl {
    status: MsgSubscriber,
    status_listener: Listener<Ipc>,
    control: MsgPublisher,
    control_event: Notifier<Ipc>,
    waitset: WaitSet<Ipc>,
}

impl Ctl {
    fn send(&mut self, c: &Control) -> Result<()> {
        self.control.send(c)?;
        self.control_event.notify().map_err(|e| anyhow!("control notify: {e:?}"))?;
        Ok(())
    }

    fn wait(&self, timeout: Duration) -> Result<()> {
        let guard = self.waitset.attach_notification(&self.status_listener).map_err(|e| anyhow!("attach: {e:?}"))?;
        let mut fired = false;
        // An interrupted wait (EINTR from Ctrl-C) is not an error: the caller checks the flag.
        let _ = self.waitset.wait_and_process_once_with_timeout(
            |a| {
                fired |= a.has_event_from(&guard);
                CallbackProgression::Continue
            },
            timeout,
        );
        if fired {
            let _ = self.status_listener.try_wait(|_| {});
        }
        Ok(())
    }
}

/// The arguments every child takes: the mission, the prefix, the run directory, the transport.
fn common_args(cfg: &RunConfig, prefix: &RunPrefix) -> Vec<String> {
    let mut a = vec![
        "--scenario".into(),
        cfg.scenario.display().to_string(),
        "--prefix".into(),
        prefix.to_string(),
        "--run-dir".into(),
        cfg.out.display().to_string(),
    ];
    if cfg.clock == Clock::Wall {
        a.extend(["--clock".into(), "wall".into()]);
    }
    if cfg.transport == TransportKind::Zenoh {
        a.extend(["--transport".into(), "zenoh".into()]);
        if let Some(e) = &cfg.zenoh_endpoint {
            a.extend(["--zenoh-endpoint".into(), e.clone()]);
        }
        if cfg.zenoh_security == ZenohSecurity::Insecure {
            a.push("--zenoh-insecure".into());
        }
    }
    a
}

/// The TLS arguments of the process of `role` (none over iceoryx2 or plain TCP).
fn tls_args(cfg: &RunConfig, role: uav_transport::zenoh::Role) -> Vec<String> {
    let ZenohSecurity::Given(dir) = &cfg.zenoh_security else { return Vec::new() };
    if cfg.transport != TransportKind::Zenoh {
        return Vec::new();
    }
    let f = uav_transport::zenoh::Layout::files(dir, role);
    vec![
        "--zenoh-ca".into(),
        f.ca.display().to_string(),
        "--zenoh-cert".into(),
        f.cert.display().to_string(),
        "--zenoh-key".into(),
        f.key.display().to_string(),
    ]
}

/// A TCP port on 127.0.0.1 free now (the OS's pick), for a run's Zenoh router.
fn free_local_endpoint(scheme: &str) -> Result<String> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").context("cannot find a free TCP port for Zenoh")?;
    Ok(format!("{scheme}/127.0.0.1:{}", l.local_addr()?.port()))
}

fn agent_args(cfg: &RunConfig, prefix: &RunPrefix, uav: UavId, rejoin: bool) -> Vec<String> {
    let mut a = vec!["--id".into(), uav.to_string()];
    a.extend(common_args(cfg, prefix));
    a.extend(tls_args(cfg, uav_transport::zenoh::Role::Uav(uav)));
    if rejoin {
        a.push("--rejoin".into());
    }
    if let Some(v) = &cfg.vehicles {
        a.extend([
            "--vehicle".into(),
            format!("udpin:{}:{}", v.listen, v.ports[uav.index()]),
            "--vehicle-policy".into(),
            v.policy.clone(),
            // The plant's simulated vehicles stamp their positions with the world's time.
            "--vehicle-clock".into(),
            "world".into(),
        ]);
    }
    a
}

/// What a run ended with: how, and the summary of what it reached.
#[derive(Debug)]
pub struct RunOutcome {
    /// How it ended.
    pub ending: Ending,
    /// The analysis of what ran (None when not even the trajectory's header was written).
    pub summary: Option<Summary>,
}

/// Creates a run directory readable by its owner only.
fn create_private_dir(dir: &Path) -> Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create run directory {}", dir.display()))?;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
        .with_context(|| format!("cannot restrict {} to its owner", dir.display()))
}

/// Runs a mission; returns how it ended and the summary of what ran. Errors are failures of the
/// runtime itself (a binary missing, iceoryx2 refusing); a crashed plant, a failed agent or an
/// interruption is an [`Ending`], with a summary of what the run reached.
pub fn run(cfg: RunConfig) -> Result<RunOutcome> {
    let s = Scenario::load(&cfg.scenario)?;
    if let (None, Some(why)) = (&cfg.vehicles, s.needs_vehicles()) {
        return Err(crate::error::user(why));
    }
    if let (TransportKind::Zenoh, ZenohSecurity::Given(d)) = (cfg.transport, &cfg.zenoh_security) {
        // A bad file of the user's is named before anything of the run exists.
        check_credentials(d, s.n())?;
    }
    prepare_run_dir(&cfg.out)?;
    let scheme = if cfg.zenoh_security == ZenohSecurity::Insecure { "tcp" } else { "tls" };
    let zenoh_endpoint = match (cfg.transport, &cfg.zenoh_endpoint) {
        (TransportKind::Zenoh, None) => Some(free_local_endpoint(scheme)?),
        (TransportKind::Zenoh, Some(e)) if !e.starts_with(&format!("{scheme}/")) => {
            return Err(crate::error::user(if scheme == "tls" {
                format!(
                    "--zenoh-endpoint {e}: a run over Zenoh is secured with TLS (tls/ADDR:PORT); plain tcp/ \
                     only with --zenoh-insecure"
                )
            } else {
                format!("--zenoh-endpoint {e}: --zenoh-insecure flies over plain TCP (tcp/ADDR:PORT)")
            }))
        }
        (_, e) => e.clone(),
    };
    let cfg = RunConfig { out: cfg.out.canonicalize()?, scenario: cfg.scenario.canonicalize()?, zenoh_endpoint, ..cfg };
    let zenoh_security = match (&cfg.transport, &cfg.zenoh_endpoint) {
        (TransportKind::Zenoh, Some(e)) => zenoh_credentials(&cfg, s.n(), e)?,
        _ => cfg.zenoh_security.clone(),
    };
    let mut cfg = RunConfig { zenoh_security, ..cfg };
    if let Some(v) = cfg.vehicles.as_mut() {
        v.resolve(s.n())?;
    }
    install_signal_handlers();
    // Everything the run creates (logs, CSVs, iceoryx2 files of every child) is its owner's only.
    // SAFETY: umask(2) cannot fail.
    unsafe { libc::umask(0o077) };
    clean_stale_runs();
    let prefix = RunPrefix::unique();
    let reg = register(&prefix)?;
    let mut meta = RunMeta {
        scenario: cfg.scenario.clone(),
        mode: "run".into(),
        prefix: Some(prefix.to_string()),
        orchestrator_pid: Some(std::process::id()),
        bin_dir: Some(cfg.bin_dir.clone()),
        speed: cfg.speed,
        zenoh_endpoint: cfg.zenoh_endpoint.clone().filter(|_| cfg.transport == TransportKind::Zenoh),
        ended: None,
    };
    meta.write(&cfg.out)?;
    let result = supervise(&cfg, &s, &prefix);
    iceoryx::remove_run_files(&prefix);
    let _ = std::fs::remove_file(&reg);
    let left = iceoryx::run_files(&prefix);
    let (ending, wall_s) = result?;
    if !left.is_empty() {
        bail!("iceoryx2 files of the run are left behind: {left:?}");
    }
    meta.ended = Some(ending.clone());
    meta.write(&cfg.out)?;
    let summary = match analyse(&s, &cfg.out) {
        Ok(summary) => Some(summary),
        Err(e) if !ending.completed() => {
            eprintln!("no summary of the run: {e:#}");
            None
        }
        Err(e) => return Err(e),
    };
    if cfg.print {
        if let Some(summary) = &summary {
            print!("{}", render(summary));
        }
        let ticks = summary.as_ref().map_or(0.0, |m| m.simulated_s / s.dt);
        println!(
            "run {ending}; wall time {wall_s:.2} s ({:.1}k plant ticks/s); run directory {}",
            ticks / wall_s.max(1e-9) / 1000.0,
            cfg.out.display()
        );
    }
    Ok(RunOutcome { ending, summary })
}

/// The plant's `--wait` value.
fn plant_wait_arg(w: uav_transport::Wait) -> &'static str {
    match w {
        uav_transport::Wait::Poll => "poll",
        uav_transport::Wait::Block => "block",
    }
}

fn supervise(cfg: &RunConfig, s: &Scenario, prefix: &RunPrefix) -> Result<(Ending, f64)> {
    let node = iceoryx::node(prefix, "orchestrator")?;
    let mut ctl = Ctl {
        status: iceoryx::subscriber(&node, names::STATUS, limits::CONTROL)?,
        status_listener: iceoryx::listener(&node, names::STATUS_EVENT)?,
        control: iceoryx::publisher(&node, names::CONTROL, limits::CONTROL)?,
        control_event: iceoryx::notifier(&node, names::CONTROL_EVENT)?,
        waitset: iceoryx::waitset()?,
    };
    let mut plant_args = common_args(cfg, prefix);
    plant_args.extend(tls_args(cfg, uav_transport::zenoh::Role::Plant));
    plant_args.extend(["--tick-deadline-ms".into(), cfg.tick_deadline_ms.to_string()]);
    plant_args.extend(["--wait".into(), plant_wait_arg(cfg.plant_wait).into()]);
    if let Some(x) = cfg.speed {
        plant_args.push("--speed".into());
        plant_args.push(x.to_string());
    }
    if let Some(v) = &cfg.vehicles {
        for k in 0..s.n() {
            plant_args.extend(["--vehicle-peer".into(), v.peer(UavId::from_index(k))]);
        }
    }
    let plant = spawn(&cfg.bin_dir.join("plant"), &plant_args, &cfg.out.join("plant.stderr.log"))?;
    let mut ch = Children { plant, agents: BTreeMap::new(), exited: BTreeMap::new(), frozen: Vec::new() };
    if let Err(e) = wait_created(cfg, &ctl, &mut ch) {
        ch.kill_all();
        return Err(e);
    }
    for uav in UavId::all(s.n()) {
        match spawn_agent(cfg, prefix, uav, false, &cfg.out.join(format!("agent-{uav}.stderr.log"))) {
            Ok(c) => {
                ch.agents.insert(uav, c);
            }
            Err(e) => {
                ch.kill_all();
                return Err(e);
            }
        }
    }
    ch.write_pids(&cfg.out)?;
    std::fs::create_dir_all(requests_dir(&cfg.out))?;
    let r = supervise_loop(cfg, s, prefix, &mut ctl, &mut ch);
    match &r {
        Err(_) => {
            let _ = ctl.send(&Control::Stop);
        }
        Ok((ending, _)) if !ending.completed() => {
            // Let a live plant end the mission cleanly: trajectory flushed, `finished` logged.
            let _ = ctl.send(&Control::Stop);
            await_plant_end(&ctl, &mut ch, Duration::from_secs(10));
        }
        Ok(_) => {}
    }
    // Let the children end on their own (they got the end sample), then make sure.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(5) {
        let plant_done = ch.plant.try_wait().ok().flatten().is_some();
        let agents_done = ch.agents.values_mut().all(|c| c.try_wait().ok().flatten().is_some());
        if plant_done && agents_done {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    ch.kill_all();
    drop(ctl);
    drop(node);
    r
}

/// Waits until the plant has created every service of the run.
fn wait_created(cfg: &RunConfig, ctl: &Ctl, ch: &mut Children) -> Result<()> {
    let t0 = Instant::now();
    loop {
        while let Some(m) = ctl.status.next::<Status>()? {
            match m {
                Status::Created => return Ok(()),
                Status::Aborted { reason } => bail!("the plant aborted: {reason}"),
                _ => {}
            }
        }
        if let Some(st) = ch.plant.try_wait()? {
            bail!("the plant exited ({st}) while starting; see {}", cfg.out.join("plant.stderr.log").display());
        }
        if INTERRUPTED.load(Ordering::SeqCst) {
            bail!("interrupted");
        }
        if t0.elapsed() > Duration::from_secs(60) {
            bail!("the plant did not create the run's services within 60 s");
        }
        ctl.wait(Duration::from_millis(20))?;
    }
}

/// Waits (bounded) until a stopped plant reported `Finished` or exited.
fn await_plant_end(ctl: &Ctl, ch: &mut Children, limit: Duration) {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if ch.plant.try_wait().ok().flatten().is_some() {
            return;
        }
        while let Ok(Some(m)) = ctl.status.next::<Status>() {
            if matches!(m, Status::Finished { .. } | Status::Aborted { .. }) {
                return;
            }
        }
        let _ = ctl.wait(Duration::from_millis(20));
    }
}

fn supervise_loop(
    cfg: &RunConfig,
    s: &Scenario,
    prefix: &RunPrefix,
    ctl: &mut Ctl,
    ch: &mut Children,
) -> Result<(Ending, f64)> {
    let faults = s.all_faults();
    let mut started: Option<Instant> = None;
    let wall = |started: &Option<Instant>| started.map(|t| t.elapsed().as_secs_f64()).unwrap_or(0.0);
    let mut progress = crate::status::Progress::new(&cfg.out, s);
    loop {
        progress.tick();
        if INTERRUPTED.load(Ordering::SeqCst) {
            return Ok((Ending::Interrupted { signal: signal_name() }, wall(&started)));
        }
        if let Some(st) = ch.plant.try_wait()? {
            // The plant may exit right after Finished: read what it said first.
            while let Some(m) = ctl.status.next::<Status>()? {
                if let Status::Finished { .. } = m {
                    return Ok((Ending::Completed, wall(&started)));
                }
                if let Status::Aborted { reason } = m {
                    return Ok((Ending::Aborted { reason }, wall(&started)));
                }
            }
            eprintln!(
                "error: the plant (pid {}) exited ({st}) before the mission ended; see {}",
                ch.plant.id(),
                cfg.out.join("plant.stderr.log").display()
            );
            return Ok((Ending::PlantDied { pid: ch.plant.id(), status: st.to_string() }, wall(&started)));
        }
        let uavs: Vec<UavId> = ch.agents.keys().copied().collect();
        for uav in uavs {
            if ch.exited.contains_key(&uav) {
                continue;
            }
            let Some(c) = ch.agents.get_mut(&uav) else { continue };
            if let Some(st) = c.try_wait()? {
                ch.exited.insert(uav, st.to_string());
                // Exit status 3: the agent's vehicle failed it before it could fly (docs/VEHICLES.md);
                // it left the mission, as a killed one does.
                if st.signal().is_some() || st.code() == Some(uav_contract::records::EXIT_VEHICLE_FAILED) {
                    ctl.send(&Control::Gone { uav, pid: c.id() })?;
                } else if !st.success() {
                    eprintln!(
                        "error: agent {uav} failed ({st}); see {}",
                        cfg.out.join(format!("agent-{uav}.stderr.log")).display()
                    );
                    return Ok((Ending::AgentFailed { uav, status: st.to_string() }, wall(&started)));
                }
            }
        }
        while let Some(m) = ctl.status.next::<Status>()? {
            match m {
                Status::Created => {}
                Status::Ready => {
                    started = Some(Instant::now());
                    progress.started();
                    ctl.send(&Control::Start)?;
                }
                Status::FaultDue { index, .. } => {
                    let f = faults.get(index).ok_or_else(|| anyhow!("the plant named unknown fault {index}"))?;
                    let (down, up) = carry_out(cfg, prefix, ch, f)?;
                    ctl.send(&Control::FaultDone { index, down, up })?;
                }
                Status::Finished { .. } => return Ok((Ending::Completed, wall(&started))),
                Status::Aborted { reason } => return Ok((Ending::Aborted { reason }, wall(&started))),
            }
        }
        serve_requests(cfg, prefix, ch)?;
        ch.thaw(false);
        ctl.wait(Duration::from_millis(if ch.frozen.is_empty() { 20 } else { 5 }))?;
    }
}

/// Where `orchestrator spawn` leaves its requests for the running orchestrator.
pub fn requests_dir(run: &Path) -> PathBuf {
    run.join("requests")
}

/// Starts agents that `orchestrator spawn` asked for (`requests/spawn-K`), as rejoins; a
/// request for a UAV whose process still runs is refused in `requests/spawn-K.refused`.
fn serve_requests(cfg: &RunConfig, prefix: &RunPrefix, ch: &mut Children) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(requests_dir(&cfg.out)) else { return Ok(()) };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let Some(uav) = name.strip_prefix("spawn-").and_then(|u| u.parse::<UavId>().ok()) else { continue };
        let alive = ch.agents.get_mut(&uav).map(|c| c.try_wait().ok().flatten().is_none()).unwrap_or(false);
        if alive || !ch.agents.contains_key(&uav) {
            let why =
                if alive { format!("UAV {uav} is still running") } else { format!("UAV {uav} is not in the mission") };
            std::fs::write(e.path().with_extension("refused"), why)?;
        } else {
            let log = cfg.out.join(format!("agent-{uav}.rejoin.stderr.log"));
            let child = spawn_agent(cfg, prefix, uav, true, &log)?;
            ch.agents.insert(uav, child);
            ch.exited.remove(&uav);
            ch.write_pids(&cfg.out)?;
        }
        let _ = std::fs::remove_file(e.path());
    }
    Ok(())
}

fn carry_out(cfg: &RunConfig, prefix: &RunPrefix, ch: &mut Children, f: &Fault) -> Result<(Vec<UavId>, Vec<UavId>)> {
    match *f {
        Fault::Kill { uav, .. } => {
            if let Some(c) = ch.agents.get_mut(&uav) {
                let _ = c.kill();
                let st = c.wait()?;
                ch.exited.insert(uav, st.to_string());
            }
            Ok((vec![uav], vec![]))
        }
        Fault::Freeze { uav, seconds, .. } => {
            if let Some(c) = ch.agents.get_mut(&uav) {
                if c.try_wait()?.is_none() {
                    // SAFETY: plain kill(2) of our own child.
                    unsafe { libc::kill(c.id() as i32, libc::SIGSTOP) };
                    ch.frozen.push((uav, Instant::now() + Duration::from_secs_f64(seconds)));
                }
            }
            Ok((vec![], vec![]))
        }
        Fault::Rejoin { uav, .. } => {
            if let Some(c) = ch.agents.get_mut(&uav) {
                if c.try_wait()?.is_none() {
                    return Ok((vec![], vec![])); // still alive: nothing to rejoin
                }
            }
            let child = spawn_agent(cfg, prefix, uav, true, &cfg.out.join(format!("agent-{uav}.rejoin.stderr.log")))?;
            ch.agents.insert(uav, child);
            ch.exited.remove(&uav);
            ch.write_pids(&cfg.out)?;
            Ok((vec![], vec![uav]))
        }
        _ => Ok((vec![], vec![])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pid no process has: a child that was started and reaped.
    fn dead_pid() -> u32 {
        let mut c = Command::new("true").spawn().expect("spawn true");
        c.wait().expect("wait");
        c.id()
    }

    /// A file of `prefix` where iceoryx2 keeps its files, as a run's would be.
    fn prefix_file(prefix: &RunPrefix) -> PathBuf {
        let f = Path::new("/dev/shm").join(format!("{}test_file", prefix.as_str()));
        std::fs::write(&f, b"x").expect("write a file of the prefix");
        f
    }

    #[test]
    fn a_registered_run_is_kept_and_a_dead_one_is_cleaned_up() {
        // This process's registration: whole, and nothing left beside it.
        let live = RunPrefix::unique();
        let live_file = prefix_file(&live);
        let reg = register(&live).expect("register");
        assert_eq!(std::fs::read_to_string(&reg).expect("entry"), std::process::id().to_string());
        let leftovers: Vec<String> = std::fs::read_dir(registry())
            .expect("registry")
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(&format!(".{}", live.as_str())))
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
        // A run whose orchestrator is dead.
        let dead = RunPrefix::unique();
        let dead_file = prefix_file(&dead);
        std::fs::write(registry().join(dead.as_str()), dead_pid().to_string()).expect("dead entry");
        // Registrations being written: this process's (kept), a dead writer's (removed).
        let writing = registry().join(format!(".{}.tmp-{}", RunPrefix::unique().as_str(), std::process::id()));
        let abandoned = registry().join(format!(".{}.tmp-{}", RunPrefix::unique().as_str(), dead_pid()));
        std::fs::write(&writing, "").expect("write");
        std::fs::write(&abandoned, "").expect("write");
        clean_stale_runs();
        assert!(live_file.exists() && reg.exists(), "a live run's files were removed");
        assert!(!dead_file.exists(), "a dead run's file was left");
        assert!(!registry().join(dead.as_str()).exists(), "a dead run's entry was left");
        assert!(writing.exists(), "a registration being written was removed");
        assert!(!abandoned.exists(), "an abandoned registration was left");
        for f in [live_file, reg, writing] {
            let _ = std::fs::remove_file(f);
        }
    }
}
