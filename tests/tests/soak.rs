//! A small seeded subset of the soak (`orchestrator soak`, see `scripts/soak.sh` for the full
//! one): one run per fault kind, each judged by its invariant checkers.

use std::time::Duration;
use uav_tests::*;

#[test]
fn one_seeded_run_of_every_fault_kind_passes_its_checks() {
    let dir = test_dir("soak");
    let out = dir.join("soak");
    let base = scenario("fire6-safe");
    let o = orchestrator(
        &[
            "soak",
            "--base",
            base.to_str().expect("utf-8"),
            "--runs",
            "1",
            "--seed",
            "11",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        Duration::from_secs(900),
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "soak failed\n{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    for kind in
        ["kill", "freeze", "twokills", "midreassign", "partition", "plant-kill", "orchestrator-kill", "startkill"]
    {
        assert!(stdout.contains(&format!("| {kind} | 1 | 1 |")), "{kind} missing from the table:\n{stdout}");
    }
    let runs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("soak.json")).expect("soak.json")).expect("json");
    assert_eq!(runs.as_array().map(|a| a.len()), Some(8));
}

#[test]
fn a_soak_seed_replays_the_same_fault_plan() {
    let dir = test_dir("soak-replay");
    let base = scenario("fire6-safe");
    let mut plans = Vec::new();
    for name in ["a", "b"] {
        let out = dir.join(name);
        let o = orchestrator(
            &[
                "soak",
                "--base",
                base.to_str().expect("utf-8"),
                "--kinds",
                "kill",
                "--exact-seed",
                "424242",
                "--out",
                out.to_str().expect("utf-8"),
            ],
            Duration::from_secs(300),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
        plans.push(std::fs::read_to_string(out.join("kill-000").join("mission.toml")).expect("mission"));
        // The same mission flies the same: the trajectories are byte-identical.
        plans.push(
            std::fs::read_to_string(out.join("kill-000").join("run").join("trajectory.csv")).expect("trajectory"),
        );
    }
    assert!(plans[0] == plans[2], "the same seed made different missions");
    assert!(plans[1] == plans[3], "the same seed flew differently");
}
