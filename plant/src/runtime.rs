//! The plant process: the world on the run's clock, over a transport.
//!
//! Where each part lives: start-up, scheduled faults and the tick loop here; the lockstep
//! clock's hops in `lockstep_clock`, how a hop waits for answers (`Wait::Poll`, `Wait::Block`) in
//! `wait`, the wall clock in `wall`, the orchestrator's control channel in `control`, SIGTERM
//! and SIGINT in `signals`.
//!
//! Per tick k the plant publishes each live agent its sample k and notifies it, then waits
//! until every live agent's command for tick k arrived or the tick deadline passed, and only
//! then integrates the step. An agent that misses the deadline leaves the lockstep (its body
//! gets no command) until it answers a current tick again, so a killed or frozen agent stalls
//! the others at most one deadline; the orchestrator's `Gone` message (sent when it sees the
//! process die) ends the wait at once. Scheduled process faults (kill, rejoin) stop the clock
//! before their tick until the orchestrator reports them done, so their effect lands on the
//! same tick in every run. Without radio latency (`delay_ticks = 0`) each tick has a first hop
//! under the same rules: every live agent publishes its share of this instant and answers
//! `Shared`, and only then are the command samples sent. These rules are not written here: the
//! plant drives [`uav_contract::lockstep::Lockstep`], the same state machine `simulate` drives,
//! and only adds the waiting on the transport, the logging and the world.
//!
//! Wake-ups: every agent has its own ack event with exactly one notifier that notifies once per
//! tick, after the plant's wake-up of that tick. iceoryx2 0.10 can lose a notification that
//! lands while a listener is draining (the listener's state is reset to idle before its socket
//! is emptied); with one notifier per listener and one notification per tick that window is
//! never hit in the normal flow. As a safety net the plant waits with a short timeout and, if
//! an agent's command is already there when it times out, re-arms that agent's listener.

use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::port::notifier::Notifier;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use uav_contract::alloc_count;
use uav_contract::ids::UavId;
use uav_contract::jsonl::JsonlLog;
use uav_contract::lockstep::{self, Answer, Lockstep, Standing, Verdict};
use uav_contract::records::{sample_every, TrajectoryWriter};
use uav_contract::records::{PlantEvent, PlantLine};
use uav_contract::scenario::{Fault, Scenario};
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_contract::wire::orchestrator_to_plant::Control;
use uav_contract::wire::plant_to_agent::{Hop, Sample};
use uav_contract::wire::plant_to_orchestrator::Status;
use uav_transport::iceoryx::IoxPlant;
use uav_transport::iceoryx::{self, limits, names, Ipc, MsgPublisher, MsgSubscriber};
use uav_transport::zenoh::{ZenohLink, ZenohPlant};
use uav_transport::RunPrefix;
use uav_transport::{Clock, PlantLink, Received, TransportKind, Wait};
use uav_world::{BodyState, World, FAILSAFE_LAND_S};

mod control;
mod lockstep_clock;
mod signals;
mod vehicles;
mod wait;
mod wall;

pub use signals::{install_signal_handlers, STOP_SIGNAL};

/// How the plant runs.
#[derive(Clone, Debug)]
pub struct PlantConfig {
    /// Mission file.
    pub scenario: PathBuf,
    /// The run's iceoryx2 prefix.
    pub prefix: RunPrefix,
    /// Run directory.
    pub run_dir: PathBuf,
    /// Pace simulated time at this many times wall time (None: as fast as possible).
    pub speed: Option<f64>,
    /// Longest wait for one agent's command in one tick.
    pub tick_deadline: Duration,
    /// Longest wait for every agent to report ready, and for a scheduled fault to be done.
    pub startup_timeout: Duration,
    /// What carries the agents' messages.
    pub transport: TransportKind,
    /// The Zenoh router's endpoint and security (with `TransportKind::Zenoh`).
    pub zenoh: Option<ZenohLink>,
    /// Who drives time (`Clock::Wall`: real time, no lockstep).
    pub clock: Clock,
    /// How the lockstep waits for the agents' answers of a hop.
    pub wait: Wait,
    /// Serve every body as a simulated MAVLink vehicle sending to these peers (UAV K's at
    /// K - 1); None: bodies fly the agents' answers.
    pub vehicles: Option<Vec<String>>,
}

/// With `Wait::Poll`, how often the control channel (stop, kills) is read while a hop is open.
const POLL_CONTROL_EVERY: Duration = Duration::from_millis(1);

/// A Stop (or SIGTERM) arrived while the plant was not ticking (start-up, a scheduled fault).
#[derive(Debug, thiserror::Error)]
#[error("stopped before the mission's end, while not ticking")]
struct StoppedEarly;

/// On the wall clock, a command older than this many control periods is no longer applied.
const WALL_STALE_PERIODS: u64 = 3;

/// How often the plant repeats `Created` while it waits for the agents of the run's start.
const ANNOUNCE_EVERY: Duration = Duration::from_millis(500);

/// The longest wait of the plant's loops outside the ticks (start-up, preflight, a scheduled
/// fault): each round also serves the simulated MAVLink vehicles, whose acks and heartbeats
/// should not wait longer.
const IDLE_WAIT: Duration = Duration::from_millis(20);

/// Safety timeout of one wait (see the module note on lost wake-ups).
const SAFETY_WAIT: Duration = Duration::from_millis(20);
/// In lockstep the plant reads an agent's command queue one message at a time up to its answer
/// to the hop ([`Plant::drain_some`]): at most this many reads a call (the command channel's
/// buffer and one more, so a full queue is read whole; on the wall clock one read takes all).
const READS_PER_CALL: usize = limits::COMMAND.buffer + 1;

struct Plant {
    s: Scenario,
    world: World,
    /// The transport to the agents.
    net: Box<dyn PlantLink>,
    /// The tick rules: who stands where, who is awaited, which answers count.
    lock: Lockstep,
    status: MsgPublisher,
    status_event: Notifier<Ipc>,
    control: MsgSubscriber,
    log: JsonlLog,
    cfg: PlantConfig,
    subscribed: Vec<bool>,
    /// Per UAV, the pids of its processes the orchestrator reported dead: a `Ready` one of them
    /// sent before dying, read after the report, is stale (not a restart).
    dead: Vec<Vec<u32>>,
    /// Rejected messages per channel (logged: the first 8, then every power of two).
    bad: std::collections::BTreeMap<String, u64>,
    /// A Stop arrived (orchestrator) or SIGTERM/SIGINT: end after the current tick.
    stop: bool,
    /// Wall clock: the newest command of each agent, with the control tick it answered.
    latest: Vec<Option<(u64, [f64; 2])>>,
    /// Scratch buffer of the agents' answers.
    received: Vec<Received<AgentMsg>>,
    /// Wall clock: the commands of the current plant step.
    wall_commands: Vec<Option<[f64; 2]>>,
    /// The sample being sent, rewritten in place for every agent and hop (its vectors kept).
    scratch: Sample,
    /// `Wait::Poll`: the agents whose queues a round reads (kept between hops).
    polled: Vec<usize>,
    /// The agents whose answer the last `drain_some` counted.
    answered: Vec<usize>,
    /// The agents whose ack woke the last transport wait.
    fired: Vec<usize>,
    /// Scratch list of what the transport refused ([`PlantLink::refusals`]).
    refused: Vec<String>,
    /// The simulated MAVLink vehicles (`--vehicles mavlink`).
    vehicles: Option<vehicles::Vehicles>,
}

/// Runs the plant to the end of the mission (or until stopped); returns the ticks run.
pub fn run(cfg: PlantConfig) -> Result<u64> {
    let s = Scenario::load(&cfg.scenario)?;
    if cfg.vehicles.is_some() && cfg.clock != Clock::Wall {
        bail!(
            "MAVLink vehicles fly on the wall clock (a real autopilot's timeouts are real seconds): add --clock wall"
        );
    }
    let node = iceoryx::node(&cfg.prefix, "plant")?;
    let n = s.n();
    let status = iceoryx::publisher(&node, names::STATUS, limits::CONTROL)?;
    let status_event = iceoryx::notifier(&node, names::STATUS_EVENT)?;
    let control = iceoryx::subscriber(&node, names::CONTROL, limits::CONTROL)?;
    let control_listener = iceoryx::listener(&node, names::CONTROL_EVENT)?;
    let net: Box<dyn PlantLink> = match cfg.transport {
        TransportKind::Iceoryx2 => Box::new(IoxPlant::open(
            &node,
            n,
            limits::share(s.share_subscribers(), s.hardware.delay_ticks),
            control_listener,
        )?),
        TransportKind::Zenoh => {
            let link = cfg.zenoh.as_ref().context("--transport zenoh needs --zenoh-endpoint")?;
            let control = Box::new(iceoryx::ControlListener(control_listener));
            Box::new(ZenohPlant::open(&cfg.prefix, &s.ever_linked(), link, control)?)
        }
    };
    let log = JsonlLog::open(&cfg.run_dir.join("plant.jsonl")).context("plant.jsonl")?;
    let mut world = World::new(&s);
    let vehicles = match &cfg.vehicles {
        Some(peers) => {
            // The vehicles' own failsafe decides when a held body lands.
            world.failsafe_land_s = None;
            Some(vehicles::Vehicles::open(&s, peers)?)
        }
        None => None,
    };
    let scratch = world.sample(UavId::from_index(0));
    let mut plant = Plant {
        world,
        lock: Lockstep::new(n),
        s,
        net,
        status,
        status_event,
        control,
        log,
        cfg,
        subscribed: vec![false; n],
        dead: vec![Vec::new(); n],
        bad: std::collections::BTreeMap::new(),
        stop: false,
        latest: vec![None; n],
        received: Vec::new(),
        wall_commands: vec![None; n],
        scratch,
        polled: Vec::with_capacity(n),
        answered: Vec::with_capacity(n),
        fired: Vec::with_capacity(n),
        refused: Vec::new(),
        vehicles,
    };
    let result = plant.fly();
    if result.as_ref().is_err_and(|e| e.is::<StoppedEarly>()) {
        // Stopped while starting up or waiting for a fault: a clean end of what ran.
        plant.end_all();
        let done = plant.world.tick;
        plant.event(PlantEvent::Stopped {})?;
        plant.event(PlantEvent::Finished {
            ticks: done,
            wall_s: None,
            ticks_per_s: None,
            deadline_misses: plant.lock.misses(),
            stopped: true,
        })?;
        plant.report(&Status::Finished { ticks: done })?;
        return Ok(done);
    }
    if let Err(e) = &result {
        plant.end_all();
        let _ = plant.report(&Status::Aborted { reason: format!("{e:#}") });
        let _ = plant.event(PlantEvent::Aborted { reason: format!("{e:#}") });
    }
    result
}

impl Plant {
    fn event(&mut self, event: PlantEvent) -> Result<()> {
        let line = PlantLine { t: uav_contract::jsonl::stamp(self.world.t()), tick: self.world.tick, event };
        self.log.write(&line).context("plant.jsonl")
    }

    /// Logs a rejected message (the first 8 per channel, then every power of two).
    fn reject(&mut self, channel: &str, problem: &str) -> Result<()> {
        self.reject_counted(channel, problem, channel)
    }

    /// Logs a rejected message, counted under `count_as` (the first 8, then every power of two).
    fn reject_counted(&mut self, channel: &str, problem: &str, count_as: &str) -> Result<()> {
        let c = self.bad.entry(count_as.to_string()).or_default();
        *c += 1;
        let c = *c;
        if c <= 8 || c.is_power_of_two() {
            self.event(PlantEvent::BadMessage {
                channel: channel.to_string(),
                problem: problem.to_string(),
                count: c,
            })?;
        }
        Ok(())
    }

    /// Logs what the transport refused (Zenoh's access control), rate-limited per member and
    /// per refused operation and key, so a flood on one key never hides an attempt on another.
    fn log_refusals(&mut self) -> Result<()> {
        let mut refused = std::mem::take(&mut self.refused);
        self.net.refusals(&mut refused);
        for line in refused.drain(..) {
            let who = line.split_once(" may not ").map_or("unknown", |(who, _)| who);
            self.reject_counted(&format!("Zenoh access control, {who}"), &line, &line)?;
        }
        self.refused = refused;
        Ok(())
    }

    fn down(&mut self, uav: UavId, why: &str) -> Result<()> {
        let Some(i) = uav.index_in(self.lock.n()) else {
            return self.reject("control", &format!("names UAV {uav}, which is not in the mission"));
        };
        if !self.lock.gone(i) {
            return Ok(());
        }
        // With a simulated MAVLink vehicle the body flies on without its agent: its vehicle's
        // offboard-loss failsafe takes it (`vehicles`).
        if self.vehicles.is_none() {
            self.world.take_down(uav);
        }
        self.event(PlantEvent::AgentDown { uav, why: why.to_string() })
    }

    /// Reads every agent's command queue; `self.answered` lists the agents that answered `hop`
    /// of tick `k` now.
    fn drain_commands(&mut self, k: u64, hop: Hop) -> Result<()> {
        self.drain_some(k, hop, 0..self.lock.n())
    }

    /// Reads the command queues of `which` agents; `self.answered` lists those that answered
    /// `hop` of tick `k` now (a command, or with `Hop::Share` the `Shared` of the tick's first
    /// hop).
    fn drain_some(&mut self, k: u64, hop: Hop, which: impl IntoIterator<Item = usize>) -> Result<()> {
        // Reused between calls, as `received`: no allocation per tick.
        let mut answered = std::mem::take(&mut self.answered);
        answered.clear();
        let mut received = std::mem::take(&mut self.received);
        // In lockstep an agent's answer to the hop is the last thing it sends before its next
        // sample: its queue is read one message at a time up to that answer, without the read
        // that would find it empty. On the wall clock every queued command is read.
        // At most `READS_PER_CALL` reads of one queue a call: a read that fails in the transport
        // leaves its message queued and would fail again (what is left is read at the next call).
        let lockstep = self.cfg.clock == Clock::Lockstep;
        let limit = if lockstep { 1 } else { usize::MAX };
        for i in which {
            let owner = UavId::from_index(i);
            for _ in 0..READS_PER_CALL {
                let counted = answered.len();
                self.net.drain(i, limit, &mut received)?;
                if received.is_empty() {
                    break;
                }
                for m in received.drain(..) {
                    let m = match m {
                        Ok(m) => m,
                        Err(e) => {
                            self.reject(&format!("command channel of UAV {owner}"), &e.to_string())?;
                            continue;
                        }
                    };
                    let from = match &m {
                        AgentMsg::Ready { uav, .. }
                        | AgentMsg::Subscribed { uav }
                        | AgentMsg::Shared { uav, .. }
                        | AgentMsg::Command { uav, .. } => *uav,
                    };
                    if from != owner {
                        self.reject(
                            &format!("command channel of UAV {owner}"),
                            &format!("message claims to be from UAV {from}"),
                        )?;
                        continue;
                    }
                    let answer = match m {
                        AgentMsg::Ready { pid, .. } => {
                            self.agent_ready(i, pid)?;
                            continue;
                        }
                        AgentMsg::Subscribed { .. } => {
                            self.subscribed[i] = true;
                            continue;
                        }
                        AgentMsg::Shared { tick, .. } => Answer::Shared { tick },
                        AgentMsg::Command { tick, u, leaving, .. } => Answer::Command { tick, u, leaving },
                    };
                    if self.cfg.clock == Clock::Wall {
                        if hop == Hop::Command && self.wall_answer(i, k, answer)? {
                            answered.push(i);
                        }
                        continue;
                    }
                    match self.lock.answer(i, answer) {
                        Verdict::Counted { back, leaving } => {
                            if back {
                                self.event(PlantEvent::AgentResponsive { uav: owner })?;
                            }
                            answered.push(i);
                            if leaving {
                                self.land(i)?;
                            }
                        }
                        Verdict::Ignored => {}
                        Verdict::Refused(why) => self.reject(&format!("command channel of UAV {owner}"), why)?,
                    }
                }
                if !lockstep || answered.len() > counted {
                    break;
                }
            }
        }
        self.received = received;
        self.answered = answered;
        Ok(())
    }

    fn agent_ready(&mut self, i: usize, pid: u32) -> Result<()> {
        // Sent by a process reported dead since: it repeats `Ready` until its first sample,
        // and the last one can be read after the orchestrator's `Gone`. Taken, it would bring
        // the dead process back into the lockstep, awaited at the next preflight.
        if self.dead[i].contains(&pid) {
            return Ok(());
        }
        // A body that is not flying belongs to a killed (or landed) process: this is a rejoin,
        // scheduled (link Absent again) or by hand (link still Gone).
        let rejoin = self.world.bodies[i].state != BodyState::Flying;
        if self.lock.ready(i) {
            if rejoin {
                self.world.rejoin(UavId::from_index(i));
            }
            let uav = UavId::from_index(i);
            self.event(if rejoin {
                PlantEvent::AgentRejoined { uav, pid }
            } else {
                PlantEvent::AgentReady { uav, pid }
            })?;
        }
        Ok(())
    }

    /// Lands agent `i`'s UAV, which left the mission (the lockstep counts it gone already).
    fn land(&mut self, i: usize) -> Result<()> {
        self.world.bodies[i].state = BodyState::Landed;
        let mut end = self.world.sample(UavId::from_index(i));
        end.end = true;
        self.send_sample(i, &end)?;
        self.event(PlantEvent::AgentLanded { uav: UavId::from_index(i) })
    }

    /// Integrates one plant step with the lockstep's commands (held between control ticks).
    fn step_held(&mut self) -> Result<()> {
        self.world.step(self.lock.commands());
        self.after_step()
    }

    /// After a plant step: a body the failsafe landed (no command for `FAILSAFE_LAND_S`: its
    /// agent is cut off or stopped) leaves the lockstep like a killed agent's; its agent, if it
    /// ever hears again, is told the mission is over.
    fn after_step(&mut self) -> Result<()> {
        for i in 0..self.lock.n() {
            if self.world.bodies[i].state == BodyState::Landed && self.lock.gone(i) {
                let mut end = self.world.sample(UavId::from_index(i));
                end.end = true;
                self.send_sample(i, &end)?;
                // A simulated vehicle lands on its own rules (its `vehicle_failsafe` says when):
                // what counts then is how long the body held.
                let held = if self.vehicles.is_some() { self.world.bodies[i].held_s() } else { FAILSAFE_LAND_S };
                self.event(PlantEvent::FailsafeLanded { uav: UavId::from_index(i), without_command_s: held })?;
            }
        }
        Ok(())
    }

    fn send_sample(&mut self, i: usize, s: &Sample) -> Result<()> {
        self.net.send(i, s)?;
        Ok(())
    }

    /// Waits until every agent of `who` is ready (or gone). With `announce` (the run's start)
    /// the `Created` status is repeated every [`ANNOUNCE_EVERY`] meanwhile: the orchestrator
    /// starts the agents only once it has read it, and a status lost on its way would
    /// otherwise hold the run until the start-up timeout. The orchestrator ignores a repeat.
    /// (Seen once in CI: the plant had logged its start, the orchestrator never read
    /// `Created`. Deleting a run's iceoryx2 files right after its start gives exactly that; a
    /// concurrent run's clean-up could do it, reading the run's registration while it was
    /// being written, until registrations were written whole: see the orchestrator's
    /// `register`.)
    fn wait_ready(&mut self, who: &[usize], announce: bool) -> Result<()> {
        let start = Instant::now();
        let mut announced = Instant::now();
        loop {
            if announce && announced.elapsed() >= ANNOUNCE_EVERY {
                announced = Instant::now();
                self.report(&Status::Created)?;
            }
            self.drain_commands(u64::MAX, Hop::Command)?;
            // An agent killed before the start is gone, not awaited.
            if who.iter().all(|&i| matches!(self.lock.standing(i), Standing::Live | Standing::Gone)) {
                return Ok(());
            }
            if self.handle_control()? {
                return Err(StoppedEarly.into());
            }
            if start.elapsed() > self.cfg.startup_timeout {
                let missing: Vec<usize> =
                    who.iter().filter(|&&i| self.lock.standing(i) != Standing::Live).map(|i| i + 1).collect();
                bail!("agents {missing:?} did not report ready within {:?}", self.cfg.startup_timeout);
            }
            self.log_refusals()?;
            self.serve_vehicles(false)?;
            self.net.wait(IDLE_WAIT, &mut self.fired)?;
        }
    }

    /// Before tick 0 every agent opens its channels to its first neighbours, so that the shares
    /// of tick 0 reach every neighbour at tick 1.
    fn preflight(&mut self) -> Result<()> {
        self.subscribed.iter_mut().for_each(|s| *s = false);
        for i in 0..self.s.n() {
            if self.lock.standing(i) != Standing::Live {
                self.subscribed[i] = true; // not awaited
                continue;
            }
            let mut s = self.world.sample(UavId::from_index(i));
            s.preflight = true;
            self.send_sample(i, &s)?;
        }
        let start = Instant::now();
        while !(0..self.s.n()).all(|i| self.subscribed[i] || self.lock.standing(i) != Standing::Live) {
            self.drain_commands(u64::MAX, Hop::Command)?;
            if start.elapsed() > self.cfg.startup_timeout {
                bail!("agents did not open their channels within {:?}", self.cfg.startup_timeout);
            }
            if self.handle_control()? {
                return Err(StoppedEarly.into());
            }
            self.log_refusals()?;
            self.serve_vehicles(false)?;
            self.net.wait(IDLE_WAIT, &mut self.fired)?;
        }
        Ok(())
    }

    fn fly(&mut self) -> Result<u64> {
        let n = self.s.n();
        let all: Vec<usize> = (0..n).collect();
        self.event(PlantEvent::Started { scenario: self.s.name.clone(), n, ticks: self.s.ticks(), dt: self.s.dt })?;
        self.report(&Status::Created)?;
        self.wait_ready(&all, true)?;
        self.preflight()?;
        self.report(&Status::Ready)?;
        self.wait_control("Start", |c| (*c == Control::Start).then_some(()))?;
        let mut traj =
            TrajectoryWriter::create(&self.cfg.run_dir, sample_every(self.s.dt, self.s.output.sample_period))?;
        let faults = self.s.all_faults();
        let ticks = self.s.ticks();
        let mut wall0 = Instant::now();
        let mut last_progress = Instant::now();
        let wall_clock = self.cfg.clock == Clock::Wall;
        let speed = if wall_clock { Some(self.cfg.speed.unwrap_or(1.0)) } else { self.cfg.speed };
        let mut allocs = alloc_count::Report::from_env();
        for k in 0..ticks {
            allocs.tick(k);
            if self.handle_control()? {
                self.event(PlantEvent::Stopped {})?;
                break;
            }
            self.log_refusals()?;
            for (index, f) in faults.iter().enumerate() {
                if let Fault::VehicleLost { uav, at } = f {
                    if self.s.tick_of(*at) == k {
                        self.vehicle_lost(*uav)?;
                        self.event(PlantEvent::Fault { fault: f.clone() })?;
                    }
                }
                let process_fault = matches!(f, Fault::Kill { .. } | Fault::Rejoin { .. } | Fault::Freeze { .. });
                if process_fault && self.s.tick_of(f.at()) == k {
                    let paused = Instant::now();
                    self.process_fault(k, index, f)?;
                    if wall_clock {
                        // Real time stood still while the orchestrator carried the fault out.
                        wall0 += paused.elapsed();
                    }
                }
            }
            // A lockstep control tick records the world inside its first hop, once the samples
            // are out: the agents compute while the plant writes, so the trajectory is off the
            // tick's critical path. The world is the same there (it only steps after the hop).
            let lockstep_tick = self.world.control_tick() && !wall_clock;
            if !lockstep_tick {
                traj.record(self.world.tick, self.world.trajectory_rows())?;
            }
            if let Some(speed) = speed {
                let due = Duration::from_secs_f64(k as f64 * self.s.dt / speed);
                if let Some(wait) = due.checked_sub(wall0.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            if lockstep_tick {
                self.tick(k / self.s.control_every(), &mut traj)?;
            } else if wall_clock {
                self.wall_tick(k)?;
            } else {
                // Between control ticks the agents sleep and their commands are held.
                self.step_held()?;
            }
            if last_progress.elapsed() > Duration::from_secs(10) {
                last_progress = Instant::now();
                let rate = k as f64 / wall0.elapsed().as_secs_f64();
                self.event(PlantEvent::Progress { ticks_per_s: rate })?;
            }
        }
        allocs.emit("plant");
        self.log_refusals()?;
        traj.record(self.world.tick, self.world.trajectory_rows())?;
        traj.finish()?;
        self.end_all();
        let wall = wall0.elapsed().as_secs_f64();
        let done = self.world.tick;
        self.event(PlantEvent::Finished {
            ticks: done,
            wall_s: Some(wall),
            ticks_per_s: Some(done as f64 / wall.max(1e-9)),
            deadline_misses: self.lock.misses(),
            stopped: self.stop,
        })?;
        self.report(&Status::Finished { ticks: done })?;
        Ok(done)
    }

    /// Tells every agent still in contact that the mission is over.
    fn end_all(&mut self) {
        for i in 0..self.s.n() {
            if self.lock.standing(i) != Standing::Gone {
                let mut end = self.world.sample(UavId::from_index(i));
                end.end = true;
                let _ = self.send_sample(i, &end);
            }
        }
    }

    fn process_fault(&mut self, k: u64, index: usize, f: &Fault) -> Result<()> {
        self.report(&Status::FaultDue { tick: k, index })?;
        let (down, up) = self.wait_control("FaultDone", |c| match c {
            Control::FaultDone { index: i, down, up } if *i == index => Some((down.clone(), up.clone())),
            _ => None,
        })?;
        for u in down {
            self.down(u, "killed (scheduled)")?;
        }
        let n = self.s.n();
        let up: Vec<usize> = up.iter().filter_map(|u| u.index_in(n)).collect();
        for &i in &up {
            // Started again: awaited as at the start, until it is ready (or gone again).
            self.lock.restarted(i);
        }
        if !up.is_empty() {
            self.wait_ready(&up, false)?;
            // The radio changes under everyone's feet: a new preflight, so the rejoiners and
            // their neighbours have each other's channels open before the rejoin tick (as at
            // tick 0), whichever process runs first.
            self.preflight()?;
        }
        self.event(PlantEvent::Fault { fault: f.clone() })
    }
}
