//! The viewers on a short in-process run: figures, `run.mcap` read back with the `mcap` crate,
//! and the live Foxglove WebSocket server spoken to by a plain WebSocket client.
//!
//! Each test flies its own 6 s variant of fire6-safe (UAV 6 killed at 3 s, a radio switch at 4 s,
//! one obstacle) into its own directory under cargo's test temp dir; no IPC.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use uav_contract::ids::UavId;
use uav_contract::scenario::{Fault, LinkInterval, Obstacle, Scenario};
use uav_orchestrator::viz;

fn short_scenario() -> Scenario {
    // fire6-safe: fire6 with collision avoidance, so the obstacle is sensed.
    let fire6 = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/fire6-safe.toml");
    let mut s = Scenario::load(&fire6).expect("fire6-safe.toml loads");
    s.name = "fire6-short".into();
    s.duration = 6.0;
    let id = UavId::lit;
    s.faults = vec![Fault::Kill { uav: id(6), at: 3.0 }];
    s.expect.clear();
    let ring: Vec<[UavId; 2]> = [[1, 2], [2, 3], [3, 4], [4, 5], [5, 6], [6, 1]].map(|[a, b]| [id(a), id(b)]).to_vec();
    let mut switched = ring.clone();
    switched.push([id(1), id(4)]);
    s.links = vec![
        LinkInterval { from: 0.0, until: Some(4.0), edges: ring, pinned: vec![id(1)], partitioned: false },
        LinkInterval { from: 4.0, until: None, edges: switched, pinned: vec![id(1), id(4)], partitioned: false },
    ];
    s.obstacles = vec![Obstacle { pos: [30.0, 30.0], radius: 0.5, vel: [0.0, 0.0], waypoints: vec![], speed: 0.0 }];
    s
}

/// Flies the short mission into a fresh directory named after the test and analyses it.
fn short_run(test: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("viz-{test}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let s = short_scenario();
    let file = dir.join("scenario.toml");
    std::fs::write(&file, toml::to_string(&s).unwrap()).unwrap();
    let s = Scenario::load(&file).expect("the short scenario is valid");
    std::fs::write(dir.join("run.json"), serde_json::json!({ "scenario": file, "mode": "simulate" }).to_string())
        .unwrap();
    uav_orchestrator::sim::simulate(&s, &dir).unwrap();
    uav_orchestrator::analysis::analyse(&s, &dir).unwrap();
    dir
}

fn csv_rows(dir: &Path) -> Vec<(String, u16)> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| (l.split(',').next().unwrap().to_string(), l.split(',').nth(1).unwrap().parse().unwrap()))
        .collect()
}

#[test]
fn every_figure_is_written_as_svg_and_png() {
    let dir = short_run("figures");
    let files = viz::plot_run(&dir).unwrap();
    for stem in viz::plot::RUN_FIGURES {
        for ext in ["svg", "png"] {
            let f = dir.join(format!("{stem}.{ext}"));
            assert!(files.contains(&f), "{} not reported", f.display());
            let bytes = std::fs::read(&f).unwrap();
            assert!(bytes.len() > 1000, "{} is only {} bytes", f.display(), bytes.len());
            if ext == "png" {
                assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", f.display());
            } else {
                let text = String::from_utf8(bytes).expect("SVG is text");
                assert!(text.contains("<svg") && text.trim_end().ends_with("</svg>"), "{} is not an SVG", f.display());
                assert!(text.contains("<text"), "{} has no text", f.display());
            }
        }
    }
    let svg = std::fs::read_to_string(dir.join("errors.svg")).unwrap();
    assert!(svg.contains("UAV 6 killed"), "the kill is not marked on the error figure");
    assert!(svg.contains("radio switch"), "the switch is not marked on the error figure");
    let radio = std::fs::read_to_string(dir.join("radio.svg")).unwrap();
    assert!(radio.contains("t = 4.00 s"), "the radio figure has no panel for the switch at 4 s");
}

#[test]
fn two_runs_compare_into_one_figure() {
    let a = short_run("compare-a");
    let out = a.join("cmp");
    let files = viz::plot_compare(&a, &a, &out).unwrap();
    assert_eq!(files, vec![out.join("compare-max-error.svg"), out.join("compare-max-error.png")]);
    assert_eq!(&std::fs::read(&files[1]).unwrap()[..4], b"\x89PNG");
}

#[test]
fn a_missing_run_file_is_named_in_the_error() {
    let dir = short_run("missing");
    std::fs::remove_file(dir.join("errors.csv")).unwrap();
    let e = format!("{:#}", viz::plot_run(&dir).unwrap_err());
    assert!(e.contains("errors.csv"), "{e}");
    std::fs::write(dir.join("trajectory.csv"), "t,uav,px,py,vx,vy\n0.0,1,2.0\n").unwrap();
    let e = format!("{:#}", viz::write_mcap(&dir).unwrap_err());
    assert!(e.contains("trajectory.csv: line 2: expected 6 fields t,uav,px,py,vx,vy, got 3"), "{e}");
}

#[test]
fn the_mcap_holds_every_topic_with_foxglove_schemas_and_one_message_per_row() {
    let dir = short_run("mcap");
    let path = viz::write_mcap(&dir).unwrap();
    assert_eq!(path, dir.join("run.mcap"));
    let bytes = std::fs::read(&path).unwrap();
    let mut per_topic: BTreeMap<String, (String, usize)> = BTreeMap::new();
    let mut last_time: BTreeMap<String, u64> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
        let e = per_topic.entry(m.channel.topic.clone()).or_insert((schema, 0));
        e.1 += 1;
        let last = last_time.entry(m.channel.topic.clone()).or_insert(0);
        assert!(m.log_time >= *last, "{} goes back in time", m.channel.topic);
        *last = m.log_time;
    }
    let schema = |t: &str| per_topic.get(t).map(|x| x.0.as_str()).unwrap_or("<missing>");
    let count = |t: &str| per_topic.get(t).map(|x| x.1).unwrap_or(0);
    assert_eq!(schema("/scene"), "foxglove.SceneUpdate");
    assert_eq!(schema("/uavs"), "foxglove.PosesInFrame");
    assert_eq!(schema("/target"), "foxglove.PoseInFrame");
    assert_eq!(schema("/events"), "foxglove.Log");
    assert_eq!(schema("/uav/1/tracking_error"), "trackingerror.TrackingError");
    assert_eq!(schema("/uav/1/telemetry"), "telemetry.Telemetry");

    let rows = csv_rows(&dir);
    let mut times: Vec<&str> = rows.iter().map(|r| r.0.as_str()).collect();
    times.dedup();
    assert_eq!(count("/scene"), times.len());
    assert_eq!(count("/uavs"), times.len());
    assert_eq!(count("/target"), rows.iter().filter(|r| r.1 == 0).count());
    for uav in 1..=6u16 {
        let n = rows.iter().filter(|r| r.1 == uav).count();
        assert_eq!(count(&format!("/uav/{uav}/tracking_error")), n, "UAV {uav}");
    }
    assert!(count("/uav/6/tracking_error") < count("/uav/5/tracking_error"), "UAV 6 flew on after its kill");
    let events = std::fs::read_to_string(dir.join("agent-1.jsonl")).unwrap();
    let telemetry = events.lines().filter(|l| l.contains("\"event\":\"telemetry\"")).count();
    assert_eq!(count("/uav/1/telemetry"), telemetry);
    assert!(events.contains("\"event\":\"membership\""), "the kill caused no membership change");
    let logged: usize = (1..=6)
        .map(|u| {
            let text = std::fs::read_to_string(dir.join(format!("agent-{u}.jsonl"))).unwrap();
            text.lines().filter(|l| !l.contains("\"event\":\"telemetry\"")).count()
        })
        .sum();
    assert_eq!(count("/events"), logged + 1, "every non-telemetry line and the scheduled kill");
}

/// Reads WebSocket frames until `want` says stop, or fails after the watchdog.
fn read_until(
    ws: &mut tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>>,
    mut want: impl FnMut(&tungstenite::Message) -> bool,
    mut between: impl FnMut(),
) {
    let watchdog = Instant::now() + Duration::from_secs(20);
    loop {
        assert!(Instant::now() < watchdog, "watchdog: the live server never sent what the test waits for");
        match ws.read() {
            Ok(m) if want(&m) => return,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) =>
            {
                between()
            }
            Err(e) => panic!("websocket: {e}"),
        }
    }
}

struct StopOnDrop<'a>(&'a AtomicBool);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

#[test]
fn the_live_server_advertises_the_topics_and_streams_new_lines() {
    use tungstenite::client::IntoClientRequest;
    let dir = short_run("live");
    let s = Scenario::load(&dir.join("scenario.toml")).unwrap();
    let live = viz::live::Live::start(&dir, &s, 0).unwrap();
    let port = live.port();
    let stop = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let server = scope.spawn(|| live.run(&stop));
        // Stops the server however this thread leaves (a failed assert must not hang the scope).
        let _stop = StopOnDrop(&stop);
        let mut req = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
        req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (mut ws, _) = tungstenite::connect(req).expect("connect to the live server");
        if let tungstenite::stream::MaybeTlsStream::Plain(tcp) = ws.get_mut() {
            tcp.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
        }
        let mut info = false;
        let mut channels: BTreeMap<String, u64> = BTreeMap::new();
        read_until(
            &mut ws,
            |m| {
                if let tungstenite::Message::Text(t) = m {
                    let v: serde_json::Value = serde_json::from_str(t).unwrap();
                    match v["op"].as_str() {
                        Some("serverInfo") => info = true,
                        Some("advertise") => {
                            for c in v["channels"].as_array().unwrap() {
                                channels.insert(c["topic"].as_str().unwrap().into(), c["id"].as_u64().unwrap());
                            }
                        }
                        _ => {}
                    }
                }
                info && channels.contains_key("/events") && channels.contains_key("/scene")
            },
            || {},
        );
        assert!(channels.contains_key("/uav/1/tracking_error") && channels.contains_key("/uavs"), "{channels:?}");
        let subs: Vec<serde_json::Value> = channels
            .values()
            .enumerate()
            .map(|(i, id)| serde_json::json!({ "id": i as u32 + 1, "channelId": id }))
            .collect();
        let sub = serde_json::json!({ "op": "subscribe", "subscriptions": subs }).to_string();
        ws.send(tungstenite::Message::Text(sub.into())).unwrap();
        // The run "goes on": an agent logs a line until the server streams something.
        let log = dir.join("agent-1.jsonl");
        let mut tick = 0u64;
        read_until(
            &mut ws,
            |m| matches!(m, tungstenite::Message::Binary(b) if b.first() == Some(&1) && b.len() > 13),
            || {
                tick += 1;
                let line = format!("{{\"t\":6.0,\"tick\":{tick},\"uav\":1,\"event\":\"probe\"}}\n");
                std::fs::OpenOptions::new()
                    .append(true)
                    .open(&log)
                    .and_then(|mut f| std::io::Write::write_all(&mut f, line.as_bytes()))
                    .unwrap();
            },
        );
        drop(_stop);
        server.join().unwrap().unwrap();
    });
}
