//! Zero-order-hold discretisation (MATLAB's `c2d`, used by the seed for (6.8)).
//!
//! With the input held constant over each sample, ẋ = Ax + Bu becomes
//! x(k+1) = A_d x(k) + B_d u(k), A_d = e^{AT}, B_d = ∫₀ᵀ e^{Aτ} dτ B. Both come from one
//! matrix exponential of the augmented matrix (Van Loan):
//!
//! ```text
//!     exp( [A B; 0 0] · T ) = [A_d B_d; 0 I]
//! ```
//!
//! The exponential is nalgebra's `Matrix::exp`, a scaling-and-squaring Padé approximant
//! (Higham 2005, orders 3…13 chosen from norm bounds); the tests here and in
//! `tests/model_numerics.rs` check it against closed forms, a Taylor series and an ODE integrator.
//! Units: `t_s` in seconds; A in 1/s, B in (state units)/(input units · s).

use nalgebra::DMatrix;

use super::ModelError;
use super::linalg::{check_finite, check_shape, check_square};

/// ZOH discretisation of (A, B) with sample time `t_s` seconds: returns (A_d, B_d).
pub fn c2d(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    t_s: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), ModelError> {
    let n = check_square(a, "c2d: a")?;
    check_shape(b, n, b.ncols(), "c2d: b (rows must match a)")?;
    check_finite(b, "c2d: b")?;
    if !(t_s.is_finite() && t_s > 0.0) {
        return Err(ModelError::SampleTime { t_s });
    }
    let m = b.ncols();
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * t_s));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * t_s));
    // Beyond this the exponential overflows for any unstable mode, and nalgebra's Padé
    // solve would meet a singular denominator: refuse instead of panicking.
    let norm = aug.norm();
    if norm > 1e12 {
        return Err(ModelError::OutOfRange {
            what: "c2d",
            reason: format!("‖[A B]·T‖ = {norm:.3e} is too large to exponentiate"),
        });
    }
    let e = aug.exp();
    check_finite(&e, "c2d: matrix exponential (A·T too large)")?;
    let a_d = e.view((0, 0), (n, n)).into_owned();
    let b_d = e.view((0, n), (n, m)).into_owned();
    Ok((a_d, b_d))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_first_order_lag() {
        // ẋ = −2x + 3u: a_d = e^{−2T}, b_d = 3(1 − e^{−2T})/2.
        let t = 0.1;
        let (ad, bd) = c2d(
            &DMatrix::from_element(1, 1, -2.0),
            &DMatrix::from_element(1, 1, 3.0),
            t,
        )
        .unwrap();
        assert!((ad[(0, 0)] - (-2.0 * t).exp()).abs() < 1e-15);
        assert!((bd[(0, 0)] - 1.5 * (1.0 - (-2.0 * t).exp())).abs() < 1e-15);
    }

    #[test]
    fn double_integrator() {
        let t = 0.1;
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let (ad, bd) = c2d(&a, &b, t).unwrap();
        let ad_ref = DMatrix::from_row_slice(2, 2, &[1.0, t, 0.0, 1.0]);
        let bd_ref = DMatrix::from_row_slice(2, 1, &[t * t / 2.0, t]);
        assert!((ad - ad_ref).norm() < 1e-15);
        assert!((bd - bd_ref).norm() < 1e-15);
    }

    #[test]
    fn rejects_bad_input() {
        let a = DMatrix::from_element(2, 2, 0.0);
        let b = DMatrix::from_element(3, 1, 0.0);
        assert!(matches!(
            c2d(&a, &b, 0.1),
            Err(ModelError::Dimension { .. })
        ));
        let b = DMatrix::from_element(2, 1, 0.0);
        assert!(matches!(
            c2d(&a, &b, 0.0),
            Err(ModelError::SampleTime { .. })
        ));
        assert!(matches!(
            c2d(&a, &b, f64::NAN),
            Err(ModelError::SampleTime { .. })
        ));
        let a = DMatrix::from_element(2, 2, f64::INFINITY);
        assert!(matches!(
            c2d(&a, &b, 0.1),
            Err(ModelError::NonFinite { .. })
        ));
    }
}
