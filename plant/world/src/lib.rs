//! The physical world of a mission, as a pure library: bodies, disturbances, the target,
//! obstacles and the radio links.
//!
//! [`World`] is the physics and nothing else: every UAV body is a 2-D double integrator driven
//! by its held command times its actuator effectiveness plus its unknown disturbance, the target
//! follows its own linear dynamics with an unknown input, and the radio says which links exist
//! at time t. Each tick it tells every UAV only what its own sensors and radio would
//! ([`World::sample`]). It does no I/O and reads no clock: the plant process runs it on the
//! lockstep or the wall clock over a transport, and `simulate` runs it in one process.
//!
//! Integration is classical RK4 over one plant step with each UAV's command held constant
//! (zero-order hold), the disturbance and the target input evaluated at the RK4 stage times.

use uav_contract::basis::Bases;
use uav_contract::ids::UavId;
use uav_contract::records::TrajectoryRow;
use uav_contract::rng::SplitMix64;
use uav_contract::scenario::{Fault, Obstacle, Scenario};
use uav_contract::wire::plant_to_agent::{Hop, Sample, TargetFix, Track, TrackKind};

/// Where a UAV body is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyState {
    /// Flying the mission.
    Flying,
    /// Its process is gone (killed): the body is out of the world.
    Down,
    /// It left the mission and landed.
    Landed,
}

/// One UAV body.
#[derive(Clone, Debug)]
pub struct Body {
    /// State [px, vx, py, vy].
    pub x: [f64; 4],
    /// Where it is in its life.
    pub state: BodyState,
    /// Loss of effectiveness Omega currently applied.
    pub loss: f64,
    kappa: [Vec<f64>; 2],
    /// Where the autopilot's failsafe holds the body while no command comes.
    hold: Option<[f64; 2]>,
    /// How long it has held there, s.
    held_s: f64,
}

/// Position-hold gains of the autopilot failsafe (1/s^2, 1/s): critically damped at 1 rad/s, so
/// a body at 9 m/s stops within about 3.3 m, braking at up to 18 m/s^2.
pub const HOLD_KP: f64 = 1.0;
/// See [`HOLD_KP`].
pub const HOLD_KD: f64 = 2.0;
/// After this long without a command the failsafe lands the body, as a flight controller does
/// on a lasting loss of offboard control (a UAV whose radio links are all cut leaves the
/// mission like a killed one). Longer than any freeze the soak draws (3 s).
pub const FAILSAFE_LAND_S: f64 = 5.0;

impl Body {
    /// How long its autopilot has held it without a command, s (0 while commanded).
    pub fn held_s(&self) -> f64 {
        self.held_s
    }
}

/// The world.
pub struct World {
    /// After this long without a command a held body lands (`FAILSAFE_LAND_S`); None when the
    /// bodies' autopilots decide that themselves (simulated MAVLink vehicles).
    pub failsafe_land_s: Option<f64>,
    dt: f64,
    /// Plant steps per control period.
    every: u64,
    /// Bodies, index = id - 1.
    pub bodies: Vec<Body>,
    /// Target state.
    pub target: [f64; 4],
    target_theta: Bases,
    target_kappa: [Vec<f64>; 2],
    wind_theta: Bases,
    /// Scratch of [`World::step`]: the wind's and the target's base functions at its instants.
    wind_at: StageValues,
    target_at: StageValues,
    obstacles: Vec<Obstacle>,
    sensing_range: Option<f64>,
    faults: Vec<Fault>,
    /// The link cuts among `faults`: (edge, from, until).
    cuts: Vec<([UavId; 2], f64, f64)>,
    /// Per link interval, per UAV (index = id - 1), its scheduled neighbours in ascending
    /// order: the radio asks this for every UAV twice a control period, and scanning every
    /// edge of the interval for each UAV made it O(n * edges) per tick (12 % of ring128 in one
    /// process). Sorted once here, so a sample's neighbour list, which keeps them in order,
    /// needs no sort of its own.
    adjacency: Vec<Vec<Vec<UavId>>>,
    /// [`World::links_steady`] at the tick it was last asked for, which every sample asks:
    /// worked out once a tick.
    steady: std::cell::Cell<Option<(u64, bool)>>,
    /// Current tick.
    pub tick: u64,
    scenario: Scenario,
}

fn rows(k: &[Vec<f64>], m: usize) -> [Vec<f64>; 2] {
    if k.len() == 2 {
        [k[0].clone(), k[1].clone()]
    } else {
        [vec![0.0; m], vec![0.0; m]]
    }
}

/// Base-function values at the three instants an RK4 step from `t` evaluates (`t`, `t + h/2`,
/// `t + h`: [`rk4`]'s stages 0, 1 and 2), shared by every body of the step: a step evaluates
/// each base function 3 times instead of 8 times per body.
#[derive(Clone, Debug, Default)]
struct StageValues {
    values: [Vec<f64>; 3],
}

impl StageValues {
    fn fill(&mut self, theta: &Bases, t: f64, h: f64) {
        for (v, tt) in self.values.iter_mut().zip([t, t + h / 2.0, t + h]) {
            theta.eval_into(tt, v);
        }
    }

    /// `row . theta` at [`rk4`]'s `stage`.
    fn dot(&self, row: &[f64], stage: usize) -> f64 {
        row.iter().zip(&self.values[stage]).map(|(k, v)| k * v).sum()
    }
}

impl World {
    /// The rows of `trajectory.csv` at this instant: the target's (uav 0), then each flying
    /// body's.
    pub fn trajectory_rows(&self) -> impl Iterator<Item = TrajectoryRow> + '_ {
        let t = self.t();
        let row = move |uav: usize, x: &[f64; 4]| TrajectoryRow {
            t,
            uav: uav as u16,
            px: x[0],
            py: x[2],
            vx: x[1],
            vy: x[3],
        };
        std::iter::once(row(0, &self.target)).chain(
            self.bodies
                .iter()
                .enumerate()
                .filter(|(_, b)| b.state == BodyState::Flying)
                .map(move |(i, b)| row(i + 1, &b.x)),
        )
    }

    /// The world at t = 0.
    pub fn new(s: &Scenario) -> Self {
        let bodies = s
            .uav
            .iter()
            .map(|u| Body {
                x: [u.p0[0], u.v0[0], u.p0[1], u.v0[1]],
                state: BodyState::Flying,
                loss: 0.0,
                kappa: rows(&u.kappa, s.wind.theta.len()),
                hold: None,
                held_s: 0.0,
            })
            .collect();
        Self {
            failsafe_land_s: Some(FAILSAFE_LAND_S),
            dt: s.dt,
            every: s.control_every(),
            bodies,
            target: s.target.x0,
            target_theta: Bases::new(&s.target.theta),
            target_kappa: rows(&s.target.kappa, s.target.theta.len()),
            wind_theta: Bases::new(&s.wind.theta),
            wind_at: StageValues::default(),
            target_at: StageValues::default(),
            obstacles: s.obstacles.clone(),
            sensing_range: s.avoidance.as_ref().map(|a| a.sensing_range),
            faults: s.all_faults(),
            cuts: s
                .all_faults()
                .iter()
                .filter_map(|f| match f {
                    Fault::LinkCut { edge, at, until } => Some((*edge, *at, *until)),
                    _ => None,
                })
                .collect(),
            adjacency: s
                .links
                .iter()
                .map(|l| {
                    UavId::all(s.n())
                        .map(|id| {
                            let mut v: Vec<UavId> = l.neighbours_of(id).collect();
                            v.sort_unstable();
                            v
                        })
                        .collect()
                })
                .collect(),
            steady: std::cell::Cell::new(None),
            tick: 0,
            scenario: s.clone(),
        }
    }

    /// Whether the current plant step starts a control period (agents compute now).
    pub fn control_tick(&self) -> bool {
        self.tick.is_multiple_of(self.every)
    }

    /// Simulated time now.
    pub fn t(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// Applies the physical faults (actuator loss) scheduled at or before now.
    fn apply_physical_faults(&mut self) {
        let t = self.t();
        for f in &self.faults {
            if let Fault::Actuator { uav, at, omega } = f {
                if *at <= t + 1e-12 {
                    if let Some(b) = self.bodies.get_mut(uav.index()) {
                        b.loss = *omega;
                    }
                }
            }
        }
    }

    /// Whether the link i-j is cut by a scheduled link fault at time t.
    fn cut(&self, i: UavId, j: UavId, t: f64) -> bool {
        self.cuts.iter().any(|(edge, at, until)| {
            ((edge[0] == i && edge[1] == j) || (edge[0] == j && edge[1] == i)) && *at <= t && t < *until
        })
    }

    /// UAV `id`'s scheduled neighbours at `t` (as the interval's `neighbours_of`).
    fn scheduled(&self, id: UavId, t: f64) -> &[UavId] {
        self.adjacency[self.scenario.link_index_at(t)].get(id.index()).map_or(&[], Vec::as_slice)
    }

    fn flying(&self, id: UavId) -> bool {
        self.bodies.get(id.index()).is_some_and(|b| b.state == BodyState::Flying)
    }

    /// UAV `id`'s autopilot landed it (a simulated MAVLink vehicle): it is out of the mission.
    pub fn land(&mut self, id: UavId) {
        if let Some(b) = self.bodies.get_mut(id.index()) {
            if b.state == BodyState::Flying {
                b.state = BodyState::Landed;
            }
        }
    }

    /// UAV `id`'s process is gone: its body leaves the world (a landed body stays landed).
    pub fn take_down(&mut self, id: UavId) {
        if let Some(b) = self.bodies.get_mut(id.index()) {
            if b.state == BodyState::Flying {
                b.state = BodyState::Down;
            }
        }
    }

    /// UAV `id` was started again: it takes off from where its body came down, at rest. The
    /// multi-process plant and the in-process simulation both call this, so a rejoin is the
    /// same in both.
    pub fn rejoin(&mut self, id: UavId) {
        if let Some(b) = self.bodies.get_mut(id.index()) {
            b.state = BodyState::Flying;
            b.x[1] = 0.0;
            b.x[3] = 0.0;
            b.hold = None;
            b.held_s = 0.0;
        }
    }

    /// UAVs in radio contact with `id` now, ascending.
    pub fn neighbours(&self, id: UavId) -> Vec<UavId> {
        let mut v = Vec::new();
        self.neighbours_into(id, self.t(), &mut v);
        v
    }

    /// UAVs whose link with `id` comes up within the next two control periods.
    pub fn links_soon(&self, id: UavId, now: &[UavId]) -> Vec<UavId> {
        let mut v = Vec::new();
        self.links_soon_into(id, now, &mut v);
        v
    }

    /// Whether no link can come up within the next two control periods: the radio schedule
    /// keeps its interval over them and the mission cuts no link. Then [`World::links_soon`]
    /// of the UAVs' current neighbours is empty for every UAV (whether a link carries depends
    /// only on its UAV flying, as now), which [`World::sample_into`] uses to skip the search on
    /// nearly every tick.
    fn links_steady(&self) -> bool {
        if !self.cuts.is_empty() {
            return false;
        }
        let now = self.scenario.link_index_at(self.t());
        (1..=2).all(|h| self.scenario.link_index_at(self.t() + (h * self.every) as f64 * self.dt) == now)
    }

    /// [`World::links_soon`] into `v` (cleared first; no allocation once it has the room).
    fn links_soon_into(&self, id: UavId, now: &[UavId], v: &mut Vec<UavId>) {
        v.clear();
        for h in 1..=2 {
            let t = self.t() + (h * self.every) as f64 * self.dt;
            for &j in self.scheduled(id, t) {
                if self.linked(id, j, t) && !now.contains(&j) && !v.contains(&j) {
                    v.push(j);
                }
            }
        }
        v.sort_unstable();
    }

    /// UAVs in radio contact with `id` at time `t`, ascending, into `v` (cleared first).
    fn neighbours_into(&self, id: UavId, t: f64, v: &mut Vec<UavId>) {
        v.clear();
        // `scheduled` is ascending, and so stays what the filter keeps.
        v.extend(self.scheduled(id, t).iter().copied().filter(|&j| self.linked(id, j, t)));
    }

    /// Whether a scheduled link from `id` to `j` carries at `t`: `j` flies and no cut holds.
    fn linked(&self, id: UavId, j: UavId, t: f64) -> bool {
        self.flying(j) && !self.cut(id, j, t)
    }

    /// The target fix UAV `id` gets, if its sensor sees the target.
    pub fn target_fix(&self, id: UavId) -> Option<TargetFix> {
        let primary = self.scenario.links_at(self.t()).pinned.contains(&id);
        let backup = self.scenario.backup_sensor.iter().any(|b| b.uav == id);
        (primary || backup).then_some(TargetFix { state: self.target, primary })
    }

    /// Position and velocity of obstacle `i` at time t.
    pub fn obstacle_at(o: &Obstacle, t: f64) -> ([f64; 2], [f64; 2]) {
        if o.waypoints.is_empty() {
            return ([o.pos[0] + o.vel[0] * t, o.pos[1] + o.vel[1] * t], o.vel);
        }
        let mut from = o.pos;
        let mut left = o.speed * t;
        for w in &o.waypoints {
            let d = ((w[0] - from[0]).powi(2) + (w[1] - from[1]).powi(2)).sqrt();
            if d > 0.0 && left < d {
                let u = [(w[0] - from[0]) / d, (w[1] - from[1]) / d];
                return ([from[0] + u[0] * left, from[1] + u[1] * left], [u[0] * o.speed, u[1] * o.speed]);
            }
            left -= d;
            from = *w;
        }
        (from, [0.0, 0.0])
    }

    /// Obstacles of the scenario, positions now.
    pub fn obstacles_now(&self) -> Vec<([f64; 2], f64)> {
        let t = self.t();
        self.obstacles.iter().map(|o| (Self::obstacle_at(o, t).0, o.radius)).collect()
    }

    /// What UAV `id`'s onboard sensor sees within range.
    pub fn tracks(&self, id: UavId) -> Vec<Track> {
        let mut v = Vec::new();
        self.tracks_into(id, &mut v);
        v
    }

    /// [`World::tracks`] into `v` (cleared first).
    fn tracks_into(&self, id: UavId, v: &mut Vec<Track>) {
        v.clear();
        let Some(range) = self.sensing_range else {
            return;
        };
        let me = &self.bodies[id.index()].x;
        let t = self.t();
        // A coordinate apart by more than the range (with a margin far above round-off) rules
        // a point out before the distance is taken: the same answers as the distance alone, at
        // a compare per body for the many far away (this runs for every UAV on every tick).
        let far = range * (1.0 + 1e-9);
        let near = |p: [f64; 2]| {
            (p[0] - me[0]).abs() <= far
                && (p[1] - me[2]).abs() <= far
                && ((p[0] - me[0]).powi(2) + (p[1] - me[2]).powi(2)).sqrt() <= range
        };
        for (i, o) in self.obstacles.iter().enumerate() {
            let (pos, vel) = Self::obstacle_at(o, t);
            if near(pos) {
                v.push(Track { kind: TrackKind::Obstacle, id: i as u32, pos, vel, radius: o.radius });
            }
        }
        for (i, b) in self.bodies.iter().enumerate() {
            let j = UavId::from_index(i);
            if j != id && b.state == BodyState::Flying && near([b.x[0], b.x[2]]) {
                v.push(Track {
                    kind: TrackKind::Uav,
                    id: j.get() as u32,
                    pos: [b.x[0], b.x[2]],
                    vel: [b.x[1], b.x[3]],
                    radius: 0.0,
                });
            }
        }
    }

    /// UAV `id`'s own state as its navigation sensors report it: the true state plus seeded
    /// Gaussian noise. The noise of a (UAV, tick) pair is a pure function of the seed, so every
    /// sample of that tick (and the in-process simulation) sees the same value.
    pub fn measured(&self, id: UavId) -> [f64; 4] {
        let x = self.bodies[id.index()].x;
        let hw = &self.scenario.hardware;
        if hw.position_noise == 0.0 && hw.velocity_noise == 0.0 {
            return x;
        }
        let mut rng =
            SplitMix64(hw.noise_seed ^ (id.get() as u64) << 48 ^ self.tick.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut gauss = || {
            // Box-Muller from two uniforms in (0, 1].
            let u1 = ((rng.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
            let u2 = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        let (sp, sv) = (hw.position_noise, hw.velocity_noise);
        [x[0] + sp * gauss(), x[1] + sv * gauss(), x[2] + sp * gauss(), x[3] + sv * gauss()]
    }

    /// UAV `id`'s sensor sample for the current tick.
    pub fn sample(&self, id: UavId) -> Sample {
        let mut s = Sample::blank();
        self.sample_into(id, &mut s);
        s
    }

    /// [`World::sample`] written over `s`, reusing its vectors: a plant or simulation that keeps
    /// one sample per UAV allocates nothing here once they have grown to the swarm's degree.
    pub fn sample_into(&self, id: UavId, s: &mut Sample) {
        s.tick = self.tick / self.every;
        s.t = self.t();
        s.state = self.measured(id);
        s.target = self.target_fix(id);
        self.neighbours_into(id, s.t, &mut s.neighbours);
        let steady = match self.steady.get() {
            Some((tick, steady)) if tick == self.tick => steady,
            _ => {
                let steady = self.links_steady();
                self.steady.set(Some((self.tick, steady)));
                steady
            }
        };
        if steady {
            // Every link of the next two periods is up now (or its UAV is not flying).
            s.links_soon.clear();
        } else {
            self.links_soon_into(id, &s.neighbours, &mut s.links_soon);
        }
        self.tracks_into(id, &mut s.tracks);
        s.preflight = false;
        s.hop = Hop::Command;
        s.commanded = self.bodies[id.index()].hold.is_none();
        s.end = false;
    }

    /// Integrates one step with `commands[i]` held for UAV i+1 (None: zero command).
    pub fn step(&mut self, commands: &[Option<[f64; 2]>]) {
        self.apply_physical_faults();
        let t = self.t();
        let h = self.dt;
        self.wind_at.fill(&self.wind_theta, t, h);
        self.target_at.fill(&self.target_theta, t, h);
        let wind_at = &self.wind_at;
        for (i, b) in self.bodies.iter_mut().enumerate() {
            if b.state != BodyState::Flying {
                continue;
            }
            let Some(u) = commands.get(i).copied().flatten() else {
                // No command this tick (its agent is frozen or late): the autopilot's failsafe
                // holds the position where the commands stopped, rejecting the wind (as a flight
                // controller's position hold does on a loss of offboard control), instead of
                // letting the body drift through the formation.
                let hold = *b.hold.get_or_insert([b.x[0], b.x[2]]);
                b.held_s += h;
                if self.failsafe_land_s.is_some_and(|l| b.held_s >= l - 1e-9) {
                    b.state = BodyState::Landed;
                    continue;
                }
                let f = |_: usize, x: &[f64; 4]| -> [f64; 4] {
                    [
                        x[1],
                        -HOLD_KP * (x[0] - hold[0]) - HOLD_KD * x[1],
                        x[3],
                        -HOLD_KP * (x[2] - hold[1]) - HOLD_KD * x[3],
                    ]
                };
                b.x = rk4(f, &b.x, h);
                continue;
            };
            b.hold = None;
            b.held_s = 0.0;
            let u = saturate(u, self.scenario.hardware.max_accel);
            let beta = 1.0 - b.loss;
            let kappa = &b.kappa;
            let f = |stage: usize, x: &[f64; 4]| -> [f64; 4] {
                [x[1], beta * u[0] + wind_at.dot(&kappa[0], stage), x[3], beta * u[1] + wind_at.dot(&kappa[1], stage)]
            };
            b.x = rk4(f, &b.x, h);
        }
        let tk = &self.target_kappa;
        let at = &self.target_at;
        let g = |stage: usize, x: &[f64; 4]| -> [f64; 4] { [x[1], at.dot(&tk[0], stage), x[3], at.dot(&tk[1], stage)] };
        self.target = rk4(g, &self.target, h);
        self.tick += 1;
    }
}

/// A command limited to the motors' bound (by its norm, keeping its direction).
pub fn saturate(u: [f64; 2], bound: Option<f64>) -> [f64; 2] {
    match bound {
        Some(m) => {
            let n = (u[0] * u[0] + u[1] * u[1]).sqrt();
            if n > m {
                [u[0] * m / n, u[1] * m / n]
            } else {
                u
            }
        }
        None => u,
    }
}

/// One classical RK4 step of length `h` from `x`. The right-hand side is told the stage
/// instead of the time: 0 for the step's start, 1 for its middle (the two middle evaluations)
/// and 2 for its end, so that it can take time-dependent terms from values computed once per
/// step (`StageValues`).
pub fn rk4(f: impl Fn(usize, &[f64; 4]) -> [f64; 4], x: &[f64; 4], h: f64) -> [f64; 4] {
    let add = |a: &[f64; 4], b: &[f64; 4], s: f64| [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s, a[3] + b[3] * s];
    let k1 = f(0, x);
    let k2 = f(1, &add(x, &k1, h / 2.0));
    let k3 = f(1, &add(x, &k2, h / 2.0));
    let k4 = f(2, &add(x, &k3, h));
    let mut out = *x;
    for i in 0..4 {
        out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn scenario(name: &str) -> Scenario {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios").join(format!("{name}.toml"));
        Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn the_fire_follows_its_spiral() {
        let s = scenario("fire6");
        let mut w = World::new(&s);
        let steps = 10_000; // 10 s
        for _ in 0..steps {
            w.step(&[]);
        }
        let t = w.t();
        let (a, b) = (0.1, 0.2);
        assert!((w.target[0] - a * t * t.cos()).abs() < 1e-6, "{:?}", w.target);
        assert!((w.target[2] - b * t * t.sin()).abs() < 1e-6, "{:?}", w.target);
    }

    #[test]
    fn a_body_under_constant_command_and_disturbance_moves_as_computed() {
        let s = scenario("fire6");
        let mut w = World::new(&s);
        // UAV 2: d = +[8 sin 2t, 0.1 t cos 2t]; command u = (1, 0).
        let mut cmds = vec![None; 6];
        cmds[1] = Some([1.0, 0.0]);
        for _ in 0..1000 {
            w.step(&cmds);
        }
        let t: f64 = 1.0;
        // vx = t + 8 (1 - cos 2t)/2 ; px = -26 + t^2/2 + 4 (t - sin(2t)/2)
        let vx = t + 4.0 * (1.0 - (2.0 * t).cos());
        let px = -26.0 + t * t / 2.0 + 4.0 * (t - (2.0 * t).sin() / 2.0);
        let x = w.bodies[1].x;
        assert!((x[1] - vx).abs() < 1e-9 && (x[0] - px).abs() < 1e-9, "{x:?}");
    }

    #[test]
    fn the_radio_follows_the_schedule_and_drops_links_of_bodies_that_are_down() {
        let s = scenario("switch3");
        let mut w = World::new(&s);
        let id = UavId::lit;
        assert_eq!(w.neighbours(id(2)), vec![id(1), id(3)]);
        assert!(w.target_fix(id(1)).is_some_and(|f| f.primary));
        assert!(w.target_fix(id(2)).is_none());
        w.tick = 60_000; // topology b: 2-3, 3-1, target -> 2
        assert_eq!(w.neighbours(id(1)), vec![id(3)]);
        assert!(w.target_fix(id(2)).is_some());
        w.take_down(id(3));
        assert_eq!(w.neighbours(id(1)), Vec::<UavId>::new());
    }

    #[test]
    fn a_sample_s_coming_links_are_those_the_full_search_finds_on_every_tick() {
        // switch3 changes its graph eight times; fire6-partition cuts links; ring16 keeps one
        // graph; a body going down midway changes who is linked.
        for name in ["switch3", "fire6-partition", "ring16"] {
            let mut s = scenario(name);
            // The partition's cuts end at 60 s instead of at the mission's end: links come back.
            for f in &mut s.faults {
                if let Fault::LinkCut { until, .. } = f {
                    *until = 60.0;
                }
            }
            let mut w = World::new(&s);
            let mut coming = 0;
            let mut sample = Sample::blank();
            let ticks = s.ticks().min(120_000);
            for k in 0..ticks {
                if k == ticks / 3 {
                    w.take_down(UavId::lit(2));
                }
                // Around every change of the graph, and a sparse sweep elsewhere.
                let near_change = s.links.iter().any(|l| (l.from - w.t()).abs() < 0.01) || (w.t() - 60.0).abs() < 0.01;
                if near_change || k % 97 == 0 {
                    for id in UavId::all(s.n()) {
                        w.sample_into(id, &mut sample);
                        assert_eq!(
                            sample.links_soon,
                            w.links_soon(id, &sample.neighbours),
                            "{name}, tick {k}, UAV {id}"
                        );
                        coming += sample.links_soon.len();
                    }
                }
                w.tick += 1;
            }
            if name != "ring16" {
                assert!(coming > 0, "{name}: links coming up must occur");
            }
        }
    }

    #[test]
    fn without_commands_the_failsafe_stops_the_body_near_where_they_stopped() {
        let s = scenario("fire6");
        let mut w = World::new(&s);
        w.bodies[1].x = [0.0, 9.0, 0.0, 0.0];
        for _ in 0..4_500 {
            w.step(&[]); // 4.5 s without any command, under fire6's 8 m/s^2 wind
        }
        let x = w.bodies[1].x;
        // Critically damped from 9 m/s at 1 rad/s: x(t) = 9 t e^-t, 0.45 m at 4.5 s, on its way
        // back to the hold point.
        assert_eq!(w.bodies[1].state, BodyState::Flying);
        assert!(x[0] > 0.0 && x[0] < 0.5 && x[2].abs() < 0.05 && x[1].abs() < 0.5, "{x:?}");
        // A command again ends the hold.
        w.step(&[None, Some([0.0, 0.0])]);
        assert!(w.bodies[1].hold.is_none());
    }

    #[test]
    fn after_five_seconds_without_a_command_the_failsafe_lands_the_body() {
        let s = scenario("fire6");
        let mut w = World::new(&s);
        let steps = (FAILSAFE_LAND_S / s.dt).round() as usize;
        // A command just before the limit starts the count again.
        for _ in 0..steps - 1 {
            w.step(&[]);
        }
        w.step(&[Some([0.0, 0.0]); 6]);
        for _ in 0..steps - 1 {
            w.step(&[]);
        }
        assert!(w.bodies.iter().all(|b| b.state == BodyState::Flying));
        w.step(&[]);
        assert!(w.bodies.iter().all(|b| b.state == BodyState::Landed), "landed after {FAILSAFE_LAND_S} s");
    }

    #[test]
    fn sensor_noise_is_seeded_per_uav_and_tick_with_the_stated_spread() {
        let mut s = scenario("switch3");
        s.hardware.position_noise = 0.05;
        s.hardware.velocity_noise = 0.2;
        s.hardware.noise_seed = 9;
        let mut w = World::new(&s);
        let id = UavId::lit(2);
        assert_eq!(w.measured(id), w.measured(id), "the same tick, the same noise");
        let (mut sp, mut sv, mut mean) = (0.0, 0.0, 0.0);
        let n = 20_000;
        for k in 0..n {
            w.tick = k;
            let (m, x) = (w.measured(id), w.bodies[1].x);
            sp += (m[0] - x[0]).powi(2);
            sv += (m[3] - x[3]).powi(2);
            mean += m[2] - x[2];
        }
        let (sp, sv, mean) = ((sp / n as f64).sqrt(), (sv / n as f64).sqrt(), mean / n as f64);
        assert!((sp - 0.05).abs() < 0.003 && (sv - 0.2).abs() < 0.01 && mean.abs() < 0.002, "{sp} {sv} {mean}");
        assert_ne!(w.measured(UavId::lit(1))[0] - w.bodies[0].x[0], w.measured(id)[0] - w.bodies[1].x[0]);
    }

    #[test]
    fn motors_deliver_at_most_their_bound_in_the_commanded_direction() {
        assert_eq!(saturate([3.0, 4.0], Some(2.5)), [1.5, 2.0]);
        assert_eq!(saturate([0.3, 0.4], Some(2.5)), [0.3, 0.4]);
        assert_eq!(saturate([30.0, 40.0], None), [30.0, 40.0]);
    }

    #[test]
    fn a_rejoining_body_takes_off_at_rest_where_it_came_down() {
        let s = scenario("switch3");
        let mut w = World::new(&s);
        w.bodies[1].x = [1.0, 2.0, 3.0, 4.0];
        w.take_down(UavId::lit(2));
        assert_eq!(w.bodies[1].state, BodyState::Down);
        w.rejoin(UavId::lit(2));
        assert_eq!((w.bodies[1].state, w.bodies[1].x), (BodyState::Flying, [1.0, 0.0, 3.0, 0.0]));
    }

    #[test]
    fn an_actuator_fault_scales_the_command() {
        let mut s = scenario("switch3");
        s.wind.theta.clear();
        for u in &mut s.uav {
            u.kappa.clear();
        }
        s.faults = vec![Fault::Actuator { uav: UavId::lit(1), at: 0.0, omega: 0.25 }];
        let mut w = World::new(&s);
        for _ in 0..1000 {
            w.step(&[Some([1.0, 0.0]), None, None]);
        }
        assert!((w.bodies[0].x[1] - 0.75).abs() < 1e-9);
    }

    #[test]
    fn waypoint_obstacles_move_along_their_path_and_stop_at_the_end() {
        let o = Obstacle {
            pos: [0.0, 0.0],
            radius: 0.5,
            vel: [0.0, 0.0],
            waypoints: vec![[10.0, 0.0], [10.0, 10.0]],
            speed: 2.0,
        };
        assert_eq!(World::obstacle_at(&o, 2.5).0, [5.0, 0.0]);
        assert_eq!(World::obstacle_at(&o, 7.5), ([10.0, 5.0], [0.0, 2.0]));
        assert_eq!(World::obstacle_at(&o, 100.0), ([10.0, 10.0], [0.0, 0.0]));
    }
}
