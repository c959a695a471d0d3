//! The name of one run: the prefix of its iceoryx2 files and of its Zenoh keys, so runs in
//! parallel never see each other's services.

use std::fmt;

/// A run's iceoryx2 file prefix: lowercase ASCII letters, digits and `_`, at most 24 bytes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunPrefix(String);

/// Why a prefix was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("iceoryx2 prefix {0:?} is invalid: use 1-24 characters of a-z, 0-9 and _")]
pub struct InvalidPrefix(pub String);

impl RunPrefix {
    /// Validates a prefix.
    pub fn new(s: &str) -> Result<Self, InvalidPrefix> {
        let ok = !s.is_empty()
            && s.len() <= 24
            && s.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_');
        if ok {
            Ok(Self(s.to_string()))
        } else {
            Err(InvalidPrefix(s.to_string()))
        }
    }

    /// A fresh prefix from the pid, the time and a counter (unique on this machine).
    pub fn unique() -> Self {
        use std::sync::atomic::{AtomicU32, Ordering};
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        let c = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut h = uav_contract::rng::SplitMix64(nanos as u64 ^ ((std::process::id() as u64) << 32) ^ c as u64);
        Self(format!("uav{:012x}_", h.next_u64() & 0xffff_ffff_ffff))
    }

    /// The prefix text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for RunPrefix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
