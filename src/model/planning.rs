//! The reduced per-axis planning model (6.9)–(6.11) for the MPC: x/y position, velocity and
//! tilt, driven by the x/y velocity references of the on-board controller.
//!
//! State order `[x, y, vx, vy, pitch, roll]` (m, m/s, rad; world frame, z up), inputs
//! `[vx_ref, vy_ref]` (m/s). The order groups by quantity so the planner can take positions
//! as rows 0..2 and velocities as rows 2..4; state k, k + 2, k + 4 belong to axis k. Pitch
//! is the x-axis tilt, roll the y-axis tilt, as in (6.10) with ψ = [pitch, roll].
//!
//! ## How it is reduced from (4.9)
//! The on-board model decouples per axis; axis x has the states
//! [x, vx, pitch, ξ_vx, ξ_pitch] (y mirrors it with roll). Of these, ẋ = vx and
//! v̇x = g·pitch − (d/m)·vx are exact physics, kept unchanged. The remaining three states
//! (tilt and the two integrators) are replaced by one first-order tilt law
//!
//! ```text
//!     θ̇ = β·vx_ref − κ·vx − a·θ
//! ```
//!
//! whose closed loop with the kinematics has the characteristic polynomial
//! s² + (a + d)s + (ad + γκ) (γ = ±g, d = drag/m). This is a *dominant-pole* reduction:
//! (a, κ) give the reduced loop exactly two of the four stable eigenvalues of the full
//! axis, and β — the only parameter left, on which the reduced response depends linearly —
//! is the least-squares fit of the full model's position over a 3 s, 1 m/s reference step
//! (closed form). The pair kept is the one with the smallest resulting RMS position error.
//! With the default gains it is the complex pair near −2.7 ± 4.3i; the dropped modes
//! (≈ −0.49 and ≈ −0.040) almost cancel against the zeros the PI integrators put at
//! −K_xti/K_xtp = −0.5 and −K_xi/K_xp = −0.04. Fitting β rather than forcing the static
//! gain to 1 matters once there is drag: the full loop then reaches vx_ref only through the
//! slow (≈ 25 s) velocity integrator, so over a planning horizon it behaves like a static
//! gain below 1 ([`AxisReduction::static_gain`] reports the reduced model's).
//!
//! The measured error is returned with the model ([`AxisReduction`]) and tested in
//! `tests/model_planning.rs`. Default gains, no drag, 1 m/s step: RMS position error
//! 1.0 mm over 1 s and 1.2 mm over 3 s; plain truncation (dropping the integrator states)
//! gives 13.8 mm and 21.7 mm.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::hover::idx as h;
use super::onboard::{idx as o, onboard_model};
use super::simulate::{LinearDiscrete, rms_difference, step_response};
use super::state_space::{Eigenvalue, StateSpace};
use super::{ModelError, c2d, eigenvalues};
use crate::vehicle::{FirmwareGains, VehicleParams};

/// Planning-state and input indices.
pub mod idx {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const VX: usize = 2;
    pub const VY: usize = 3;
    pub const PITCH: usize = 4;
    pub const ROLL: usize = 5;
    pub const U_VX: usize = 0;
    pub const U_VY: usize = 1;
}

/// State names (with units) of the planning model.
pub const PLANNING_STATES: [&str; 6] = ["x_m", "y_m", "vx_mps", "vy_mps", "pitch_rad", "roll_rad"];
/// Input names (with units) of the planning model.
pub const PLANNING_INPUTS: [&str; 2] = ["vx_ref_mps", "vy_ref_mps"];

/// Sample time of the reduction's error evaluation, s.
const EVAL_DT_S: f64 = 0.005;

/// How one axis was reduced and how far the result is from the full model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AxisReduction {
    /// `"x"` (tilt = pitch) or `"y"` (tilt = roll).
    pub axis: &'static str,
    /// a: decay of the tilt, 1/s.
    pub tilt_decay_per_s: f64,
    /// β: tilt rate per velocity reference, rad/s per m/s.
    pub reference_gain_rad_per_m: f64,
    /// κ: tilt rate per measured velocity, rad/s per m/s.
    pub velocity_gain_rad_per_m: f64,
    /// Steady-state vx / vx_ref of the reduced model (1 would be exact statics).
    pub static_gain: f64,
    /// The full model's eigenvalues kept by the reduction.
    pub kept_poles: Vec<Eigenvalue>,
    /// The full model's eigenvalues dropped (besides the position integrator, which stays).
    pub dropped_poles: Vec<Eigenvalue>,
    /// RMS difference to the full model (4.9) for a 1 m/s step of this axis's velocity
    /// reference from hover, over the first 1 s: [position m, velocity m/s, tilt rad].
    pub rms_1s: [f64; 3],
    /// The same over the first 3 s.
    pub rms_3s: [f64; 3],
}

/// The reduced discretised model (6.9): s(k+1) = A_r s(k) + B_r u(k), y = C_r s.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanningModel {
    /// A_r = e^{A_c T} (6 × 6).
    pub a_d: DMatrix<f64>,
    /// B_r (6 × 2).
    pub b_d: DMatrix<f64>,
    /// Continuous-time A (6 × 6).
    pub a_c: DMatrix<f64>,
    /// Continuous-time B (6 × 2).
    pub b_c: DMatrix<f64>,
    /// C_r = I₆: every state is an output (6.9).
    pub c: DMatrix<f64>,
    /// Sample time T, s.
    pub t_s: f64,
    /// How each axis was reduced, with its measured error.
    pub reduction: [AxisReduction; 2],
}

impl PlanningModel {
    /// Rows of the x and y positions.
    pub const POSITION: [usize; 2] = [idx::X, idx::Y];
    /// Rows of the x and y velocities.
    pub const VELOCITY: [usize; 2] = [idx::VX, idx::VY];
    /// Rows of the x and y tilts (pitch, roll).
    pub const TILT: [usize; 2] = [idx::PITCH, idx::ROLL];

    /// Planning state of a measured drone: position (m) and velocity (m/s) in the world
    /// frame (z ignored), Euler angles in rad. The tilt is rotated into the world frame
    /// (the model is written at yaw 0): pitch_w = cos ψ·θ + sin ψ·φ, roll_w = cos ψ·φ − sin ψ·θ.
    pub fn state_from_measurement(
        position_m: [f64; 3],
        velocity_mps: [f64; 3],
        roll_rad: f64,
        pitch_rad: f64,
        yaw_rad: f64,
    ) -> DVector<f64> {
        let (s, c) = yaw_rad.sin_cos();
        DVector::from_vec(vec![
            position_m[0],
            position_m[1],
            velocity_mps[0],
            velocity_mps[1],
            c * pitch_rad + s * roll_rad,
            c * roll_rad - s * pitch_rad,
        ])
    }

    /// The continuous model as a named [`StateSpace`].
    pub fn continuous(&self) -> StateSpace {
        StateSpace {
            a: self.a_c.clone(),
            b: self.b_c.clone(),
            c: self.c.clone(),
            states: PLANNING_STATES.to_vec(),
            inputs: PLANNING_INPUTS.to_vec(),
            outputs: PLANNING_STATES.to_vec(),
        }
    }
}

impl LinearDiscrete for PlanningModel {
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

/// One axis of the on-board model: indices of [position, velocity, tilt, ξ_v, ξ_tilt].
struct AxisChain {
    name: &'static str,
    chain: [usize; 5],
    input: usize,
    /// Rows of this axis in the planning model: [position, velocity, tilt], and its input.
    plan_rows: [usize; 3],
    plan_input: usize,
}

const AXES: [AxisChain; 2] = [
    AxisChain {
        name: "x",
        chain: [h::X, h::VX, h::PITCH, o::XI_VX, o::XI_PITCH],
        input: o::U_VX_REF,
        plan_rows: [idx::X, idx::VX, idx::PITCH],
        plan_input: idx::U_VX,
    },
    AxisChain {
        name: "y",
        chain: [h::Y, h::VY, h::ROLL, o::XI_VY, o::XI_ROLL],
        input: o::U_VY_REF,
        plan_rows: [idx::Y, idx::VY, idx::ROLL],
        plan_input: idx::U_VY,
    },
];

/// Continuous 3-state axis model [p, v, θ] for the kept pole pair with sum `sum` and
/// product `prod` and input gain `beta`, given the exact rows ṗ = v, v̇ = −d·v + γ·θ.
/// Returns (A, B, a, κ).
fn axis_model(
    d: f64,
    gamma: f64,
    sum: f64,
    prod: f64,
    beta: f64,
) -> (DMatrix<f64>, DMatrix<f64>, f64, f64) {
    // s² + (a + d)s + (ad + γκ) = s² − sum·s + prod.
    let a = -sum - d;
    let kappa = (prod - a * d) / gamma;
    let a3 = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, -d, gamma, 0.0, -kappa, -a]);
    let b3 = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, beta]);
    (a3, b3, a, kappa)
}

/// Reduce one axis of `full`; returns the 3-state (A, B) and the reduction record.
fn reduce_axis(
    full: &StateSpace,
    axis: &AxisChain,
) -> Result<(DMatrix<f64>, DMatrix<f64>, AxisReduction), ModelError> {
    let (an, bn) = axis_chain(full, &axis.chain, axis.input, axis.name)?;
    reduce_chain(axis.name, &an, &bn)
}

/// The sub-system of `full` on the states `chain` (position, velocity, tilt, then the hidden
/// states) driven by input `input`; an error if the chain is coupled to any other state or
/// input.
pub(super) fn axis_chain(
    full: &StateSpace,
    chain: &[usize],
    input: usize,
    name: &'static str,
) -> Result<(DMatrix<f64>, DMatrix<f64>), ModelError> {
    for &i in chain {
        let coupled = (0..full.n_states()).any(|j| !chain.contains(&j) && full.a[(i, j)] != 0.0)
            || (0..full.n_inputs()).any(|j| j != input && full.b[(i, j)] != 0.0);
        if coupled {
            return Err(ModelError::Unstable {
                what: "planning model",
                reason: format!("axis {name} of the closed-loop model is coupled to other axes"),
            });
        }
    }
    let n = chain.len();
    Ok((
        DMatrix::from_fn(n, n, |i, j| full.a[(chain[i], chain[j])]),
        DMatrix::from_fn(n, 1, |i, _| full.b[(chain[i], input)]),
    ))
}

/// Reduce one axis chain (`an`: n × n with state 0 the position, 1 the velocity, 2 the
/// tilt, 3.. the loop's hidden states (integrators, reference errors); `bn`: n × 1) to the
/// 3-state [p, v, θ] model of the module docs; returns (A, B) and the reduction record.
pub(super) fn reduce_chain(
    name: &'static str,
    an: &DMatrix<f64>,
    bn: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>, AxisReduction), ModelError> {
    let n = an.nrows();
    if n < 3 || an.ncols() != n || bn.nrows() != n || bn.ncols() != 1 {
        return Err(ModelError::Dimension {
            what: "planning model axis chain",
            expected: "n × n and n × 1, n ≥ 3".into(),
            got: format!(
                "{}×{} and {}×{}",
                an.nrows(),
                an.ncols(),
                bn.nrows(),
                bn.ncols()
            ),
        });
    }
    let (d, gamma) = (-an[(1, 1)], an[(1, 2)]);
    if gamma == 0.0 {
        return Err(ModelError::Unstable {
            what: "planning model",
            reason: format!("axis {name}: tilt does not accelerate the drone"),
        });
    }
    if (0..n).any(|i| an[(i, 0)] != 0.0) || an[(0, 1)] != 1.0 {
        return Err(ModelError::Unstable {
            what: "planning model",
            reason: format!("axis {name}: the position is not a pure integrator of the velocity"),
        });
    }
    // Stable part: everything but the position integrator (column 0 is zero).
    let stable = an.view((1, 1), (n - 1, n - 1)).into_owned();
    let ev = eigenvalues(&stable)?;
    if let Some(l) = ev.iter().find(|l| l.re >= 0.0) {
        return Err(ModelError::Unstable {
            what: "planning model",
            reason: format!(
                "axis {name}: the velocity loop has an eigenvalue {:.4}{:+.4}i with Re ≥ 0",
                l.re, l.im
            ),
        });
    }
    let steps_3s = (3.0 / EVAL_DT_S).round() as usize;
    let steps_1s = (1.0 / EVAL_DT_S).round() as usize;
    let full_d = discrete(an, bn)?;
    let y_full = step_response(&full_d, 0, 1.0, steps_3s)?;
    let scale = ev.iter().map(|l| l.norm()).fold(1.0, f64::max);
    // Best (error, i, j, β) over all real or complex-conjugate pairs.
    let mut best: Option<(f64, usize, usize, f64)> = None;
    for i in 0..ev.len() {
        for j in i + 1..ev.len() {
            let (li, lj) = (ev[i], ev[j]);
            let real_pair = li.im.abs() <= 1e-9 * scale && lj.im.abs() <= 1e-9 * scale;
            let conj_pair = li.im.abs() > 1e-9 * scale && (li - lj.conj()).norm() <= 1e-6 * scale;
            if !(real_pair || conj_pair) {
                continue;
            }
            let (sum, prod) = ((li + lj).re, (li * lj).re);
            let (a3, b3, _, _) = axis_model(d, gamma, sum, prod, 1.0);
            let h_unit = step_response(&discrete(&a3, &b3)?, 0, 1.0, steps_3s)?;
            // Least-squares β: the reduced response is β·h_unit.
            let hh: f64 = h_unit.iter().map(|x| x[0] * x[0]).sum();
            if hh.is_nan() || hh <= 0.0 {
                continue;
            }
            let beta = h_unit
                .iter()
                .zip(&y_full)
                .map(|(x, y)| x[0] * y[0])
                .sum::<f64>()
                / hh;
            let y_red: Vec<DVector<f64>> = h_unit.iter().map(|x| x * beta).collect();
            let err = rms_difference(&y_full, &y_red, 0, 0, steps_3s + 1);
            if best.is_none_or(|(e, ..)| err < e) {
                best = Some((err, i, j, beta));
            }
        }
    }
    let Some((_, i, j, beta)) = best else {
        return Err(ModelError::Unstable {
            what: "planning model",
            reason: format!("axis {name}: no real or complex-conjugate pole pair"),
        });
    };
    let (li, lj) = (ev[i], ev[j]);
    let prod = (li * lj).re;
    let (a3, b3, a, kappa) = axis_model(d, gamma, (li + lj).re, prod, beta);
    let y_red = step_response(&discrete(&a3, &b3)?, 0, 1.0, steps_3s)?;
    let rms = |n: usize| [0, 1, 2].map(|s| rms_difference(&y_full, &y_red, s, s, n + 1));
    let record = AxisReduction {
        axis: name,
        tilt_decay_per_s: a,
        reference_gain_rad_per_m: beta,
        velocity_gain_rad_per_m: kappa,
        static_gain: beta * gamma / prod,
        kept_poles: vec![li.into(), lj.into()],
        dropped_poles: ev
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != i && *k != j)
            .map(|(_, l)| (*l).into())
            .collect(),
        rms_1s: rms(steps_1s),
        rms_3s: rms(steps_3s),
    };
    Ok((a3, b3, record))
}

fn discrete(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<super::DiscreteStateSpace, ModelError> {
    let n = a.nrows();
    StateSpace {
        a: a.clone(),
        b: b.clone(),
        c: DMatrix::identity(n, n),
        states: Vec::new(),
        inputs: Vec::new(),
        outputs: Vec::new(),
    }
    .discretise(EVAL_DT_S)
}

/// The reduced planning model (6.9)–(6.11) of the on-board closed loop built from `vehicle`
/// and `gains`, discretised (ZOH) with step `t_s` seconds.
pub fn planning_model(
    vehicle: &VehicleParams,
    gains: &FirmwareGains,
    t_s: f64,
) -> Result<PlanningModel, ModelError> {
    if !(t_s.is_finite() && t_s > 0.0) {
        return Err(ModelError::SampleTime { t_s });
    }
    let full = onboard_model(vehicle, gains);
    let x = reduce_axis(&full, &AXES[0])?;
    let y = reduce_axis(&full, &AXES[1])?;
    assemble([x, y], t_s)
}

/// The 6-state planning model from the reduced x and y axes ([p, v, θ] each, one input),
/// discretised (ZOH) with step `t_s`.
pub(super) fn assemble(
    axes: [(DMatrix<f64>, DMatrix<f64>, AxisReduction); 2],
    t_s: f64,
) -> Result<PlanningModel, ModelError> {
    if !(t_s.is_finite() && t_s > 0.0) {
        return Err(ModelError::SampleTime { t_s });
    }
    let mut a_c = DMatrix::<f64>::zeros(6, 6);
    let mut b_c = DMatrix::<f64>::zeros(6, 2);
    let mut records = Vec::with_capacity(2);
    for (axis, (a3, b3, record)) in AXES.iter().zip(axes) {
        let rows = axis.plan_rows;
        for i in 0..3 {
            for j in 0..3 {
                a_c[(rows[i], rows[j])] = a3[(i, j)];
            }
            b_c[(rows[i], axis.plan_input)] = b3[(i, 0)];
        }
        records.push(record);
    }
    let (a_d, b_d) = c2d(&a_c, &b_c, t_s)?;
    let [rx, ry]: [AxisReduction; 2] = records.try_into().map_err(|_| ModelError::Dimension {
        what: "planning model axes",
        expected: "2".into(),
        got: "?".into(),
    })?;
    Ok(PlanningModel {
        a_d,
        b_d,
        a_c,
        b_c,
        c: DMatrix::identity(6, 6),
        t_s,
        reduction: [rx, ry],
    })
}
