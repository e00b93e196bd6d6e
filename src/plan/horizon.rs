//! The multi-agent horizon QP shared by the centralised planner and the ADMM prediction step.
//!
//! For M agents with the same model over N steps, minimise
//!   Σ_i [ Σ_{k=1}^{N} ‖s_i(k) − r_i‖²_{W_k} + c_i‖p_i(k)‖² + ℓ_i(k)ᵀp_i(k) + Σ_{k=0}^{N−1} ‖u_i(k)‖²_R ]
//! with W_k = Q for k < N and Q_N for k = N (6.13)/(6.30)/(6.31), subject to the dynamics
//! (6.9) from s_i(0), |u| ≤ u_max, the optional arena box on p_i(k), and linearised
//! separation rows η_ij(k)ᵀ(p_i(k) − p_j(k)) ≥ l_ij(k) for listed (i, j, k) (6.20).
//! c_i and ℓ_i are zero for the centralised problem; ADMM uses them for (7.6).
//!
//! Two formulations implement [`HorizonQp`]: `sparse` (states as variables, (6.26)) and
//! `condensed` (inputs only). Positions in metres, inputs in the model's input units.

use nalgebra::DVector;

use super::PlanError;
use super::config::ArenaBounds;
use super::model::{PlanCost, PlanModel};
use super::qp::QpSolve;

/// One linearised separation row: ηᵀ(p_i − p_j) ≥ l (6.20).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct HalfPlane {
    pub eta: [f64; 2],
    pub l: f64,
}

/// Where one separation row applies: agents `i < j` at step `k` (1..N).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) struct SepRow {
    pub i: usize,
    pub j: usize,
    pub k: usize,
}

/// Where one obstacle row applies: agent `i` at step `k` (1..N), ηᵀp_i(k) ≥ l (a fixed
/// obstacle, see [`super::PlanObstacle`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) struct ObstacleRow {
    pub i: usize,
    pub k: usize,
}

/// The fixed shape of a horizon QP: changing any of it means building a new one.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct HorizonShape {
    pub agents: usize,
    pub horizon: usize,
    /// Separation rows (active or not): agents i < j at step k = 1..N.
    pub rows: Vec<SepRow>,
    /// Obstacle rows (active or not), after the separation rows.
    pub obstacle_rows: Vec<ObstacleRow>,
    pub arena: Option<ArenaBounds>,
    pub u_max: f64,
    /// Time limit of one solve, s.
    pub time_limit_s: f64,
}

/// States s(0..=N) and inputs u(0..N) of one agent.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Trajectory {
    pub states: Vec<DVector<f64>>,
    pub inputs: Vec<DVector<f64>>,
}

/// A horizon QP whose data can change between solves.
pub(crate) trait HorizonQp: Send {
    /// s_i(0).
    fn set_initial(&mut self, agent: usize, s0: &DVector<f64>);
    /// r_i (a state vector).
    fn set_reference(&mut self, agent: usize, r: &DVector<f64>);
    /// c_i ≥ 0, the extra weight on ‖p_i(k)‖², k = 1..N.
    fn set_position_weight(&mut self, agent: usize, weight: f64);
    /// ℓ_i(k), the linear term on p_i(k), k = 1..N.
    fn set_position_linear(&mut self, agent: usize, k: usize, l: [f64; 2]);
    /// Separation row `index` (into the shape's rows); `None` makes the row inactive (zero
    /// coefficients, trivially satisfied).
    fn set_separation(&mut self, index: usize, row: Option<HalfPlane>);
    /// Obstacle row `index` (into the shape's obstacle rows): ηᵀp_i(k) ≥ l, or inactive.
    fn set_obstacle(&mut self, index: usize, row: Option<HalfPlane>);
    /// Solves with the current data.
    fn solve(&mut self) -> Result<QpSolve, PlanError>;
    /// The trajectory of `agent` from the last solve.
    fn trajectory(&self, agent: usize) -> Trajectory;
    /// The multiplier of separation row `index` at the last solve (0 when it does not bind):
    /// the objective would fall by about this much per metre the row were relaxed.
    fn separation_dual(&self, index: usize) -> f64;
}

/// Data both formulations keep between solves.
#[derive(Clone, Debug)]
pub(crate) struct AgentData {
    pub s0: DVector<f64>,
    pub reference: DVector<f64>,
    pub weight: f64,
    /// ℓ(k) for k = 1..N at index k − 1.
    pub linear: Vec<[f64; 2]>,
}

impl AgentData {
    pub(crate) fn new(model: &PlanModel, horizon: usize) -> Self {
        let z = DVector::zeros(model.nx());
        Self {
            s0: z.clone(),
            reference: z,
            weight: 0.0,
            linear: vec![[0.0; 2]; horizon],
        }
    }
}

/// Builds one formulation or the other.
pub(crate) fn build(
    formulation: super::config::Formulation,
    model: &PlanModel,
    cost: &PlanCost,
    shape: HorizonShape,
) -> Result<Box<dyn HorizonQp>, PlanError> {
    use super::config::Formulation;
    Ok(match formulation {
        Formulation::Sparse => Box::new(super::sparse::SparseQp::new(model, cost, shape)?),
        Formulation::Condensed => Box::new(super::condensed::CondensedQp::new(model, cost, shape)?),
    })
}

/// The stage weight W_k (k = 1..N) with the extra position weight c added.
pub(crate) fn stage_weight(
    model: &PlanModel,
    cost: &PlanCost,
    horizon: usize,
    k: usize,
    c: f64,
) -> nalgebra::DMatrix<f64> {
    let mut w = if k == horizon {
        cost.q_terminal.clone()
    } else {
        cost.q.clone()
    };
    for p in model.position_index() {
        w[(p, p)] += c;
    }
    w
}

/// A representative separation row for setup, so clarabel's equilibration sees sane values.
pub(crate) const SETUP_ETA: [f64; 2] = [std::f64::consts::FRAC_1_SQRT_2; 2];

/// Σ_i F_i (6.13) with the terminal weight.
pub(crate) fn total_cost(cost: &PlanCost, trajs: &[Trajectory], refs: &[DVector<f64>]) -> f64 {
    trajs
        .iter()
        .zip(refs)
        .map(|(t, r)| cost.trajectory_cost(&t.states, &t.inputs, r))
        .sum()
}

/// Positions `[agent][k]`, k = 0..=N.
pub(crate) fn positions(model: &PlanModel, trajs: &[Trajectory]) -> Vec<Vec<[f64; 2]>> {
    trajs
        .iter()
        .map(|t| t.states.iter().map(|s| model.position(s)).collect())
        .collect()
}
