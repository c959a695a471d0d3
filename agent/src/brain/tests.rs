use super::*;
use std::path::Path;
use uav_contract::scenario::Scenario;
use uav_contract::wire::plant_to_agent::TargetFix;

fn plan(name: &str) -> MissionPlan {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(format!("{name}.toml"));
    Scenario::load(&p).unwrap_or_else(|e| panic!("{e}")).plan()
}

fn sample(tick: u64, dt: f64, state: [f64; 4], target: Option<TargetFix>, neighbours: Vec<u16>) -> Sample {
    Sample {
        tick,
        t: tick as f64 * dt,
        state,
        target,
        neighbours,
        links_soon: Vec::new(),
        tracks: Vec::new(),
        preflight: false,
        end: false,
    }
}

#[test]
fn an_id_outside_the_mission_is_refused() {
    assert!(matches!(Brain::new(7, 0, plan("fire6")), Err(BrainError::UnknownId { id: 7, n: 6 })));
    assert!(matches!(Brain::new(0, 0, plan("fire6")), Err(BrainError::UnknownId { .. })));
}

#[test]
fn a_pinned_uav_at_its_slot_with_no_error_commands_the_feedforward() {
    let p = plan("switch3");
    let mut b = Brain::new(1, 0, p.clone()).expect("brain");
    // Slot 1 of 3 at t = 0 sits at (0, R) from the target, moving at (wR, 0).
    let r = p.formation.radius;
    let w = p.formation.omega;
    let s = sample(0, p.dt, [0.0, w * r, r, 0.0], Some(TargetFix { state: [0.0; 4], primary: true }), vec![]);
    let out = b.step(&s, &[]);
    let AgentMsg::Command { u, tick, leaving, .. } = out.command else { panic!("a command") };
    assert_eq!((tick, leaving), (0, false));
    // gamma = -w^2 R (sin 0, cos 0) = (0, -w^2 R); wind estimates start at zero.
    assert!((u[0]).abs() < 1e-9 && (u[1] + w * w * r).abs() < 1e-9, "{u:?}");
    assert!(out.events.iter().any(|e| matches!(e, Event::Pinned { pinned: true, .. })));
    let share = out.share.expect("shares");
    assert_eq!(share.from, 1);
    assert!(share.offset.iter().all(|x| x.abs() < 1e-9));
}

#[test]
fn a_backup_sensor_pins_only_once_the_covered_uav_has_left() {
    let p = plan("fire6");
    let mut b = Brain::new(4, 0, p.clone()).expect("brain");
    let fix = Some(TargetFix { state: [0.0, 0.1, 0.0, 0.0], primary: false });
    let timeout = (p.fault_tolerance.silence_timeout / p.dt).ceil() as u64;
    let mut pinned_at = None;
    for k in 0..(timeout + 20) {
        let out = b.step(&sample(k, p.dt, [0.0, 0.0, -10.0, 0.0], fix.clone(), vec![3, 5]), &[]);
        if out.events.iter().any(|e| matches!(e, Event::Pinned { pinned: true, .. })) {
            pinned_at = Some(k);
        }
    }
    // Nobody was heard, so every other UAV (1 included) times out and 4 pins itself.
    assert_eq!(pinned_at, Some(timeout + 1));
}

#[test]
fn neighbour_offsets_enter_xi_and_a_non_neighbour_share_does_not() {
    let p = plan("switch3");
    let mut a = Brain::new(2, 0, p.clone()).expect("brain");
    let mut b = Brain::new(2, 0, p.clone()).expect("brain");
    let mut sh = a.step(&sample(0, p.dt, [1.0, 0.0, 1.0, 0.0], None, vec![1, 3]), &[]).share.expect("share");
    b.step(&sample(0, p.dt, [1.0, 0.0, 1.0, 0.0], None, vec![1, 3]), &[]);
    sh.from = 1;
    sh.offset = [5.0, 0.0, 0.0, 0.0];
    let with = a.step(&sample(1, p.dt, [1.0, 0.0, 1.0, 0.0], None, vec![1, 3]), std::slice::from_ref(&sh)).command;
    // Same share, but the radio no longer links 1 and 2.
    let without = b.step(&sample(1, p.dt, [1.0, 0.0, 1.0, 0.0], None, vec![3]), std::slice::from_ref(&sh)).command;
    let (AgentMsg::Command { u: u1, .. }, AgentMsg::Command { u: u2, .. }) = (with, without) else { panic!() };
    assert!((u1[0] - u2[0]).abs() > 1.0, "{u1:?} vs {u2:?}");
}
