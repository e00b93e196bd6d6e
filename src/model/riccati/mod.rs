//! Algebraic Riccati equations: the discrete one (DARE) for the MPC terminal cost (6.31)/(6.32)
//! and the continuous one (CARE) for the off-board LQR of (4.12).
//!
//! - DARE  P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q,  K = (R + BᵀPB)⁻¹BᵀPA,  u = −Kx.
//!   Solved by the structure-preserving doubling algorithm (SDA; Chu, Fan, Lin & Wang 2004):
//!   A₀ = A, G₀ = BR⁻¹Bᵀ, H₀ = Q and
//!   A₊ = A(I + GH)⁻¹A, G₊ = G + A(I + GH)⁻¹GAᵀ, H₊ = H + Aᵀ H(I + GH)⁻¹A,
//!   so that H → P quadratically when (A, B) is stabilisable and (A, Q) detectable.
//! - CARE  AᵀP + PA − PBR⁻¹BᵀP + Q = 0,  K = R⁻¹BᵀP (4.12).
//!   Solved with the matrix sign function of the Hamiltonian H = [A −G; −Q −Aᵀ] (Newton
//!   iteration with determinant scaling); the stable invariant subspace [I; P] is read off
//!   (sign(H) + I)[I; P] = 0, then polished with Newton–Kleinman steps.
//!
//! The doubling needs (A, Q) detectable as well as (A, B) stabilisable (the usual LQR
//! assumptions); an unstable mode that Q does not see gives [`ModelError::NotDetectable`]
//! from [`dare`] (the sign function of [`care`] still finds the stabilising solution when
//! one exists). Both check their answer: the residual (Frobenius norm of the equation's
//! left side minus right side, divided by max(1, ‖P‖_F)) and stability of the closed loop
//! A − BK. Inputs that admit no stabilising solution give [`ModelError::NotStabilisable`]
//! or [`ModelError::NotDetectable`] (found with the PBH test). No units: the caller's.
//!
//! Files: `doubling.rs` (DARE), `sign.rs` (CARE); checks and diagnosis are shared here.

mod doubling;
mod sign;

use nalgebra::{Cholesky, Complex, DMatrix, Dyn};

use super::ModelError;
use super::linalg::{
    check_finite, check_shape, check_square, eigenvalues, pbh_deficient, symmetrise,
};

pub use doubling::{dare, dare_residual};
pub use sign::{care, care_residual, lqr};

/// A stabilising solution of a Riccati equation.
#[derive(Clone, Debug, PartialEq)]
pub struct RiccatiSolution {
    /// The symmetric positive semidefinite solution P.
    pub p: DMatrix<f64>,
    /// The optimal state feedback, u = −K x.
    pub k: DMatrix<f64>,
    /// Iterations used (doubling steps, or sign-function steps plus Newton steps).
    pub iterations: usize,
    /// ‖residual‖_F / max(1, ‖P‖_F) of the Riccati equation at P.
    pub residual: f64,
}

/// Solution of the discrete-time ARE (see [`dare`]).
pub type DareSolution = RiccatiSolution;
/// Solution of the continuous-time ARE (see [`care`]).
pub type CareSolution = RiccatiSolution;

pub(super) const MAX_DOUBLING: usize = 100;
pub(super) const MAX_SIGN: usize = 100;
pub(super) const MAX_NEWTON: usize = 8;
/// Residual below which no polishing step is attempted.
pub(super) const POLISHED: f64 = 1e-13;

/// Checked weights: Q symmetrised, R's Cholesky factor.
pub(super) struct Weights {
    pub(super) q: DMatrix<f64>,
    pub(super) r: DMatrix<f64>,
    pub(super) r_chol: Cholesky<f64, Dyn>,
}

pub(super) fn check_problem(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Weights, ModelError> {
    let n = check_square(a, "a")?;
    check_shape(b, n, b.ncols(), "b (rows must match a)")?;
    check_finite(b, "b")?;
    let m = b.ncols();
    check_shape(q, n, n, "q")?;
    check_finite(q, "q")?;
    check_shape(r, m, m, "r")?;
    check_finite(r, "r")?;
    let not_sym = |x: &DMatrix<f64>| (x - x.transpose()).norm() > 1e-9 * (1.0 + x.norm());
    if not_sym(q) {
        return Err(ModelError::NotPositive {
            what: "q",
            kind: "semidefinite",
        });
    }
    let q = symmetrise(q);
    let min_eig = q.clone().symmetric_eigenvalues().min();
    if n > 0 && min_eig < -1e-10 * (1.0 + q.norm()) {
        return Err(ModelError::NotPositive {
            what: "q",
            kind: "semidefinite",
        });
    }
    let r_sym = symmetrise(r);
    let r_chol = match (not_sym(r), Cholesky::new(r_sym.clone())) {
        (false, Some(c)) => c,
        _ => {
            return Err(ModelError::NotPositive {
                what: "r",
                kind: "definite",
            });
        }
    };
    Ok(Weights {
        q,
        r: r_sym,
        r_chol,
    })
}

/// Name the reason no stabilising solution exists: an unstable (|λ| ≥ 1, or Re λ ≥ 0) mode
/// that B cannot move or Q does not see. Falls back to `fallback`.
pub(super) fn diagnose(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    discrete: bool,
    fallback: ModelError,
) -> ModelError {
    let Ok(ev) = eigenvalues(a) else {
        return fallback;
    };
    let unstable = |l: &Complex<f64>| {
        if discrete {
            l.norm() >= 1.0 - 1e-9
        } else {
            l.re >= -1e-9
        }
    };
    for l in ev.iter().filter(|l| unstable(l)) {
        if pbh_deficient(a, b, *l, false) {
            return ModelError::NotStabilisable { re: l.re, im: l.im };
        }
    }
    for l in ev.iter().filter(|l| unstable(l)) {
        if pbh_deficient(a, q, *l, true) {
            return ModelError::NotDetectable { re: l.re, im: l.im };
        }
    }
    fallback
}

pub(super) fn relative_change(new: &DMatrix<f64>, old: &DMatrix<f64>) -> f64 {
    (new - old).norm() / new.norm().max(f64::MIN_POSITIVE)
}

/// Solve the discrete-time algebraic Riccati equation for x(k+1) = Ax(k) + Bu(k) with stage
/// cost xᵀQx + uᵀRu (Q ⪰ 0, R ≻ 0). Returns the stabilising P and K with u = −Kx; P is the
/// terminal weight Q_N of the dual-mode MPC (6.31)/(6.32).
#[cfg(test)]
mod tests {
    use super::*;

    fn m(r: usize, c: usize, v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(r, c, v)
    }

    #[test]
    fn scalar_dare_matches_the_quadratic_formula() {
        // p = a²p − a²b²p²/(r + b²p) + q  ⇔  b²p² + (r − a²r − qb²)p − qr = 0.
        let (a, b, q, r): (f64, f64, f64, f64) = (1.2, 0.5, 2.0, 3.0);
        let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
        let p_ref = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
        let s = dare(
            &m(1, 1, &[a]),
            &m(1, 1, &[b]),
            &m(1, 1, &[q]),
            &m(1, 1, &[r]),
        )
        .unwrap();
        assert!((s.p[(0, 0)] - p_ref).abs() < 1e-12 * p_ref);
        assert!((s.k[(0, 0)] - b * p_ref * a / (r + b * b * p_ref)).abs() < 1e-12);
        assert!(s.residual < 1e-12);
    }

    #[test]
    fn continuous_double_integrator_has_the_textbook_solution() {
        // A = [0 1; 0 0], B = [0; 1], Q = I, R = 1: P = [√3 1; 1 √3], K = [1 √3].
        let s = care(
            &m(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            &m(2, 1, &[0.0, 1.0]),
            &DMatrix::identity(2, 2),
            &m(1, 1, &[1.0]),
        )
        .unwrap();
        let r3 = 3f64.sqrt();
        assert!((&s.p - m(2, 2, &[r3, 1.0, 1.0, r3])).norm() < 1e-12);
        assert!((&s.k - m(1, 2, &[1.0, r3])).norm() < 1e-12);
        assert!(s.residual < 1e-12);
    }

    #[test]
    fn unstabilisable_input_is_an_error() {
        // Mode at 2 (discrete) / +1 (continuous) that B does not reach.
        let b = m(2, 1, &[0.0, 1.0]);
        let q = DMatrix::identity(2, 2);
        let r = m(1, 1, &[1.0]);
        let a_d = m(2, 2, &[2.0, 0.0, 0.0, 0.5]);
        assert!(matches!(
            dare(&a_d, &b, &q, &r),
            Err(ModelError::NotStabilisable { re, .. }) if (re - 2.0).abs() < 1e-9
        ));
        let a_c = m(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        assert!(matches!(
            care(&a_c, &b, &q, &r),
            Err(ModelError::NotStabilisable { re, .. }) if (re - 1.0).abs() < 1e-9
        ));
    }

    #[test]
    fn unpenalised_unstable_mode() {
        // a = 2, q = 0: the doubling needs (A, Q) detectable and says so; the sign function
        // still finds the stabilising CARE solution 4p − p² = 0 → p = 4 (a − p = −2).
        let (a, b, r) = (m(1, 1, &[2.0]), m(1, 1, &[1.0]), m(1, 1, &[1.0]));
        let q0 = m(1, 1, &[0.0]);
        assert!(matches!(
            dare(&a, &b, &q0, &r),
            Err(ModelError::NotDetectable { .. })
        ));
        let s = care(&a, &b, &q0, &r).unwrap();
        assert!((s.p[(0, 0)] - 4.0).abs() < 1e-12);
    }

    #[test]
    fn bad_weights_are_rejected() {
        let (a, b) = (m(1, 1, &[0.5]), m(1, 1, &[1.0]));
        let r_bad = m(1, 1, &[0.0]);
        assert!(matches!(
            dare(&a, &b, &m(1, 1, &[1.0]), &r_bad),
            Err(ModelError::NotPositive { what: "r", .. })
        ));
        assert!(matches!(
            care(&a, &b, &m(1, 1, &[-1.0]), &m(1, 1, &[1.0])),
            Err(ModelError::NotPositive { what: "q", .. })
        ));
        assert!(matches!(
            dare(
                &a,
                &m(2, 1, &[1.0, 1.0]),
                &m(1, 1, &[1.0]),
                &m(1, 1, &[1.0])
            ),
            Err(ModelError::Dimension { .. })
        ));
    }
}
