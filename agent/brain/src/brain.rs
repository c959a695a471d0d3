//! The agent's brain: one UAV's whole decision logic as a pure state machine.
//!
//! [`Brain::step`] takes this tick's sensor sample and the shares heard from radio neighbours
//! and returns the command for the plant, the share for the neighbours and the log events. It
//! reads no clock (time is the sample's), does no I/O and never sees another UAV's state other
//! than what a share carries, so the same code runs over iceoryx2, in one process in tests, or
//! over any other transport.
//!
//! Per tick it
//! 1. merges heartbeats and departures into its [`Membership`] view;
//! 2. keeps the freshest target fix (own sensor, or relayed by neighbours);
//! 3. pins itself to the target if the radio schedule says so, or as a backup sensor once the
//!    UAV it covers has left its view;
//! 4. on a view change, runs Algorithm 2 ([`Reassignment`]) and re-forms on its new slot;
//! 5. forms xi_i from its own formation offset and its neighbours' (each propagated from the
//!    tick it was sent to now by the double integrator's free motion; robust protocol: with the
//!    acceleration the share announced, and for a while after its slot moved also against the
//!    target estimate it holds, the re-formation pin), and steps protocol 7;
//! 6. estimates its actuator health and leaves the mission when it is beyond Omega-hat;
//! 7. lets collision avoidance override the command near obstacles and other UAVs. The
//!    adaptive states are frozen meanwhile, so they do not wind up on an error made on purpose,
//!    and the offset it shares is blended towards its target estimate (what it would share on
//!    its slot), so its detour does not drag the rest of the formation off the circle.

use crate::avoidance::{AvoidanceEvent, AvoidanceOutput, AvoidanceParams, Avoider, Track, TrackId};
use crate::barrier::Barrier;
use crate::controller::{CommandParts, Controller, Terms};
use crate::formation::{Circle, SlotIndex};
use crate::health::{Health, OmegaEstimator};
use crate::identify::TargetInput;
use crate::membership::{Membership, MembershipEvent};
use crate::reassign::Reassignment;
use crate::riccati::ProtocolGains;
use nalgebra::{Vector2, Vector4};
use std::collections::BTreeMap;
use std::sync::Arc;
use uav_contract::basis::Bases;
use uav_contract::ids::{ByUav, UavId};
pub use uav_contract::records::AgentEvent;
use uav_contract::records::Threat;
use uav_contract::scenario::{AvoidanceMethod, MissionPlan, Protocol};
use uav_contract::wire::agent_to_agent::{Share, ViewTag};
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_contract::wire::plant_to_agent::{Sample, TrackKind};

/// Why a brain could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BrainError {
    /// The id is outside the mission.
    #[error("UAV {id} is not in the mission (it has UAVs 1..={n})")]
    UnknownId {
        /// The id.
        id: UavId,
        /// Mission size.
        n: usize,
    },
    /// The ARE has no solution for the mission's weights.
    #[error("controller design failed: {0}")]
    Design(#[from] crate::riccati::AreError),
}

/// What one step produces.
#[derive(Clone, Debug)]
pub struct Output {
    /// The command for the plant.
    pub command: AgentMsg,
    /// The share for the neighbours (None once the UAV has stopped communicating). Shared, so
    /// an in-process transport hands it to every receiver and a process publishes it without
    /// a copy of the struct; hand it back with [`Brain::recycle`] once nobody else holds it.
    pub share: Option<Arc<Share>>,
    /// Log events.
    pub events: Vec<AgentEvent>,
}

#[derive(Clone, Debug)]
struct Heard {
    share: Arc<Share>,
    /// The tick it was heard at.
    at: u64,
}

/// A neighbour's acknowledgement of this UAV's heartbeat list (`Share::acks`) counts as long
/// as its share was heard at most this many ticks ago. Beyond, it gets the whole list: a
/// restarted process of that neighbour (which holds nothing yet) cannot hide behind the last
/// share of the one before.
const ACK_FRESH_TICKS: u64 = 2;

/// From this control period on (s), the robust protocol averages the terms of xi instead of
/// summing them. Measured (docs/CONTROL.md): summing holds fire6 to 0.04 m at 100 ms and
/// diverges at 500 ms on switch3, loss3 and moving3; averaging holds those at 500 ms and costs
/// fire6 a slower convergence at short periods (0.6-1.0 m instead of 0.01-0.02 m over [45, 50) s
/// at 10 ms).
const AVERAGE_FROM_PERIOD: f64 = 0.25;
/// The shortest silence (control periods) after which a UAV is declared lost.
const MIN_TIMEOUT_TICKS: u64 = 3;
/// How long (ticks) a UAV keeps announcing its departure before it falls silent.
const LEAVE_ANNOUNCE_TICKS: u64 = 20;
/// After a decision, rows keep flooding until every radio neighbour of the view acknowledged it
/// (its share names the view as `decided`), and at most this many ticks (a neighbour that moved
/// on to another view never acknowledges this one).
const FLOOD_AFTER_DECISION: u64 = 200;
/// Up to this radio latency (control periods) a UAV sends a neighbour only the cost rows it
/// lacks: every UAV that will hear a share is among the sender's `neighbours` or `links_soon`
/// (links up within two periods) of the tick it was sent. Beyond, every row held is sent.
const ROWS_BY_NEED_UP_TO_DELAY: u64 = 2;
/// Target information older than this many silence timeouts makes a UAV that is not pinned
/// hold station: flooding brings a fix within the graph diameter in ticks, so a longer silence
/// means no UAV of this component sees the target (a partition, or every sensor lost).
const TARGET_STALE_TIMEOUTS: u64 = 4;
/// Time to blend the shared offset fully to the target estimate when an avoidance starts, s.
const DETOUR_IN_S: f64 = 0.1;
/// Time to blend it back to the true offset after the hand-back, s.
const DETOUR_OUT_S: f64 = 2.0;
/// Robust protocol, after a decision that moves this UAV's slot: for this long (s) it also
/// steers against the target estimate it holds (a pin of weight [`REFORM_PIN_WEIGHT`]), so the
/// re-formation is not left to the slow mode of the graph (docs/CONTROL.md, re-formation).
const REFORM_PIN_S: f64 = 6.0;
/// Then the weight fades out over this long (s), smoothly, back to the consensus law alone.
const REFORM_FADE_S: f64 = 4.0;
/// The re-formation pin's weight: that of the real pin.
const REFORM_PIN_WEIGHT: f64 = 1.0;

/// One UAV's brain.
pub struct Brain {
    id: UavId,
    plan: MissionPlan,
    circle: Circle,
    ctrl: Controller,
    membership: Membership,
    slot: SlotIndex,
    n_slots: usize,
    formation_tag: Option<ViewTag>,
    pending: Option<Reassignment>,
    decided_at: Option<u64>,
    /// Some radio neighbour of the decided view has not acknowledged the decision yet (as of the
    /// last step): the rows keep flooding for it.
    unacknowledged: bool,
    heard: ByUav<Heard>,
    target: Option<(u64, [f64; 4])>,
    pinned: bool,
    holding: bool,
    hold_at: [f64; 2],
    omega: OmegaEstimator,
    target_input: TargetInput,
    offset_accel: Option<[f64; 2]>,
    last_u: Option<(u64, [f64; 2], [f64; 2])>,
    leaving_since: Option<u64>,
    /// Robust protocol: the tick of the last decision that moved this UAV's slot (or changed
    /// the formation's size), which starts the re-formation pin.
    reform_since: Option<u64>,
    avoider: Option<AvoidLaw>,
    /// The plan's target and wind base functions in evaluation form, and their values.
    target_bases: Bases,
    wind_bases: Bases,
    theta0: Vec<f64>,
    theta: Vec<f64>,
    started: bool,
    avoiding: bool,
    detour: f64,
    telemetry_every: u64,
    timeout_ticks: u64,
    /// A share its caller handed back ([`Brain::recycle`]): the next share is written into it,
    /// its lists refilled in their capacity, so a steady tick allocates no share.
    spare: Option<Arc<Share>>,
    /// An events vector its caller handed back ([`Brain::recycle_events`]), refilled by the
    /// next step.
    spare_events: Vec<AgentEvent>,
    /// Every share carries every cost row held, whatever the neighbours hold (radio latency
    /// beyond [`ROWS_BY_NEED_UP_TO_DELAY`]; the tests' reference).
    rows_to_all: bool,
    /// Every share carries the whole heartbeat list (the tests' reference).
    whole_lists: bool,
}

impl Brain {
    /// A brain for UAV `id` of incarnation `incarnation` (0 at launch; a rejoining process uses
    /// the tick it starts at).
    pub fn new(id: UavId, incarnation: u32, plan: MissionPlan) -> Result<Self, BrainError> {
        if !id.in_mission(plan.n) {
            return Err(BrainError::UnknownId { id, n: plan.n });
        }
        let gains = match plan.gains.protocol {
            Protocol::Robust => ProtocolGains::design_sampled(&plan.gains.q, &plan.gains.r, plan.dt)?,
            _ => ProtocolGains::design(&plan.gains.q, &plan.gains.r)?,
        };
        let ctrl = Controller::new(gains, &plan.gains, plan.target_theta.len(), plan.wind_theta.len());
        // Never fewer than MIN_TIMEOUT_TICKS control periods: a neighbour is heard one period
        // late by construction, so a shorter timeout would declare everyone lost at once.
        let timeout_ticks = ((plan.fault_tolerance.silence_timeout / plan.dt).ceil() as u64).max(MIN_TIMEOUT_TICKS);
        let membership = Membership::new(id, incarnation, plan.n, timeout_ticks, incarnation as u64);
        let telemetry_every = ((plan.sample_period / plan.dt).round() as u64).max(1);
        let rows_to_all = plan.hardware.delay_ticks > ROWS_BY_NEED_UP_TO_DELAY;
        let avoider = plan.avoidance.as_ref().map(|a| {
            let params = AvoidanceParams {
                safety_radius: a.safety_radius,
                sensing_range: a.sensing_range,
                tcpa_threshold: a.tcpa_threshold,
                pn_gain: a.pn_gain,
                max_accel: a.max_accel,
            };
            let bound = plan.hardware.max_accel.map_or(a.max_accel, |m| m.min(a.max_accel));
            match a.method {
                AvoidanceMethod::Geometric => AvoidLaw::Geometric(Avoider::new(params)),
                AvoidanceMethod::Barrier => AvoidLaw::Barrier(Barrier::new(params, bound)),
                AvoidanceMethod::Shielded => {
                    AvoidLaw::Shielded(Avoider::new(params), Barrier::shield(params, plan.hardware.max_accel))
                }
            }
        });
        Ok(Self {
            id,
            circle: Circle { radius: plan.formation.radius, omega: plan.formation.omega },
            omega: OmegaEstimator::new(plan.wind_theta.len(), plan.fault_tolerance.omega_threshold)
                .with_velocity_noise(plan.hardware.velocity_noise, plan.dt),
            target_input: TargetInput::new(plan.target_theta.len()),
            offset_accel: None,
            slot: SlotIndex::new(id.get()).unwrap_or(SlotIndex::new(1).expect("1 is a slot")),
            n_slots: plan.n,
            target_bases: Bases::new(&plan.target_theta),
            wind_bases: Bases::new(&plan.wind_theta),
            // At launch the formation of slot i = UAV i is already agreed, unless the mission
            // asks for an assignment at take-off (a rejoiner always asks for one).
            formation_tag: if incarnation == 0 && !plan.formation.assign_at_start {
                Some(membership.tag())
            } else {
                None
            },
            membership,
            ctrl,
            plan,
            pending: None,
            decided_at: None,
            unacknowledged: true,
            heard: ByUav::default(),
            target: None,
            pinned: false,
            holding: false,
            hold_at: [0.0; 2],
            last_u: None,
            leaving_since: None,
            reform_since: None,
            avoider,
            theta0: Vec::new(),
            theta: Vec::new(),
            spare: None,
            spare_events: Vec::new(),
            rows_to_all,
            whole_lists: false,
            started: false,
            avoiding: false,
            detour: 0.0,
            telemetry_every,
            timeout_ticks,
        })
    }

    /// The slot flown and the formation size.
    pub fn slot(&self) -> (u16, usize) {
        (self.slot.get(), self.n_slots)
    }

    /// The membership view.
    pub fn members(&self) -> &[UavId] {
        self.membership.members()
    }

    /// The event logged when the mission ends with this UAV flying.
    pub fn stopped(&self) -> AgentEvent {
        AgentEvent::Stopped { c: self.ctrl.c, slot: self.slot.get(), n: self.n_slots }
    }

    /// Leaves the mission from tick `k` on, as a UAV that found itself crippled does (its
    /// vehicle failed it: `agent --vehicle`): it announces its leave in its shares, then asks the
    /// plant to land it. The `Leaving` event to log, the first time.
    pub fn leave(&mut self, k: u64) -> Option<AgentEvent> {
        if self.leaving_since.is_some() {
            return None;
        }
        self.leaving_since = Some(k);
        Some(AgentEvent::Leaving { omega: self.omega.omega() })
    }

    /// The coupling gain c_i.
    pub fn coupling_gain(&self) -> f64 {
        self.ctrl.c
    }

    /// One control step.
    pub fn step(&mut self, s: &Sample, shares: &[Arc<Share>]) -> Output {
        let mut events = std::mem::take(&mut self.spare_events);
        events.clear();
        let dt = self.plan.dt;
        let k = s.tick;
        let t = s.t;
        if !self.started {
            self.started = true;
            events.push(AgentEvent::Started {
                incarnation: self.membership.incarnation(),
                slot: self.slot.get(),
                n: self.n_slots,
                p: self.ctrl.gains().p.transpose().as_slice().to_vec(),
            });
        }
        for sh in shares {
            if sh.from != self.id {
                self.heard.insert(sh.from, Heard { share: Arc::clone(sh), at: k });
            }
        }

        // 1. Membership.
        // The shares of the others (an own share a transport looped back is not news).
        let me = self.id;
        let fresh = || shares.iter().map(|sh| &**sh).filter(move |sh| sh.from != me);
        let changes = self.membership.step(k, fresh());
        // A refused delta (none while every sender follows the acknowledgements) is reported as
        // the processes report undecodable input: the first 8, then every power of two.
        let refused = self.membership.refused();
        let before = self.membership.undecodable() - refused.len() as u64;
        for (i, r) in refused.iter().enumerate() {
            let n = before + i as u64 + 1;
            if n <= 8 || n.is_power_of_two() {
                events.push(AgentEvent::BadMessage {
                    channel: format!("share channel of UAV {}", r.from),
                    problem: r.to_string(),
                    count: n,
                });
            }
        }
        if self.membership.declared_dead() && self.leaving_since.is_none() {
            self.membership.reincarnate(k);
            events.push(AgentEvent::Reincarnated { incarnation: self.membership.incarnation() });
        }
        if !changes.is_empty() {
            for c in &changes {
                match *c {
                    MembershipEvent::Lost { uav, last_heard, detected_here } => {
                        self.heard.remove(uav);
                        events.push(AgentEvent::NeighbourLost { uav, last_heard, detected_here })
                    }
                    MembershipEvent::Joined { uav, incarnation } => {
                        events.push(AgentEvent::Joined { uav, incarnation })
                    }
                }
            }
            let lost = changes.iter().filter(|c| matches!(c, MembershipEvent::Lost { .. })).count();
            events.push(AgentEvent::Membership {
                epoch: self.membership.epoch(),
                members: self.membership.members().to_vec(),
                fault_tick: self.membership.tag().fault_tick,
                partition_suspected: lost >= 2,
            });
        }

        // 2. Target information.
        if let Some(fix) = &s.target {
            self.target = Some((k, fix.state));
        }
        for sh in fresh() {
            if let Some((tk, st)) = sh.target {
                if self.target.is_none_or(|(mine, _)| tk > mine) {
                    self.target = Some((tk, st));
                }
            }
        }

        if self.plan.gains.protocol == Protocol::Robust {
            if let Some(fix) = self.target {
                let bases = &self.target_bases;
                self.target_input.observe(fix, dt, |t, out| bases.eval_into(t, out));
            }
        }

        // 3. Pinning.
        let backup_active =
            self.plan.backup_sensor.iter().any(|b| b.uav == self.id && !self.membership.contains(b.covers));
        let pinned_now = match &s.target {
            Some(fix) if fix.primary => Some("scheduled"),
            Some(_) if backup_active => Some("backup sensor"),
            _ => None,
        };
        if pinned_now.is_some() != self.pinned {
            self.pinned = pinned_now.is_some();
            events.push(AgentEvent::Pinned {
                pinned: self.pinned,
                reason: pinned_now.unwrap_or("target out of view").into(),
            });
        }

        // 4. Reassignment (Algorithm 2).
        self.reassign(s, fresh(), &mut events);
        self.unacknowledged = self.unacknowledged(s);

        // 5. Protocol 7.
        let x = Vector4::from_row_slice(&s.state);
        let angle = self.circle.angle(t, self.slot, self.n_slots);
        let f = self.circle.offset_at(angle);
        let own = x - f;
        let mut xi = Vector4::zeros();
        let mut terms_in_xi = 0u32;
        for j in &s.neighbours {
            if !self.membership.contains(*j) {
                continue;
            }
            if let Some(h) = self.heard.get(*j) {
                let age = k.saturating_sub(h.share.tick);
                if age > self.timeout_ticks {
                    continue;
                }
                xi += own - propagate_share(&h.share, age, dt);
                terms_in_xi += 1;
            }
        }
        let mut weight = terms_in_xi as f64;
        if self.pinned {
            if let Some(fix) = &s.target {
                xi += own - Vector4::from_row_slice(&fix.state);
                weight += 1.0;
            }
        }
        // Robust, right after a slot change: a pin to the target estimate held (own sensor or
        // relayed), so every UAV is grounded while the consensus error settles.
        let w = self.reform_weight(k);
        if w > 0.0 {
            if let Some(x0) = self.target_estimate(k) {
                xi += (own - x0) * w;
                weight += w;
            }
        }
        // Robust at long periods: xi as the average of its terms (consensus with averaging
        // weights), not their sum, so the loop gain does not grow with the UAV's degree.
        let scale = if self.plan.gains.protocol == Protocol::Robust && dt >= AVERAGE_FROM_PERIOD {
            1.0 / weight.max(1.0)
        } else {
            1.0
        };
        // Age of the freshest target information (since start when there never was any).
        let since = self.target.map(|(tk, _)| tk).unwrap_or(self.membership.incarnation() as u64);
        let target_age = k.saturating_sub(since) as f64 * dt;
        let stale = (TARGET_STALE_TIMEOUTS * self.timeout_ticks) as f64 * dt;
        let hold = !self.pinned && target_age > stale;
        if hold != self.holding {
            self.holding = hold;
            self.hold_at = [s.state[0], s.state[2]];
            events.push(AgentEvent::HoldStation { active: hold });
        }
        // Actuator health from the last step's command and the velocity change it produced.
        if let Some((lk, lu, lv)) = self.last_u {
            // Only a step its own command flew says anything of the actuators: after a cut
            // link the plant's failsafe held the body while the agent's commands went nowhere.
            if lk + 1 == k && s.commanded {
                let a = [(s.state[1] - lv[0]) / dt, (s.state[3] - lv[1]) / dt];
                // theta at the middle of the step just flown (self.theta is re-evaluated below).
                self.wind_bases.eval_into(t - dt / 2.0, &mut self.theta);
                if let Some(h) = self.omega.observe(dt, lu, a, &self.theta) {
                    events.push(AgentEvent::Health { health: h, omega: self.omega.omega() });
                    if h == Health::Failed && self.leaving_since.is_none() {
                        self.leaving_since = Some(k);
                        events.push(AgentEvent::Leaving { omega: self.omega.omega() });
                    }
                }
            }
        }
        // The paper's law evaluates its feed-forward terms at the sampling instant. The robust
        // variant takes them at the middle of the hold interval: a command held for dt acts on
        // average as the continuous law does at t + dt/2 (exact to O(dt^2)).
        let tf = if self.plan.gains.protocol == Protocol::Robust { t + dt / 2.0 } else { t };
        self.target_bases.eval_into(tf, &mut self.theta0);
        self.wind_bases.eval_into(tf, &mut self.theta);
        let gamma = if tf == t {
            self.circle.feedforward_at(angle)
        } else {
            self.circle.feedforward(tf, self.slot, self.n_slots)
        };
        let v = Vector2::new(s.state[1], s.state[3]);
        let telemetry = k.is_multiple_of(self.telemetry_every);
        let with_parts = telemetry && self.plan.command_parts;
        let mut parts = CommandParts::default();
        let mut u = if self.holding {
            // Station keeping: the protocol's own state feedback on the error to the hold point,
            // still under collision avoidance (a holding UAV is as solid as a flying one, and
            // the other component of a partition may re-form through it).
            let e = Vector4::new(s.state[0] - self.hold_at[0], s.state[1], s.state[2] - self.hold_at[1], s.state[3]);
            let nominal = self.ctrl.hold_command(&e);
            parts = CommandParts::feedback_only(nominal);
            let avoiding = self.avoid(s, nominal, &mut events);
            self.avoiding = avoiding.is_some();
            avoiding.unwrap_or(nominal)
        } else {
            // Collision avoidance decides before the adaptive states move, so they can be frozen.
            let identified = self.identified();
            let nominal = {
                let terms = Terms { gamma, theta0: &self.theta0, theta: &self.theta, identified, scale };
                self.ctrl.command(&xi, &terms)
            };
            let avoiding = self.avoid(s, nominal, &mut events);
            let terms = Terms { gamma, theta0: &self.theta0, theta: &self.theta, identified, scale };
            self.avoiding = avoiding.is_some();
            // Blend the shared offset towards the target estimate while avoiding (fast) and
            // back after the hand-back (slow), so neighbours see a continuous signal.
            self.detour = if self.avoiding {
                (self.detour + dt / DETOUR_IN_S).min(1.0)
            } else {
                (self.detour - dt / DETOUR_OUT_S).max(0.0)
            };
            let u = match avoiding {
                Some(a) => {
                    self.ctrl.step(dt, &xi, &terms, true);
                    a
                }
                // Anti-windup: while the motors cannot deliver the command, the adaptive
                // states do not integrate the error that saturation leaves.
                None => self.ctrl.step(dt, &xi, &terms, self.saturates(&nominal)),
            };
            if with_parts {
                parts = self.ctrl.parts(&xi, &terms);
            }
            u
        };
        if !u.iter().all(|c| c.is_finite()) {
            u = -v * 2.0;
        }
        if let Some(m) = self.plan.hardware.max_accel {
            let n = u.norm();
            if n > m {
                u *= m / n;
            }
        }
        self.last_u = Some((k, [u[0], u[1]], [s.state[1], s.state[3]]));
        // Robust: what this UAV's offset will do over the coming period, for its neighbours.
        self.offset_accel = (self.plan.gains.protocol == Protocol::Robust).then(|| {
            let d = self.omega.disturbance(&self.theta).unwrap_or([0.0, 0.0]);
            [u[0] + d[0] - gamma[0], u[1] + d[1] - gamma[1]]
        });

        // The adaptive states (and with `[output] command_parts` the command in its parts) at
        // the rate of the run's other records (trajectory.csv rows).
        if telemetry {
            let pair = |v: Vector2<f64>| with_parts.then_some([v[0], v[1]]);
            events.push(AgentEvent::Telemetry {
                c: self.ctrl.c,
                xi: xi.norm(),
                omega: self.omega.omega(),
                slot: self.slot.get(),
                n: self.n_slots,
                u: pair(u),
                feedback: pair(parts.feedback),
                feed_forward: pair(parts.feed_forward),
                identified: pair(parts.identified),
            });
        }

        // With no radio latency the share of this tick went out in the tick's first hop.
        let share = if self.plan.hardware.delay_ticks == 0 { None } else { self.share_of(s, &own) };
        let leaving_done = self.leaving_since.is_some_and(|l| k >= l + LEAVE_ANNOUNCE_TICKS);
        Output {
            command: AgentMsg::Command { uav: self.id, tick: k, u: [u[0], u[1]], leaving: leaving_done },
            share,
            events,
        }
    }

    /// The share of `s`'s tick before the command is formed: the first hop of a tick without
    /// radio latency (`delay_ticks = 0`). It carries the state of this instant and what the
    /// brain knew after its last step (membership, cost rows), as a share published after that
    /// step would, one tick fresher in its state only.
    pub fn share_first(&mut self, s: &Sample) -> Option<Arc<Share>> {
        let x = Vector4::from_row_slice(&s.state);
        let own = x - self.circle.offset(s.t, self.slot, self.n_slots);
        self.share_of(s, &own)
    }

    /// The share of `s`'s tick, none once a leaving UAV has announced long enough.
    fn share_of(&mut self, s: &Sample, own: &Vector4<f64>) -> Option<Arc<Share>> {
        let k = s.tick;
        let leaving_done = self.leaving_since.is_some_and(|l| k >= l + LEAVE_ANNOUNCE_TICKS);
        if leaving_done {
            return None;
        }
        // The spare is refilled in place when nobody else holds it any more.
        let mut out = self.spare.take().unwrap_or_else(|| Arc::new(Share::blank(self.id)));
        if Arc::get_mut(&mut out).is_none() {
            out = Arc::new(Share::blank(self.id));
        }
        self.share_into(s, own, Arc::get_mut(&mut out).expect("a share this brain alone holds"));
        Some(out)
    }

    /// Hands back a share this brain made, once nobody reads it any more (published, or its
    /// last receiver done with it): its allocation and its lists' capacity carry the next
    /// share. One still held elsewhere is dropped, not written to.
    pub fn recycle(&mut self, share: Arc<Share>) {
        self.spare = Some(share);
    }

    /// Hands back a step's events once they are logged: the next step fills the same vector.
    pub fn recycle_events(&mut self, events: Vec<AgentEvent>) {
        self.spare_events = events;
    }

    /// Whether the motors' bound cuts command `u` short.
    fn saturates(&self, u: &Vector2<f64>) -> bool {
        self.plan.hardware.max_accel.is_some_and(|m| u.norm() > m)
    }

    /// For the robust protocol: the identified target input minus the identified own
    /// disturbance, at the current regressor values (zero until the filters have data).
    fn identified(&self) -> Vector2<f64> {
        if self.plan.gains.protocol != Protocol::Robust {
            return Vector2::zeros();
        }
        let u0 = self.target_input.input(&self.theta0);
        let d = self.omega.disturbance(&self.theta).unwrap_or([0.0, 0.0]);
        Vector2::new(u0[0] - d[0], u0[1] - d[1])
    }

    /// The weight of the re-formation pin at tick `k`: [`REFORM_PIN_WEIGHT`] for
    /// [`REFORM_PIN_S`] after the slot moved, then a raised-cosine fade to zero over
    /// [`REFORM_FADE_S`] (its rate is continuous, so the hand-over kicks nothing).
    fn reform_weight(&self, k: u64) -> f64 {
        let Some(since) = self.reform_since else {
            return 0.0;
        };
        let t = k.saturating_sub(since) as f64 * self.plan.dt;
        if t < REFORM_PIN_S {
            REFORM_PIN_WEIGHT
        } else if t < REFORM_PIN_S + REFORM_FADE_S {
            let x = (t - REFORM_PIN_S) / REFORM_FADE_S;
            REFORM_PIN_WEIGHT * 0.5 * (1.0 + (std::f64::consts::PI * x).cos())
        } else {
            0.0
        }
    }

    /// The target's state at tick `k` as this UAV knows it: the freshest fix held, propagated
    /// over its age with the target input identified (a relayed fix is a few periods old; the
    /// input is taken at the base functions of the last step, a period off at most).
    fn target_estimate(&self, k: u64) -> Option<Vector4<f64>> {
        let (tk, st) = self.target?;
        let h = k.saturating_sub(tk) as f64 * self.plan.dt;
        let a = if h > 0.0 { self.target_input.input(&self.theta0) } else { [0.0, 0.0] };
        Some(Vector4::new(
            st[0] + st[1] * h + 0.5 * a[0] * h * h,
            st[1] + a[0] * h,
            st[2] + st[3] * h + 0.5 * a[1] * h * h,
            st[3] + a[1] * h,
        ))
    }

    /// The offset this UAV shares: its true `x_i - f_i`, blended (weight `detour`) towards its
    /// estimate of the target state `x_0`, which is what the offset of a UAV on its slot
    /// equals. While it avoids an obstacle its true offset is off on purpose; the blend keeps
    /// its detour from dragging the neighbours off the circle, without switching it out of
    /// their graph (which would change their formation error abruptly, tick after tick).
    fn shared_offset(&self, k: u64, own: &Vector4<f64>) -> Vector4<f64> {
        if self.detour <= 0.0 {
            return *own;
        }
        match self.target {
            Some((tk, st)) => {
                let x0 = propagate(&st, k.saturating_sub(tk) as f64 * self.plan.dt);
                own + (x0 - own) * self.detour
            }
            None => *own,
        }
    }

    /// The share of `s`'s tick, written into `out` (every field set; the heartbeat and
    /// departure lists and the rows refilled in the capacity `out` already has).
    fn share_into(&self, s: &Sample, own: &Vector4<f64>, out: &mut Share) {
        let k = s.tick;
        let own = &self.shared_offset(k, own);
        let flooding = self.pending.as_ref().filter(|p| {
            p.decision.is_none()
                || (self.unacknowledged && self.decided_at.is_none_or(|d| k < d + FLOOD_AFTER_DECISION))
        });
        out.from = self.id;
        out.tick = k;
        out.offset = [own[0], own[1], own[2], own[3]];
        out.accel = if self.detour > 0.0 { None } else { self.offset_accel };
        out.target = self.target;
        out.incarnation = self.membership.incarnation();
        out.heard_at = self.membership.heard_at();
        out.heard_base = if self.whole_lists { None } else { self.heard_base(s) };
        self.membership.heard_into(out.heard_base, &mut out.heard);
        self.membership.departed_into(&mut out.departed);
        out.acks.clear();
        for &j in s.neighbours.iter().chain(&s.links_soon) {
            if let Some((incarnation, tick)) = self.membership.holds_list_of(j).filter(|_| j != self.id) {
                out.acks.push(uav_contract::wire::agent_to_agent::Heard { uav: j, incarnation, tick });
            }
        }
        out.view = flooding.map(|p| p.tag);
        match flooding {
            Some(p) => {
                // The need bitmap is built in `held`'s room, then `held` gets its own bits.
                let need = &mut out.held;
                self.needed_into(s, p, need);
                p.rows_into(
                    |i| self.rows_to_all || need.get(i / 8).is_some_and(|b| b & (1 << (i % 8)) != 0),
                    &mut out.rows,
                );
                p.held_into(&mut out.held);
            }
            None => {
                out.rows.clear();
                out.held.clear();
            }
        }
        out.decided = self.pending.as_ref().filter(|p| p.decision.is_some()).map(|p| p.tag);
        out.leaving = self.leaving_since.is_some();
        out.avoiding = self.avoiding;
    }

    /// The step of this UAV's heartbeat list that every UAV that may hear this tick's share (a
    /// radio neighbour now or within two periods) holds, or a later one, by the latest share
    /// heard from each (`Share::acks`, heard at most [`ACK_FRESH_TICKS`] ago): the share then
    /// carries only the entries changed since (see [`crate::membership`]). None (the whole
    /// list) when one of them has acknowledged nothing of this incarnation, or there is none.
    fn heard_base(&self, s: &Sample) -> Option<u64> {
        let (me, incarnation) = (self.id, self.membership.incarnation());
        let mut base: Option<u64> = None;
        for j in s.neighbours.iter().chain(&s.links_soon) {
            if *j == me {
                continue;
            }
            let h = self.heard.get(*j).filter(|h| s.tick.saturating_sub(h.at) <= ACK_FRESH_TICKS)?;
            let ack = h.share.acks.iter().find(|a| a.uav == me && a.incarnation == incarnation)?;
            base = Some(base.map_or(ack.tick, |b| b.min(ack.tick)));
        }
        base
    }

    /// Which rows of `p`'s view some member that may hear this tick's share (a radio neighbour
    /// now or within two periods) lacks, as far as this UAV knows, as a bitmap of the form of
    /// [`Share::held`] into `need` (cleared first): a member lacks a row unless its latest share
    /// heard here decided `p`'s view or holds that row of it (`held`). A member on another view,
    /// or not heard yet, lacks every row; a UAV outside the view is on another view and takes
    /// none of its rows.
    ///
    /// The rows a UAV merges are then the same as if every share carried every row held: a
    /// UAV that lacks a row when it merges a share lacked it when it sent the share its
    /// neighbour saw (rows only accumulate within a view, and views never come back), so that
    /// neighbour sent it. Only the shares shrink (at ring128, from every row of 128 entries
    /// each to the few that arrived last tick).
    fn needed_into(&self, s: &Sample, p: &Reassignment, need: &mut Vec<u8>) {
        need.clear();
        need.resize(p.members.len().div_ceil(8), 0);
        for j in s.neighbours.iter().chain(&s.links_soon) {
            if *j == self.id || p.members.binary_search(j).is_err() {
                continue;
            }
            match self.heard.get(*j).map(|h| &h.share) {
                Some(sh) if sh.decided == Some(p.tag) => {}
                Some(sh) if sh.view == Some(p.tag) => {
                    for (b, n) in need.iter_mut().enumerate() {
                        *n |= !sh.held.get(b).copied().unwrap_or(0);
                    }
                }
                _ => {
                    need.fill(0xff);
                    return;
                }
            }
        }
    }

    /// Whether a radio neighbour that is a member of the decided view has not shown (in the
    /// latest share heard from it) that it decided the same view. A neighbour not heard yet has
    /// not. An undecided UAV therefore always has its rows from every decided neighbour, so
    /// stopping early never withholds a row anybody still needs.
    fn unacknowledged(&self, s: &Sample) -> bool {
        let Some(p) = self.pending.as_ref().filter(|p| p.decision.is_some()) else {
            return true;
        };
        s.neighbours.iter().any(|j| {
            *j != self.id
                && p.members.binary_search(j).is_ok()
                && self.heard.get(*j).is_none_or(|h| h.share.decided != Some(p.tag))
        })
    }

    fn reassign<'a>(&mut self, s: &Sample, fresh: impl Iterator<Item = &'a Share>, events: &mut Vec<AgentEvent>) {
        let k = s.tick;
        let tag = self.membership.tag();
        if self.leaving_since.is_some() || k < tag.fault_tick {
            return;
        }
        let current = self.pending.as_ref().map(|p| p.tag).or(self.formation_tag);
        // A cost row measures distances to slots around the target: without any target
        // information yet (at take-off, or a rejoiner's first ticks) it would be relative to a
        // guess, so the row waits until the target is heard (it is propagated back to t_f).
        if current != Some(tag) && self.membership.contains(self.id) && self.target.is_some() {
            let members = self.membership.members().to_vec();
            let row = self.cost_row(s, tag.fault_tick, members.len());
            self.pending = Some(Reassignment::new(tag, members, self.id, row, k));
            self.decided_at = None;
        }
        let Some(p) = self.pending.as_mut() else {
            return;
        };
        for sh in fresh {
            p.merge(sh.view, &sh.rows);
        }
        if let Some(d) = p.try_decide(k).cloned() {
            self.decided_at = Some(k);
            self.formation_tag = Some(p.tag);
            let slots: BTreeMap<UavId, u16> = d.slots.iter().copied().collect();
            events.push(AgentEvent::Assignment {
                epoch: self.membership.epoch(),
                members: p.members.clone(),
                cost_matrix: d.matrix.clone(),
                slots: slots.clone(),
                cost: d.cost,
                rounds: d.rounds,
                fault_tick: p.tag.fault_tick,
                started_tick: p.started,
            });
            if let Some(new_slot) = slots.get(&self.id).and_then(|s| SlotIndex::new(*s)) {
                let n = p.members.len();
                if new_slot != self.slot || n != self.n_slots {
                    self.slot = new_slot;
                    self.n_slots = n;
                    if self.plan.gains.protocol == Protocol::Robust && self.plan.gains.reform_pin {
                        self.reform_since = Some(k);
                    }
                    events.push(AgentEvent::Slot { slot: new_slot.get(), n });
                }
            }
        }
    }

    /// This UAV's row: distance from its position at t_f to each slot target T_j (eq. 32),
    /// both propagated to t_f at their current velocities (t_f is at most a few ticks away).
    fn cost_row(&self, s: &Sample, fault_tick: u64, n: usize) -> Vec<f64> {
        let dt = self.plan.dt;
        let tf = fault_tick as f64 * dt;
        let back = tf - s.t;
        let p = [s.state[0] + s.state[1] * back, s.state[2] + s.state[3] * back];
        let p0 = match self.target {
            Some((tk, st)) => {
                let age = tf - tk as f64 * dt;
                [st[0] + st[1] * age, st[2] + st[3] * age]
            }
            None => {
                // No target information at all: our own belief, p - f.
                let f = self.circle.offset(s.t, self.slot, self.n_slots);
                [p[0] - f[0], p[1] - f[2]]
            }
        };
        (1..=n as u16)
            .filter_map(SlotIndex::new)
            .map(|j| {
                let q = self.circle.slot_point(tf, j, n, p0);
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
            })
            .collect()
    }

    fn avoid(&mut self, s: &Sample, nominal: Vector2<f64>, events: &mut Vec<AgentEvent>) -> Option<Vector2<f64>> {
        let avoider = self.avoider.as_mut()?;
        let tracks: Vec<Track> = s
            .tracks
            .iter()
            .filter(|tr| !(tr.kind == TrackKind::Uav && tr.id == self.id.get() as u32))
            .map(|tr| Track {
                id: match tr.kind {
                    TrackKind::Obstacle => TrackId::Obstacle(tr.id),
                    TrackKind::Uav => TrackId::Uav(tr.id),
                },
                pos: tr.pos,
                vel: tr.vel,
                radius: tr.radius,
            })
            .collect();
        let (pos, vel, nominal) = ([s.state[0], s.state[2]], [s.state[1], s.state[3]], [nominal[0], nominal[1]]);
        let (out, shield_events) = match avoider {
            AvoidLaw::Geometric(a) => (a.step(pos, vel, nominal, &tracks), Vec::new()),
            AvoidLaw::Barrier(b) => (b.step(self.plan.dt, pos, vel, nominal, &tracks), Vec::new()),
            AvoidLaw::Shielded(a, b) => {
                let geo = a.step(pos, vel, nominal, &tracks);
                let shield = b.step(self.plan.dt, pos, vel, geo.accel, &tracks);
                let active = geo.active || shield.active;
                (AvoidanceOutput { accel: shield.accel, active, events: geo.events }, shield.events)
            }
        };
        events.extend(out.events.into_iter().map(|e| agent_event(e, false)));
        events.extend(shield_events.into_iter().map(|e| agent_event(e, true)));
        out.active.then(|| Vector2::new(out.accel[0], out.accel[1]))
    }
}

/// The collision-avoidance law a mission chose. `Shielded` runs Algorithm 3 and passes its
/// command (the nominal where it does not engage) through the barrier as a safety filter; the
/// barrier's engagements are logged as `shield_start` / `shield_end`.
// One per brain, built once and never moved on the hot path: the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum AvoidLaw {
    Geometric(Avoider),
    Barrier(Barrier),
    Shielded(Avoider, Barrier),
}

/// The log event of an avoidance law's engagement: Algorithm 3's or the barrier's own
/// (`avoidance_*`), or the shield's over Algorithm 3 (`shield_*`).
fn agent_event(e: AvoidanceEvent, shield: bool) -> AgentEvent {
    match e {
        AvoidanceEvent::Start { track, cpa_distance, tcpa } => {
            let (kind, id) = track_name(track);
            if shield {
                AgentEvent::ShieldStart { kind, id, cpa_distance, tcpa }
            } else {
                AgentEvent::AvoidanceStart { kind, id, cpa_distance, tcpa }
            }
        }
        AvoidanceEvent::End { track, min_distance } => {
            let (kind, id) = track_name(track);
            if shield {
                AgentEvent::ShieldEnd { kind, id, min_distance }
            } else {
                AgentEvent::AvoidanceEnd { kind, id, min_distance }
            }
        }
    }
}

fn track_name(t: TrackId) -> (Threat, u32) {
    match t {
        TrackId::Obstacle(i) => (Threat::Obstacle, i),
        TrackId::Uav(i) => (Threat::Uav, i),
    }
}

/// A neighbour's offset `age` control periods after its share: with the acceleration it
/// predicted for the period after it (robust protocol), else by free motion.
fn propagate_share(sh: &Share, age: u64, dt: f64) -> Vector4<f64> {
    match sh.accel {
        Some(a) if age >= 1 => {
            let x = &sh.offset;
            let h = dt;
            let first = [
                x[0] + x[1] * h + 0.5 * a[0] * h * h,
                x[1] + a[0] * h,
                x[2] + x[3] * h + 0.5 * a[1] * h * h,
                x[3] + a[1] * h,
            ];
            propagate(&first, (age - 1) as f64 * dt)
        }
        _ => propagate(&sh.offset, age as f64 * dt),
    }
}

/// Free motion of a formation-offset state over `h` seconds (x' = A x).
fn propagate(x: &[f64; 4], h: f64) -> Vector4<f64> {
    Vector4::new(x[0] + x[1] * h, x[1], x[2] + x[3] * h, x[3])
}

#[cfg(test)]
mod tests;
