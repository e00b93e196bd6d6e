//! Small dense linear-algebra helpers shared by the model code: shape and finiteness checks,
//! eigenvalues that cannot hang or panic, the PBH rank test, and Lyapunov solvers for the
//! small systems (n ≤ ~20) of this crate. Pure functions on `nalgebra` matrices, no units.

use nalgebra::{Complex, DMatrix, DVector};

use super::ModelError;

/// `Err` unless `m` is `rows × cols`.
pub(crate) fn check_shape(
    m: &DMatrix<f64>,
    rows: usize,
    cols: usize,
    what: &'static str,
) -> Result<(), ModelError> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(ModelError::Dimension {
            what,
            expected: format!("{rows}×{cols}"),
            got: format!("{}×{}", m.nrows(), m.ncols()),
        });
    }
    Ok(())
}

/// `Err` if any entry of `m` is NaN or infinite.
pub(crate) fn check_finite(m: &DMatrix<f64>, what: &'static str) -> Result<(), ModelError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ModelError::NonFinite { what })
    }
}

/// `Err` unless `m` is square and finite; returns its size.
pub(crate) fn check_square(m: &DMatrix<f64>, what: &'static str) -> Result<usize, ModelError> {
    check_shape(m, m.nrows(), m.nrows(), what)?;
    check_finite(m, what)?;
    Ok(m.nrows())
}

/// (M + Mᵀ)/2.
pub(crate) fn symmetrise(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// Eigenvalues of a square matrix (real Schur form, bounded iteration count).
pub fn eigenvalues(m: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, ModelError> {
    let n = check_square(m, "matrix for eigenvalues")?;
    match n {
        0 => return Ok(Vec::new()),
        1 => return Ok(vec![Complex::new(m[(0, 0)], 0.0)]),
        _ => {}
    }
    let schur = m
        .clone()
        .try_schur(f64::EPSILON, 1000 * n)
        .ok_or(ModelError::NoConvergence {
            what: "Schur decomposition",
            iterations: 1000 * n,
            change: f64::NAN,
        })?;
    let mut ev: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    // Deterministic order: by real part, then imaginary part.
    ev.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    Ok(ev)
}

/// Largest |λ| of `m` (discrete-time stability: < 1).
pub fn spectral_radius(m: &DMatrix<f64>) -> Result<f64, ModelError> {
    Ok(eigenvalues(m)?.iter().map(|l| l.norm()).fold(0.0, f64::max))
}

/// Largest Re λ of `m` (continuous-time stability: < 0).
pub fn max_real_part(m: &DMatrix<f64>) -> Result<f64, ModelError> {
    Ok(eigenvalues(m)?
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max))
}

/// PBH test: is `[A − λI, B]` (or, with `stacked`, `[A − λI; B]`) rank deficient?
/// Rank deficiency means the mode at λ cannot be moved by the input B (or, stacked with a
/// weight Q, is not seen by it).
pub(crate) fn pbh_deficient(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    lambda: Complex<f64>,
    stacked: bool,
) -> bool {
    let n = a.nrows();
    let to_c = |m: &DMatrix<f64>| m.map(|v| Complex::new(v, 0.0));
    let mut a_l = to_c(a);
    for i in 0..n {
        a_l[(i, i)] -= lambda;
    }
    let m = if stacked {
        let mut m = DMatrix::<Complex<f64>>::zeros(n + b.nrows(), n);
        m.view_mut((0, 0), (n, n)).copy_from(&a_l);
        m.view_mut((n, 0), (b.nrows(), n)).copy_from(&to_c(b));
        m
    } else {
        let mut m = DMatrix::<Complex<f64>>::zeros(n, n + b.ncols());
        m.view_mut((0, 0), (n, n)).copy_from(&a_l);
        m.view_mut((0, n), (n, b.ncols())).copy_from(&to_c(b));
        m
    };
    let scale = 1.0 + a.norm() + b.norm() + lambda.norm();
    let sv = m.svd(false, false).singular_values;
    let sigma_min = sv.iter().copied().fold(f64::INFINITY, f64::min);
    sigma_min <= 1e-9 * scale
}

/// Solve the continuous Lyapunov equation AᵀX + XA + Q = 0 (Kronecker form, small n).
pub fn lyapunov_continuous(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>, ModelError> {
    let n = check_square(a, "a")?;
    check_shape(q, n, n, "q")?;
    let eye = DMatrix::<f64>::identity(n, n);
    // vec(AᵀX) = (I ⊗ Aᵀ) vec X, vec(XA) = (Aᵀ ⊗ I) vec X (column-major vec).
    let m = eye.kronecker(&a.transpose()) + a.transpose().kronecker(&eye);
    solve_vec(
        m,
        q,
        n,
        "continuous Lyapunov operator (A has eigenvalues λi + λj = 0)",
    )
}

/// Solve the discrete Lyapunov equation AᵀXA − X + Q = 0 (Kronecker form, small n).
pub fn lyapunov_discrete(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>, ModelError> {
    let n = check_square(a, "a")?;
    check_shape(q, n, n, "q")?;
    // vec(AᵀXA) = (Aᵀ ⊗ Aᵀ) vec X.
    let m = a.transpose().kronecker(&a.transpose()) - DMatrix::<f64>::identity(n * n, n * n);
    solve_vec(
        m,
        q,
        n,
        "discrete Lyapunov operator (A has eigenvalues λiλj = 1)",
    )
}

fn solve_vec(
    m: DMatrix<f64>,
    q: &DMatrix<f64>,
    n: usize,
    what: &'static str,
) -> Result<DMatrix<f64>, ModelError> {
    let rhs = DVector::from_iterator(n * n, q.iter().map(|v| -v));
    let x = m.lu().solve(&rhs).ok_or(ModelError::Singular { what })?;
    let x = DMatrix::from_column_slice(n, n, x.as_slice());
    check_finite(&x, what)?;
    Ok(symmetrise(&x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenvalues_of_a_rotation_are_a_conjugate_pair() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, -2.0, 2.0, 0.0]);
        let ev = eigenvalues(&a).unwrap();
        assert!((ev[0] - Complex::new(0.0, -2.0)).norm() < 1e-12);
        assert!((ev[1] - Complex::new(0.0, 2.0)).norm() < 1e-12);
    }

    #[test]
    fn eigenvalues_reject_nan_instead_of_hanging() {
        let a = DMatrix::from_row_slice(2, 2, &[f64::NAN, 0.0, 0.0, 1.0]);
        assert!(matches!(eigenvalues(&a), Err(ModelError::NonFinite { .. })));
    }

    #[test]
    fn lyapunov_solutions_satisfy_their_equations() {
        let a = DMatrix::from_row_slice(3, 3, &[-1.0, 2.0, 0.0, 0.0, -3.0, 1.0, 0.5, 0.0, -2.0]);
        let q = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 2.0, 3.0]));
        let x = lyapunov_continuous(&a, &q).unwrap();
        assert!((a.transpose() * &x + &x * &a + &q).norm() < 1e-12);
        let ad = &a * 0.3;
        let x = lyapunov_discrete(&ad, &q).unwrap();
        assert!((ad.transpose() * &x * &ad - &x + &q).norm() < 1e-12);
    }

    #[test]
    fn pbh_finds_an_uncontrollable_mode() {
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, -1.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        assert!(pbh_deficient(&a, &b, Complex::new(2.0, 0.0), false));
        assert!(!pbh_deficient(&a, &b, Complex::new(-1.0, 0.0), false));
    }
}
