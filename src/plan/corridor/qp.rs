//! One agent's corridor QP: its own horizon problem (6.13) with the dynamics (6.9) as
//! equality rows (states and inputs as variables, as the sparse (6.26) for one agent), rest
//! at the end of the horizon (every state but the position zero at k = N), |u| ≤ u_max, the
//! optional arena box, and half-plane rows ηᵀp(k) ≥ l on its own positions (the corridor, see
//! [`super`]). Variables v = [s(1..N), u(0..N−1)]; positions in m.
//!
//! The pattern holds a fixed number of plane rows per step (the capacity); unused rows are
//! inactive (zero coefficients, b = 1). The agent rebuilds the QP when a step needs more
//! rows, or every step far fewer (inactive rows still cost factorisation fill).

use nalgebra::DVector;

use super::super::PlanError;
use super::super::config::ArenaBounds;
use super::super::csc::{PatternBuilder, Slot};
use super::super::horizon::{HalfPlane, SETUP_ETA, Trajectory, stage_weight};
use super::super::model::{PlanCost, PlanModel};
use super::super::qp::{Qp, QpSolve};

pub(crate) struct CorridorQp {
    model: PlanModel,
    horizon: usize,
    qp: Qp,
    s0: DVector<f64>,
    /// A slots of the plane rows: (η_x, η_y) on p(k).
    plane_slots: Vec<[Slot; 2]>,
    first_plane_row: usize,
    per_step: usize,
    cost: PlanCost,
    /// P slots of the position diagonal, per step k = 1..N and axis (the consensus weight).
    consensus_slots: Vec<[Slot; 2]>,
    /// The ADMM prediction's extra terms (7.6) on the positions: c‖p(k)‖² + l(k)ᵀp(k).
    consensus: Consensus,
    /// −2Q·r per step (the tracking term), kept to add the consensus linear term to.
    tracking_q: Vec<f64>,
}

/// Extra cost on the agent's own positions, c·Σ_k ‖p(k)‖² + l(k)ᵀp(k), k = 1..N: what the
/// ADMM prediction (7.6) adds to the agent's own objective. Zero for a plain corridor agent.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Consensus {
    pub weight: f64,
    /// l(k) for k = 1..N (empty: zero), m⁻¹ in cost units.
    pub linear: Vec<[f64; 2]>,
}

impl CorridorQp {
    /// A QP with room for `per_step` plane rows on each step k = 1..N (row
    /// (k − 1)·per_step + s is the s-th row of step k).
    pub(crate) fn new(
        model: &PlanModel,
        cost: &PlanCost,
        horizon: usize,
        u_max: f64,
        arena: Option<ArenaBounds>,
        per_step: usize,
        time_limit_s: f64,
    ) -> Result<Self, PlanError> {
        let steps: Vec<usize> = (1..=horizon)
            .flat_map(|k| std::iter::repeat_n(k, per_step))
            .collect();
        let (nx, nu, n_h) = (model.nx(), model.nu(), horizon);
        let n = n_h * (nx + nu);
        let s_col = |k: usize, r: usize| (k - 1) * nx + r;
        let u_col = |k: usize, c: usize| n_h * nx + k * nu + c;
        let pos = model.position_index();
        let mut pb = PatternBuilder::new(n, n);
        for k in 1..=n_h {
            let w = stage_weight(model, cost, n_h, k, 0.0);
            for c in 0..nx {
                for r in 0..=c {
                    if w[(r, c)] != 0.0 {
                        pb.push(s_col(k, r), s_col(k, c), 2.0 * w[(r, c)]);
                    }
                }
            }
        }
        // The position diagonal once more, at zero: the consensus weight's own slots
        // (repeated entries are summed).
        let consensus_slots: Vec<[Slot; 2]> = (1..=n_h)
            .map(|k| {
                [
                    pb.push(s_col(k, pos[0]), s_col(k, pos[0]), 0.0),
                    pb.push(s_col(k, pos[1]), s_col(k, pos[1]), 0.0),
                ]
            })
            .collect();
        for k in 0..n_h {
            for c in 0..nu {
                for r in 0..=c {
                    if cost.r[(r, c)] != 0.0 {
                        pb.push(u_col(k, r), u_col(k, c), 2.0 * cost.r[(r, c)]);
                    }
                }
            }
        }
        // Terminal rest: every state but the position zero at k = N (velocity, tilt), so
        // that holding the last position is the plan's own continuation.
        let rest: Vec<usize> = (0..nx).filter(|r| !pos.contains(r)).collect();
        let n_eq = n_h * nx + rest.len();
        let n_arena = if arena.is_some() { 4 * n_h } else { 0 };
        let first_plane_row = n_eq + 2 * n_h * nu + n_arena;
        let m = first_plane_row + steps.len();
        let mut ab = PatternBuilder::new(m, n);
        let mut b = vec![0.0; m];
        let (a_d, b_d) = (model.a_d(), model.b_d());
        for k in 0..n_h {
            for r in 0..nx {
                let row = k * nx + r;
                ab.push(row, s_col(k + 1, r), 1.0);
                if k > 0 {
                    for c in 0..nx {
                        if a_d[(r, c)] != 0.0 {
                            ab.push(row, s_col(k, c), -a_d[(r, c)]);
                        }
                    }
                }
                for c in 0..nu {
                    if b_d[(r, c)] != 0.0 {
                        ab.push(row, u_col(k, c), -b_d[(r, c)]);
                    }
                }
            }
        }
        for (n, &r) in rest.iter().enumerate() {
            ab.push(n_h * nx + n, s_col(n_h, r), 1.0);
        }
        let mut row = n_eq;
        for k in 0..n_h {
            for c in 0..nu {
                for sign in [1.0, -1.0] {
                    ab.push(row, u_col(k, c), sign);
                    b[row] = u_max;
                    row += 1;
                }
            }
        }
        if let Some(arena) = &arena {
            for k in 1..=n_h {
                for (axis, [lo, hi]) in [arena.x_m, arena.y_m].into_iter().enumerate() {
                    ab.push(row, s_col(k, pos[axis]), 1.0);
                    b[row] = hi;
                    ab.push(row + 1, s_col(k, pos[axis]), -1.0);
                    b[row + 1] = -lo;
                    row += 2;
                }
            }
        }
        let mut plane_slots = Vec::with_capacity(steps.len());
        for &k in &steps {
            let e = SETUP_ETA;
            plane_slots.push([
                ab.push(row, s_col(k, pos[0]), -e[0]),
                ab.push(row, s_col(k, pos[1]), -e[1]),
            ]);
            b[row] = -0.1;
            row += 1;
        }
        let bad = || PlanError::Setup("corridor QP pattern out of range".into());
        let p = pb.build().ok_or_else(bad)?;
        let a = ab.build().ok_or_else(bad)?;
        let qp = Qp::new(p, vec![0.0; n], a, b, n_eq, time_limit_s)?;
        Ok(Self {
            model: model.clone(),
            horizon,
            qp,
            s0: DVector::zeros(nx),
            plane_slots,
            first_plane_row,
            per_step,
            cost: cost.clone(),
            consensus_slots,
            consensus: Consensus::default(),
            tracking_q: vec![0.0; n],
        })
    }

    /// Plane rows the pattern holds per step.
    pub(crate) fn per_step(&self) -> usize {
        self.per_step
    }

    /// s(0) and the reference r (a state vector).
    pub(crate) fn set_problem(&mut self, s0: &DVector<f64>, reference: &DVector<f64>) {
        let (nx, n_h) = (self.model.nx(), self.horizon);
        self.s0.copy_from(s0);
        let a_s0 = self.model.a_d() * s0;
        let b = self.qp.b_mut();
        b[..nx].copy_from_slice(a_s0.as_slice());
        let wq = -2.0 * &self.cost.q * reference;
        let wn = -2.0 * &self.cost.q_terminal * reference;
        for k in 1..=n_h {
            let g = if k == n_h { &wn } else { &wq };
            self.tracking_q[(k - 1) * nx..k * nx].copy_from_slice(g.as_slice());
        }
        self.write_q();
    }

    /// The ADMM prediction's terms on the positions ([`Consensus`]); the default removes them.
    pub(crate) fn set_consensus(&mut self, consensus: &Consensus) {
        if *consensus == self.consensus {
            return;
        }
        if consensus.weight != self.consensus.weight {
            let p = self.qp.p_mut();
            for slots in &self.consensus_slots {
                for &slot in slots {
                    p.set(slot, 2.0 * consensus.weight);
                }
            }
        }
        self.consensus = consensus.clone();
        self.write_q();
    }

    /// q = tracking term + consensus linear term on the positions.
    fn write_q(&mut self) {
        let nx = self.model.nx();
        let pos = self.model.position_index();
        let q = self.qp.q_mut();
        q[..self.tracking_q.len()].copy_from_slice(&self.tracking_q);
        for (k, l) in self.consensus.linear.iter().enumerate().take(self.horizon) {
            q[k * nx + pos[0]] += l[0];
            q[k * nx + pos[1]] += l[1];
        }
    }

    /// The `slot`-th plane row of step `k`: ηᵀp(k) ≥ l, or inactive.
    pub(crate) fn set_plane(&mut self, k: usize, slot: usize, row: Option<HalfPlane>) {
        let index = (k - 1) * self.per_step + slot;
        let (eta, b) = match row {
            Some(h) => (h.eta, -h.l),
            None => ([0.0; 2], 1.0),
        };
        let slots = self.plane_slots[index];
        let a = self.qp.a_mut();
        a.set(slots[0], -eta[0]);
        a.set(slots[1], -eta[1]);
        self.qp.b_mut()[self.first_plane_row + index] = b;
    }

    pub(crate) fn solve(&mut self) -> Result<QpSolve, PlanError> {
        self.qp.solve()
    }

    /// The plan of the last solve.
    pub(crate) fn trajectory(&self) -> Trajectory {
        let (nx, nu, n_h) = (self.model.nx(), self.model.nu(), self.horizon);
        let x = self.qp.x();
        let mut states = vec![self.s0.clone()];
        for k in 1..=n_h {
            let c = (k - 1) * nx;
            states.push(DVector::from_column_slice(&x[c..c + nx]));
        }
        let inputs = (0..n_h)
            .map(|k| {
                let c = n_h * nx + k * nu;
                DVector::from_column_slice(&x[c..c + nu])
            })
            .collect();
        Trajectory { states, inputs }
    }
}
