//! The machine's floor for a lockstep tick: a bare iceoryx2 wake-up chain of a mission's shape.
//!
//! `chain SCENARIO` starts one process per UAV of the mission, wired as the runtime wires them
//! (the same services, limits and event discipline from `uav_transport::iceoryx`, each UAV
//! subscribed to the shares of its radio neighbours at t = 0), and runs the mission's control
//! ticks with no world, no brain and no encoding: per tick (per hop, two hops when the mission
//! has no radio latency) the plant loans, writes and sends a sample of fixed size to every
//! agent and wakes it; each agent waits on its wake listener as the runtime's agent does
//! (`iceoryx::wait_notified`), reads the sample (one read: the subscriber holds the newest) and
//! its neighbours' queued shares up to this tick's (as the runtime's agent in lockstep, no read
//! past it), publishes a share and a command and raises its ack;
//! the plant waits until every agent's command arrived, reading each queue once per round until
//! its command is in (as the runtime's plant stops at an agent's answer). What the runtime spends beyond this,
//! per tick, is its own (controller, world, postcard, logs, the tick rules).
//!
//! It prints one JSON object: `n`, `ticks`, `hops`, `startup_s` (spawn to every agent ready),
//! `wall_s` (the ticks only), `ticks_per_s`, `us_per_tick`.
//! Usage: `chain SCENARIO [--ticks T]` (`--ticks` caps the mission's control ticks).

use clap::Parser;
use iceoryx2::prelude::*;
use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};
use uav_contract::ids::UavId;
use uav_contract::scenario::Scenario;
use uav_transport::iceoryx::{self, limits, names, BytesService, Ipc};
use uav_transport::RunPrefix;

/// Payload sizes (bytes), about the runtime's encoded messages.
const SAMPLE_BYTES: usize = 192;
const SHARE_BYTES: usize = 96;
const COMMAND_BYTES: usize = 48;
/// First byte of the sample that ends the run.
const END: u8 = 0xFF;

#[derive(Parser, Debug)]
#[command(about = "A bare iceoryx2 lockstep chain of a mission's shape: the machine's floor per tick")]
struct Args {
    /// Mission file (TOML): its UAV count, radio graph at t = 0 and control ticks.
    scenario: PathBuf,
    /// Run at most this many control ticks.
    #[arg(long)]
    ticks: Option<u64>,
    /// How the plant waits for a hop's commands, as the runtime's plant (`plant --wait`):
    /// `poll` reads the queues of the agents still awaited and yields its core in between,
    /// `block` sleeps in its wait set until an agent's ack wakes it.
    #[arg(long, value_enum, default_value_t)]
    wait: uav_transport::Wait,
    /// (internal) Run as this UAV's agent.
    #[arg(long, hide = true)]
    agent: Option<u16>,
    /// (internal) The run's iceoryx2 prefix.
    #[arg(long, hide = true)]
    prefix: Option<String>,
}

type Pub = iceoryx2::port::publisher::Publisher<Ipc, [u8], ()>;
type Sub = iceoryx2::port::subscriber::Subscriber<Ipc, [u8], ()>;

fn fail(what: &str, e: impl std::fmt::Debug) -> String {
    format!("{what}: {e:?}")
}

fn publisher(svc: &BytesService, len: usize) -> Result<Pub, String> {
    svc.publisher_builder()
        .initial_max_slice_len(len)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| fail("publisher", e))
}

fn send(p: &Pub, len: usize, first: u8) -> Result<(), String> {
    let s = p.loan_slice_uninit(len).map_err(|e| fail("loan", e))?;
    let s = s.write_from_fn(|i| if i == 0 { first } else { i as u8 });
    s.send().map_err(|e| fail("send", e))?;
    Ok(())
}

fn agent(s: &Scenario, prefix: &RunPrefix, id: UavId) -> Result<(), String> {
    let node = iceoryx::agent_node(prefix, &format!("uav-{id}"), false).map_err(|e| e.0)?;
    let sample = iceoryx::bytes_service(&node, &names::sample(id), limits::SAMPLE).map_err(|e| e.0)?;
    let sample: Sub = sample.subscriber_builder().create().map_err(|e| fail("subscriber", e))?;
    let wake = iceoryx::listener(&node, &names::wake(id)).map_err(|e| e.0)?;
    let command = iceoryx::bytes_service(&node, &names::command(id), limits::COMMAND).map_err(|e| e.0)?;
    let command = publisher(&command, COMMAND_BYTES)?;
    let ack = iceoryx::notifier(&node, &names::ack(id)).map_err(|e| e.0)?;
    let share_limits = limits::share(s.share_subscribers(), s.hardware.delay_ticks);
    let share = iceoryx::bytes_service(&node, &names::share(id), share_limits).map_err(|e| e.0)?;
    let share = publisher(&share, SHARE_BYTES)?;
    let neighbours: Vec<Sub> = s
        .links_at(0.0)
        .neighbours_of(id)
        .map(|j| {
            let svc = iceoryx::bytes_service(&node, &names::share(j), share_limits).map_err(|e| e.0)?;
            svc.subscriber_builder().create().map_err(|e| fail("share subscriber", e))
        })
        .collect::<Result<_, String>>()?;
    // Ready: one ack before the first sample.
    ack.notify().map_err(|e| fail("ack", e))?;
    let mut allocs = uav_contract::alloc_count::Report::from_env();
    let mut tick = 0u64;
    loop {
        // As the runtime's agent waits (`IoxAgent::samples`).
        let woke = iceoryx::wait_notified(&wake, Duration::from_millis(50)).map_err(|e| e.0)?;
        if woke {
            let _ = wake.try_wait(|_| {});
        }
        // One read: the subscriber holds only the newest sample (`limits::SAMPLE`).
        let got = sample.receive().map_err(|e| fail("receive", e))?.map(|m| m.payload()[0]);
        let Some(first) = got else { continue };
        if first == END {
            allocs.emit(&format!("chain agent {id}"));
            return Ok(());
        }
        allocs.tick(tick);
        tick += 1;
        // Every queued share up to this tick's (its first byte is the tick's, as the sample's):
        // as the runtime's agent in lockstep, no read past it.
        for sub in &neighbours {
            while let Some(m) = sub.receive().map_err(|e| fail("receive share", e))? {
                if std::hint::black_box(m.payload()[0]) == first {
                    break;
                }
            }
        }
        send(&share, SHARE_BYTES, first)?;
        send(&command, COMMAND_BYTES, first)?;
        ack.notify().map_err(|e| fail("ack", e))?;
    }
}

struct Plant {
    samples: Vec<Pub>,
    wakes: Vec<iceoryx2::port::notifier::Notifier<Ipc>>,
    commands: Vec<Sub>,
}

/// Runs the chain under a fresh prefix and removes whatever a failed run left of it (only
/// after every port and node of this process is gone).
fn plant(args: &Args, s: &Scenario) -> Result<(), String> {
    let prefix = RunPrefix::unique();
    let r = fly(args, s, &prefix);
    iceoryx::remove_run_files(&prefix);
    println!("{}", r?);
    Ok(())
}

fn fly(args: &Args, s: &Scenario, prefix: &RunPrefix) -> Result<String, String> {
    let n = s.n();
    let node = iceoryx::node(prefix, "plant").map_err(|e| e.0)?;
    let mut p = Plant { samples: Vec::new(), wakes: Vec::new(), commands: Vec::new() };
    let mut acks = Vec::new();
    let mut radio = Vec::new();
    for k in UavId::all(n) {
        let svc = iceoryx::bytes_service(&node, &names::sample(k), limits::SAMPLE).map_err(|e| e.0)?;
        p.samples.push(publisher(&svc, SAMPLE_BYTES)?);
        p.wakes.push(iceoryx::notifier(&node, &names::wake(k)).map_err(|e| e.0)?);
        let svc = iceoryx::bytes_service(&node, &names::command(k), limits::COMMAND).map_err(|e| e.0)?;
        p.commands.push(svc.subscriber_builder().create().map_err(|e| fail("command subscriber", e))?);
        acks.push(iceoryx::listener(&node, &names::ack(k)).map_err(|e| e.0)?);
        radio.push(
            iceoryx::bytes_service(
                &node,
                &names::share(k),
                limits::share(s.share_subscribers(), s.hardware.delay_ticks),
            )
            .map_err(|e| e.0)?,
        );
    }
    let waitset = iceoryx::waitset().map_err(|e| e.0)?;
    let guards = acks
        .iter()
        .map(|l| waitset.attach_notification(l))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| fail("attach", e))?;
    let exe = std::env::current_exe().map_err(|e| fail("own path", e))?;
    let start = Instant::now();
    let mut children: Vec<Child> = UavId::all(n)
        .map(|k| {
            Command::new(&exe)
                .arg(&args.scenario)
                .args(["--agent", &k.to_string(), "--prefix", prefix.as_str()])
                .stdin(std::process::Stdio::null())
                .spawn()
                .map_err(|e| fail("spawn", e))
        })
        .collect::<Result<_, _>>()?;
    let poll_all = |p: &Plant, timeout: Duration| -> Result<(), String> {
        let mut pending = vec![true; n];
        let mut left = n;
        let deadline = Instant::now() + timeout;
        loop {
            for (waiting, command) in pending.iter_mut().zip(&p.commands) {
                // An agent's command is its last message of the tick: one read, as the
                // runtime's plant stops at an agent's answer.
                if *waiting {
                    if let Some(m) = command.receive().map_err(|e| fail("receive command", e))? {
                        std::hint::black_box(m.payload()[0]);
                        *waiting = false;
                        left -= 1;
                    }
                }
            }
            if left == 0 {
                return Ok(());
            }
            if Instant::now() > deadline {
                return Err(format!("tick: {left} of {n} agents did not answer within {timeout:?}"));
            }
            std::thread::yield_now();
        }
    };
    let wait_all = |p: &Plant, what: &str, timeout: Duration| -> Result<(), String> {
        let mut pending = vec![true; n];
        let mut left = n;
        let deadline = Instant::now() + timeout;
        while left > 0 {
            if Instant::now() > deadline {
                return Err(format!("{what}: {left} of {n} agents did not answer within {timeout:?}"));
            }
            let mut fired = Vec::new();
            waitset
                .wait_and_process_once_with_timeout(
                    |a| {
                        for (i, g) in guards.iter().enumerate() {
                            if a.has_event_from(g) {
                                fired.push(i);
                            }
                        }
                        CallbackProgression::Continue
                    },
                    Duration::from_millis(20),
                )
                .map_err(|e| fail("wait", e))?;
            let quiet = fired.is_empty();
            for &i in &fired {
                let _ = acks[i].try_wait(|_| {});
            }
            let look: Vec<usize> = if quiet { (0..n).collect() } else { fired };
            for i in look {
                let mut answered = what == "ready" && !quiet;
                if let Some(m) = p.commands[i].receive().map_err(|e| fail("receive command", e))? {
                    answered = true;
                    std::hint::black_box(m.payload()[0]);
                }
                if answered && pending[i] {
                    pending[i] = false;
                    left -= 1;
                    if quiet {
                        let _ = acks[i].try_wait(|_| {});
                    }
                }
            }
        }
        Ok(())
    };
    wait_all(&p, "ready", Duration::from_secs(120))?;
    let startup_s = start.elapsed().as_secs_f64();
    let ticks = (s.ticks() / s.control_every()).min(args.ticks.unwrap_or(u64::MAX));
    let hops = if s.hardware.delay_ticks == 0 { 2 } else { 1 };
    let t0 = Instant::now();
    let mut allocs = uav_contract::alloc_count::Report::from_env();
    for k in 0..ticks {
        allocs.tick(k);
        for _ in 0..hops {
            for i in 0..n {
                send(&p.samples[i], SAMPLE_BYTES, (k % 200) as u8)?;
                p.wakes[i].notify().map_err(|e| fail("wake", e))?;
            }
            if args.wait == uav_transport::Wait::Poll {
                poll_all(&p, Duration::from_secs(10))?;
            } else {
                wait_all(&p, "tick", Duration::from_secs(10))?;
            }
        }
    }
    let wall_s = t0.elapsed().as_secs_f64();
    allocs.emit("chain plant");
    for i in 0..n {
        send(&p.samples[i], SAMPLE_BYTES, END)?;
        p.wakes[i].notify().map_err(|e| fail("wake", e))?;
    }
    for c in &mut children {
        let _ = c.wait();
    }
    drop(radio);
    Ok(format!(
        "{{\"n\":{n},\"ticks\":{ticks},\"hops\":{hops},\"startup_s\":{startup_s:.3},\"wall_s\":{wall_s:.3},\"ticks_per_s\":{:.1},\"us_per_tick\":{:.2}}}",
        ticks as f64 / wall_s,
        wall_s / ticks as f64 * 1e6
    ))
}

/// Counts heap allocations, reported with `UAV_ALLOC_REPORT` set as the runtime's processes do
/// ([`uav_contract::alloc_count`]): what iceoryx2 itself allocates per tick.
#[global_allocator]
static ALLOC: uav_contract::alloc_count::Counting = uav_contract::alloc_count::Counting;

fn main() {
    let args = Args::parse();
    let s = match Scenario::load(&args.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: {e}", args.scenario.display());
            std::process::exit(2);
        }
    };
    let r = match (args.agent, &args.prefix) {
        (Some(id), Some(prefix)) => RunPrefix::new(prefix)
            .map_err(|e| e.to_string())
            .and_then(|p| UavId::new(id.into()).map_err(|e| e.to_string()).map(|id| (p, id)))
            .and_then(|(p, id)| agent(&s, &p, id)),
        (None, None) => plant(&args, &s),
        _ => Err("--agent and --prefix go together".into()),
    };
    if let Err(e) = r {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
