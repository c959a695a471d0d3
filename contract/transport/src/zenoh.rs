//! Zenoh: the agents' traffic over a network, for UAVs on separate hosts.
//!
//! The plant opens a Zenoh router on the run's endpoint (`tcp/ADDR:PORT`); every agent is a
//! client of it. Keys are per run (`uav/<prefix>/...`): `sample/K` (plant to UAV K),
//! `answer/K` (UAV K to the plant), `share/K` (UAV K's share, to whoever subscribed), and the
//! plant's liveliness token `alive/plant`. Multicast scouting is off: a session only ever talks
//! to the endpoint it was given, so parallel runs (each its own port and prefix) never meet.
//!
//! Ordering: a session's declarations and puts reach the router in order over one TCP link, so
//! a subscription declared before an answer to the plant is known to the router before that
//! answer is; the preflight (channels opened, then `Subscribed`) and the radio's two ticks of
//! notice for a link coming up rely on that, as they rely on iceoryx2's history locally.
//! Failure detection stays the application's own (heartbeats by tick): a cut link does not end a
//! Zenoh session for seconds (its lease), and a share that arrives late is judged by its tick.

use crate::{AgentLink, ControlEvent, PlantLink, Received, RunPrefix, SharePool, Shares, TransportError};
use std::collections::{BTreeMap, VecDeque};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};
use uav_contract::ids::UavId;
use uav_contract::wire::agent_to_agent::Share;
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_contract::wire::plant_to_agent::Sample;
use zenoh::Wait;

pub mod acl;
pub mod tls;

pub use tls::{CredentialError, Layout, Role, TlsFiles};

fn err(what: &str, e: impl std::fmt::Display) -> TransportError {
    TransportError(format!("zenoh: {what}: {e}"))
}

fn key(prefix: &RunPrefix, what: &str) -> String {
    format!("uav/{}/{what}", prefix.as_str().trim_end_matches('_'))
}

/// Where a run's Zenoh sessions meet and how they are secured.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ZenohLink {
    /// The plant's router endpoint: `tls/HOST:PORT`, or `tcp/HOST:PORT` when insecure.
    pub endpoint: String,
    /// TLS files or plain TCP.
    pub security: Security,
}

/// How a run's Zenoh sessions are secured.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Security {
    /// TLS with mutual authentication: every session presents a certificate of the run's CA
    /// and checks its peer's (endpoints `tls/HOST:PORT`), and the router enforces the access
    /// control of [`acl`].
    Tls(TlsFiles),
    /// Plain TCP (`tcp/HOST:PORT`), no authentication, no access control: anyone who reaches
    /// the endpoint can listen and publish. Only on explicit request.
    Insecure,
}

impl Security {
    /// Checks that `endpoint` is of this security's scheme (`tls/` or `tcp/`).
    pub fn check_endpoint(&self, endpoint: &str) -> Result<(), TransportError> {
        match (self, endpoint.split_once('/').map(|(s, _)| s)) {
            (Security::Tls(_), Some("tls")) | (Security::Insecure, Some("tcp")) => Ok(()),
            (Security::Tls(_), _) => Err(TransportError(format!(
                "zenoh endpoint {endpoint}: a secured run listens and connects on tls/HOST:PORT \
                 (plain tcp/ only with --zenoh-insecure)"
            ))),
            (Security::Insecure, _) => Err(TransportError(format!(
                "zenoh endpoint {endpoint}: an insecure run listens and connects on tcp/HOST:PORT"
            ))),
        }
    }
}

/// How long a client keeps trying to reach the router before it gives up.
const CONNECT_FOR: Duration = Duration::from_secs(10);

fn config(mode: &str, endpoint: &str, security: &Security, listen: bool) -> Result<zenoh::Config, TransportError> {
    security.check_endpoint(endpoint)?;
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: String| c.insert_json5(k, &v).map_err(|e| err(k, e));
    set(&mut c, "mode", format!("{mode:?}"))?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    let list = format!("[{endpoint:?}]");
    if listen {
        set(&mut c, "listen/endpoints", list)?;
    } else {
        set(&mut c, "connect/endpoints", list)?;
        // A client tries once by default; a router busy with other handshakes (a loaded host,
        // strangers being turned away) may not finish one in time: keep trying for a while.
        set(&mut c, "connect/timeout_ms", CONNECT_FOR.as_millis().to_string())?;
    }
    if let Security::Tls(f) = security {
        let path = |p: &std::path::Path| format!("{:?}", p.display().to_string());
        let (cert, key) = if listen {
            ("transport/link/tls/listen_certificate", "transport/link/tls/listen_private_key")
        } else {
            ("transport/link/tls/connect_certificate", "transport/link/tls/connect_private_key")
        };
        set(&mut c, "transport/link/tls/root_ca_certificate", path(&f.ca))?;
        set(&mut c, cert, path(&f.cert))?;
        set(&mut c, key, path(&f.key))?;
        set(&mut c, "transport/link/tls/enable_mtls", "true".into())?;
        set(&mut c, "transport/link/tls/verify_name_on_connect", "true".into())?;
        // A certificate that expires while a mission flies ends its link then, not at the next
        // connection.
        set(&mut c, "transport/link/tls/close_link_on_expiration", "true".into())?;
    }
    Ok(c)
}

/// Encodes `msg` as a wire message.
fn encode<T: uav_contract::wire::Message>(msg: &T, buf: &mut Vec<u8>) -> Result<(), TransportError> {
    uav_contract::wire::encode_into(msg, buf).map_err(|e| TransportError(e.to_string()))
}

fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Received<T> {
    uav_contract::wire::decode::<T>(bytes).map_err(|e| TransportError(e.to_string()))
}

/// A subscriber whose callback feeds a channel.
struct Inlet {
    _sub: zenoh::pubsub::Subscriber<()>,
    rx: Receiver<Vec<u8>>,
}

fn inlet(session: &zenoh::Session, key: String) -> Result<Inlet, TransportError> {
    let (tx, rx) = channel::<Vec<u8>>();
    let sub = session
        .declare_subscriber(key.clone())
        .callback(move |s| {
            let _ = tx.send(s.payload().to_bytes().into_owned());
        })
        .wait()
        .map_err(|e| err(&format!("subscribe {key}"), e))?;
    Ok(Inlet { _sub: sub, rx })
}

/// An agent as a Zenoh client of the plant's router.
pub struct ZenohAgent {
    session: zenoh::Session,
    prefix: RunPrefix,
    samples: Inlet,
    answer: zenoh::pubsub::Publisher<'static>,
    share: zenoh::pubsub::Publisher<'static>,
    shares: BTreeMap<UavId, Inlet>,
    buf: Vec<u8>,
    last_sample: Instant,
}

/// Over a network a plant that died cannot be told from a link that was cut (the UAV's body is
/// then in its failsafe, and the plant lands it). The agent waits this long without a sample
/// before it calls the plant gone; the orchestrator ends a cut-off agent with the run anyway.
pub const PLANT_SILENCE: Duration = Duration::from_secs(60);

impl ZenohAgent {
    /// Connects UAV `id` of run `prefix` to the plant's router at `link`'s endpoint.
    pub fn open(prefix: &RunPrefix, id: UavId, link: &ZenohLink) -> Result<Self, TransportError> {
        let c = config("client", &link.endpoint, &link.security, false)?;
        let session = zenoh::open(c).wait().map_err(|e| err(&format!("connect to {}", link.endpoint), e))?;
        let samples = inlet(&session, key(prefix, &format!("sample/{id}")))?;
        let answer = session
            .declare_publisher(key(prefix, &format!("answer/{id}")))
            .wait()
            .map_err(|e| err("declare answer publisher", e))?;
        let share = session
            .declare_publisher(key(prefix, &format!("share/{id}")))
            .wait()
            .map_err(|e| err("declare share publisher", e))?;
        Ok(Self {
            session,
            prefix: prefix.clone(),
            samples,
            answer,
            share,
            shares: BTreeMap::new(),
            buf: Vec::new(),
            last_sample: Instant::now(),
        })
    }
}

impl AgentLink for ZenohAgent {
    fn samples(
        &mut self,
        timeout: Duration,
        sample: &mut Sample,
        bad: &mut Vec<TransportError>,
    ) -> Result<bool, TransportError> {
        let first = match self.samples.rx.recv_timeout(timeout) {
            Ok(b) => b,
            Err(RecvTimeoutError::Timeout) => return Ok(false),
            Err(RecvTimeoutError::Disconnected) => {
                return Err(TransportError("zenoh: the sample channel closed".into()))
            }
        };
        let mut fresh = false;
        for b in std::iter::once(first).chain(std::iter::from_fn(|| self.samples.rx.try_recv().ok())) {
            match decode::<Sample>(&b) {
                Ok(s) => {
                    *sample = s;
                    fresh = true;
                }
                Err(e) => bad.push(e),
            }
        }
        self.last_sample = Instant::now();
        Ok(fresh)
    }

    fn to_plant(&mut self, msg: &AgentMsg) -> Result<(), TransportError> {
        encode(msg, &mut self.buf)?;
        self.answer.put(self.buf.as_slice()).wait().map_err(|e| err("answer", e))
    }

    fn publish(&mut self, share: &Share) -> Result<(), TransportError> {
        encode(share, &mut self.buf)?;
        self.share.put(self.buf.as_slice()).wait().map_err(|e| err("share", e))
    }

    fn open(&mut self, j: UavId) -> Result<(), TransportError> {
        let i = inlet(&self.session, key(&self.prefix, &format!("share/{j}")))?;
        self.shares.insert(j, i);
        Ok(())
    }

    fn retain(&mut self, keep: &dyn Fn(UavId) -> bool) {
        self.shares.retain(|j, _| keep(*j));
    }

    fn drain(&mut self, j: UavId, newest: u64, pool: &mut SharePool, out: &mut Shares) -> Result<(), TransportError> {
        if let Some(i) = self.shares.get(&j) {
            while let Ok(b) = i.rx.try_recv() {
                if !pool.decode_onto(&b, newest, out) {
                    break;
                }
            }
        }
        Ok(())
    }

    fn plant_alive(&mut self) -> Result<bool, TransportError> {
        if self.last_sample.elapsed() < PLANT_SILENCE {
            return Ok(true);
        }
        let replies = self
            .session
            .liveliness()
            .get(key(&self.prefix, "alive/plant"))
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(|e| err("liveliness query", e))?;
        Ok(replies.recv().is_ok_and(|r| r.result().is_ok()))
    }
}

/// The plant as the run's Zenoh router.
pub struct ZenohPlant {
    _session: zenoh::Session,
    _alive: zenoh::liveliness::LivelinessToken,
    samples: Vec<zenoh::pubsub::Publisher<'static>>,
    _answers: Vec<zenoh::pubsub::Subscriber<()>>,
    answers: Receiver<(usize, Vec<u8>)>,
    queues: Vec<VecDeque<Vec<u8>>>,
    control: Box<dyn ControlEvent>,
    buf: Vec<u8>,
    /// The access control's refusals (TLS only).
    refusals: Option<acl::Refusals>,
}

/// How often the plant looks at the orchestrator's control event while it waits for answers.
const CONTROL_POLL: Duration = Duration::from_millis(2);

impl ZenohPlant {
    /// Opens the router of run `prefix` on `link`'s endpoint for UAVs `1..=reach.len()`, where
    /// `reach[K-1]` lists the UAVs whose shares UAV K may hear (the mission's radio schedule,
    /// [`uav_contract::scenario::Scenario::ever_linked`]); `control` is the orchestrator's
    /// control event, watched while waiting. Over TLS the router enforces [`acl`] and watches
    /// its refusals ([`PlantLink::refusals`]).
    pub fn open(
        prefix: &RunPrefix,
        reach: &[Vec<UavId>],
        link: &ZenohLink,
        control: Box<dyn ControlEvent>,
    ) -> Result<Self, TransportError> {
        let n = reach.len();
        let mut c = config("router", &link.endpoint, &link.security, true)?;
        let refusals = match &link.security {
            Security::Tls(_) => {
                let base = key(prefix, "");
                let block = acl::access_control(base.trim_end_matches('/'), reach).to_string();
                c.insert_json5("access_control", &block).map_err(|e| err("access_control", e))?;
                Some(acl::watch().map_err(TransportError)?)
            }
            Security::Insecure => None,
        };
        let session = zenoh::open(c).wait().map_err(|e| err(&format!("listen on {}", link.endpoint), e))?;
        let alive = session
            .liveliness()
            .declare_token(key(prefix, "alive/plant"))
            .wait()
            .map_err(|e| err("liveliness token", e))?;
        let samples = UavId::all(n)
            .map(|k| {
                session.declare_publisher(key(prefix, &format!("sample/{k}"))).wait().map_err(|e| err("publisher", e))
            })
            .collect::<Result<_, _>>()?;
        // One subscriber per UAV, on exactly the key its client may put on: the router's
        // access control lets UAV K's client learn of `answer/K`'s subscriber (and a client's
        // publisher sends only where it knows of one), never of a wildcard over every UAV's.
        let (tx, answers): (Sender<(usize, Vec<u8>)>, _) = channel();
        let subs = UavId::all(n)
            .map(|k| {
                let tx = tx.clone();
                session
                    .declare_subscriber(key(prefix, &format!("answer/{k}")))
                    .callback(move |s| {
                        let _ = tx.send((k.index(), s.payload().to_bytes().into_owned()));
                    })
                    .wait()
                    .map_err(|e| err(&format!("subscribe to UAV {k}'s answers"), e))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            _session: session,
            _alive: alive,
            samples,
            _answers: subs,
            answers,
            queues: vec![VecDeque::new(); n],
            control,
            buf: Vec::new(),
            refusals,
        })
    }

    fn take(&mut self, (i, b): (usize, Vec<u8>), fired: &mut Vec<usize>) {
        self.queues[i].push_back(b);
        if !fired.contains(&i) {
            fired.push(i);
        }
    }
}

impl PlantLink for ZenohPlant {
    fn send(&mut self, i: usize, s: &Sample) -> Result<(), TransportError> {
        encode(s, &mut self.buf)?;
        self.samples[i].put(self.buf.as_slice()).wait().map_err(|e| err("sample", e))
    }

    fn drain(&mut self, i: usize, limit: usize, out: &mut Vec<Received<AgentMsg>>) -> Result<(), TransportError> {
        let mut fired = Vec::new();
        while let Ok(m) = self.answers.try_recv() {
            self.take(m, &mut fired);
        }
        let q = &mut self.queues[i];
        out.extend(q.drain(..limit.min(q.len())).map(|b| decode(&b)));
        Ok(())
    }

    fn wait(&mut self, timeout: Duration, fired: &mut Vec<usize>) -> Result<bool, TransportError> {
        let end = Instant::now() + timeout;
        fired.clear();
        loop {
            let control = self.control.take()?;
            while let Ok(m) = self.answers.try_recv() {
                self.take(m, fired);
            }
            if control || !fired.is_empty() {
                return Ok(control);
            }
            let now = Instant::now();
            if now >= end {
                return Ok(false);
            }
            match self.answers.recv_timeout(CONTROL_POLL.min(end - now)) {
                Ok(m) => self.take(m, fired),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(TransportError("zenoh: the answer channel closed".into()))
                }
            }
        }
    }

    fn rearm(&mut self, _i: usize) {}

    fn refusals(&mut self, out: &mut Vec<String>) {
        if let Some(r) = &self.refusals {
            r.drain(out);
        }
    }
}
