//! The transport seam: the same agents and plant over Zenoh (TCP on loopback, the plant as the
//! run's router) write the same bytes as the in-process simulation, faults included.

use std::sync::Mutex;
use std::time::Duration;
use uav_contract::records::{Ending, RunMeta};
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);

/// The two tests take turns. The wall-clock one holds a real-time law on two cores, and the
/// Zenoh run's seven processes beside it starved it: by hand, with both in one binary, the
/// wall-clock test failed 1 run in 4 at 0df561f and at 36dc009 (its whole formation 0.35-1.0 m
/// off over [30, 35) s), and once in CI with two UAVs 17-20 m off.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

#[test]
fn a_run_over_zenoh_with_a_kill_and_a_rejoin_matches_the_simulation_byte_for_byte() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = test_dir("zenoh");
    // fire6 cut to 8 s, UAV 6 killed at 3 s and started again at 5 s.
    let faults = "[[faults]]\nkind = \"kill\"\nuav = 6\nat = 3.0\n\n[[faults]]\nkind = \"rejoin\"\nuav = 6\nat = 5.0";
    let sc = shortened(&dir, "fire6", 8.0, &[("[[faults]]\nkind = \"kill\"\nuav = 6\nat = 50.0", faults)]);
    let a = dir.join("zenoh");
    let b = dir.join("sim");
    run_mission(&sc, &a, &["--transport", "zenoh", "--tick-deadline-ms", "20000", "--no-plot"], WATCHDOG);
    assert_eq!(RunMeta::read(&a).expect("run.json").ended, Some(Ending::Completed));
    simulate(&sc, &b, WATCHDOG);
    assert!(learnt_lost(&a, 1, 6), "UAV 6's loss was noticed over Zenoh");
    assert_eq!(starts(&a, 6), 2, "UAV 6 started twice");
    assert_same_bytes(&a, &b, &["trajectory.csv", "errors.csv"]);
    assert_same_agent_logs(&a, &b, [1, 4, 6]);
    assert_eq!(plant_finished(&a), (8_000, 0, false), "ticks, deadline misses, stopped");
}

#[test]
fn on_the_wall_clock_fire6_robust_at_10_ms_holds_as_in_lockstep() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // fire6-robust-10ms without its fault, 35 s of real time: the plant integrates in real
    // time with each agent's newest command, each agent uses what its neighbours last sent.
    let dir = test_dir("wall-clock");
    let sc = shortened(&dir, "fire6-robust-10ms", 35.0, &[("[[faults]]\nkind = \"kill\"\nuav = 6\nat = 50.0\n", "")]);
    let a = dir.join("wall");
    run_mission(&sc, &a, &["--clock", "wall", "--no-plot"], WATCHDOG);
    assert_eq!(RunMeta::read(&a).expect("run.json").ended, Some(Ending::Completed));
    let wall = max_errors(&a, 30.0, 35.0);
    assert_eq!(wall.len(), 6, "{wall:?}");
    assert!(wall.values().all(|e| *e < 0.5), "wall clock, [30, 35): {wall:?}");
    // The same law as in lockstep: no UAV's error worse than in the in-process run by more than
    // a few cm. Only worse counts: the errors still decay over [30, 35) s and, on the wall
    // clock, shares are as fresh as the scheduling makes them, so a loaded machine can also
    // make them smaller (0.149 m against 0.254 m once, when it ran beside the Zenoh test).
    let b = dir.join("sim");
    simulate(&sc, &b, WATCHDOG);
    let sim = max_errors(&b, 30.0, 35.0);
    for (u, e) in &wall {
        assert!(*e < sim[u] + 0.1, "UAV {u}: wall clock {e}, lockstep {}", sim[u]);
    }
}
