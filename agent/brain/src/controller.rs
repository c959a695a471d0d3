//! Protocol 7: the adaptive formation-tracking law of one UAV, as a plain struct stepped by dt.
//!
//! ```text
//! u_i   = c_i K xi_i + gamma_i + kh0_i theta0 - kh_i theta_i
//! c_i'  = rho   xi_i^T Gamma xi_i
//! kh0_i'= -tau  Xi xi_i theta0^T
//! kh_i' = sigma Xi xi_i theta_i^T
//! ```
//! The adaptive states are integrated over the control period first and the command is then
//! formed from the updated estimates (semi-implicit Euler). The order matters: estimator and
//! plant form an oscillation whose frequency grows with |theta| (the fire's regressors
//! `t cos t` reach 100 by the end of fire6); explicit Euler amplifies it a little every step and
//! fire6 diverges near t = 95 s even at dt = 1 ms, while the symplectic order does not. With `Protocol::Static` (the paper's fig. 7b
//! comparison) c stays at c0 and nothing is estimated. [`Controller::step`] takes a `freeze`
//! flag: while collision avoidance overrides the command, the formation error grows by design
//! and the adaptive states must not integrate it (docs/ARCHITECTURE.md, collision avoidance).

use crate::riccati::ProtocolGains;
use nalgebra::{Dyn, OMatrix, Vector2, Vector4, U2};
use uav_contract::scenario::{Gains, Protocol};

/// 2 x m estimate matrix.
pub type Estimate = OMatrix<f64, U2, Dyn>;

/// What a step of the law takes besides the formation error: the feed-forward of the circle,
/// the base functions now, and (robust protocol) the identified target input minus the own
/// disturbance.
#[derive(Clone, Copy, Debug)]
pub struct Terms<'a> {
    /// gamma_i, the formation's own acceleration.
    pub gamma: Vector2<f64>,
    /// theta_0(t).
    pub theta0: &'a [f64],
    /// theta_i(t).
    pub theta: &'a [f64],
    /// Identified `u_0 - d_i` (zero unless the protocol is robust).
    pub identified: Vector2<f64>,
    /// Scale of the feedback `c K xi` (robust: 1 / the number of terms in xi, so xi acts as an
    /// average; 1 otherwise).
    pub scale: f64,
}

/// The protocol's command in its parts: `u = feedback + feed_forward + identified` (the sum
/// in another order than [`Controller::command`] takes it, so equal to rounding).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandParts {
    /// `c K xi` (xi scaled as the robust law scales it): what the errors ask for.
    pub feedback: Vector2<f64>,
    /// gamma_i, the formation's own acceleration at the slot flown.
    pub feed_forward: Vector2<f64>,
    /// The target's input less the own disturbance, as estimated: identified from measured
    /// accelerations (robust), `kappa0 theta0 - kappa theta` (the paper's law), zero (static).
    pub identified: Vector2<f64>,
}

impl CommandParts {
    /// Station keeping: all feedback.
    pub fn feedback_only(feedback: Vector2<f64>) -> Self {
        Self { feedback, ..Self::default() }
    }
}

/// The adaptive state of one UAV.
#[derive(Clone, Debug)]
pub struct Controller {
    gains: ProtocolGains,
    rho: f64,
    tau: f64,
    sigma: f64,
    protocol: Protocol,
    /// Coupling gain c_i.
    pub c: f64,
    /// Estimate of kappa0 (target input).
    pub kappa0: Estimate,
    /// Estimate of kappa_i (own disturbance).
    pub kappa: Estimate,
}

impl Controller {
    /// A controller at its initial state (c = c0, estimates zero).
    pub fn new(gains: ProtocolGains, g: &Gains, m0: usize, mi: usize) -> Self {
        Self {
            gains,
            rho: g.rho,
            tau: g.tau,
            sigma: g.sigma,
            protocol: g.protocol,
            c: g.c0,
            kappa0: Estimate::zeros(m0),
            kappa: Estimate::zeros(mi),
        }
    }

    /// The protocol gains in use.
    pub fn gains(&self) -> &ProtocolGains {
        &self.gains
    }

    /// Advances the adaptive states by `dt` unless `freeze`, then forms u_i from the formation
    /// tracking error `xi`, the feed-forward `gamma` and the base function values
    /// ([`Controller::command`] on the advanced states).
    pub fn step(&mut self, dt: f64, xi: &Vector4<f64>, terms: &Terms<'_>, freeze: bool) -> Vector2<f64> {
        if !freeze {
            self.advance(dt, xi, terms);
        }
        self.command(xi, terms)
    }

    /// Integrates the adaptive states over `dt`. The robust sampled-data law moves c only:
    /// `c' = rho xi^T Gamma xi / (1 + xi^T Gamma xi)`, with xi scaled (a coupling gain that grows
    /// at most at rate rho, however large the error of a transient).
    fn advance(&mut self, dt: f64, xi: &Vector4<f64>, terms: &Terms<'_>) {
        match self.protocol {
            Protocol::Static => {}
            Protocol::Robust => {
                let xi = &(xi * terms.scale);
                let q = (xi.transpose() * self.gains.gamma * xi)[0];
                self.c += dt * self.rho * q / (1.0 + q);
            }
            Protocol::Adaptive => {
                let xi_gamma = (xi.transpose() * self.gains.gamma * xi)[0];
                self.c += dt * self.rho * xi_gamma;
                let e = self.gains.xi * xi; // 2-vector Xi xi
                for (j, th) in terms.theta0.iter().enumerate() {
                    let mut col = self.kappa0.column_mut(j);
                    col -= e * (dt * self.tau * th);
                }
                for (j, th) in terms.theta.iter().enumerate() {
                    let mut col = self.kappa.column_mut(j);
                    col += e * (dt * self.sigma * th);
                }
            }
        }
    }

    /// The command protocol 7 gives at the current states, without advancing any of them. The
    /// robust sampled-data law is `u = c K xi + gamma + identified`, where `identified` is the
    /// target input minus the own disturbance as identified from measured accelerations
    /// ([`crate::identify`]).
    pub fn command(&self, xi: &Vector4<f64>, terms: &Terms<'_>) -> Vector2<f64> {
        let gamma = &terms.gamma;
        if self.protocol == Protocol::Robust {
            let xi = &(xi * terms.scale);
            return self.gains.k * xi * self.c + gamma + terms.identified;
        }
        let mut u = self.gains.k * xi * self.c + gamma;
        if self.protocol == Protocol::Adaptive {
            for (j, th) in terms.theta0.iter().enumerate() {
                u += self.kappa0.column(j) * *th;
            }
            for (j, th) in terms.theta.iter().enumerate() {
                u -= self.kappa.column(j) * *th;
            }
        }
        u
    }

    /// The command [`Self::command`] gives, in its parts.
    pub fn parts(&self, xi: &Vector4<f64>, terms: &Terms<'_>) -> CommandParts {
        let scale = if self.protocol == Protocol::Robust { terms.scale } else { 1.0 };
        let feedback = self.gains.k * (xi * scale) * self.c;
        let identified = match self.protocol {
            Protocol::Robust => terms.identified,
            Protocol::Static => Vector2::zeros(),
            Protocol::Adaptive => {
                let mut id = Vector2::zeros();
                for (j, th) in terms.theta0.iter().enumerate() {
                    id += self.kappa0.column(j) * *th;
                }
                for (j, th) in terms.theta.iter().enumerate() {
                    id -= self.kappa.column(j) * *th;
                }
                id
            }
        };
        CommandParts { feedback, feed_forward: terms.gamma, identified }
    }

    /// Station keeping at a fixed point: `max(c, 1) K e`, no adaptation and no disturbance
    /// cancellation. The estimates are not trusted here: a UAV holds station because it lost
    /// the target, and the transient before that may have driven them anywhere; the stiff
    /// state feedback alone keeps a bounded disturbance's effect small.
    pub fn hold_command(&self, e: &Vector4<f64>) -> Vector2<f64> {
        self.gains.k * e * self.c.max(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fire6_gains() -> Gains {
        Gains::default()
    }

    #[test]
    fn one_step_matches_hand_computed_numbers() {
        let g = fire6_gains();
        let pg = ProtocolGains::design(&g.q, &g.r).expect("ARE");
        let mut c = Controller::new(pg, &g, 1, 1);
        c.kappa0[(0, 0)] = 0.5;
        c.kappa[(1, 0)] = 2.0;
        let xi = Vector4::new(1.0, 0.0, 0.0, 2.0);
        let gamma = Vector2::new(0.1, -0.1);
        let dt = 0.001;
        let u = c.step(
            dt,
            &xi,
            &Terms { gamma, theta0: &[2.0], theta: &[3.0], identified: Vector2::zeros(), scale: 1.0 },
            false,
        );
        let s3 = 3f64.sqrt();
        // Xi xi = -K xi = [1, 2 s3]; xi^T Gamma xi = |Xi xi|^2 = 1 + 12 = 13.
        let c_new = 1.0 + dt * 0.1 * 13.0;
        assert!((c.c - c_new).abs() < 1e-12);
        // kh0' = -tau Xi xi theta0 = -[1, 2 s3] * 2;  kh' = sigma Xi xi theta = [1, 2 s3] * 3.
        let k0 = [0.5 - dt * 2.0, -dt * 4.0 * s3];
        let k1 = [dt * 3.0, 2.0 + dt * 6.0 * s3];
        assert!((c.kappa0[(0, 0)] - k0[0]).abs() < 1e-12 && (c.kappa0[(1, 0)] - k0[1]).abs() < 1e-12);
        assert!((c.kappa[(0, 0)] - k1[0]).abs() < 1e-12 && (c.kappa[(1, 0)] - k1[1]).abs() < 1e-12);
        // The command uses the updated states: K xi = [-1, -2 s3].
        let want = [-c_new + 0.1 + k0[0] * 2.0 - k1[0] * 3.0, c_new * -2.0 * s3 - 0.1 + k0[1] * 2.0 - k1[1] * 3.0];
        assert!((u[0] - want[0]).abs() < 1e-12 && (u[1] - want[1]).abs() < 1e-12, "{u} vs {want:?}");
    }

    #[test]
    fn the_static_protocol_neither_adapts_nor_estimates() {
        let g = Gains { protocol: Protocol::Static, ..fire6_gains() };
        let pg = ProtocolGains::design(&g.q, &g.r).expect("ARE");
        let mut c = Controller::new(pg, &g, 1, 1);
        let xi = Vector4::new(1.0, 2.0, 3.0, 4.0);
        let u = c.step(
            0.01,
            &xi,
            &Terms { gamma: Vector2::zeros(), theta0: &[1.0], theta: &[1.0], identified: Vector2::zeros(), scale: 1.0 },
            false,
        );
        assert_eq!(c.c, 1.0);
        assert_eq!(c.kappa0[(0, 0)], 0.0);
        assert!((u - c.gains().k * xi).norm() < 1e-12);
    }

    #[test]
    fn a_frozen_step_commands_but_does_not_adapt() {
        let g = fire6_gains();
        let pg = ProtocolGains::design(&g.q, &g.r).expect("ARE");
        let mut c = Controller::new(pg, &g, 1, 1);
        let xi = Vector4::new(5.0, 0.0, 5.0, 0.0);
        c.step(
            0.001,
            &xi,
            &Terms { gamma: Vector2::zeros(), theta0: &[1.0], theta: &[1.0], identified: Vector2::zeros(), scale: 1.0 },
            true,
        );
        assert_eq!((c.c, c.kappa0[(0, 0)], c.kappa[(0, 0)]), (1.0, 0.0, 0.0));
    }

    proptest::proptest! {
        /// The parts logged are the command flown: their sum is [`Controller::command`] to
        /// rounding, for each protocol, whatever the states and terms.
        #[test]
        fn the_parts_add_up_to_the_command(
            protocol in proptest::sample::select(vec![Protocol::Static, Protocol::Adaptive, Protocol::Robust]),
            x in proptest::collection::vec(-50.0f64..50.0, 16),
            scale in 0.1f64..1.0,
        ) {
            let g = Gains { protocol, ..fire6_gains() };
            let pg = ProtocolGains::design(&g.q, &g.r).expect("ARE");
            let mut c = Controller::new(pg, &g, 2, 1);
            c.c = 1.0 + x[0].abs();
            c.kappa0[(0, 0)] = x[1];
            c.kappa0[(1, 1)] = x[2];
            c.kappa[(0, 0)] = x[3];
            c.kappa[(1, 0)] = x[4];
            let xi = Vector4::new(x[5], x[6], x[7], x[8]);
            let terms = Terms {
                gamma: Vector2::new(x[9], x[10]),
                theta0: &[x[11], x[12]],
                theta: &[x[13]],
                identified: Vector2::new(x[14], x[15]),
                scale,
            };
            let parts = c.parts(&xi, &terms);
            let u = c.command(&xi, &terms);
            let sum = parts.feedback + parts.feed_forward + parts.identified;
            proptest::prop_assert!((sum - u).norm() <= 1e-9 * (1.0 + u.norm()), "{sum} vs {u}");
            if protocol != Protocol::Adaptive {
                proptest::prop_assert_eq!(parts.identified, if protocol == Protocol::Robust { terms.identified } else { Vector2::zeros() });
            }
            proptest::prop_assert_eq!(parts.feed_forward, terms.gamma);
        }
    }
}
