//! The coordination step (7.3)/(7.8)/(7.9) of agent i: find collision-free copies w_i of its
//! own positions and proposals w_{i→j} for each neighbour's, close to the predictions p:
//!   min  Σ_k −λ_i(k)ᵀw_i(k) + ρ/2‖p_i(k) − w_i(k)‖²
//!        + Σ_j Σ_k −λ_{i→j}(k)ᵀw_{i→j}(k) + ρ/2‖p_j(k) − w_{i→j}(k)‖²
//!   s.t. η_ij(k)ᵀ(w_i(k) − w_{i→j}(k)) ≥ l_ij(k),  j ∈ N_i, k = 1..N   (7.10)–(7.12)
//! In clarabel form P = ρI and q = −(λ + ρp); variables [w_i(1..N), w_{i→j₁}(1..N), …],
//! positions in metres. The pattern depends only on the neighbour count, so one QP is built
//! per count and reused.

use super::super::PlanError;
use super::super::csc::{PatternBuilder, Slot};
use super::super::horizon::{HalfPlane, SETUP_ETA};
use super::super::qp::{Qp, QpSolve};

pub(crate) struct CoordinationQp {
    horizon: usize,
    qp: Qp,
    /// A slots per (neighbour slot, k − 1): η on w_i, η on w_{i→j}.
    sep_slots: Vec<Vec<[Slot; 4]>>,
}

impl CoordinationQp {
    /// A coordination QP for `slots` neighbours over `horizon` steps.
    pub(crate) fn new(
        horizon: usize,
        slots: usize,
        rho: f64,
        time_limit_s: f64,
    ) -> Result<Self, PlanError> {
        let n = 2 * horizon * (slots + 1);
        let mut pb = PatternBuilder::new(n, n);
        for c in 0..n {
            pb.push(c, c, rho);
        }
        let m = slots * horizon;
        let mut ab = PatternBuilder::new(m, n);
        let col = |slot: usize, k: usize, axis: usize| 2 * horizon * slot + 2 * (k - 1) + axis;
        let mut sep_slots = Vec::with_capacity(slots);
        for s in 0..slots {
            let mut per_k = Vec::with_capacity(horizon);
            for k in 1..=horizon {
                let row = s * horizon + (k - 1);
                let e = SETUP_ETA;
                per_k.push([
                    ab.push(row, col(0, k, 0), -e[0]),
                    ab.push(row, col(0, k, 1), -e[1]),
                    ab.push(row, col(s + 1, k, 0), e[0]),
                    ab.push(row, col(s + 1, k, 1), e[1]),
                ]);
            }
            sep_slots.push(per_k);
        }
        let bad = || PlanError::Setup("coordination QP pattern out of range".into());
        let p = pb.build().ok_or_else(bad)?;
        let a = ab.build().ok_or_else(bad)?;
        let qp = Qp::new(p, vec![0.0; n], a, vec![1.0; m], 0, time_limit_s)?;
        Ok(Self {
            horizon,
            qp,
            sep_slots,
        })
    }

    /// Sets the linear term for variable block `slot` (0 = w_i, s + 1 = w_{i→j_s}):
    /// q = −(λ + ρ p) per step k = 1..N.
    pub(crate) fn set_target(
        &mut self,
        slot: usize,
        lambda: &[[f64; 2]],
        p: &[[f64; 2]],
        rho: f64,
    ) {
        let base = 2 * self.horizon * slot;
        let q = self.qp.q_mut();
        for k in 0..self.horizon {
            for axis in 0..2 {
                q[base + 2 * k + axis] = -(lambda[k][axis] + rho * p[k][axis]);
            }
        }
    }

    /// The separation row between w_i and neighbour slot `slot` at step k = 1..N.
    pub(crate) fn set_separation(&mut self, slot: usize, k: usize, row: HalfPlane) {
        let s = self.sep_slots[slot][k - 1];
        let a = self.qp.a_mut();
        a.set(s[0], -row.eta[0]);
        a.set(s[1], -row.eta[1]);
        a.set(s[2], row.eta[0]);
        a.set(s[3], row.eta[1]);
        self.qp.b_mut()[slot * self.horizon + (k - 1)] = -row.l;
    }

    pub(crate) fn solve(&mut self) -> Result<QpSolve, PlanError> {
        self.qp.solve()
    }

    /// The solved block `slot` (0 = w_i, s + 1 = w_{i→j_s}), k = 1..N.
    pub(crate) fn block(&self, slot: usize) -> Vec<[f64; 2]> {
        let x = self.qp.x();
        let base = 2 * self.horizon * slot;
        (0..self.horizon)
            .map(|k| [x[base + 2 * k], x[base + 2 * k + 1]])
            .collect()
    }
}
