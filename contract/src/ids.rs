//! Validated identifiers.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A UAV's id: 1-based, as in the paper and the scenario files. Id 0 is reserved for the target
/// in `trajectory.csv` and never names a UAV.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(into = "u16")]
pub struct UavId(u16);

/// Decoded from a u16 (the wire) or, in a self-describing format, from any integer or a decimal
/// string: a JSON map keyed by UAV (`"slots": {"3": 1}`) read inside a flattened record hands
/// its keys over as strings. 0 and ids past 65535 are refused either way.
impl<'de> Deserialize<'de> for UavId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = UavId;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a UAV id (1..=65535)")
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<UavId, E> {
                UavId::new(v).map_err(E::custom)
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<UavId, E> {
                UavId::new(u64::try_from(v).unwrap_or(0))
                    .map_err(|_| E::custom(format!("UAV id {v} is invalid: ids are 1..=65535")))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<UavId, E> {
                v.parse().map_err(E::custom)
            }
        }
        if d.is_human_readable() {
            d.deserialize_any(V)
        } else {
            d.deserialize_u16(V)
        }
    }
}

/// An id outside 1..=65535.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("UAV id {0} is invalid: ids are 1..=65535")]
pub struct InvalidUavId(pub u64);

impl UavId {
    /// A UAV id from a 1-based number.
    pub fn new(id: u64) -> Result<Self, InvalidUavId> {
        if id == 0 || id > u16::MAX as u64 {
            return Err(InvalidUavId(id));
        }
        Ok(Self(id as u16))
    }

    /// An id from a literal in code (tests, constants); panics on 0, so never use it on input.
    #[track_caller]
    pub const fn lit(id: u16) -> Self {
        assert!(id != 0, "UAV ids start at 1");
        Self(id)
    }

    /// The 1-based number.
    #[inline]
    pub fn get(self) -> u16 {
        self.0
    }

    /// The 0-based index into per-UAV tables.
    #[inline]
    pub fn index(self) -> usize {
        self.0 as usize - 1
    }

    /// The id of the UAV at a 0-based index (`index` < 65535).
    #[inline]
    pub fn from_index(index: usize) -> Self {
        Self((index + 1).min(u16::MAX as usize) as u16)
    }

    /// Ids 1..=n, ascending.
    pub fn all(n: usize) -> impl DoubleEndedIterator<Item = UavId> + Clone {
        (1..=n.min(u16::MAX as usize) as u16).map(Self)
    }

    /// Whether this id names a UAV of a mission of `n` UAVs.
    #[inline]
    pub fn in_mission(self, n: usize) -> bool {
        (self.0 as usize) <= n
    }

    /// The index into a per-UAV table of a mission of `n` UAVs, or None when the id lies outside
    /// it (an id read from the wire or a log is checked here, never indexed blindly).
    #[inline]
    pub fn index_in(self, n: usize) -> Option<usize> {
        self.in_mission(n).then(|| self.index())
    }
}

impl TryFrom<u16> for UavId {
    type Error = InvalidUavId;
    fn try_from(v: u16) -> Result<Self, Self::Error> {
        Self::new(v as u64)
    }
}

impl From<UavId> for u16 {
    #[inline]
    fn from(v: UavId) -> u16 {
        v.0
    }
}

impl std::str::FromStr for UavId {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let n: u64 = s.trim().parse().map_err(|_| format!("UAV id {s:?} is not a number"))?;
        Self::new(n).map_err(|e| e.to_string())
    }
}

impl fmt::Display for UavId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// A small map keyed by UAV, in ascending id order: a vector searched by halving. Made for
/// what a UAV keys by its radio neighbours or the senders it heard, a handful of entries walked
/// in order every tick, without a tree map's node hops.
#[derive(Clone, Debug)]
pub struct ByUav<T>(Vec<(UavId, T)>);

impl<T> Default for ByUav<T> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<T> ByUav<T> {
    fn find(&self, j: UavId) -> Result<usize, usize> {
        self.0.binary_search_by_key(&j, |(k, _)| *k)
    }

    /// `j`'s entry.
    pub fn get(&self, j: UavId) -> Option<&T> {
        self.find(j).ok().map(|i| &self.0[i].1)
    }

    /// `j`'s entry, to change.
    pub fn get_mut(&mut self, j: UavId) -> Option<&mut T> {
        self.find(j).ok().map(|i| &mut self.0[i].1)
    }

    /// Whether `j` has an entry.
    pub fn contains(&self, j: UavId) -> bool {
        self.find(j).is_ok()
    }

    /// Sets `j`'s entry (replacing the one it had).
    pub fn insert(&mut self, j: UavId, value: T) {
        match self.find(j) {
            Ok(i) => self.0[i].1 = value,
            Err(i) => self.0.insert(i, (j, value)),
        }
    }

    /// Removes `j`'s entry.
    pub fn remove(&mut self, j: UavId) -> Option<T> {
        self.find(j).ok().map(|i| self.0.remove(i).1)
    }

    /// Keeps the entries `keep` accepts.
    pub fn retain(&mut self, mut keep: impl FnMut(UavId, &mut T) -> bool) {
        self.0.retain_mut(|(j, v)| keep(*j, v));
    }

    /// The UAVs with an entry, ascending.
    pub fn keys(&self) -> impl Iterator<Item = UavId> + '_ {
        self.0.iter().map(|(j, _)| *j)
    }

    /// The entries in ascending UAV order, to change.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (UavId, &mut T)> {
        self.0.iter_mut().map(|(j, v)| (*j, v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_is_not_a_uav_id() {
        assert_eq!(UavId::new(0), Err(InvalidUavId(0)));
        assert_eq!(UavId::new(3).map(|u| u.index()), Ok(2));
        assert_eq!(UavId::from_index(2).get(), 3);
        assert_eq!(UavId::new(7).map(|u| u.index_in(6)), Ok(None));
        assert_eq!(UavId::all(3).map(UavId::get).collect::<Vec<_>>(), vec![1, 2, 3]);
    }

    #[test]
    fn zero_is_refused_when_decoded() {
        assert!(serde_json::from_str::<UavId>("0").is_err());
        assert_eq!(serde_json::from_str::<UavId>("4").map(UavId::get).ok(), Some(4));
        assert!(serde_json::from_str::<UavId>("70000").is_err());
        assert!(serde_json::from_str::<UavId>("-1").is_err());
        assert_eq!(serde_json::from_str::<UavId>("\"5\"").map(UavId::get).ok(), Some(5));
        assert!(serde_json::from_str::<UavId>("\"0\"").is_err());
        assert!(serde_json::from_str::<UavId>("2.5").is_err());
        let m: std::collections::BTreeMap<UavId, u16> = serde_json::from_str(r#"{"3": 1}"#).expect("keys");
        assert_eq!(m[&UavId::lit(3)], 1);
        let wire = postcard::to_allocvec(&UavId::lit(300)).expect("encode");
        assert_eq!(postcard::from_bytes::<UavId>(&wire).map(UavId::get).ok(), Some(300));
        assert!(postcard::from_bytes::<UavId>(&postcard::to_allocvec(&0u16).expect("encode")).is_err());
    }

    #[test]
    fn a_map_by_uav_keeps_ascending_ids_and_one_entry_each() {
        let mut m = ByUav::default();
        for (i, v) in [(5, 'a'), (2, 'b'), (9, 'c'), (2, 'd')] {
            m.insert(UavId::lit(i), v);
        }
        assert_eq!(m.keys().map(UavId::get).collect::<Vec<_>>(), vec![2, 5, 9]);
        assert_eq!(m.get(UavId::lit(2)), Some(&'d'));
        assert_eq!(m.remove(UavId::lit(5)), Some('a'));
        assert!(!m.contains(UavId::lit(5)) && m.remove(UavId::lit(5)).is_none());
        m.retain(|j, _| j.get() != 9);
        assert_eq!(m.iter_mut().map(|(j, v)| (j.get(), *v)).collect::<Vec<_>>(), vec![(2, 'd')]);
    }
}
