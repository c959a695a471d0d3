//! The agent process: the brain wired to iceoryx2.
//!
//! Ports: this UAV's sample subscriber and wake listener (from the plant), its command
//! publisher and ack notifier (to the plant), its share publisher (to whoever is in radio
//! contact), and one share subscriber per *current* radio neighbour. When the plant's sample
//! shows the neighbour set changed, subscriptions to lost neighbours are dropped and new ones
//! opened, so a share of a UAV out of radio contact cannot be received at all.
//!
//! Per tick the agent blocks in a wait set until the plant wakes it (no busy-spinning), takes
//! the newest sample, reads its neighbours' shares into the [`Inbox`], which delivers those
//! the lockstep's rule says this tick hears, steps the brain, publishes share then command,
//! and notifies the plant. Without radio latency (`delay_ticks = 0`) a tick has two hops: the
//! first sample asks only for this tick's share (answered `Shared`), the second for the
//! command, by which time every neighbour's share of this tick is in. It consumes
//! exactly the notification the wait set reported; when it times out and a sample is already
//! there (a lost wake-up), it re-arms its listener and goes on.

use crate::brain::Brain;
use crate::inbox::Inbox;
use crate::log::write_events;
use anyhow::{anyhow, Context, Result};
use iceoryx2::prelude::*;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use uav_contract::ids::UavId;
use uav_contract::ipc::{self, limits, names, BytesService, MsgSubscriber, RunPrefix};
use uav_contract::jsonl::JsonlLog;
use uav_contract::scenario::Scenario;
use uav_contract::wire::agent_to_agent::Share;
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_contract::wire::plant_to_agent::{Hop, Sample};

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
    drop(scenario);
    let id = cfg.id;
    if !id.in_mission(plan.n) {
        anyhow::bail!("--id {id}: the mission has UAVs 1..={}", plan.n);
    }
    let node = ipc::node(&cfg.prefix, &format!("uav-{id}"))?;
    // A previous incarnation of this UAV may have left ports behind.
    let _ = node.try_cleanup_dead_nodes();
    let sample_sub = ipc::subscriber(&node, &names::sample(id), limits::SAMPLE)?;
    let wake = ipc::listener(&node, &names::wake(id))?;
    let mut command = ipc::publisher(&node, &names::command(id), limits::COMMAND)
        .map_err(|e| anyhow!("UAV {id} is already running in this run, a second agent --id {id} is refused ({e})"))?;
    let ack = ipc::notifier(&node, &names::ack(id))?;
    let share_limits = limits::share(plan.n, plan.hardware.delay_ticks);
    let mut share_pub = ipc::publisher(&node, &names::share(id), share_limits)?;
    let mut log = JsonlLog::open(&cfg.run_dir.join(format!("agent-{id}.jsonl"))).context("agent log")?;
    let waitset = ipc::waitset()?;
    let guard = waitset.attach_notification(&wake).map_err(|e| anyhow!("attach: {e:?}"))?;

    let ready = AgentMsg::Ready { uav: id, pid: std::process::id() };
    command.send(&ready)?;
    ack.notify().map_err(|e| anyhow!("ack: {e:?}"))?;

    let mut services: BTreeMap<UavId, BytesService> = BTreeMap::new();
    let mut subs: BTreeMap<UavId, MsgSubscriber> = BTreeMap::new();
    let mut brain: Option<Brain> = None;
    let mut last_sample = Instant::now();
    let mut shares = Vec::new();
    let mut inbox = Inbox::new(id, plan.hardware.delay_ticks);
    let mut bad = BadInput::default();
    let mut last_check = Instant::now();
    let mut preflown = false;
    loop {
        let mut woke = false;
        waitset
            .wait_and_process_once_with_timeout(
                |a| {
                    if a.has_event_from(&guard) {
                        woke = true;
                    }
                    CallbackProgression::Continue
                },
                SAFETY_WAIT,
            )
            .map_err(|e| anyhow!("wait: {e:?}"))?;
        if woke {
            let _ = wake.try_wait(|_| {});
        }
        let Some(sample) = latest_sample(&sample_sub, &mut bad, &mut log, id)? else {
            if brain.is_none() && !preflown {
                // Until the first sample, keep saying we are ready: the plant's subscriber may
                // not have been connected when the first Ready went out.
                command.send(&ready)?;
                ack.notify().map_err(|e| anyhow!("ack: {e:?}"))?;
            }
            if last_sample.elapsed() > PLANT_CHECK && last_check.elapsed() > PLANT_CHECK {
                last_check = Instant::now();
                if !ipc::node_alive(&cfg.prefix, "plant")? {
                    let silent = last_sample.elapsed().as_secs_f64();
                    log.write(&json!({ "event": "plant_gone", "uav": id, "silent_s": silent }))?;
                    anyhow::bail!("UAV {id}: the plant process is gone (no sample for {silent:.1} s)");
                }
            }
            continue;
        };
        if !woke {
            // The sample is there but no wake-up came: re-arm the listener.
            let _ = wake.try_wait(|_| {});
        }
        last_sample = Instant::now();
        if sample.end {
            if let Some(b) = &brain {
                write_events(&mut log, id, sample.tick, sample.t, &[b.stopped()])?;
            }
            return Ok(());
        }
        // Follow the radio: channels to exactly the current neighbours and the links coming up.
        for j in inbox.follow(&sample) {
            let svc = match services.get(&j) {
                Some(s) => s,
                None => {
                    let s = ipc::bytes_service(&node, &names::share(j), share_limits)?;
                    services.entry(j).or_insert(s)
                }
            };
            subs.insert(j, MsgSubscriber::new(svc)?);
        }
        subs.retain(|j, _| inbox.holds(*j));
        if sample.preflight {
            command.send(&AgentMsg::Subscribed { uav: id })?;
            ack.notify().map_err(|e| anyhow!("ack: {e:?}"))?;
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
                share_pub.send(&sh)?;
            }
            command.send(&AgentMsg::Shared { uav: id, tick: sample.tick })?;
            ack.notify().map_err(|e| anyhow!("ack: {e:?}"))?;
            continue;
        }
        // Everything the neighbours sent so far goes to the inbox, which delivers what the
        // lockstep's rule says this tick hears (`crate::inbox`), whichever process ran first.
        for (j, sub) in &subs {
            loop {
                match sub.next::<Share>() {
                    Ok(Some(sh)) if sh.from == *j => inbox.receive(*j, sh),
                    Ok(Some(sh)) => bad.note(
                        &mut log,
                        id,
                        &format!("share channel of UAV {j}"),
                        &format!("claims to be from UAV {}", sh.from),
                    )?,
                    Ok(None) => break,
                    Err(e) => bad.note(&mut log, id, &format!("share channel of UAV {j}"), &e.to_string())?,
                }
            }
        }
        inbox.deliver(&sample, &mut shares);
        let out = b.step(&sample, &shares);
        if let Some(sh) = &out.share {
            share_pub.send(sh)?;
        }
        command.send(&out.command)?;
        ack.notify().map_err(|e| anyhow!("ack: {e:?}"))?;
        write_events(&mut log, id, sample.tick, sample.t, &out.events)?;
    }
}

/// The newest sample from the plant (None: the queue was empty); undecodable samples are
/// logged and skipped.
fn latest_sample(sub: &MsgSubscriber, bad: &mut BadInput, log: &mut JsonlLog, id: UavId) -> Result<Option<Sample>> {
    let mut last = None;
    loop {
        match sub.next::<Sample>() {
            Ok(Some(s)) => last = Some(s),
            Ok(None) => return Ok(last),
            Err(e) => bad.note(log, id, "sample channel", &e.to_string())?,
        }
    }
}

/// Counts rejected input per channel and logs it: every one of the first 8, then every
/// power of two, so a flood of garbage cannot fill the disk.
#[derive(Default)]
struct BadInput {
    count: BTreeMap<String, u64>,
}

impl BadInput {
    fn note(&mut self, log: &mut JsonlLog, id: UavId, channel: &str, problem: &str) -> Result<()> {
        let c = self.count.entry(channel.to_string()).or_default();
        *c += 1;
        if *c <= 8 || c.is_power_of_two() {
            log.write(
                &json!({ "event": "bad_message", "uav": id, "channel": channel, "problem": problem, "count": *c }),
            )?;
        }
        Ok(())
    }
}
