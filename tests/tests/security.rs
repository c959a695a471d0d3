//! No one gets in: a process that tries to publish as a UAV, the plant or the orchestrator of a
//! running mission is refused and changes nothing, and a second agent for a UAV that flies is
//! refused with a clear message.

use std::process::Command;
use std::time::Duration;
use uav_contract::records::PlantEvent;
use uav_tests::*;

#[test]
fn an_impostor_is_refused_and_the_mission_flies_as_if_it_never_came() {
    let dir = test_dir("impostor");
    let sc = shortened(&dir, "fire6-nofault", 10.0, &[]);
    let out = dir.join("run");
    let child = start_paced(&sc, &out, "1");
    eventually_in("the mission flies", &out, Duration::from_secs(60), || {
        std::fs::metadata(out.join("trajectory.csv")).map(|m| m.len() > 1000).unwrap_or(false)
    });
    let pre = prefix(&out);
    // Impersonate UAV 3 (its channels exist and have their owner) while the mission flies.
    let fixture = bin_dir().join("impostor");
    let o = Command::new(&fixture)
        .env("UAV_IMPOSTOR_PREFIX", &pre)
        .env("UAV_IMPOSTOR_UAV", "3")
        .env("UAV_IMPOSTOR_SCENARIO", &sc)
        .output()
        .expect("run the impostor fixture");
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "an impostor publication was accepted:\n{report}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(report.matches("refused").count(), 5, "{report}");
    assert_eq!(report.matches("already has its one publisher").count(), 5, "refused for the right reason: {report}");
    let finished = plant_log(&out).iter().any(|l| matches!(l.event, PlantEvent::Finished { .. }));
    assert!(!finished, "the mission must still fly while the impostor tries");
    // A second agent for UAV 3 is refused, clearly.
    let scenario_arg = sc.to_str().expect("utf-8");
    let second = Command::new(bin_dir().join("agent"))
        .args(["--id", "3", "--scenario", scenario_arg, "--prefix", &pre, "--run-dir", out.to_str().expect("utf-8")])
        .output()
        .expect("run a second agent");
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success());
    assert!(err.contains("UAV 3 is already running") && err.contains("refused"), "{err}");
    let o = wait_run(child, &out, Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The results are those of the undisturbed mission: byte-identical to the simulation.
    let sim = dir.join("sim");
    simulate(&sc, &sim, Duration::from_secs(120));
    assert_same_bytes(&out, &sim, &["trajectory.csv"]);
    let missed = plant_log(&out).iter().filter(|l| matches!(l.event, PlantEvent::DeadlineMissed { .. })).count();
    assert_eq!(missed, 0, "spurious events disturbed the lockstep");
    assert_eq!(plant_finished(&out).1, 0, "deadlines missed");
}
