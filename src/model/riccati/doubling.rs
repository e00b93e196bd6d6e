//! The discrete-time ARE by structure-preserving doubling (see the parent module).

use nalgebra::{Cholesky, DMatrix};

use super::{
    DareSolution, MAX_DOUBLING, MAX_NEWTON, POLISHED, RiccatiSolution, check_problem, diagnose,
    relative_change,
};
use crate::model::ModelError;
use crate::model::linalg::{lyapunov_discrete, spectral_radius, symmetrise};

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
