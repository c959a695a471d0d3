//! The analysis's first job: the figures of a run, from its files and nothing else. Tracking
//! errors per sample (`errors.csv`), each UAV's figures, the distances to the obstacles, the
//! UAV-UAV separation (the orchestrator's one rule, [`crate::measure`]) and the membership
//! changes ([`super::changes`]). Nothing here judges an expectation.

use super::changes;
use super::read::RunFiles;
use super::{UavSummary, CONVERGED_M};
use crate::measure::{closest_pairs, distance, sample_tick, slot_error, Closest};
use std::collections::BTreeMap;
use uav_brain::formation::{Circle, SlotIndex};
use uav_contract::records::{ErrorRow, PlantEvent};
use uav_contract::scenario::{Expectation, Scenario};
use uav_world::World;

/// What was measured.
pub(super) struct Measured {
    /// First and last sample time, s (0 when nothing was sampled).
    pub start_t: f64,
    pub end_t: f64,
    /// `errors.csv`, in trajectory order.
    pub error_rows: Vec<ErrorRow>,
    /// Each UAV's tracking error series (t, m).
    pub per: BTreeMap<u16, Vec<(f64, f64)>>,
    /// The closest UAV pair of every sample.
    pub closest: Vec<Closest>,
    /// Minimum distance of any UAV to each obstacle centre, m (infinite: no UAV was sampled).
    pub min_obs: Vec<f64>,
    /// (t, error) samples of UAVs on the far side of the `far_side_error_below` obstacle.
    pub far_side: Vec<(f64, f64)>,
    pub uavs: Vec<UavSummary>,
    pub changes: Vec<super::MembershipChange>,
    /// (uav, t) of every deadline the plant logged missed.
    pub deadline_misses: Vec<(u16, f64)>,
}

/// Measures the run `f` of `s`.
pub(super) fn measure(s: &Scenario, f: &RunFiles) -> Measured {
    let rows = &f.rows;
    let circle = Circle { radius: s.formation.radius, omega: s.formation.omega };
    let far_obstacle = s.expect.iter().find_map(|e| match e {
        Expectation::FarSideErrorBelow { obstacle, .. } => Some(*obstacle),
        _ => None,
    });
    let mut error_rows: Vec<ErrorRow> = Vec::with_capacity(rows.len());
    let mut min_obs = vec![f64::INFINITY; s.obstacles.len()];
    let mut far_side: Vec<(f64, f64)> = Vec::new();
    for group in rows.chunk_by(|a, b| a.t == b.t) {
        let t = group[0].t;
        let target = group.iter().find(|r| r.uav == 0).map(|r| r.p());
        let tick = sample_tick(t, s.control_period());
        let obstacles: Vec<[f64; 2]> = s.obstacles.iter().map(|o| World::obstacle_at(o, t).0).collect();
        for r in group.iter().filter(|r| r.uav != 0) {
            let p = r.p();
            let flown = f.logs.get(&r.uav).and_then(|log| log.slot_at(tick));
            if let (Some(p0), Some((slot, n))) = (target, flown) {
                // A slot outside the formation (never logged) counts as slot 1, as it always did.
                if let Some(k) = SlotIndex::new(slot).or(SlotIndex::new(1)) {
                    let [ex, ey, e] = slot_error(&circle, t, p, p0, k, n);
                    error_rows.push(ErrorRow { t, uav: r.uav, pos_err: e, err_x: ex, err_y: ey, slot, n: n as u16 });
                    if let Some(o) = far_obstacle.and_then(|k| obstacles.get(k)) {
                        if on_far_side(p, p0, *o) {
                            far_side.push((t, e));
                        }
                    }
                }
            }
            for (k, o) in obstacles.iter().enumerate() {
                min_obs[k] = min_obs[k].min(distance(p, *o));
            }
        }
    }
    let mut per: BTreeMap<u16, Vec<(f64, f64)>> = BTreeMap::new();
    for r in &error_rows {
        per.entry(r.uav).or_default().push((r.t, r.pos_err));
    }
    let end_t = rows.last().map(|r| r.t).unwrap_or(0.0);
    let uavs = uav_summaries(s, f, &per, end_t);
    let deadline_misses: Vec<(u16, f64)> = f
        .plant
        .iter()
        .filter_map(|l| match l.event {
            PlantEvent::DeadlineMissed { uav } => Some((uav.get(), l.t)),
            _ => None,
        })
        .collect();
    let mut changes = changes::membership_changes(s, &f.logs);
    changes::time_changes(
        s,
        &mut changes,
        &changes::Clues { uavs: &uavs, per: &per, plant: &f.plant, missed: &deadline_misses },
    );
    Measured {
        start_t: rows.first().map(|r| r.t).unwrap_or(0.0),
        end_t,
        error_rows,
        per,
        closest: closest_pairs(rows),
        min_obs,
        far_side,
        uavs,
        changes,
        deadline_misses,
    }
}

/// Whether a UAV at `p` is on the far side of the obstacle at `o`, seen from the target at
/// `p0`: their bearings from the target differ by more than a right angle.
fn on_far_side(p: [f64; 2], p0: [f64; 2], o: [f64; 2]) -> bool {
    let bu = (p[1] - p0[1]).atan2(p[0] - p0[0]);
    let bo = (o[1] - p0[1]).atan2(o[0] - p0[0]);
    let mut d = (bu - bo).abs() % (2.0 * std::f64::consts::PI);
    if d > std::f64::consts::PI {
        d = 2.0 * std::f64::consts::PI - d;
    }
    d > std::f64::consts::FRAC_PI_2
}

/// Each UAV's figures: its last presence, its errors over the last 5 s of it, when it stayed
/// below [`CONVERGED_M`], and what its log says (gain, slot, avoidance).
fn uav_summaries(s: &Scenario, f: &RunFiles, per: &BTreeMap<u16, Vec<(f64, f64)>>, end_t: f64) -> Vec<UavSummary> {
    let mut uavs = Vec::new();
    for uav in 1..=s.n() as u16 {
        let series = per.get(&uav).map(Vec::as_slice).unwrap_or(&[]);
        let last_seen = series.last().map(|x| x.0).unwrap_or(0.0);
        let survived = (end_t - last_seen).abs() < 1e-9 && !series.is_empty();
        let final_error = series.last().map(|x| x.1).unwrap_or(f64::NAN);
        let tail: Vec<f64> = series.iter().filter(|x| x.0 >= last_seen - 5.0).map(|x| x.1).collect();
        let max_error_last_5s = tail.iter().copied().fold(f64::NAN, f64::max);
        let rms_error_last_5s = (tail.iter().map(|e| e * e).sum::<f64>() / tail.len().max(1) as f64).sqrt();
        let converged_at = match series.iter().rposition(|x| x.1 >= CONVERGED_M) {
            None => series.first().map(|x| x.0),
            Some(k) if k + 1 < series.len() => Some(series[k + 1].0),
            Some(_) => None,
        };
        let log = f.logs.get(&uav);
        uavs.push(UavSummary {
            uav,
            survived,
            last_seen,
            final_error,
            max_error_last_5s,
            rms_error_last_5s,
            converged_at,
            final_c: log.and_then(|l| l.c),
            slot: log.and_then(|l| l.slots.last()).map(|s| (s.1, s.2)),
            avoidance_manoeuvres: log.map_or(0, |l| l.avoidance),
            shield_interventions: log.map_or(0, |l| l.shield),
        });
    }
    uavs
}
