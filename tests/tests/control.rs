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

#[test]
fn fire6_robust_holds_with_noisy_sensors_radio_latency_and_bounded_motors() {
    let out = passes("fire6-robust-noisy");
    let m = max_errors(&out, 95.0, 100.0);
    assert!(m.values().all(|e| *e < 0.5), "[95, 100): {m:?}");
    // The motors' bound held: no command above 40 m/s^2 reached a body. The plant's speed
    // changes between trajectory rows stay within the bound plus the wind, whose
    // [8 sin 2t, 0.1 t cos 2t] is at most 12.81 m/s^2 within 100 s.
    let (acc, uav, t) = max_acceleration(&out);
    assert!(acc <= 40.0 + 12.81, "UAV {uav} accelerates at {acc} m/s^2 at {t} s");
}

#[test]
fn states_of_the_same_instant_bring_fire6_close_to_the_continuous_time_figure() {
    // The paper's law at 1 ms with a second hop per tick (delay_ticks = 0): in one process,
    // as the multi-process run writes the same bytes (tests/determinism.rs).
    let dir = test_dir("fire6-nofault-delay0");
    let out = dir.join("sim");
    let sc = scenario("fire6-nofault-delay0");
    let o = orchestrator(
        &["simulate", sc.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8"), "--no-plot", "--strict"],
        WATCHDOG,
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && stdout.contains("result: PASS"), "{stdout}");
    let m = max_errors(&out, 95.0, 100.0);
    assert!(m.values().all(|e| *e < 0.2), "[95, 100): {m:?}");
}

#[test]
fn ring64_flies_from_its_start_line_with_real_airframe_limits_and_no_close_pass() {
    // 65 processes: 64 UAVs at 50 Hz with noisy sensors and 10 m/s^2 motors, reciprocal
    // avoidance from the start line onto the ring, eight kills between 20 and 30 s.
    let out = passes("ring64-realistic");
    let closest = min_uav_distance(&out, 0.0);
    assert!(closest >= 1.0, "two UAVs came within {closest} m");
    let m = max_errors(&out, 55.0, 60.0);
    assert!(m.len() >= 56 && m.values().all(|e| *e < 0.5), "[55, 60): {m:?}");
    let (acc, uav, t) = max_acceleration(&out);
    assert!(acc <= 10.0 + 1e-3, "UAV {uav} accelerates at {acc} m/s^2 at {t} s");
    // The same brains in one process write the same bytes.
    let sim = out.with_file_name("sim");
    simulate(&scenario("ring64-realistic"), &sim, WATCHDOG);
    assert_same_bytes(&out, &sim, &["trajectory.csv", "errors.csv"]);
}
