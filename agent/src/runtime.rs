//! The agent process: the brain wired to its transport ([`AgentLink`]: iceoryx2 by default).
//!
//! Channels: this UAV's samples (from the plant), its answers (to the plant), its share (to
//! whoever is in radio contact), and one share channel per *current* radio neighbour. When the
//! plant's sample shows the neighbour set changed, channels of lost neighbours are closed and
//! new ones opened, so a share of a UAV out of radio contact cannot be received at all.
//!
//! Per tick the agent blocks until the plant wakes it (no busy-spinning), takes
//! the newest sample, reads its neighbours' shares into the [`Inbox`], which delivers those
//! the lockstep's rule says this tick hears, steps the brain, publishes share then command,
//! and notifies the plant. Without radio latency (`delay_ticks = 0`) a tick has two hops: the
//! first sample asks only for this tick's share (answered `Shared`), the second for the
//! command, by which time every neighbour's share of this tick is in. Over iceoryx2 it waits on
//! its wake listener's socket alone (`ipc::wait_notified`: one `ppoll`, no wait set) and
//! consumes exactly the notification that woke it; when it times out and a sample is already
//! there (a lost wake-up), it re-arms its listener and goes on.
//!
//! Receiving allocates nothing once the lists have their size: the sample is decoded into a
//! kept one, each neighbour's share into an `Arc` of a [`SharePool`] nobody holds any more
//! (`uav_contract::wire::decode_into`), and the published share and the logged events go back
//! to the brain. What such a process still allocates per tick is iceoryx2's own (a loaned
//! sample's shared state), counted with `UAV_ALLOC_REPORT` set
//! ([`uav_contract::alloc_count`]).

use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use uav_brain::brain::Brain;
use uav_contract::alloc_count;
use uav_contract::ids::UavId;
use uav_contract::jsonl::JsonlLog;
use uav_contract::lockstep::Inbox;
use uav_contract::records::write_agent_events;
use uav_contract::records::AgentEvent;
use uav_contract::scenario::Scenario;
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_contract::wire::plant_to_agent::{Hop, Sample};
use uav_transport::iceoryx::limits;
use uav_transport::iceoryx::IoxAgent;
use uav_transport::zenoh::{ZenohAgent, ZenohLink};
use uav_transport::RunPrefix;
use uav_transport::{AgentLink, Clock, SharePool, TransportKind};
use uav_vehicle::client::Offboard;
use uav_vehicle::link::VehicleLink;

/// How an agent runs.
#[derive(Clone, Debug)]
pub struct AgentConfig {
    /// This UAV's id.
    pub id: UavId,
    /// Mission file; only its briefing part is used.
    pub scenario: PathBuf,
    /// The run's iceoryx2 prefix.
    pub prefix: RunPrefix,
    /// Run directory.
    pub run_dir: PathBuf,
    /// Started again after leaving (new incarnation).
    pub rejoin: bool,
    /// What carries its messages.
    pub transport: TransportKind,
    /// The plant's Zenoh router and this agent's credentials (with `TransportKind::Zenoh`).
    pub zenoh: Option<ZenohLink>,
    /// Who drives time.
    pub clock: Clock,
    /// Fly a MAVLink vehicle instead of the plant's body (`--vehicle`).
    pub vehicle: Option<VehicleOptions>,
}

/// The agent's MAVLink vehicle (docs/VEHICLES.md).
#[derive(Clone, Debug)]
pub struct VehicleOptions {
    /// A rust-mavlink address: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`,
    /// `tcpin:HOST:PORT`, `serial:DEVICE:BAUD`.
    pub address: String,
    /// The offboard client's settings (system id, policy, timeouts, local origin).
    pub client: uav_vehicle::client::Config,
    /// Setpoints re-sent per second.
    pub rate_hz: f64,
    /// Whose clock the vehicle's `time_boot_ms` counts.
    pub clock: VehicleClock,
}

/// Whose clock a vehicle stamps its positions (`time_boot_ms`) with, which says how a step
/// finds the position of its sample's instant.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum VehicleClock {
    /// Its own (a real autopilot: milliseconds since it booted): the agent places that clock
    /// against its own by the positions' arrival ([`Offboard::telemetry_at`]).
    #[default]
    Own,
    /// The world's (the plant's simulated vehicles): the position stamped with the sample's
    /// time is the one of its instant.
    World,
}

/// Without a sample for this long the agent checks whether the plant's node is still alive, and
/// exits when it is not (a crashed plant never leaves agents behind); a plant that is alive but
/// busy (waiting for a scheduled fault, paused) is waited for.
const PLANT_CHECK: Duration = Duration::from_millis(500);
const SAFETY_WAIT: Duration = Duration::from_millis(100);

/// Runs one agent until the mission ends, it leaves, or the plant goes silent.
pub fn run(cfg: AgentConfig) -> Result<()> {
    let scenario = Scenario::load(&cfg.scenario)?;
    let plan = scenario.plan();
    let share_limits = limits::share(scenario.share_subscribers(), plan.hardware.delay_ticks);
    drop(scenario);
    let id = cfg.id;
    if !id.in_mission(plan.n) {
        anyhow::bail!("--id {id}: the mission has UAVs 1..={}", plan.n);
    }
    let mut link: Box<dyn AgentLink> = match cfg.transport {
        TransportKind::Iceoryx2 => Box::new(IoxAgent::open(&cfg.prefix, id, share_limits, cfg.rejoin)?),
        TransportKind::Zenoh => {
            let link = cfg.zenoh.as_ref().context("--transport zenoh needs --zenoh-endpoint")?;
            Box::new(ZenohAgent::open(&cfg.prefix, id, link)?)
        }
    };
    let mut log = JsonlLog::open(&cfg.run_dir.join(format!("agent-{id}.jsonl"))).context("agent log")?;
    // With a MAVLink vehicle, the agent is ready once its vehicle flies OFFBOARD armed.
    let mut vehicle = match &cfg.vehicle {
        Some(v) => match take_control(v, plan.dt, &mut log, id)? {
            Some(link) => Some(Vehicle {
                link,
                last_telemetry: f64::NEG_INFINITY,
                fresh_before: false,
                clock: v.clock,
                fault_logged: false,
            }),
            None => std::process::exit(uav_contract::records::EXIT_VEHICLE_FAILED),
        },
        None => None,
    };
    let ready = AgentMsg::Ready { uav: id, pid: std::process::id() };
    link.to_plant(&ready)?;

    let mut brain: Option<Brain> = None;
    let mut last_sample = Instant::now();
    let mut shares = Vec::new();
    let mut received = Vec::new();
    // Kept across ticks, so that receiving allocates nothing once they have their size: the
    // sample decoded in place, the neighbours' shares decoded into `pool`'s allocations.
    let mut sample = Sample::blank();
    let mut refused = Vec::new();
    let mut pool = SharePool::new();
    // The radio lists (neighbours, links coming up) the channels were last fitted to.
    let mut radio: (Vec<UavId>, Vec<UavId>) = (Vec::new(), Vec::new());
    let mut open: Vec<UavId> = Vec::new();
    let mut inbox = match cfg.clock {
        Clock::Lockstep => Inbox::new(id, plan.hardware.delay_ticks),
        Clock::Wall => Inbox::newest(id),
    };
    let mut bad = BadInput::default();
    let mut last_check = Instant::now();
    let mut preflown = false;
    let mut allocs = alloc_count::Report::from_env();
    loop {
        let fresh = link.samples(SAFETY_WAIT, &mut sample, &mut refused)?;
        for e in refused.drain(..) {
            bad.note(&mut log, id, "sample channel", &e.to_string())?;
        }
        if !fresh {
            if brain.is_none() && !preflown {
                // Until the first sample, keep saying we are ready: the plant's subscriber may
                // not have been connected when the first Ready went out.
                link.to_plant(&ready)?;
            }
            if last_sample.elapsed() > PLANT_CHECK && last_check.elapsed() > PLANT_CHECK {
                last_check = Instant::now();
                if !link.plant_alive()? {
                    let silent = last_sample.elapsed().as_secs_f64();
                    write_agent_events(&mut log, id, bad.tick, bad.t, &[AgentEvent::PlantGone { silent_s: silent }])?;
                    anyhow::bail!("UAV {id}: the plant process is gone (no sample for {silent:.1} s)");
                }
            }
            continue;
        }
        last_sample = Instant::now();
        // When it came, on the vehicle link's clock: the vehicle's position of that instant is
        // the one to fly on.
        let sample_at = vehicle.as_ref().map_or(0.0, |v| v.link.client().1);
        (bad.tick, bad.t) = (sample.tick, sample.t);
        allocs.tick(sample.tick);
        if sample.end {
            allocs.emit(&format!("agent {id}"));
            if let Some(b) = &brain {
                write_agent_events(&mut log, id, sample.tick, sample.t, &[b.stopped()])?;
            }
            return Ok(());
        }
        // Follow the radio: channels to exactly the current neighbours and the links coming up.
        // With the same two lists as the last sample's there is nothing to open or close.
        if sample.neighbours != radio.0 || sample.links_soon != radio.1 {
            for j in inbox.follow(&sample) {
                link.open(j)?;
            }
            link.retain(&|j| inbox.holds(j));
            radio.0.clone_from(&sample.neighbours);
            radio.1.clone_from(&sample.links_soon);
        }
        if sample.preflight {
            link.to_plant(&AgentMsg::Subscribed { uav: id })?;
            preflown = true;
            continue;
        }
        let b = match brain.as_mut() {
            Some(b) => b,
            None => {
                let incarnation = if cfg.rejoin { sample.tick.min(u32::MAX as u64) as u32 } else { 0 };
                brain.insert(Brain::new(id, incarnation, plan.clone())?)
            }
        };
        if sample.hop == Hop::Share {
            // First hop of a tick without radio latency: this tick's share, before any command.
            if let Some(sh) = b.share_first(&sample) {
                link.publish(&sh)?;
                b.recycle(sh);
            }
            link.to_plant(&AgentMsg::Shared { uav: id, tick: sample.tick })?;
            continue;
        }
        // Everything the neighbours sent so far goes to the inbox, which delivers what the
        // lockstep's rule says this tick hears (`uav_contract::lockstep::Inbox`), whichever process ran first.
        open.clear();
        open.extend(inbox.channels());
        // In lockstep nothing later than this tick's share can be queued yet; on the wall
        // clock a neighbour may be ahead, and the channel is read empty for its newest.
        let newest = if cfg.clock == Clock::Lockstep { sample.tick } else { u64::MAX };
        for &j in &open {
            link.drain(j, newest, &mut pool, &mut received)?;
            for r in received.drain(..) {
                match r {
                    Ok(sh) if sh.from == j => inbox.receive(j, sh),
                    Ok(sh) => bad.note(
                        &mut log,
                        id,
                        &format!("share channel of UAV {j}"),
                        &format!("claims to be from UAV {}", sh.from),
                    )?,
                    Err(e) => bad.note(&mut log, id, &format!("share channel of UAV {j}"), &e.to_string())?,
                }
            }
        }
        inbox.deliver(&sample, &mut shares);
        if let Some(v) = vehicle.as_mut() {
            v.before_step(&mut sample, sample_at, b, &mut log, id)?;
        }
        let mut out = b.step(&sample, &shares);
        if let Some(v) = vehicle.as_ref() {
            if let AgentMsg::Command { u, leaving: false, .. } = &out.command {
                if v.link.command(*u) {
                    write_agent_events(&mut log, id, sample.tick, sample.t, &[AgentEvent::Setpoint { u: *u }])?;
                }
            }
        }
        if let Some(sh) = out.share.take() {
            link.publish(&sh)?;
            b.recycle(sh);
        }
        link.to_plant(&out.command)?;
        write_agent_events(&mut log, id, sample.tick, sample.t, &out.events)?;
        b.recycle_events(out.events);
    }
}

/// Streams to the vehicle until it flies OFFBOARD armed (logging its mode changes): the link, or
/// None when the vehicle failed (the reason logged: the agent leaves before it started).
/// The vehicle is asked for its position [`TELEMETRY_PER_PERIOD`] times per control period
/// `period` (at most [`TELEMETRY_MAX_HZ`]).
fn take_control(v: &VehicleOptions, period: f64, log: &mut JsonlLog, id: UavId) -> Result<Option<VehicleLink>> {
    let mut client = v.client.clone();
    client.telemetry_interval.get_or_insert((period / TELEMETRY_PER_PERIOD).max(1.0 / TELEMETRY_MAX_HZ));
    let link = VehicleLink::open(&v.address, client, v.rate_hz)
        .with_context(|| format!("UAV {id}: --vehicle {}", v.address))?;
    loop {
        std::thread::sleep(Duration::from_millis(20));
        let (mut c, _) = link.client();
        log_vehicle_changes(&mut c, log, id, (0, 0.0))?;
        if let Some(f) = c.fault() {
            let reason = format!("{f} (vehicle at {})", link.address());
            write_agent_events(log, id, 0, 0.0, &[AgentEvent::VehicleFault { reason: reason.clone() }])?;
            eprintln!("UAV {id}: {reason}: leaving before the start");
            return Ok(None);
        }
        if c.flying() {
            drop(c);
            return Ok(Some(link));
        }
    }
}

/// Positions asked of the vehicle per control period: a step flies on a position at most a
/// quarter period old (one per period left it up to a whole period old).
const TELEMETRY_PER_PERIOD: f64 = 4.0;
/// PX4's estimator runs at about 250 Hz: no point asking for more.
const TELEMETRY_MAX_HZ: f64 = 250.0;
/// How long a step waits for a fresh position before it flies on the newest it has.
const TELEMETRY_WAIT: Duration = Duration::from_millis(2);

/// Logs the vehicle's mode and armed changes its heartbeats showed since the last call.
fn log_vehicle_changes(c: &mut Offboard, log: &mut JsonlLog, id: UavId, (tick, t): (u64, f64)) -> Result<()> {
    for ch in c.take_changes() {
        write_agent_events(log, id, tick, t, &[AgentEvent::Vehicle { mode: ch.mode.name(), armed: ch.armed }])?;
    }
    Ok(())
}

/// The agent's vehicle while the mission flies.
struct Vehicle {
    link: VehicleLink,
    /// When the telemetry the last step flew on came (the link's clock).
    last_telemetry: f64,
    /// Whether the last step's telemetry was newer than the one before.
    fresh_before: bool,
    /// Whose clock the vehicle stamps its positions with.
    clock: VehicleClock,
    fault_logged: bool,
}

impl Vehicle {
    /// Before a brain step: the vehicle's mode changes and a fault are logged (a fault makes
    /// the UAV leave), and the sample's own state is the vehicle's telemetry. A step is marked
    /// not commanded unless its telemetry and the last step's were both new: the brain's
    /// actuator-health estimate divides the velocity change since the last step by one period,
    /// and must not read a stale velocity, or a change over two periods, as the motors' answer.
    fn before_step(
        &mut self,
        sample: &mut Sample,
        sample_at: f64,
        b: &mut Brain,
        log: &mut JsonlLog,
        id: UavId,
    ) -> Result<()> {
        let mut c = self.link.client().0;
        log_vehicle_changes(&mut c, log, id, (sample.tick, sample.t))?;
        if let (Some(f), false) = (c.fault(), self.fault_logged) {
            self.fault_logged = true;
            let e = AgentEvent::VehicleFault { reason: f.to_string() };
            write_agent_events(log, id, sample.tick, sample.t, &[e])?;
            if let Some(e) = b.leave(sample.tick) {
                write_agent_events(log, id, sample.tick, sample.t, &[e])?;
            }
        }
        // The vehicle's position of the sample's instant may still be on its way: wait a little
        // (not for a vehicle that failed: nothing more is coming).
        let stamp = (sample.t * 1000.0).round() as u32;
        let pick = |c: &Offboard| match self.clock {
            VehicleClock::World => c.telemetry_stamped(stamp).map(|t| (t, true)),
            VehicleClock::Own => c.telemetry_at(sample_at),
        };
        let mut waited = Duration::ZERO;
        while c.fault().is_none() && !pick(&c).is_some_and(|(_, same)| same) && waited < TELEMETRY_WAIT {
            drop(c);
            std::thread::sleep(Duration::from_micros(100));
            waited += Duration::from_micros(100);
            c = self.link.client().0;
        }
        match pick(&c).or_else(|| c.telemetry().map(|t| (t, false))) {
            Some((t, _)) => {
                sample.state = [t.position[0], t.velocity[0], t.position[1], t.velocity[1]];
                let fresh = t.at > self.last_telemetry;
                if !(fresh && self.fresh_before) {
                    sample.commanded = false;
                }
                self.fresh_before = fresh;
                self.last_telemetry = t.at;
            }
            None => sample.commanded = false,
        }
        Ok(())
    }
}

/// Counts rejected input per channel and logs it: every one of the first 8, then every
/// power of two, so a flood of garbage cannot fill the disk.
#[derive(Default)]
struct BadInput {
    count: BTreeMap<String, u64>,
    /// The last sample's tick and time: what the adapter's own log lines are stamped with.
    tick: u64,
    t: f64,
}

impl BadInput {
    fn note(&mut self, log: &mut JsonlLog, id: UavId, channel: &str, problem: &str) -> Result<()> {
        let c = self.count.entry(channel.to_string()).or_default();
        *c += 1;
        if *c <= 8 || c.is_power_of_two() {
            let event = AgentEvent::BadMessage { channel: channel.into(), problem: problem.into(), count: *c };
            write_agent_events(log, id, self.tick, self.t, &[event])?;
        }
        Ok(())
    }
}
