//! The circular formation reference (eq. 6, and eq. 31 after a reassignment).
//!
//! Slot s (1-based) of n slots has phase `2 (s-1) pi / n`; the reference offset from the target
//! is `f = [R sin(wt+phi), wR cos(wt+phi), R cos(wt+phi), -wR sin(wt+phi)]`, and the feed-forward
//! `gamma = B~ f' - B~ A f` (Theorem 1) is its acceleration, which makes eq. 19 hold.

use nalgebra::{Vector2, Vector4};

/// A 1-based formation slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
pub struct SlotIndex(u16);

impl SlotIndex {
    /// Slot `s` (1-based); None for 0.
    pub fn new(s: u16) -> Option<Self> {
        (s > 0).then_some(Self(s))
    }
    /// The 1-based number.
    pub fn get(self) -> u16 {
        self.0
    }
}

/// The circle every slot lies on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Circle {
    /// Radius R, m.
    pub radius: f64,
    /// Angular velocity w, rad/s.
    pub omega: f64,
}

impl Circle {
    /// Phase of slot s of n.
    pub fn phase(slot: SlotIndex, n: usize) -> f64 {
        2.0 * (slot.get() as f64 - 1.0) * std::f64::consts::PI / n.max(1) as f64
    }

    /// The sine and cosine of slot s's angle on the circle at t: what [`Self::offset`],
    /// [`Self::offset_rate`] and [`Self::feedforward`] are made of (one `sin_cos` for all
    /// three at one instant; the `_at` forms take it).
    pub fn angle(&self, t: f64, slot: SlotIndex, n: usize) -> (f64, f64) {
        (self.omega * t + Self::phase(slot, n)).sin_cos()
    }

    /// f(t) for slot s of n.
    pub fn offset(&self, t: f64, slot: SlotIndex, n: usize) -> Vector4<f64> {
        self.offset_at(self.angle(t, slot, n))
    }

    /// f at the angle [`Self::angle`] gave.
    pub fn offset_at(&self, (s, c): (f64, f64)) -> Vector4<f64> {
        let (r, w) = (self.radius, self.omega);
        Vector4::new(r * s, w * r * c, r * c, -w * r * s)
    }

    /// f'(t).
    pub fn offset_rate(&self, t: f64, slot: SlotIndex, n: usize) -> Vector4<f64> {
        self.offset_rate_at(self.angle(t, slot, n))
    }

    /// f' at the angle [`Self::angle`] gave.
    pub fn offset_rate_at(&self, (s, c): (f64, f64)) -> Vector4<f64> {
        let (r, w) = (self.radius, self.omega);
        Vector4::new(w * r * c, -w * w * r * s, -w * r * s, -w * w * r * c)
    }

    /// gamma(t) = B~ f' - B~ A f.
    pub fn feedforward(&self, t: f64, slot: SlotIndex, n: usize) -> Vector2<f64> {
        self.feedforward_at(self.angle(t, slot, n))
    }

    /// gamma at the angle [`Self::angle`] gave.
    pub fn feedforward_at(&self, sc: (f64, f64)) -> Vector2<f64> {
        let fd = self.offset_rate_at(sc);
        let af = a_times(&self.offset_at(sc));
        Vector2::new(fd[1] - af[1], fd[3] - af[3])
    }

    /// The slot's target point T_j (eq. 32) for a target at `p0`.
    pub fn slot_point(&self, t: f64, slot: SlotIndex, n: usize, p0: [f64; 2]) -> [f64; 2] {
        let f = self.offset(t, slot, n);
        [p0[0] + f[0], p0[1] + f[2]]
    }
}

/// A x for the double integrator.
pub fn a_times(x: &Vector4<f64>) -> Vector4<f64> {
    Vector4::new(x[1], 0.0, x[3], 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slot(s: u16) -> SlotIndex {
        SlotIndex::new(s).expect("non-zero")
    }

    #[test]
    fn feedforward_satisfies_eq_19() {
        let c = Circle { radius: 10.0, omega: 0.1 };
        for &t in &[0.0, 1.7, 42.0, 99.9] {
            for s in 1..=6 {
                let f = c.offset(t, slot(s), 6);
                let g = c.feedforward(t, slot(s), 6);
                let bg = Vector4::new(0.0, g[0], 0.0, g[1]);
                let lhs = a_times(&f) - c.offset_rate(t, slot(s), 6) + bg;
                assert!(lhs.norm() < 1e-12, "t={t} s={s}: {lhs}");
            }
        }
    }

    #[test]
    fn offset_rate_is_the_derivative_of_the_offset() {
        let c = Circle { radius: 5.0, omega: 0.2 };
        let h = 1e-6;
        for &t in &[0.0, 3.0, 17.5] {
            let num = (c.offset(t + h, slot(2), 3) - c.offset(t - h, slot(2), 3)) / (2.0 * h);
            assert!((num - c.offset_rate(t, slot(2), 3)).norm() < 1e-7);
        }
    }

    #[test]
    fn slots_are_evenly_spaced_on_the_circle() {
        let c = Circle { radius: 10.0, omega: 0.1 };
        let f1 = c.offset(0.0, slot(1), 6);
        assert!((f1 - Vector4::new(0.0, 1.0, 10.0, 0.0)).norm() < 1e-12);
        let f4 = c.offset(0.0, slot(4), 6);
        assert!((f4[0]).abs() < 1e-9 && (f4[2] + 10.0).abs() < 1e-9, "slot 4 of 6 is opposite slot 1");
        let line = c.offset(3.0, slot(2), 2) + c.offset(3.0, slot(1), 2);
        assert!(line.norm() < 1e-9, "two slots are opposite points");
        assert_eq!(SlotIndex::new(0), None);
    }
}
