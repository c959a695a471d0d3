//! The live view: the topics of `run.mcap`, served over the Foxglove WebSocket protocol (the
//! SDK's server, subprotocol `foxglove.sdk.v1`) while a run flies, by tailing the run directory.
//!
//! A [`Tail`] reads what a file gained since the last poll and hands back only whole lines (a
//! line still being written waits for its newline); a file that shrank was started again and
//! is read from its start. The agents' JSONL logs are written line by line and so are current;
//! `trajectory.csv` goes through the plant's buffered writer and lags, and its rows of one
//! sample time may arrive in two reads, so a sample time is published only once a later one
//! has started (or when the view stops). The analysis writes `errors.csv` only after the run,
//! so the live tracking error is computed here the way the analysis does it: from the
//! trajectory and the slot each UAV logged (`started`/`slot`), with the formation reference of
//! `uav_brain::formation`. Nothing is replayed to a client that connects late: the server
//! drops messages no client subscribed to.

use crate::viz::data::{parse_event_line, parse_trajectory_line, scenario_of, Row, Source};
use crate::viz::scene::Topics;
use anyhow::{Context as _, Result};
use foxglove::{Context, WebSocketServer, WebSocketServerHandle};
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use uav_brain::formation::{Circle, SlotIndex};
use uav_contract::scenario::Scenario;

/// How often the files are polled.
pub const POLL: Duration = Duration::from_millis(50);

/// The whole lines a growing file gained since the last read.
#[derive(Debug)]
pub struct Tail {
    path: PathBuf,
    pos: u64,
    partial: Vec<u8>,
    lines_read: usize,
}

impl Tail {
    /// Tails `path` from its start (it need not exist yet).
    pub fn new(path: PathBuf) -> Self {
        Self { path, pos: 0, partial: Vec::new(), lines_read: 0 }
    }

    /// The whole lines added since the last call, each with its 1-based line number.
    pub fn read_lines(&mut self) -> Result<Vec<(usize, String)>> {
        let Ok(mut f) = std::fs::File::open(&self.path) else { return Ok(Vec::new()) };
        let len = f.metadata().with_context(|| format!("cannot stat {}", self.path.display()))?.len();
        if len < self.pos {
            *self = Self::new(std::mem::take(&mut self.path));
        }
        if len == self.pos {
            return Ok(Vec::new());
        }
        f.seek(SeekFrom::Start(self.pos))?;
        let mut buf = Vec::with_capacity((len - self.pos) as usize);
        f.read_to_end(&mut buf).with_context(|| format!("cannot read {}", self.path.display()))?;
        self.pos += buf.len() as u64;
        self.partial.extend_from_slice(&buf);
        let Some(end) = self.partial.iter().rposition(|&b| b == b'\n') else { return Ok(Vec::new()) };
        let whole: Vec<u8> = self.partial.drain(..=end).collect();
        let mut out = Vec::new();
        for l in String::from_utf8_lossy(&whole).lines() {
            self.lines_read += 1;
            if !l.trim().is_empty() {
                out.push((self.lines_read, l.to_string()));
            }
        }
        Ok(out)
    }

    /// The file, for messages.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The tracking error as the analysis defines it, from streamed slots.
#[derive(Debug)]
struct ErrorModel {
    circle: Circle,
    dt: f64,
    slots: BTreeMap<u16, Vec<(u64, u16, usize)>>,
}

impl ErrorModel {
    fn note(&mut self, uav: u16, tick: u64, (slot, n): (u16, usize)) {
        let v = self.slots.entry(uav).or_default();
        v.push((tick, slot, n));
        v.sort_by_key(|x| x.0);
    }

    fn error(&self, r: &Row, target: [f64; 2]) -> Option<f64> {
        let tick = (r.t / self.dt).round() as u64;
        let v = self.slots.get(&r.uav)?;
        let i = v.partition_point(|x| x.0 <= tick);
        let (_, s, n) = *v.get(i.checked_sub(1)?)?;
        let f = self.circle.offset(r.t, SlotIndex::new(s)?, n);
        Some(((r.p[0] - target[0] - f[0]).powi(2) + (r.p[1] - target[1] - f[2]).powi(2)).sqrt())
    }
}

/// A live Foxglove server fed by a run directory.
pub struct Live {
    /// The server and the channels hold only weak references to their context: it lives here.
    _ctx: Arc<Context>,
    server: WebSocketServerHandle,
    topics: Topics,
    trajectory: Tail,
    logs: Vec<(Source, Tail)>,
    pending: Vec<Row>,
    model: ErrorModel,
}

impl Live {
    /// Starts a server on `127.0.0.1:port` (0: any free port) for the run in `dir` of `scenario`.
    pub fn start(dir: &Path, scenario: &Scenario, port: u16) -> Result<Self> {
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name(format!("uav-swarm {}", scenario.name))
            .context(&ctx)
            .bind("127.0.0.1", port)
            .start_blocking()
            .with_context(|| format!("cannot start the Foxglove WebSocket server on port {port}"))?;
        let topics = Topics::new(&ctx, scenario);
        let mut logs = vec![(Source::Plant, Tail::new(dir.join("plant.jsonl")))];
        logs.extend(
            (1..=scenario.n() as u16).map(|u| (Source::Agent(u), Tail::new(dir.join(format!("agent-{u}.jsonl"))))),
        );
        Ok(Self {
            _ctx: ctx,
            server,
            topics,
            trajectory: Tail::new(dir.join("trajectory.csv")),
            logs,
            pending: Vec::new(),
            model: ErrorModel {
                circle: Circle { radius: scenario.formation.radius, omega: scenario.formation.omega },
                dt: scenario.dt,
                slots: BTreeMap::new(),
            },
        })
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// Publishes what the files gained since the last poll; returns the messages published.
    pub fn poll(&mut self) -> Result<usize> {
        let mut sent = 0;
        for (source, tail) in &mut self.logs {
            for (n, line) in tail.read_lines()? {
                let e = parse_event_line(&line, *source, &|| format!("{}:{n}", tail.path().display()))?;
                if let Some((u, slot)) = e.agent().and_then(|(u, a)| Some((u, a.slot()?))) {
                    self.model.note(u, e.tick, slot);
                }
                self.topics.event(&e);
                sent += 1;
            }
        }
        for (n, line) in self.trajectory.read_lines()? {
            if n == 1 && line.starts_with("t,") {
                continue;
            }
            let row = parse_trajectory_line(&line, &|| format!("{}:{n}", self.trajectory.path().display()))?;
            if self.pending.first().is_some_and(|p| p.t != row.t) {
                sent += self.flush();
            }
            self.pending.push(row);
        }
        Ok(sent)
    }

    /// Publishes the held sample time (its rows are complete once a later one started).
    fn flush(&mut self) -> usize {
        let Some(t) = self.pending.first().map(|r| r.t) else { return 0 };
        let rows = std::mem::take(&mut self.pending);
        let mut sent = 3;
        if let Some(target) = rows.iter().find(|r| r.uav == 0).map(|r| r.p) {
            for r in rows.iter().filter(|r| r.uav != 0) {
                if let Some(e) = self.model.error(r, target) {
                    self.topics.error(t, r.uav, e);
                    sent += 1;
                }
            }
        }
        self.topics.frame(t, &rows);
        sent
    }

    /// Polls until `stop` is set, then publishes the last sample time and stops the server.
    pub fn run(mut self, stop: &AtomicBool) -> Result<()> {
        while !stop.load(Ordering::Relaxed) {
            self.poll()?;
            std::thread::sleep(POLL);
        }
        self.poll()?;
        self.flush();
        self.server.stop().wait_blocking();
        Ok(())
    }
}

/// Serves the run in `dir` live on `127.0.0.1:port` until `stop` is set. Waits for the run's
/// `run.json` (written when the run starts) if it is not there yet.
pub fn serve_live(dir: &Path, port: u16, stop: &AtomicBool) -> Result<()> {
    let scenario = loop {
        match scenario_of(dir) {
            Ok(s) => break s,
            Err(_) if !dir.join("run.json").exists() && !stop.load(Ordering::Relaxed) => std::thread::sleep(POLL),
            Err(e) => return Err(e),
        }
    };
    let live = Live::start(dir, &scenario, port)?;
    eprintln!("live view: connect Foxglove to ws://127.0.0.1:{}", live.port());
    live.run(stop)
}

#[cfg(test)]
mod tests {
    use super::Tail;
    use std::io::Write;

    #[test]
    fn tail_hands_back_only_whole_lines_and_restarts_on_a_shorter_file() {
        let dir = std::env::temp_dir().join(format!("uav-tail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.jsonl");
        std::fs::write(&path, "a\nb").unwrap();
        let mut t = Tail::new(path.clone());
        assert_eq!(t.read_lines().unwrap(), vec![(1, "a".to_string())]);
        std::fs::OpenOptions::new().append(true).open(&path).unwrap().write_all(b"c\nd\n").unwrap();
        assert_eq!(t.read_lines().unwrap(), vec![(2, "bc".to_string()), (3, "d".to_string())]);
        assert!(t.read_lines().unwrap().is_empty());
        std::fs::write(&path, "x\n").unwrap();
        assert_eq!(t.read_lines().unwrap(), vec![(1, "x".to_string())]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
