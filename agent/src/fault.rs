//! Online estimate of this UAV's actuator loss of effectiveness Omega (paper section 3.2).
//!
//! The plant applies `(1 - Omega) u + d` with `d = kappa_i theta_i(t)`. The UAV knows the
//! command it held over the last step, the base functions theta_i, and measures the change of
//! its own velocity. Per axis the measured acceleration is linear in the unknowns
//! `beta = 1 - Omega` and the rows of kappa_i:
//!
//! ```text
//! a_x = beta u_x + kappa_x . theta      a_y = beta u_y + kappa_y . theta
//! ```
//!
//! so a Kalman filter over the parameters (a random walk of small variance per second, which
//! lets it follow a fault that appears mid-flight, instead of exponential forgetting, whose
//! covariance winds up along directions the command does not excite and then loses precision)
//! identifies beta jointly with the disturbance, independently of the formation controller's
//! own estimates. An estimate outside [0, 1] is physically impossible and never changes the
//! case. theta is taken at the middle of the step, which makes
//! the regression exact to O(dt^2) for a zero-order-held command. The three cases of the
//! paper follow from Omega-hat = 1 - beta-hat and the mission's threshold; a case only counts
//! once it held for `confirm` seconds, after a warm-up of `warmup` seconds.

use nalgebra::{DMatrix, DVector};

/// The paper's three cases.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Health {
    /// Omega = 0 (within tolerance).
    Nominal,
    /// 0 < Omega <= Omega-hat: keep flying with degraded performance.
    Degraded,
    /// Omega > Omega-hat: leave the mission and land.
    Failed,
}

/// The estimator.
#[derive(Clone, Debug)]
pub struct OmegaEstimator {
    m: usize,
    theta: DVector<f64>,
    p: DMatrix<f64>,
    drift_per_s: f64,
    elapsed: f64,
    threshold: f64,
    health: Health,
    candidate: Health,
    candidate_since: f64,
    phi: DVector<f64>,
    measurement: f64,
}

/// Omega-hat below this counts as no fault.
pub const NOMINAL_TOLERANCE: f64 = 0.05;
const WARMUP: f64 = 1.0;
const CONFIRM: f64 = 0.5;
/// Variance per second of the parameters' random walk.
const DRIFT: f64 = 0.01;
/// Measurement variance of one acceleration sample, (m/s^2)^2.
const MEASUREMENT: f64 = 1e-4;

impl OmegaEstimator {
    /// An estimator for `m` wind base functions and threshold Omega-hat.
    pub fn new(m: usize, threshold: f64) -> Self {
        let k = 1 + 2 * m;
        let mut theta = DVector::zeros(k);
        theta[0] = 1.0;
        Self {
            m,
            theta,
            p: DMatrix::identity(k, k) * 10.0,
            drift_per_s: DRIFT,
            elapsed: 0.0,
            threshold,
            health: Health::Nominal,
            candidate: Health::Nominal,
            candidate_since: 0.0,
            phi: DVector::zeros(k),
            measurement: MEASUREMENT,
        }
    }

    /// Sets the measurement variance for velocity estimates of noise `sigma` (m/s) taken every
    /// `dt` s: an acceleration from two of them has variance `2 sigma^2 / dt^2`.
    pub fn with_velocity_noise(mut self, sigma: f64, dt: f64) -> Self {
        self.measurement = MEASUREMENT.max(2.0 * sigma * sigma / (dt * dt));
        self
    }

    /// Current Omega-hat.
    pub fn omega(&self) -> f64 {
        1.0 - self.theta[0]
    }

    /// The identified disturbance `kappa_i theta` at regressor values `theta`, once warmed up.
    pub fn disturbance(&self, theta: &[f64]) -> Option<[f64; 2]> {
        if self.elapsed < WARMUP || theta.len() != self.m {
            return None;
        }
        let row = |axis: usize| (0..self.m).map(|j| self.theta[1 + axis * self.m + j] * theta[j]).sum::<f64>();
        Some([row(0), row(1)])
    }

    /// Current case.
    pub fn health(&self) -> Health {
        self.health
    }

    fn update(&mut self, y: f64) {
        let px = &self.p * &self.phi;
        let denom = self.measurement + self.phi.dot(&px);
        if !(denom.is_finite() && denom > 0.0) {
            return;
        }
        let gain = &px / denom;
        let err = y - self.phi.dot(&self.theta);
        self.theta += &gain * err;
        self.p -= &gain * px.transpose();
        // Keep P symmetric against round-off.
        self.p = (&self.p + self.p.transpose()) * 0.5;
    }

    /// Feeds one step: the command `u` held over `dt`, the measured acceleration `a` and theta
    /// at the middle of the step. Returns the new case when it changed.
    pub fn observe(&mut self, dt: f64, u: [f64; 2], a: [f64; 2], theta_mid: &[f64]) -> Option<Health> {
        if theta_mid.len() != self.m || dt.is_nan() || dt <= 0.0 || a.iter().any(|x| !x.is_finite()) {
            return None;
        }
        for i in 0..self.p.nrows() {
            self.p[(i, i)] += self.drift_per_s * dt;
        }
        for axis in 0..2 {
            self.phi.fill(0.0);
            self.phi[0] = u[axis];
            for (j, th) in theta_mid.iter().enumerate() {
                self.phi[1 + axis * self.m + j] = *th;
            }
            self.update(a[axis]);
        }
        self.elapsed += dt;
        if self.elapsed < WARMUP {
            return None;
        }
        let omega = self.omega();
        if !(0.0..=1.0).contains(&omega) {
            return None;
        }
        let now = if omega > self.threshold {
            Health::Failed
        } else if omega > NOMINAL_TOLERANCE {
            Health::Degraded
        } else {
            Health::Nominal
        };
        if now != self.candidate {
            self.candidate = now;
            self.candidate_since = self.elapsed;
        }
        if self.candidate != self.health && self.elapsed - self.candidate_since >= CONFIRM {
            self.health = self.candidate;
            return Some(self.health);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fly(omega: f64, seconds: f64) -> (OmegaEstimator, Vec<Health>) {
        let dt = 0.001;
        let mut est = OmegaEstimator::new(2, 0.5);
        let mut changes = Vec::new();
        let mut v = [0.0f64; 2];
        let steps = (seconds / dt) as usize;
        for k in 0..steps {
            let t = k as f64 * dt;
            // A command with some life in it, and the fire6 disturbance of UAV 1.
            let u = [3.0 * (0.7 * t).sin() - 0.5 * v[0], 2.0 * (0.3 * t).cos() - 0.5 * v[1]];
            let tm = t + dt / 2.0;
            let th = [(2.0 * tm).sin(), tm * (2.0 * tm).cos()];
            let d = [-8.0 * th[0], -0.1 * th[1]];
            let a = [(1.0 - omega) * u[0] + d[0], (1.0 - omega) * u[1] + d[1]];
            v = [v[0] + a[0] * dt, v[1] + a[1] * dt];
            if let Some(h) = est.observe(dt, u, a, &th) {
                changes.push(h);
            }
        }
        (est, changes)
    }

    #[test]
    fn a_healthy_uav_stays_nominal() {
        let (est, changes) = fly(0.0, 10.0);
        assert!(est.omega().abs() < 0.01, "{}", est.omega());
        assert!(changes.is_empty(), "{changes:?}");
    }

    #[test]
    fn a_loss_below_the_threshold_is_degraded() {
        let (est, changes) = fly(0.3, 10.0);
        assert!((est.omega() - 0.3).abs() < 0.01, "{}", est.omega());
        assert_eq!(changes, vec![Health::Degraded]);
    }

    #[test]
    fn a_loss_above_the_threshold_is_a_failure() {
        let (est, changes) = fly(0.9, 10.0);
        assert!((est.omega() - 0.9).abs() < 0.01, "{}", est.omega());
        assert_eq!(changes.last(), Some(&Health::Failed));
    }
}
