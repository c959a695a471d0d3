//! A small seeded subset of the soak (`orchestrator soak`, see `scripts/soak.sh` for the full
//! one): one run per fault kind, each judged by its invariant checkers.

use std::path::Path;
use std::time::Duration;
use uav_tests::*;

/// One run of `soak.json` (`uav_orchestrator::soak::SoakRun`), the fields judged here.
#[derive(Debug, serde::Deserialize)]
struct SoakRun {
    kind: String,
    seed: u64,
    plan: String,
    passed: bool,
    problems: Vec<String>,
}

fn soak_json(out: &Path) -> Vec<SoakRun> {
    let text = std::fs::read_to_string(out.join("soak.json")).expect("soak.json");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("soak.json: {e}"))
}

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
    let runs = soak_json(&out);
    let kinds: Vec<&str> = runs.iter().map(|r| r.kind.as_str()).collect();
    assert_eq!(
        kinds,
        ["kill", "freeze", "twokills", "midreassign", "partition", "plant-kill", "orchestrator-kill", "startkill"],
        "one run of every kind"
    );
    for r in &runs {
        assert!(r.passed && r.problems.is_empty(), "{} (seed {}, {}): {:?}", r.kind, r.seed, r.plan, r.problems);
    }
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
        let runs = soak_json(&out);
        assert_eq!(runs.len(), 1, "{runs:?}");
        assert_eq!((runs[0].kind.as_str(), runs[0].seed, runs[0].passed), ("kill", 424242, true), "{runs:?}");
        plans.push(std::fs::read_to_string(out.join("kill-000").join("mission.toml")).expect("mission"));
        // The same mission flies the same: the trajectories are byte-identical.
        plans.push(
            std::fs::read_to_string(out.join("kill-000").join("run").join("trajectory.csv")).expect("trajectory"),
        );
    }
    assert!(plans[0] == plans[2], "the same seed made different missions");
    assert!(plans[1] == plans[3], "the same seed flew differently");
}
