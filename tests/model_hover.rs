//! The hover model (4.7a)/(4.8a) is the Jacobian of the nonlinear rigid body (4.1)/(4.2) at
//! hover, and its signs are the physical ones (z up): positive pitch accelerates +x,
//! positive roll accelerates −y.

use cfswarm::model::hover::idx;
use cfswarm::model::hover_model;
use cfswarm::vehicle::VehicleParams;
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

/// Nonlinear translational + attitude kinematics: state [p, v, (roll, pitch, yaw)],
/// input [total thrust − mg, body rates ω]. Written from (4.1a), (4.1b) with ZYX Euler angles.
fn rigid_body(vehicle: &VehicleParams, s: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
    let (m, g) = (vehicle.mass_kg, vehicle.gravity_mps2);
    let (roll, pitch, yaw) = (s[6], s[7], s[8]);
    let rot = Rotation3::from_euler_angles(roll, pitch, yaw); // R = Rz(yaw) Ry(pitch) Rx(roll)
    let thrust = m * g + u[0];
    let acc = rot * Vector3::new(0.0, 0.0, thrust / m) - Vector3::new(0.0, 0.0, g);
    // ω = T(ψ) ψ̇ (4.2) ⇒ ψ̇ = T⁻¹ ω.
    let (sr, cr, sp, cp) = (roll.sin(), roll.cos(), pitch.sin(), pitch.cos());
    let t = Matrix3::new(1.0, 0.0, -sp, 0.0, cr, sr * cp, 0.0, -sr, cr * cp);
    let euler_rate = t.try_inverse().unwrap() * Vector3::new(u[1], u[2], u[3]);
    let mut ds = DVector::zeros(9);
    for i in 0..3 {
        ds[i] = s[3 + i];
        ds[3 + i] = acc[i];
        ds[6 + i] = euler_rate[i];
    }
    ds
}

#[test]
fn hover_model_is_the_rigid_body_jacobian() {
    let v = VehicleParams::default();
    let lin = hover_model(&v);
    let (s0, u0) = (DVector::zeros(9), DVector::zeros(4));
    let h = 1e-6;
    let mut a = DMatrix::zeros(9, 9);
    let mut b = DMatrix::zeros(9, 4);
    for j in 0..9 {
        let mut e = DVector::zeros(9);
        e[j] = h;
        let col = (rigid_body(&v, &(&s0 + &e), &u0) - rigid_body(&v, &(&s0 - &e), &u0)) / (2.0 * h);
        a.set_column(j, &col);
    }
    for j in 0..4 {
        let mut e = DVector::zeros(4);
        e[j] = h;
        let col = (rigid_body(&v, &s0, &(&u0 + &e)) - rigid_body(&v, &s0, &(&u0 - &e))) / (2.0 * h);
        b.set_column(j, &col);
    }
    assert!(
        (&lin.a - &a).norm() < 1e-6,
        "A =\n{}\nJacobian =\n{}",
        lin.a,
        a
    );
    assert!(
        (&lin.b - &b).norm() < 1e-6,
        "B =\n{}\nJacobian =\n{}",
        lin.b,
        b
    );
}

#[test]
fn pitch_accelerates_forward_and_roll_accelerates_right() {
    let v = VehicleParams::default();
    let lin = hover_model(&v);
    let mut s = DVector::zeros(9);
    s[idx::PITCH] = 0.1;
    let ds = &lin.a * &s;
    assert!(ds[idx::VX] > 0.9 && ds[idx::VY] == 0.0);
    let mut s = DVector::zeros(9);
    s[idx::ROLL] = 0.1;
    let ds = &lin.a * &s;
    assert!(ds[idx::VY] < -0.9 && ds[idx::VX] == 0.0);
    // Extra thrust climbs at 1/m per newton.
    assert!((lin.b[(idx::VZ, idx::U_THRUST)] - 1.0 / v.mass_kg).abs() < 1e-12);
    assert_eq!(lin.states[idx::PITCH], "pitch_rad");
}
