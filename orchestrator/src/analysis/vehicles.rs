//! Each MAVLink vehicle's state as a run's logs tell it (runs with `--vehicles mavlink`): the
//! plant's `vehicle_*` events and the agents' `vehicle_fault`, folded in time order. The
//! summary and `status` both read it from here.

use serde::Serialize;
use std::collections::BTreeMap;
use uav_contract::records::{AgentEvent, PlantEvent};

/// One vehicle as its logs tell it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct VehicleView {
    /// The UAV.
    pub uav: u16,
    /// The flight mode it last reported (PX4's name).
    pub mode: String,
    /// Armed at that report.
    pub armed: bool,
    /// Its failsafes, (t, action), oldest first.
    pub failsafes: Vec<(f64, String)>,
    /// When its autopilot died (a `vehicle_lost` fault).
    pub lost_at: Option<f64>,
    /// Its agent's fault, (t, reason): what ended the agent's control of it.
    pub agent_fault: Option<(f64, String)>,
}

impl VehicleView {
    /// The link's health in words.
    pub fn link(&self) -> String {
        match (&self.lost_at, &self.agent_fault, self.failsafes.first()) {
            (Some(t), _, _) => format!("vehicle dead at {t:.2} s"),
            (_, Some((t, why)), _) => format!("agent gave up at {t:.2} s: {why}"),
            (_, _, Some((t, _))) => format!("no setpoints since about {t:.2} s (offboard loss)"),
            _ => "ok".to_string(),
        }
    }
}

/// The vehicles of a run, by UAV (empty when it flew none).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Vehicles(pub BTreeMap<u16, VehicleView>);

impl Vehicles {
    fn of(&mut self, uav: u16) -> &mut VehicleView {
        self.0.entry(uav).or_insert_with(|| VehicleView { uav, ..VehicleView::default() })
    }

    /// Takes a plant event at `t`; true when it was about a vehicle.
    pub fn plant(&mut self, t: f64, e: &PlantEvent) -> bool {
        match e {
            PlantEvent::VehicleMode { uav, mode, armed, .. } => {
                let v = self.of(uav.get());
                v.mode.clone_from(mode);
                v.armed = *armed;
            }
            PlantEvent::VehicleFailsafe { uav, action, .. } => self.of(uav.get()).failsafes.push((t, action.clone())),
            PlantEvent::VehicleLost { uav } => self.of(uav.get()).lost_at = Some(t),
            PlantEvent::VehicleRefused { .. } => {}
            _ => return false,
        }
        true
    }

    /// Takes UAV `uav`'s agent event at `t`; true when it was about its vehicle.
    pub fn agent(&mut self, uav: u16, t: f64, e: &AgentEvent) -> bool {
        match e {
            AgentEvent::VehicleFault { reason } => {
                let v = self.of(uav);
                if v.agent_fault.is_none() {
                    v.agent_fault = Some((t, reason.clone()));
                }
                true
            }
            AgentEvent::Vehicle { .. } => true,
            _ => false,
        }
    }

    /// Lines of text, one per vehicle (none when the run flew none).
    pub fn render(&self) -> Vec<String> {
        lines(self.0.values())
    }
}

/// One line of text per vehicle.
pub fn lines<'a>(views: impl IntoIterator<Item = &'a VehicleView>) -> Vec<String> {
    views
        .into_iter()
        .map(|v| {
            let fs: Vec<String> = v.failsafes.iter().map(|(t, a)| format!("{a} at {t:.2} s")).collect();
            let fs = if fs.is_empty() { String::new() } else { format!("; failsafe: {}", fs.join(", ")) };
            let mode = if v.mode.is_empty() { "-" } else { &v.mode };
            let armed = if v.armed { "armed" } else { "disarmed" };
            format!("UAV {}: {mode} {armed}{fs}; link: {}", v.uav, v.link())
        })
        .collect()
}
