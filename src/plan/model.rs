//! The linear model the planner predicts with, s(k+1) = A_d s(k) + B_d u(k) (6.9), and the
//! weights of the tracking cost (6.13) with the dual-mode terminal weight (6.31).
//!
//! The planner is written against any such model: it only needs to know which two states are
//! the x/y position (metres, world frame) and which two are the x/y velocity (m/s). The live
//! console uses the reduced Crazyflie model (6.9)–(6.11) from [`crate::model`] of the mode
//! being flown — the on-board PID loop (4.9) or the off-board LQR loop (4.12) driven by
//! velocity references ([`crate::model::offboard_loop`]); tests also use
//! the double integrator (6.2). Position states must be pure integrators (the columns of A_d
//! for them are unit vectors), so that any target position at rest is an equilibrium with
//! zero input, which the reference r (target position, all other states zero) relies on.

use nalgebra::{DMatrix, DVector};

use super::PlanError;
use super::config::MpcConfig;

/// A discrete-time linear model with named position and velocity states.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanModel {
    a_d: DMatrix<f64>,
    b_d: DMatrix<f64>,
    position: [usize; 2],
    velocity: [usize; 2],
    step_s: f64,
}

impl PlanModel {
    /// A model from its matrices, the indices of the x/y position and velocity states, and
    /// its step T in seconds. Checks sizes, finiteness and that positions are integrators.
    pub fn new(
        a_d: DMatrix<f64>,
        b_d: DMatrix<f64>,
        position: [usize; 2],
        velocity: [usize; 2],
        step_s: f64,
    ) -> Result<Self, PlanError> {
        let nx = a_d.nrows();
        let bad = |why: String| Err(PlanError::Model(why));
        if nx == 0 || a_d.ncols() != nx {
            return bad(format!("A_d is {}×{}, expected square", nx, a_d.ncols()));
        }
        if b_d.nrows() != nx || b_d.ncols() != 2 {
            return bad(format!(
                "B_d is {}×{}, expected {nx} rows and 2 inputs (x/y)",
                b_d.nrows(),
                b_d.ncols()
            ));
        }
        if a_d.iter().chain(b_d.iter()).any(|v| !v.is_finite()) {
            return bad("A_d or B_d has non-finite entries".into());
        }
        if !(step_s.is_finite() && step_s > 0.0) {
            return bad(format!("step {step_s} s is not positive"));
        }
        let idx = [position[0], position[1], velocity[0], velocity[1]];
        for (n, i) in idx.iter().enumerate() {
            if *i >= nx || idx[..n].contains(i) {
                return bad(format!(
                    "position/velocity indices {idx:?} must be distinct and below {nx}"
                ));
            }
        }
        for &p in &position {
            for r in 0..nx {
                let want = if r == p { 1.0 } else { 0.0 };
                if (a_d[(r, p)] - want).abs() > 1e-9 {
                    return bad(format!(
                        "state {p} is not a pure integrator: A_d[({r}, {p})] = {}",
                        a_d[(r, p)]
                    ));
                }
            }
        }
        Ok(Self {
            a_d,
            b_d,
            position,
            velocity,
            step_s,
        })
    }

    /// The reduced Crazyflie planning model (6.9)–(6.11) from [`crate::model`]: state
    /// [x, y, vx, vy, pitch, roll], inputs [vx_ref, vy_ref] (m/s).
    pub fn from_planning(m: &crate::model::PlanningModel) -> Result<Self, PlanError> {
        use crate::model::PlanningModel as Pm;
        Self::new(
            m.a_d.clone(),
            m.b_d.clone(),
            Pm::POSITION,
            Pm::VELOCITY,
            m.t_s,
        )
    }

    /// The reduced planning model of a Crazyflie with `vehicle` parameters and the firmware's
    /// `gains`, discretised with step `step_s`.
    pub fn crazyflie(
        vehicle: &crate::vehicle::VehicleParams,
        gains: &crate::vehicle::FirmwareGains,
        step_s: f64,
    ) -> Result<Self, PlanError> {
        let m = crate::model::planning_model(vehicle, gains, step_s)
            .map_err(|e| PlanError::Model(e.to_string()))?;
        Self::from_planning(&m)
    }

    /// The planning model of the off-board loop: the host LQR(I) of `lqr` driven by
    /// velocity references ([`crate::control::offboard::planning_model`]): the states of
    /// [`Self::crazyflie`] plus the reference-point errors [e_x, e_y], same inputs,
    /// discretised with step `step_s`.
    pub fn crazyflie_offboard(
        vehicle: &crate::vehicle::VehicleParams,
        lqr: &crate::control::LqrConfig,
        step_s: f64,
    ) -> Result<Self, PlanError> {
        let m = crate::control::offboard::planning_model(vehicle, lqr, step_s)
            .map_err(|e| PlanError::Model(e.to_string()))?;
        Self::new(m.a_d, m.b_d, [0, 1], [2, 3], m.t_s)
    }

    /// The planar double integrator (6.2): state [x, y, vx, vy], input [ax, ay] (m/s²).
    pub fn double_integrator(step_s: f64) -> Result<Self, PlanError> {
        let t = step_s;
        #[rustfmt::skip]
        let a_d = DMatrix::from_row_slice(4, 4, &[
            1.0, 0.0, t, 0.0,
            0.0, 1.0, 0.0, t,
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
        ]);
        #[rustfmt::skip]
        let b_d = DMatrix::from_row_slice(4, 2, &[
            0.5 * t * t, 0.0,
            0.0, 0.5 * t * t,
            t, 0.0,
            0.0, t,
        ]);
        Self::new(a_d, b_d, [0, 1], [2, 3], step_s)
    }

    /// Number of states n_x.
    pub fn nx(&self) -> usize {
        self.a_d.nrows()
    }
    /// Number of inputs n_u.
    pub fn nu(&self) -> usize {
        self.b_d.ncols()
    }
    /// A_d.
    pub fn a_d(&self) -> &DMatrix<f64> {
        &self.a_d
    }
    /// B_d.
    pub fn b_d(&self) -> &DMatrix<f64> {
        &self.b_d
    }
    /// Indices of the x/y position states.
    pub fn position_index(&self) -> [usize; 2] {
        self.position
    }
    /// Indices of the x/y velocity states.
    pub fn velocity_index(&self) -> [usize; 2] {
        self.velocity
    }
    /// Step T, s.
    pub fn step_s(&self) -> f64 {
        self.step_s
    }

    /// One step of (6.9).
    pub fn propagate(&self, s: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        &self.a_d * s + &self.b_d * u
    }

    /// The x/y position of state `s`, m.
    pub fn position(&self, s: &DVector<f64>) -> [f64; 2] {
        [s[self.position[0]], s[self.position[1]]]
    }

    /// The reference state for a target position: at the target, every other state zero.
    pub fn reference(&self, target_m: [f64; 2]) -> DVector<f64> {
        let mut r = DVector::zeros(self.nx());
        r[self.position[0]] = target_m[0];
        r[self.position[1]] = target_m[1];
        r
    }

    /// A state at rest at `position_m`.
    pub fn rest_state(&self, position_m: [f64; 2]) -> DVector<f64> {
        self.reference(position_m)
    }

    /// L(k), k = 0..=n: the farthest (Euclidean) an agent's predicted position k steps ahead
    /// can be from its free response (zero input), per m/s of u_max, for inputs in the box
    /// |u|∞ ≤ 1: L(k) = Σ_{m<k} max_{u ∈ {±1}^nu} ‖H A_d^m B_d u‖₂ (the maximum of a convex
    /// function over a box is at a vertex). Exact for the model, so it is a safe bound.
    pub fn reach_per_unit_input(&self, n: usize) -> Vec<f64> {
        let nu = self.nu();
        let mut reach = vec![0.0; n + 1];
        let mut a_pow_b = self.b_d.clone(); // A_d^m B_d
        for k in 1..=n {
            let mut best: f64 = 0.0;
            for vertex in 0..(1usize << nu) {
                let mut p = [0.0; 2];
                for (axis, &row) in self.position.iter().enumerate() {
                    for j in 0..nu {
                        let sign = if vertex >> j & 1 == 1 { 1.0 } else { -1.0 };
                        p[axis] += a_pow_b[(row, j)] * sign;
                    }
                }
                best = best.max(p[0].hypot(p[1]));
            }
            reach[k] = reach[k - 1] + best;
            a_pow_b = &self.a_d * a_pow_b;
        }
        reach
    }
}

/// The weights of the tracking cost (6.13) and the terminal weight Q_N (6.31).
#[derive(Clone, Debug, PartialEq)]
pub struct PlanCost {
    /// Stage weight Q on the state error (n_x × n_x, symmetric PSD).
    pub q: DMatrix<f64>,
    /// Stage weight R on the inputs (n_u × n_u, symmetric PD).
    pub r: DMatrix<f64>,
    /// Terminal weight Q_N on the final state error (n_x × n_x, symmetric PSD).
    pub q_terminal: DMatrix<f64>,
}

impl PlanCost {
    /// Q = diag(q_position on positions, q_velocity on velocities, 0 elsewhere) and
    /// R = r_input·I, as Section 6.4.2; Q_N = Q (no dual mode; see [`PlanCost::from_config`]).
    pub fn stage_only(config: &MpcConfig, model: &PlanModel) -> Self {
        let mut q = DMatrix::zeros(model.nx(), model.nx());
        for i in model.position_index() {
            q[(i, i)] = config.q_position;
        }
        for i in model.velocity_index() {
            q[(i, i)] = config.q_velocity;
        }
        let r = DMatrix::identity(model.nu(), model.nu()) * config.r_input;
        Self {
            q_terminal: q.clone(),
            q,
            r,
        }
    }

    /// The weights of `config` with the dual-mode terminal weight Q_N (6.31): the
    /// stabilising solution of the discrete algebraic Riccati equation for (A_d, B_d, Q, R),
    /// so that the finite horizon plus terminal cost equals the infinite-horizon cost of the
    /// unconstrained problem (6.32).
    pub fn from_config(config: &MpcConfig, model: &PlanModel) -> Result<Self, PlanError> {
        let stage = Self::stage_only(config, model);
        let dare = crate::model::dare(model.a_d(), model.b_d(), &stage.q, &stage.r)
            .map_err(|e| PlanError::Model(format!("terminal weight (6.31): {e}")))?;
        Ok(Self {
            q_terminal: dare.p,
            ..stage
        })
    }

    /// The cost of one agent's trajectory: Σ_{k=1}^{N−1} ‖s(k) − r‖²_Q + ‖s(N) − r‖²_{Q_N}
    /// + Σ_{k=0}^{N−1} ‖u(k)‖²_R (the state at k = 0 is given and not counted).
    pub fn trajectory_cost(
        &self,
        states: &[DVector<f64>],
        inputs: &[DVector<f64>],
        reference: &DVector<f64>,
    ) -> f64 {
        let n = states.len().saturating_sub(1);
        let mut cost = 0.0;
        for (k, s) in states.iter().enumerate().skip(1) {
            let e = s - reference;
            let w = if k == n { &self.q_terminal } else { &self.q };
            cost += (e.transpose() * w * &e)[(0, 0)];
        }
        for u in inputs {
            cost += (u.transpose() * &self.r * u)[(0, 0)];
        }
        cost
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_integrator_reach_is_half_a_t_squared_growth() {
        let m = PlanModel::double_integrator(0.1).expect("valid");
        let reach = m.reach_per_unit_input(3);
        // Per axis: Σ_{m<k} (m + ½) T²; the vertex (±1, ±1) gives √2 of that.
        let t2 = 0.01;
        let want = [0.0, 0.5 * t2, 2.0 * t2, 4.5 * t2].map(|v| v * std::f64::consts::SQRT_2);
        for (got, want) in reach.iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
    }

    #[test]
    fn crazyflie_model_has_integrator_positions_and_a_riccati_terminal_weight() {
        let config = MpcConfig::default();
        let m = PlanModel::crazyflie(
            &crate::vehicle::VehicleParams::default(),
            &crate::vehicle::FirmwareGains::default(),
            config.period_s,
        )
        .expect("planning model");
        assert_eq!((m.nx(), m.nu()), (6, 2));
        let cost = PlanCost::from_config(&config, &m).expect("DARE");
        // Q_N satisfies (6.31) in its discrete Riccati form.
        let (a, b, p) = (m.a_d(), m.b_d(), &cost.q_terminal);
        let s = &cost.r + b.transpose() * p * b;
        let gain = s
            .clone()
            .lu()
            .solve(&(b.transpose() * p * a))
            .expect("regular");
        let rhs = a.transpose() * p * a - a.transpose() * p * b * gain + &cost.q;
        let residual = (p - rhs).norm();
        assert!(residual < 1e-8 * p.norm(), "DARE residual {residual}");
        // A 1 m/s reference moves the drone forward.
        let mut s0 = m.rest_state([0.0, 0.0]);
        for _ in 0..20 {
            s0 = m.propagate(&s0, &DVector::from_vec(vec![1.0, 0.0]));
        }
        assert!(m.position(&s0)[0] > 1.0 && m.position(&s0)[1].abs() < 1e-12);
    }

    #[test]
    fn non_integrator_positions_are_rejected() {
        let mut a = DMatrix::identity(4, 4);
        a[(0, 0)] = 0.9;
        let b = DMatrix::zeros(4, 2);
        let err = PlanModel::new(a, b, [0, 1], [2, 3], 0.1).unwrap_err();
        assert!(err.to_string().contains("pure integrator"), "{err}");
        let err = PlanModel::new(
            DMatrix::identity(4, 4),
            DMatrix::zeros(4, 2),
            [0, 0],
            [2, 3],
            0.1,
        )
        .unwrap_err();
        assert!(err.to_string().contains("distinct"), "{err}");
    }
}
