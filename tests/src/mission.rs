//! Where a test's files go and the missions it flies: the shipped ones, variants of them, and
//! the few variants that a test in one process and its full-tier twin as processes share.

use std::path::{Path, PathBuf};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A shipped scenario file.
pub fn scenario(name: &str) -> PathBuf {
    root().join("scenarios").join(format!("{name}.toml"))
}

/// A fresh, unique, empty directory for one test, under `target/e2e` (which `scripts/test.sh`
/// empties first).
pub fn test_dir(name: &str) -> PathBuf {
    let base = root().join("target").join("e2e");
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let d = base.join(format!("{name}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&d).expect("create test dir");
    d
}

/// Writes a variant of a shipped scenario with some `key = value` lines replaced.
pub fn variant(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(scenario(name)).expect("scenario");
    for (from, to) in edits {
        assert!(text.contains(from), "{name}: no {from:?} to replace");
        text = text.replacen(from, to, 1);
    }
    let p = dir.join(format!("{name}-variant.toml"));
    std::fs::write(&p, text).expect("write variant");
    p
}

/// A shipped scenario cut to `seconds`, without its expectations (whose windows may lie past
/// the new end), with some further `key = value` edits.
pub fn shortened(dir: &Path, name: &str, seconds: f64, edits: &[(&str, &str)]) -> PathBuf {
    let full = std::fs::read_to_string(scenario(name)).expect("scenario");
    let mut text = full.split("[[expect]]").next().expect("text").to_string();
    let dur = text.lines().find(|l| l.starts_with("duration = ")).expect("duration line").to_string();
    text = text.replacen(&dur, &format!("duration = {seconds:?}"), 1);
    for (from, to) in edits {
        assert!(text.contains(from), "{name}: no {from:?} to replace");
        text = text.replacen(from, to, 1);
    }
    let p = dir.join(format!("{name}-{seconds}s.toml"));
    std::fs::write(&p, text).expect("write shortened scenario");
    p
}

/// fire6 with UAV 1, the one UAV that sees the fire, killed at 50 s instead of UAV 6: UAV 4's
/// backup sensor covers for it.
pub fn fire6_losing_its_pinned_uav(dir: &Path) -> PathBuf {
    variant(dir, "fire6", &[("uav = 6\nat = 50.0", "uav = 1\nat = 50.0")])
}

/// fire6-safe cut into two components (links 2-3 and 6-1 at 12.5 s: {1, 2} and {3, 4, 5, 6}),
/// flown to 42 s with avoidance `method`. Both components re-form on the same circle, so their
/// UAVs keep crossing: Algorithm 3 (`geometric`) steers around one conflict at a time and lets
/// UAVs 1 and 4 pass 0.75 m apart at 32.2 s; `shielded` keeps every pair 1.49 m apart. (Cut at
/// 13.552 s, a case of the soak, Algorithm 3 let 2 and 5 pass 0.43 m apart until the robust
/// protocol's re-formation pin, docs/CONTROL.md, made the components re-form faster; of the cut
/// times 9.8-14.5 s that pin leaves few where Algorithm 3 alone comes within 1 m.)
pub fn fire6_safe_partitioned(dir: &Path, method: &str) -> PathBuf {
    let cut = |a: u16, b: u16| format!("[[faults]]\nkind = \"link_cut\"\nedge = [{a}, {b}]\nat = 12.5\nuntil = 42.0\n");
    let faults = format!("{}\n{}", cut(2, 3), cut(6, 1));
    let edits = [
        ("[[faults]]\nkind = \"kill\"\nuav = 6\nat = 50.0\n", faults.as_str()),
        ("method = \"shielded\"", &format!("method = \"{method}\"")),
    ];
    let path = dir.join(format!("{method}.toml"));
    std::fs::rename(shortened(dir, "fire6-safe", 42.0, &edits), &path).expect("rename");
    path
}

/// ring16 from its start line with `assign_at_start` (slots agreed at take-off), 8 s, no kills.
pub fn ring16_assigned_at_take_off(dir: &Path) -> PathBuf {
    let edits = [
        ("omega = 0.05", "omega = 0.05\nassign_at_start = true"),
        ("[random_kills]\ncount = 2\nfrom = 20.0\nuntil = 30.0\nseed = 2026\nspare = [1]\n", ""),
    ];
    shortened(dir, "ring16", 8.0, &edits)
}
