//! What a mission is doing now, read from its run directory while it flies: the progress bar of
//! `run` and `orchestrator status DIR`.
//!
//! [`RunWatch`] follows the run directory's files as they grow (trajectory.csv, plant.jsonl and
//! every agent-K.jsonl), reading only the complete lines appended since its last poll, so a poll
//! costs what was written since, not the size of the run. From them it keeps the last sample
//! time with every body's position, the slot each UAV flies, the newest agreed membership and
//! the last notable events. [`Snapshot`] is what it knows at one moment: the live UAVs, the
//! membership epoch, each UAV's current distance to its slot (`|p_i - p_0 - f_i|` at the last
//! sample, by the rule errors.csv is written by, [`crate::measure::slot_error`]), the UAVs lost
//! and rejoined, and the last events. Nothing here writes to the run directory or talks to the
//! processes: watching a mission never changes it.
//!
//! A run and a simulation of the same mission read the same: the last sample counts once the
//! run's end is recorded (the plant's `finished`, or `run.json`'s ending, which is all a
//! simulation has), and without a `plant.jsonl` the losses and rejoins are the mission's
//! scheduled kills and rejoins (at the tick the plant would carry them out) and the agents' own
//! `leaving`.

use crate::measure::{sample_tick, slot_error};
use crate::viz::data::Record;
use anyhow::{Context, Result};
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use uav_brain::formation::{Circle, SlotIndex};
use uav_contract::jsonl::stamp;
use uav_contract::records::{parse_agent_line, parse_trajectory_line, AgentEvent, PlantEvent, PlantLine, RunMeta};
use uav_contract::scenario::{Fault, Scenario};

/// How many notable events a snapshot keeps.
pub const LAST_EVENTS: usize = 8;

/// A file followed by its complete lines.
#[derive(Debug)]
struct Follow {
    path: PathBuf,
    offset: u64,
    partial: Vec<u8>,
    /// The file has existed.
    seen: bool,
}

impl Follow {
    fn new(path: PathBuf) -> Self {
        Self { path, offset: 0, partial: Vec::new(), seen: false }
    }

    /// The complete lines appended since the last call (none while the file does not exist).
    fn lines(&mut self, out: &mut Vec<String>) -> Result<()> {
        out.clear();
        let mut f = match File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(e).with_context(|| format!("cannot open {}", self.path.display())),
        };
        self.seen = true;
        f.seek(SeekFrom::Start(self.offset))?;
        let mut buf = Vec::new();
        let n = f.read_to_end(&mut buf).with_context(|| format!("cannot read {}", self.path.display()))?;
        self.offset += n as u64;
        self.partial.extend_from_slice(&buf);
        let Some(last) = self.partial.iter().rposition(|b| *b == b'\n') else { return Ok(()) };
        let complete: Vec<u8> = self.partial.drain(..=last).collect();
        out.extend(String::from_utf8_lossy(&complete).lines().filter(|l| !l.trim().is_empty()).map(str::to_owned));
        Ok(())
    }
}

/// Follows one run directory.
#[derive(Debug)]
pub struct RunWatch {
    dir: PathBuf,
    circle: Circle,
    duration: f64,
    n: usize,
    control_period: f64,
    /// The mission's kills and rejoins, (time the plant carries it out, uav).
    scheduled_kills: Vec<(f64, u16)>,
    scheduled_rejoins: Vec<(f64, u16)>,
    trajectory: Follow,
    plant: Follow,
    agents: Vec<Follow>,
    /// Time of the sample being read, and its rows (uav -> position).
    reading: Option<(f64, BTreeMap<u16, [f64; 2]>)>,
    /// The last complete sample.
    sample: Option<(f64, BTreeMap<u16, [f64; 2]>)>,
    /// Each UAV's slots as logged: (control tick, slot, n), in log order.
    slots: BTreeMap<u16, Vec<(u64, u16, usize)>>,
    membership: Option<(u64, Vec<u64>)>,
    events: VecDeque<(f64, String)>,
    finished: bool,
    /// `run.json` recorded the run's end before the files were last read.
    ended: bool,
    lines: Vec<String>,
    /// When each lost UAV was last reported lost.
    lost: BTreeMap<u64, f64>,
    /// (t, uav) of the plant's departures (`agent_down`, `agent_landed`, `failsafe_landed`).
    plant_losses: Vec<(f64, u16)>,
    /// (t, uav) of the agents' own `leaving`.
    agent_leaving: Vec<(f64, u16)>,
    /// (t, uav) of the plant's `agent_rejoined`.
    plant_rejoins: Vec<(f64, u16)>,
    /// The MAVLink vehicles (runs with `--vehicles mavlink`).
    vehicles: crate::analysis::vehicles::Vehicles,
}

/// What a run directory says at one moment.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// Simulated time of the last complete sample, s.
    pub t: f64,
    /// The mission's length, s.
    pub duration: f64,
    /// UAVs with a body in the last sample.
    pub live: Vec<u16>,
    /// Newest membership epoch any agent logged, and its members.
    pub membership: Option<(u64, Vec<u64>)>,
    /// Each live UAV's distance to its slot at the last sample, m, with its slot and n.
    pub errors: Vec<(u16, f64, u16, usize)>,
    /// UAVs that left the mission up to the last sample, (t, uav): the plant's `agent_down`,
    /// `agent_landed` and `failsafe_landed`; without a `plant.jsonl` (`simulate`) the scheduled
    /// kills and the agents' own `leaving`.
    pub losses: Vec<(f64, u16)>,
    /// UAVs that came back, (t, uav): the plant's `agent_rejoined`, or the scheduled rejoins.
    pub rejoins: Vec<(f64, u16)>,
    /// The last notable events: (t, text).
    pub events: Vec<(f64, String)>,
    /// Whether the plant logged the end of the mission.
    pub finished: bool,
    /// Each MAVLink vehicle's mode, armed state and link health, as a line.
    pub vehicles: Vec<String>,
}

impl RunWatch {
    /// Watches `dir`, a run directory of mission `s`.
    pub fn new(dir: &Path, s: &Scenario) -> Self {
        let faults = s.all_faults();
        let at_tick = |at: f64| stamp(s.tick_of(at) as f64 * s.dt);
        let scheduled = |rejoin: bool| -> Vec<(f64, u16)> {
            faults
                .iter()
                .filter_map(|f| match f {
                    Fault::Kill { uav, at } if !rejoin => Some((at_tick(*at), uav.get())),
                    Fault::Rejoin { uav, at } if rejoin => Some((at_tick(*at), uav.get())),
                    _ => None,
                })
                .collect()
        };
        Self {
            dir: dir.to_path_buf(),
            circle: Circle { radius: s.formation.radius, omega: s.formation.omega },
            duration: s.duration,
            n: s.n(),
            control_period: s.control_period(),
            scheduled_kills: scheduled(false),
            scheduled_rejoins: scheduled(true),
            trajectory: Follow::new(dir.join("trajectory.csv")),
            plant: Follow::new(dir.join("plant.jsonl")),
            agents: (1..=s.n()).map(|k| Follow::new(dir.join(format!("agent-{k}.jsonl")))).collect(),
            reading: None,
            sample: None,
            slots: BTreeMap::new(),
            membership: None,
            events: VecDeque::new(),
            finished: false,
            ended: false,
            lines: Vec::new(),
            lost: BTreeMap::new(),
            plant_losses: Vec::new(),
            vehicles: Default::default(),
            agent_leaving: Vec::new(),
            plant_rejoins: Vec::new(),
        }
    }

    /// Reads what was appended since the last poll.
    pub fn poll(&mut self) -> Result<()> {
        // Read before the files: an end recorded by then means every row read below is whole.
        let ended = self.ended || RunMeta::read(&self.dir).is_ok_and(|m| m.ended.is_some());
        let mut lines = std::mem::take(&mut self.lines);
        self.trajectory.lines(&mut lines)?;
        for l in &lines {
            self.trajectory_row(l);
        }
        self.plant.lines(&mut lines)?;
        for l in &lines {
            self.event(None, l);
        }
        for k in 0..self.n {
            self.agents[k].lines(&mut lines)?;
            for l in &lines {
                self.event(Some(k as u16 + 1), l);
            }
        }
        self.lines = lines;
        self.ended = ended;
        let mut sorted: Vec<(f64, String)> = self.events.drain(..).collect();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        let skip = sorted.len().saturating_sub(LAST_EVENTS);
        self.events.extend(sorted.into_iter().skip(skip));
        Ok(())
    }

    fn trajectory_row(&mut self, l: &str) {
        if l.starts_with("t,") {
            return; // the header
        }
        let r = match parse_trajectory_line(l) {
            Ok(r) => r,
            Err(e) => {
                let t = self.reading.as_ref().map_or(0.0, |r| r.0);
                self.events.push_back((t, format!("trajectory.csv: unreadable row ({e})")));
                return;
            }
        };
        let (t, uav, p) = (r.t, r.uav, r.p());
        match &mut self.reading {
            Some((rt, rows)) if *rt == t => {
                rows.insert(uav, p);
            }
            _ => {
                // A new sample time: the one read so far is complete.
                if let Some(done) = self.reading.take() {
                    self.sample = Some(done);
                }
                self.reading = Some((t, BTreeMap::from([(uav, p)])));
            }
        }
    }

    fn event(&mut self, uav: Option<u16>, l: &str) {
        let who = uav.map_or_else(|| "plant".to_string(), |u| format!("UAV {u}"));
        let parsed = match uav {
            Some(_) => parse_agent_line(l).map(|a| (a.t, a.tick, Record::Agent(a.event))),
            None => serde_json::from_str::<PlantLine>(l)
                .map(|p| (p.t, p.tick, Record::Plant(p.event)))
                .map_err(|e| e.to_string()),
        };
        let (t, tick, event) = match parsed {
            Ok(x) => x,
            Err(e) => {
                let file = uav.map_or_else(|| "plant.jsonl".to_string(), |u| format!("agent-{u}.jsonl"));
                let t = self.sample.as_ref().map_or(0.0, |s| s.0);
                self.events.push_back((t, format!("{file}: unreadable line ({e})")));
                return;
            }
        };
        let text = match (uav, event) {
            (Some(u), Record::Agent(a)) => self.agent_event(u, &who, (t, tick), a),
            (_, Record::Plant(p)) => {
                self.vehicles.plant(t, &p);
                match &p {
                    PlantEvent::AgentDown { uav, .. }
                    | PlantEvent::AgentLanded { uav }
                    | PlantEvent::FailsafeLanded { uav, .. } => self.plant_losses.push((t, uav.get())),
                    PlantEvent::AgentRejoined { uav, .. } => self.plant_rejoins.push((t, uav.get())),
                    _ => {}
                }
                match &p {
                    PlantEvent::AgentDown { uav, .. }
                    | PlantEvent::AgentLanded { uav }
                    | PlantEvent::AgentRejoined { uav, .. }
                    | PlantEvent::FailsafeLanded { uav, .. }
                    | PlantEvent::VehicleLost { uav }
                    | PlantEvent::DeadlineMissed { uav } => Some(format!("{who}: {} (UAV {uav})", p.name())),
                    PlantEvent::VehicleFailsafe { uav, action, .. } => {
                        Some(format!("{who}: UAV {uav}'s vehicle lost its setpoints: {action}"))
                    }
                    PlantEvent::Finished { .. } => {
                        self.finished = true;
                        Some(format!("{who}: mission finished"))
                    }
                    _ => None,
                }
            }
            (None, Record::Agent(_)) => None,
        };
        if let Some(text) = text {
            self.events.push_back((t, text));
        }
    }

    fn agent_event(&mut self, u: u16, who: &str, (t, tick): (f64, u64), a: AgentEvent) -> Option<String> {
        if let Some((slot, n)) = a.slot() {
            self.slots.entry(u).or_default().push((tick, slot, n));
            return None;
        }
        if self.vehicles.agent(u, t, &a) {
            return match a {
                AgentEvent::VehicleFault { reason } => Some(format!("{who}: its vehicle failed it: {reason}")),
                _ => None,
            };
        }
        match a {
            AgentEvent::Membership { epoch, members, .. } => {
                let (epoch, members): (u64, Vec<u64>) =
                    (epoch.into(), members.iter().map(|m| m.get().into()).collect());
                if self.membership.as_ref().is_none_or(|(e, _)| epoch > *e) {
                    self.membership = Some((epoch, members.clone()));
                    Some(format!("{who}: membership epoch {epoch}, {} members {members:?}", members.len()))
                } else {
                    None
                }
            }
            AgentEvent::Assignment { epoch, .. } => {
                (u == self.first_member()).then(|| format!("{who}: assignment agreed for epoch {epoch}"))
            }
            AgentEvent::NeighbourLost { uav: lost, detected_here: true, .. } => {
                // The first to notice speaks for all its neighbours noticing the same silence.
                let lost = u64::from(lost.get());
                let fresh = self.lost.get(&lost).is_none_or(|at| t - at > 1.0);
                self.lost.insert(lost, t);
                fresh.then(|| format!("{who}: lost UAV {lost} (first to notice)"))
            }
            AgentEvent::Leaving { omega } => {
                self.agent_leaving.push((t, u));
                Some(format!("{who}: leaving (Omega-hat {omega:.2})"))
            }
            _ => None,
        }
    }

    /// The lowest member of the newest membership (its log speaks for the swarm's decisions).
    fn first_member(&self) -> u16 {
        self.membership.as_ref().and_then(|(_, m)| m.first()).map_or(1, |u| *u as u16)
    }

    /// What is known now.
    pub fn snapshot(&self) -> Snapshot {
        let (t, rows) = match (&self.sample, self.finished || self.ended) {
            // Once the end is recorded, the last rows read are complete too.
            (_, true) if self.reading.is_some() => self.reading.clone().unwrap_or_default(),
            (Some(s), _) => s.clone(),
            _ => (0.0, BTreeMap::new()),
        };
        let target = rows.get(&0).copied();
        let live: Vec<u16> = rows.keys().copied().filter(|u| *u != 0).collect();
        let tick = sample_tick(t, self.control_period);
        let errors = live
            .iter()
            .filter_map(|u| {
                // The slot it flew at the sample's control tick (the agents' logs may be ahead).
                let (_, slot, n) = *self.slots.get(u)?.iter().rev().find(|x| x.0 <= tick)?;
                let [_, _, e] = slot_error(&self.circle, t, *rows.get(u)?, target?, SlotIndex::new(slot)?, n);
                Some((*u, e, slot, n))
            })
            .collect();
        let mut events: Vec<(f64, String)> = self.events.iter().cloned().collect();
        let (losses, rejoins) = if self.plant.seen {
            (self.plant_losses.clone(), self.plant_rejoins.clone())
        } else {
            // No plant log (a simulation): what the mission scheduled, up to the last sample.
            let due = |v: &[(f64, u16)]| v.iter().copied().filter(|(at, _)| *at <= t + 1e-9).collect::<Vec<_>>();
            let kills = due(&self.scheduled_kills);
            let rejoins = due(&self.scheduled_rejoins);
            events.extend(kills.iter().map(|(at, u)| (*at, format!("schedule: kill (UAV {u})"))));
            events.extend(rejoins.iter().map(|(at, u)| (*at, format!("schedule: rejoin (UAV {u})"))));
            let mut losses: Vec<(f64, u16)> = kills.into_iter().chain(self.agent_leaving.iter().copied()).collect();
            losses.sort_by(|a, b| a.0.total_cmp(&b.0));
            events.sort_by(|a, b| a.0.total_cmp(&b.0));
            events.drain(..events.len().saturating_sub(LAST_EVENTS));
            (losses, rejoins)
        };
        Snapshot {
            t,
            duration: self.duration,
            live,
            membership: self.membership.clone(),
            errors,
            losses,
            rejoins,
            events,
            finished: self.finished,
            vehicles: self.vehicles.render(),
        }
    }
}

/// `orchestrator status DIR` as text.
pub fn render(dir: &Path, state: &str, s: &Snapshot) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(o, "run {} ({state})", dir.display());
    let _ = writeln!(
        o,
        "simulated time: {:.2} s of {:.2} s ({:.0} %)",
        s.t,
        s.duration,
        100.0 * s.t / s.duration.max(1e-9)
    );
    let _ = writeln!(o, "live UAVs: {} {:?}", s.live.len(), s.live);
    let when = |v: &[(f64, u16)]| v.iter().map(|(t, u)| format!("{u} at {t:.3} s")).collect::<Vec<_>>().join(", ");
    if !s.losses.is_empty() {
        let _ = writeln!(o, "lost UAVs: {}", when(&s.losses));
    }
    if !s.rejoins.is_empty() {
        let _ = writeln!(o, "rejoined UAVs: {}", when(&s.rejoins));
    }
    match &s.membership {
        Some((e, m)) => {
            let _ = writeln!(o, "membership: epoch {e}, {} members {m:?}", m.len());
        }
        None => {
            let _ = writeln!(o, "membership: the initial one (no change logged)");
        }
    }
    if !s.errors.is_empty() {
        let _ = writeln!(o, "distance to slot at {:.2} s (m):", s.t);
        let _ = writeln!(o, "  {:>4} {:>10} {:>8}", "UAV", "error m", "slot");
        for (u, e, slot, n) in &s.errors {
            let _ = writeln!(o, "  {u:>4} {e:>10.3} {:>8}", format!("{slot}/{n}"));
        }
        let worst = s.errors.iter().map(|e| e.1).fold(0.0, f64::max);
        let _ = writeln!(o, "  worst {worst:.3} m");
    }
    if !s.vehicles.is_empty() {
        let _ = writeln!(o, "MAVLink vehicles:");
        for v in &s.vehicles {
            let _ = writeln!(o, "  {v}");
        }
    }
    if !s.events.is_empty() {
        let _ = writeln!(o, "last events:");
        for (t, e) in &s.events {
            let _ = writeln!(o, "  {t:>9.3} s  {e}");
        }
    }
    o
}

/// The progress bar of a long run: simulated time, ticks/s, live UAVs and the membership epoch.
/// It draws on standard error only when that is a terminal (indicatif hides it otherwise), so
/// output piped into a file has no control characters; it is cleared when dropped.
pub struct Progress {
    bar: indicatif::ProgressBar,
    watch: RunWatch,
    last: std::time::Instant,
    started: Option<std::time::Instant>,
    plant_dt: f64,
}

/// How often the bar re-reads the run directory.
const PROGRESS_EVERY: std::time::Duration = std::time::Duration::from_millis(250);

impl Progress {
    /// A bar for the run in `dir` of mission `s`.
    pub fn new(dir: &Path, s: &Scenario) -> Self {
        let bar = indicatif::ProgressBar::with_draw_target(
            Some((s.duration * 1000.0).round() as u64),
            indicatif::ProgressDrawTarget::stderr_with_hz(4),
        );
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:20} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Self { bar, watch: RunWatch::new(dir, s), last: std::time::Instant::now(), started: None, plant_dt: s.dt }
    }

    /// The mission's tick 0 was started now.
    pub fn started(&mut self) {
        self.started = Some(std::time::Instant::now());
    }

    /// Re-reads the run directory and redraws, at most every 250 ms.
    pub fn tick(&mut self) {
        if self.bar.is_hidden() || self.last.elapsed() < PROGRESS_EVERY {
            return;
        }
        self.last = std::time::Instant::now();
        if self.watch.poll().is_err() {
            return;
        }
        let s = self.watch.snapshot();
        let wall = self.started.map_or(0.0, |t| t.elapsed().as_secs_f64());
        let rate = if wall > 0.0 { s.t / self.plant_dt / wall } else { 0.0 };
        let epoch = s.membership.as_ref().map_or(0, |m| m.0);
        self.bar.set_position((s.t * 1000.0).round() as u64);
        self.bar.set_message(format!(
            "{:.1}/{:.0} s  {:.1}k ticks/s  {} UAVs  epoch {epoch}",
            s.t,
            s.duration,
            rate / 1000.0,
            s.live.len()
        ));
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_watch_reads_only_complete_lines_and_the_last_complete_sample() {
        let dir = std::env::temp_dir().join(format!("uav-status-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let s = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/fire6.toml")).expect("fire6");
        let traj = dir.join("trajectory.csv");
        // Slot 1 of 6 at t = 0 lies at the target plus (radius, 0) for fire6's formation.
        let c = Circle { radius: s.formation.radius, omega: s.formation.omega };
        let q = c.slot_point(0.5, SlotIndex::new(1).expect("1"), 6, [0.0, 0.0]);
        std::fs::write(
            &traj,
            format!(
                "t,uav,px,py,vx,vy\n0.500,0,0,0,0,0\n0.500,1,{},{},0,0\n0.510,0,0,0,0,0\n0.510,1,5",
                q[0] + 0.3,
                q[1] - 0.4
            ),
        )
        .expect("write");
        std::fs::write(
            dir.join("agent-1.jsonl"),
            "{\"t\":0.0,\"tick\":0,\"uav\":1,\"event\":\"started\",\"incarnation\":0,\"slot\":1,\"n\":6,\"p\":[]}\n{\"t\":0.4,\"tick\":400,\"uav\":1,\"event\":\"membership\",\"epoch\":1,\"members\":[1,2,3,4,5],\"fault_tick\":399,\"partition_suspected\":false",
        )
        .expect("write");
        let mut w = RunWatch::new(&dir, &s);
        w.poll().expect("poll");
        let snap = w.snapshot();
        // The 0.510 sample is still being written: the snapshot is the one at 0.5 s.
        assert_eq!(snap.t, 0.5);
        assert_eq!(snap.live, vec![1]);
        assert_eq!(snap.errors.len(), 1);
        assert!((snap.errors[0].1 - 0.5).abs() < 1e-9, "{snap:?}");
        // The membership line is not complete yet.
        assert_eq!(snap.membership, None);
        let mut f = std::fs::OpenOptions::new().append(true).open(dir.join("agent-1.jsonl")).expect("open");
        std::io::Write::write_all(&mut f, b"}\n").expect("append");
        w.poll().expect("poll");
        let snap = w.snapshot();
        assert_eq!(snap.membership, Some((1, vec![1, 2, 3, 4, 5])));
        assert!(snap.events.iter().any(|e| e.1.contains("membership epoch 1")), "{:?}", snap.events);
        // A line that is not an agent event is shown as such, not dropped.
        std::io::Write::write_all(&mut f, b"{\"t\":0.6,\"tick\":600,\"uav\":1,\"event\":\"teleported\"}\n")
            .expect("append");
        w.poll().expect("poll");
        let snap = w.snapshot();
        assert!(
            snap.events.iter().any(|e| e.1.contains("agent-1.jsonl: unreadable line") && e.1.contains("teleported")),
            "{:?}",
            snap.events
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    fn run_meta(mode: &str) -> RunMeta {
        RunMeta {
            scenario: PathBuf::from("fire6.toml"),
            mode: mode.into(),
            prefix: None,
            orchestrator_pid: None,
            bin_dir: None,
            speed: None,
            zenoh_endpoint: None,
            ended: Some(uav_contract::records::Ending::Completed),
        }
    }

    #[test]
    fn a_run_and_the_simulation_of_its_mission_read_the_same() {
        // fire6 cut to 6 s, UAV 6 killed at 3 s: simulated, then the same files as a run's
        // directory would hold them, with the plant's log.
        let base = std::env::temp_dir().join(format!("uav-status-same-{}", std::process::id()));
        let (sim, run) = (base.join("sim"), base.join("run"));
        let _ = std::fs::remove_dir_all(&base);
        let mut s =
            Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/fire6.toml")).expect("fire6");
        s.duration = 6.0;
        let six = uav_contract::ids::UavId::lit(6);
        s.faults = vec![Fault::Kill { uav: six, at: 3.0 }];
        crate::sim::simulate(&s, &sim).expect("simulate");
        run_meta("simulate").write(&sim).expect("run.json");
        std::fs::create_dir_all(&run).expect("dir");
        for e in std::fs::read_dir(&sim).expect("list").flatten() {
            std::fs::copy(e.path(), run.join(e.file_name())).expect("copy");
        }
        run_meta("run").write(&run).expect("run.json");
        let plant = [
            PlantLine {
                t: 3.0,
                tick: 3000,
                event: PlantEvent::AgentDown { uav: six, why: "killed (scheduled)".into() },
            },
            PlantLine {
                t: 6.0,
                tick: 6000,
                event: PlantEvent::Finished {
                    ticks: 6000,
                    wall_s: None,
                    ticks_per_s: None,
                    deadline_misses: 0,
                    stopped: false,
                },
            },
        ];
        let text: String = plant.iter().map(|l| serde_json::to_string(l).expect("line") + "\n").collect();
        std::fs::write(run.join("plant.jsonl"), text).expect("plant.jsonl");
        let snap = |dir: &Path| {
            let mut w = RunWatch::new(dir, &s);
            w.poll().expect("poll");
            w.snapshot()
        };
        let (a, b) = (snap(&sim), snap(&run));
        let rows = uav_contract::records::read_trajectory(&sim.join("trajectory.csv")).expect("read").expect("rows");
        crate::analysis::analyse(&s, &sim).expect("analyse");
        let written = uav_contract::records::read_errors(&sim.join("errors.csv")).expect("read").expect("errors.csv");
        let _ = std::fs::remove_dir_all(&base);
        // The last sample counts in both, with every survivor's error as errors.csv has it.
        let last = rows.last().expect("a row").t;
        assert_eq!((a.t, b.t), (last, last));
        assert_eq!(a.live, vec![1, 2, 3, 4, 5]);
        assert_eq!((&a.live, &a.errors), (&b.live, &b.errors));
        // errors.csv holds them to the micrometre.
        let at_last: Vec<(u16, f64, u16, usize)> =
            written.iter().filter(|r| r.t == last).map(|r| (r.uav, r.pos_err, r.slot, usize::from(r.n))).collect();
        let um = |v: &[(u16, f64, u16, usize)]| -> Vec<(u16, i64, u16, usize)> {
            v.iter().map(|&(u, e, k, n)| (u, (e * 1e6).round() as i64, k, n)).collect()
        };
        assert_eq!(um(&a.errors), um(&at_last));
        // The loss: the plant's agent_down in the run, the scheduled kill in the simulation.
        assert_eq!(a.losses, vec![(3.0, 6)]);
        assert_eq!(a.losses, b.losses);
        assert!(render(&sim, "x", &a).contains("lost UAVs: 6 at 3.000 s"), "{}", render(&sim, "x", &a));
    }
}
