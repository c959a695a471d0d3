//! Identification of the inputs that drive a UAV and its target from measured accelerations,
//! for the robust sampled-data protocol (`docs/CONTROL.md`).
//!
//! The paper's protocol 7 estimates the target's input kappa_0 and its own disturbance kappa_i
//! by gradient laws driven by the consensus error xi_i. At longer control periods that loop
//! (estimator, sampled controller, plant) loses stability however it is scaled. Here the same
//! matrices are identified outside the loop, from what a UAV measures directly: the
//! acceleration of the target between two fixes it holds (own sensor or relayed, each stamped
//! with its tick) is `kappa_0 theta_0(t_mid)`; its own acceleration residual is handled by the
//! actuator-health filter ([`crate::health`]). A Kalman filter over the rows of kappa_0 with a
//! small random walk follows a slowly changing input.

use nalgebra::{DMatrix, DVector};

/// Variance per second of the parameters' random walk.
const DRIFT: f64 = 1e-4;
/// Measurement variance of one acceleration sample, (m/s^2)^2.
const MEASUREMENT: f64 = 1e-4;

/// A Kalman filter for `a = kappa theta`, with `a` and the rows of `kappa` 2-dimensional (x, y)
/// sharing one regressor, so one covariance serves both rows.
#[derive(Clone, Debug)]
pub struct Regression {
    rows: [DVector<f64>; 2],
    p: DMatrix<f64>,
    updates: u64,
}

impl Regression {
    /// A filter for `m` base functions, starting at zero with a wide prior.
    pub fn new(m: usize) -> Self {
        Self { rows: [DVector::zeros(m), DVector::zeros(m)], p: DMatrix::identity(m, m) * 100.0, updates: 0 }
    }

    /// Feeds one measured acceleration `a` over an interval of `h` seconds with the regressor
    /// `theta` taken at its middle.
    pub fn observe(&mut self, h: f64, a: [f64; 2], theta: &[f64]) {
        let m = self.rows[0].len();
        if m == 0 || theta.len() != m || h.is_nan() || h <= 0.0 || a.iter().chain(theta).any(|x| !x.is_finite()) {
            return;
        }
        for i in 0..m {
            self.p[(i, i)] += DRIFT * h;
        }
        let phi = DVector::from_column_slice(theta);
        let pphi = &self.p * &phi;
        let denom = MEASUREMENT + phi.dot(&pphi);
        if !(denom.is_finite() && denom > 0.0) {
            return;
        }
        let gain = &pphi / denom;
        for (axis, row) in self.rows.iter_mut().enumerate() {
            let err = a[axis] - phi.dot(row);
            *row += &gain * err;
        }
        self.p -= &gain * pphi.transpose();
        self.p = (&self.p + self.p.transpose()) * 0.5;
        self.updates += 1;
    }

    /// `kappa theta` with the current estimate.
    pub fn predict(&self, theta: &[f64]) -> [f64; 2] {
        let dot = |r: &DVector<f64>| r.iter().zip(theta).map(|(k, t)| k * t).sum::<f64>();
        [dot(&self.rows[0]), dot(&self.rows[1])]
    }

    /// Measurements taken so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }
}

/// The target's input, identified from the target fixes a UAV holds.
#[derive(Clone, Debug)]
pub struct TargetInput {
    filter: Regression,
    last: Option<(u64, [f64; 4])>,
    theta: Vec<f64>,
}

impl TargetInput {
    /// An estimator for `m` target base functions.
    pub fn new(m: usize) -> Self {
        Self { filter: Regression::new(m), last: None, theta: vec![0.0; m] }
    }

    /// Feeds the freshest target fix (its tick and state) at control period `dt`; `eval`
    /// writes theta_0 at a time into its buffer.
    pub fn observe(&mut self, fix: (u64, [f64; 4]), dt: f64, eval: impl Fn(f64, &mut Vec<f64>)) {
        if let Some((k0, x0)) = self.last {
            if fix.0 <= k0 {
                return;
            }
            let h = (fix.0 - k0) as f64 * dt;
            let a = [(fix.1[1] - x0[1]) / h, (fix.1[3] - x0[3]) / h];
            eval((k0 + fix.0) as f64 * dt / 2.0, &mut self.theta);
            self.filter.observe(h, a, &self.theta);
        }
        self.last = Some(fix);
    }

    /// The estimated target input at regressor values `theta0`.
    pub fn input(&self, theta0: &[f64]) -> [f64; 2] {
        self.filter.predict(theta0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fires_input_is_identified_from_its_fixes() {
        // fire6's target: a = [-2a sin t - a t cos t, 2b cos t - b t sin t], a = 0.1, b = 0.2,
        // sampled every 10 ms from exact velocities.
        let (a, b) = (0.1, 0.2);
        let v = |t: f64| {
            // d/dt (a t cos t, b t sin t)
            [a * (t.cos() - t * t.sin()), b * (t.sin() + t * t.cos())]
        };
        let theta = |t: f64, out: &mut Vec<f64>| {
            out.clear();
            out.extend_from_slice(&[t.sin(), t * t.cos(), t.cos(), t * t.sin()]);
        };
        let dt = 0.01;
        let mut est = TargetInput::new(4);
        for k in 0..3000u64 {
            let t = k as f64 * dt;
            let vt = v(t);
            est.observe((k, [0.0, vt[0], 0.0, vt[1]]), dt, theta);
        }
        let t = 30.0;
        let mut th = Vec::new();
        theta(t, &mut th);
        let want = [-2.0 * a * t.sin() - a * t * t.cos(), 2.0 * b * t.cos() - b * t * t.sin()];
        let got = est.input(&th);
        assert!((got[0] - want[0]).abs() < 0.02 && (got[1] - want[1]).abs() < 0.02, "{got:?} vs {want:?}");
    }

    #[test]
    fn nothing_is_learnt_from_a_fix_that_is_not_newer() {
        let mut est = TargetInput::new(1);
        let th = |_: f64, out: &mut Vec<f64>| {
            out.clear();
            out.push(1.0);
        };
        est.observe((5, [0.0; 4]), 0.01, th);
        est.observe((5, [0.0, 1.0, 0.0, 0.0]), 0.01, th);
        est.observe((4, [0.0, 1.0, 0.0, 0.0]), 0.01, th);
        assert_eq!(est.filter.updates(), 0);
    }
}
