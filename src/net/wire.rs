//! The messages between the console and its agents (JSON on the keys of [`super`]). Every
//! agent message carries the flight's token and the agent's name; the console checks both.
//! Units: SI (m, m/s, rad); states in the planning model's order (x, y, vx, vy, pitch, roll).

use serde::{Deserialize, Serialize};

use crate::plan::PlanObstacle;
use crate::plan::corridor::CorridorMessage;
use crate::plan::remote::RemotePlan;

/// Console → a drone's agent, once per planning period.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Request {
    /// Increasing over the flight (agents drop older ones).
    pub seq: u64,
    pub drone: String,
    /// The drones planned this period, in agent order (the corridor agents' indices).
    pub roster: Vec<String>,
    /// Delay-compensated start state s(0), model order.
    pub s0: Vec<f64>,
    pub target_m: [f64; 2],
    /// Δ the plans keep, m.
    pub delta_m: f64,
    pub obstacles: Vec<Obstacle>,
    /// The console waits this long for the plan, ms.
    pub wait_ms: f64,
}

/// [`PlanObstacle`] on the wire.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// Centre per plan step k = 0..=N, m, world frame.
    pub centre_m: Vec<[f64; 2]>,
    /// One radius per plan step k = 0..=N, m.
    pub radius_m: Vec<f64>,
}

impl From<&PlanObstacle> for Obstacle {
    fn from(o: &PlanObstacle) -> Self {
        Self {
            centre_m: o.centre_m.clone(),
            radius_m: o.radius_m.clone(),
        }
    }
}

impl From<&Obstacle> for PlanObstacle {
    fn from(o: &Obstacle) -> Self {
        Self {
            centre_m: o.centre_m.clone(),
            radius_m: o.radius_m.clone(),
        }
    }
}

/// Agent → every agent: a drone's corridor intent for period `seq`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intent {
    pub token: String,
    pub agent: String,
    pub seq: u64,
    pub drone: String,
    pub message: CorridorMessage,
}

/// Agent → console: a drone's plan for period `seq`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub token: String,
    pub agent: String,
    pub seq: u64,
    pub drone: String,
    pub plan: RemotePlan,
}
