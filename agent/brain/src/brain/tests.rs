use super::*;
use std::path::Path;
use uav_contract::lockstep::Inbox;
use uav_contract::scenario::Scenario;
use uav_contract::wire::plant_to_agent::TargetFix;

fn plan(name: &str) -> MissionPlan {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios").join(format!("{name}.toml"));
    Scenario::load(&p).unwrap_or_else(|e| panic!("{e}")).plan()
}

fn sample(tick: u64, dt: f64, state: [f64; 4], target: Option<TargetFix>, neighbours: Vec<u16>) -> Sample {
    Sample {
        tick,
        t: tick as f64 * dt,
        state,
        target,
        neighbours: neighbours.into_iter().map(UavId::lit).collect(),
        commanded: true,
        ..Sample::blank()
    }
}

#[test]
fn an_id_outside_the_mission_is_refused() {
    assert!(matches!(Brain::new(UavId::lit(7), 0, plan("fire6")), Err(BrainError::UnknownId { n: 6, .. })));
    assert!(UavId::new(0).is_err());
}

#[test]
fn a_pinned_uav_at_its_slot_with_no_error_commands_the_feedforward() {
    let p = plan("switch3");
    let mut b = Brain::new(UavId::lit(1), 0, p.clone()).expect("brain");
    // Slot 1 of 3 at t = 0 sits at (0, R) from the target, moving at (wR, 0).
    let r = p.formation.radius;
    let w = p.formation.omega;
    let s = sample(0, p.dt, [0.0, w * r, r, 0.0], Some(TargetFix { state: [0.0; 4], primary: true }), vec![]);
    let out = b.step(&s, &[]);
    let AgentMsg::Command { u, tick, leaving, .. } = out.command else { panic!("a command") };
    assert_eq!((tick, leaving), (0, false));
    // gamma = -w^2 R (sin 0, cos 0) = (0, -w^2 R); wind estimates start at zero.
    assert!((u[0]).abs() < 1e-9 && (u[1] + w * w * r).abs() < 1e-9, "{u:?}");
    assert!(out.events.iter().any(|e| matches!(e, AgentEvent::Pinned { pinned: true, .. })));
    let share = out.share.expect("shares");
    assert_eq!(share.from, UavId::lit(1));
    assert!(share.offset.iter().all(|x| x.abs() < 1e-9));
}

#[test]
fn a_backup_sensor_pins_only_once_the_covered_uav_has_left() {
    let p = plan("fire6");
    let mut b = Brain::new(UavId::lit(4), 0, p.clone()).expect("brain");
    let fix = Some(TargetFix { state: [0.0, 0.1, 0.0, 0.0], primary: false });
    let timeout = (p.fault_tolerance.silence_timeout / p.dt).ceil() as u64;
    let mut pinned_at = None;
    for k in 0..(timeout + 20) {
        let out = b.step(&sample(k, p.dt, [0.0, 0.0, -10.0, 0.0], fix.clone(), vec![3, 5]), &[]);
        if out.events.iter().any(|e| matches!(e, AgentEvent::Pinned { pinned: true, .. })) {
            pinned_at = Some(k);
        }
    }
    // Nobody was heard, so every other UAV (1 included) times out and 4 pins itself.
    assert_eq!(pinned_at, Some(timeout + 1));
}

#[test]
fn neighbour_offsets_enter_xi_and_a_non_neighbour_share_does_not() {
    let p = plan("switch3");
    let mut a = Brain::new(UavId::lit(2), 0, p.clone()).expect("brain");
    let mut b = Brain::new(UavId::lit(2), 0, p.clone()).expect("brain");
    let mut sh =
        Share::clone(&a.step(&sample(0, p.dt, [1.0, 0.0, 1.0, 0.0], None, vec![1, 3]), &[]).share.expect("share"));
    b.step(&sample(0, p.dt, [1.0, 0.0, 1.0, 0.0], None, vec![1, 3]), &[]);
    sh.from = UavId::lit(1);
    sh.offset = [5.0, 0.0, 0.0, 0.0];
    let sh = std::sync::Arc::new(sh);
    let with = a.step(&sample(1, p.dt, [1.0, 0.0, 1.0, 0.0], None, vec![1, 3]), std::slice::from_ref(&sh)).command;
    // Same share, but the radio no longer links 1 and 2.
    let without = b.step(&sample(1, p.dt, [1.0, 0.0, 1.0, 0.0], None, vec![3]), std::slice::from_ref(&sh)).command;
    let (AgentMsg::Command { u: u1, .. }, AgentMsg::Command { u: u2, .. }) = (with, without) else { panic!() };
    assert!((u1[0] - u2[0]).abs() > 1.0, "{u1:?} vs {u2:?}");
}

/// The command in a telemetry line: what the step sent, and what its parts add up to.
fn telemetry_of(out: &Output) -> Option<([f64; 2], [f64; 2], [f64; 2])> {
    let AgentMsg::Command { u: sent, .. } = out.command else { return None };
    out.events.iter().find_map(|e| match *e {
        AgentEvent::Telemetry { u, feedback, feed_forward, identified, .. } => {
            let (u, f, g, i) = (u?, feedback?, feed_forward?, identified?);
            Some((sent, u, [f[0] + g[0] + i[0], f[1] + g[1] + i[1]]))
        }
        _ => None,
    })
}

#[test]
fn a_telemetry_line_holds_the_command_sent_and_its_parts_add_up_to_it() {
    for name in ["switch3", "switch3-2hz"] {
        let mut p = plan(name);
        p.command_parts = true;
        let mut b = Brain::new(UavId::lit(1), 0, p.clone()).expect("brain");
        let (r, w) = (p.formation.radius, p.formation.omega);
        let fix = Some(TargetFix { state: [0.0, 0.1, 0.0, 0.0], primary: true });
        let mut lines = 0;
        for k in 0..200 {
            // Off its slot by a metre and moving: every part of the command is at work.
            let t = k as f64 * p.dt;
            let s = sample(k, p.dt, [1.0 + 0.1 * t, w * r, r, 0.2], fix.clone(), vec![]);
            let out = b.step(&s, &[]);
            if let Some((sent, u, sum)) = telemetry_of(&out) {
                lines += 1;
                assert_eq!(sent, u, "{name} tick {k}: the command sent is the one logged");
                let err = (sum[0] - u[0]).hypot(sum[1] - u[1]);
                assert!(err < 1e-9 * (1.0 + u[0].hypot(u[1])), "{name} tick {k}: parts {sum:?}, command {u:?}");
            }
        }
        assert!(lines > 0, "{name}: telemetry lines were logged");
    }
    // Not asked for: telemetry lines without the command.
    let p = plan("switch3");
    let mut b = Brain::new(UavId::lit(1), 0, p).expect("brain");
    let out = b.step(&sample(0, 0.001, [0.0; 4], None, vec![]), &[]);
    assert!(out.events.iter().any(|e| matches!(e, AgentEvent::Telemetry { u: None, feedback: None, .. })));
    // Holding station, the command is all feedback.
    let mut p = plan("switch3");
    p.command_parts = true;
    let mut b = Brain::new(UavId::lit(2), 0, p.clone()).expect("brain");
    let stale = TARGET_STALE_TIMEOUTS * (p.fault_tolerance.silence_timeout / p.dt).ceil() as u64;
    let mut held = 0;
    for k in 0..(stale + 200) {
        let out = b.step(&sample(k, p.dt, [3.0 + 0.001 * k as f64, 0.0, 2.0, 0.0], None, vec![]), &[]);
        if k > stale + 1 {
            if let Some((_, u, sum)) = telemetry_of(&out) {
                held += 1;
                assert!((sum[0] - u[0]).abs() < 1e-12 && (sum[1] - u[1]).abs() < 1e-12, "{sum:?} vs {u:?}");
            }
        }
    }
    assert!(held > 0, "telemetry while holding station");
}

#[test]
fn a_uav_without_any_target_information_holds_station_at_its_position() {
    let p = plan("switch3");
    let mut b = Brain::new(UavId::lit(2), 0, p.clone()).expect("brain");
    let timeout = (p.fault_tolerance.silence_timeout / p.dt).ceil() as u64;
    let stale = TARGET_STALE_TIMEOUTS * timeout;
    let mut held = None;
    let mut last_u = [0.0; 2];
    for k in 0..(stale + 10) {
        // Drifting 1 m east of where it started, at rest.
        let x = if held.is_some() { [4.0, 0.0, 2.0, 0.0] } else { [3.0, 0.0, 2.0, 0.0] };
        let out = b.step(&sample(k, p.dt, x, None, vec![]), &[]);
        if out.events.iter().any(|e| matches!(e, AgentEvent::HoldStation { active: true })) {
            held = Some(k);
        }
        if let AgentMsg::Command { u, .. } = out.command {
            last_u = u;
        }
    }
    let k = held.expect("holds station");
    assert_eq!(k, stale + 1, "holds once the target information is {stale} ticks old");
    // Pulled back west towards the hold point, no vertical push.
    assert!(last_u[0] < -0.5 && last_u[1].abs() < 1e-9, "{last_u:?}");
}

#[test]
fn while_avoiding_the_shared_offset_blends_to_the_target_estimate() {
    let p = plan("obstacle3");
    let mut b = Brain::new(UavId::lit(1), 0, p.clone()).expect("brain");
    let fix = Some(TargetFix { state: [0.0; 4], primary: true });
    // Slot 1 at t = 0 is (0, R); this UAV is 2 m further out, flying east at 1 m/s towards an
    // obstacle 2.5 m ahead.
    let r = p.formation.radius;
    let obstacle = uav_contract::wire::plant_to_agent::Track {
        kind: TrackKind::Obstacle,
        id: 0,
        pos: [2.5, r + 2.0],
        vel: [0.0, 0.0],
        radius: 0.5,
    };
    let mut started = false;
    let mut last = None;
    for k in 0..200u64 {
        let t = k as f64 * p.dt;
        let mut s = sample(k, p.dt, [t, 1.0, r + 2.0, 0.0], fix.clone(), vec![]);
        s.tracks = vec![obstacle.clone()];
        let out = b.step(&s, &[]);
        started |= out.events.iter().any(|e| matches!(e, AgentEvent::AvoidanceStart { kind: Threat::Obstacle, .. }));
        last = out.share;
    }
    assert!(started, "the obstacle ahead was not avoided");
    let share = last.expect("share");
    // The true offset is 2 m out; fully blended, the share says what a UAV on its slot says.
    assert!(share.offset[2].abs() < 0.05, "shared offset {:?}", share.offset);
    assert!(share.avoiding);
}

/// UAV `i + 1` of five on a line 1-2-3-4-5: its neighbours' ids, and their last shares.
fn on_a_line(i: usize, last: &[Option<Arc<Share>>]) -> (Vec<u16>, Vec<Arc<Share>>) {
    let neighbours: Vec<u16> =
        [i.wrapping_sub(1), i + 1].into_iter().filter(|&j| j < last.len()).map(|j| j as u16 + 1).collect();
    let heard = neighbours.iter().filter_map(|&j| last[j as usize - 1].clone()).collect();
    (neighbours, heard)
}

#[test]
fn cost_rows_stop_flooding_once_every_neighbour_acknowledged_the_decision() {
    // Five UAVs of fire6 on a line 1-2-3-4-5, UAV 6 silent from the start: the survivors
    // detect it, flood their rows, decide, and stop flooding well before the 200-tick bound.
    let p = plan("fire6");
    let mut brains: Vec<Brain> = (1..=5).map(|i| Brain::new(UavId::lit(i), 0, p.clone()).expect("brain")).collect();
    let fix = Some(TargetFix { state: [0.0; 4], primary: true });
    let mut last: Vec<Option<Arc<Share>>> = vec![None; 5];
    let mut decided_at = [None; 5];
    let mut rows_at: Vec<u64> = Vec::new();
    for k in 0..1000u64 {
        let mut next = vec![None; 5];
        for i in 0..5usize {
            let (neighbours, heard) = on_a_line(i, &last);
            let x = [10.0 * i as f64, 0.0, -30.0, 0.0];
            let out = brains[i].step(&sample(k, p.dt, x, if i == 0 { fix.clone() } else { None }, neighbours), &heard);
            if out.events.iter().any(|e| matches!(e, AgentEvent::Assignment { .. })) {
                decided_at[i] = Some(k);
            }
            let share = out.share.expect("a share every tick");
            if !share.rows.is_empty() {
                rows_at.push(k);
            }
            next[i] = Some(share);
        }
        last = next;
    }
    let decided: Vec<u64> = decided_at.iter().map(|d| d.expect("every survivor decided")).collect();
    let (first, all) = (*decided.iter().min().expect("five"), *decided.iter().max().expect("five"));
    assert!(rows_at.first().is_some_and(|&k| k < first), "rows flooded before the decisions");
    // The last decision is acknowledged to its neighbours one period later, and theirs back.
    let stop = *rows_at.last().expect("rows flooded");
    assert!(stop <= all + 3, "rows flooded until tick {stop}, every UAV had decided at {all}");
    assert!(stop < first + FLOOD_AFTER_DECISION, "stopped by acknowledgement, not by the bound");
    assert!(brains.iter().all(|b| b.slot().1 == 5), "every survivor flies a slot of five");
}

#[test]
fn a_recycled_share_is_written_whole_and_equals_a_fresh_one() {
    // Two copies of fire6's UAVs 1-5 on a line, UAV 6 silent from the start (detection, rows
    // flooding, a decision): copy B gets, before every step, another UAV's share of the last
    // tick as its spare (other lists, rows, flags); its shares must equal copy A's, field for
    // field, at every tick.
    let p = plan("fire6");
    let mk = || -> Vec<Brain> { (1..=5).map(|i| Brain::new(UavId::lit(i), 0, p.clone()).expect("brain")).collect() };
    let (mut a, mut b) = (mk(), mk());
    let fix = Some(TargetFix { state: [0.0; 4], primary: true });
    let mut last: Vec<Option<Arc<Share>>> = vec![None; 5];
    let mut with_rows = 0;
    for k in 0..600u64 {
        let mut next = vec![None; 5];
        for i in 0..5usize {
            let (neighbours, heard) = on_a_line(i, &last);
            let s = sample(
                k,
                p.dt,
                [10.0 * i as f64, 0.0, -30.0, 0.0],
                if i == 0 { fix.clone() } else { None },
                neighbours,
            );
            if let Some(junk) = last[(i + 2) % 5].as_deref() {
                let mut junk = junk.clone();
                // Every field other than what the brain would write.
                junk.tick += 7;
                junk.offset = [9.0; 4];
                junk.accel = Some([9.0, 9.0]);
                junk.target = None;
                junk.view = Some(ViewTag { members_hash: 9, fault_tick: 9 });
                junk.decided = junk.view;
                junk.leaving = !junk.leaving;
                junk.avoiding = !junk.avoiding;
                junk.heard.push(uav_contract::wire::agent_to_agent::Heard {
                    uav: UavId::lit(4),
                    incarnation: 9,
                    tick: 1,
                });
                junk.departed.push(uav_contract::wire::agent_to_agent::Heard {
                    uav: UavId::lit(3),
                    incarnation: 9,
                    tick: 1,
                });
                b[i].recycle(Arc::new(junk));
            }
            let (oa, ob) = (a[i].step(&s, &heard), b[i].step(&s, &heard));
            assert_eq!(oa.command, ob.command, "tick {k}, UAV {}", i + 1);
            assert_eq!(oa.share, ob.share, "tick {k}, UAV {}", i + 1);
            let share = oa.share.expect("a share every tick");
            with_rows += usize::from(!share.rows.is_empty());
            next[i] = Some(share);
        }
        last = next;
    }
    assert!(with_rows > 0, "the spares carried rows at some point");
}

/// A small deterministic generator (xorshift64*) for the random radio graphs below.
struct Xs(u64);

impl Xs {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    fn chance(&mut self, percent: u64) -> bool {
        self.below(100) < percent
    }
}

/// A share with its cost rows and their bitmap left out.
fn strip(share: &Option<Arc<Share>>) -> Option<Share> {
    share.as_deref().cloned().map(|mut s| {
        s.rows.clear();
        s.held.clear();
        s.heard.clear();
        s.heard_base = None;
        s
    })
}

/// What a brain's step produced, with the share's cost rows, their bitmap and its heartbeat
/// list (whole or a delta) left out.
fn without_rows(out: &Output) -> (AgentMsg, Option<Share>, Vec<AgentEvent>) {
    (out.command.clone(), strip(&out.share), out.events.clone())
}

/// fire6's six UAVs under a radio graph redrawn every 30 ticks (the line 1-...-6 and random
/// chords, each edge up at random), two of them killed at random ticks (their bodies stay
/// radio neighbours), with `p`'s radio latency, each UAV hearing through the lockstep's
/// `Inbox`: copy A floods every row it holds and sends whole heartbeat lists, copy B does what
/// the brain does (rows: up to two periods of latency, only those some neighbour lacks;
/// heartbeats: deltas on acknowledged lists). Every command, event and share (rows and
/// heartbeat lists aside) and every membership list must be the same at every tick, B must
/// refuse no delta and send no row A does not. Returns (decisions, rows A sent, rows B sent).
fn fly_both_ways(p: &MissionPlan, seed: u64) -> (usize, usize, usize) {
    let (n, d) = (6usize, p.hardware.delay_ticks);
    let mut rng = Xs(0x9e37_79b9_7f4a_7c15 ^ seed);
    let mk = |all: bool| -> Vec<Brain> {
        (1..=n as u16)
            .map(|i| {
                let mut b = Brain::new(UavId::lit(i), 0, p.clone()).expect("brain");
                // B keeps what the brain chose for the plan's latency, and sends heartbeat
                // lists as deltas.
                b.rows_to_all |= all;
                b.whole_lists = all;
                b
            })
            .collect()
    };
    let (mut a, mut b) = (mk(true), mk(false));
    // Ticks at which each UAV dies (UAV 1, the target's observer, stays).
    let mut dies = [u64::MAX; 6];
    dies[1 + rng.below(5) as usize] = 40 + rng.below(300);
    dies[1 + rng.below(5) as usize] = 500 + rng.below(400);
    // The radio graph of each 30-tick interval.
    let graphs: Vec<Vec<bool>> = (0..60)
        .map(|_| {
            let mut g = vec![false; n * n];
            for i in 0..n {
                for j in i + 1..n {
                    let up = if j == i + 1 { rng.chance(85) } else { rng.chance(25) };
                    g[i * n + j] = up;
                    g[j * n + i] = up;
                }
            }
            g
        })
        .collect();
    let linked = |i: usize, j: usize, k: u64| graphs[(k / 30) as usize][i * n + j];
    let fix = Some(TargetFix { state: [0.0; 4], primary: true });
    // Each copy's UAVs hear through the lockstep's own delivery rule (channels opened with the
    // radio lists, latency, nothing older than a channel).
    let inboxes = || -> Vec<Inbox> { (0..n).map(|i| Inbox::new(UavId::from_index(i), d)).collect() };
    let (mut in_a, mut in_b) = (inboxes(), inboxes());
    let (mut rows_a, mut rows_b, mut decisions) = (0usize, 0usize, 0usize);
    let (mut entries_a, mut entries_b) = (0usize, 0usize);
    let mut count = |sa: &Share, sb: &Share| {
        assert!(sb.rows.iter().all(|r| sa.rows.contains(r)), "B sends only rows A sends");
        (rows_a, rows_b) = (rows_a + sa.rows.len(), rows_b + sb.rows.len());
        (entries_a, entries_b) = (entries_a + sa.heard.len(), entries_b + sb.heard.len());
    };
    // Every share a hop published goes to every inbox holding the sender's channel.
    fn broadcast(inboxes: &mut [Inbox], sent: &[Option<Arc<Share>>]) {
        for (r, inbox) in inboxes.iter_mut().enumerate() {
            for (j, sh) in sent.iter().enumerate() {
                if let Some(sh) = sh.as_ref().filter(|_| j != r) {
                    inbox.receive(UavId::from_index(j), Arc::clone(sh));
                }
            }
        }
    }
    let mut delivered = Vec::new();
    for k in 0..1700u64 {
        let samples: Vec<Option<Sample>> = (0..n)
            .map(|i| {
                let neighbours = (0..n).filter(|&j| j != i && linked(i, j, k)).map(|j| j as u16 + 1).collect();
                let mut s = sample(
                    k,
                    p.dt,
                    [10.0 * i as f64, 0.0, -30.0, 0.0],
                    if i == 0 { fix.clone() } else { None },
                    neighbours,
                );
                s.links_soon = (0..n)
                    .filter(|&j| j != i && !linked(i, j, k) && (linked(i, j, k + 1) || linked(i, j, k + 2)))
                    .map(|j| UavId::lit(j as u16 + 1))
                    .collect();
                (k < dies[i]).then_some(s)
            })
            .collect();
        for (i, s) in samples.iter().enumerate() {
            if let Some(s) = s {
                in_a[i].follow(s);
                in_b[i].follow(s);
            }
        }
        if d == 0 {
            // The tick's first hop: the shares of this instant, heard in the second.
            let (mut now_a, mut now_b) = (vec![None; n], vec![None; n]);
            for (i, s) in samples.iter().enumerate() {
                let Some(s) = s else { continue };
                let (sa, sb) = (a[i].share_first(s), b[i].share_first(s));
                assert_eq!(strip(&sa), strip(&sb), "seed {seed}, tick {k}, UAV {}, first hop", i + 1);
                if let (Some(sa), Some(sb)) = (sa, sb) {
                    count(&sa, &sb);
                    (now_a[i], now_b[i]) = (Some(sa), Some(sb));
                }
            }
            broadcast(&mut in_a, &now_a);
            broadcast(&mut in_b, &now_b);
        }
        let (mut now_a, mut now_b) = (vec![None; n], vec![None; n]);
        for (i, s) in samples.iter().enumerate() {
            let Some(s) = s else { continue };
            in_a[i].deliver(s, &mut delivered);
            let oa = a[i].step(s, &delivered);
            in_b[i].deliver(s, &mut delivered);
            let ob = b[i].step(s, &delivered);
            assert_eq!(without_rows(&oa), without_rows(&ob), "seed {seed}, tick {k}, UAV {}", i + 1);
            // The lists B rebuilt from deltas are the ones A was sent whole.
            let (ma, mb) = (&a[i].membership, &b[i].membership);
            assert_eq!(
                (ma.heard(), ma.departed()),
                (mb.heard(), mb.departed()),
                "seed {seed}, tick {k}, UAV {}",
                i + 1
            );
            assert_eq!(mb.undecodable(), 0, "seed {seed}, tick {k}, UAV {}: a delta on a list not held", i + 1);
            decisions += oa.events.iter().filter(|e| matches!(e, AgentEvent::Assignment { .. })).count();
            if let (Some(sa), Some(sb)) = (oa.share, ob.share) {
                count(&sa, &sb);
                (now_a[i], now_b[i]) = (Some(sa), Some(sb));
            }
        }
        broadcast(&mut in_a, &now_a);
        broadcast(&mut in_b, &now_b);
    }
    eprintln!("seed {seed}, latency {d}: {entries_b} heartbeat entries sent against {entries_a}");
    assert!(entries_b < entries_a, "seed {seed}: {entries_b} heartbeat entries sent against {entries_a}");
    (decisions, rows_a, rows_b)
}

#[test]
fn rows_sent_only_where_a_neighbour_lacks_them_leave_every_decision_as_flooding_all_of_them() {
    // Without latency (two hops a tick), with one period and with two (the most the rule
    // covers), four seeds each.
    for delay in [1, 0, 2] {
        let mut p = plan("fire6");
        p.hardware.delay_ticks = delay;
        for seed in 1..=4u64 {
            let (decisions, rows_a, rows_b) = fly_both_ways(&p, seed);
            eprintln!("delay {delay}, seed {seed}: {decisions} decisions, {rows_b} rows sent against {rows_a}");
            assert!(decisions >= 2 * 3, "delay {delay}, seed {seed}: reassignments after both kills ({decisions})");
            assert!(rows_b < rows_a, "delay {delay}, seed {seed}: {rows_b} rows sent against {rows_a}");
        }
    }
}

#[test]
fn beyond_two_periods_of_latency_every_row_is_sent() {
    let mut p = plan("fire6");
    p.hardware.delay_ticks = 3;
    let (decisions, rows_a, rows_b) = fly_both_ways(&p, 1);
    assert!(decisions > 0 && rows_a > 0);
    assert_eq!(rows_a, rows_b);
}

#[test]
fn a_steady_ring_sends_no_heartbeat_entry() {
    // ring16's plan on a ring of 16 brains, one period of latency, nothing changing: once the
    // heartbeats have gone round, every age stays the same and a share carries no entry.
    let p = plan("ring16");
    let (n, d) = (16usize, p.hardware.delay_ticks);
    let mut brains: Vec<Brain> =
        (1..=n as u16).map(|i| Brain::new(UavId::lit(i), 0, p.clone()).expect("brain")).collect();
    let mut inboxes: Vec<Inbox> = (0..n).map(|i| Inbox::new(UavId::from_index(i), d)).collect();
    let fix = Some(TargetFix { state: [0.0; 4], primary: true });
    let mut delivered = Vec::new();
    let (mut whole, mut entries) = (0usize, 0usize);
    for k in 0..400u64 {
        let mut sent: Vec<Option<Arc<Share>>> = vec![None; n];
        for i in 0..n {
            let ring = [(i + n - 1) % n, (i + 1) % n].map(|j| j as u16 + 1).to_vec();
            let s = sample(k, p.dt, [10.0 * i as f64, 0.0, -30.0, 0.0], if i == 0 { fix.clone() } else { None }, ring);
            inboxes[i].follow(&s);
            inboxes[i].deliver(&s, &mut delivered);
            let out = brains[i].step(&s, &delivered);
            assert!(out.events.iter().all(|e| !matches!(e, AgentEvent::NeighbourLost { .. })), "tick {k}");
            let sh = out.share.expect("a share");
            if k >= 200 {
                whole += sh.heard_base.is_none() as usize;
                entries += sh.heard.len();
            }
            sent[i] = Some(sh);
        }
        for (r, inbox) in inboxes.iter_mut().enumerate() {
            for (j, sh) in sent.iter().enumerate() {
                if let Some(sh) = sh.as_ref().filter(|_| j != r) {
                    inbox.receive(UavId::from_index(j), Arc::clone(sh));
                }
            }
        }
    }
    assert_eq!((whole, entries), (0, 0), "shares with the whole list, entries sent, in ticks 200-399");
    // And every UAV knows all 16 alive.
    assert!(brains.iter().all(|b| b.members().len() == n && b.membership.heard().len() == n));
}

#[test]
fn a_heartbeat_delta_on_a_list_not_held_is_reported_and_not_merged() {
    let p = plan("fire6");
    let mut b = Brain::new(UavId::lit(1), 0, p.clone()).expect("brain");
    let s = sample(10, p.dt, [0.0; 4], None, vec![2]);
    // UAV 2's share is a delta on its list of step 5, which UAV 1 never heard: it claims
    // UAV 3 alive at tick 10.
    let junk = Share {
        tick: 10,
        heard_at: 10,
        heard_base: Some(5),
        heard: vec![uav_contract::wire::agent_to_agent::Heard { uav: UavId::lit(3), incarnation: 0, tick: 10 }],
        ..Share::blank(UavId::lit(2))
    };
    let out = b.step(&s, &[Arc::new(junk)]);
    let bad: Vec<_> = out
        .events
        .iter()
        .filter_map(|e| match e {
            AgentEvent::BadMessage { channel, problem, count } => Some((channel.clone(), problem.clone(), *count)),
            _ => None,
        })
        .collect();
    assert_eq!(bad.len(), 1, "{:?}", out.events);
    assert_eq!(bad[0].0, "share channel of UAV 2");
    assert!(bad[0].1.contains("list of step 5") && bad[0].1.contains("no list of it is held"), "{}", bad[0].1);
    assert_eq!(bad[0].2, 1);
    // Nothing of it was merged: UAV 3 is still known only from the start (tick 0).
    let three = b.membership.heard().into_iter().find(|h| h.uav == UavId::lit(3)).expect("known");
    assert_eq!(three.tick, 0);
}

#[test]
fn the_re_formation_pin_holds_after_a_slot_change_then_fades_smoothly_to_nothing() {
    let p = plan("fire6-robust-10ms");
    let mut b = Brain::new(UavId::lit(2), 0, p.clone()).expect("brain");
    assert_eq!(b.reform_weight(0), 0.0, "no pin before any decision");
    b.reform_since = Some(100);
    let at = |s: f64| b.reform_weight(100 + (s / p.dt).round() as u64);
    assert_eq!((at(0.0), at(REFORM_PIN_S - 0.01)), (REFORM_PIN_WEIGHT, REFORM_PIN_WEIGHT));
    let fade: Vec<f64> = (0..=40).map(|i| at(REFORM_PIN_S + i as f64 * REFORM_FADE_S / 40.0)).collect();
    assert!(fade.windows(2).all(|w| w[1] <= w[0]), "fades monotonically: {fade:?}");
    assert!((fade[20] - REFORM_PIN_WEIGHT / 2.0).abs() < 1e-9 && fade[40] == 0.0, "{fade:?}");
    // Its steps near both ends are small against those in the middle (a raised cosine).
    assert!(fade[0] - fade[1] < 0.1 * (fade[19] - fade[21]), "{fade:?}");
    assert_eq!(at(REFORM_PIN_S + REFORM_FADE_S + 1.0), 0.0);
}

#[test]
fn the_target_estimate_is_the_fix_propagated_over_its_age() {
    let p = plan("fire6-robust-10ms");
    let mut b = Brain::new(UavId::lit(3), 0, p.clone()).expect("brain");
    assert!(b.target_estimate(5).is_none(), "no fix held, no estimate");
    b.target = Some((10, [1.0, 2.0, -1.0, 0.5]));
    // Nothing identified yet: free motion over 20 periods (0.2 s).
    let x = b.target_estimate(30).expect("estimate");
    assert!((x - Vector4::new(1.4, 2.0, -0.9, 0.5)).norm() < 1e-12, "{x}");
    assert_eq!(b.target_estimate(10).map(|x| x[0]), Some(1.0), "a fix of this tick is taken as it is");
}

#[test]
fn a_decision_that_moves_the_slot_starts_the_pin_only_under_the_robust_protocol() {
    for (name, pins, pin_on) in
        [("fire6-robust-10ms", true, true), ("fire6", false, true), ("fire6-robust-10ms", false, false)]
    {
        let mut p = plan(name);
        p.gains.reform_pin = pin_on;
        let mut b = Brain::new(UavId::lit(1), 0, p.clone()).expect("brain");
        let fix = Some(TargetFix { state: [0.0, 0.1, 0.0, 0.0], primary: true });
        let timeout = (p.fault_tolerance.silence_timeout / p.dt).ceil() as u64;
        // Nobody is heard: every other UAV times out and UAV 1 decides a formation of itself.
        for k in 0..(timeout + 10) {
            b.step(&sample(k, p.dt, [0.0, 1.0, 10.0, 0.0], fix.clone(), vec![2, 6]), &[]);
        }
        assert_eq!(b.slot(), (1, 1), "{name}");
        assert_eq!(b.reform_since.is_some(), pins, "{name}");
    }
}
