//! The outer-loop hover model (4.7a)/(4.8a): the rigid body of (4.1) linearised about hover
//! (ṗ = 0, ψ = 0, f_total = mg (4.5)), with the on-board rate loop assumed infinitely fast
//! so that the body rates ω are inputs.
//!
//! States (SI, world frame x forward, y left, z up; Euler angles roll, pitch, yaw in rad):
//! `[x, y, z, vx, vy, vz, roll, pitch, yaw]`. Inputs: `[δf_total (N), ω_x, ω_y, ω_z (rad/s)]`
//! with δf_total the thrust on top of the hover thrust mg.
//!
//! Signs (checked against the nonlinear rigid body in `tests/model_hover.rs`): positive pitch
//! tilts the thrust vector towards +x (ẍ = g·pitch); positive roll tilts it towards −y
//! (ÿ = −g·roll). At ψ = 0 the Euler rates equal the body rates (T(0) = I in (4.2)).
//! Linear drag (`VehicleParams::drag_n_per_mps`, 0 by default as in the seed) adds −(d/m)·v.

use nalgebra::DMatrix;

use super::StateSpace;
use crate::vehicle::VehicleParams;

/// State indices of the hover model (also the first nine states of the on-board model).
pub mod idx {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const Z: usize = 2;
    pub const VX: usize = 3;
    pub const VY: usize = 4;
    pub const VZ: usize = 5;
    pub const ROLL: usize = 6;
    pub const PITCH: usize = 7;
    pub const YAW: usize = 8;
    /// Input indices.
    pub const U_THRUST: usize = 0;
    pub const U_RATE_X: usize = 1;
    pub const U_RATE_Y: usize = 2;
    pub const U_RATE_Z: usize = 3;
}

/// State names (with units) of the hover model.
pub const HOVER_STATES: [&str; 9] = [
    "x_m",
    "y_m",
    "z_m",
    "vx_mps",
    "vy_mps",
    "vz_mps",
    "roll_rad",
    "pitch_rad",
    "yaw_rad",
];

/// Input names (with units) of the hover model.
pub const HOVER_INPUTS: [&str; 4] = [
    "thrust_dev_n",
    "rate_x_radps",
    "rate_y_radps",
    "rate_z_radps",
];

/// The 9-state outer model (4.7a) with the matrices of (4.8a), from mass, gravity and drag.
pub fn hover_model(vehicle: &VehicleParams) -> StateSpace {
    use idx::*;
    let g = vehicle.gravity_mps2;
    let m = vehicle.mass_kg;
    let drag = vehicle.drag_n_per_mps / m;
    let mut a = DMatrix::<f64>::zeros(9, 9);
    let mut b = DMatrix::<f64>::zeros(9, 4);
    // (4.8a) rows 1–3: ṗ = v.
    a[(X, VX)] = 1.0;
    a[(Y, VY)] = 1.0;
    a[(Z, VZ)] = 1.0;
    // (4.8a) rows 4–5: the tilted thrust mg·R e_z, linearised: ẍ = g·pitch, ÿ = −g·roll.
    a[(VX, PITCH)] = g;
    a[(VY, ROLL)] = -g;
    for v in [VX, VY, VZ] {
        a[(v, v)] = -drag;
    }
    // (4.8a) B: z̈ = δf/m; ψ̇ = ω (T(0) = I).
    b[(VZ, U_THRUST)] = 1.0 / m;
    b[(ROLL, U_RATE_X)] = 1.0;
    b[(PITCH, U_RATE_Y)] = 1.0;
    b[(YAW, U_RATE_Z)] = 1.0;
    StateSpace {
        a,
        b,
        c: DMatrix::identity(9, 9),
        states: HOVER_STATES.to_vec(),
        inputs: HOVER_INPUTS.to_vec(),
        outputs: HOVER_STATES.to_vec(),
    }
}
