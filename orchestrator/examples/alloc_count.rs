//! Heap allocations of a whole in-process flight, counted by a wrapping global allocator.
//!
//! Run: `cargo run --release -p uav-orchestrator --example alloc_count -- scenarios/fire6-nofault.toml`
//! (any missions; each flies once with `orchestrator simulate`'s code, into a temporary
//! directory). Prints one row per mission: plant ticks, allocations and bytes allocated, per tick
//! and per UAV-tick, and the wall time. It counts everything the flight does: the world, every
//! brain, the inbox, the logs and trajectory.csv. The hot paths' own share is what a change moves,
//! measured here before and after it.
//!
//! `--sites` also samples one allocation in 997 with its backtrace and prints where they come
//! from (the innermost frames of the project's own crates), with an estimate per UAV-tick: the
//! list to work down when making a hot path allocation-free. The sampling's own allocations are
//! not counted.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);
static SITES: AtomicBool = AtomicBool::new(false);
/// One allocation in this many is traced with `--sites`.
const SAMPLE: u64 = 997;
static SEEN: Mutex<Option<HashMap<String, u64>>> = Mutex::new(None);

thread_local! {
    /// Set while this thread records a sample, whose own allocations are not counted.
    static TRACING: Cell<bool> = const { Cell::new(false) };
}

/// Counts one allocation; with `--sites`, every [`SAMPLE`]th is traced.
fn count(size: usize) {
    if TRACING.with(|t| t.get()) {
        return;
    }
    let n = ALLOCS.fetch_add(1, Ordering::Relaxed);
    BYTES.fetch_add(size as u64, Ordering::Relaxed);
    if SITES.load(Ordering::Relaxed) && n.is_multiple_of(SAMPLE) {
        TRACING.with(|t| t.set(true));
        let site = site(&std::backtrace::Backtrace::force_capture().to_string());
        *SEEN.lock().unwrap().get_or_insert_with(HashMap::new).entry(site).or_default() += 1;
        TRACING.with(|t| t.set(false));
    }
}

/// The innermost three frames of the project's crates (`uav_*`), with their source lines.
fn site(trace: &str) -> String {
    let mut frames = Vec::new();
    let mut lines = trace.lines().peekable();
    while let Some(l) = lines.next() {
        let f = l.trim_start().split_once(": ").map(|(_, f)| f).unwrap_or("");
        if !f.starts_with("uav_") {
            continue;
        }
        let at = match lines.peek() {
            Some(n) if n.trim_start().starts_with("at ") => n.trim_start()[3..].rsplit('/').next().unwrap_or(""),
            _ => "",
        };
        frames.push(format!("{f} ({at})"));
        if frames.len() == 3 {
            break;
        }
    }
    if frames.is_empty() {
        "(outside the project's crates)".into()
    } else {
        frames.join(" <- ")
    }
}

// SAFETY: every call is forwarded to the system allocator unchanged; the counters are atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: the caller's contract is passed on as is.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let sites = args.iter().any(|a| a == "--sites");
    args.retain(|a| a != "--sites");
    let missions: Vec<PathBuf> = args.into_iter().map(PathBuf::from).collect();
    if missions.is_empty() {
        eprintln!("usage: alloc_count [--sites] MISSION.toml [MISSION.toml ...]");
        std::process::exit(2);
    }
    println!(
        "{:<24} {:>5} {:>8} {:>12} {:>10} {:>13} {:>12} {:>8}",
        "mission", "N", "ticks", "allocs", "per tick", "per UAV-tick", "bytes/tick", "wall s"
    );
    for path in missions {
        let s = match uav_contract::scenario::Scenario::load(&path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {}: {e}", path.display());
                std::process::exit(2);
            }
        };
        let dir = std::env::temp_dir().join(format!("uav-alloc-count-{}-{}", std::process::id(), s.name));
        SEEN.lock().unwrap().take();
        SITES.store(sites, Ordering::Relaxed);
        let (a0, b0) = (ALLOCS.load(Ordering::Relaxed), BYTES.load(Ordering::Relaxed));
        let start = std::time::Instant::now();
        let ticks = match uav_orchestrator::sim::simulate(&s, &dir) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("error: {}: {e:#}", path.display());
                std::process::exit(1);
            }
        };
        let wall = start.elapsed().as_secs_f64();
        SITES.store(false, Ordering::Relaxed);
        let (a, b) = (ALLOCS.load(Ordering::Relaxed) - a0, BYTES.load(Ordering::Relaxed) - b0);
        let _ = std::fs::remove_dir_all(&dir);
        let t = ticks.max(1) as f64;
        println!(
            "{:<24} {:>5} {:>8} {:>12} {:>10.1} {:>13.2} {:>12.0} {:>8.2}",
            s.name,
            s.n(),
            ticks,
            a,
            a as f64 / t,
            a as f64 / t / s.n() as f64,
            b as f64 / t,
            wall
        );
        if sites {
            let seen = SEEN.lock().unwrap().take().unwrap_or_default();
            let mut seen: Vec<(String, u64)> = seen.into_iter().collect();
            seen.sort_by(|x, y| y.1.cmp(&x.1).then_with(|| x.0.cmp(&y.0)));
            let per = SAMPLE as f64 / t / s.n() as f64;
            println!("  sampled sites (1 in {SAMPLE}; estimated allocations per UAV-tick):");
            for (site, k) in seen.iter().take(20) {
                println!("  {:>8.3}  {site}", *k as f64 * per);
            }
        }
    }
}
