//! PX4's flight modes as HEARTBEAT's `custom_mode` carries them (PX4's `px4_custom_mode.h`:
//! the main mode in bits 16-23, the sub mode in bits 24-31), and MAV_CMD_DO_SET_MODE's
//! parameters for them (param 2 the main mode, param 3 the sub mode).

/// A PX4 flight mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// MANUAL (main 1).
    Manual,
    /// ALTCTL (main 2).
    Altitude,
    /// POSCTL (main 3).
    Position,
    /// AUTO_LOITER (main 4, sub 3): hold.
    Hold,
    /// AUTO_RTL (main 4, sub 5).
    Return,
    /// AUTO_LAND (main 4, sub 6).
    Land,
    /// OFFBOARD (main 6).
    Offboard,
    /// Any other (main, sub).
    Other(u8, u8),
}

impl Mode {
    /// (main, sub) of PX4's encoding.
    pub fn main_sub(self) -> (u8, u8) {
        match self {
            Mode::Manual => (1, 0),
            Mode::Altitude => (2, 0),
            Mode::Position => (3, 0),
            Mode::Hold => (4, 3),
            Mode::Return => (4, 5),
            Mode::Land => (4, 6),
            Mode::Offboard => (6, 0),
            Mode::Other(m, s) => (m, s),
        }
    }

    /// The mode of a (main, sub) pair (a main mode other than AUTO ignores the sub mode).
    pub fn from_main_sub(main: u8, sub: u8) -> Mode {
        match (main, sub) {
            (1, _) => Mode::Manual,
            (2, _) => Mode::Altitude,
            (3, _) => Mode::Position,
            (4, 3) => Mode::Hold,
            (4, 5) => Mode::Return,
            (4, 6) => Mode::Land,
            (6, _) => Mode::Offboard,
            (m, s) => Mode::Other(m, s),
        }
    }

    /// HEARTBEAT's `custom_mode`.
    pub fn custom_mode(self) -> u32 {
        let (main, sub) = self.main_sub();
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    /// The mode of a HEARTBEAT's `custom_mode`.
    pub fn from_custom_mode(c: u32) -> Mode {
        Mode::from_main_sub(((c >> 16) & 0xff) as u8, ((c >> 24) & 0xff) as u8)
    }

    /// PX4's name of it.
    pub fn name(self) -> String {
        match self {
            Mode::Manual => "MANUAL".into(),
            Mode::Altitude => "ALTCTL".into(),
            Mode::Position => "POSCTL".into(),
            Mode::Hold => "AUTO_LOITER".into(),
            Mode::Return => "AUTO_RTL".into(),
            Mode::Land => "AUTO_LAND".into(),
            Mode::Offboard => "OFFBOARD".into(),
            Mode::Other(m, s) => format!("main {m} sub {s}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_modes_are_px4_s() {
        // px4_custom_mode.h: OFFBOARD = main 6, AUTO_LOITER = main 4 sub 3.
        assert_eq!(Mode::Offboard.custom_mode(), 6 << 16);
        assert_eq!(Mode::Hold.custom_mode(), (4 << 16) | (3 << 24));
        assert_eq!(Mode::Land.custom_mode(), (4 << 16) | (6 << 24));
        for m in [Mode::Manual, Mode::Altitude, Mode::Position, Mode::Hold, Mode::Return, Mode::Land, Mode::Offboard] {
            assert_eq!(Mode::from_custom_mode(m.custom_mode()), m);
        }
        assert_eq!(Mode::from_custom_mode((4 << 16) | (2 << 24)), Mode::Other(4, 2));
    }
}
