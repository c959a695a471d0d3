//! Full tier (`scripts/test.sh --full`): every mission whose outcome `formation.rs`,
//! `faults.rs`, `avoidance.rs` and `control.rs` judge in one process, flown at full length as
//! real processes (plant + one agent per UAV over iceoryx2), must write the same bytes as
//! `orchestrator simulate`: the trajectory, the errors, every agent's log and the summary (but
//! for the one known difference of `simulate`, see [`same_as_in_one_process`]). So every
//! outcome those tests assert holds for the processes too. Each mission is its own test,
//! so they run side by side and a failure names its mission.
//!
//! Each run has a generous tick deadline: a missed deadline on a loaded machine is the one thing
//! that may legitimately change a run, and none may be missed.

use std::path::Path;
use std::time::Duration;
use uav_contract::records::PlantEvent;
use uav_contract::scenario::Scenario;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(1800);

/// Flies `mission` as processes and with `orchestrator simulate`, and compares every output.
///
/// A UAV that leaves on its own (the plant lands its body: `agent_landed`) logs one `stopped`
/// line more as a process than `simulate` writes, and that line's gain is its summary's
/// `final_c`: a difference of `simulate`'s, pinned until `orchestrator/src/sim.rs` writes it
/// too (`uav_tests::assert_leaver_log_is_the_simulation_s_and_a_stopped_line`).
fn same_as_in_one_process(mission: &Path, dir: &Path) {
    let s = Scenario::load(mission).unwrap_or_else(|e| panic!("{e}"));
    let n = s.n() as u16;
    let a = dir.join("run");
    let b = dir.join("sim");
    run_mission(mission, &a, &["--tick-deadline-ms", "20000", "--no-plot"], WATCHDOG);
    simulate(mission, &b, WATCHDOG);
    // The plant process stepped the whole mission, missed no deadline and was not stopped.
    assert_eq!(plant_finished(&a), (s.ticks(), 0, false), "ticks, deadlines missed, stopped early");
    assert_same_bytes(&a, &b, &["trajectory.csv", "errors.csv"]);
    let leavers: Vec<u16> = plant_log(&a)
        .iter()
        .filter_map(|l| match l.event {
            PlantEvent::AgentLanded { uav } => Some(uav.get()),
            _ => None,
        })
        .collect();
    assert_same_agent_logs(&a, &b, (1..=n).filter(|u| !leavers.contains(u)));
    let (mut sa, mut sb) = (summary_json(&a), summary_json(&b));
    for &u in &leavers {
        assert_leaver_log_is_the_simulation_s_and_a_stopped_line(&a, &b, u);
        for s in [&mut sa, &mut sb] {
            s["uavs"][u as usize - 1]["final_c"] = serde_json::Value::Null;
        }
    }
    assert_eq!(sa, sb, "summary.json of the processes and of simulate");
}

macro_rules! as_processes {
    ($($test:ident => $mission:literal,)*) => {$(
        #[test]
        #[ignore = "full tier: scripts/test.sh --full"]
        fn $test() {
            same_as_in_one_process(&scenario($mission), &test_dir($mission));
        }
    )*};
}

// formation.rs
as_processes! {
    fire6_nofault_as_processes_writes_the_bytes_of_the_simulation => "fire6-nofault",
    fire6_static_as_processes_writes_the_bytes_of_the_simulation => "fire6-static",
    switch3_as_processes_writes_the_bytes_of_the_simulation => "switch3",
    moving3_as_processes_writes_the_bytes_of_the_simulation => "moving3",
}

// faults.rs
as_processes! {
    fire6_as_processes_writes_the_bytes_of_the_simulation => "fire6",
    loss3_as_processes_writes_the_bytes_of_the_simulation => "loss3",
    fire6_twokills_as_processes_writes_the_bytes_of_the_simulation => "fire6-twokills",
    fire6_midreassign_as_processes_writes_the_bytes_of_the_simulation => "fire6-midreassign",
    fire6_degraded_as_processes_writes_the_bytes_of_the_simulation => "fire6-degraded",
    fire6_crippled_as_processes_writes_the_bytes_of_the_simulation => "fire6-crippled",
    fire6_rejoin_as_processes_writes_the_bytes_of_the_simulation => "fire6-rejoin",
    fire6_partition_as_processes_writes_the_bytes_of_the_simulation => "fire6-partition",
}

#[test]
#[ignore = "full tier: scripts/test.sh --full"]
fn fire6_losing_its_pinned_uav_as_processes_writes_the_bytes_of_the_simulation() {
    let dir = test_dir("pinloss");
    same_as_in_one_process(&fire6_losing_its_pinned_uav(&dir), &dir);
}

// avoidance.rs
as_processes! {
    obstacle3_as_processes_writes_the_bytes_of_the_simulation => "obstacle3",
    headon3_as_processes_writes_the_bytes_of_the_simulation => "headon3",
    crossing3_as_processes_writes_the_bytes_of_the_simulation => "crossing3",
    twoobstacles3_as_processes_writes_the_bytes_of_the_simulation => "twoobstacles3",
}

#[test]
#[ignore = "full tier: scripts/test.sh --full"]
fn fire6_safe_partitioned_and_shielded_as_processes_writes_the_bytes_of_the_simulation() {
    let dir = test_dir("shield-partition");
    same_as_in_one_process(&fire6_safe_partitioned(&dir, "shielded"), &dir);
}

// control.rs
as_processes! {
    fire6_robust_10ms_as_processes_writes_the_bytes_of_the_simulation => "fire6-robust-10ms",
    fire6_paper_10ms_as_processes_writes_the_bytes_of_the_simulation => "fire6-paper-10ms",
    switch3_2hz_as_processes_writes_the_bytes_of_the_simulation => "switch3-2hz",
    moving3_2hz_as_processes_writes_the_bytes_of_the_simulation => "moving3-2hz",
    loss3_2hz_as_processes_writes_the_bytes_of_the_simulation => "loss3-2hz",
    fire6_robust_noisy_as_processes_writes_the_bytes_of_the_simulation => "fire6-robust-noisy",
    // 65 processes: 64 UAVs at 50 Hz, noisy sensors, bounded motors, barrier avoidance, kills.
    ring64_realistic_as_processes_writes_the_bytes_of_the_simulation => "ring64-realistic",
}
