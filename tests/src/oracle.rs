//! The oracles the tests share, each computed here from the ground truth a run recorded (the
//! plant's `trajectory.csv`, the agents' own logs), not taken from the analysis: the optimum of
//! an assignment by brute force, agreement of the survivors, tracking errors, distances,
//! accelerations, and byte-for-byte equality of two run directories.
//!
//! (The orchestrator's analysis and its checker have brute-force optima of their own, in
//! `orchestrator/src/analysis.rs` and `orchestrator/src/check/tests.rs`; this is the tests
//! crate's one.)

use crate::records::{agent_events, agent_log, error_rows, positions, trajectory};
use std::collections::BTreeMap;
use std::path::Path;
use uav_contract::records::AgentEvent;

/// The least total cost of giving each row its own column, found by trying every way (an
/// oracle for small matrices: rows! ways).
pub fn brute_force_optimum(m: &[Vec<f64>]) -> f64 {
    fn go(m: &[Vec<f64>], r: usize, used: &mut [bool], acc: f64, best: &mut f64) {
        if r == m.len() {
            *best = best.min(acc);
            return;
        }
        for c in 0..m[r].len() {
            if !used[c] {
                used[c] = true;
                go(m, r + 1, used, acc + m[r][c], best);
                used[c] = false;
            }
        }
    }
    let mut best = f64::INFINITY;
    go(m, 0, &mut vec![false; m.first().map_or(0, |r| r.len())], 0.0, &mut best);
    best
}

/// A reassignment one UAV decided, as its log has it (`AgentEvent::Assignment`).
#[derive(Clone, Debug)]
pub struct Decision {
    /// The deciding UAV.
    pub uav: u16,
    /// The control tick of the decision.
    pub tick: u64,
    /// Members in matrix row order.
    pub members: Vec<u16>,
    /// Rows in member order, columns slots 1..=n.
    pub cost_matrix: Vec<Vec<f64>>,
    /// UAV -> slot.
    pub slots: BTreeMap<u16, u16>,
    /// The total cost logged.
    pub cost: f64,
    /// Message rounds the decision took.
    pub rounds: u64,
    /// The agreed fault tick.
    pub fault_tick: u64,
}

impl Decision {
    /// The matrix bit for bit (a forbidden pair is NaN, which equals nothing as a float).
    fn matrix_bits(&self) -> Vec<Vec<u64>> {
        self.cost_matrix.iter().map(|r| r.iter().map(|c| c.to_bits()).collect()).collect()
    }
}

/// Every reassignment UAV `uav` decided, in order.
pub fn decisions(run: &Path, uav: u16) -> Vec<Decision> {
    agent_log(run, uav)
        .into_iter()
        .filter_map(|l| match l.event {
            AgentEvent::Assignment { members, cost_matrix, slots, cost, rounds, fault_tick, .. } => Some(Decision {
                uav,
                tick: l.tick,
                members: members.iter().map(|m| m.get()).collect(),
                cost_matrix,
                slots: slots.iter().map(|(u, s)| (u.get(), *s)).collect(),
                cost,
                rounds,
                fault_tick,
            }),
            _ => None,
        })
        .collect()
}

/// The last assignment each of `survivors` decided. Asserts that they are one and the same
/// (slots, members, the matrix bit for bit), that its members are the survivors, its slots a
/// permutation of 1..=n and its choice the optimum of its matrix by brute force; returns it.
pub fn agreed_assignment(run: &Path, survivors: &[u16]) -> Decision {
    let last: Vec<Decision> = survivors
        .iter()
        .map(|&u| decisions(run, u).pop().unwrap_or_else(|| panic!("UAV {u} logged no assignment")))
        .collect();
    let first = last[0].clone();
    for d in &last {
        assert_eq!(d.slots, first.slots, "UAV {} disagrees with UAV {}", d.uav, first.uav);
        assert_eq!(d.members, first.members, "UAV {} has another member list", d.uav);
        assert!(d.matrix_bits() == first.matrix_bits(), "UAV {} holds another matrix", d.uav);
    }
    assert_eq!(first.members, survivors, "the agreed member set is the survivors");
    let mut slots: Vec<u16> = first.slots.values().copied().collect();
    slots.sort_unstable();
    assert_eq!(slots, (1..=first.members.len() as u16).collect::<Vec<_>>(), "slots are a permutation: {first:?}");
    let chosen: f64 =
        first.members.iter().enumerate().map(|(r, u)| first.cost_matrix[r][first.slots[u] as usize - 1]).sum();
    let best = brute_force_optimum(&first.cost_matrix);
    assert!((chosen - best).abs() < 1e-9, "assignment cost {chosen} is not the optimum {best}");
    assert!((first.cost - chosen).abs() < 1e-9, "logged cost {} is not that of the slots, {chosen}", first.cost);
    first
}

/// Max of `pos_err` per UAV over [from, until), from `errors.csv`.
pub fn max_errors(run: &Path, from: f64, until: f64) -> BTreeMap<u16, f64> {
    let mut m = BTreeMap::new();
    for r in error_rows(run).iter().filter(|r| r.t >= from && r.t < until) {
        let cur = m.entry(r.uav).or_insert(0.0f64);
        *cur = cur.max(r.pos_err);
    }
    m
}

/// Asserts that each of `uavs` has error samples over [from, until) and all are below `limit`.
pub fn assert_errors_below(run: &Path, from: f64, until: f64, limit: f64, uavs: &[u16]) {
    let m = max_errors(run, from, until);
    for u in uavs {
        let e = m.get(u).copied().unwrap_or_else(|| panic!("no error samples of UAV {u} in [{from}, {until}): {m:?}"));
        assert!(e < limit, "UAV {u}: max error {e:.3} m over [{from}, {until}) s not below {limit} m ({m:?})");
    }
}

/// Asserts that exactly UAVs 1..=n have error samples over [from, until), all below `limit`.
pub fn assert_every_error_below(run: &Path, from: f64, until: f64, limit: f64, n: u16) {
    let m = max_errors(run, from, until);
    assert_eq!(m.keys().copied().collect::<Vec<_>>(), (1..=n).collect::<Vec<_>>(), "UAVs with errors: {m:?}");
    assert_errors_below(run, from, until, limit, &(1..=n).collect::<Vec<_>>());
}

/// The smallest distance between two UAVs at any sample time at or after `from`.
pub fn min_uav_distance(run: &Path, from: f64) -> f64 {
    let mut best = f64::INFINITY;
    for (t, rows) in positions(run) {
        if t < from {
            continue;
        }
        let uavs: Vec<_> = rows.iter().filter(|r| r.0 != 0).collect();
        for (i, a) in uavs.iter().enumerate() {
            for b in &uavs[i + 1..] {
                best = best.min((a.1 - b.1).hypot(a.2 - b.2));
            }
        }
    }
    best
}

/// The smallest distance of any UAV to an obstacle at `pos` at t = 0 moving at `vel`.
pub fn min_obstacle_distance(run: &Path, pos: [f64; 2], vel: [f64; 2]) -> f64 {
    let mut best = f64::INFINITY;
    for (t, rows) in positions(run) {
        let o = [pos[0] + vel[0] * t, pos[1] + vel[1] * t];
        for r in rows.iter().filter(|r| r.0 != 0) {
            best = best.min((r.1 - o[0]).hypot(r.2 - o[1]));
        }
    }
    best
}

/// The largest speed change per second of any UAV between two consecutive rows of its
/// trajectory.csv, with the UAV and the time: what its motors and the wind delivered.
pub fn max_acceleration(run: &Path) -> (f64, u16, f64) {
    let mut last: BTreeMap<u16, (f64, f64, f64)> = BTreeMap::new();
    let mut worst = (0.0, 0, 0.0);
    for r in trajectory(run).iter().filter(|r| r.uav != 0) {
        if let Some((t0, vx0, vy0)) = last.insert(r.uav, (r.t, r.vx, r.vy)) {
            let acc = (r.vx - vx0).hypot(r.vy - vy0) / (r.t - t0);
            if acc > worst.0 {
                worst = (acc, r.uav, r.t);
            }
        }
    }
    worst
}

/// Asserts that `files` of run directories `a` and `b` hold the same bytes.
pub fn assert_same_bytes(a: &Path, b: &Path, files: &[&str]) {
    for f in files {
        let ra = std::fs::read(a.join(f)).unwrap_or_else(|e| panic!("{}: {e}", a.join(f).display()));
        let rb = std::fs::read(b.join(f)).unwrap_or_else(|e| panic!("{}: {e}", b.join(f).display()));
        assert!(ra == rb, "{f} of {} differs from {}", a.display(), b.display());
    }
}

/// Asserts that the trajectory.csv of run `a`, which was interrupted, is the start of run
/// `b`'s, which flew the same mission to its end: every row of `a` before its last sample time
/// is `b`'s row of the same place, and there are at least `rows` of them. The last sample time
/// is left out: a stop that lands inside a lockstep tick integrates that tick with the commands
/// in hand, so the state after it is not the undisturbed mission's. Returns how many rows were
/// compared.
pub fn assert_same_start(a: &Path, b: &Path, rows: usize) -> usize {
    let read =
        |d: &Path| std::fs::read_to_string(d.join("trajectory.csv")).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    let (ta, tb) = (read(a), read(b));
    let la: Vec<&str> = ta.lines().collect();
    let lb: Vec<&str> = tb.lines().collect();
    let n = before_last_time(&la);
    assert!(n >= rows, "{} holds {n} rows of trajectory before its last sample time, fewer than {rows}", a.display());
    assert!(
        n <= lb.len(),
        "{} holds more rows ({n}) than the whole mission in {} ({})",
        a.display(),
        b.display(),
        lb.len()
    );
    if let Some(i) = (0..n).find(|&i| la[i] != lb[i]) {
        panic!(
            "trajectory.csv of {} differs from {} at line {}:\n{}\n{}",
            a.display(),
            b.display(),
            i + 1,
            la[i],
            lb[i]
        );
    }
    n
}

/// How many of `lines` (of a trajectory.csv) come before its last sample time's rows.
fn before_last_time(lines: &[&str]) -> usize {
    let time = |l: &str| l.split(',').next().unwrap_or("").to_string();
    let last = lines.last().map(|l| time(l)).unwrap_or_default();
    lines.iter().rposition(|l| time(l) != last).map_or(0, |i| i + 1)
}

/// The rows a flying run has written to its trajectory.csv so far, before its last sample time
/// (a line being written left out): what [`assert_same_start`] will compare at least, once the
/// run is interrupted.
pub fn trajectory_so_far(run: &Path) -> usize {
    let text = std::fs::read_to_string(run.join("trajectory.csv")).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    before_last_time(&lines[..lines.len().saturating_sub(1)])
}

/// Asserts that the agent logs of `uavs` in `a` and `b` are the same, line for line (each line
/// read as its typed record first), naming the first line that differs.
pub fn assert_same_agent_logs(a: &Path, b: &Path, uavs: impl IntoIterator<Item = u16>) {
    for u in uavs {
        // Typed first: a torn or unknown line fails here, naming its file and line.
        assert!(!agent_events(a, u).is_empty(), "agent-{u}.jsonl of {} is empty", a.display());
        agent_log(b, u);
        let text = |dir: &Path| std::fs::read_to_string(dir.join(format!("agent-{u}.jsonl"))).expect("agent log");
        let (ta, tb) = (text(a), text(b));
        let (la, lb): (Vec<&str>, Vec<&str>) = (ta.lines().collect(), tb.lines().collect());
        assert!(
            la == lb,
            "agent-{u}.jsonl of {} differs from {}: first difference at line {:?} of {} and {}",
            a.display(),
            b.display(),
            la.iter().zip(&lb).position(|(x, y)| x != y).map(|i| i + 1),
            la.len(),
            lb.len()
        );
    }
}

/// Asserts that UAV `uav`'s log as processes (run `a`) is its log in `simulate` (run `b`) and
/// one line more, its last: the `stopped` line that an agent process which left the mission on
/// its own (its actuators crippled) logs on the end sample the plant sends it when it lands the
/// body. `simulate` closes that UAV's log without it: a difference of `simulate` from the
/// processes, which is `orchestrator/src/sim.rs`'s to remove (where a counted `leaving` closes
/// the slot) and is pinned here until then.
pub fn assert_leaver_log_is_the_simulation_s_and_a_stopped_line(a: &Path, b: &Path, uav: u16) {
    let (la, lb) = (agent_log(a, uav), agent_log(b, uav));
    assert!(
        la.iter().any(|l| matches!(l.event, AgentEvent::Leaving { .. })),
        "UAV {uav} of {} did not leave",
        a.display()
    );
    let (last, before) = la.split_last().expect("lines");
    assert!(matches!(last.event, AgentEvent::Stopped { .. }), "the process's last line: {last:?}");
    assert!(!lb.iter().any(|l| matches!(l.event, AgentEvent::Stopped { .. })), "simulate logs it now: unpin it");
    let text = |dir: &Path| std::fs::read_to_string(dir.join(format!("agent-{uav}.jsonl"))).expect("agent log");
    let (ta, tb) = (text(a), text(b));
    let before_text: Vec<&str> = ta.lines().take(before.len()).collect();
    assert!(before_text == tb.lines().collect::<Vec<_>>(), "agent-{uav}.jsonl differs before its stopped line");
}
