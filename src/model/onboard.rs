//! The full on-board closed-loop model (4.9): the stock firmware's PID cascade (Figures
//! 4.3–4.5, gains of Table 1 in [`FirmwareGains`]) joined in feedback with the hover model
//! (4.7a), as the seed does with `linmod` + `connect`. The inner rate loop is taken as
//! infinitely fast, as in the seed (its outputs are the body-rate inputs of (4.7a)).
//!
//! States (16): the nine hover states (see [`super::hover`]) and seven controller integrators,
//! each the time integral of its loop's error in SI units:
//! - `xi_z_ms`      ∫(z₀ − z) dt            position-z PI (K_zp, K_zi)
//! - `xi_vz_m`      ∫(vz_ref − vz) dt       velocity-z PI (K_ztp, K_zti) → thrust
//! - `xi_vx_m`      ∫(vx₀ − vx) dt          velocity-x PI (K_xp, K_xi) → pitch target
//! - `xi_pitch_rads` ∫(θ_t − θ) dt          pitch attitude PI (K_xtp, K_xti) → ω_y
//! - `xi_vy_m`      ∫(vy₀ − vy) dt          velocity-y PI → roll target
//! - `xi_roll_rads` ∫(φ_t − φ) dt           roll attitude PI → ω_x
//! - `xi_yaw_rads`  ∫(α₀ − α) dt            yaw attitude PID (K_αp, K_αi, K_αd) → ω_z
//!
//! That is the seed's count of seven: the yaw PID's derivative acts on the measured yaw
//! (firmware: D on measurement, no filter on the attitude loop), whose rate is the input ω_z
//! itself, so ω_z = K_αp e + K_αi ξ − K_αd ω_z resolves algebraically to
//! ω_z = (K_αp e + K_αi ξ)/(1 + K_αd) and adds no state. All other loops have K_d = 0.
//!
//! Inputs (4): `[z₀ (m), vx₀ (m/s), vy₀ (m/s), α₀ (rad)]`; outputs C = [I₉ 0] (4.9).
//!
//! Firmware units converted here, from [`FirmwareGains`] and [`VehicleParams`]:
//! velocity-x/y PID outputs are degrees, attitude PIDs map degrees to deg/s; velocity-z
//! output × `thrust_scale` (1000) is 16-bit thrust, and thrust → newtons uses the linear map
//! of current firmware, 4 · `thrust_max_per_motor_n` / 65535 N per unit ([`onboard_model`]),
//! or the slope at hover of whichever map the profile chooses
//! ([`onboard_model_with_thrust_slope`], `control::ThrustMap::slope_n_per_unit`: Förster's
//! quadratic is about 9 % steeper at hover). The firmware keeps
//! pitch with the legacy sign (nose up positive): its velocity-x PID output is negated into a
//! legacy pitch target, compared with the negated pitch estimate, and its rate loop tracks
//! −gyro.y; the three negations cancel, so in true signs θ_t = +PID_vx and ω_y = PI(θ_t − θ).
//! Roll: θ-like but the velocity-y PID output is negated into the roll target (positive roll
//! accelerates −y). Limits and saturations are not part of a linear model.

use nalgebra::DMatrix;

use super::StateSpace;
use super::hover::{HOVER_STATES, hover_model, idx as h};
use crate::vehicle::{FirmwareGains, VehicleParams};

/// Full 16-state index of each controller integrator and each reference input.
pub mod idx {
    pub const XI_Z: usize = 9;
    pub const XI_VZ: usize = 10;
    pub const XI_VX: usize = 11;
    pub const XI_PITCH: usize = 12;
    pub const XI_VY: usize = 13;
    pub const XI_ROLL: usize = 14;
    pub const XI_YAW: usize = 15;
    /// Input (reference) indices.
    pub const U_Z_REF: usize = 0;
    pub const U_VX_REF: usize = 1;
    pub const U_VY_REF: usize = 2;
    pub const U_YAW_REF: usize = 3;
}

/// Names (with units) of the seven controller states, in order after the hover states.
pub const CONTROLLER_STATES: [&str; 7] = [
    "xi_z_ms",
    "xi_vz_m",
    "xi_vx_m",
    "xi_pitch_rads",
    "xi_vy_m",
    "xi_roll_rads",
    "xi_yaw_rads",
];

/// Reference inputs of the on-board model (4.9).
pub const ONBOARD_INPUTS: [&str; 4] = ["z_ref_m", "vx_ref_mps", "vy_ref_mps", "yaw_ref_rad"];

/// Newtons of total thrust per unit of 16-bit motor command (current firmware's linear map).
pub fn newtons_per_thrust_unit(vehicle: &VehicleParams) -> f64 {
    4.0 * vehicle.thrust_max_per_motor_n / 65535.0
}

/// Sign of the firmware's legacy pitch relative to the true pitch (nose down positive).
const LEGACY_PITCH: f64 = -1.0;

/// Length of a signal row: 9 plant states, 7 controller states, 4 references.
const W: usize = 20;
const R0: usize = 16;

/// A linear combination of [plant states; controller states; references].
#[derive(Clone, Copy)]
struct Sig([f64; W]);

impl Sig {
    fn zero() -> Self {
        Sig([0.0; W])
    }
    fn unit(i: usize) -> Self {
        let mut s = Self::zero();
        s.0[i] = 1.0;
        s
    }
    fn scale(self, k: f64) -> Self {
        Sig(self.0.map(|v| v * k))
    }
    fn add(self, o: Sig) -> Self {
        let mut s = self;
        for (v, w) in s.0.iter_mut().zip(o.0) {
            *v += w;
        }
        s
    }
    fn sub(self, o: Sig) -> Self {
        self.add(o.scale(-1.0))
    }
}

/// A PI(D-free) law kp·e + ki·ξ.
fn pi(kp: f64, e: Sig, ki: f64, xi: usize) -> Sig {
    e.scale(kp).add(Sig::unit(xi).scale(ki))
}

/// The 16-state on-board closed-loop model (4.9), built from the firmware's gains, with the
/// linear thrust map of current firmware.
pub fn onboard_model(vehicle: &VehicleParams, gains: &FirmwareGains) -> StateSpace {
    onboard_model_with_thrust_slope(vehicle, gains, newtons_per_thrust_unit(vehicle))
}

/// [`onboard_model`] with the thrust map linearised at hover to `newtons_per_unit` (N of
/// total thrust per unit of 16-bit command).
pub fn onboard_model_with_thrust_slope(
    vehicle: &VehicleParams,
    gains: &FirmwareGains,
    newtons_per_unit: f64,
) -> StateSpace {
    use idx::*;
    let rad = std::f64::consts::PI / 180.0;
    let deg = 1.0 / rad;
    let plant = hover_model(vehicle);
    let s = Sig::unit;
    let r = |i: usize| Sig::unit(R0 + i);

    // Height (Figure 4.3): position-z PI → vz_ref; velocity-z PI × thrust_scale → thrust units.
    let e_z = r(U_Z_REF).sub(s(h::Z));
    let vz_ref = pi(gains.pos_z.kp, e_z, gains.pos_z.ki, XI_Z);
    let e_vz = vz_ref.sub(s(h::VZ));
    let thrust_units = pi(gains.vel_z.kp, e_vz, gains.vel_z.ki, XI_VZ).scale(gains.thrust_scale);
    let thrust_n = thrust_units.scale(newtons_per_unit);

    // x (Figure 4.4): velocity-x PI (m/s → deg), negated into the legacy pitch target; the
    // attitude PI runs on legacy pitch (deg → deg/s) and the rate loop tracks −gyro.y.
    let e_vx = r(U_VX_REF).sub(s(h::VX));
    let pitch_target_legacy_deg = pi(gains.vel_xy.kp, e_vx, gains.vel_xy.ki, XI_VX).scale(-1.0);
    let pitch_legacy_deg = s(h::PITCH).scale(LEGACY_PITCH * deg);
    let e_pitch_legacy_deg = pitch_target_legacy_deg.sub(pitch_legacy_deg);
    // The integrator state is kept in true sign and radians: ξ_pitch = ∫(θ_t − θ) dt.
    let pitch_rate_legacy_dps = e_pitch_legacy_deg
        .scale(gains.att_rp.kp)
        .add(s(XI_PITCH).scale(gains.att_rp.ki * LEGACY_PITCH * deg));
    let omega_y = pitch_rate_legacy_dps.scale(LEGACY_PITCH * rad);
    let xi_pitch_dot = e_pitch_legacy_deg.scale(LEGACY_PITCH * rad);

    // y: velocity-y PI (m/s → deg), negated into the roll target (true sign in firmware).
    let e_vy = r(U_VY_REF).sub(s(h::VY));
    let roll_target_deg = pi(gains.vel_xy.kp, e_vy, gains.vel_xy.ki, XI_VY).scale(-1.0);
    let e_roll_deg = roll_target_deg.sub(s(h::ROLL).scale(deg));
    let roll_rate_dps = e_roll_deg
        .scale(gains.att_rp.kp)
        .add(s(XI_ROLL).scale(gains.att_rp.ki * deg));
    let omega_x = roll_rate_dps.scale(rad);
    let xi_roll_dot = e_roll_deg.scale(rad);

    // Yaw (Figure 4.5): PID with D on the measured yaw, whose rate is ω_z: resolved algebraically.
    let e_yaw = r(U_YAW_REF).sub(s(h::YAW));
    let omega_z =
        pi(gains.att_yaw.kp, e_yaw, gains.att_yaw.ki, XI_YAW).scale(1.0 / (1.0 + gains.att_yaw.kd));

    // Controller: plant inputs u = U·w and integrator rates ξ̇ = X·w, w = [s; ξ; r].
    let u_rows = [thrust_n, omega_x, omega_y, omega_z];
    let xi_rows = [e_z, e_vz, e_vx, xi_pitch_dot, e_vy, xi_roll_dot, e_yaw];

    // Feedback connection (4.9): ṡ = A_o s + B_o u, ξ̇ = X w.
    let mut a = DMatrix::<f64>::zeros(16, 16);
    let mut b = DMatrix::<f64>::zeros(16, 4);
    let u_mat = DMatrix::from_fn(4, W, |i, j| u_rows[i].0[j]);
    let bu = &plant.b * &u_mat; // 9 × 20
    for i in 0..9 {
        for j in 0..16 {
            a[(i, j)] = bu[(i, j)] + if j < 9 { plant.a[(i, j)] } else { 0.0 };
        }
        for j in 0..4 {
            b[(i, j)] = bu[(i, R0 + j)];
        }
    }
    for (k, row) in xi_rows.iter().enumerate() {
        for j in 0..16 {
            a[(9 + k, j)] = row.0[j];
        }
        for j in 0..4 {
            b[(9 + k, j)] = row.0[R0 + j];
        }
    }
    let mut c = DMatrix::<f64>::zeros(9, 16);
    c.view_mut((0, 0), (9, 9)).fill_with_identity();
    let mut states = HOVER_STATES.to_vec();
    states.extend(CONTROLLER_STATES);
    StateSpace {
        a,
        b,
        c,
        states,
        inputs: ONBOARD_INPUTS.to_vec(),
        outputs: HOVER_STATES.to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_velocity_error_pitches_nose_down() {
        let m = onboard_model(&VehicleParams::default(), &FirmwareGains::default());
        // d(pitch)/dt responds positively to a positive vx reference (accelerate +x).
        assert!(m.b[(h::PITCH, idx::U_VX_REF)] > 0.0);
        // ... and negatively to a positive vy reference through roll (accelerate +y).
        assert!(m.b[(h::ROLL, idx::U_VY_REF)] < 0.0);
        // Height reference raises thrust; yaw reference turns positive.
        assert!(m.b[(h::VZ, idx::U_Z_REF)] > 0.0);
        assert!(m.b[(h::YAW, idx::U_YAW_REF)] > 0.0);
    }
}
