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
//! once it held for `confirm` seconds, after a warm-up of `warmup` seconds. Failed (the UAV
//! leaves) also needs Omega-hat minus three standard deviations of the filter above the
//! threshold: measured on ring64-realistic, a UAV holding its slot commands almost nothing,
//! its filter only random-walks, and its estimate crossed 0.5 after 13 s of noisy station
//! keeping, so a healthy UAV left.

use nalgebra::{DMatrix, DVector};

pub use uav_contract::records::Health;

/// The estimator.
#[derive(Clone, Debug)]
pub struct OmegaEstimator {
    m: usize,
    theta: DVector<f64>,
    p: DMatrix<f64>,
    drift_per_s: f64,
    /// Random-walk variance per second of the kappa parameters (beta's is `drift_per_s`).
    kappa_drift_per_s: f64,
    elapsed: f64,
    threshold: f64,
    health: Health,
    candidate: Health,
    candidate_since: f64,
    phi: DVector<f64>,
    /// Scratch of [`Self::update`]: `P phi` and the Kalman gain.
    px: DVector<f64>,
    gain: DVector<f64>,
    measurement: f64,
    /// Steps summed into one observation (1: every step is one).
    window: usize,
    /// The running window: steps in it, and the sums of a dt, u dt and theta dt over them.
    summed: usize,
    sum_dv: [f64; 2],
    sum_u: [f64; 2],
    sum_theta: Vec<f64>,
    sum_dt: f64,
}

/// Omega-hat below this counts as no fault.
pub const NOMINAL_TOLERANCE: f64 = 0.05;
const WARMUP: f64 = 1.0;
const CONFIRM: f64 = 0.5;
/// Failed counts when Omega-hat minus this many standard deviations is past the threshold.
pub const CONFIDENCE_SIGMAS: f64 = 3.0;
/// Variance per second of the parameters' random walk.
const DRIFT: f64 = 0.01;
/// Measurement variance of one acceleration sample, (m/s^2)^2.
const MEASUREMENT: f64 = 1e-4;
/// With noisy velocity estimates the kappa parameters' random walk is this much slower.
const NOISY_KAPPA_DRIFT: f64 = 0.001;
/// With noisy velocity estimates, observations sum the steps of this long a window, s.
const NOISY_WINDOW_S: f64 = 0.1;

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
            kappa_drift_per_s: DRIFT,
            elapsed: 0.0,
            threshold,
            health: Health::Nominal,
            candidate: Health::Nominal,
            candidate_since: 0.0,
            phi: DVector::zeros(k),
            px: DVector::zeros(k),
            gain: DVector::zeros(k),
            measurement: MEASUREMENT,
            window: 1,
            summed: 0,
            sum_dv: [0.0; 2],
            sum_u: [0.0; 2],
            sum_theta: vec![0.0; m],
            sum_dt: 0.0,
        }
    }

    /// Adapts the filter to velocity estimates of noise `sigma` (m/s) taken every `dt` s.
    ///
    /// An acceleration differenced from two of them has variance `2 sigma^2 / dt^2`: at 10 ms
    /// and 0.05 m/s that is 7 m/s^2, against a disturbance of 8 m/s^2. Worse, in closed loop the
    /// command of a step was formed from the very velocity sample whose noise enters that
    /// step's difference, so the regression is biased, not only noisy (the identified wind and
    /// with it the formation drifted off by metres). With noise, observations therefore sum
    /// the steps of a window of 0.1 s (`NOISY_WINDOW_S`): the velocity change over the window
    /// telescopes to `v_end - v_start`, whose noise is that of two samples spread over the
    /// whole window, and only the window's first command shares noise with it (variance and
    /// bias both shrink with the window's length). The regression stays exact: the summed
    /// command and base functions are what acted over the window.
    pub fn with_velocity_noise(mut self, sigma: f64, dt: f64) -> Self {
        if sigma > 0.0 && dt > 0.0 {
            self.window = ((NOISY_WINDOW_S / dt).round() as usize).max(1);
            let span = self.window as f64 * dt;
            self.measurement = MEASUREMENT.max(2.0 * sigma * sigma / (span * span));
            self.kappa_drift_per_s = DRIFT * NOISY_KAPPA_DRIFT;
        }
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

    /// One Kalman measurement update, in place: the scratch vectors are the estimator's, so a
    /// step allocates nothing. The arithmetic is the textbook form's, operation for operation:
    /// `px = P phi`, `gain = px / (r + phi' px)`, `theta += gain (y - phi' theta)`,
    /// `P -= gain px'`, then `P = (P + P') / 2`. It runs twice per UAV per tick, so it works on
    /// the matrices' column-major slices in nalgebra's own order of operations (`gemv` column
    /// by column, `dot` as [`nalgebra_dot`], `ger` column by column): the same bits as the
    /// `gemv`/`dot`/`axpy`/`ger` calls it replaces, without their generic dimension checks
    /// and views, which made this the in-process simulation's largest single cost.
    fn update(&mut self, y: f64) {
        // The missions' sizes get their own copy of the body, where `k` is a constant: the
        // loops unroll and lose their bounds checks, with the same operations in the same
        // order (so the same bits; the test below checks every size to m = 10).
        match self.phi.len() {
            1 => self.update_k(1, y),
            3 => self.update_k(3, y),
            5 => self.update_k(5, y),
            7 => self.update_k(7, y),
            9 => self.update_k(9, y),
            k => self.update_k(k, y),
        }
    }

    #[inline(always)]
    fn update_k(&mut self, k: usize, y: f64) {
        let (p, phi, px) = (self.p.as_mut_slice(), self.phi.as_slice(), self.px.as_mut_slice());
        let (p, phi, px) = (&mut p[..k * k], &phi[..k], &mut px[..k]);
        // px = P phi: nalgebra's gemv with beta = 0 sets px from column 0, then adds the
        // other columns in order (its `1 * P * x + 1 * y` is `P x + y` exactly).
        for i in 0..k {
            px[i] = p[i] * phi[0];
        }
        // A zero entry of phi (the other axis's half of it: `observe` fills one axis at a
        // time) only adds zero products, which change no sum but the sign of a zero; its
        // column is skipped. P and theta never hold -0 (they start at +0 or nonzero and a
        // sum is only -0 when both terms are), so they come out with the same bits.
        for j in 1..k {
            let (col, v) = (&p[j * k..(j + 1) * k], phi[j]);
            if v == 0.0 {
                continue;
            }
            for i in 0..k {
                px[i] += col[i] * v;
            }
        }
        let denom = self.measurement + nalgebra_dot(phi, px);
        if !(denom.is_finite() && denom > 0.0) {
            return;
        }
        let gain = &mut self.gain.as_mut_slice()[..k];
        for i in 0..k {
            gain[i] = px[i] / denom;
        }
        let err = y - nalgebra_dot(phi, &self.theta.as_slice()[..k]);
        for (t, g) in self.theta.as_mut_slice()[..k].iter_mut().zip(gain.iter()) {
            *t += err * g;
        }
        // P -= gain px' (nalgebra's ger adds (-px_j) gain to column j), kept symmetric against
        // round-off by averaging each entry with its mirror: in one pass over the upper
        // triangle, each pair's two ger entries formed and averaged where they are read.
        for j in 0..k {
            let vj = -px[j];
            p[j + j * k] += vj * gain[j];
            for i in 0..j {
                let upper = p[i + j * k] + vj * gain[i];
                let lower = p[j + i * k] + -px[i] * gain[j];
                let v = (upper + lower) * 0.5;
                p[i + j * k] = v;
                p[j + i * k] = v;
            }
        }
    }

    /// Adds a step to the running window; a full window is one observation of its averages.
    fn sum_window(&mut self, dt: f64, u: [f64; 2], a: [f64; 2], theta_mid: &[f64]) {
        self.summed += 1;
        self.sum_dt += dt;
        for axis in 0..2 {
            self.sum_dv[axis] += a[axis] * dt;
            self.sum_u[axis] += u[axis] * dt;
        }
        for (sum, th) in self.sum_theta.iter_mut().zip(theta_mid) {
            *sum += th * dt;
        }
        if self.summed < self.window {
            return;
        }
        let span = self.sum_dt;
        for axis in 0..2 {
            self.phi.as_mut_slice().fill(0.0);
            self.phi[0] = self.sum_u[axis] / span;
            for j in 0..self.m {
                self.phi[1 + axis * self.m + j] = self.sum_theta[j] / span;
            }
            self.update(self.sum_dv[axis] / span);
        }
        self.summed = 0;
        self.sum_dt = 0.0;
        self.sum_dv = [0.0; 2];
        self.sum_u = [0.0; 2];
        self.sum_theta.iter_mut().for_each(|x| *x = 0.0);
    }

    /// Feeds one step: the command `u` held over `dt`, the measured acceleration `a` and theta
    /// at the middle of the step. Returns the new case when it changed.
    pub fn observe(&mut self, dt: f64, u: [f64; 2], a: [f64; 2], theta_mid: &[f64]) -> Option<Health> {
        if theta_mid.len() != self.m || dt.is_nan() || dt <= 0.0 || a.iter().any(|x| !x.is_finite()) {
            return None;
        }
        let k = self.p.nrows();
        let p = self.p.as_mut_slice();
        p[0] += self.drift_per_s * dt;
        let kappa = self.kappa_drift_per_s * dt;
        for i in 1..k {
            p[i * k + i] += kappa;
        }
        if self.window == 1 {
            for axis in 0..2 {
                self.phi.as_mut_slice().fill(0.0);
                self.phi[0] = u[axis];
                for (j, th) in theta_mid.iter().enumerate() {
                    self.phi[1 + axis * self.m + j] = *th;
                }
                self.update(a[axis]);
            }
        } else {
            self.sum_window(dt, u, a, theta_mid);
        }
        self.elapsed += dt;
        if self.elapsed < WARMUP {
            return None;
        }
        let omega = self.omega();
        if !(0.0..=1.0).contains(&omega) {
            return None;
        }
        // Leaving the mission needs confidence: the estimate's lower bound must clear the
        // threshold. An unexcited filter (a UAV on station commands almost nothing) only
        // random-walks, and its estimate alone would sooner or later cross any threshold.
        let lower = omega - CONFIDENCE_SIGMAS * self.p[(0, 0)].max(0.0).sqrt();
        let now = if lower > self.threshold {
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

/// `a . b` summed exactly as nalgebra's `dot` of two column vectors sums it: eight running
/// sums over whole blocks of eight, folded pairwise into the result, then the remaining
/// entries one by one. [`OmegaEstimator::update`] uses it to stay bit-identical to the
/// nalgebra form it replaced (a test compares them on random vectors of every length to 20).
#[inline(always)]
fn nalgebra_dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let mut res = 0.0_f64;
    let mut acc = [0.0_f64; 8];
    let mut i = 0;
    while n - i >= 8 {
        for (l, s) in acc.iter_mut().enumerate() {
            *s += a[i + l] * b[i + l];
        }
        i += 8;
    }
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for k in i..n {
        res += a[k] * b[k];
    }
    res
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seeded values in [-2, 2), zeros and negative zeros among them.
    fn values(rng: &mut uav_contract::rng::SplitMix64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| match rng.next_u64() % 10 {
                0 => 0.0,
                1 => -0.0,
                _ => (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0,
            })
            .collect()
    }

    #[test]
    fn the_dot_sums_as_nalgebra_does_to_the_bit() {
        let mut rng = uav_contract::rng::SplitMix64(11);
        for n in 0..=20 {
            for _ in 0..200 {
                let (a, b) = (values(&mut rng, n), values(&mut rng, n));
                let want = DVector::from_vec(a.clone()).dot(&DVector::from_vec(b.clone()));
                assert_eq!(nalgebra_dot(&a, &b).to_bits(), want.to_bits(), "n = {n}");
            }
        }
    }

    #[test]
    fn the_update_is_the_nalgebra_update_to_the_bit() {
        // The form `update` replaced, kept here as its reference.
        fn reference(e: &mut OmegaEstimator, y: f64) {
            e.px.gemv(1.0, &e.p, &e.phi, 0.0);
            let denom = e.measurement + e.phi.dot(&e.px);
            if !(denom.is_finite() && denom > 0.0) {
                return;
            }
            e.gain.copy_from(&e.px);
            e.gain /= denom;
            let err = y - e.phi.dot(&e.theta);
            e.theta.axpy(err, &e.gain, 1.0);
            e.p.ger(-1.0, &e.gain, &e.px, 1.0);
            let k = e.p.nrows();
            for i in 0..k {
                for j in i + 1..k {
                    let v = (e.p[(i, j)] + e.p[(j, i)]) * 0.5;
                    e.p[(i, j)] = v;
                    e.p[(j, i)] = v;
                }
            }
        }
        // One update of `a` and one of its reference `b`, with the same phi and y.
        fn step_both(a: &mut OmegaEstimator, b: &mut OmegaEstimator, phi: &DVector<f64>, y: f64) {
            a.phi.copy_from(phi);
            b.phi.copy_from(phi);
            a.update(y);
            reference(b, y);
        }
        fn assert_same_bits(a: &OmegaEstimator, b: &OmegaEstimator, what: &str) {
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(a.p.as_slice()), bits(b.p.as_slice()), "P, {what}");
            assert_eq!(bits(a.theta.as_slice()), bits(b.theta.as_slice()), "theta, {what}");
        }
        let mut rng = uav_contract::rng::SplitMix64(12);
        for m in 0..=10 {
            let k = 1 + 2 * m;
            for _ in 0..50 {
                let mut a = OmegaEstimator::new(m, 0.5);
                let l = DMatrix::from_vec(k, k, values(&mut rng, k * k));
                a.p = &l * l.transpose() + DMatrix::identity(k, k);
                a.theta = DVector::from_vec(values(&mut rng, k));
                let mut b = a.clone();
                for step in 0..20 {
                    // Dense phi, and phi as `observe` fills it: one axis's half left zero.
                    let mut phi = DVector::from_vec(values(&mut rng, k));
                    if step % 2 == 1 {
                        let axis = step / 2 % 2;
                        for j in 0..m {
                            phi[1 + (1 - axis) * m + j] = 0.0;
                        }
                    }
                    step_both(&mut a, &mut b, &phi, values(&mut rng, 1)[0]);
                }
                assert_same_bits(&a, &b, &format!("m = {m}"));
            }
            // From the estimator's own start (P diagonal, its other entries +0, theta's kappa
            // part +0), with the zeros `observe` makes, a zero command of either sign among
            // them: where a skipped zero column would matter if it ever did.
            let mut a = OmegaEstimator::new(m, 0.5);
            let mut b = a.clone();
            for step in 0..40 {
                let axis = step % 2;
                let mut phi = DVector::zeros(k);
                phi[0] = match step % 5 {
                    0 => 0.0,
                    1 => -0.0,
                    _ => values(&mut rng, 1)[0],
                };
                for j in 0..m {
                    phi[1 + axis * m + j] = if step % 3 == 0 { 0.0 } else { values(&mut rng, 1)[0] };
                }
                step_both(&mut a, &mut b, &phi, values(&mut rng, 1)[0]);
                assert_same_bits(&a, &b, &format!("from the start, m = {m}, step {step}"));
            }
        }
    }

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

    #[test]
    fn a_weakly_excited_filter_does_not_call_a_degraded_uav_failed() {
        // A real loss of 0.45, under the threshold of 0.5, seen through a weak command (a UAV
        // holding its slot) and noisy estimates (0.05 m, 0.05 m/s at 20 ms, velocities summed
        // in windows) for 5 min: the bare estimate sits past 0.5 for longer than a case needs
        // to count (without the confidence bound this test fails for seeds 1-6); the case
        // must not become Failed.
        let (dt, sigma) = (0.02, 0.05);
        let mut est = OmegaEstimator::new(0, 0.5).with_velocity_noise(sigma, dt);
        let mut rng = uav_contract::rng::SplitMix64(2);
        let mut gauss = || {
            let u1 = ((rng.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
            let u2 = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        let (mut v, mut measured) = ([0.0f64; 2], [0.0f64; 2]);
        let (mut above, mut longest) = (0.0f64, 0.0f64);
        let mut pos = [0.0f64; 2];
        for k in 0..(300.0 / dt) as usize {
            let t = k as f64 * dt;
            // A slowly turning feed-forward and feedback of the noisy position (0.05 m): in
            // closed loop the noise biases the regression, and Omega-hat drifts upwards.
            let u = [
                0.2 * (0.05 * t).cos() - (pos[0] + sigma * gauss()),
                0.2 * (0.05 * t).sin() - (pos[1] + sigma * gauss()),
            ];
            v = [v[0] + 0.55 * u[0] * dt, v[1] + 0.55 * u[1] * dt];
            pos = [pos[0] + v[0] * dt, pos[1] + v[1] * dt];
            let now = [v[0] + sigma * gauss(), v[1] + sigma * gauss()];
            let a = [(now[0] - measured[0]) / dt, (now[1] - measured[1]) / dt];
            measured = now;
            est.observe(dt, u, a, &[]);
            above = if est.omega() > 0.5 { above + dt } else { 0.0 };
            longest = longest.max(above);
            assert_ne!(est.health(), Health::Failed, "Omega-hat {} at sigma {}", est.omega(), est.p[(0, 0)].sqrt());
        }
        // The test means something only if the bare estimate stayed past the threshold longer
        // than a case needs to count.
        assert!(longest > CONFIRM, "the estimate stayed above 0.5 for at most {longest} s");
    }

    /// Closed loop at 10 ms with velocity estimates of noise `sigma`: the command feeds back
    /// the noisy velocity, as a UAV's does. Returns the worst disturbance error over the last
    /// 10 s and the final Omega-hat.
    fn fly_noisy(est: OmegaEstimator, sigma: f64, seed: u64) -> (f64, f64) {
        let mut est = est;
        let dt = 0.01;
        let mut rng = uav_contract::rng::SplitMix64(seed);
        let mut gauss = || {
            let u1 = ((rng.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
            let u2 = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        let mut v = [0.0f64; 2];
        let mut measured = v;
        let mut worst: f64 = 0.0;
        for k in 0..6000 {
            let t = k as f64 * dt;
            let tm = t + dt / 2.0;
            let th = [(2.0 * tm).sin(), tm * (2.0 * tm).cos()];
            let d = [-8.0 * th[0], -0.1 * th[1]];
            let cancel = est.disturbance(&th).unwrap_or([0.0, 0.0]);
            let u = [
                3.0 * (0.7 * t).sin() - 2.0 * measured[0] - cancel[0],
                2.0 * (0.3 * t).cos() - 2.0 * measured[1] - cancel[1],
            ];
            if t > 50.0 {
                worst = worst.max((cancel[0] - d[0]).hypot(cancel[1] - d[1]));
            }
            v = [v[0] + (u[0] + d[0]) * dt, v[1] + (u[1] + d[1]) * dt];
            let now = [v[0] + sigma * gauss(), v[1] + sigma * gauss()];
            let a = [(now[0] - measured[0]) / dt, (now[1] - measured[1]) / dt];
            measured = now;
            est.observe(dt, u, a, &th);
        }
        (worst, est.omega())
    }

    #[test]
    fn noisy_velocities_are_summed_over_a_window_and_identify_the_disturbance() {
        let (sigma, dt) = (0.05, 0.01);
        for seed in 1..4 {
            let plain = OmegaEstimator::new(2, 0.5);
            let (err_plain, omega_plain) = fly_noisy(plain, sigma, seed);
            let tuned = OmegaEstimator::new(2, 0.5).with_velocity_noise(sigma, dt);
            let (err, omega) = fly_noisy(tuned, sigma, seed);
            // Step by step, the closed loop's noise biases the estimate; the window does not.
            // Step by step the closed loop's noise wrecks the estimate (hundreds of m/s^2 off
            // here); over windows a bias of a few per cent in Omega-hat is left.
            assert!(err < 0.5 && omega.abs() < 0.1, "seed {seed}: disturbance error {err}, Omega-hat {omega}");
            assert!(err_plain > 20.0 * err, "seed {seed}: step by step {err_plain} ({omega_plain}), windowed {err}");
        }
    }
}
