//! Control periods longer than the plant step, flown as real processes: the robust
//! sampled-data protocol holds the paper's missions at 10 ms and at the paper's own 2 Hz, and
//! the paper's law at 10 ms diverges, as its mission file says.

use std::time::Duration;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);

fn passes(name: &str) -> std::path::PathBuf {
    let dir = test_dir(name);
    let out = dir.join("run");
    let stdout = run_mission(&scenario(name), &out, &["--no-plot", "--strict"], WATCHDOG);
    assert!(stdout.contains("result: PASS"), "{stdout}");
    out
}

#[test]
fn fire6_robust_at_10_ms_tracks_agrees_and_wakes_agents_once_per_period() {
    let out = passes("fire6-robust-10ms");
    for (from, until) in [(45.0, 50.0), (95.0, 100.0)] {
        let m = max_errors(&out, from, until);
        assert!(m.values().all(|e| *e < 0.5), "[{from}, {until}): {m:?}");
    }
    // 100 s at 10 ms: the agents computed 10,000 times, the plant stepped 100,000 times.
    let stopped = events(&out, 1, "stopped");
    assert_eq!(stopped.last().and_then(|e| e["tick"].as_u64()), Some(10_000));
    let plant = log_lines(&out.join("plant.jsonl"));
    let finished = plant.iter().find(|l| l["event"] == "finished").expect("finished");
    assert_eq!(finished["ticks"], 100_000);
}

#[test]
fn the_paper_law_at_10_ms_diverges_as_its_file_says() {
    let dir = test_dir("fire6-paper-10ms");
    let out = dir.join("run");
    let stdout = run_mission(&scenario("fire6-paper-10ms"), &out, &["--no-plot"], WATCHDOG);
    assert!(stdout.contains("[PASS] max error over [45, 50) s above 10 m (divergence)"), "{stdout}");
}

#[test]
fn the_three_flight_experiments_hold_at_2_hz() {
    for name in ["switch3-2hz", "moving3-2hz", "loss3-2hz"] {
        passes(name);
    }
}
