//! c2d, DARE and CARE against closed forms, an ODE integrator, plain Riccati recursion and
//! reference values computed with SciPy 1.17 (`scipy.linalg.solve_discrete_are` /
//! `solve_continuous_are`, K = (R + BᵀPB)⁻¹BᵀPA resp. R⁻¹BᵀP, printed with `repr(float)`).

use cfswarm::model::{
    ModelError, c2d, care, care_residual, dare, dare_residual, hover_model, max_real_part,
    spectral_radius,
};
use cfswarm::vehicle::VehicleParams;
use nalgebra::{DMatrix, DVector};

fn m(r: usize, c: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(r, c, v)
}

fn diag(v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_row_slice(v))
}

/// Classic RK4 of ẋ = Ax + Bu over `t` with constant u, in `n` substeps.
fn rk4(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    x0: &DVector<f64>,
    u: &DVector<f64>,
    t: f64,
    n: usize,
) -> DVector<f64> {
    let h = t / n as f64;
    let f = |x: &DVector<f64>| a * x + b * u;
    let mut x = x0.clone();
    for _ in 0..n {
        let k1 = f(&x);
        let k2 = f(&(&x + &k1 * (h / 2.0)));
        let k3 = f(&(&x + &k2 * (h / 2.0)));
        let k4 = f(&(&x + &k3 * h));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    x
}

#[test]
fn c2d_of_a_rotation_is_a_rotation() {
    // A = [0 −w; w 0], B = I: A_d = R(wT), B_d = (1/w)[sin, cos − 1; 1 − cos, sin].
    let (w, t) = (3.0, 0.7);
    let (ad, bd) = c2d(&m(2, 2, &[0.0, -w, w, 0.0]), &DMatrix::identity(2, 2), t).unwrap();
    let (s, c) = (w * t).sin_cos();
    assert!((ad - m(2, 2, &[c, -s, s, c])).norm() < 1e-14);
    assert!((bd - m(2, 2, &[s, c - 1.0, 1.0 - c, s]) / w).norm() < 1e-14);
}

#[test]
fn c2d_agrees_with_an_ode_integrator_on_the_hover_model_and_a_stiff_system() {
    let hover = hover_model(&VehicleParams::default());
    let x0 = DVector::from_fn(9, |i, _| 0.1 * (i as f64 + 1.0));
    let u = DVector::from_row_slice(&[0.05, 0.3, -0.2, 0.1]);
    let (ad, bd) = c2d(&hover.a, &hover.b, 0.1).unwrap();
    let x_rk = rk4(&hover.a, &hover.b, &x0, &u, 0.1, 1000);
    assert!((&ad * &x0 + &bd * &u - x_rk).norm() < 1e-12);

    // A large-norm (‖A·T‖ ≈ 60) system exercises scaling and squaring.
    let a = m(3, 3, &[-50.0, 20.0, 0.0, -20.0, -50.0, 5.0, 1.0, 0.0, -2.0]);
    let b = m(3, 1, &[1.0, 0.0, 2.0]);
    let x0 = DVector::from_row_slice(&[1.0, -1.0, 0.5]);
    let u = DVector::from_row_slice(&[0.7]);
    let (ad, bd) = c2d(&a, &b, 1.0).unwrap();
    let x_rk = rk4(&a, &b, &x0, &u, 1.0, 20_000);
    assert!((&ad * &x0 + &bd * &u - x_rk).norm() < 1e-10);
}

#[test]
fn c2d_refuses_absurd_input_instead_of_panicking() {
    let a = m(1, 1, &[1e300]);
    let b = m(1, 1, &[1.0]);
    assert!(matches!(
        c2d(&a, &b, 1.0),
        Err(ModelError::OutOfRange { .. })
    ));
}

#[test]
fn dare_matches_scipy_on_the_seed_weights_for_a_double_integrator() {
    let t = 0.1;
    let a = m(2, 2, &[1.0, t, 0.0, 1.0]);
    let b = m(2, 1, &[t * t / 2.0, t]);
    let (q, r) = (diag(&[10.0, 15.0]), m(1, 1, &[13.0]));
    let s = dare(&a, &b, &q, &r).unwrap();
    let p_ref = m(
        2,
        2,
        &[
            199.57999510057093,
            114.18187246669197,
            114.18187246669197,
            229.67508185143018,
        ],
    );
    let k_ref = m(1, 2, &[0.8054067131666421, 1.6074306786776595]);
    assert!((&s.p - p_ref).norm() < 1e-9 * s.p.norm());
    assert!((&s.k - k_ref).norm() < 1e-10);
    assert!(s.residual < 1e-9 && dare_residual(&a, &b, &q, &r, &s.p) < 1e-9);
    println!(
        "DARE double integrator: {} doubling steps, residual {:.2e}",
        s.iterations, s.residual
    );
}

#[test]
fn dare_matches_scipy_and_plain_riccati_recursion_on_an_unstable_coupled_system() {
    let a = m(
        4,
        4,
        &[
            1.1, 0.2, 0.0, 0.05, 0.0, 0.9, 0.3, 0.0, 0.1, 0.0, 0.7, 0.2, 0.0, 0.05, 0.0, 1.02,
        ],
    );
    let b = m(4, 2, &[0.1, 0.0, 0.0, 0.2, 0.05, 0.1, 0.0, 0.3]);
    let q = diag(&[1.0, 2.0, 0.5, 3.0]);
    let r = m(2, 2, &[1.0, 0.2, 0.2, 2.0]);
    assert!(spectral_radius(&a).unwrap() > 1.0);
    let s = dare(&a, &b, &q, &r).unwrap();
    let p_ref = m(
        4,
        4,
        &[
            20.230270876666467,
            10.927885036895315,
            5.5495796629699345,
            -0.27452503686332297,
            10.927885036895315,
            12.886788873199363,
            6.478534536682094,
            -1.3491483145279264,
            5.5495796629699345,
            6.478534536682094,
            5.79477911589526,
            -1.4122286875651313,
            -0.27452503686332297,
            -1.3491483145279264,
            -1.4122286875651313,
            10.936495161186528,
        ],
    );
    let k_ref = m(
        2,
        4,
        &[
            1.8069042611284314,
            1.0457886606942084,
            0.6174820089954587,
            -0.26977013624757845,
            0.5871696630167497,
            0.742393774042057,
            0.42847659303891256,
            0.9791426446961152,
        ],
    );
    assert!((&s.p - &p_ref).norm() < 1e-9 * p_ref.norm());
    assert!((&s.k - &k_ref).norm() < 1e-9);
    assert!(s.residual < 1e-9);
    assert!(spectral_radius(&(&a - &b * &s.k)).unwrap() < 1.0);

    // Independent: iterate P ← AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q from P = Q to a fixed point.
    let mut p = q.clone();
    for _ in 0..20_000 {
        let k = (&r + b.transpose() * &p * &b)
            .lu()
            .solve(&(b.transpose() * &p * &a))
            .unwrap();
        let next = a.transpose() * &p * &a - a.transpose() * &p * &b * k + &q;
        if (&next - &p).norm() < 1e-14 * next.norm() {
            p = next;
            break;
        }
        p = next;
    }
    assert!((&s.p - &p).norm() < 1e-9 * p.norm());
}

#[test]
fn care_matches_scipy_on_the_hover_model() {
    let hover = hover_model(&VehicleParams::default());
    let q = diag(&[10.0, 10.0, 20.0, 1.0, 1.0, 2.0, 0.5, 0.5, 0.5]);
    let r = diag(&[400.0, 1.0, 1.0, 1.0]);
    let s = care(&hover.a, &hover.b, &q, &r).unwrap();
    let mut k_ref = DMatrix::<f64>::zeros(4, 9);
    // The non-zero entries of SciPy's K (all others are below 4e-15 there).
    k_ref[(0, 2)] = 0.22360679774997966;
    k_ref[(0, 5)] = 0.13404922330807764;
    k_ref[(1, 1)] = -3.1622776601683817;
    k_ref[(1, 4)] = -2.3175913794772818;
    k_ref[(1, 6)] = 6.780202273188042;
    k_ref[(2, 0)] = 3.1622776601683746;
    k_ref[(2, 3)] = 2.3175913794772747;
    k_ref[(2, 7)] = 6.780202273188027;
    k_ref[(3, 8)] = 0.7071067811865482;
    assert!((&s.k - &k_ref).norm() < 1e-9, "K = {}", s.k);
    assert!(s.residual < 1e-9 && care_residual(&hover.a, &hover.b, &q, &r, &s.p) < 1e-9);
    assert!(max_real_part(&(&hover.a - &hover.b * &s.k)).unwrap() < 0.0);
    println!(
        "CARE hover: {} iterations, residual {:.2e}",
        s.iterations, s.residual
    );
}

#[test]
fn care_matches_scipy_on_an_unstable_coupled_system_and_its_cost_is_the_simulated_cost() {
    let a = m(
        4,
        4,
        &[
            0.2, 1.0, 0.0, 0.0, -1.0, 0.1, 0.5, 0.0, 0.0, 0.0, -0.3, 1.0, 0.4, 0.0, -1.0, 0.05,
        ],
    );
    let b = m(4, 2, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    let q = diag(&[2.0, 1.0, 3.0, 1.0]);
    let r = diag(&[0.5, 2.0]);
    let s = care(&a, &b, &q, &r).unwrap();
    let p_ref = m(
        4,
        4,
        &[
            3.1987841352795487,
            0.9139668248771197,
            -0.20790671474212447,
            0.35075777044976275,
            0.9139668248771197,
            1.2383890875715864,
            0.09114906545175099,
            0.12958705827188294,
            -0.20790671474212447,
            0.09114906545175099,
            2.901612028057516,
            0.5820788308461002,
            0.35075777044976275,
            0.12958705827188294,
            0.5820788308461002,
            2.1666746480029593,
        ],
    );
    assert!((&s.p - &p_ref).norm() < 1e-9 * p_ref.norm());
    assert!(s.residual < 1e-9);

    // Independent: ∫ xᵀQx + uᵀRu dt along the closed loop from x0 equals x0ᵀPx0 (4.12).
    let a_cl = &a - &b * &s.k;
    let x0 = DVector::from_row_slice(&[1.0, -0.5, 0.3, 0.8]);
    let (dt, mut x, mut cost) = (1e-3, x0.clone(), 0.0);
    let stage = |x: &DVector<f64>| {
        let u = -&s.k * x;
        (x.transpose() * &q * x)[(0, 0)] + (u.transpose() * &r * &u)[(0, 0)]
    };
    for _ in 0..40_000 {
        let x_next = rk4(&a_cl, &DMatrix::zeros(4, 1), &x, &DVector::zeros(1), dt, 1);
        cost += 0.5 * dt * (stage(&x) + stage(&x_next)); // trapezoid
        x = x_next;
    }
    let predicted = (x0.transpose() * &s.p * &x0)[(0, 0)];
    assert!(
        (cost - predicted).abs() < 1e-6 * predicted,
        "{cost} vs {predicted}"
    );
}
