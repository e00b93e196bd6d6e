//! The off-board LQR/LQI (4.12) closed around the linear hover model (4.7a) and around a
//! nonlinear rigid body: stable, removes step errors, LQI removes the steady-state error of
//! a thrust bias, anti-windup stops integrating into saturation, any yaw works.

use cfswarm::control::{
    LqrConfig, Measured, OffboardLqr, OffboardStatus, RateThrust, Reference, design,
};
use cfswarm::model::{c2d, hover_model};
use cfswarm::vehicle::VehicleParams;
use nalgebra::{DMatrix, DVector, Rotation3, Vector3};

fn no_integral() -> LqrConfig {
    LqrConfig {
        integral: false,
        ..LqrConfig::default()
    }
}

/// Fly the linear hover model (ZOH at the control rate) from `s0` towards `reference` for
/// `seconds`; the plant really gets `thrust_gain`·command + `thrust_bias_n` (thrust-map,
/// mass or battery errors).
fn fly_linear(
    cfg: &LqrConfig,
    s0: [f64; 9],
    reference: Reference,
    seconds: f64,
    thrust_gain: f64,
    thrust_bias_n: f64,
) -> (Vec<DVector<f64>>, OffboardLqr) {
    let v = VehicleParams::default();
    let hover = hover_model(&v);
    let dt = cfg.period_s();
    let (ad, bd) = c2d(&hover.a, &hover.b, dt).unwrap();
    let mut ctl = OffboardLqr::new(&v, cfg).unwrap();
    let mut s = DVector::from_row_slice(&s0);
    let mut traj = vec![s.clone()];
    for _ in 0..(seconds / dt).round() as usize {
        let meas = Measured {
            position_m: [s[0], s[1], s[2]],
            velocity_mps: [s[3], s[4], s[5]],
            attitude_rad: [s[6], s[7], s[8]],
        };
        let out = ctl.step(&meas, &reference, dt);
        let c = out.command;
        let du = DVector::from_row_slice(&[
            thrust_gain * c.thrust_n + thrust_bias_n - v.hover_thrust_n(),
            c.roll_rate_radps,
            c.pitch_rate_radps,
            c.yaw_rate_radps,
        ]);
        s = &ad * &s + &bd * du;
        traj.push(s.clone());
    }
    (traj, ctl)
}

#[test]
fn default_design_is_stable_in_continuous_time_and_at_the_control_rate() {
    for cfg in [LqrConfig::default(), no_integral()] {
        let d = design(&VehicleParams::default(), &cfg).unwrap();
        let slowest = d.closed_loop.iter().map(|l| l.re).fold(f64::MIN, f64::max);
        assert!(slowest < -0.3, "slowest closed-loop pole {slowest}");
        assert!(d.sampled_spectral_radius < 1.0);
        assert!(d.solution.residual < 1e-9);
        println!(
            "integral = {}: slowest pole {slowest:.3} /s, sampled radius {:.4}, K =\n{:.4}",
            cfg.integral, d.sampled_spectral_radius, d.solution.k
        );
    }
}

#[test]
fn lqr_removes_a_step_error_on_the_linear_hover_model() {
    let reference = Reference {
        position_m: [0.0, 0.0, 0.7],
        yaw_rad: 0.3,
        ..Default::default()
    };
    for cfg in [LqrConfig::default(), no_integral()] {
        let s0 = [0.3, -0.2, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let (traj, _) = fly_linear(&cfg, s0, reference, 12.0, 1.0, 0.0);
        let end = traj.last().unwrap();
        for (i, r) in [(0, 0.0), (1, 0.0), (2, 0.7), (8, 0.3)] {
            assert!(
                (end[i] - r).abs() < 1e-3,
                "integral {}: state {i} ends at {}",
                cfg.integral,
                end[i]
            );
        }
        // Height step 0.4 → 0.7 m: overshoot under 15 mm, inside ±2 cm for good after 2 s.
        let z_max = traj.iter().map(|s| s[2]).fold(f64::MIN, f64::max);
        let settle = traj
            .iter()
            .rposition(|s| (s[2] - 0.7).abs() >= 0.02)
            .unwrap_or(0);
        println!(
            "integral {}: 0.3 m height step overshoot {:.1} mm, 2 cm settling {:.2} s",
            cfg.integral,
            (z_max - 0.7) * 1e3,
            settle as f64 * cfg.period_s()
        );
        assert!(z_max < 0.7 + 0.015, "overshoot to {z_max}");
        assert!(settle as f64 * cfg.period_s() < 2.0);
    }
}

#[test]
fn lqi_removes_the_steady_state_error_of_a_thrust_bias() {
    let reference = Reference {
        position_m: [0.2, -0.1, 0.5],
        yaw_rad: 0.0,
        ..Default::default()
    };
    let s0 = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    // A constant −25 mN (≈ 9 % of hover) thrust bias, then a 92 % thrust-map gain error.
    for (gain, bias) in [(1.0, -0.025), (0.92, 0.0)] {
        let (lqr, _) = fly_linear(&no_integral(), s0, reference, 30.0, gain, bias);
        let (lqi, ctl) = fly_linear(&LqrConfig::default(), s0, reference, 30.0, gain, bias);
        let e_lqr = lqr.last().unwrap()[2] - 0.5;
        let e_lqi = lqi.last().unwrap()[2] - 0.5;
        println!(
            "thrust ×{gain} {bias:+} N: steady-state height error LQR {:.1} mm, LQI {:.3} mm",
            e_lqr * 1e3,
            e_lqi * 1e3
        );
        assert!(e_lqr < -0.02, "LQR alone should sag: {e_lqr}");
        assert!(e_lqi.abs() < 1e-3, "LQI should remove it: {e_lqi}");
        let end = lqi.last().unwrap();
        assert!((end[0] - 0.2).abs() < 1e-3 && (end[1] + 0.1).abs() < 1e-3);
        assert!(ctl.integral_ms()[2] < 0.0);
    }
}

#[test]
fn integrators_do_not_wind_up_while_an_output_is_saturated() {
    let cfg = LqrConfig {
        thrust_max_n: 0.30,
        ..LqrConfig::default()
    };
    let v = VehicleParams::default();
    let mut ctl = OffboardLqr::new(&v, &cfg).unwrap();
    // Held 0.5 m below the reference: thrust wants more than 0.30 N.
    let meas = Measured {
        position_m: [0.0, 0.0, 0.0],
        ..Measured::default()
    };
    let reference = Reference {
        position_m: [0.0, 0.0, 0.5],
        yaw_rad: 0.0,
        ..Default::default()
    };
    for _ in 0..500 {
        let out = ctl.step(&meas, &reference, 0.01);
        assert_eq!(out.status, OffboardStatus::Saturated);
        assert!(out.saturated[0] && (out.command.thrust_n - 0.30).abs() < 1e-12);
    }
    assert_eq!(ctl.integral_ms()[2], 0.0);
    // Unsaturated (1 cm low): the integral builds up, to at most the clamp.
    let meas = Measured {
        position_m: [0.0, 0.0, 0.49],
        ..Measured::default()
    };
    for _ in 0..10_000 {
        ctl.step(&meas, &reference, 0.01);
    }
    let z = ctl.integral_ms()[2];
    assert!(z < 0.0 && z >= -cfg.integral_limit_ms, "{z}");
}

/// Nonlinear rigid body (4.1) with an ideal rate loop: the commanded body rates hold, and
/// the yaw angle follows the commanded yaw-angle rate (what the firmware's yaw loop does).
fn fly_nonlinear(s0: [f64; 9], reference: Reference, seconds: f64) -> [f64; 9] {
    let v = VehicleParams::default();
    let cfg = LqrConfig::default();
    let mut ctl = OffboardLqr::new(&v, &cfg).unwrap();
    let (dt, sub) = (cfg.period_s(), 10);
    let mut s = s0;
    for _ in 0..(seconds / dt).round() as usize {
        let meas = Measured {
            position_m: [s[0], s[1], s[2]],
            velocity_mps: [s[3], s[4], s[5]],
            attitude_rad: [s[6], s[7], s[8]],
        };
        let RateThrust {
            thrust_n,
            roll_rate_radps: wx,
            pitch_rate_radps: wy,
            yaw_rate_radps: yaw_dot,
        } = ctl.step(&meas, &reference, dt).command;
        let h = dt / sub as f64;
        for _ in 0..sub {
            let (roll, pitch, yaw) = (s[6], s[7], s[8]);
            let rot = Rotation3::from_euler_angles(roll, pitch, yaw);
            let acc =
                rot * Vector3::new(0.0, 0.0, thrust_n / v.mass_kg) - Vector3::z() * v.gravity_mps2;
            // Invert ω_x = φ̇ − sin θ ψ̇, ω_y = cos φ θ̇ + sin φ cos θ ψ̇ (4.2).
            let roll_dot = wx + pitch.sin() * yaw_dot;
            let pitch_dot = (wy - roll.sin() * pitch.cos() * yaw_dot) / roll.cos();
            for i in 0..3 {
                s[i] += h * s[3 + i];
                s[3 + i] += h * acc[i];
            }
            s[6] += h * roll_dot;
            s[7] += h * pitch_dot;
            s[8] += h * yaw_dot;
        }
    }
    s
}

#[test]
fn converges_on_the_nonlinear_rigid_body_at_any_yaw() {
    let half_pi = std::f64::consts::FRAC_PI_2;
    for (yaw0, yaw_ref) in [(half_pi, half_pi), (0.0, 1.0), (-2.5, 2.5)] {
        let s0 = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, yaw0];
        let reference = Reference {
            position_m: [0.5, -0.3, 0.8],
            yaw_rad: yaw_ref,
            ..Default::default()
        };
        let s = fly_nonlinear(s0, reference, 10.0);
        let err = DMatrix::from_row_slice(1, 3, &[s[0] - 0.5, s[1] + 0.3, s[2] - 0.8]).norm();
        let yaw_err = (s[8] - yaw_ref).sin().abs();
        assert!(
            err < 0.01 && yaw_err < 0.01,
            "yaw {yaw0} → {yaw_ref}: end {s:?}"
        );
    }
}
