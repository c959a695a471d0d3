//! The short human table of a [`CheckReport`].

use super::*;
use std::fmt::Write as _;

fn word(o: Outcome) -> &'static str {
    match o {
        Outcome::Pass => "ok",
        Outcome::Fail => "FAIL",
        Outcome::NotMeasured => "n/m",
    }
}

fn num(v: Option<f64>, prec: usize) -> String {
    v.map(|x| format!("{x:.prec$}")).unwrap_or_else(|| "-".into())
}

/// A short table of the report.
pub fn render_check(r: &CheckReport) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "check {} ({:.1} s simulated)", r.scenario, r.simulated_s);
    let _ = writeln!(
        o,
        "{:<22} {:>7} {:>4} {:<11} {:>5} {:>6} {:>20} {:>8} {:>8} {:>9}",
        "view (out)", "t_f", "n", "agreement", "slots", "flown", "optimal gap/tol m", "row_dev", "min_d m", "reconv s"
    );
    let n_all = r.epochs.first().map(|e| e.n).unwrap_or(0);
    for e in &r.epochs {
        let out: Vec<String> = (1..=n_all as u16).filter(|u| !e.members.contains(u)).map(|u| u.to_string()).collect();
        let mut name =
            if e.agreement == Agreement::Initial { "initial".to_string() } else { format!("-{}", out.join(",")) };
        if name.len() > 22 {
            name = format!("{}..", &name[..20]);
        }
        let opt = &e.optimality;
        let gap = match opt.outcome {
            Outcome::NotMeasured => "n/m".to_string(),
            o => format!("{} {}/{}", word(o), num(opt.gap_m, 4), num(opt.tolerance_m, 3)),
        };
        let rc = match (e.reconvergence.outcome, e.reconvergence.seconds) {
            (Outcome::Pass, Some(s)) => format!("{s:.2}"),
            (o, _) => word(o).to_string(),
        };
        let _ = writeln!(
            o,
            "{:<22} {:>7} {:>4} {:<11} {:>5} {:>6} {:>20} {:>8} {:>8} {:>9}",
            name,
            e.fault_tick,
            e.n,
            format!("{:?}", e.agreement).to_lowercase(),
            word(e.slot_map.outcome),
            word(e.slots_flown.outcome),
            gap,
            num(opt.max_row_deviation_m, 4),
            num(e.min_uav_distance, 3),
            rc
        );
    }
    if r.epochs.len() <= 1 {
        let _ = writeln!(o, "no membership change: agreement, optimality and re-convergence not measured");
    }
    let _ = writeln!(o, "separation: {} ({})", word(r.separation.finding.outcome), r.separation.finding.detail);
    for x in &r.reincarnations {
        let _ = writeln!(
            o,
            "reincarnated UAV {} at tick {}: {} ({})",
            x.uav,
            x.tick,
            word(x.finding.outcome),
            x.finding.detail
        );
    }
    for n in &r.notes {
        let _ = writeln!(o, "note: {n}");
    }
    for f in &r.failures {
        let _ = writeln!(o, "FAIL {f}");
    }
    let v = match r.verdict {
        Outcome::Pass => "PASS",
        Outcome::Fail => "FAIL",
        Outcome::NotMeasured => "NOT MEASURED (no membership change)",
    };
    let _ = writeln!(o, "check: {v}");
    o
}
