//! Validated identifiers.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A UAV's id: 1-based, as in the paper and the scenario files. Id 0 is reserved for the target
/// in `trajectory.csv` and never names a UAV.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "u16", into = "u16")]
pub struct UavId(u16);

/// An id outside 1..=65535.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("UAV id {0} is invalid: ids start at 1")]
pub struct InvalidUavId(pub u64);

impl UavId {
    /// A UAV id from a 1-based number.
    pub fn new(id: u64) -> Result<Self, InvalidUavId> {
        if id == 0 || id > u16::MAX as u64 {
            return Err(InvalidUavId(id));
        }
        Ok(Self(id as u16))
    }

    /// The 1-based number.
    pub fn get(self) -> u16 {
        self.0
    }

    /// The 0-based index into per-UAV tables.
    pub fn index(self) -> usize {
        self.0 as usize - 1
    }

    /// The id of the UAV at a 0-based index.
    pub fn from_index(index: usize) -> Self {
        Self((index + 1) as u16)
    }
}

impl TryFrom<u16> for UavId {
    type Error = InvalidUavId;
    fn try_from(v: u16) -> Result<Self, Self::Error> {
        Self::new(v as u64)
    }
}

impl From<UavId> for u16 {
    fn from(v: UavId) -> u16 {
        v.0
    }
}

impl fmt::Display for UavId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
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
    }
}
