//! Fault fixture for `tests/tests/security.rs`: a member of a run over Zenoh, holding one UAV's
//! valid credentials, that tries to read and speak for another UAV. Steered by the environment:
//! - `UAV_IMPOSTOR_ENDPOINT`: the plant's router (`tls/ADDR:PORT`, from the run's run.json);
//! - `UAV_IMPOSTOR_KEYS`: the run's key base (`uav/PREFIX`);
//! - `UAV_IMPOSTOR_CERTS`: the run's credentials directory (RUN_DIR/tls);
//! - `UAV_IMPOSTOR_AS`: whose credentials it holds (UAV A);
//! - `UAV_IMPOSTOR_UAV`: the UAV it goes after (UAV B);
//! - `UAV_IMPOSTOR_HEARS`: a UAV whose shares A's radio schedule lets it hear (the control:
//!   the session is up and the router forwards what A may have).
//!
//! It opens three Zenoh client sessions as A (it does not go through the project's transport: it
//! is what anyone holding A's files could write); one subscribes to B's sample and answer keys,
//! one to everything of the run, the third publishes stray bytes on B's answer and share keys;
//! then it listens for 2 s. It prints one line per attempt and exits 0 only when it heard A's allowed
//! key and nothing else.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;
use zenoh::Wait;

fn env(k: &str) -> String {
    std::env::var(k).unwrap_or_else(|_| panic!("{k} is not set"))
}

fn main() {
    let endpoint = env("UAV_IMPOSTOR_ENDPOINT");
    let base = env("UAV_IMPOSTOR_KEYS");
    let certs = std::path::PathBuf::from(env("UAV_IMPOSTOR_CERTS"));
    let (a, b, hears) = (env("UAV_IMPOSTOR_AS"), env("UAV_IMPOSTOR_UAV"), env("UAV_IMPOSTOR_HEARS"));
    let mut c = zenoh::Config::default();
    let file = |name: &str| format!("{:?}", certs.join(name).display().to_string());
    for (k, v) in [
        ("mode", "\"client\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("connect/endpoints", format!("[{endpoint:?}]")),
        ("connect/timeout_ms", "10000".into()),
        ("transport/link/tls/root_ca_certificate", file("ca.pem")),
        ("transport/link/tls/connect_certificate", file(&format!("uav-{a}.pem"))),
        ("transport/link/tls/connect_private_key", file(&format!("uav-{a}.key"))),
        ("transport/link/tls/enable_mtls", "true".into()),
    ] {
        c.insert_json5(k, &v).unwrap_or_else(|e| panic!("config {k}: {e}"));
    }
    // Three sessions: what one puts, another's subscriptions would hear only through the router
    // (a session delivers its own puts, and what one of its subscriptions receives, to all its
    // matching subscribers without asking anyone); the wildcard has a session of its own.
    let open = || match zenoh::open(c.clone()).wait() {
        Ok(s) => s,
        Err(e) => {
            println!("CANNOT CONNECT as UAV {a}: {e}");
            std::process::exit(1);
        }
    };
    let (session, talker, wide) = (open(), open(), open());
    let count_on = |session: &zenoh::Session, key: String| {
        let n = Arc::new(AtomicUsize::new(0));
        let m = Arc::clone(&n);
        let sub = session
            .declare_subscriber(key.clone())
            .callback(move |_| {
                m.fetch_add(1, Ordering::Relaxed);
            })
            .wait();
        (key, sub.ok(), n)
    };
    let count = |key: String| count_on(&session, key);
    let control = count(format!("{base}/share/{hears}"));
    let denied = [
        count(format!("{base}/sample/{b}")),
        count(format!("{base}/answer/{b}")),
        count_on(&wide, format!("{base}/**")),
    ];
    for what in ["answer", "share"] {
        let key = format!("{base}/{what}/{b}");
        for _ in 0..100 {
            let _ = talker.put(&key, vec![0xff_u8, 0, 1]).wait();
        }
        println!("put 100 stray messages on {key}");
    }
    std::thread::sleep(Duration::from_secs(2));
    let heard = control.2.load(Ordering::Relaxed);
    println!("heard {heard} on {} (allowed: the control)", control.0);
    let mut leaked = 0;
    for (key, _sub, n) in &denied {
        let n = n.load(Ordering::Relaxed);
        leaked += n;
        println!("{} {n} on {key}", if n == 0 { "refused: heard" } else { "LEAKED: heard" });
    }
    std::process::exit(if heard > 0 && leaked == 0 { 0 } else { 1 });
}
