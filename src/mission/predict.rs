//! Model-predicted response for the ladder test: the nonlinear rigid-body model (4.1) with the
//! body rates following their references instantly (the ideal inner loop the outer model (4.7a)
//! assumes), closed by the same off-board LQR/LQI as the real flight, driven by the same
//! reference sequence. This is the red curve of the seed's Figure 4.7.
//!
//! State: position m, velocity m/s (world frame, z up), Euler angles [roll, pitch, yaw] rad
//! (ZYX, R = Rz(yaw)·Ry(pitch)·Rx(roll)). Integrated with RK4 at 1 ms; the controller runs at
//! its own rate with a zero-order hold, as on the drone.

use crate::control::{LqrConfig, Measured, OffboardLqr, Reference};
use crate::vehicle::VehicleParams;

/// Integration step, s.
const STEP_S: f64 = 1e-3;

/// Rigid-body state of the prediction.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyState {
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 3],
    pub attitude_rad: [f64; 3],
}

/// Derivative of the state for total thrust `f_n` and body rates `w` (rad/s): (4.1a), and
/// ψ̇ = T(ψ)⁻¹ ω from (4.1b)/(4.2).
fn derivative(s: &[f64; 9], f_n: f64, w: [f64; 3], v: &VehicleParams) -> [f64; 9] {
    let (roll, pitch, yaw) = (s[6], s[7], s[8]);
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    let a = f_n / v.mass_kg;
    // Third column of R = Rz·Ry·Rx times the thrust along body z.
    let acc = [
        a * (cy * sp * cr + sy * sr),
        a * (sy * sp * cr - cy * sr),
        a * (cp * cr) - v.gravity_mps2,
    ];
    let drag = v.drag_n_per_mps / v.mass_kg;
    // Euler-angle rates from body rates: the inverse of T(ψ) in (4.2).
    let cp_safe = if cp.abs() < 1e-6 {
        1e-6_f64.copysign(cp)
    } else {
        cp
    };
    let roll_dot = w[0] + (sr * sp / cp_safe) * w[1] + (cr * sp / cp_safe) * w[2];
    let pitch_dot = cr * w[1] - sr * w[2];
    let yaw_dot = (sr / cp_safe) * w[1] + (cr / cp_safe) * w[2];
    [
        s[3],
        s[4],
        s[5],
        acc[0] - drag * s[3],
        acc[1] - drag * s[4],
        acc[2] - drag * s[5],
        roll_dot,
        pitch_dot,
        yaw_dot,
    ]
}

fn rk4(s: [f64; 9], f_n: f64, w: [f64; 3], v: &VehicleParams, h: f64) -> [f64; 9] {
    let add = |a: &[f64; 9], b: &[f64; 9], k: f64| -> [f64; 9] {
        std::array::from_fn(|i| a[i] + k * b[i])
    };
    let k1 = derivative(&s, f_n, w, v);
    let k2 = derivative(&add(&s, &k1, h / 2.0), f_n, w, v);
    let k3 = derivative(&add(&s, &k2, h / 2.0), f_n, w, v);
    let k4 = derivative(&add(&s, &k3, h), f_n, w, v);
    std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// Predict the closed-loop response from `start` for `duration_s`, with the reference
/// `reference_at(t)` (t from 0). Returns (t, state) at every controller tick.
pub fn predict(
    vehicle: &VehicleParams,
    lqr: &LqrConfig,
    start: BodyState,
    duration_s: f64,
    reference_at: impl Fn(f64) -> Reference,
) -> Result<Vec<(f64, BodyState)>, crate::control::ControlError> {
    let mut controller = OffboardLqr::new(vehicle, lqr)?;
    let dt = lqr.period_s();
    let substeps = ((dt / STEP_S).round() as usize).max(1);
    let h = dt / substeps as f64;
    let mut s: [f64; 9] = [
        start.position_m[0],
        start.position_m[1],
        start.position_m[2],
        start.velocity_mps[0],
        start.velocity_mps[1],
        start.velocity_mps[2],
        start.attitude_rad[0],
        start.attitude_rad[1],
        start.attitude_rad[2],
    ];
    let ticks = (duration_s / dt).ceil() as usize;
    let mut out = Vec::with_capacity(ticks + 1);
    for k in 0..=ticks {
        let t = k as f64 * dt;
        let state = BodyState {
            position_m: [s[0], s[1], s[2]],
            velocity_mps: [s[3], s[4], s[5]],
            attitude_rad: [s[6], s[7], s[8]],
        };
        out.push((t, state));
        let cmd = controller
            .step(
                &Measured {
                    position_m: state.position_m,
                    velocity_mps: state.velocity_mps,
                    attitude_rad: state.attitude_rad,
                },
                &reference_at(t),
                dt,
            )
            .command;
        let w = [
            cmd.roll_rate_radps,
            cmd.pitch_rate_radps,
            cmd.yaw_rate_radps,
        ];
        for _ in 0..substeps {
            s = rk4(s, cmd.thrust_n, w, vehicle, h);
            // The floor: the prediction cannot sink below it.
            if s[2] < 0.0 {
                s[2] = 0.0;
                s[5] = s[5].max(0.0);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_thrust_holds_and_pitch_accelerates_forward() {
        let v = VehicleParams::default();
        let hover = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let s = rk4(hover, v.hover_thrust_n(), [0.0; 3], &v, 0.01);
        assert!(s.iter().zip(hover).all(|(a, b)| (a - b).abs() < 1e-12));
        // Positive pitch (nose down) → +x acceleration g·tan-ish; positive roll → −y.
        let d = derivative(
            &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.1, 0.1, 0.0],
            v.hover_thrust_n(),
            [0.0; 3],
            &v,
        );
        assert!(d[3] > 0.9 && d[4] < -0.9, "{d:?}");
    }

    #[test]
    fn lqr_prediction_steps_height() {
        let v = VehicleParams::default();
        let cfg = LqrConfig::default();
        let start = BodyState {
            position_m: [0.0, 0.0, 0.3],
            ..Default::default()
        };
        let out = predict(&v, &cfg, start, 6.0, |t| Reference {
            position_m: [0.0, 0.0, if t < 1.0 { 0.3 } else { 0.5 }],
            yaw_rad: 0.0,
            ..Default::default()
        })
        .unwrap();
        let (_, last) = out.last().unwrap();
        assert!((last.position_m[2] - 0.5).abs() < 0.01, "{last:?}");
        assert!(last.position_m[0].abs() < 1e-6 && last.attitude_rad[2].abs() < 1e-6);
        let peak = out.iter().map(|(_, s)| s.position_m[2]).fold(0.0, f64::max);
        assert!(peak < 0.55, "peak {peak}");
    }
}
