//! `orchestrator sweep`: a small grid over a short fire6, every row from a real in-process run;
//! a grid point that makes a bad mission is refused before anything flies; shards merged equal
//! the whole sweep row for row; a killed sweep resumes with no row lost or repeated; `merge`
//! refuses what is not one sweep; the figures of a one-axis and a two-axis sweep are drawn.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);

/// `sweep.csv`: its header, and each row as column name -> value.
fn sweep_csv(out: &Path) -> (Vec<String>, Vec<BTreeMap<String, String>>) {
    let csv = std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv");
    let mut lines = csv.lines();
    let header: Vec<String> = lines.next().expect("header").split(',').map(str::to_string).collect();
    let rows = lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), header.len(), "a row of {} cells under {header:?}: {l}", cells.len());
            header.iter().cloned().zip(cells.into_iter().map(str::to_string)).collect()
        })
        .collect();
    (header, rows)
}

#[test]
fn a_grid_of_victims_and_periods_gives_one_row_per_run() {
    let dir = test_dir("sweep");
    let sc = shortened(&dir, "fire6", 8.0, &[("at = 50.0", "at = 4.0")]);
    let out = dir.join("grid");
    let o = orchestrator(
        &[
            "sweep",
            sc.to_str().expect("utf-8"),
            "--set",
            "faults[0].uav=5,6",
            "--set",
            "control_period=0.001,0.002",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        WATCHDOG,
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = sweep_csv(&out);
    assert_eq!(rows.len(), 4, "one row per run: {rows:?}");
    assert_eq!(&header[..4], &["run", "faults[0].uav", "control_period", "result"]);
    let grid: Vec<(&str, &str)> =
        rows.iter().map(|r| (r["faults[0].uav"].as_str(), r["control_period"].as_str())).collect();
    assert_eq!(grid, [("5", "0.001"), ("5", "0.002"), ("6", "0.001"), ("6", "0.002")], "the grid, last axis fastest");
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r["run"], i.to_string());
        // Each row is its run: the victim it names is the one its survivors lost.
        let victim: u16 = r["faults[0].uav"].parse().expect("victim");
        let run = out.join(format!("run-{i:04}"));
        assert!(learnt_lost(&run, if victim == 1 { 2 } else { 1 }, victim), "run {i}: UAV {victim} not lost");
        assert_eq!(r["changes"], "1", "run {i}: one membership change");
        assert_eq!((r["agreed"].as_str(), r["optimal"].as_str()), ("true", "true"), "run {i}: agreed and optimal");
    }
}

#[test]
fn a_grid_point_that_breaks_the_mission_is_refused_before_anything_flies() {
    let dir = test_dir("sweep-bad");
    let sc = scenario("fire6");
    let out = dir.join("grid");
    let o = orchestrator(
        &["sweep", sc.to_str().expect("utf-8"), "--set", "faults[0].uav=6,9", "--out", out.to_str().expect("utf-8")],
        WATCHDOG,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("grid point 1 (faults[0].uav=9)") && err.contains("UAV 9 does not exist"), "{err}");
    assert!(!out.join("run-0000").exists(), "nothing flew");
    let o = orchestrator(
        &["sweep", sc.to_str().expect("utf-8"), "--set", "gains.rho", "--out", out.to_str().expect("utf-8")],
        WATCHDOG,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("KEY=VALUES"), "{err}");
}

#[test]
fn runs_that_pass_keep_only_their_mission_when_asked() {
    let dir = test_dir("sweep-keep");
    let sc = shortened(&dir, "fire6", 2.0, &[("at = 50.0", "at = 1.0")]);
    let out = dir.join("grid");
    let o = orchestrator(
        &[
            "sweep",
            sc.to_str().expect("utf-8"),
            "--set",
            "faults[0].uav=5,6",
            "--keep",
            "failed",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        WATCHDOG,
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    let (_, rows) = sweep_csv(&out);
    let results: Vec<&str> = rows.iter().map(|r| r["result"].as_str()).collect();
    assert_eq!(results, ["PASS", "PASS"], "two runs, both passed");
    for i in 0..2 {
        let run = out.join(format!("run-{i:04}"));
        let left: Vec<String> = std::fs::read_dir(&run)
            .expect("run dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(left, vec!["mission.toml".to_string()], "run {i} kept {left:?}");
    }
    let o = orchestrator(&["sweep", sc.to_str().expect("utf-8"), "--set", "x=1", "--keep", "some"], WATCHDOG);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("invalid value 'some' for '--keep"), "{err}");
}

/// `sweep.csv` without its wall-time column (the one cell that differs between two flights of
/// the same row).
fn rows_but_wall(csv: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(csv).unwrap_or_else(|e| panic!("{}: {e}", csv.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let wall = header.iter().position(|h| *h == "wall_s").expect("a wall_s column");
    let strip = |l: &str| {
        let mut c: Vec<&str> = l.split(',').collect();
        c.remove(wall);
        c.join(",")
    };
    std::iter::once(strip(&header.join(","))).chain(lines.map(strip)).collect()
}

fn ok(o: &std::process::Output) -> String {
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    stdout
}

fn refused(o: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{}\n{err}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    err
}

/// A shortened mission with expectations again, for the sweep's columns and figures: the error
/// over the last half second, the assignment, the separation.
fn judged(sc: PathBuf, until: f64) -> PathBuf {
    let mut text = std::fs::read_to_string(&sc).expect("mission");
    text.push_str(&format!(
        "\n[[expect]]\nkind = \"max_error_below\"\nfrom = {:?}\nuntil = {until:?}\nlimit = 100.0\n\n\
         [[expect]]\nkind = \"assignment_agreed\"\n\n[[expect]]\nkind = \"min_uav_distance\"\nlimit = 0.01\n",
        until - 0.5
    ));
    std::fs::write(&sc, text).expect("mission");
    sc
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8")
}

/// The grid the shard tests fly: 6 victims x 2 seeds of a 2 s fire6.
fn grid_args<'a>(sc: &'a Path, out: &'a Path) -> Vec<&'a str> {
    vec!["sweep", s(sc), "--set", "faults[0].uav=1:6:1", "--seeds", "2", "--keep", "none", "--out", s(out)]
}

#[test]
fn shards_merged_equal_the_whole_sweep_row_for_row() {
    let dir = test_dir("sweep-shards");
    let sc = judged(shortened(&dir, "fire6", 2.0, &[("at = 50.0", "at = 1.0")]), 2.0);
    let whole = dir.join("whole");
    ok(&orchestrator(&grid_args(&sc, &whole), WATCHDOG));
    let reference = rows_but_wall(&whole.join("sweep.csv"));
    assert_eq!(reference.len(), 13, "12 rows and the header: {reference:?}");
    assert!(reference[0].starts_with("run,faults[0].uav,seed,result"), "{}", reference[0]);
    // The seeds of a point are its own: both replicas of a victim differ, and every row is a
    // run that flew (a result and an expectation judged).
    let (_, rows) = sweep_csv(&whole);
    assert_ne!(rows[0]["seed"], rows[1]["seed"]);
    assert!(rows.iter().all(|r| r["result"] == "PASS"), "{rows:?}");

    // Three shards in one directory, as a job array on a shared file system writes them.
    let shared = dir.join("shared");
    for i in 0..3 {
        let shard = format!("{i}/3");
        let mut args = grid_args(&sc, &shared);
        args.extend(["--shard", &shard]);
        let out = ok(&orchestrator(&args, WATCHDOG));
        assert!(out.contains(&format!("shard {i}/3: 4 of 12 runs")), "{out}");
        let file = shared.join(format!("shard-{i}-of-3.csv"));
        let runs: Vec<usize> = std::fs::read_to_string(&file)
            .expect("shard file")
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().and_then(|r| r.parse().ok()).expect("run"))
            .collect();
        assert!(runs.iter().all(|r| r % 3 == i), "shard {i} flew {runs:?}");
    }
    assert!(!shared.join("sweep.csv").exists(), "a shard does not merge");
    let out = ok(&orchestrator(&["sweep", "merge", s(&shared)], WATCHDOG));
    assert!(out.contains("12 runs from 1 directory"), "{out}");
    assert_eq!(rows_but_wall(&shared.join("sweep.csv")), reference);

    // Two shards in two directories, as two machines write them, merged elsewhere.
    let (a, b, joined) = (dir.join("a"), dir.join("b"), dir.join("joined"));
    for (i, d) in [(0, &a), (1, &b)] {
        let shard = format!("{i}/2");
        let mut args = grid_args(&sc, d);
        args.extend(["--shard", &shard, "--jobs", "1"]);
        ok(&orchestrator(&args, WATCHDOG));
    }
    // One of the two is not the sweep: runs are missing.
    let err = refused(&orchestrator(&["sweep", "merge", s(&a), "--out", s(&joined)], WATCHDOG));
    assert!(err.contains("6 of 12 runs are missing (run 1, 3, 5"), "{err}");
    // The same shard twice: runs written twice.
    let err = refused(&orchestrator(&["sweep", "merge", s(&a), s(&shared), "--out", s(&joined)], WATCHDOG));
    assert!(err.contains("run 0 is written twice"), "{err}");
    ok(&orchestrator(&["sweep", "merge", s(&a), s(&b), "--out", s(&joined)], WATCHDOG));
    assert_eq!(rows_but_wall(&joined.join("sweep.csv")), reference);
    // A one-axis sweep draws each expectation against its axis.
    for d in [&whole, &joined] {
        for stem in ["sweep-max_err_1_5_2", "sweep-min_uav_dist_from_0", "sweep-agreement_rounds"] {
            for ext in ["svg", "png"] {
                let f = d.join(format!("{stem}.{ext}"));
                assert!(std::fs::metadata(&f).map(|m| m.len() > 1000).unwrap_or(false), "{} not drawn", f.display());
            }
        }
    }
}

#[test]
fn merge_refuses_shards_of_another_grid_or_mission_in_one_line() {
    let dir = test_dir("sweep-merge-refused");
    let sc = shortened(&dir, "fire6", 2.0, &[("at = 50.0", "at = 1.0")]);
    std::fs::create_dir_all(dir.join("other")).expect("dir");
    let other = shortened(&dir.join("other"), "fire6", 2.0, &[("at = 50.0", "at = 1.5")]);
    let fly = |sc: &Path, axis: &str, out: &Path| {
        ok(&orchestrator(
            &["sweep", s(sc), "--set", axis, "--keep", "none", "--shard", "0/2", "--out", s(out)],
            WATCHDOG,
        ))
    };
    let (a, b, c) = (dir.join("a"), dir.join("b"), dir.join("c"));
    fly(&sc, "faults[0].uav=5,6", &a);
    fly(&sc, "faults[0].uav=4,6", &b);
    fly(&other, "faults[0].uav=5,6", &c);
    let err = refused(&orchestrator(&["sweep", "merge", s(&a), s(&b)], WATCHDOG));
    assert!(
        err.contains("is not the same sweep as") && err.contains("axis faults[0].uav has other values (5,6 vs 4,6)"),
        "{err}"
    );
    let err = refused(&orchestrator(&["sweep", "merge", s(&a), s(&c)], WATCHDOG));
    assert!(err.contains("the base mission differs"), "{err}");
    let err = refused(&orchestrator(&["sweep", "merge", s(&dir)], WATCHDOG));
    assert!(err.contains("not a sweep directory (no sweep.toml)"), "{err}");
    // Nor does a sweep fly into another sweep's directory.
    let err = refused(&orchestrator(
        &["sweep", s(&sc), "--set", "faults[0].uav=4,6", "--shard", "1/2", "--out", s(&a)],
        WATCHDOG,
    ));
    assert!(err.contains("holds another sweep (axis faults[0].uav has other values"), "{err}");
    let o = orchestrator(&["sweep", s(&sc), "--set", "x=1", "--shard", "2/2", "--out", s(&c)], WATCHDOG);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--shard \"2/2\": I must be below N"), "{err}");
}

#[test]
fn a_killed_sweep_started_again_flies_only_what_it_lacks() {
    let dir = test_dir("sweep-resume");
    let sc = judged(shortened(&dir, "fire6", 4.0, &[("at = 50.0", "at = 2.0")]), 4.0);
    let whole = dir.join("whole");
    let args = |out: &PathBuf| -> Vec<String> {
        ["sweep", s(&sc), "--set", "faults[0].uav=1:6:1", "--set", "control_period=0.001,0.002", "--seeds", "2"]
            .iter()
            .map(|a| a.to_string())
            .chain(["--keep", "none", "--jobs", "1", "--out", s(out)].iter().map(|a| a.to_string()))
            .collect()
    };
    let a = args(&whole);
    ok(&orchestrator(&a.iter().map(String::as_str).collect::<Vec<_>>(), WATCHDOG));
    let reference = rows_but_wall(&whole.join("sweep.csv"));
    assert_eq!(reference.len(), 25);

    let resumed = dir.join("resumed");
    let a = args(&resumed);
    let mut child = Command::new(bin_dir().join("orchestrator"))
        .args(&a)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start orchestrator");
    let rows_file = resumed.join("shard-0-of-1.csv");
    let written = || std::fs::read_to_string(&rows_file).map(|t| t.lines().count().saturating_sub(1)).unwrap_or(0);
    eventually("two rows written", WATCHDOG, || written() >= 2);
    child.kill().expect("SIGKILL");
    child.wait().expect("reaped");
    let before = written();
    assert!(before < 24, "the kill landed before the end ({before} rows)");
    assert!(!resumed.join("sweep.csv").exists());
    // A kill in the middle of a write leaves a torn last row: it is flown again, not kept.
    let mut f = std::fs::OpenOptions::new().append(true).open(&rows_file).expect("rows");
    std::io::Write::write_all(&mut f, b"23,6,0.002,1234,PA").expect("torn row");
    drop(f);
    let out = ok(&orchestrator(&a.iter().map(String::as_str).collect::<Vec<_>>(), WATCHDOG));
    assert!(
        out.contains(&format!("{} flown", 24 - before)) && out.contains(&format!("({before} found written)")),
        "{out}"
    );
    let merged = rows_but_wall(&resumed.join("sweep.csv"));
    assert_eq!(merged, reference, "no row lost or repeated, each the one-go sweep's");
    // Started once more, nothing is left to fly.
    let out = ok(&orchestrator(&a.iter().map(String::as_str).collect::<Vec<_>>(), WATCHDOG));
    assert!(out.contains("0 flown") && out.contains("(24 found written)"), "{out}");
    // A two-axis sweep draws a heat map per expectation.
    for ext in ["svg", "png"] {
        let f = resumed.join(format!("sweep-max_err_3_5_4-faults_0_uav-control_period.{ext}"));
        assert!(std::fs::metadata(&f).map(|m| m.len() > 1000).unwrap_or(false), "{} not drawn", f.display());
    }
}
