//! Fault fixture for `tests/tests/security.rs`: a process that tries to speak for someone else
//! in a running mission. Steered by the environment:
//! - `UAV_IMPOSTOR_PREFIX`: the run's iceoryx2 prefix (from its run.json);
//! - `UAV_IMPOSTOR_UAV`: the UAV to impersonate;
//! - `UAV_IMPOSTOR_SCENARIO`: the mission file (so the service limits match the run's: a
//!   mismatch would be refused for that reason alone, which proves nothing).
//!
//! It tries to publish as that UAV (its command and share channels), as the plant (that UAV's
//! sample channel, the status channel) and as the orchestrator (the control channel), each of
//! which must be refused; it also raises spurious wake-up and ack events, which carry no data
//! and must change nothing. It prints one line per attempt, `refused` or `ACCEPTED`, and exits
//! 0 only when every publication was refused.

use uav_contract::ids::UavId;
use uav_contract::scenario::Scenario;
use uav_transport::iceoryx::{self, limits, names};
use uav_transport::RunPrefix;

/// One stray byte where a message belongs.
#[derive(serde::Serialize)]
struct Stray(u8);

impl uav_contract::wire::Message for Stray {}

fn main() {
    let prefix = std::env::var("UAV_IMPOSTOR_PREFIX").expect("UAV_IMPOSTOR_PREFIX");
    let uav: UavId = std::env::var("UAV_IMPOSTOR_UAV").expect("UAV_IMPOSTOR_UAV").parse().expect("a UAV id");
    let prefix = RunPrefix::new(&prefix).expect("a run prefix");
    let node = iceoryx::node(&prefix, "impostor").expect("node");
    let scenario = std::env::var("UAV_IMPOSTOR_SCENARIO").expect("UAV_IMPOSTOR_SCENARIO");
    let s = Scenario::load(std::path::Path::new(&scenario)).expect("the mission file");
    let share = limits::share(s.share_subscribers(), s.hardware.delay_ticks);
    let attempts: Vec<(String, Result<iceoryx::MsgPublisher, uav_transport::TransportError>)> = vec![
        (format!("command of UAV {uav}"), iceoryx::publisher(&node, &names::command(uav), limits::COMMAND)),
        (format!("share of UAV {uav}"), iceoryx::publisher(&node, &names::share(uav), share)),
        (format!("sample to UAV {uav} (as the plant)"), iceoryx::publisher(&node, &names::sample(uav), limits::SAMPLE)),
        ("status (as the plant)".into(), iceoryx::publisher(&node, names::STATUS, limits::CONTROL)),
        ("control (as the orchestrator)".into(), iceoryx::publisher(&node, names::CONTROL, limits::CONTROL)),
    ];
    let mut accepted = 0;
    for (what, r) in attempts {
        match r {
            Ok(mut p) => {
                accepted += 1;
                let _ = p.send(&Stray(0));
                println!("ACCEPTED {what}");
            }
            Err(e) => println!("refused {what}: {e}"),
        }
    }
    // Events carry no data: spurious ones must be harmless.
    for name in [names::wake(uav), names::ack(uav)] {
        match iceoryx::notifier(&node, &name) {
            Ok(n) => {
                for _ in 0..100 {
                    let _ = n.notify();
                }
                println!("notified {name} 100 times");
            }
            Err(e) => println!("refused notifier {name}: {e}"),
        }
    }
    std::process::exit(if accepted == 0 { 0 } else { 1 });
}
