//! The height part of each mode's closed loop, driven by the height reference: what the live
//! model check (`mission::core::model_check`) predicts a drone's height with, from take-off
//! on. Both are exact sub-systems of the full loops — the height decouples from x/y and yaw
//! at hover in (4.7a), and so in both closed loops:
//!
//! - on board (4.9): [z, vz, ξ_z, ξ_vz], the firmware's position-z and velocity-z PIs
//!   (Figure 4.3), input z_ref ([`onboard_height_loop`]);
//! - off board: [z, vz] under the LQR's thrust row (4.12), δf = −K_z (z − z_ref) − K_vz·vz,
//!   input z_ref ([`offboard_height_loop`]). With LQI the integral is held: the controller
//!   gates it by speed (`control::offboard`), and a held ζ only cancels a quasi-static bias —
//!   exactly the mismatch (an unmodelled weight) the check is there to see.
//!
//! Units SI: m, m/s, N; states named as in [`super::hover`] and [`super::onboard`].

use nalgebra::DMatrix;

use super::hover::{hover_model, idx as h};
use super::onboard::{idx as o, onboard_model_with_thrust_slope};
use super::planning::axis_chain;
use super::{ModelError, StateSpace};
use crate::vehicle::{FirmwareGains, VehicleParams};

/// The on-board height loop [z, vz, ξ_z, ξ_vz] (input z_ref) of (4.9), the thrust map
/// linearised at hover to `newtons_per_unit`.
pub fn onboard_height_loop(
    vehicle: &VehicleParams,
    gains: &FirmwareGains,
    newtons_per_unit: f64,
) -> Result<StateSpace, ModelError> {
    let full = onboard_model_with_thrust_slope(vehicle, gains, newtons_per_unit);
    let chain = [h::Z, h::VZ, o::XI_Z, o::XI_VZ];
    let (a, b) = axis_chain(&full, &chain, o::U_Z_REF, "z")?;
    Ok(StateSpace {
        c: DMatrix::identity(4, 4),
        a,
        b,
        states: vec!["z_m", "vz_mps", "xi_z_ms", "xi_vz_m"],
        inputs: vec!["z_ref_m"],
        outputs: vec!["z_m", "vz_mps", "xi_z_ms", "xi_vz_m"],
    })
}

/// The off-board height loop [z, vz] (input z_ref) under the LQR gain `k` (4 × 9 or 4 × 12,
/// `control::offboard::design`'s order; the integral column is held, module docs).
pub fn offboard_height_loop(
    vehicle: &VehicleParams,
    k: &DMatrix<f64>,
) -> Result<StateSpace, ModelError> {
    if k.nrows() != 4 || !(k.ncols() == 9 || k.ncols() == 12) {
        return Err(ModelError::Dimension {
            what: "off-board LQR gain",
            expected: "4 × 9 or 4 × 12".into(),
            got: format!("{} × {}", k.nrows(), k.ncols()),
        });
    }
    if k.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::NonFinite {
            what: "off-board LQR gain",
        });
    }
    let hover = hover_model(vehicle);
    let per_n = hover.b[(h::VZ, h::U_THRUST)];
    let (kz, kvz) = (k[(h::U_THRUST, h::Z)], k[(h::U_THRUST, h::VZ)]);
    let a = DMatrix::from_row_slice(
        2,
        2,
        &[0.0, 1.0, -per_n * kz, hover.a[(h::VZ, h::VZ)] - per_n * kvz],
    );
    let b = DMatrix::from_row_slice(2, 1, &[0.0, per_n * kz]);
    Ok(StateSpace {
        c: DMatrix::identity(2, 2),
        a,
        b,
        states: vec!["z_m", "vz_mps"],
        inputs: vec!["z_ref_m"],
        outputs: vec!["z_m", "vz_mps"],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::onboard::newtons_per_thrust_unit;

    /// Both loops settle on the reference: unit static gain from z_ref to z.
    #[test]
    fn both_height_loops_reach_the_reference() {
        let v = VehicleParams::default();
        let on = onboard_height_loop(&v, &FirmwareGains::default(), newtons_per_thrust_unit(&v))
            .unwrap();
        let mut k = DMatrix::<f64>::zeros(4, 9);
        k[(h::U_THRUST, h::Z)] = 0.2;
        k[(h::U_THRUST, h::VZ)] = 0.1;
        let off = offboard_height_loop(&v, &k).unwrap();
        for m in [on, off] {
            let d = m.discretise(0.01).unwrap();
            let n = d.a_d.nrows();
            let mut x = nalgebra::DVector::<f64>::zeros(n);
            for _ in 0..3000 {
                x = &d.a_d * &x + &d.b_d * nalgebra::DVector::from_element(1, 0.5);
            }
            assert!((x[0] - 0.5).abs() < 1e-3, "{x}");
        }
    }
}
