//! Support of the workspace's end-to-end tests (`tests/tests/*.rs`), in two tiers.
//!
//! - **In one process** ([`flight`]): a mission's control law and outcome (formation,
//!   avoidance, control periods, what the survivors of a fault do) are judged on a flight of
//!   the orchestrator's in-process simulation, `uav_orchestrator::sim::simulate`, and its
//!   analysis. `tests/tests/determinism.rs` holds the processes to that simulation byte for
//!   byte, so processes would add nothing to these tests but minutes: `formation.rs`,
//!   `faults.rs`, `avoidance.rs`, `control.rs` (and `sweep.rs`, through the binary).
//! - **As processes** ([`process`]): what only processes show: start-up, kills, SIGKILL, Ctrl-C,
//!   orphans and clean-up (`lifecycle.rs`), transports (`transport.rs`), the impostor
//!   (`security.rs`), allocations of the processes (`allocations.rs`), processes against
//!   `simulate` (`determinism.rs`), the soak (`soak.rs`) and bad input of the binaries
//!   (`bad_input.rs`).
//!
//! Both run in `scripts/test.sh`. The full tier, `scripts/test.sh --full`, adds the tests marked
//! `#[ignore = "full tier: scripts/test.sh --full"]`: every mission the in-process tests judge,
//! flown at full length as processes and compared with `simulate` byte for byte
//! (`missions_as_processes.rs`). In this workspace `#[ignore]` means the full tier and nothing
//! else (`--full` runs cargo's `--include-ignored`).
//!
//! The oracles the tests share (an optimum by brute force, agreement, distances, errors,
//! accelerations) are in [`oracle`], the typed readers of a run directory in [`records`]. Every
//! test gets its own run directory ([`test_dir`]) and every process run its own iceoryx2
//! prefix (the orchestrator picks a fresh one), so tests run in parallel without seeing each
//! other. Waits are bounded by watchdogs ([`watchdog`]) that report on the run when they fire;
//! no test asserts on a wall-clock duration.

pub mod flight;
pub mod mission;
pub mod oracle;
pub mod process;
pub mod records;
pub mod watchdog;

pub use flight::*;
pub use mission::*;
pub use oracle::*;
pub use process::*;
pub use records::*;
pub use watchdog::*;
