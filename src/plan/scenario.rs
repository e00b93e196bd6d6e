//! Planning scenarios for `cfswarm plan`: agents' start and target positions, Δ, the model
//! and the `[mpc]` weights, from a TOML file (unknown keys are errors).
//!
//! ```toml
//! name = "seed-configuration-1"
//! delta_m = 0.35
//! model = "crazyflie"          # or "double_integrator" (6.2)
//! [mpc]                        # any MpcConfig key; defaults as the seed's Section 6.4.2
//! q_velocity = 15.0
//! [[agent]]
//! start_m = [0.0, 0.0]
//! target_m = [2.0, 1.6]
//! ```
//! Positions in metres, world frame; agents start at rest. Instead of `[[agent]]` entries a
//! file may say `generate = "ring:25"` (see [`super::generate`]); `delta_m` then defaults to
//! 0.33 m and `name` to the generated one.

use serde::{Deserialize, Serialize};

use super::PlanError;
use super::config::MpcConfig;
use super::model::PlanModel;
use crate::config::{ConfigProblem, check_range};
use crate::vehicle::{FirmwareGains, VehicleParams};

/// Which dynamics the agents have.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioModel {
    /// The reduced Crazyflie planning model (6.9) with the stock vehicle and firmware gains.
    #[default]
    Crazyflie,
    /// The planar double integrator (6.2) (inputs are accelerations, m/s²).
    DoubleIntegrator,
}

/// One agent of a scenario.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioAgent {
    /// Start position (at rest), m.
    pub start_m: [f64; 2],
    /// Target position, m.
    pub target_m: [f64; 2],
}

/// A planning scenario.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    #[serde(default)]
    pub name: String,
    /// Where the scenario comes from, in words.
    #[serde(default)]
    pub description: String,
    /// Minimum separation Δ, m (0.33 m when the file generates its agents).
    #[serde(default = "default_delta")]
    pub delta_m: f64,
    /// A generator spec ([`super::generate`]) that makes the agents; then the file has no
    /// `[[agent]]` entries.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generate: Option<String>,
    #[serde(default)]
    pub model: ScenarioModel,
    /// ADMM iterations for one-shot (N = 100) distributed runs (45, as the seed's 7.2); the
    /// receding-horizon runs use `mpc.admm_max_iterations`.
    #[serde(default = "default_one_shot_iterations")]
    pub one_shot_admm_iterations: u32,
    #[serde(default)]
    pub mpc: MpcConfig,
    #[serde(rename = "agent", default)]
    pub agents: Vec<ScenarioAgent>,
}

fn default_one_shot_iterations() -> u32 {
    45
}

/// NaN marks "not given": a file that neither generates nor sets Δ is an error.
fn default_delta() -> f64 {
    f64::NAN
}

impl Scenario {
    /// Parses and validates a scenario; `origin` names the file in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, PlanError> {
        let mut s: Scenario =
            toml::from_str(text).map_err(|e| PlanError::Scenario(format!("{origin}: {e}")))?;
        if let Some(spec) = s.generate.clone() {
            if !s.agents.is_empty() {
                return Err(PlanError::Scenario(format!(
                    "{origin}: generate = \"{spec}\" and [[agent]] entries; give one or the other"
                )));
            }
            if s.delta_m.is_nan() {
                s.delta_m = super::generate::DEFAULT_DELTA_M;
            }
            let g = super::generate::generate(&spec, s.delta_m)
                .map_err(|e| PlanError::Scenario(format!("{origin}: {e}")))?;
            if s.name.is_empty() {
                s.name = g.name;
            }
            if s.description.is_empty() {
                s.description = g.description;
            }
            s.agents = g.agents;
        }
        if s.name.is_empty() {
            s.name = origin.to_string();
        }
        let mut problems = Vec::new();
        s.validate(&mut problems);
        if problems.is_empty() {
            Ok(s)
        } else {
            let list: Vec<String> = problems.iter().map(|p| p.to_string()).collect();
            Err(PlanError::Scenario(format!(
                "{origin}: {}",
                list.join("; ")
            )))
        }
    }

    /// A generated scenario (`cfswarm plan --generate SPEC`): Δ = `delta_m` (default 0.33 m),
    /// the `[mpc]` defaults.
    pub fn generated(spec: &str, delta_m: Option<f64>) -> Result<Self, PlanError> {
        let delta = delta_m.unwrap_or(super::generate::DEFAULT_DELTA_M);
        let text = format!("generate = {spec:?}\ndelta_m = {delta:?}\n");
        Self::from_toml_str(&text, "--generate")
    }

    /// Reads and validates a scenario file.
    pub fn load(path: &std::path::Path) -> Result<Self, PlanError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| PlanError::Scenario(format!("{}: {e}", path.display())))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Checks Δ, the agent list and the `[mpc]` section.
    pub fn validate(&self, problems: &mut Vec<ConfigProblem>) {
        if self.delta_m.is_nan() {
            problems.push(ConfigProblem::new(
                "delta_m",
                "missing (required unless the file has `generate`)",
            ));
        } else {
            check_range(problems, "delta_m", self.delta_m, 0.01, 10.0, "m");
        }
        if self.agents.is_empty() || self.agents.len() > 200 {
            problems.push(ConfigProblem::new(
                "agent",
                format!("{} agents; expected 1 ..= 200", self.agents.len()),
            ));
        }
        if self.one_shot_admm_iterations == 0 || self.one_shot_admm_iterations > 1000 {
            problems.push(ConfigProblem::new(
                "one_shot_admm_iterations",
                format!(
                    "{} is out of range; expected 1 ..= 1000",
                    self.one_shot_admm_iterations
                ),
            ));
        }
        for (i, a) in self.agents.iter().enumerate() {
            for (name, v) in [("start_m", a.start_m), ("target_m", a.target_m)] {
                if v.iter().any(|x| !x.is_finite() || x.abs() > 1e4) {
                    problems.push(ConfigProblem::new(
                        format!("agent[{i}].{name}"),
                        format!("{v:?} is not a position within 10 km"),
                    ));
                }
            }
        }
        self.mpc.validate("mpc", problems);
    }

    /// The agents' model, discretised with step `step_s`.
    pub fn build_model(&self, step_s: f64) -> Result<PlanModel, PlanError> {
        match self.model {
            ScenarioModel::Crazyflie => {
                PlanModel::crazyflie(&VehicleParams::default(), &FirmwareGains::default(), step_s)
            }
            ScenarioModel::DoubleIntegrator => PlanModel::double_integrator(step_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_can_generate_its_agents() {
        let s = Scenario::from_toml_str("generate = \"ring:10\"\n[mpc]\nhorizon = 12", "g.toml")
            .expect("generates");
        assert_eq!(
            (s.name.as_str(), s.agents.len(), s.delta_m),
            ("ring-10", 10, 0.33)
        );
        assert_eq!(s.mpc.horizon, 12);
        let both = "generate = \"ring:3\"\n[[agent]]\nstart_m = [0.0, 0.0]\ntarget_m = [1.0, 0.0]";
        let err = Scenario::from_toml_str(both, "g.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("g.toml") && err.contains("one or the other"),
            "{err}"
        );
        let err = Scenario::from_toml_str("generate = \"ring:x\"", "g.toml").unwrap_err();
        assert!(err.to_string().contains("ring:x"), "{err}");
        let err = Scenario::from_toml_str(
            "[[agent]]\nstart_m = [0.0, 0.0]\ntarget_m = [1.0, 0.0]",
            "n.toml",
        )
        .unwrap_err();
        assert!(err.to_string().contains("delta_m"), "{err}");
        assert_eq!(
            Scenario::generated("grid:4", Some(0.3))
                .expect("grid")
                .delta_m,
            0.3
        );
    }

    #[test]
    fn unknown_keys_and_bad_values_are_reported_with_their_key() {
        let err = Scenario::from_toml_str(
            "name = \"x\"\ndelta_m = 0.3\n[[agent]]\nstart_m = [0.0, 0.0]\ntarget = [1.0, 0.0]",
            "bad.toml",
        )
        .unwrap_err();
        assert!(
            err.to_string().contains("bad.toml") && err.to_string().contains("target"),
            "{err}"
        );
        let err = Scenario::from_toml_str(
            "name = \"x\"\ndelta_m = 0.0\n[mpc]\nhorizon = 0\n[[agent]]\nstart_m = [0.0, 0.0]\ntarget_m = [1.0, 0.0]",
            "bad.toml",
        )
        .unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("delta_m") && text.contains("mpc.horizon"),
            "{text}"
        );
    }
}
