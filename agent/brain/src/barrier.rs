//! Reciprocal collision avoidance by safety barriers: the alternative to the paper's geometric
//! Algorithm 3 ([`crate::avoidance`]) for dense swarms with bounded motors
//! (`[avoidance] method = "barrier"`).
//!
//! # Why a second method
//! Algorithm 3 steers one UAV around one conflict at a time and replaces the formation command
//! while it does. In a swarm of 64 UAVs converging from a line onto a ring under a 10 m/s^2
//! motor bound, conflicts overlap: a UAV dodging one neighbour turns into another, both dodge
//! to their right and meet again. Measured in-process (ring64 at 20 ms, noise, bound): UAVs
//! passed within 0.02-0.53 m of each other for every combination of safety radius
//! (1.5-2.5 m), TCPA threshold (2-5 s) and PN gain (3, 5) tried. The cause is structural:
//! nothing in it shares the manoeuvre between the two UAVs of a pair.
//!
//! # The method
//! Safety barrier certificates for double integrators (Wang, Ames and Egerstedt, IEEE T-RO
//! 2017), decentralized and reciprocal. For a track `j` at relative position `dp = p_i - p_j`,
//! relative velocity `dv = v_i - v_j`, distance `d = |dp|` and safety distance `D` (the same
//! [`effective_radius`] as Algorithm 3), the barrier
//!
//! `h = sqrt(2 A (d - D)) + (dp . dv) / d`
//!
//! is non-negative while the pair can still stop closing before `D` by braking with the
//! joint deceleration `A` along the line of sight. Keeping `h' >= -gamma h` keeps `h >= 0`,
//! hence `d >= D`. Written out, with `du = u_i - u_j`, that is one half-plane in the
//! acceleration:
//!
//! `-dp . du <= b = gamma h d + A (dp . dv) / sqrt(2 A (d - D)) + |dv|^2 - (dp . dv)^2 / d^2`.
//!
//! Each UAV enforces its share of it on its own acceleration, `-dp . u_i <= share * b`: half
//! for another UAV (which enforces the other half, as it runs the same code), all of it for an
//! obstacle (`u_j = 0`). `A` is [`BRAKE_SHARE`] of the motor bound of the UAV, twice that for
//! a UAV pair; the rest of the bound is left for the formation and the other constraints.
//! The command is the acceleration closest to the formation's (the nominal) that meets every
//! half-plane and the motor bound `|u| <= a_max`: a quadratic programme in two variables,
//! solved exactly by [`closest_feasible`] (incremental, Seidel style: when the optimum so far
//! violates the next half-plane, the new optimum lies on its boundary line, a one-dimensional
//! problem). The constraints go in order of urgency (smallest `h` first); one that cannot be
//! met together with the more urgent ones is left out, so the most urgent conflicts win.
//!
//! Away from any conflict every half-plane holds with room and the nominal passes unchanged;
//! near one the command changes only as much as the barrier needs, continuously, so the
//! formation keeps pulling the UAV along while it yields. Inside a safety circle (`d <= D`,
//! where `h` is undefined) the command is the motor bound straight out of every circle, as in
//! Algorithm 3.
//!
//! # Events
//! A track is engaged while its half-plane binds (the command lies on it, or it had to be
//! left out) and released after [`RELEASE_S`] without binding; [`AvoidanceEvent::Start`] and
//! [`AvoidanceEvent::End`] (with the minimum distance while engaged) book-keep it, up to
//! [`crate::avoidance::MAX_ENGAGED`] tracks. `active` means the command differs from the
//! nominal: the brain freezes its adaptive states then, as under Algorithm 3.
//!
//! # As a shield over Algorithm 3 (`method = "shielded"`)
//! [`Barrier::shield`] filters another law's command instead of the formation's: the brain
//! runs Algorithm 3 first (its manoeuvre where it engages, the formation's command elsewhere)
//! and hands the result to [`Barrier::step`] as the nominal. It counts on braking with
//! [`BRAKE_SHARE`] of the avoidance saturation `max_accel` (the acceleration Algorithm 3 itself
//! commands), pushes out of a circle with that saturation, and bounds the command only by the
//! motors (not at all when they are unbounded), so a formation command beyond `max_accel`
//! passes unchanged wherever no barrier binds. It binds when a pair can no longer stop closing
//! before the safety distance: in Algorithm 3's own single conflicts rarely, in the overlapping
//! ones it was not built for (a UAV dodging one neighbour into a third) it keeps the
//! separation. Measured in-process: fire6-safe partitioned into two formations on one circle
//! (links 2-3 and 6-1 cut at 10-15 s, 100 runs), Algorithm 3 alone let two UAVs pass within
//! 0.02-0.99 m in 24 runs; shielded, the closest of all 100 was 1.32 m. It cannot repair
//! Algorithm 3 where that fails as a whole: in the dense ring64-realistic (noise seeds 1-15)
//! Algorithm 3's manoeuvres keep the formation from converging (11 seeds), and 4 seeds pass
//! within 1 m (0.32 m: a UAV running at 28 m/s entered the sensing range closing at 24 m/s,
//! beyond any law's stopping distance), where the barrier alone keeps 1.49-1.54 m in all 15. The brain logs the shield's
//! engagements apart from Algorithm 3's (`shield_start`, `shield_end`).
//!
//! # Limits
//! The guarantee of the continuous-time barrier assumes every UAV meets its half, motors that
//! deliver the command and a command updated continuously. Here the command is held for a
//! control period (0.02 s at 50 Hz: the barrier's rate [`GAMMA`] is kept well below one over
//! that), neighbours' states are the plant's tracks (true states; the own state is the noisy
//! estimate) and a disturbance the UAV has not cancelled acts on top of the command. Several
//! half-planes that cannot all be met are resolved by urgency, not jointly. A symmetric
//! standoff (two UAVs whose nominals push straight into each other) can stall both on the
//! line; the rotating slots and sensor noise break it in the missions shipped.

use crate::avoidance::{
    assess, effective_radius, AvoidanceEvent, AvoidanceOutput, AvoidanceParams, Track, TrackId, MAX_ENGAGED,
};

/// Fraction of the motor bound a UAV counts on for braking in the barrier.
pub const BRAKE_SHARE: f64 = 0.5;
/// Rate of the barrier's class-K function `gamma h`, 1/s.
pub const GAMMA: f64 = 2.0;
/// A track is released after this long without its half-plane binding, s.
pub const RELEASE_S: f64 = 0.5;
const EPS: f64 = 1e-9;
/// At most this many half-planes (the nearest tracks by urgency) shape one command.
pub const MAX_PLANES: usize = 16;

type V2 = [f64; 2];

fn dot(a: V2, b: V2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
fn norm(a: V2) -> f64 {
    a[0].hypot(a[1])
}
fn finite(a: V2) -> bool {
    a[0].is_finite() && a[1].is_finite()
}

/// One half-plane `n . u <= c` of the acceleration, `n` a unit vector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfPlane {
    pub n: V2,
    pub c: f64,
}

/// The acceleration closest to `want` with `|u| <= bound` that meets the half-planes in order.
/// A half-plane beyond the bound on its own (`c < -bound`: more braking than the motors have)
/// is tightened to the bound, so the UAV brakes as hard as it can along it; one that cannot
/// be met together with the earlier ones is left out. Returns the command and, per
/// half-plane, whether the command meets it as given.
pub fn closest_feasible(want: V2, bound: f64, planes: &[HalfPlane], met: &mut Vec<bool>) -> V2 {
    met.clear();
    let mut u = want;
    let n = norm(u);
    if n > bound {
        u = [u[0] * bound / n, u[1] * bound / n];
    }
    // (n, c as enforced) of every half-plane kept so far.
    let mut kept: [Option<HalfPlane>; MAX_PLANES] = [None; MAX_PLANES];
    for (k, given) in planes.iter().enumerate() {
        let p = HalfPlane { n: given.n, c: given.c.max(-bound) };
        if dot(p.n, u) <= p.c + EPS {
            if k < MAX_PLANES {
                kept[k] = Some(p);
            }
            continue;
        }
        // On the boundary line u = c n + t d, d = perp(n): bound on t from the circle ...
        let base = [p.c * p.n[0], p.c * p.n[1]];
        let d = [-p.n[1], p.n[0]];
        let half = (bound * bound - p.c * p.c).max(0.0).sqrt();
        let (mut lo, mut hi) = (-half, half);
        // ... and from every half-plane kept before it.
        let mut ok = true;
        for q in kept[..k.min(MAX_PLANES)].iter().flatten() {
            let a = dot(q.n, d);
            let r = q.c - dot(q.n, base);
            if a.abs() < EPS {
                if r < -EPS {
                    ok = false;
                    break;
                }
            } else if a > 0.0 {
                hi = hi.min(r / a);
            } else {
                lo = lo.max(r / a);
            }
        }
        if !ok || lo > hi + EPS {
            continue;
        }
        let t = dot([want[0] - base[0], want[1] - base[1]], d).clamp(lo, hi.max(lo));
        u = [base[0] + t * d[0], base[1] + t * d[1]];
        if k < MAX_PLANES {
            kept[k] = Some(p);
        }
    }
    met.extend(planes.iter().map(|p| dot(p.n, u) <= p.c + 1e-6));
    u
}

/// The barrier of one track: its value `h` (m/s) and the half-plane of the own acceleration
/// (`None` inside the safety circle).
pub fn barrier(
    own_pos: V2,
    own_vel: V2,
    track: &Track,
    params: &AvoidanceParams,
    own_brake: f64,
) -> Option<(f64, HalfPlane)> {
    let dp = [own_pos[0] - track.pos[0], own_pos[1] - track.pos[1]];
    let dv = [own_vel[0] - track.vel[0], own_vel[1] - track.vel[1]];
    let d = norm(dp);
    let gap = d - effective_radius(track, params);
    if gap <= EPS || d < EPS {
        return None;
    }
    let (joint, share) = match track.id {
        TrackId::Uav(_) => (2.0 * own_brake, 0.5),
        TrackId::Obstacle(_) => (own_brake, 1.0),
    };
    let root = (2.0 * joint * gap).sqrt();
    let closing = dot(dp, dv) / d;
    let h = root + closing;
    let b = GAMMA * h * d + joint * dot(dp, dv) / root + dot(dv, dv) - closing * closing;
    // -dp . u <= share b, normalised by d.
    Some((h, HalfPlane { n: [-dp[0] / d, -dp[1] / d], c: share * b / d }))
}

#[derive(Clone, Copy, Debug)]
struct Engagement {
    id: TrackId,
    min_distance: f64,
    idle_s: f64,
    seen: bool,
}

/// Per-UAV barrier avoidance; see the module docs.
#[derive(Clone, Debug)]
pub struct Barrier {
    params: AvoidanceParams,
    /// Bound on the command's norm (`INFINITY` for a shield over unbounded motors).
    bound: f64,
    /// The own braking the barrier counts on, m/s^2.
    brake: f64,
    /// The acceleration straight out of a safety circle, m/s^2.
    push: f64,
    engaged: [Option<Engagement>; MAX_ENGAGED],
    active: bool,
    scratch: Vec<(f64, HalfPlane, usize)>,
    planes: Vec<HalfPlane>,
    met: Vec<bool>,
}

impl Barrier {
    /// `bound`: the motors' acceleration bound, m/s^2 (the smaller of the airframe's and the
    /// avoidance section's `max_accel`).
    pub fn new(params: AvoidanceParams, bound: f64) -> Self {
        let params = params.sanitized();
        let bound = if bound.is_finite() && bound > 0.0 { bound } else { params.max_accel };
        Self::with(params, bound, BRAKE_SHARE * bound, bound)
    }

    /// The barrier as a safety filter over another law's command (Algorithm 3's, for
    /// `method = "shielded"`): it counts on braking with [`BRAKE_SHARE`] of the avoidance
    /// saturation `max_accel` (or of the motors' bound `motors` when lower), pushes out of a
    /// circle with that saturation, and bounds the command only by the motors, so a formation
    /// command beyond `max_accel` passes unchanged where no barrier binds.
    pub fn shield(params: AvoidanceParams, motors: Option<f64>) -> Self {
        let params = params.sanitized();
        let motors = motors.filter(|m| m.is_finite() && *m > 0.0);
        let avoid = motors.map_or(params.max_accel, |m| m.min(params.max_accel));
        Self::with(params, motors.unwrap_or(f64::INFINITY), BRAKE_SHARE * avoid, avoid)
    }

    fn with(params: AvoidanceParams, bound: f64, brake: f64, push: f64) -> Self {
        Self {
            params,
            bound,
            brake,
            push,
            engaged: [None; MAX_ENGAGED],
            active: false,
            scratch: Vec::new(),
            planes: Vec::new(),
            met: Vec::new(),
        }
    }

    /// Whether the last step changed the nominal.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// One control step of `dt` seconds: the acceleration to apply and the events.
    pub fn step(&mut self, dt: f64, own_pos: V2, own_vel: V2, nominal: V2, tracks: &[Track]) -> AvoidanceOutput {
        let mut events = Vec::new();
        if !finite(own_pos) || !finite(own_vel) || !finite(nominal) {
            return AvoidanceOutput { accel: nominal, active: false, events };
        }
        let p = self.params;
        let brake = self.brake;
        self.scratch.clear();
        let mut push = [0.0; 2];
        let mut inside: Vec<usize> = Vec::new();
        for (i, t) in tracks.iter().enumerate() {
            if !(finite(t.pos) && finite(t.vel) && !t.radius.is_nan()) {
                continue;
            }
            let dp = [own_pos[0] - t.pos[0], own_pos[1] - t.pos[1]];
            let d = norm(dp);
            if d > p.sensing_range {
                continue;
            }
            match barrier(own_pos, own_vel, t, &p, brake) {
                Some((h, plane)) => self.scratch.push((h, plane, i)),
                None => {
                    let r = effective_radius(t, &p);
                    let dir = if d > EPS { [dp[0] / d, dp[1] / d] } else { [0.0, -1.0] };
                    let w = (r - d) / r + EPS;
                    push = [push[0] + dir[0] * w, push[1] + dir[1] * w];
                    inside.push(i);
                }
            }
        }
        for e in self.engaged.iter_mut().flatten() {
            e.seen = false;
        }
        let accel = if !inside.is_empty() {
            let n = norm(push);
            let dir = if n > EPS { [push[0] / n, push[1] / n] } else { [0.0, -1.0] };
            for &i in &inside {
                self.engage(&tracks[i], own_pos, own_vel, &mut events);
            }
            [dir[0] * self.push, dir[1] * self.push]
        } else {
            self.scratch.sort_by(|a, b| a.0.total_cmp(&b.0));
            self.scratch.truncate(MAX_PLANES);
            self.planes.clear();
            self.planes.extend(self.scratch.iter().map(|s| s.1));
            let mut met = std::mem::take(&mut self.met);
            let scratch = std::mem::take(&mut self.scratch);
            let u = closest_feasible(nominal, self.bound, &self.planes, &mut met);
            for (k, &(_, plane, i)) in scratch.iter().enumerate() {
                let binding = !met[k] || dot(plane.n, u) >= plane.c - 1e-6;
                if binding {
                    self.engage(&tracks[i], own_pos, own_vel, &mut events);
                }
            }
            self.met = met;
            self.scratch = scratch;
            u
        };
        for slot in self.engaged.iter_mut() {
            if let Some(e) = slot {
                if e.seen {
                    continue;
                }
                e.idle_s += dt;
                let still = tracks.iter().find(|t| t.id == e.id);
                if let Some(t) = still {
                    e.min_distance = e.min_distance.min(norm([own_pos[0] - t.pos[0], own_pos[1] - t.pos[1]]));
                }
                if still.is_none() || e.idle_s >= RELEASE_S {
                    events.push(AvoidanceEvent::End { track: e.id, min_distance: e.min_distance });
                    *slot = None;
                }
            }
        }
        self.active = norm([accel[0] - nominal[0], accel[1] - nominal[1]]) > 1e-9 * (1.0 + norm(nominal));
        AvoidanceOutput { accel, active: self.active, events }
    }

    fn engage(&mut self, t: &Track, own_pos: V2, own_vel: V2, events: &mut Vec<AvoidanceEvent>) {
        let d = norm([own_pos[0] - t.pos[0], own_pos[1] - t.pos[1]]);
        if let Some(e) = self.engaged.iter_mut().flatten().find(|e| e.id == t.id) {
            e.seen = true;
            e.idle_s = 0.0;
            e.min_distance = e.min_distance.min(d);
        } else if let Some(free) = self.engaged.iter_mut().find(|e| e.is_none()) {
            *free = Some(Engagement { id: t.id, min_distance: d, idle_s: 0.0, seen: true });
            // The barrier has no TCPA trigger; the event carries the closest approach and its
            // time at the current velocities, as Algorithm 3's does.
            let risk = assess(own_pos, own_vel, t, &self.params);
            events.push(AvoidanceEvent::Start { track: t.id, cpa_distance: risk.cpa_distance, tcpa: risk.tcpa });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const P: AvoidanceParams =
        AvoidanceParams { safety_radius: 1.5, sensing_range: 10.0, tcpa_threshold: 3.0, pn_gain: 3.0, max_accel: 20.0 };

    fn uav(id: u32, pos: V2, vel: V2) -> Track {
        Track { id: TrackId::Uav(id), pos, vel, radius: 0.0 }
    }

    fn feasible(u: V2, bound: f64, planes: &[HalfPlane]) -> bool {
        norm(u) <= bound + 1e-7 && planes.iter().all(|p| dot(p.n, u) <= p.c + 1e-7)
    }

    /// The exact projection by enumeration: the optimum is the clamped point, a projection onto
    /// a boundary line or the circle, or a vertex (two lines, or a line and the circle).
    fn brute(want: V2, bound: f64, planes: &[HalfPlane]) -> V2 {
        let mut cand = vec![want];
        let n = norm(want);
        if n > 0.0 {
            cand.push([want[0] * bound / n, want[1] * bound / n]);
        }
        for (i, p) in planes.iter().enumerate() {
            let t = dot(p.n, want) - p.c;
            cand.push([want[0] - t * p.n[0], want[1] - t * p.n[1]]);
            let d = [-p.n[1], p.n[0]];
            let h = (bound * bound - p.c * p.c).max(0.0).sqrt();
            for s in [-h, h] {
                cand.push([p.c * p.n[0] + s * d[0], p.c * p.n[1] + s * d[1]]);
            }
            for q in &planes[i + 1..] {
                let det = p.n[0] * q.n[1] - p.n[1] * q.n[0];
                if det.abs() > 1e-12 {
                    cand.push([(p.c * q.n[1] - q.c * p.n[1]) / det, (p.n[0] * q.c - q.n[0] * p.c) / det]);
                }
            }
        }
        let dist = |u: &V2| norm([u[0] - want[0], u[1] - want[1]]);
        cand.into_iter()
            .filter(|u| feasible(*u, bound, planes))
            .min_by(|a, b| dist(a).total_cmp(&dist(b)))
            .expect("a feasible point")
    }

    proptest! {
        #[test]
        fn the_command_is_the_closest_feasible_acceleration(
            want in prop::array::uniform2(-30.0f64..30.0),
            inner in prop::array::uniform2(-3.0f64..3.0),
            planes in prop::collection::vec((0.0f64..std::f64::consts::TAU, 0.0f64..6.0), 0..6),
        ) {
            // Every half-plane contains `inner`, which lies inside the bound: all are feasible together.
            let bound = 10.0;
            let planes: Vec<HalfPlane> = planes
                .iter()
                .map(|&(a, slack)| {
                    let n = [a.cos(), a.sin()];
                    HalfPlane { n, c: dot(n, inner) + slack }
                })
                .collect();
            let mut met = Vec::new();
            let u = closest_feasible(want, bound, &planes, &mut met);
            prop_assert!(met.iter().all(|m| *m), "{met:?}");
            prop_assert!(feasible(u, bound, &planes), "{u:?}");
            let b = brute(want, bound, &planes);
            let (du, db) = (norm([u[0] - want[0], u[1] - want[1]]), norm([b[0] - want[0], b[1] - want[1]]));
            prop_assert!((du - db).abs() < 1e-6, "solver {u:?} at {du}, enumeration {b:?} at {db}");
        }
    }

    #[test]
    fn a_half_plane_that_conflicts_with_a_more_urgent_one_is_left_out() {
        let planes = [HalfPlane { n: [1.0, 0.0], c: -2.0 }, HalfPlane { n: [-1.0, 0.0], c: -3.0 }];
        let mut met = Vec::new();
        let u = closest_feasible([0.0, 1.0], 10.0, &planes, &mut met);
        assert_eq!(met, vec![true, false]);
        assert!((u[0] + 2.0).abs() < 1e-12 && (u[1] - 1.0).abs() < 1e-12, "{u:?}");
    }

    #[test]
    fn more_braking_than_the_motors_have_brakes_at_the_bound() {
        let planes = [HalfPlane { n: [1.0, 0.0], c: -50.0 }];
        let mut met = Vec::new();
        let u = closest_feasible([3.0, 2.0], 10.0, &planes, &mut met);
        assert_eq!(met, vec![false]);
        assert!((u[0] + 10.0).abs() < 1e-9 && u[1].abs() < 1e-9, "{u:?}");
    }

    #[test]
    fn far_from_everything_the_nominal_passes_unchanged() {
        let mut b = Barrier::new(P, 10.0);
        let out = b.step(0.02, [0.0, 0.0], [1.0, 0.0], [3.0, -2.0], &[uav(2, [8.0, 5.0], [0.0, 0.0])]);
        assert_eq!(out.accel, [3.0, -2.0]);
        assert!(!out.active && out.events.is_empty());
    }

    #[test]
    fn inside_the_safety_circle_the_command_is_the_bound_straight_out() {
        let mut b = Barrier::new(P, 10.0);
        let out = b.step(0.02, [0.0, 0.0], [0.0, 0.0], [0.0, 5.0], &[uav(2, [0.0, 1.0], [0.0, 0.0])]);
        assert!((out.accel[0]).abs() < 1e-12 && (out.accel[1] + 10.0).abs() < 1e-12, "{:?}", out.accel);
        assert!(matches!(out.events[..], [AvoidanceEvent::Start { track: TrackId::Uav(2), .. }]));
    }

    /// Double integrators under a zero-order-held command, every UAV running its own barrier
    /// against the others' true states; returns the closest pass and the final positions.
    fn fly(start: &[(V2, V2)], goal: &[V2], bound: f64, dt: f64, seconds: f64) -> (f64, Vec<V2>) {
        let mut x: Vec<(V2, V2)> = start.to_vec();
        let mut bs: Vec<Barrier> = start.iter().map(|_| Barrier::new(P, bound)).collect();
        let mut closest = f64::INFINITY;
        let sub = 20;
        for _ in 0..(seconds / dt) as usize {
            let tracks: Vec<Track> = x.iter().enumerate().map(|(j, s)| uav(j as u32, s.0, s.1)).collect();
            let u: Vec<V2> = (0..x.len())
                .map(|i| {
                    let (p, v) = x[i];
                    // To the goal at up to 5 m/s, as a formation law would pull: the pair closes
                    // at 10 m/s and can stop within the 10 m it senses.
                    let e = [goal[i][0] - p[0], goal[i][1] - p[1]];
                    let s = 5.0_f64.min(norm(e)) / norm(e).max(1e-9);
                    let mut w = [2.0 * (e[0] * s - v[0]), 2.0 * (e[1] * s - v[1])];
                    let n = norm(w);
                    if n > bound {
                        w = [w[0] * bound / n, w[1] * bound / n];
                    }
                    let others: Vec<Track> =
                        tracks.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, t)| *t).collect();
                    let a = bs[i].step(dt, p, v, w, &others).accel;
                    let n = norm(a);
                    if n > bound {
                        [a[0] * bound / n, a[1] * bound / n]
                    } else {
                        a
                    }
                })
                .collect();
            for _ in 0..sub {
                let h = dt / sub as f64;
                for (s, a) in x.iter_mut().zip(&u) {
                    s.0 = [s.0[0] + s.1[0] * h + 0.5 * a[0] * h * h, s.0[1] + s.1[1] * h + 0.5 * a[1] * h * h];
                    s.1 = [s.1[0] + a[0] * h, s.1[1] + a[1] * h];
                }
                for i in 0..x.len() {
                    for j in i + 1..x.len() {
                        closest = closest.min(norm([x[i].0[0] - x[j].0[0], x[i].0[1] - x[j].0[1]]));
                    }
                }
            }
        }
        (closest, x.iter().map(|s| s.0).collect())
    }

    #[test]
    fn two_uavs_flying_head_on_share_the_manoeuvre_and_pass() {
        let start = [([-20.0, 0.0], [5.0, 0.0]), ([20.0, 0.1], [-5.0, 0.0])];
        let goal = [[20.0, 0.0], [-20.0, 0.0]];
        let (closest, end) = fly(&start, &goal, 10.0, 0.02, 30.0);
        assert!(closest > 1.4, "closest pass {closest} m against a safety distance of 1.5 m");
        for (e, g) in end.iter().zip(&goal) {
            assert!(norm([e[0] - g[0], e[1] - g[1]]) < 0.5, "{end:?} did not reach {goal:?}");
        }
    }

    #[test]
    fn eight_uavs_swapping_across_a_circle_keep_their_distance() {
        // The classic antipodal swap: every straight path crosses at the centre.
        let n = 8;
        let start: Vec<(V2, V2)> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64 + 0.01 * i as f64;
                ([12.0 * a.cos(), 12.0 * a.sin()], [0.0, 0.0])
            })
            .collect();
        let goal: Vec<V2> = start.iter().map(|s| [-s.0[0], -s.0[1]]).collect();
        let (closest, end) = fly(&start, &goal, 10.0, 0.02, 60.0);
        assert!(closest > 1.3, "closest pass {closest} m against a safety distance of 1.5 m");
        let off = end.iter().zip(&goal).map(|(e, g)| norm([e[0] - g[0], e[1] - g[1]])).fold(0.0, f64::max);
        assert!(off < 1.0, "a UAV ended {off} m from its goal: {end:?}");
    }

    #[test]
    fn a_uav_never_enters_a_static_obstacle_circle_at_full_speed() {
        let obstacle = Track { id: TrackId::Obstacle(0), pos: [10.0, 0.3], vel: [0.0, 0.0], radius: 1.0 };
        let r = effective_radius(&obstacle, &P);
        let mut b = Barrier::new(P, 10.0);
        let (mut p, mut v) = ([0.0, 0.0], [10.0, 0.0]);
        let mut closest = f64::INFINITY;
        let dt = 0.01;
        for _ in 0..600 {
            // The nominal keeps pushing straight ahead at 10 m/s.
            let w = [2.0 * (10.0 - v[0]), -2.0 * v[1]];
            let a = b.step(dt, p, v, w, &[obstacle]).accel;
            p = [p[0] + v[0] * dt + 0.5 * a[0] * dt * dt, p[1] + v[1] * dt + 0.5 * a[1] * dt * dt];
            v = [v[0] + a[0] * dt, v[1] + a[1] * dt];
            closest = closest.min(norm([p[0] - 10.0, p[1] - 0.3]));
        }
        assert!(closest > r - 0.05, "closest {closest} m against a circle of {r} m");
        assert!(p[0] > 20.0, "the UAV got past the obstacle: {p:?}");
    }

    #[test]
    fn as_a_shield_a_command_beyond_the_avoidance_saturation_passes_where_nothing_binds() {
        // Algorithm 3's command (here a formation's 30 m/s^2) above `max_accel` (20): only the
        // motors bound a shield, and unbounded motors not at all.
        let far = [uav(2, [8.0, 5.0], [0.0, 0.0])];
        let mut unbounded = Barrier::shield(P, None);
        let out = unbounded.step(0.001, [0.0, 0.0], [1.0, 0.0], [0.0, -30.0], &far);
        assert_eq!(out.accel, [0.0, -30.0]);
        assert!(!out.active && out.events.is_empty());
        let mut motors = Barrier::shield(P, Some(25.0));
        let out = motors.step(0.001, [0.0, 0.0], [1.0, 0.0], [0.0, -30.0], &far);
        assert!((out.accel[0]).abs() < 1e-12 && (out.accel[1] + 25.0).abs() < 1e-12, "{:?}", out.accel);
    }

    #[test]
    fn as_a_shield_it_brakes_a_pair_closing_too_fast_for_the_avoidance_saturation() {
        // 3 m apart and closing at 12 m/s: with half of 20 m/s^2 each the pair needs
        // 144 / (2 * 20) = 3.6 m to stop, more than the 1.5 m left before the safety distance.
        let mut b = Barrier::shield(P, Some(40.0));
        let other = uav(2, [3.0, 0.0], [-6.0, 0.0]);
        let out = b.step(0.001, [0.0, 0.0], [6.0, 0.0], [0.0, 0.0], &[other]);
        assert!(out.active, "the shield changed nothing");
        assert!(out.accel[0] < -9.99, "it should brake along the line of sight: {:?}", out.accel);
        assert!(norm(out.accel) <= 40.0 + 1e-9, "beyond the motors: {:?}", out.accel);
        assert!(matches!(out.events[..], [AvoidanceEvent::Start { track: TrackId::Uav(2), .. }]));
        // Inside the safety circle it pushes out with the avoidance saturation, not the motors'.
        let inside = uav(2, [1.0, 0.0], [0.0, 0.0]);
        let out = b.step(0.001, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], &[inside]);
        assert!((out.accel[0] + 20.0).abs() < 1e-12 && out.accel[1].abs() < 1e-12, "{:?}", out.accel);
    }
}
