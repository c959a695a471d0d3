//! The analysis's last job: the table printed at the end of a run, from the summary alone.

use super::Summary;
use std::fmt::Write as _;

/// A table cell: `-` for none or not finite; a diverged run's huge values in scientific form,
/// so they keep to their column.
fn opt(v: Option<f64>, prec: usize) -> String {
    match v.filter(|x| x.is_finite()) {
        Some(x) if x.abs() >= 1e6 => format!("{x:.2e}"),
        Some(x) => format!("{x:.prec$}"),
        None => "-".into(),
    }
}

/// The table printed at the end of a run.
pub fn render(s: &Summary) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "mission {} ({:.1} s simulated)", s.scenario, s.simulated_s);
    let _ = writeln!(
        o,
        "{:>4} {:>11} {:>9} {:>9} {:>9} {:>10} {:>8} {:>7} {:>6}",
        "UAV", "status", "final", "max 5 s", "RMS 5 s", "< 0.5 m", "gain c", "slot", "avoid"
    );
    let _ = writeln!(
        o,
        "{:>4} {:>11} {:>9} {:>9} {:>9} {:>10} {:>8} {:>7} {:>6}",
        "", "", "err (m)", "err (m)", "err (m)", "since (s)", "", "k/n", "(#)"
    );
    for u in &s.uavs {
        let status = if u.survived { "flying".to_string() } else { format!("gone {:.1} s", u.last_seen) };
        let slot = u.slot.map(|(a, n)| format!("{a}/{n}")).unwrap_or_else(|| "-".into());
        let _ = writeln!(
            o,
            "{:>4} {:>11} {:>9} {:>9} {:>9} {:>10} {:>8} {:>7} {:>6}",
            u.uav,
            status,
            opt(Some(u.final_error), 3),
            opt(Some(u.max_error_last_5s), 3),
            opt(Some(u.rms_error_last_5s), 3),
            opt(u.converged_at, 2),
            opt(u.final_c, 2),
            slot,
            u.avoidance_manoeuvres
        );
    }
    let _ = writeln!(
        o,
        "(error: distance to the UAV's own formation slot; the last 5 s of its flight; \"< 0.5 m since\": from when it stayed below; c: the adaptive coupling gain; slot k of n; avoidance manoeuvres)"
    );
    let shielded: Vec<String> = s
        .uavs
        .iter()
        .filter(|u| u.shield_interventions > 0)
        .map(|u| format!("{} ({})", u.uav, u.shield_interventions))
        .collect();
    if !shielded.is_empty() {
        let _ = writeln!(
            o,
            "safety shield: Algorithm 3's command changed to keep a barrier, by UAV (tracks engaged): {}",
            shielded.join(", ")
        );
    }
    if !s.membership_changes.is_empty() {
        let _ = writeln!(o, "membership changes:");
        let all: Vec<u16> = (1..=s.uavs.len() as u16).collect();
        let secs = |v: Option<f64>| v.map(|x| format!("+{x:.3} s")).unwrap_or_else(|| "-".into());
        let mut prev: Vec<u16> = all.clone();
        for c in &s.membership_changes {
            let lost: Vec<u16> = prev.iter().copied().filter(|u| !c.members.contains(u)).collect();
            let came: Vec<u16> = c.members.iter().copied().filter(|u| !prev.contains(u)).collect();
            let what = match (lost.is_empty(), came.is_empty()) {
                (false, true) => format!("after losing {lost:?}"),
                (true, false) => format!("after {came:?} rejoined"),
                (false, false) => format!("after losing {lost:?} and {came:?} rejoining"),
                (true, true) if c.fault_tick == 0 => "(slots agreed at take-off)".to_string(),
                (true, true) => "(the same members, a new fault tick)".to_string(),
            };
            if !c.superseded {
                prev = c.members.clone();
            }
            let began = match c.fault_s.or((c.fault_tick == 0).then_some(0.0)) {
                Some(t) => format!("at {t:.3} s"),
                None => format!("at an unknown time (times from t_f = {:.3} s)", c.t_f_s),
            };
            let _ = writeln!(
                o,
                "  {} UAVs {what} {began}: detected {}, agreed {} ({} rounds, graph diameter {}), agreed by all: {}, optimal: {}; re-formed (every member within 0.5 m) {}{}",
                c.members.len(),
                secs(c.detected_after_s),
                secs(c.decided_after_s),
                c.rounds,
                c.diameter.map(|d| d.to_string()).unwrap_or_else(|| "- (disconnected)".into()),
                if c.agreed { "yes" } else { "NO" },
                if c.optimal { "yes" } else { "NO" },
                secs(c.reformed_after_s),
                if c.superseded { " (superseded by the next change)" } else { "" }
            );
        }
    }
    let closest = match s.min_uav_distance.filter(|d| d.is_finite()) {
        Some(d) => format!("{d:.3} m"),
        None => "none (no two UAVs flew at once)".into(),
    };
    let _ = writeln!(o, "min UAV-UAV distance over the whole run: {closest}");
    if !s.vehicles.is_empty() {
        let _ = writeln!(o, "MAVLink vehicles (last mode reported):");
        for line in super::vehicles::lines(&s.vehicles) {
            let _ = writeln!(o, "  {line}");
        }
    }
    if !s.deadline_misses.is_empty() {
        let who: Vec<String> = s.deadline_misses.iter().map(|(u, n)| format!("UAV {u}: {n}")).collect();
        let _ = writeln!(
            o,
            "deadline misses: {} (the plant went on without these answers, so this run may differ from `simulate`)",
            who.join(", ")
        );
    }
    for (k, d) in s.min_obstacle_distance.iter().enumerate() {
        let d = if d.is_finite() { format!("{d:.3} m") } else { "none (no UAV was in the world)".into() };
        let _ = writeln!(o, "min distance to obstacle {k} over the whole run: {d}");
    }
    let _ = writeln!(o, "expectations:");
    for v in &s.expectations {
        let _ = writeln!(o, "  [{}] {}: {}", v.status.label(), v.expectation, v.measured);
    }
    if s.ended != "completed" {
        let _ = writeln!(o, "run ended early at {:.2} s: {}", s.simulated_s, s.ended);
    }
    let _ = writeln!(o, "result: {}", s.result);
    o
}
