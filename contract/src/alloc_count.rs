//! A counting global allocator for the agent and plant processes: how many heap allocations a
//! process makes on its hot path, measured where it runs (the in-process counterpart is
//! `orchestrator/examples/alloc_count.rs`).
//!
//! Both binaries install [`Counting`] as their global allocator. It forwards every call to the
//! system allocator and adds one relaxed atomic increment per allocation (a steady tick makes
//! none, so the increment costs nothing there). With the environment variable
//! [`REPORT_ENV`] set, a process writes one JSON line to its stderr when the mission ends (the
//! orchestrator keeps it as `agent-K.stderr.log` / `plant.stderr.log` in the run directory):
//! its allocations and bytes from tick [`WARM_UP_TICKS`] to the end, and the ticks that took.
//! `scripts/bench.sh` reads those lines into its allocation table.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

/// The environment variable that asks a process for its allocation report.
pub const REPORT_ENV: &str = "UAV_ALLOC_REPORT";

/// Ticks left out of the count at the start (lists and queues growing to their size).
pub const WARM_UP_TICKS: u64 = 1000;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

/// The system allocator, counting allocations (and reallocations) and their bytes.
pub struct Counting;

// SAFETY: every call is forwarded to the system allocator unchanged; the counters are atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(layout.size() as u64, Ordering::Relaxed);
        // SAFETY: the caller's contract is passed on as is.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(layout.size() as u64, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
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

/// Allocations and bytes allocated so far by this process (zero unless [`Counting`] is its
/// global allocator).
pub fn counts() -> (u64, u64) {
    (ALLOCS.load(Ordering::Relaxed), BYTES.load(Ordering::Relaxed))
}

/// One process's count over its steady ticks, reported when [`REPORT_ENV`] is set.
#[derive(Debug, Default)]
pub struct Report {
    enabled: bool,
    start: Option<(u64, u64, u64)>,
    last_tick: u64,
}

impl Report {
    /// A report that counts only when [`REPORT_ENV`] is set in the environment.
    pub fn from_env() -> Self {
        Self { enabled: std::env::var_os(REPORT_ENV).is_some(), ..Self::default() }
    }

    /// Called once per tick handled: the count starts at tick [`WARM_UP_TICKS`].
    #[inline]
    pub fn tick(&mut self, tick: u64) {
        if !self.enabled {
            return;
        }
        self.last_tick = tick;
        if self.start.is_none() && tick >= WARM_UP_TICKS {
            let (a, b) = counts();
            self.start = Some((tick, a, b));
        }
    }

    /// Writes the report line to stderr, when asked for, in one `write` (processes that share
    /// a stderr pipe, as the bare chain's do, never interleave their lines).
    pub fn emit(&self, who: &str) {
        use std::io::Write;
        if let Some(mut line) = self.line(who) {
            line.push('\n');
            let _ = std::io::stderr().lock().write_all(line.as_bytes());
        }
    }

    /// The report line (None when not asked for): `who` names the process.
    pub fn line(&self, who: &str) -> Option<String> {
        if !self.enabled {
            return None;
        }
        let (a, b) = counts();
        let (from, a0, b0) = self.start.unwrap_or((self.last_tick, a, b));
        let ticks = self.last_tick.saturating_sub(from);
        Some(
            serde_json::json!({
                "alloc_report": who,
                "from_tick": from,
                "ticks": ticks,
                "allocations": a - a0,
                "bytes": b - b0,
            })
            .to_string(),
        )
    }
}
