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
//! one exists). Both check their answer: the residual (Frobenius norm of the equation's left side minus
//! right side, divided by max(1, ‖P‖_F)) and stability of the closed loop A − BK. Inputs that
//! admit no stabilising solution give [`ModelError::NotStabilisable`] or
//! [`ModelError::NotDetectable`] (found with the PBH test). No units: the caller's.

use nalgebra::{Cholesky, Complex, DMatrix, Dyn};

use super::ModelError;
use super::linalg::{
    check_finite, check_shape, check_square, eigenvalues, lyapunov_continuous, lyapunov_discrete,
    max_real_part, pbh_deficient, spectral_radius, symmetrise,
};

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

const MAX_DOUBLING: usize = 100;
const MAX_SIGN: usize = 100;
const MAX_NEWTON: usize = 8;
/// Residual below which no polishing step is attempted.
const POLISHED: f64 = 1e-13;

/// Checked weights: Q symmetrised, R's Cholesky factor.
struct Weights {
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    r_chol: Cholesky<f64, Dyn>,
}

fn check_problem(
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
fn diagnose(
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

fn relative_change(new: &DMatrix<f64>, old: &DMatrix<f64>) -> f64 {
    (new - old).norm() / new.norm().max(f64::MIN_POSITIVE)
}

/// Solve the discrete-time algebraic Riccati equation for x(k+1) = Ax(k) + Bu(k) with stage
/// cost xᵀQx + uᵀRu (Q ⪰ 0, R ≻ 0). Returns the stabilising P and K with u = −Kx; P is the
/// terminal weight Q_N of the dual-mode MPC (6.31)/(6.32).
pub fn dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DareSolution, ModelError> {
    let w = check_problem(a, b, q, r)?;
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let g = symmetrise(&(b * w.r_chol.solve(&b.transpose())));
    let (mut ak, mut gk, mut hk) = (a.clone(), g, w.q.clone());
    let mut change = f64::INFINITY;
    let mut iterations = 0;
    let mut converged = false;
    for it in 1..=MAX_DOUBLING {
        iterations = it;
        let lu = (&eye + &gk * &hk).lu();
        let (Some(wa), Some(wg)) = (lu.solve(&ak), lu.solve(&gk)) else {
            let e = ModelError::Singular {
                what: "I + G·H in the doubling iteration",
            };
            return Err(diagnose(a, b, &w.q, true, e));
        };
        let a_next = &ak * &wa;
        let g_next = symmetrise(&(&gk + &ak * &wg * ak.transpose()));
        let h_next = symmetrise(&(&hk + ak.transpose() * &hk * &wa));
        let blown = |m: &DMatrix<f64>| !m.iter().all(|v| v.is_finite()) || m.norm() > 1e100;
        if blown(&a_next) || blown(&g_next) || blown(&h_next) {
            let e = ModelError::NoConvergence {
                what: "DARE doubling (diverged)",
                iterations: it,
                change,
            };
            return Err(diagnose(a, b, &w.q, true, e));
        }
        let new_change = relative_change(&h_next, &hk);
        (ak, gk, hk) = (a_next, g_next, h_next);
        // Quadratic convergence: stop at round-off, or when the change stops shrinking.
        let stalled = new_change < 1e-9 && new_change >= change;
        change = new_change;
        if change <= 1e-14 || stalled {
            converged = true;
            break;
        }
    }
    if !converged {
        let e = ModelError::NoConvergence {
            what: "DARE doubling",
            iterations,
            change,
        };
        return Err(diagnose(a, b, &w.q, true, e));
    }
    let mut p = hk;
    let mut k = dare_gain(a, b, &w.r, &p)?;
    let mut residual = dare_residual(a, b, &w.q, &w.r, &p);
    // Optional polish: Hewer (Newton) steps on the closed loop.
    for _ in 0..MAX_NEWTON {
        if residual <= POLISHED {
            break;
        }
        let a_cl = a - b * &k;
        let Ok(p_new) = lyapunov_discrete(&a_cl, &(&w.q + k.transpose() * &w.r * &k)) else {
            break;
        };
        let res_new = dare_residual(a, b, &w.q, &w.r, &p_new);
        if res_new.is_nan() || res_new >= residual {
            break;
        }
        iterations += 1;
        k = dare_gain(a, b, &w.r, &p_new)?;
        (p, residual) = (p_new, res_new);
    }
    let rho = spectral_radius(&(a - b * &k))?;
    if rho.is_nan() || rho >= 1.0 {
        let e = ModelError::Unstable {
            what: "DARE",
            reason: format!("closed loop A − BK has spectral radius {rho:.6} ≥ 1"),
        };
        return Err(diagnose(a, b, &w.q, true, e));
    }
    Ok(RiccatiSolution {
        p,
        k,
        iterations,
        residual,
    })
}

/// K = (R + BᵀPB)⁻¹BᵀPA.
fn dare_gain(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<DMatrix<f64>, ModelError> {
    let s = symmetrise(&(r + b.transpose() * p * b));
    let chol = Cholesky::new(s).ok_or(ModelError::Singular { what: "R + BᵀPB" })?;
    Ok(chol.solve(&(b.transpose() * p * a)))
}

/// ‖AᵀPA − P − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q‖_F / max(1, ‖P‖_F) (∞ if R + BᵀPB is singular).
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> f64 {
    let Ok(k) = dare_gain(a, b, r, p) else {
        return f64::INFINITY;
    };
    let pb = p * b;
    let res = a.transpose() * p * a - p - a.transpose() * pb * k + q;
    res.norm() / p.norm().max(1.0)
}

/// Solve the continuous-time algebraic Riccati equation for ẋ = Ax + Bu with cost
/// ∫ xᵀQx + uᵀRu dt (Q ⪰ 0, R ≻ 0): the LQR of (4.12), u = −Kx with K = R⁻¹BᵀP.
pub fn care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<CareSolution, ModelError> {
    let w = check_problem(a, b, q, r)?;
    let n = a.nrows();
    let g = symmetrise(&(b * w.r_chol.solve(&b.transpose())));
    // Hamiltonian of (4.12): its stable invariant subspace is spanned by [I; P].
    let mut z = DMatrix::<f64>::zeros(2 * n, 2 * n);
    z.view_mut((0, 0), (n, n)).copy_from(a);
    z.view_mut((0, n), (n, n)).copy_from(&(-&g));
    z.view_mut((n, 0), (n, n)).copy_from(&(-&w.q));
    z.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let dim = (2 * n) as f64;
    let mut change = f64::INFINITY;
    let mut iterations = 0;
    let mut converged = false;
    for it in 1..=MAX_SIGN {
        iterations = it;
        let lu = z.clone().lu();
        let log_det: f64 = lu.u().diagonal().iter().map(|d| d.abs().ln()).sum();
        let inv = match (log_det.is_finite(), lu.try_inverse()) {
            (true, Some(inv)) => inv,
            _ => {
                // A singular iterate means an eigenvalue of H on the imaginary axis.
                let e = ModelError::Singular {
                    what: "Hamiltonian sign iteration",
                };
                return Err(diagnose(a, b, &w.q, false, e));
            }
        };
        // Determinant scaling speeds up the early steps; switched off near convergence so
        // the last steps converge quadratically.
        let c = if change > 1e-2 {
            (-log_det / dim).exp()
        } else {
            1.0
        };
        let z_next = (&z * c + inv / c) * 0.5;
        if !z_next.iter().all(|v| v.is_finite()) {
            let e = ModelError::NoConvergence {
                what: "Hamiltonian sign iteration (diverged)",
                iterations: it,
                change,
            };
            return Err(diagnose(a, b, &w.q, false, e));
        }
        let new_change = relative_change(&z_next, &z);
        z = z_next;
        let stalled = new_change < 1e-8 && new_change >= change;
        change = new_change;
        if change <= 1e-13 || stalled {
            converged = true;
            break;
        }
    }
    if !converged {
        let e = ModelError::NoConvergence {
            what: "Hamiltonian sign iteration",
            iterations,
            change,
        };
        return Err(diagnose(a, b, &w.q, false, e));
    }
    // (sign(H) + I) [I; P] = 0  ⇒  [W12; W22 + I] P = −[W11 + I; W21].
    let eye = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::<f64>::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&z.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(z.view((n, n), (n, n)) + &eye));
    let mut rhs = DMatrix::<f64>::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(z.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-z.view((n, 0), (n, n))));
    let p = lhs
        .svd(true, true)
        .solve(&rhs, 1e-14)
        .map_err(|_| ModelError::Singular {
            what: "stable invariant subspace of the Hamiltonian",
        })?;
    let mut p = symmetrise(&p);
    let mut residual = care_residual(a, b, &w.q, &w.r, &p);
    // Newton–Kleinman polish: (A − GP)ᵀP₊ + P₊(A − GP) + Q + PGP = 0.
    for _ in 0..MAX_NEWTON {
        if residual <= POLISHED {
            break;
        }
        let a_cl = a - &g * &p;
        let Ok(p_new) = lyapunov_continuous(&a_cl, &(&w.q + &p * &g * &p)) else {
            break;
        };
        let res_new = care_residual(a, b, &w.q, &w.r, &p_new);
        if res_new.is_nan() || res_new >= residual {
            break;
        }
        iterations += 1;
        (p, residual) = (p_new, res_new);
    }
    let k = w.r_chol.solve(&(b.transpose() * &p));
    let max_re = max_real_part(&(a - b * &k))?;
    if max_re.is_nan() || max_re >= 0.0 {
        let e = ModelError::Unstable {
            what: "CARE",
            reason: format!("closed loop A − BK has an eigenvalue with Re λ = {max_re:.6} ≥ 0"),
        };
        return Err(diagnose(a, b, &w.q, false, e));
    }
    Ok(RiccatiSolution {
        p,
        k,
        iterations,
        residual,
    })
}

/// The continuous-time LQR of (4.12): the same as [`care`] (K = R⁻¹BᵀP, u = −Kx).
pub fn lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<CareSolution, ModelError> {
    care(a, b, q, r)
}

/// ‖AᵀP + PA − PBR⁻¹BᵀP + Q‖_F / max(1, ‖P‖_F) (∞ if R is not positive definite).
pub fn care_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> f64 {
    let Some(chol) = Cholesky::new(symmetrise(r)) else {
        return f64::INFINITY;
    };
    let pb = p * b;
    let res = a.transpose() * p + p * a - &pb * chol.solve(&pb.transpose()) + q;
    res.norm() / p.norm().max(1.0)
}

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
