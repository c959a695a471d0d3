//! Heap allocations of a whole in-process flight, counted by a wrapping global allocator.
//!
//! Run: `cargo run --release -p uav-orchestrator --example alloc_count -- scenarios/fire6-nofault.toml`
//! (any missions; each flies once with `orchestrator simulate`'s code, into a temporary
//! directory). Prints one row per mission: plant ticks, allocations and bytes allocated, per tick
//! and per UAV-tick, and the wall time. It counts everything the flight does: the world, every
//! brain, the inbox, the logs and trajectory.csv. The hot paths' own share is what a change moves,
//! measured here before and after it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded to the system allocator unchanged; the counters are atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(layout.size() as u64, Ordering::Relaxed);
        // SAFETY: the caller's contract is passed on as is.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(new_size as u64, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() {
    let missions: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    if missions.is_empty() {
        eprintln!("usage: alloc_count MISSION.toml [MISSION.toml ...]");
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
    }
}
