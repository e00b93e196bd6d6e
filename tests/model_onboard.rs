//! The 16-state on-board model (4.9): stable except the two velocity → position integrators
//! the seed names, and its eigenvalues are the roots of the loop polynomials derived by hand
//! from the firmware cascade (an independent check of the matrix assembly).

use cfswarm::model::onboard::{idx, newtons_per_thrust_unit};
use cfswarm::model::{onboard_model, step_response};
use cfswarm::vehicle::{FirmwareGains, VehicleParams};
use nalgebra::Complex;

/// Evaluate a polynomial (highest power first) at `s`.
fn poly(c: &[f64], s: Complex<f64>) -> Complex<f64> {
    c.iter().fold(Complex::new(0.0, 0.0), |acc, &k| acc * s + k)
}

#[test]
fn eigenvalues_are_stable_except_the_two_position_integrators() {
    let m = onboard_model(&VehicleParams::default(), &FirmwareGains::default());
    assert_eq!((m.a.nrows(), m.b.ncols(), m.c.nrows()), (16, 4, 9));
    let ev = m.eigenvalues().unwrap();
    let zeros = ev.iter().filter(|l| l.norm() < 1e-9).count();
    assert_eq!(zeros, 2, "eigenvalues {ev:?}");
    let slowest = ev
        .iter()
        .filter(|l| l.norm() >= 1e-9)
        .map(|l| l.re)
        .fold(f64::MIN, f64::max);
    assert!(slowest < -0.03, "slowest stable mode {slowest}");
    for l in &ev {
        println!("λ = {:+.5} {:+.5}i", l.re, l.im);
    }
    // The zero modes are x and y: a constant position offset is an equilibrium.
    let mut s = nalgebra::DVector::zeros(16);
    s[0] = 1.0;
    s[1] = -2.0;
    assert!((&m.a * &s).norm() < 1e-15);
}

#[test]
fn eigenvalues_are_roots_of_the_hand_derived_loop_polynomials() {
    let (v, gn) = (VehicleParams::default(), FirmwareGains::default());
    let m = onboard_model(&v, &gn);
    let g = v.gravity_mps2;
    let c = std::f64::consts::PI / 180.0;
    // x and y: L = g·c·(Kvp s + Kvi)(Kap s + Kai) / (s²(s² + Kap s + Kai)).
    let (kvp, kvi, kap, kai) = (gn.vel_xy.kp, gn.vel_xy.ki, gn.att_rp.kp, gn.att_rp.ki);
    let p_xy = [
        1.0,
        kap,
        kai + g * c * kvp * kap,
        g * c * (kvp * kai + kvi * kap),
        g * c * kvi * kai,
    ];
    // z: κ = thrust_scale·N-per-unit/m; s⁴ + κKvzp s³ + κ(Kvzi + Kvzp Kzp)s² + κ(Kvzp Kzi + Kvzi Kzp)s + κKvzi Kzi.
    let kappa = gn.thrust_scale * newtons_per_thrust_unit(&v) / v.mass_kg;
    let (kzp, kzi, kwp, kwi) = (gn.pos_z.kp, gn.pos_z.ki, gn.vel_z.kp, gn.vel_z.ki);
    let p_z = [
        1.0,
        kappa * kwp,
        kappa * (kwi + kwp * kzp),
        kappa * (kwp * kzi + kwi * kzp),
        kappa * kwi * kzi,
    ];
    // yaw: s² + (Kyp s + Kyi)/(1 + Kyd).
    let kd1 = 1.0 + gn.att_yaw.kd;
    let p_yaw = [1.0, gn.att_yaw.kp / kd1, gn.att_yaw.ki / kd1];
    let ev = m.eigenvalues().unwrap();
    let (mut n_xy, mut n_z, mut n_yaw, mut n_0) = (0, 0, 0, 0);
    for l in &ev {
        let scale = 1.0 + l.norm().powi(4);
        if l.norm() < 1e-9 {
            n_0 += 1;
        } else if poly(&p_xy, *l).norm() < 1e-7 * scale {
            n_xy += 1;
        } else if poly(&p_z, *l).norm() < 1e-7 * scale {
            n_z += 1;
        } else if poly(&p_yaw, *l).norm() < 1e-7 * scale {
            n_yaw += 1;
        } else {
            panic!("eigenvalue {l} is a root of no loop polynomial");
        }
    }
    assert_eq!((n_0, n_xy, n_z, n_yaw), (2, 8, 4, 2));
}

#[test]
fn references_are_tracked_with_zero_steady_state_error() {
    let m = onboard_model(&VehicleParams::default(), &FirmwareGains::default());
    let d = m.discretise(0.01).unwrap();
    for (input, state) in [
        (idx::U_Z_REF, 2),
        (idx::U_VX_REF, 3),
        (idx::U_VY_REF, 4),
        (idx::U_YAW_REF, 8),
    ] {
        // 200 s covers the slowest mode (≈ −0.04 /s) many times over.
        let xs = step_response(&d, input, 0.5, 20_000).unwrap();
        let last = xs.last().unwrap();
        assert!(
            (last[state] - 0.5).abs() < 1e-4,
            "input {input}: state {state} ends at {}",
            last[state]
        );
        // Tilt returns to level.
        assert!(last[6].abs() < 1e-6 && last[7].abs() < 1e-6);
    }
}
