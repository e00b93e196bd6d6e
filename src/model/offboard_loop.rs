//! The off-board closed loop as the planner drives it, and its planning model: the
//! hover model (4.7a)/(4.8a) under the host LQR (4.12) of `control::offboard`, referenced by
//! the planner's x/y velocity inputs (6.11) — the off-board counterpart of the on-board loop
//! (4.9) and of its planning model (6.9) in [`super::planning`].
//!
//! ## The loop
//! Off-board, the planner's input u = [vx_ref, vy_ref] (m/s, world frame) is turned into the
//! LQR's reference by integration (`control::offboard::VelocityReference`): a reference
//! point p_r with ṗ_r = u, the reference velocity u, level attitude, the height and yaw held.
//! The LQR drives δs = s − s⁰ = [p − p_r, v − u, (roll, pitch, yaw), ζ] to zero (4.12),
//! each reference a new equilibrium as in the seed. Written in the position error
//! e = p − p_r (ė = v − u), the closed loop is
//!
//! ```text
//!     ṗ = v,  v̇ = A_v s + …,  ė = v − u,  ψ̇ = ω = −K·δs(e, v − u, ψ, ζ)
//! ```
//!
//! so the drone's position p is a pure integrator of its velocity, which no row of the loop
//! reads — the structure of (4.9), whose integrators are the hidden states there; here the
//! hidden states are e and, with LQI, ζ. States (12, or 15 with LQI): the nine hover states,
//! `[e_x, e_y, e_z]` (m), then `[ζ_x, ζ_y, ζ_z]` (m·s); inputs `[vx_ref, vy_ref]`. The height
//! reference is held, so e_z = z − z_ref and ė_z = vz.
//!
//! ## The planning model
//! Per axis the chain is [p, v, θ, e] (x: pitch; y: roll, ÿ = −g·roll), decoupled like (4.9)
//! because the hover model is and Q, R are diagonal (entries of K below 1e-9 of its largest
//! are the Riccati solver's round-off and are dropped). The planning model
//! ([`offboard_planning_model`]) is the x/y part of the loop, the states (6.10) plus e per
//! axis — the way (6.9) is the x/y part of (4.9) — but not reduced further: the on-board
//! reduction drops hidden states that cannot be measured (the firmware's integrators); here
//! the hidden state e is the host's own reference point, known exactly, and dropping it
//! costs 108 mm per m/s (see [`offboard_planning_model`]).
//!
//! **LQI.** The controller integrates an axis only while its speed is under
//! `integral_speed_band_mps` (0.1 m/s by default; `control::offboard`), so while the planner
//! moves the drone ζ is frozen; at rest it integrates, but its mode is the slowest of the
//! loop. The model therefore holds ζ: the LQI gains' position, velocity and attitude
//! columns act; the held ζ only cancels a quasi-static bias.
//!
//! Units SI, radians; written at yaw 0 like (4.7a) — the LQR rotates its errors into the
//! heading frame, so the loop is the same at any heading.

use nalgebra::DMatrix;

use super::hover::{hover_model, idx as h};
use super::planning::axis_chain;
use super::{ModelError, PlanningModel, StateSpace};
use crate::vehicle::VehicleParams;

/// State indices of the off-board loop beyond the nine hover states.
pub mod idx {
    pub const E_X: usize = 9;
    pub const E_Y: usize = 10;
    pub const E_Z: usize = 11;
    pub const ZETA_X: usize = 12;
    pub const ZETA_Y: usize = 13;
    pub const ZETA_Z: usize = 14;
    /// Input indices.
    pub const U_VX_REF: usize = 0;
    pub const U_VY_REF: usize = 1;
}

/// Relative size below which an entry of K is taken as the Riccati solver's round-off.
const K_ROUNDOFF: f64 = 1e-9;

/// The names of the loop's states beyond the hover ones.
const LOOP_STATES: [&str; 6] = [
    "e_x_m",
    "e_y_m",
    "e_z_m",
    "zeta_x_ms",
    "zeta_y_ms",
    "zeta_z_ms",
];

/// The off-board closed loop (module docs) for the LQR gain `k` (4 × 9, or 4 × 12 with LQI:
/// columns [p, v, (roll, pitch, yaw), ζ] as `control::offboard::design` orders them) on the
/// hover model of `vehicle`. With `hold_integral` the ζ states are held (ζ̇ = 0: the
/// controller's speed gate); otherwise ζ̇ = e.
pub fn offboard_loop(
    vehicle: &VehicleParams,
    k: &DMatrix<f64>,
    hold_integral: bool,
) -> Result<StateSpace, ModelError> {
    let nk = k.ncols();
    if k.nrows() != 4 || !(nk == 9 || nk == 12) {
        return Err(ModelError::Dimension {
            what: "off-board LQR gain",
            expected: "4 × 9 or 4 × 12".into(),
            got: format!("{} × {nk}", k.nrows()),
        });
    }
    if k.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::NonFinite {
            what: "off-board LQR gain",
        });
    }
    let kmax = k.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let k = k.map(|v| if v.abs() <= K_ROUNDOFF * kmax { 0.0 } else { v });
    let integral = nk == 12;
    let hover = hover_model(vehicle);
    let n = if integral { 15 } else { 12 };
    // δs = M·s + N·u (module docs).
    let mut m = DMatrix::<f64>::zeros(nk, n);
    let mut nu = DMatrix::<f64>::zeros(nk, 2);
    for i in 0..3 {
        m[(h::X + i, idx::E_X + i)] = 1.0;
        m[(h::VX + i, h::VX + i)] = 1.0;
    }
    for r in [h::ROLL, h::PITCH, h::YAW] {
        m[(r, r)] = 1.0;
    }
    nu[(h::VX, idx::U_VX_REF)] = -1.0;
    nu[(h::VY, idx::U_VY_REF)] = -1.0;
    if integral {
        for i in 0..3 {
            m[(9 + i, idx::ZETA_X + i)] = 1.0;
        }
    }
    let bk = &hover.b * &k; // 9 × nk
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut b = DMatrix::<f64>::zeros(n, 2);
    a.view_mut((0, 0), (9, 9)).copy_from(&hover.a);
    let fb = -(&bk * &m);
    let ff = -(&bk * &nu);
    for i in 0..9 {
        for j in 0..n {
            a[(i, j)] += fb[(i, j)];
        }
        for j in 0..2 {
            b[(i, j)] = ff[(i, j)];
        }
    }
    // ė = v − v_ref (the height reference is held).
    for i in 0..3 {
        a[(idx::E_X + i, h::VX + i)] = 1.0;
    }
    b[(idx::E_X, idx::U_VX_REF)] = -1.0;
    b[(idx::E_Y, idx::U_VY_REF)] = -1.0;
    if integral && !hold_integral {
        for i in 0..3 {
            a[(idx::ZETA_X + i, idx::E_X + i)] = 1.0;
        }
    }
    let mut c = DMatrix::<f64>::zeros(9, n);
    c.view_mut((0, 0), (9, 9)).fill_with_identity();
    let mut states = hover.states.clone();
    states.extend(&LOOP_STATES[..n - 9]);
    Ok(StateSpace {
        a,
        b,
        c,
        states,
        inputs: vec!["vx_ref_mps", "vy_ref_mps"],
        outputs: hover.states.clone(),
    })
}

/// Planning-state indices of [`OffboardPlanningModel`] beyond the six of (6.10).
pub mod plan_idx {
    pub const E_X: usize = 6;
    pub const E_Y: usize = 7;
    /// The tilt rates the drone actually turns at (the lagged rate commands), rad/s.
    pub const W_PITCH: usize = 8;
    pub const W_ROLL: usize = 9;
}

/// State names (with units) of the off-board planning model.
pub const OFFBOARD_PLANNING_STATES: [&str; 10] = [
    "x_m",
    "y_m",
    "vx_mps",
    "vy_mps",
    "pitch_rad",
    "roll_rad",
    "e_x_m",
    "e_y_m",
    "pitch_rate_rps",
    "roll_rate_rps",
];

/// The lag between the host LQR's rate command and the drone turning at it, as one
/// first-order lag, s: the firmware's rate loop follows its reference with ≈ 20 ms (rate
/// PID and motors, `tests/validate_prediction.rs`), the host loop is sampled at 10 ms (half
/// a period on average) and acts on an estimate up to one 10 ms log period old, plus the
/// link's ≈ 2 ms: 20 + 5 + 10 + 2 ≈ 37 ms. The hover model (4.7a) takes the commanded rates
/// as the body's (no lag); this is what it leaves out.
pub const LOOP_LAG_S: f64 = 0.037;

/// The off-board planning model: the x/y part of the off-board loop (module docs), states
/// (6.10) plus the reference-point errors and the tilt rates,
/// `[x, y, vx, vy, pitch, roll, e_x, e_y, pitch_rate, roll_rate]`, inputs (6.11)
/// `[vx_ref, vy_ref]`; s(k+1) = A_d s(k) + B_d u(k) (6.9).
#[derive(Clone, Debug, PartialEq)]
pub struct OffboardPlanningModel {
    /// A_d = e^{A_c T} (8 × 8).
    pub a_d: DMatrix<f64>,
    /// B_d (8 × 2).
    pub b_d: DMatrix<f64>,
    pub a_c: DMatrix<f64>,
    pub b_c: DMatrix<f64>,
    /// Sample time T, s.
    pub t_s: f64,
}

impl OffboardPlanningModel {
    /// Planning state of a measured drone: [`PlanningModel::state_from_measurement`]'s six
    /// states, then e = p − p_r for the reference point `reference_m` (zero without one: the
    /// reference point starts at the drone, `control::VelocityReference`).
    pub fn state_from_measurement(
        position_m: [f64; 3],
        velocity_mps: [f64; 3],
        attitude_rad: [f64; 3],
        reference_m: Option<[f64; 2]>,
    ) -> nalgebra::DVector<f64> {
        let s = PlanningModel::state_from_measurement(
            position_m,
            velocity_mps,
            attitude_rad[0],
            attitude_rad[1],
            attitude_rad[2],
        );
        let e = reference_m.map_or([0.0; 2], |r| [position_m[0] - r[0], position_m[1] - r[1]]);
        let mut out = nalgebra::DVector::zeros(OFFBOARD_PLANNING_STATES.len());
        out.rows_mut(0, 6).copy_from(&s);
        out[plan_idx::E_X] = e[0];
        out[plan_idx::E_Y] = e[1];
        // The tilt rates start at zero here: the telemetry carries no gyro. The mission sets
        // them from its own rate commands passed through the lag (`LOOP_LAG_S`), which it
        // knows as it knows e; left at zero, a drone turning hard is predicted to stop.
        out
    }
}

impl super::LinearDiscrete for OffboardPlanningModel {
    fn a_d(&self) -> &DMatrix<f64> {
        &self.a_d
    }
    fn b_d(&self) -> &DMatrix<f64> {
        &self.b_d
    }
    fn t_s(&self) -> f64 {
        self.t_s
    }
}

/// The off-board planning model of the loop with gain `k` (module docs; with LQI the
/// integral is held), discretised (ZOH) with step `t_s` seconds.
///
/// Not reduced further than to x/y: the dominant-pole reduction of (6.9) does not apply to
/// this loop — its three stable modes per axis (default weights: −2.44 ± 3.18i and −3.64)
/// are of one size, and keeping a pair leaves 108 mm RMS over 1 s per m/s of step — and
/// there is no need: the one hidden state per axis, e = p − p_r, is known on the host (the
/// reference point is ours), so the planner starts from it exactly.
pub fn offboard_planning_model(
    vehicle: &VehicleParams,
    k: &DMatrix<f64>,
    t_s: f64,
) -> Result<OffboardPlanningModel, ModelError> {
    offboard_planning_model_lagged(vehicle, k, t_s, LOOP_LAG_S)
}

/// [`offboard_planning_model`] with the rate lag `lag_s` seconds (> 0) instead of
/// [`LOOP_LAG_S`]. Per axis the tilt θ no longer follows the LQR's rate command ω_c at once
/// but through θ̇ = ω, ω̇ = (ω_c − ω) / lag_s, where ω_c is the loop's θ̇ row of (4.12).
pub fn offboard_planning_model_lagged(
    vehicle: &VehicleParams,
    k: &DMatrix<f64>,
    t_s: f64,
    lag_s: f64,
) -> Result<OffboardPlanningModel, ModelError> {
    if !(t_s.is_finite() && t_s > 0.0) {
        return Err(ModelError::SampleTime { t_s });
    }
    if !(lag_s.is_finite() && lag_s > 0.0) {
        return Err(ModelError::SampleTime { t_s: lag_s });
    }
    let mut full = offboard_loop(vehicle, k, true)?;
    // ζ held: constants whose only effect is the quasi-static bias they cancel; they drop
    // out of the chain.
    if full.n_states() == 15 {
        for j in [idx::ZETA_X, idx::ZETA_Y, idx::ZETA_Z] {
            full.a.column_mut(j).fill(0.0);
        }
    }
    let n = OFFBOARD_PLANNING_STATES.len();
    let mut a_c = DMatrix::<f64>::zeros(n, n);
    let mut b_c = DMatrix::<f64>::zeros(n, 2);
    // Planning rows of each axis: [position, velocity, tilt, e], then the tilt rate.
    let axes = [
        (
            [h::X, h::VX, h::PITCH, idx::E_X],
            [0, 2, 4, plan_idx::E_X, plan_idx::W_PITCH],
            idx::U_VX_REF,
            "x",
        ),
        (
            [h::Y, h::VY, h::ROLL, idx::E_Y],
            [1, 3, 5, plan_idx::E_Y, plan_idx::W_ROLL],
            idx::U_VY_REF,
            "y",
        ),
    ];
    const TILT: usize = 2;
    for (chain, rows, input, name) in axes {
        let (a4, b4) = axis_chain(&full, &chain, input, name)?;
        for i in 0..4 {
            if i == TILT {
                continue;
            }
            for j in 0..4 {
                a_c[(rows[i], rows[j])] = a4[(i, j)];
            }
            b_c[(rows[i], input)] = b4[(i, 0)];
        }
        // θ̇ = ω; ω̇ = (ω_c − ω)/lag with ω_c = the loop's tilt row (the LQR's command).
        let (tilt, rate) = (rows[TILT], rows[4]);
        a_c[(tilt, rate)] = 1.0;
        for j in 0..4 {
            a_c[(rate, rows[j])] = a4[(TILT, j)] / lag_s;
        }
        a_c[(rate, rate)] = -1.0 / lag_s;
        b_c[(rate, input)] = b4[(TILT, 0)] / lag_s;
    }
    let (a_d, b_d) = super::c2d(&a_c, &b_c, t_s)?;
    Ok(OffboardPlanningModel {
        a_d,
        b_d,
        a_c,
        b_c,
        t_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::care;
    use nalgebra::DVector;

    /// The LQR gain of the default `[lqr]` weights (as `control::offboard::design` builds
    /// it), plain or with the integral states.
    fn gain(integral: bool) -> DMatrix<f64> {
        let v = VehicleParams::default();
        let hv = hover_model(&v);
        let n = if integral { 12 } else { 9 };
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut b = DMatrix::<f64>::zeros(n, 4);
        a.view_mut((0, 0), (9, 9)).copy_from(&hv.a);
        b.view_mut((0, 0), (9, 4)).copy_from(&hv.b);
        let mut q = vec![20.0, 20.0, 60.0, 2.0, 2.0, 6.0, 5.0, 5.0, 5.0];
        if integral {
            for i in 0..3 {
                a[(9 + i, i)] = 1.0;
            }
            q.extend([5.0, 5.0, 20.0]);
        }
        let q = DMatrix::from_diagonal(&DVector::from_vec(q));
        let r = DMatrix::from_diagonal(&DVector::from_vec(vec![1500.0, 1.0, 1.0, 1.0]));
        care(&a, &b, &q, &r).unwrap().k
    }

    #[test]
    fn the_loop_follows_a_velocity_reference() {
        for integral in [false, true] {
            let k = gain(integral);
            let full = offboard_loop(&VehicleParams::default(), &k, true).unwrap();
            assert_eq!(full.n_states(), if integral { 15 } else { 12 });
            // Every mode but the free position (and held integral) integrators is stable.
            let ev = crate::model::eigenvalues(&full.a).unwrap();
            let free = ev.iter().filter(|l| l.norm() < 1e-9).count();
            assert_eq!(free, if integral { 6 } else { 3 }, "{ev:?}");
            assert!(ev.iter().all(|l| l.re < 1e-9), "{ev:?}");
            let m = offboard_planning_model(&VehicleParams::default(), &k, 0.1).unwrap();
            // A +x / −y reference moves the drone +x / −y, and it settles on the reference
            // velocity and on the reference point: v → u, e → 0 (no drag by default).
            let u = DVector::from_vec(vec![0.3, -0.2]);
            let mut s = DVector::<f64>::zeros(OFFBOARD_PLANNING_STATES.len());
            for _ in 0..100 {
                s = &m.a_d * &s + &m.b_d * &u;
            }
            let next = &m.a_d * &s + &m.b_d * &u;
            assert!(s[0] > 2.5 && s[1] < -1.7, "{s}");
            assert!(
                (s[2] - 0.3).abs() < 1e-3 && (s[3] + 0.2).abs() < 1e-3,
                "{s}"
            );
            let (ex, ey) = (plan_idx::E_X, plan_idx::E_Y);
            assert!(
                s[ex].abs() < 1e-3 && s[ey].abs() < 1e-3,
                "on the reference point: {s}"
            );
            assert!((next[ex] - s[ex]).abs() < 1e-5 && (next[ey] - s[ey]).abs() < 1e-5);
            // Positions are pure integrators (the planner's requirement).
            for p in [0, 1] {
                for r in 0..OFFBOARD_PLANNING_STATES.len() {
                    let want = if r == p { 1.0 } else { 0.0 };
                    assert!((m.a_d[(r, p)] - want).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn a_gain_of_the_wrong_shape_is_refused() {
        let k = DMatrix::<f64>::zeros(4, 7);
        assert!(offboard_loop(&VehicleParams::default(), &k, true).is_err());
        let mut k = gain(false);
        k[(0, 0)] = f64::NAN;
        assert!(offboard_planning_model(&VehicleParams::default(), &k, 0.1).is_err());
    }
}
