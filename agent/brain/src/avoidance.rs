//! Geometric collision avoidance for one UAV modelled as a 2-D double
//! integrator (`p' = v`, `v' = u`): Algorithm 3 of the swarm navigation paper
//! (section 3.3, eqs. 33-42) as pure functions plus a small per-UAV state
//! machine, [`Avoider`].
//!
//! # Conventions
//! Right-handed world frame, angles counter-clockwise from `+x` to `+y`.
//! "Right of a direction `d`" means clockwise of `d`: flying `+x`, right is
//! `-y`. SI units; vectors are `[f64; 2]`.
//!
//! # Risk (eqs. 33-38), [`assess`]
//! `v_r = v_own - v_track`, `los = p_track - p_own`, `s = |v_r|`.
//! `tcpa = (los . v_r) / s^2` (`= r_uo cos(theta) / |v_r|`, negative when
//! separating); `r_mo = |los x v_r| / s` (`= r_uo sin(theta)`).
//! [`Risk::cpa_distance`] is the closest *future* distance: `r_mo` when
//! approaching, the current distance when separating. `at_risk` = inside the
//! circle, or approaching with `r_mo < r`. Zero relative speed
//! (`s < 1e-6 m/s`): no future CPA, `tcpa = +inf`, `cpa_distance =
//! distance`, at risk only when inside (then `tcpa = 0`).
//! The circle radius is [`effective_radius`] =
//! `max(safety_radius, track.radius + TRACK_MARGIN)`, margin 1 m (own body
//! plus sensing error), so big obstacles get a bigger circle.
//!
//! # Waypoint (eqs. 39-40)
//! [`tangent_points`] solves eqs. 39-40 in closed form, returning
//! `(right, left)` as seen from the UAV looking at the centre.
//! [`right_tangent_point`] is the paper's `q`: the tangent point clockwise of
//! the relative velocity when approaching, else of the line of sight (for
//! any approaching `v_r` both give the clockwise-of-line-of-sight point).
//! Always going right makes two UAVs that avoid each other head-on pass
//! left side to left side instead of dodging into each other.
//! [`Avoider`] steers to the tangent point of the circle inflated by
//! [`GUIDANCE_INFLATION`] (1.2) so that guidance lag does not cut into the
//! real circle. Between the real and the inflated circle (no tangent point
//! outside the UAV) the target is a point ahead along the local tangent, on
//! the same side, which holds the current distance instead of spiralling in.
//!
//! # Guidance (eqs. 41-42), [`pn_accel`]
//! Pure PN on the relative velocity `w = v_own - v_target`: line-of-sight
//! rate `lambda' = (R x (v_target - v_own)) / |R|^2`, lateral command
//! `a_lat = N lambda' perp(w)` (`perp` = +90 deg), of magnitude
//! `N |lambda'| |w|` (eq. 41) and perpendicular to `w`, so it only turns the
//! relative velocity; eq. 42 (turn rate = a / v) then holds by construction
//! for a double integrator. Speed keeping along track:
//! `a_along = SPEED_GAIN (cruise - |v_own|) v_own / |v_own|` (1/s). At zero
//! relative speed PN is undefined: direct pursuit
//! `SPEED_GAIN (max(cruise, 0.5) R / |R| - w)`. [`Avoider`] uses as cruise
//! the own speed latched when avoidance starts, saturates `a_lat` at
//! `max_accel` first and then the sum, so steering wins over speed keeping.
//!
//! # State machine, [`Avoider::step`]
//! A track *triggers* when within `sensing_range` and inside its circle, or
//! at risk with `0 <= tcpa < tcpa_threshold`. An engaged track is *held*
//! (hysteresis) while in range and either still approaching with
//! `cpa_distance < HANDBACK_RADIUS_FACTOR * r` (1.3) and
//! `tcpa < HANDBACK_TCPA_FACTOR * tcpa_threshold` (1.5), or the nominal
//! command would bring the risk straight back: the velocity extrapolated
//! over [`HANDBACK_HORIZON`] (0.5 s) with the nominal acceleration is at
//! risk with a TCPA under the threshold (any TCPA while closer than 1.3 r).
//! So the track is handed back after the UAV has passed its CPA and the
//! formation controller's wish no longer points into the circle; releasing
//! as soon as the CPA leaves `r` would chatter against the nominal command
//! pulling back in. While any track is engaged the nominal is ignored;
//! otherwise it is returned unchanged (unsaturated) with `active == false`.
//! [`AvoidanceEvent::Start`] on engaging, [`AvoidanceEvent::End`] (with the
//! minimum distance seen while engaged) on release or when the track is no
//! longer reported. Up to [`MAX_ENGAGED`] engagements are kept in a fixed
//! array (no heap); extra risky tracks are still avoided, without events.
//!
//! # Inside a circle
//! Inside any circle the command is `max_accel` straight away from the
//! centre (inside several: outward unit vectors summed, weighted by
//! penetration depth). It is purely radial, so the tangential velocity is
//! untouched and the UAV keeps going along its track while it leaves.
//!
//! # Several tracks
//! The primary is the held or triggering track with the smallest TCPA
//! (extrapolated TCPA for held tracks already separating). If the segment
//! UAV -> q crosses the (inflated) circle of any other in-range track, q
//! moves to that track's right point when it lies further clockwise, and
//! so on for at most `tracks.len()` rounds: the right tangent of a cluster
//! of overlapping circles. If the right side stays blocked or needs more
//! than 170 deg, the left side is built the same way and the smaller detour
//! wins. The check is a snapshot (straight segment, current positions); PN
//! targets q with the velocity of the track owning it; everything is
//! recomputed every step, so moving obstacles are handled.
//!
//! # Robustness
//! Non-finite own state: the nominal is returned and the state is left
//! untouched. Non-finite tracks are ignored (as if not reported).
//! [`Avoider::new`] replaces non-finite or non-positive parameters by their
//! defaults. Known limit: a conflict with a relative speed below roughly
//! `r / tcpa_threshold` never meets the TCPA trigger and is caught only by
//! the inside-circle push (measured dips to ~0.99 r). Overlapping conflicts between moving
//! UAVs are the structural limit: the cluster test above is a snapshot of positions, so a UAV
//! dodging one neighbour can turn into a third coming in fast (two formations on one circle
//! after a partition: 0.02-0.99 m in 24 of 100 runs). `method = "shielded"` passes this
//! command through the barrier filter of [`crate::barrier`] for those cases.

/// Margin added to a track's physical radius for its safety circle (m).
pub const TRACK_MARGIN: f64 = 1.0;
/// Steering targets the tangent of a circle this much larger than `r`.
pub const GUIDANCE_INFLATION: f64 = 1.2;
/// Engaged tracks are held while their CPA is below this times `r`.
pub const HANDBACK_RADIUS_FACTOR: f64 = 1.3;
/// Engaged tracks are held while their TCPA is below this times the threshold.
pub const HANDBACK_TCPA_FACTOR: f64 = 1.5;
/// Horizon (s) over which the nominal command is extrapolated at hand-back.
pub const HANDBACK_HORIZON: f64 = 0.5;
/// Speed-keeping gain (1/s).
pub const SPEED_GAIN: f64 = 1.0;
/// Maximum number of simultaneously book-kept engagements.
pub const MAX_ENGAGED: usize = 8;
const MIN_REL_SPEED: f64 = 1e-6;
const EPS: f64 = 1e-9;
const MAX_DETOUR: f64 = 170.0 * std::f64::consts::PI / 180.0;
const MIN_PURSUIT_SPEED: f64 = 0.5;

type V2 = [f64; 2];

fn add(a: V2, b: V2) -> V2 {
    [a[0] + b[0], a[1] + b[1]]
}
fn sub(a: V2, b: V2) -> V2 {
    [a[0] - b[0], a[1] - b[1]]
}
fn scale(a: V2, k: f64) -> V2 {
    [a[0] * k, a[1] * k]
}
fn dot(a: V2, b: V2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
fn cross(a: V2, b: V2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}
fn norm(a: V2) -> f64 {
    a[0].hypot(a[1])
}
fn perp(a: V2) -> V2 {
    [-a[1], a[0]]
}
fn finite(a: V2) -> bool {
    a[0].is_finite() && a[1].is_finite()
}
fn unit_or(a: V2, fallback: V2) -> V2 {
    let n = norm(a);
    if n > EPS {
        scale(a, 1.0 / n)
    } else {
        fallback
    }
}
fn clamp_norm(a: V2, max: f64) -> V2 {
    let n = norm(a);
    if n > max && n > 0.0 {
        scale(a, max / n)
    } else {
        a
    }
}

/// Tuning of the avoidance layer. Defaults: safety radius 1.5 m, sensing
/// range 10 m, TCPA threshold 3 s, PN constant 3, `max_accel` 20 m/s^2
/// (saturation of the avoidance command only, not of the nominal one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AvoidanceParams {
    pub safety_radius: f64,
    pub sensing_range: f64,
    pub tcpa_threshold: f64,
    pub pn_gain: f64,
    pub max_accel: f64,
}

impl Default for AvoidanceParams {
    fn default() -> Self {
        Self { safety_radius: 1.5, sensing_range: 10.0, tcpa_threshold: 3.0, pn_gain: 3.0, max_accel: 20.0 }
    }
}

impl AvoidanceParams {
    /// Copy with every non-finite or non-positive field replaced by its default.
    pub fn sanitized(self) -> Self {
        let d = Self::default();
        let f = |x: f64, def: f64| if x.is_finite() && x > 0.0 { x } else { def };
        Self {
            safety_radius: f(self.safety_radius, d.safety_radius),
            sensing_range: f(self.sensing_range, d.sensing_range),
            tcpa_threshold: f(self.tcpa_threshold, d.tcpa_threshold),
            pn_gain: f(self.pn_gain, d.pn_gain),
            max_accel: f(self.max_accel, d.max_accel),
        }
    }
}

/// Identity of a sensed object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TrackId {
    Obstacle(u32),
    Uav(u32),
}

/// One sensor report: position, velocity and physical radius of an object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Track {
    pub id: TrackId,
    pub pos: [f64; 2],
    pub vel: [f64; 2],
    pub radius: f64,
}

fn track_ok(t: &Track) -> bool {
    finite(t.pos) && finite(t.vel) && !t.radius.is_nan()
}

/// Radius of the safety circle used for `track`.
pub fn effective_radius(track: &Track, params: &AvoidanceParams) -> f64 {
    params.safety_radius.max(track.radius.max(0.0) + TRACK_MARGIN)
}

/// Result of [`assess`]; see the module docs for the exact definitions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Risk {
    pub cpa_distance: f64,
    pub tcpa: f64,
    pub distance: f64,
    pub at_risk: bool,
}

/// Collision-risk check of eqs. 33-38 against one track.
pub fn assess(own_pos: [f64; 2], own_vel: [f64; 2], track: &Track, params: &AvoidanceParams) -> Risk {
    let r = effective_radius(track, params);
    let los = sub(track.pos, own_pos);
    let distance = norm(los);
    let vr = sub(own_vel, track.vel);
    let s = norm(vr);
    let inside = distance < r;
    if s.is_nan() || s < MIN_REL_SPEED {
        let tcpa = if inside { 0.0 } else { f64::INFINITY };
        return Risk { cpa_distance: distance, tcpa, distance, at_risk: inside };
    }
    let tcpa = dot(los, vr) / (s * s);
    let r_mo = cross(los, vr).abs() / s;
    let approaching = tcpa >= 0.0;
    Risk {
        cpa_distance: if approaching { r_mo } else { distance },
        tcpa,
        distance,
        at_risk: inside || (approaching && r_mo < r),
    }
}

/// The two tangent points of the circle (`centre`, `r`) seen from `own_pos`,
/// as `(right, left)` looking from `own_pos` at `centre`. `None` when on or
/// inside the circle, `r <= 0`, or inputs are not finite.
pub fn tangent_points(own_pos: [f64; 2], centre: [f64; 2], r: f64) -> Option<([f64; 2], [f64; 2])> {
    let e = sub(own_pos, centre);
    let d = norm(e);
    if !d.is_finite() || r.is_nan() || r <= 0.0 || d <= r {
        return None;
    }
    let e = scale(e, 1.0 / d);
    let c = r / d;
    let s = (1.0 - c * c).max(0.0).sqrt();
    let base = add(centre, scale(e, r * c));
    let side = scale(perp(e), r * s);
    Some((add(base, side), sub(base, side)))
}

/// The paper's waypoint `q`: the tangent point on the right (clockwise) of
/// the relative velocity when approaching, of the line of sight otherwise.
pub fn right_tangent_point(own_pos: [f64; 2], own_rel_vel: [f64; 2], centre: [f64; 2], r: f64) -> Option<[f64; 2]> {
    let (a, b) = tangent_points(own_pos, centre, r)?;
    let los = sub(centre, own_pos);
    let reference = if dot(own_rel_vel, los) > 0.0 && norm(own_rel_vel) > EPS { own_rel_vel } else { los };
    let ang = |q: V2| {
        let d = sub(q, own_pos);
        cross(reference, d).atan2(dot(reference, d))
    };
    Some(if ang(a) <= ang(b) { a } else { b })
}

fn pn_parts(own_pos: V2, own_vel: V2, target_pos: V2, target_vel: V2, gain: f64, cruise: f64) -> (V2, V2) {
    let rel = sub(target_pos, own_pos);
    let range = norm(rel);
    let w = sub(own_vel, target_vel);
    let speed = norm(own_vel);
    let along = if speed > EPS { scale(own_vel, SPEED_GAIN * (cruise - speed) / speed) } else { [0.0; 2] };
    if range < EPS {
        return ([0.0; 2], along);
    }
    if norm(w) < MIN_REL_SPEED {
        let v = cruise.max(MIN_PURSUIT_SPEED);
        return (scale(sub(scale(rel, v / range), w), SPEED_GAIN), [0.0; 2]);
    }
    let los_rate = cross(rel, sub(target_vel, own_vel)) / (range * range);
    (scale(perp(w), gain * los_rate), along)
}

/// PN lateral acceleration towards a (possibly moving) target plus an
/// along-track speed-keeping term; direct pursuit at zero relative speed.
pub fn pn_accel(
    own_pos: [f64; 2],
    own_vel: [f64; 2],
    target_pos: [f64; 2],
    target_vel: [f64; 2],
    gain: f64,
    cruise_speed: f64,
) -> [f64; 2] {
    let (lat, along) = pn_parts(own_pos, own_vel, target_pos, target_vel, gain, cruise_speed);
    add(lat, along)
}

/// Output of [`Avoider::step`].
#[derive(Clone, Debug, PartialEq)]
pub struct AvoidanceOutput {
    pub accel: [f64; 2],
    pub active: bool,
    pub events: Vec<AvoidanceEvent>,
}

/// Engagement bookkeeping events.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AvoidanceEvent {
    Start { track: TrackId, cpa_distance: f64, tcpa: f64 },
    End { track: TrackId, min_distance: f64 },
}

#[derive(Clone, Copy, Debug)]
struct Engagement {
    id: TrackId,
    min_distance: f64,
    seen: bool,
}

#[derive(Clone, Copy, Debug)]
struct Waypoint {
    q: V2,
    vel: V2,
    detour: f64,
}

/// Steering point on one side (`side` = 1 right, -1 left) of a track, and
/// the radius used to test whether paths cross it: the tangent point of the
/// inflated circle when outside it; between the real and the inflated circle,
/// a point one distance ahead along the local tangent (hold the distance).
fn side_point(own_pos: V2, t: &Track, p: &AvoidanceParams, side: f64) -> Option<(V2, f64)> {
    let r = effective_radius(t, p);
    let rg = GUIDANCE_INFLATION * r;
    let out = sub(own_pos, t.pos);
    let d = norm(out);
    if d > rg {
        let (a, b) = tangent_points(own_pos, t.pos, rg)?;
        Some((if side > 0.0 { a } else { b }, rg))
    } else if d > r {
        Some((add(own_pos, scale(perp(out), side)), r))
    } else {
        None
    }
}

fn segment_distance(a: V2, b: V2, c: V2) -> f64 {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    let t = if l2 > 0.0 { (dot(sub(c, a), ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
    norm(sub(add(a, scale(ab, t)), c))
}

/// Tangent waypoint on one side (`side` = 1 right, -1 left) of the cluster of
/// circles around `primary`; `detour` is the angle from the primary's line of
/// sight, `+inf` when that side stays blocked.
fn cluster_waypoint(own_pos: V2, tracks: &[Track], primary: usize, p: &AvoidanceParams, side: f64) -> Option<Waypoint> {
    let base = sub(tracks.get(primary)?.pos, own_pos);
    let angle = |q: V2| {
        let d = sub(q, own_pos);
        (-side * cross(base, d)).atan2(dot(base, d))
    };
    let mut cur = primary;
    let mut rounds = 0;
    loop {
        let t = tracks.get(cur)?;
        let (q, _) = side_point(own_pos, t, p, side)?;
        let detour = angle(q);
        let mut blocked = rounds >= tracks.len();
        let mut next: Option<(usize, f64)> = None;
        for (j, o) in tracks.iter().enumerate() {
            if j == cur || !track_ok(o) || norm(sub(o.pos, own_pos)) > p.sensing_range {
                continue;
            }
            let Some((qo, ro)) = side_point(own_pos, o, p, side) else {
                continue;
            };
            if segment_distance(own_pos, q, o.pos) >= ro {
                continue;
            }
            blocked = true;
            let det = angle(qo);
            if det > detour + 1e-9 && next.is_none_or(|(_, best)| det > best) {
                next = Some((j, det));
            }
        }
        match next {
            Some((j, _)) if rounds < tracks.len() => cur = j,
            _ => {
                let detour = if blocked { f64::INFINITY } else { detour };
                return Some(Waypoint { q, vel: t.vel, detour });
            }
        }
        rounds += 1;
    }
}

fn choose_waypoint(own_pos: V2, tracks: &[Track], primary: usize, p: &AvoidanceParams) -> Option<Waypoint> {
    let right = cluster_waypoint(own_pos, tracks, primary, p, 1.0);
    if matches!(right, Some(w) if w.detour <= MAX_DETOUR) {
        return right;
    }
    match (right, cluster_waypoint(own_pos, tracks, primary, p, -1.0)) {
        (Some(r), Some(l)) => Some(if l.detour < r.detour { l } else { r }),
        (r, l) => r.or(l),
    }
}

/// Per-UAV avoidance state machine; see the module docs.
#[derive(Clone, Debug)]
pub struct Avoider {
    params: AvoidanceParams,
    engaged: [Option<Engagement>; MAX_ENGAGED],
    active: bool,
    cruise_speed: f64,
}

impl Avoider {
    pub fn new(params: AvoidanceParams) -> Self {
        Self { params: params.sanitized(), engaged: [None; MAX_ENGAGED], active: false, cruise_speed: 0.0 }
    }

    pub fn params(&self) -> &AvoidanceParams {
        &self.params
    }

    /// Whether the last step with a finite own state overrode the nominal.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// One control step: returns the acceleration to apply and the events.
    pub fn step(
        &mut self,
        own_pos: [f64; 2],
        own_vel: [f64; 2],
        nominal_accel: [f64; 2],
        tracks: &[Track],
    ) -> AvoidanceOutput {
        let p = self.params;
        let mut events = Vec::new();
        if !finite(own_pos) || !finite(own_vel) {
            return AvoidanceOutput { accel: nominal_accel, active: false, events };
        }
        for e in self.engaged.iter_mut().flatten() {
            e.seen = false;
        }
        let v_pred = if finite(nominal_accel) { add(own_vel, scale(nominal_accel, HANDBACK_HORIZON)) } else { own_vel };
        let mut primary: Option<(usize, f64)> = None;
        let mut push = [0.0; 2];
        let mut first_out: Option<V2> = None;
        for (i, t) in tracks.iter().enumerate() {
            if !track_ok(t) {
                continue;
            }
            let risk = assess(own_pos, own_vel, t, &p);
            let r = effective_radius(t, &p);
            let in_range = risk.distance <= p.sensing_range;
            let inside = in_range && risk.distance < r;
            let approaching = risk.tcpa >= 0.0;
            let slot = self.engaged.iter().position(|e| matches!(e, Some(e) if e.id == t.id));
            let trigger = inside || (in_range && risk.at_risk && approaching && risk.tcpa < p.tcpa_threshold);
            let pred = assess(own_pos, v_pred, t, &p);
            let near = risk.distance < HANDBACK_RADIUS_FACTOR * r;
            let nominal_unsafe = pred.at_risk && (near || (pred.tcpa >= 0.0 && pred.tcpa < p.tcpa_threshold));
            let hold = slot.is_some()
                && in_range
                && (nominal_unsafe
                    || (approaching
                        && risk.cpa_distance < HANDBACK_RADIUS_FACTOR * r
                        && risk.tcpa < HANDBACK_TCPA_FACTOR * p.tcpa_threshold));
            let urgency = if approaching { risk.tcpa } else { pred.tcpa.max(0.0) };
            if !(trigger || hold) {
                continue;
            }
            if let Some(Some(e)) = slot.map(|k| &mut self.engaged[k]) {
                e.seen = true;
                e.min_distance = e.min_distance.min(risk.distance);
            } else if let Some(free) = self.engaged.iter_mut().find(|e| e.is_none()) {
                *free = Some(Engagement { id: t.id, min_distance: risk.distance, seen: true });
                events.push(AvoidanceEvent::Start { track: t.id, cpa_distance: risk.cpa_distance, tcpa: risk.tcpa });
            }
            if inside {
                let dir = unit_or(sub(own_pos, t.pos), fallback_out(own_vel));
                first_out.get_or_insert(dir);
                push = add(push, scale(dir, (r - risk.distance) / r + EPS));
            } else if primary.is_none_or(|(_, k)| urgency < k) {
                primary = Some((i, urgency));
            }
        }
        for slot in self.engaged.iter_mut() {
            if let Some(e) = *slot {
                if !e.seen {
                    events.push(AvoidanceEvent::End { track: e.id, min_distance: e.min_distance });
                    *slot = None;
                }
            }
        }
        if !self.active {
            self.cruise_speed = norm(own_vel);
        }
        let accel = match (first_out, primary) {
            (Some(first), _) => Some(scale(unit_or(push, first), p.max_accel)),
            (None, Some((i, _))) => Some(self.guide(own_pos, own_vel, tracks, i)),
            (None, None) => None,
        };
        self.active = accel.is_some();
        AvoidanceOutput { accel: accel.unwrap_or(nominal_accel), active: self.active, events }
    }

    fn guide(&self, own_pos: V2, own_vel: V2, tracks: &[Track], primary: usize) -> V2 {
        let p = &self.params;
        match choose_waypoint(own_pos, tracks, primary, p) {
            Some(wp) => {
                let (lat, along) = pn_parts(own_pos, own_vel, wp.q, wp.vel, p.pn_gain, self.cruise_speed);
                clamp_norm(add(clamp_norm(lat, p.max_accel), along), p.max_accel)
            }
            None => {
                let away = tracks.get(primary).map_or([0.0; 2], |t| sub(own_pos, t.pos));
                scale(unit_or(away, fallback_out(own_vel)), p.max_accel)
            }
        }
    }
}

/// Escape direction when the geometry gives none: to the right of travel.
fn fallback_out(own_vel: V2) -> V2 {
    unit_or([own_vel[1], -own_vel[0]], [0.0, -1.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: AvoidanceParams =
        AvoidanceParams { safety_radius: 1.5, sensing_range: 10.0, tcpa_threshold: 3.0, pn_gain: 3.0, max_accel: 20.0 };

    fn obs(id: u32, pos: V2, vel: V2, radius: f64) -> Track {
        Track { id: TrackId::Obstacle(id), pos, vel, radius }
    }
    fn risk_of(own_vel: V2, pos: V2, vel: V2) -> Risk {
        assess([0.0; 2], own_vel, &obs(0, pos, vel, 0.5), &P)
    }
    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn head_on_approach_is_a_risk_with_tcpa_range_over_closing_speed() {
        let r = risk_of([2.0, 0.0], [10.0, 0.0], [0.0; 2]);
        assert!(r.at_risk && close(r.cpa_distance, 0.0) && close(r.tcpa, 5.0) && close(r.distance, 10.0));
    }

    #[test]
    fn crossing_at_ninety_degrees_reports_the_relative_miss_distance() {
        let hit = risk_of([1.0, 0.0], [10.0, -10.0], [0.0, 1.0]);
        assert!(hit.at_risk && close(hit.cpa_distance, 0.0) && close(hit.tcpa, 10.0));
        let near = risk_of([1.0, 0.0], [10.0, -8.0], [0.0, 1.0]);
        assert!(near.at_risk && close(near.cpa_distance, 2f64.sqrt()) && close(near.tcpa, 9.0));
        let clear = risk_of([1.0, 0.0], [10.0, -6.0], [0.0, 1.0]);
        assert!(!clear.at_risk && clear.cpa_distance > 2.8);
    }

    #[test]
    fn parallel_tracks_are_not_a_risk() {
        let same = risk_of([2.0, 0.0], [0.0, 3.0], [2.0, 0.0]);
        assert!(!same.at_risk && same.tcpa.is_infinite() && close(same.cpa_distance, 3.0));
        let opposite = risk_of([2.0, 0.0], [10.0, 3.0], [-2.0, 0.0]);
        assert!(!opposite.at_risk && close(opposite.cpa_distance, 3.0) && close(opposite.tcpa, 2.5));
    }

    #[test]
    fn overtaking_a_slower_obstacle_is_a_risk() {
        let r = risk_of([2.0, 0.0], [5.0, 0.5], [1.0, 0.0]);
        assert!(r.at_risk && close(r.cpa_distance, 0.5) && close(r.tcpa, 5.0));
    }

    #[test]
    fn zero_relative_speed_outside_has_no_future_cpa() {
        let r = risk_of([1.0, 1.0], [4.0, 0.0], [1.0, 1.0]);
        assert!(!r.at_risk && r.tcpa == f64::INFINITY && close(r.cpa_distance, 4.0));
    }

    #[test]
    fn being_inside_the_circle_is_always_a_risk() {
        let still = risk_of([0.0, 0.0], [1.0, 0.0], [0.0; 2]);
        assert!(still.at_risk && still.tcpa == 0.0);
        let leaving = risk_of([-2.0, 0.0], [1.0, 0.0], [0.0; 2]);
        assert!(leaving.at_risk && leaving.tcpa < 0.0);
    }

    #[test]
    fn moving_apart_is_not_a_risk_and_reports_current_distance() {
        let r = risk_of([-2.0, 0.0], [5.0, 0.0], [0.0; 2]);
        assert!(!r.at_risk && close(r.tcpa, -2.5) && close(r.cpa_distance, 5.0));
    }

    #[test]
    fn effective_radius_is_the_larger_of_safety_radius_and_body_plus_margin() {
        assert!(close(effective_radius(&obs(0, [0.0; 2], [0.0; 2], 0.5), &P), 1.5));
        assert!(close(effective_radius(&obs(0, [0.0; 2], [0.0; 2], 2.0), &P), 3.0));
    }

    #[test]
    fn tangent_points_lie_on_the_circle_and_satisfy_the_tangent_condition() {
        for i in 0..40 {
            let a = i as f64 * 0.7;
            let (c, r) = ([0.3 * i as f64 - 2.0, 1.0 - 0.1 * i as f64], 0.2 + 0.05 * i as f64);
            let d = r * (1.01 + 0.4 * (i % 7) as f64);
            let u = add(c, [d * a.cos(), d * a.sin()]);
            let Some((q1, q2)) = tangent_points(u, c, r) else { panic!("no tangent at {i}") };
            for q in [q1, q2] {
                let (cq, uq) = (sub(q, c), sub(q, u));
                assert!((norm(cq) - r).abs() < 1e-9 * d.max(1.0), "eq. 39 at {i}");
                assert!(dot(cq, uq).abs() < 1e-9 * d * d, "eq. 40 at {i}");
            }
            let los = sub(c, u);
            assert!(cross(los, sub(q1, u)) < 0.0 && cross(los, sub(q2, u)) > 0.0);
        }
    }

    #[test]
    fn tangent_points_are_none_inside_or_on_the_circle() {
        assert!(tangent_points([0.5, 0.0], [0.0, 0.0], 1.0).is_none());
        assert!(tangent_points([1.0, 0.0], [0.0, 0.0], 1.0).is_none());
        assert!(tangent_points([5.0, 0.0], [0.0, 0.0], 0.0).is_none());
        assert!(tangent_points([f64::NAN, 0.0], [0.0, 0.0], 1.0).is_none());
    }

    #[test]
    fn right_tangent_point_is_on_the_right_of_the_direction_of_travel() {
        let q = right_tangent_point([-5.0, 0.0], [1.0, 0.0], [0.0, 0.0], 1.5);
        assert!(matches!(q, Some(q) if q[1] < 0.0 && q[0] < 0.0));
        let back = right_tangent_point([5.0, 0.0], [-1.0, 0.0], [0.0, 0.0], 1.5);
        assert!(matches!(back, Some(q) if q[1] > 0.0));
        let slant = right_tangent_point([-5.0, 0.0], [1.0, 0.2], [0.0, 0.0], 1.5);
        assert_eq!(slant, tangent_points([-5.0, 0.0], [0.0, 0.0], 1.5).map(|t| t.0));
    }

    #[test]
    fn pn_accel_turns_towards_the_side_the_target_is_drifting_to() {
        let left = pn_accel([0.0; 2], [2.0, 0.0], [10.0, 2.0], [0.0; 2], 3.0, 2.0);
        let right = pn_accel([0.0; 2], [2.0, 0.0], [10.0, -2.0], [0.0; 2], 3.0, 2.0);
        assert!(left[1] > 0.0 && right[1] < 0.0 && close(left[0], 0.0));
        let straight = pn_accel([0.0; 2], [2.0, 0.0], [10.0, 0.0], [0.0; 2], 3.0, 2.0);
        assert!(close(straight[1], 0.0) && close(straight[0], 0.0));
    }

    #[test]
    fn pn_accel_holds_the_cruise_speed_along_track() {
        let slow = pn_accel([0.0; 2], [1.0, 0.0], [10.0, 0.0], [0.0; 2], 3.0, 2.0);
        let fast = pn_accel([0.0; 2], [3.0, 0.0], [10.0, 0.0], [0.0; 2], 3.0, 2.0);
        assert!(slow[0] > 0.0 && fast[0] < 0.0);
    }

    #[test]
    fn pn_accel_with_zero_relative_speed_pursues_the_target() {
        let a = pn_accel([0.0; 2], [0.0; 2], [3.0, 4.0], [0.0; 2], 3.0, 2.0);
        assert!(a[0] > 0.0 && close(cross(a, [3.0, 4.0]), 0.0));
    }

    #[test]
    fn avoider_passes_the_nominal_acceleration_through_when_nothing_is_risky() {
        let mut av = Avoider::new(P);
        let tracks = [obs(0, [5.0, 4.0], [0.0; 2], 0.5), obs(1, [30.0, 0.0], [0.0; 2], 0.5)];
        let out = av.step([0.0; 2], [2.0, 0.0], [0.1, -0.2], &tracks);
        assert!(!out.active && out.accel == [0.1, -0.2] && out.events.is_empty());
    }

    #[test]
    fn avoider_pushes_straight_out_at_max_accel_inside_the_circle() {
        let mut av = Avoider::new(P);
        let out = av.step([0.0; 2], [1.0, 0.0], [0.0; 2], &[obs(7, [1.0, 0.0], [0.0; 2], 0.5)]);
        assert!(out.active && close(out.accel[0], -20.0) && close(out.accel[1], 0.0));
        assert!(matches!(out.events[..], [AvoidanceEvent::Start { track: TrackId::Obstacle(7), .. }]));
    }

    #[test]
    fn avoider_ends_the_engagement_when_the_track_disappears() {
        let mut av = Avoider::new(P);
        let out = av.step([0.0; 2], [2.0, 0.0], [0.0; 2], &[obs(3, [4.0, 0.0], [0.0; 2], 0.5)]);
        assert!(out.active && out.accel[1] < 0.0, "turns right: {:?}", out.accel);
        let out = av.step([0.0; 2], [2.0, 0.0], [0.5, 0.0], &[]);
        assert!(!out.active && out.accel == [0.5, 0.0]);
        assert!(
            matches!(out.events[..], [AvoidanceEvent::End { track: TrackId::Obstacle(3), min_distance }] if close(min_distance, 4.0))
        );
    }

    #[test]
    fn avoider_ignores_non_finite_input() {
        let mut av = Avoider::new(P);
        let bad = obs(1, [f64::NAN, 0.0], [0.0; 2], 0.5);
        let out = av.step([0.0; 2], [2.0, 0.0], [0.3, 0.0], &[bad]);
        assert!(!out.active && out.accel == [0.3, 0.0]);
        let good = obs(2, [4.0, 0.0], [0.0; 2], 0.5);
        let out = av.step([f64::NAN, 0.0], [2.0, 0.0], [0.3, 0.0], &[good]);
        assert!(!out.active && out.accel == [0.3, 0.0] && out.events.is_empty());
    }

    #[test]
    fn waypoint_for_two_adjacent_obstacles_clears_both() {
        let tracks = [obs(0, [5.0, 0.0], [0.0; 2], 0.5), obs(1, [5.0, -1.5], [0.0; 2], 0.5)];
        let wp = choose_waypoint([0.0; 2], &tracks, 0, &P).map(|w| w.q);
        assert!(
            matches!(wp, Some(q) if q[1] < -1.5 && tracks.iter().all(|t| segment_distance([0.0; 2], q, t.pos) > 1.5))
        );
    }

    #[test]
    fn waypoint_goes_left_when_the_right_side_is_walled_off() {
        let tracks: Vec<Track> = (0..5)
            .map(|k| {
                let a = -(k as f64) * 40f64.to_radians();
                obs(k, [5.0 * a.cos(), 5.0 * a.sin()], [0.0; 2], 0.5)
            })
            .collect();
        let wp = choose_waypoint([0.0; 2], &tracks, 0, &P);
        assert!(matches!(wp, Some(w) if w.q[1] > 0.0 && w.detour < 0.5), "{wp:?}");
    }

    // ---- closed loop: semi-implicit Euler double integrator, dt = 1 ms ----

    const DT: f64 = 0.001;
    const WATCHDOG: usize = 60_000;

    fn pd(pos: V2, vel: V2, goal: V2) -> V2 {
        let v_des = clamp_norm(sub(goal, pos), 2.0);
        clamp_norm(scale(sub(v_des, vel), 3.0), 5.0)
    }

    /// Flies from `start` (at 2 m/s towards `goal`) past `obstacles`;
    /// returns (min distance to each obstacle centre, final goal error, starts).
    fn fly(start: V2, goal: V2, mut obstacles: Vec<Track>) -> (Vec<f64>, f64, usize) {
        let (mut p, mut v) = (start, scale(sub(goal, start), 2.0 / norm(sub(goal, start))));
        let mut av = Avoider::new(P);
        let mut min_d = vec![f64::INFINITY; obstacles.len()];
        let (mut starts, mut open) = (0, 0i32);
        for _ in 0..WATCHDOG {
            let out = av.step(p, v, pd(p, v, goal), &obstacles);
            for e in &out.events {
                let start = matches!(e, AvoidanceEvent::Start { .. });
                starts += usize::from(start);
                open += if start { 1 } else { -1 };
            }
            v = add(v, scale(out.accel, DT));
            p = add(p, scale(v, DT));
            for (o, m) in obstacles.iter_mut().zip(min_d.iter_mut()) {
                o.pos = add(o.pos, scale(o.vel, DT));
                *m = m.min(norm(sub(p, o.pos)));
            }
            if norm(sub(p, goal)) < 0.02 && norm(v) < 0.02 && !out.active {
                break;
            }
        }
        assert_eq!(open, 0, "every Start is matched by an End");
        (min_d, norm(sub(p, goal)), starts)
    }

    fn check(name: &str, start: V2, goal: V2, obstacles: Vec<Track>) {
        let (min_d, err, starts) = fly(start, goal, obstacles);
        println!("{name}: min distances {min_d:.3?}, goal error {err:.3}, starts {starts}");
        assert!(min_d.iter().all(|&d| d >= 0.9 * 1.5), "{name}: {min_d:?}");
        assert!(err < 0.5, "{name}: goal error {err}");
        assert!(starts >= 1 && starts <= min_d.len() + 1, "{name}: {starts} starts (chatter)");
    }

    #[test]
    fn closed_loop_head_on_static_obstacle_keeps_clear_and_reaches_the_goal() {
        check("static", [-10.0, 0.0], [10.0, 0.0], vec![obs(0, [0.0, 0.0], [0.0; 2], 0.5)]);
    }

    #[test]
    fn closed_loop_head_on_moving_obstacle_keeps_clear_and_reaches_the_goal() {
        check("head-on moving", [-10.0, 0.0], [10.0, 0.0], vec![obs(0, [12.0, 0.0], [-1.0, 0.0], 0.5)]);
    }

    #[test]
    fn closed_loop_crossing_obstacle_keeps_clear_and_reaches_the_goal() {
        check("crossing", [-10.0, 0.0], [10.0, 0.0], vec![obs(0, [0.0, -10.0], [0.0, 2.0], 0.5)]);
    }

    #[test]
    fn closed_loop_overtaking_keeps_clear_and_reaches_the_goal() {
        check("overtaking", [-10.0, 0.0], [20.0, 0.0], vec![obs(0, [-4.0, 0.0], [0.5, 0.0], 0.5)]);
    }

    #[test]
    fn closed_loop_two_obstacles_close_together_keeps_clear_of_both() {
        let pair = vec![obs(0, [0.0, 0.75], [0.0; 2], 0.5), obs(1, [0.0, -0.75], [0.0; 2], 0.5)];
        check("pair", [-10.0, 0.0], [10.0, 0.0], pair);
    }

    /// Two UAVs, each with its own Avoider, fly to each other's start;
    /// returns (minimum separation, worst goal error).
    fn fly_pair(offset: f64) -> (f64, f64) {
        let goal = [[10.0, -offset], [-10.0, 0.0]];
        let (mut p, mut v) = ([[-10.0, 0.0], [10.0, -offset]], [[2.0, 0.0], [-2.0, 0.0]]);
        let mut av = [Avoider::new(P), Avoider::new(P)];
        let mut min_d = f64::INFINITY;
        for _ in 0..WATCHDOG {
            let mut a = [[0.0; 2]; 2];
            for i in 0..2 {
                let id = TrackId::Uav(1 - i as u32);
                let other = Track { id, pos: p[1 - i], vel: v[1 - i], radius: 0.0 };
                a[i] = av[i].step(p[i], v[i], pd(p[i], v[i], goal[i]), &[other]).accel;
            }
            for i in 0..2 {
                v[i] = add(v[i], scale(a[i], DT));
                p[i] = add(p[i], scale(v[i], DT));
            }
            min_d = min_d.min(norm(sub(p[0], p[1])));
        }
        (min_d, norm(sub(p[0], goal[0])).max(norm(sub(p[1], goal[1]))))
    }

    #[test]
    fn closed_loop_two_uavs_head_on_never_come_closer_than_one_metre() {
        for offset in [0.0, 0.5] {
            let (min_d, err) = fly_pair(offset);
            println!("two uavs, offset {offset}: min distance {min_d:.3}, goal error {err:.3}");
            assert!(min_d >= 1.0 && err < 0.5, "offset {offset}: min {min_d}, err {err}");
        }
    }
}
