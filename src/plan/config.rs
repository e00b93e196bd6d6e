//! The `[mpc]` profile section: which planner, horizon and step, weights, limits, ADMM
//! settings, time budget and arena. Defaults are the seed's Sections 6.4.2 and 7.3.
//!
//! Units: metres, seconds, m/s; weights are dimensionless multipliers of the seed's
//! identity matrices (Q on position and velocity, R on the velocity-reference inputs).

use serde::{Deserialize, Serialize};

use crate::config::{ConfigProblem, check_range};

/// Which algorithm solves the multi-agent problem.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// One QP over all agents (6.26) with successive linearisation of the separation.
    #[default]
    Centralised,
    /// Fully decentralised ADMM (Algorithm 1): one thread per agent, messages only.
    Distributed,
    /// Decentralised separating-plane corridors: one QP per agent per period against its
    /// neighbours' broadcast intents, no iterations (`plan::corridor`).
    Corridors,
}

impl SolverKind {
    /// The next one in the console's solver toggle.
    pub fn next(self) -> Self {
        match self {
            SolverKind::Centralised => SolverKind::Distributed,
            SolverKind::Distributed => SolverKind::Corridors,
            SolverKind::Corridors => SolverKind::Centralised,
        }
    }
}

impl std::fmt::Display for SolverKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SolverKind::Centralised => "centralised",
            SolverKind::Distributed => "distributed",
            SolverKind::Corridors => "corridors",
        })
    }
}

impl std::str::FromStr for SolverKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "centralised" | "centralized" => Ok(Self::Centralised),
            "distributed" => Ok(Self::Distributed),
            "corridors" => Ok(Self::Corridors),
            other => Err(format!(
                "unknown solver `{other}`; expected `centralised`, `distributed` or `corridors`"
            )),
        }
    }
}

/// What keeps the ADMM's plans apart when its consensus is not reached (`plan::admm`).
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AdmmGuard {
    /// Each agent's prediction QP (7.6) also keeps its half of the separating plane against
    /// every neighbour's intent, sent once per call before the first iteration (the corridor
    /// planner's planes, recovery, detour and stall yield): every prediction is
    /// collision-free whatever consensus was reached, so a call cut short by the budget or
    /// the iteration cap is still flown. The default: it is what makes the ADMM work beyond
    /// the seed's three agents.
    #[default]
    Corridors,
    /// The seed's Algorithm 1 as written: the separation lives only in the copies, and a
    /// call that ends without a collision-free consensus is `separation_violated` (the
    /// agents hold). The seed's scenarios use it to reproduce Table 2.
    None,
}

/// How the horizon QPs are written down. Both give the same optimum; they differ in speed.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// States and inputs are variables, dynamics are equality rows (the seed's (6.26)).
    #[default]
    Sparse,
    /// Inputs only; states are eliminated through the prediction matrices.
    Condensed,
}

/// The flying area, world frame, metres. Plans keep every predicted position inside it.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ArenaBounds {
    /// `[min, max]` of x, m.
    pub x_m: [f64; 2],
    /// `[min, max]` of y, m.
    pub y_m: [f64; 2],
}

impl ArenaBounds {
    /// True if `p` lies inside (borders included), with `slack_m` of tolerance.
    pub fn contains(&self, p: [f64; 2], slack_m: f64) -> bool {
        p[0] >= self.x_m[0] - slack_m
            && p[0] <= self.x_m[1] + slack_m
            && p[1] >= self.y_m[0] - slack_m
            && p[1] <= self.y_m[1] + slack_m
    }
}

/// Planner settings, profile section `[mpc]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MpcConfig {
    /// `centralised` (default), `distributed` (ADMM) or `corridors`.
    pub solver: SolverKind,
    /// `sparse` (default, faster — see the planner benchmarks) or `condensed`.
    pub formulation: Formulation,
    /// Prediction horizon N, steps (10, as the seed's receding-horizon runs).
    pub horizon: usize,
    /// Step T of the planning model and the planning period, s (0.1 s).
    pub period_s: f64,
    /// Q weight on position error (10).
    pub q_position: f64,
    /// Q weight on velocity (15; Section 6.4.2 slows flights down with it).
    pub q_velocity: f64,
    /// R weight on the velocity-reference inputs (13).
    pub r_input: f64,
    /// Input bound |u| ≤ u_max per axis, m/s (1.0, the Crazyflie's limit).
    pub u_max_mps: f64,
    /// Successive linearisation stops when the objective changes by less than this fraction
    /// of its value (0.005 = 0.5 %, as Section 6.1).
    pub epsilon: f64,
    /// At most this many linearised QPs per centralised call (8).
    pub max_linearisations: u32,
    /// ADMM penalty ρ (40).
    pub rho: f64,
    /// At most this many ADMM iterations per distributed call (15).
    pub admm_max_iterations: u32,
    /// ADMM stops early when the primal residual max |p − w| (every agent, step and axis) is
    /// below this, m (0.005: predictions within 5 mm of their collision-free copies).
    pub admm_primal_tol_m: f64,
    /// … and the dual residual ρ·max |w − w_prev| is below this (0.2 = 5 mm at ρ = 40).
    pub admm_dual_tol: f64,
    /// `corridors` (default): every ADMM prediction keeps its corridor; `none`: the seed's
    /// Algorithm 1 as written ([`AdmmGuard`]).
    pub admm_guard: AdmmGuard,
    /// Agents closer than this exchange plans (neighbour set (5.4)), m. With the Crazyflie
    /// model two agents close at most ~1.6 m in N = 10 steps of 0.1 s, so 3 m covers every
    /// pair that can meet within the default horizon (not within N = 20: pairs then start
    /// coordinating when they come within range, still more than a second before they meet).
    pub neighbour_range_m: f64,
    /// Plan from the state predicted one period ahead with the input already committed for
    /// the coming period (seed Section 9.1). On by default.
    pub delay_compensation: bool,
    /// Live flights: start each drone's plan where it will be when the plan's first command
    /// reaches it — its estimate predicted over the estimate's age and the setpoint's delay,
    /// measured on its link (`mission::latency`). Off by default (what was measured, and
    /// why, is in that module); the `sim://` soak turns it on.
    pub latency_compensation: bool,
    /// A call that runs longer than this is late: its plan is not used and the fallback is,
    /// ms (80 ms of the 100 ms period).
    pub time_budget_ms: f64,
    /// The previous plan, shifted, is a valid fallback only while every agent is within this
    /// distance of where that plan predicted it, m (0.1).
    pub fallback_max_deviation_m: f64,
    /// Optional arena; none by default.
    pub arena: Option<ArenaBounds>,
    /// Off board, plan with the off-board LQR loop's own model and fly its velocity inputs
    /// through a host reference point (`model::offboard_loop`, `control::VelocityReference`)
    /// instead of tracking the plan's states (with their tilt rate fed forward) on the
    /// on-board model (6.9). Both keep the on-board margin to Δ in sim-3 and sim-10; off by
    /// default because its 10-state QP takes twice the time, though with ten drones it keeps
    /// more margin (README, "The planning model of each mode").
    pub offboard_loop_model: bool,
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self {
            solver: SolverKind::Centralised,
            formulation: Formulation::Sparse,
            horizon: 10,
            period_s: 0.1,
            q_position: 10.0,
            q_velocity: 15.0,
            r_input: 13.0,
            u_max_mps: 1.0,
            epsilon: 0.005,
            max_linearisations: 8,
            rho: 40.0,
            admm_max_iterations: 15,
            admm_primal_tol_m: 0.005,
            admm_dual_tol: 0.2,
            admm_guard: AdmmGuard::Corridors,
            neighbour_range_m: 3.0,
            delay_compensation: true,
            latency_compensation: false,
            time_budget_ms: 80.0,
            fallback_max_deviation_m: 0.1,
            arena: None,
            offboard_loop_model: false,
        }
    }
}

impl MpcConfig {
    /// Range checks, reported under `prefix` (e.g. `mpc`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        let key = |name: &str| format!("{prefix}.{name}");
        if self.horizon < 2 || self.horizon > 400 {
            problems.push(ConfigProblem::new(
                key("horizon"),
                format!("{} steps is out of range; expected 2 ..= 400", self.horizon),
            ));
        }
        check_range(problems, &key("period_s"), self.period_s, 0.01, 1.0, "s");
        check_range(problems, &key("q_position"), self.q_position, 1e-6, 1e6, "");
        check_range(problems, &key("q_velocity"), self.q_velocity, 0.0, 1e6, "");
        check_range(problems, &key("r_input"), self.r_input, 1e-6, 1e6, "");
        check_range(
            problems,
            &key("u_max_mps"),
            self.u_max_mps,
            0.01,
            5.0,
            "m/s",
        );
        check_range(problems, &key("epsilon"), self.epsilon, 1e-9, 0.5, "");
        if self.max_linearisations == 0 || self.max_linearisations > 100 {
            problems.push(ConfigProblem::new(
                key("max_linearisations"),
                format!(
                    "{} is out of range; expected 1 ..= 100",
                    self.max_linearisations
                ),
            ));
        }
        check_range(problems, &key("rho"), self.rho, 1e-3, 1e6, "");
        if self.admm_max_iterations == 0 || self.admm_max_iterations > 1000 {
            problems.push(ConfigProblem::new(
                key("admm_max_iterations"),
                format!(
                    "{} is out of range; expected 1 ..= 1000",
                    self.admm_max_iterations
                ),
            ));
        }
        check_range(
            problems,
            &key("admm_primal_tol_m"),
            self.admm_primal_tol_m,
            0.0,
            1.0,
            "m",
        );
        check_range(
            problems,
            &key("admm_dual_tol"),
            self.admm_dual_tol,
            0.0,
            1e3,
            "",
        );
        check_range(
            problems,
            &key("neighbour_range_m"),
            self.neighbour_range_m,
            0.0,
            1e4,
            "m",
        );
        check_range(
            problems,
            &key("time_budget_ms"),
            self.time_budget_ms,
            0.1,
            6e4,
            "ms",
        );
        check_range(
            problems,
            &key("fallback_max_deviation_m"),
            self.fallback_max_deviation_m,
            0.0,
            10.0,
            "m",
        );
        if let Some(arena) = &self.arena {
            for (axis, [lo, hi]) in [("x_m", arena.x_m), ("y_m", arena.y_m)] {
                if !(lo.is_finite() && hi.is_finite() && hi - lo >= 0.1) {
                    problems.push(ConfigProblem::new(
                        format!("{prefix}.arena.{axis}"),
                        format!("[{lo}, {hi}] is not an interval of at least 0.1 m"),
                    ));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_seed() {
        let c = MpcConfig::default();
        let mut problems = Vec::new();
        c.validate("mpc", &mut problems);
        assert!(problems.is_empty(), "{problems:?}");
        assert_eq!((c.horizon, c.period_s), (10, 0.1));
        assert_eq!((c.q_position, c.q_velocity, c.r_input), (10.0, 15.0, 13.0));
        assert_eq!((c.rho, c.admm_max_iterations), (40.0, 15));
    }

    #[test]
    fn bad_values_name_their_key() {
        let c: MpcConfig = toml::from_str(
            "horizon = 1\nrho = -1.0\narena = { x_m = [1.0, 0.0], y_m = [0.0, 2.0] }",
        )
        .expect("parses");
        let mut problems = Vec::new();
        c.validate("mpc", &mut problems);
        let keys: Vec<_> = problems.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(keys, ["mpc.horizon", "mpc.rho", "mpc.arena.x_m"]);
    }

    #[test]
    fn unknown_keys_are_rejected() {
        let err = toml::from_str::<MpcConfig>("horizon = 10\nhorizn = 3").unwrap_err();
        assert!(err.to_string().contains("horizn"), "{err}");
        let solver: MpcConfig = toml::from_str("solver = \"distributed\"").expect("parses");
        assert_eq!(solver.solver, SolverKind::Distributed);
    }
}
