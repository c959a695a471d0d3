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
    // The whole mission (100 s paced at wall time): the impostor is done long before its end,
    // however loaded the machine; the run is then interrupted.
    let sc = scenario("fire6-nofault");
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
    let tried = trajectory_so_far(&out);
    interrupt_run(child, &out, Duration::from_secs(60));
    // What flew, through the impostor's tries and after, is the undisturbed mission's: byte for
    // byte the start of the simulation's trajectory.
    let sim = dir.join("sim");
    simulate(&sc, &sim, Duration::from_secs(120));
    assert_same_start(&out, &sim, tried);
    let missed = plant_log(&out).iter().filter(|l| matches!(l.event, PlantEvent::DeadlineMissed { .. })).count();
    assert_eq!(missed, 0, "spurious events disturbed the lockstep");
    assert_eq!(plant_finished(&out).1, 0, "deadlines missed");
}

/// The run's Zenoh endpoint, key base and credentials directory, from its run.json.
fn zenoh_run(out: &std::path::Path) -> (String, String, std::path::PathBuf) {
    let meta = uav_contract::records::RunMeta::read(out).expect("run.json");
    let endpoint = meta.zenoh_endpoint.expect("a run over Zenoh records its endpoint");
    let base = format!("uav/{}", meta.prefix.expect("prefix").trim_end_matches('_'));
    (endpoint, base, out.join("tls"))
}

#[test]
fn over_zenoh_no_stranger_and_no_member_gets_what_is_not_theirs_and_the_mission_flies_as_if_they_never_came() {
    let dir = test_dir("zenoh-intruders");
    // The whole mission (100 s paced at wall time): the stranger's three tries and the member's
    // take about 10 s on an idle machine and 25 s or more under CI's load (a 30 s mission once
    // ended before they were done); the run is interrupted once they are.
    let sc = scenario("fire6-nofault");
    let out = dir.join("run");
    let child = start_paced_with(&sc, &out, "1", &["--transport", "zenoh", "--no-plot"]);
    eventually_in("the mission flies", &out, Duration::from_secs(60), || {
        std::fs::metadata(out.join("trajectory.csv")).map(|m| m.len() > 1000).unwrap_or(false)
    });
    let (endpoint, base, certs) = zenoh_run(&out);
    assert!(endpoint.starts_with("tls/"), "TLS by default: {endpoint}");
    // A stranger written with another Zenoh implementation, holding no credentials of the run.
    let stranger = Command::new(python_env())
        .arg(root().join("tests/python/zenoh_stranger.py"))
        .args([&endpoint, &base, certs.join("ca.pem").to_str().expect("utf-8")])
        .output()
        .expect("run the Python stranger");
    let said = String::from_utf8_lossy(&stranger.stdout);
    assert!(
        stranger.status.success(),
        "the stranger heard the run:\n{said}\n{}",
        String::from_utf8_lossy(&stranger.stderr)
    );
    assert_eq!(said.matches("refused at connection").count(), 3, "{said}");
    // A member with UAV 2's valid credentials goes after UAV 3.
    let s = uav_contract::scenario::Scenario::load(&sc).expect("mission");
    let two = uav_contract::ids::UavId::new(2).expect("id");
    let linked = &s.ever_linked()[two.index()];
    let hears = linked.first().expect("UAV 2 has a radio neighbour");
    let member = Command::new(bin_dir().join("zenoh_impostor"))
        .env("UAV_IMPOSTOR_ENDPOINT", &endpoint)
        .env("UAV_IMPOSTOR_KEYS", &base)
        .env("UAV_IMPOSTOR_CERTS", &certs)
        .env("UAV_IMPOSTOR_AS", "2")
        .env("UAV_IMPOSTOR_UAV", "3")
        .env("UAV_IMPOSTOR_HEARS", hears.to_string())
        .output()
        .expect("run the Zenoh impostor fixture");
    let report = String::from_utf8_lossy(&member.stdout);
    assert!(
        member.status.success(),
        "a member got what is not its own:\n{report}\n{}",
        String::from_utf8_lossy(&member.stderr)
    );
    assert_eq!(report.matches("refused: heard 0").count(), 3, "{report}");
    let finished = plant_log(&out).iter().any(|l| matches!(l.event, PlantEvent::Finished { .. }));
    assert!(!finished, "the mission must still fly while the intruders try");
    let tried = trajectory_so_far(&out);
    interrupt_run(child, &out, Duration::from_secs(60));
    // The router refused the member's puts as UAV 3 and its subscriptions, and the plant said so.
    let refused: Vec<String> = plant_log(&out)
        .into_iter()
        .filter_map(|l| match l.event {
            PlantEvent::BadMessage { channel, problem, .. } if channel == "Zenoh access control, uav-2" => {
                Some(problem)
            }
            _ => None,
        })
        .collect();
    for what in [format!("Put (ingress) on {base}/answer/3"), format!("Put (ingress) on {base}/share/3")] {
        assert!(refused.iter().any(|p| p.ends_with(&what)), "no refusal of {what} logged: {refused:?}");
    }
    assert!(
        refused.iter().any(|p| p.contains("Subscriber (ingress)") && p.ends_with(&format!("{base}/sample/3"))),
        "{refused:?}"
    );
    let accepted_bad = plant_log(&out)
        .iter()
        .any(|l| matches!(&l.event, PlantEvent::BadMessage { channel, .. } if channel.starts_with("command channel")));
    assert!(!accepted_bad, "a stray message reached the plant");
    // What flew, through the intruders' tries and after, is the undisturbed mission's: byte for
    // byte the start of the simulation's trajectory.
    let sim = dir.join("sim");
    simulate(&sc, &sim, Duration::from_secs(120));
    assert_same_start(&out, &sim, tried);
}

/// `orchestrator run --transport zenoh --zenoh-certs DIR` with one bad file: exit 2, one line
/// naming the file and the problem, and no run directory.
fn refused_credentials(dir: &std::path::Path, certs: &std::path::Path, what: &str) -> String {
    let out = dir.join(format!("run-{what}"));
    let o = orchestrator(
        &[
            "run",
            scenario("fire6-nofault").to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
            "--transport",
            "zenoh",
            "--zenoh-certs",
            certs.to_str().expect("utf-8"),
        ],
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{what}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{what}: one line: {err}");
    assert!(!out.exists(), "{what}: nothing of the run was made");
    err
}

#[test]
fn bad_credentials_are_named_with_their_file_and_change_nothing() {
    use std::os::unix::fs::PermissionsExt;
    let dir = test_dir("bad-credentials");
    let certs = dir.join("certs");
    let o = orchestrator(
        &["certs", "--out", certs.to_str().expect("utf-8"), "--uavs", "6", "--host", "127.0.0.1"],
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A key others can read.
    let key = certs.join("uav-4.key");
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).expect("chmod");
    let e = refused_credentials(&dir, &certs, "readable-key");
    assert!(e.contains(&format!("{}: the private key is readable by others", key.display())), "{e}");
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    // Too few certificates for the mission.
    let few = dir.join("few");
    let o = orchestrator(
        &["certs", "--out", few.to_str().expect("utf-8"), "--uavs", "5", "--host", "127.0.0.1"],
        Duration::from_secs(60),
    );
    assert!(o.status.success());
    let e = refused_credentials(&dir, &few, "missing");
    assert!(e.contains("uav-6.pem: cannot read the certificate"), "{e}");
    // The CA of another deployment.
    std::fs::copy(few.join("ca.pem"), certs.join("ca.pem")).expect("copy");
    let e = refused_credentials(&dir, &certs, "foreign-ca");
    assert!(e.contains("plant.pem: not issued by the CA in"), "{e}");
    // Plain TCP only when asked for.
    let out = dir.join("run-tcp");
    let o = orchestrator(
        &[
            "run",
            scenario("fire6-nofault").to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
            "--transport",
            "zenoh",
            "--zenoh-endpoint",
            "tcp/127.0.0.1:7447",
        ],
        Duration::from_secs(60),
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("plain tcp/ only with --zenoh-insecure"), "{e}");
    // An agent started by hand with UAV 2's files for UAV 3.
    let a = Command::new(bin_dir().join("agent"))
        .args([
            "--id",
            "3",
            "--scenario",
            scenario("fire6-nofault").to_str().expect("utf-8"),
            "--prefix",
            "uavbadcreds",
            "--run-dir",
        ])
        .arg(&dir)
        .args(["--transport", "zenoh", "--zenoh-endpoint", "tls/127.0.0.1:7447", "--zenoh-ca"])
        .arg(few.join("ca.pem"))
        .arg("--zenoh-cert")
        .arg(few.join("uav-2.pem"))
        .arg("--zenoh-key")
        .arg(few.join("uav-2.key"))
        .output()
        .expect("run an agent");
    let e = String::from_utf8_lossy(&a.stderr);
    assert_eq!(a.status.code(), Some(2), "{e}");
    assert!(e.contains("uav-2.pem: this certificate is for \"uav-2\", not UAV 3's"), "{e}");
}
