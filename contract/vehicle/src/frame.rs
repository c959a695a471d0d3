//! The mission's plane against MAVLink's local NED frame.
//!
//! The missions fly an x-y plane with x east and y north (east-north-up, ENU). MAVLink's
//! `LOCAL_NED` has x north, y east, z down. So a plane point (east, north) at altitude h is NED
//! (north, east, -h): the two horizontal axes swap, and the vertical flips. A vehicle's local
//! origin is where its estimator started, which need not be the mission's origin: `origin` is
//! that point in mission coordinates (east, north).

/// A position or vector of the mission plane as NED (x north, y east); `z` is given.
pub fn plane_to_ned(v: [f64; 2], z: f64) -> [f64; 3] {
    [v[1], v[0], z]
}

/// A NED horizontal vector as the mission plane's (x east, y north).
pub fn ned_to_plane(v: [f64; 3]) -> [f64; 2] {
    [v[1], v[0]]
}

/// A vehicle's local NED position as a mission-plane position, its local origin at `origin`.
pub fn ned_position_to_plane(p: [f64; 3], origin: [f64; 2]) -> [f64; 2] {
    let v = ned_to_plane(p);
    [v[0] + origin[0], v[1] + origin[1]]
}

/// A mission-plane position as a vehicle's local NED position, its local origin at `origin`.
pub fn plane_position_to_ned(p: [f64; 2], origin: [f64; 2], z: f64) -> [f64; 3] {
    plane_to_ned([p[0] - origin[0], p[1] - origin[1]], z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn east_is_ned_y_and_north_is_ned_x() {
        // 3 m east, 4 m north of the origin, at 10 m altitude.
        assert_eq!(plane_to_ned([3.0, 4.0], -10.0), [4.0, 3.0, -10.0]);
        assert_eq!(ned_to_plane([4.0, 3.0, -10.0]), [3.0, 4.0]);
        // A vehicle whose local origin is at (100, -50) in the mission.
        assert_eq!(ned_position_to_plane([4.0, 3.0, -10.0], [100.0, -50.0]), [103.0, -46.0]);
        assert_eq!(plane_position_to_ned([103.0, -46.0], [100.0, -50.0], -10.0), [4.0, 3.0, -10.0]);
    }

    proptest::proptest! {
        #[test]
        fn the_conversions_are_inverse(e in -1e4..1e4f64, n in -1e4..1e4f64, oe in -1e3..1e3f64, on in -1e3..1e3f64) {
            let back = ned_position_to_plane(plane_position_to_ned([e, n], [oe, on], -5.0), [oe, on]);
            proptest::prop_assert!((back[0] - e).abs() < 1e-9 && (back[1] - n).abs() < 1e-9);
            proptest::prop_assert_eq!(ned_to_plane(plane_to_ned([e, n], 0.0)), [e, n]);
        }
    }
}
