//! The figures the orchestrator measures from a run's ground truth, each rule written once: the
//! analysis, the checker, `status`, the soak and the figures call these, so two reports of the
//! same run cannot disagree on what a distance or an error is.
//!
//! - [`closest_pairs`] and [`min_separation`]: the minimum UAV-UAV distance over a [`Span`].
//! - [`sample_tick`] and [`slot_error`]: the tracking error of a UAV at a sample, against the
//!   slot it was flying at that sample's control tick.
//!
//! Distances are `sqrt(dx^2 + dy^2)` (not `hypot`, which can differ in the last bit), so the
//! figures of `summary.json` stay what they were.

use uav_brain::formation::{Circle, SlotIndex};
use uav_contract::records::TrajectoryRow;

/// A span of simulated time, both ends included, s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Span {
    /// Start, s.
    pub from: f64,
    /// End, s.
    pub until: f64,
}

impl Span {
    /// The whole run.
    pub const WHOLE: Span = Span { from: f64::NEG_INFINITY, until: f64::INFINITY };

    /// From `from` on, to the end of the run.
    pub fn since(from: f64) -> Self {
        Span { from, until: f64::INFINITY }
    }

    /// Whether `t` lies in the span.
    pub fn contains(&self, t: f64) -> bool {
        t >= self.from && t <= self.until
    }

    /// The span in words, for a run whose first sample is at `start` s: "over the whole run"
    /// or "from 50 s on".
    pub fn describe(&self, start: f64) -> String {
        match (self.from <= start, self.until.is_infinite()) {
            (true, true) => "over the whole run".into(),
            (false, true) => format!("from {} s on", self.from),
            (true, false) => format!("until {} s", self.until),
            (false, false) => format!("over [{}, {}] s", self.from, self.until),
        }
    }
}

/// The closest pair of UAVs at one sample time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// Sample time, s.
    pub t: f64,
    /// Their distance, m.
    pub d: f64,
    /// The lower-listed UAV of the pair (in the sample's row order).
    pub a: u16,
    /// The other.
    pub b: u16,
}

/// The distance between two points, m.
pub fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The closest pair of UAVs at each sample time of `rows` (the rows of `trajectory.csv` in file
/// order: time ascending, one group of rows per sample time); the target (uav 0) is no UAV. A
/// sample with fewer than two UAVs has none. Ties go to the first pair in row order.
pub fn closest_pairs(rows: &[TrajectoryRow]) -> Vec<Closest> {
    let mut out = Vec::new();
    for sample in rows.chunk_by(|a, b| a.t == b.t) {
        let mut best: Option<Closest> = None;
        let uavs: Vec<&TrajectoryRow> = sample.iter().filter(|r| r.uav != 0).collect();
        for (i, x) in uavs.iter().enumerate() {
            for y in &uavs[i + 1..] {
                let d = distance(x.p(), y.p());
                if best.is_none_or(|c| d < c.d) {
                    best = Some(Closest { t: x.t, d, a: x.uav, b: y.uav });
                }
            }
        }
        out.extend(best);
    }
    out
}

/// The minimum UAV-UAV distance over `span`, with its time and pair, from the per-sample
/// closest pairs of [`closest_pairs`]; None when no two UAVs were sampled together in the span.
/// Ties go to the earliest sample.
pub fn min_separation(closest: &[Closest], span: Span) -> Option<Closest> {
    closest.iter().filter(|c| span.contains(c.t)).min_by(|a, b| a.d.total_cmp(&b.d)).copied()
}

/// The control tick a sample at time `t` belongs to: agents log their slots by control tick,
/// and a sample time is a whole number of control periods up to rounding.
pub fn sample_tick(t: f64, control_period: f64) -> u64 {
    (t / control_period + 1e-6).floor() as u64
}

/// A UAV's tracking error at time `t`: its position `p` minus its own slot point (`slot` of an
/// `n`-slot formation `circle` around the target at `p0`), as `[x, y, length]`, m.
pub fn slot_error(circle: &Circle, t: f64, p: [f64; 2], p0: [f64; 2], slot: SlotIndex, n: usize) -> [f64; 3] {
    let q = circle.slot_point(t, slot, n, p0);
    let (ex, ey) = (p[0] - q[0], p[1] - q[1]);
    [ex, ey, (ex * ex + ey * ey).sqrt()]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: f64, uav: u16, x: f64, y: f64) -> TrajectoryRow {
        TrajectoryRow { t, uav, px: x, py: y, vx: 0.0, vy: 0.0 }
    }

    #[test]
    fn the_separation_over_a_span_is_the_closest_pair_of_its_samples_without_the_target() {
        let rows = [
            row(0.0, 0, 0.0, 0.0),
            row(0.0, 1, 0.5, 0.0),
            row(0.0, 2, 5.0, 0.0),
            row(0.0, 3, 8.0, 0.0),
            row(1.0, 0, 0.0, 0.0),
            row(1.0, 1, 0.0, 0.0),
            row(1.0, 2, 0.0, 2.0),
            row(2.0, 1, 0.0, 0.0),
            row(3.0, 1, 0.0, 0.0),
            row(3.0, 3, 0.0, 1.0),
        ];
        let c = closest_pairs(&rows);
        // The target at 0.5 m of UAV 1 is no UAV; at 2 s UAV 1 flew alone.
        assert_eq!(
            c.iter().map(|c| (c.t, c.d, c.a, c.b)).collect::<Vec<_>>(),
            [(0.0, 3.0, 2, 3), (1.0, 2.0, 1, 2), (3.0, 1.0, 1, 3)]
        );
        assert_eq!(min_separation(&c, Span::WHOLE).map(|c| c.d), Some(1.0));
        assert_eq!(min_separation(&c, Span { from: 0.0, until: 1.0 }).map(|c| (c.t, c.d)), Some((1.0, 2.0)));
        assert_eq!(min_separation(&c, Span { from: 1.5, until: 2.5 }), None);
        assert_eq!(Span::since(50.0).describe(0.0), "from 50 s on");
        assert_eq!(Span::since(0.0).describe(0.0), "over the whole run");
    }

    #[test]
    fn a_sample_belongs_to_the_control_tick_it_rounds_to() {
        assert_eq!(sample_tick(0.3, 0.1), 3);
        assert_eq!(sample_tick(0.299_999_999_9, 0.1), 3);
        assert_eq!(sample_tick(0.35, 0.1), 3);
    }
}
