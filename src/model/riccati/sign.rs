//! The continuous-time ARE by the Hamiltonian sign function (see the parent module).

use nalgebra::{Cholesky, DMatrix};

use super::{
    CareSolution, MAX_NEWTON, MAX_SIGN, POLISHED, RiccatiSolution, check_problem, diagnose,
    relative_change,
};
use crate::model::ModelError;
use crate::model::linalg::{lyapunov_continuous, max_real_part, symmetrise};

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
