//! The router's access control: who may put and subscribe on which key, and the watch that
//! hands every refusal to the plant's log.
//!
//! The plant's router denies everything by default and allows UAV K's client (the subject
//! whose certificate's common name is `uav-K`, see [`super::tls::Role`]) exactly:
//! - to put its own `answer/K` and `share/K`;
//! - to subscribe to its own `sample/K` and to `share/J` of every J the mission's radio schedule
//!   ever links it to, and to be sent what is put there;
//! - to learn who subscribes to its own keys, and to ask whether the plant is alive.
//!
//! Zenoh matches a declaration by key-expression inclusion, so a subscription to `uav/**` (or to
//! any key not listed) is refused whole: the client receives nothing of it. The configuration
//! format is zenoh 1.x's `access_control` block (`default_permission`, `rules` with `flows`,
//! `messages` and `key_exprs`, `subjects` with `cert_common_names`, `policies`).
//!
//! Zenoh reports its decisions only as `tracing` events (target
//! [`ACL_TARGET`], level trace). [`watch`] installs a global `tracing` subscriber that keeps the
//! refusals of that target and drops the rest; it classifies each event's call site once (by its
//! message) so an allowed message costs a set lookup, not a formatting.

use std::collections::HashMap;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Mutex, RwLock};
use tracing::callsite::Identifier;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::Layer;
use uav_contract::ids::UavId;

/// The `tracing` target of zenoh's access-control decisions.
pub const ACL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";

/// The `access_control` block of the router of a run whose keys start with `base`
/// (`uav/PREFIX`): `reach[K-1]` lists the UAVs whose shares UAV K may hear.
pub fn access_control(base: &str, reach: &[Vec<UavId>]) -> serde_json::Value {
    use serde_json::json;
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for (i, heard) in reach.iter().enumerate() {
        let k = UavId::from_index(i);
        let who = super::tls::Role::Uav(k).common_name();
        let own = vec![format!("{base}/answer/{k}"), format!("{base}/share/{k}")];
        let mut hears = vec![format!("{base}/sample/{k}")];
        hears.extend(heard.iter().filter(|j| **j != k).map(|j| format!("{base}/share/{j}")));
        let rule = |id: &str, flows: &[&str], messages: &[&str], keys: &[String]| {
            json!({ "id": format!("{who}-{id}"), "permission": "allow", "flows": flows,
                    "messages": messages, "key_exprs": keys })
        };
        rules.push(rule("says", &["ingress"], &["put"], &own));
        rules.push(rule("hears", &["ingress"], &["declare_subscriber"], &hears));
        rules.push(rule("is-sent", &["egress"], &["put"], &hears));
        rules.push(rule("is-heard", &["egress"], &["declare_subscriber"], &own));
        let alive = [format!("{base}/alive/plant")];
        rules.push(rule("asks", &["ingress"], &["liveliness_query"], &alive));
        rules.push(rule("is-told", &["egress"], &["liveliness_token"], &alive));
        subjects.push(json!({ "id": who, "cert_common_names": [who] }));
        let ids: Vec<String> =
            ["says", "hears", "is-sent", "is-heard", "asks", "is-told"].iter().map(|r| format!("{who}-{r}")).collect();
        policies.push(json!({ "id": format!("{who}-policy"), "rules": ids, "subjects": [who] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// Refusals the router made, one line each (`uav-2 may not Put (ingress) on uav/P/share/3`).
pub struct Refusals(Receiver<String>);

impl Refusals {
    /// The refusals since the last call.
    pub fn drain(&self, out: &mut Vec<String>) {
        out.extend(self.0.try_iter());
    }
}

/// How many refusals wait for the plant at most; beyond, new ones are dropped (a flood of
/// forged messages must not grow the plant's memory; the log is rate-limited anyway).
const QUEUE: usize = 4096;

/// Installs the process's global `tracing` subscriber that collects the access control's
/// refusals. Fails if the process already has a global subscriber.
pub fn watch() -> Result<Refusals, String> {
    let (tx, rx) = sync_channel(QUEUE);
    let layer = RefusalLayer { tx, kind: RwLock::new(HashMap::new()), subjects: Mutex::new(HashMap::new()) };
    let filter = tracing_subscriber::filter::Targets::new().with_target(ACL_TARGET, tracing::Level::TRACE);
    let subscriber = tracing_subscriber::registry().with(layer.with_filter(filter));
    tracing::subscriber::set_global_default(subscriber)
        .map_err(|e| format!("cannot watch the access control's refusals: {e}"))?;
    Ok(Refusals(rx))
}

/// What a call site of the access control reports.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Kind {
    Allowed,
    Refused,
    /// The start of a permissions cache for a key: the decisions that follow on this thread
    /// are the cache's, for every kind of message, not messages anyone sent.
    Caching,
    Other,
}

/// How many decisions a cache computes (zenoh 1.10's `compute_keyexpr_cache`: one per kind of
/// message, nine).
const CACHED_DECISIONS: u32 = 9;

thread_local! {
    /// Decisions still to come on this thread that belong to a cache being computed.
    static CACHING: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

struct RefusalLayer {
    tx: SyncSender<String>,
    kind: RwLock<HashMap<Identifier, Kind>>,
    /// Session id to subject, learnt from the decisions that name both (the cached ones name
    /// only the session).
    subjects: Mutex<HashMap<String, String>>,
}

struct Message<'a>(&'a mut String);

impl tracing::field::Visit for Message<'_> {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            use std::fmt::Write;
            let _ = write!(self.0, "{value:?}");
        }
    }
}

impl<S: tracing::Subscriber> Layer<S> for RefusalLayer {
    fn on_event(&self, event: &tracing::Event<'_>, _ctx: tracing_subscriber::layer::Context<'_, S>) {
        let site = event.metadata().callsite();
        let known = self.kind.read().ok().and_then(|k| k.get(&site).copied());
        let caching = CACHING.with(|c| {
            let left = c.get();
            c.set(left.saturating_sub(1));
            left > 0
        });
        // A cache's decisions are read only for the names they give (session id and subject:
        // the cached decisions that follow name only the session); a message's allowed
        // decision is not read at all.
        match known {
            Some(Kind::Other) => return,
            Some(Kind::Caching) => return CACHING.with(|c| c.set(CACHED_DECISIONS)),
            Some(Kind::Allowed) if !caching => return,
            _ => {}
        }
        let mut text = String::new();
        event.record(&mut Message(&mut text));
        let kind = classify(&text);
        if known.is_none() {
            if let Ok(mut k) = self.kind.write() {
                k.insert(site, kind);
            }
        }
        match kind {
            Kind::Caching => CACHING.with(|c| c.set(CACHED_DECISIONS)),
            Kind::Refused | Kind::Allowed if caching => self.learn(&text),
            Kind::Refused => {
                let _ = self.tx.try_send(self.describe(&text));
            }
            _ => {}
        }
    }
}

/// `Interface(lo)+CertCommonName(uav-2)+Transport(Tls)+ZID`: the name is the part the
/// certificate gave (the whole text when there is none).
fn subject_name(subject: &str) -> &str {
    subject
        .split('+')
        .find_map(|p| p.strip_prefix("CertCommonName(").and_then(|p| p.strip_suffix(')')))
        .unwrap_or(subject)
}

fn classify(text: &str) -> Kind {
    if text.contains("caching permissions for") {
        Kind::Caching
    } else if text.contains(" is unauthorized to ") || text.contains(" has an authorization error to ") {
        Kind::Refused
    } else if text.contains(" is authorized to ") {
        Kind::Allowed
    } else {
        Kind::Other
    }
}

impl RefusalLayer {
    /// Learns the subject of a session from a decision that names both (`ZID on SUBJECT is
    /// [un]authorized to ...`).
    fn learn(&self, text: &str) {
        let who = text.split(" is ").next().unwrap_or("");
        if let Some((zid, subject)) = who.split_once(" on ") {
            let mut subjects = self.subjects.lock().unwrap_or_else(|p| p.into_inner());
            if !subjects.contains_key(zid) {
                subjects.insert(zid.to_string(), subject_name(subject).to_string());
            }
        }
    }

    /// `ZID on SUBJECT is unauthorized to WHAT on KEY` or `Using cached result: ZID is
    /// unauthorized to WHAT on KEY`, as `SUBJECT may not WHAT on KEY`.
    fn describe(&self, text: &str) -> String {
        let text = text.strip_prefix("Using cached result: ").unwrap_or(text);
        let (who, rest) = text
            .split_once(" is unauthorized to ")
            .or_else(|| text.split_once(" has an authorization error to "))
            .unwrap_or((text, ""));
        let mut subjects = self.subjects.lock().unwrap_or_else(|p| p.into_inner());
        let subject = match who.split_once(" on ") {
            Some((zid, subject)) => {
                let name = subject_name(subject);
                subjects.insert(zid.to_string(), name.to_string());
                name.to_string()
            }
            None => subjects.get(who).cloned().unwrap_or_else(|| format!("session {who}")),
        };
        format!("{subject} may not {rest}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_name_the_subject_even_when_zenoh_names_only_the_session() {
        let (tx, rx) = sync_channel(8);
        let l = RefusalLayer { tx, kind: RwLock::new(HashMap::new()), subjects: Mutex::new(HashMap::new()) };
        assert!(classify("a1 on uav-2 is unauthorized to Put (ingress) on uav/p/share/3") == Kind::Refused);
        assert!(classify("Using cached result: a1 is authorized to Put (ingress) on uav/p/share/2") == Kind::Allowed);
        assert!(classify("Access control is enabled") == Kind::Other);
        assert_eq!(
            l.describe("a1 on Interface(lo)+CertCommonName(uav-2)+Transport(Tls)+a1 is unauthorized to Put (ingress) on uav/p/share/3"),
            "uav-2 may not Put (ingress) on uav/p/share/3"
        );
        assert_eq!(
            l.describe("Using cached result: a1 is unauthorized to Put (ingress) on uav/p/answer/3"),
            "uav-2 may not Put (ingress) on uav/p/answer/3"
        );
        assert_eq!(
            l.describe("Using cached result: b7 is unauthorized to Put (ingress) on uav/p/answer/3"),
            "session b7 may not Put (ingress) on uav/p/answer/3"
        );
        // A session first named by a cache's decision, then refused by a cached one.
        l.learn("c3 on Interface(lo)+CertCommonName(uav-4)+Transport(Tls)+c3 is authorized to Put (ingress) on uav/p/share/4");
        assert_eq!(
            l.describe("Using cached result: c3 is unauthorized to Declare Subscriber (ingress) on uav/p/sample/3"),
            "uav-4 may not Declare Subscriber (ingress) on uav/p/sample/3"
        );
        drop(rx);
    }

    #[test]
    fn each_uav_is_allowed_its_own_keys_and_its_scheduled_neighbours_shares_only() {
        let id = |k| UavId::new(k).expect("id");
        let acl = access_control("uav/p", &[vec![id(2)], vec![id(1), id(3)], vec![id(2)]]);
        assert_eq!(acl["default_permission"], "deny");
        let rule =
            |name: &str| acl["rules"].as_array().expect("rules").iter().find(|r| r["id"] == name).cloned().expect(name);
        assert_eq!(rule("uav-2-says")["key_exprs"], serde_json::json!(["uav/p/answer/2", "uav/p/share/2"]));
        assert_eq!(rule("uav-2-says")["flows"], serde_json::json!(["ingress"]));
        assert_eq!(
            rule("uav-2-hears")["key_exprs"],
            serde_json::json!(["uav/p/sample/2", "uav/p/share/1", "uav/p/share/3"])
        );
        assert_eq!(rule("uav-1-is-sent")["key_exprs"], serde_json::json!(["uav/p/sample/1", "uav/p/share/2"]));
        assert_eq!(acl["subjects"][2]["cert_common_names"], serde_json::json!(["uav-3"]));
        // zenoh takes it as its configuration.
        let mut c = zenoh::Config::default();
        c.insert_json5("access_control", &acl.to_string()).expect("zenoh accepts the block");
    }
}
