//! The continuous algebraic Riccati equation (paper eq. 8) and the protocol gains of Theorem 1.
//!
//! `A^T P + P A + Q - P B R^-1 B^T P = 0` is solved by the matrix sign function of the
//! Hamiltonian `H = [[A, -B R^-1 B^T], [-Q, -A^T]]` (Roberts' method with determinant scaling):
//! the stable invariant subspace of H is the null space of `sign(H) + I`, spanned by `[I; P]`.
//! That works for any stabilizable/detectable pair, not only the double integrator, and needs
//! no eigenvalue ordering, which nalgebra's Schur form does not offer. The result is
//! symmetrized and checked by its residual.

use nalgebra::{DMatrix, Matrix2, Matrix2x4, Matrix4, Matrix4x2};

/// Why the ARE could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AreError {
    /// The Hamiltonian became singular during the sign iteration (eigenvalues on the imaginary
    /// axis: (A, B) not stabilizable or (A, Q) not detectable).
    #[error("the Hamiltonian is singular: (A, B) not stabilizable or Q not positive")]
    Singular,
    /// The iteration did not converge.
    #[error("the sign iteration did not converge in {0} steps")]
    NoConvergence(usize),
    /// The solution does not satisfy the equation well enough.
    #[error("the ARE residual {0:e} is too large")]
    Residual(f64),
}

/// Solves the ARE for square `a` (n x n), `b` (n x m), `q` (n x n) and `r` (m x m).
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, AreError> {
    let n = a.nrows();
    let r_inv = r.clone().try_inverse().ok_or(AreError::Singular)?;
    let s = b * &r_inv * b.transpose();
    let mut h = DMatrix::<f64>::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-&s));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));

    let mut z = h;
    const MAX_STEPS: usize = 100;
    let mut converged = false;
    for _ in 0..MAX_STEPS {
        let det = z.determinant();
        if !det.is_finite() || det == 0.0 {
            return Err(AreError::Singular);
        }
        let c = det.abs().powf(1.0 / (2 * n) as f64);
        let inv = z.clone().try_inverse().ok_or(AreError::Singular)?;
        let next = (&z / c + inv * c) * 0.5;
        let change = (&next - &z).norm() / next.norm().max(1.0);
        z = next;
        if change < 1e-13 {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(AreError::NoConvergence(MAX_STEPS));
    }
    // (W + I) [I; P] = 0  =>  [W12; W22 + I] P = -[W11 + I; W21]
    let eye = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::<f64>::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n)).copy_from(&z.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n)).copy_from(&(z.view((n, n), (n, n)) + &eye));
    let mut rhs = DMatrix::<f64>::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n)).copy_from(&(-(z.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n)).copy_from(&(-z.view((n, 0), (n, n))));
    let p = lhs.svd(true, true).solve(&rhs, 1e-14).map_err(|_| AreError::Singular)?;
    let p = (&p + p.transpose()) * 0.5;
    let res = residual(a, b, q, &r_inv, &p);
    let scale = q.norm().max(1.0);
    if res.is_nan() || res / scale >= 1e-8 {
        return Err(AreError::Residual(res));
    }
    Ok(p)
}

fn residual(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r_inv: &DMatrix<f64>, p: &DMatrix<f64>) -> f64 {
    (a.transpose() * p + p * a + q - p * b * r_inv * b.transpose() * p).norm()
}

/// State matrix A of the 2-D double integrator (eq. 3), state [px, vx, py, vy].
pub fn double_integrator_a() -> Matrix4<f64> {
    let mut a = Matrix4::zeros();
    a[(0, 1)] = 1.0;
    a[(2, 3)] = 1.0;
    a
}

/// Input matrix B of eq. 3.
pub fn double_integrator_b() -> Matrix4x2<f64> {
    let mut b = Matrix4x2::zeros();
    b[(1, 0)] = 1.0;
    b[(3, 1)] = 1.0;
    b
}

/// The constant gains of protocol 7 (Theorem 1).
#[derive(Clone, Debug, PartialEq)]
pub struct ProtocolGains {
    /// P > 0, the ARE solution.
    pub p: Matrix4<f64>,
    /// K = -R^-1 B^T P.
    pub k: Matrix2x4<f64>,
    /// Gamma = P B R^-1 B^T P.
    pub gamma: Matrix4<f64>,
    /// Xi = (P B)^T.
    pub xi: Matrix2x4<f64>,
}

impl ProtocolGains {
    /// Solves the ARE for diagonal Q (4) and R (2) and derives K, Gamma and Xi.
    pub fn design(q_diag: &[f64], r_diag: &[f64]) -> Result<Self, AreError> {
        let a = double_integrator_a();
        let b = double_integrator_b();
        let q = Matrix4::from_diagonal(&nalgebra::Vector4::from_iterator(q_diag.iter().copied()));
        let r = Matrix2::from_diagonal(&nalgebra::Vector2::from_iterator(r_diag.iter().copied()));
        let dyn_p = solve_care(
            &DMatrix::from_column_slice(4, 4, a.as_slice()),
            &DMatrix::from_column_slice(4, 2, b.as_slice()),
            &DMatrix::from_column_slice(4, 4, q.as_slice()),
            &DMatrix::from_column_slice(2, 2, r.as_slice()),
        )?;
        let p = Matrix4::from_column_slice(dyn_p.as_slice());
        let r_inv = r.try_inverse().ok_or(AreError::Singular)?;
        let pb = p * b;
        Ok(Self { p, k: -(r_inv * b.transpose() * p), gamma: pb * r_inv * pb.transpose(), xi: pb.transpose() })
    }

    /// The same design with the feedback gain K replaced by the sampled-data gain of period `h`
    /// ([`sampled_gain`]); P, Gamma and Xi stay the continuous ones (they only weigh the error).
    pub fn design_sampled(q_diag: &[f64], r_diag: &[f64], h: f64) -> Result<Self, AreError> {
        let mut g = Self::design(q_diag, r_diag)?;
        g.k = sampled_gain(q_diag, r_diag, h)?;
        Ok(g)
    }
}

/// The double integrator sampled with a zero-order hold at period `h`: (Ad, Bd).
pub fn sampled_double_integrator(h: f64) -> (Matrix4<f64>, Matrix4x2<f64>) {
    let mut ad = Matrix4::identity();
    ad[(0, 1)] = h;
    ad[(2, 3)] = h;
    let mut bd = Matrix4x2::zeros();
    bd[(0, 0)] = h * h / 2.0;
    bd[(1, 0)] = h;
    bd[(2, 1)] = h * h / 2.0;
    bd[(3, 1)] = h;
    (ad, bd)
}

/// The discrete-time LQR gain of the double integrator sampled with a zero-order hold at period
/// `h` (`x+ = Ad x + Bd u`), weights `Q h` and `R h` (the continuous design's as `h -> 0`), in
/// the sign convention of [`ProtocolGains::k`] (`u = K x`). Solved by iterating the discrete
/// Riccati equation from `Q h` to its fixed point.
pub fn sampled_gain(q_diag: &[f64], r_diag: &[f64], h: f64) -> Result<Matrix2x4<f64>, AreError> {
    let (ad, bd) = sampled_double_integrator(h);
    let q = Matrix4::from_diagonal(&nalgebra::Vector4::from_iterator(q_diag.iter().map(|x| x * h)));
    let r = Matrix2::from_diagonal(&nalgebra::Vector2::from_iterator(r_diag.iter().map(|x| x * h)));
    let mut p = q;
    const MAX_STEPS: usize = 1_000_000;
    for step in 0..MAX_STEPS {
        let s = (r + bd.transpose() * p * bd).try_inverse().ok_or(AreError::Singular)?;
        let next = q + ad.transpose() * p * ad - ad.transpose() * p * bd * s * bd.transpose() * p * ad;
        let next = (next + next.transpose()) * 0.5;
        let change = (next - p).norm() / next.norm().max(1.0);
        p = next;
        if !p.iter().all(|x| x.is_finite()) {
            return Err(AreError::Singular);
        }
        if change < 1e-13 {
            let s = (r + bd.transpose() * p * bd).try_inverse().ok_or(AreError::Singular)?;
            return Ok(-(s * bd.transpose() * p * ad));
        }
        if step + 1 == MAX_STEPS {
            break;
        }
    }
    Err(AreError::NoConvergence(MAX_STEPS))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fire6_are_matches_the_closed_form_per_axis() {
        let g = ProtocolGains::design(&[1.0; 4], &[1.0; 2]).expect("solves");
        let s3 = 3f64.sqrt();
        let want = Matrix4::new(s3, 1.0, 0.0, 0.0, 1.0, s3, 0.0, 0.0, 0.0, 0.0, s3, 1.0, 0.0, 0.0, 1.0, s3);
        assert!((g.p - want).norm() < 1e-10, "P = {}", g.p);
        // K = -B^T P: per axis [-1, -sqrt3].
        let k_want = Matrix2x4::new(-1.0, -s3, 0.0, 0.0, 0.0, 0.0, -1.0, -s3);
        assert!((g.k - k_want).norm() < 1e-10, "K = {}", g.k);
        assert!((g.xi + g.k).norm() < 1e-12, "with R = I, Xi = -K");
        assert!((g.gamma - g.xi.transpose() * g.xi).norm() < 1e-12);
    }

    #[test]
    fn weighted_ares_satisfy_the_equation_and_are_positive_definite() {
        for (q, r) in [([2.0, 1.0, 3.0, 0.5], [0.5, 4.0]), ([10.0, 10.0, 1.0, 1.0], [1.0, 0.1])] {
            let g = ProtocolGains::design(&q, &r).expect("solves");
            let a = double_integrator_a();
            let b = double_integrator_b();
            let qm = Matrix4::from_diagonal(&nalgebra::Vector4::from_row_slice(&q));
            let rinv = Matrix2::from_diagonal(&nalgebra::Vector2::new(1.0 / r[0], 1.0 / r[1]));
            let res = a.transpose() * g.p + g.p * a + qm - g.p * b * rinv * b.transpose() * g.p;
            assert!(res.norm() < 1e-9, "residual {res}");
            assert!(g.p.symmetric_eigenvalues().iter().all(|&l| l > 0.0));
            // The closed loop A + B K is Hurwitz.
            let acl = a + b * g.k;
            let eig = nalgebra::DMatrix::from_column_slice(4, 4, acl.as_slice()).complex_eigenvalues();
            assert!(eig.iter().all(|l| l.re < 0.0), "{eig}");
        }
    }

    #[test]
    fn the_sampled_gain_tends_to_the_continuous_one_and_stabilizes_at_2_hz() {
        let g = ProtocolGains::design(&[1.0; 4], &[1.0; 2]).expect("solves");
        let fine = sampled_gain(&[1.0; 4], &[1.0; 2], 1e-3).expect("solves");
        assert!((fine - g.k).norm() < 5e-3, "K_d(1 ms) = {fine}, K = {}", g.k);
        for h in [0.01, 0.1, 0.5, 1.0] {
            let k = sampled_gain(&[1.0; 4], &[1.0; 2], h).expect("solves");
            let (ad, bd) = sampled_double_integrator(h);
            let acl = DMatrix::from_column_slice(4, 4, (ad + bd * k).as_slice());
            let rho = acl.complex_eigenvalues().iter().map(|l| l.norm()).fold(0.0, f64::max);
            assert!(rho < 1.0, "h = {h}: spectral radius {rho}");
        }
    }

    #[test]
    fn an_unstabilizable_pair_is_an_error_not_a_panic() {
        // B = 0 cannot stabilize the double integrator.
        let a = DMatrix::from_column_slice(4, 4, double_integrator_a().as_slice());
        let b = DMatrix::<f64>::zeros(4, 2);
        let q = DMatrix::<f64>::identity(4, 4);
        let r = DMatrix::<f64>::identity(2, 2);
        assert!(solve_care(&a, &b, &q, &r).is_err());
    }
}
